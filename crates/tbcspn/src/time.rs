//! Engine time: instants and spans as whole microseconds.
//!
//! The engine never reads a clock; callers pass `Time` in. Integer microseconds make window
//! edges exact (`|Δ| ≤ ths` is decided without rounding) and the event stream reproducible.

use serde::{Serialize, Serializer};
use std::fmt;

/// An instant, in microseconds since the run's epoch (scenario start, or the Unix epoch at
/// the edge). Serialised as seconds (`f64`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Time(pub i64);

/// A non-negative length of time in microseconds. Serialised as seconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Span(pub i64);

const MICROS_PER_S: f64 = 1_000_000.0;

impl Time {
    pub const ZERO: Time = Time(0);
    pub const MAX: Time = Time(i64::MAX);

    /// Converts seconds to an instant, rounding to the nearest microsecond. `None` when the
    /// value is not finite or out of range.
    pub fn from_secs_f64(s: f64) -> Option<Time> {
        secs_to_micros(s).map(Time)
    }
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 / MICROS_PER_S
    }
    pub fn plus(self, d: Span) -> Time {
        Time(self.0.saturating_add(d.0))
    }
    /// The absolute distance between two instants.
    pub fn distance(self, other: Time) -> Span {
        Span(self.0.abs_diff(other.0).min(i64::MAX as u64) as i64)
    }
    pub fn minus(self, d: Span) -> Time {
        Time(self.0.saturating_sub(d.0))
    }
}

impl Span {
    pub const ZERO: Span = Span(0);
    pub fn from_secs_f64(s: f64) -> Option<Span> {
        secs_to_micros(s).filter(|m| *m >= 0).map(Span)
    }
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 / MICROS_PER_S
    }
}

fn secs_to_micros(s: f64) -> Option<i64> {
    let m = (s * MICROS_PER_S).round();
    // i64 covers ±292,000 years of microseconds; anything outside is a broken input.
    (m.is_finite() && m.abs() < 9.0e18).then_some(m as i64)
}

impl fmt::Display for Time {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:.3}s", self.as_secs_f64())
    }
}
impl fmt::Display for Span {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:.3}s", self.as_secs_f64())
    }
}

impl Serialize for Time {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(self.as_secs_f64())
    }
}
impl Serialize for Span {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(self.as_secs_f64())
    }
}
