//! Time across nodes. Every token carries its sensor time `t` (the gateway's clock) and is
//! stamped with its ingest time by the engine that takes it in. Nodes' clocks agree to
//! within a stated bound `δ` (`skew_bound_s` in a node's configuration, kept by NTP/PTP in a
//! deployment). Two sensor times from different clocks are then each off by up to `δ`, so
//! their measured difference is within `2δ` of the true one.
//!
//! **The conservative rule.** A synchronisation window must never fuse evidence that was in
//! truth further apart than its bound. So a net whose windowed transitions may bind tokens
//! stamped by different clocks runs with every window shrunk by `2δ`: the expiry rule
//! `|(t'+ttl') − (t+ttl)| ≤ ths − 2δ`, the creation rule `max t − min t ≤ w − 2δ` (never below
//! zero). A measured difference within the shrunk bound is within the true bound whatever the
//! skew; evidence that might be out of window is not fused, and the record shows the
//! examination that found the window closed. The price: evidence truly within `ths` but
//! measured beyond `ths − 2δ` is missed, which is why the bound must be small next to the
//! windows (coastal: `δ` = 0.5 s against windows of 5 and 10 s).

use netspec::NetSpec;
use tbcspn::Span;

/// `spec` with every window shrunk by `2 · skew`.
pub fn conservative(spec: &NetSpec, skew: Span) -> NetSpec {
    spec.clone().with_windows_shrunk(Span(2 * skew.0))
}
