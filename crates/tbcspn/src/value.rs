//! Typed token payloads: the "colours" of the coloured net.
//!
//! Values are immutable and cheap to clone (strings, lists and maps are shared). Floats are
//! always finite: a NaN or infinity is refused where a value is made, so comparisons and the
//! serialised record are total and reproducible.

use serde::ser::{SerializeMap, SerializeSeq};
use serde::{Serialize, Serializer};
use std::collections::BTreeMap;
use std::fmt;
use std::sync::Arc;

/// A point in the local east-north-up frame of the coordination site, in metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Position {
    pub e_m: f64,
    pub n_m: f64,
    pub u_m: f64,
}

impl Position {
    /// How far from the frame's origin a coordinate may lie, in metres: a quarter of the
    /// Earth's circumference. Beyond it a local east-north-up frame means nothing, and the
    /// picture's conversion to latitude and longitude gives no point on the Earth.
    pub const LIMIT_M: f64 = 1.0e7;
    /// How far below the frame's origin a position may lie, in metres. Nothing a sensor
    /// tracks or a worker drives is 100 km under the site; a position deeper is a broken
    /// report, and at the Earth's centre (an outsider's `(0, 0, -6378137)`) the picture's
    /// conversion to latitude and longitude had no answer: TAK dropped the track while the
    /// console drew it.
    pub const DEPTH_MAX_M: f64 = 1.0e5;

    /// Whether every coordinate is a finite number within [`Position::LIMIT_M`], and the
    /// position no deeper than [`Position::DEPTH_MAX_M`] below the origin.
    pub fn is_plausible(&self) -> bool {
        [self.e_m, self.n_m, self.u_m]
            .iter()
            .all(|c| c.is_finite() && c.abs() <= Position::LIMIT_M)
            && self.u_m >= -Position::DEPTH_MAX_M
    }

    /// What [`Position::is_plausible`] asks, in words (for an error that names it).
    pub fn plausible_rule() -> String {
        format!(
            "a position beyond {} km of the frame's origin or more than {} km below it",
            Position::LIMIT_M / 1e3,
            Position::DEPTH_MAX_M / 1e3
        )
    }

    pub fn distance_m(&self, o: &Position) -> f64 {
        let (de, dn, du) = (self.e_m - o.e_m, self.n_m - o.n_m, self.u_m - o.u_m);
        (de * de + dn * dn + du * du).sqrt()
    }
    /// Compass bearing from the frame origin, degrees clockwise from north in [0, 360).
    pub fn bearing_deg(&self) -> f64 {
        let b = self.e_m.atan2(self.n_m).to_degrees();
        if b < 0.0 {
            b + 360.0
        } else {
            b
        }
    }
}

/// One payload value.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Null,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(Arc<str>),
    Pos(Position),
    List(Arc<[Value]>),
    Map(Arc<BTreeMap<Arc<str>, Value>>),
}

/// The kind of a value, used by place schemas and by the expression type checker.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ValueKind {
    Null,
    Bool,
    Int,
    Float,
    Str,
    /// A schema's kind for a name (`track_id`, `target`): a string with a letter or a digit
    /// in it ([`is_name`]). No value is of this kind itself; a string fits it.
    Id,
    Pos,
    List,
    Map,
}

impl ValueKind {
    pub fn parse(s: &str) -> Option<ValueKind> {
        Some(match s {
            "bool" => ValueKind::Bool,
            "int" => ValueKind::Int,
            "double" | "float" => ValueKind::Float,
            "string" => ValueKind::Str,
            "id" => ValueKind::Id,
            "position" => ValueKind::Pos,
            "list" => ValueKind::List,
            "map" => ValueKind::Map,
            _ => return None,
        })
    }
    pub fn name(self) -> &'static str {
        match self {
            ValueKind::Null => "null",
            ValueKind::Bool => "bool",
            ValueKind::Int => "int",
            ValueKind::Float => "double",
            ValueKind::Str => "string",
            ValueKind::Id => "id",
            ValueKind::Pos => "position",
            ValueKind::List => "list",
            ValueKind::Map => "map",
        }
    }
}

impl Value {
    pub fn kind(&self) -> ValueKind {
        match self {
            Value::Null => ValueKind::Null,
            Value::Bool(_) => ValueKind::Bool,
            Value::Int(_) => ValueKind::Int,
            Value::Float(_) => ValueKind::Float,
            Value::Str(_) => ValueKind::Str,
            Value::Pos(_) => ValueKind::Pos,
            Value::List(_) => ValueKind::List,
            Value::Map(_) => ValueKind::Map,
        }
    }

    pub fn str(s: &str) -> Value {
        Value::Str(Arc::from(s))
    }

    /// Builds a value from JSON. Numbers without a fraction become `Int`; an object with the
    /// single key `"$pos"` holding `[e_m, n_m, u_m]` becomes a `Pos`. Errors name the path.
    pub fn from_json(j: &serde_json::Value) -> Result<Value, String> {
        from_json_in(j).map_err(|(mut path, why)| {
            path.reverse();
            format!("${}: {why}", path.concat())
        })
    }

    /// Whether this value fits a schema kind; an `Int` fits a `double` field.
    pub fn fits(&self, k: ValueKind) -> bool {
        match (self, k) {
            (Value::Str(s), ValueKind::Id) => is_name(s),
            (Value::Int(_), ValueKind::Float) => true,
            _ => self.kind() == k,
        }
    }
}

/// Whether `s` can name something an operator must tell apart: it holds a letter or a
/// digit. The net joins tokens by a name and the pictures draw what it names, so a blank
/// one fused every blank report into one track that neither picture drew, threat and all;
/// and a name of only what prints as nothing (a braille blank, a lone combining mark, a
/// replacement or private-use character) drew a threat with no name to read (outside
/// reviews).
pub fn is_name(s: &str) -> bool {
    s.chars().any(char::is_alphanumeric)
}

/// Where a value failed (innermost segment first) and why. The path is built only on the way
/// out of a failure: built for every element (outside testing), a 1 MiB line of one long key
/// over a long array copied the key once an element, about 8 s of CPU.
type Failed = (Vec<String>, String);

fn from_json_in(j: &serde_json::Value) -> Result<Value, Failed> {
    use serde_json::Value as J;
    Ok(match j {
        J::Null => Value::Null,
        J::Bool(b) => Value::Bool(*b),
        J::Number(n) => {
            if let Some(i) = n.as_i64() {
                Value::Int(i)
            } else {
                match n.as_f64() {
                    Some(f) if f.is_finite() => Value::Float(f),
                    _ => return Err((Vec::new(), "number out of range".into())),
                }
            }
        }
        J::String(s) => Value::Str(Arc::from(s.as_str())),
        J::Array(a) => {
            let mut out = Vec::with_capacity(a.len());
            for (i, v) in a.iter().enumerate() {
                out.push(from_json_in(v).map_err(|(mut p, why)| {
                    p.push(format!("[{i}]"));
                    (p, why)
                })?);
            }
            Value::List(out.into())
        }
        J::Object(o) => {
            if let (1, Some(p)) = (o.len(), o.get("$pos")) {
                return pos_from_json(p).ok_or_else(|| {
                    (
                        Vec::new(),
                        "\"$pos\" must be [e_m, n_m, u_m] of finite numbers".into(),
                    )
                });
            }
            let mut m = BTreeMap::new();
            for (k, v) in o {
                let v = from_json_in(v).map_err(|(mut p, why)| {
                    p.push(format!(".{k}"));
                    (p, why)
                })?;
                m.insert(Arc::from(k.as_str()), v);
            }
            Value::Map(Arc::new(m))
        }
    })
}

fn pos_from_json(p: &serde_json::Value) -> Option<Value> {
    let a = p.as_array()?;
    if a.len() != 3 {
        return None;
    }
    let f = |i: usize| a[i].as_f64().filter(|x| x.is_finite());
    Some(Value::Pos(Position {
        e_m: f(0)?,
        n_m: f(1)?,
        u_m: f(2)?,
    }))
}

impl Serialize for Value {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Value::Null => s.serialize_unit(),
            Value::Bool(b) => s.serialize_bool(*b),
            Value::Int(i) => s.serialize_i64(*i),
            Value::Float(f) => s.serialize_f64(*f),
            Value::Str(x) => s.serialize_str(x),
            Value::Pos(p) => {
                let mut m = s.serialize_map(Some(1))?;
                m.serialize_entry("$pos", &[p.e_m, p.n_m, p.u_m])?;
                m.end()
            }
            Value::List(l) => {
                let mut q = s.serialize_seq(Some(l.len()))?;
                for v in l.iter() {
                    q.serialize_element(v)?;
                }
                q.end()
            }
            Value::Map(m) => {
                let mut o = s.serialize_map(Some(m.len()))?;
                for (k, v) in m.iter() {
                    o.serialize_entry(&**k, v)?;
                }
                o.end()
            }
        }
    }
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Null => write!(f, "null"),
            Value::Bool(b) => write!(f, "{b}"),
            Value::Int(i) => write!(f, "{i}"),
            Value::Float(x) => write!(f, "{x}"),
            Value::Str(s) => write!(f, "{s:?}"),
            Value::Pos(p) => write!(f, "({:.0}E, {:.0}N, {:.0}U)", p.e_m, p.n_m, p.u_m),
            Value::List(l) => {
                write!(f, "[")?;
                for (i, v) in l.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    write!(f, "{v}")?;
                }
                write!(f, "]")
            }
            Value::Map(m) => {
                write!(f, "{{")?;
                for (i, (k, v)) in m.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    write!(f, "{k}: {v}")?;
                }
                write!(f, "}}")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failure_is_located_and_a_long_key_over_a_long_array_is_read_once() {
        let j: serde_json::Value =
            serde_json::from_str(r#"{"a":[1,{"b":{"$pos":[1,2]}}]}"#).expect("json");
        assert_eq!(
            Value::from_json(&j).expect_err("bad pos"),
            "$.a[1].b: \"$pos\" must be [e_m, n_m, u_m] of finite numbers"
        );
        // Outside testing: a path built for every element copied this key once an element
        // (seconds of CPU for one input line); it is built only on a failure now.
        let key = "k".repeat(500_000);
        let j = serde_json::json!({ key.clone(): vec![0; 200_000] });
        let v = Value::from_json(&j).expect("reads");
        assert!(matches!(v, Value::Map(ref m) if m.get(key.as_str()).is_some()));
    }
}
