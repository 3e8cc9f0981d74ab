//! The TB-CSPN engine: a timed, coloured Petri net over a topic-based communication space.
//!
//! This crate owns tokens, places, transitions, guards, synchronisation windows, the marking,
//! the firing rule and the record of events. It is a pure state machine: it does no I/O,
//! spawns nothing, and never reads a clock — every call takes the current [`Time`]. Given
//! the same net, the same inputs and the same seed it produces the same event stream.
//!
//! It must not know wire formats, file formats or expression languages: nets arrive as
//! [`NetBuilder`] values whose guards and output expressions are trait objects (the
//! `netspec` crate compiles net files into them).
//!
//! Architecture invariant: nothing here reads the wall clock or touches the outside world.

mod engine;
mod error;
mod event;
mod net;
mod place;
mod record;
mod rng;
mod search;
mod time;
mod token;
mod value;

pub use engine::{Config, Engine};
pub use error::{Error, ErrorKind};
pub use event::{
    Alternative, ArcKind, Blocked, Bound, DropReason, Event, EventBody, Firing, TransitionMeta,
    WindowCheck,
};
pub use net::{
    Binding, ChoicePolicy, EvalError, EvalErrorKind, Guard, InhibitorScope, Net, NetBuilder,
    NetError, PlaceDef, PlaceIdx, Produce, Produced, Subscription, TransitionDef, TransitionIdx,
    WindowRule,
};
pub use record::{Evidence, Origin, Record};
pub use time::{Span, Time};
pub use token::{DraftProblem, Payload, Provenance, Token, TokenDraft, TokenId, Topic};
pub use value::{Position, Value, ValueKind};
