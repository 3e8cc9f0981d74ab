//! The coastal-surveillance simulator and its Monte Carlo evaluation.
//!
//! This crate owns the simulated world (ground truth), the sensor models, the links, the
//! kinematic executors (each with its safety board in the loop, through `actuation`) and
//! their link-loss fallback and terminal-phase governance, the run loop that couples them to the
//! agents and the engine, the scoring of runs against ground truth, and the Monte Carlo
//! report. It must not let ground truth reach a consultant: sensors hand the agents
//! `agents::obs` readings, and the cause of each reading stays in this crate's side table.
//! Time is simulated; nothing reads the wall clock, so a seed fixes a run exactly.

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

pub mod compare;
pub mod condition;
pub mod fleet;
pub mod montecarlo;
pub mod report;
pub mod rng;
pub mod run;
pub mod score;
pub mod sensors;
pub mod world;

pub use condition::Condition;
pub use run::{
    coastal_policy, simulate, simulate_with, Options, SimError, SimRun, Strategy, Transport,
};
