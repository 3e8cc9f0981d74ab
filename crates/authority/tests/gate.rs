//! The gate, as the engine's authority, admits exactly the decisions its registry allows,
//! each once, for the very subject it was signed for, and refuses every other with a
//! recorded reason that changes nothing else (issue 16: one test per attack class).

use authority::{grant_for, Deployment, Gate, Key, Polygon, Registry, Utc, DENIALS_PER_KEY_MAX};
use std::sync::Arc;
use tbcspn::{
    Config, DropReason, Engine, Error, EventBody, NetBuilder, Payload, PlaceDef, Position, Span,
    Time, Token, TokenDraft, TokenHead, Topic, Value,
};

const HERE: &str = "deployment/test-a";
/// The test deployments' epoch: engine time 0 is 2027-03-14T09:00:00Z.
const EPOCH: Utc = Utc(1_805_014_800_000_000);

fn t(s: f64) -> Time {
    Time::from_secs_f64(s).expect("t")
}

/// The UTC instant of engine time `s` in the test deployments.
fn u(s: f64) -> Utc {
    EPOCH.plus_secs(s)
}

fn here() -> Deployment {
    Deployment::new(HERE, EPOCH)
}

fn sea() -> Polygon {
    Polygon(vec![
        [-5000.0, 200.0],
        [5000.0, 200.0],
        [5000.0, 8000.0],
        [-5000.0, 8000.0],
    ])
}

/// An operator with intercept authority over the sea, a revoked key, a key with no mission
/// types, and the gate for deployment `HERE`.
fn keys() -> (Key, Key, Key, Registry) {
    let op = Key::from_seed("op-1", "operator/lt.bianchi", [7; 32]);
    let old = Key::from_seed("op-0", "operator/old", [9; 32]);
    let nobody = Key::from_seed("op-9", "operator/nobody", [11; 32]);
    let mut revoked = old.registration(&["intercept"], None, u(0.0), u(1000.0));
    revoked.revoked = true;
    let registry = Registry {
        keys: vec![
            op.registration(&["intercept"], Some(sea()), u(0.0), u(1000.0)),
            revoked,
            nobody.registration(&[], None, u(0.0), u(1000.0)),
        ],
        ..Registry::default()
    };
    (op, old, nobody, registry)
}

/// A net whose authority place `decisions` (not named like the coastal one) takes decisions
/// about tokens in `threats`.
fn engine(registry: Registry, deployment: &str) -> Engine {
    let net = NetBuilder::new("gate-test")
        .place(PlaceDef::new("threats").subscribe("threat"))
        .place(
            PlaceDef::new("decisions")
                .subscribe("supervisor/authorisation")
                .subscribe("orders")
                .capacity(1000)
                .authority(&["threats"], "pos"),
        )
        .build()
        .expect("net");
    Engine::new(net, Config::default()).with_authority(Box::new(Gate::new(
        registry,
        Deployment::new(deployment, EPOCH),
    )))
}

/// Publishes a threat at (e, n) and returns its token.
fn threat(engine: &mut Engine, at: f64, target: &str, e: f64, n: f64) -> Arc<Token> {
    let draft = TokenDraft {
        head: TokenHead::new("ConfirmedThreat", vec![Topic::new("threat")], "net"),
        confidence: 0.97,
        t: t(at),
        ttl: Span::from_secs_f64(300.0).expect("ttl"),
        payload: Payload::new(vec![
            ("target".into(), Value::str(target)),
            (
                "pos".into(),
                Value::Pos(Position {
                    e_m: e,
                    n_m: n,
                    u_m: 100.0,
                }),
            ),
        ]),
    };
    let id = engine.publish(t(at), draft).expect("threat enters");
    engine
        .tokens_in("threats")
        .into_iter()
        .find(|x| x.id() == id)
        .expect("live")
}

/// Signs a decision as the test net's authority place takes them (not a coastal label).
fn sign(key: &Key, g: &authority::Grant, extra: Vec<(&str, Value)>) -> TokenDraft {
    authority::sign_as(key, g, "Decision", "supervisor/authorisation", extra)
}

/// The evidence digest of a token published from outside: it has no evidence but itself.
fn alone(t: &Token) -> String {
    authority::evidence_digest(t, &|_| None)
}

fn approval(key: &Key, subject: &Token, nonce: &str, from: f64, until: f64) -> TokenDraft {
    sign(
        key,
        &grant_for(
            subject,
            alone(subject),
            &here(),
            "approve",
            "intercept",
            "hostile sUAS inbound",
            u(from),
            u(until),
            nonce,
        ),
        Vec::new(),
    )
}

/// What the engine did with `d` at `at`: `Ok` if it entered the authority place, else the
/// refusal's kind; and the refusal must be in the record, the marking unchanged.
fn present(engine: &mut Engine, at: f64, d: TokenDraft) -> Result<(), &'static str> {
    let before = engine.tokens_in("threats");
    engine.take_events();
    let r = engine.publish(t(at), d);
    let events = engine.take_events();
    match r {
        Ok(_) => Ok(()),
        Err(Error::Dropped {
            reason: DropReason::Unauthorised { kind, .. },
            ..
        }) => {
            assert!(
                events
                    .iter()
                    .any(|e| matches!(&e.body, EventBody::TokenDropped {
                    reason: DropReason::Unauthorised { kind: k, .. }, ..
                } if *k == kind)),
                "the refusal is recorded: {events:?}"
            );
            assert_eq!(
                engine.tokens_in("threats"),
                before,
                "a refusal changes nothing"
            );
            Err(kind)
        }
        // Stale on arrival: the engine refuses it before any authority is asked.
        Err(Error::Dropped {
            reason: DropReason::ExpiredOnArrival { .. },
            ..
        }) => Err("expired_on_arrival"),
        Err(e) => panic!("unexpected {e:?}"),
    }
}

fn decisions(engine: &Engine) -> usize {
    engine.tokens_in("decisions").len()
}

#[test]
fn a_valid_approval_is_admitted_once() {
    let (op, _, _, reg) = keys();
    let mut e = engine(reg, HERE);
    let th = threat(&mut e, 10.0, "R7", 1000.0, 3000.0);
    let d = approval(&op, &th, "n1", 10.0, 130.0);
    assert_eq!(d.head.source(), "operator/lt.bianchi");
    // One spelling: the same signature in upper case is no signature.
    let mut upper = d.clone();
    upper.payload = Payload::new(
        d.payload
            .iter()
            .map(|(k, v)| match (k, v) {
                ("signature", Value::Str(sig)) => {
                    (Arc::from(k), Value::str(&sig.to_ascii_uppercase()))
                }
                _ => (Arc::from(k), v.clone()),
            })
            .collect(),
    );
    assert_eq!(present(&mut e, 11.0, upper), Err("malformed"));
    assert_eq!(present(&mut e, 11.0, d.clone()), Ok(()));
    assert_eq!(present(&mut e, 12.0, d), Err("replayed"));
    assert_eq!(decisions(&e), 1);
}

#[test]
fn forged_altered_expired_early_unknown_revoked_and_unsigned_are_refused() {
    let (op, old, _, reg) = keys();
    let mut e = engine(reg, HERE);
    let th = threat(&mut e, 10.0, "R7", 1000.0, 3000.0);
    let good = approval(&op, &th, "n1", 10.0, 130.0);
    let mut altered = good.clone();
    altered.payload = Payload::new(
        altered
            .payload
            .iter()
            .map(|(k, v)| match k {
                "reason" => (Arc::from(k), Value::str("something else")),
                _ => (Arc::from(k), v.clone()),
            })
            .collect(),
    );
    assert_eq!(present(&mut e, 11.0, altered), Err("bad_signature"));
    let forged = approval(
        &Key::from_seed("op-1", "operator/lt.bianchi", [8; 32]),
        &th,
        "n2",
        10.0,
        130.0,
    );
    assert_eq!(present(&mut e, 11.0, forged), Err("bad_signature"));
    let expired = approval(&op, &th, "n3", 10.0, 20.0);
    assert_eq!(present(&mut e, 21.0, expired), Err("expired_on_arrival"));
    let early = approval(&op, &th, "n4", 40.0, 130.0);
    assert_eq!(present(&mut e, 22.0, early.clone()), Err("not_yet_issued"));
    // Sent before its time it spent nothing (else whoever saw it could burn it early): at
    // its time it is admitted, once.
    assert_eq!(present(&mut e, 41.0, early.clone()), Ok(()));
    assert_eq!(present(&mut e, 41.5, early), Err("replayed"));
    let stranger = approval(
        &Key::from_seed("x", "operator/x", [3; 32]),
        &th,
        "n5",
        10.0,
        130.0,
    );
    assert_eq!(present(&mut e, 42.0, stranger), Err("unknown_key"));
    let leaked = approval(&old, &th, "n6", 10.0, 130.0);
    assert_eq!(present(&mut e, 42.0, leaked), Err("revoked"));
    let mut unsigned = good.clone();
    unsigned.payload = Payload::new(
        good.payload
            .iter()
            .filter(|(k, _)| *k != "signature")
            .map(|(k, v)| (Arc::from(k), v.clone()))
            .collect(),
    );
    assert_eq!(present(&mut e, 43.0, unsigned), Err("malformed"));
    assert_eq!(decisions(&e), 1);
    // The valid original still counts.
    assert_eq!(present(&mut e, 44.0, good), Ok(()));
}

/// Outsider findings (issue 16): a copy of a genuine approval with its unsigned envelope
/// altered (lifetime, confidence, relevance, source) or an annotation added was refused but spent the
/// nonce, so the genuine one, arriving next, was refused as a replay. Now such a copy spends
/// nothing, and annotations are signed.
#[test]
fn an_altered_copy_cannot_burn_the_genuine_approval() {
    let (op, _, _, reg) = keys();
    let mut e = engine(reg, HERE);
    let th = threat(&mut e, 10.0, "R7", 1000.0, 3000.0);
    let good = approval(&op, &th, "n1", 10.0, 130.0);
    let mut longer = good.clone();
    longer.ttl = Span(longer.ttl.0 + 1_000_000);
    assert_eq!(present(&mut e, 11.0, longer), Err("malformed"));
    let mut doubtful = good.clone();
    doubtful.confidence = 0.5;
    assert_eq!(present(&mut e, 11.0, doubtful), Err("malformed"));
    let mut weak = good.clone();
    let mut topics = weak.head.topics().to_vec();
    topics[0].relevance = 0.2;
    weak.head = TokenHead::new(weak.head.label(), topics, weak.head.source());
    assert_eq!(present(&mut e, 11.0, weak), Err("malformed"));
    let mut annotated = good.clone();
    let mut fields: Vec<(Arc<str>, Value)> = annotated
        .payload
        .iter()
        .map(|(k, v)| (Arc::from(k), v.clone()))
        .collect();
    fields.push((Arc::from("area"), Value::str("anywhere")));
    annotated.payload = Payload::new(fields);
    assert_eq!(present(&mut e, 11.0, annotated), Err("bad_signature"));
    let mut elsewhere = good.clone();
    elsewhere.head = TokenHead::new(
        good.head.label(),
        good.head.topics().to_vec(),
        "operator/mallory",
    );
    assert_eq!(present(&mut e, 11.0, elsewhere), Err("not_the_holder"));
    assert_eq!(decisions(&e), 0);
    assert_eq!(present(&mut e, 12.0, good), Ok(()));
    // An annotation the signer wrote is signed with the rest and passes.
    let g = grant_for(
        &th,
        alone(&th),
        &here(),
        "approve",
        "intercept",
        "r",
        u(12.0),
        u(130.0),
        "n2",
    );
    let noted = sign(&op, &g, vec![("scope", Value::str("sea approaches"))]);
    assert_eq!(present(&mut e, 13.0, noted), Ok(()));
}

#[test]
fn scope_is_the_subjects_own_position_never_a_claim() {
    // Issue 16: a threat in the no-engagement zone (south of the shore line, y < 200) cannot
    // be approved by a key whose area is the sea, whatever the signer says: there is no
    // position in the signed form, and the gate reads the threat's own evidence.
    let (op, _, _, reg) = keys();
    let mut e = engine(reg, HERE);
    let harbour = threat(&mut e, 10.0, "R8", 300.0, -150.0);
    let d = approval(&op, &harbour, "n1", 10.0, 130.0);
    assert_eq!(present(&mut e, 11.0, d), Err("out_of_scope"));
}

#[test]
fn an_approval_binds_to_its_subject_and_its_evidence() {
    let (op, _, _, reg) = keys();
    let mut e = engine(reg.clone(), HERE);
    let a = threat(&mut e, 10.0, "R7", 1000.0, 3000.0);
    let b = threat(&mut e, 11.0, "R9", 1200.0, 3100.0);
    // Moved to another threat: its subject field names b, the digest is a's.
    let mut grant = grant_for(
        &a,
        alone(&a),
        &here(),
        "approve",
        "intercept",
        "r",
        u(11.0),
        u(130.0),
        "n1",
    );
    grant.subject = b.id().0;
    assert_eq!(
        present(&mut e, 12.0, sign(&op, &grant, Vec::new())),
        Err("subject_mismatch")
    );
    // A wildcard target.
    let mut grant = grant_for(
        &a,
        alone(&a),
        &here(),
        "approve",
        "intercept",
        "r",
        u(11.0),
        u(130.0),
        "n2",
    );
    grant.target = "*".into();
    assert_eq!(
        present(&mut e, 12.0, sign(&op, &grant, Vec::new())),
        Err("subject_mismatch")
    );
    // A subject that is not live.
    let mut grant = grant_for(
        &a,
        alone(&a),
        &here(),
        "approve",
        "intercept",
        "r",
        u(11.0),
        u(130.0),
        "n3",
    );
    grant.subject = 999;
    assert_eq!(
        present(&mut e, 12.0, sign(&op, &grant, Vec::new())),
        Err("no_subject")
    );
    // The same token id formed from other evidence in a fresh engine: another digest.
    let mut other = engine(reg, HERE);
    let a2 = threat(&mut other, 10.0, "R7", 1100.0, 3000.0);
    assert_eq!(a2.id(), a.id());
    let d = approval(&op, &a, "n4", 11.0, 130.0);
    assert_eq!(present(&mut other, 12.0, d), Err("subject_mismatch"));
}

#[test]
fn an_approval_is_refused_in_another_deployment() {
    let (op, _, _, reg) = keys();
    let mut there = engine(reg, "deployment/test-b");
    let th = threat(&mut there, 10.0, "R7", 1000.0, 3000.0);
    let d = approval(&op, &th, "n1", 10.0, 130.0);
    assert_eq!(present(&mut there, 11.0, d), Err("other_deployment"));
}

#[test]
fn a_denial_flood_cannot_crowd_out_an_approval() {
    let (op, _, nobody, reg) = keys();
    let mut e = engine(reg, HERE);
    let th = threat(&mut e, 10.0, "R7", 1000.0, 3000.0);
    let deny = |key: &Key, i: usize, ttl: f64| {
        sign(
            key,
            &grant_for(
                &th,
                alone(&th),
                &here(),
                "deny",
                "intercept",
                "no",
                u(10.0),
                u(10.0 + ttl),
                &format!("d{i}"),
            ),
            Vec::new(),
        )
    };
    // A key with no mission types may not decide, not even no.
    let refused: Vec<_> = (0..1000)
        .map(|i| present(&mut e, 11.0, deny(&nobody, i, 120.0)))
        .collect();
    assert!(refused.iter().all(|r| *r == Err("out_of_scope")));
    // A key in scope: a few denials, then the bound; a day-long one is refused outright.
    assert_eq!(
        present(&mut e, 11.0, deny(&op, 5000, 86_400.0)),
        Err("bound_reached")
    );
    let mine: Vec<_> = (0..1000)
        .map(|i| present(&mut e, 11.0, deny(&op, 2000 + i, 120.0)))
        .collect();
    assert_eq!(
        mine.iter().filter(|r| r.is_ok()).count(),
        DENIALS_PER_KEY_MAX
    );
    assert!(mine
        .iter()
        .skip(DENIALS_PER_KEY_MAX)
        .all(|r| *r == Err("bound_reached")));
    assert_eq!(decisions(&e), DENIALS_PER_KEY_MAX);
    // The approval is admitted.
    assert_eq!(
        present(&mut e, 12.0, approval(&op, &th, "yes", 12.0, 130.0)),
        Ok(())
    );
}

#[test]
fn an_unsigned_token_under_any_label_cannot_enter_an_authority_place() {
    let (_, _, _, reg) = keys();
    let mut e = engine(reg.clone(), HERE);
    let th = threat(&mut e, 10.0, "R7", 1000.0, 3000.0);
    // A "Warrant" on another topic the place subscribes to, naming the threat: refused.
    let warrant = TokenDraft {
        head: TokenHead::new("Warrant", vec![Topic::new("orders")], "someone"),
        confidence: 1.0,
        t: t(11.0),
        ttl: Span::from_secs_f64(60.0).expect("ttl"),
        payload: Payload::new(vec![
            ("subject".into(), Value::Int(th.id().0 as i64)),
            ("decision".into(), Value::str("approve")),
        ]),
    };
    assert_eq!(present(&mut e, 11.0, warrant.clone()), Err("malformed"));
    // Put straight into the place (`mark`), it is refused the same way.
    assert!(e.mark("decisions", warrant.clone()).is_err());
    assert_eq!(decisions(&e), 0);
    // An engine with no authority installed admits nothing there.
    let net = NetBuilder::new("bare")
        .place(PlaceDef::new("threats").subscribe("threat"))
        .place(
            PlaceDef::new("decisions")
                .subscribe("orders")
                .authority(&["threats"], "pos"),
        )
        .build()
        .expect("net");
    let mut bare = Engine::new(net, Config::default());
    let th = threat(&mut bare, 10.0, "R7", 1000.0, 3000.0);
    let mut w = warrant;
    w.payload = Payload::new(vec![("subject".into(), Value::Int(th.id().0 as i64))]);
    assert_eq!(present(&mut bare, 11.0, w), Err("no_authority"));
}

#[test]
fn nonce_memory_is_bounded_by_expiry() {
    let (op, _, _, reg) = keys();
    let mut e = engine(reg, HERE);
    let th = threat(&mut e, 10.0, "R7", 1000.0, 3000.0);
    for i in 0..5 {
        let d = approval(&op, &th, &format!("n{i}"), 10.0, 20.0);
        assert_eq!(present(&mut e, 11.0, d), Ok(()));
    }
    // Expired by 30 s: the next admission forgets them.
    let d = approval(&op, &th, "later", 30.0, 100.0);
    assert_eq!(present(&mut e, 30.0, d), Ok(()));
    let gate = e
        .authority_mut()
        .and_then(|a| a.as_any_mut().downcast_mut::<Gate>())
        .expect("the gate");
    assert_eq!(gate.nonces_remembered(), 1);
}

#[test]
fn key_files_round_trip_and_never_show_the_secret() {
    let k = Key::generate("k", "operator/me").expect("randomness");
    let again = Key::from_file(&k.to_file()).expect("parses");
    assert_eq!(again.public_hex(), k.public_hex());
    let shown = format!("{k:?}");
    let secret_line = k
        .to_file()
        .lines()
        .find(|l| l.starts_with("secret"))
        .map(str::to_string)
        .unwrap_or_default();
    let secret = secret_line
        .trim_start_matches("secret = ")
        .trim_matches('"')
        .to_string();
    assert_eq!(secret.len(), 64);
    assert!(!shown.contains(&secret), "{shown}");
    assert!(Key::from_file("id = 1").is_err());
}

#[test]
fn the_registry_is_validated() {
    let bad = "[[key]]\nid = \"a\"\nholder = \"h\"\npublic = \"zz\"\nmission_types = []\nvalid_from = \"2027-01-01T00:00:05Z\"\nvalid_until = \"2027-01-01T00:00:01Z\"\n[[key]]\nid = \"a\"\nholder = \"h\"\npublic = \"zz\"\nmission_types = []\nvalid_from = \"2027-01-01T00:00:00Z\"\nvalid_until = \"2027-01-01T00:00:01Z\"\n";
    let problems = Registry::parse("r.toml", bad).expect_err("invalid");
    let all = problems.join("\n");
    assert!(
        all.contains("r.toml: key[0] (a).public: not an ed25519 public key"),
        "{all}"
    );
    assert!(
        all.contains("key[0] (a).valid_until: the period is empty"),
        "{all}"
    );
    assert!(all.contains("key[1] (a).id: registered twice"), "{all}");
    assert!(Registry::parse("r.toml", include_str!("../../../keys/registry.toml")).is_ok());
}

/// A person who may delegate (intercept over the sea), an automaton's delegated key, another
/// automaton's, and a person who may not delegate; the registry of all four.
fn delegation_keys() -> (Key, Key, Key, Key, Registry) {
    let person = Key::from_seed("cdr-1", "commander/cdr.neri", [21; 32]);
    let auto = Key::from_seed("auto-1", "automaton/command-1", [22; 32]);
    let other = Key::from_seed("auto-2", "automaton/command-2", [23; 32]);
    let op = Key::from_seed("op-1", "operator/lt.bianchi", [7; 32]);
    let mut p = person.registration(&["intercept"], Some(sea()), u(0.0), u(1000.0));
    p.may_delegate = true;
    let mut a = auto.registration(&[], None, u(0.0), u(1000.0));
    a.delegated = true;
    let mut o = other.registration(&[], None, u(0.0), u(1000.0));
    o.delegated = true;
    let registry = Registry {
        keys: vec![
            p,
            a,
            o,
            op.registration(&["intercept"], Some(sea()), u(0.0), u(1000.0)),
        ],
        ..Registry::default()
    };
    (person, auto, other, op, registry)
}

/// A standing delegation to `delegate` over `area` for 0–500 s, signed by `by`.
fn delegation(by: &Key, delegate: &str, area: Option<Polygon>) -> authority::Delegation {
    authority::Delegation::sign(
        by,
        authority::Delegation {
            format: String::new(),
            delegate: delegate.into(),
            deployment: HERE.into(),
            epoch: EPOCH,
            mission_types: vec!["intercept".into()],
            area,
            valid_from: u(0.0),
            valid_until: u(500.0),
            reason: "sea approaches, standing ROE".into(),
            nonce: "standing-1".into(),
            signed_by: String::new(),
            key_id: String::new(),
            signature: String::new(),
        },
    )
}

/// `key`'s approval of `subject` under `d` (its JSON text, as carried).
fn delegated(key: &Key, subject: &Token, d: Option<String>, nonce: &str) -> TokenDraft {
    let mut g = grant_for(
        subject,
        alone(subject),
        &here(),
        "approve",
        "intercept",
        "standing delegation",
        u(11.0),
        u(130.0),
        nonce,
    );
    g.delegation = d;
    sign(key, &g, Vec::new())
}

#[test]
fn a_standing_delegation_is_a_signed_authorisation_checked_against_the_threat() {
    let (person, auto, other, op, reg) = delegation_keys();
    let mut e = engine(reg, HERE);
    let sea_threat = threat(&mut e, 10.0, "R7", 1000.0, 3000.0);
    let harbour = threat(&mut e, 10.0, "R8", 300.0, -150.0);
    let d = delegation(&person, "auto-1", None).to_json();
    // Within the person's scope: admitted, once.
    assert_eq!(
        present(
            &mut e,
            12.0,
            delegated(&auto, &sea_threat, Some(d.clone()), "a1")
        ),
        Ok(())
    );
    // The harbour threat: outside the person's own area, whatever the delegation says.
    let everywhere = delegation(
        &person,
        "auto-1",
        Some(Polygon(vec![
            [-9e4, -9e4],
            [9e4, -9e4],
            [9e4, 9e4],
            [-9e4, 9e4],
        ])),
    )
    .to_json();
    assert_eq!(
        present(
            &mut e,
            12.0,
            delegated(&auto, &harbour, Some(everywhere), "a2")
        ),
        Err("out_of_scope")
    );
    // A delegation narrowed to a box far from the threat: out of its scope.
    let far = delegation(
        &person,
        "auto-1",
        Some(Polygon(vec![
            [5000.0, 5000.0],
            [6000.0, 5000.0],
            [6000.0, 6000.0],
        ])),
    )
    .to_json();
    let t2 = threat(&mut e, 12.0, "R9", 1100.0, 3000.0);
    assert_eq!(
        present(&mut e, 13.0, delegated(&auto, &t2, Some(far), "a3")),
        Err("out_of_scope")
    );
    // The delegation's area widened after signing.
    let widened = d.replace("\"area\":null", "\"area\":[[0,0],[1,0],[1,1]]");
    assert_ne!(widened, d);
    assert_eq!(
        present(&mut e, 13.0, delegated(&auto, &t2, Some(widened), "a4")),
        Err("not_delegated")
    );
    // No delegation at all; another automaton carrying auto-1's; a person's key that may
    // not delegate; a delegation for another deployment; an operator's own key carrying one.
    assert_eq!(
        present(&mut e, 13.0, delegated(&auto, &t2, None, "a5")),
        Err("not_delegated")
    );
    assert_eq!(
        present(&mut e, 13.0, delegated(&other, &t2, Some(d.clone()), "a6")),
        Err("not_delegated")
    );
    let by_op = delegation(&op, "auto-1", None).to_json();
    assert_eq!(
        present(&mut e, 13.0, delegated(&auto, &t2, Some(by_op), "a7")),
        Err("not_delegated")
    );
    let mut elsewhere = delegation(&person, "auto-1", None);
    elsewhere.deployment = "deployment/test-b".into();
    let elsewhere = authority::Delegation::sign(&person, elsewhere).to_json();
    assert_eq!(
        present(&mut e, 13.0, delegated(&auto, &t2, Some(elsewhere), "a8")),
        Err("not_delegated")
    );
    assert_eq!(
        present(&mut e, 13.0, delegated(&op, &t2, Some(d.clone()), "a9")),
        Err("not_delegated")
    );
    // Only the first approval went in.
    assert_eq!(e.tokens_in("decisions").len(), 1);
    // And once the delegation's period is over, the delegated key decides nothing.
    let t3 = threat(&mut e, 600.0, "R10", 1000.0, 3100.0);
    let mut g = grant_for(
        &t3,
        alone(&t3),
        &here(),
        "approve",
        "intercept",
        "late",
        u(600.0),
        u(700.0),
        "a10",
    );
    g.delegation = Some(d);
    assert_eq!(
        present(&mut e, 601.0, sign(&auto, &g, Vec::new())),
        Err("not_delegated")
    );
}

#[test]
fn a_delegated_key_may_hold_no_authority_of_its_own() {
    let (_, auto, _, _, _) = delegation_keys();
    let mut r = auto.registration(&["intercept"], None, u(0.0), u(1.0));
    r.delegated = true;
    let text = Registry {
        keys: vec![r],
        ..Registry::default()
    }
    .to_toml();
    let problems = Registry::parse("r.toml", &text).expect_err("refused");
    assert!(
        problems.join("\n").contains("no authority of its own"),
        "{problems:?}"
    );
}

#[test]
fn a_key_can_burn_only_its_own_nonces_and_approvals_do_not_last_for_ever() {
    let (op, _, nobody, reg) = keys();
    let mut e = engine(reg, HERE);
    let th = threat(&mut e, 10.0, "R7", 1000.0, 3000.0);
    // Another registered key presents op's next nonce first (refused: it may not decide).
    let squat = sign(
        &nobody,
        &grant_for(
            &th,
            alone(&th),
            &here(),
            "deny",
            "intercept",
            "squat",
            u(10.0),
            u(100.0),
            "op-1/0001",
        ),
        Vec::new(),
    );
    assert_eq!(present(&mut e, 11.0, squat), Err("out_of_scope"));
    // op's own decision under that nonce is still admitted: nonces are per key.
    assert_eq!(
        present(&mut e, 12.0, approval(&op, &th, "op-1/0001", 12.0, 130.0)),
        Ok(())
    );
    // An approval valid for longer than an hour is refused as a bound.
    let th2 = threat(&mut e, 13.0, "R9", 1100.0, 3000.0);
    assert_eq!(
        present(
            &mut e,
            14.0,
            approval(&op, &th2, "op-1/0002", 14.0, 14.0 + 3601.0)
        ),
        Err("bound_reached")
    );
}

#[test]
fn a_revoked_delegation_decides_nothing_while_its_person_still_may() {
    let (person, auto, _, _, mut reg) = delegation_keys();
    reg.revoked_delegations = vec!["cdr-1/standing-1".into()];
    let text = reg.to_toml();
    let reg = Registry::parse("r.toml", &text).expect("the registry reads back");
    let mut e = engine(reg, HERE);
    let th = threat(&mut e, 10.0, "R7", 1000.0, 3000.0);
    let d = delegation(&person, "auto-1", None).to_json();
    assert_eq!(
        present(&mut e, 12.0, delegated(&auto, &th, Some(d), "r1")),
        Err("not_delegated")
    );
    // A new delegation (another nonce) from the same person is not revoked.
    let mut again = delegation(&person, "auto-1", None);
    again.nonce = "standing-2".into();
    let again = authority::Delegation::sign(&person, again).to_json();
    assert_eq!(
        present(&mut e, 13.0, delegated(&auto, &th, Some(again), "r2")),
        Ok(())
    );
}

/// Outsider finding (issue 16): an operator's approval, replayed after the operator denied
/// the same threat, released the mission. A later denial stands: an approval of the same
/// evidence issued before it is refused; a new approval issued after it counts.
#[test]
fn a_denial_supersedes_an_earlier_approval_of_the_same_threat() {
    let (op, _, _, reg) = keys();
    let mut e = engine(reg, HERE);
    let th = threat(&mut e, 10.0, "R7", 1000.0, 3000.0);
    let early_yes = approval(&op, &th, "yes-1", 10.0, 130.0);
    let no = sign(
        &op,
        &grant_for(
            &th,
            alone(&th),
            &here(),
            "deny",
            "intercept",
            "civilian?",
            u(11.0),
            u(70.0),
            "no-1",
        ),
        Vec::new(),
    );
    assert_eq!(present(&mut e, 11.0, no), Ok(()));
    assert_eq!(present(&mut e, 12.0, early_yes), Err("superseded"));
    assert_eq!(decisions(&e), 1, "only the denial");
    let new_yes = approval(&op, &th, "yes-2", 12.0, 130.0);
    assert_eq!(present(&mut e, 12.5, new_yes), Ok(()));
}

/// The gate remembers a standing delegation whose signature verified (issue 22: it was one
/// of the two signature checks on every decision an automaton takes). What it remembers is
/// that signature over that text under that key, nothing wider: the same delegation with
/// another signature, or re-signed by a key that may not delegate, is refused after the
/// genuine one was admitted; the genuine one goes on being admitted for other threats.
#[test]
fn a_remembered_delegation_vouches_for_its_own_signature_and_text_only() {
    let (person, auto, _, op, reg) = delegation_keys();
    let mut e = engine(reg, HERE);
    let d = delegation(&person, "auto-1", None);
    let text = d.to_json();
    let t1 = threat(&mut e, 10.0, "R7", 1000.0, 3000.0);
    assert_eq!(
        present(
            &mut e,
            12.0,
            delegated(&auto, &t1, Some(text.clone()), "b1")
        ),
        Ok(())
    );
    // Another delegation's signature on this text.
    let mut other = delegation(&person, "auto-1", None);
    other.nonce = "standing-2".into();
    let other = authority::Delegation::sign(&person, other);
    assert_ne!(other.signature, d.signature);
    let swapped = text.replace(&d.signature, &other.signature);
    let t2 = threat(&mut e, 12.0, "R8", 1100.0, 3000.0);
    assert_eq!(
        present(&mut e, 13.0, delegated(&auto, &t2, Some(swapped), "b2")),
        Err("not_delegated")
    );
    // The same text signed by an operator who may not delegate, named as the person.
    let by_op = authority::Delegation::sign(&op, d.clone()).to_json();
    assert_eq!(
        present(&mut e, 13.0, delegated(&auto, &t2, Some(by_op), "b3")),
        Err("not_delegated")
    );
    // The genuine delegation, remembered, still decides the next threat.
    assert_eq!(
        present(&mut e, 14.0, delegated(&auto, &t2, Some(text), "b4")),
        Ok(())
    );
}

/// A delegation (and any signed document) is read from a JSON object only: the same fields
/// as an array, in order, was read as the object (found by outside testing).
#[test]
fn a_signed_document_has_one_spelling() {
    let (op, _, _, _) = keys();
    let d = delegation(&op, "auto-1", None);
    let text = serde_json::to_string(&d).expect("json");
    assert!(authority::Delegation::parse(&text).is_ok());
    let v: serde_json::Value = serde_json::from_str(&text).expect("json");
    let fields = [
        "format",
        "delegate",
        "deployment",
        "epoch",
        "mission_types",
        "area",
        "valid_from",
        "valid_until",
        "reason",
        "nonce",
        "signed_by",
        "key_id",
        "signature",
    ];
    let array = serde_json::Value::Array(fields.iter().map(|f| v[*f].clone()).collect());
    assert_eq!(
        authority::Delegation::parse(&array.to_string())
            .err()
            .as_deref(),
        Some("not a JSON object")
    );
}
