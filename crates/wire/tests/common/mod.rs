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

/// Two runs of one world decided alike: the same engine record event for event, and the
/// same agent log but for the ingress's refusal notices (which say what was refused).
// Not every test binary that shares this module compares runs.
#[allow(dead_code)]
pub fn same_run(a: &sim::SimRun, b: &sim::SimRun) {
    let decided = |r: &sim::SimRun| -> Vec<String> {
        r.output
            .agents
            .iter()
            .filter(|e| e.what != "ingress")
            .map(|e| format!("{e:?}"))
            .collect()
    };
    assert_eq!(decided(a), decided(b));
    assert_eq!(
        serde_json::to_string(&a.output.record.events()).expect("json"),
        serde_json::to_string(&b.output.record.events()).expect("json"),
        "the engine's record is the same event for event"
    );
}
