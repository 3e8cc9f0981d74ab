//! The executors: each dispatched vehicle command is flown or driven by its vehicle model
//! with the Analogue Safety Board in the loop, and the board's interventions come back
//! through the telemetry tap into the run's record.
//!
//! Vehicles start at their base (the frame origin) when their command is dispatched; a UAV
//! is assumed airborne at its cruise altitude (launch is not modelled).

use account::{SafetyEvent, VehicleReport, EXECUTION_S};
use actuation::{simulate, Fault, FaultAt, Goal, Kind, Outcome};
use safety::{Intervention, Params};
use serde::Serialize;
use std::collections::BTreeMap;
use tbcspn::{Time, Token, Value};

/// The vehicle classes shipped with the project.
pub const CLASSES: &str = include_str!("../../../vehicles/classes.toml");

/// Faults to inject into named vehicles (for the compromised-worker scenario).
pub type FaultPlan = &'static [(&'static str, FaultAt)];

pub const COMPROMISED_UAV1: FaultPlan = &[
    (
        "uav-1",
        FaultAt {
            at_s: 2.0,
            fault: Fault::RampViolation,
        },
    ),
    (
        "uav-1",
        FaultAt {
            at_s: 4.0,
            fault: Fault::FullThrottle,
        },
    ),
    (
        "uav-1",
        FaultAt {
            at_s: 6.0,
            fault: Fault::Flip,
        },
    ),
];

fn pos(t: &Token, field: &str) -> Option<(f64, f64, f64)> {
    match t.payload().get(field)? {
        Value::Pos(p) => Some((p.e_m, p.n_m, p.u_m)),
        _ => None,
    }
}

fn text(t: &Token, field: &str) -> String {
    match t.payload().get(field) {
        Some(Value::Str(s)) => s.to_string(),
        _ => String::new(),
    }
}

fn number(t: &Token, field: &str) -> Option<f64> {
    match t.payload().get(field)? {
        Value::Float(f) => Some(*f),
        Value::Int(i) => Some(*i as f64),
        _ => None,
    }
}

fn event(base: Time, motors: usize, e: &Intervention) -> SafetyEvent {
    SafetyEvent {
        t: base.plus(tbcspn::Span(e.t_us as i64)),
        kind: "safety_intervention",
        vehicle: e.vehicle.to_string(),
        channel: format!("{:?}", e.channel),
        cause: e.cause.map(|c| format!("{c:?}")),
        action: format!("{:?}", e.action),
        released: e.released,
        frames: e.frames,
        before_us: e.before[..motors].to_vec(),
        after_us: e.after[..motors].to_vec(),
    }
}

/// A command as a vehicle received it, however it travelled (a token in-process, MAVLink or
/// ROS 2 on the wire).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Dispatched {
    pub vehicle: String,
    /// The command's label, as the net names it.
    pub label: String,
    /// Which executor carries it out (`quadrotor`, `ugv`), as the net declares.
    pub executor: String,
    pub command: String,
    pub at: Time,
    /// Goal in the local frame: east, north, up (m).
    pub goal: (f64, f64, f64),
    pub speed_mps: Option<f64>,
}

/// The commands among `tokens` (the labels `roles` declares commands) as their vehicles
/// receive them.
pub fn dispatched(roles: &netspec::Roles, tokens: &[&std::sync::Arc<Token>]) -> Vec<Dispatched> {
    tokens
        .iter()
        .filter_map(|c| {
            let decl = roles.command(c.label())?;
            let field = decl.goal.as_str();
            Some(Dispatched {
                vehicle: text(c, "vehicle"),
                label: c.label().to_string(),
                executor: decl.executor.clone(),
                command: text(c, "command"),
                at: c.t(),
                goal: pos(c, field)?,
                speed_mps: number(c, "speed_mps"),
            })
        })
        .collect()
}

/// Runs every command token (as the net declares them) on its vehicle.
pub fn execute(
    spec: &netspec::NetSpec,
    commands: &[&std::sync::Arc<Token>],
    faults: FaultPlan,
    seed: u64,
) -> (Vec<VehicleReport>, Vec<SafetyEvent>) {
    execute_dispatched(&dispatched(&spec.roles, commands), faults, seed)
}

/// Runs each received command on its vehicle, board in the loop.
/// One sample per `every` seconds at most, and the last one always.
fn thin(samples: &[actuation::Sample], every: f64) -> Vec<(f64, f64, f64)> {
    let mut out: Vec<(f64, f64, f64)> = Vec::new();
    for s in samples {
        if out.last().is_none_or(|l| s.t_s - l.0 >= every) {
            out.push((s.t_s, s.along_m, s.altitude_m));
        }
    }
    if let (Some(s), Some(l)) = (samples.last(), out.last()) {
        if s.t_s > l.0 {
            out.push((s.t_s, s.along_m, s.altitude_m));
        }
    }
    out
}

pub fn execute_dispatched(
    commands: &[Dispatched],
    faults: FaultPlan,
    seed: u64,
) -> (Vec<VehicleReport>, Vec<SafetyEvent>) {
    let classes: BTreeMap<String, Params> = match Params::parse(CLASSES) {
        Ok(c) => c,
        Err(_) => return (Vec::new(), Vec::new()),
    };
    let mut reports = Vec::new();
    let mut events = Vec::new();
    for (i, c) in commands.iter().enumerate() {
        let (kind, class) = match c.executor.as_str() {
            "quadrotor" => (Kind::Quadrotor, "quadrotor"),
            "ugv" => (Kind::Ugv, "ugv"),
            _ => continue,
        };
        let Some(p) = classes.get(class) else {
            continue;
        };
        let (e, n, u) = c.goal;
        let goal = Goal {
            distance_m: e.hypot(n),
            altitude_m: u,
            speed_mps: c.speed_mps.unwrap_or(2.0),
        };
        let plan: Vec<FaultAt> = faults
            .iter()
            .filter(|(v, _)| *v == c.vehicle)
            .map(|(_, f)| *f)
            .collect();
        let run = simulate(
            &c.vehicle,
            kind,
            p,
            goal,
            &plan,
            EXECUTION_S,
            seed.wrapping_add(i as u64),
        );
        events.extend(run.interventions.iter().map(|x| event(c.at, p.motors, x)));
        let covered = run.samples.last().map_or(0.0, |s| s.along_m);
        reports.push(VehicleReport {
            vehicle: c.vehicle.clone(),
            command: c.command.clone(),
            dispatched: c.at,
            outcome: match run.outcome {
                Outcome::Reached => "reached its goal",
                Outcome::UnderWay => "under way",
                Outcome::Landed => "landed by its board",
                Outcome::Cut => "motors cut by its board",
            }
            .to_string(),
            distance_m: goal.distance_m,
            covered_m: covered,
            max_tilt_deg: run.max_tilt_deg,
            interventions: run.interventions.len(),
            goal: c.goal,
            track: thin(&run.samples, 0.5),
        });
    }
    events.sort_by_key(|e| e.t);
    (reports, events)
}
