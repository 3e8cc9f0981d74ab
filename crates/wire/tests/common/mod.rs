//! What the wire's test binaries share.

/// The simulator's options of the wire tests: TB-CSPN on seed 1 with the coastal policy.
pub fn opts() -> sim::Options {
    sim::Options {
        strategy: sim::Strategy::TbCspn,
        seed: 1,
        policy: sim::coastal_policy().expect("policy"),
        record_not_fired: false,
        skew_bound_s: 0.0,
    }
}
