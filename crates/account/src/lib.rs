//! A run's account: what a run of a net produced (its record, final marking, waiting
//! transitions, the agents' and vehicles' acts, the sensor reports its tokens cite) and its
//! renderings, as a timeline for people and as JSON lines for programs.
//!
//! This crate owns the account's types and how they are shown. It runs nothing: no engine
//! loop, no executors, no vehicle physics (those are `scenario`'s), so a node that records
//! and explains runs depends on the account without pulling in the simulated vehicles.

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

mod timeline;

pub use timeline::{
    refusal_line, render_evidence, render_evidence_with, render_timeline, shown, tok, LEGEND,
};

use netspec::InputLineError;
use serde::Serialize;
use std::sync::Arc;
use tbcspn::{Blocked, Record, Time, Token};

/// How long each executor is simulated after its command arrives.
pub const EXECUTION_S: f64 = 30.0;

/// A transition that has tokens waiting in one of its input places but cannot fire.
#[derive(Clone, Debug, Serialize)]
pub struct Waiting {
    pub transition: String,
    pub reason: Blocked,
}

/// Everything a run produced.
#[derive(Debug)]
pub struct RunOutput {
    pub record: Record,
    pub end: Time,
    pub marking: Vec<(Arc<str>, Vec<Arc<Token>>)>,
    pub waiting: Vec<Waiting>,
    pub input_errors: Vec<InputLineError>,
    /// The executors that carried out dispatched commands, and their boards' interventions.
    pub vehicles: Vec<VehicleReport>,
    pub safety: Vec<SafetyEvent>,
    /// What agents and the world did around the net (decisions, tasks, fallbacks,
    /// interceptions), in time order.
    pub agents: Vec<AgentEvent>,
    /// Every call made on the engine, in order: replaying them gives the same record.
    pub calls: Vec<netspec::Call>,
    /// The labels the net declares missions (for the evidence trees of the timeline).
    pub missions: Vec<String>,
    /// Sensor reports that consultants turned into tokens outside the net (the simulator's
    /// observations), which those tokens cite by number: the record keeps them, so an
    /// explanation goes down to what the sensor said.
    pub reports: Vec<SensorReport>,
}

/// One sensor report as consultants received it: its number (what tokens cite in their
/// [`CITES_FIELD`] payload field), when it arrived, and the report itself.
#[derive(Clone, Debug, Serialize)]
pub struct SensorReport {
    pub id: u64,
    pub arrived: Time,
    pub report: serde_json::Value,
}

/// The payload field in which a consultant's token cites the sensor reports it was made
/// from, by number (a list of integers).
pub const CITES_FIELD: &str = "obs";

/// Something an agent or the simulated world did, for the record and the timeline.
#[derive(Clone, Debug, Serialize)]
pub struct AgentEvent {
    pub t: Time,
    /// Always `"agent"`, so JSON readers can tell these from engine events.
    pub kind: &'static str,
    /// Who acted: `supervisor:…`, `worker/dispatch`, `uav-1`, `world`.
    pub actor: String,
    /// What kind of act: `authorisation`, `task`, `fallback`, `capture`, `leak`, …
    pub what: &'static str,
    pub text: String,
    /// The mission it was part of, when it was (a task, a capture, a mission's end): what
    /// `gswarm explain` lists under the mission.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mission: Option<String>,
}

impl RunOutput {
    /// Live tokens with this label in the final marking.
    pub fn live(&self, label: &str) -> Vec<&Arc<Token>> {
        self.marking
            .iter()
            .flat_map(|(_, ts)| ts.iter())
            .filter(|t| t.label() == label)
            .collect()
    }
}

/// A board intervention, placed in run time.
#[derive(Clone, Debug, Serialize)]
pub struct SafetyEvent {
    pub t: Time,
    pub kind: &'static str,
    pub vehicle: String,
    pub channel: String,
    pub cause: Option<String>,
    pub action: String,
    pub released: bool,
    pub frames: u64,
    pub before_us: Vec<u16>,
    pub after_us: Vec<u16>,
}

/// What happened to one vehicle.
#[derive(Clone, Debug, Serialize)]
pub struct VehicleReport {
    pub vehicle: String,
    pub command: String,
    pub dispatched: Time,
    pub outcome: String,
    pub distance_m: f64,
    pub covered_m: f64,
    pub max_tilt_deg: f64,
    pub interventions: usize,
    /// Where it was sent (east, north, up), and its flight: (s since dispatch, metres along
    /// its course, altitude), one sample a half second at most. Kept out of the JSON the
    /// runs print: a console draws it, a report does not need it.
    #[serde(skip)]
    pub goal: (f64, f64, f64),
    #[serde(skip)]
    pub track: Vec<(f64, f64, f64)>,
}

/// The labels `spec` declares missions.
pub fn mission_labels(spec: &netspec::NetSpec) -> Vec<String> {
    spec.roles.missions.iter().map(|(l, _)| l.clone()).collect()
}

/// The run's events as JSON lines (one object per event, each with `t` and `kind`), then a
/// final `final_marking` object.
pub fn to_json_lines(out: &RunOutput) -> String {
    let mut s = String::new();
    let mut safety = out.safety.iter().peekable();
    let mut agents = out.agents.iter().peekable();
    let line = |s: &mut String, j: String| {
        s.push_str(&j);
        s.push('\n');
    };
    for e in out.record.events() {
        while let Some(x) = safety.next_if(|x| x.t < e.t) {
            line(&mut s, serde_json::to_string(x).unwrap_or_default());
        }
        while let Some(x) = agents.next_if(|x| x.t <= e.t) {
            line(&mut s, serde_json::to_string(x).unwrap_or_default());
        }
        line(&mut s, serde_json::to_string(e).unwrap_or_default());
    }
    for x in safety {
        line(&mut s, serde_json::to_string(x).unwrap_or_default());
    }
    for x in agents {
        line(&mut s, serde_json::to_string(x).unwrap_or_default());
    }
    #[derive(Serialize)]
    struct Final<'a> {
        t: Time,
        kind: &'static str,
        marking: Vec<(&'a str, &'a [Arc<Token>])>,
        waiting: &'a [Waiting],
        vehicles: &'a [VehicleReport],
    }
    let fin = Final {
        t: out.end,
        kind: "final_marking",
        marking: out
            .marking
            .iter()
            .filter(|(_, ts)| !ts.is_empty())
            .map(|(p, ts)| (&**p, ts.as_slice()))
            .collect(),
        waiting: &out.waiting,
        vehicles: &out.vehicles,
    };
    s.push_str(&serde_json::to_string(&fin).unwrap_or_default());
    s.push('\n');
    s
}
