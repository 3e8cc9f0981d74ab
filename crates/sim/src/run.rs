//! One simulated run: the world, its sensors, the consultants, the engine, the supervisor, the
//! workers and the executors, coupled through lossy links in simulated time.
//!
//! The loop steps the world every 100 ms. Sensor reports travel to the coordination node over
//! the sensor link and reach the consultants at their arrival time; the consultants' tokens
//! are published into the engine; the node's workers and supervisor react to what the net
//! produces; instructions and heartbeats travel to the vehicles over the vehicle link, and
//! vehicle status comes back the same way.

use crate::condition::{Condition, SensorName};
use crate::fleet::{self, Happening, Msg, Vehicle};
use crate::rng::Rng;
use crate::sensors::{self, Buoys, Radar, Report, RfReceiver, EO_PERIOD_S, UAV_RID_PERIOD_S};
use crate::world::{Fate, Object, World};
use agents::consultants::Panel;
use agents::obs::{ObsId, Observation, Reading};
use agents::policy::Policy;
use agents::supervisor::{Operator, Refusal, Resources, Supervisor, ThreatRequest, Verdict};
use agents::workers::{
    assign_mission, assign_observe, instruct, task_token, Instruction, Role, VehicleKind,
    VehicleStatus,
};
use netspec::{parse_net, NetFileError, NetSpec};
use scenario::{AgentEvent, RunOutput};
use serde::Serialize;
use std::cmp::Reverse;
use std::collections::{BTreeMap, BTreeSet, BinaryHeap};
use std::fmt;
use std::sync::OnceLock;
use tbcspn::{Config, Engine, EventBody, Position, Record, Time, TokenDraft, TokenId, Value};

pub const SWARM_NET: &str = include_str!("../../../nets/swarm.toml");
pub const SINGLE_SENSOR_NET: &str = include_str!("../../../nets/single-sensor.toml");
pub const COASTAL_POLICY: &str = include_str!("../../../policies/coastal.toml");

/// An observer whose track has not been reported for this long is released.
pub const TRACK_SILENT_S: f64 = 12.0;
/// An observer that has had its target in camera range this long without a confirmation is
/// released.
pub const OBSERVE_DWELL_S: f64 = 20.0;

/// The simulation step.
pub const DT_S: f64 = 0.1;

/// Where a task points when the node never saw its track: the worker re-cues on the next
/// track update.
const ORIGIN: Position = Position {
    e_m: 0.0,
    n_m: 0.0,
    u_m: 0.0,
};

/// How long after sending a task the node waits before it believes a status report that
/// says the vehicle does not hold it (link latency plus a report period, with margin).
pub const RECONCILE_S: f64 = 3.0;

/// How the coordination node fuses evidence. All three run through the same simulator,
/// consultants, supervisor, workers and executors; only the net differs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    /// TB-CSPN: `nets/swarm.toml`, with its synchronisation windows.
    TbCspn,
    /// Baseline (a): the same net with every window removed (windowed inhibitors become
    /// `any`): whatever live evidence there is gets fused.
    Opportunistic,
    /// Baseline (b): `nets/single-sensor.toml`, a radar PossibleUAV alone is a threat.
    SingleSensor,
}

impl Strategy {
    pub const ALL: [Strategy; 3] = [
        Strategy::TbCspn,
        Strategy::Opportunistic,
        Strategy::SingleSensor,
    ];
    /// What the strategy is, for the report.
    pub fn about(self) -> &'static str {
        match self {
            Strategy::TbCspn => "TB-CSPN: nets/swarm.toml — radar PossibleUAV fused with an RF drone link or an acoustic propeller signature inside 15 s windows (unless a civilian Remote ID within 300 m falls in the window) into a CandidateTarget, an EO look, two EO confirmations within 3 s into a PersistentAerialObject, a ConfirmedThreat from it within 15 s and 300 m of a track closing on the asset with no civilian Remote ID near it in the window, and an InterceptMission only with a signed approval of that threat",
            Strategy::Opportunistic => "Opportunistic: the same net with every window removed (windowed inhibitors become `any`): whatever live evidence there is gets fused, however far apart in time",
            Strategy::SingleSensor => "Single-sensor: nets/single-sensor.toml — a radar PossibleUAV alone is a threat (no RF, acoustic or EO corroboration; the same supervisor, signed approval, workers and executors)",
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Strategy::TbCspn => "tb-cspn",
            Strategy::Opportunistic => "opportunistic",
            Strategy::SingleSensor => "single-sensor",
        }
    }
    /// The compiled net of this strategy (compiled once per process).
    pub fn spec(self) -> Result<&'static NetSpec, NetFileError> {
        static NETS: OnceLock<[Result<NetSpec, NetFileError>; 3]> = OnceLock::new();
        let nets = NETS.get_or_init(|| {
            let swarm = parse_net("nets/swarm.toml", SWARM_NET);
            let opportunistic = swarm.clone().map(|s| s.without_windows());
            [
                swarm,
                opportunistic,
                parse_net("nets/single-sensor.toml", SINGLE_SENSOR_NET),
            ]
        });
        let i = Strategy::ALL.iter().position(|s| *s == self).unwrap_or(0);
        nets[i].as_ref().map_err(|e| e.clone())
    }
}

/// The coastal policy shipped with the simulator.
pub fn coastal_policy() -> Result<Policy, agents::policy::PolicyError> {
    Policy::parse("policies/coastal.toml", COASTAL_POLICY)
}

#[derive(Debug)]
pub enum SimError {
    Net(NetFileError),
    /// The shipped vehicle classes (`vehicles/classes.toml`) do not parse.
    Classes(String),
    Engine(tbcspn::Error),
}

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SimError::Net(e) => write!(f, "{e}"),
            SimError::Classes(e) => write!(f, "vehicles/classes.toml: {e}"),
            SimError::Engine(e) => write!(f, "engine: {e}"),
        }
    }
}

impl std::error::Error for SimError {}

impl From<tbcspn::Error> for SimError {
    fn from(e: tbcspn::Error) -> Self {
        SimError::Engine(e)
    }
}

/// One observation as the scorer sees it: with its hidden cause.
#[derive(Clone, Debug, Serialize)]
pub struct ObsLog {
    pub id: ObsId,
    /// When the sensor observed, in true simulated time (s).
    #[serde(rename = "t")]
    pub t_s: f64,
    /// When the report reached the node (s).
    #[serde(rename = "arrived")]
    pub arrived_s: f64,
    pub modality: &'static str,
    pub truth: Option<u32>,
    /// The sensor's stamp: `t_s` plus its clock's error (s).
    #[serde(rename = "stamped")]
    pub stamped_s: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct MissionLog {
    pub mission_id: String,
    pub token: TokenId,
    pub target: String,
    /// When the mission formed (s).
    #[serde(rename = "formed")]
    pub formed_s: f64,
    pub vehicles: Vec<(String, Role)>,
    /// When it ended (s), and how.
    pub ended: Option<(f64, String)>,
}

/// Everything one run produced.
#[derive(Debug)]
pub struct SimRun {
    pub condition: String,
    pub strategy: Strategy,
    pub seed: u64,
    pub output: RunOutput,
    pub observations: Vec<ObsLog>,
    pub objects: Vec<Object>,
    pub missions: Vec<MissionLog>,
    pub fallbacks: u32,
    /// The keys the run's supervisor signed with (a recorded run's store keeps them, so its
    /// replay checks every authorisation again).
    pub registry: authority::Registry,
}

#[derive(Clone, Debug)]
pub struct Options {
    pub strategy: Strategy,
    pub seed: u64,
    pub policy: Policy,
    /// Record `not_fired` events (the timeline wants them; Monte Carlo does not need them).
    pub record_not_fired: bool,
    /// The node's stated bound on its sensors' clock errors (s): its windows are narrowed by
    /// twice this (the conservative rule of `crates/mesh/src/skew.rs`); zero for none.
    pub skew_bound_s: f64,
}

/// A time-ordered queue: items come out in arrival order, ties in push order.
struct Queue<T> {
    heap: BinaryHeap<Reverse<(i64, u64)>>,
    items: BTreeMap<u64, T>,
    seq: u64,
}

impl<T> Queue<T> {
    fn new() -> Queue<T> {
        Queue {
            heap: BinaryHeap::new(),
            items: BTreeMap::new(),
            seq: 0,
        }
    }
    fn push(&mut self, at: f64, item: T) {
        self.seq += 1;
        self.heap.push(Reverse(((at * 1e6) as i64, self.seq)));
        self.items.insert(self.seq, item);
    }
    fn pop_due(&mut self, now: f64) -> Option<T> {
        let &Reverse((at, seq)) = self.heap.peek()?;
        if at > (now * 1e6) as i64 {
            return None;
        }
        self.heap.pop();
        self.items.remove(&seq)
    }
}

enum ToNode {
    Obs(Report),
    Status(fleet::Report),
}

#[derive(Clone, Debug)]
enum Booking {
    /// `looked_s`: seconds the observer has had the target within camera range.
    Observe {
        target: String,
        released: bool,
        looked_s: f64,
        fallbacks_seen: u32,
    },
    Mission {
        mission_id: String,
        fallbacks_seen: u32,
        role: Role,
    },
}

#[derive(Clone, Debug)]
struct ObserveRequest {
    target: String,
    pos: Position,
    token: TokenId,
    expires: f64,
    assigned: Option<String>,
}

#[derive(Clone, Debug)]
struct Pending {
    req: ThreatRequest,
    next_s: f64,
    /// The denials issued for this threat: one already issued is not issued again (a
    /// review that alternates between two reasons records each once).
    said: BTreeSet<String>,
    /// The contest a denial stands on, if it was denied for a contested identity.
    held: Option<Contest>,
}

/// What contests a threat's identity, and the broadcasts (Remote ID serials) behind it.
///
/// A contest is lifted only by evidence: every broadcaster behind it heard again after
/// `since`, and none of them contesting the track where it now is. A broadcaster that fell
/// silent keeps the contest standing — silence is not a clearance (a jammed receiver, a
/// civilian that switched its transmitter off, the threat itself having gone quiet).
#[derive(Clone, Debug)]
struct Contest {
    reason: String,
    by: BTreeSet<String>,
    since: f64,
    /// Held because the broadcast's claims moved with the target: lifted only when its
    /// bearing has left the target's, not merely when it is heard again (its claims were
    /// never near the target to begin with).
    moves_with: bool,
}

/// A Remote ID's claims "move with" a target when, over at least `MOVES_WITH_SPAN_S` of its
/// last `MOVES_WITH_LOOKBACK_S` of claims, their velocity is within `MOVES_WITH_MPS` of the
/// target's (the claims' 5 m GNSS noise gives about 1 m/s over 8 s), and the target itself
/// moves at `MOVES_WITH_MIN_MPS` or more (a hovering pair is no evidence).
const MOVES_WITH_SPAN_S: f64 = 6.0;
const MOVES_WITH_LOOKBACK_S: f64 = 12.0;
/// The broadcast's measured bearing must pass this close to the target: the RF consultant's
/// own tolerance for a claim (12°) plus the direction finder's noise; the motion is the
/// strong evidence, the bearing only ties the broadcast to the target's direction.
const MOVES_WITH_BEARING_DEG: f64 = 15.0;
const MOVES_WITH_MPS: f64 = 2.0;
const MOVES_WITH_MIN_MPS: f64 = 3.0;

/// How far (degrees) a bearing `b` measured at `site` passes from `pos`.
fn off_bearing_deg(site: &Position, b: f64, pos: &Position) -> f64 {
    let d = (crate::sensors::bearing(site, pos) - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

/// The coordination node's books: what it last heard of each vehicle, who is booked for
/// what, and the tracks it is following.
struct Node {
    view: BTreeMap<String, (fleet::Report, f64)>,
    booked: BTreeMap<String, Booking>,
    observes: Vec<ObserveRequest>,
    missions: Vec<MissionLog>,
    undispatched: Vec<(String, TokenId, String, Position)>,
    pending: Vec<Pending>,
    track_seen: BTreeMap<String, (f64, Position)>,
    /// Each track's last reported velocity (east, north; m/s), from its radar reports.
    track_velocity: BTreeMap<String, (f64, f64)>,
    battery_min: f64,
    /// The last task each vehicle was sent: its token and when.
    tasks: BTreeMap<String, (u64, f64)>,
}

impl Node {
    /// The fleet as the workers may assign it. Observers released by a confirmed threat
    /// count as free for missions: they are already on the spot. With `preempt`, a UAV
    /// shadowing another mission counts as free too: a shadow's camera is the least of the
    /// roles, and a target that nobody looks at or intercepts is worse than one intercepted
    /// unwatched.
    fn fleet(&self, t: f64, for_mission: bool, preempt: bool) -> Vec<VehicleStatus> {
        self.view
            .iter()
            .map(|(id, (rep, heard))| {
                let fresh = t - heard <= 5.0;
                let free = match self.booked.get(id) {
                    None => rep.status.available,
                    Some(Booking::Observe { released, .. }) => for_mission && *released,
                    Some(Booking::Mission { role, .. }) => preempt && *role == Role::EoShadow,
                };
                VehicleStatus {
                    available: fresh && free,
                    ..rep.status.clone()
                }
            })
            .collect()
    }
    /// Where the node last saw `track`, or `or` if it never did.
    fn last_seen(&self, track: &str, or: Position) -> Position {
        self.track_seen.get(track).map_or(or, |s| s.1)
    }

    /// The look at `target` that `vehicle` was assigned goes back to the observe worker.
    fn unassign_look(&mut self, vehicle: &str, target: &str) {
        for o in self.observes.iter_mut() {
            if o.target == target && o.assigned.as_deref() == Some(vehicle) {
                o.assigned = None;
            }
        }
    }

    /// Whether `vehicle` is booked as another mission's shadow.
    fn shadowing(&self, vehicle: &str) -> Option<String> {
        match self.booked.get(vehicle) {
            Some(Booking::Mission {
                mission_id,
                role: Role::EoShadow,
                ..
            }) => Some(mission_id.clone()),
            _ => None,
        }
    }
    fn missions_active(&self) -> u32 {
        self.missions.iter().filter(|m| m.ended.is_none()).count() as u32
    }
}

fn payload_str(tok: &tbcspn::Token, k: &str) -> String {
    match tok.payload().get(k) {
        Some(Value::Str(s)) => s.to_string(),
        _ => String::new(),
    }
}

fn payload_pos(tok: &tbcspn::Token, k: &str) -> Position {
    match tok.payload().get(k) {
        Some(Value::Pos(p)) => *p,
        _ => ORIGIN,
    }
}

fn modality(r: &Reading) -> &'static str {
    match r {
        Reading::Radar(_) => "radar",
        Reading::Rf(_) => "rf",
        Reading::Acoustic(_) => "acoustic",
        Reading::Eo(_) => "eo",
    }
}

fn at(t: f64) -> Time {
    Time::from_secs_f64(t).unwrap_or(Time::ZERO)
}

struct Sim<'o, 'w> {
    engine: Engine,
    record: Record,
    agents: Vec<AgentEvent>,
    node: Node,
    vehicles: Vec<Vehicle>,
    /// Each vehicle's executor with its safety board in the loop, in `vehicles` order.
    executors: Vec<actuation::Executor>,
    to_vehicle: Queue<(usize, f64, Msg)>,
    auths: Queue<TokenDraft>,
    supervisor: Supervisor,
    calls: Vec<netspec::Call>,
    operator: Option<&'o mut dyn Operator>,
    transport: Option<&'w mut dyn Transport>,
    link: crate::condition::LinkSpec,
    rng_link: Rng,
}

impl Sim<'_, '_> {
    fn note(&mut self, t: f64, actor: &str, what: &'static str, text: String) {
        self.note_on(t, actor, what, None, text);
    }

    /// A note about mission `mission`.
    fn note_on(
        &mut self,
        t: f64,
        actor: &str,
        what: &'static str,
        mission: Option<String>,
        text: String,
    ) {
        self.agents.push(AgentEvent {
            t: at(t),
            kind: "agent",
            actor: actor.to_string(),
            what,
            text,
            mission,
        });
    }

    fn send(&mut self, t: f64, vehicle: &str, msg: Msg) {
        let Some(i) = self.vehicles.iter().position(|v| v.id == vehicle) else {
            return;
        };
        let Some(arrive) = self.link.send(t, &mut self.rng_link) else {
            return;
        };
        let (id, kind) = (self.vehicles[i].id.clone(), self.vehicles[i].kind);
        let carried = match self.transport.as_deref_mut() {
            Some(tr) => tr.command(&id, kind, t, msg),
            None => Some((t, msg)),
        };
        // What the vehicle's end decoded is what it acts on, with the issue time it read.
        if let Some((issued, msg)) = carried {
            self.to_vehicle.push(arrive, (i, issued, msg));
        }
    }

    /// Tells the engine's gate of every key the simulated keyring has made.
    fn register_keys(&mut self) {
        let registry = self.supervisor.keys.registry();
        if let Some(gate) = self
            .engine
            .authority_mut()
            .and_then(|a| a.as_any_mut().downcast_mut::<authority::Gate>())
        {
            gate.registry = registry;
        }
    }

    fn publish(&mut self, t: f64, draft: TokenDraft) -> Result<Option<TokenId>, SimError> {
        let call = netspec::Call::Publish { at: at(t), draft };
        let (made, result) = call.feed(&mut self.engine, "sim");
        self.calls.extend(made);
        match result {
            Ok(id) => Ok(id),
            // A refused token is already in the record as `token_dropped`; the run goes on.
            Err(e) if matches!(e.kind(), tbcspn::ErrorKind::Dropped) => Ok(None),
            Err(e) => Err(e.into()),
        }
    }

    /// Recalls `vehicle` from the last task it was sent (a recall names its task: a late
    /// one cannot cancel a newer one).
    fn recall(&mut self, t: f64, vehicle: &str) {
        if let Some(&(task_token, _)) = self.node.tasks.get(vehicle) {
            self.send(t, vehicle, Msg::Recall { task_token });
        }
    }

    /// The node's books against what a vehicle says it is doing. A vehicle booked for a task
    /// it does not hold (its instruction was lost, or it gave the task up) is released and
    /// its task re-assigned; a vehicle holding a task it is not booked for (a recall was
    /// lost) is recalled again. Messages on the vehicle link are sent once and can be lost:
    /// this is what makes the books converge.
    fn reconcile(&mut self, t: f64, id: &str, rep: &fleet::Report) {
        if !self.node.booked.contains_key(id) {
            if let Some(task_token) = rep.task_token {
                self.send(t, id, Msg::Recall { task_token });
            }
            return;
        }
        let Some(&(token, since)) = self.node.tasks.get(id) else {
            return;
        };
        let settled = t - since > RECONCILE_S;
        if settled
            && rep.task_token != Some(token)
            && rep.captured.is_none()
            && rep.aborted.is_none()
        {
            self.release(
                t,
                id,
                format!(
                    "{id} does not hold the task it was booked for (token {token}; it reports {})",
                    rep.mode
                ),
            );
        }
    }

    /// Publishes a task token and sends its first instruction.
    fn dispatch(
        &mut self,
        t: f64,
        task: &agents::workers::Task,
        mission_token: u64,
    ) -> Result<(), SimError> {
        let id = self.publish(t, task_token(task, mission_token, at(t), 600.0))?;
        let token = id.map_or(0, |i| i.0);
        self.node.tasks.insert(task.vehicle.clone(), (token, t));
        let instruction = instruct(task);
        self.note_on(
            t,
            "worker/dispatch",
            "task",
            Some(task.mission_id.clone()),
            format!(
                "{} → {} as {} ({})",
                task.mission_id,
                task.vehicle,
                task.role.name(),
                describe(&instruction)
            ),
        );
        self.send(
            t,
            &task.vehicle.clone(),
            Msg::Instruct {
                task_token: token,
                mission_id: task.mission_id.clone(),
                role: task.role,
                instruction,
            },
        );
        Ok(())
    }

    fn try_observes(&mut self, t: f64) -> Result<(), SimError> {
        for i in 0..self.node.observes.len() {
            let o = self.node.observes[i].clone();
            if o.assigned.is_some() || o.expires <= t {
                continue;
            }
            let pos = self.node.last_seen(&o.target, o.pos);
            let id = format!("OBS-{}-{}", o.target, o.token.0);
            let min = self.node.battery_min;
            let task = assign_observe(&id, &o.target, pos, &self.node.fleet(t, false, false), min)
                .or_else(|| {
                    assign_observe(&id, &o.target, pos, &self.node.fleet(t, false, true), min)
                });
            if let Some(task) = task {
                self.preempt(t, &task.vehicle, &id);
                self.node.booked.insert(
                    task.vehicle.clone(),
                    Booking::Observe {
                        target: o.target.clone(),
                        released: false,
                        looked_s: 0.0,
                        fallbacks_seen: self
                            .node
                            .view
                            .get(&task.vehicle)
                            .map_or(0, |r| r.0.fallbacks),
                    },
                );
                self.node.observes[i].assigned = Some(task.vehicle.clone());
                self.dispatch(t, &task, o.token.0)?;
            }
        }
        Ok(())
    }

    fn try_missions(&mut self, t: f64) -> Result<(), SimError> {
        let waiting = std::mem::take(&mut self.node.undispatched);
        for (mission_id, token, target, pos) in waiting {
            let pos = self.node.last_seen(&target, pos);
            let min = self.node.battery_min;
            let mut tasks = assign_mission(
                &mission_id,
                &target,
                pos,
                &self.node.fleet(t, true, false),
                min,
            );
            if tasks.is_empty() {
                // No free interceptor: take one from shadowing, but not another shadow.
                tasks = assign_mission(
                    &mission_id,
                    &target,
                    pos,
                    &self.node.fleet(t, true, true),
                    min,
                );
                tasks.retain(|k| {
                    k.role != Role::EoShadow || self.node.shadowing(&k.vehicle).is_none()
                });
            }
            for k in &tasks {
                self.preempt(t, &k.vehicle, &mission_id);
            }
            if tasks.is_empty() {
                self.node
                    .undispatched
                    .push((mission_id, token, target, pos));
                continue;
            }
            // Observers of this target that the assignment did not pick go home.
            let observers: Vec<String> = self
                .node
                .booked
                .iter()
                .filter(|(_, b)| matches!(b, Booking::Observe { target: x, .. } if *x == target))
                .map(|(v, _)| v.clone())
                .collect();
            for v in observers {
                if !tasks.iter().any(|k| k.vehicle == v) {
                    self.node.booked.remove(&v);
                    self.recall(t, &v);
                }
            }
            for task in &tasks {
                self.node.booked.insert(
                    task.vehicle.clone(),
                    Booking::Mission {
                        mission_id: mission_id.clone(),
                        fallbacks_seen: self
                            .node
                            .view
                            .get(&task.vehicle)
                            .map_or(0, |r| r.0.fallbacks),
                        role: task.role,
                    },
                );
                self.dispatch(t, task, token.0)?;
            }
            if let Some(m) = self
                .node
                .missions
                .iter_mut()
                .find(|m| m.mission_id == mission_id)
            {
                // A re-assignment adds to the vehicles still on the mission.
                m.vehicles
                    .retain(|(v, _)| !tasks.iter().any(|k| k.vehicle == *v));
                m.vehicles
                    .extend(tasks.iter().map(|k| (k.vehicle.clone(), k.role)));
            }
        }
        Ok(())
    }

    /// Takes `vehicle` off the mission it shadows, if it shadows one, for `to`.
    fn preempt(&mut self, t: f64, vehicle: &str, to: &str) {
        let Some(from) = self.node.shadowing(vehicle) else {
            return;
        };
        self.node.booked.remove(vehicle);
        if let Some(m) = self.node.missions.iter_mut().find(|m| m.mission_id == from) {
            m.vehicles.retain(|(v, _)| v != vehicle);
        }
        self.note_on(
            t,
            "worker/dispatch",
            "preempt",
            Some(from.clone()),
            format!("{vehicle} leaves its shadow of {from} for {to}: nobody else is free"),
        );
    }

    /// Evidence that contests the identity of the track now at `pos`, if any: a civilian
    /// broadcast within 500 m of it, a Remote ID on its bearing that does not come from where
    /// it claims, or an earlier contest (`held`) not yet lifted by evidence.
    fn contest(
        &self,
        t: f64,
        target: &str,
        pos: &Position,
        held: Option<&Contest>,
    ) -> Option<Contest> {
        let list = |ids: &BTreeSet<String>| ids.iter().cloned().collect::<Vec<_>>().join(", ");
        let nearby = self.broadcasts_near(pos);
        if !nearby.is_empty() {
            return Some(Contest {
                reason: format!(
                    "a cooperative Remote ID broadcast within 500 m: {}",
                    list(&nearby)
                ),
                by: nearby,
                since: t,
                moves_with: false,
            });
        }
        let moving = self.broadcasts_moving_with(target, pos);
        if !moving.is_empty() {
            return Some(Contest {
                reason: format!(
                    "a Remote ID on the target's bearing whose claims move with the target, a constant offset away: {}",
                    list(&moving)
                ),
                by: moving,
                since: t,
                moves_with: true,
            });
        }
        if self.spoofing_on_bearing(pos) {
            // A disguised identity on the target's bearing is not lifted by later claims
            // from the same transmitter: `by` is empty, so the denial stands.
            return Some(Contest {
                reason:
                    "a Remote ID on the target's bearing that does not come from where it claims"
                        .into(),
                by: BTreeSet::new(),
                since: t,
                moves_with: false,
            });
        }
        self.still_contested(pos, held?)
    }

    /// Civilian broadcasts that claim to be within 500 m of `pos`.
    fn broadcasts_near(&self, pos: &Position) -> BTreeSet<String> {
        self.engine
            .tokens_in("civilian_traffic")
            .iter()
            .filter(|k| matches!(k.payload().get("pos"), Some(Value::Pos(p)) if p.distance_m(pos) <= 500.0))
            .map(|k| payload_str(k, "uas_id"))
            .collect()
    }

    /// Whether a Remote ID that does not come from where it claims was heard on the bearing
    /// of `pos`: a spoofed one contests what lies on the bearing it really comes from.
    fn spoofing_on_bearing(&self, pos: &Position) -> bool {
        self.engine.tokens_in("possible_spoofing").iter().any(|k| {
            match k.payload().get("bearing_deg") {
                Some(Value::Float(b)) => off_bearing_deg(&payload_pos(k, "site"), *b, pos) <= 10.0,
                _ => false,
            }
        })
    }

    /// Broadcasts on the target's bearing whose claimed positions move as the target does, a
    /// constant offset away: one object seen twice, its Remote ID carrying a wrong (spoofed)
    /// GNSS fix. Seen from the shore, a claim displaced along the line of sight stays inside
    /// the RF consultant's bearing tolerance and reads as civilian traffic far from the track
    /// (issue 20, `spoofing`: a claim 985 m off, 6° from the truth), and one bearing cannot
    /// tell it from a real civilian farther along it; the claims' motion can, since two
    /// objects rarely share a line of sight *and* a velocity. Held like a nearby broadcast:
    /// lifted once the broadcaster is heard off the target's bearing.
    fn broadcasts_moving_with(&self, target: &str, pos: &Position) -> BTreeSet<String> {
        let Some(tv) = self
            .node
            .track_velocity
            .get(target)
            .copied()
            .filter(|v| v.0.hypot(v.1) >= MOVES_WITH_MIN_MPS)
        else {
            return BTreeSet::new();
        };
        // Per serial: (time, claimed position, receiver site, measured bearing).
        let mut claims: BTreeMap<String, Vec<(f64, Position, Position, f64)>> = BTreeMap::new();
        for k in self.engine.tokens_in("civilian_traffic").iter() {
            if let Some(Value::Float(b)) = k.payload().get("bearing_deg") {
                claims.entry(payload_str(k, "uas_id")).or_default().push((
                    k.t().as_secs_f64(),
                    payload_pos(k, "pos"),
                    payload_pos(k, "site"),
                    *b,
                ));
            }
        }
        claims
            .into_iter()
            .filter(|(_, heard)| {
                let Some(last) = heard.iter().max_by(|a, b| a.0.total_cmp(&b.0)) else {
                    return false;
                };
                // The claims of the last few seconds only: a longer span averages a turn away.
                let Some(first) = heard
                    .iter()
                    .filter(|h| h.0 >= last.0 - MOVES_WITH_LOOKBACK_S)
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                else {
                    return false;
                };
                let dt = last.0 - first.0;
                let cv = (
                    (last.1.e_m - first.1.e_m) / dt,
                    (last.1.n_m - first.1.n_m) / dt,
                );
                dt >= MOVES_WITH_SPAN_S
                    && last.1.distance_m(pos) > 500.0
                    && off_bearing_deg(&last.2, last.3, pos) <= MOVES_WITH_BEARING_DEG
                    && (cv.0 - tv.0).hypot(cv.1 - tv.1) <= MOVES_WITH_MPS
            })
            .map(|(id, _)| id)
            .collect()
    }

    /// A held contest that the evidence since has not lifted: a broadcaster clears it only if
    /// it has been heard since, consistent (a civilian claim, not a spoofing one), away from
    /// the track (as the fresh checks found), and — if its claims moved with the target — off
    /// the target's bearing.
    fn still_contested(&self, pos: &Position, h: &Contest) -> Option<Contest> {
        let heard = |place: &str, id: &String| {
            self.engine
                .tokens_in(place)
                .iter()
                .any(|k| k.t().as_secs_f64() > h.since && payload_str(k, "uas_id") == *id)
        };
        let off_the_bearing = |id: &String| {
            self.engine
                .tokens_in("civilian_traffic")
                .iter()
                .filter(|k| payload_str(k, "uas_id") == *id)
                .max_by_key(|k| k.t())
                .is_some_and(|k| match k.payload().get("bearing_deg") {
                    Some(Value::Float(b)) => {
                        off_bearing_deg(&payload_pos(k, "site"), *b, pos)
                            > MOVES_WITH_BEARING_DEG + 5.0
                    }
                    _ => false,
                })
        };
        let cleared = |id: &String| {
            heard("civilian_traffic", id)
                && !heard("possible_spoofing", id)
                && (!h.moves_with || off_the_bearing(id))
        };
        let standing: Vec<&str> =
            h.by.iter()
                .filter(|id| !cleared(id))
                .map(|s| s.as_str())
                .collect();
        (!standing.is_empty()).then(|| Contest {
            reason: format!(
                "contested at {:.0} s and not cleared since: {} not heard away from the track",
                h.since,
                standing.join(", ")
            ),
            by: h.by.clone(),
            since: h.since,
            moves_with: h.moves_with,
        })
    }

    /// The supervisor's review of a threat, with its identity contest judged where the track
    /// is now. A denial for capacity is reviewed again in 5 s; so is one for a contested
    /// identity, which the supervisor lifts once the evidence clears it (`contest`).
    fn review(
        &mut self,
        t: f64,
        mut req: ThreatRequest,
        mut said: BTreeSet<String>,
        held: Option<Contest>,
    ) {
        let now = self.node.last_seen(&req.target, req.pos);
        let contest = self.contest(t, &req.target, &now, held.as_ref());
        req.contested = contest.as_ref().map(|c| c.reason.clone());
        let fleet = self.node.fleet(t, true, true);
        let min = self.node.battery_min;
        let res = Resources {
            missions_active: self.node.missions_active(),
            vehicles_available: fleet
                .iter()
                .filter(|v| v.kind == VehicleKind::Uav && v.available && v.battery >= min)
                .count() as u32,
        };
        let op: Option<&mut dyn Operator> = match &mut self.operator {
            Some(o) => Some(&mut **o),
            None => None,
        };
        let a = self.supervisor.review(&req, res, op);
        // Only a contest some broadcaster could lift is reviewed again.
        let held = match a.refusal {
            Some(Refusal::ContestedIdentity) => contest.filter(|c| !c.by.is_empty()),
            _ => None,
        };
        if a.verdict == Verdict::Deny && !said.insert(a.reason.clone()) {
            self.node.pending.push(Pending {
                req,
                next_s: t + 5.0,
                said,
                held,
            });
            return;
        }
        let verdict = match a.verdict {
            Verdict::Approve => "approved",
            Verdict::Deny => "denied",
        };
        let actor = a.who.clone();
        self.note(
            t,
            &actor,
            "authorisation",
            format!(
                "{verdict} interception of {} (threat {}): {} [scope {}, effective {:.1}s, expires {:.1}s]",
                req.target,
                req.threat,
                a.reason,
                a.scope,
                a.effective.as_secs_f64(),
                a.expires.as_secs_f64()
            ),
        );
        let effective = a.effective.as_secs_f64();
        self.auths.push(effective, a.draft);
        match &a.refusal {
            Some(r) if r.is_temporary() || held.is_some() => self.node.pending.push(Pending {
                req,
                next_s: t + 5.0,
                said,
                held,
            }),
            Some(_) => self.release_observers(t, &req.target),
            None => {}
        }
    }

    fn release_observers(&mut self, t: f64, target: &str) {
        let observers: Vec<String> = self
            .node
            .booked
            .iter()
            .filter(|(_, b)| matches!(b, Booking::Observe { target: x, .. } if x == target))
            .map(|(v, _)| v.clone())
            .collect();
        for v in observers {
            self.node.booked.remove(&v);
            self.recall(t, &v);
        }
    }

    fn react(&mut self, t: f64, events: &[tbcspn::Event]) -> Result<(), SimError> {
        let mut asked = false;
        for e in events {
            let EventBody::Fired(f) = &e.body else {
                continue;
            };
            for (_, tok) in f.produced() {
                match tok.label() {
                    "ObserveTask" => {
                        asked = true;
                        self.node.observes.push(ObserveRequest {
                            target: payload_str(tok, "target"),
                            pos: payload_pos(tok, "pos"),
                            token: tok.id(),
                            expires: tok.expiry().as_secs_f64(),
                            assigned: None,
                        });
                    }
                    "ConfirmedThreat" => {
                        let target = payload_str(tok, "target");
                        for b in self.node.booked.values_mut() {
                            if let Booking::Observe {
                                target: x,
                                released,
                                ..
                            } = b
                            {
                                if *x == target {
                                    *released = true;
                                }
                            }
                        }
                        let pos = payload_pos(tok, "pos");
                        // The evidence as the node's record will hold it: what it already
                        // holds, and this step's events.
                        let lookup = |id: TokenId| {
                            self.record.token(id).cloned().or_else(|| {
                                events.iter().find_map(|e| match &e.body {
                                    EventBody::TokenEntered { token, .. } if token.id() == id => {
                                        Some(token.clone())
                                    }
                                    EventBody::Fired(f) => f
                                        .produced()
                                        .find(|(_, t)| t.id() == id)
                                        .map(|(_, t)| t.clone()),
                                    _ => None,
                                })
                            })
                        };
                        let evidence = authority::evidence_digest(tok, &lookup);
                        let req = ThreatRequest {
                            threat: tok.id(),
                            subject: tok.clone(),
                            evidence,
                            target,
                            pos,
                            confidence: tok.confidence(),
                            at: at(t),
                            contested: None,
                        };
                        self.review(t, req, BTreeSet::new(), None);
                    }
                    "InterceptMission" => {
                        asked = true;
                        let mission_id = payload_str(tok, "mission_id");
                        let target = payload_str(tok, "target");
                        let pos = payload_pos(tok, "pos");
                        self.node.missions.push(MissionLog {
                            mission_id: mission_id.clone(),
                            token: tok.id(),
                            target: target.clone(),
                            formed_s: t,
                            vehicles: Vec::new(),
                            ended: None,
                        });
                        self.node
                            .undispatched
                            .push((mission_id, tok.id(), target, pos));
                    }
                    _ => {}
                }
            }
        }
        if asked {
            self.try_observes(t)?;
            self.try_missions(t)?;
        }
        Ok(())
    }

    fn on_status(&mut self, t: f64, rep: fleet::Report) -> Result<(), SimError> {
        let id = rep.status.id.clone();
        if let Some((target, _)) = &rep.captured {
            self.end_missions_on(t, target, &format!("{id} reports the capture"));
        }
        if matches!(rep.mode, "cut" | "landed") {
            self.release(
                t,
                &id,
                format!("{id} is down ({} by its safety board)", rep.mode),
            );
        }
        if let Some((target, why)) = &rep.aborted {
            // The interceptor's terminal-phase governance refused the capture: the mission
            // ends, and its token goes on blocking another mission on the same track.
            self.end_missions_on(t, target, &format!("{id} aborted the capture: {why}"));
        }
        if let Some(Booking::Observe {
            target,
            fallbacks_seen,
            ..
        }) = self.node.booked.get(&id).cloned()
        {
            if rep.fallbacks > fallbacks_seen && rep.mode != "tasked" {
                // An observer that fell back lost its task; the look is still wanted, so the
                // request goes back to the worker as a new task.
                self.node.booked.remove(&id);
                self.node.unassign_look(&id, &target);
                self.note(
                    t,
                    "worker/observe",
                    "redispatch",
                    format!("{id} fell back while observing {target}: the look is assigned again"),
                );
            }
        }
        if let Some(Booking::Mission {
            mission_id,
            fallbacks_seen,
            ..
        }) = self.node.booked.get(&id).cloned()
        {
            if rep.fallbacks > fallbacks_seen && rep.mode != "tasked" {
                // The vehicle fell back and its link is up again (this report arrived): the
                // mission still stands, so it gets a new task token.
                let m = self
                    .node
                    .missions
                    .iter()
                    .find(|m| m.mission_id == mission_id)
                    .cloned();
                if let Some(m) = m.filter(|m| m.ended.is_none()) {
                    let role = m
                        .vehicles
                        .iter()
                        .find(|(v, _)| *v == id)
                        .map_or(Role::Intercept, |x| x.1);
                    let pos = self.node.last_seen(&m.target, ORIGIN);
                    let task = agents::workers::Task {
                        mission_id: m.mission_id.clone(),
                        vehicle: id.clone(),
                        kind: rep.status.kind,
                        role,
                        target: m.target.clone(),
                        target_pos: pos,
                    };
                    self.note_on(
                        t,
                        "worker/dispatch",
                        "redispatch",
                        Some(m.mission_id.clone()),
                        format!(
                            "{id} fell back and is reachable again: new task for {}",
                            m.mission_id
                        ),
                    );
                    self.node.booked.insert(
                        id.clone(),
                        Booking::Mission {
                            mission_id,
                            fallbacks_seen: rep.fallbacks,
                            role,
                        },
                    );
                    self.dispatch(t, &task, m.token.0)?;
                }
            }
        }
        self.reconcile(t, &id, &rep);
        self.node.view.insert(id, (rep, t));
        Ok(())
    }

    /// `id` no longer does what it was booked for (its safety board cut or landed it, or it
    /// does not hold its task): its booking ends, and what it was booked for goes back to
    /// the workers — an observation is assigned again, a mission that lost its interceptor
    /// waits for another.
    fn release(&mut self, t: f64, id: &str, why: String) {
        let Some(booking) = self.node.booked.remove(id) else {
            return;
        };
        match booking {
            Booking::Observe { target, .. } => {
                self.node.unassign_look(id, &target);
                self.note(
                    t,
                    "worker/observe",
                    "reassign",
                    format!("{why}: the look at {target} is assigned again"),
                );
            }
            Booking::Mission {
                mission_id, role, ..
            } => {
                let Some(m) = self
                    .node
                    .missions
                    .iter_mut()
                    .find(|m| m.mission_id == mission_id && m.ended.is_none())
                else {
                    return;
                };
                m.vehicles.retain(|(v, _)| v != id);
                let orphaned = !m.vehicles.iter().any(|(_, r)| *r == Role::Intercept);
                let (token, target) = (m.token, m.target.clone());
                let text = if role == Role::Intercept && orphaned {
                    let pos = self.node.last_seen(&target, ORIGIN);
                    self.node
                        .undispatched
                        .push((mission_id.clone(), token, target, pos));
                    format!("{why}: {mission_id} needs another interceptor")
                } else {
                    format!("{why}: {mission_id} goes on without its {}", role.name())
                };
                self.note_on(t, "worker/dispatch", "reassign", Some(mission_id), text);
            }
        }
    }

    /// Ends every live mission on `target`.
    fn end_missions_on(&mut self, t: f64, target: &str, why: &str) {
        let live: Vec<usize> = (0..self.node.missions.len())
            .filter(|&i| {
                self.node.missions[i].ended.is_none() && self.node.missions[i].target == target
            })
            .collect();
        for i in live {
            self.end_mission(t, i, why.to_string());
        }
    }

    fn end_mission(&mut self, t: f64, i: usize, why: String) {
        let m = &mut self.node.missions[i];
        m.ended = Some((t, why.clone()));
        let (mission_id, vehicles) = (m.mission_id.clone(), m.vehicles.clone());
        self.note_on(
            t,
            "worker/dispatch",
            "mission_end",
            Some(mission_id.clone()),
            format!("{mission_id} ended: {why}"),
        );
        for (v, _) in vehicles {
            if matches!(self.node.booked.get(&v), Some(Booking::Mission { mission_id: x, .. }) if *x == mission_id)
            {
                self.node.booked.remove(&v);
                self.recall(t, &v);
            }
        }
    }

    /// The node's once-a-second duties.
    fn housekeeping(&mut self, t: f64) -> Result<(), SimError> {
        for i in 0..self.vehicles.len() {
            let id = self.vehicles[i].id.clone();
            self.send(t, &id, Msg::Heartbeat);
        }
        for i in 0..self.node.missions.len() {
            let m = &self.node.missions[i];
            if m.ended.is_some() {
                continue;
            }
            let seen = self
                .node
                .track_seen
                .get(&m.target)
                .map_or(m.formed_s, |s| s.0);
            if t - seen > 60.0 {
                self.end_mission(t, i, "track lost for 60 s".into());
            } else if t - m.formed_s > 420.0 {
                self.end_mission(t, i, "timed out after 420 s".into());
            }
        }
        let expired: Vec<(String, String)> = self
            .node
            .observes
            .iter()
            .filter(|o| o.expires <= t)
            .filter_map(|o| o.assigned.clone().map(|v| (v, o.target.clone())))
            .collect();
        self.node.observes.retain(|o| o.expires > t);
        for (v, target) in expired {
            if matches!(self.node.booked.get(&v), Some(Booking::Observe { target: x, released: false, .. }) if *x == target)
            {
                self.node.booked.remove(&v);
                self.recall(t, &v);
            }
        }
        self.observers_done(t);
        let due: Vec<Pending> = {
            let (due, later): (Vec<Pending>, Vec<Pending>) = std::mem::take(&mut self.node.pending)
                .into_iter()
                .partition(|p| p.next_s <= t);
            self.node.pending = later;
            due
        };
        for p in due {
            let alive = self
                .engine
                .tokens_in("confirmed_threat")
                .iter()
                .any(|k| k.id() == p.req.threat);
            let silent = self
                .node
                .track_seen
                .get(&p.req.target)
                .is_none_or(|s| t - s.0 > TRACK_SILENT_S);
            if alive && silent {
                self.note(t, "supervisor", "authorisation", format!("threat {} on {} not reviewed again: its track has been silent for {TRACK_SILENT_S} s", p.req.threat, p.req.target));
            } else if alive {
                let req = ThreatRequest { at: at(t), ..p.req };
                self.review(t, req, p.said, p.held);
            }
        }
        self.try_observes(t)?;
        self.try_missions(t)
    }

    /// An observer is released when its track falls silent (the radar lost it or renumbered
    /// it) or when it has had the target in camera range for `OBSERVE_DWELL_S` without a
    /// confirmation: looking longer at a bird does not make it a drone.
    fn observers_done(&mut self, t: f64) {
        let mut done = Vec::new();
        for (v, b) in self.node.booked.iter_mut() {
            let Booking::Observe {
                target,
                released: false,
                looked_s,
                ..
            } = b
            else {
                continue;
            };
            let Some(&(seen, pos)) = self.node.track_seen.get(target) else {
                continue;
            };
            if t - seen > TRACK_SILENT_S {
                done.push((
                    v.clone(),
                    format!("track {target} silent for {TRACK_SILENT_S} s"),
                ));
                continue;
            }
            let near = self
                .node
                .view
                .get(v)
                .is_some_and(|(r, _)| r.status.pos.distance_m(&pos) <= 1500.0);
            if near {
                *looked_s += 1.0;
                if *looked_s >= OBSERVE_DWELL_S {
                    done.push((
                        v.clone(),
                        format!("{OBSERVE_DWELL_S} s on {target} without an EO confirmation"),
                    ));
                }
            }
        }
        for (v, why) in done {
            self.node.booked.remove(&v);
            self.note(
                t,
                "worker/observe",
                "observe_end",
                format!("{v} released: {why}"),
            );
            self.recall(t, &v);
        }
    }

    fn track_update(&mut self, t: f64, draft: &TokenDraft, measured: f64) {
        let (Some(Value::Str(track)), Some(Value::Pos(p))) =
            (draft.payload.get("track_id"), draft.payload.get("pos"))
        else {
            return;
        };
        let track = track.to_string();
        self.node.track_seen.insert(track.clone(), (measured, *p));
        if let (Some(Value::Float(v)), Some(Value::Float(c))) = (
            draft.payload.get("speed_mps"),
            draft.payload.get("course_deg"),
        ) {
            self.node.track_velocity.insert(
                track.clone(),
                (v * c.to_radians().sin(), v * c.to_radians().cos()),
            );
        }
        let followers: Vec<String> = self
            .node
            .booked
            .iter()
            .filter(|(_, b)| match b {
                Booking::Observe { target, .. } => *target == track,
                Booking::Mission { mission_id, .. } => self
                    .node
                    .missions
                    .iter()
                    .any(|m| m.mission_id == *mission_id && m.target == track),
            })
            .map(|(v, _)| v.clone())
            .collect();
        for v in followers {
            self.send(
                t,
                &v,
                Msg::Track {
                    target: track.clone(),
                    at: *p,
                    measured_s: measured,
                },
            );
        }
    }
}

/// The executors of a run: each vehicle's actuation model with its class's safety board
/// (`vehicles/classes.toml`), and the faults the condition injects into it.
fn executors(cond: &Condition, seed: u64) -> Result<Vec<actuation::Executor>, SimError> {
    static CLASSES: OnceLock<Result<BTreeMap<String, safety::Params>, String>> = OnceLock::new();
    let classes = CLASSES
        .get_or_init(|| safety::Params::parse(scenario::CLASSES).map_err(|e| e.to_string()))
        .as_ref()
        .map_err(|e| SimError::Classes(e.clone()))?;
    let faults = cond.faults(seed);
    cond.fleet
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let (kind, class, goal) = match v.kind {
                VehicleKind::Uav => (
                    actuation::Kind::Quadrotor,
                    "quadrotor",
                    actuation::Goal {
                        distance_m: 1e9,
                        altitude_m: 60.0,
                        speed_mps: 5.0,
                    },
                ),
                VehicleKind::Ugv => (
                    actuation::Kind::Ugv,
                    "ugv",
                    actuation::Goal {
                        distance_m: 1e9,
                        altitude_m: 0.0,
                        speed_mps: 2.0,
                    },
                ),
            };
            let params = classes
                .get(class)
                .ok_or_else(|| SimError::Classes(format!("no class [{class}]")))?;
            let mine: Vec<actuation::FaultAt> = faults
                .iter()
                .filter(|(id, _)| *id == v.id)
                .map(|(_, f)| *f)
                .collect();
            let seed = seed ^ (i as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            Ok(actuation::Executor::new(&v.id, kind, params, goal, &mine, seed).without_samples())
        })
        .collect()
}

/// Steps `v`'s executor to `t` while its motors run: the board's freeze holds it where it
/// is, and a cut or a landing takes it out of the fight. Every intervention the board makes
/// is recorded.
fn board_in_the_loop(
    t: f64,
    v: &mut Vehicle,
    x: &mut actuation::Executor,
    out: &mut Vec<Happening>,
) {
    if !v.powered() {
        x.park_until(t);
        return;
    }
    let action = x.run_until(t);
    v.frozen = action == safety::Action::Freeze;
    let mut cause = None;
    for e in x.drain_interventions().iter().filter(|e| !e.released) {
        let c = format!(
            "{:?}{}",
            e.channel,
            e.cause.map_or(String::new(), |c| format!(": {c:?}"))
        );
        out.push(Happening {
            t_s: t,
            vehicle: v.id.clone(),
            what: "board_intervention",
            text: format!("safety board {:?} ({c})", e.action),
            mission: v.task.as_ref().map(|k| k.mission_id.clone()),
        });
        cause = Some(c);
    }
    if x.grounded() {
        let cause = cause.unwrap_or_else(|| format!("{action:?}"));
        v.board_took_over(t, action == safety::Action::Cut, &cause, out);
    }
}

fn describe(i: &Instruction) -> String {
    let p = |p: &Position| format!("({:.0}, {:.0}, {:.0})", p.e_m, p.n_m, p.u_m);
    match i {
        Instruction::Intercept { at, speed_mps, .. } => {
            format!("intercept towards {} at {speed_mps} m/s", p(at))
        }
        Instruction::Shadow { at, standoff_m, .. } => format!("shadow {} at {standoff_m} m", p(at)),
        Instruction::Observe { at, standoff_m, .. } => {
            format!("observe {} from {standoff_m} m", p(at))
        }
        Instruction::Navigate { goal } => format!("navigate to {}", p(goal)),
        Instruction::TrackUpdate { at, .. } => format!("track update {}", p(at)),
        Instruction::ReturnToBase => "return to base".into(),
    }
}

/// Runs one condition with one strategy and seed. `operator` answers the supervisor where
/// the policy needs a person; without one, such requests are denied.
pub fn simulate(
    cond: &Condition,
    opts: &Options,
    operator: Option<&mut dyn Operator>,
) -> Result<SimRun, SimError> {
    simulate_with(cond, opts, operator, None)
}

/// How sensor reports reach the coordination node and how the node and its vehicles talk:
/// in-process by default; a transport can carry each through its wire format and back
/// (`crates/wire`: ASTERIX, RF and acoustic report lines, ONVIF; MAVLink to UAVs, ROS 2 to
/// UGVs). What the far end decoded is what the simulation goes on with; a message a
/// transport cannot carry is dropped (`None`) and counted by it. The link model (latency,
/// loss, partitions) stays the simulator's: a transport carries what the link delivers.
pub trait Transport {
    /// A sensor report on its way to the node.
    fn carry(&mut self, t: f64, reading: Reading) -> Option<Reading>;
    /// A message from the node to `vehicle`, issued at `issued`: the issue time and the
    /// message as the vehicle's end read them.
    fn command(
        &mut self,
        vehicle: &str,
        kind: VehicleKind,
        issued: f64,
        msg: Msg,
    ) -> Option<(f64, Msg)> {
        let _ = (vehicle, kind);
        Some((issued, msg))
    }
    /// A vehicle's status report at `t`, as the node's end read it.
    fn status(&mut self, t: f64, report: fleet::Report) -> Option<fleet::Report> {
        let _ = t;
        Some(report)
    }
    /// The radar's antenna passed north at `t` (a scan began): a wire sends the radar's
    /// service message.
    fn radar_turn(&mut self, t: f64) {
        let _ = t;
    }
    /// What the transport noticed up to `t` (a refused sender, a silent radar): `(what,
    /// text)`, recorded by the simulation as the `ingress` agent's events.
    fn notices(&mut self, t: f64) -> Vec<(&'static str, String)> {
        let _ = t;
        Vec::new()
    }
}

/// [`simulate`], with every sensor report and vehicle message carried by `transport`.
pub fn simulate_with(
    cond: &Condition,
    opts: &Options,
    operator: Option<&mut dyn Operator>,
    transport: Option<&mut dyn Transport>,
) -> Result<SimRun, SimError> {
    let spec = opts.strategy.spec().map_err(SimError::Net)?;
    let mut sim = Sim::new(cond, opts, spec, operator, transport)?;
    let mut world = cond.world(opts.seed);
    let mut sensing = Sensing::new(cond, opts.seed, sim.vehicles.len());
    let mut happenings: Vec<Happening> = Vec::new();
    let mut leaked = Vec::new();
    let steps = (cond.duration_s / DT_S).round() as u64;
    for k in 1..=steps {
        let t = k as f64 * DT_S;
        world.step(DT_S);
        sim.note_leaks(&world, &mut leaked);
        for v in &mut sim.vehicles {
            v.nav_error = match &cond.gps_spoof {
                Some(g) if g.vehicle == v.id && t >= g.from_s && t < g.until_s => g.offset,
                _ => (0.0, 0.0),
            };
        }
        sensing.sense(k, t, cond, &world, &mut sim);
        sensing.deliver(t, cond, &mut sim)?;
        while let Some(d) = sim.auths.pop_due(t) {
            // The node's engine checks every authorisation as any other would (signature,
            // key, subject, scope, expiry, replay); the simulated keyring registers a key
            // the first time it signs, so the engine's gate learns of it first.
            sim.register_keys();
            sim.publish(t, d)?;
        }
        let (made, advanced) = netspec::Call::Advance { at: at(t) }.feed(&mut sim.engine, "sim");
        sim.calls.extend(made);
        advanced?;
        let events = sim.engine.take_events();
        sim.react(t, &events)?;
        sim.record.extend(events);
        let whole_second = k % 10 == 0;
        if whole_second {
            sim.housekeeping(t)?;
            let noticed = match sim.transport.as_deref_mut() {
                Some(tr) => tr.notices(t),
                None => Vec::new(),
            };
            for (what, text) in noticed {
                sim.note(t, "ingress", what, text);
            }
        }
        while let Some((i, issued, msg)) = sim.to_vehicle.pop_due(t) {
            sim.vehicles[i].receive(t, issued, &msg, &mut happenings);
        }
        for (v, x) in sim.vehicles.iter_mut().zip(sim.executors.iter_mut()) {
            board_in_the_loop(t, v, x, &mut happenings);
            v.step(t, DT_S, &mut world, &mut happenings);
        }
        if whole_second {
            sensing.status_reports(t, &mut sim);
        }
        for h in happenings.drain(..) {
            sim.note_on(h.t_s, &h.vehicle, h.what, h.mission, h.text);
        }
        // The node's own events may be stamped slightly before the engine's latest; keep
        // the agent log in time order for the timeline.
        sim.record.extend(sim.engine.drain_events());
    }
    Ok(sim.finish(cond, opts, spec, world, sensing))
}

impl<'o, 'w> Sim<'o, 'w> {
    /// The coordination node of one run: the strategy's net (its windows shrunk by twice the
    /// clock skew the node allows) behind the authority gate, the fleet and its executors.
    fn new(
        cond: &Condition,
        opts: &Options,
        spec: &netspec::NetSpec,
        operator: Option<&'o mut dyn Operator>,
        transport: Option<&'w mut dyn Transport>,
    ) -> Result<Sim<'o, 'w>, SimError> {
        let net = match tbcspn::Span::from_secs_f64(2.0 * opts.skew_bound_s) {
            Some(by) if by.0 > 0 => spec.clone().with_windows_shrunk(by).build(),
            _ => spec.build(),
        }
        .map_err(SimError::Net)?;
        let config = Config {
            seed: opts.seed,
            record_not_fired: opts.record_not_fired,
            ..Config::default()
        };
        let executors = executors(cond, opts.seed)?;
        Ok(Sim {
            engine: Engine::new(net, config).with_authority(Box::new(authority::Gate::new(
                authority::Registry::default(),
                agents::supervisor::sim_deployment(),
            ))),
            record: Record::new(),
            agents: Vec::new(),
            node: Node {
                view: BTreeMap::new(),
                booked: BTreeMap::new(),
                observes: Vec::new(),
                missions: Vec::new(),
                undispatched: Vec::new(),
                pending: Vec::new(),
                track_seen: BTreeMap::new(),
                track_velocity: BTreeMap::new(),
                battery_min: opts.policy.supervisor.battery_min,
                tasks: BTreeMap::new(),
            },
            vehicles: cond.fleet.iter().map(Vehicle::new).collect(),
            executors,
            to_vehicle: Queue::new(),
            auths: Queue::new(),
            supervisor: Supervisor::with_keys(
                opts.policy.clone(),
                agents::supervisor::Keyring::simulated(opts.seed),
            ),
            calls: Vec::new(),
            operator,
            transport,
            link: cond.vehicle_link(opts.seed),
            rng_link: Rng::stream(opts.seed, "vehicle-link"),
        })
    }

    /// Each hostile that reached the asset, noted once.
    fn note_leaks(&mut self, world: &World, leaked: &mut Vec<u32>) {
        for o in &world.objects {
            if let Fate::Leaked { t: lt } = o.fate {
                if !leaked.contains(&o.id) {
                    leaked.push(o.id);
                    let text = format!("{} reached the protected asset", o.name);
                    self.note(lt, "world", "leak", text);
                }
            }
        }
    }

    /// The run as scored: the record, the agents' log, the missions, the world's truth.
    fn finish(
        mut self,
        cond: &Condition,
        opts: &Options,
        spec: &netspec::NetSpec,
        world: World,
        sensing: Sensing,
    ) -> SimRun {
        self.agents.sort_by_key(|a| a.t);
        let fallbacks = self.vehicles.iter().map(|v| v.fallbacks).sum();
        let end = self.engine.now();
        let marking = self.engine.marking();
        let keys = self.supervisor.keys.registry();
        SimRun {
            condition: cond.name.clone(),
            strategy: opts.strategy,
            seed: opts.seed,
            output: RunOutput {
                record: self.record,
                end,
                marking,
                waiting: Vec::new(),
                input_errors: Vec::new(),
                vehicles: Vec::new(),
                safety: Vec::new(),
                agents: self.agents,
                calls: self.calls,
                missions: scenario::mission_labels(spec),
                reports: sensing.read,
            },
            observations: sensing.observations,
            objects: world.objects,
            missions: self.node.missions,
            fallbacks,
            registry: keys,
        }
    }
}

/// The sensors of a run and the road from them to the node: each sensor's random stream,
/// the links' queues, the consultants, and the log of every observation.
struct Sensing {
    dropouts: Vec<(SensorName, f64, f64)>,
    rng_sensors: Rng,
    rng_sensor_link: Rng,
    rng_eo: Rng,
    rng_rid: Rng,
    radar: Radar,
    rf: RfReceiver,
    buoys: Buoys,
    panel: Panel,
    to_node: Queue<ToNode>,
    observations: Vec<ObsLog>,
    read: Vec<scenario::SensorReport>,
    reports: Vec<Report>,
    drafts: Vec<TokenDraft>,
    /// When each vehicle's camera looks next.
    eo_next: Vec<f64>,
    next_obs: u64,
}

impl Sensing {
    fn new(cond: &Condition, seed: u64, vehicles: usize) -> Sensing {
        Sensing {
            dropouts: cond.dropouts(seed),
            rng_sensors: Rng::stream(seed, "sensors"),
            rng_sensor_link: Rng::stream(seed, "sensor-link"),
            rng_eo: Rng::stream(seed, "eo"),
            rng_rid: Rng::stream(seed, "uav-rid"),
            radar: Radar::default(),
            rf: RfReceiver::default(),
            buoys: Buoys::default(),
            panel: Panel::default(),
            to_node: Queue::new(),
            observations: Vec::new(),
            read: Vec::new(),
            reports: Vec::new(),
            drafts: Vec::new(),
            eo_next: vec![0.0; vehicles],
            next_obs: 0,
        }
    }

    /// Step `k` (time `t`) of every sensor, in a fixed order (the random streams are drawn
    /// in it): radar, passive RF, acoustic buoys, onto the sensor link; the UAVs' Remote ID
    /// receivers and cameras, down the vehicle link.
    fn sense(&mut self, k: u64, t: f64, cond: &Condition, world: &World, sim: &mut Sim) {
        self.reports.clear();
        if !sensors::dropped(&self.dropouts, SensorName::Radar, t)
            && self
                .radar
                .sample(world, &mut self.rng_sensors, &mut self.reports)
        {
            if let Some(tr) = sim.transport.as_deref_mut() {
                tr.radar_turn(t);
            }
        }
        if !sensors::dropped(&self.dropouts, SensorName::Rf, t) {
            let jammed = cond.jamming.is_some_and(|(a, b)| t >= a && t < b);
            self.rf
                .sample(world, jammed, &mut self.rng_sensors, &mut self.reports);
        }
        if !sensors::dropped(&self.dropouts, SensorName::Acoustic, t) {
            self.buoys
                .sample(world, &mut self.rng_sensors, &mut self.reports);
        }
        for r in self.reports.drain(..) {
            if let Some(arrive) = cond
                .sensor_link
                .send(r.t + r.latency_s, &mut self.rng_sensor_link)
            {
                self.to_node.push(arrive, ToNode::Obs(r));
            }
        }
        if k.is_multiple_of(((UAV_RID_PERIOD_S / DT_S).round() as u64).max(1)) {
            self.uav_remote_id(world, sim);
        }
        self.uav_cameras(t, world, sim);
    }

    fn uav_remote_id(&mut self, world: &World, sim: &mut Sim) {
        for v in sim
            .vehicles
            .iter()
            .filter(|v| v.kind == VehicleKind::Uav && v.powered())
        {
            let mut heard = Vec::new();
            sensors::uav_rid_listen(
                world,
                &v.id,
                &v.pos,
                v.nav_error,
                &mut self.rng_rid,
                &mut heard,
            );
            for r in heard {
                // Down the vehicle link, like the camera's reports.
                if let Some(arrive) = sim.link.send(r.t + r.latency_s, &mut sim.rng_link) {
                    self.to_node.push(arrive, ToNode::Obs(r));
                }
            }
        }
    }

    fn uav_cameras(&mut self, t: f64, world: &World, sim: &mut Sim) {
        for (v, next) in sim.vehicles.iter().zip(self.eo_next.iter_mut()) {
            let Some(cue) = v.camera_cue() else {
                continue;
            };
            if t < *next {
                continue;
            }
            *next = t + EO_PERIOD_S;
            let mut seen = Vec::new();
            sensors::eo_look(
                world,
                &v.id,
                &v.pos,
                v.nav_error,
                &cue,
                &mut self.rng_eo,
                &mut seen,
            );
            for r in seen {
                // EO reports come down the vehicle link: a partition blinds the node to them.
                if let Some(arrive) = sim.link.send(r.t + r.latency_s, &mut sim.rng_link) {
                    self.to_node.push(arrive, ToNode::Obs(r));
                }
            }
        }
    }

    /// Everything due at the node by `t`: each sensor report (through the transport, if
    /// any) logged, consulted and its interpretations published; each vehicle status heard.
    fn deliver(&mut self, t: f64, cond: &Condition, sim: &mut Sim) -> Result<(), SimError> {
        while let Some(m) = self.to_node.pop_due(t) {
            match m {
                ToNode::Obs(r) => self.observe(t, cond, r, sim)?,
                ToNode::Status(rep) => sim.on_status(t, rep)?,
            }
        }
        Ok(())
    }

    fn observe(
        &mut self,
        t: f64,
        cond: &Condition,
        mut r: Report,
        sim: &mut Sim,
    ) -> Result<(), SimError> {
        // From here on the report carries its sensor's clock, as a real one does.
        let truth_t = r.t;
        r.t += cond.clock_offset(modality(&r.reading));
        if let Some(tr) = sim.transport.as_deref_mut() {
            match tr.carry(r.t, r.reading) {
                Some(reading) => r.reading = reading,
                None => return Ok(()),
            }
        }
        self.next_obs += 1;
        let id = ObsId(self.next_obs);
        self.observations.push(ObsLog {
            id,
            t_s: truth_t,
            arrived_s: t,
            modality: modality(&r.reading),
            truth: r.truth,
            stamped_s: r.t,
        });
        let obs = Observation {
            id,
            t: at(r.t),
            reading: r.reading,
        };
        self.read.push(scenario::SensorReport {
            id: self.next_obs,
            arrived: at(t),
            report: serde_json::to_value(&obs).unwrap_or_default(),
        });
        self.drafts.clear();
        self.panel.consult(&obs, &mut self.drafts);
        for d in self.drafts.drain(..) {
            if d.head.label() == "PossibleUAV" {
                sim.track_update(t, &d, r.t);
            }
            sim.publish(t, d)?;
        }
        Ok(())
    }

    /// Every vehicle's status report of the whole second, up the vehicle link.
    fn status_reports(&mut self, t: f64, sim: &mut Sim) {
        for i in 0..sim.vehicles.len() {
            let rep = sim.vehicles[i].report();
            if let Some(arrive) = sim.link.send(t, &mut sim.rng_link) {
                let carried = match sim.transport.as_deref_mut() {
                    Some(tr) => tr.status(t, rep),
                    None => Some(rep),
                };
                if let Some(rep) = carried {
                    self.to_node.push(arrive, ToNode::Status(rep));
                }
            }
        }
    }
}
