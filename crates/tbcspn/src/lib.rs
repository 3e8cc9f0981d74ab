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

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

mod authority;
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

pub use authority::{
    Authority, AuthorityRole, Petition, Refusal, MISSION_TYPE_FIELD, SUBJECT_FIELD,
};
pub use engine::{Config, Engine, AHEAD_MAX};
pub use error::{Error, ErrorKind};
pub use event::{
    ArcKind, Blocked, Bound, DropReason, Event, EventBody, Firing, TransitionMeta, WindowCheck,
};
pub use net::{
    Binding, ChoicePolicy, EvalError, EvalErrorKind, Guard, InhibitorDef, InhibitorScope, Net,
    NetBuilder, NetError, PlaceDef, PlaceIdx, Produce, Produced, Subscription, TransitionDef,
    TransitionIdx, WindowRule,
};
pub use record::{Evidence, Origin, Record};
pub use time::{Span, Time};
pub use token::{
    escape_unprintable, has_unprintable, is_unprintable, same_text, value_fault, DraftProblem,
    FieldName, Payload, Provenance, Token, TokenDraft, TokenHead, TokenId, Topic, ValueFault,
    TEXT_MAX,
};
pub use value::{is_name, Position, Value, ValueKind};

#[cfg(all(test, target_pointer_width = "64"))]
mod sizes {
    // Tokens and firings are the two allocations made per firing. Kept at or under 120
    // bytes with their Arc header, they stay in the allocator's fast bins (glibc's are up to
    // 128-byte chunks): measured, this halves the cost of recording a firing.
    #[test]
    fn hot_allocations_stay_small() {
        assert!(std::mem::size_of::<crate::Token>() + 16 <= 120);
        assert!(std::mem::size_of::<crate::Firing>() <= 120);
        // Two cache lines per event in the record.
        assert!(std::mem::size_of::<crate::Event>() <= 128);
    }
}
