//! The input space: a bounded set of input tokens, each with the instants it may arrive at,
//! and the properties the net must keep over all of it. A TOML file:
//!
//! ```toml
//! [space]
//! name = "coastal, one target"
//! properties = ["authorised", "windows", "coherent", "bounded", "happy-path"]
//! goal = "InterceptMission"          # what the happy path must reach (default: the net's first [[mission]])
//!
//! [[input]]
//! name = "rf"
//! at = [[5, 20], 40]                 # timing classes: any instant in 5..20 s, or at 40 s
//! optional = true                    # it may also never come
//! nominal = true                     # in the nominal evidence set, in its first class
//! copies = 2                         # concurrent targets: "#k" in the token becomes #1, #2
//! token = { label = "RfDetection", topics = ["sensor/rf"], source = "rf/1",
//!           confidence = 0.7, ttl_s = 30, payload = { band = "2.4GHz", ... } }
//! ```
//!
//! `token` is the input-event format's token object (`netspec::inputs`), written as TOML;
//! `age_s` (default 0) sets its sensor time that long before its arrival. Copies of one
//! input are interchangeable apart from their `#k`: the explorer may treat them as
//! symmetric.

use crate::VerifyError;
use serde::Deserialize;
use tbcspn::{Span, Time, TokenDraft};

/// One arrival class: every instant in `lo..=hi`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Class {
    pub lo: Time,
    pub hi: Time,
}

#[derive(Clone, Debug)]
pub struct Input {
    /// The input's name, with `#k` for a copy.
    pub name: String,
    pub draft: TokenDraft,
    /// How long before arrival the sensor saw it.
    pub age: Span,
    pub classes: Vec<Class>,
    pub optional: bool,
    pub nominal: bool,
    /// The copy (concurrent target) it belongs to, from 1; 0 for a shared input.
    pub copy: u32,
    /// Index of the template the copy came from.
    pub template: usize,
}

#[derive(Clone, Debug)]
pub struct Space {
    pub name: String,
    pub properties: Vec<String>,
    /// What the happy path must reach; `None`: the net's first declared mission.
    pub goal: Option<String>,
    /// Required synchronisation windows (expiry rule) per produced label, checked lengths of
    /// time (a value that was none was read as zero where it was used).
    pub windows: Vec<(String, Span)>,
    pub conflicts: Vec<Conflict>,
    pub inputs: Vec<Input>,
    /// Copies per template (1 without `copies`): the symmetric groups.
    pub copies: u32,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    space: RawSpace,
    #[serde(rename = "input")]
    inputs: Vec<RawInput>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpace {
    name: String,
    #[serde(default)]
    doc: String,
    #[serde(default)]
    properties: Vec<String>,
    #[serde(default)]
    goal: Option<String>,
    /// Required synchronisation windows (expiry rule) per produced label, in seconds.
    #[serde(default)]
    windows: std::collections::BTreeMap<String, f64>,
    #[serde(default)]
    conflicts: Vec<RawConflict>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConflict {
    label: String,
    with: String,
    ths_s: f64,
}

/// A coordination token that must never form while a conflicting interpretation is live
/// within `ths` (expiry rule) of its evidence, nor with one among its ancestors.
#[derive(Clone, Debug, PartialEq)]
pub struct Conflict {
    pub label: String,
    pub with: String,
    pub ths: Span,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RawAt {
    Instant(f64),
    Range([f64; 2]),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawInput {
    name: String,
    at: Vec<RawAt>,
    #[serde(default)]
    optional: bool,
    #[serde(default)]
    nominal: bool,
    #[serde(default)]
    copies: Option<u32>,
    #[serde(default)]
    age_s: f64,
    token: toml::Value,
}

fn time(file: &str, input: &str, s: f64) -> Result<Time, VerifyError> {
    Time::from_secs_f64(s)
        .filter(|_| s >= 0.0)
        .ok_or_else(|| VerifyError::Space {
            file: file.into(),
            problem: format!("input `{input}`: {s} is not an instant (seconds ≥ 0)"),
        })
}

/// An input's arrival classes (`at`): each an instant or a non-empty range, at least one.
fn classes_of(file: &str, input: &str, at: &[RawAt]) -> Result<Vec<Class>, VerifyError> {
    let bad = |problem: String| VerifyError::Space {
        file: file.into(),
        problem,
    };
    if at.is_empty() {
        return Err(bad(format!("input `{input}`: `at` needs a class")));
    }
    at.iter()
        .map(|a| {
            let (lo, hi) = match a {
                RawAt::Instant(x) => (*x, *x),
                RawAt::Range([lo, hi]) => (*lo, *hi),
            };
            if hi < lo {
                return Err(bad(format!("input `{input}`: class [{lo}, {hi}] is empty")));
            }
            Ok(Class {
                lo: time(file, input, lo)?,
                hi: time(file, input, hi)?,
            })
        })
        .collect()
}

/// Reads an input space. Every problem is an error naming the file and the input.
pub fn parse_space(file: &str, text: &str) -> Result<Space, VerifyError> {
    let bad = |problem: String| VerifyError::Space {
        file: file.into(),
        problem,
    };
    let raw: RawFile = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
    // With no input there is no instant to explore from (an outsider's empty space
    // panicked the explorer on its empty grid).
    if raw.inputs.is_empty() {
        return Err(bad("a space needs at least one [[input]]".into()));
    }
    let _ = raw.space.doc;
    let copies = raw
        .inputs
        .iter()
        .filter_map(|i| i.copies)
        .max()
        .unwrap_or(1);
    if copies == 0 || copies > 8 {
        return Err(bad("copies must be 1..=8".into()));
    }
    if raw
        .inputs
        .iter()
        .any(|i| i.copies.is_some_and(|c| c != copies))
    {
        return Err(bad(
            "every input with `copies` must have the same number of copies".into(),
        ));
    }
    let mut inputs = Vec::new();
    for (template, r) in raw.inputs.iter().enumerate() {
        inputs.extend(copies_of(file, template, r)?);
    }
    if inputs.len() > 63 {
        return Err(bad(format!(
            "{} inputs: at most 63 (a bounded space is the point)",
            inputs.len()
        )));
    }
    // A window or a conflict's threshold is a length of time: NaN, an infinity or a negative
    // one was read as none at all (a property then held that said nothing).
    let span = |what: String, x: f64| match Span::from_secs_f64(x) {
        Some(s) if x.is_finite() && x >= 0.0 => Ok(s),
        _ => Err(bad(format!(
            "{what}: {x:?} is not a length of time (seconds ≥ 0)"
        ))),
    };
    let mut windows = Vec::new();
    for (label, x) in raw.space.windows {
        let s = span(format!("window of `{label}`"), x)?;
        windows.push((label, s));
    }
    let mut conflicts = Vec::new();
    for c in raw.space.conflicts {
        let ths = span(
            format!("conflict of `{}` with `{}`", c.label, c.with),
            c.ths_s,
        )?;
        conflicts.push(Conflict {
            label: c.label,
            with: c.with,
            ths,
        });
    }
    let properties = if raw.space.properties.is_empty() {
        crate::props::BUILT_IN
            .iter()
            .map(|s| s.to_string())
            .collect()
    } else {
        raw.space.properties
    };
    Ok(Space {
        name: raw.space.name,
        properties,
        goal: raw.space.goal,
        windows,
        conflicts,
        inputs,
        copies,
    })
}

/// Whether every input of `space` enters `net`, by the engine's own door (`Net::refuses`:
/// the draft's checks, the net's own labels, routing, each place's schema and life bound).
/// One the engine drops at the door made a property about it hold without saying anything
/// (an outsider's `sensor/radr`; then an RF input living past its place's 600 s, one whose
/// bearing was text, one under the net's own mission label), and the values it gave counted
/// as values the field can have. Checked on the way to every exploration (`timing::grid`).
pub(crate) fn taken(
    space: &Space,
    spec: &netspec::NetSpec,
    net: &tbcspn::Net,
) -> Result<(), VerifyError> {
    for i in &space.inputs {
        let arriving = crate::model_authority::at_the_door(spec, &i.draft);
        if let Some(reason) = net.refuses(&arriving) {
            let topics: Vec<&str> = i.draft.head.topics().iter().map(|t| &*t.name).collect();
            let why = serde_json::to_string(&reason).unwrap_or_else(|_| format!("{reason:?}"));
            return Err(VerifyError::Space {
                file: space.name.clone(),
                problem: format!(
                    "input `{}` (topics {}): the engine would drop it at the door: {why}",
                    i.name,
                    topics.join(", ")
                ),
            });
        }
    }
    Ok(())
}

impl Input {
    /// The token as it arrives at `at`.
    pub fn at(&self, at: Time) -> TokenDraft {
        let mut d = self.draft.clone();
        d.t = Time(at.0 - self.age.0.min(at.0));
        d
    }

    pub fn may_arrive(&self, at: Time) -> bool {
        self.classes.iter().any(|c| c.lo <= at && at <= c.hi)
    }

    /// No class of this input reaches `at` or later.
    pub fn over_by(&self, at: Time) -> bool {
        self.classes.iter().all(|c| c.hi < at)
    }
}

/// The input `r` (template `template`) as the explorer takes it: one input per copy, each
/// token read as an input line is and checked as the engine checks its inputs.
fn copies_of(file: &str, template: usize, r: &RawInput) -> Result<Vec<Input>, VerifyError> {
    let bad = |problem: String| VerifyError::Space {
        file: file.into(),
        problem,
    };
    let mut out = Vec::new();
    let classes = classes_of(file, &r.name, &r.at)?;
    let age = Span::from_secs_f64(r.age_s)
        .filter(|_| r.age_s >= 0.0)
        .ok_or_else(|| bad(format!("input `{}`: bad age_s", r.name)))?;
    // A sensor time before engine time 0 would be dated 0: not the input the space says.
    if let Some(c) = classes.iter().find(|c| c.lo.0 < age.0) {
        return Err(bad(format!(
            "input `{}`: age_s {} is more than its earliest arrival, {} s: its sensor time would be before 0",
            r.name,
            r.age_s,
            c.lo.as_secs_f64()
        )));
    }
    // JSON has no infinity or NaN: turned into JSON, they would become `null` unseen.
    if let Some(x) = non_finite(&r.token) {
        return Err(bad(format!(
            "input `{}`: the token holds {x:?}, not a finite number",
            r.name
        )));
    }
    let json = serde_json::to_value(&r.token).map_err(|e| bad(e.to_string()))?;
    // Copies are interchangeable (the explorer's symmetry rests on it): only their payload
    // may tell them apart. Outside review: `#k` in a label made labels the net lacks, and a
    // property held vacuously.
    if let Some((field, _)) = json.as_object().and_then(|o| {
        o.iter()
            .filter(|(f, _)| f.as_str() != "payload")
            .find(|(_, v)| mentions_copy(v))
    }) {
        return Err(bad(format!(
            "input `{}`: `#k` in the token's `{field}`: only payload values may number copies (copies are interchangeable: one label, topics and source)",
            r.name
        )));
    }
    let n = r.copies.unwrap_or(1);
    for k in 1..=n {
        let copy = if r.copies.is_some() { k } else { 0 };
        let mut token = json.clone();
        number_copy(&mut token, k);
        let line = serde_json::json!({ "at": 0, "token": token }).to_string();
        let draft = netspec::parse_inputs(&line)
            .into_iter()
            .next()
            .ok_or_else(|| bad(format!("input `{}`: no token", r.name)))?
            .map_err(|e| bad(format!("input `{}`: {}", r.name, e.message)))?
            .token
            .ok_or_else(|| bad(format!("input `{}`: no token", r.name)))?;
        // The engine's own input check: a token it would refuse at the door (a
        // confidence of 2, a TTL of 0, a NUL in a label, an infinite payload number)
        // would only be explored as a drop (an outsider's spaces were accepted so).
        draft
            .check()
            .map_err(|e| bad(format!("input `{}`: {e}", r.name)))?;
        // The engine drops a token that arrives expired: it would be explored as a drop.
        if draft.ttl.0 <= age.0 {
            return Err(bad(format!(
                "input `{}`: age_s {} is not less than its ttl_s: it would arrive expired and be dropped",
                r.name, r.age_s
            )));
        }
        out.push(Input {
            name: if copy > 0 {
                format!("{}#{k}", r.name)
            } else {
                r.name.clone()
            },
            draft,
            age,
            classes: classes.clone(),
            optional: r.optional,
            nominal: r.nominal,
            copy,
            template,
        });
    }
    Ok(out)
}

/// The first float of `v`, at any depth, that is not finite.
fn non_finite(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(x) if !x.is_finite() => Some(*x),
        toml::Value::Array(a) => a.iter().find_map(non_finite),
        toml::Value::Table(t) => t.values().find_map(non_finite),
        _ => None,
    }
}

/// Whether `#k` appears in any string value of `v`.
fn mentions_copy(v: &serde_json::Value) -> bool {
    match v {
        serde_json::Value::String(s) => s.contains("#k"),
        serde_json::Value::Array(a) => a.iter().any(mentions_copy),
        serde_json::Value::Object(o) => o.values().any(mentions_copy),
        _ => false,
    }
}

/// Copy `k` of a template token: every `#k` in its string values becomes `#<k>` (keys are
/// left alone; only the payload may hold one).
fn number_copy(v: &mut serde_json::Value, k: u32) {
    match v {
        serde_json::Value::String(s) if s.contains("#k") => *s = s.replace("#k", &format!("#{k}")),
        serde_json::Value::Array(a) => a.iter_mut().for_each(|x| number_copy(x, k)),
        serde_json::Value::Object(o) => o.values_mut().for_each(|x| number_copy(x, k)),
        _ => {}
    }
}
