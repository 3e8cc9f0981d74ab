//! Net files: the TOML format in which nets are written, and its compilation into a
//! `tbcspn` net; also the JSON-lines format of timestamped input tokens that a run reads.
//!
//! This crate owns parsing, validation with positions (every problem found, each with file,
//! line and column), CEL compilation of guards and output expressions, and the Graphviz
//! rendering of a net. It must not run nets or touch the network; it reads only the text it
//! is handed (the caller opens files).

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

mod dot;
pub mod edit;
mod expr;
mod format;
mod inputs;

pub use dot::to_dot;
pub use expr::{
    compile, reads_id, reads_time, CompileError, Compiled, Ty, VarDecl, MAX_DEPTH, MAX_SOURCE,
    MAX_STRING, V,
};
pub use inputs::{
    advance_line, draft_line, input_line, parse_inputs, text_from_bytes, Call, InputEvent,
    InputLineError,
};

use format::{NetFile, NumOrExpr, TopicOut, TopicSpec};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::sync::Arc;
use tbcspn::{
    Binding, ChoicePolicy, EvalError, EvalErrorKind, InhibitorScope, Net, NetBuilder, Payload,
    PlaceDef, Produced, Span, Subscription, TokenHead, Topic, TransitionDef, Value, ValueKind,
    WindowRule, SUBJECT_FIELD,
};
use toml::Spanned;

/// Default `tokens_per_place_max` when a place does not set `capacity`.
pub const PLACE_CAPACITY_DEFAULT: usize = 100_000;

/// What kind of problem a diagnostic reports; callers and tests branch on this.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Problem {
    /// The TOML itself is malformed, or a field has the wrong shape.
    Syntax,
    /// A name that is defined twice.
    Duplicate,
    /// A reference to a place that does not exist.
    UnknownPlace,
    /// An expression names a variable, field or function that does not exist.
    UnknownName,
    /// An expression combines values of the wrong types.
    TypeMismatch,
    /// An expression that does not parse, or uses CEL outside the supported subset.
    BadExpression,
    /// A value outside its allowed range (negative window, capacity 0, unknown rule...).
    BadValue,
}

/// One problem, with its place in the file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Diagnostic {
    pub file: String,
    pub line: usize,
    pub col: usize,
    pub problem: Problem,
    pub message: String,
}

/// `message` with every character [`tbcspn::is_unprintable`] refuses written as its escape
/// (`\u{202e}`): a diagnostic quotes the file's own names, and one holding a control or
/// bidirectional character would garble or forge the lines it is printed on. The TOML
/// parser's own messages (`Problem::Syntax`) keep their line breaks.
fn printable(message: String, problem: Problem) -> String {
    match tbcspn::escape_unprintable(&message, problem == Problem::Syntax) {
        std::borrow::Cow::Borrowed(_) => message,
        std::borrow::Cow::Owned(escaped) => escaped,
    }
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}:{}:{}: {:?}: {}",
            self.file, self.line, self.col, self.problem, self.message
        )
    }
}

/// Every problem found in a net file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NetFileError {
    pub diagnostics: Vec<Diagnostic>,
}

impl NetFileError {
    /// The kind of the first problem.
    pub fn kind(&self) -> Option<Problem> {
        self.diagnostics.first().map(|d| d.problem)
    }
}

impl fmt::Display for NetFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, d) in self.diagnostics.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{d}")?;
        }
        Ok(())
    }
}

impl std::error::Error for NetFileError {}

/// A place as written, for display and export.
#[derive(Clone, Debug)]
pub struct PlaceInfo {
    pub name: String,
    pub doc: String,
    pub topics: Vec<(String, f64)>,
    pub capacity: usize,
    pub schema: Vec<(String, ValueKind)>,
    /// What the net declares a token here says of the object it names, if it does.
    pub affiliation: Option<Affiliation>,
    /// The longest a token from outside may live here (`ttl_max_s`), if the net says.
    pub ttl_max: Option<Span>,
}

/// What the net has decided an object is, as a common operational picture shows it (the
/// affiliations of Cursor on Target and MIL-STD-2525).
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Affiliation {
    /// Reported, not yet interpreted.
    Pending,
    Unknown,
    Friend,
    Neutral,
    Suspect,
    Hostile,
}

impl Affiliation {
    pub const ALL: [Affiliation; 6] = [
        Affiliation::Pending,
        Affiliation::Unknown,
        Affiliation::Friend,
        Affiliation::Neutral,
        Affiliation::Suspect,
        Affiliation::Hostile,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Affiliation::Pending => "pending",
            Affiliation::Unknown => "unknown",
            Affiliation::Friend => "friend",
            Affiliation::Neutral => "neutral",
            Affiliation::Suspect => "suspect",
            Affiliation::Hostile => "hostile",
        }
    }

    pub fn parse(s: &str) -> Option<Affiliation> {
        Affiliation::ALL.into_iter().find(|a| a.name() == s)
    }
}

#[derive(Clone, Debug)]
pub struct ArcInfo {
    pub place: String,
    pub var: String,
    pub multiplicity: u32,
}

#[derive(Clone, Debug)]
pub struct OutputInfo {
    pub place: String,
    pub label: String,
    pub when: Option<String>,
    /// The produced token's TTL when it is a constant, in seconds.
    pub ttl_s: Option<f64>,
    /// The source of every expression of this output (confidence, ttl, payload fields).
    pub exprs: Vec<String>,
    /// The payload fields the produced token carries (exactly these), sorted.
    pub fields: Vec<String>,
    /// What each of those fields can be, in the same order.
    pub payload: Vec<FieldInfo>,
}

/// What a payload field of a produced token can be, as far as the net file says.
#[derive(Clone, Debug)]
pub struct FieldInfo {
    /// Its kind, where the expression's type says it; `None` where only the tokens bound
    /// decide (a field read from a place with no schema).
    pub kind: Option<ValueKind>,
    /// Its value, where the expression reads no token (the same on every firing).
    pub constant: Option<Value>,
}

/// An inhibitor arc as written. `when` is `(var, condition)` for a conditional one.
#[derive(Clone, Debug)]
pub struct InhibitorInfo {
    pub place: String,
    pub scope: InhibitorScope,
    pub when: Option<(String, String)>,
}

/// A transition as written, for display and export.
#[derive(Clone, Debug)]
pub struct TransitionInfo {
    pub name: String,
    pub doc: String,
    pub priority: i32,
    pub inputs: Vec<ArcInfo>,
    pub reads: Vec<ArcInfo>,
    pub inhibitors: Vec<InhibitorInfo>,
    pub window: Option<WindowRule>,
    pub guard: Option<String>,
    pub outputs: Vec<OutputInfo>,
}

#[derive(Clone, Debug)]
enum Num {
    Const(f64),
    Expr(Compiled),
}

impl Num {
    fn eval(&self, b: &Binding<'_>) -> Result<f64, EvalError> {
        match self {
            Num::Const(x) => Ok(*x),
            Num::Expr(c) => c.eval_f64(b),
        }
    }
}

#[derive(Clone, Debug)]
struct OutputCode {
    place: String,
    head: Arc<TokenHead>,
    when: Option<Compiled>,
    confidence: Num,
    ttl_s: Num,
    /// `ttl_s` converted once, when it is a constant.
    ttl: Option<Span>,
    payload: Vec<(Arc<str>, Compiled)>,
}

#[derive(Clone, Debug)]
struct TransitionCode {
    guard: Option<Compiled>,
    /// The compiled `when` of each conditional inhibitor, in order.
    inhibitors: Vec<Compiled>,
    outputs: Vec<OutputCode>,
}

/// A parsed, checked and compiled net file. [`NetSpec::build`] makes engine nets from it as
/// often as needed without compiling again.
#[derive(Clone, Debug)]
pub struct NetSpec {
    pub name: String,
    pub doc: String,
    pub policy: ChoicePolicy,
    pub places: Vec<PlaceInfo>,
    pub transitions: Vec<TransitionInfo>,
    /// What the net declares its places and labels to be (authority, missions, commands).
    pub roles: Roles,
    code: Vec<TransitionCode>,
    /// Each place's schema with the net's shared field names (see `Cx::names`).
    schemas: Vec<expr::Schema>,
    /// The text it was parsed from (a node stores it; the mesh derives its command net
    /// from it).
    source: Arc<str>,
}

/// The roles a net declares: code that needs to know what a mission or a command is reads
/// them here, never a label of a particular net.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Roles {
    pub authority: Vec<AuthorityInfo>,
    /// Mission labels with their id fields.
    pub missions: Vec<(String, String)>,
    pub commands: Vec<CommandInfo>,
    pub tasks: Vec<TaskInfo>,
    /// The vehicles the net's task outputs name (literal values of their vehicle field),
    /// in file order, once each: the fleet a deployment gives every sector.
    pub fleet: Vec<String>,
    /// What each decision the net takes yields, sorted (see [`DecisionRule`]).
    pub decisions: Vec<DecisionRule>,
}

/// One way the net takes a decision: from which authority place, about a token of which
/// subject place, which decision of which kind, and what the firing yields (places and
/// labels, sorted). Read from the transitions' arcs and guards, names aside.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct DecisionRule {
    pub place: String,
    pub subject_place: String,
    pub decision: String,
    pub kind: String,
    pub yields: Vec<(String, String)>,
}

impl Roles {
    /// Who decides what: the authority places and their subjects, the missions, tasks and
    /// commands, and what each decision yields. A change of a live net must leave it as it
    /// is (`node::check_change`): changing who may release what is a new deployment, not an
    /// edit.
    pub fn same_authority_as(&self, other: &Roles) -> bool {
        self.authority == other.authority
            && self.missions == other.missions
            && self.tasks == other.tasks
            && self.commands == other.commands
            && self.decisions == other.decisions
    }
}

/// A vehicle task label: which payload fields name its vehicle and its mission.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskInfo {
    pub label: String,
    pub vehicle: String,
    pub mission: String,
}

/// A vehicle command label: which executor carries it out, and where its goal is.
#[derive(Clone, Debug, PartialEq)]
pub struct CommandInfo {
    pub label: String,
    /// `quadrotor` or `ugv` (see [`EXECUTORS`]).
    pub executor: String,
    /// The payload field holding the goal position.
    pub goal: String,
}

/// One authority place and what its decisions are about.
#[derive(Clone, Debug, PartialEq)]
pub struct AuthorityInfo {
    pub place: String,
    pub subjects: Vec<String>,
    pub position: String,
    /// The label its decisions carry when a tool signs them (default `Decision`).
    pub label: String,
    /// The topic a tool publishes them on: the place's first subscription (empty if none).
    pub topic: String,
    /// The labels the net's transitions produce into the subject places, with the topics
    /// they carry: what a decision is about.
    pub subject_labels: Vec<(String, Vec<String>)>,
    /// For each subject place, the mission types the net's transitions decide it under:
    /// read from every guard that binds a decision of this place to a token of that place
    /// (`d.payload.subject == s.id`) and requires `d.payload.mission_type == "…"`. What a
    /// tool signs for a subject there (an interception of a threat, the resolution of a
    /// held conflict), never a claim of the signer.
    pub decided_as: Vec<(String, Vec<String>)>,
}

impl AuthorityInfo {
    /// The mission types decisions about a token of `subject_place` are taken under.
    pub fn mission_types_for(&self, subject_place: &str) -> &[String] {
        self.decided_as
            .iter()
            .find(|(p, _)| p == subject_place)
            .map_or(&[], |(_, m)| m.as_slice())
    }
}

/// Every way the net takes a decision (see [`DecisionRule`]), sorted.
fn decision_rules(raw: &NetFile, roles: &Roles) -> Vec<DecisionRule> {
    use expr::Term;
    let mut out = Vec::new();
    for t in &raw.transitions {
        let guard = t.guard.as_ref().map(|g| g.get_ref().as_str()).unwrap_or("");
        let eqs = expr::Conjuncts::of(guard);
        let path = Term::path;
        let literal = |of: &Term| eqs.literal(of).map(str::to_string);
        let mut yields: Vec<(String, String)> = t
            .outputs
            .iter()
            .map(|o| (o.place.get_ref().clone(), o.label.get_ref().clone()))
            .collect();
        yields.sort();
        for d in t
            .inputs
            .iter()
            .filter(|i| roles.is_authority_place(i.place.get_ref()))
        {
            let dv = d.var.get_ref().as_str();
            let field = path(&[dv, "payload", SUBJECT_FIELD]);
            let subject_place = t
                .inputs
                .iter()
                .chain(&t.reads)
                .find(|s| eqs.equates(&field, &path(&[s.var.get_ref(), "id"])))
                .map(|s| s.place.get_ref().clone())
                .unwrap_or_default();
            out.push(DecisionRule {
                place: d.place.get_ref().clone(),
                subject_place,
                decision: literal(&path(&[dv, "payload", "decision"])).unwrap_or_default(),
                kind: literal(&path(&[dv, "payload", tbcspn::MISSION_TYPE_FIELD]))
                    .unwrap_or_default(),
                yields: yields.clone(),
            });
        }
    }
    out.sort();
    out.dedup();
    out
}

/// What the net's transitions decide tokens of each subject place of `place` under, read
/// off the net's decision rules: the kinds of every rule taking a decision from `place`
/// about a token of that subject place.
fn decided_as(
    rules: &[DecisionRule],
    place: &str,
    subjects: &[String],
) -> Vec<(String, Vec<String>)> {
    subjects
        .iter()
        .map(|sp| {
            let mut kinds: Vec<String> = Vec::new();
            for r in rules {
                if r.place == place
                    && r.subject_place == *sp
                    && !r.kind.is_empty()
                    && !kinds.contains(&r.kind)
                {
                    kinds.push(r.kind.clone());
                }
            }
            (sp.clone(), kinds)
        })
        .collect()
}

impl Roles {
    /// The id field of `label` if it is a mission.
    pub fn mission_id_field(&self, label: &str) -> Option<&str> {
        self.missions
            .iter()
            .find(|(l, _)| l == label)
            .map(|(_, f)| f.as_str())
    }
    /// The command declaration of `label`, if it is a vehicle command.
    pub fn command(&self, label: &str) -> Option<&CommandInfo> {
        self.commands.iter().find(|c| c.label == label)
    }
    /// Whether `label` is a mission.
    pub fn is_mission(&self, label: &str) -> bool {
        self.mission_id_field(label).is_some()
    }
    /// Whether `place` is an authority place.
    pub fn is_authority_place(&self, place: &str) -> bool {
        self.authority.iter().any(|a| a.place == place)
    }
    /// The places whose tokens some authority place's decisions are about (a place may be
    /// listed by more than one).
    pub fn subject_places(&self) -> impl Iterator<Item = &str> {
        self.authority
            .iter()
            .flat_map(|a| a.subjects.iter().map(String::as_str))
    }
    /// Whether `place` holds subjects of decision.
    pub fn is_subject_place(&self, place: &str) -> bool {
        self.subject_places().any(|s| s == place)
    }
    /// The task declaration of `label`, if it is a vehicle task.
    pub fn task(&self, label: &str) -> Option<&TaskInfo> {
        self.tasks.iter().find(|t| t.label == label)
    }
    /// Whether `label` is what some authority place's decisions are about.
    pub fn is_subject_label(&self, label: &str) -> bool {
        self.authority
            .iter()
            .any(|a| a.subject_labels.iter().any(|(l, _)| l == label))
    }
    /// The label decisions carry, if the net declares exactly one authority place.
    pub fn decision_label(&self) -> Option<&str> {
        match self.authority.as_slice() {
            [a] => Some(a.label.as_str()),
            _ => None,
        }
    }
}

/// Why a mission transition's guard does not bind its decision `d` (an input from an
/// authority place) to an approval of its subject, if it does not: among the guard's
/// top-level conjuncts there must be `d.payload.subject == s.id`, with `s` a token the
/// transition takes from one of that place's subject places, and `d.payload.decision ==
/// "approve"`. Read from the guard's syntax tree, so that no other form (a comparison of
/// the field with itself, a string, anything under `||`) passes.
fn binding_problem(
    roles: &Roles,
    t: &format::Transition,
    d: &format::Arc,
    guard: &str,
) -> Option<String> {
    decision_problem(roles, t, d, guard, true)
}

/// [`binding_problem`] for any transition taking a decision: bound to its subject, of a named
/// kind, and — `approving` — an approval, else a decision named by a literal (`"approve"`
/// or `"deny"`: a transition that takes a denial says so).
fn decision_problem(
    roles: &Roles,
    t: &format::Transition,
    d: &format::Arc,
    guard: &str,
    approving: bool,
) -> Option<String> {
    use expr::Term;
    let dv = d.var.get_ref().as_str();
    let subjects: Vec<&str> = roles
        .authority
        .iter()
        .find(|a| a.place == *d.place.get_ref())
        .map(|a| a.subjects.iter().map(String::as_str).collect())
        .unwrap_or_default();
    let subject_vars: Vec<&str> = t
        .inputs
        .iter()
        .chain(&t.reads)
        .filter(|a| subjects.contains(&a.place.get_ref().as_str()))
        .map(|a| a.var.get_ref().as_str())
        .collect();
    let path = Term::path;
    let eqs = expr::Conjuncts::of(guard);
    let decision_field = path(&[dv, "payload", SUBJECT_FIELD]);
    if !subject_vars
        .iter()
        .any(|s| eqs.equates(&decision_field, &path(&[s, "id"])))
    {
        return Some(format!(
            "does not bind the decision `{dv}` to its subject: it needs `{dv}.payload.{SUBJECT_FIELD} == s.id` as a conjunct, `s` a token taken from {}",
            if subjects.is_empty() { "a subject place".to_string() } else { subjects.join(" or ") }
        ));
    }
    let decision = path(&[dv, "payload", "decision"]);
    if approving && !eqs.equates(&decision, &Term::Str("approve".into())) {
        return Some(format!(
            "does not require the decision `{dv}` to approve: it needs `{dv}.payload.decision == \"approve\"` as a conjunct"
        ));
    }
    if !approving
        && !["approve", "deny"]
            .iter()
            .any(|v| eqs.equates(&decision, &Term::Str((*v).into())))
    {
        return Some(format!(
            "does not say which decision `{dv}` must be: it needs `{dv}.payload.decision == \"approve\"` (or `\"deny\"`) as a conjunct"
        ));
    }
    // And what kind of decision: without it, an approval given for anything else about the
    // subject (the resolution of a conflict) would release the mission, and the engine could
    // not refuse a decision of the wrong kind at the door.
    let kind = path(&[dv, "payload", tbcspn::MISSION_TYPE_FIELD]);
    if eqs.literal(&kind).is_none() {
        return Some(format!(
            "does not say what kind of decision `{dv}` must be: it needs `{dv}.payload.mission_type == \"…\"` as a conjunct"
        ));
    }
    None
}

/// The executor kinds a `[[command]]` may name.
pub const EXECUTORS: [&str; 2] = ["quadrotor", "ugv"];

impl NetSpec {
    /// Where a decision about a token labelled `label` goes: the authority place one of whose
    /// subject places the net produces `label` into, that subject place, and the mission
    /// types the net decides it under (see [`AuthorityInfo::decided_as`]).
    pub fn decision_for(&self, label: &str) -> Option<(&AuthorityInfo, &str, &[String])> {
        self.roles.authority.iter().find_map(|a| {
            a.subjects
                .iter()
                .find(|sp| {
                    self.transitions
                        .iter()
                        .flat_map(|t| &t.outputs)
                        .any(|o| o.place == **sp && o.label == label)
                })
                .map(|sp| (a, sp.as_str(), a.mission_types_for(sp)))
        })
    }

    /// The net file's text.
    /// The places (by index) each transition takes from (inputs and reads) and puts into.
    fn flow(&self) -> Vec<(Vec<usize>, Vec<usize>)> {
        let index = |name: &str| self.places.iter().position(|p| p.name == name);
        self.transitions
            .iter()
            .map(|t| {
                let from = t
                    .inputs
                    .iter()
                    .chain(&t.reads)
                    .filter_map(|a| index(&a.place));
                let to = t.outputs.iter().filter_map(|o| index(&o.place));
                (from.collect(), to.collect())
            })
            .collect()
    }

    /// What a token in each place (by index) says of the object it names: the place's
    /// declared affiliation; undeclared, a subject of decision is hostile, and any other
    /// place says at least what the places it is formed from say (a report pending, an
    /// interpretation unknown): an undeclared place downstream of a threat, a log of it,
    /// reads hostile, not unknown (an outside review's: "furthest wins" let any such place
    /// turn a hostile track unknown).
    pub fn affiliations(&self) -> Vec<Affiliation> {
        let flow = self.flow();
        let produced: Vec<bool> = (0..self.places.len())
            .map(|i| flow.iter().any(|(_, to)| to.contains(&i)))
            .collect();
        let fixed: Vec<bool> = self
            .places
            .iter()
            .map(|p| p.affiliation.is_some() || self.roles.is_subject_place(&p.name))
            .collect();
        let mut a: Vec<Affiliation> = self
            .places
            .iter()
            .zip(&produced)
            .map(|(p, produced)| match p.affiliation {
                Some(a) => a,
                None if self.roles.is_subject_place(&p.name) => Affiliation::Hostile,
                None if !produced => Affiliation::Pending,
                None => Affiliation::Unknown,
            })
            .collect();
        // Readings only rise, one step of the flow a round, over six values: it settles.
        for _ in 0..=self.places.len() {
            let mut changed = false;
            for (from, to) in &flow {
                let Some(graver) = from.iter().map(|&i| a[i]).max() else {
                    continue;
                };
                for &o in to {
                    if !fixed[o] && graver > a[o] {
                        a[o] = graver;
                        changed = true;
                    }
                }
            }
            if !changed {
                break;
            }
        }
        a
    }

    /// Each place's rank along the net's flow (by index; ranks are 0..n, all distinct): what
    /// the picture and the console call a track's *furthest* token. First the firings that at
    /// least separate the place from where the flow starts (a place no transition produces
    /// is 0; a transition's outputs lie one past the furthest of its inputs and reads; a
    /// place that a topic feeds as well, such as a command node's threats forwarded by its
    /// sectors, is where its transitions put it); then, at the same depth, the graver reading
    /// ([`NetSpec::affiliations`]: hostile over suspect over ... over pending); then the
    /// file's order. Read from the file's order alone, a net that declared its radar place
    /// last showed every threat as a pending report (an outside review).
    pub fn flow_ranks(&self) -> Vec<usize> {
        let n = self.places.len();
        let flow = self.flow();
        let mut depth: Vec<usize> = (0..n)
            .map(|i| {
                if flow.iter().any(|(_, to)| to.contains(&i)) {
                    usize::MAX
                } else {
                    0
                }
            })
            .collect();
        // Shortest depths only fall, one step of the flow a round: n rounds reach them all.
        for _ in 0..=n {
            let mut changed = false;
            for (from, to) in &flow {
                let d = from
                    .iter()
                    .map(|&i| depth[i])
                    .max()
                    .unwrap_or(0)
                    .saturating_add(1);
                for &o in to {
                    if d < depth[o] {
                        depth[o] = d;
                        changed = true;
                    }
                }
            }
            if !changed {
                break;
            }
        }
        let gravity = self.affiliations();
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by_key(|&i| (depth[i], gravity[i], i));
        let mut rank = vec![0; n];
        for (r, i) in order.into_iter().enumerate() {
            rank[i] = r;
        }
        rank
    }

    pub fn source(&self) -> &str {
        &self.source
    }

    /// The same text, shared: a reader that derives something from the net once keeps this
    /// to know the net it derived it from (`Arc::ptr_eq`; the clone it keeps stops the
    /// address from being reused by another net's text).
    pub fn source_shared(&self) -> &Arc<str> {
        &self.source
    }

    /// The authority place an outside token would enter (one of its topics is that place's
    /// subscription), with what the net declares about it; `None` if it is bound for none.
    pub fn authority_for(&self, topics: &[tbcspn::Topic]) -> Option<&AuthorityInfo> {
        self.roles.authority.iter().find(|a| {
            self.places
                .iter()
                .find(|p| p.name == a.place)
                .is_some_and(|p| {
                    topics
                        .iter()
                        .any(|t| p.topics.iter().any(|(name, _)| name.as_str() == &*t.name))
                })
        })
    }

    /// The same net with every synchronisation window narrowed by `by` (never below zero):
    /// the conservative windows of a node fusing evidence stamped by clocks that may
    /// disagree (`by` is twice their skew bound; see `crates/mesh/src/skew.rs`).
    pub fn with_windows_shrunk(mut self, by: Span) -> NetSpec {
        let shrink = |b: Span| Span((b.0 - by.0).max(0));
        for t in &mut self.transitions {
            t.window = t.window.map(|w| match w {
                WindowRule::Expiry { ths } => WindowRule::Expiry { ths: shrink(ths) },
                WindowRule::Creation { w } => WindowRule::Creation { w: shrink(w) },
            });
        }
        self.name = format!("{}-windows-less-{}us", self.name, by.0);
        self
    }

    /// The same net with every synchronisation window removed, windowed inhibitors made
    /// `any`: the "opportunistic fusion" baseline, which fuses whatever live evidence there
    /// is regardless of when it was observed.
    pub fn without_windows(mut self) -> NetSpec {
        for t in &mut self.transitions {
            t.window = None;
            for i in &mut t.inhibitors {
                i.scope = InhibitorScope::Any;
            }
        }
        self.name = format!("{}-without-windows", self.name);
        self
    }

    /// A fresh engine net.
    pub fn build(&self) -> Result<Net, NetFileError> {
        let mut b = NetBuilder::new(&self.name).policy(self.policy);
        for (i, p) in self.places.iter().enumerate() {
            b.add_place(PlaceDef {
                name: Arc::from(p.name.as_str()),
                subscriptions: p
                    .topics
                    .iter()
                    .map(|(t, r)| Subscription {
                        topic: Arc::from(t.as_str()),
                        relevance_min: *r,
                    })
                    .collect(),
                capacity: p.capacity,
                ttl_max: p.ttl_max,
                schema: self.schemas.get(i).cloned().unwrap_or_default(),
                authority: self
                    .roles
                    .authority
                    .iter()
                    .find(|a| a.place == p.name)
                    .map(|a| tbcspn::AuthorityRole {
                        subjects: a.subjects.iter().map(|s| Arc::from(s.as_str())).collect(),
                        position_field: Arc::from(a.position.as_str()),
                        decided_as: a
                            .decided_as
                            .iter()
                            .map(|(p, k)| {
                                (
                                    Arc::from(p.as_str()),
                                    k.iter().map(|k| Arc::from(k.as_str())).collect(),
                                )
                            })
                            .collect(),
                    }),
            });
        }
        for (info, code) in self.transitions.iter().zip(&self.code) {
            b.add_transition(engine_transition(info, code));
        }
        let r = &self.roles;
        let own = r
            .missions
            .iter()
            .map(|(l, _)| l)
            .chain(r.tasks.iter().map(|k| &k.label))
            .chain(r.commands.iter().map(|c| &c.label));
        for label in own {
            b.add_internal_label(label);
        }
        b.build().map_err(|errors| NetFileError {
            diagnostics: errors
                .into_iter()
                .map(|e| Diagnostic {
                    file: self.name.clone(),
                    line: 1,
                    col: 1,
                    problem: Problem::BadValue,
                    message: printable(e.to_string(), Problem::BadValue),
                })
                .collect(),
        })
    }
}

fn engine_transition(info: &TransitionInfo, code: &TransitionCode) -> TransitionDef {
    let mut t = TransitionDef::new(&info.name).priority(info.priority);
    for a in &info.inputs {
        t = t.input(&a.place, &a.var, a.multiplicity);
    }
    for a in &info.reads {
        t = t.read(&a.place, &a.var);
    }
    let mut conditions = code.inhibitors.iter();
    for i in &info.inhibitors {
        match (&i.when, conditions.next().filter(|_| i.when.is_some())) {
            (Some((var, _)), Some(c)) => {
                let c = c.clone();
                t = t.inhibitor_when(&i.place, i.scope, var, move |b: &Binding<'_>| {
                    c.eval_bool(b)
                });
            }
            _ => t = t.inhibitor(&i.place, i.scope),
        }
    }
    if let Some(w) = info.window {
        t = t.window(w);
    }
    if let Some(g) = code.guard.clone() {
        t = t.guard(move |b: &Binding<'_>| g.eval_bool(b));
    }
    for o in &code.outputs {
        let o2 = o.clone();
        t = t.output(&o.place, move |b: &Binding<'_>| produce(&o2, b));
    }
    t
}

fn produce(o: &OutputCode, b: &Binding<'_>) -> Result<Option<Produced>, EvalError> {
    if let Some(w) = &o.when {
        if !w.eval_bool(b)? {
            return Ok(None);
        }
    }
    let confidence = o.confidence.eval(b)?;
    let ttl = match o.ttl {
        Some(ttl) => ttl,
        None => {
            let ttl_s = o.ttl_s.eval(b)?;
            Span::from_secs_f64(ttl_s).ok_or_else(|| {
                EvalError::new(
                    EvalErrorKind::OutOfRange,
                    format!("ttl_s {ttl_s} is not a valid duration"),
                )
            })?
        }
    };
    let mut fields = Vec::with_capacity(o.payload.len());
    let mut room = MAX_PAYLOAD;
    for (k, c) in &o.payload {
        let v = c.eval(b)?.to_value()?;
        room = value_room(&v, room, 1).ok_or_else(|| {
            EvalError::new(
                EvalErrorKind::OutOfRange,
                format!(
                    "a payload larger than {MAX_PAYLOAD} bytes or nested more than {MAX_NESTING} deep (at field `{k}`)"
                ),
            )
        })?;
        fields.push((k.clone(), v));
    }
    Ok(Some(Produced {
        head: o.head.clone(),
        confidence,
        ttl,
        // Sorted and without duplicates since the net was compiled.
        payload: Payload::from_sorted(fields),
    }))
}

/// The most a produced token's payload may hold, counted as its strings' bytes plus eight
/// bytes a value (shared parts counted each time they appear, as a record writes them): a
/// payload that grows each firing (an output nesting its own input twice) fails the firing,
/// which the engine records as `eval_failed`, before it fills memory.
pub const MAX_PAYLOAD: usize = 256 * 1024;

/// What is left of `room` once `v` is counted, or `None` when it does not fit or nests more
/// than [`MAX_NESTING`] deep (an output wrapping its own input once more each firing would
/// otherwise grow a value that overflows the stack of whatever walks it). Stops as soon as
/// either is exceeded, so a value shared exponentially often costs no more than `room`.
fn value_room(v: &Value, room: usize, depth: usize) -> Option<usize> {
    let room = room.checked_sub(8)?;
    if depth > MAX_NESTING {
        return None;
    }
    match v {
        Value::Str(s) => room.checked_sub(s.len()),
        Value::List(l) => l.iter().try_fold(room, |r, x| value_room(x, r, depth + 1)),
        Value::Map(m) => m.iter().try_fold(room, |r, (k, x)| {
            value_room(x, r.checked_sub(k.len())?, depth + 1)
        }),
        _ => Some(room),
    }
}

/// How deeply a produced payload may nest lists and maps.
pub const MAX_NESTING: usize = 32;

/// Parses, checks and compiles a net file. `file` names it in diagnostics.
pub fn parse_net(file: &str, text: &str) -> Result<NetSpec, NetFileError> {
    let mut cx = Cx {
        file,
        text,
        diags: Vec::new(),
        names: BTreeMap::new(),
    };
    // A control or invisible character anywhere in the file, in a comment as in a string,
    // makes what a reviewer reads differ from what the net is (the "Trojan Source" pattern:
    // an outside review hid a moved position behind bidi controls in a comment, and `net
    // diff` showed them raw). Such a character is written as an escape where a string
    // needs one, and the decoded text is checked where it is used.
    if let Some((at, c)) = text
        .char_indices()
        .find(|&(_, c)| !matches!(c, '\n' | '\r' | '\t') && tbcspn::is_unprintable(c))
    {
        let msg = format!(
            "the file holds the control or invisible character U+{:04X}: write it as an escape \
             in a string, or not at all (what a reviewer reads must be what the net is)",
            c as u32
        );
        cx.diag(at, Problem::BadValue, msg);
        return Err(cx.finish());
    }
    let raw: NetFile = match toml::from_str(text) {
        Ok(r) => r,
        Err(e) => {
            let at = e.span().map(|s| s.start).unwrap_or(0);
            cx.diag(at, Problem::Syntax, e.message().to_string());
            return Err(cx.finish());
        }
    };
    let docs = std::iter::once(&raw.net.doc)
        .chain(raw.places.iter().map(|p| &p.doc))
        .chain(raw.transitions.iter().map(|t| &t.doc));
    if let Some(d) = docs.into_iter().find(|d| {
        d.chars()
            .any(|c| !matches!(c, '\n' | '\t') && tbcspn::is_unprintable(c))
    }) {
        let msg = format!(
            "a doc {d:?} holds a control or invisible character: docs are shown to operators \
             and reviewers as they are"
        );
        cx.diag(0, Problem::BadValue, msg);
    }
    let spec = cx.net(raw);
    if cx.diags.is_empty() {
        Ok(spec)
    } else {
        Err(cx.finish())
    }
}

struct Cx<'a> {
    file: &'a str,
    text: &'a str,
    diags: Vec<Diagnostic>,
    /// Every payload field name of the net, once: schemas, the fields guards read and the
    /// fields outputs write share one allocation per name, so that a guard finds a field of
    /// a token this net produced by comparing pointers (see [`tbcspn::FieldName`]).
    names: BTreeMap<String, Arc<str>>,
}

impl Cx<'_> {
    fn name(&mut self, s: &str) -> Arc<str> {
        if let Some(n) = self.names.get(s) {
            return n.clone();
        }
        let n: Arc<str> = Arc::from(s);
        self.names.insert(s.to_string(), n.clone());
        n
    }

    /// A place's schema with the net's shared field names (`None` when it has none).
    fn schema_of(&mut self, place: &PlaceInfo) -> Option<Arc<expr::Schema>> {
        if place.schema.is_empty() {
            return None;
        }
        Some(Arc::new(
            place
                .schema
                .iter()
                .map(|(k, v)| (self.name(k), *v))
                .collect(),
        ))
    }

    fn line_col(&self, offset: usize) -> (usize, usize) {
        // An offset from an expression's diagnostics may fall inside a character of the file
        // (fuzzing found one after a multi-byte character): it names the character it is in.
        let mut offset = offset.min(self.text.len());
        while !self.text.is_char_boundary(offset) {
            offset -= 1;
        }
        let before = &self.text[..offset];
        let line = before.matches('\n').count() + 1;
        let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        (line, col)
    }

    fn diag(&mut self, offset: usize, problem: Problem, message: String) {
        let (line, col) = self.line_col(offset);
        self.diags.push(Diagnostic {
            file: self.file.to_string(),
            line,
            col,
            problem,
            message: printable(message, problem),
        });
    }

    fn finish(&mut self) -> NetFileError {
        let mut diagnostics = std::mem::take(&mut self.diags);
        diagnostics.sort_by_key(|d| (d.line, d.col));
        NetFileError { diagnostics }
    }

    /// Where the text of a string value starts, after its opening quote(s).
    fn string_start<T>(&self, s: &Spanned<T>) -> usize {
        let start = s.span().start;
        let rest = self.text.get(start..).unwrap_or("");
        if rest.starts_with("\"\"\"") || rest.starts_with("'''") {
            // A newline right after the opening quotes is not part of the string.
            let skip = if rest[3..].starts_with('\n') { 4 } else { 3 };
            start + skip
        } else if rest.starts_with('"') || rest.starts_with('\'') {
            start + 1
        } else {
            start
        }
    }

    fn net(&mut self, raw: NetFile) -> NetSpec {
        let policy = match raw.net.choice.as_ref().map(|c| c.get_ref().as_str()) {
            None | Some("priority") => ChoicePolicy::Priority,
            Some("random") => ChoicePolicy::Random,
            Some(other) => {
                let at = raw.net.choice.as_ref().map_or(0, |c| c.span().start);
                self.diag(
                    at,
                    Problem::BadValue,
                    format!("choice must be \"priority\" or \"random\", not {other:?}"),
                );
                ChoicePolicy::Priority
            }
        };
        if raw.net.name.is_empty() || tbcspn::has_unprintable(&raw.net.name) {
            let msg = format!(
                "the net's name {:?} must be a name: not empty, and no control or invisible \
                 character (it is printed in every timeline and report)",
                raw.net.name
            );
            self.diag(0, Problem::BadValue, msg);
        }
        let names = raw
            .places
            .iter()
            .map(|p| ("place name", &p.name))
            .chain(raw.transitions.iter().map(|t| ("transition name", &t.name)))
            .chain(
                raw.authority
                    .iter()
                    .filter_map(|a| a.label.as_ref())
                    .map(|l| ("authority label", l)),
            )
            .chain(raw.commands.iter().map(|c| ("command label", &c.label)))
            .chain(raw.tasks.iter().map(|t| ("task label", &t.label)))
            .map(|(what, n)| (what, n.get_ref().as_str(), n.span().start));
        // What no token can carry (an input's topic, field name or label with such a
        // character is refused at the door): a topic or schema field written so is one no
        // input ever matches, and a label so one no decision or vehicle could be sent.
        let parts = raw.places.iter().flat_map(|p| {
            let at = p.name.span().start;
            let topics = p.topics.iter().map(move |t| match t {
                TopicSpec::Name(n) | TopicSpec::Weighted { topic: n, .. } => {
                    ("topic", n.as_str(), at)
                }
            });
            let fields = p
                .schema
                .iter()
                .map(|(f, k)| ("schema field", f.as_str(), k.span().start));
            topics.chain(fields)
        });
        for (what, n, at) in names.chain(parts) {
            if n.is_empty() || tbcspn::has_unprintable(n) {
                let msg = format!(
                    "{what} {n:?} must be a name: not empty, and no control or invisible \
                     character (it is printed in every timeline and explanation, and no \
                     token can carry it)"
                );
                self.diag(at, Problem::BadValue, msg);
            }
        }
        let places: Vec<PlaceInfo> = raw.places.iter().map(|p| self.place(p)).collect();
        for (i, p) in raw.places.iter().enumerate() {
            if raw.places[..i]
                .iter()
                .any(|q| q.name.get_ref() == p.name.get_ref())
            {
                let msg = format!("place `{}` is defined twice", p.name.get_ref());
                self.diag(p.name.span().start, Problem::Duplicate, msg);
            }
        }
        let mut transitions = Vec::new();
        let mut code = Vec::new();
        for (i, t) in raw.transitions.iter().enumerate() {
            if raw.transitions[..i]
                .iter()
                .any(|q| q.name.get_ref() == t.name.get_ref())
            {
                let msg = format!("transition `{}` is defined twice", t.name.get_ref());
                self.diag(t.name.span().start, Problem::Duplicate, msg);
            }
            let (info, c) = self.transition(t, &places);
            transitions.push(info);
            code.push(c);
        }
        let schemas = places
            .iter()
            .map(|p| self.schema_of(p).map_or_else(Vec::new, |s| (*s).clone()))
            .collect();
        let roles = self.roles(&raw, &places);
        NetSpec {
            name: raw.net.name,
            doc: raw.net.doc,
            policy,
            places,
            transitions,
            roles,
            code,
            schemas,
            source: Arc::from(self.text),
        }
    }

    /// The `[[authority]]`, `[[mission]]` and `[[command]]` declarations, checked.
    fn roles(&mut self, raw: &NetFile, places: &[PlaceInfo]) -> Roles {
        let mut roles = Roles::default();
        self.authority_roles(raw, places, &mut roles);
        for m in &raw.missions {
            let label = m.label.get_ref();
            let produced = raw
                .transitions
                .iter()
                .flat_map(|t| &t.outputs)
                .any(|o| o.label.get_ref() == label);
            if !produced {
                // A misspelt mission label made the real missions no mission: the check that a
                // mission forms only from a decision, and the engine's refusal of missions
                // from outside, then applied to nothing (an outside review's net passed).
                let mut labels: Vec<&str> = raw
                    .transitions
                    .iter()
                    .flat_map(|t| &t.outputs)
                    .map(|o| o.label.get_ref().as_str())
                    .collect();
                labels.sort_unstable();
                labels.dedup();
                let msg = format!(
                    "mission `{label}` is declared, but no transition produces a `{label}` \
                     token (they produce {}): the checks that a mission forms only from a \
                     decision would apply to nothing",
                    labels.join(", ")
                );
                self.diag(m.label.span().start, Problem::BadValue, msg);
            }
            roles
                .missions
                .push((label.clone(), m.id_field.get_ref().clone()));
        }
        self.missions_form_from_decisions(raw, &roles);
        self.decisions_bind_their_subjects(raw, places, &roles);
        roles.decisions = decision_rules(raw, &roles);
        for a in &mut roles.authority {
            a.decided_as = decided_as(&roles.decisions, &a.place, &a.subjects);
        }
        self.one_label_per_place(raw);
        self.no_transition_mints_decisions(raw, &roles);
        self.commands_tasks_and_fleet(raw, &mut roles);
        self.dispatch_descends_from_approvals(raw, places, &roles);
        roles
    }

    /// The `[[authority]]` places, each a place of this net with subject places whose
    /// position field is a position.
    fn authority_roles(&mut self, raw: &NetFile, places: &[PlaceInfo], roles: &mut Roles) {
        let known = |cx: &mut Self, name: &toml::Spanned<String>, what: &str| {
            let found = places.iter().any(|p| p.name == *name.get_ref());
            if !found {
                let msg = format!("{what} `{}` is not a place of this net", name.get_ref());
                cx.diag(name.span().start, Problem::UnknownPlace, msg);
            }
            found
        };
        for a in &raw.authority {
            if roles
                .authority
                .iter()
                .any(|x| x.place == *a.place.get_ref())
            {
                let msg = format!("authority place `{}` is declared twice", a.place.get_ref());
                self.diag(a.place.span().start, Problem::Duplicate, msg);
            }
            known(self, &a.place, "authority place");
            if a.subjects.is_empty() {
                let msg = "an authority place needs the subject places its decisions are about";
                self.diag(a.place.span().start, Problem::BadValue, msg.into());
            }
            for s in &a.subjects {
                if known(self, s, "subject place") {
                    let schema = places.iter().find(|p| p.name == *s.get_ref());
                    let typed = schema
                        .and_then(|p| p.schema.iter().find(|(f, _)| f == a.position.get_ref()));
                    if let Some((_, kind)) = typed {
                        if *kind != ValueKind::Pos {
                            let msg = format!(
                                "subject place `{}`: position field `{}` is not a position",
                                s.get_ref(),
                                a.position.get_ref()
                            );
                            self.diag(a.position.span().start, Problem::TypeMismatch, msg);
                        }
                    }
                }
            }
            roles.authority.push(AuthorityInfo {
                place: a.place.get_ref().clone(),
                subjects: a.subjects.iter().map(|s| s.get_ref().clone()).collect(),
                position: a.position.get_ref().clone(),
                label: a
                    .label
                    .as_ref()
                    .map_or_else(|| "Decision".to_string(), |l| l.get_ref().clone()),
                topic: places
                    .iter()
                    .find(|p| p.name == *a.place.get_ref())
                    .and_then(|p| p.topics.first())
                    .map(|(t, _)| t.clone())
                    .unwrap_or_default(),
                // Filled in from the decision rules once every authority place is known.
                decided_as: Vec::new(),
                subject_labels: {
                    let mut v: Vec<(String, Vec<String>)> = Vec::new();
                    for o in raw.transitions.iter().flat_map(|t| &t.outputs) {
                        if a.subjects.iter().any(|s| s.get_ref() == o.place.get_ref())
                            && !v.iter().any(|(l, _)| l == o.label.get_ref())
                        {
                            let topics = o.topics.iter().map(|t| match t {
                                format::TopicOut::Name(n) => n.clone(),
                                format::TopicOut::Weighted { topic, .. } => topic.clone(),
                            });
                            v.push((o.label.get_ref().clone(), topics.collect()));
                        }
                    }
                    v
                },
            });
        }
    }

    fn missions_form_from_decisions(&mut self, raw: &NetFile, roles: &Roles) {
        // A mission forms only from a decision: every transition that produces a mission label
        // consumes a token of an authority place, and its guard binds that decision to its
        // subject (`d.payload.subject == …`). Checked here, before a net can run anywhere; what
        // the guard then requires of the decision is the verifier's `authorised` property.
        for t in &raw.transitions {
            for o in &t.outputs {
                if !roles.is_mission(o.label.get_ref()) {
                    continue;
                }
                let decision = t
                    .inputs
                    .iter()
                    .find(|i| roles.is_authority_place(i.place.get_ref()));
                let guard = t.guard.as_ref().map(|g| g.get_ref().as_str()).unwrap_or("");
                let problem = match decision {
                    None => Some(format!(
                        "mission `{}` is produced by `{}`, which consumes no decision from an authority place ({}): a mission forms only from a decision",
                        o.label.get_ref(),
                        t.name.get_ref(),
                        roles.authority.iter().map(|a| a.place.as_str()).collect::<Vec<_>>().join(", ")
                    )),
                    Some(d) => binding_problem(roles, t, d, guard).map(|why| {
                        format!(
                            "mission `{}` is produced by `{}`, whose guard {why}",
                            o.label.get_ref(),
                            t.name.get_ref(),
                        )
                    }),
                };
                if let Some(msg) = problem {
                    self.diag(o.label.span().start, Problem::BadValue, msg);
                }
            }
        }
    }

    /// No transition reads a decision. Every transition that takes one names which (`decision`), of what kind
    /// (`mission_type`) and about which of the tokens it takes (`subject`); a token of a
    /// subject place (a threat awaiting authorisation, a held conflict) is taken only together
    /// with a decision bound to it, so that nothing resolves a conflict or consumes a threat
    /// but a decision; and a mission that says who authorised it says the decision's signer.
    fn decisions_bind_their_subjects(
        &mut self,
        raw: &NetFile,
        places: &[PlaceInfo],
        roles: &Roles,
    ) {
        use expr::Term;
        for t in &raw.transitions {
            let guard = t.guard.as_ref().map(|g| g.get_ref().as_str()).unwrap_or("");
            let decisions: Vec<&format::Arc> = t
                .inputs
                .iter()
                .filter(|i| roles.is_authority_place(i.place.get_ref()))
                .collect();
            // A decision read, not taken, could be used any number of times (one approval,
            // or one denial left in its place, lifting every later conflict).
            for r in t
                .reads
                .iter()
                .filter(|r| roles.is_authority_place(r.place.get_ref()))
            {
                let msg = format!(
                    "`{}` reads `{}` from the authority place `{}`: a decision is taken by the one transition it decides, never read",
                    t.name.get_ref(),
                    r.var.get_ref(),
                    r.place.get_ref()
                );
                self.diag(r.place.span().start, Problem::BadValue, msg);
            }
            self.denials_yield_nothing_hostile(t, &decisions, guard, places, roles);
            for d in &decisions {
                if let Some(why) = decision_problem(roles, t, d, guard, false) {
                    let msg = format!(
                        "`{}` takes a decision but its guard {why}",
                        t.name.get_ref()
                    );
                    self.diag(d.place.span().start, Problem::BadValue, msg);
                }
            }
            let eqs = expr::Conjuncts::of(guard);
            let path = Term::path;
            for s in &t.inputs {
                let Some(a) = roles
                    .authority
                    .iter()
                    .find(|a| a.subjects.iter().any(|p| p == s.place.get_ref()))
                else {
                    continue;
                };
                let subject = path(&[s.var.get_ref(), "id"]);
                let bound = decisions.iter().any(|d| {
                    let field = path(&[d.var.get_ref(), "payload", SUBJECT_FIELD]);
                    d.place.get_ref() == &a.place && eqs.equates(&field, &subject)
                });
                if !bound {
                    let msg = format!(
                        "`{}` takes `{}` from the subject place `{}` without a decision from `{}` bound to it (`d.payload.{SUBJECT_FIELD} == {}.id`): what awaits a decision is taken only by one",
                        t.name.get_ref(),
                        s.var.get_ref(),
                        s.place.get_ref(),
                        a.place,
                        s.var.get_ref()
                    );
                    self.diag(s.place.span().start, Problem::BadValue, msg);
                }
            }
            for o in t
                .outputs
                .iter()
                .filter(|o| roles.is_mission(o.label.get_ref()))
            {
                let Some(e) = o.payload.get("authorised_by") else {
                    continue;
                };
                let said = e.get_ref().trim();
                // The decision's source or its signed `authorised_by`: the gate admits a
                // decision only when both are its key's holder.
                if !decisions.iter().any(|d| {
                    let v = d.var.get_ref();
                    said == format!("{v}.source") || said == format!("{v}.payload.authorised_by")
                }) {
                    let msg = format!(
                        "mission `{}`'s `authorised_by` must be the signer of the decision it is released by (`d.source` or `d.payload.authorised_by`), not `{said}`",
                        o.label.get_ref()
                    );
                    self.diag(e.span().start, Problem::BadValue, msg);
                }
            }
        }
    }

    /// A transition taking a denial yields nothing hostile: no suspect or hostile token, no
    /// subject awaiting a decision, no mission.
    fn denials_yield_nothing_hostile(
        &mut self,
        t: &format::Transition,
        decisions: &[&format::Arc],
        guard: &str,
        places: &[PlaceInfo],
        roles: &Roles,
    ) {
        use expr::Term;
        let denies = decisions.iter().any(|d| {
            let field = Term::Path(vec![
                d.var.get_ref().clone(),
                "payload".into(),
                "decision".into(),
            ]);
            expr::Conjuncts::of(guard).equates(&field, &Term::Str("deny".into()))
        });
        for o in t.outputs.iter().filter(|_| denies) {
            let place = places.iter().find(|p| p.name == *o.place.get_ref());
            let hostile = place.is_some_and(|p| {
                matches!(
                    p.affiliation,
                    Some(Affiliation::Suspect | Affiliation::Hostile)
                )
            });
            let subject = roles
                .authority
                .iter()
                .any(|a| a.subjects.iter().any(|sp| sp == o.place.get_ref()));
            if hostile || subject || roles.is_mission(o.label.get_ref()) {
                let msg = format!(
                    "`{}` takes a denial and produces `{}` into `{}`: a denial yields nothing suspect, hostile, awaiting a decision or a mission",
                    t.name.get_ref(),
                    o.label.get_ref(),
                    o.place.get_ref()
                );
                self.diag(o.place.span().start, Problem::BadValue, msg);
            }
        }
    }

    /// A place holds tokens of one label (its colour): every output into it carries the same
    /// label, so that what a property or a tool says of a label it says of the place.
    fn one_label_per_place(&mut self, raw: &NetFile) {
        let mut first: Vec<(&str, &str)> = Vec::new();
        for o in raw.transitions.iter().flat_map(|t| &t.outputs) {
            let (place, label) = (o.place.get_ref().as_str(), o.label.get_ref().as_str());
            match first.iter().find(|(p, _)| *p == place) {
                Some((_, l)) if *l != label => {
                    let msg = format!(
                        "`{label}` produced into `{place}`, which holds `{l}`: a place holds tokens of one label"
                    );
                    self.diag(o.label.span().start, Problem::BadValue, msg);
                }
                Some(_) => {}
                None => first.push((place, label)),
            }
        }
    }

    fn no_transition_mints_decisions(&mut self, raw: &NetFile, roles: &Roles) {
        // Decisions come only from outside, through the gate: a transition that produced
        // into an authority place would mint its own (the engine checks only outside
        // tokens), so no net may have one.
        for t in &raw.transitions {
            for o in &t.outputs {
                if roles.is_authority_place(o.place.get_ref()) {
                    let msg = format!(
                        "`{}` produces into the authority place `{}`: decisions enter only from outside, signed and admitted by the gate",
                        t.name.get_ref(),
                        o.place.get_ref()
                    );
                    self.diag(o.place.span().start, Problem::BadValue, msg);
                }
            }
        }
    }

    /// The `[[command]]` and `[[task]]` declarations, and the fleet the tasks name.
    fn commands_tasks_and_fleet(&mut self, raw: &NetFile, roles: &mut Roles) {
        for c in &raw.commands {
            if !EXECUTORS.contains(&c.executor.get_ref().as_str()) {
                let msg = format!(
                    "executor must be one of {}, not {:?}",
                    EXECUTORS.join(", "),
                    c.executor.get_ref()
                );
                self.diag(c.executor.span().start, Problem::BadValue, msg);
            }
            roles.commands.push(CommandInfo {
                label: c.label.get_ref().clone(),
                executor: c.executor.get_ref().clone(),
                goal: c.goal.get_ref().clone(),
            });
        }
        for k in &raw.tasks {
            roles.tasks.push(TaskInfo {
                label: k.label.get_ref().clone(),
                vehicle: k.vehicle.get_ref().clone(),
                mission: k.mission.get_ref().clone(),
            });
        }
        // The fleet: each task output's vehicle, when the net names it as a literal.
        for o in raw.transitions.iter().flat_map(|t| &t.outputs) {
            let Some(task) = roles.task(o.label.get_ref()) else {
                continue;
            };
            let Some(e) = o.payload.get(&task.vehicle) else {
                let msg = format!(
                    "task `{}` is produced without its vehicle field `{}`",
                    o.label.get_ref(),
                    task.vehicle
                );
                self.diag(o.label.span().start, Problem::BadValue, msg);
                continue;
            };
            let lit = e.get_ref().trim();
            let name = lit
                .strip_prefix('"')
                .and_then(|x| x.strip_suffix('"'))
                .filter(|x| !x.contains(['"', '\\']));
            if let Some(n) = name {
                if !roles.fleet.iter().any(|f| f == n) {
                    roles.fleet.push(n.to_string());
                }
            }
        }
    }

    /// What reaches the vehicles descends from an approval: every transition producing a
    /// declared mission, task or command label either consumes a decision bound to its
    /// subject (the mission rule above) or consumes a token of an *approved place* — a place
    /// nothing from outside enters (no topics) and only such transitions produce into, with
    /// no cycle through it (a recycled token would turn one approval into any number of
    /// commands). A net
    /// that skips its `[[mission]]`, slips another label into a mission place or makes tasks
    /// straight from a threat is refused here, before it can run.
    fn dispatch_descends_from_approvals(
        &mut self,
        raw: &NetFile,
        places: &[PlaceInfo],
        roles: &Roles,
    ) {
        let approval: Vec<bool> = raw
            .transitions
            .iter()
            .map(|t| {
                let guard = t.guard.as_ref().map(|g| g.get_ref().as_str()).unwrap_or("");
                t.inputs
                    .iter()
                    .filter(|i| roles.is_authority_place(i.place.get_ref()))
                    .any(|d| binding_problem(roles, t, d, guard).is_none())
            })
            .collect();
        let producers = |place: &str| -> Vec<usize> {
            raw.transitions
                .iter()
                .enumerate()
                .filter(|(_, t)| t.outputs.iter().any(|o| o.place.get_ref() == place))
                .map(|(i, _)| i)
                .collect()
        };
        // The least set of approved places: a place with no outside entry joins once every
        // transition producing into it is approved given the places already in, until none
        // joins. Least, not greatest: a cycle (a token a transition takes and puts back)
        // never approves itself, so one approval cannot be recycled into any number of
        // commands for targets nobody approved.
        let candidates: Vec<&str> = places
            .iter()
            .filter(|p| p.topics.is_empty() && !producers(&p.name).is_empty())
            .map(|p| p.name.as_str())
            .collect();
        let mut approved: BTreeSet<&str> = BTreeSet::new();
        let approved_t = |i: usize, approved: &BTreeSet<&str>| {
            approval[i]
                || raw.transitions[i]
                    .inputs
                    .iter()
                    .any(|a| approved.contains(a.place.get_ref().as_str()))
        };
        loop {
            let join: Vec<&str> = candidates
                .iter()
                .copied()
                .filter(|p| !approved.contains(p))
                .filter(|p| producers(p).into_iter().all(|i| approved_t(i, &approved)))
                .collect();
            if join.is_empty() {
                break;
            }
            approved.extend(join);
        }
        for (i, t) in raw.transitions.iter().enumerate() {
            for o in &t.outputs {
                let label = o.label.get_ref();
                let own = roles.is_mission(label)
                    || roles.task(label).is_some()
                    || roles.command(label).is_some();
                if own && !approved_t(i, &approved) {
                    let msg = format!(
                        "`{}` produces `{label}` (the net's mission, task or command) but descends from no approval: it consumes neither a decision bound to its subject nor a token of a place that only approved transitions feed",
                        t.name.get_ref()
                    );
                    self.diag(o.label.span().start, Problem::BadValue, msg);
                }
            }
        }
    }

    fn place(&mut self, p: &format::Place) -> PlaceInfo {
        let topics = p
            .topics
            .iter()
            .map(|t| match t {
                TopicSpec::Name(n) => (n.clone(), 0.0),
                TopicSpec::Weighted {
                    topic,
                    relevance_min,
                } => (topic.clone(), *relevance_min),
            })
            .collect::<Vec<_>>();
        for (t, r) in &topics {
            if !(0.0..=1.0).contains(r) {
                let msg = format!("relevance_min of topic `{t}` must be in [0, 1]");
                self.diag(p.name.span().start, Problem::BadValue, msg);
            }
        }
        let capacity = match &p.capacity {
            None => PLACE_CAPACITY_DEFAULT,
            Some(c) if *c.get_ref() > 0 => *c.get_ref() as usize,
            Some(c) => {
                self.diag(
                    c.span().start,
                    Problem::BadValue,
                    "capacity must be at least 1".into(),
                );
                1
            }
        };
        let mut schema = Vec::new();
        for (field, kind) in &p.schema {
            match ValueKind::parse(kind.get_ref()) {
                Some(k) => schema.push((field.clone(), k)),
                None => {
                    let msg = format!(
                        "unknown type {:?} for field `{field}` (bool, int, double, string, id, position, list, map)",
                        kind.get_ref()
                    );
                    self.diag(kind.span().start, Problem::BadValue, msg);
                }
            }
        }
        let affiliation = p.affiliation.as_ref().and_then(|a| {
            let found = Affiliation::parse(a.get_ref());
            if found.is_none() {
                let names: Vec<&str> = Affiliation::ALL.iter().map(|a| a.name()).collect();
                let msg = format!(
                    "unknown affiliation {:?} ({})",
                    a.get_ref(),
                    names.join(", ")
                );
                self.diag(a.span().start, Problem::BadValue, msg);
            }
            found
        });
        let ttl_max = p.ttl_max_s.as_ref().and_then(|m| {
            let x = *m.get_ref();
            let span = Span::from_secs_f64(x).filter(|s| s.0 > 0 && x.is_finite());
            if span.is_none() {
                let msg = format!(
                    "ttl_max_s {x} is not a length of time a token can live: more than 0 \
                     seconds and finite"
                );
                self.diag(m.span().start, Problem::BadValue, msg);
            }
            span
        });
        PlaceInfo {
            name: p.name.get_ref().clone(),
            doc: p.doc.clone(),
            topics,
            capacity,
            schema,
            affiliation,
            ttl_max,
        }
    }

    fn place_ref(
        &mut self,
        name: &Spanned<String>,
        places: &[PlaceInfo],
        tr: &str,
    ) -> Option<usize> {
        let found = places.iter().position(|p| &p.name == name.get_ref());
        if found.is_none() {
            let known: Vec<&str> = places.iter().map(|p| p.name.as_str()).collect();
            let msg = format!(
                "transition `{tr}` refers to unknown place `{}` (places: {})",
                name.get_ref(),
                known.join(", ")
            );
            self.diag(self.string_start(name), Problem::UnknownPlace, msg);
        }
        found
    }

    fn transition(
        &mut self,
        t: &format::Transition,
        places: &[PlaceInfo],
    ) -> (TransitionInfo, TransitionCode) {
        let tr = t.name.get_ref().clone();
        let mut vars = Vec::new();
        let inputs = self.arcs(&t.inputs, true, &mut vars, places, &tr);
        let reads = self.arcs(&t.reads, false, &mut vars, places, &tr);
        if inputs.is_empty() && reads.is_empty() {
            let msg = format!("transition `{tr}` has no inputs or reads");
            self.diag(t.name.span().start, Problem::BadValue, msg);
        }
        let window = t.window.as_ref().and_then(|w| self.window(w));
        let mut inhibitors = Vec::new();
        let mut inhibitor_code = Vec::new();
        for i in &t.inhibitors {
            let bound = inhibitor_code.len();
            let (info, code) = self.inhibitor(i, window.is_some(), &vars, bound, places, &tr);
            inhibitors.push(info);
            inhibitor_code.extend(code);
        }
        let guard = t
            .guard
            .as_ref()
            .map(|g| self.expr_of(g, &vars, Some(&Ty::Bool), "a guard"));
        let (outputs, out_code) = t
            .outputs
            .iter()
            .map(|o| self.output(o, &vars, places, &tr))
            .unzip();
        let info = TransitionInfo {
            name: tr.clone(),
            doc: t.doc.clone(),
            priority: t.priority,
            inputs,
            reads,
            inhibitors,
            window,
            guard: t.guard.as_ref().map(|g| g.get_ref().clone()),
            outputs,
        };
        (
            info,
            TransitionCode {
                guard,
                inhibitors: inhibitor_code,
                outputs: out_code,
            },
        )
    }

    /// A transition's input (`consume`) or read arcs, each binding a variable.
    fn arcs(
        &mut self,
        list: &[format::Arc],
        consume: bool,
        vars: &mut Vec<VarDecl>,
        places: &[PlaceInfo],
        tr: &str,
    ) -> Vec<ArcInfo> {
        let mut out = Vec::new();
        for a in list {
            let p = self.place_ref(&a.place, places, tr);
            let m = a.multiplicity.as_ref().map_or(1, |m| *m.get_ref());
            if !(1..=64).contains(&m) || (!consume && m != 1) {
                let at = a
                    .multiplicity
                    .as_ref()
                    .map_or(a.var.span().start, |m| m.span().start);
                let msg = if consume {
                    "multiplicity must be between 1 and 64"
                } else {
                    "read arcs have multiplicity 1"
                };
                self.diag(at, Problem::BadValue, msg.into());
            }
            if vars.iter().any(|v: &VarDecl| v.name == *a.var.get_ref()) {
                let msg = format!("variable `{}` is bound twice", a.var.get_ref());
                self.diag(a.var.span().start, Problem::Duplicate, msg);
            }
            let schema = p.and_then(|i| self.schema_of(&places[i]));
            vars.push(VarDecl {
                name: a.var.get_ref().clone(),
                index: vars.len(),
                many: m > 1,
                schema,
            });
            out.push(ArcInfo {
                place: a.place.get_ref().clone(),
                var: a.var.get_ref().clone(),
                multiplicity: m.clamp(1, 64) as u32,
            });
        }
        out
    }

    /// One inhibitor: its scope, and the `when` condition on the token it binds (compiled
    /// with that token as variable `vars.len() + bound`, after the inhibitors before it).
    fn inhibitor(
        &mut self,
        i: &format::Inhibitor,
        windowed: bool,
        vars: &[VarDecl],
        bound: usize,
        places: &[PlaceInfo],
        tr: &str,
    ) -> (InhibitorInfo, Option<Compiled>) {
        let mut code = None;
        self.place_ref(&i.place, places, tr);
        let scope = match i.scope.as_ref().map(|s| s.get_ref().as_str()) {
            None | Some("any") => InhibitorScope::Any,
            Some("window") => InhibitorScope::Window,
            Some(other) => {
                let at = i.scope.as_ref().map_or(0, |s| s.span().start);
                self.diag(
                    at,
                    Problem::BadValue,
                    format!("inhibitor scope must be \"any\" or \"window\", not {other:?}"),
                );
                InhibitorScope::Any
            }
        };
        if scope == InhibitorScope::Window && !windowed {
            let msg = "a windowed inhibitor needs the transition to have a window".to_string();
            self.diag(i.place.span().start, Problem::BadValue, msg);
        }
        let when = match (&i.var, &i.when) {
            (Some(var), Some(when)) => {
                if vars.iter().any(|v| v.name == *var.get_ref()) {
                    let msg = format!("variable `{}` is bound twice", var.get_ref());
                    self.diag(var.span().start, Problem::Duplicate, msg);
                }
                let p = self.place_ref(&i.place, places, tr);
                let schema = p.and_then(|i| self.schema_of(&places[i]));
                let mut scope_vars = vars.to_vec();
                scope_vars.push(VarDecl {
                    name: var.get_ref().clone(),
                    index: vars.len() + bound,
                    many: false,
                    schema,
                });
                let c = self.expr_of(when, &scope_vars, Some(&Ty::Bool), "an inhibitor's `when`");
                code = Some(c);
                Some((var.get_ref().clone(), when.get_ref().clone()))
            }
            (None, None) => None,
            (Some(v), None) => {
                let msg = "an inhibitor with `var` needs a `when` condition".to_string();
                self.diag(v.span().start, Problem::BadValue, msg);
                None
            }
            (None, Some(w)) => {
                let msg = "an inhibitor with `when` needs a `var` to bind its token to".to_string();
                self.diag(w.span().start, Problem::BadValue, msg);
                None
            }
        };
        let info = InhibitorInfo {
            place: i.place.get_ref().clone(),
            scope,
            when,
        };
        (info, code)
    }

    /// One output arc: its description and the code that produces its token.
    fn output(
        &mut self,
        o: &format::Output,
        vars: &[VarDecl],
        places: &[PlaceInfo],
        tr: &str,
    ) -> (OutputInfo, OutputCode) {
        self.place_ref(&o.place, places, tr);
        let when = o
            .when
            .as_ref()
            .map(|w| self.expr_of(w, vars, Some(&Ty::Bool), "`when`"));
        if let (Some(code), Some(w)) = (&when, &o.when) {
            self.when_constant(code, w, o.label.get_ref(), tr);
        }
        let confidence = self.num(&o.confidence, vars, "confidence");
        let ttl_s = self.num(&o.ttl_s, vars, "ttl_s");
        let mut payload: Vec<(Arc<str>, Compiled)> = Vec::new();
        let mut facts: Vec<FieldInfo> = Vec::new();
        // `o.payload` is a sorted map: `facts` is in the order of `fields` below.
        for (k, v) in &o.payload {
            let code = self.expr_of(v, vars, None, "a payload field");
            let constant = self.fixed(&code, self.string_start(v), &format!("payload field `{k}`"));
            facts.push(FieldInfo {
                kind: code.ty.kind(),
                constant,
            });
            payload.push((self.name(k), code));
        }
        // In a payload's order (by name) once here, so that producing a token does not
        // sort its fields every time.
        payload.sort_by(|a, b| a.0.cmp(&b.0));
        let topics = o
            .topics
            .iter()
            .map(|t| match t {
                TopicOut::Name(n) => Topic {
                    name: Arc::from(n.as_str()),
                    relevance: 1.0,
                },
                TopicOut::Weighted { topic, relevance } => Topic {
                    name: Arc::from(topic.as_str()),
                    relevance: *relevance,
                },
            })
            .collect();
        let mut exprs: Vec<String> = o.payload.values().map(|v| v.get_ref().clone()).collect();
        for n in [o.confidence.get_ref(), o.ttl_s.get_ref()] {
            if let format::NumOrExpr::Expr(e) = n {
                exprs.push(e.clone());
            }
        }
        let info = OutputInfo {
            place: o.place.get_ref().clone(),
            label: o.label.get_ref().clone(),
            when: o.when.as_ref().map(|w| w.get_ref().clone()),
            ttl_s: match o.ttl_s.get_ref() {
                format::NumOrExpr::Num(x) => Some(*x),
                format::NumOrExpr::Expr(_) => None,
            },
            exprs,
            fields: o.payload.keys().cloned().collect(),
            payload: facts,
        };
        let head = TokenHead::new(o.label.get_ref(), topics, o.source.as_deref().unwrap_or(tr));
        self.output_text(o, &head, tr);
        // A constant, written as a number or as an expression that reads no token
        // (`"0.0 / 0.0"`), is checked here: otherwise every firing fails on it.
        if let Some(x) = self.fixed_num(&confidence, o.confidence.span().start, "confidence") {
            if !(0.0..=1.0).contains(&x) || x.is_sign_negative() {
                let msg = format!("confidence {x:?} is outside [0, 1]");
                self.diag(o.confidence.span().start, Problem::BadValue, msg);
            }
        }
        if let Some(x) = self.fixed_num(&ttl_s, o.ttl_s.span().start, "ttl_s") {
            if !x.is_finite() || x <= 0.0 || Span::from_secs_f64(x).is_none_or(|d| d.0 <= 0) {
                let msg = format!(
                    "ttl_s {x} is not a length of time a token can live: more than 0 seconds \
                     and finite"
                );
                self.diag(o.ttl_s.span().start, Problem::BadValue, msg);
            }
        }
        let code = OutputCode {
            place: o.place.get_ref().clone(),
            head,
            when,
            confidence,
            ttl: match ttl_s {
                Num::Const(x) => Span::from_secs_f64(x),
                Num::Expr(_) => None,
            },
            ttl_s,
            payload,
        };
        (info, code)
    }

    fn window(&mut self, w: &Spanned<format::Window>) -> Option<WindowRule> {
        let at = w.span().start;
        let win = w.get_ref();
        let secs = |v: &Option<Spanned<f64>>| v.as_ref().map(|s| (*s.get_ref(), s.span().start));
        let (value, name) = match win.rule.get_ref().as_str() {
            "expiry" => (secs(&win.ths_s), "ths_s"),
            "creation" => (secs(&win.w_s), "w_s"),
            other => {
                let msg = format!("window rule must be \"expiry\" or \"creation\", not {other:?}");
                self.diag(win.rule.span().start, Problem::BadValue, msg);
                return None;
            }
        };
        let Some((v, vat)) = value else {
            self.diag(
                at,
                Problem::BadValue,
                format!("this window rule needs `{name}`"),
            );
            return None;
        };
        let Some(span) = Span::from_secs_f64(v) else {
            self.diag(
                vat,
                Problem::BadValue,
                format!("`{name}` must be a non-negative number of seconds"),
            );
            return None;
        };
        Some(match win.rule.get_ref().as_str() {
            "expiry" => WindowRule::Expiry { ths: span },
            _ => WindowRule::Creation { w: span },
        })
    }

    /// A `when` that reads no token decides every firing alike: always false, the output
    /// never produces, and its label looks formed to every tool that reads the net (a
    /// property about it held without saying anything); of no boolean kind, or failing, it
    /// fails every firing.
    fn when_constant(&mut self, code: &Compiled, w: &Spanned<String>, label: &str, tr: &str) {
        let at = self.string_start(w);
        match self.fixed(code, at, "`when`") {
            Some(Value::Bool(false)) => {
                let msg = format!(
                    "an output of transition {tr:?} has a `when` that is always false: it \
                     never produces a `{label}` token"
                );
                self.diag(at, Problem::BadValue, msg);
            }
            Some(Value::Bool(true)) | None => {}
            Some(other) => {
                let msg = format!("`when` is always {other}, which is not true or false");
                self.diag(at, Problem::BadValue, msg);
            }
        }
    }

    /// The text an output writes into every token it produces: what a firing produces is
    /// not read for unprintable text again (the engine checks its inputs, and the net's own
    /// text is checked here, once). An empty topic names nothing a place can subscribe to,
    /// and an empty source no one that formed the token.
    fn output_text(&mut self, o: &format::Output, head: &TokenHead, tr: &str) {
        let at = o.label.span().start;
        if o.topics.iter().any(|t| match t {
            TopicOut::Name(n) | TopicOut::Weighted { topic: n, .. } => n.is_empty(),
        }) || o.source.as_deref() == Some("")
        {
            let msg = format!(
                "an output of transition {tr:?} has an empty topic or source: each names something"
            );
            self.diag(at, Problem::BadValue, msg);
        }
        if let Some(problem) = head.fault() {
            let msg = format!("an output of transition {tr:?}: {problem}");
            self.diag(at, Problem::BadValue, msg);
        }
        if let Some(k) = o
            .payload
            .keys()
            .find(|k| k.is_empty() || tbcspn::has_unprintable(k))
        {
            let msg = format!(
                "an output of transition {tr:?} names a payload field {k:?}: a field name is \
                 not empty and holds no control or invisible character"
            );
            self.diag(at, Problem::BadValue, msg);
        }
    }

    /// The value of an expression that reads no token; one that fails to evaluate fails on
    /// every firing, and is refused here, at `at`.
    fn fixed(&mut self, code: &Compiled, at: usize, what: &str) -> Option<Value> {
        match code.constant()? {
            // What a firing produces is not read again for text or numbers (see below): a
            // constant the net writes into every token is checked here, once.
            Ok(v) => match tbcspn::value_fault(&v) {
                None => Some(v),
                Some(fault) => {
                    let why = match fault {
                        tbcspn::ValueFault::Unprintable => "a control or invisible character",
                        tbcspn::ValueFault::Number => "a number no token may carry",
                        tbcspn::ValueFault::TooLong => "text longer than a token may carry",
                    };
                    let msg = format!("{what} is always {v}, which holds {why}");
                    self.diag(at, Problem::BadValue, msg);
                    None
                }
            },
            Err(e) => {
                let msg = format!("{what} fails on every firing: {}", e.detail);
                self.diag(at, Problem::BadValue, msg);
                None
            }
        }
    }

    /// A number that is the same on every firing: written as one, or an expression that
    /// reads no token ([`Self::fixed`]).
    fn fixed_num(&mut self, n: &Num, at: usize, what: &str) -> Option<f64> {
        match n {
            Num::Const(x) => Some(*x),
            Num::Expr(c) => match self.fixed(c, at, what)? {
                Value::Float(x) => Some(x),
                Value::Int(i) => Some(i as f64),
                // A constant of no number kind (`'["x"][0]'`, typed only at run time) fails
                // every firing as surely as one that does not evaluate.
                other => {
                    let msg = format!("{what} is always {other}, which is not a number");
                    self.diag(at, Problem::BadValue, msg);
                    None
                }
            },
        }
    }

    fn num(&mut self, n: &Spanned<NumOrExpr>, vars: &[VarDecl], what: &str) -> Num {
        match n.get_ref() {
            NumOrExpr::Num(x) => Num::Const(*x),
            NumOrExpr::Expr(src) => {
                let base = self.string_start(n);
                Num::Expr(self.compile_at(base, src, vars, Some(&Ty::Double), what))
            }
        }
    }

    fn expr_of(
        &mut self,
        s: &Spanned<String>,
        vars: &[VarDecl],
        want: Option<&Ty>,
        what: &str,
    ) -> Compiled {
        let base = self.string_start(s);
        self.compile_at(base, s.get_ref(), vars, want, what)
    }

    fn compile_at(
        &mut self,
        base: usize,
        src: &str,
        vars: &[VarDecl],
        want: Option<&Ty>,
        what: &str,
    ) -> Compiled {
        match compile(src, vars) {
            Ok(c) => {
                let fits = match want {
                    None => true,
                    Some(Ty::Double) => matches!(c.ty, Ty::Double | Ty::Int | Ty::Dyn),
                    Some(w) => c.ty == *w || c.ty == Ty::Dyn,
                };
                if !fits {
                    let msg = format!(
                        "{what} must be a {}, but this expression is a {}",
                        want.map_or("value", |w| ty_name(w)),
                        ty_name(&c.ty)
                    );
                    self.diag(base, Problem::TypeMismatch, msg);
                }
                c
            }
            Err(errors) => {
                for e in errors {
                    let problem = classify(&e.message);
                    self.diag(base + e.offset, problem, e.message);
                }
                Compiled::null()
            }
        }
    }
}

fn ty_name(t: &Ty) -> &'static str {
    match t {
        Ty::Bool => "bool",
        Ty::Double => "number",
        Ty::Int => "int",
        Ty::Str => "string",
        _ => "value of another type",
    }
}

fn classify(message: &str) -> Problem {
    if message.starts_with("syntax") {
        Problem::BadExpression
    } else if message.starts_with("unknown")
        || message.starts_with("no function")
        || message.starts_with("no method")
        || message.starts_with("a token has")
        || message.starts_with("a position has")
    {
        Problem::UnknownName
    } else if message.contains("not supported")
        || message.starts_with("empty")
        || message.starts_with("nested more than")
        || message.starts_with("an expression of")
    {
        Problem::BadExpression
    } else {
        Problem::TypeMismatch
    }
}

/// Makes a value for a JSON payload (re-exported for the input format's users).
pub fn value_from_json(j: &serde_json::Value) -> Result<Value, String> {
    Value::from_json(j)
}
