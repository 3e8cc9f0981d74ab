//! The recording coordination node: runs that leave a durable, verifiable record, and a node
//! that recovers from its record and dispatches every mission exactly once.
//!
//! This crate owns the layout of a run in a store (which entry kinds, what their bodies
//! hold), replay (re-running the recorded calls on a fresh engine and comparing every event
//! with the record), recovery, and the two-phase mission dispatch. It must not know wire
//! formats or terminals: it takes input lines and returns what happened.
//!
//! **Entries.** `net` (the net file's name and text, the engine seed: a store carries what it
//! needs to be replayed), `registry` (the key registry in force), `deployment` (the
//! deployment's identity, made when the store is created: authorisations are signed for it,
//! and one signed for another store is refused), `input` (an input line as
//! received, numbered), `call` (the engine call it became: inject, publish, advance, reject),
//! `engine` (every engine event, as `gswarm run --json` prints it), `agent` and `safety` (what
//! agents, vehicles and safety boards did), `dispatch` and `ack` (the two phases of handing a
//! mission to the vehicles).
//!
//! **Authority.** The engine of a run, of its replay and of a node is built with the store's
//! registry and deployment as its authority ([`authority_of`]), so replay checks every
//! authorisation again exactly as it was checked live, and a restarted node's nonce memory is
//! rebuilt by the same path that built it, whatever the verdicts were.
//!
//! **Exactly-once dispatch.** Phase one: the firing that forms a mission (a label the net
//! declares one) is
//! committed with the input that caused it. Phase two: a `dispatch` entry is committed, then
//! the mission is delivered, then an `ack` entry. On restart, a mission with no `dispatch`
//! entry is dispatched; one with `dispatch` but no `ack` is delivered again under the same
//! mission id (receivers deduplicate by it); none is dispatched twice, since the decision to
//! dispatch is itself a durable entry.

use authority::{Deployment, Gate, Registry, Utc};
use netspec::{parse_inputs, parse_net, Call, NetFileError, NetSpec, Roles};
use scenario::RunOutput;
use serde_json::json;
use std::collections::BTreeSet;
use std::fmt;
use std::path::Path;
use store::{Store, StoreError};
use tbcspn::{Config, Engine, EventBody, Record, Time, Value};

pub mod kind {
    pub const NET: &str = "net";
    pub const REGISTRY: &str = "registry";
    pub const DEPLOYMENT: &str = "deployment";
    pub const INPUT: &str = "input";
    pub const CALL: &str = "call";
    pub const ENGINE: &str = "engine";
    pub const AGENT: &str = "agent";
    pub const SAFETY: &str = "safety";
    pub const DISPATCH: &str = "dispatch";
    pub const ACK: &str = "ack";
}

#[derive(Debug)]
pub enum NodeError {
    Store(StoreError),
    Net(NetFileError),
    /// A stored entry that cannot be read back.
    BadEntry {
        seq: u64,
        why: String,
    },
    /// The store holds no `net` entry: it is not a recorded run.
    NoNet,
    /// The node was started with a different net than the one its store was recorded with.
    NetChanged {
        stored: String,
    },
    /// Replaying the record gave a different event than the one recorded.
    Diverged(Divergence),
    /// The node was started with a different key registry than its store was recorded with.
    RegistryChanged,
    /// The registry text a node was given does not parse (every problem, by key and field).
    BadRegistry(String),
    /// The store's chain does not verify (the first bad entry): the node does not resume.
    Broken(String),
    /// The node was started as another deployment than its store was created as.
    DeploymentChanged {
        stored: String,
    },
    /// No randomness for a new deployment's identity.
    Random(String),
}

impl fmt::Display for NodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NodeError::Store(e) => write!(f, "{e}"),
            NodeError::Net(e) => write!(f, "{e}"),
            NodeError::BadEntry { seq, why } => write!(f, "entry {seq} cannot be read: {why}"),
            NodeError::NoNet => write!(f, "the store holds no net: it is not a recorded run"),
            NodeError::NetChanged { stored } => write!(
                f,
                "the store was recorded with net `{stored}`, not this one"
            ),
            NodeError::Diverged(d) => write!(f, "{d}"),
            NodeError::BadRegistry(why) => write!(f, "the key registry given does not parse: {why}"),
            NodeError::Broken(why) => {
                write!(f, "the store does not verify, so the node does not resume: {why}")
            }
            NodeError::RegistryChanged => write!(
                f,
                "the store was recorded with another key registry: a node keeps the registry it was created with"
            ),
            NodeError::DeploymentChanged { stored } => {
                write!(f, "the store was created as deployment {stored:?}, not this one")
            }
            NodeError::Random(e) => write!(f, "no randomness for a deployment id: {e}"),
        }
    }
}

impl std::error::Error for NodeError {}

impl From<StoreError> for NodeError {
    fn from(e: StoreError) -> Self {
        NodeError::Store(e)
    }
}

/// Where a replay first differs from the record.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Divergence {
    /// The store entry of the recorded event (or of the last one, if the replay has more).
    pub seq: u64,
    pub recorded: Option<String>,
    pub replayed: Option<String>,
}

impl fmt::Display for Divergence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let cut = |s: &Option<String>| match s {
            // Cut at a character boundary: a corrupted store may hold any text there.
            Some(s) if s.chars().count() > 300 => {
                format!("{}…", s.chars().take(300).collect::<String>())
            }
            Some(s) => s.clone(),
            None => "(nothing)".into(),
        };
        write!(
            f,
            "replay diverges at entry {}:\n  recorded: {}\n  replayed: {}",
            self.seq,
            cut(&self.recorded),
            cut(&self.replayed)
        )
    }
}

fn event_json(e: &tbcspn::Event) -> String {
    serde_json::to_string(e).unwrap_or_default()
}

fn net_entry(file: &str, text: &str, config: &Config, without_windows: bool) -> String {
    json!({
        "file": file,
        "text": text,
        "seed": config.seed,
        "record_not_fired": config.record_not_fired,
        "without_windows": without_windows,
    })
    .to_string()
}

/// The net a run was recorded with: its file name and text, and whether its windows were
/// removed (the opportunistic baseline).
#[derive(Clone, Copy, Debug)]
pub struct NetSource<'a> {
    pub file: &'a str,
    pub text: &'a str,
    pub without_windows: bool,
}

/// The engine's authority for a store: a gate on its registry (none: nothing is admitted)
/// for its deployment.
pub fn authority_of(registry: Option<&str>, deployment: &Deployment) -> Result<Gate, NodeError> {
    let registry = match registry {
        Some(text) => Registry::parse("registry", text).map_err(|p| NodeError::BadEntry {
            seq: 0,
            why: p.join("; "),
        })?,
        None => Registry::default(),
    };
    Ok(Gate::new(registry, deployment.clone()))
}

/// Writes a finished run into a new store at `path`: its net, its registry and deployment
/// (what its engine's gate was), every engine call, every event, and what agents and boards
/// did. Returns the store's head.
pub fn record_run(
    path: &Path,
    net: NetSource<'_>,
    registry: Option<&str>,
    deployment: &Deployment,
    config: &Config,
    out: &RunOutput,
) -> Result<(u64, String), NodeError> {
    let mut s = Store::create(path)?;
    let mut batch: Vec<(&str, i64, String)> = vec![
        (
            kind::NET,
            0,
            net_entry(net.file, net.text, config, net.without_windows),
        ),
        (kind::DEPLOYMENT, 0, deployment_entry(deployment)),
    ];
    if let Some(r) = registry {
        batch.push((kind::REGISTRY, 0, json!({"text": r}).to_string()));
    }
    // One time line: at each instant, the calls made, then what the engine did, then what
    // agents and boards did. Each kind keeps its own order (the sort is stable).
    let mut timeline: Vec<(i64, u8, (&str, i64, String))> = Vec::new();
    timeline.extend(
        out.calls
            .iter()
            .map(|c| (c.at().0, 0, (kind::CALL, c.at().0, c.to_json()))),
    );
    timeline.extend(
        out.record
            .events()
            .iter()
            .map(|e| (e.t.0, 1, (kind::ENGINE, e.t.0, event_json(e)))),
    );
    timeline.extend(out.agents.iter().map(|a| {
        (
            a.t.0,
            2,
            (
                kind::AGENT,
                a.t.0,
                serde_json::to_string(a).unwrap_or_default(),
            ),
        )
    }));
    timeline.extend(out.safety.iter().map(|x| {
        (
            x.t.0,
            3,
            (
                kind::SAFETY,
                x.t.0,
                serde_json::to_string(x).unwrap_or_default(),
            ),
        )
    }));
    timeline.sort_by_key(|(t, k, _)| (*t, *k));
    batch.extend(timeline.into_iter().map(|(_, _, e)| e));
    s.append(batch)?;
    Ok(s.head())
}

/// A store's run, replayed.
#[derive(Debug)]
pub struct Replayed {
    pub spec: NetSpec,
    pub engine: Engine,
    pub record: Record,
    pub calls: u64,
    pub events: u64,
    pub registry: Option<String>,
    pub deployment: Deployment,
    pub net_text: String,
}

/// Re-runs every recorded call on a fresh engine of the recorded net and checks each event
/// against the record, byte for byte.
pub fn replay(store: &Store) -> Result<Replayed, NodeError> {
    let entries = store.entries(None)?;
    let net = entries
        .iter()
        .find(|e| e.kind == kind::NET)
        .ok_or(NodeError::NoNet)?;
    let bad = |seq: u64, why: &dyn fmt::Display| NodeError::BadEntry {
        seq,
        why: why.to_string(),
    };
    let v: serde_json::Value = serde_json::from_str(&net.body).map_err(|e| bad(net.seq, &e))?;
    let (file, text) = (
        v["file"].as_str().unwrap_or("net").to_string(),
        v["text"]
            .as_str()
            .ok_or_else(|| bad(net.seq, &"no net text"))?
            .to_string(),
    );
    let config = Config {
        seed: v["seed"].as_u64().unwrap_or(0),
        record_not_fired: v["record_not_fired"].as_bool().unwrap_or(true),
        ..Config::default()
    };
    let mut spec = parse_net(&file, &text).map_err(NodeError::Net)?;
    if v["without_windows"].as_bool() == Some(true) {
        spec = spec.without_windows();
    }
    let text_of = |k: &str, field: &str| {
        entries
            .iter()
            .find(|e| e.kind == k)
            .and_then(|e| serde_json::from_str::<serde_json::Value>(&e.body).ok())
            .and_then(|v| v[field].as_str().map(str::to_string))
    };
    let registry = text_of(kind::REGISTRY, "text");
    let deployment = entries
        .iter()
        .find(|e| e.kind == kind::DEPLOYMENT)
        .and_then(|e| serde_json::from_str::<serde_json::Value>(&e.body).ok())
        .map(|v| {
            Deployment::new(
                v["id"].as_str().unwrap_or_default(),
                Utc(v["epoch_utc_us"].as_i64().unwrap_or(0)),
            )
        })
        .unwrap_or_default();
    let gate = authority_of(registry.as_deref(), &deployment)?;
    let mut engine =
        Engine::new(spec.build().map_err(NodeError::Net)?, config).with_authority(Box::new(gate));
    let recorded: Vec<&store::Entry> = entries.iter().filter(|e| e.kind == kind::ENGINE).collect();
    let mut replayed: Vec<tbcspn::Event> = Vec::new();
    let mut calls = 0;
    for e in entries.iter().filter(|e| e.kind == kind::CALL) {
        let c = Call::from_json(&e.body).map_err(|why| bad(e.seq, &why))?;
        // A call that failed when recorded fails the same way now; only its events count.
        let _ = c.apply(&mut engine);
        replayed.extend(engine.take_events());
        calls += 1;
    }
    for (i, ev) in replayed.iter().enumerate() {
        let mine = event_json(ev);
        match recorded.get(i) {
            Some(r) if r.body == mine => {}
            Some(r) => {
                return Err(NodeError::Diverged(Divergence {
                    seq: r.seq,
                    recorded: Some(r.body.clone()),
                    replayed: Some(mine),
                }))
            }
            None => {
                return Err(NodeError::Diverged(Divergence {
                    seq: recorded.last().map_or(0, |r| r.seq),
                    recorded: None,
                    replayed: Some(mine),
                }))
            }
        }
    }
    if let Some(r) = recorded.get(replayed.len()) {
        return Err(NodeError::Diverged(Divergence {
            seq: r.seq,
            recorded: Some(r.body.clone()),
            replayed: None,
        }));
    }
    let mut record = Record::new();
    let events = replayed.len() as u64;
    record.extend(replayed);
    Ok(Replayed {
        spec,
        engine,
        record,
        calls,
        events,
        registry,
        deployment,
        net_text: text,
    })
}

/// What a node did on start.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Recovery {
    /// Input lines already in the store (the node resumes after them).
    pub inputs: u64,
    pub calls: u64,
    pub events: u64,
    /// Missions formed before the restart but never dispatched: dispatched now.
    pub dispatched_now: Vec<String>,
    /// Missions dispatched but never acknowledged: delivered again now.
    pub redelivered: Vec<String>,
}

/// Hands a mission (id, token, and the task tokens the net made of it, by its `[[task]]`
/// declarations) to the vehicles; true when they acknowledge it.
pub type Deliver = Box<dyn FnMut(&str, &tbcspn::Token, &[std::sync::Arc<tbcspn::Token>]) -> bool>;

/// Called with a mission id between the two phases of its dispatch.
pub type Hook = Box<dyn FnMut(&str)>;

/// A coordination node recording into a store.
pub struct Node {
    store: Store,
    engine: Engine,
    roles: Roles,
    deployment: Deployment,
    record: Record,
    inputs: u64,
    dispatched: BTreeSet<String>,
    acked: BTreeSet<String>,
    deliver: Deliver,
    before_dispatch: Option<Hook>,
}

impl fmt::Debug for Node {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Node")
            .field("inputs", &self.inputs)
            .field("dispatched", &self.dispatched.len())
            .finish_non_exhaustive()
    }
}

/// A mission's id: its declared id field, or its token id.
pub fn mission_id(roles: &Roles, t: &tbcspn::Token) -> String {
    match roles
        .mission_id_field(t.label())
        .and_then(|f| t.payload().get(f))
    {
        Some(Value::Str(s)) => s.to_string(),
        Some(v) => v.to_string(),
        None => format!("M-{}", t.id()),
    }
}

/// A new deployment: 128 random bits, hex, and its epoch now (the UTC instant its engine
/// time 0 stands for).
fn new_deployment() -> Result<Deployment, NodeError> {
    let mut b = [0u8; 16];
    getrandom::getrandom(&mut b).map_err(|e| NodeError::Random(e.to_string()))?;
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as i64);
    Ok(Deployment::new(
        &format!(
            "deployment/{}",
            b.iter().map(|x| format!("{x:02x}")).collect::<String>()
        ),
        Utc(now),
    ))
}

/// The `deployment` entry's body.
fn deployment_entry(d: &Deployment) -> String {
    json!({"id": d.id, "epoch_utc_us": d.epoch.0, "epoch": d.epoch.to_string()}).to_string()
}

impl Node {
    /// Starts a node on the store at `path`: a new store records this net; an existing one is
    /// replayed (it must hold the same net), its gate's memory rebuilt, and any mission
    /// formed but not dispatched, or dispatched but not acknowledged, is handled. `deliver`
    /// hands a mission to the vehicles and says whether they acknowledged it.
    pub fn start(
        path: &Path,
        net_file: &str,
        net_text: &str,
        registry_text: &str,
        deliver: Deliver,
    ) -> Result<(Node, Recovery), NodeError> {
        Node::start_as(path, net_file, net_text, registry_text, None, deliver)
    }

    /// [`Node::start`], naming the deployment a new store is created as (default: a random
    /// one). An existing store keeps its own; naming another is refused.
    pub fn start_as(
        path: &Path,
        net_file: &str,
        net_text: &str,
        registry_text: &str,
        deployment: Option<&Deployment>,
        deliver: Deliver,
    ) -> Result<(Node, Recovery), NodeError> {
        // A registry that does not parse is refused before anything is written.
        Registry::parse("registry", registry_text)
            .map_err(|p| NodeError::BadRegistry(p.join("; ")))?;
        let config = Config::default();
        let fresh = !path.exists();
        // A node resumes only on a sound store: a broken chain (an entry edited, deleted or
        // cut off) is refused with the first bad entry named, before anything is replayed
        // or dispatched again.
        if !fresh {
            if let Err(b) = store::verify(path, None) {
                return Err(NodeError::Broken(b.to_string()));
            }
        }
        let mut store = Store::open_or_create(path)?;
        if fresh || store.head().0 == 0 {
            store.append([
                (kind::NET, 0, net_entry(net_file, net_text, &config, false)),
                (
                    kind::REGISTRY,
                    0,
                    json!({"text": registry_text}).to_string(),
                ),
                (
                    kind::DEPLOYMENT,
                    0,
                    deployment_entry(&match deployment {
                        Some(d) => d.clone(),
                        None => new_deployment()?,
                    }),
                ),
            ])?;
        }
        // Replay rebuilds the engine with the store's own registry and deployment as its
        // authority, so the gate's nonce memory is what it was, whatever the verdicts were.
        let r = replay(&store)?;
        if r.net_text != net_text {
            return Err(NodeError::NetChanged {
                stored: r.spec.name.clone(),
            });
        }
        if r.registry.as_deref() != Some(registry_text) {
            return Err(NodeError::RegistryChanged);
        }
        if deployment.is_some_and(|d| *d != r.deployment) {
            return Err(NodeError::DeploymentChanged {
                stored: format!("{} (epoch {})", r.deployment.id, r.deployment.epoch),
            });
        }
        let entries = store.entries(None)?;
        let ids = |k: &str| -> BTreeSet<String> {
            entries
                .iter()
                .filter(|e| e.kind == k)
                .filter_map(|e| serde_json::from_str::<serde_json::Value>(&e.body).ok())
                .filter_map(|v| v["mission_id"].as_str().map(str::to_string))
                .collect()
        };
        let mut node = Node {
            inputs: entries.iter().filter(|e| e.kind == kind::INPUT).count() as u64,
            dispatched: ids(kind::DISPATCH),
            acked: ids(kind::ACK),
            store,
            engine: r.engine,
            roles: r.spec.roles.clone(),
            deployment: r.deployment.clone(),
            record: r.record,
            deliver,
            before_dispatch: None,
        };
        let mut rec = Recovery {
            inputs: node.inputs,
            calls: r.calls,
            events: r.events,
            ..Recovery::default()
        };
        let missions: Vec<std::sync::Arc<tbcspn::Token>> = node
            .roles
            .missions
            .iter()
            .flat_map(|(label, _)| node.record.tokens_labelled(label))
            .cloned()
            .collect();
        for m in missions {
            let id = mission_id(&node.roles, &m);
            if !node.dispatched.contains(&id) {
                node.dispatch(&m)?;
                rec.dispatched_now.push(id);
            } else if !node.acked.contains(&id) {
                node.deliver_and_ack(&id, &m)?;
                rec.redelivered.push(id);
            }
        }
        Ok((node, rec))
    }

    /// Called between the two phases, with the mission id: after the firing that formed the
    /// mission is committed and before the dispatch decision is. The crash tests kill the
    /// process here.
    pub fn on_before_dispatch(&mut self, hook: Hook) {
        self.before_dispatch = Some(hook);
    }

    /// Input lines consumed so far (across restarts).
    pub fn inputs(&self) -> u64 {
        self.inputs
    }

    /// The input lines this node's store recorded, in order: what a restarted feed must begin
    /// with (a driver that skips what was recorded checks that it is the same feed).
    pub fn recorded_inputs(&self) -> Result<Vec<String>, NodeError> {
        self.store
            .entries(Some(kind::INPUT))?
            .into_iter()
            .map(|e| {
                serde_json::from_str::<serde_json::Value>(&e.body)
                    .ok()
                    .and_then(|v| v["text"].as_str().map(str::to_string))
                    .ok_or(NodeError::BadEntry {
                        seq: e.seq,
                        why: "an input entry without its text".into(),
                    })
            })
            .collect()
    }

    pub fn record(&self) -> &Record {
        &self.record
    }

    /// The engine, to inspect (marking, why a transition is not enabled); it changes only
    /// through `feed`.
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    pub fn head(&self) -> (u64, String) {
        self.store.head()
    }

    /// The deployment this node's store was created as: authorisations must be signed for it.
    pub fn deployment(&self) -> &Deployment {
        &self.deployment
    }

    /// What the node's net declares its places and labels to be.
    pub fn roles(&self) -> &Roles {
        &self.roles
    }

    /// Feeds one input line. The line, the call it becomes and every event are committed
    /// together; then any mission it formed is dispatched. Returns the dispatched mission ids.
    pub fn feed(&mut self, text: &str) -> Result<Vec<String>, NodeError> {
        let n = self.inputs + 1;
        let now = self.engine.now();
        let mut batch: Vec<(&str, i64, String)> = vec![(
            kind::INPUT,
            now.0,
            json!({"n": n, "text": text}).to_string(),
        )];
        let mut events = Vec::new();
        if let Some(item) = parse_inputs(text).pop() {
            let origin = format!("input {n}");
            // Refusals (a bad line, a token the net or its authority refused, a time that went
            // backwards) are events in the record; the node goes on.
            let (made, _) = Call::for_input(&item, now, &origin).feed(&mut self.engine, &origin);
            batch.extend(made.iter().map(|c| (kind::CALL, c.at().0, c.to_json())));
            events = self.engine.take_events();
        }
        batch.extend(events.iter().map(|e| (kind::ENGINE, e.t.0, event_json(e))));
        self.store.append(batch)?;
        self.inputs = n;
        let formed: Vec<std::sync::Arc<tbcspn::Token>> = events
            .iter()
            .filter_map(|e| match &e.body {
                EventBody::Fired(f) => Some(
                    f.produced()
                        .filter(|(_, t)| self.roles.is_mission(t.label()))
                        .map(|(_, t)| t.clone())
                        .collect::<Vec<_>>(),
                ),
                _ => None,
            })
            .flatten()
            .collect();
        self.record.extend(events);
        let mut out = Vec::new();
        for m in formed {
            if let Some(h) = self.before_dispatch.as_mut() {
                h(&mission_id(&self.roles, &m));
            }
            out.push(self.dispatch(&m)?);
        }
        Ok(out)
    }

    /// Phase two: the decision to dispatch is committed, then the mission is delivered.
    fn dispatch(&mut self, m: &tbcspn::Token) -> Result<String, NodeError> {
        let id = mission_id(&self.roles, m);
        if self.dispatched.contains(&id) {
            return Ok(id);
        }
        let body = json!({"mission_id": id, "token": m.id().0, "target": m.payload().get("target").map(|v| v.to_string())}).to_string();
        self.store
            .append([(kind::DISPATCH, self.engine.now().0, body)])?;
        self.dispatched.insert(id.clone());
        self.deliver_and_ack(&id, m)?;
        Ok(id)
    }

    fn deliver_and_ack(&mut self, id: &str, m: &tbcspn::Token) -> Result<(), NodeError> {
        let tasks = self.tasks_of(id);
        if (self.deliver)(id, m, &tasks) {
            self.store.append([(
                kind::ACK,
                self.engine.now().0,
                json!({"mission_id": id}).to_string(),
            )])?;
            self.acked.insert(id.to_string());
        }
        Ok(())
    }
}

impl Node {
    /// Records `text`, which arrived from outside, as refused for `reason` without feeding
    /// it to the net: an input entry saying so and the engine's `input_rejected` event
    /// (replayed as such), and nothing else changes.
    pub fn refuse(&mut self, text: &str, reason: &str) -> Result<(), NodeError> {
        let n = self.inputs + 1;
        let now = self.engine.now();
        let origin = format!("input {n}");
        let mut batch: Vec<(&str, i64, String)> = vec![(
            kind::INPUT,
            now.0,
            json!({"n": n, "text": text, "refused": reason}).to_string(),
        )];
        let call = Call::Reject {
            at: now,
            origin: origin.clone(),
            reason: reason.to_string(),
        };
        let (made, _) = call.feed(&mut self.engine, &origin);
        batch.extend(made.iter().map(|c| (kind::CALL, c.at().0, c.to_json())));
        let events = self.engine.take_events();
        batch.extend(events.iter().map(|e| (kind::ENGINE, e.t.0, event_json(e))));
        self.store.append(batch)?;
        self.inputs = n;
        self.record.extend(events);
        Ok(())
    }

    /// The task tokens the record holds for mission `id` (its `[[task]]` labels whose mission
    /// field is `id`), in the order they formed.
    pub fn tasks_of(&self, id: &str) -> Vec<std::sync::Arc<tbcspn::Token>> {
        let mut tasks = self
            .roles
            .tasks
            .iter()
            .flat_map(|k| {
                self.record.tokens_labelled(&k.label).into_iter().filter(|t| {
                    matches!(t.payload().get(k.mission.as_str()), Some(Value::Str(s)) if **s == *id)
                })
            })
            .cloned()
            .collect::<Vec<_>>();
        tasks.sort_by_key(|t| t.id());
        tasks
    }
}

/// `t` in seconds for display.
pub fn secs(t_us: i64) -> f64 {
    Time(t_us).as_secs_f64()
}
