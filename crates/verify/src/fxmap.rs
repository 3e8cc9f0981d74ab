//! The maps a path's bookkeeping lives in, keyed by token ids and place names, with a
//! multiply-rotate hash (rustc's "Fx") in place of SipHash: their keys come from the engine
//! and the net, not from an adversary, and SipHash was a twentieth of the explorer's time.
//! The visited set's state keys are not hashed here (`explore::Ctx::key`).

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

#[derive(Clone, Copy, Debug, Default)]
pub struct Fx(u64);

const K: u64 = 0x517c_c1b7_2722_0a95;

impl Fx {
    fn add(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(K);
    }
}

impl Hasher for Fx {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        let mut chunks = bytes.chunks_exact(8);
        for c in &mut chunks {
            let mut w = [0u8; 8];
            w.copy_from_slice(c);
            self.add(u64::from_le_bytes(w));
        }
        let rest = chunks.remainder();
        if !rest.is_empty() {
            let mut w = [0u8; 8];
            w[..rest.len()].copy_from_slice(rest);
            self.add(u64::from_le_bytes(w));
        }
    }
    fn write_u8(&mut self, x: u8) {
        self.add(u64::from(x));
    }
    fn write_u64(&mut self, x: u64) {
        self.add(x);
    }
    fn write_usize(&mut self, x: usize) {
        self.add(x as u64);
    }
}

pub type FxMap<K, V> = HashMap<K, V, BuildHasherDefault<Fx>>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_that_differ_hash_apart_and_maps_work() {
        let mut m: FxMap<u64, u64> = FxMap::default();
        for i in 0..10_000u64 {
            m.insert(i, i * 2);
        }
        assert!((0..10_000u64).all(|i| m.get(&i) == Some(&(i * 2))));
        let mut s: FxMap<std::sync::Arc<str>, usize> = FxMap::default();
        for (i, name) in ["radar_obs", "rf_obs", "radar_ob", "radar_obs\0"]
            .iter()
            .enumerate()
        {
            s.insert((*name).into(), i);
        }
        assert_eq!(s.len(), 4);
        assert_eq!(s.get("radar_ob"), Some(&2));
    }
}
