//! Executors in simulation: a quadrotor and a differential-drive UGV, each with its Analogue
//! Safety Board between the controller and the motors, and faults to inject.
//!
//! This crate owns the vehicle physics (deliberately simple: enough to make a flip, a
//! runaway throttle or a lost guard tone physically meaningful), the executor's local
//! controller, the board's own sensors (separate from any digital-layer sensor, with their
//! own noise), and the fault schedule. It depends on `safety` and on nothing of the
//! coordination layer: what it is told to do arrives as a plain [`Goal`].
//!
//! Time is simulated and passed in steps of one board frame; runs are reproducible from
//! their seed.

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

mod vehicle;

pub use vehicle::{simulate, Executor, Fault, FaultAt, Goal, Kind, Outcome, Run, Sample};
