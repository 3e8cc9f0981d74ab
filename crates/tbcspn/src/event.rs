//! The record: one event for every token that enters, every firing, every expiry, every
//! examination that found nothing to fire, and every bound that was reached.
//!
//! Events are plain data with a stable JSON form (`kind` tag, `t` in seconds). Given the same
//! net, inputs and seed, the engine produces the same sequence of events, byte for byte.

use crate::net::{ChoicePolicy, EvalError, InhibitorScope, PlaceIdx, WindowRule};
use crate::place::window_key;
use crate::search::SLOTS_INLINE;
use crate::time::{Span, Time};
use crate::token::{DraftProblem, Provenance, Token, TokenId};
use serde::Serialize;
use smallvec::SmallVec;
use std::sync::Arc;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Event {
    /// Position in the record, from 0, without gaps.
    pub seq: u64,
    /// Engine time of the event.
    pub t: Time,
    #[serde(flatten)]
    pub body: EventBody,
}

/// Whether a bound token came through a consuming input arc or a read arc.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ArcKind {
    Input,
    Read,
}

/// The window a firing's evidence was checked against.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WindowCheck {
    pub rule: &'static str,
    /// Largest difference of the rule's key over the bound tokens.
    pub spread: Span,
    pub bound: Span,
}

/// Why an examination of a transition found no binding to fire. When several reasons apply,
/// the one found deepest in the search is given (guard errors > guard false > inhibitor >
/// output place full > window > missing token).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "why")]
pub enum Blocked {
    /// The place feeding this arc holds no usable token.
    MissingToken { place: Arc<str> },
    /// Tokens are there, but none fall inside the window of the others.
    WindowClosed { place: Arc<str>, bound: Span },
    /// A token in an inhibitor place blocks the binding.
    Inhibited {
        place: Arc<str>,
        token: TokenId,
        label: Arc<str>,
        scope: InhibitorScope,
    },
    /// An output place has no room for what the firing would produce.
    OutputPlaceFull { place: Arc<str> },
    /// The guard was false for every binding tried; the last one tried is named.
    GuardFalse { tokens: Provenance },
    /// The guard or an output expression failed; the binding counts as not enabled.
    EvalFailed {
        tokens: Provenance,
        error: EvalError,
    },
    /// The search visited `search_visits_max` candidates and stopped.
    SearchBudget { visits: u64 },
}

impl Blocked {
    pub(crate) fn rank(&self) -> u8 {
        match self {
            Blocked::MissingToken { .. } => 0,
            Blocked::WindowClosed { .. } => 1,
            Blocked::OutputPlaceFull { .. } => 2,
            Blocked::Inhibited { .. } => 3,
            Blocked::GuardFalse { .. } => 4,
            Blocked::EvalFailed { .. } => 5,
            Blocked::SearchBudget { .. } => 6,
        }
    }
}

/// Why a token was not placed.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "why")]
pub enum DropReason {
    /// Its `t + ttl` is at or before the current time: stale on arrival.
    ExpiredOnArrival { expiry: Time },
    /// Its own time `t` lies more than [`crate::AHEAD_MAX`] after the current time.
    DatedAhead { t: Time, now: Time },
    /// No place subscribes to any of its topics with enough relevance.
    NoSubscriber,
    /// The place is at its `tokens_per_place_max`.
    PlaceFull { place: Arc<str>, capacity: usize },
    /// A payload field required by the place's schema is missing or of the wrong kind.
    SchemaMismatch {
        place: Arc<str>,
        field: Arc<str>,
        expected: &'static str,
    },
    /// It would live longer than the place lets a token from outside live
    /// ([`crate::PlaceDef::ttl_max`]).
    TtlTooLong {
        place: Arc<str>,
        ttl: Span,
        max: Span,
    },
    /// The draft itself is invalid.
    Invalid { problem: DraftProblem },
    /// It was for an authority place and the engine's authority refused it (or none is
    /// installed): `kind` names the refusal, `detail` says it in words.
    Unauthorised {
        place: Arc<str>,
        kind: &'static str,
        detail: Arc<str>,
    },
}

/// What the record needs to name a transition's parts; built once per net and shared by
/// every firing of the transition, so recording a firing clones one `Arc`, not a name per
/// token.
#[derive(Debug, PartialEq)]
pub struct TransitionMeta {
    pub name: Arc<str>,
    pub priority: i32,
    /// Per slot (one per unit of arc multiplicity, inputs then reads): variable, arc kind,
    /// place.
    pub slots: Vec<(Arc<str>, ArcKind, PlaceIdx)>,
    pub window: Option<WindowRule>,
    pub policy: ChoicePolicy,
    /// Names of every place of the net, by index.
    pub places: Arc<[Arc<str>]>,
    /// Names of every transition of the net, by index.
    pub transitions: Arc<[Arc<str>]>,
}

/// One firing: the transition, what it bound, what it produced, and what else could have fired.
#[derive(Clone, Debug, PartialEq)]
pub struct Firing {
    pub(crate) meta: Arc<TransitionMeta>,
    /// The n-th firing of the run, from 1.
    pub firing: u64,
    /// The bound tokens, in slot order.
    pub(crate) tokens: SmallVec<[Arc<Token>; SLOTS_INLINE]>,
    pub(crate) produced: SmallVec<[(PlaceIdx, Arc<Token>); 2]>,
    /// Transitions that were enabled at this choice point and not taken, by index.
    pub(crate) alternatives: Alternatives,
}

/// Transition indices in increasing order: a bit set while they are below 64 (most nets),
/// a list beyond. Kept to 16 bytes so that an event stays within two cache lines (the window's
/// spread is likewise not stored but computed from the bound tokens when asked for).
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Alternatives {
    Few(u64),
    // Boxed on purpose: a thin pointer keeps the enum, and so every event, smaller.
    #[allow(clippy::box_collection)]
    Many(Box<Vec<u32>>),
}

impl Alternatives {
    pub fn new() -> Alternatives {
        Alternatives::Few(0)
    }
    /// Adds `i`, which is greater than every index added before.
    pub fn push(&mut self, i: u32) {
        match self {
            Alternatives::Few(bits) if i < 64 => *bits |= 1 << i,
            Alternatives::Few(bits) => {
                let mut v: Vec<u32> = (0..64).filter(|k| *bits & (1 << k) != 0).collect();
                v.push(i);
                *self = Alternatives::Many(Box::new(v));
            }
            Alternatives::Many(v) => v.push(i),
        }
    }
    pub fn iter(&self) -> impl Iterator<Item = u32> + '_ {
        let (bits, list) = match self {
            Alternatives::Few(bits) => (*bits, &[][..]),
            Alternatives::Many(v) => (0, &v[..]),
        };
        (0..64u32)
            .filter(move |k| bits & (1 << k) != 0)
            .chain(list.iter().copied())
    }
}

/// A token a firing bound, as the guard saw it.
#[derive(Clone, Copy, Debug)]
pub struct Bound<'a> {
    pub var: &'a str,
    pub arc: ArcKind,
    pub place: &'a str,
    pub token: &'a Arc<Token>,
}

impl Firing {
    pub fn transition(&self) -> &Arc<str> {
        &self.meta.name
    }
    pub fn priority(&self) -> i32 {
        self.meta.priority
    }
    /// The bound tokens, in arc order: the guard's inputs, consumed (`input`) or `read`.
    pub fn bound(&self) -> impl Iterator<Item = Bound<'_>> {
        self.meta
            .slots
            .iter()
            .zip(&self.tokens)
            .map(|((var, arc, p), token)| Bound {
                var,
                arc: *arc,
                place: &self.meta.places[p.0 as usize],
                token,
            })
    }
    /// The produced tokens with the places they went to.
    pub fn produced(&self) -> impl Iterator<Item = (&str, &Arc<Token>)> {
        self.produced
            .iter()
            .map(|(p, t)| (&*self.meta.places[p.0 as usize], t))
    }
    /// The firing invariants at instant `now`, or the first one broken: each bound token
    /// alive, none bound twice, the window's spread within its bound. The engine checks
    /// them on every firing, in every build.
    pub fn invariant_broken(&self, now: Time) -> Option<String> {
        for (k, t) in self.tokens.iter().enumerate() {
            if !t.is_alive_at(now) {
                return Some(format!(
                    "{} bound token {} expired at {} (now {now})",
                    self.meta.name,
                    t.id(),
                    t.expiry()
                ));
            }
            if self.tokens[..k].iter().any(|u| u.id() == t.id()) {
                return Some(format!("{} bound token {} twice", self.meta.name, t.id()));
            }
        }
        match self.window() {
            Some(w) if w.spread > w.bound => Some(format!(
                "{} window {} spread {} beyond its bound {}",
                self.meta.name, w.rule, w.spread, w.bound
            )),
            _ => None,
        }
    }

    pub fn window(&self) -> Option<WindowCheck> {
        self.meta.window.map(|w| {
            let keys = self.tokens.iter().map(|t| window_key(Some(&w), t));
            let (mn, mx) = keys.fold((Time::MAX, Time(i64::MIN)), |(a, b), k| {
                (a.min(k), b.max(k))
            });
            WindowCheck {
                rule: w.name(),
                spread: if mn <= mx {
                    mx.distance(mn)
                } else {
                    Span::ZERO
                },
                bound: w.bound(),
            }
        })
    }
    pub fn policy(&self) -> ChoicePolicy {
        self.meta.policy
    }
    /// The transitions that were enabled at this choice point and not taken.
    pub fn alternatives(&self) -> impl Iterator<Item = &Arc<str>> {
        self.alternatives
            .iter()
            .map(|i| &self.meta.transitions[i as usize])
    }
}

impl Serialize for Firing {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        #[derive(Serialize)]
        struct B<'a> {
            var: &'a str,
            arc: ArcKind,
            place: &'a str,
            token: TokenId,
            label: &'a str,
        }
        #[derive(Serialize)]
        struct P<'a> {
            place: &'a str,
            token: &'a Token,
        }
        let bound: Vec<B<'_>> = self
            .bound()
            .map(|b| B {
                var: b.var,
                arc: b.arc,
                place: b.place,
                token: b.token.id(),
                label: b.token.label(),
            })
            .collect();
        let produced: Vec<P<'_>> = self
            .produced()
            .map(|(place, token)| P { place, token })
            .collect();
        let mut st = s.serialize_struct("Firing", 8)?;
        st.serialize_field("transition", &*self.meta.name)?;
        st.serialize_field("firing", &self.firing)?;
        st.serialize_field("priority", &self.meta.priority)?;
        st.serialize_field("bound", &bound)?;
        st.serialize_field("produced", &produced)?;
        st.serialize_field("window", &self.window())?;
        st.serialize_field("policy", &self.meta.policy)?;
        let alternatives: Vec<&str> = self.alternatives().map(|a| &**a).collect();
        st.serialize_field("alternatives", &alternatives)?;
        st.end()
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum EventBody {
    /// An input token entered the space and was delivered to these places.
    TokenEntered {
        token: Arc<Token>,
        places: SmallVec<[Arc<str>; 2]>,
    },
    /// A token could not be placed somewhere (an input may still have entered other places).
    TokenDropped {
        token: Arc<Token>,
        reason: DropReason,
    },
    /// Something at the edge could not even become a draft (e.g. a malformed line).
    InputRejected { origin: String, reason: String },
    /// A transition fired (boxed: firings are the largest events, and most events are not).
    Fired(Firing),
    Expired {
        token: TokenId,
        label: Arc<str>,
        place: Arc<str>,
    },
    NotFired {
        transition: Arc<str>,
        /// The new token whose arrival prompted the examination, if any.
        prompted_by: Option<TokenId>,
        reason: Blocked,
    },
    /// A named bound was reached; the engine stopped that piece of work and carries on.
    BoundReached { bound: &'static str, limit: u64 },
    /// The engine now runs another version of its net (`Engine::change_net`): the live
    /// tokens of every place the new net still has were carried over, identity, provenance
    /// and expiry kept; those of places it no longer has left with this event.
    NetChanged {
        net: Arc<str>,
        version: u32,
        carried: u64,
        left: Vec<(TokenId, Arc<str>)>,
    },
}

impl EventBody {
    pub fn kind(&self) -> &'static str {
        match self {
            EventBody::TokenEntered { .. } => "token_entered",
            EventBody::TokenDropped { .. } => "token_dropped",
            EventBody::InputRejected { .. } => "input_rejected",
            EventBody::Fired(_) => "fired",
            EventBody::Expired { .. } => "expired",
            EventBody::NotFired { .. } => "not_fired",
            EventBody::BoundReached { .. } => "bound_reached",
            EventBody::NetChanged { .. } => "net_changed",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Alternatives;

    #[test]
    fn alternatives_keep_their_order_in_the_bit_set_and_beyond_it() {
        let mut few = Alternatives::new();
        for i in [0, 3, 63] {
            few.push(i);
        }
        assert_eq!(few.iter().collect::<Vec<_>>(), vec![0, 3, 63]);
        assert!(matches!(few, Alternatives::Few(_)));
        let mut many = Alternatives::new();
        let want: Vec<u32> = vec![1, 2, 40, 64, 65, 200];
        for &i in &want {
            many.push(i);
        }
        assert!(matches!(many, Alternatives::Many(_)));
        assert_eq!(many.iter().collect::<Vec<_>>(), want);
        assert_eq!(Alternatives::new().iter().count(), 0);
    }
}
