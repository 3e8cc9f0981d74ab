//! Traced editing of a net file (issue 26): the edits a transition inspector makes — a
//! transition's guard, its outputs' confidence, lifetime and payload expressions — applied
//! to the file's text with `toml_edit`, so that everything else (comments, order, layout)
//! stays as the engineer wrote it and the change reads as a small diff. This module only
//! rewrites text: whether the result compiles and keeps the deployment's properties is for
//! the compiler and the verifier, before anything applies.

use serde::Deserialize;
use std::collections::BTreeMap;

/// One inspector's edit of one transition; a field left out is left as it is.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TransitionEdit {
    pub transition: String,
    /// The new guard; an empty one removes the guard.
    #[serde(default)]
    pub guard: Option<String>,
    /// Per output, in the file's order: what changes in it.
    #[serde(default)]
    pub outputs: Vec<OutputEdit>,
}

/// What changes in one output of a transition.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OutputEdit {
    #[serde(default)]
    pub confidence: Option<String>,
    #[serde(default)]
    pub ttl_s: Option<f64>,
    /// Payload fields: the expression computing each (a new field is added).
    #[serde(default)]
    pub payload: BTreeMap<String, String>,
}

/// Why an edit could not be applied to the text.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum EditError {
    /// The net file is not TOML (it would not compile either).
    NotToml(String),
    NoTransition(String),
    /// The edit names output `index`, and the transition has `outputs` of them.
    NoOutput {
        index: usize,
        outputs: usize,
    },
    BadValue(String),
}

impl std::fmt::Display for EditError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EditError::NotToml(e) => write!(f, "the net file is not TOML: {e}"),
            EditError::NoTransition(t) => write!(f, "the net has no transition `{t}`"),
            EditError::NoOutput { index, outputs } => write!(
                f,
                "output {index} does not exist: the transition has {outputs}"
            ),
            EditError::BadValue(why) => write!(f, "{why}"),
        }
    }
}

impl std::error::Error for EditError {}

/// Expression text as an inspector may write it: no control character but a newline or a tab
/// (a NUL or an escape in a guard is no expression anyone meant).
fn plain(what: &str, text: &str) -> Result<(), EditError> {
    match text
        .chars()
        .find(|c| c.is_control() && !matches!(c, '\n' | '\t'))
    {
        Some(c) => Err(EditError::BadValue(format!(
            "{what} holds the control character {c:?}"
        ))),
        None => Ok(()),
    }
}

/// `text` with `edit` applied.
pub fn apply(text: &str, edit: &TransitionEdit) -> Result<String, EditError> {
    plain("the transition's name", &edit.transition)?;
    if let Some(g) = &edit.guard {
        plain("the guard", g)?;
    }
    for (i, o) in edit.outputs.iter().enumerate() {
        if let Some(c) = &o.confidence {
            plain(&format!("output {i}'s confidence"), c)?;
        }
        for (f, e) in &o.payload {
            plain(&format!("output {i}'s field name"), f)?;
            plain(&format!("output {i}'s `{f}`"), e)?;
        }
    }
    let mut doc: toml_edit::DocumentMut = text
        .parse()
        .map_err(|e: toml_edit::TomlError| EditError::NotToml(e.to_string()))?;
    let transitions = doc
        .get_mut("transition")
        .and_then(toml_edit::Item::as_array_of_tables_mut)
        .ok_or_else(|| EditError::NoTransition(edit.transition.clone()))?;
    let t = transitions
        .iter_mut()
        .find(|t| t.get("name").and_then(toml_edit::Item::as_str) == Some(&edit.transition))
        .ok_or_else(|| EditError::NoTransition(edit.transition.clone()))?;
    match edit.guard.as_deref().map(str::trim) {
        Some("") => {
            t.remove("guard");
        }
        Some(g) => {
            t.insert("guard", toml_edit::value(g));
        }
        None => {}
    }
    if edit.outputs.is_empty() {
        return Ok(doc.to_string());
    }
    let outputs = t
        .get_mut("output")
        .and_then(toml_edit::Item::as_array_of_tables_mut)
        .ok_or(EditError::NoOutput {
            index: 0,
            outputs: 0,
        })?;
    let n = outputs.len();
    for (index, e) in edit.outputs.iter().enumerate() {
        let o = outputs
            .get_mut(index)
            .ok_or(EditError::NoOutput { index, outputs: n })?;
        if let Some(c) = &e.confidence {
            o.insert("confidence", toml_edit::value(c.trim()));
        }
        if let Some(ttl) = e.ttl_s {
            if !(ttl.is_finite() && ttl > 0.0) {
                return Err(EditError::BadValue(format!(
                    "output {index}: ttl_s must be a positive number of seconds, not {ttl}"
                )));
            }
            o.insert("ttl_s", toml_edit::value(ttl));
        }
        if e.payload.is_empty() {
            continue;
        }
        let payload = o
            .entry("payload")
            .or_insert_with(|| toml_edit::Item::Value(toml_edit::InlineTable::new().into()));
        let Some(table) = payload.as_table_like_mut() else {
            return Err(EditError::BadValue(format!(
                "output {index}: its payload is not a table"
            )));
        };
        for (field, expr) in &e.payload {
            table.insert(field, toml_edit::value(expr.trim()));
        }
    }
    Ok(doc.to_string())
}

/// The unified diff of two net texts (two lines of context), headed `a` and `b`: how a
/// change is shown, by `gswarm net diff` and the console alike.
pub fn unified(before: &str, after: &str, a: &str, b: &str) -> String {
    similar::TextDiff::from_lines(before, after)
        .unified_diff()
        .context_radius(2)
        .header(a, b)
        .to_string()
}
