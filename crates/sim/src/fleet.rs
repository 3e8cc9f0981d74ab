//! Executors: kinematic UAV and UGV models that follow instructions, and the local safe
//! behaviour of a vehicle that loses its coordination link.
//!
//! A vehicle that hears nothing from the coordination node for `LINK_TIMEOUT_S` drops its
//! task, loiters where it is for `LOITER_S`, then returns to base. When the link comes back it
//! does not pick the old task up again: it only acts on instructions issued after it fell
//! back — new task tokens.
//!
//! An interceptor's terminal phase is governed here, on the vehicle, because it is the last
//! point where what is captured can differ from what was authorised: the seeker locks only a
//! drone consistent with the authorised track (inside a gate around its predicted position,
//! and alone there), and the capture is held while a cooperative Remote ID broadcaster is
//! close to the locked object; a hold that does not clear aborts the task. Every lock, hold
//! and abort is a [`Happening`], so the record says why a capture did or did not happen.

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
/// The lock gate around the authorised track's predicted position: this much, plus
/// `LOCK_GATE_GROWTH_MPS` for every second since the track was last measured (radar position
/// error plus a manoeuvring target's drift), at most the seeker's range.
pub const LOCK_GATE_M: f64 = 100.0;
const LOCK_GATE_GROWTH_MPS: f64 = 10.0;
/// A Remote ID broadcaster this close to the locked object holds the capture: the
/// interceptor's receiver cannot tell which of two sources this close is broadcasting, so
/// either could be the cooperative one.
pub const RID_GUARD_M: f64 = 150.0;
/// The interceptor's broadcast Remote ID receiver hears sources this far away.
pub const RID_RX_RANGE_M: f64 = 1000.0;
/// A hold that has not cleared after this long aborts the task.
pub const HOLD_ABORT_S: f64 = 20.0;
/// While held, the interceptor keeps this far from the locked object.
const HOLD_STANDOFF_M: f64 = 60.0;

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
    /// Give up the task with this token and return: a recall names the task it means, so a
    /// late one cannot cancel a newer task.
    Recall {
        task_token: u64,
    },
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
    /// Its safety board cut the motors (`cut`) or landed it: out of the fight for the run.
    Down {
        cut: bool,
    },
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
    /// The object the seeker has locked, if any (the simulator's id for it; the vehicle
    /// knows it only as the object its seeker follows).
    pub lock: Option<u32>,
    /// Why the capture is held (its kind and its words), and since when.
    pub hold: Option<(f64, &'static str, String)>,
}

/// A vehicle's report to the node, once a second.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    pub status: VehicleStatus,
    pub mode: &'static str,
    pub role: Option<Role>,
    pub mission_id: Option<String>,
    pub fallbacks: u32,
    /// The name of what it captured on its current or last task.
    pub captured: Option<(String, String)>,
    /// The target of a task it aborted in its terminal phase, and why. Like `captured`, it
    /// is repeated in every report until the next task: one lost report does not lose it.
    pub aborted: Option<(String, String)>,
    /// The token of the task it holds, if any: the node reconciles its books with it.
    pub task_token: Option<u64>,
}

/// Something a vehicle did that the record should show.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Happening {
    /// When it happened, in simulated time (s).
    pub t_s: f64,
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
    aborted: Option<(String, String)>,
    /// Its safety board holds the thrust at the freeze pulse this step: it does not move.
    pub frozen: bool,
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
            aborted: None,
            frozen: false,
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

    /// Whether the vehicle's motors run (its board in the loop is stepped only then).
    pub fn powered(&self) -> bool {
        !matches!(self.mode, Mode::Idle | Mode::Down { .. })
    }

    pub fn is_down(&self) -> bool {
        matches!(self.mode, Mode::Down { .. })
    }

    /// The safety board cut or landed the vehicle: whatever it was doing is over.
    pub fn board_took_over(&mut self, now: f64, cut: bool, cause: &str, out: &mut Vec<Happening>) {
        let (what, text) = if cut {
            (
                "board_cut",
                format!("safety board cut the motors ({cause}): vehicle down"),
            )
        } else {
            (
                "board_land",
                format!("safety board landed the vehicle ({cause}): out of action"),
            )
        };
        out.push(self.happening(now, what, text));
        self.task = None;
        self.mode = Mode::Down { cut };
    }

    pub fn receive(&mut self, now: f64, issued: f64, msg: &Msg, out: &mut Vec<Happening>) {
        if self.is_down() {
            return;
        }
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
                    lock: None,
                    hold: None,
                });
                self.mode = Mode::Tasked;
                self.fell_back_at = None;
                self.captured = None;
                self.aborted = None;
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
            Msg::Recall { task_token } => {
                let Some(current) = self.task.as_ref().map(|t| t.task_token) else {
                    return;
                };
                if current != *task_token {
                    out.push(self.happening(now, "ignored", format!("ignored a recall of task token {task_token}: its task is token {current}")));
                    return;
                }
                out.push(self.happening(
                    now,
                    "recalled",
                    format!("recalled to base (task token {task_token})"),
                ));
                self.mode = Mode::Return;
                self.task = None;
            }
        }
    }

    fn happening(&self, t: f64, what: &'static str, text: String) -> Happening {
        Happening {
            t_s: t,
            vehicle: self.id.clone(),
            what,
            text,
            mission: self.task.as_ref().map(|k| k.mission_id.clone()),
        }
    }

    fn fly(&mut self, to: Position, speed: f64, dt: f64) -> f64 {
        let d = self.pos.distance_m(&to);
        if self.frozen {
            return d;
        }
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
        if self.is_down() {
            return;
        }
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
        let flying = self.powered();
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
            let why = if self.battery < 0.15 {
                format!("battery {:.0}%", self.battery * 100.0)
            } else {
                format!("no end after {TASK_MAX_S} s")
            };
            out.push(self.happening(now, "abort", format!("task abandoned ({why})")));
            self.task = None;
            self.mode = Mode::Return;
        }
        let speed = self.speed_max();
        match self.mode.clone() {
            Mode::Idle | Mode::Down { .. } => {}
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
            Role::Intercept => self.terminal(now, dt, &task, cue_now, world, out),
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

    /// An interceptor's pursuit and terminal phase. The seeker sees every small UAV within
    /// its range (its classifier tells a drone from a bird, not a hostile drone from a
    /// civilian one); it locks one only if it is the only drone inside the gate around the
    /// authorised track's predicted position, keeps the lock only while the object stays in
    /// that gate, and captures only the locked object, only while it is still alone in the
    /// gate and no cooperative Remote ID broadcaster is within [`RID_GUARD_M`] of it. A hold
    /// clears only in that state — alone, locked, no broadcaster — so losing and retaking a
    /// lock does not restart its clock.
    /// Where to fly: lead pursuit of the locked object, or with no lock of the authorised
    /// track (its lead bounded to 30 s).
    fn lead(
        &self,
        locked: Option<(Position, (f64, f64))>,
        cue_now: Position,
        cue_vel: (f64, f64),
    ) -> Position {
        let (p, v, tgo) = match locked {
            Some((p, v)) => (p, v, p.distance_m(&self.pos) / self.speed_max()),
            None => (
                cue_now,
                cue_vel,
                (cue_now.distance_m(&self.pos) / self.speed_max()).min(30.0),
            ),
        };
        Position {
            e_m: p.e_m + v.0 * tgo,
            n_m: p.n_m + v.1 * tgo,
            u_m: p.u_m,
        }
    }

    fn terminal(
        &mut self,
        now: f64,
        dt: f64,
        task: &TaskState,
        cue_now: Position,
        world: &mut World,
        out: &mut Vec<Happening>,
    ) {
        let track_age = (now - task.cue_s).max(0.0);
        let gate = (LOCK_GATE_M + LOCK_GATE_GROWTH_MPS * track_age).min(SEEKER_RANGE_M);
        let drone = |k: Kind| matches!(k, Kind::Hostile | Kind::CivilianDrone);
        let in_gate: Vec<(u32, Position, (f64, f64))> = world
            .active()
            .filter(|o| drone(o.kind) && o.pos.distance_m(&self.pos) <= SEEKER_RANGE_M)
            .filter(|o| o.pos.distance_m(&cue_now) <= gate)
            .map(|o| (o.id, o.pos, o.vel))
            .collect();
        let mut lock = task
            .lock
            .and_then(|id| in_gate.iter().find(|o| o.0 == id).copied());
        if task.lock.is_some() && lock.is_none() {
            self.set_lock(None);
            out.push(self.happening(now, "lock_lost", format!("seeker lock dropped: the locked object left the {gate:.0} m gate of the authorised track")));
        }
        if lock.is_none() {
            if let [one] = in_gate.as_slice() {
                lock = Some(*one);
                self.set_lock(Some(one.0));
                let p = one.1;
                out.push(self.happening(now, "lock", format!("seeker locked the small UAV at ({:.0}, {:.0}, {:.0}), {:.0} m from the authorised track's predicted position (gate {gate:.0} m)", p.e_m, p.n_m, p.u_m, p.distance_m(&cue_now))));
            }
        }
        // Why the capture cannot happen now, if it cannot.
        let crowded = (in_gate.len() >= 2).then(|| {
            format!("{} small UAVs inside the {gate:.0} m gate of the authorised track: no capture until one remains", in_gate.len())
        });
        let cooperative = lock.and_then(|(_, p, _)| {
            world
                .active()
                .filter(|o| o.emissions.remote_id.is_some())
                .filter(|o| o.pos.distance_m(&self.pos) <= RID_RX_RANGE_M)
                .find(|o| o.pos.distance_m(&p) <= RID_GUARD_M)
                .and_then(|o| o.emissions.remote_id.as_ref())
                .map(|r| format!("a cooperative Remote ID broadcaster ({}) within {RID_GUARD_M} m of the locked object", r.uas_id))
        });
        let reason = crowded
            .map(|w| ("crowded", w))
            .or(cooperative.map(|w| ("cooperative", w)));
        match reason {
            Some((kind, why)) => self.hold(now, kind, why, out),
            None if lock.is_some() && self.held().is_some() => {
                out.push(self.happening(now, "capture_clear", "hold cleared: the locked object is alone in the gate and no Remote ID broadcaster is near it".into()));
                self.set_hold(None);
            }
            None => {}
        }
        let held = self.held().is_some();
        let aim = self.lead(lock.map(|(_, p, v)| (p, v)), cue_now, task.cue_vel);
        let aim = if held {
            self.offset_towards(&aim, HOLD_STANDOFF_M)
        } else {
            aim
        };
        self.fly(aim, self.speed_max(), dt);
        if held {
            self.abort_if_held_too_long(now, task, out);
            return;
        }
        // Only the locked object, only with the vehicle under its own control (a board
        // freeze holds it, and a held vehicle captures nothing).
        let Some((id, _, _)) = lock else {
            return;
        };
        if self.frozen
            || world
                .object_mut(id)
                .is_none_or(|o| o.pos.distance_m(&self.pos) > CAPTURE_RADIUS_M)
        {
            return;
        }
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

    fn set_lock(&mut self, lock: Option<u32>) {
        if let Some(t) = self.task.as_mut() {
            t.lock = lock;
        }
    }

    fn held(&self) -> Option<&(f64, &'static str, String)> {
        self.task.as_ref().and_then(|t| t.hold.as_ref())
    }

    fn set_hold(&mut self, hold: Option<(f64, &'static str, String)>) {
        if let Some(t) = self.task.as_mut() {
            t.hold = hold;
        }
    }

    /// Holds the capture for `why` (of `kind`); a new kind of reason is recorded, the same
    /// kind again is not (its figures change every step). The clock runs from the first hold.
    fn hold(&mut self, now: f64, kind: &'static str, why: String, out: &mut Vec<Happening>) {
        let since = match self.held() {
            Some((_, k, _)) if *k == kind => return,
            Some((since, _, _)) => *since,
            None => now,
        };
        out.push(self.happening(now, "capture_hold", format!("capture held: {why}")));
        self.set_hold(Some((since, kind, why)));
    }

    fn abort_if_held_too_long(&mut self, now: f64, task: &TaskState, out: &mut Vec<Happening>) {
        let Some((since, _, why)) = self.held().cloned() else {
            return;
        };
        if now - since < HOLD_ABORT_S {
            return;
        }
        let text = format!("capture aborted after {HOLD_ABORT_S} s held ({why}); returning");
        out.push(self.happening(now, "capture_abort", text));
        self.aborted = Some((task.target.clone(), format!("held {HOLD_ABORT_S} s: {why}")));
        self.task = None;
        self.mode = Mode::Return;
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

    pub fn report(&self) -> Report {
        // A vehicle flying home can be tasked again from where it is: waiting until it has
        // landed at base would waste the flight back out.
        let available = matches!(self.mode, Mode::Idle | Mode::Return) && self.link_up;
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
                Mode::Down { cut: true } => "cut",
                Mode::Down { cut: false } => "landed",
            },
            role: self.task.as_ref().map(|t| t.role),
            mission_id: self.task.as_ref().map(|t| t.mission_id.clone()),
            fallbacks: self.fallbacks,
            captured: self.captured.clone(),
            aborted: self.aborted.clone(),
            task_token: self.task.as_ref().map(|t| t.task_token),
        }
    }
}
