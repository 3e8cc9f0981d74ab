//! The shipped coastal net against the shipped input space, and nets broken on purpose
//! against it: each is caught, and its counterexample replays on the engine to the same
//! violation.

use std::path::PathBuf;
use verify::{Reduction, Space};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).expect("file")
}

fn space() -> Space {
    verify::parse_space("verify/coastal.toml", &read("verify/coastal.toml")).expect("space")
}

fn net(rel: &str) -> netspec::NetSpec {
    netspec::parse_net(rel, &read(rel)).expect("net")
}

#[test]
fn the_shipped_coastal_net_keeps_every_built_in_property() {
    let space = space();
    let out = verify::verify(
        &net("nets/coastal.toml"),
        &space,
        &space.properties,
        Reduction::ALL,
        5_000_000,
    )
    .expect("explores");
    assert!(!out.stats.truncated, "{:?}", out.stats);
    assert!(out.violations.is_empty(), "{:#?}", out.violations);
    assert!(out.stats.states > 10_000, "{:?}", out.stats);
    // Both endings are reachable: a mission (and its tasks and commands), and none.
    assert!(out
        .finals
        .iter()
        .any(|f| f.iter().any(|l| l == "InterceptMission")));
    assert!(out
        .finals
        .iter()
        .any(|f| !f.iter().any(|l| l == "InterceptMission")));
    // Boundedness: with at most one report of each kind, no coordination place ever holds
    // two tokens; two authorisations (approve and deny) can wait together.
    assert_eq!(out.place_max.get("intercept_mission"), Some(&1));
    assert_eq!(out.place_max.get("candidate_target"), Some(&1));
    assert_eq!(out.place_max.get("authorisation"), Some(&2));
}

/// Explores a broken net, expects `property` to fail, and replays the counterexample on a
/// fresh engine to the same failure.
fn caught(file: &str, property: &str) -> String {
    let space = space();
    let spec = net(file);
    let out = verify::verify(&spec, &space, &space.properties, Reduction::ALL, 5_000_000)
        .expect("explores");
    let v = out
        .violations
        .iter()
        .find(|v| v.property == property)
        .unwrap_or_else(|| panic!("{file}: `{property}` not caught: {:#?}", out.violations));
    let lines = verify::schedule_lines(&space, &v.schedule);
    let replayed = verify::replay(&spec, &space, &[property.to_string()], &lines).expect("replays");
    assert!(
        replayed
            .iter()
            .any(|(p, at, _)| p == property && (*at == v.at || property == "happy-path")),
        "{file}: the counterexample did not replay to the violation\n{lines}\n{replayed:?}"
    );
    // And the shipped net, on the same schedule, keeps the property.
    let fine = verify::replay(
        &net("nets/coastal.toml"),
        &space,
        &[property.to_string()],
        &lines,
    )
    .expect("replays");
    assert!(
        fine.iter().all(|(p, _, _)| p != property) || property == "happy-path",
        "{fine:?}"
    );
    verify::timeline(&space, v)
}

/// Transition 6 without its check that the decision approves would release a mission on a
/// denial. The net format refuses such a net before it can run or be verified (it used to
/// load, and only the verifier's `authorised` caught it): `authorised` now holds by
/// construction for every net that loads, and stays an independent check of the engine.
#[test]
fn a_mission_released_by_a_denial_is_refused_before_it_can_run() {
    let rel = "verify/broken/approval-unchecked.toml";
    let err = netspec::parse_net(rel, &read(rel)).expect_err("refused");
    // At the mission's output (line 198), and at the decision it takes (194): the guard
    // names no decision at all.
    let at = |line: usize, says: &str| {
        err.diagnostics.iter().any(|d| {
            d.file == rel
                && d.line == line
                && d.message.contains("t6_mission_release")
                && d.message.contains(says)
        })
    };
    assert!(at(198, "a.payload.decision == \"approve\""), "{err}");
    assert!(at(194, "does not say which decision `a` must be"), "{err}");
}

#[test]
fn fusion_without_its_window_is_caught() {
    let t = caught("verify/broken/no-candidate-window.toml", "windows");
    assert!(t.contains("t3_candidate_target"), "{t}");
}

#[test]
fn fusion_without_the_civilian_inhibitor_is_caught() {
    let t = caught("verify/broken/no-civilian-inhibitor.toml", "coherent");
    assert!(t.contains("civilian"), "{t}");
}

#[test]
fn a_net_that_cannot_reach_its_mission_fails_the_happy_path() {
    // The ConfirmedThreat window narrowed to nothing: EO can no longer confirm in time.
    let text = read("nets/coastal.toml").replace(
        "window = { rule = \"expiry\", ths_s = 10.0 }",
        "window = { rule = \"expiry\", ths_s = 0.0 }",
    );
    let spec = netspec::parse_net("narrow.toml", &text).expect("net");
    let space = space();
    let out = verify::verify(
        &spec,
        &space,
        &["happy-path".into()],
        Reduction::ALL,
        5_000_000,
    )
    .expect("explores");
    let v = out.violations.first().expect("caught");
    let lines = verify::schedule_lines(&space, &v.schedule);
    let replayed = verify::replay(&spec, &space, &["happy-path".into()], &lines).expect("replays");
    assert_eq!(replayed.len(), 1, "{replayed:?}");
}

/// Issue 18: constants in properties were not folded into the quantum, so
/// `unsync(CandidateTarget, expiry, 3.6) && !unsync(CandidateTarget, expiry, 3.9)` "held" on
/// the shipped net, yet an RF report at 13.8 s gives a spread of 3.8 s. The property's
/// constants join the quantum, the violation is found, and its schedule replays to it.
#[test]
fn a_property_constant_between_grid_points_is_decided_right() {
    let space = space();
    let spec = net("nets/coastal.toml");
    let p = "never unsync(CandidateTarget, expiry, 3.6) && !unsync(CandidateTarget, expiry, 3.9)"
        .to_string();
    // The constants make the quantum 0.1 s, ten times finer: the space is far larger, and a
    // violation found on the way is enough (only "holds" needs the whole space).
    let out = verify::verify(
        &spec,
        &space,
        std::slice::from_ref(&p),
        Reduction::ALL,
        300_000,
    )
    .expect("explores");
    assert!((out.quantum_s - 0.1).abs() < 1e-9, "{}", out.quantum_s);
    let v = out
        .violations
        .first()
        .unwrap_or_else(|| panic!("a spread in (3.6, 3.9] is reachable: {:?}", out.stats));
    let lines = verify::schedule_lines(&space, &v.schedule);
    let again = verify::replay(&spec, &space, &[p], &lines).expect("replays");
    assert!(
        !again.is_empty(),
        "the counterexample replays to the violation:\n{lines}"
    );
}

/// Issue 18: the timing check refused `.t` and `.ttl` but not `.expiry`, and a guard
/// `g.expiry > 41.4 && g.expiry < 41.45` made `never produced(X)` "hold" over 125,114 states
/// while a run inside the input class produced X. Any read of a token's time is refused.
#[test]
fn a_guard_that_reads_expiry_is_refused_not_verified() {
    let space = space();
    for read in [
        "r.expiry > 41.4 && r.expiry < 41.45",
        "(r).t < 10.0",
        "r.ttl >= 1.0",
    ] {
        let text = read_net_with_guard(read);
        let spec = netspec::parse_net("expiry.toml", &text).expect("compiles");
        match verify::verify(&spec, &space, &space.properties, Reduction::ALL, 1_000) {
            Err(verify::VerifyError::Timing { transition, why }) => {
                assert_eq!(transition, "t1_radar_suspicious", "{read}");
                assert!(why.contains("reads a token's time"), "{read}: {why}");
            }
            other => panic!(
                "{read}: expected a timing refusal, got {:?}",
                other.map(|o| o.stats)
            ),
        }
    }
}

fn read_net_with_guard(extra: &str) -> String {
    let text = read("nets/coastal.toml");
    let old = "r.payload.altitude_m >= 20.0 &&";
    assert!(text.contains(old));
    text.replacen(old, &format!("{extra} && {old}"), 1)
}

/// Issue 18: `coherent` flagged a civilian token within `ths` of *any* evidence token, while
/// the engine's windowed inhibitor blocks only a token in the window of the binding. With the
/// civilian class moved to [5, 15] the property failed on a net the engine ran as designed;
/// it now follows the engine's rule, and still catches a net without the inhibitor.
#[test]
fn coherent_follows_the_engines_inhibitor_rule() {
    let text = read("verify/coastal.toml");
    let old = "name = \"civilian\"\nat = [[10, 15]]";
    assert!(text.contains(old));
    let moved = text.replace(old, "name = \"civilian\"\nat = [[5, 15]]");
    let space = verify::parse_space("moved.toml", &moved).expect("space");
    let coherent = ["coherent".to_string()];
    let out = verify::verify(
        &net("nets/coastal.toml"),
        &space,
        &coherent,
        Reduction::ALL,
        5_000_000,
    )
    .expect("explores");
    assert!(!out.stats.truncated, "{:?}", out.stats);
    assert!(out.violations.is_empty(), "{:#?}", out.violations);
    let broken = net("verify/broken/no-civilian-inhibitor.toml");
    let out =
        verify::verify(&broken, &space, &coherent, Reduction::ALL, 5_000_000).expect("explores");
    assert!(
        out.violations.iter().any(|v| v.property == "coherent"),
        "the net without its inhibitor is still caught"
    );
}

/// Issue 18: mutation testing. Three of the coastal net's standard mutants, judged as
/// `gswarm verify --mutants` judges all of them: a dropped civilian inhibitor is killed by
/// `coherent`, a dropped RF guard by the space's own `descends` property (a target resting on
/// a civilian's Remote ID report), and a longer-lived dispatch task changes nothing the
/// properties or the outcomes can see.
#[test]
fn mutants_of_the_coastal_net_are_killed_by_the_property_that_should_kill_them() {
    use verify::mutants::{judge, mutants, Verdict};
    let space = space();
    let spec = net("nets/coastal.toml");
    let original = verify::verify(&spec, &space, &space.properties, Reduction::ALL, 5_000_000)
        .expect("explores");
    let all = mutants(&read("nets/coastal.toml"));
    assert!(all.len() > 50, "{}", all.len());
    let verdict = |name: &str| {
        let m = all
            .iter()
            .find(|m| m.name == name)
            .unwrap_or_else(|| panic!("no mutant {name}"));
        judge(m, &space, &space.properties, &original, 5_000_000, 2)
    };
    match verdict("t3_candidate_target: inhibitor on civilian_traffic dropped") {
        Verdict::Killed {
            property,
            violation,
        } => {
            assert_eq!(property, "coherent");
            let lines = verify::schedule_lines(&space, &violation.schedule);
            assert!(lines.contains("remote-id"), "{lines}");
        }
        other => panic!("{other:?}"),
    }
    match verdict("t2_rf_suspicious: guard dropped") {
        Verdict::Killed { property, .. } => {
            assert!(property.starts_with("never descends"), "{property}")
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        verdict("t7_dispatch: TTL of its ugv_task output stretched tenfold"),
        Verdict::Equivalent
    ));
}

/// Issue 18 (scale): the explorer uses every core it is given. Two threads must find exactly
/// what one finds: the same states, merges, outcomes and place bounds on the shipped net, the
/// same violated properties on each broken net, each with a counterexample that replays on a
/// fresh engine to its violation, and a bound on states that still holds.
#[test]
fn two_threads_find_what_one_finds() {
    let space = space();
    let run = |rel: &str, threads: usize, max: u64| {
        verify::verify_on(
            &net(rel),
            &space,
            &space.properties,
            Reduction::ALL,
            max,
            threads,
        )
        .expect("explores")
    };
    let one = run("nets/coastal.toml", 1, 5_000_000);
    let two = run("nets/coastal.toml", 2, 5_000_000);
    assert!(!two.stats.truncated, "{:?}", two.stats);
    assert!(two.violations.is_empty(), "{:#?}", two.violations);
    let counts = |o: &verify::Outcome| {
        let s = &o.stats;
        (s.states, s.merged, s.transitions, s.terminal)
    };
    assert_eq!(counts(&one), counts(&two));
    assert_eq!(one.finals, two.finals);
    assert_eq!(one.place_max, two.place_max);
    for broken in [
        "verify/broken/no-candidate-window.toml",
        "verify/broken/no-civilian-inhibitor.toml",
    ] {
        let (a, b) = (run(broken, 1, 5_000_000), run(broken, 2, 5_000_000));
        let names = |o: &verify::Outcome| -> Vec<String> {
            o.violations.iter().map(|v| v.property.clone()).collect()
        };
        assert!(!a.violations.is_empty(), "{broken}");
        assert_eq!(names(&a), names(&b), "{broken}");
        assert_eq!(counts(&a), counts(&b), "{broken}");
        for v in &b.violations {
            let lines = verify::schedule_lines(&space, &v.schedule);
            let replayed = verify::replay(
                &net(broken),
                &space,
                std::slice::from_ref(&v.property),
                &lines,
            )
            .expect("replays");
            assert!(
                replayed.iter().any(|(p, _, _)| *p == v.property),
                "{broken}: {v:?} did not replay\n{lines}"
            );
        }
    }
    let capped = run("nets/coastal.toml", 2, 100);
    assert!(capped.stats.truncated, "{:?}", capped.stats);
    assert!(capped.stats.states <= 100, "{:?}", capped.stats);
}

/// Outside review: an arrival range of a billion seconds filled memory making grid instants,
/// before the state and time limits applied, and the process aborted. The instants are
/// counted first and such a space is refused, with why.
#[test]
fn an_arrival_range_too_wide_for_the_grid_is_refused_before_memory_is_spent() {
    let text = read("verify/coastal.toml");
    let wide = text.replacen("at = [", "at = [[0, 1.0e9], ", 1);
    assert_ne!(wide, text, "the space has an `at` to widen");
    let space = verify::parse_space("wide.toml", &wide).expect("space");
    let props = space.properties.clone();
    match verify::verify(&net("nets/coastal.toml"), &space, &props, Reduction::ALL, 1) {
        Err(verify::VerifyError::Timing { why, .. }) => {
            assert!(why.contains("grid instants"), "{why}")
        }
        other => panic!("expected the space refused, got {other:?}"),
    }
}

/// Outside review: `#k` in a copied token's label made labels the net does not have, and a
/// property then held vacuously. Only payload values may number copies; anywhere else it is
/// refused, naming the field; in the payload each copy gets its number.
#[test]
fn copies_are_numbered_in_their_payload_only() {
    let text = read("verify/coastal.toml");
    let copied = text.replacen(
        "name = \"radar\"\nat = [10]\n",
        "name = \"radar\"\nat = [10]\ncopies = 2\n",
        1,
    );
    assert_ne!(copied, text);
    let labelled = copied.replacen("label = \"RadarTrack\"", "label = \"RadarTrack#k\"", 1);
    match verify::parse_space("labelled.toml", &labelled) {
        Err(verify::VerifyError::Space { problem, .. }) => {
            assert!(problem.contains("`label`"), "{problem}")
        }
        other => panic!("expected `#k` in a label refused, got {other:?}"),
    }
    let numbered = copied.replacen("track_id = \"trk-17\"", "track_id = \"trk-17#k\"", 1);
    let space = verify::parse_space("numbered.toml", &numbered).expect("space");
    let ids: Vec<String> = space
        .inputs
        .iter()
        .filter(|i| i.name.starts_with("radar"))
        .map(|i| format!("{:?}", i.draft.payload.get("track_id")))
        .collect();
    assert_eq!(ids.len(), 2, "{ids:?}");
    assert!(
        ids[0].contains("trk-17#1") && ids[1].contains("trk-17#2"),
        "{ids:?}"
    );
}

/// An outsider saw the shipped schedule space give 1,998 states instead of 1,995 about once in
/// ten runs on 64 threads: states that differ only in how their tokens are numbered (the
/// coastal net writes a threat's id into its mission's id), split or merged by which path got
/// there first (docs/verify.md). What must not move is what the exploration finds: over twenty
/// runs on 64 threads, the outcomes, place bounds and verdicts are one thread's, and no run
/// stops early.
#[test]
fn many_threads_find_the_outcomes_and_verdicts_one_finds() {
    let space = verify::parse_space(
        "verify/coastal-schedule.toml",
        &read("verify/coastal-schedule.toml"),
    )
    .expect("space");
    let spec = net("nets/coastal.toml");
    let run = |threads: usize| {
        verify::verify_on(
            &spec,
            &space,
            &space.properties,
            Reduction::ALL,
            5_000_000,
            threads,
        )
        .expect("explores")
    };
    let one = run(1);
    assert!(one.proves_all(), "{:?}", one.stats);
    for _ in 0..20 {
        let many = run(64);
        assert!(many.proves_all(), "{:?}", many.stats);
        assert_eq!(many.finals, one.finals);
        assert_eq!(many.place_max, one.place_max);
        // The numbering splits a handful of states, never a whole branch.
        let (a, b) = (one.stats.states as f64, many.stats.states as f64);
        assert!((a - b).abs() <= 0.01 * a, "{a} against {b} states");
    }
}

/// A property naming a place or label nothing can hold held without saying anything (an
/// outsider's `never produced(InterceptMision)`, and `coherent` or `windows` over a space
/// whose conflict or window misspelt its label): each is refused, naming what is unknown.
#[test]
fn a_property_naming_what_nothing_can_hold_is_refused_not_held() {
    let spec = net("nets/coastal.toml");
    let space = space();
    let refused = |text: &str, space: &Space, name: &str| match verify::property(text, space, &spec)
    {
        Err(verify::VerifyError::Property { why, .. }) => {
            assert!(why.contains(&format!("`{name}`")), "{text}: {why}")
        }
        other => panic!("{text}: {other:?}"),
    };
    refused("never produced(InterceptMision)", &space, "InterceptMision");
    refused("never count(nope) > 1", &space, "nope");
    refused(
        "never descends(CandidateTarget, RfDetecton)",
        &space,
        "RfDetecton",
    );
    let text = read("verify/coastal.toml");
    let misspelt = |from: &str, to: &str| {
        assert!(text.contains(from));
        verify::parse_space("misspelt.toml", &text.replacen(from, to, 1)).expect("space")
    };
    refused(
        "coherent",
        &misspelt(
            "label = \"CandidateTarget\", with",
            "label = \"CandidateTraget\", with",
        ),
        "CandidateTraget",
    );
    refused(
        "windows",
        &misspelt("{ CandidateTarget = 5.0", "{ Nope = 5.0"),
        "Nope",
    );
    // An input's label is no firing's: what reads formed tokens refuses it too.
    refused("never produced(RadarTrack)", &space, "RadarTrack");
    refused("never unsync(RadarTrack, expiry, 0)", &space, "RadarTrack");
    refused(
        "never lacks(RadarTrack, Authorisation)",
        &space,
        "RadarTrack",
    );
    // A field no token of the ancestor's label carries: `descends` never held, so this
    // `never` held whatever the net did. Refused, for an input's label and a formed one.
    refused(
        "never descends(InterceptMission, Authorisation, decisoin = \"deny\")",
        &space,
        "decisoin",
    );
    refused(
        "never lacks(InterceptMission, ConfirmedThreat, position = 1)",
        &space,
        "position",
    );
    // A value the field can never have: `descends` never held, so `never` held again
    // (an outside review's four). A position is not compared by `=`; a boolean is never 1;
    // the space gives every `Authorisation`, and none decides "dney" or "".
    for (text, says) in [
        (
            "never descends(InterceptMission, RadarTrack, pos = \"(800E, 2400N, 120U)\")",
            "cannot compare",
        ),
        (
            "never descends(CandidateTarget, RfDetection, remote_id = 1)",
            "is never one",
        ),
        (
            "never descends(InterceptMission, Authorisation, decision = \"dney\")",
            "give it only \"approve\", \"deny\"",
        ),
        (
            "never descends(InterceptMission, Authorisation, decision = \"\")",
            "give it only",
        ),
        // A second review's: a formed token's field whose every output writes a constant
        // (`role = "\"intercept\""`), misspelt, never matched; nor did a number for text.
        (
            "never descends(UAVCommand, UAVTask, role = \"intercpet\")",
            "give it only \"eo_shadow\", \"intercept\"",
        ),
        (
            "never descends(UAVTask, InterceptMission, type = \"intrecept\")",
            "give it only \"intercept\"",
        ),
        (
            "never descends(UAVTask, InterceptMission, type = 1)",
            "is never one",
        ),
        (
            "never descends(UAVCommand, UAVTask, mission_id = true)",
            "is never one",
        ),
        (
            "never descends(InterceptMission, Authorisation, decision = 0)",
            "is never one",
        ),
        // The subject an approval is signed for is a token's id, never below 1.
        (
            "never descends(InterceptMission, Authorisation, subject = -3)",
            "whole number from 1",
        ),
        (
            "never descends(InterceptMission, Authorisation, subject = 0)",
            "whole number from 1",
        ),
        // A signed number is read as one (it needed quotes, which made it text).
        (
            "never descends(CandidateTarget, RfDetection, bearing_deg = -5)",
            "give it only 19, 20",
        ),
    ] {
        match verify::property(text, &space, &spec) {
            Err(verify::VerifyError::Property { why, .. }) => {
                assert!(why.contains(says), "{text}: {why}")
            }
            other => panic!("{text}: {other:?}"),
        }
    }
    // An ancestor may be an input's label, as a conflicting interpretation may; the subject
    // an authorisation is signed for is a field it carries once it arrives.
    for ok in [
        "nominal eventually descends(InterceptMission, Authorisation, subject = 8)",
        "never descends(CandidateTarget, RfDetection, remote_id = true)",
        "never descends(InterceptMission, Authorisation, decision = \"approve\")",
        "never descends(CandidateTarget, RadarTrack) && !lacks(InterceptMission, Authorisation)",
        "never descends(InterceptMission, Authorisation, decision = \"deny\")",
        "never lacks(InterceptMission, ConfirmedThreat, target = \"trk-17\")",
        "never descends(UAVCommand, UAVTask, role = \"eo_shadow\")",
        "never descends(UAVTask, InterceptMission, type = \"intercept\")",
        // A number as it is written, with an exponent too.
        "never descends(CandidateTarget, RfDetection, bearing_deg = 2.0e1)",
        "never count(candidate_target) > 1",
    ] {
        verify::property(ok, &space, &spec).unwrap_or_else(|e| panic!("{ok}: {e}"));
    }
}

/// A space value the engine would refuse at the door, or a time that is no length of time,
/// was accepted and explored as a drop or read as none: each is refused with the input or
/// rule it is in.
#[test]
fn a_space_value_the_engine_or_the_rules_cannot_use_is_refused() {
    let text = read("verify/coastal.toml");
    for (from, to, says) in [
        ("confidence = 0.72", "confidence = 2.0", "confidence"),
        (
            "ttl_s = 30, payload = { track_id",
            "ttl_s = 0, payload = { track_id",
            "ttl",
        ),
        (
            "label = \"RadarTrack\"",
            "label = \"Radar\\u0000Track\"",
            "control",
        ),
        ("altitude_m = 120.0", "altitude_m = inf", "finite"),
        ("800.0, 2400.0", "nan, 2400.0", "finite"),
        ("ths_s = 5.0", "ths_s = nan", "length of time"),
        (
            "at = [10]\nnominal",
            "at = [10]\nage_s = 11\nnominal",
            "before 0",
        ),
        ("ths_s = 5.0", "ths_s = -1.0", "length of time"),
        (
            "{ CandidateTarget = 5.0",
            "{ CandidateTarget = inf",
            "length of time",
        ),
        (
            "{ CandidateTarget = 5.0",
            "{ CandidateTarget = 1e300",
            "length of time",
        ),
    ] {
        assert!(text.contains(from), "{from}");
        match verify::parse_space("bad.toml", &text.replacen(from, to, 1)) {
            Err(e) => assert!(e.to_string().contains(says), "{to}: {e}"),
            Ok(_) => panic!("{to} was accepted"),
        }
    }
    // Seen 12 s before it arrives with a TTL of 10 s: it arrives expired, and the engine
    // drops it at the door.
    let expired = text
        .replacen(
            "name = \"eo\"\nat = [[15, 20], 50]",
            "name = \"eo\"\nat = [[15, 20], 50]\nage_s = 12",
            1,
        )
        .replacen(
            "confidence = 0.9, ttl_s = 20",
            "confidence = 0.9, ttl_s = 10",
            1,
        );
    assert_ne!(expired, text);
    match verify::parse_space("bad.toml", &expired) {
        Err(e) => assert!(e.to_string().contains("arrive expired"), "{e}"),
        Ok(_) => panic!("an input arriving expired was accepted"),
    }
    // A space with no input at all (an outsider's panicked the explorer on an empty grid).
    match verify::parse_space("none.toml", "input = []\n[space]\nname = \"none\"\n") {
        Err(e) => assert!(e.to_string().contains("at least one"), "{e}"),
        Ok(_) => panic!("a space with no input was accepted"),
    }
    // And an input no place takes, on a topic misspelt.
    let spec = net("nets/coastal.toml");
    let space = verify::parse_space(
        "bad.toml",
        &text.replacen("\"sensor/radar\"", "\"sensor/radr\"", 1),
    )
    .expect("a space");
    let props: Vec<verify::Property> = Vec::new();
    match verify::timing::grid(&spec, &space, &props) {
        Err(e) => assert!(e.to_string().contains("no_subscriber"), "{e}"),
        Ok(_) => panic!("an input no place takes was accepted"),
    }
    // A second outside review's: inputs the engine drops at the door for what they are,
    // not for where they go, were explored as dropped while their values still counted as
    // values a field can have, so `never descends(..., band = "5.8GHz")` held vacuously.
    let rf =
        "source = \"rf/passive-1\", confidence = 0.65, ttl_s = 30, payload = { band = \"2.4GHz\"";
    assert!(text.contains(rf));
    for (to, says) in [
        (rf.replace("ttl_s = 30", "ttl_s = 700"), "ttl_too_long"),
        (format!("{rf}, bearing_deg = \"twenty\""), "schema_mismatch"),
    ] {
        let edited = text.replacen(rf, &to, 1).replacen(
            ", bearing_deg = 20.0",
            "",
            usize::from(to.contains("twenty")),
        );
        let space = verify::parse_space("bad.toml", &edited).expect("a space");
        match verify::timing::grid(&spec, &space, &props) {
            Err(e) => assert!(e.to_string().contains(says), "{to}: {e}"),
            Ok(_) => panic!("{to} was accepted"),
        }
    }
    let internal = text.replacen(
        "label = \"RfDetection\", topics = [\"sensor/rf\"]",
        "label = \"InterceptMission\", topics = [\"sensor/rf\"]",
        1,
    );
    assert_ne!(internal, text);
    let space = verify::parse_space("bad.toml", &internal).expect("a space");
    match verify::timing::grid(&spec, &space, &props) {
        Err(e) => assert!(e.to_string().contains("internal_label"), "{e}"),
        Ok(_) => panic!("an input under the net's own label was accepted"),
    }
}
