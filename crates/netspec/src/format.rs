//! The serde shape of a net file. Only this module knows the TOML layout; `lib.rs` turns it
//! into an engine net, and `docs/net-format.md` documents it for people.

use serde::Deserialize;
use std::collections::BTreeMap;
use toml::Spanned;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetFile {
    pub net: Header,
    #[serde(default, rename = "place")]
    pub places: Vec<Place>,
    #[serde(default, rename = "transition")]
    pub transitions: Vec<Transition>,
    #[serde(default, rename = "authority")]
    pub authority: Vec<Authority>,
    #[serde(default, rename = "mission")]
    pub missions: Vec<Mission>,
    #[serde(default, rename = "command")]
    pub commands: Vec<Command>,
    #[serde(default, rename = "task")]
    pub tasks: Vec<Task>,
}

/// `[[authority]]`: a place only admitted, signed decisions may enter from outside.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Authority {
    pub place: Spanned<String>,
    /// Where the tokens its decisions are about (their subjects) live.
    pub subjects: Vec<Spanned<String>>,
    /// The subjects' position field: scope is checked against it.
    pub position: Spanned<String>,
    /// The label decisions for this place carry (what a console signs them as).
    #[serde(default)]
    pub label: Option<Spanned<String>>,
}

/// `[[mission]]`: a label that is a mission, and its id field.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mission {
    pub label: Spanned<String>,
    pub id_field: Spanned<String>,
}

/// `[[command]]`: a label that is a vehicle command for an executor, and which executor.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Command {
    pub label: Spanned<String>,
    /// `quadrotor` or `ugv`.
    pub executor: Spanned<String>,
    /// The payload field with the goal position.
    pub goal: Spanned<String>,
}

/// `[[task]]`: a label that is a vehicle's task (what a worker turns into commands), which
/// payload field names the vehicle and which the mission it serves.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Task {
    pub label: Spanned<String>,
    pub vehicle: Spanned<String>,
    pub mission: Spanned<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    pub name: String,
    #[serde(default)]
    pub doc: String,
    #[serde(default)]
    pub choice: Option<Spanned<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub enum TopicSpec {
    Name(String),
    Weighted {
        topic: String,
        #[serde(default)]
        relevance_min: f64,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Place {
    pub name: Spanned<String>,
    #[serde(default)]
    pub doc: String,
    #[serde(default)]
    pub topics: Vec<TopicSpec>,
    #[serde(default)]
    pub capacity: Option<Spanned<i64>>,
    #[serde(default)]
    pub schema: BTreeMap<String, Spanned<String>>,
    /// The longest a token from outside may live here, in seconds (`ttl_max_s`).
    #[serde(default)]
    pub ttl_max_s: Option<Spanned<f64>>,
    /// What a token here says of the object it names, for a common operational picture
    /// (Cursor on Target's affiliation): pending, unknown, friend, neutral, suspect, hostile.
    #[serde(default)]
    pub affiliation: Option<Spanned<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arc {
    pub place: Spanned<String>,
    pub var: Spanned<String>,
    #[serde(default)]
    pub multiplicity: Option<Spanned<i64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Inhibitor {
    pub place: Spanned<String>,
    #[serde(default)]
    pub scope: Option<Spanned<String>>,
    /// For a conditional inhibitor: the variable its token is bound to in `when`.
    #[serde(default)]
    pub var: Option<Spanned<String>>,
    #[serde(default)]
    pub when: Option<Spanned<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Window {
    pub rule: Spanned<String>,
    /// For `rule = "expiry"`: the paper's `ths`.
    #[serde(default)]
    pub ths_s: Option<Spanned<f64>>,
    /// For `rule = "creation"`: the spread `w`.
    #[serde(default)]
    pub w_s: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Transition {
    pub name: Spanned<String>,
    #[serde(default)]
    pub doc: String,
    #[serde(default)]
    pub priority: i32,
    #[serde(default)]
    pub inputs: Vec<Arc>,
    #[serde(default)]
    pub reads: Vec<Arc>,
    #[serde(default)]
    pub inhibitors: Vec<Inhibitor>,
    #[serde(default)]
    pub window: Option<Spanned<Window>>,
    #[serde(default)]
    pub guard: Option<Spanned<String>>,
    #[serde(default, rename = "output")]
    pub outputs: Vec<Output>,
}

/// A number or a CEL expression.
#[derive(Debug, Deserialize, Clone)]
#[serde(untagged)]
pub enum NumOrExpr {
    Num(f64),
    Expr(String),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Output {
    pub place: Spanned<String>,
    pub label: Spanned<String>,
    #[serde(default)]
    pub when: Option<Spanned<String>>,
    #[serde(default)]
    pub topics: Vec<TopicOut>,
    #[serde(default)]
    pub source: Option<String>,
    pub confidence: Spanned<NumOrExpr>,
    pub ttl_s: Spanned<NumOrExpr>,
    #[serde(default)]
    pub payload: BTreeMap<String, Spanned<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub enum TopicOut {
    Name(String),
    Weighted { topic: String, relevance: f64 },
}
