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
        from_json_at(j, "$")
    }

    /// Whether this value fits a schema kind; an `Int` fits a `double` field.
    pub fn fits(&self, k: ValueKind) -> bool {
        self.kind() == k || (k == ValueKind::Float && matches!(self, Value::Int(_)))
    }
}

fn from_json_at(j: &serde_json::Value, path: &str) -> Result<Value, String> {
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
                    _ => return Err(format!("{path}: number out of range")),
                }
            }
        }
        J::String(s) => Value::Str(Arc::from(s.as_str())),
        J::Array(a) => {
            let mut out = Vec::with_capacity(a.len());
            for (i, v) in a.iter().enumerate() {
                out.push(from_json_at(v, &format!("{path}[{i}]"))?);
            }
            Value::List(out.into())
        }
        J::Object(o) => {
            if let (1, Some(p)) = (o.len(), o.get("$pos")) {
                return pos_from_json(p).ok_or_else(|| {
                    format!("{path}: \"$pos\" must be [e_m, n_m, u_m] of finite numbers")
                });
            }
            let mut m = BTreeMap::new();
            for (k, v) in o {
                m.insert(
                    Arc::from(k.as_str()),
                    from_json_at(v, &format!("{path}.{k}"))?,
                );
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
