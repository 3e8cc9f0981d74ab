//! The engine's seeded random source for the `random` choice policy.
//!
//! SplitMix64 (Steele, Lea & Flood, 2014) from `rand_xoshiro`: it only has to be uniform
//! enough to pick among a handful of enabled transitions, and the same seed must give the
//! same picks on every platform. It is not for cryptography.

use rand_xoshiro::rand_core::{Rng, SeedableRng};

#[derive(Clone, Debug)]
pub(crate) struct SplitMix64(rand_xoshiro::SplitMix64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64(rand_xoshiro::SplitMix64::seed_from_u64(seed))
    }
    /// The next number it would draw, drawing nothing: its state, for a caller that tells
    /// engines apart by what they would do next.
    pub fn peek(&self) -> u64 {
        self.0.clone().next_u64()
    }
    /// A number in `0..n` (`n > 0`), by rejection so that every value is equally likely.
    pub fn below(&mut self, n: u64) -> u64 {
        let zone = u64::MAX - (u64::MAX % n);
        loop {
            let x = self.0.next_u64();
            if x < zone {
                return x % n;
            }
        }
    }
}
