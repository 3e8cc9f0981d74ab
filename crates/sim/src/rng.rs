//! The simulator's seeded random source: SplitMix64 (from `rand_xoshiro`) with the few
//! distributions a sensor model needs. Every stream is derived from the run's seed and a
//! purpose (its name's FNV-1a hash, from `fnv`), so adding draws to one model does not shift
//! the numbers another sees.

use rand_xoshiro::rand_core::{Rng as _, SeedableRng};
use std::hash::Hasher;

#[derive(Clone, Debug)]
pub struct Rng(rand_xoshiro::SplitMix64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(rand_xoshiro::SplitMix64::seed_from_u64(seed))
    }
    /// An independent stream for `purpose`, derived from `seed`.
    pub fn stream(seed: u64, purpose: &str) -> Rng {
        let mut h = fnv::FnvHasher::default();
        h.write(purpose.as_bytes());
        let mut r = Rng::new(seed ^ h.finish());
        r.next_u64();
        r
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }
    /// Normal with mean 0 and standard deviation `sigma` (Box–Muller).
    pub fn normal(&mut self, sigma: f64) -> f64 {
        let u1 = self.unit().max(1e-300);
        let u2 = self.unit();
        sigma * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
    /// Poisson with mean `lambda` (Knuth; small means only).
    pub fn poisson(&mut self, lambda: f64) -> u32 {
        let l = (-lambda).exp();
        let (mut k, mut p) = (0, 1.0);
        loop {
            p *= self.unit();
            if p <= l || k > 1000 {
                return k;
            }
            k += 1;
        }
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.unit() * n as f64) as usize % n.max(1)
    }
}
