//! Issue 18's holes in the verifier, each shown on a net written for it: a pump under a
//! capacity, a pump without one, and a partial exploration.

use verify::Reduction;

const SPACE: &str = r#"
[space]
name = "one report"
[[input]]
name = "x"
at = [1]
token = { label = "X", topics = ["sensor/x"], source = "s/1", confidence = 1.0, ttl_s = 10, payload = { n = 1 } }
"#;

/// A transition that puts back what it takes, and one more `Y` each firing.
fn pump(capacity: Option<u32>) -> netspec::NetSpec {
    let cap = capacity
        .map(|c| format!("capacity = {c}\n"))
        .unwrap_or_default();
    let text = format!(
        r#"
[net]
name = "pump"
[[place]]
name = "obs"
topics = ["sensor/x"]
[[place]]
name = "out"
{cap}
[[transition]]
name = "pump"
inputs = [{{ place = "obs", var = "o" }}]
[[transition.output]]
place = "obs"
label = "X"
confidence = 1.0
ttl_s = 10
payload = {{ n = "o.payload.n" }}
[[transition.output]]
place = "out"
label = "Y"
confidence = 1.0
ttl_s = 10
"#
    );
    netspec::parse_net("pump.toml", &text).expect("compiles")
}

fn bounded(spec: &netspec::NetSpec, states_max: u64) -> verify::Outcome {
    let space = verify::parse_space("one.toml", SPACE).expect("space");
    verify::verify(
        spec,
        &space,
        &["bounded".to_string()],
        Reduction::ALL,
        states_max,
    )
    .expect("explores")
}

/// Issue 18: `bounded` counted only inputs dropped at a full place, so a self-loop pump under
/// a capacity, whose firings the full place held back, "held"; so did a pump the engine
/// stopped at `steps_max`.
#[test]
fn a_pump_is_not_bounded_with_or_without_a_capacity() {
    for (case, cap) in [("under a capacity", Some(3)), ("steps_max", None)] {
        let out = bounded(&pump(cap), 1_000);
        let v = out
            .violations
            .iter()
            .find(|v| v.property == "bounded")
            .unwrap_or_else(|| panic!("{case}: bounded must fail, got {:?}", out.stats));
        assert!(!v.schedule.is_empty(), "{case}");
    }
    // The same net with the pump's second output gone is bounded.
    let text = include_str!("../../../nets/coastal.toml");
    let coastal = netspec::parse_net("nets/coastal.toml", text).expect("net");
    assert!(bounded(&coastal, 1_000).violations.is_empty());
}

/// Issue 18: a pumping net hung the verifier (the property feed rebuilt every live token for
/// every event), so `--states-max 10` never took effect; and a partial run printed "holds".
/// Here the exploration stops at its bound and says it is partial.
#[test]
fn a_pumping_exploration_stops_at_its_bound_and_says_so() {
    let out = bounded(&pump(None), 1);
    assert!(out.stats.truncated, "{:?}", out.stats);
    assert_eq!(out.stats.stopped_by.as_deref(), Some("states-max"));
    assert!(out.stats.states <= 1, "{:?}", out.stats);
}
