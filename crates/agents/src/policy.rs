//! The supervisor's policy file: rules of engagement, resources, and the mode of authority.
//!
//! Only this module knows the file's layout. A policy is validated whole before a supervisor
//! is built: every problem is reported with the field it concerns, and a policy that does not
//! validate is never used.

use serde::Deserialize;
use std::fmt;

pub use authority::Polygon;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Every ConfirmedThreat waits for an operator's approve or deny.
    Human,
    /// The policy's delegation grants authority inside its envelope; outside it, an operator
    /// decides if there is one, else the request is denied.
    Delegated,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ZoneKind {
    /// No engagement may take place over it (a harbour, a beach, a town).
    NoEngagement,
    /// A corridor civilian traffic uses by right (an approach path, a ferry lane).
    CivilianCorridor,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Zone {
    pub name: String,
    pub kind: ZoneKind,
    pub polygon: Polygon,
}

/// A standing grant of authority: who gave it, for what class of mission, where, when.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Delegation {
    pub granted_by: String,
    pub mission_class: String,
    pub area: Polygon,
    pub from_s: f64,
    pub until_s: f64,
    pub reason: String,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rules {
    /// Who this supervisor is, as recorded on every authorisation it issues.
    pub name: String,
    pub mode: Mode,
    /// Mission types the rules of engagement allow at all.
    pub mission_types: Vec<String>,
    pub missions_max: u32,
    /// A vehicle below this state of charge is not available.
    pub battery_min: f64,
    /// How long an authorisation is valid once issued.
    pub authorisation_ttl_s: f64,
    /// How long an operator takes to answer, in simulated time.
    #[serde(default = "default_operator_delay")]
    pub operator_delay_s: f64,
}

fn default_operator_delay() -> f64 {
    20.0
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Policy {
    pub supervisor: Rules,
    #[serde(default, rename = "zone")]
    pub zones: Vec<Zone>,
    #[serde(default)]
    pub delegation: Option<Delegation>,
}

/// One problem in a policy file.
#[derive(Clone, Debug, PartialEq)]
pub enum PolicyProblem {
    /// Not TOML, or not the policy's shape (unknown or missing field, wrong type).
    Syntax { line: usize, message: String },
    /// A value out of range.
    BadValue { field: String, message: String },
    /// A polygon with fewer than three vertices, a non-finite vertex, or no area.
    BadPolygon { field: String, message: String },
    /// Delegated mode without a delegation, or a delegation that grants a type the rules forbid.
    Inconsistent { field: String, message: String },
}

impl fmt::Display for PolicyProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PolicyProblem::Syntax { line, message } => write!(f, "line {line}: {message}"),
            PolicyProblem::BadValue { field, message }
            | PolicyProblem::BadPolygon { field, message }
            | PolicyProblem::Inconsistent { field, message } => write!(f, "{field}: {message}"),
        }
    }
}

/// Every problem of a policy file, named by file.
#[derive(Clone, Debug, PartialEq)]
pub struct PolicyError {
    pub file: String,
    pub problems: Vec<PolicyProblem>,
}

impl fmt::Display for PolicyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, p) in self.problems.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{}: {p}", self.file)?;
        }
        Ok(())
    }
}

impl std::error::Error for PolicyError {}

pub const MISSION_TYPES: &[&str] = &["intercept", "observe", "shadow"];

impl Policy {
    /// Parses and validates a policy file. `file` names it in errors.
    pub fn parse(file: &str, text: &str) -> Result<Policy, PolicyError> {
        let fail = |problems| PolicyError {
            file: file.to_string(),
            problems,
        };
        let p: Policy = toml::from_str(text).map_err(|e| {
            let line = e.span().map_or(1, |s| {
                text[..s.start.min(text.len())].lines().count().max(1)
            });
            fail(vec![PolicyProblem::Syntax {
                line,
                message: e.message().to_string(),
            }])
        })?;
        let problems = p.problems();
        if problems.is_empty() {
            Ok(p)
        } else {
            Err(fail(problems))
        }
    }

    fn problems(&self) -> Vec<PolicyProblem> {
        let mut out = Vec::new();
        let bad = |field: &str, message: String| PolicyProblem::BadValue {
            field: field.into(),
            message,
        };
        let r = &self.supervisor;
        if r.name.trim().is_empty() {
            out.push(bad("supervisor.name", "must name who authorises".into()));
        }
        if r.missions_max == 0 {
            out.push(bad("supervisor.missions_max", "must be at least 1".into()));
        }
        if !(0.0..=1.0).contains(&r.battery_min) {
            out.push(bad(
                "supervisor.battery_min",
                format!("{} is not a state of charge in [0, 1]", r.battery_min),
            ));
        }
        for (field, v) in [
            ("supervisor.authorisation_ttl_s", r.authorisation_ttl_s),
            ("supervisor.operator_delay_s", r.operator_delay_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                out.push(bad(field, format!("{v} is not a positive duration")));
            }
        }
        for (i, t) in r.mission_types.iter().enumerate() {
            if !MISSION_TYPES.contains(&t.as_str()) {
                out.push(bad(
                    &format!("supervisor.mission_types[{i}]"),
                    format!(
                        "unknown mission type {t:?} (known: {})",
                        MISSION_TYPES.join(", ")
                    ),
                ));
            }
        }
        for (i, z) in self.zones.iter().enumerate() {
            if let Some(p) = polygon_problem(&format!("zone[{i}] ({}).polygon", z.name), &z.polygon)
            {
                out.push(p);
            }
        }
        match (&self.delegation, r.mode) {
            (None, Mode::Delegated) => out.push(PolicyProblem::Inconsistent {
                field: "delegation".into(),
                message: "mode = \"delegated\" needs a [delegation] section".into(),
            }),
            (Some(d), _) => {
                if let Some(p) = polygon_problem("delegation.area", &d.area) {
                    out.push(p);
                }
                if !(d.from_s.is_finite() && d.until_s.is_finite() && d.until_s > d.from_s) {
                    out.push(bad(
                        "delegation.until_s",
                        format!("the period [{}, {}] is empty", d.from_s, d.until_s),
                    ));
                }
                if !r.mission_types.contains(&d.mission_class) {
                    out.push(PolicyProblem::Inconsistent {
                        field: "delegation.mission_class".into(),
                        message: format!(
                            "{:?} is not among supervisor.mission_types",
                            d.mission_class
                        ),
                    });
                }
                if d.granted_by.trim().is_empty() {
                    out.push(bad(
                        "delegation.granted_by",
                        "must name who delegated".into(),
                    ));
                }
            }
            (None, Mode::Human) => {}
        }
        out
    }
}

fn polygon_problem(field: &str, p: &Polygon) -> Option<PolicyProblem> {
    let message = if p.0.len() < 3 {
        format!("has {} vertices; a polygon needs at least 3", p.0.len())
    } else if p.0.iter().flatten().any(|x| !x.is_finite()) {
        "has a vertex that is not a finite number".into()
    } else if p.area2().abs() < 1e-6 {
        "encloses no area".into()
    } else {
        return None;
    };
    Some(PolicyProblem::BadPolygon {
        field: field.into(),
        message,
    })
}
