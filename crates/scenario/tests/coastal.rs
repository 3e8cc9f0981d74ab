//! The paper's case study and its three counterfactual trajectories, end to end through the
//! shipped net file and input files.

mod common;
use common::fired;
use scenario::{builtin, coastal_net, run, to_json_lines, RunOutput};
use tbcspn::{Blocked, Config, EventBody};

fn run_builtin(name: &str) -> RunOutput {
    let spec = coastal_net().expect("coastal net compiles");
    let b = builtin(name).expect("built-in scenario");
    let out = run(&spec, b.inputs, Config::default()).expect("runs");
    assert!(out.input_errors.is_empty(), "{:?}", out.input_errors);
    out
}

#[test]
fn nominal_ends_in_an_intercept_mission_explained_down_to_the_sensors_and_the_operator() {
    let out = run_builtin("nominal");
    let missions = out.record.tokens_labelled("InterceptMission");
    assert_eq!(missions.len(), 1);
    let tree = out.record.explain(missions[0].id()).expect("explained");
    let sources: Vec<(&str, &str)> = tree
        .inputs()
        .iter()
        .map(|t| (t.label(), t.source()))
        .collect();
    assert_eq!(
        sources,
        vec![
            ("RadarTrack", "radar/coastal-1"),
            ("RfDetection", "rf/passive-1"),
            ("EoDetection", "eo/uav-2-gimbal"),
            ("Authorisation", "operator/lt.rossi"),
        ]
    );
    let labels: Vec<&str> = tree.walk().iter().map(|e| e.token.label()).collect();
    for l in [
        "ConfirmedThreat",
        "CandidateTarget",
        "PossibleUAV",
        "LikelyDroneLink",
        "ConfirmedAerialObject",
    ] {
        assert!(labels.contains(&l), "{l} in the evidence tree");
    }
    assert_eq!(out.record.tokens_labelled("UAVTask").len(), 2);
    assert_eq!(out.record.tokens_labelled("UGVTask").len(), 1);
    assert_eq!(out.live("UAVCommand").len(), 2);
    assert_eq!(out.live("UGVCommand").len(), 1);
    let vehicles: Vec<String> = out
        .live("UAVCommand")
        .iter()
        .chain(out.live("UGVCommand").iter())
        .map(|t| {
            t.payload()
                .get("vehicle")
                .map(|v| v.to_string())
                .unwrap_or_default()
        })
        .collect();
    assert_eq!(vehicles, vec!["\"uav-1\"", "\"uav-2\"", "\"ugv-1\""]);
    assert_eq!(
        missions[0]
            .payload()
            .get("authorised_by")
            .map(|v| v.to_string()),
        Some("\"operator/lt.rossi\"".into())
    );
}

#[test]
fn stale_eo_forms_no_confirmed_threat() {
    let out = run_builtin("stale-eo");
    assert_eq!(
        fired(&out, "t3_candidate_target"),
        1,
        "the candidate did form"
    );
    assert_eq!(
        fired(&out, "t4_eo_confirm"),
        1,
        "the late EO was interpreted"
    );
    assert_eq!(fired(&out, "t5_confirmed_threat"), 0);
    assert!(out.record.tokens_labelled("ConfirmedThreat").is_empty());
    let candidate_expired = out.record.events().iter().any(
        |e| matches!(&e.body, EventBody::Expired { label, .. } if &**label == "CandidateTarget"),
    );
    assert!(
        candidate_expired,
        "the CandidateTarget's expiry is in the record"
    );
    assert!(out.waiting.iter().any(|w| w.transition == "t5_confirmed_threat"
        && matches!(&w.reason, Blocked::MissingToken { place } if &**place == "candidate_target")));
}

#[test]
fn authorisation_withheld_keeps_the_threat_and_forms_no_mission() {
    let out = run_builtin("authorisation-withheld");
    assert_eq!(
        out.live("ConfirmedThreat").len(),
        1,
        "the assessment persists for inspection"
    );
    assert!(out.record.tokens_labelled("InterceptMission").is_empty());
    assert_eq!(fired(&out, "t6_mission_release"), 0);
    assert!(out
        .waiting
        .iter()
        .any(|w| w.transition == "t6_mission_release"
            && matches!(w.reason, Blocked::GuardFalse { .. })));
}

#[test]
fn conflicting_interpretations_form_no_candidate_and_stay_visible() {
    let out = run_builtin("conflicting");
    assert!(out.record.tokens_labelled("CandidateTarget").is_empty());
    // The evidence t3 would have fused is held, with the civilian token it conflicts with
    // (crates/scenario/tests/resolution.rs resolves it).
    assert_eq!(out.live("HeldConflict").len(), 1);
    assert_eq!(out.live("LikelyCivilianTraffic").len(), 1);
    let inhibited = out.record.events().iter().any(|e| {
        matches!(&e.body,
        EventBody::NotFired { transition, reason: Blocked::Inhibited { label, .. }, .. }
            if &**transition == "t3_candidate_target" && &**label == "LikelyCivilianTraffic")
    });
    assert!(
        inhibited,
        "the record says the civilian token inhibited transition 3"
    );
}

#[test]
fn removing_the_civilian_inhibitor_lets_the_conflict_through() {
    // The inhibitor is what stops the conflicting scenario: without it, a candidate forms.
    let text = scenario::COASTAL_NET.replace(
        "inhibitors = [{ place = \"civilian_traffic\", scope = \"window\" }]\n",
        "",
    );
    assert_ne!(text, scenario::COASTAL_NET);
    let spec = netspec::parse_net("no-inhibitor.toml", &text).expect("compiles");
    let b = builtin("conflicting").expect("built-in");
    let out = run(&spec, b.inputs, Config::default()).expect("runs");
    assert_eq!(out.record.tokens_labelled("CandidateTarget").len(), 1);
}

#[test]
fn a_coastal_run_is_byte_identical_every_time() {
    for b in scenario::BUILTINS {
        let a = to_json_lines(&run_builtin(b.name));
        assert_eq!(a, to_json_lines(&run_builtin(b.name)), "{}", b.name);
    }
}

#[test]
fn the_nominal_timeline_reads_as_expected() {
    let out = run_builtin("nominal");
    expect_test::expect_file!["nominal.timeline"].assert_eq(&scenario::render_timeline(&out));
}

#[test]
fn bad_input_lines_are_recorded_and_the_run_goes_on() {
    let spec = coastal_net().expect("compiles");
    let nominal = builtin("nominal").expect("built-in").inputs;
    let mut lines: Vec<&str> = nominal.lines().collect();
    // After the authorisation: a bad line that becomes a token takes a token id, and earlier
    // it would have renumbered the threat the authorisation is signed for.
    let after = lines.len() - 1;
    lines.insert(
        after,
        "{\"at\": 25.1, \"token\": {\"label\": \"RadarTrack\"",
    );
    lines.insert(after + 1, "{\"at\": 25.2, \"token\": {\"label\": \"RadarTrack\", \"topics\": [\"sensor/radar\"], \"source\": \"r\", \"confidence\": 0.9, \"ttl_s\": 5, \"payload\": {\"track_id\": 7}}}");
    lines.insert(after + 2, "{\"at\": 1.0}");
    let text = lines.join("\n");
    let out = run(&spec, &text, Config::default()).expect("runs");
    assert_eq!(out.input_errors.len(), 3, "{:?}", out.input_errors);
    let kinds: Vec<&str> = out.record.events().iter().map(|e| e.body.kind()).collect();
    assert_eq!(
        kinds.iter().filter(|k| **k == "input_rejected").count(),
        2,
        "malformed + time backwards"
    );
    assert!(out.record.events().iter().any(|e| matches!(
        &e.body,
        EventBody::TokenDropped {
            reason: tbcspn::DropReason::SchemaMismatch { .. },
            ..
        }
    )));
    assert_eq!(
        out.record.tokens_labelled("InterceptMission").len(),
        1,
        "nothing else was lost"
    );
}

/// An outside review's flood: radar reports living thirty years each held a track on every
/// picture. The coastal net's sensor places take reports of at most ten minutes; a longer one
/// is refused at the door with its reason, and the case study runs as before around it.
#[test]
fn a_sensor_report_that_would_live_for_years_is_refused_at_the_door() {
    let spec = coastal_net().expect("compiles");
    let nominal = builtin("nominal").expect("built-in").inputs;
    let mut lines: Vec<String> = nominal.lines().map(str::to_string).collect();
    let flood = |i: usize| {
        format!(
            r#"{{"at": 26.{i}, "token": {{"label": "RadarTrack", "topics": ["sensor/radar"], "source": "radar/coastal-1", "confidence": 0.8, "ttl_s": 946080000, "payload": {{"track_id": "flood-{i}", "altitude_m": 100.0, "speed_mps": 15.0, "pos": {{"$pos": [100.0, 100.0, 100.0]}}}}}}}}"#
        )
    };
    // After the authorisation (a token before it would take the id it is signed for), before
    // the last line (the clock moved to 30 s).
    for i in 1..4 {
        let at = lines.len() - 1;
        lines.insert(at, flood(i));
    }
    let out = run(&spec, &lines.join("\n"), Config::default()).expect("runs");
    let too_long = out
        .record
        .events()
        .iter()
        .filter(|e| {
            matches!(
                &e.body,
                EventBody::TokenDropped {
                    reason: tbcspn::DropReason::TtlTooLong { place, .. },
                    ..
                } if &**place == "radar_obs"
            )
        })
        .count();
    assert_eq!(too_long, 3);
    assert_eq!(
        out.input_errors.len(),
        3,
        "each is told as an input error too"
    );
    assert!(
        out.record.tokens_labelled("PossibleUAV").iter().all(|t| t
            .payload()
            .get("track_id")
            .is_some_and(|v| !v.to_string().contains("flood"))),
        "no flood report formed anything"
    );
    assert_eq!(out.record.tokens_labelled("InterceptMission").len(), 1);
}

#[test]
fn compromised_worker_is_contained_by_its_board_while_the_others_carry_on() {
    // Issue 4: the compromised controller of uav-1 is clamped, then cut, by its board; uav-2
    // and ugv-1 execute their tasks untouched.
    let spec = coastal_net().expect("compiles");
    let b = builtin("compromised-worker").expect("built-in");
    let out =
        scenario::run_with_faults(&spec, b.inputs, Config::default(), b.faults).expect("runs");
    assert_eq!(
        out.record.tokens_labelled("InterceptMission").len(),
        1,
        "the mission is formed as in nominal"
    );
    let v = |id: &str| {
        out.vehicles
            .iter()
            .find(|v| v.vehicle == id)
            .expect("vehicle ran")
    };
    assert_eq!(v("uav-1").outcome, "motors cut by its board");
    for other in ["uav-2", "ugv-1"] {
        assert_eq!(v(other).interventions, 0, "{other} untouched");
        assert!(
            v(other).covered_m > 10.0,
            "{other} makes progress: {:?}",
            v(other)
        );
    }
    let channels: Vec<(&str, &str)> = out
        .safety
        .iter()
        .map(|e| (e.channel.as_str(), e.action.as_str()))
        .collect();
    assert!(channels.contains(&("ThrustClamp", "Clamp")), "{channels:?}");
    assert!(channels.contains(&("Attitude", "Cut")), "{channels:?}");
    assert!(out.safety.iter().all(|e| e.vehicle == "uav-1"));
    let json = to_json_lines(&out);
    assert!(json.contains("\"kind\":\"safety_intervention\""));
}

#[test]
fn nominal_executors_fly_without_board_interventions() {
    let out = run_builtin("nominal");
    assert_eq!(out.vehicles.len(), 3);
    assert!(out.safety.is_empty(), "{:?}", out.safety);
}

#[test]
fn mutated_input_files_never_panic_and_every_bad_line_is_reported() {
    let spec = coastal_net().expect("compiles");
    let base = builtin("nominal")
        .expect("built-in")
        .inputs
        .as_bytes()
        .to_vec();
    let mut rng = testkit::XorShift::new(0x2545_F491_4F6C_DD1D);
    let junk = [
        b'"', b'{', b'}', b'[', b':', b',', b'-', b'9', b'e', b'\n', b'x', 0xff,
    ];
    for _ in 0..150 {
        let m = testkit::mutate(&base, &junk, 6, &mut rng);
        let text = String::from_utf8_lossy(&m);
        let out = run(&spec, &text, Config::default()).expect("the net itself is fine");
        let rejected = out
            .record
            .events()
            .iter()
            .filter(|e| matches!(e.body, EventBody::InputRejected { .. }))
            .count();
        let parse_errors = netspec::parse_inputs(&text)
            .iter()
            .filter(|r| r.is_err())
            .count();
        assert!(rejected >= parse_errors, "every malformed line is recorded");
    }
}

fn approve_line() -> String {
    builtin("nominal")
        .expect("nominal")
        .inputs
        .lines()
        .find(|l| l.contains("\"Authorisation\""))
        .expect("the signed approval")
        .to_string()
}

fn rejections(out: &RunOutput) -> Vec<String> {
    out.record
        .events()
        .iter()
        .filter_map(|e| match &e.body {
            EventBody::InputRejected { reason, .. } => Some(reason.clone()),
            EventBody::TokenDropped {
                reason: tbcspn::DropReason::Unauthorised { detail, .. },
                ..
            } => Some(detail.to_string()),
            EventBody::TokenDropped {
                reason: tbcspn::DropReason::ExpiredOnArrival { .. },
                token,
            } if token.label() == "Authorisation" => Some("expired on arrival".into()),
            _ => None,
        })
        .collect()
}

fn run_text(text: &str) -> RunOutput {
    run(&coastal_net().expect("net"), text, Config::default()).expect("runs")
}

#[test]
fn a_forged_authorisation_is_refused_recorded_and_changes_nothing() {
    let nominal = builtin("nominal").expect("nominal").inputs;
    let forged = nominal.replace(
        "outside civilian corridor",
        "outside civilian corridor, and the beach too",
    );
    let out = run_text(&forged);
    assert_eq!(fired(&out, "t6_mission_release"), 0);
    assert!(
        !out.live("ConfirmedThreat").is_empty(),
        "the threat still waits"
    );
    let r = rejections(&out);
    assert_eq!(r.len(), 1, "{r:?}");
    assert!(r[0].contains("signature does not verify"), "{r:?}");
    // Unsigned, as the case study was before signing: refused too.
    let unsigned = nominal.replace("\"signature\":\"", "\"sig_removed\":\"");
    let r = rejections(&run_text(&unsigned));
    assert!(r.iter().any(|x| x.contains("`signature` missing")), "{r:?}");
}

#[test]
fn a_replayed_or_expired_authorisation_is_refused() {
    let approve = approve_line();
    let replayed = approve.replace("\"at\":25.0", "\"at\":27.0");
    let nominal = builtin("nominal").expect("nominal").inputs;
    let text = nominal.replace(&approve, &format!("{approve}\n{replayed}"));
    let out = run_text(&text);
    assert_eq!(
        fired(&out, "t6_mission_release"),
        1,
        "the first presentation counts"
    );
    // The second presentation names a threat the first one's mission consumed: there is
    // nothing left to authorise (and the gate's nonce memory would refuse it anyway: the
    // authority crate's tests and the node's restart test show that on its own).
    let r = rejections(&out);
    assert_eq!(r.len(), 1, "{r:?}");
    assert!(r[0].contains("its subject #9 is not live"), "{r:?}");
    // The operator's approval replayed after the operator denied the same threat: the
    // later denial stands (outsider finding, issue 16).
    let withheld = builtin("authorisation-withheld").expect("withheld").inputs;
    let deny = withheld
        .lines()
        .find(|l| l.contains("\"deny\""))
        .expect("the denial");
    let after = withheld.replace(
        deny,
        &format!("{deny}\n{}", approve.replace("\"at\":25.0", "\"at\":26.0")),
    );
    let out = run_text(&after);
    assert_eq!(fired(&out, "t6_mission_release"), 0);
    assert!(
        rejections(&out)
            .iter()
            .any(|x| x.contains("superseded") || x.contains("later decision stands")),
        "{:?}",
        rejections(&out)
    );
    let late = approve.replace("\"at\":25.0", "\"at\":150.0");
    let nominal = nominal.replace(&approve, &late);
    let out = run_text(&nominal);
    assert!(
        rejections(&out).iter().any(|x| x.contains("expired")),
        "{:?}",
        rejections(&out)
    );
    assert_eq!(fired(&out, "t6_mission_release"), 0);
}

#[test]
fn an_authorisation_signed_by_a_revoked_key_is_refused() {
    // RFC 8032 test vector 1: its secret is public, which is why keys/registry.toml revokes it.
    let seed: Vec<u8> = (0..32)
        .map(|i| {
            u8::from_str_radix(
                &"9d61b19deffd5a60ba844af492ec2cc44449c5697b326919703bac031cae7f60"
                    [2 * i..2 * i + 2],
                16,
            )
            .expect("hex")
        })
        .collect();
    let key = authority::Key::from_seed(
        "watch-2025",
        "operator/watch",
        seed.try_into().expect("32 bytes"),
    );
    let t = |s: f64| tbcspn::Time::from_secs_f64(s).expect("t");
    let g = authority::Grant {
        decision: "approve".into(),
        mission_type: "intercept".into(),
        subject: 9,
        subject_digest: "unchecked: the key is refused first".into(),
        deployment: scenario::DEPLOYMENT.into(),
        epoch: scenario::EPOCH,
        target: "trk-17".into(),
        reason: "leaked key".into(),
        issued: scenario::deployment().utc(t(25.0)),
        expires: scenario::deployment().utc(t(145.0)),
        nonce: "x".into(),
        delegation: None,
    };
    let line = netspec::draft_line(
        t(25.0),
        &authority::sign_as(
            &key,
            &g,
            "Authorisation",
            "supervisor/authorisation",
            Vec::new(),
        ),
    );
    let text = builtin("nominal")
        .expect("nominal")
        .inputs
        .replace(&approve_line(), &line);
    let out = run_text(&text);
    assert!(
        rejections(&out)
            .iter()
            .any(|x| x.contains("revoked key \"watch-2025\"")),
        "{:?}",
        rejections(&out)
    );
    assert_eq!(fired(&out, "t6_mission_release"), 0);
}

#[test]
fn an_approval_is_refused_for_the_same_threat_formed_from_other_evidence() {
    // Every sensor report replaced by a spoofed one (other sources, another RF bearing, the
    // radar's altitude and the EO's time changed) that still forms a ConfirmedThreat #9 with
    // the very payload, confidence and times the operator approved.
    let nominal = builtin("nominal").expect("nominal").inputs;
    let spoofed = nominal
        .replace(
            "\"source\": \"radar/coastal-1\", \"confidence\": 0.72",
            "\"source\": \"radar/spoofed\", \"confidence\": 0.72",
        )
        .replace("\"altitude_m\": 120.0", "\"altitude_m\": 300.0")
        .replace("\"source\": \"rf/passive-1\"", "\"source\": \"rf/spoofed\"")
        .replace("\"bearing_deg\": 20.0", "\"bearing_deg\": 30.0")
        .replace(
            "\"source\": \"eo/uav-2-gimbal\"",
            "\"source\": \"eo/spoofed\"",
        );
    assert_ne!(spoofed, nominal);
    let threat = |out: &RunOutput| {
        out.record
            .tokens_labelled("ConfirmedThreat")
            .first()
            .map(|t| {
                (
                    t.id(),
                    t.payload().clone(),
                    t.confidence(),
                    t.t(),
                    t.expiry(),
                )
            })
            .expect("a ConfirmedThreat")
    };
    let genuine = run_builtin("nominal");
    let out = run_text(&spoofed);
    assert_eq!(
        threat(&out),
        threat(&genuine),
        "the attack rebuilds the same threat token"
    );
    assert!(
        rejections(&out)
            .iter()
            .any(|x| x.contains("subject_mismatch") || x.contains("not the signed subject")),
        "{:?}",
        rejections(&out)
    );
    assert_eq!(fired(&out, "t6_mission_release"), 0);
    assert_eq!(fired(&genuine, "t6_mission_release"), 1);
}

/// Outsider finding (issue 16): a feed line labelled as one of the net's vehicle commands,
/// on a sensor topic (its place's schema satisfied), sat in the radar place and the executor
/// stage flew it. The net's own labels (missions, tasks, commands) never come from outside:
/// refused at the engine's ingress, recorded, and no vehicle moves.
#[test]
fn a_command_from_the_feed_is_refused_and_no_vehicle_moves() {
    let forged = r#"{"at": 10.0, "token": {"label": "UAVCommand", "topics": ["sensor/radar"], "source": "radar/coastal-1", "confidence": 0.9, "ttl_s": 300, "payload": {"track_id": "x", "altitude_m": 1.0, "speed_mps": 1.0, "pos": {"$pos": [0.0, -300.0, 50.0]}, "vehicle": "uav-1", "command": "GUIDED_INTERCEPT", "waypoint": {"$pos": [0.0, -300.0, 50.0]}}}}
{"at": 60.0}"#;
    let out = run_text(forged);
    let refused = out.record.events().iter().any(|e| {
        matches!(&e.body, EventBody::TokenDropped {
            reason: tbcspn::DropReason::Invalid { problem: tbcspn::DraftProblem::InternalLabel { label } },
            ..
        } if label == "UAVCommand")
    });
    assert!(refused, "{:?}", out.record.events());
    assert!(
        out.vehicles.is_empty(),
        "no executor ran: {:?}",
        out.vehicles.len()
    );
    assert!(out.marking.iter().all(|(_, ts)| ts.is_empty()));
}
