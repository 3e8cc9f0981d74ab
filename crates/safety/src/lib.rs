//! The analogue safety envelope: a behavioural model of each vehicle's Analogue Safety Board,
//! the last line of defence between a vehicle's controller and its motors.
//!
//! It owns the board channels (thrust clamp, attitude/rate trip, proximity bumper,
//! power/thermal latch, RF guard tone, hard E-stop), their parameters per vehicle class, and
//! the one-way telemetry tap. It must not depend on any other crate of this workspace, nor
//! take any input but the commands it polices, its own sensors, the guard-tone receiver and
//! the manual reset: that independence is the point of the architecture.
//!
//! Failure policy: the board fails stop. A reading it cannot interpret (NaN) trips its
//! comparator; the board has no error path at run time.

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

mod board;
mod params;
mod tap;

pub use board::{Action, Board, Cause, Channel, Output, Pulses, Sensors, CHANNELS};
pub use params::{Params, ParamsError, ParamsErrorKind, Problem, MOTORS_MAX};
pub use tap::Intervention;
