//! The agents around the TB-CSPN engine: consultants, supervisors and workers.
//!
//! This crate owns the observation types a bridge delivers ([`obs`]), the consultants that
//! turn them into interpretation tokens by explicit models ([`consultants`]), the supervisor
//! and its policy file ([`supervisor`], [`policy`]), and the workers that translate missions
//! into tasks and tasks into vehicle instructions ([`workers`]).
//!
//! It must not depend on the simulator: consultants see observations and nothing else, so
//! they cannot read ground truth even by mistake (`tests/independence.rs` checks the
//! dependency graph). It does no I/O and reads no clock; time is passed in.

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

pub mod consultants;
pub mod obs;
pub mod policy;
pub mod supervisor;
pub mod workers;
