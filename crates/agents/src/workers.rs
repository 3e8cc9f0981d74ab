//! Worker agents: deterministic translation of missions into tasks and tasks into vehicle
//! instructions. Workers do no mission reasoning: the same mission and the same fleet status
//! always give the same assignment.

use serde::Serialize;
use std::sync::Arc;
use tbcspn::{Payload, Position, Span, Time, TokenDraft, TokenHead, Topic, Value};

pub const TASK_TOPIC: &str = "worker/task";

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum VehicleKind {
    Uav,
    Ugv,
}

/// A vehicle as the coordination node last heard of it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct VehicleStatus {
    pub id: String,
    pub kind: VehicleKind,
    pub pos: Position,
    /// State of charge in [0, 1].
    pub battery: f64,
    /// Free for a new task (not tasked, not in fallback, link up).
    pub available: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Close with the target and capture it.
    Intercept,
    /// Keep the target in the EO camera's view, above and behind the interceptor.
    EoShadow,
    /// Fly to a candidate and look at it: EO confirmation.
    Observe,
    /// Drive to the shoreline below the target: observation and recovery.
    ShorelineObserve,
}

impl Role {
    pub fn name(self) -> &'static str {
        match self {
            Role::Intercept => "intercept",
            Role::EoShadow => "eo_shadow",
            Role::Observe => "observe",
            Role::ShorelineObserve => "shoreline_observe",
        }
    }

    /// A role by its [`Role::name`].
    pub fn by_name(name: &str) -> Option<Role> {
        [
            Role::Intercept,
            Role::EoShadow,
            Role::Observe,
            Role::ShorelineObserve,
        ]
        .into_iter()
        .find(|r| r.name() == name)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Task {
    pub mission_id: String,
    pub vehicle: String,
    pub kind: VehicleKind,
    pub role: Role,
    pub target: String,
    pub target_pos: Position,
}

/// The cost of sending a vehicle: distance, inflated as the battery runs down, so that of
/// two vehicles at the same range the fuller one goes.
fn cost(v: &VehicleStatus, to: &Position) -> f64 {
    v.pos.distance_m(to) / v.battery.max(0.05)
}

fn ranked<'a>(
    fleet: &'a [VehicleStatus],
    kind: VehicleKind,
    to: &Position,
    battery_min: f64,
) -> Vec<&'a VehicleStatus> {
    let mut v: Vec<&VehicleStatus> = fleet
        .iter()
        .filter(|v| v.kind == kind && v.available && v.battery >= battery_min)
        .collect();
    v.sort_by(|a, b| {
        cost(a, to)
            .total_cmp(&cost(b, to))
            .then_with(|| a.id.cmp(&b.id))
    });
    v
}

/// An InterceptMission's tasks: the best UAV intercepts, the next best (if any) shadows it
/// with its camera, the best UGV drives to the shoreline below. Empty when no UAV is free.
pub fn assign_mission(
    mission_id: &str,
    target: &str,
    target_pos: Position,
    fleet: &[VehicleStatus],
    battery_min: f64,
) -> Vec<Task> {
    let uavs = ranked(fleet, VehicleKind::Uav, &target_pos, battery_min);
    let Some(first) = uavs.first() else {
        return Vec::new();
    };
    let task = |v: &VehicleStatus, role| Task {
        mission_id: mission_id.to_string(),
        vehicle: v.id.clone(),
        kind: v.kind,
        role,
        target: target.to_string(),
        target_pos,
    };
    let mut out = vec![task(first, Role::Intercept)];
    if let Some(second) = uavs.get(1) {
        out.push(task(second, Role::EoShadow));
    }
    let shore = Position {
        e_m: target_pos.e_m,
        n_m: 0.0,
        u_m: 0.0,
    };
    if let Some(ugv) = ranked(fleet, VehicleKind::Ugv, &shore, battery_min).first() {
        out.push(task(ugv, Role::ShorelineObserve));
    }
    out
}

/// An EO observation task for a CandidateTarget: the best free UAV goes to look.
pub fn assign_observe(
    task_id: &str,
    target: &str,
    target_pos: Position,
    fleet: &[VehicleStatus],
    battery_min: f64,
) -> Option<Task> {
    ranked(fleet, VehicleKind::Uav, &target_pos, battery_min)
        .first()
        .map(|v| Task {
            mission_id: task_id.to_string(),
            vehicle: v.id.clone(),
            kind: v.kind,
            role: Role::Observe,
            target: target.to_string(),
            target_pos,
        })
}

impl Task {
    /// A UAVTask or UGVTask token read back as the task it carries: the inverse of
    /// [`task_token`], and what a net's dispatch transition writes (`mission_id`, `vehicle`,
    /// `role`, `target_pos`, and `target` where the net names it; else the mission stands for
    /// its target). `None` for any other token or one missing a field.
    pub fn from_token(t: &tbcspn::Token) -> Option<Task> {
        let kind = match t.label() {
            "UAVTask" => VehicleKind::Uav,
            "UGVTask" => VehicleKind::Ugv,
            _ => return None,
        };
        let s = |k: &str| match t.payload().get(k) {
            Some(Value::Str(s)) => Some(s.to_string()),
            _ => None,
        };
        let Some(Value::Pos(target_pos)) = t.payload().get("target_pos") else {
            return None;
        };
        let mission_id = s("mission_id")?;
        Some(Task {
            target: s("target").unwrap_or_else(|| mission_id.clone()),
            mission_id,
            vehicle: s("vehicle")?,
            kind,
            role: Role::by_name(&s("role")?)?,
            target_pos: *target_pos,
        })
    }
}

/// What an executor is told to do.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "instruction")]
pub enum Instruction {
    /// Pursue the target with lead, at `speed_mps`; track updates follow.
    Intercept {
        target: String,
        at: Position,
        speed_mps: f64,
    },
    /// Hold `offset_m` above and `standoff_m` short of the target, camera on it.
    Shadow {
        target: String,
        at: Position,
        standoff_m: f64,
        offset_m: f64,
    },
    /// Fly to `standoff_m` of a point and look.
    Observe {
        target: String,
        at: Position,
        standoff_m: f64,
    },
    /// Drive to a goal.
    Navigate { goal: Position },
    /// A newer position of the target of the current task.
    TrackUpdate { target: String, at: Position },
    /// Go home.
    ReturnToBase,
}

/// The deterministic translation of a task into its first instruction.
pub fn instruct(task: &Task) -> Instruction {
    let p = task.target_pos;
    match task.role {
        Role::Intercept => Instruction::Intercept {
            target: task.target.clone(),
            at: p,
            speed_mps: 25.0,
        },
        Role::EoShadow => Instruction::Shadow {
            target: task.target.clone(),
            at: p,
            standoff_m: 150.0,
            offset_m: 40.0,
        },
        Role::Observe => Instruction::Observe {
            target: task.target.clone(),
            at: p,
            standoff_m: 300.0,
        },
        Role::ShorelineObserve => Instruction::Navigate {
            goal: Position {
                e_m: p.e_m,
                n_m: -20.0,
                u_m: 0.0,
            },
        },
    }
}

/// A task as a token for the record (UAVTask or UGVTask on `worker/task`).
pub fn task_token(task: &Task, mission_token: u64, now: Time, ttl_s: f64) -> TokenDraft {
    let label = match task.kind {
        VehicleKind::Uav => "UAVTask",
        VehicleKind::Ugv => "UGVTask",
    };
    let fields: Vec<(Arc<str>, Value)> = vec![
        ("mission_id", Value::str(&task.mission_id)),
        ("mission_token", Value::Int(mission_token as i64)),
        ("vehicle", Value::str(&task.vehicle)),
        ("role", Value::str(task.role.name())),
        ("target", Value::str(&task.target)),
        ("target_pos", Value::Pos(task.target_pos)),
    ]
    .into_iter()
    .map(|(k, v)| (Arc::from(k), v))
    .collect();
    TokenDraft {
        head: TokenHead::new(label, vec![Topic::new(TASK_TOPIC)], "worker/dispatch"),
        confidence: 1.0,
        t: now,
        ttl: Span::from_secs_f64(ttl_s).unwrap_or(Span(0)),
        payload: Payload::new(fields),
    }
}
