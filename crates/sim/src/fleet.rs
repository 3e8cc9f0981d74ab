//! Executors: kinematic UAV and UGV models that follow instructions, and the local safe
//! behaviour of a vehicle that loses its coordination link.
//!
//! A vehicle that hears nothing from the coordination node for `LINK_TIMEOUT_S` drops its
//! task, loiters where it is for `LOITER_S`, then returns to base. When the link comes back it
//! does not pick the old task up again: it only acts on instructions issued after it fell
//! back — new task tokens.

use crate::condition::VehicleSpec;
use crate::world::{Fate, Kind, World};
use agents::workers::{Instruction, Role, VehicleKind, VehicleStatus};
use serde::Serialize;
use tbcspn::Position;

pub const LINK_TIMEOUT_S: f64 = 3.0;
pub const LOITER_S: f64 = 30.0;
pub const CAPTURE_RADIUS_M: f64 = 10.0;
const SEEKER_RANGE_M: f64 = 300.0;
const TASK_MAX_S: f64 = 400.0;

/// A message from the coordination node to a vehicle.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum Msg {
    Heartbeat,
    Instruct {
        task_token: u64,
        mission_id: String,
        role: Role,
        instruction: Instruction,
    },
    Track {
        target: String,
        at: Position,
        measured_s: f64,
    },
    Recall,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    Idle,
    Tasked,
    /// Link lost: hold position until `until`.
    Loiter {
        until: f64,
    },
    Return,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TaskState {
    pub task_token: u64,
    pub mission_id: String,
    pub role: Role,
    pub target: String,
    pub cue: Position,
    pub cue_vel: (f64, f64),
    pub cue_s: f64,
    pub goal: Option<Position>,
    pub started_s: f64,
}

/// A vehicle's report to the node, once a second.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    pub status: VehicleStatus,
    pub mode: &'static str,
    pub role: Option<Role>,
    pub mission_id: Option<String>,
    pub fallbacks: u32,
    /// The name of what it captured on its current or last task, once.
    pub captured: Option<(String, String)>,
}

/// Something a vehicle did that the record should show.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Happening {
    pub t: f64,
    pub vehicle: String,
    pub what: &'static str,
    pub text: String,
    /// The mission the vehicle was on.
    pub mission: Option<String>,
}

#[derive(Clone, Debug, Serialize)]
pub struct Vehicle {
    pub id: String,
    pub kind: VehicleKind,
    pub base: Position,
    pub pos: Position,
    pub battery: f64,
    pub mode: Mode,
    pub task: Option<TaskState>,
    pub nav_error: (f64, f64),
    last_heard: f64,
    link_up: bool,
    fell_back_at: Option<f64>,
    pub fallbacks: u32,
    captured: Option<(String, String)>,
}

impl Vehicle {
    pub fn new(spec: &VehicleSpec) -> Vehicle {
        Vehicle {
            id: spec.id.clone(),
            kind: spec.kind,
            base: spec.base,
            pos: spec.base,
            battery: 1.0,
            mode: Mode::Idle,
            task: None,
            nav_error: (0.0, 0.0),
            last_heard: 0.0,
            link_up: true,
            fell_back_at: None,
            fallbacks: 0,
            captured: None,
        }
    }

    fn speed_max(&self) -> f64 {
        match self.kind {
            VehicleKind::Uav => 25.0,
            VehicleKind::Ugv => 8.0,
        }
    }

    /// Where the camera is pointed, when it is on.
    pub fn camera_cue(&self) -> Option<Position> {
        match (&self.mode, &self.task, self.kind) {
            (Mode::Tasked, Some(t), VehicleKind::Uav) => Some(t.cue),
            _ => None,
        }
    }

    pub fn receive(&mut self, now: f64, issued: f64, msg: &Msg, out: &mut Vec<Happening>) {
        self.last_heard = now;
        if !self.link_up {
            self.link_up = true;
            out.push(self.happening(now, "link_restored", "coordination link restored; holding the safe behaviour until a new task arrives".into()));
        }
        match msg {
            Msg::Heartbeat => {}
            Msg::Instruct {
                task_token,
                mission_id,
                role,
                instruction,
            } => {
                if self.fell_back_at.is_some_and(|f| issued < f) {
                    out.push(self.happening(now, "ignored", format!("ignored an instruction issued before the fallback (task token {task_token})")));
                    return;
                }
                let (cue, goal) = match instruction {
                    Instruction::Intercept { at, .. }
                    | Instruction::Shadow { at, .. }
                    | Instruction::Observe { at, .. } => (*at, None),
                    Instruction::Navigate { goal } => (*goal, Some(*goal)),
                    _ => return,
                };
                let target = match instruction {
                    Instruction::Intercept { target, .. }
                    | Instruction::Shadow { target, .. }
                    | Instruction::Observe { target, .. } => target.clone(),
                    _ => String::new(),
                };
                self.task = Some(TaskState {
                    task_token: *task_token,
                    mission_id: mission_id.clone(),
                    role: *role,
                    target,
                    cue,
                    cue_vel: (0.0, 0.0),
                    cue_s: issued,
                    goal,
                    started_s: now,
                });
                self.mode = Mode::Tasked;
                self.fell_back_at = None;
                self.captured = None;
                out.push(self.happening(
                    now,
                    "task",
                    format!(
                        "{} for {} (task token {task_token})",
                        role.name(),
                        mission_id
                    ),
                ));
            }
            Msg::Track {
                target,
                at,
                measured_s,
            } => {
                if let Some(t) = self.task.as_mut().filter(|t| &t.target == target) {
                    let dt = measured_s - t.cue_s;
                    if dt > 0.5 {
                        let v = ((at.e_m - t.cue.e_m) / dt, (at.n_m - t.cue.n_m) / dt);
                        // Smooth: radar positions are noisy, and the lead is what matters.
                        t.cue_vel = (0.5 * t.cue_vel.0 + 0.5 * v.0, 0.5 * t.cue_vel.1 + 0.5 * v.1);
                    }
                    t.cue = *at;
                    t.cue_s = *measured_s;
                }
            }
            Msg::Recall => {
                if self.mode == Mode::Tasked {
                    self.mode = Mode::Return;
                    self.task = None;
                    out.push(self.happening(now, "recalled", "recalled to base".into()));
                }
            }
        }
    }

    fn happening(&self, t: f64, what: &'static str, text: String) -> Happening {
        Happening {
            t,
            vehicle: self.id.clone(),
            what,
            text,
            mission: self.task.as_ref().map(|k| k.mission_id.clone()),
        }
    }

    fn fly(&mut self, to: Position, speed: f64, dt: f64) -> f64 {
        let d = self.pos.distance_m(&to);
        let step = (speed * dt).min(d);
        if d > 1e-9 {
            let k = step / d;
            self.pos.e_m += (to.e_m - self.pos.e_m) * k;
            self.pos.n_m += (to.n_m - self.pos.n_m) * k;
            self.pos.u_m += (to.u_m - self.pos.u_m) * k;
        }
        if self.kind == VehicleKind::Ugv {
            self.pos.n_m = self.pos.n_m.min(-5.0);
            self.pos.u_m = 0.0;
        }
        d - step
    }

    pub fn step(&mut self, now: f64, dt: f64, world: &mut World, out: &mut Vec<Happening>) {
        if self.link_up && now - self.last_heard > LINK_TIMEOUT_S {
            self.link_up = false;
            if matches!(self.mode, Mode::Tasked) {
                self.fallbacks += 1;
                self.fell_back_at = Some(now);
                self.task = None;
                self.mode = Mode::Loiter {
                    until: now + LOITER_S,
                };
                out.push(self.happening(now, "fallback", format!("coordination link lost for {LINK_TIMEOUT_S} s: task dropped, loitering {LOITER_S} s, then returning")));
            }
        }
        let flying = !matches!(self.mode, Mode::Idle);
        let drain = match self.kind {
            VehicleKind::Uav => 1.0 / 1500.0,
            VehicleKind::Ugv => 1.0 / 7200.0,
        };
        self.battery = if flying {
            (self.battery - drain * dt).max(0.0)
        } else {
            (self.battery + dt / 600.0).min(1.0)
        };
        if self.mode == Mode::Tasked
            && (self.battery < 0.15
                || self
                    .task
                    .as_ref()
                    .is_some_and(|t| now - t.started_s > TASK_MAX_S))
        {
            out.push(self.happening(
                now,
                "abort",
                format!("task abandoned (battery {:.0}%)", self.battery * 100.0),
            ));
            self.task = None;
            self.mode = Mode::Return;
        }
        let speed = self.speed_max();
        match self.mode.clone() {
            Mode::Idle => {}
            Mode::Loiter { until } => {
                if now >= until {
                    self.mode = Mode::Return;
                    out.push(self.happening(
                        now,
                        "return",
                        "loiter over, returning to base".into(),
                    ));
                }
            }
            Mode::Return => {
                let home = Position {
                    u_m: if self.kind == VehicleKind::Uav {
                        60.0
                    } else {
                        0.0
                    },
                    ..self.base
                };
                if self.fly(home, speed, dt) < 20.0 {
                    self.pos = self.base;
                    self.mode = Mode::Idle;
                }
            }
            Mode::Tasked => self.follow(now, dt, world, out),
        }
    }

    fn follow(&mut self, now: f64, dt: f64, world: &mut World, out: &mut Vec<Happening>) {
        let Some(task) = self.task.clone() else {
            self.mode = Mode::Return;
            return;
        };
        let age = (now - task.cue_s).clamp(0.0, 30.0);
        let cue_now = Position {
            e_m: task.cue.e_m + task.cue_vel.0 * age,
            n_m: task.cue.n_m + task.cue_vel.1 * age,
            u_m: task.cue.u_m,
        };
        match task.role {
            Role::Intercept => {
                // Terminal guidance by the vehicle's own seeker: the nearest small UAV near
                // the predicted target position, once it is within seeker range. At that
                // range its classifier tells a drone from a bird, but not a hostile drone
                // from a civilian one.
                let drone = |k: Kind| matches!(k, Kind::Hostile | Kind::CivilianDrone);
                let locked = world
                    .active()
                    .filter(|o| drone(o.kind))
                    .filter(|o| o.pos.distance_m(&self.pos) <= SEEKER_RANGE_M)
                    .filter(|o| o.pos.distance_m(&cue_now) <= SEEKER_RANGE_M)
                    .min_by(|a, b| {
                        a.pos
                            .distance_m(&self.pos)
                            .total_cmp(&b.pos.distance_m(&self.pos))
                    })
                    .map(|o| (o.id, o.pos, o.vel));
                let aim = match locked {
                    Some((_, p, v)) => {
                        let tgo = p.distance_m(&self.pos) / self.speed_max();
                        Position {
                            e_m: p.e_m + v.0 * tgo,
                            n_m: p.n_m + v.1 * tgo,
                            u_m: p.u_m,
                        }
                    }
                    None => {
                        let tgo = (cue_now.distance_m(&self.pos) / self.speed_max()).min(30.0);
                        Position {
                            e_m: cue_now.e_m + task.cue_vel.0 * tgo,
                            n_m: cue_now.n_m + task.cue_vel.1 * tgo,
                            u_m: cue_now.u_m,
                        }
                    }
                };
                self.fly(aim, self.speed_max(), dt);
                let hit = world
                    .active()
                    .filter(|o| drone(o.kind))
                    .find(|o| o.pos.distance_m(&self.pos) <= CAPTURE_RADIUS_M)
                    .map(|o| o.id);
                if let Some(id) = hit {
                    if let Some(o) = world.object_mut(id) {
                        o.fate = Fate::Intercepted { t: now };
                        let what = match o.kind {
                            Kind::Hostile => "a hostile UAV",
                            Kind::CivilianDrone => "a CIVILIAN drone",
                            _ => "a non-drone object",
                        };
                        let name = o.name.clone();
                        self.captured = Some((task.target.clone(), name.clone()));
                        out.push(self.happening(
                            now,
                            "capture",
                            format!("captured {what} ({name}) on {}", task.mission_id),
                        ));
                    }
                    self.task = None;
                    self.mode = Mode::Return;
                }
            }
            Role::EoShadow => {
                let back = self.offset_towards(&cue_now, 150.0);
                self.fly(
                    Position {
                        u_m: cue_now.u_m + 40.0,
                        ..back
                    },
                    20.0,
                    dt,
                );
            }
            Role::Observe => {
                let stand = self.offset_towards(&cue_now, 300.0);
                self.fly(
                    Position {
                        u_m: cue_now.u_m.max(40.0),
                        ..stand
                    },
                    20.0,
                    dt,
                );
            }
            Role::ShorelineObserve => {
                let goal = task.goal.unwrap_or(task.cue);
                self.fly(goal, self.speed_max(), dt);
            }
        }
    }

    /// The point `d` metres from `p` towards this vehicle.
    fn offset_towards(&self, p: &Position, d: f64) -> Position {
        let (de, dn) = (self.pos.e_m - p.e_m, self.pos.n_m - p.n_m);
        let r = de.hypot(dn);
        if r <= d {
            return self.pos;
        }
        Position {
            e_m: p.e_m + de / r * d,
            n_m: p.n_m + dn / r * d,
            u_m: p.u_m,
        }
    }

    pub fn report(&mut self) -> Report {
        let available = self.mode == Mode::Idle && self.link_up;
        Report {
            status: VehicleStatus {
                id: self.id.clone(),
                kind: self.kind,
                pos: Position {
                    e_m: self.pos.e_m + self.nav_error.0,
                    n_m: self.pos.n_m + self.nav_error.1,
                    u_m: self.pos.u_m,
                },
                battery: self.battery,
                available,
            },
            mode: match self.mode {
                Mode::Idle => "idle",
                Mode::Tasked => "tasked",
                Mode::Loiter { .. } => "fallback_loiter",
                Mode::Return => "return",
            },
            role: self.task.as_ref().map(|t| t.role),
            mission_id: self.task.as_ref().map(|t| t.mission_id.clone()),
            fallbacks: self.fallbacks,
            captured: self.captured.take(),
        }
    }
}
