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
//! mission to the vehicles), `start` (each start of a node on the store, with a random nonce:
//! a store rolled back and grown again by a restarted node never re-creates the heads it had,
//! so checkpoints kept elsewhere show the rollback).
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

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

use account::RunOutput;
use authority::{Deployment, Gate, Registry, Utc};
use netspec::{parse_inputs, Call, NetFileError, NetSpec, Roles};
use serde_json::json;
use std::collections::BTreeSet;
use std::fmt;
use std::path::Path;
use store::{Store, StoreError};
use tbcspn::{Config, Engine, EventBody, Record, Time, Value};

pub mod attack;
pub mod explain;
mod replay;
mod writer;
pub use replay::{replay, replay_entries};

pub mod kind {
    pub const NET: &str = "net";
    pub const REGISTRY: &str = "registry";
    pub const DEPLOYMENT: &str = "deployment";
    pub const INPUT: &str = "input";
    pub const CALL: &str = "call";
    pub const ENGINE: &str = "engine";
    pub const AGENT: &str = "agent";
    pub const SAFETY: &str = "safety";
    /// A message from another node as it arrived sealed (`World::Sealed`).
    pub const SEALED: &str = "sealed";
    /// A mesh vehicle's store: whose it is (`{"vehicle": ID, "config": TEXT}`).
    pub const VEHICLE: &str = "vehicle_config";
    /// A mesh vehicle's store: a task it took, committed before it acted on it (the mission,
    /// the bus key, the sealed text with the command node's seal, its clock).
    pub const TASK_TAKEN: &str = "task_taken";
    /// A sensor report consultants read outside the net (the simulator's), which tokens
    /// cite by number.
    pub const OBSERVATION: &str = "observation";
    pub const DISPATCH: &str = "dispatch";
    pub const ACK: &str = "ack";
    /// A node started on the store: a fresh random nonce and the inputs it resumed after.
    pub const START: &str = "start";
    /// A change of the net, applied here: the engineer's signed request (old digest, new
    /// text) and the version it made; the engine's `net_changed` event follows.
    pub const NET_CHANGE: &str = "net_change";
    /// A change of the net refused, with why (and the counterexample of a property it breaks).
    pub const NET_CHANGE_REFUSED: &str = "net_change_refused";
}

/// States a change's verification may explore before it is refused as unfinished: five
/// times the shipped wide coastal space (49,231 states), and a bound on the memory a net that
/// pumps ever larger tokens can take while it is judged (an outsider's took 2.9 GB at
/// 2,000,000).
pub const CHANGE_STATES_MAX: u64 = 250_000;

/// The longest input line a node takes. Its entries (the line escaped, the call escaping it
/// again, the token in an event) stay well under the store's largest entry (16 MiB); a longer
/// line is refused before the engine sees it, recorded by its length and opening only, so
/// that one line can never stop a commit (and with it a mission's acknowledgement) for good.
pub const MAX_INPUT_BYTES: usize = 1 << 20;

/// Why `text` is too long to take, if it is: its length, digest and opening, which is all a
/// store keeps of it (and all a restarted node needs to know the feed's line again).
fn oversized(text: &str) -> Option<String> {
    (text.len() > MAX_INPUT_BYTES).then(|| {
        format!(
            "an input line of {} bytes (BLAKE3 {}…), {OVERSIZED} ({MAX_INPUT_BYTES}); it began {:?}",
            text.len(),
            hex(&blake3::hash(text.as_bytes()).as_bytes()[..16]),
            text.chars().take(80).collect::<String>()
        )
    })
}

/// What every oversized line's refusal says, by which a restarted node knows it.
const OVERSIZED: &str = "more than a node takes";

fn hex(b: &[u8]) -> String {
    hex::encode(b)
}

/// The input lines `entries` record, in order.
fn recorded_lines(entries: &[store::Entry]) -> Result<Vec<Recorded>, NodeError> {
    entries
        .iter()
        .filter(|e| e.kind == kind::INPUT)
        .map(|e| {
            let v = serde_json::from_str::<serde_json::Value>(&e.body).ok();
            let text = v.as_ref().and_then(|v| v["text"].as_str());
            let refused = v.as_ref().and_then(|v| v["refused"].as_str());
            match (text, refused) {
                (Some(""), Some(why)) if why.contains(OVERSIZED) => {
                    Ok(Recorded::Oversized(why.to_string()))
                }
                (Some(t), _) => Ok(Recorded::Text(t.to_string())),
                _ => Err(NodeError::BadEntry {
                    seq: e.seq,
                    why: "an input entry without its text".into(),
                }),
            }
        })
        .collect()
}

/// An input line as its store recorded it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Recorded {
    /// The line itself.
    Text(String),
    /// A line too long to keep, by the reason it was refused for (its length and digest).
    Oversized(String),
}

impl Recorded {
    /// Whether `line` is the line recorded (a restarted node checks that its feed begins with
    /// what it was fed).
    pub fn is(&self, line: &str) -> bool {
        match self {
            Recorded::Text(t) => t == line,
            Recorded::Oversized(why) => oversized(line).is_some_and(|w| why.ends_with(&w)),
        }
    }
}

/// What [`Node::record_world`] records.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum World {
    Agent,
    Safety,
    /// What another node sent, as it was sealed (a sector's forward: its relay key and
    /// signature over the line and where it was sent), so that an audit can check the sender
    /// of what the node took in, not only the line.
    Sealed,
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
    /// The node was started insisting on another input clock than its store was made with.
    ClockChanged {
        stored: &'static str,
    },
    /// The node was started as another deployment than its store was created as.
    DeploymentChanged {
        stored: String,
    },
    /// No randomness for a new deployment's identity.
    Random(String),
    /// The store's writer failed (a commit that did not go through, and every one after it).
    Writer(String),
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
                "the store was recorded with another key registry: a node keeps its registry unless told to record the change (gswarm node --change-registry)"
            ),
            NodeError::ClockChanged { stored } => write!(
                f,
                "the store was made with its input lines placed by the {stored}'s clock, and keeps it"
            ),
            NodeError::DeploymentChanged { stored } => {
                write!(f, "the store was created as deployment {stored:?}, not this one")
            }
            NodeError::Random(e) => write!(f, "no randomness for a deployment id: {e}"),
            NodeError::Writer(e) => write!(f, "the store could not be written: {e}"),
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
    /// The entry (input line or call) whose events these are, when the divergence is in
    /// events: where an edit that changed them would be.
    pub of: Option<u64>,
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
            "replay diverges at entry {}{}:\n  recorded: {}\n  replayed: {}",
            self.seq,
            self.of
                .map(|o| format!(" (an event of entry {o})"))
                .unwrap_or_default(),
            cut(&self.recorded),
            cut(&self.replayed)
        )
    }
}

/// Whose clock places an input line in engine time. Recorded in the store's `deployment`
/// entry when the store is made (absent: the feed's), and kept for the store's life.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum InputClock {
    /// The feed's: each line at its own `at`. A rehearsal of a scenario on its own epoch, a
    /// recorded feed played again, a console that keeps (and pauses) its own clock.
    #[default]
    Feed,
    /// The node's: a line is placed no earlier than the node's own UTC clock said when it
    /// received the line (recorded with it), less [`LATE_MAX_US`], mapped through the
    /// deployment's epoch. The feed's `at` can only be later: a feed that holds a line back
    /// (an authorisation past its real expiry, stamped with an earlier `at`) cannot place it
    /// in the past, and the gate judges it at the time it really arrived (found by outside
    /// testing: an approval delivered six seconds after it expired, stamped within its
    /// validity, released a mission).
    Node,
}

/// The input clock a node is started with: a new store is made with `clock`; an existing
/// store keeps its own, and is refused if it is another and the clock was `insisted` on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ClockAsked {
    pub clock: InputClock,
    pub insisted: bool,
}

/// How far behind the node's own clock a line's `at` may lie under [`InputClock::Node`]:
/// the feed's clock and the node's may differ this much, no more.
pub const LATE_MAX_US: i64 = 2_000_000;

impl InputClock {
    pub fn name(self) -> &'static str {
        match self {
            InputClock::Feed => "feed",
            InputClock::Node => "node",
        }
    }

    fn of(entry: &serde_json::Value) -> InputClock {
        match entry["clock"].as_str() {
            Some("node") => InputClock::Node,
            _ => InputClock::Feed,
        }
    }

    /// The node's UTC clock now, when it is the one lines are placed by.
    fn received(self) -> Option<i64> {
        (self == InputClock::Node).then(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_micros() as i64)
        })
    }

    /// The engine time a line received at `received` (UTC µs) is placed no earlier than.
    /// The one rule, for the node as it feeds and for its replay.
    fn floor(self, epoch: Utc, received: Option<i64>) -> Option<Time> {
        match (self, received) {
            (InputClock::Node, Some(r)) => {
                Some(Time(r.saturating_sub(epoch.0).saturating_sub(LATE_MAX_US)))
            }
            _ => None,
        }
    }
}

/// An input entry's body: `{"n", "refused"?, "received_utc_us"?, "text"}`, keys in byte
/// order as a `serde_json::Value` would print them, written without building one (the live
/// path's cost).
fn input_entry(n: u64, text: &str, refused: Option<&str>, received: Option<i64>) -> String {
    #[derive(serde::Serialize)]
    struct Input<'a> {
        n: u64,
        #[serde(skip_serializing_if = "Option::is_none")]
        refused: Option<&'a str>,
        /// The node's UTC clock when it received the line, under [`InputClock::Node`].
        #[serde(skip_serializing_if = "Option::is_none")]
        received_utc_us: Option<i64>,
        text: &'a str,
    }
    serde_json::to_string(&Input {
        n,
        refused,
        received_utc_us: received,
        text,
    })
    .unwrap_or_default()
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
        (
            kind::DEPLOYMENT,
            0,
            deployment_entry(deployment, InputClock::Feed),
        ),
    ];
    if let Some(r) = registry {
        batch.push((kind::REGISTRY, 0, json!({"text": r}).to_string()));
    }
    // One time line: at each instant, the sensor reports read, the calls made, then what the
    // engine did, then what agents and boards did. Each kind keeps its own order (the sort is stable).
    let mut timeline: Vec<(i64, u8, (&str, i64, String))> = Vec::new();
    timeline.extend(out.reports.iter().map(|r| {
        (
            r.arrived.0,
            0,
            (
                kind::OBSERVATION,
                r.arrived.0,
                json!({"id": r.id, "report": r.report}).to_string(),
            ),
        )
    }));
    timeline.extend(
        out.calls
            .iter()
            .map(|c| (c.at().0, 1, (kind::CALL, c.at().0, c.to_json()))),
    );
    timeline.extend(
        out.record
            .events()
            .iter()
            .map(|e| (e.t.0, 2, (kind::ENGINE, e.t.0, event_json(e)))),
    );
    timeline.extend(out.agents.iter().map(|a| {
        (
            a.t.0,
            3,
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
            4,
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
    /// The registry in force at the end (the last `registry` entry).
    pub registry: Option<String>,
    /// `registry` entries after the first: each a recorded change of who may authorise.
    pub registry_changes: u64,
    pub deployment: Deployment,
    /// Whose clock placed the input lines.
    pub clock: InputClock,
    /// The net the store was created with.
    pub net_text: String,
    /// The net in force at the end: the last applied change's, or the first.
    pub net_in_force: String,
    /// Every net the store ran, by version (0: the first; then each applied change's).
    pub net_versions: Vec<String>,
    /// Changes of the net applied (`net_change` entries), each re-checked and re-applied.
    pub net_changes: u32,
    /// Their nonces: a request is applied once.
    pub change_nonces: BTreeSet<String>,
    /// The input space (digest) they were verified over (the registry's `change_space`).
    pub change_space: Option<String>,
    /// Input lines, each re-derived into the calls recorded after it.
    pub inputs: u64,
    /// `dispatch` and `ack` entries, each checked against the missions the replay formed.
    pub dispatches: u64,
    pub acks: u64,
    /// `agent`, `safety` and `observation` entries (what the world did and said around the
    /// net: they are read, not re-simulated).
    pub world: u64,
    /// Every authorisation the net admitted, with its signature checked against the
    /// registry in force when it arrived.
    pub authorisations: Vec<RecordedAuthorisation>,
}

/// An authorisation the record says the net admitted.
#[derive(Clone, Debug)]
pub struct RecordedAuthorisation {
    /// The entry that brought it (its input line, or its call).
    pub seq: u64,
    pub token: std::sync::Arc<tbcspn::Token>,
    /// Against the registry in force when it arrived.
    pub signature: authority::SignatureCheck,
}

impl Replayed {
    /// Every admitted authorisation's signature against `registry` (one the auditor trusts,
    /// not the store's): the entry, the token, and the verdict.
    pub fn signatures_against(
        &self,
        registry: &Registry,
    ) -> Vec<(
        u64,
        std::sync::Arc<tbcspn::Token>,
        authority::SignatureCheck,
    )> {
        self.authorisations
            .iter()
            .map(|a| {
                (
                    a.seq,
                    a.token.clone(),
                    authority::check_signature(registry, &a.token),
                )
            })
            .collect()
    }
}

/// Feeds input line `n` to the engine (or records it refused for `refused`, without feeding
/// it): the calls it became. The one way a line becomes calls, live and in replay. A line
/// whose `at` lies before `floor` (the node's clock, [`InputClock::floor`]) is placed at the
/// floor, or at the engine's now if that is later: it arrived late, and is taken as it arrived.
fn input_calls(
    engine: &mut Engine,
    n: u64,
    text: &str,
    refused: Option<&str>,
    floor: Option<Time>,
) -> Vec<Call> {
    let now = engine.now();
    let late = |at: Time| match floor {
        Some(f) if at < f => f.max(now),
        _ => at,
    };
    let origin = format!("input {n}");
    match refused {
        // Refusals (a bad line, a token the net or its authority refused, a time that went
        // backwards) are events in the record; the node goes on.
        Some(reason) => {
            Call::Reject {
                at: now,
                origin: origin.clone(),
                reason: reason.to_string(),
            }
            .feed(engine, &origin)
            .0
        }
        None => match parse_inputs(text).pop() {
            Some(item) => {
                let call = match Call::for_input(&item, now, &origin) {
                    Call::Inject { at, draft } => Call::Inject {
                        at: late(at),
                        draft,
                    },
                    Call::Advance { at } => Call::Advance { at: late(at) },
                    other => other,
                };
                call.feed(engine, &origin).0
            }
            None => Vec::new(),
        },
    }
}

fn body_json(e: &store::Entry) -> Result<serde_json::Value, NodeError> {
    serde_json::from_str(&e.body).map_err(|why| NodeError::BadEntry {
        seq: e.seq,
        why: why.to_string(),
    })
}

/// What a node does when started with another registry than its store holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OnRegistry {
    /// Refuse to start ([`NodeError::RegistryChanged`]).
    Keep,
    /// Record the new registry as a change and admit under it from now on.
    RecordChange,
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
    /// The store, committed by a thread of its own ([`writer`]); never read again after the
    /// start verified it.
    writer: writer::Writer,
    engine: Engine,
    roles: Roles,
    deployment: Deployment,
    /// Whose clock places its input lines (the store's, as recorded when it was made).
    clock: InputClock,
    /// The input lines recorded before this start (`take_recorded_inputs`).
    recorded: Vec<Recorded>,
    /// The change requests (applied and refused) its store held at this start, from the
    /// entries the start verified ([`Node::changes_at_start`]).
    changes_at_start: Vec<store::Entry>,
    record: Record,
    inputs: u64,
    dispatched: BTreeSet<String>,
    acked: BTreeSet<String>,
    deliver: Deliver,
    before_dispatch: Option<Hook>,
    /// The net in force (its text: a change names it by digest) and the nonces of the
    /// changes applied.
    net_text: String,
    /// Every net this node ran, by version (the engine's `net_version`): a reader of its
    /// record reads each firing by the net it ran under.
    net_versions: Vec<String>,
    change_nonces: BTreeSet<String>,
    /// The input space changes are verified over (its digest), once the first is applied.
    change_space: Option<String>,
    commit: GroupCommit,
    /// Entries staged since the last commit, and when the first of them was.
    pending: Vec<(&'static str, i64, String)>,
    pending_since: Option<std::time::Instant>,
    /// When each staged group of entries was staged, and how many.
    staged: Vec<(std::time::Instant, usize)>,
}

/// How the live node groups its appends into commits: a group is handed to the store's
/// writer thread (one transaction, one fsync, while the node goes on) when this many entries
/// are staged, or when the first staged one has waited this long, whichever comes first; and
/// the node waits for it to be durable before a mission goes further.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GroupCommit {
    pub max_entries: usize,
    pub max_wait: std::time::Duration,
}

impl Default for GroupCommit {
    /// 500 entries or 3 ms: measured against 1,000 or 5 ms (`cargo bench -p node --bench
    /// durable`, docs/benchmarks.md), faster flat out and with less added latency.
    fn default() -> Self {
        GroupCommit {
            max_entries: 500,
            max_wait: std::time::Duration::from_millis(3),
        }
    }
}

impl GroupCommit {
    /// Every input line committed on its own (the node before group commit).
    pub const EACH_INPUT: GroupCommit = GroupCommit {
        max_entries: 1,
        max_wait: std::time::Duration::ZERO,
    };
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
        &format!("deployment/{}", hex(&b)),
        Utc(now),
    ))
}

impl Replayed {
    /// Refuses a start that asks for another net, deployment or (insisted on) input clock
    /// than the store was made with.
    fn started_as(
        &self,
        net_text: &str,
        deployment: Option<&Deployment>,
        clock: ClockAsked,
    ) -> Result<(), NodeError> {
        if self.net_text != net_text {
            return Err(NodeError::NetChanged {
                stored: self.spec.name.clone(),
            });
        }
        if clock.insisted && clock.clock != self.clock {
            return Err(NodeError::ClockChanged {
                stored: self.clock.name(),
            });
        }
        match deployment {
            Some(d) if *d != self.deployment => Err(NodeError::DeploymentChanged {
                stored: format!("{} (epoch {})", self.deployment.id, self.deployment.epoch),
            }),
            _ => Ok(()),
        }
    }
}

/// The `deployment` entry's body.
fn deployment_entry(d: &Deployment, clock: InputClock) -> String {
    let mut v = json!({"id": d.id, "epoch_utc_us": d.epoch.0, "epoch": d.epoch.to_string()});
    // Absent is the feed's clock, as every store made before the choice was.
    if clock == InputClock::Node {
        v["clock"] = json!(clock.name());
    }
    v.to_string()
}

/// A registry change, recorded where it stands (`change`: its number) and put in force in
/// the engine's gate; replay applies it at the same place.
fn change_registry(
    store: &mut Store,
    engine: &mut Engine,
    registry_text: &str,
    change: u64,
) -> Result<(), NodeError> {
    let parsed = Registry::parse("registry", registry_text)
        .map_err(|p| NodeError::BadRegistry(p.join("; ")))?;
    store.append([(
        kind::REGISTRY,
        engine.now().0,
        json!({"text": registry_text, "change": change}).to_string(),
    )])?;
    if let Some(g) = engine
        .authority_mut()
        .and_then(|a| a.as_any_mut().downcast_mut::<Gate>())
    {
        g.registry = parsed;
    }
    Ok(())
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
        Node::start_with(
            path,
            net_file,
            net_text,
            registry_text,
            deployment,
            OnRegistry::Keep,
            &store::Anchors::default(),
            ClockAsked {
                clock: InputClock::Feed,
                insisted: false,
            },
            deliver,
        )
    }

    /// [`Node::start_as`], saying what to do when `registry_text` is not the registry the
    /// store holds: refuse ([`OnRegistry::Keep`]), or record the change as a `registry`
    /// entry and admit under it from now on ([`OnRegistry::RecordChange`]); replay applies it
    /// at the same place. An existing store must verify against `anchors` too (a checkpoint
    /// file kept out of a forger's reach catches a store rolled back, by a deleted or cut WAL
    /// or an old copy, which would otherwise dispatch its missions again).
    #[allow(clippy::too_many_arguments)]
    pub fn start_with(
        path: &Path,
        net_file: &str,
        net_text: &str,
        registry_text: &str,
        deployment: Option<&Deployment>,
        on_registry: OnRegistry,
        anchors: &store::Anchors,
        clock: ClockAsked,
        deliver: Deliver,
    ) -> Result<(Node, Recovery), NodeError> {
        // A registry that does not parse is refused before anything is written.
        Registry::parse("registry", registry_text)
            .map_err(|p| NodeError::BadRegistry(p.join("; ")))?;
        let config = Config::default();
        // Another process holding the store's lock delays the start; it cannot stop it.
        let mut store = store::patiently(|| Store::open_or_create(path), &mut |_| {})?;
        // A node resumes only on a sound store: a broken chain (an entry edited, deleted or
        // cut off), or one its anchors refuse (rolled back, or new while its checkpoints
        // name entries), is refused with the first bad entry named, before anything is
        // replayed or dispatched again. The store checked is the one open here, not the
        // path: a file swapped in between a check by path and the open was resumed on,
        // checkpoints and all, and dispatched its missions again (found by outside testing).
        // Another process's lock on the store delays the check; it decides nothing.
        let broken = |b: store::Broken| NodeError::Broken(b.to_string());
        if store.head().0 == 0 {
            // New (or emptied): refused if its anchors say it held entries.
            store.verify_patiently(anchors).map_err(broken)?;
            let deployment = match deployment {
                Some(d) => d.clone(),
                None => new_deployment()?,
            };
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
                    deployment_entry(&deployment, clock.clock),
                ),
            ])?;
        }
        // Replay rebuilds the engine with the store's own registry and deployment as its
        // authority, so the gate's nonce memory is what it was, whatever the verdicts were.
        // Replayed from the very entries verified, read once: a forger's commit between a
        // check and a replay (a cut tail) was replayed unchecked, and its missions dispatched
        // again (found by outside testing), and a write into the file itself, past SQLite, is
        // seen even inside one read transaction. After it, every commit of this node's checks
        // that the file's head is still the one it left ([`store::StoreError::Moved`]).
        let (_, entries) = store.verified_entries(anchors).map_err(broken)?;
        let r = replay_entries(&entries)?;
        r.started_as(net_text, deployment, clock)?;
        let mut engine = r.engine;
        if r.registry.as_deref() != Some(registry_text) {
            if on_registry == OnRegistry::Keep {
                return Err(NodeError::RegistryChanged);
            }
            change_registry(
                &mut store,
                &mut engine,
                registry_text,
                r.registry_changes + 1,
            )?;
        }
        let recorded = recorded_lines(&entries)?;
        let resumed = recorded.len() as u64;
        let mut nonce = [0u8; 16];
        getrandom::getrandom(&mut nonce).map_err(|e| NodeError::Random(e.to_string()))?;
        store.append([(
            kind::START,
            engine.now().0,
            json!({
                "nonce": hex(&nonce),
                "after_input": resumed,
            })
            .to_string(),
        )])?;
        let ids = |k: &str| -> BTreeSet<String> {
            entries
                .iter()
                .filter(|e| e.kind == k)
                .filter_map(|e| serde_json::from_str::<serde_json::Value>(&e.body).ok())
                .filter_map(|v| v["mission_id"].as_str().map(str::to_string))
                .collect()
        };
        let mut node = Node {
            inputs: resumed,
            dispatched: ids(kind::DISPATCH),
            acked: ids(kind::ACK),
            writer: writer::Writer::spawn(store).map_err(NodeError::Writer)?,
            engine,
            roles: r.spec.roles.clone(),
            deployment: r.deployment.clone(),
            clock: r.clock,
            recorded,
            changes_at_start: entries
                .iter()
                .filter(|e| e.kind == kind::NET_CHANGE || e.kind == kind::NET_CHANGE_REFUSED)
                .cloned()
                .collect(),
            record: r.record,
            deliver,
            before_dispatch: None,
            net_text: r.net_in_force.clone(),
            net_versions: r.net_versions.clone(),
            change_nonces: r.change_nonces.clone(),
            change_space: r.change_space.clone(),
            commit: GroupCommit::default(),
            pending: Vec::new(),
            pending_since: None,
            staged: Vec::new(),
        };
        let mut rec = Recovery {
            inputs: node.inputs,
            calls: r.calls,
            events: r.events,
            ..Recovery::default()
        };
        node.finish_missions(&mut rec)?;
        Ok((node, rec))
    }

    /// Phase two of every mission the record holds but a crash interrupted: one formed and
    /// never dispatched is dispatched now; one dispatched and never acknowledged is delivered
    /// again under the same id.
    fn finish_missions(&mut self, rec: &mut Recovery) -> Result<(), NodeError> {
        let missions: Vec<std::sync::Arc<tbcspn::Token>> = self
            .roles
            .missions
            .iter()
            .flat_map(|(label, _)| self.record.tokens_labelled(label))
            .cloned()
            .collect();
        for m in missions {
            let id = mission_id(&self.roles, &m);
            if !self.dispatched.contains(&id) {
                self.dispatch(&m)?;
                rec.dispatched_now.push(id);
            } else if !self.acked.contains(&id) {
                self.deliver_and_ack(&id, &m)?;
                rec.redelivered.push(id);
            }
        }
        Ok(())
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

    /// The input lines this node's store had recorded when it started, in order: what a
    /// restarted feed must begin with (a driver that skips what was recorded checks that it
    /// is the same feed). Taken from the very entries the start verified and replayed, never
    /// read from the file again (a second read, even of a file that verifies, read what a
    /// forger had written into its pages since: a restarted node skipped a denial it had
    /// never recorded, and released a mission; found by outside testing). Handed out once.
    pub fn take_recorded_inputs(&mut self) -> Vec<Recorded> {
        std::mem::take(&mut self.recorded)
    }

    /// The change requests of the net, applied and refused, that its store held when this
    /// node started, as entries of the very read its start verified (for
    /// [`explain::net_history`]; a reader of the file by path reads whatever is there now).
    pub fn changes_at_start(&self) -> &[store::Entry] {
        &self.changes_at_start
    }

    pub fn record(&self) -> &Record {
        &self.record
    }

    /// The engine, to inspect (marking, why a transition is not enabled); it changes only
    /// through `feed`.
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// The durable head (what is staged or being committed is not in it yet).
    pub fn head(&self) -> (u64, String) {
        self.writer.head()
    }

    /// Commits the writer tried again because another process held the store's write lock,
    /// and the refusal holding the record back now (`None` once a commit went through): the
    /// record is delayed, never cut.
    pub fn store_blocked(&self) -> (u64, Option<String>) {
        self.writer.blocked()
    }

    /// Appends the store's signed head to `path` now and after every commit
    /// ([`Store::checkpoint_to`]), holding the file locked.
    pub fn checkpoint_to(&mut self, path: &Path) -> Result<(), NodeError> {
        let heads = store::HeadsFile::take(path)?;
        self.keep_heads(path, heads)
    }

    /// [`Node::checkpoint_to`] with the checkpoint file at `path` already taken: a node takes
    /// it before it starts ([`store::HeadsFile::take`]), so that a second writer of the same
    /// record stops before it dispatches anything.
    pub fn keep_heads(&mut self, path: &Path, heads: store::HeadsFile) -> Result<(), NodeError> {
        self.flush()?;
        self.writer
            .keep_heads(path.to_path_buf(), heads)
            .map_err(NodeError::Writer)
    }

    /// The deployment this node's store was created as: authorisations must be signed for it.
    /// Whose clock places this node's input lines.
    pub fn clock(&self) -> InputClock {
        self.clock
    }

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
        if let Some(why) = oversized(text) {
            self.record_refused("", &why)?;
            return Ok(Vec::new());
        }
        let n = self.inputs + 1;
        let now = self.engine.now();
        let received = self.clock.received();
        let mut batch: Vec<(&str, i64, String)> =
            vec![(kind::INPUT, now.0, input_entry(n, text, None, received))];
        let floor = self.clock.floor(self.deployment.epoch, received);
        let made = input_calls(&mut self.engine, n, text, None, floor);
        batch.extend(made.iter().map(|c| (kind::CALL, c.at().0, c.to_json())));
        let events = self.engine.take_events();
        batch.extend(events.iter().map(|e| (kind::ENGINE, e.t.0, event_json(e))));
        self.stage(batch)?;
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
        if !formed.is_empty() {
            // Phase one is durable before anything else happens to a mission.
            self.flush()?;
        }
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
        // The decision to dispatch is durable before the mission is delivered: whatever
        // else is staged goes with it, in one commit.
        self.stage(vec![(kind::DISPATCH, self.engine.now().0, body)])?;
        self.flush()?;
        self.dispatched.insert(id.clone());
        self.deliver_and_ack(&id, m)?;
        Ok(id)
    }

    fn deliver_and_ack(&mut self, id: &str, m: &tbcspn::Token) -> Result<(), NodeError> {
        let tasks = self.tasks_of(id);
        if (self.deliver)(id, m, &tasks) {
            // An acknowledgement may wait for the next commit: lost in a crash, the mission
            // is delivered again under its id, which receivers deduplicate.
            self.stage(vec![(
                kind::ACK,
                self.engine.now().0,
                json!({"mission_id": id}).to_string(),
            )])?;
            self.acked.insert(id.to_string());
        }
        Ok(())
    }
}

/// Why a net would not be applied, with the counterexample of the property it breaks.
#[derive(Clone, Debug, PartialEq)]
pub struct NetRefused {
    pub why: String,
    pub counterexample: Option<String>,
}

/// The check every change of a net passes before it applies, and what a console shows
/// before an engineer signs one: `net` compiles (located errors) and every property of the
/// input space `space_text` holds on it, explored to the end within [`CHANGE_STATES_MAX`]
/// states. [`Node::change_net`] applies nothing this refuses.
pub fn check_net(net: &str, space_text: &str) -> Result<netspec::NetSpec, NetRefused> {
    let refuse = |why: String, counterexample: Option<String>| NetRefused {
        why,
        counterexample,
    };
    let space = verify::parse_space("space", space_text)
        .map_err(|e| refuse(format!("the input space does not parse: {e}"), None))?;
    let spec = netspec::parse_net("net", net)
        .map_err(|e| refuse(format!("the new net does not compile:\n{e}"), None))?;
    let out = verify::verify(
        &spec,
        &space,
        &space.properties,
        verify::Reduction::ALL,
        CHANGE_STATES_MAX,
    )
    .map_err(|e| refuse(format!("the new net cannot be verified: {e}"), None))?;
    if out.stats.truncated {
        return Err(refuse(
            "the verification of the new net did not finish".into(),
            None,
        ));
    }
    if let Some(v) = out.violations.first() {
        let why = format!("the new net breaks {}", v.property);
        return Err(refuse(
            why,
            Some(verify::schedule_lines(&space, &v.schedule)),
        ));
    }
    Ok(spec)
}

/// [`check_net`] for a change of the net now in force, whose roles are `in_force`: the new
/// net must also leave who decides what as it is (the authority places and their subjects,
/// the missions, tasks and commands, and what each decision of each kind yields: see
/// `netspec::Roles::same_authority_as`). A change that would let a conflict's resolution
/// release a mission, or make a new kind of decision admissible about a threat, is refused
/// here however the space judges it; changing who may release what is a new deployment. The
/// one check `Node::change_net`, its replay and the console's preview all go through.
pub fn check_change(
    in_force: &netspec::Roles,
    net: &str,
    space_text: &str,
) -> Result<netspec::NetSpec, NetRefused> {
    let spec = check_net(net, space_text)?;
    if !spec.roles.same_authority_as(in_force) {
        let (before, after) = (&in_force.decisions, &spec.roles.decisions);
        let gained: Vec<String> = after
            .iter()
            .filter(|d| !before.contains(d))
            .map(describe_rule)
            .collect();
        let lost: Vec<String> = before
            .iter()
            .filter(|d| !after.contains(d))
            .map(describe_rule)
            .collect();
        let mut why = "the change alters who decides what (authority places, subjects, missions, tasks, commands, or what a decision yields): that is a new deployment, not a change of its net".to_string();
        if !gained.is_empty() {
            why.push_str(&format!("; it would add: {}", gained.join("; ")));
        }
        if !lost.is_empty() {
            why.push_str(&format!("; it would remove: {}", lost.join("; ")));
        }
        return Err(NetRefused {
            why,
            counterexample: None,
        });
    }
    Ok(spec)
}

fn describe_rule(d: &netspec::DecisionRule) -> String {
    let yields: Vec<String> = d
        .yields
        .iter()
        .map(|(p, l)| format!("{l} in {p}"))
        .collect();
    format!(
        "{:?} {:?} about {} (from {}) yields {}",
        d.decision,
        d.kind,
        d.subject_place,
        d.place,
        if yields.is_empty() {
            "nothing".to_string()
        } else {
            yields.join(", ")
        }
    )
}

/// What became of a change of the net.
#[derive(Clone, Debug, PartialEq)]
pub enum NetChangeOutcome {
    /// Applied at the engine's clock: the net now runs at this version.
    Applied { version: u32 },
    /// Refused, and recorded so, with why; a change that breaks a property carries that
    /// property's counterexample (input lines that replay it).
    Refused {
        why: String,
        counterexample: Option<String>,
    },
}

impl Node {
    /// Changes the running net, under governance: `request` is an engineer's signed
    /// [`authority::NetChange`]; it is admitted by the registry in force (an engineer's key,
    /// this deployment, the net now running), compiled, and verified over `space` with the
    /// space's properties; only then is it applied, at the engine's clock, with the marking
    /// carried over (`tbcspn::Engine::change_net`). There is no way to skip a check. Every
    /// request is recorded, applied or refused, before the node goes on.
    pub fn change_net(
        &mut self,
        request: &str,
        space_text: &str,
    ) -> Result<NetChangeOutcome, NodeError> {
        let now = self.engine.now();
        let refused = |node: &mut Node, why: String, counterexample: Option<String>| {
            let kept = if request.len() > MAX_INPUT_BYTES {
                format!("({} bytes, not kept)", request.len())
            } else {
                request.to_string()
            };
            let body = json!({"request": kept, "why": why, "counterexample": counterexample});
            node.stage(vec![(kind::NET_CHANGE_REFUSED, now.0, body.to_string())])?;
            node.flush()?;
            Ok(NetChangeOutcome::Refused {
                why,
                counterexample,
            })
        };
        if request.len() > MAX_INPUT_BYTES {
            return refused(self, format!("a request of {} bytes", request.len()), None);
        }
        let c = match authority::NetChange::parse(request) {
            Ok(c) => c,
            Err(why) => return refused(self, format!("not a net change: {why}"), None),
        };
        let registry = self
            .engine
            .authority_mut()
            .and_then(|a| a.as_any_mut().downcast_mut::<Gate>())
            .map(|g| g.registry.clone())
            .unwrap_or_default();
        let at = self.deployment.utc(now);
        if let Err(why) = registry.admit_change(&c, &self.deployment, &self.net_text, at) {
            return refused(self, why, None);
        }
        if self.change_nonces.contains(&c.nonce) {
            return refused(
                self,
                format!("nonce {:?} was applied before", c.nonce),
                None,
            );
        }
        // The space given is the one signed for (the registry, admitting the change above,
        // checked that it is the one it fixes); and the one every earlier change of this
        // store was verified over, should the registry's keeper have changed it since.
        if authority::net_digest(space_text) != c.space {
            let why = "the input space given is not the one the request was signed for";
            return refused(self, why.into(), None);
        }
        if let Some(fixed) = self.change_space.clone().filter(|f| *f != c.space) {
            let why = format!(
                "the deployment verifies changes over the input space {fixed}, not {}",
                c.space
            );
            return refused(self, why, None);
        }
        let spec = match check_change(&self.roles, &c.net_after, space_text) {
            Ok(spec) => spec,
            Err(NetRefused {
                why,
                counterexample,
            }) => return refused(self, why, counterexample),
        };
        let net = spec.build().map_err(NodeError::Net)?;
        let version = self.engine.net_version() + 1;
        let body = json!({"request": request, "version": version, "space": space_text}).to_string();
        self.engine.change_net(net);
        let events = self.engine.take_events();
        let mut batch = vec![(kind::NET_CHANGE, now.0, body)];
        batch.extend(events.iter().map(|e| (kind::ENGINE, e.t.0, event_json(e))));
        self.stage(batch)?;
        self.record.extend(events);
        self.roles = spec.roles.clone();
        self.net_text = c.net_after.clone();
        self.net_versions.push(c.net_after.clone());
        self.change_nonces.insert(c.nonce.clone());
        self.change_space = Some(c.space.clone());
        self.flush()?;
        Ok(NetChangeOutcome::Applied { version })
    }

    /// The net text in force.
    pub fn net_text(&self) -> &str {
        &self.net_text
    }

    /// Every net this node ran, by version (0: the first; then each change's): the net in
    /// force is the last.
    pub fn net_versions(&self) -> &[String] {
        &self.net_versions
    }

    /// Records `text`, which arrived from outside, as refused for `reason` without feeding
    /// it to the net: an input entry saying so and the engine's `input_rejected` event
    /// (replayed as such), and nothing else changes.
    pub fn refuse(&mut self, text: &str, reason: &str) -> Result<(), NodeError> {
        match oversized(text) {
            // Kept by its length and digest only, as the feed keeps such a line.
            Some(why) => self.record_refused("", &format!("{reason}; {why}")),
            None => self.record_refused(text, reason),
        }
    }

    /// Records `text` (what is kept of the line) as refused for `reason`.
    fn record_refused(&mut self, text: &str, reason: &str) -> Result<(), NodeError> {
        let n = self.inputs + 1;
        let now = self.engine.now();
        let mut batch: Vec<(&str, i64, String)> =
            vec![(kind::INPUT, now.0, input_entry(n, text, Some(reason), None))];
        let made = input_calls(&mut self.engine, n, text, Some(reason), None);
        batch.extend(made.iter().map(|c| (kind::CALL, c.at().0, c.to_json())));
        let events = self.engine.take_events();
        batch.extend(events.iter().map(|e| (kind::ENGINE, e.t.0, event_json(e))));
        self.stage(batch)?;
        self.inputs = n;
        self.record.extend(events);
        Ok(())
    }

    /// Records what happened outside the net, beside its events: an agent's act (e.g. a
    /// supervisor who let a decision expire unanswered) or a safety board's intervention. It
    /// changes nothing in the net; `explain` and the audit read it.
    pub fn record_world(&mut self, what: World, body: &serde_json::Value) -> Result<(), NodeError> {
        let k = match what {
            World::Agent => kind::AGENT,
            World::Safety => kind::SAFETY,
            World::Sealed => kind::SEALED,
        };
        self.stage(vec![(k, self.engine.now().0, body.to_string())])
    }

    /// How this node groups its commits (default: [`GroupCommit::default`]).
    pub fn group_commit(&mut self, commit: GroupCommit) -> Result<(), NodeError> {
        self.flush()?;
        self.commit = commit;
        Ok(())
    }

    /// Stages entries for the next commit, committing when the group is full or its first
    /// entry has waited long enough.
    fn stage(&mut self, batch: Vec<(&'static str, i64, String)>) -> Result<(), NodeError> {
        self.staged.push((std::time::Instant::now(), batch.len()));
        self.pending.extend(batch);
        let since = *self
            .pending_since
            .get_or_insert_with(std::time::Instant::now);
        // A group is due at its bound; it goes when the writer is free, so that while one
        // commit runs the next group grows (fewer, larger commits under load, and no queue of
        // groups adding to each one's wait); at four times the bound it goes regardless.
        let due = self.pending.len() >= self.commit.max_entries
            || since.elapsed() >= self.commit.max_wait;
        if (due && self.writer.idle()) || self.pending.len() >= 4 * self.commit.max_entries {
            self.hand_off()?;
        }
        Ok(())
    }

    /// Hands what is staged to the writer, to be committed while the node goes on.
    fn hand_off(&mut self) -> Result<(), NodeError> {
        if self.pending.is_empty() {
            return Ok(());
        }
        self.pending_since = None;
        let entries = std::mem::take(&mut self.pending);
        let staged = std::mem::take(&mut self.staged);
        self.writer
            .append(entries, staged)
            .map(|_| ())
            .map_err(NodeError::Writer)
    }

    /// Commits what is staged now and waits until everything handed to the writer is
    /// durable. A driver calls it when its feed goes quiet, so that nothing waits longer than
    /// the group's time bound; dropping the node commits too.
    pub fn flush(&mut self) -> Result<(), NodeError> {
        self.hand_off()?;
        self.writer.wait().map_err(NodeError::Writer)
    }

    /// True when staged entries have waited at least the group's time bound (a driver
    /// polling between inputs flushes then).
    pub fn flush_due(&self) -> bool {
        self.pending_since
            .is_some_and(|s| s.elapsed() >= self.commit.max_wait)
    }

    /// How long entries waited from being staged to being durable (with how many waited
    /// that long): the latency durability adds to an event, group commit included (taken and
    /// cleared).
    pub fn take_commit_waits(&mut self) -> Vec<(std::time::Duration, usize)> {
        self.writer.take_waits()
    }

    /// Starts keeping how long entries wait to be durable ([`Node::take_commit_waits`]).
    pub fn measure_commit_waits(&mut self) {
        self.writer.measure();
    }
}

impl Drop for Node {
    fn drop(&mut self) {
        // What is staged is committed on the way out; an error here has nowhere to go, and
        // what it loses is what a crash at this instant would (the feed is re-read).
        let _ = self.flush();
    }
}

impl Node {
    /// The task tokens the record holds for mission `id` ([`tasks_of`]).
    pub fn tasks_of(&self, id: &str) -> Vec<std::sync::Arc<tbcspn::Token>> {
        tasks_of(&self.roles, &self.record, id)
    }
}

/// The task tokens `record` holds for mission `id` (the `[[task]]` labels whose mission
/// field is `id`), in the order they formed.
pub fn tasks_of(roles: &Roles, record: &Record, id: &str) -> Vec<std::sync::Arc<tbcspn::Token>> {
    let mut tasks = roles
        .tasks
        .iter()
        .flat_map(|k| {
            record.tokens_labelled(&k.label).into_iter().filter(|t| {
                matches!(t.payload().get(k.mission.as_str()), Some(Value::Str(s)) if **s == *id)
            })
        })
        .cloned()
        .collect::<Vec<_>>();
    tasks.sort_by_key(|t| t.id());
    tasks
}

/// `t` in seconds for display.
pub fn secs(t_us: i64) -> f64 {
    Time(t_us).as_secs_f64()
}
