//! Net definitions: places, transitions, arcs, windows and the choice policy.
//!
//! A [`Net`] is built once by [`NetBuilder`], validated as a whole (every problem is
//! returned, not just the first) and never changes while it runs. This module knows nothing
//! of any file format or expression language: guards and output expressions arrive as trait
//! objects, so the engine stays free of parsers.

use crate::authority::AuthorityRole;
use crate::event::DropReason;
use crate::time::Span;
use crate::token::{DraftProblem, FieldName, Payload, Token, TokenDraft, TokenHead};
use crate::value::ValueKind;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt;
use std::sync::Arc;

/// Index of a place in its net.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct PlaceIdx(pub u32);
/// Index of a transition in its net.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct TransitionIdx(pub u32);

/// The tokens bound to a transition's variables, as a guard or an output expression sees
/// them. Variable `i` is the `i`-th input arc, then the read arcs, in declaration order.
#[derive(Clone, Copy, Debug)]
pub struct Binding<'a> {
    pub(crate) tokens: &'a [&'a Token],
    pub(crate) vars: &'a [(u32, u32)],
}

impl<'a> Binding<'a> {
    /// A binding of no token: what an expression that reads no variable is evaluated with.
    pub fn empty() -> Binding<'static> {
        Binding {
            tokens: &[],
            vars: &[],
        }
    }
    /// The tokens bound to variable `var` (one per unit of arc multiplicity).
    pub fn var(&self, var: usize) -> &'a [&'a Token] {
        // A conditional inhibitor's variable is only bound while its condition is checked;
        // elsewhere its range lies past the bound tokens and reads as empty.
        match self.vars.get(var) {
            Some(&(a, b)) => self.tokens.get(a as usize..b as usize).unwrap_or(&[]),
            None => &[],
        }
    }
    /// The first token of variable `var`.
    pub fn one(&self, var: usize) -> Option<&'a Token> {
        self.var(var).first().copied()
    }
    pub fn all(&self) -> &'a [&'a Token] {
        self.tokens
    }
}

/// Why evaluating an expression failed at run time.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum EvalErrorKind {
    TypeMismatch,
    MissingField,
    IndexOutOfRange,
    DivisionByZero,
    Overflow,
    NotFinite,
    OutOfRange,
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct EvalError {
    pub kind: EvalErrorKind,
    pub detail: String,
}

impl EvalError {
    pub fn new(kind: EvalErrorKind, detail: impl Into<String>) -> EvalError {
        EvalError {
            kind,
            detail: detail.into(),
        }
    }
}

impl fmt::Display for EvalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}: {}", self.kind, self.detail)
    }
}

/// A guard over the bound tokens. It must be a pure function of the binding: the engine
/// caches enabling decisions and replays runs, so a guard must not read clocks or state.
pub trait Guard: Send + Sync {
    fn eval(&self, b: &Binding<'_>) -> Result<bool, EvalError>;
}

impl<F> Guard for F
where
    F: Fn(&Binding<'_>) -> Result<bool, EvalError> + Send + Sync,
{
    fn eval(&self, b: &Binding<'_>) -> Result<bool, EvalError> {
        self(b)
    }
}

/// What one output arc makes of a binding: the parts of the produced token that the net
/// computes. The engine adds the id, `t` (the firing time) and the provenance.
#[derive(Clone, Debug, PartialEq)]
pub struct Produced {
    /// Label, topics and source: usually one head per output arc, built with the net.
    pub head: Arc<TokenHead>,
    pub confidence: f64,
    pub ttl: Span,
    pub payload: Payload,
}

/// An output expression. Returning `Ok(None)` means "this arc produces nothing for this
/// binding" (a conditional output). It must be pure, like a [`Guard`].
pub trait Produce: Send + Sync {
    fn produce(&self, b: &Binding<'_>) -> Result<Option<Produced>, EvalError>;

    /// What the engine calls: pushes what [`Produce::produce`] yields onto `out` (tagged
    /// with `place`) and says whether it yielded anything. Being generic over the
    /// implementation, it builds the token where it is kept, instead of returning it across
    /// a dynamic call for the engine to copy (measured: that copy stalled the firing path).
    fn produce_into(
        &self,
        b: &Binding<'_>,
        place: PlaceIdx,
        out: &mut Vec<(PlaceIdx, Produced)>,
    ) -> Result<bool, EvalError> {
        match self.produce(b)? {
            Some(p) => {
                out.push((place, p));
                Ok(true)
            }
            None => Ok(false),
        }
    }
}

impl<F> Produce for F
where
    F: Fn(&Binding<'_>) -> Result<Option<Produced>, EvalError> + Send + Sync,
{
    fn produce(&self, b: &Binding<'_>) -> Result<Option<Produced>, EvalError> {
        self(b)
    }
}

/// The synchronisation window of a transition: a bound on the spread of a key over all
/// tokens of a binding (and over windowed inhibitors).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "rule")]
pub enum WindowRule {
    /// The paper's rule: `|(t'+ttl') − (t+ttl)| ≤ ths` for every pair of bound tokens.
    Expiry { ths: Span },
    /// The creation-time spread: `max t − min t ≤ w`.
    Creation { w: Span },
}

impl WindowRule {
    pub fn bound(&self) -> Span {
        match *self {
            WindowRule::Expiry { ths } => ths,
            WindowRule::Creation { w } => w,
        }
    }
    pub fn name(&self) -> &'static str {
        match self {
            WindowRule::Expiry { .. } => "expiry",
            WindowRule::Creation { .. } => "creation",
        }
    }
}

/// How an inhibitor arc looks at its place.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InhibitorScope {
    /// Any live token in the place inhibits.
    Any,
    /// Only a token that falls inside the binding's synchronisation window inhibits.
    Window,
}

/// How the engine chooses among enabled transitions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ChoicePolicy {
    /// Highest priority, then oldest evidence (smallest creation time among the bound
    /// tokens), then the stable transition order of the net.
    Priority,
    /// A uniformly random enabled transition, drawn from the engine's seeded generator.
    Random,
}

/// A topic subscription of a place.
#[derive(Clone, Debug, PartialEq)]
pub struct Subscription {
    pub topic: Arc<str>,
    /// Tokens whose relevance for the topic is below this are not delivered.
    pub relevance_min: f64,
}

/// A place: a bounded multiset of tokens, fed by topics and output arcs.
#[derive(Clone, Debug, PartialEq)]
pub struct PlaceDef {
    pub name: Arc<str>,
    pub subscriptions: Vec<Subscription>,
    /// `tokens_per_place_max` for this place; reaching it is reported, never silent.
    pub capacity: usize,
    /// Payload fields every token in the place must carry, with their kinds.
    pub schema: Vec<(Arc<str>, ValueKind)>,
    /// Set for an authority place: outside tokens enter it only through the engine's
    /// [`Authority`](crate::Authority), naming a live subject.
    pub authority: Option<AuthorityRole>,
    /// The longest a token from outside may live here (its `ttl`); a longer one is refused
    /// at the door. `None`: any.
    pub ttl_max: Option<Span>,
}

impl PlaceDef {
    pub fn new(name: &str) -> PlaceDef {
        PlaceDef {
            name: Arc::from(name),
            subscriptions: Vec::new(),
            capacity: 1_000_000,
            schema: Vec::new(),
            authority: None,
            ttl_max: None,
        }
    }
    /// The longest an outside token may live in this place ([`PlaceDef::ttl_max`]).
    pub fn ttl_max(mut self, max: Span) -> PlaceDef {
        self.ttl_max = Some(max);
        self
    }
    /// Makes this an authority place whose tokens' subjects live in `subjects`, with their
    /// position in `position_field`.
    pub fn authority(mut self, subjects: &[&str], position_field: &str) -> PlaceDef {
        self.authority = Some(AuthorityRole {
            subjects: subjects.iter().map(|s| Arc::from(*s)).collect(),
            position_field: Arc::from(position_field),
            decided_as: Vec::new(),
        });
        self
    }
    pub fn subscribe(mut self, topic: &str) -> PlaceDef {
        self.subscriptions.push(Subscription {
            topic: Arc::from(topic),
            relevance_min: 0.0,
        });
        self
    }
    pub fn capacity(mut self, n: usize) -> PlaceDef {
        self.capacity = n;
        self
    }
}

/// A transition as written by a net author, with places named.
pub struct TransitionDef {
    pub name: Arc<str>,
    pub priority: i32,
    /// Consuming arcs: (place, variable, multiplicity).
    pub inputs: Vec<(String, String, u32)>,
    /// Read (test) arcs: (place, variable); the token is bound but stays.
    pub reads: Vec<(String, String)>,
    pub inhibitors: Vec<InhibitorDef>,
    pub guard: Option<Box<dyn Guard>>,
    pub window: Option<WindowRule>,
    pub outputs: Vec<(String, Box<dyn Produce>)>,
}

/// An inhibitor arc as written: a place, a scope, and optionally a condition.
///
/// With a condition, only a token for which it holds inhibits: the condition is a guard over
/// the binding plus the candidate inhibitor, bound to `var`. This is the coloured form of
/// the inhibitor ("no LikelyCivilianTraffic *on this bearing* in the window"), which a net
/// needs as soon as it tracks more than one object at a time.
pub struct InhibitorDef {
    pub place: String,
    pub scope: InhibitorScope,
    pub when: Option<(String, Box<dyn Guard>)>,
}

impl fmt::Debug for InhibitorDef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("InhibitorDef")
            .field("place", &self.place)
            .field("scope", &self.scope)
            .field("var", &self.when.as_ref().map(|(v, _)| v))
            .finish()
    }
}

impl fmt::Debug for TransitionDef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("TransitionDef")
            .field("name", &self.name)
            .field("priority", &self.priority)
            .field("inputs", &self.inputs)
            .field("reads", &self.reads)
            .field("inhibitors", &self.inhibitors)
            .field("window", &self.window)
            .finish_non_exhaustive()
    }
}

impl TransitionDef {
    pub fn new(name: &str) -> TransitionDef {
        TransitionDef {
            name: Arc::from(name),
            priority: 0,
            inputs: Vec::new(),
            reads: Vec::new(),
            inhibitors: Vec::new(),
            guard: None,
            window: None,
            outputs: Vec::new(),
        }
    }
    pub fn input(mut self, place: &str, var: &str, multiplicity: u32) -> Self {
        self.inputs.push((place.into(), var.into(), multiplicity));
        self
    }
    pub fn read(mut self, place: &str, var: &str) -> Self {
        self.reads.push((place.into(), var.into()));
        self
    }
    pub fn inhibitor(mut self, place: &str, scope: InhibitorScope) -> Self {
        self.inhibitors.push(InhibitorDef {
            place: place.into(),
            scope,
            when: None,
        });
        self
    }
    /// An inhibitor arc whose token only inhibits when `when` holds, with the token bound
    /// to variable `var` next to the binding's own variables.
    pub fn inhibitor_when(
        mut self,
        place: &str,
        scope: InhibitorScope,
        var: &str,
        when: impl Guard + 'static,
    ) -> Self {
        self.inhibitors.push(InhibitorDef {
            place: place.into(),
            scope,
            when: Some((var.into(), Box::new(when))),
        });
        self
    }
    pub fn guard(mut self, g: impl Guard + 'static) -> Self {
        self.guard = Some(Box::new(g));
        self
    }
    pub fn window(mut self, w: WindowRule) -> Self {
        self.window = Some(w);
        self
    }
    pub fn priority(mut self, p: i32) -> Self {
        self.priority = p;
        self
    }
    pub fn output(mut self, place: &str, p: impl Produce + 'static) -> Self {
        self.outputs.push((place.into(), Box::new(p)));
        self
    }
}

/// One unit of an arc in a binding: which variable, which place, whether it is consumed.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Slot {
    pub var: u32,
    pub place: PlaceIdx,
    pub consume: bool,
    /// The previous slot of the same arc (multiplicity > 1), whose token must sort before
    /// this one's so that each multiset of tokens is bound once, not once per permutation.
    pub prev_same_arc: Option<u32>,
}

/// A validated transition with places resolved to indices.
pub(crate) struct Transition {
    pub name: Arc<str>,
    pub priority: i32,
    pub slots: Vec<Slot>,
    pub vars: Vec<(u32, u32)>,
    pub var_names: Vec<Arc<str>>,
    pub inhibitors: Vec<Inhibitor>,
    pub guard: Option<Box<dyn Guard>>,
    pub window: Option<WindowRule>,
    pub outputs: Vec<(PlaceIdx, Box<dyn Produce>)>,
    /// Names for the record, shared by every firing.
    pub meta: Arc<crate::event::TransitionMeta>,
    /// No window, guard or inhibitor, and one token from each of pairwise distinct places:
    /// the first binding in search order is each place's first token, which the search
    /// takes without walking (`Search::first_binding`).
    pub plain: bool,
}

impl Transition {
    fn is_plain(&self) -> bool {
        let slots = &self.slots;
        self.window.is_none()
            && self.guard.is_none()
            && self.inhibitors.is_empty()
            && slots.iter().enumerate().all(|(i, s)| {
                s.prev_same_arc.is_none() && slots[..i].iter().all(|o| o.place != s.place)
            })
    }
}

/// A validated inhibitor arc. A conditional one binds its token to variable `var`, whose
/// range in `Transition::vars` is the one slot just past the binding's tokens.
pub(crate) struct Inhibitor {
    pub place: PlaceIdx,
    pub scope: InhibitorScope,
    pub when: Option<Box<dyn Guard>>,
}

/// A problem found while building a net.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "problem")]
#[non_exhaustive]
pub enum NetError {
    DuplicatePlace { place: String },
    DuplicateTransition { transition: String },
    UnknownPlace { transition: String, place: String },
    DuplicateVariable { transition: String, var: String },
    ZeroMultiplicity { transition: String, place: String },
    NoInputs { transition: String },
    WindowedInhibitorWithoutWindow { transition: String, place: String },
    ZeroCapacity { place: String },
    RelevanceOutOfRange { place: String, topic: String },
    AuthorityWithoutSubject { place: String },
    UnknownSubjectPlace { place: String, subject: String },
}

impl fmt::Display for NetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NetError::DuplicatePlace { place } => write!(f, "place `{place}` is defined twice"),
            NetError::DuplicateTransition { transition } => {
                write!(f, "transition `{transition}` is defined twice")
            }
            NetError::UnknownPlace { transition, place } => {
                write!(f, "transition `{transition}` refers to unknown place `{place}`")
            }
            NetError::DuplicateVariable { transition, var } => {
                write!(f, "transition `{transition}` binds variable `{var}` twice")
            }
            NetError::ZeroMultiplicity { transition, place } => write!(
                f,
                "transition `{transition}`: arc from `{place}` has multiplicity 0"
            ),
            NetError::NoInputs { transition } => {
                write!(f, "transition `{transition}` has no input or read arc")
            }
            NetError::WindowedInhibitorWithoutWindow { transition, place } => write!(
                f,
                "transition `{transition}`: inhibitor on `{place}` is windowed but the transition has no window"
            ),
            NetError::ZeroCapacity { place } => write!(f, "place `{place}` has capacity 0"),
            NetError::RelevanceOutOfRange { place, topic } => write!(
                f,
                "place `{place}`: relevance_min for topic `{topic}` is outside [0, 1]"
            ),
            NetError::AuthorityWithoutSubject { place } => write!(
                f,
                "authority place `{place}` names no subject places (what its decisions are about)"
            ),
            NetError::UnknownSubjectPlace { place, subject } => write!(
                f,
                "authority place `{place}`: subject place `{subject}` does not exist"
            ),
        }
    }
}

/// A validated, immutable net.
pub struct Net {
    pub(crate) name: Arc<str>,
    pub(crate) policy: ChoicePolicy,
    pub(crate) places: Vec<PlaceDef>,
    pub(crate) transitions: Vec<Transition>,
    /// topic → subscribing places with their relevance floor, in place order.
    pub(crate) topics: BTreeMap<Arc<str>, Vec<(PlaceIdx, f64)>>,
    /// place → transitions that bind from it (input or read arcs), in transition order.
    pub(crate) users: Vec<Vec<TransitionIdx>>,
    /// place → transitions that it inhibits.
    pub(crate) inhibited: Vec<Vec<TransitionIdx>>,
    /// place → transitions with an output arc into it (woken when a full place frees room).
    pub(crate) producers: Vec<Vec<TransitionIdx>>,
    /// place → whether some transition windows on creation time over it.
    pub(crate) needs_created_index: Vec<bool>,
    /// place → its schema, with field names prepared for look-ups (admission and produced
    /// tokens check every token against it).
    pub(crate) schemas: Vec<Vec<(FieldName, ValueKind)>>,
    /// Labels only the net's own firings may produce (its missions, tasks and vehicle
    /// commands): a token from outside under one is refused, whatever place it is bound for.
    pub(crate) internal: std::collections::BTreeSet<Arc<str>>,
}

impl fmt::Debug for Net {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Net")
            .field("name", &self.name)
            .field("places", &self.places.len())
            .field("transitions", &self.transitions.len())
            .finish()
    }
}

impl Net {
    /// The first field of place `p`'s schema that `payload` lacks or holds a value of
    /// another kind in, with the kind it needs: the one schema rule, asked by the engine at
    /// the door and by the wire before it encodes a report (a report its places refuse was
    /// made plausible by its codec's defaults).
    #[inline]
    pub fn schema_fault(&self, p: PlaceIdx, payload: &Payload) -> Option<(&Arc<str>, ValueKind)> {
        self.schemas
            .get(p.0 as usize)?
            .iter()
            .find(|(field, kind)| !field.get(payload).is_some_and(|v| v.fits(*kind)))
            .map(|(field, kind)| (field.name(), *kind))
    }

    /// Why place `p` refuses a token from outside that lives `ttl` with `payload`, whatever
    /// the marking (room is the engine's to say): a life longer than the place allows, or a
    /// payload its schema does not take. The engine's door asks it of every place a token is
    /// for, and [`Net::refuses`] of every place a verifier's input would be for.
    #[inline]
    pub fn place_refuses(&self, p: PlaceIdx, ttl: Span, payload: &Payload) -> Option<DropReason> {
        let def = &self.places[p.0 as usize];
        if let Some(max) = def.ttl_max.filter(|m| ttl > *m) {
            return Some(DropReason::TtlTooLong {
                place: def.name.clone(),
                ttl,
                max,
            });
        }
        self.schema_fault(p, payload)
            .map(|(field, kind)| DropReason::SchemaMismatch {
                place: def.name.clone(),
                field: field.clone(),
                expected: kind.name(),
            })
    }

    /// What is wrong with a draft from outside whatever the net's state: the draft's own
    /// check, or a label only the net's firings make. The engine makes every outside token
    /// through it.
    pub fn draft_problem(&self, draft: &TokenDraft) -> Option<DraftProblem> {
        draft.check().err().or_else(|| {
            self.is_internal_label(draft.head.label())
                .then(|| DraftProblem::InternalLabel {
                    label: draft.head.label().to_string(),
                })
        })
    }

    /// Why the engine refuses `draft` at its door whatever its marking, clock and authority:
    /// an invalid draft or one of the net's own labels ([`Net::draft_problem`]), no place
    /// subscribed to its topics, or every such place refusing it ([`Net::place_refuses`];
    /// the last place's reason). `None`: some place takes it. A verifier's space is held to
    /// it: an input the engine drops at the door made a property about it hold vacuously.
    pub fn refuses(&self, draft: &TokenDraft) -> Option<DropReason> {
        if let Some(problem) = self.draft_problem(draft) {
            return Some(DropReason::Invalid { problem });
        }
        let mut last = Some(DropReason::NoSubscriber);
        for p in self.subscribers(draft.head.topics()) {
            match self.place_refuses(p, draft.ttl, &draft.payload) {
                None => return None,
                refused => last = refused,
            }
        }
        last
    }

    /// Whether a token on `topics` with `payload` would enter some place at all: a place
    /// subscribes to it and its schema takes the payload (room aside).
    pub fn takes(&self, topics: &[crate::token::Topic], payload: &Payload) -> bool {
        self.subscribers(topics)
            .iter()
            .any(|p| self.schema_fault(*p, payload).is_none())
    }

    /// The places a token on `topics` enters, in place order: each place subscribed to one
    /// of them at a relevance its floor admits. The one routing rule: the engine's delivery
    /// and the verifier's check that a space's inputs enter the net both ask it.
    #[inline]
    pub fn subscribers(&self, topics: &[crate::token::Topic]) -> smallvec::SmallVec<[PlaceIdx; 4]> {
        let mut out: smallvec::SmallVec<[PlaceIdx; 4]> = smallvec::SmallVec::new();
        for topic in topics {
            // A net has a handful of topics: a scan with a cheap comparison beats the tree's
            // ordered string comparisons.
            let subs = if self.topics.len() <= 16 {
                self.topics
                    .iter()
                    .find(|(k, _)| {
                        Arc::ptr_eq(k, &topic.name) || crate::token::same_text(k, &topic.name)
                    })
                    .map(|(_, v)| v)
            } else {
                self.topics.get(&topic.name)
            };
            if let Some(subs) = subs {
                for &(p, floor) in subs {
                    if topic.relevance >= floor && !out.contains(&p) {
                        out.push(p);
                    }
                }
            }
        }
        out.sort();
        out
    }

    /// Whether outside tokens may not carry `label` (the net's own firings alone produce it).
    pub fn is_internal_label(&self, label: &str) -> bool {
        self.internal.contains(label)
    }

    pub fn name(&self) -> &str {
        &self.name
    }
    pub fn policy(&self) -> ChoicePolicy {
        self.policy
    }
    pub fn places(&self) -> &[PlaceDef] {
        &self.places
    }
    pub fn place_index(&self, name: &str) -> Option<PlaceIdx> {
        self.places
            .iter()
            .position(|p| &*p.name == name)
            .map(|i| PlaceIdx(i as u32))
    }
    pub fn transition_index(&self, name: &str) -> Option<TransitionIdx> {
        self.transitions
            .iter()
            .position(|t| &*t.name == name)
            .map(|i| TransitionIdx(i as u32))
    }
    pub fn transition_names(&self) -> impl Iterator<Item = &str> {
        self.transitions.iter().map(|t| &*t.name)
    }
    pub fn transition_count(&self) -> usize {
        self.transitions.len()
    }
    pub(crate) fn place_name(&self, p: PlaceIdx) -> &Arc<str> {
        &self.places[p.0 as usize].name
    }
}

/// Collects places and transitions, then validates them together.
#[derive(Debug)]
pub struct NetBuilder {
    name: Arc<str>,
    policy: ChoicePolicy,
    places: Vec<PlaceDef>,
    transitions: Vec<TransitionDef>,
    internal: std::collections::BTreeSet<Arc<str>>,
}

impl NetBuilder {
    pub fn new(name: &str) -> NetBuilder {
        NetBuilder {
            name: Arc::from(name),
            policy: ChoicePolicy::Priority,
            places: Vec::new(),
            transitions: Vec::new(),
            internal: std::collections::BTreeSet::new(),
        }
    }
    /// A label only the net's own firings may produce (see [`Net`]'s internal labels).
    pub fn internal_label(mut self, label: &str) -> Self {
        self.internal.insert(Arc::from(label));
        self
    }
    pub fn add_internal_label(&mut self, label: &str) {
        self.internal.insert(Arc::from(label));
    }
    pub fn policy(mut self, p: ChoicePolicy) -> Self {
        self.policy = p;
        self
    }
    pub fn place(mut self, p: PlaceDef) -> Self {
        self.places.push(p);
        self
    }
    pub fn transition(mut self, t: TransitionDef) -> Self {
        self.transitions.push(t);
        self
    }
    pub fn add_place(&mut self, p: PlaceDef) {
        self.places.push(p);
    }
    pub fn add_transition(&mut self, t: TransitionDef) {
        self.transitions.push(t);
    }

    /// Validates the whole net and returns every problem found.
    pub fn build(self) -> Result<Net, Vec<NetError>> {
        let mut errors = Vec::new();
        let mut index: BTreeMap<Arc<str>, PlaceIdx> = BTreeMap::new();
        for (i, p) in self.places.iter().enumerate() {
            if index.insert(p.name.clone(), PlaceIdx(i as u32)).is_some() {
                errors.push(NetError::DuplicatePlace {
                    place: p.name.to_string(),
                });
            }
            if p.capacity == 0 {
                errors.push(NetError::ZeroCapacity {
                    place: p.name.to_string(),
                });
            }
            for s in &p.subscriptions {
                if !(0.0..=1.0).contains(&s.relevance_min) {
                    errors.push(NetError::RelevanceOutOfRange {
                        place: p.name.to_string(),
                        topic: s.topic.to_string(),
                    });
                }
            }
        }
        for p in &self.places {
            let Some(role) = &p.authority else { continue };
            if role.subjects.is_empty() {
                errors.push(NetError::AuthorityWithoutSubject {
                    place: p.name.to_string(),
                });
            }
            for s in role.subjects.iter().filter(|s| !index.contains_key(*s)) {
                errors.push(NetError::UnknownSubjectPlace {
                    place: p.name.to_string(),
                    subject: s.to_string(),
                });
            }
        }
        let mut seen = BTreeMap::new();
        let mut transitions = Vec::new();
        for t in self.transitions {
            if seen.insert(t.name.clone(), ()).is_some() {
                errors.push(NetError::DuplicateTransition {
                    transition: t.name.to_string(),
                });
            }
            if let Some(t) = resolve(t, &index, &mut errors) {
                transitions.push(t);
            }
        }
        if !errors.is_empty() {
            return Err(errors);
        }
        let mut net = finish(self.name, self.policy, self.places, transitions);
        net.internal = self.internal;
        Ok(net)
    }
}

/// An inhibitor's checks and its `when` variable: a windowed inhibitor needs a window; its
/// variable is one binding slot past the arcs' (`bound`) and must not shadow another.
fn inhibitor_var(
    name: &str,
    inh: &InhibitorDef,
    windowed: bool,
    bound: u32,
    vars: &mut Vec<(u32, u32)>,
    var_names: &mut Vec<Arc<str>>,
    errors: &mut Vec<NetError>,
) {
    if inh.scope == InhibitorScope::Window && !windowed {
        errors.push(NetError::WindowedInhibitorWithoutWindow {
            transition: name.to_string(),
            place: inh.place.clone(),
        });
    }
    let Some((var, _)) = &inh.when else {
        return;
    };
    if var_names.iter().any(|v| **v == **var) {
        errors.push(NetError::DuplicateVariable {
            transition: name.to_string(),
            var: var.clone(),
        });
    }
    vars.push((bound, bound + 1));
    var_names.push(Arc::from(var.as_str()));
}

fn resolve(
    t: TransitionDef,
    index: &BTreeMap<Arc<str>, PlaceIdx>,
    errors: &mut Vec<NetError>,
) -> Option<Transition> {
    let before = errors.len();
    let name = t.name.to_string();
    let look = |place: &str, errors: &mut Vec<NetError>| match index.get(place) {
        Some(p) => Some(*p),
        None => {
            errors.push(NetError::UnknownPlace {
                transition: name.clone(),
                place: place.to_string(),
            });
            None
        }
    };
    if t.inputs.is_empty() && t.reads.is_empty() {
        errors.push(NetError::NoInputs {
            transition: name.clone(),
        });
    }
    let mut slots = Vec::new();
    let mut vars = Vec::new();
    let mut var_names: Vec<Arc<str>> = Vec::new();
    let arcs = t
        .inputs
        .iter()
        .map(|(p, v, m)| (p, v, *m, true))
        .chain(t.reads.iter().map(|(p, v)| (p, v, 1, false)));
    for (place, var, mult, consume) in arcs {
        if var_names.iter().any(|n| **n == **var) {
            errors.push(NetError::DuplicateVariable {
                transition: name.clone(),
                var: var.clone(),
            });
        }
        if mult == 0 {
            errors.push(NetError::ZeroMultiplicity {
                transition: name.clone(),
                place: place.clone(),
            });
        }
        let p = look(place, errors);
        let start = slots.len() as u32;
        for k in 0..mult {
            slots.push(Slot {
                var: vars.len() as u32,
                place: p.unwrap_or(PlaceIdx(0)),
                consume,
                prev_same_arc: (k > 0).then(|| start + k - 1),
            });
        }
        vars.push((start, slots.len() as u32));
        var_names.push(Arc::from(var.as_str()));
    }
    let bound = slots.len() as u32;
    let inhibitors: Vec<Inhibitor> = t
        .inhibitors
        .into_iter()
        .filter_map(|inh| {
            inhibitor_var(
                &name,
                &inh,
                t.window.is_some(),
                bound,
                &mut vars,
                &mut var_names,
                errors,
            );
            let place = look(&inh.place, errors)?;
            Some(Inhibitor {
                place,
                scope: inh.scope,
                when: inh.when.map(|(_, g)| g),
            })
        })
        .collect();
    let outputs = (t.outputs.into_iter())
        .filter_map(|(place, produce)| Some((look(&place, errors)?, produce)))
        .collect();
    let placeholder = Arc::new(crate::event::TransitionMeta {
        name: t.name.clone(),
        priority: t.priority,
        slots: Vec::new(),
        window: t.window,
        policy: ChoicePolicy::Priority,
        places: Arc::from([]),
        transitions: Arc::from([]),
    });
    (errors.len() == before).then_some(Transition {
        meta: placeholder,
        plain: false,
        name: t.name,
        priority: t.priority,
        slots,
        vars,
        var_names,
        inhibitors,
        guard: t.guard,
        window: t.window,
        outputs,
    })
}

fn finish(
    name: Arc<str>,
    policy: ChoicePolicy,
    places: Vec<PlaceDef>,
    mut transitions: Vec<Transition>,
) -> Net {
    let names: Arc<[Arc<str>]> = places.iter().map(|p| p.name.clone()).collect();
    let tnames: Arc<[Arc<str>]> = transitions.iter().map(|t| t.name.clone()).collect();
    for t in &mut transitions {
        t.plain = t.is_plain();
        let slots = t
            .slots
            .iter()
            .map(|s| {
                let arc = if s.consume {
                    crate::event::ArcKind::Input
                } else {
                    crate::event::ArcKind::Read
                };
                (t.var_names[s.var as usize].clone(), arc, s.place)
            })
            .collect();
        t.meta = Arc::new(crate::event::TransitionMeta {
            name: t.name.clone(),
            priority: t.priority,
            slots,
            window: t.window,
            policy,
            places: names.clone(),
            transitions: tnames.clone(),
        });
    }
    let mut topics: BTreeMap<Arc<str>, Vec<(PlaceIdx, f64)>> = BTreeMap::new();
    for (i, p) in places.iter().enumerate() {
        for s in &p.subscriptions {
            topics
                .entry(s.topic.clone())
                .or_default()
                .push((PlaceIdx(i as u32), s.relevance_min));
        }
    }
    let mut users = vec![Vec::new(); places.len()];
    let mut inhibited = vec![Vec::new(); places.len()];
    let mut needs_created_index = vec![false; places.len()];
    let mut producers = vec![Vec::new(); places.len()];
    for (ti, t) in transitions.iter().enumerate() {
        let tix = TransitionIdx(ti as u32);
        for s in &t.slots {
            let u: &mut Vec<TransitionIdx> = &mut users[s.place.0 as usize];
            if !u.contains(&tix) {
                u.push(tix);
            }
            if matches!(t.window, Some(WindowRule::Creation { .. })) {
                needs_created_index[s.place.0 as usize] = true;
            }
        }
        for (p, _) in &t.outputs {
            let u: &mut Vec<TransitionIdx> = &mut producers[p.0 as usize];
            if !u.contains(&tix) {
                u.push(tix);
            }
        }
        for inh in &t.inhibitors {
            let p = inh.place;
            if !inhibited[p.0 as usize].contains(&tix) {
                inhibited[p.0 as usize].push(tix);
            }
            if matches!(t.window, Some(WindowRule::Creation { .. })) {
                needs_created_index[p.0 as usize] = true;
            }
        }
    }
    let schemas = places
        .iter()
        .map(|p| {
            p.schema
                .iter()
                .map(|(k, v)| (FieldName::new(k.clone()), *v))
                .collect()
        })
        .collect();
    Net {
        name,
        policy,
        places,
        transitions,
        topics,
        users,
        inhibited,
        producers,
        needs_created_index,
        schemas,
        internal: std::collections::BTreeSet::new(),
    }
}
