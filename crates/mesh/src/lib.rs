//! Beyond one machine: the coordination space split across nodes.
//!
//! This crate owns the key expressions of the distributed coordination space ([`keys`]),
//! the publish/subscribe fabric between nodes as a trait with an in-process router
//! ([`bus`]), a deployment of the coastal case study across sector, command and vehicle
//! nodes with hierarchical and flat routing ([`deploy`]), sector boundaries and the forwarding
//! of reports near them ([`sectors`]), the conservative synchronisation
//! window under a clock-skew bound ([`skew`]), and the scale study ([`scale`]).
//!
//! It must not change what a net means: each node runs the unmodified engine on the nets it
//! owns; only the windows of a net that fuses evidence from different clocks are shrunk,
//! and only by the stated skew bound. It does no I/O of its own: a middleware (Zenoh) is a
//! `Bus` implementation at the edge.

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

pub mod bus;
pub mod deploy;
pub mod keys;
pub mod scale;
pub mod sectors;
pub mod skew;
