//! The one-way telemetry tap: the board writes interventions into a bounded buffer, the
//! coordination layer drains it. There is no path from the reader back into the board.

use crate::board::{Action, Cause, Channel, Pulses};
use std::collections::VecDeque;
use std::sync::Arc;

/// A channel starting, changing or stopping an intervention.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Intervention {
    pub t_us: u64,
    pub vehicle: Arc<str>,
    pub channel: Channel,
    /// Why it intervenes (or, for a release, why it had).
    pub cause: Option<Cause>,
    /// What the channel demands from this frame on (`Pass` when released).
    pub action: Action,
    pub released: bool,
    /// Frames the channel had been intervening for (counted up to this event).
    pub frames: u64,
    /// The commanded pulses and what reached the motors on this frame.
    pub before: Pulses,
    pub after: Pulses,
}

#[derive(Debug)]
pub(crate) struct Tap {
    events: VecDeque<Intervention>,
    capacity: usize,
    dropped: u64,
}

impl Tap {
    pub fn new(capacity: usize) -> Tap {
        Tap {
            events: VecDeque::with_capacity(capacity),
            capacity,
            dropped: 0,
        }
    }
    /// Keeps the newest `capacity` events; older ones are counted as dropped.
    pub fn push(&mut self, e: Intervention) {
        if self.events.len() == self.capacity {
            self.events.pop_front();
            self.dropped += 1;
        }
        self.events.push_back(e);
    }
    pub fn drain(&mut self) -> Vec<Intervention> {
        self.events.drain(..).collect()
    }
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}
