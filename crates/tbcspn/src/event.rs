//! The record: one event for every token that enters, every firing, every expiry, every
//! examination that found nothing to fire, and every bound that was reached.
//!
//! Events are plain data with a stable JSON form (`kind` tag, `t` in seconds). Given the same
//! net, inputs and seed, the engine produces the same sequence of events, byte for byte.

use crate::net::{EvalError, InhibitorScope};
use crate::time::{Span, Time};
use crate::token::{DraftProblem, Token, TokenId};
use serde::Serialize;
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

/// A token made by a firing, in full.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ProducedToken {
    pub place: Arc<str>,
    pub token: Arc<Token>,
}

/// Whether a bound token came through a consuming input arc or a read arc.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ArcKind {
    Input,
    Read,
}

/// One token a firing bound: what the guard saw, and what was consumed (`input`) or only
/// read (`read`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BoundToken {
    pub var: Arc<str>,
    pub arc: ArcKind,
    pub place: Arc<str>,
    pub token: TokenId,
    pub label: Arc<str>,
}

/// The window a firing's evidence was checked against.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WindowCheck {
    pub rule: &'static str,
    /// Largest difference of the rule's key over the bound tokens.
    pub spread: Span,
    pub bound: Span,
}

/// A transition that was enabled at the same choice point and not taken.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Alternative {
    pub transition: Arc<str>,
    pub tokens: Arc<[TokenId]>,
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
    GuardFalse { tokens: Vec<TokenId> },
    /// The guard or an output expression failed; the binding counts as not enabled.
    EvalFailed {
        tokens: Vec<TokenId>,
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
    /// The draft itself is invalid.
    Invalid { problem: DraftProblem },
}

/// One firing: the transition, what it bound, what it produced, and what else could have fired.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Firing {
    pub transition: Arc<str>,
    /// The n-th firing of the run, from 1.
    pub firing: u64,
    pub priority: i32,
    /// The bound tokens, in arc order: the guard's inputs, consumed or read.
    pub bound: Vec<BoundToken>,
    pub produced: Vec<ProducedToken>,
    pub window: Option<WindowCheck>,
    pub policy: &'static str,
    pub alternatives: Vec<Alternative>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum EventBody {
    /// An input token entered the space and was delivered to these places.
    TokenEntered {
        token: Arc<Token>,
        places: Vec<Arc<str>>,
    },
    /// A token could not be placed somewhere (an input may still have entered other places).
    TokenDropped {
        token: Arc<Token>,
        reason: DropReason,
    },
    /// Something at the edge could not even become a draft (e.g. a malformed line).
    InputRejected { origin: String, reason: String },
    /// A transition fired (boxed: firings are the largest events, and most events are not).
    Fired(Box<Firing>),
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
        }
    }
}
