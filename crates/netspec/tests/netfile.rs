//! Net files at the boundary: every problem reported with file, line and column; guards and
//! output expressions evaluated through the engine exactly as a run does.

use expect_test::{expect, Expect};
use netspec::{parse_net, Problem};
use std::sync::Arc;
use tbcspn::{Config, Engine, EventBody, Payload, Span, Time, TokenDraft, TokenHead, Topic, Value};

fn check(text: &str, expect: Expect) {
    let got = match parse_net("test.toml", text) {
        Ok(spec) => format!(
            "ok: {} places, {} transitions",
            spec.places.len(),
            spec.transitions.len()
        ),
        Err(e) => e.to_string(),
    };
    expect.assert_eq(&got);
}

const PLACES: &str = r#"
[net]
name = "t"

[[place]]
name = "obs"
topics = ["obs"]
schema = { alt_m = "double", id = "string", pos = "position" }

[[place]]
name = "out"
"#;

#[test]
fn a_valid_net_compiles() {
    let text = format!(
        "{PLACES}\n[[transition]]\nname = \"t\"\ninputs = [{{ place = \"obs\", var = \"o\" }}]\nguard = \"o.payload.alt_m < 100.0\"\n[[transition.output]]\nplace = \"out\"\nlabel = \"Low\"\nconfidence = 1.0\nttl_s = 10\n"
    );
    check(&text, expect![[r#"ok: 2 places, 1 transitions"#]]);
}

#[test]
fn every_problem_is_reported_with_its_position() {
    let text = format!(
        r#"{PLACES}
[[transition]]
name = "t"
inputs = [{{ place = "obz", var = "o" }}]
window = {{ rule = "expiry", ths_s = -1.0 }}
guard = "o.payload.alt_m < 100.0"

[[transition]]
name = "u"
inputs = [{{ place = "obs", var = "o" }}]
guard = "o.payload.altitude > 3.0 && o.payload.id > 4 && q.confidence > 0.1"
[[transition.output]]
place = "out"
label = "X"
confidence = "o.payload.id"
ttl_s = "o.t +"
"#
    );
    check(
        &text,
        expect![[r#"
            test.toml:15:22: UnknownPlace: transition `t` refers to unknown place `obz` (places: obs, out)
            test.toml:16:37: BadValue: `ths_s` must be a non-negative number of seconds
            test.toml:22:19: UnknownName: unknown payload field `altitude` (the place's schema has: alt_m, id, pos)
            test.toml:22:51: TypeMismatch: cannot order string and int
            test.toml:22:58: UnknownName: unknown variable `q` (this transition binds: o)
            test.toml:26:15: TypeMismatch: confidence must be a number, but this expression is a string
            test.toml:27:15: BadExpression: syntax: Syntax error: mismatched input '<EOF>' expecting {'[', '{', '(', '.', '-', '!', 'true', 'false', 'null', NUM_FLOAT, NUM_INT, NUM_UINT, STRING, BYTES, IDENTIFIER}"#]],
    );
}

#[test]
fn toml_syntax_errors_name_the_line() {
    check(
        "[net]\nname = \"x\"\n[[place]\nname = 3\n",
        expect![[r#"test.toml:3:8: Syntax: invalid table header
expected `.`, `]]`"#]],
    );
}

#[test]
fn unknown_fields_and_bad_rules_are_errors() {
    let err = parse_net("x.toml", "[net]\nname = \"x\"\ncolour = 1\n").expect_err("unknown field");
    assert_eq!(err.kind(), Some(Problem::Syntax));
    let text = format!(
        "{PLACES}\n[[transition]]\nname = \"t\"\ninputs = [{{ place = \"obs\", var = \"o\" }}]\nwindow = {{ rule = \"sometime\", ths_s = 1.0 }}\ninhibitors = [{{ place = \"out\", scope = \"window\" }}]\n"
    );
    let err = parse_net("x.toml", &text).expect_err("bad rule");
    let problems: Vec<Problem> = err.diagnostics.iter().map(|d| d.problem).collect();
    assert_eq!(
        problems,
        vec![Problem::BadValue, Problem::BadValue],
        "{err}"
    );
}

#[test]
fn unsupported_cel_is_a_compile_error_not_a_runtime_surprise() {
    let text = format!(
        "{PLACES}\n[[transition]]\nname = \"t\"\ninputs = [{{ place = \"obs\", var = \"o\" }}]\nguard = \"[1, 2].all(x, x > 0)\"\n"
    );
    let err = parse_net("x.toml", &text).expect_err("comprehension");
    assert_eq!(err.kind(), Some(Problem::BadExpression));
}

#[test]
fn the_shipped_coastal_net_is_valid() {
    let text = include_str!("../../../nets/coastal.toml");
    let spec = parse_net("nets/coastal.toml", text).expect("coastal net compiles");
    assert_eq!(spec.transitions.len(), 13);
    spec.build().expect("builds an engine net");
}

/// Mutated net files must give errors, never panics (a small deterministic fuzz).
#[test]
fn mutated_net_files_never_panic() {
    let base = include_str!("../../../nets/coastal.toml");
    let bytes = base.as_bytes();
    let mut rng = testkit::XorShift::new(0x9E37_79B9_7F4A_7C15);
    let junk = [
        b'"', b'[', b']', b'{', b'=', b'(', b')', b'.', b'\n', b'&', b'!', b'x', b'0',
    ];
    let mut errors = 0;
    for _ in 0..300 {
        let m = testkit::mutate(bytes, &junk, 4, &mut rng);
        let text = String::from_utf8_lossy(&m);
        if parse_net("fuzz.toml", &text).is_err() {
            errors += 1;
        }
    }
    assert!(errors > 100, "most mutations are caught ({errors}/300)");
}

fn one_transition(guard: &str, payload_expr: &str) -> String {
    format!(
        r#"{PLACES}
[[transition]]
name = "t"
inputs = [{{ place = "obs", var = "o" }}]
guard = '''{guard}'''
[[transition.output]]
place = "out"
label = "Out"
confidence = 0.5
ttl_s = 10
payload = {{ v = '''{payload_expr}''' }}
"#
    )
}

/// An observation for the `obs` place: `alt_m`, id `trk-1`, at (`e_m`, `n_m`, 0).
fn obs(alt_m: f64, e_m: f64, n_m: f64) -> TokenDraft {
    TokenDraft {
        head: TokenHead::new("Obs", vec![Topic::new("obs")], "s"),
        confidence: 0.8,
        t: Time::ZERO,
        ttl: Span::from_secs_f64(10.0).expect("finite"),
        payload: Payload::new(vec![
            (Arc::from("alt_m"), Value::Float(alt_m)),
            (Arc::from("id"), Value::str("trk-1")),
            (
                Arc::from("pos"),
                Value::Pos(tbcspn::Position { e_m, n_m, u_m: 0.0 }),
            ),
        ]),
    }
}

/// Runs one observation through a one-transition net; returns the produced `v`, or the
/// reason it did not fire.
fn eval(guard: &str, payload_expr: &str, alt_m: f64) -> String {
    let spec =
        parse_net("e.toml", &one_transition(guard, payload_expr)).unwrap_or_else(|e| panic!("{e}"));
    let mut engine = Engine::new(spec.build().expect("builds"), Config::default());
    let _ = engine.inject(Time::ZERO, obs(alt_m, 300.0, 400.0));
    if let Some(t) = engine.tokens_in("out").first() {
        return t
            .payload()
            .get("v")
            .map(|v| v.to_string())
            .unwrap_or_default();
    }
    engine
        .take_events()
        .iter()
        .find_map(|e| match &e.body {
            EventBody::NotFired { reason, .. } => {
                Some(serde_json::to_string(reason).unwrap_or_default())
            }
            _ => None,
        })
        .unwrap_or_default()
}

#[test]
fn expressions_evaluate_as_documented() {
    let cases = [
        ("true", "o.payload.alt_m * 2", "200"),
        (
            "true",
            "o.payload.alt_m / 3.0 > 33.0 ? \"high\" : \"low\"",
            "\"high\"",
        ),
        ("o.payload.alt_m >= 100", "1 + 2 * 3", "7"),
        ("true", "distance(o.payload.pos, pos(0.0, 0.0, 0.0))", "500"),
        ("true", "int(bearing_deg(o.payload.pos))", "36"),
        ("true", "angle_diff(350.0, 10.0)", "20"),
        (
            "true",
            "int(bearing_from(pos(100.0, 100.0, 0.0), pos(100.0, 0.0, 50.0)))",
            "180",
        ),
        ("true", "noisy_or(0.5, 0.5)", "0.75"),
        (
            "true",
            "o.payload.id.startsWith(\"trk\") && o.payload.id in [\"trk-1\", \"trk-2\"]",
            "true",
        ),
        (
            "true",
            "\"M-\" + o.payload.id + \"-\" + string(o.id)",
            "\"M-trk-1-1\"",
        ),
        ("true", "size(o.payload.id)", "5"),
        (
            "true",
            "has(o.payload.alt_m) && !has(o.payload.nope)",
            "true",
        ),
        (
            "true",
            "{\"a\": 1, \"b\": [o.label, o.source]}",
            "{a: 1, b: [\"Obs\", \"s\"]}",
        ),
        ("true", "min(o.confidence, 0.3) + max(1, 2)", "2.3"),
        ("true", "o.payload.pos.e_m - o.payload.pos.n_m", "-100"),
        (
            "o.payload.alt_m > 500.0",
            "1",
            r#"{"why":"guard_false","tokens":[1]}"#,
        ),
        // (An expression that reads no token and fails is refused when the net loads:
        // `a_net_whose_own_numbers_or_names_no_token_could_carry_is_refused`.)
        (
            "true",
            "9223372036854775807 + (o.payload.id == \"trk-1\" ? 1 : 0)",
            r#"{"why":"eval_failed","tokens":[1],"error":{"kind":"overflow","detail":"integer overflow"}}"#,
        ),
        (
            "true",
            "1 / (o.payload.id == \"trk-1\" ? 0 : 1)",
            r#"{"why":"eval_failed","tokens":[1],"error":{"kind":"division_by_zero","detail":"integer division by zero"}}"#,
        ),
        (
            "true",
            "o.payload.alt_m / 0.0",
            r#"{"why":"eval_failed","tokens":[1],"error":{"kind":"not_finite","detail":"result is not a finite number"}}"#,
        ),
        // Chains of && and || (evaluated as one loop) and comparisons of fields with
        // constants (read in place), either way round: left to right, stopping at the
        // first term that decides, errors where they are reached.
        (
            "o.payload.alt_m >= 50 && o.payload.alt_m <= 150 && o.confidence >= 0.5 && 20.0 < o.payload.alt_m",
            "1",
            "1",
        ),
        (
            "o.payload.alt_m >= 50 && o.payload.alt_m <= 150 && o.confidence >= 0.9",
            "1",
            r#"{"why":"guard_false","tokens":[1]}"#,
        ),
        (
            "o.payload.alt_m > 500.0 || o.confidence > 0.9 || 150 > o.payload.alt_m",
            "1",
            "1",
        ),
        (
            "o.payload.alt_m < 0.0 && o.payload.alt_m / 0.0 > 1.0",
            "1",
            r#"{"why":"guard_false","tokens":[1]}"#,
        ),
        (
            "o.payload.alt_m > 0.0 && o.payload.alt_m / 0.0 > 1.0 && false",
            "1",
            r#"{"why":"eval_failed","tokens":[1],"error":{"kind":"not_finite","detail":"result is not a finite number"}}"#,
        ),
        (
            "(o.payload.alt_m < 0.0 || o.confidence < 0.5) || (o.payload.alt_m > 99.0 && o.payload.alt_m < 101.0)",
            "1",
            "1",
        ),
        ("o.payload.id == \"trk-1\" && \"trk-1\" == o.payload.id", "1", "1"),
        (
            "o.payload.id != \"trk-1\"",
            "1",
            r#"{"why":"guard_false","tokens":[1]}"#,
        ),
        ("o.payload.id == o.payload.id && o.source != \"x\"", "1", "1"),
        (
            "!(o.payload.alt_m > 99.0 && o.payload.alt_m < 101.0) || o.confidence == 0.0",
            "1",
            r#"{"why":"guard_false","tokens":[1]}"#,
        ),
    ];
    for (guard, expr, want) in cases {
        assert_eq!(
            eval(guard, expr, 100.0),
            want,
            "guard {guard:?}, v = {expr:?}"
        );
    }
}

const KEYED: &str = r#"
[net]
name = "keyed"

[[place]]
name = "track"
topics = ["track"]
schema = { id = "string" }

[[place]]
name = "civilian"
topics = ["civilian"]
schema = { id = "string" }

[[place]]
name = "candidate"

[[transition]]
name = "t"
inputs = [{ place = "track", var = "u" }]
window = { rule = "expiry", ths_s = 5.0 }
inhibitors = [{ place = "civilian", scope = "window", var = "c", when = "c.payload.id == u.payload.id" }]
[[transition.output]]
place = "candidate"
label = "Candidate"
confidence = 1.0
ttl_s = 10
payload = { id = "u.payload.id" }
"#;

fn keyed(topic: &str, t: f64, id: &str) -> TokenDraft {
    TokenDraft {
        head: TokenHead::new("X", vec![Topic::new(topic)], "test"),
        confidence: 1.0,
        t: Time::from_secs_f64(t).expect("finite"),
        ttl: Span::from_secs_f64(30.0).expect("finite"),
        payload: Payload::new(vec![(Arc::from("id"), Value::str(id))]),
    }
}

#[test]
fn a_conditional_inhibitor_blocks_only_the_tokens_it_matches() {
    let spec = parse_net("keyed.toml", KEYED).expect("valid");
    let mut e = Engine::new(spec.build().expect("builds"), Config::default());
    e.publish(Time::ZERO, keyed("civilian", 0.0, "b"))
        .expect("ok");
    e.publish(Time::ZERO, keyed("track", 0.0, "a")).expect("ok");
    e.publish(Time::ZERO, keyed("track", 0.0, "b")).expect("ok");
    e.advance(Time::ZERO).expect("ok");
    let made: Vec<String> = e
        .tokens_in("candidate")
        .iter()
        .map(|t| format!("{:?}", t.payload().get("id")))
        .collect();
    assert_eq!(made, vec![format!("{:?}", Some(&Value::str("a")))]);
    let events = e.take_events();
    let inhibited = events.iter().any(|ev| {
        matches!(
            &ev.body,
            EventBody::NotFired {
                reason: tbcspn::Blocked::Inhibited { .. },
                ..
            }
        )
    });
    assert!(inhibited, "the blocked track is recorded as inhibited");
    // The track's own variable is not visible to the guard side: `c` only exists in `when`.
    let bad = KEYED.replace(
        "[[transition.output]]",
        "guard = \"c.payload.id == \\\"x\\\"\"\n[[transition.output]]",
    );
    let err = parse_net("keyed.toml", &bad).expect_err("c is not bound in the guard");
    assert!(err.to_string().contains('c'), "{err}");
    let half = KEYED.replace(", var = \"c\"", "");
    let err = parse_net("keyed.toml", &half).expect_err("when without var");
    assert!(err.to_string().contains("needs a `var`"), "{err}");
}

#[test]
fn a_mission_that_consumes_no_bound_decision_is_refused_before_it_can_run() {
    let coastal = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../nets/coastal.toml"),
    )
    .expect("coastal");
    let arc = r#"inputs = [{ place = "confirmed_threat", var = "th" }, { place = "authorisation", var = "a" }]"#;
    let guard = r#"guard = "a.payload.decision == \"approve\" && a.payload.mission_type == \"intercept\" && a.payload.subject == th.id""#;
    assert!(coastal.contains(arc) && coastal.contains(guard));
    // No decision arc (and so no guard on one): an edited net that releases missions alone.
    let no_arc = coastal
        .replace(
            arc,
            r#"inputs = [{ place = "confirmed_threat", var = "th" }]"#,
        )
        .replace(guard, "");
    let err = netspec::parse_net("edited.toml", &no_arc).expect_err("refused");
    assert!(
        err.to_string()
            .contains("consumes no decision from an authority place (authorisation)"),
        "{err}"
    );
    // The decision only read (one approval for every threat), or consumed but not bound to
    // its subject (one approval moved to any threat).
    let read_only = coastal.replace(
        arc,
        r#"inputs = [{ place = "confirmed_threat", var = "th" }]
reads = [{ place = "authorisation", var = "a" }]"#,
    );
    let err = netspec::parse_net("edited.toml", &read_only).expect_err("refused");
    assert!(err.to_string().contains("consumes no decision"), "{err}");
    let unbound = coastal.replace(" && a.payload.subject == th.id\"", "\"");
    assert_ne!(unbound, coastal);
    let err = netspec::parse_net("edited.toml", &unbound).expect_err("refused");
    assert!(
        err.to_string()
            .contains("does not bind the decision `a` to its subject"),
        "{err}"
    );
    // Nor may it take an approval of any kind: an approval to resolve a conflict is no
    // approval to intercept.
    let any_kind = coastal.replace(
        r#"a.payload.decision == \"approve\" && a.payload.mission_type == \"intercept\" && "#,
        r#"a.payload.decision == \"approve\" && "#,
    );
    assert!(
        any_kind != coastal,
        "t6's guard is where the test expects it"
    );
    let err = netspec::parse_net("edited.toml", &any_kind).expect_err("refused");
    assert!(
        err.to_string()
            .contains("does not say what kind of decision `a` must be"),
        "{err}"
    );
}

/// The roles a deployment across nodes reads (issue 16): what the authority places decide on
/// (with the topics it is produced on), the tasks and the fleet their outputs name.
#[test]
fn the_coastal_net_declares_its_subjects_tasks_and_fleet() {
    let text = include_str!("../../../nets/coastal.toml");
    let spec = netspec::parse_net("nets/coastal.toml", text).expect("valid");
    let r = &spec.roles;
    assert_eq!(
        r.authority[0].subject_labels,
        vec![
            (
                "HeldConflict".to_string(),
                vec!["coord/conflict".to_string()]
            ),
            (
                "ConfirmedThreat".to_string(),
                vec!["coord/threat".to_string()]
            )
        ]
    );
    assert!(r.is_subject_label("ConfirmedThreat") && !r.is_subject_label("CandidateTarget"));
    // What each subject is decided under, read from the guards that bind decisions to it.
    assert_eq!(
        r.authority[0].mission_types_for("confirmed_threat"),
        ["intercept"]
    );
    assert_eq!(
        r.authority[0].mission_types_for("held_conflict"),
        ["conflict_resolution"]
    );
    assert_eq!(r.fleet, vec!["uav-1", "uav-2", "ugv-1"]);
    assert_eq!(
        r.task("UGVTask").map(|k| k.mission.as_str()),
        Some("mission_id")
    );
    assert_eq!(spec.source(), text);
    // A task output that does not name its vehicle cannot be routed: an error, located.
    let broken = text.replacen("vehicle = \"\\\"uav-2\\\"\", ", "", 1);
    assert_ne!(broken, text, "the mutation applies");
    let err = netspec::parse_net("nets/coastal.toml", &broken).expect_err("refused");
    assert!(
        err.to_string()
            .contains("without its vehicle field `vehicle`"),
        "{err}"
    );
}

/// Outsider finding (issue 16): a transition that produced a decision straight into an
/// authority place minted its own authorisation (the gate checks only outside tokens), and
/// the loader loaded it. Now refused, with the output's location.
#[test]
fn a_net_that_mints_its_own_decision_is_refused() {
    let text = include_str!("../../../nets/wildfire.toml");
    let forge = text.to_string()
        + r#"
[[transition]]
name = "w0_forge"
inputs = [{ place = "fire_front", var = "f0" }]
[[transition.output]]
place = "orders"
label = "DispatchOrder"
confidence = "1.0"
ttl_s = 300.0
payload = { decision = "\"approve\"", mission_type = "\"suppress\"", subject = "f0.id" }
"#;
    let err = netspec::parse_net("forge.toml", &forge).expect_err("refused");
    assert!(
        err.to_string()
            .contains("`w0_forge` produces into the authority place `orders`"),
        "{err}"
    );
}

/// Outsider findings (issue 16, second round): the mission rule guarded a label, not the
/// path to the vehicles. A net that drops its `[[mission]]`, slips another label into the
/// mission place, or makes tasks straight from a threat is refused: whatever produces a
/// mission, task or command must descend from a decision bound to its subject.
#[test]
fn whatever_reaches_the_vehicles_descends_from_an_approval() {
    let text = include_str!("../../../nets/coastal.toml");
    let refused = |name: &str, net: &str, needle: &str| {
        let err = netspec::parse_net(name, net).expect_err(name);
        assert!(err.to_string().contains(needle), "{name}: {err}");
    };
    // No [[mission]], and t6 without its decision.
    let no_mission = text
        .replace("[[mission]]\nlabel = \"InterceptMission\"\nid_field = \"mission_id\"\n", "")
        .replace(
            "inputs = [{ place = \"confirmed_threat\", var = \"th\" }, { place = \"authorisation\", var = \"a\" }]\nguard = \"a.payload.decision == \\\"approve\\\" && a.payload.mission_type == \\\"intercept\\\" && a.payload.subject == th.id\"",
            "inputs = [{ place = \"confirmed_threat\", var = \"th\" }]",
        );
    assert!(!no_mission.contains("[[mission]]") && !no_mission.contains("var = \"a\" }]"));
    refused(
        "no-mission.toml",
        &no_mission,
        "`t7_dispatch` produces `UAVTask`",
    );
    let extra = |t: &str| format!("{text}\n{t}");
    // Another label into the mission place, from the threat alone.
    refused(
        "shadow.toml",
        &extra(
            "[[transition]]\nname = \"t6x\"\ninputs = [{ place = \"confirmed_threat\", var = \"th\" }]\n[[transition.output]]\nplace = \"intercept_mission\"\nlabel = \"PreMission\"\nconfidence = \"th.confidence\"\nttl_s = 600.0\npayload = { mission_id = \"\\\"X\\\"\", pos = \"th.payload.pos\" }\n",
        ),
        "`t7_dispatch` produces `UAVTask`",
    );
    // A task straight from the threat.
    refused(
        "direct.toml",
        &extra(
            "[[transition]]\nname = \"t5x\"\nreads = [{ place = \"confirmed_threat\", var = \"th\" }]\n[[transition.output]]\nplace = \"uav_task\"\nlabel = \"UAVTask\"\nconfidence = \"th.confidence\"\nttl_s = 600.0\npayload = { mission_id = \"\\\"X\\\"\", vehicle = \"\\\"uav-1\\\"\", role = \"\\\"intercept\\\"\", target_pos = \"th.payload.pos\" }\n",
        ),
        "`t5x` produces `UAVTask`",
    );
    // Third round: a token taken from an approved place and put back for ever (a cycle)
    // turned one approval into commands for every later radar track.
    refused(
        "keeper.toml",
        &extra(
            "[[place]]\nname = \"keeper\"\n\n[[transition]]\nname = \"tk_seed\"\ninputs = [{ place = \"uav_task\", var = \"m\" }]\n[[transition.output]]\nplace = \"keeper\"\nlabel = \"Keeper\"\nconfidence = \"1.0\"\nttl_s = 100000.0\n\n[[transition]]\nname = \"tk_fire\"\ninputs = [{ place = \"keeper\", var = \"k\" }, { place = \"radar_obs\", var = \"r\" }]\n[[transition.output]]\nplace = \"keeper\"\nlabel = \"Keeper\"\nconfidence = \"1.0\"\nttl_s = 100000.0\n[[transition.output]]\nplace = \"uav_command\"\nlabel = \"UAVCommand\"\nconfidence = \"1.0\"\nttl_s = 120.0\npayload = { vehicle = \"\\\"uav-1\\\"\", command = \"\\\"GUIDED_INTERCEPT\\\"\", waypoint = \"r.payload.pos\" }\n",
        ),
        "`tk_fire` produces `UAVCommand`",
    );
}

/// Issue 18: a guard of ~3,000 chained `+` overflowed the stack of `gswarm net check`, and
/// a `||` chain of 200,000 terms took 2 GB. Both are located errors now; the test thread's
/// small stack (2 MiB) shows nothing recurses without bound.
#[test]
fn deep_or_huge_expressions_are_located_errors_not_crashes() {
    let net = |guard: &str| {
        format!(
            "{PLACES}\n[[transition]]\nname = \"t\"\ninputs = [{{ place = \"obs\", var = \"o\" }}]\nguard = \"{guard}\"\n[[transition.output]]\nplace = \"out\"\nlabel = \"Low\"\nconfidence = 1.0\nttl_s = 10\n"
        )
    };
    let chained = format!("o.payload.alt_m{} > 0.0", " + 1.0".repeat(3_000));
    let deep = format!("o.payload.alt_m{} > 0.0", "+1".repeat(2_000));
    let nested = format!(
        "{}o.payload.alt_m > 0.0{}",
        "(".repeat(5_000),
        ")".repeat(5_000)
    );
    let wide = vec!["o.payload.alt_m > 0.0"; 200_000].join(" || ");
    for (case, guard, says) in [
        ("3,000 chained +", chained, "at most 16384"),
        ("2,000 chained +", deep, "more than 512 operators"),
        ("5,000 parentheses", nested, "nested more than 64 deep"),
        ("200,000 terms", wide, "at most 16384"),
    ] {
        let err = parse_net("deep.toml", &net(&guard)).expect_err(case);
        assert_eq!(err.kind(), Some(Problem::BadExpression), "{case}");
        let text = err.to_string();
        assert!(
            text.contains(says) && text.contains("deep.toml:"),
            "{case}: {text}"
        );
    }
    // Within the bounds still compiles and runs; a deep tree of few operators is refused by
    // the compiler's own depth bound.
    let fine = format!("o.payload.alt_m{} > 0.0", "+1".repeat(120));
    assert_eq!(eval(&fine, "1", 5.0), "1");
    let strings = format!("o.payload.id != \"{}\"", "+(".repeat(2_000));
    assert_eq!(
        eval(&strings, "1", 5.0),
        "1",
        "operators inside a string are text"
    );
    let deep = format!("o.payload.alt_m{} > 0.0", "+1".repeat(300));
    let err = parse_net("deep.toml", &net(&deep)).expect_err("deep");
    assert!(
        err.to_string().contains("nested more than 128 deep"),
        "{err}"
    );
}

/// Issue 18: a self-doubling string output passed `net check` and then exhausted memory.
/// A value past the bounds fails its firing, which the engine records as `eval_failed`, and
/// the run goes on.
#[test]
fn a_self_doubling_output_fails_its_firing_instead_of_filling_memory() {
    let text = format!(
        r#"{PLACES}
[[transition]]
name = "double"
inputs = [{{ place = "obs", var = "o" }}]
[[transition.output]]
place = "obs"
label = "Obs"
confidence = 0.5
ttl_s = 10
payload = {{ alt_m = "o.payload.alt_m", id = "o.payload.id + o.payload.id", pos = "o.payload.pos" }}
"#
    );
    let spec = parse_net("double.toml", &text).expect("compiles");
    let mut engine = Engine::new(spec.build().expect("builds"), Config::default());
    let _ = engine.inject(Time::ZERO, obs(1.0, 0.0, 0.0));
    let events = engine.take_events();
    let failed = events
        .iter()
        .filter_map(|e| match &e.body {
            EventBody::NotFired { reason, .. } => serde_json::to_string(reason).ok(),
            _ => None,
        })
        .find(|r| r.contains("eval_failed"))
        .expect("an eval_failed firing");
    assert!(failed.contains("at most 65536"), "{failed}");
    let longest = engine
        .tokens_in("obs")
        .iter()
        .filter_map(|t| t.payload().get("id").map(|v| v.to_string().len()))
        .max()
        .unwrap_or(0);
    assert!(longest <= 65_536 + 2, "{longest}");
}

/// Found by the net-file fuzzer (issue 18): an expression error just after a multi-byte
/// character (`r.conf�idence`) was reported at a byte offset inside that character, and
/// locating it in the file panicked. It is a located error.
#[test]
fn an_error_after_a_multibyte_character_is_located_not_a_panic() {
    let text = include_str!("../../../nets/coastal.toml").replacen(
        "confidence = \"r.confidence * 0.9\"",
        "confidence = \"r.conf\u{fffd}idence * 0.9\"",
        1,
    );
    assert!(text.contains('\u{fffd}'));
    let err = parse_net("mb.toml", &text).expect_err("an unknown field");
    assert!(err.to_string().contains("mb.toml:"), "{err}");
}

/// What an outsider's changes tried (issue 26), each refused where the net is compiled: a held
/// conflict taken with no decision, a resolution whose guard names no decision, a token of
/// another label slipped into a place, and a mission naming someone else as its authoriser.
#[test]
fn what_awaits_a_decision_is_taken_only_by_one_and_a_place_holds_one_label() {
    let coastal = include_str!("../../../nets/coastal.toml");
    let refused = |text: &str, says: &str| {
        assert!(
            text != coastal,
            "the edit is where the test expects it ({says})"
        );
        let err = netspec::parse_net("edited.toml", text).expect_err(says);
        assert!(err.to_string().contains(says), "{says}:\n{err}");
    };
    let t3s_inputs = r#"inputs = [{ place = "held_conflict", var = "k" }, { place = "authorisation", var = "r" }]
guard = "r.payload.decision == \"approve\" && r.payload.mission_type == \"conflict_resolution\" && r.payload.subject == k.id""#;
    // Resolving itself: t3s takes the conflict alone.
    refused(
        &coastal.replacen(
            t3s_inputs,
            r#"inputs = [{ place = "held_conflict", var = "k" }]"#,
            1,
        ),
        "takes `k` from the subject place `held_conflict` without a decision",
    );
    // Any decision resolves: the guard no longer says which.
    refused(
        &coastal.replacen(
            t3s_inputs,
            r#"inputs = [{ place = "held_conflict", var = "k" }, { place = "authorisation", var = "r" }]
guard = "r.payload.mission_type == \"conflict_resolution\" && r.payload.subject == k.id""#,
            1,
        ),
        "does not say which decision `r` must be",
    );
    // Another label into candidate_target.
    refused(
        &coastal.replacen(
            "place = \"candidate_target\"\nlabel = \"CandidateTarget\"\ntopics = [\"coord/candidate\"]\nconfidence = \"k.confidence\"",
            "place = \"candidate_target\"\nlabel = \"ResolvedTarget\"\ntopics = [\"coord/candidate\"]\nconfidence = \"k.confidence\"",
            1,
        ),
        "which holds `CandidateTarget`: a place holds tokens of one label",
    );
    // A denial that forms a CandidateTarget (a second t3d, taking a "deny" with a chosen
    // reason into candidate_target).
    let t3d = "[[transition]]\nname = \"t3d_resolved_civilian\"";
    let at = coastal.find(t3d).expect("t3d");
    let override_ = "[[transition]]\nname = \"t3z_deny_override\"\ninputs = [{ place = \"held_conflict\", var = \"k\" }, { place = \"authorisation\", var = \"r\" }]\nguard = \"r.payload.decision == \\\"deny\\\" && r.payload.mission_type == \\\"conflict_resolution\\\" && r.payload.subject == k.id && r.payload.reason == \\\"override\\\"\"\n[[transition.output]]\nplace = \"candidate_target\"\nlabel = \"CandidateTarget\"\nconfidence = \"k.confidence\"\nttl_s = 20.0\npayload = { target = \"k.payload.target\", pos = \"k.payload.pos\" }\n\n";
    refused(
        &format!("{}{override_}{}", &coastal[..at], &coastal[at..]),
        "a denial yields nothing suspect, hostile",
    );
    // A decision read, not taken: a denial left in its place would lift every later
    // conflict.
    refused(
        &coastal.replacen(
            "reads = [{ place = \"civilian_traffic\", var = \"c\" }]",
            "reads = [{ place = \"civilian_traffic\", var = \"c\" }, { place = \"authorisation\", var = \"d\" }]",
            1,
        ),
        "a decision is taken by the one transition it decides, never read",
    );
    // A mission that names lt.rossi whoever signed.
    refused(
        &coastal.replacen(
            "authorised_by = \"a.source\"",
            "authorised_by = \"\\\"operator/lt.rossi\\\"\"",
            1,
        ),
        "`authorised_by` must be the signer of the decision",
    );
}

/// An outside review's net edits that `gswarm net check` passed: a token lifetime that is no
/// length of time (every firing then failed at run time), a confidence outside [0, 1], and
/// names that cannot be printed safely (a firing's output is not read again for unprintable
/// text: the net's own text is checked once, here).
#[test]
fn a_net_whose_own_numbers_or_names_no_token_could_carry_is_refused() {
    let coastal = include_str!("../../../nets/coastal.toml");
    let refused = |from: &str, to: &str, says: &str| {
        let text = coastal.replacen(from, to, 1);
        assert!(text != coastal, "{from} is in the net");
        let err = netspec::parse_net("edited.toml", &text).expect_err(says);
        assert!(err.to_string().contains(says), "{to}: {err}");
        assert!(
            !err.to_string().contains('\u{202E}') && !err.to_string().contains('\0'),
            "the error prints the name escaped: {err}"
        );
    };
    for ttl in ["nan", "inf", "-inf", "-0.0", "0.0", "1e300", "-5.0"] {
        refused(
            "ttl_s = 30.0",
            &format!("ttl_s = {ttl}"),
            "is not a length of time",
        );
    }
    refused(
        "confidence = \"r.confidence * 0.9\"",
        "confidence = 1.5",
        "outside [0, 1]",
    );
    refused("name = \"coastal\"", "name = \"\"", "the net's name");
    refused(
        "name = \"coastal\"",
        "name = \"coa\\u0000stal\"",
        "the net's name",
    );
    refused(
        "name = \"radar_obs\"",
        "name = \"radar\\u202Eobs\"",
        "place name",
    );
    refused(
        "label = \"CandidateTarget\"",
        "label = \"Candidate\\u200BTarget\"",
        "control or invisible",
    );
    // A topic, a schema field or a declared label no token can carry (a second review).
    for (from, to, says) in [
        (
            "topics = [\"sensor/radar\"]",
            "topics = [\"sensor/\\u200Bradar\"]",
            "topic",
        ),
        (
            "schema = { track_id = \"id\"",
            "schema = { \"track\\u0007id\" = \"id\"",
            "schema field",
        ),
        (
            "label = \"Authorisation\"",
            "label = \"Author\\u202Eisation\"",
            "authority label",
        ),
    ] {
        refused(from, to, says);
    }
    // A place's ceiling on what lives there from outside must be a length of time.
    for bad in ["0.0", "-1.0", "nan", "inf"] {
        refused(
            "ttl_max_s = 600.0",
            &format!("ttl_max_s = {bad}"),
            "is not a length of time",
        );
    }
    // A constant written as an expression is a constant too (a second outside review):
    // these failed on every firing, or made tokens the engine refuses from outside.
    for (to, says) in [
        ("ttl_s = \"0.0 / 0.0\"", "fails on every firing"),
        ("ttl_s = \"-5.0\"", "is not a length of time"),
        (
            "ttl_s = \"1.0 > 2.0 ? 3.0 : -1.0\"",
            "is not a length of time",
        ),
    ] {
        refused("ttl_s = 30.0", to, says);
    }
    for conf in ["-0.0", "\"1.0 + 1.0\"", "\"-0.0\""] {
        refused(
            "confidence = \"r.confidence * 0.9\"",
            &format!("confidence = {conf}"),
            "outside [0, 1]",
        );
    }
    refused(
        "role = \"\\\"intercept\\\"\"",
        "role = \"\\\"inter\\u202Ecept\\\"\"",
        "control or invisible",
    );
    refused(
        "role = \"\\\"intercept\\\"\"",
        "role = \"1 / 0\"",
        "fails on every firing",
    );
    // A second outside review's: text the engine would check from outside reached the
    // record, `explain` and TAK through a literal inside an expression that reads a token;
    // constants of no number kind, `when` constants that fail, empty topics and sources, and
    // an unsigned literal past i64 (made i64::MAX) all passed.
    for (from, to, says) in [
        (
            "mission_id = \"\\\"M-\\\" + th.payload.target",
            "mission_id = \"\\\"M-\\u202e\\\" + th.payload.target",
            "control or invisible",
        ),
        (
            "mission_id = \"\\\"M-\\\" + th.payload.target",
            "mission_id = \"\\\"M-\\\\x1b[2J\\\" + th.payload.target",
            "control or invisible",
        ),
        (
            "target_pos = \"m.payload.pos\" }",
            "target_pos = \"m.payload.pos\", extra = \"{'\\u202e': m.confidence}\" }",
            "map key",
        ),
        (
            "confidence = \"m.confidence\"",
            "confidence = '[\"x\"][0]'",
            "not a number",
        ),
        (
            "confidence = \"m.confidence\"",
            "confidence = \"m.confidence\"\nwhen = '1 / 0 == 1'",
            "fails on every firing",
        ),
        (
            "confidence = \"m.confidence\"",
            "confidence = \"m.confidence\"\nsource = \"\"",
            "empty topic or source",
        ),
        (
            "target_pos = \"m.payload.pos\" }",
            "target_pos = \"m.payload.pos\", n = \"18446744073709551615u\" }",
            "beyond the largest integer",
        ),
    ] {
        refused(from, to, says);
    }
    // A third review's Trojan Source: bidi controls in a comment hid a change from its
    // reviewer; a doc holding a control character reached operators as it was.
    refused(
        "[[place]]\nname = \"radar_obs\"",
        "# unchanged \u{202E}\u{2066}\n[[place]]\nname = \"radar_obs\"",
        "U+202E",
    );
    refused(
        "doc = \"ObsToken from the coastal radar",
        "doc = \"Obs\\u001BToken from the coastal radar",
        "a doc",
    );
    // An output whose `when` reads no token and is false never produces: refused, so that
    // no tool takes its label for one the net forms.
    refused(
        "label = \"UAVTask\"\nconfidence = \"m.confidence\"",
        "label = \"UAVTask\"\nwhen = \"1 > 2\"\nconfidence = \"m.confidence\"",
        "always false",
    );
    // A misspelt mission declaration: the real missions were then no mission, and formed
    // from no decision unchecked (a second outside review).
    refused(
        "[[mission]]\nlabel = \"InterceptMission\"",
        "[[mission]]\nlabel = \"InterceptMision\"",
        "no transition produces a `InterceptMision` token",
    );
    // The shipped net passes, as before.
    netspec::parse_net("coastal.toml", coastal).expect("valid");
}

/// `gswarm net dot` wrote a guard's string literal as it was, so a control or bidi character
/// in it reached the terminal or the renderer (a second outside review). Such a literal is
/// now refused where the net loads, in a guard as in an output (no token may carry one, so
/// no guard can need one); the drawing escapes any that would reach it all the same.
#[test]
fn a_drawing_of_the_net_shows_no_control_or_invisible_character_raw() {
    let coastal = include_str!("../../../nets/coastal.toml");
    let text = coastal.replacen(
        "f.payload.signature != \\\"none\\\"",
        "f.payload.signature != \\\"no\\u202Ene\\u001B[2J\\\"",
        1,
    );
    assert!(text != coastal);
    let err = netspec::parse_net("edited.toml", &text).expect_err("refused");
    assert!(
        err.to_string().contains("control or invisible character"),
        "{err}"
    );
    assert!(
        !err.to_string().contains('\u{202E}'),
        "the error escapes it: {err}"
    );
    let spec = netspec::parse_net("coastal.toml", coastal).expect("valid");
    let dot = netspec::to_dot(&spec);
    assert!(!dot.chars().any(|c| c != '\n' && tbcspn::is_unprintable(c)));
}

/// A track's furthest token was read by the order places are written in: a net that wrote
/// its radar place last showed every threat as a pending report (an outside review). The
/// rank is the net's flow, whatever the file's order; at one depth the graver reading
/// (a candidate, suspect, over a held conflict) ranks higher.
#[test]
fn places_rank_along_the_nets_flow_not_the_files_order() {
    let coastal = include_str!("../../../nets/coastal.toml");
    let ranks = |text: &str| -> Vec<(usize, String)> {
        let spec = netspec::parse_net("n.toml", text).expect("valid");
        let mut v: Vec<(usize, String)> = spec
            .flow_ranks()
            .into_iter()
            .zip(spec.places.iter().map(|p| p.name.clone()))
            .collect();
        v.sort();
        v
    };
    let check = |order: &[(usize, String)]| {
        let at = |name: &str| order.iter().position(|(_, n)| n == name).expect(name);
        for pair in [
            ["radar_obs", "possible_uav"],
            ["possible_uav", "candidate_target"],
            ["held_conflict", "candidate_target"],
            ["candidate_target", "confirmed_threat"],
            ["confirmed_threat", "intercept_mission"],
            ["intercept_mission", "uav_task"],
        ] {
            assert!(at(pair[0]) < at(pair[1]), "{pair:?} in {order:?}");
        }
    };
    let order = ranks(coastal);
    check(&order);
    // The radar place's block moved to the end of the file: it is still where reports
    // enter, and everything the net forms still ranks as before (only places fed from
    // outside, all at depth 0, keep the file's order among themselves).
    let reordered = testkit::place_moved_last(coastal, "radar_obs").expect("radar place");
    let again = ranks(&reordered);
    check(&again);
    let formed = |v: &[(usize, String)]| v[4..].iter().map(|(_, n)| n.clone()).collect::<Vec<_>>();
    assert_eq!(formed(&again), formed(&order));
}

/// A third outside review: a command node's net feeds its threat and conflict places from
/// the sectors by topic as well, and with every topic-fed place ranked first, a released
/// mission's target showed on TAK as the civilian it was denied as before. And an undeclared
/// place downstream of the threat (a log of it) read unknown and outranked it. Depth comes
/// from the transitions alone, and an undeclared place reads at least what it is formed from.
#[test]
fn a_command_nodes_threat_outranks_what_it_was_formed_past_and_its_logs_read_hostile() {
    let coastal = include_str!("../../../nets/coastal.toml");
    let command = coastal
        .replacen(
            "name = \"confirmed_threat\"\n",
            "name = \"confirmed_threat\"\ntopics = [\"coord/threat\"]\n",
            1,
        )
        .replacen(
            "name = \"held_conflict\"\n",
            "name = \"held_conflict\"\ntopics = [\"coord/conflict\"]\n",
            1,
        );
    let logged = format!(
        "{command}\n[[place]]\nname = \"threat_log\"\nschema = {{ target = \"string\", pos = \"position\" }}\n\n[[transition]]\nname = \"log\"\nreads = [{{ place = \"confirmed_threat\", var = \"th\" }}]\ninhibitors = [{{ place = \"threat_log\" }}]\n[[transition.output]]\nplace = \"threat_log\"\nlabel = \"ThreatLogged\"\nconfidence = 1.0\nttl_s = 60.0\npayload = {{ target = \"th.payload.target\", pos = \"th.payload.pos\" }}\n"
    );
    let spec = netspec::parse_net("command.toml", &logged).unwrap_or_else(|e| panic!("{e}"));
    let (ranks, aff) = (spec.flow_ranks(), spec.affiliations());
    let at = |name: &str| spec.places.iter().position(|p| p.name == name).expect(name);
    for lower in ["held_conflict", "candidate_target", "confirmed_civilian"] {
        assert!(
            ranks[at(lower)] < ranks[at("confirmed_threat")],
            "{lower} ranks below the threat"
        );
    }
    assert_eq!(aff[at("threat_log")], netspec::Affiliation::Hostile);
    assert_eq!(aff[at("possible_uav")], netspec::Affiliation::Unknown);
    assert_eq!(aff[at("radar_obs")], netspec::Affiliation::Pending);
}
