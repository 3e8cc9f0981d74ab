//! The supervisor's policy file is validated whole, with every problem named by field; and
//! the supervisor decides by it.

use agents::policy::{Policy, PolicyProblem};
use agents::supervisor::{
    OperatorAnswer, Refusal, Resources, Standing, Supervisor, ThreatRequest, Verdict,
};
use tbcspn::{Position, Time, TokenId, Value};

const GOOD: &str = include_str!("../../../policies/coastal.toml");

fn problems(text: &str) -> Vec<String> {
    match Policy::parse("p.toml", text) {
        Ok(_) => Vec::new(),
        Err(e) => {
            assert_eq!(e.file, "p.toml");
            e.problems.iter().map(|p| p.to_string()).collect()
        }
    }
}

#[test]
fn the_shipped_policy_is_valid() {
    assert!(problems(GOOD).is_empty(), "{:?}", problems(GOOD));
}

#[test]
fn every_problem_is_reported_with_its_field() {
    let bad = GOOD
        .replace("missions_max = 2", "missions_max = 0")
        .replace("battery_min = 0.3", "battery_min = 1.5")
        .replace(
            "mission_types = [\"intercept\", \"observe\"]",
            "mission_types = [\"intercept\", \"strike\"]",
        )
        .replace(
            "polygon = [[-700, -900], [700, -900], [700, 150], [-700, 150]]",
            "polygon = [[-700, -900], [700, -900]]",
        )
        .replace("until_s = 86400", "until_s = -5");
    let got = problems(&bad);
    let has = |needle: &str| got.iter().any(|p| p.contains(needle));
    assert!(
        has("supervisor.missions_max: must be at least 1"),
        "{got:?}"
    );
    assert!(
        has("supervisor.battery_min: 1.5 is not a state of charge"),
        "{got:?}"
    );
    assert!(
        has("supervisor.mission_types[1]: unknown mission type \"strike\""),
        "{got:?}"
    );
    assert!(has("zone[0] (harbour).polygon: has 2 vertices"), "{got:?}");
    assert!(
        has("delegation.until_s: the period [0, -5] is empty"),
        "{got:?}"
    );
    assert_eq!(got.len(), 5, "{got:?}");
}

#[test]
fn structural_errors_name_the_line() {
    let got = problems(&GOOD.replace("mode = \"delegated\"", "mode = \"autonomous\""));
    assert_eq!(got.len(), 1, "{got:?}");
    assert!(got[0].starts_with("line 5:"), "{got:?}");
    assert!(got[0].contains("autonomous"), "{got:?}");
    let got = problems(&GOOD.replace("[supervisor]", "[supervisor]\nbogus = 1"));
    assert!(got[0].contains("unknown field `bogus`"), "{got:?}");
    let got = problems(&format!("{GOOD}\n[[zone]]\nname = \"x\"\nkind = \"no_engagement\"\npolygon = [[0, 0], [1, 1], [2, 2]]\n"));
    assert!(
        got.iter().any(|p| p.contains("encloses no area")),
        "{got:?}"
    );
}

#[test]
fn delegated_mode_needs_a_delegation_that_the_rules_allow() {
    let cut = GOOD.find("[delegation]").expect("section");
    let got = problems(&GOOD[..cut]);
    assert!(
        got.iter()
            .any(|p| p.contains("needs a [delegation] section")),
        "{got:?}"
    );
    let got = problems(&GOOD.replace(
        "mission_class = \"intercept\"",
        "mission_class = \"shadow\"",
    ));
    assert!(
        got.iter().any(|p| p.contains("delegation.mission_class")),
        "{got:?}"
    );
    assert!(matches!(
        Policy::parse("p", &GOOD[..cut]).map_err(|e| e.problems[0].clone()),
        Err(PolicyProblem::Inconsistent { .. })
    ));
}

/// A ConfirmedThreat token as an engine makes it (the decision is signed for a real token).
fn threat(pos: Position) -> std::sync::Arc<tbcspn::Token> {
    use tbcspn::{
        Config, Engine, NetBuilder, Payload, PlaceDef, Span, TokenDraft, TokenHead, Topic,
    };
    let net = NetBuilder::new("t")
        .place(PlaceDef::new("threats").subscribe("threat"))
        .build()
        .expect("net");
    let mut engine = Engine::new(net, Config::default());
    let draft = TokenDraft {
        head: TokenHead::new("ConfirmedThreat", vec![Topic::new("threat")], "test"),
        confidence: 0.95,
        t: Time::from_secs_f64(100.0).expect("t"),
        ttl: Span::from_secs_f64(300.0).expect("ttl"),
        payload: Payload::new(vec![
            ("target".into(), Value::str("R1")),
            ("pos".into(), Value::Pos(pos)),
        ]),
    };
    engine
        .publish(Time::from_secs_f64(100.0).expect("t"), draft)
        .expect("published");
    engine.tokens_in("threats").remove(0)
}

fn request(e: f64, n: f64) -> ThreatRequest {
    let pos = Position {
        e_m: e,
        n_m: n,
        u_m: 80.0,
    };
    let subject = threat(pos);
    ThreatRequest {
        threat: TokenId(7),
        evidence: authority::evidence_digest(&subject, &|_| None),
        subject,
        target: "R1".into(),
        pos: Position {
            e_m: e,
            n_m: n,
            u_m: 80.0,
        },
        confidence: 0.95,
        at: Time::from_secs_f64(100.0).expect("t"),
        contested: None,
    }
}

const FREE: Resources = Resources {
    missions_active: 0,
    vehicles_available: 2,
};

fn field(a: &agents::supervisor::Authorisation, k: &str) -> String {
    match a.draft.payload.get(k) {
        Some(Value::Str(s)) => s.to_string(),
        other => format!("{other:?}"),
    }
}

#[test]
fn delegation_approves_inside_its_envelope_and_says_who_why_and_until_when() {
    let mut s = Supervisor::new(Policy::parse("p", GOOD).expect("valid"));
    let a = s.review(&request(1000.0, 3000.0), FREE, None);
    assert_eq!(a.verdict, Verdict::Approve);
    assert_eq!(a.who, "delegation:cdr.rossi");
    assert_eq!(field(&a, "decision"), "approve");
    assert_eq!(field(&a, "target"), "R1");
    assert!(field(&a, "reason").contains("standing order"));
    assert_eq!(a.expires.as_secs_f64(), 220.0);
    assert_eq!(a.draft.ttl.as_secs_f64(), 120.0);
}

#[test]
fn rules_of_engagement_deny_whatever_the_mode_and_denials_are_tokens_too() {
    let mut s = Supervisor::new(Policy::parse("p", GOOD).expect("valid"));
    let mut yes = Standing {
        answer: OperatorAnswer {
            approve: true,
            who: "lt.bianchi".into(),
            reason: "ok".into(),
        },
    };
    // Over the harbour: no engagement, even with an operator who would approve.
    let a = s.review(&request(0.0, 0.0), FREE, Some(&mut yes));
    assert_eq!(a.verdict, Verdict::Deny);
    assert_eq!(
        a.refusal,
        Some(Refusal::NoEngagementZone {
            zone: "harbour".into()
        })
    );
    assert_eq!(field(&a, "decision"), "deny");
    // On the airfield approach corridor.
    let a = s.review(&request(4000.0, 5000.0), FREE, Some(&mut yes));
    assert_eq!(
        a.refusal,
        Some(Refusal::CivilianCorridor {
            zone: "airfield-approach".into()
        })
    );
    // Capacity and resources: temporary refusals.
    let busy = Resources {
        missions_active: 2,
        vehicles_available: 2,
    };
    let a = s.review(&request(1000.0, 3000.0), busy, None);
    assert!(
        matches!(a.refusal, Some(Refusal::MissionsMax { max: 2 }))
            && a.refusal.as_ref().is_some_and(|r| r.is_temporary())
    );
    let none = Resources {
        missions_active: 0,
        vehicles_available: 0,
    };
    assert_eq!(
        s.review(&request(1000.0, 3000.0), none, None).refusal,
        Some(Refusal::NoVehicle)
    );
}

#[test]
fn contested_identities_and_human_mode_need_a_person() {
    let mut s = Supervisor::new(Policy::parse("p", GOOD).expect("valid"));
    let mut contested = request(1000.0, 3000.0);
    contested.contested = Some("a spoofed Remote ID".into());
    let a = s.review(&contested, FREE, None);
    assert_eq!(a.refusal, Some(Refusal::ContestedIdentity));
    let mut no = Standing {
        answer: OperatorAnswer {
            approve: false,
            who: "lt.bianchi".into(),
            reason: "looks like a survey drone".into(),
        },
    };
    let a = s.review(&contested, FREE, Some(&mut no));
    assert_eq!(
        (a.verdict, a.who.as_str(), a.reason.as_str()),
        (
            Verdict::Deny,
            "operator:lt.bianchi",
            "looks like a survey drone"
        )
    );
    // Human mode: the operator decides, and the decision takes effect after the operator's
    // response time.
    let human = GOOD.replace("mode = \"delegated\"", "mode = \"human\"");
    let mut s = Supervisor::new(Policy::parse("p", &human).expect("valid"));
    let mut yes = Standing {
        answer: OperatorAnswer {
            approve: true,
            who: "lt.bianchi".into(),
            reason: "confirmed on camera".into(),
        },
    };
    let a = s.review(&request(1000.0, 3000.0), FREE, Some(&mut yes));
    assert_eq!(a.verdict, Verdict::Approve);
    assert_eq!(field(&a, "authorised_by"), "operator:lt.bianchi");
    assert_eq!(a.effective.as_secs_f64(), 120.0);
    assert_eq!(a.draft.t, a.effective);
    assert_eq!(
        s.review(&request(1000.0, 3000.0), FREE, None).refusal,
        Some(Refusal::NoOperator)
    );
}
