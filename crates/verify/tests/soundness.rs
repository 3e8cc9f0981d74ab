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
    // A net that moves the report on once, rather than pumping it, is bounded. (This took
    // the coastal net, which no place of takes this space's report: such a space is refused
    // now, as one that would prove nothing about its input.)
    let once = netspec::parse_net(
        "once.toml",
        "[net]\nname = \"once\"\n[[place]]\nname = \"obs\"\ntopics = [\"sensor/x\"]\n[[place]]\nname = \"out\"\n[[transition]]\nname = \"move\"\ninputs = [{ place = \"obs\", var = \"o\" }]\n[[transition.output]]\nplace = \"out\"\nlabel = \"Y\"\nconfidence = 1.0\nttl_s = 10\n",
    )
    .expect("net");
    let out = bounded(&once, 1_000);
    assert!(
        out.violations.is_empty() && !out.stats.truncated,
        "{:?}",
        out.stats
    );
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

fn with_net(text: &str) -> Result<verify::Outcome, verify::VerifyError> {
    let spec = netspec::parse_net("net.toml", text).expect("compiles");
    let space = verify::parse_space("one.toml", SPACE).expect("space");
    verify::verify(
        &spec,
        &space,
        &["bounded".to_string()],
        Reduction::ALL,
        1_000,
    )
}

/// Outside testing (issue 18): two holes the explorer's reductions left open, each found by
/// a net that "held" while `gswarm run` violated it. A net whose choice policy is `random`
/// was explored along one choice; a guard comparing a token's id with a literal was wrong
/// once states differing only in ids were merged. Both are refused now.
#[test]
fn a_random_choice_or_a_guard_on_ids_is_refused_not_verified() {
    let one = |net: &str, guard: &str| {
        format!(
            "[net]\nname = \"n\"\n{net}\n[[place]]\nname = \"obs\"\ntopics = [\"sensor/x\"]\n[[place]]\nname = \"out\"\n[[transition]]\nname = \"t\"\ninputs = [{{ place = \"obs\", var = \"o\" }}]\n{guard}\n[[transition.output]]\nplace = \"out\"\nlabel = \"Y\"\nconfidence = 1.0\nttl_s = 10\n"
        )
    };
    for (case, text, says) in [
        (
            "random",
            one("choice = \"random\"", ""),
            "choice policy is `random`",
        ),
        (
            "id",
            one("", "guard = \"o.id == 3\""),
            "reads a token's `id`",
        ),
        (
            "id in a call",
            one("", "guard = \"string(o.id) != \\\"1\\\"\""),
            "reads a token's `id`",
        ),
    ] {
        match with_net(&text) {
            Err(verify::VerifyError::Timing { why, .. }) => {
                assert!(why.contains(says), "{case}: {why}")
            }
            other => panic!(
                "{case}: expected a refusal, got {:?}",
                other.map(|o| o.stats)
            ),
        }
    }
    // Binding a decision to its subject by id is the one use that stays: the shipped coastal
    // net does it and verifies (tests/coastal.rs).
    assert!(!netspec::reads_id("a.payload.subject == th.id"));
    assert!(!netspec::reads_id(
        "th.id == a.payload.subject && a.payload.decision == \"approve\""
    ));
    assert!(netspec::reads_id(
        "a.payload.subject == th.id || th.id == 3"
    ));
}

/// Outside testing (issue 18): the verifier's model of the gate signed every approval for
/// the live threat with the lowest id, so with two threats alive "the approval released a
/// mission for the other one" was never explored, and a property about it "held" while a
/// real signed run formed that mission. Every live subject is a branch now, and the
/// counterexample names the subject it chose.
#[test]
fn an_approval_is_explored_for_every_live_subject() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let read = |rel: &str| std::fs::read_to_string(root.join(rel)).expect("file");
    let spec = netspec::parse_net("nets/single-sensor.toml", &read("nets/single-sensor.toml"))
        .expect("net");
    let space = verify::parse_space(
        "two-threats.toml",
        &read("verify/examples/two-threats.toml"),
    )
    .expect("space");
    let out = verify::verify(&spec, &space, &space.properties, Reduction::ALL, 1_000_000)
        .expect("explores");
    let v = out
        .violations
        .iter()
        .find(|v| v.property.contains("trk-B"))
        .unwrap_or_else(|| panic!("the approval for trk-B is explored: {:?}", out.stats));
    assert!(v.schedule.iter().any(|m| matches!(
        m,
        verify::Move::Deliver {
            subject: Some(_),
            ..
        }
    )));
    let lines = verify::schedule_lines(&space, &v.schedule);
    let again = verify::replay(&spec, &space, &space.properties, &lines).expect("replays");
    assert!(again.iter().any(|(p, _, _)| p.contains("trk-B")), "{lines}");
}
