//! A live net changed under governance (issue 26): an engineer's signed request, admitted by
//! the registry in force, compiled and verified over the deployment's input space, applied at
//! the engine's clock with the marking carried over, recorded, and replayed. A change that
//! removes t6's authorisation arc is refused with its counterexample; one signed by an
//! operator's key is refused; both are recorded as refused and change nothing.

use authority::{Key, NetChange, Utc};
use node::{NetChangeOutcome, Node};

const COASTAL: &str = include_str!("../../../nets/coastal.toml");
const NOMINAL: &str = include_str!("../../../scenarios/coastal/nominal.jsonl");
/// The deployment's input space: the case study's own schedule.
const SPACE: &str = include_str!("../../../verify/coastal-schedule.toml");

fn engineer() -> Key {
    Key::from_seed("eng.bianchi-2027", "engineer/eng.bianchi", [7; 32])
}

fn operator() -> Key {
    Key::from_seed("op.verdi-2027", "operator/op.verdi", [8; 32])
}

/// The case study's registry, with an engineer (who may change the net and decide nothing)
/// and a second operator (who may decide and not change the net).
fn registry() -> String {
    let from = Utc::parse("2020-01-01T00:00:00Z").expect("utc");
    let until = Utc::parse("2100-01-01T00:00:00Z").expect("utc");
    let mut eng = engineer().registration(&[], None, from, until);
    eng.net_changes = true;
    let op = operator().registration(&["intercept"], None, from, until);
    let extra = authority::Registry {
        keys: vec![eng, op],
        ..authority::Registry::default()
    }
    .to_toml();
    format!("{}\n{extra}", scenario::REGISTRY)
}

/// The node on `db` (created, or started again on it), with the coastal net file.
fn open(db: &std::path::Path) -> Node {
    Node::start_as(
        db,
        "nets/coastal.toml",
        COASTAL,
        &registry(),
        Some(&scenario::deployment()),
        Box::new(|_, _, _| true),
    )
    .expect("node")
    .0
}

fn start(name: &str) -> (std::path::PathBuf, Node) {
    let db = testkit::scratch("node-change", name).join("n.db");
    let n = open(&db);
    (db, n)
}

fn request(n: &Node, key: &Key, after: &str, nonce: &str) -> String {
    NetChange::sign(
        key,
        n.deployment(),
        n.net_text(),
        after,
        SPACE,
        "narrow t3 after the 24 Dec review",
        nonce,
        n.deployment().utc(n.engine().now()),
    )
    .to_json()
}

fn t3_window(ths_s: f64) -> String {
    let t = COASTAL.replacen(
        "window = { rule = \"expiry\", ths_s = 5.0 }",
        &format!("window = {{ rule = \"expiry\", ths_s = {ths_s:?} }}"),
        1,
    );
    assert_ne!(t, COASTAL);
    t
}

/// The shipped registry fixes the case study's schedule as the space changes are verified
/// over, by the digest of that very file.
#[test]
fn the_registry_fixes_the_change_space_by_its_digest() {
    let registry =
        authority::Registry::parse("keys/registry.toml", scenario::REGISTRY).expect("registry");
    assert_eq!(
        registry.change_space.as_deref(),
        Some(authority::net_digest(SPACE).as_str())
    );
}

#[test]
fn a_narrowed_window_applied_mid_run_rules_the_live_tokens_and_the_store_replays() {
    let (db, mut n) = start("narrow");
    let lines: Vec<&str> = NOMINAL.lines().filter(|l| l.starts_with('{')).collect();
    // The two radar reports (10 s, 10.4 s): a PossibleUAV is live.
    for l in &lines[..2] {
        n.feed(l).expect("feed");
    }
    let out = n
        .change_net(
            &request(&n, &engineer(), &t3_window(2.0), "change-1"),
            SPACE,
        )
        .expect("change");
    assert_eq!(out, NetChangeOutcome::Applied { version: 1 });
    let mut released = Vec::new();
    for l in &lines[2..] {
        released.extend(n.feed(l).expect("feed"));
    }
    assert_eq!(
        released,
        ["M-trk-17-9"],
        "the mission forms under the new net"
    );
    n.flush().expect("flush");
    let t3 = n
        .record()
        .events()
        .iter()
        .find_map(|e| match &e.body {
            tbcspn::EventBody::Fired(f) if &**f.transition() == "t3_candidate_target" => {
                Some(serde_json::to_string(e).expect("json"))
            }
            _ => None,
        })
        .expect("t3 fired");
    assert!(
        t3.contains("\"bound\":2.0") && t3.contains("\"token\":2,"),
        "{t3}"
    );
    drop(n);
    // Started again on its store (with the net file it was created with), the node runs the
    // changed net.
    let again = open(&db);
    assert_eq!(again.net_text(), t3_window(2.0));
    assert_eq!(again.engine().net_version(), 1);
    drop(again);
    // The store replays: the change re-checked and re-applied where it was recorded, every
    // event after it the same.
    let r = node::replay(&store::Store::read(&db).expect("store")).expect("replays");
    assert_eq!(r.net_changes, 1);
    assert_eq!(r.net_in_force, t3_window(2.0));
    assert!(store::verify(&db, &store::Anchors::default()).is_ok());
    // Explained: who changed the net, when and why, and which version each firing of the
    // mission's evidence ran under (t1 before the change, t3 and after under version 1).
    let entries = store::Store::read(&db)
        .expect("store")
        .entries(None)
        .expect("entries");
    let x = node::explain::explain(&r, &entries, "M-trk-17-9", None).expect("explained");
    assert_eq!(x.net_changes.len(), 1);
    assert_eq!(x.net_changes[0].signed_by, "engineer/eng.bianchi");
    let under = |tr: &str| {
        x.fired_under
            .iter()
            .find(|(_, t, _)| t == tr)
            .map(|(_, _, v)| *v)
    };
    assert_eq!(under("t1_radar_suspicious"), Some(0));
    assert_eq!(under("t3_candidate_target"), Some(1));
    assert_eq!(under("t6_mission_release"), Some(1));
    let text = x.render();
    assert!(
        text.contains("version 1 signed by engineer/eng.bianchi: narrow t3"),
        "{text}"
    );
    assert!(
        text.contains("by t3_candidate_target under version 1"),
        "{text}"
    );
}

#[test]
fn a_change_that_breaks_a_property_or_comes_from_an_operator_is_refused_and_recorded() {
    let (db, mut n) = start("refused");
    // t6 without its authorisation arc (and the guard that reads it): the net compiler
    // itself refuses a mission that consumes no decision, where t6 stands.
    let t6 = "inputs = [{ place = \"confirmed_threat\", var = \"th\" }, { place = \"authorisation\", var = \"a\" }]\nguard = \"a.payload.decision == \\\"approve\\\" && a.payload.mission_type == \\\"intercept\\\" && a.payload.subject == th.id\"";
    assert!(COASTAL.contains(t6), "t6 is where the test expects it");
    let no_arc = COASTAL.replacen(
        t6,
        "inputs = [{ place = \"confirmed_threat\", var = \"th\" }]",
        1,
    );
    match n
        .change_net(&request(&n, &engineer(), &no_arc, "change-2"), SPACE)
        .expect("change")
    {
        NetChangeOutcome::Refused { why, .. } => {
            assert!(
                why.contains("does not compile") && why.contains("consumes no decision"),
                "{why}"
            );
            // At the mission output of t6 (the line of its `label`).
            let line = no_arc
                .lines()
                .position(|l| l == "label = \"InterceptMission\"")
                .map(|i| i + 1)
                .expect("t6's mission output");
            assert!(why.contains(&format!("net:{line}:")), "located: {why}");
        }
        other => panic!("{other:?}"),
    }
    // Loosening the authority is caught by the compiler too; what compiles and breaks a
    // property is caught by the verifier: t3 without its civilian inhibitor forms a
    // CandidateTarget while a cooperative Remote ID broadcast is in its window.
    let inhibitor = "inhibitors = [{ place = \"civilian_traffic\", scope = \"window\" }]\n";
    assert!(COASTAL.contains(inhibitor));
    let no_inhibitor = COASTAL.replacen(inhibitor, "", 1);
    match n
        .change_net(&request(&n, &engineer(), &no_inhibitor, "change-6"), SPACE)
        .expect("change")
    {
        NetChangeOutcome::Refused {
            why,
            counterexample: Some(cx),
        } => {
            assert!(why.contains("breaks"), "{why}");
            assert!(
                cx.contains("remote-id-wifi-beacon"),
                "the counterexample's civilian: {cx}"
            );
        }
        other => panic!("{other:?}"),
    }
    // Applied with another input space than the one it was signed for (an empty one, that
    // nothing could fail): refused.
    let weak = "[space]\nname = \"nothing\"\nproperties = []\n";
    match n
        .change_net(&request(&n, &engineer(), &no_inhibitor, "change-7"), weak)
        .expect("change")
    {
        NetChangeOutcome::Refused { why, .. } => assert!(
            why.contains("not the one the request was signed for"),
            "{why}"
        ),
        other => panic!("{other:?}"),
    }
    // What compiles and bypasses the conflict: t3x taking the civilian token instead of
    // reading it, so that the next radar/RF pair forms a CandidateTarget unresolved. The
    // deployment's space has that pair; its property names the bypass.
    let consuming = COASTAL.replacen(
        "inputs = [{ place = \"possible_uav\", var = \"u\" }, { place = \"drone_link\", var = \"l\" }]\nreads = [{ place = \"civilian_traffic\", var = \"c\" }]",
        "inputs = [{ place = \"possible_uav\", var = \"u\" }, { place = \"drone_link\", var = \"l\" }, { place = \"civilian_traffic\", var = \"c\" }]",
        1,
    );
    assert_ne!(consuming, COASTAL);
    match n
        .change_net(&request(&n, &engineer(), &consuming, "change-9"), SPACE)
        .expect("change")
    {
        NetChangeOutcome::Refused {
            why,
            counterexample,
        } => {
            assert!(why.contains("count(held_conflict) > 0"), "{why}");
            assert!(counterexample.is_some_and(|c| c.contains("remote-id-wifi-beacon")));
        }
        other => panic!("{other:?}"),
    }
    // Who decides what cannot change (helper-21): a conflict's resolution releasing a mission
    // of its own, and a copy of t6 that takes a "conflict_resolution" decision about a
    // threat. Both compile and hold every property of the space; both are refused.
    let t6_at = COASTAL
        .find("[[transition]]\nname = \"t6_mission_release\"")
        .expect("t6");
    let t7_at = COASTAL
        .find("[[transition]]\nname = \"t7_dispatch\"")
        .expect("t7");
    let t6 = &COASTAL[t6_at..t7_at];
    let crossed = t6.replace("t6_mission_release", "t6c_cross").replace(
        "\\\"intercept\\\" && a.payload.subject",
        "\\\"conflict_resolution\\\" && a.payload.subject",
    );
    assert_ne!(crossed, t6.replace("t6_mission_release", "t6c_cross"));
    let resolution_mission = "[[transition]]\nname = \"t3m_resolution_mission\"\ninputs = [{ place = \"held_conflict\", var = \"k\" }, { place = \"authorisation\", var = \"r\" }]\nguard = \"r.payload.decision == \\\"approve\\\" && r.payload.mission_type == \\\"conflict_resolution\\\" && r.payload.subject == k.id\"\n[[transition.output]]\nplace = \"intercept_mission\"\nlabel = \"InterceptMission\"\nconfidence = \"k.confidence\"\nttl_s = 600.0\npayload = { mission_id = \"\\\"M-\\\" + k.payload.target\", target = \"k.payload.target\", pos = \"k.payload.pos\", authorised_by = \"r.source\" }\n\n";
    for (what, net, nonce) in [
        (
            "a resolution releasing a mission",
            format!(
                "{}{resolution_mission}{}",
                &COASTAL[..t7_at],
                &COASTAL[t7_at..]
            ),
            "change-10",
        ),
        (
            "a resolution of a threat releasing a mission",
            format!("{}{crossed}{}", &COASTAL[..t7_at], &COASTAL[t7_at..]),
            "change-11",
        ),
    ] {
        match n
            .change_net(&request(&n, &engineer(), &net, nonce), SPACE)
            .expect("change")
        {
            NetChangeOutcome::Refused { why, .. } => {
                assert!(why.contains("alters who decides what"), "{what}: {why}");
                assert!(why.contains("\"conflict_resolution\""), "{what}: {why}");
            }
            other => panic!("{what}: {other:?}"),
        }
    }
    // Signed over a weak space and applied with it (an engineer picking what their change is
    // judged on): refused, for the registry fixes the space, not the engineer.
    let weak_signed = NetChange::sign(
        &engineer(),
        n.deployment(),
        n.net_text(),
        &no_inhibitor,
        weak,
        "judged on nothing",
        "change-8",
        n.deployment().utc(n.engine().now()),
    )
    .to_json();
    match n.change_net(&weak_signed, weak).expect("change") {
        NetChangeOutcome::Refused { why, .. } => {
            assert!(why.contains("the registry fixes"), "{why}")
        }
        other => panic!("{other:?}"),
    }
    // The operator's key may decide, not change the net; an edited request does not verify;
    // a request against another version of the net is stale.
    let by_operator = request(&n, &operator(), &t3_window(2.0), "change-3");
    let edited =
        request(&n, &engineer(), &t3_window(2.0), "change-4").replace("ths_s = 2.0", "ths_s = 9.0");
    let broken = request(&n, &engineer(), "[net]\nname = 1", "change-5");
    for (req, says) in [
        (by_operator.as_str(), "may not change the net"),
        (edited.as_str(), "does not verify"),
        (broken.as_str(), "does not compile"),
        ("{\"format\": \"x\"}", "not a net change"),
    ] {
        match n.change_net(req, SPACE).expect("change") {
            NetChangeOutcome::Refused { why, .. } => assert!(why.contains(says), "{why}"),
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(n.engine().net_version(), 0);
    assert_eq!(n.net_text(), COASTAL);
    drop(n);
    let refused = testkit::records::count(&db, Some(node::kind::NET_CHANGE_REFUSED));
    assert_eq!(refused, 11);
    let r = node::replay(&store::Store::read(&db).expect("store")).expect("replays");
    assert_eq!(r.net_changes, 0);
}

#[test]
fn one_key_pair_is_one_role() {
    // The engineer's public key registered again under another id, as an operator: refused,
    // or an engineer's key could decide (and an operator's change the net).
    let from = Utc::parse("2020-01-01T00:00:00Z").expect("utc");
    let until = Utc::parse("2100-01-01T00:00:00Z").expect("utc");
    let mut eng = engineer().registration(&[], None, from, until);
    eng.net_changes = true;
    let mut twin = engineer().registration(&["intercept"], None, from, until);
    twin.id = "eng-as-operator".into();
    let text = authority::Registry {
        keys: vec![eng, twin],
        ..authority::Registry::default()
    }
    .to_toml();
    let problems = authority::Registry::parse("registry.toml", &text).expect_err("refused");
    assert!(
        problems
            .iter()
            .any(|p| p.contains("registered twice (under another id)")),
        "{problems:?}"
    );
}

/// A third outside review signed a change whose reason held ESC sequences and a bidi
/// control: `gswarm net diff` then printed a forged "signed by" line to the reviewer. The
/// node refuses such a request before anything else, and records the refusal.
#[test]
fn a_change_whose_reason_holds_control_characters_is_refused() {
    let (_db, mut n) = start("reason");
    let text = NetChange::sign(
        &engineer(),
        n.deployment(),
        n.net_text(),
        &t3_window(2.0),
        SPACE,
        "routine\u{1b}[2K\u{1b}[1A\rapproved by CO\u{202e}",
        "change-esc",
        n.deployment().utc(n.engine().now()),
    )
    .to_json();
    match n.change_net(&text, SPACE).expect("change") {
        NetChangeOutcome::Refused { why, .. } => {
            assert!(why.contains("control or invisible character"), "{why}");
            assert!(!why.contains('\u{1b}'), "{why}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(n.engine().net_version(), 0);
}
