//! The live coordination node behind the console: a `node::Node` recording into the store,
//! fed the coastal case study's sensor reports (or a feed of the operator's) in real time or
//! `speed` times faster, and the operators' signed decisions. It runs on its own thread; the
//! web side reads the small snapshot it publishes after every change, reads the record's
//! events from a list it only ever appends to, and asks it everything else (a place's
//! tokens, a transition's state, a token's evidence) as commands, answered in bounded pages.
//!
//! Nothing runs while nothing happens: the thread sleeps until a command, the next sensor
//! report or the next token expiry is due, and publishes only when the record changed (issue
//! 19: with 50,000 live tokens it used to rebuild every token's JSON each second).

use crate::picture::{self, round1, str_of, Picture};
use crate::users::Role;
use authority::Key;
use serde_json::{json, Value};
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::PathBuf;
use std::sync::{mpsc, Arc, RwLock};
use std::time::{Duration, Instant};
use tbcspn::{EventBody, Span, Time, TokenId};

type Reply = tokio::sync::oneshot::Sender<Result<Value, (u16, String)>>;

/// What the web side asks the node.
#[derive(Debug)]
pub enum Cmd {
    Decide {
        threat: u64,
        approve: bool,
        reason: String,
        user: String,
        reply: Reply,
    },
    Evidence {
        token: u64,
        reply: Reply,
    },
    /// A page of a place's live tokens, with its recent history.
    Place {
        name: String,
        offset: usize,
        limit: usize,
        reply: Reply,
    },
    Transition {
        name: String,
        reply: Reply,
    },
    Control {
        control: Control,
        reply: Reply,
    },
    /// What an inspector's edit would make of the net: its diff, and whether it compiles
    /// and keeps every property of the deployment's input space (nothing is signed).
    NetCheck {
        edit: netspec::edit::TransitionEdit,
        reply: Reply,
    },
    /// An engineer's edit, signed with their key as a change request and put to the node,
    /// which admits, checks and applies it or records why not.
    NetChange {
        edit: netspec::edit::TransitionEdit,
        reason: String,
        user: String,
        reply: Reply,
    },
    /// The changes of the net applied while this console ran, each with its diff.
    NetChanges {
        reply: Reply,
    },
}

/// The input space a console's net changes are verified over: the case study's own schedule
/// (`verify/coastal-schedule.toml`), the one the shipped registry fixes (`change_space`).
pub const CHANGE_SPACE: &str = include_str!("../../../verify/coastal-schedule.toml");

/// Pause, step and resume the live node, in the habit of CPN Tools' simulator: paused, the
/// console's clock stands still and no sensor report is fed; a step feeds the next one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Control {
    Pause,
    Step,
    Resume,
}

/// What the console shows that is small enough to rebuild at every change.
#[derive(Clone, Debug, Default)]
pub struct Snapshot {
    pub version: u64,
    pub state: Value,
    pub net: Value,
    pub queue: Value,
    pub missions: Value,
    pub map: Value,
    pub tracks: Value,
    pub alerts: Vec<Value>,
    pub decisions: Vec<Value>,
}

/// One engine event as the record view searches it.
#[derive(Clone, Debug)]
pub struct Row {
    pub seq: u64,
    pub t: f64,
    pub kind: &'static str,
    /// Tokens it names (entered, bound, produced, expired, dropped).
    pub tokens: Vec<u64>,
    /// The event as JSON.
    pub json: Box<str>,
}

pub struct Shared {
    pub snapshot: RwLock<Snapshot>,
    /// Every engine event so far, appended at each change, never rebuilt.
    pub events: RwLock<Vec<Row>>,
    pub changed: tokio::sync::broadcast::Sender<u64>,
    /// Requests to the node thread, bounded ([`CMDS_MAX`]): a flood of requests is refused
    /// with 503, never queued without end.
    pub cmds: std::sync::Mutex<mpsc::SyncSender<Cmd>>,
    /// Set when the console replays a recorded store (read-only).
    pub replay: Option<Arc<crate::replay::Replay>>,
}

impl std::fmt::Debug for Shared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Shared")
    }
}

#[derive(Debug)]
pub struct LiveConfig {
    pub db: PathBuf,
    pub keys_dir: PathBuf,
    pub speed: f64,
    pub operators: Vec<(String, Role)>,
    /// Faults injected into the simulated executors (`scenario::COMPROMISED_UAV1`), or none.
    pub faults: scenario::FaultPlan,
    /// The operators' keys' period of validity (s of engine time: from, until).
    pub key_valid: (authority::Utc, authority::Utc),
    /// Sensor reports to feed instead of the case study's (input-event lines).
    pub inputs: Option<String>,
    /// Stream the picture to a TAK server.
    pub tak: Option<tak::Config>,
}

/// The console's TAK feed, and when each vehicle's state last changed (its event's time:
/// a vehicle standing still is not sent again until the keep-alive).
struct TakSide {
    live: tak::Live,
    vehicles: BTreeMap<String, (String, f64)>,
}

/// How long a zone stays drawn: the policy's zones hold for the console's life.
const ZONE_STALE_S: f64 = 365.0 * 86_400.0;
/// A vehicle not heard of for this long is drawn stale.
const VEHICLE_STALE_S: f64 = 2.0 * tak::KEEP_ALIVE_S;

/// Bounds on what one answer holds: a browser, or a script, never gets more than this.
pub const PAGE_MAX: usize = 200;
pub(crate) const TRACKS_MAX: usize = 300;
const HISTORY_MAX: usize = 200;
pub(crate) const MISSIONS_MAX: usize = 50;
const DECISIONS_MAX: usize = 200;
const ALERTS_MAX: usize = 200;
/// Requests waiting for the node thread at most (each HTTP request holds at most one).
pub const CMDS_MAX: usize = 256;
/// The node's own failures kept for the console (the latest; each is also on stderr).
const STORE_FAULTS_MAX: usize = 50;

const POLICY: &str = include_str!("../../../policies/coastal.toml");
const FLEET: &str = include_str!("../../../vehicles/fleet.toml");
const REGISTRY: &str = include_str!("../../../keys/registry.toml");
const SEA: &str = "[[-8000, 150], [8000, 150], [8000, 9000], [-8000, 9000]]";

/// Whether a file or directory may hold an operator's key: not a link, owned by this
/// process's user, and nobody else may write it (a directory) or read or write it (a key).
/// A key file planted by someone else, or left readable, is a key someone else may hold.
#[cfg(unix)]
fn private(path: &std::path::Path, dir: bool) -> Result<(), String> {
    use std::os::unix::fs::MetadataExt;
    let m = std::fs::symlink_metadata(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if m.file_type().is_symlink() {
        return Err(format!(
            "{}: is a symbolic link: refusing to follow it",
            path.display()
        ));
    }
    let me = std::fs::metadata("/proc/self").map(|p| p.uid()).ok();
    if me.is_some_and(|uid| uid != m.uid()) {
        return Err(format!(
            "{}: not owned by this user: refusing it",
            path.display()
        ));
    }
    let others = if dir { 0o022 } else { 0o077 };
    if m.mode() & others != 0 {
        return Err(format!(
            "{}: mode {:o} lets others {}: refusing it (chmod {} it)",
            path.display(),
            m.mode() & 0o777,
            if dir {
                "write in it"
            } else {
                "read or write it"
            },
            if dir { "700" } else { "600" },
        ));
    }
    Ok(())
}

#[cfg(not(unix))]
fn private(_: &std::path::Path, _: bool) -> Result<(), String> {
    Ok(())
}

/// The console's key directory, made (its owner's only) if it is not there, and checked
/// private.
fn key_dir(dir: &std::path::Path) -> Result<(), String> {
    if std::fs::symlink_metadata(dir).is_err() {
        let mut b = std::fs::DirBuilder::new();
        b.recursive(true);
        #[cfg(unix)]
        {
            use std::os::unix::fs::DirBuilderExt;
            b.mode(0o700);
        }
        b.create(dir)
            .map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    private(dir, true)
}

/// The file in a console's key directory that keeps the operators' key window it chose when
/// none was given: a console started again on its own store gets the same registry back
/// (outside review: a window that moved with every start made the node refuse the store as a
/// registry change).
const KEY_WINDOW_FILE: &str = "key-window";

/// The operators' key window: `given` when either end is (the other defaulting from `now`),
/// else the one this key directory kept, else 24 h before to 12 h after `now`, then kept.
pub fn key_window(
    dir: &std::path::Path,
    given: (Option<authority::Utc>, Option<authority::Utc>),
    now: authority::Utc,
) -> Result<(authority::Utc, authority::Utc), String> {
    let kept = dir.join(KEY_WINDOW_FILE);
    let defaults = |(from, until): (Option<authority::Utc>, Option<authority::Utc>)| {
        (
            from.unwrap_or(now.plus_secs(-86_400.0)),
            until.unwrap_or(now.plus_secs(12.0 * 3600.0)),
        )
    };
    if given.0.is_some() || given.1.is_some() {
        return Ok(defaults(given));
    }
    let saved = std::fs::read_to_string(&kept).ok().and_then(|t| {
        let mut l = t.lines().map(|x| authority::Utc::parse(x.trim()));
        Some((l.next()?.ok()?, l.next()?.ok()?))
    });
    let (from, until) = saved.unwrap_or_else(|| defaults((None, None)));
    key_dir(dir)?;
    std::fs::write(&kept, format!("{from}\n{until}\n"))
        .map_err(|e| format!("{}: {e}", kept.display()))?;
    Ok((from, until))
}

fn load_key(dir: &std::path::Path, name: &str, role: &str) -> Result<Key, String> {
    key_dir(dir)?;
    let path = dir.join(format!("{name}.key"));
    if std::fs::symlink_metadata(&path).is_ok() {
        private(&path, false)?;
        let text = std::fs::read_to_string(&path).map_err(|e| e.to_string())?;
        return Key::from_file(&text).map_err(|e| format!("{}: {e:?}", path.display()));
    }
    let key = Key::generate(&format!("{name}-console"), &format!("{role}/{name}"))
        .map_err(|e| format!("{e:?}"))?;
    crate::users::write_private(&path, &key.to_file()).map_err(|e| e.to_string())?;
    Ok(key)
}

/// The sensor reports of the case study, without the decisions bound for the net's authority
/// places: the operator decides here.
fn scenario_lines(spec: &netspec::NetSpec, inputs: Option<&str>) -> Vec<(f64, String)> {
    let text = inputs.unwrap_or_else(|| scenario::builtin("nominal").map_or("", |b| b.inputs));
    netspec::parse_inputs(text)
        .into_iter()
        .filter_map(Result::ok)
        .filter_map(|ev| {
            let d = ev.token?;
            spec.authority_for(d.head.topics())
                .is_none()
                .then(|| (ev.at.as_secs_f64(), netspec::draft_line(ev.at, &d)))
        })
        .collect()
}

/// The mission class the policy delegates (`[delegation] mission_class`): what the
/// console's operators are registered for and decide on.
fn policy_mission_class() -> Result<String, String> {
    let policy: toml::Value = toml::from_str(POLICY).map_err(|e| format!("policy: {e}"))?;
    policy
        .get("delegation")
        .and_then(|d| d.get("mission_class"))
        .and_then(toml::Value::as_str)
        .map(str::to_string)
        .ok_or_else(|| "policy: no [delegation] mission_class".to_string())
}

/// A token a place held, for its "over time" chart: from its time until it left (consumed,
/// expired) or, while it is there, until its expiry.
#[derive(Clone, Debug)]
struct Held {
    id: u64,
    label: String,
    t: f64,
    expiry: f64,
    left: Option<(f64, &'static str)>,
}

struct Live {
    node: node::Node,
    spec: netspec::NetSpec,
    keys: BTreeMap<String, Arc<Key>>,
    started: Instant,
    offset: f64,
    speed: f64,
    /// Set while paused: the console's clock, standing still.
    paused: Option<f64>,
    script: Vec<(f64, String)>,
    next: usize,
    nonce: u64,
    decisions: Vec<Value>,
    version: u64,
    faults: scenario::FaultPlan,
    /// Commands already handed to the simulated executors, and what their boards did.
    executed: BTreeSet<u64>,
    alerts: Vec<Value>,
    /// What the node could not do (a store that refused a write): shown, never swallowed.
    store_faults: Vec<String>,
    /// The mission type operators decide on: the policy's delegated mission class.
    mission_type: String,
    /// Engineers' keys: registered to change nets, and nothing else.
    engineer_keys: BTreeMap<String, Arc<Key>>,
    /// The changes of the net applied here, with their diffs, in order.
    changes: Vec<Value>,
    picture: Picture,
    history: History,
    /// Record events already turned into rows, history and notices.
    read: usize,
    /// The earliest expiry among the live tokens: when the clock must next move.
    next_expiry: f64,
    zones: Zones,
    area: authority::Polygon,
    fleet: Vec<Value>,
    /// Each vehicle's latest simulated flight: when its command was dispatched (s), and the
    /// executor's report with its samples.
    telemetry: BTreeMap<String, (f64, scenario::VehicleReport)>,
    /// While a vehicle moves the picture is republished each second (of engine time) until
    /// then; after it, nothing moves and nothing is done.
    moving_until: f64,
    published_at: f64,
    tak: Option<TakSide>,
}

/// Starts the node thread. Errors (a store that cannot be opened, a key that cannot be read)
/// are returned before anything is served.
pub fn start(cfg: LiveConfig) -> Result<Arc<Shared>, String> {
    let (tx, rx) = mpsc::sync_channel(CMDS_MAX);
    let (changed, _) = tokio::sync::broadcast::channel(64);
    let shared = Arc::new(Shared {
        snapshot: RwLock::new(Snapshot::default()),
        events: RwLock::new(Vec::new()),
        changed,
        cmds: std::sync::Mutex::new(tx),
        replay: None,
    });
    let (up_tx, up_rx) = mpsc::channel();
    let s = shared.clone();
    // The node (its store, its delivery callback) lives and dies on this thread.
    std::thread::Builder::new()
        .name("node".into())
        .spawn(move || match Live::open(cfg) {
            Ok(mut live) => {
                live.publish(&s);
                let _ = up_tx.send(Ok(()));
                live.run(rx, &s);
            }
            Err(e) => {
                let _ = up_tx.send(Err(e));
            }
        })
        .map_err(|e| e.to_string())?;
    up_rx
        .recv()
        .map_err(|_| "the node thread ended before starting".to_string())??;
    Ok(shared)
}

fn pos(v: Option<&tbcspn::Value>) -> Option<tbcspn::Position> {
    match v {
        Some(tbcspn::Value::Pos(p)) => Some(*p),
        _ => None,
    }
}

pub(crate) fn row(e: &tbcspn::Event) -> Row {
    let mut tokens = Vec::new();
    match &e.body {
        EventBody::TokenEntered { token, .. } | EventBody::TokenDropped { token, .. } => {
            tokens.push(token.id().0)
        }
        EventBody::Fired(f) => {
            tokens.extend(f.bound().map(|b| b.token.id().0));
            tokens.extend(f.produced().map(|(_, t)| t.id().0));
        }
        EventBody::Expired { token, .. } => tokens.push(token.0),
        EventBody::NotFired { prompted_by, .. } => tokens.extend(prompted_by.map(|t| t.0)),
        EventBody::NetChanged { left, .. } => tokens.extend(left.iter().map(|(t, _)| t.0)),
        EventBody::InputRejected { .. } | EventBody::BoundReached { .. } => {}
    }
    Row {
        seq: e.seq,
        t: e.t.as_secs_f64(),
        kind: e.body.kind(),
        tokens,
        json: serde_json::to_string(e).unwrap_or_default().into(),
    }
}

impl Live {
    fn open(cfg: LiveConfig) -> Result<Live, String> {
        let mission_type = policy_mission_class()?;
        let net = scenario::coastal_net().map_err(|e| e.to_string())?;
        let ConsoleKeys {
            registry,
            operators: keys,
            engineers: engineer_keys,
        } = console_keys(&cfg, &mission_type, &net)?;
        let (node, _) = node::Node::start(
            &cfg.db,
            "nets/coastal.toml",
            scenario::COASTAL_NET,
            &registry,
            Box::new(|_, _, _| true),
        )
        .map_err(|e| format!("{}: {e}", cfg.db.display()))?;
        let (spec, changes) = net_in_force(&node, net)?;
        let offset = node.engine().now().as_secs_f64();
        let script = scenario_lines(&spec, cfg.inputs.as_deref());
        // On a store that already holds a run, the script is not fed again.
        let next = if offset > 0.0 { script.len() } else { 0 };
        let zones = policy_zones()?;
        let area: authority::Polygon = toml::from_str::<toml::Value>(&format!("a = {SEA}"))
            .ok()
            .and_then(|v| v.get("a").cloned())
            .and_then(|a| a.try_into().ok())
            .ok_or("the console's area does not parse")?;
        let tak = match &cfg.tak {
            Some(c) => Some(TakSide {
                live: tak::Live::start(c, &spec, node.deployment().epoch.0)
                    .map_err(|e| format!("the TAK feed: {e}"))?,
                vehicles: BTreeMap::new(),
            }),
            None => None,
        };
        let fleet: toml::Value = toml::from_str(FLEET).map_err(|e| format!("fleet: {e}"))?;
        let fleet = fleet
            .get("vehicle")
            .and_then(|v| serde_json::to_value(v).ok())
            .and_then(|v| v.as_array().cloned())
            .unwrap_or_default();
        Ok(Live {
            node,
            spec,
            keys,
            started: Instant::now(),
            offset,
            speed: cfg.speed.max(0.01),
            paused: None,
            script,
            next,
            nonce: 0,
            decisions: Vec::new(),
            version: 0,
            faults: cfg.faults,
            executed: BTreeSet::new(),
            alerts: Vec::new(),
            store_faults: Vec::new(),
            mission_type,
            engineer_keys,
            changes,
            picture: Picture::default(),
            history: BTreeMap::new(),
            read: 0,
            next_expiry: f64::INFINITY,
            zones,
            area,
            fleet,
            telemetry: BTreeMap::new(),
            moving_until: f64::NEG_INFINITY,
            published_at: f64::NEG_INFINITY,
            tak,
        })
    }

    /// Hands new executor commands to the simulated vehicles (controller → safety board →
    /// motors); what their boards did is recorded and shown as alerts.
    fn execute_new(&mut self) {
        let commands: Vec<Arc<tbcspn::Token>> = self
            .spec
            .roles
            .commands
            .iter()
            .flat_map(|c| {
                self.spec
                    .places
                    .iter()
                    .flat_map(|p| self.node.engine().tokens_in(&p.name))
                    .filter(|t| t.label() == c.label)
                    .collect::<Vec<_>>()
            })
            .filter(|t| !self.executed.contains(&t.id().0))
            .collect();
        if commands.is_empty() {
            return;
        }
        self.executed.extend(commands.iter().map(|t| t.id().0));
        let refs: Vec<&Arc<tbcspn::Token>> = commands.iter().collect();
        let (reports, safety) = scenario::execute(&self.spec, &refs, self.faults, 1);
        for r in reports {
            let at = r.dispatched.as_secs_f64();
            let end = at + r.track.last().map_or(0.0, |s| s.0);
            self.moving_until = self.moving_until.max(end);
            self.telemetry.insert(r.vehicle.clone(), (at, r));
        }
        for e in &safety {
            let recorded = self.node.record_world(
                node::World::Safety,
                &serde_json::to_value(e).unwrap_or(Value::Null),
            );
            self.say(recorded, "record a safety board's intervention");
            self.alerts.push(picture::alert(e));
        }
        let excess = self.alerts.len().saturating_sub(ALERTS_MAX);
        self.alerts.drain(..excess);
    }

    fn now(&self) -> f64 {
        self.paused
            .unwrap_or_else(|| self.offset + self.started.elapsed().as_secs_f64() * self.speed)
    }

    /// How long the thread may sleep: until the next sensor report or token expiry is due
    /// (at most a minute, at least a millisecond).
    fn sleep(&self) -> Duration {
        if self.paused.is_some() {
            return Duration::from_secs(60);
        }
        let next_line = self.script.get(self.next).map_or(f64::INFINITY, |l| l.0);
        let mut due = next_line.min(self.next_expiry);
        if self.now() < self.moving_until {
            due = due.min(self.published_at + 1.0);
        }
        let wait = (due - self.now()) / self.speed;
        Duration::from_secs_f64(wait.clamp(0.001, 60.0))
    }

    fn feed_next(&mut self) -> bool {
        let Some((at, line)) = self.script.get(self.next).cloned() else {
            return false;
        };
        self.next += 1;
        if let Some(p) = self.paused.as_mut() {
            *p = p.max(at);
        }
        let fed = self.node.feed(&line).map(|_| ());
        self.say(fed, "feed a report");
        true
    }

    /// A failure of the node itself (its store refused a write, a recovery failed): on stderr
    /// and in the console's state, so an operator sees that the record is not being kept.
    fn say(&mut self, r: Result<(), node::NodeError>, doing: &str) {
        if let Err(e) = r {
            let line = format!("{:.1} s: could not {doing}: {e}", self.now());
            eprintln!("gswarm serve: {line}");
            self.store_faults.push(line);
            let excess = self.store_faults.len().saturating_sub(STORE_FAULTS_MAX);
            self.store_faults.drain(..excess);
        }
    }

    fn run(&mut self, rx: mpsc::Receiver<Cmd>, shared: &Shared) {
        loop {
            match rx.recv_timeout(self.sleep()) {
                Ok(cmd) => self.handle(cmd, shared),
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => return,
            }
            if self.paused.is_some() {
                continue;
            }
            let before = self.node.record().events().len();
            let now = self.now();
            while self.script.get(self.next).is_some_and(|l| l.0 <= now) {
                self.feed_next();
            }
            if now >= self.next_expiry {
                if let Some(at) = Time::from_secs_f64(now).filter(|t| *t > self.node.engine().now())
                {
                    let fed = self.node.feed(&netspec::advance_line(at)).map(|_| ());
                    self.say(fed, "advance the engine");
                }
            }
            if self.node.record().events().len() > before {
                // A console's feed is slow: each round is one commit, before it is shown.
                let flushed = self.node.flush();
                self.say(flushed, "commit to the store");
                self.publish(shared);
            } else if now < self.moving_until + 1.0 && now >= self.published_at + 1.0 {
                // Vehicles move: the picture follows them, the record does not change.
                self.publish(shared);
            } else if now >= self.next_expiry {
                // Nothing expired after all (the token had already left): look again.
                self.next_expiry = self.earliest_expiry();
            }
        }
    }

    fn handle(&mut self, cmd: Cmd, shared: &Shared) {
        match cmd {
            Cmd::Decide {
                threat,
                approve,
                reason,
                user,
                reply,
            } => {
                let r = self.decide(threat, approve, &reason, &user);
                // What the answer reports is already in the snapshot when it arrives.
                self.publish(shared);
                let _ = reply.send(r);
            }
            Cmd::Evidence { token, reply } => {
                let r = self
                    .node
                    .record()
                    .explain(TokenId(token))
                    .map(|e| serde_json::to_value(e).unwrap_or(Value::Null))
                    .ok_or((404, format!("no token #{token}")));
                let _ = reply.send(r);
            }
            Cmd::Place {
                name,
                offset,
                limit,
                reply,
            } => {
                let _ = reply.send(self.place(&name, offset, limit.min(PAGE_MAX)));
            }
            Cmd::Transition { name, reply } => {
                let _ = reply.send(self.transition(&name, shared));
            }
            Cmd::NetCheck { edit, reply } => {
                let _ = reply.send(self.net_check(&edit));
            }
            Cmd::NetChange {
                edit,
                reason,
                user,
                reply,
            } => {
                let r = self.net_change(&edit, &reason, &user);
                self.publish(shared);
                let _ = reply.send(r);
            }
            Cmd::NetChanges { reply } => {
                let _ = reply.send(Ok(json!(self.changes)));
            }
            Cmd::Control { control, reply } => {
                let now = self.now();
                match control {
                    Control::Pause => self.paused = Some(now),
                    Control::Resume => {
                        if let Some(at) = self.paused.take() {
                            self.offset = at;
                            self.started = Instant::now();
                        }
                    }
                    Control::Step => {
                        self.paused.get_or_insert(now);
                        if self.feed_next() {
                            let flushed = self.node.flush();
                            self.say(flushed, "commit to the store");
                        }
                    }
                }
                self.publish(shared);
                let _ = reply.send(Ok(json!({
                    "paused": self.paused.is_some(), "clock": self.now(),
                    "next_report": self.script.get(self.next).map(|l| l.0),
                })));
            }
        }
    }

    fn place(&self, name: &str, offset: usize, limit: usize) -> Result<Value, (u16, String)> {
        if !self.spec.places.iter().any(|p| p.name == name) {
            return Err((404, format!("no place `{name}`")));
        }
        let tokens = self.node.engine().tokens_in(name);
        let page: Vec<Value> = tokens
            .iter()
            .skip(offset)
            .take(limit)
            .map(|t| token_json(t))
            .collect();
        let history: Vec<Value> = self
            .history
            .get(name)
            .map(|h| {
                h.iter()
                    .map(|x| {
                        json!({"id": x.id, "label": x.label, "t": x.t, "expiry": x.expiry,
                        "left": x.left.map(|l| l.0), "how": x.left.map(|l| l.1)})
                    })
                    .collect()
            })
            .unwrap_or_default();
        Ok(json!({
            "place": name, "total": tokens.len(), "offset": offset, "tokens": page,
            "history": history,
        }))
    }

    fn transition(&self, name: &str, shared: &Shared) -> Result<Value, (u16, String)> {
        let t = self
            .spec
            .transitions
            .iter()
            .find(|t| t.name == name)
            .ok_or((404, format!("no transition `{name}`")))?;
        let why = match self.node.engine().why_not(&t.name) {
            Some(Ok(ids)) => {
                json!({"enabled": true, "tokens": ids.iter().map(|i| i.0).collect::<Vec<_>>()})
            }
            Some(Err(b)) => json!({"enabled": false, "blocked": b}),
            None => Value::Null,
        };
        let needle = format!("\"transition\":{}", json!(t.name));
        let recent: Vec<Value> = shared
            .events
            .read()
            .map(|rows| {
                rows.iter()
                    .rev()
                    .filter(|r| r.kind == "fired" && r.json.contains(&needle))
                    .take(10)
                    .filter_map(|r| serde_json::from_str(&r.json).ok())
                    .collect()
            })
            .unwrap_or_default();
        Ok(json!({
            "name": t.name, "doc": t.doc, "priority": t.priority, "guard": t.guard,
            "window": t.window.map(|w| json!({"rule": w.name(), "bound_s": w.bound().as_secs_f64()})),
            "inputs": t.inputs.iter().map(|a| &a.place).collect::<Vec<_>>(),
            "reads": t.reads.iter().map(|a| &a.place).collect::<Vec<_>>(),
            "inhibitors": t.inhibitors.iter().map(|i| &i.place).collect::<Vec<_>>(),
            "outputs": t.outputs.iter().map(|o| &o.place).collect::<Vec<_>>(),
            "output_text": self.output_text(&t.name),
            "net_version": self.node.engine().net_version(),
            "why_not": why, "recent": recent,
        }))
    }

    /// The transition's outputs as the net file in force writes them (place, label,
    /// confidence, ttl_s and payload expressions): what the inspector edits.
    fn output_text(&self, transition: &str) -> Value {
        let Ok(file) = toml::from_str::<toml::Value>(self.node.net_text()) else {
            return Value::Null;
        };
        file.get("transition")
            .and_then(toml::Value::as_array)
            .into_iter()
            .flatten()
            .find(|t| t.get("name").and_then(toml::Value::as_str) == Some(transition))
            .and_then(|t| t.get("output"))
            .and_then(|o| serde_json::to_value(o).ok())
            .unwrap_or(Value::Null)
    }

    /// The net the edit would make, with its diff against the net in force.
    fn edited(
        &self,
        edit: &netspec::edit::TransitionEdit,
    ) -> Result<(String, String), (u16, String)> {
        let before = self.node.net_text();
        let after = netspec::edit::apply(before, edit).map_err(|e| (422, e.to_string()))?;
        let version = self.node.engine().net_version();
        let diff = netspec::edit::unified(
            before,
            &after,
            &format!("net v{version}"),
            &format!("net v{} (proposed)", version + 1),
        );
        Ok((after, diff))
    }

    fn net_check(&self, edit: &netspec::edit::TransitionEdit) -> Result<Value, (u16, String)> {
        let (after, diff) = self.edited(edit)?;
        if after == self.node.net_text() {
            return Ok(json!({"ok": false, "why": "the edit changes nothing", "diff": ""}));
        }
        Ok(
            match node::check_change(&self.spec.roles, &after, CHANGE_SPACE) {
                Ok(_) => json!({"ok": true, "diff": diff,
                "why": "compiles, and every property of the deployment's input space holds"}),
                Err(r) => json!({"ok": false, "diff": diff, "why": r.why,
                "counterexample": r.counterexample}),
            },
        )
    }

    fn net_change(
        &mut self,
        edit: &netspec::edit::TransitionEdit,
        reason: &str,
        user: &str,
    ) -> Result<Value, (u16, String)> {
        let key = self
            .engineer_keys
            .get(user)
            .cloned()
            .ok_or((403, format!("{user} has no engineer's key")))?;
        let (after, diff) = self.edited(edit)?;
        // Issued at the node's clock, where the change applies (the console's may run ahead
        // of it between sensor reports).
        let now = self.node.engine().now();
        self.nonce += 1;
        let dep = self.node.deployment().clone();
        let change = authority::NetChange::sign(
            &key,
            &dep,
            self.node.net_text(),
            &after,
            CHANGE_SPACE,
            reason,
            &format!("{}/net-{}-{}", key.id, now.0, self.nonce),
            dep.utc(now),
        );
        let outcome = self
            .node
            .change_net(&change.to_json(), CHANGE_SPACE)
            .map_err(|e| (500, format!("the node could not record the change: {e}")))?;
        let (version, refused, counterexample) = match outcome {
            node::NetChangeOutcome::Applied { version } => {
                // The console shows the net in force: it compiled in the node already.
                if let Ok(spec) = netspec::parse_net("net", &after) {
                    self.spec = spec;
                }
                (Some(version), None, None)
            }
            node::NetChangeOutcome::Refused {
                why,
                counterexample,
            } => (None, Some(why), counterexample),
        };
        let mut entry = change_json(&node::explain::NetHistoryEntry {
            seq: 0,
            t_us: now.0,
            applied: version,
            refused,
            change: Some(change),
            diff,
        });
        entry["transition"] = json!(edit.transition);
        entry["counterexample"] = json!(counterexample);
        self.changes.push(entry.clone());
        Ok(entry)
    }

    /// The authority place whose declared subjects hold `threat`, and the token.
    fn subject(&self, threat: u64) -> Option<(netspec::AuthorityInfo, Arc<tbcspn::Token>)> {
        self.spec.roles.authority.iter().find_map(|a| {
            a.subjects
                .iter()
                .flat_map(|p| self.node.engine().tokens_in(p))
                .find(|t| t.id().0 == threat)
                .map(|t| (a.clone(), t))
        })
    }

    /// What the firings since record event `before` that took a token of `place` produced
    /// (a decision's own firing: a mission; for a resolved conflict, its CandidateTarget or
    /// ConfirmedCivilian).
    fn produced_since(&self, before: usize, place: &str) -> Vec<String> {
        self.node.record().events()[before..]
            .iter()
            .filter_map(|e| match &e.body {
                EventBody::Fired(f)
                    if f.bound()
                        .any(|b| b.arc == tbcspn::ArcKind::Input && b.place == place) =>
                {
                    Some(
                        f.produced()
                            .map(|(_, t)| format!("{} #{}", t.label(), t.id().0)),
                    )
                }
                _ => None,
            })
            .flatten()
            .collect()
    }

    /// The mission type a decision on `tok` is taken under: the one the net decides its
    /// subject place under, else the console's policy class.
    fn mission_type_for(&self, tok: &tbcspn::Token) -> &str {
        match self.spec.decision_for(tok.label()) {
            Some((_, _, [first, ..])) => first,
            _ => &self.mission_type,
        }
    }

    /// The signed line of a decision on `tok`, as the gate will read it.
    fn decision_line(
        &mut self,
        key: &Key,
        place: &netspec::AuthorityInfo,
        tok: &tbcspn::Token,
        approve: bool,
        reason: &str,
        now: Time,
    ) -> String {
        self.nonce += 1;
        // Signed for this very threat token in this node's deployment: the gate checks the
        // scope against the threat's own position.
        let grant = authority::grant_for(
            tok,
            authority::evidence_digest_in(self.node.record(), tok),
            self.node.deployment(),
            if approve { "approve" } else { "deny" },
            self.mission_type_for(tok),
            reason,
            self.node.deployment().utc(now),
            self.node.deployment().utc(now.plus(Span(120_000_000))),
            &format!("{}/{}-{}", key.id, now.0, self.nonce),
        );
        let draft = authority::sign_as(key, &grant, &place.label, &place.topic, vec![]);
        netspec::draft_line(now, &draft)
    }

    fn decide(
        &mut self,
        threat: u64,
        approve: bool,
        reason: &str,
        user: &str,
    ) -> Result<Value, (u16, String)> {
        let key = self
            .keys
            .get(user)
            .cloned()
            .ok_or((403, format!("{user} has no signing key")))?;
        let (place, tok) = self.subject(threat).ok_or((
            409,
            format!("#{threat} is not a live token awaiting a decision"),
        ))?;
        if let Some(d) = self
            .decisions
            .iter()
            .find(|d| d["threat"] == threat && d["refused"].is_null())
        {
            return Err((
                409,
                format!(
                    "#{threat} was decided already: {} by {} at {} s",
                    d["decision"].as_str().unwrap_or("?"),
                    d["user"].as_str().unwrap_or("?"),
                    d["t"]
                ),
            ));
        }
        if place.topic.is_empty() {
            return Err((500, format!("authority place {} has no topic", place.place)));
        }
        let now = Time::from_secs_f64(self.now())
            .unwrap_or(Time::ZERO)
            .max(self.node.engine().now());
        let target = str_of(tok.payload().get("target"));
        let line = self.decision_line(&key, &place, &tok, approve, reason, now);
        let before = self.node.record().events().len();
        let missions = self
            .node
            .feed(&line)
            .map_err(|e| (500, format!("the node refused the line: {e}")))?;
        // A decision is recorded durably before the operator is told it was taken.
        self.node
            .flush()
            .map_err(|e| (500, format!("the node could not record the decision: {e}")))?;
        let refused = self.node.record().events()[before..]
            .iter()
            .find_map(|e| match &e.body {
                EventBody::InputRejected { reason, .. } => Some(reason.clone()),
                EventBody::TokenDropped {
                    reason: tbcspn::DropReason::Unauthorised { detail, .. },
                    ..
                } => Some(format!("authorisation refused: {detail}")),
                _ => None,
            });
        let produced = self.produced_since(before, &place.place);
        // Admitted is not used: a decision the net cannot use (outside a transition's
        // window, say) is said so, with the engine's reason, not shown as a success.
        let unused = (approve && refused.is_none() && produced.is_empty()).then(|| {
            let engine = self.node.engine();
            self.spec
                .transitions
                .iter()
                .filter(|t| {
                    t.inputs
                        .iter()
                        .chain(&t.reads)
                        .any(|a| a.place == place.place)
                })
                .map(|t| match engine.why_not(&t.name) {
                    Some(Err(b)) => format!(
                        "{}: {}",
                        t.name,
                        serde_json::to_string(&b).unwrap_or_default()
                    ),
                    Some(Ok(_)) => format!("{}: enabled, not yet fired", t.name),
                    None => t.name.clone(),
                })
                .collect::<Vec<_>>()
                .join("; ")
        });
        let entry = json!({
            "unused": unused,
            "t": round1(now.as_secs_f64()), "user": user, "threat": threat, "target": target,
            "decision": if approve { "approve" } else { "deny" }, "reason": reason,
            "key": key.id, "fingerprint": fingerprint(&key.public_hex()),
            "missions": missions, "refused": refused, "produced": produced,
            "mission_type": self.mission_type_for(&tok),
        });
        self.push_decision(entry.clone());
        match refused {
            Some(why) => Err((422, why)),
            None => Ok(entry),
        }
    }

    fn push_decision(&mut self, d: Value) {
        self.decisions.push(d);
        let excess = self.decisions.len().saturating_sub(DECISIONS_MAX);
        self.decisions.drain(..excess);
    }

    /// What approving `tok` would dispatch now: the net run on a copy of its present state
    /// with a signed approval (never recorded, never fed to the node itself).
    fn preview(&mut self, tok: &tbcspn::Token) -> Value {
        let Some(key) = self.keys.values().next().cloned() else {
            return json!({"error": "no operator key to sign a preview with"});
        };
        let Some((place, _)) = self.subject(tok.id().0) else {
            return Value::Null;
        };
        let now = Time::from_secs_f64(self.now())
            .unwrap_or(Time::ZERO)
            .max(self.node.engine().now());
        let line = self.decision_line(&key, &place, tok, true, "preview", now);
        let mut copy = self.node.engine().clone();
        copy.clear_events();
        let mut out = Vec::new();
        if let Some(Ok(ev)) = netspec::parse_inputs(&line).pop() {
            if let Some(d) = ev.token {
                let _ = copy.inject(ev.at, d);
            }
        }
        let roles = &self.spec.roles;
        for e in copy.take_events() {
            if let EventBody::Fired(f) = &e.body {
                let decided = f
                    .bound()
                    .any(|b| b.arc == tbcspn::ArcKind::Input && b.place == place.place);
                for (_, t) in f.produced() {
                    let (vehicle, to) = if let Some(k) = roles.task(t.label()) {
                        (
                            str_of(t.payload().get(k.vehicle.as_str())),
                            t.payload().iter().find_map(|(_, v)| pos(Some(v))),
                        )
                    } else if roles.is_mission(t.label()) || decided {
                        (String::new(), pos(t.payload().get("pos")))
                    } else {
                        continue;
                    };
                    out.push(json!({
                        "label": t.label(), "vehicle": vehicle,
                        "role": str_of(t.payload().get("role")),
                        "to": to.map(|p| [p.e_m.round(), p.n_m.round(), p.u_m.round()]),
                    }));
                }
            }
            if let EventBody::TokenDropped { reason, .. } = &e.body {
                out.push(json!({"refused": format!("{reason:?}")}));
            }
        }
        Value::Array(out)
    }

    /// Reads the record's new events: rows for the record view, the picture, each place's
    /// history, and a notice for every subject that expired with no decision.
    fn absorb(&mut self, shared: &Shared) {
        let events = self.node.record().events();
        let new = &events[self.read.min(events.len())..];
        let rows: Vec<Row> = new.iter().map(row).collect();
        let subjects: BTreeSet<&str> = self.spec.roles.subject_places().collect();
        let mut unanswered = Vec::new();
        for e in new {
            match &e.body {
                EventBody::TokenEntered { token, places } => {
                    for p in places {
                        held(&mut self.history, p, token);
                    }
                }
                EventBody::Fired(f) => {
                    for b in f.bound() {
                        if b.arc == tbcspn::ArcKind::Input {
                            left(
                                &mut self.history,
                                b.place,
                                b.token.id().0,
                                e.t.as_secs_f64(),
                                "consumed",
                            );
                        }
                    }
                    for (p, t) in f.produced() {
                        held(&mut self.history, p, t);
                    }
                }
                EventBody::Expired {
                    token,
                    label,
                    place,
                } => {
                    left(
                        &mut self.history,
                        place,
                        token.0,
                        e.t.as_secs_f64(),
                        "expired",
                    );
                    let answered = self.decisions.iter().any(|d| d["threat"] == token.0);
                    if subjects.contains(&**place) && !answered {
                        unanswered.push(json!({
                            "t": round1(e.t.as_secs_f64()), "user": "", "threat": token.0,
                            "label": &**label, "decision": "not answered",
                            "reason": "expired with no decision", "missions": [],
                        }));
                    }
                }
                _ => {}
            }
        }
        if let Err(e) = self.picture.follow(&self.spec, self.node.net_versions()) {
            eprintln!(
                "gswarm serve: the console's picture reads by the net before the change: {e}"
            );
        }
        self.picture.update(self.node.record(), &self.spec);
        self.read = events.len();
        for d in unanswered {
            let recorded = self.node.record_world(
                node::World::Agent,
                &json!({"agent": "console", "act": "not_answered", "decision": d}),
            );
            self.say(recorded, "record an unanswered decision");
            self.push_decision(d);
        }
        if let Ok(mut all) = shared.events.write() {
            all.extend(rows);
        }
    }

    fn earliest_expiry(&self) -> f64 {
        self.spec
            .places
            .iter()
            .flat_map(|p| self.node.engine().tokens_in(&p.name))
            .map(|t| t.expiry().as_secs_f64())
            .fold(f64::INFINITY, f64::min)
    }

    fn publish(&mut self, shared: &Shared) {
        self.published_at = self.now();
        self.execute_new();
        self.absorb(shared);
        // What the console recorded beside the net (board interventions, unanswered
        // decisions) is durable before it is shown.
        let flushed = self.node.flush();
        self.say(flushed, "commit to the store");
        self.next_expiry = self.earliest_expiry();
        // Read once for both: finding the fleet reads every live token.
        let vehicles = self.vehicles();
        self.feed_tak(&vehicles);
        self.version += 1;
        let snap = self.snapshot(vehicles);
        if let Ok(mut s) = shared.snapshot.write() {
            *s = snap;
        }
        let _ = shared.changed.send(self.version);
    }

    /// The picture to the TAK server: tracks and missions from the record, the vehicles as
    /// the console shows them, the policy's zones.
    fn feed_tak(&mut self, vehicles: &[Value]) {
        let now = self.now();
        let Some(t) = self.tak.as_mut() else { return };
        let mut more: Vec<bridges::cot::Entity> = vehicles
            .iter()
            .filter_map(|v| vehicle_entity(v, now, &mut t.vehicles))
            .collect();
        more.extend(
            self.zones
                .iter()
                .map(|(name, kind, poly)| bridges::cot::Entity::Zone {
                    name: name.clone(),
                    kind: kind.clone(),
                    polygon: poly.0.clone(),
                    t_s: 0.0,
                    stale_s: ZONE_STALE_S,
                }),
        );
        if let Err(e) = t.live.follow(self.node.net_versions()) {
            eprintln!("gswarm serve: the TAK picture reads by the net before the change: {e}");
        }
        // The console's clock runs `speed` times, stands still while paused, and resumes a
        // store where it stopped: a TAK server judges staleness by the wall clock.
        t.live.keep_to_wall(now, self.speed);
        t.live.publish(self.node.record(), more, now);
        if let Some(line) = t.live.notice() {
            eprintln!("gswarm serve: {line}");
        }
    }

    fn zone_check(&self, p: Option<tbcspn::Position>) -> Value {
        let Some(p) = p else {
            return json!({"ok": false, "text": "no position: the zones cannot be checked"});
        };
        let inside: Vec<Value> = self
            .zones
            .iter()
            .filter(|(_, _, poly)| poly.contains(p.e_m, p.n_m))
            .map(|(name, kind, _)| json!({"zone": name, "kind": kind}))
            .collect();
        let in_area = self.area.contains(p.e_m, p.n_m);
        let ok = inside.is_empty() && in_area;
        let text = if !inside.is_empty() {
            format!(
                "inside {}: engagement not permitted",
                inside
                    .iter()
                    .map(|z| format!(
                        "{} ({})",
                        z["zone"].as_str().unwrap_or(""),
                        z["kind"].as_str().unwrap_or("")
                    ))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        } else if !in_area {
            "outside the area the operators' keys are registered for: the gate will refuse".into()
        } else {
            "outside every restricted zone, inside the authorised area".into()
        };
        json!({"ok": ok, "zones": inside, "in_area": in_area, "text": text})
    }

    /// The tokens the firing that formed `t` read without taking (for a HeldConflict, the
    /// civilian traffic it conflicts with), each with the sensor reports it rests on.
    fn held_against(&self, t: &tbcspn::Token) -> Vec<Value> {
        let record = self.node.record();
        let Some(firing) = record.firing_of(t.id()) else {
            return Vec::new();
        };
        firing
            .bound()
            .filter(|b| b.arc == tbcspn::ArcKind::Read)
            .map(|b| {
                let reports: Vec<Value> = record
                    .explain(b.token.id())
                    .map(|e| {
                        e.inputs()
                            .iter()
                            .map(|i| json!({"label": i.label(), "source": i.source(), "payload": i.payload()}))
                            .collect()
                    })
                    .unwrap_or_default();
                json!({
                    "id": b.token.id().0, "label": b.token.label(), "place": b.place,
                    "expiry": round1(b.token.expiry().as_secs_f64()),
                    "payload": b.token.payload(), "reports": reports,
                })
            })
            .collect()
    }

    fn queue(&mut self) -> Vec<Value> {
        let now = self.now();
        let subjects: Vec<Arc<tbcspn::Token>> = self
            .spec
            .roles
            .authority
            .iter()
            .flat_map(|a| a.subjects.clone())
            .flat_map(|p| self.node.engine().tokens_in(&p))
            .collect();
        let mut out = Vec::new();
        for t in subjects {
            let evidence = self.node.record().explain(t.id());
            let inputs: Vec<Arc<tbcspn::Token>> = evidence
                .as_ref()
                .map(|e| e.inputs().into_iter().cloned().collect())
                .unwrap_or_default();
            let last_seen = inputs
                .iter()
                .map(|i| i.t().as_secs_f64())
                .fold(f64::NEG_INFINITY, f64::max);
            let last_fix = inputs
                .iter()
                .filter_map(|i| pos(i.payload().get("pos")).map(|p| (i.t(), p)))
                .max_by_key(|(t, _)| *t)
                .map(|(_, p)| p);
            let at = pos(t.payload().get("pos")).or(last_fix);
            let preview = self.preview(&t);
            let id = t.id().0;
            out.push(json!({
                "id": id, "label": t.label(), "target": str_of(t.payload().get("target")),
                "confidence": round2(t.confidence()), "t": round1(t.t().as_secs_f64()),
                "expiry": round1(t.expiry().as_secs_f64()),
                "expires_in_s": round1(t.expiry().as_secs_f64() - now),
                "evidence_last_seen": last_seen.is_finite().then(|| round1(last_seen)),
                "evidence_age_s": last_seen.is_finite().then(|| round1(now - last_seen)),
                "sensors": inputs.iter().map(|i| i.source().to_string()).collect::<BTreeSet<_>>(),
                "pos": at.map(|p| [p.e_m.round(), p.n_m.round(), p.u_m.round()]),
                "zone_check": self.zone_check(at),
                "preview": preview,
                "mission_type": self.mission_type_for(&t),
                "held_against": self.held_against(&t),
                "evidence": evidence.map(|e| serde_json::to_value(e).unwrap_or(Value::Null)),
                "decisions": self.decisions.iter().filter(|d| d["threat"] == id).cloned().collect::<Vec<_>>(),
            }));
        }
        out
    }

    fn snapshot(&mut self, vehicles: Vec<Value>) -> Snapshot {
        let queue = self.queue();
        let now = self.now();
        let engine = self.node.engine();
        let record = self.node.record();
        let last_firing = record.events().iter().rev().find_map(|e| match &e.body {
            EventBody::Fired(f) => {
                Some(json!({"transition": &**f.transition(), "seq": e.seq, "t": e.t.as_secs_f64()}))
            }
            _ => None,
        });
        let mut counts = serde_json::Map::new();
        for p in &self.spec.places {
            counts.insert(p.name.clone(), json!(engine.tokens_in(&p.name).len()));
        }
        let enabled: Vec<&str> = self
            .spec
            .transitions
            .iter()
            .filter(|t| matches!(engine.why_not(&t.name), Some(Ok(_))))
            .map(|t| t.name.as_str())
            .collect();
        let missions = missions_json(&self.spec, record, MISSIONS_MAX);
        let stage = |place: &str| stage_of_place(&self.spec, place);
        let (tracks_total, tracks) = self.picture.table(now, TRACKS_MAX, &stage);
        let utc = Time::from_secs_f64(now)
            .map(|t| self.node.deployment().utc(t).to_string())
            .unwrap_or_default();
        let blocked = self.node.store_blocked();
        let state = json!({
            "now": engine.now().as_secs_f64(), "clock": now, "speed": self.speed,
            "paused": self.paused.is_some(), "utc": utc,
            "epoch_us": self.node.deployment().epoch.0,
            "version": self.version, "head": self.node.head().0,
            "counts": counts, "enabled": enabled, "last_firing": last_firing,
            "events": record.events().len(),
            "awaiting": queue.len(), "missions": missions.len(),
            "alerts": self.alerts.len(), "tracks": tracks_total,
            "store_faults": self.store_faults,
            "store_blocked": {"retries": blocked.0, "now": blocked.1},
            // What the TAK picture lacks while it is full (`tak::Live::full_picture`): shown
            // on the page, not only on the server's stderr.
            "tak_full": self.tak.as_ref().and_then(|t| t.live.full_picture()),
            // How the TAK feed maps engine time to UTC now (`Site::keep_to_wall`).
            "tak_clock": self.tak.as_ref().map(|t| json!({
                "epoch_us": t.live.site.epoch_us, "rate": t.live.site.rate,
            })),
            "next_report": self.script.get(self.next).map(|l| l.0),
        });
        Snapshot {
            version: self.version,
            state,
            net: net_json(&self.spec),
            queue: Value::Array(queue),
            missions: Value::Array(missions),
            map: map_json(&self.zones, vehicles, tracks_total),
            tracks: Value::Array(tracks),
            alerts: self.alerts.clone(),
            decisions: self.decisions.clone(),
        }
    }

    /// The fleet: each vehicle at its base with what it is doing: its live task or command,
    /// or what its board last did if that took it out of its task (CUT, LAND, FREEZE).
    fn vehicles(&self) -> Vec<Value> {
        let now = self.now();
        let engine = self.node.engine();
        let roles = &self.spec.roles;
        let vehicle_field = roles
            .tasks
            .first()
            .map_or("vehicle", |k| k.vehicle.as_str());
        let mut tasks: BTreeMap<String, Vec<Value>> = BTreeMap::new();
        for t in self
            .spec
            .places
            .iter()
            .flat_map(|p| engine.tokens_in(&p.name))
        {
            let (vehicle, to) = if let Some(k) = roles.task(t.label()) {
                (
                    str_of(t.payload().get(k.vehicle.as_str())),
                    t.payload().iter().find_map(|(_, v)| pos(Some(v))),
                )
            } else if let Some(c) = roles.command(t.label()) {
                (
                    str_of(t.payload().get(vehicle_field)),
                    pos(t.payload().get(c.goal.as_str())),
                )
            } else {
                continue;
            };
            let mission = roles
                .tasks
                .iter()
                .map(|k| str_of(t.payload().get(k.mission.as_str())))
                .find(|m| !m.is_empty())
                .unwrap_or_default();
            tasks.entry(vehicle).or_default().push(json!({
                "label": t.label(), "role": str_of(t.payload().get("role")),
                "command": str_of(t.payload().get("command")), "mission_id": mission,
                "to": to.map(|p| [p.e_m.round(), p.n_m.round(), p.u_m.round()]),
            }));
        }
        self.fleet
            .iter()
            .map(|v| {
                let id = v["id"].as_str().unwrap_or("").to_string();
                let mine = || self.alerts.iter().rev().filter(|a| a["vehicle"] == id.as_str());
                let alert = mine().next();
                // A board that cut (landed, froze) the vehicle has taken it out of its task,
                // whatever it clamped after: a cut motor stays cut.
                let overridden = mine()
                    .filter_map(|a| a["action"].as_str())
                    .find(|a| picture::overrides(a));
                let ts = tasks.remove(&id).unwrap_or_default();
                let mode = match (overridden, ts.first()) {
                    (Some(a), _) => a.to_string(),
                    (None, Some(t)) => {
                        let r = t["role"].as_str().unwrap_or("");
                        if r.is_empty() { t["command"].as_str().unwrap_or("tasked").to_string() } else { r.to_string() }
                    }
                    (None, None) => "idle".to_string(),
                };
                let base = [
                    v["base"][0].as_f64().unwrap_or(0.0),
                    v["base"][1].as_f64().unwrap_or(0.0),
                ];
                let flight = self.telemetry.get(&id).map(|(at, r)| flight(*at, r, base, now));
                let (pos, source, state) = match &flight {
                    Some(f) => (json!(f.pos), "the simulated executor's flight (dispatched command, its board in the loop)", f.state),
                    None => (json!([base[0], base[1], 0.0]), "its base: no command yet", "at base"),
                };
                json!({
                    "id": id, "kind": v["kind"], "base": v["base"], "pos": pos,
                    "position_source": source, "state": state,
                    "speed_mps": flight.as_ref().map(|f| round1(f.speed_mps)),
                    "course_deg": flight.as_ref().and_then(|f| f.course_deg).map(round1),
                    "battery": "not modelled by the simulated executors",
                    "link": "in process (the console's executors are simulated beside the node)",
                    "mode": mode, "overridden": overridden, "alert": alert, "tasks": ts,
                })
            })
            .collect()
    }
}

/// A vehicle as the console shows it, as a picture entity: its time is when its state
/// (position, mode, board) last changed, moved on by the keep-alive.
fn vehicle_entity(
    v: &Value,
    now: f64,
    since: &mut BTreeMap<String, (String, f64)>,
) -> Option<bridges::cot::Entity> {
    let id = v["id"].as_str()?.to_string();
    let p = |i: usize| v["pos"][i].as_f64().unwrap_or(0.0);
    let pos = tbcspn::Position {
        e_m: p(0),
        n_m: p(1),
        u_m: p(2),
    };
    let board = v["alert"]["action"]
        .as_str()
        .unwrap_or("nominal")
        .to_string();
    let mode = v["mode"].as_str().unwrap_or("").to_string();
    let state = format!(
        "{:?} {mode} {board} {}",
        [pos.e_m, pos.n_m, pos.u_m],
        v["state"]
    );
    let t_s = match since.get(&id) {
        Some((s, t)) if *s == state && now - t < tak::KEEP_ALIVE_S => *t,
        _ => now,
    };
    since.insert(id.clone(), (state, t_s));
    let speed = v["speed_mps"].as_f64().unwrap_or(0.0);
    let course = v["course_deg"].as_f64();
    Some(bridges::cot::Entity::Vehicle {
        ground: v["kind"] == "ugv",
        pos,
        motion: course.filter(|_| speed > 0.0).map(|c| (c, speed)),
        t_s,
        stale_s: t_s + VEHICLE_STALE_S,
        account: bridges::cot::Account {
            label: v["state"].as_str().unwrap_or("").to_string(),
            mode: Some(mode),
            battery: v["battery"].as_str().map(str::to_string),
            board: Some(board),
            ..bridges::cot::Account::default()
        },
        id,
    })
}

/// The newest `limit` missions of the record, each with who authorised it and its evidence.
pub(crate) fn missions_json(
    spec: &netspec::NetSpec,
    record: &tbcspn::Record,
    limit: usize,
) -> Vec<Value> {
    let mut all: Vec<(&Arc<tbcspn::Token>, &String)> = spec
        .roles
        .missions
        .iter()
        .flat_map(|(label, id_field)| {
            record
                .tokens_labelled(label)
                .into_iter()
                .map(move |m| (m, id_field))
        })
        .collect();
    all.sort_by_key(|(m, _)| std::cmp::Reverse(m.id()));
    all.into_iter()
        .take(limit)
        .map(|(m, id_field)| {
            json!({
                "id": m.id().0, "mission_id": str_of(m.payload().get(id_field.as_str())),
                "target": str_of(m.payload().get("target")),
                "authorised_by": str_of(m.payload().get("authorised_by")),
                "t": round1(m.t().as_secs_f64()),
                "evidence": record.explain(m.id()).map(|e| serde_json::to_value(e).unwrap_or(Value::Null)),
            })
        })
        .collect()
}

/// A token as the place inspector shows it.
pub(crate) fn token_json(t: &tbcspn::Token) -> Value {
    json!({
        "id": t.id().0, "label": t.label(), "source": t.source(),
        "confidence": t.confidence(), "t": t.t().as_secs_f64(),
        "ttl": t.ttl().as_secs_f64(), "expiry": t.expiry().as_secs_f64(),
        "payload": serde_json::to_value(t.payload()).unwrap_or(Value::Null),
        "provenance": t.provenance().iter().map(|p| p.0).collect::<Vec<_>>(),
    })
}

pub(crate) type Zones = Vec<(String, String, authority::Polygon)>;

/// The map's frame, zones and sensors, with the vehicles and the number of tracks.
pub(crate) fn map_json(zones: &Zones, vehicles: Vec<Value>, tracks_total: usize) -> Value {
    json!({
        "frame": "metres east / north of the coordination site; shoreline at n = 0, sea to the north",
        "coastline": [[-8000, 0], [8000, 0]],
        "sensors": [
            {"name": "radar/coastal-1", "kind": "radar", "pos": [0, 0]},
            {"name": "rf/passive-1", "kind": "rf", "pos": [0, 0]},
        ],
        "zones": zones.iter().map(|(name, kind, poly)| json!({"name": name, "kind": kind, "polygon": poly})).collect::<Vec<_>>(),
        "vehicles": vehicles,
        "tracks_total": tracks_total,
    })
}

/// The policy's zones: name, kind, polygon.
pub(crate) fn policy_zones() -> Result<Zones, String> {
    let policy: toml::Value = toml::from_str(POLICY).map_err(|e| format!("policy: {e}"))?;
    Ok(policy
        .get("zone")
        .and_then(toml::Value::as_array)
        .map(|zs| {
            zs.iter()
                .filter_map(|z| {
                    let poly: authority::Polygon = z.get("polygon")?.clone().try_into().ok()?;
                    Some((
                        z.get("name")?.as_str()?.to_string(),
                        z.get("kind")?.as_str()?.to_string(),
                        poly,
                    ))
                })
                .collect()
        })
        .unwrap_or_default())
}

pub(crate) fn net_json(spec: &netspec::NetSpec) -> Value {
    json!({
        "name": spec.name,
        "places": spec.places.iter().map(|p| json!({"name": p.name, "doc": p.doc, "topics": p.topics.iter().map(|t| &t.0).collect::<Vec<_>>()})).collect::<Vec<_>>(),
        "transitions": spec.transitions.iter().map(|t| json!({
            "name": t.name,
            "inputs": t.inputs.iter().map(|a| &a.place).collect::<Vec<_>>(),
            "reads": t.reads.iter().map(|a| &a.place).collect::<Vec<_>>(),
            "inhibitors": t.inhibitors.iter().map(|i| &i.place).collect::<Vec<_>>(),
            "outputs": t.outputs.iter().map(|o| &o.place).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
    })
}

/// The stage of a track whose furthest token is in `place`: read, as the TAK feed reads a
/// track's affiliation, from where the net put it and never from the label a report claims.
pub(crate) fn stage_of_place(spec: &netspec::NetSpec, place: &str) -> &'static str {
    let roles = &spec.roles;
    let mut into = spec
        .transitions
        .iter()
        .flat_map(|t| &t.outputs)
        .filter(|o| o.place == place)
        .peekable();
    if into.clone().any(|o| roles.is_mission(&o.label)) {
        "mission"
    } else if roles.is_subject_place(place) {
        "subject"
    } else if into.peek().is_some() {
        "evidence"
    } else {
        "observation"
    }
}

/// The console's signing keys and the registry its node admits them under.
struct ConsoleKeys {
    registry: String,
    operators: BTreeMap<String, Arc<Key>>,
    engineers: BTreeMap<String, Arc<Key>>,
}

/// Each operator's key, registered for every kind of decision the net takes (an
/// interception, the resolution of a held conflict) in the console's area, and each
/// engineer's, registered to change nets and decide nothing; viewers have none.
fn console_keys(
    cfg: &LiveConfig,
    mission_type: &str,
    net: &netspec::NetSpec,
) -> Result<ConsoleKeys, String> {
    let mut decided: Vec<String> = vec![mission_type.to_string()];
    for m in net
        .roles
        .authority
        .iter()
        .flat_map(|a| a.decided_as.iter().flat_map(|(_, m)| m))
    {
        if !decided.contains(m) {
            decided.push(m.clone());
        }
    }
    let mut out = ConsoleKeys {
        registry: REGISTRY.to_string(),
        operators: BTreeMap::new(),
        engineers: BTreeMap::new(),
    };
    let (from, until) = cfg.key_valid;
    for (name, role) in &cfg.operators {
        let (holder, scope) = match role {
            Role::Engineer => (
                "engineer",
                "mission_types = []\nnet_changes = true".to_string(),
            ),
            Role::Operator => (
                "operator",
                format!("mission_types = {decided:?}\narea = {SEA}"),
            ),
            Role::Viewer => continue,
        };
        let key = load_key(&cfg.keys_dir, name, holder)?;
        out.registry.push_str(&format!(
            "\n# Console {holder} {name}.\n[[key]]\nid = \"{}\"\nholder = \"{}\"\npublic = \"{}\"\n{scope}\nvalid_from = \"{from}\"\nvalid_until = \"{until}\"\n",
            key.id,
            key.holder,
            key.public_hex(),
        ));
        let keys = if *role == Role::Engineer {
            &mut out.engineers
        } else {
            &mut out.operators
        };
        keys.insert(name.clone(), Arc::new(key));
    }
    Ok(out)
}

/// The net in force on the node's store (its last applied change, if it has one) and the
/// change requests the store holds, as the console lists them.
fn net_in_force(
    node: &node::Node,
    created_with: netspec::NetSpec,
) -> Result<(netspec::NetSpec, Vec<Value>), String> {
    if node.engine().net_version() == 0 {
        return Ok((created_with, Vec::new()));
    }
    let spec = netspec::parse_net("net", node.net_text()).map_err(|e| e.to_string())?;
    let changes = node::explain::net_history(scenario::COASTAL_NET, node.changes_at_start())
        .iter()
        .map(change_json)
        .collect();
    Ok((spec, changes))
}

/// A change request of the record as the console lists it.
pub(crate) fn change_json(h: &node::explain::NetHistoryEntry) -> Value {
    json!({
        "applied": h.applied.is_some(), "version": h.applied, "why": h.refused,
        "t": round1(h.t_us as f64 / 1e6),
        "by": h.change.as_ref().map(|c| c.signed_by.clone()),
        "key": h.change.as_ref().map(|c| c.key_id.clone()),
        "reason": h.change.as_ref().map(|c| c.reason.clone()),
        "diff": h.diff,
    })
}

/// Where a vehicle is at `now` on its simulated flight: along the line from its base to its
/// goal, as far as the executor's samples say it has gone, at the sampled altitude.
struct Flight {
    pos: [f64; 3],
    speed_mps: f64,
    /// Its direction of travel along its path (degrees from north), while it moves: toward
    /// its goal, or back toward its base (TAK was sent the bearing from base, which points
    /// the wrong way for a vehicle coming back).
    course_deg: Option<f64>,
    state: &'static str,
}

fn flight(at: f64, r: &scenario::VehicleReport, base: [f64; 2], now: f64) -> Flight {
    let rel = now - at;
    let i = r.track.partition_point(|s| s.0 <= rel);
    let here = r
        .track
        .get(i.saturating_sub(1))
        .copied()
        .unwrap_or((0.0, 0.0, 0.0));
    let before = r.track.get(i.saturating_sub(2)).copied().unwrap_or(here);
    let (ge, gn, _) = r.goal;
    let frac = if r.distance_m > 0.0 {
        (here.1 / r.distance_m).clamp(0.0, 1.0)
    } else {
        1.0
    };
    let speed = if here.0 > before.0 {
        (here.1 - before.1).abs() / (here.0 - before.0)
    } else {
        0.0
    };
    let ended = r.track.last().is_none_or(|l| rel >= l.0);
    let sign = if here.1 >= before.1 { 1.0 } else { -1.0 };
    let course_deg = (!ended && speed > 0.0).then(|| {
        (sign * (ge - base[0]))
            .atan2(sign * (gn - base[1]))
            .to_degrees()
            .rem_euclid(360.0)
    });
    Flight {
        course_deg,
        pos: [
            (base[0] + (ge - base[0]) * frac).round(),
            (base[1] + (gn - base[1]) * frac).round(),
            here.2.round(),
        ],
        speed_mps: if ended { 0.0 } else { speed },
        state: if rel < 0.0 {
            "at base"
        } else if !ended {
            "under way"
        } else if r.outcome.starts_with("reached") {
            "on station"
        } else if r.outcome.starts_with("under way") {
            // The executor simulates a command's first seconds only (scenario::EXECUTION_S).
            "under way (simulated flight ended)"
        } else {
            "stopped by its board"
        },
    }
}

type History = BTreeMap<String, VecDeque<Held>>;

fn held(history: &mut History, place: &str, t: &tbcspn::Token) {
    let h = history.entry(place.to_string()).or_default();
    h.push_back(Held {
        id: t.id().0,
        label: t.label().to_string(),
        t: round1(t.t().as_secs_f64()),
        expiry: round1(t.expiry().as_secs_f64()),
        left: None,
    });
    if h.len() > HISTORY_MAX {
        h.pop_front();
    }
}

fn left(history: &mut History, place: &str, id: u64, at: f64, how: &'static str) {
    if let Some(x) = history
        .get_mut(place)
        .and_then(|h| h.iter_mut().rev().find(|x| x.id == id))
    {
        x.left = Some((round1(at), how));
    }
}

fn round2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

/// A key as people compare it: the first 16 hex digits of its public key, in fours.
pub fn fingerprint(public_hex: &str) -> String {
    public_hex
        .chars()
        .take(16)
        .collect::<Vec<_>>()
        .chunks(4)
        .map(|c| c.iter().collect::<String>())
        .collect::<Vec<_>>()
        .join(":")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A vehicle's course is its direction of travel along its path: toward its goal on the
    /// way out, toward its base on the way back (it was the bearing from base either way, so
    /// TAK showed a returning vehicle heading out), and none once it stops.
    #[test]
    fn a_vehicle_coming_back_heads_for_its_base() {
        let r = scenario::VehicleReport {
            vehicle: "uav-1".into(),
            command: "goto".into(),
            dispatched: tbcspn::Time::ZERO,
            outcome: "reached".into(),
            distance_m: 100.0,
            covered_m: 100.0,
            max_tilt_deg: 0.0,
            interventions: 0,
            // Due east of its base at (0, 0): out 50 m, then back 20 m.
            goal: (100.0, 0.0, 50.0),
            track: vec![
                (0.0, 0.0, 50.0),
                (1.0, 25.0, 50.0),
                (2.0, 50.0, 50.0),
                (3.0, 30.0, 50.0),
                (4.0, 30.0, 50.0),
            ],
        };
        let at = |now: f64| flight(0.0, &r, [0.0, 0.0], now);
        assert_eq!(at(1.5).course_deg, Some(90.0));
        assert_eq!(at(3.5).course_deg, Some(270.0));
        assert_eq!(at(9.0).course_deg, None, "ended");
    }
}
