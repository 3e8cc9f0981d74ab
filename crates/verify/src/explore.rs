//! The explorer: every schedule of the input space on the grid, run on the real engine, as a
//! graph of reachable states.
//!
//! A state is the engine at a grid instant, at quiescence, with the inputs still to come.
//! From a state the moves are: *deliver* a pending input that may arrive now (the engine
//! publishes it and runs to quiescence), or *tick* to the next grid instant (the engine
//! expires what is due, at its exact instants, running to quiescence at each; an optional
//! input whose classes are over never comes; a mandatory one must have come). Inputs that
//! arrive at the same instant are delivered in every order. Every event of every move is
//! shown to every property.
//!
//! **Reductions** (`Reduction`):
//! - *merging*: a state already explored is not explored again. Its key is everything its
//!   future depends on: the instant, the inputs to come, whether the path is still nominal
//!   and has reached the goal, and every live token (place, label, payload, confidence,
//!   times, and a digest of its ancestry, which provenance properties read), in id order,
//!   without the ids themselves. The key is kept as a 128-bit hash, not the state: two
//!   different states with one hash would be merged and the second one's future left
//!   unexplored. With `n` states explored the chance of any such collision is at most
//!   `n² / 2¹²⁹` (the birthday bound, for a hash that behaves as random), which
//!   [`Stats::collision_bound`] gives and `gswarm verify` prints: 3.6 × 10⁻³⁰ for the coastal
//!   space's 49,231 states;
//! - *symmetry*: copies of one input template (concurrent targets) are interchangeable: the
//!   key is taken as the least over all permutations of the copies (their `#k` tags in
//!   strings and their pending inputs), so `k` targets cost up to `k!` times less;
//! - *partial order*: two inputs whose cones in the net (the places and transitions their
//!   tokens can reach, inhibitors included) are disjoint commute when they arrive at the same
//!   instant; only one order is tried.
//!
//! The ancestry digest ignores copy tags, and the partial-order reduction equates states
//! that differ only in token ids: both are sound for the properties of `props`, which read
//! labels, payload fields and times, never ids or tags.

use crate::fxmap::FxMap;
use crate::props::{Mode, Moment, Property};
use crate::space::Space;
use crate::timing::Grid;
use netspec::NetSpec;
use serde::Serialize;
use std::collections::hash_map::DefaultHasher;
use std::collections::{BTreeMap, HashSet};
use std::hash::{Hash, Hasher};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use tbcspn::{Config, DropReason, Engine, EventBody, Time, Token, TokenId, Value};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Reduction {
    pub merge: bool,
    pub symmetry: bool,
    pub partial_order: bool,
}

impl Reduction {
    pub const ALL: Reduction = Reduction {
        merge: true,
        symmetry: true,
        partial_order: true,
    };
    pub const NONE: Reduction = Reduction {
        merge: false,
        symmetry: false,
        partial_order: false,
    };
}

/// One step of a schedule.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "move", rename_all = "snake_case")]
pub enum Move {
    /// An input arrives; an authority input is signed for the live subject with this id (the
    /// explorer tries each live subject: a supervisor may sign for any of them).
    Deliver {
        at: Time,
        input: usize,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        subject: Option<u64>,
    },
    Tick {
        to: Time,
    },
}

#[derive(Debug)]
struct Trail {
    mv: Move,
    parent: Option<Arc<Trail>>,
    /// Moves from the root: the shorter of two counterexamples is reported.
    depth: usize,
}

fn moves(t: &Option<Arc<Trail>>) -> Vec<Move> {
    let mut out = Vec::new();
    let mut cur = t.clone();
    while let Some(n) = cur {
        out.push(n.mv.clone());
        cur = n.parent.clone();
    }
    out.reverse();
    out
}

fn step(mv: Move, parent: &Option<Arc<Trail>>) -> Option<Arc<Trail>> {
    Some(Arc::new(Trail {
        mv,
        depth: parent.as_ref().map_or(0, |p| p.depth) + 1,
        parent: parent.clone(),
    }))
}

#[derive(Clone)]
struct Node {
    engine: Engine,
    track: Track,
    at: usize,
    pending: u64,
    /// Inputs delivered at the current instant, in order (partial order reduction).
    last_now: Option<usize>,
    nominal: bool,
    trail: Option<Arc<Trail>>,
}

/// What the properties need to know of a path beyond the engine: every token seen (for
/// provenance), a digest of each one's ancestry, the live tokens, and which `eventually`
/// properties have been met.
#[derive(Clone, Debug, Default)]
pub struct Track {
    seen: FxMap<TokenId, Arc<Token>>,
    digest: FxMap<TokenId, u64>,
    /// The live tokens of each place, kept as events come (issue 18: rebuilding the whole
    /// set for every event made a pumping move quadratic, and `--states-max` never took
    /// effect).
    live: FxMap<Arc<str>, BTreeMap<TokenId, Arc<Token>>>,
    pub reached: Vec<bool>,
    /// Labels produced by firings on the path so far (the path's outcome).
    pub produced: std::collections::BTreeSet<Arc<str>>,
}

impl Track {
    pub fn new(props: usize) -> Track {
        Track {
            reached: vec![false; props],
            ..Track::default()
        }
    }

    /// Feeds one move's events to every property, in order, with the live tokens as each
    /// event left them; returns the failures (property index, instant, what happened).
    pub fn feed(
        &mut self,
        props: &[Property],
        events: &[tbcspn::Event],
        place_max: &mut BTreeMap<String, usize>,
    ) -> Vec<(usize, Time, String)> {
        let mut failures = Vec::new();
        for e in events {
            let mut dropped_full = false;
            let mut firing = None;
            let mut grown: Vec<Arc<str>> = Vec::new();
            match &e.body {
                EventBody::TokenEntered { token, places } => {
                    self.seen.insert(token.id(), token.clone());
                    let d = self.digest_of(token);
                    self.digest.insert(token.id(), d);
                    for p in places {
                        self.live
                            .entry(p.clone())
                            .or_default()
                            .insert(token.id(), token.clone());
                        grown.push(p.clone());
                    }
                }
                // Every bound the engine hits: an input dropped at a full place, a firing held
                // back by one (issue 18: a self-loop pump under a capacity passed `bounded`),
                // and any named bound (`steps_max`: a pump without one).
                EventBody::TokenDropped { reason, .. } => {
                    dropped_full = matches!(reason, DropReason::PlaceFull { .. });
                }
                EventBody::NotFired {
                    reason: tbcspn::Blocked::OutputPlaceFull { .. },
                    ..
                }
                | EventBody::BoundReached { .. } => dropped_full = true,
                EventBody::Fired(f) => {
                    for b in f.bound() {
                        if b.arc == tbcspn::ArcKind::Input {
                            if let Some(m) = self.live.get_mut(b.place) {
                                m.remove(&b.token.id());
                            }
                        }
                    }
                    for (p, t) in f.produced() {
                        self.produced.insert(t.label_arc().clone());
                        self.seen.insert(t.id(), t.clone());
                        let d = self.digest_of(t);
                        self.digest.insert(t.id(), d);
                        let p: Arc<str> = Arc::from(p);
                        self.live
                            .entry(p.clone())
                            .or_default()
                            .insert(t.id(), t.clone());
                        grown.push(p);
                    }
                    firing = Some(f);
                }
                EventBody::Expired { token, place, .. } => {
                    if let Some(m) = self.live.get_mut(place) {
                        m.remove(token);
                    }
                }
                _ => {}
            }
            for p in grown {
                let n = self.live.get(&p).map_or(0, BTreeMap::len);
                match place_max.get_mut(&*p) {
                    Some(m) => *m = (*m).max(n),
                    None => {
                        place_max.insert(p.to_string(), n);
                    }
                }
            }
            let live = &self.live;
            let moment = Moment {
                now: e.t,
                firing,
                dropped_full,
                live,
                seen: &self.seen,
            };
            for (k, p) in props.iter().enumerate() {
                let holds = p.formula.holds(&moment);
                match p.mode {
                    Mode::Never if holds => failures.push((k, e.t, describe(&e.body))),
                    Mode::Always if !holds => failures.push((k, e.t, describe(&e.body))),
                    Mode::NominalEventually if holds => self.reached[k] = true,
                    _ => {}
                }
            }
        }
        failures
    }

    /// A digest of a token's ancestry: labels and payloads (copy tags removed), recursively.
    fn digest_of(&self, t: &Token) -> u64 {
        let mut h = DefaultHasher::new();
        t.label().hash(&mut h);
        let mut tags = Vec::new();
        for (k, v) in t.payload().iter() {
            k.hash(&mut h);
            hash_value(v, &mut h, &mut tags);
        }
        let mut parents: Vec<u64> = t
            .provenance()
            .iter()
            .map(|p| self.digest.get(p).copied().unwrap_or(0))
            .collect();
        parents.sort();
        parents.hash(&mut h);
        h.finish()
    }
}

/// A property that failed, with the schedule that shows it.
#[derive(Clone, Debug, Serialize)]
pub struct Violation {
    pub property: String,
    pub schedule: Vec<Move>,
    /// The event at which it failed (engine time).
    pub at: Time,
    pub what: String,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct Stats {
    pub states: u64,
    pub transitions: u64,
    pub merged: u64,
    pub terminal: u64,
    /// The exploration stopped before it was complete (at `states_max`, or when the progress
    /// callback said so): nothing is proven, only violations found are real.
    pub truncated: bool,
    /// What stopped it: "states-max" or "asked" (the caller's limit, e.g. of time).
    pub stopped_by: Option<String>,
}

impl Stats {
    /// The chance that two of the states explored shared a 128-bit key and were merged
    /// wrongly: at most `n² / 2¹²⁹` (the birthday bound).
    pub fn collision_bound(&self) -> f64 {
        let n = self.states as f64;
        n * n / 2f64.powi(129)
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct Outcome {
    pub stats: Stats,
    pub violations: Vec<Violation>,
    /// The largest number of live tokens each place ever held.
    pub place_max: BTreeMap<String, usize>,
    /// Every distinct outcome: the labels a path's firings produced, sorted.
    pub finals: Vec<Vec<String>>,
    pub quantum_s: f64,
    pub grid_instants: usize,
    pub reduction: Reduction,
}

/// What an exploration proves of one property. The one reading of an outcome, so that no
/// report says "holds" of an exploration that stopped before it was complete (a partial
/// exploration proves nothing of a property it did not find violated).
#[derive(Clone, Copy, Debug)]
pub enum Finding<'a> {
    Holds,
    Violated(&'a Violation),
    /// Not violated in the states explored; the rest were not explored.
    Unknown,
}

impl Outcome {
    pub fn finding(&self, property: &str) -> Finding<'_> {
        match self.violations.iter().find(|v| v.property == property) {
            Some(v) => Finding::Violated(v),
            None if self.stats.truncated => Finding::Unknown,
            None => Finding::Holds,
        }
    }

    /// Whether the exploration proves every property it checked: it was complete and found
    /// nothing violated.
    pub fn proves_all(&self) -> bool {
        self.violations.is_empty() && !self.stats.truncated
    }
}

/// The most firings one move may take (the engine's `steps_max` while exploring): a move that
/// needs more is a pump, which `bounded` reports as soon as the engine stops it, and a
/// pumping net's moves stay short enough for `--states-max` and a time limit to take effect.
pub const STEPS_MAX: u64 = 10_000;

/// The engine every exploration, replay and counterexample runs on: `spec` built, with the
/// explorer's configuration and the model of the gate. One place, so that what replays a
/// schedule is exactly what explored it.
pub fn model_engine(spec: &NetSpec) -> Result<Engine, crate::VerifyError> {
    Ok(Engine::new(
        spec.build().map_err(crate::VerifyError::Net)?,
        Config {
            record_not_fired: false,
            steps_max: STEPS_MAX,
            ..Config::default()
        },
    )
    .with_authority(Box::new(crate::model_authority::ModelAuthority)))
}

/// A callback shown the statistics as the exploration goes; it returns false to stop it.
type Progress<'a> = Box<dyn FnMut(&Stats) -> bool + 'a>;

pub struct Explorer<'a> {
    ctx: Ctx<'a>,
    progress: Option<Progress<'a>>,
}

/// Everything a worker reads: shared by every thread, changed by none.
struct Ctx<'a> {
    spec: &'a NetSpec,
    space: &'a Space,
    grid: Grid,
    props: Vec<Property>,
    reduction: Reduction,
    states_max: u64,
    threads: usize,
    independent: Vec<Vec<bool>>,
    perms: Vec<Vec<u32>>,
    end: Time,
    quantum_s: f64,
}

impl std::fmt::Debug for Explorer<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Explorer")
            .field("threads", &self.ctx.threads)
            .field("states_max", &self.ctx.states_max)
            .finish()
    }
}

/// The visited set is split into shards, each behind its own lock, so that workers rarely
/// wait for one another.
const SHARDS: usize = 64;

/// What the workers share: the visited states, the pool of states waiting to be explored,
/// and the counts `states_max` and the progress callback read.
struct Shared {
    visited: Vec<Mutex<HashSet<u128>>>,
    pool: Mutex<Pool>,
    ready: Condvar,
    /// Workers waiting for work (a busy worker gives half its stack to the pool then).
    hungry: AtomicUsize,
    stop: AtomicBool,
    states: AtomicU64,
    merged: AtomicU64,
    transitions: AtomicU64,
    terminal: AtomicU64,
    threads: usize,
}

#[derive(Default)]
struct Pool {
    nodes: Vec<Node>,
    waiting: usize,
    done: bool,
}

/// A poisoned lock means a worker panicked; the data it guards (a set of keys, a stack) is
/// still whole, and the panic itself is propagated by the scope.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl Shared {
    fn stats(&self) -> Stats {
        Stats {
            states: self.states.load(Ordering::Relaxed),
            merged: self.merged.load(Ordering::Relaxed),
            transitions: self.transitions.load(Ordering::Relaxed),
            terminal: self.terminal.load(Ordering::Relaxed),
            truncated: false,
            stopped_by: None,
        }
    }

    fn halt(&self) {
        self.halt_locked(&mut lock(&self.pool));
    }

    /// [`Shared::halt`] for a caller already holding the pool's lock.
    fn halt_locked(&self, pool: &mut Pool) {
        self.stop.store(true, Ordering::Relaxed);
        pool.done = true;
        self.ready.notify_all();
    }
}

/// Stops every worker if the one holding it panics, so that the others do not wait forever
/// for its work; the panic itself reaches the caller through the scope.
struct HaltOnPanic<'s>(&'s Shared);

impl Drop for HaltOnPanic<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.halt();
        }
    }
}

/// What one worker found: merged into the outcome when all are done.
#[derive(Default)]
struct Found {
    /// The shortest counterexample of each failed property: its length and the violation.
    violations: BTreeMap<usize, (usize, Violation)>,
    place_max: BTreeMap<String, usize>,
    finals: HashSet<Vec<String>>,
    stopped_by: Option<String>,
    error: Option<crate::VerifyError>,
}

/// The places and transitions an input's token can reach.
fn cone(spec: &NetSpec, topics: &[Arc<str>]) -> (HashSet<String>, HashSet<String>) {
    let mut places: HashSet<String> = spec
        .places
        .iter()
        .filter(|p| {
            p.topics
                .iter()
                .any(|(t, _)| topics.iter().any(|x| **x == **t))
        })
        .map(|p| p.name.clone())
        .collect();
    let mut transitions = HashSet::new();
    loop {
        let before = (places.len(), transitions.len());
        for t in &spec.transitions {
            let touches = t
                .inputs
                .iter()
                .chain(&t.reads)
                .any(|a| places.contains(&a.place))
                || t.inhibitors.iter().any(|i| places.contains(&i.place));
            if touches {
                transitions.insert(t.name.clone());
                for o in &t.outputs {
                    places.insert(o.place.clone());
                }
            }
        }
        if (places.len(), transitions.len()) == before {
            return (places, transitions);
        }
    }
}

fn permutations(k: u32) -> Vec<Vec<u32>> {
    let mut out = vec![vec![]];
    for n in 1..=k {
        let mut next = Vec::new();
        for p in &out {
            for pos in 0..=p.len() {
                let mut q = p.clone();
                q.insert(pos, n);
                next.push(q);
            }
        }
        out = next;
    }
    out
}

/// Hashes a payload value with its copy tags (`#k`) left out and collected, in order.
fn hash_value(v: &Value, h: &mut DefaultHasher, tags: &mut Vec<u32>) {
    match v {
        Value::Null => 0u8.hash(h),
        Value::Bool(b) => (1u8, *b).hash(h),
        Value::Int(i) => (2u8, *i).hash(h),
        Value::Float(x) => (3u8, x.to_bits()).hash(h),
        Value::Str(s) => {
            4u8.hash(h);
            let b = s.as_bytes();
            let mut i = 0;
            while i < b.len() {
                if b[i] == b'#' && i + 1 < b.len() && b[i + 1].is_ascii_digit() {
                    let mut k = 0u32;
                    i += 1;
                    while i < b.len() && b[i].is_ascii_digit() {
                        k = k.saturating_mul(10).saturating_add(u32::from(b[i] - b'0'));
                        i += 1;
                    }
                    tags.push(k);
                    b'#'.hash(h);
                } else {
                    b[i].hash(h);
                    i += 1;
                }
            }
        }
        Value::Pos(p) => (5u8, p.e_m.to_bits(), p.n_m.to_bits(), p.u_m.to_bits()).hash(h),
        Value::List(l) => {
            (6u8, l.len()).hash(h);
            for x in l.iter() {
                hash_value(x, h, tags);
            }
        }
        Value::Map(m) => {
            (7u8, m.len()).hash(h);
            for (k, x) in m.iter() {
                k.hash(h);
                hash_value(x, h, tags);
            }
        }
    }
}

impl<'a> Explorer<'a> {
    pub fn new(
        spec: &'a NetSpec,
        space: &'a Space,
        grid: Grid,
        props: Vec<Property>,
        reduction: Reduction,
        states_max: u64,
    ) -> Explorer<'a> {
        let cones: Vec<_> = space
            .inputs
            .iter()
            .map(|i| {
                let topics: Vec<Arc<str>> = i
                    .draft
                    .head
                    .topics()
                    .iter()
                    .map(|t| t.name.clone())
                    .collect();
                cone(spec, &topics)
            })
            .collect();
        let n = space.inputs.len();
        let mut independent = vec![vec![false; n]; n];
        for i in 0..n {
            for j in 0..n {
                independent[i][j] = i != j
                    && cones[i].0.is_disjoint(&cones[j].0)
                    && cones[i].1.is_disjoint(&cones[j].1);
            }
        }
        let perms = if reduction.symmetry && space.copies > 1 {
            permutations(space.copies)
        } else {
            vec![(1..=space.copies).collect()]
        };
        let end = Time(grid.instants.last().map_or(0, |t| t.0) + grid.quantum);
        let quantum_s = grid.quantum as f64 / 1e6;
        Explorer {
            ctx: Ctx {
                spec,
                space,
                grid,
                props,
                reduction,
                states_max,
                threads: 1,
                independent,
                perms,
                end,
                quantum_s,
            },
            progress: None,
        }
    }

    /// Called for every state the calling thread explores, and at least every 10 ms while it
    /// waits for work; returning false stops the exploration there (a time limit: the crate
    /// reads no clock itself), which is then partial.
    pub fn on_progress(&mut self, f: impl FnMut(&Stats) -> bool + 'a) {
        self.progress = Some(Box::new(f));
    }

    /// Explores on `n` threads (the calling one and `n - 1` more; at least one). The outcomes,
    /// place bounds and verdicts do not depend on `n` once the exploration is complete. The
    /// counts of states and merges can, by states that differ only in how their tokens are
    /// numbered (docs/verify.md), and a property that fails is reported with the shortest
    /// counterexample found, which of two equally short ones depending on which thread got
    /// there first.
    pub fn threads(mut self, n: usize) -> Explorer<'a> {
        self.ctx.threads = n.max(1);
        self
    }

    pub fn run(mut self) -> Result<Outcome, crate::VerifyError> {
        let mut progress = self.progress.take();
        self.ctx.run(progress.as_mut())
    }
}

impl<'a> Ctx<'a> {
    fn run(&self, progress: Option<&mut Progress<'a>>) -> Result<Outcome, crate::VerifyError> {
        let engine = model_engine(self.spec)?;
        let all = if self.space.inputs.len() == 64 {
            u64::MAX
        } else {
            (1u64 << self.space.inputs.len()) - 1
        };
        let mut root = Node {
            engine,
            track: Track::new(self.props.len()),
            at: 0,
            pending: all,
            last_now: None,
            nominal: true,
            trail: None,
        };
        if let Some(first) = self.grid.instants.first().copied() {
            root.engine
                .advance(first)
                .map_err(crate::VerifyError::Engine)?;
        }
        let shared = Shared {
            visited: (0..SHARDS).map(|_| Mutex::new(HashSet::new())).collect(),
            pool: Mutex::new(Pool {
                nodes: vec![root],
                ..Pool::default()
            }),
            ready: Condvar::new(),
            hungry: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
            states: AtomicU64::new(0),
            merged: AtomicU64::new(0),
            transitions: AtomicU64::new(0),
            terminal: AtomicU64::new(0),
            threads: self.threads,
        };
        let this = self;
        let mut found = Vec::new();
        std::thread::scope(|scope| {
            let others: Vec<_> = (1..this.threads)
                .map(|_| {
                    scope.spawn(|| {
                        let mut f = Found::default();
                        this.work(&shared, None, &mut f);
                        f
                    })
                })
                .collect();
            let mut mine = Found::default();
            this.work(&shared, progress, &mut mine);
            found.push(mine);
            for h in others {
                match h.join() {
                    Ok(f) => found.push(f),
                    Err(panic) => std::panic::resume_unwind(panic),
                }
            }
        });
        self.outcome(&shared, found)
    }

    /// All workers' findings as one outcome: the shortest counterexample of each property, in
    /// the order of the properties.
    fn outcome(&self, shared: &Shared, found: Vec<Found>) -> Result<Outcome, crate::VerifyError> {
        let mut stats = shared.stats();
        let mut best: BTreeMap<usize, (usize, Violation)> = BTreeMap::new();
        let mut place_max: BTreeMap<String, usize> = BTreeMap::new();
        let mut finals: HashSet<Vec<String>> = HashSet::new();
        for f in found {
            if let Some(e) = f.error {
                return Err(e);
            }
            if stats.stopped_by.is_none() {
                stats.stopped_by = f.stopped_by;
            }
            for (k, v) in f.violations {
                match best.get(&k) {
                    Some(b) if b.0 <= v.0 => {}
                    _ => {
                        best.insert(k, v);
                    }
                }
            }
            for (p, n) in f.place_max {
                let m = place_max.entry(p).or_insert(0);
                *m = (*m).max(n);
            }
            finals.extend(f.finals);
        }
        stats.truncated = stats.stopped_by.is_some();
        let mut finals: Vec<Vec<String>> = finals.into_iter().collect();
        finals.sort();
        Ok(Outcome {
            stats,
            violations: best.into_values().map(|(_, v)| v).collect(),
            place_max,
            finals,
            quantum_s: self.quantum_s,
            grid_instants: self.grid.instants.len(),
            reduction: self.reduction,
        })
    }

    /// One worker: explores depth first from its own stack, takes from the pool when the
    /// stack is empty, and gives the bottom half of its stack (the states nearest the root,
    /// with the largest futures) to the pool when another worker waits.
    fn work(&self, shared: &Shared, mut progress: Option<&mut Progress<'a>>, found: &mut Found) {
        let _halt = HaltOnPanic(shared);
        let mut stack: Vec<Node> = Vec::new();
        loop {
            let node = match stack.pop() {
                Some(n) => n,
                None => match self.take(shared, &mut progress, found) {
                    Some(n) => n,
                    None => return,
                },
            };
            if shared.stop.load(Ordering::Relaxed) {
                return;
            }
            if self.reduction.merge {
                let k = self.key(&node);
                let shard = &shared.visited[(k as usize) % SHARDS];
                if !lock(shard).insert(k) {
                    shared.merged.fetch_add(1, Ordering::Relaxed);
                    continue;
                }
            }
            if shared.states.fetch_add(1, Ordering::Relaxed) >= self.states_max {
                shared.states.fetch_sub(1, Ordering::Relaxed);
                found.stopped_by = Some("states-max".into());
                shared.halt();
                return;
            }
            if let Some(p) = progress.as_mut() {
                if !p(&shared.stats()) {
                    found.stopped_by = Some("asked".into());
                    shared.halt();
                    return;
                }
            }
            if let Err(e) = self.expand(node, &mut stack, found, shared) {
                found.error = Some(e);
                shared.halt();
                return;
            }
            if shared.hungry.load(Ordering::Relaxed) > 0 && stack.len() > 1 {
                let give: Vec<Node> = stack.drain(..stack.len() / 2).collect();
                let mut pool = lock(&shared.pool);
                pool.nodes.extend(give);
                shared.ready.notify_all();
            }
        }
    }

    /// The next state from the pool, waiting while other workers may still give some; `None`
    /// when every worker waits (the exploration is complete) or it was stopped.
    fn take(
        &self,
        shared: &Shared,
        progress: &mut Option<&mut Progress<'a>>,
        found: &mut Found,
    ) -> Option<Node> {
        let mut pool = lock(&shared.pool);
        loop {
            if pool.done {
                return None;
            }
            if let Some(n) = pool.nodes.pop() {
                return Some(n);
            }
            pool.waiting += 1;
            if pool.waiting == shared.threads {
                pool.done = true;
                shared.ready.notify_all();
                return None;
            }
            shared.hungry.fetch_add(1, Ordering::Relaxed);
            pool = match shared
                .ready
                .wait_timeout(pool, std::time::Duration::from_millis(10))
            {
                Ok((g, _)) => g,
                Err(poisoned) => poisoned.into_inner().0,
            };
            shared.hungry.fetch_sub(1, Ordering::Relaxed);
            pool.waiting -= 1;
            if let Some(p) = progress.as_mut() {
                if !pool.done && !p(&shared.stats()) {
                    found.stopped_by = Some("asked".into());
                    shared.halt_locked(&mut pool);
                    return None;
                }
            }
        }
    }

    fn expand(
        &self,
        node: Node,
        stack: &mut Vec<Node>,
        found: &mut Found,
        shared: &Shared,
    ) -> Result<(), crate::VerifyError> {
        let now = self.grid.instants[node.at];
        let next = self.grid.instants.get(node.at + 1).copied();
        let to = next.unwrap_or(self.end);
        // Time may pass unless a mandatory input would miss its classes.
        let tick = !(0..self.space.inputs.len()).any(|i| {
            node.pending & (1 << i) != 0
                && !self.space.inputs[i].optional
                && self.space.inputs[i].over_by(to)
        });
        // Deliveries now.
        for i in (0..self.space.inputs.len()).rev() {
            if node.pending & (1 << i) == 0 || !self.space.inputs[i].may_arrive(now) {
                continue;
            }
            if self.reduction.partial_order {
                if let Some(j) = node.last_now {
                    if i < j && self.independent[i][j] {
                        continue;
                    }
                }
            }
            let input = &self.space.inputs[i];
            // Outside testing (issue 18): the model signed only for the lowest-id live
            // subject, so "the approval released a mission for the other threat" was never
            // explored; every live subject is a branch.
            for (subject, draft) in
                crate::model_authority::bindings(self.spec, &node.engine, input.at(now))
            {
                let mut child = node.clone();
                child.pending &= !(1 << i);
                child.last_now = Some(i);
                let first = input.classes[0];
                if !(input.nominal && first.lo <= now && now <= first.hi) {
                    child.nominal = false;
                }
                child.trail = step(
                    Move::Deliver {
                        at: now,
                        input: i,
                        subject,
                    },
                    &node.trail,
                );
                // A refused token (stale on arrival, no subscriber) is an event like any other.
                let _ = child.engine.inject(now, draft);
                self.observe(&mut child, found);
                shared.transitions.fetch_add(1, Ordering::Relaxed);
                stack.push(child);
            }
        }
        if !tick {
            return Ok(());
        }
        // Time passes: the state itself becomes the child (one clone less a state).
        let mut child = node;
        child.last_now = None;
        for i in 0..self.space.inputs.len() {
            let input = &self.space.inputs[i];
            if child.pending & (1 << i) == 0 {
                continue;
            }
            // A nominal input that missed its first class leaves the nominal set.
            if input.nominal && input.classes[0].hi < to {
                child.nominal = false;
            }
            if input.over_by(to) {
                child.pending &= !(1 << i);
            }
        }
        child.trail = step(Move::Tick { to }, &child.trail);
        child
            .engine
            .advance(to)
            .map_err(crate::VerifyError::Engine)?;
        self.observe(&mut child, found);
        shared.transitions.fetch_add(1, Ordering::Relaxed);
        match next {
            Some(_) => {
                child.at += 1;
                stack.push(child);
            }
            None => {
                shared.terminal.fetch_add(1, Ordering::Relaxed);
                self.terminal(&child, found);
            }
        }
        Ok(())
    }

    fn terminal(&self, node: &Node, found: &mut Found) {
        let labels: Vec<String> = node.track.produced.iter().map(|l| l.to_string()).collect();
        found.finals.insert(labels);
        for (k, p) in self.props.iter().enumerate() {
            if p.mode == Mode::NominalEventually && node.nominal && !node.track.reached[k] {
                let what = format!(
                    "the nominal evidence set ended without meeting `{}`",
                    p.name
                );
                self.fail(k, node, self.end, what, found);
            }
        }
    }

    fn fail(&self, k: usize, node: &Node, at: Time, what: String, found: &mut Found) {
        let depth = node.trail.as_ref().map_or(0, |t| t.depth);
        if found.violations.get(&k).is_some_and(|(d, _)| *d <= depth) {
            return;
        }
        found.violations.insert(
            k,
            (
                depth,
                Violation {
                    property: self.props[k].name.clone(),
                    schedule: moves(&node.trail),
                    at,
                    what,
                },
            ),
        );
    }

    fn observe(&self, node: &mut Node, found: &mut Found) {
        let events = node.engine.take_events();
        for (k, at, what) in node.track.feed(&self.props, &events, &mut found.place_max) {
            self.fail(k, node, at, what, found);
        }
    }

    fn key(&self, node: &Node) -> u128 {
        let mut tokens: Vec<(TokenId, &str, &Arc<Token>)> =
            node.engine.live().map(|(p, t)| (t.id(), &**p, t)).collect();
        tokens.sort_by_key(|t| t.0);
        let ids: Vec<TokenId> = tokens.iter().map(|t| t.0).collect();
        // A token in two places is listed twice: named by its first listing.
        let name = |id: TokenId| {
            let i = ids.partition_point(|x| *x < id);
            (ids.get(i) == Some(&id)).then_some(i as u64)
        };
        // Each token once: a hash of everything but its copy tags, and the tags in order;
        // a permutation then only renames the tags.
        let sigs: Vec<(u64, Vec<u32>)> = tokens
            .iter()
            .map(|(id, p, t)| {
                let mut h = DefaultHasher::new();
                let mut tags = Vec::new();
                p.hash(&mut h);
                t.label().hash(&mut h);
                for (k, v) in t.payload().iter() {
                    k.hash(&mut h);
                    hash_value(v, &mut h, &mut tags);
                }
                t.confidence().to_bits().hash(&mut h);
                t.t().0.hash(&mut h);
                t.ttl().0.hash(&mut h);
                node.track.digest.get(id).copied().unwrap_or(0).hash(&mut h);
                (h.finish(), tags)
            })
            .collect();
        // What the engine would do next beyond its marking (the candidates its transitions
        // keep, the tokens they have yet to search from, the searches parked on inhibiting
        // tokens), each token named by its place in id order: the same for every
        // permutation, which renames copies and not tokens. Without it two states with one
        // marking and different parked searches were one state, though they can fire
        // differently once the inhibitor leaves.
        let schedule = {
            let mut h = DefaultHasher::new();
            node.engine.hash_schedule(&name, &mut h);
            h.finish()
        };
        let mut best: Option<u128> = None;
        for perm in &self.perms {
            let mut h1 = DefaultHasher::new();
            let mut h2 = DefaultHasher::new();
            0xA5u8.hash(&mut h2);
            let mut both = |x: u64| {
                x.hash(&mut h1);
                x.hash(&mut h2);
            };
            both(node.at as u64);
            both(u64::from(node.nominal));
            both(schedule);
            let pending = (0..self.space.inputs.len())
                .filter(|i| node.pending & (1 << i) != 0)
                .fold(0u64, |m, i| m | 1 << self.permuted(i, perm));
            both(pending);
            for r in &node.track.reached {
                both(u64::from(*r));
            }
            for l in &node.track.produced {
                let mut h = DefaultHasher::new();
                l.hash(&mut h);
                both(h.finish());
            }
            both(
                node.last_now
                    .map_or(u64::MAX, |j| self.permuted(j, perm) as u64),
            );
            for (sig, tags) in &sigs {
                both(*sig);
                for t in tags {
                    let k = *t as usize;
                    both(if k >= 1 && k <= perm.len() {
                        u64::from(perm[k - 1])
                    } else {
                        u64::from(*t)
                    });
                }
            }
            let k = ((h1.finish() as u128) << 64) | h2.finish() as u128;
            best = Some(best.map_or(k, |b| b.min(k)));
        }
        best.unwrap_or(0)
    }

    fn permuted(&self, i: usize, perm: &[u32]) -> usize {
        let input = &self.space.inputs[i];
        if input.copy == 0 {
            return i;
        }
        let want = perm[input.copy as usize - 1];
        self.space
            .inputs
            .iter()
            .position(|x| x.template == input.template && x.copy == want)
            .unwrap_or(i)
    }
}

fn describe(e: &EventBody) -> String {
    match e {
        EventBody::Fired(f) => {
            let produced: Vec<String> = f
                .produced()
                .map(|(p, t)| format!("{} #{} in {p}", t.label(), t.id().0))
                .collect();
            let bound: Vec<String> = f
                .bound()
                .map(|b| format!("{} #{}", b.token.label(), b.token.id().0))
                .collect();
            format!(
                "{} fired on [{}] and produced [{}]",
                f.transition(),
                bound.join(", "),
                produced.join(", ")
            )
        }
        EventBody::TokenEntered { token, places } => {
            format!("{} #{} entered {:?}", token.label(), token.id().0, places)
        }
        EventBody::TokenDropped { token, reason } => {
            format!("{} #{} dropped: {reason:?}", token.label(), token.id().0)
        }
        EventBody::Expired {
            token,
            label,
            place,
        } => {
            format!("{label} #{} expired from {place}", token.0)
        }
        other => other.kind().to_string(),
    }
}
