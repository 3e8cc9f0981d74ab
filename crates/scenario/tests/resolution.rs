//! The paper's conflict-resolution transition (issue 26): a conflict held in the marking is
//! resolved only by a signed decision that names it, admitted by the gate like any
//! authorisation; without one nothing forms, and a decision of the wrong kind, scope or
//! subject resolves nothing.

mod common;
use common::fired;
use scenario::{builtin, coastal_net, run, run_gated, RunOutput};
use std::sync::Arc;
use tbcspn::{Config, DropReason, EventBody, Time, Token};

/// The conflicting scenario's radar and RF reports: the conflict holds at 11.5 s (its EO
/// report, at 18 s, is left out, so that decisions at 14 s come in order).
fn conflicting() -> String {
    builtin("conflicting")
        .expect("built-in")
        .inputs
        .lines()
        .filter(|l| l.contains("\"token\"") && !l.contains("EoDetection"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// A registry of one key, `watch-1` (operator/watch), with these mission types and area.
fn registry(key: &authority::Key, mission_types: &str, area: &str) -> String {
    format!(
        "[[key]]\nid = \"{}\"\nholder = \"{}\"\npublic = \"{}\"\nmission_types = {mission_types}\n{area}valid_from = \"2027-01-01T00:00:00Z\"\nvalid_until = \"2028-01-01T00:00:00Z\"\n",
        key.id,
        key.holder,
        key.public_hex()
    )
}

fn gate(registry: &str) -> authority::Gate {
    authority::Gate::new(
        authority::Registry::parse("test-registry", registry).expect("registry"),
        scenario::deployment(),
    )
}

/// The live token labelled `label` at `at` after `inputs`, with its evidence digest.
fn live_at(inputs: &str, registry: &str, at: f64, label: &str) -> (Arc<Token>, String) {
    let spec = coastal_net().expect("net");
    let at = Time::from_secs_f64(at).expect("t");
    let (marking, record) = scenario::state_at(&spec, inputs, gate(registry), at).expect("runs");
    let t = marking
        .into_iter()
        .find(|t| t.label() == label)
        .unwrap_or_else(|| panic!("no live {label}"));
    let digest = authority::evidence_digest_in(&record, &t);
    (t, digest)
}

/// A signed decision about `subject`, as an input line arriving at `at`.
fn decision(
    key: &authority::Key,
    subject: &(Arc<Token>, String),
    decision: &str,
    mission_type: &str,
    at: f64,
) -> String {
    let t = Time::from_secs_f64(at).expect("t");
    let d = scenario::deployment();
    let grant = authority::grant_for(
        &subject.0,
        subject.1.clone(),
        &d,
        decision,
        mission_type,
        "watch officer's call on the Remote ID",
        d.utc(t),
        d.utc(t.plus(tbcspn::Span::from_secs_f64(60.0).expect("ttl"))),
        &format!("{}/{decision}-{mission_type}-{at}", key.id),
    );
    netspec::draft_line(
        t,
        &authority::sign_as(
            key,
            &grant,
            "Authorisation",
            "supervisor/authorisation",
            Vec::new(),
        ),
    )
}

fn run_with(registry: &str, inputs: &str) -> RunOutput {
    let spec = coastal_net().expect("net");
    let out = run_gated(&spec, inputs, Config::default(), &[], gate(registry)).expect("runs");
    // Refused decisions are reported too (and recorded as events); nothing else may be.
    assert!(
        out.input_errors
            .iter()
            .all(|e| e.message.contains("was dropped")),
        "{:?}",
        out.input_errors
    );
    out
}

const AREA: &str = "area = [[-8000, 150], [8000, 150], [8000, 9000], [-8000, 9000]]\n";

#[test]
fn without_a_resolution_the_conflict_is_held_and_nothing_forms() {
    let spec = coastal_net().expect("net");
    let b = builtin("conflicting").expect("built-in");
    let out = run(&spec, b.inputs, Config::default()).expect("runs");
    assert_eq!(fired(&out, "t3x_conflict_held"), 1);
    for label in ["CandidateTarget", "ConfirmedThreat", "InterceptMission"] {
        assert!(out.record.tokens_labelled(label).is_empty(), "{label}");
    }
    // The conflict is one token naming all three: the civilian token it read stays live and
    // goes on inhibiting t3.
    let held = out.live("HeldConflict");
    assert_eq!(held.len(), 1);
    let civilian = out.live("LikelyCivilianTraffic");
    assert_eq!(civilian.len(), 1);
    assert_eq!(
        held[0].payload().get("civilian"),
        Some(&tbcspn::Value::Int(civilian[0].id().0 as i64))
    );
    assert_eq!(
        held[0].payload().get("target"),
        Some(&tbcspn::Value::str("trk-17"))
    );
}

#[test]
fn the_operators_resolution_lets_the_mission_form_and_the_record_names_who_resolved_what() {
    let spec = coastal_net().expect("net");
    let b = builtin("conflict-resolved").expect("built-in");
    let out = run(&spec, b.inputs, Config::default()).expect("runs");
    assert!(out.input_errors.is_empty(), "{:?}", out.input_errors);
    assert_eq!(fired(&out, "t3x_conflict_held"), 1);
    assert_eq!(fired(&out, "t3s_resolved_spoofed"), 1);
    assert_eq!(fired(&out, "t3_candidate_target"), 0);
    let missions = out.record.tokens_labelled("InterceptMission");
    assert_eq!(missions.len(), 1);
    // The mission's evidence holds both decisions, each by lt.rossi's key: the resolution
    // of the held conflict (naming it by id) and the interception of the threat.
    let tree = out.record.explain(missions[0].id()).expect("explained");
    let decisions: Vec<(String, String, String)> = tree
        .inputs()
        .iter()
        .filter(|t| t.label() == "Authorisation")
        .map(|t| {
            let f = |k: &str| {
                t.payload()
                    .get(k)
                    .map(|v| v.to_string())
                    .unwrap_or_default()
            };
            (t.source().to_string(), f("mission_type"), f("subject"))
        })
        .collect();
    let held = out.record.tokens_labelled("HeldConflict");
    let threat = out.record.tokens_labelled("ConfirmedThreat");
    assert_eq!(
        decisions,
        vec![
            (
                "operator/lt.rossi".to_string(),
                "\"conflict_resolution\"".to_string(),
                held[0].id().0.to_string()
            ),
            (
                "operator/lt.rossi".to_string(),
                "\"intercept\"".to_string(),
                threat[0].id().0.to_string()
            ),
        ]
    );
    // The CandidateTarget says who resolved the conflict.
    let candidate = out.record.tokens_labelled("CandidateTarget");
    assert_eq!(
        candidate[0].payload().get("resolved_by"),
        Some(&tbcspn::Value::str("operator/lt.rossi"))
    );
}

#[test]
fn confirmed_civilian_discards_the_hostile_reading_for_good() {
    let key = authority::Key::from_seed("watch-1", "operator/watch", [7; 32]);
    let reg = registry(&key, "[\"intercept\", \"conflict_resolution\"]", AREA);
    let sensors = conflicting();
    let held = live_at(&sensors, &reg, 14.0, "HeldConflict");
    let deny = decision(&key, &held, "deny", "conflict_resolution", 14.0);
    // An approval of the same conflict signed before the denial, presented after it.
    let mut earlier = decision(&key, &held, "approve", "conflict_resolution", 13.0);
    earlier = earlier.replacen("{\"at\":13.0", "{\"at\":15.0", 1);
    let inputs = format!("{sensors}\n{deny}\n{earlier}\n{{\"at\": 60.0}}");
    let out = run_with(&reg, &inputs);
    assert_eq!(fired(&out, "t3d_resolved_civilian"), 1);
    assert_eq!(fired(&out, "t3s_resolved_spoofed"), 0);
    let civilian = out.record.tokens_labelled("ConfirmedCivilian");
    assert_eq!(civilian.len(), 1);
    assert_eq!(
        civilian[0].payload().get("confirmed_by"),
        Some(&tbcspn::Value::str("operator/watch"))
    );
    for label in ["CandidateTarget", "ConfirmedThreat", "InterceptMission"] {
        assert!(out.record.tokens_labelled(label).is_empty(), "{label}");
    }
    assert!(out.live("HeldConflict").is_empty());
    // The late approval names a conflict that is no longer live: refused, recorded.
    let refused = out
        .record
        .events()
        .iter()
        .filter(|e| matches!(&e.body, EventBody::TokenDropped { .. }))
        .count();
    assert_eq!(refused, 1, "{:#?}", out.record.events());
}

#[test]
fn a_decision_of_the_wrong_kind_scope_or_subject_resolves_nothing() {
    let key = authority::Key::from_seed("watch-1", "operator/watch", [7; 32]);
    let sensors = conflicting();
    // 1. A key that may intercept but not resolve conflicts: refused by the gate.
    let intercept_only = registry(&key, "[\"intercept\"]", AREA);
    let held = live_at(&sensors, &intercept_only, 14.0, "HeldConflict");
    let line = decision(&key, &held, "approve", "conflict_resolution", 14.0);
    let out = run_with(
        &intercept_only,
        &format!("{sensors}\n{line}\n{{\"at\": 60.0}}"),
    );
    assert!(out.record.tokens_labelled("CandidateTarget").is_empty());
    assert_eq!(out.live("HeldConflict").len(), 1);
    assert!(
        out.record.events().iter().any(|e| matches!(&e.body,
        EventBody::TokenDropped { reason: DropReason::Unauthorised { detail, .. }, .. }
            if detail.contains("may not decide on \"conflict_resolution\""))),
        "{:#?}",
        out.record.events()
    );
    // 2. A decision of the wrong kind about its subject is refused at the door, before the
    // gate is asked: an interception approval of the conflict (by a key that may intercept),
    // and a resolution "approving" a ConfirmedThreat (by a key that may resolve conflicts), so
    // that a resolver cannot release a mission with a net that forgot to check the kind.
    let line = decision(&key, &held, "approve", "intercept", 14.0);
    let out = run_with(
        &intercept_only,
        &format!("{sensors}\n{line}\n{{\"at\": 60.0}}"),
    );
    assert!(out.live("Authorisation").is_empty());
    assert!(out.record.events().iter().any(|e| matches!(&e.body,
        EventBody::TokenDropped { reason: DropReason::Unauthorised { kind: "wrong_decision", detail, .. }, .. }
            if detail.contains("it decides those as conflict_resolution"))),
        "{:#?}", out.record.events());
    let both = registry(&key, "[\"intercept\", \"conflict_resolution\"]", AREA);
    let nominal_sensors: String = builtin("nominal")
        .expect("built-in")
        .inputs
        .lines()
        .filter(|l| l.contains("\"token\"") && !l.contains("Authorisation"))
        .collect::<Vec<_>>()
        .join("\n");
    let threat = live_at(&nominal_sensors, &both, 25.0, "ConfirmedThreat");
    let line = decision(&key, &threat, "approve", "conflict_resolution", 25.0);
    let out = run_with(
        &both,
        &format!("{nominal_sensors}\n{line}\n{{\"at\": 60.0}}"),
    );
    assert!(out.record.tokens_labelled("InterceptMission").is_empty());
    assert!(out.record.events().iter().any(|e| matches!(
        &e.body,
        EventBody::TokenDropped {
            reason: DropReason::Unauthorised {
                kind: "wrong_decision",
                ..
            },
            ..
        }
    )));
    // (the control: the same key's interception approval of that threat releases it)
    let line = decision(&key, &threat, "approve", "intercept", 25.0);
    let out = run_with(
        &both,
        &format!("{nominal_sensors}\n{line}\n{{\"at\": 60.0}}"),
    );
    assert_eq!(out.record.tokens_labelled("InterceptMission").len(), 1);
    // 3. A resolver whose area does not cover the track (at 800 E, 2400 N).
    let elsewhere = "area = [[-8000, -9000], [-5000, -9000], [-5000, -6000], [-8000, -6000]]\n";
    let far = registry(&key, "[\"conflict_resolution\"]", elsewhere);
    let held = live_at(&sensors, &far, 14.0, "HeldConflict");
    let line = decision(&key, &held, "approve", "conflict_resolution", 14.0);
    let out = run_with(&far, &format!("{sensors}\n{line}\n{{\"at\": 60.0}}"));
    assert!(out.record.tokens_labelled("CandidateTarget").is_empty());
    assert!(out.record.events().iter().any(|e| matches!(&e.body,
        EventBody::TokenDropped { reason: DropReason::Unauthorised { detail, .. }, .. }
            if detail.contains("outside"))));
    // 4. A resolution signed for the civilian token instead of the conflict: not a subject
    // of the authority place, refused.
    let ok = registry(&key, "[\"conflict_resolution\"]", "");
    let civilian = live_at(&sensors, &ok, 14.0, "LikelyCivilianTraffic");
    let line = decision(&key, &civilian, "approve", "conflict_resolution", 14.0);
    let out = run_with(&ok, &format!("{sensors}\n{line}\n{{\"at\": 60.0}}"));
    assert!(out.record.tokens_labelled("CandidateTarget").is_empty());
    assert!(out.live("Authorisation").is_empty());
    // 5. And the control: the same key, resolving the conflict itself, forms the candidate.
    let line = decision(&key, &held, "approve", "conflict_resolution", 14.0);
    let out = run_with(&ok, &format!("{sensors}\n{line}\n{{\"at\": 60.0}}"));
    assert_eq!(out.record.tokens_labelled("CandidateTarget").len(), 1);
}
