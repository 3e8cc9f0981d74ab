//! The held conflict as a card an operator resolves (issue 26): the queue shows the
//! HeldConflict with the civilian traffic it is held against (down to the Remote ID report),
//! decided under the net's own mission type for it; the operator's signed resolution forms
//! the CandidateTarget, a second decision on it is refused, and a denial on another conflict
//! discards it as ConfirmedCivilian.

mod common;
use common::*;

/// The conflicting scenario's sensor reports, twice: a second track (trk-27) conflicts the
/// same way 40 s later.
fn two_conflicts() -> String {
    let one: Vec<&str> = scenario::builtin("conflicting")
        .expect("built-in")
        .inputs
        .lines()
        .filter(|l| l.contains("\"token\"") && !l.contains("trk-18"))
        .collect();
    let mut lines: Vec<String> = one.iter().map(|l| l.to_string()).collect();
    for l in &one {
        let v: serde_json::Value = serde_json::from_str(l).expect("json");
        let mut v = v.clone();
        let at = v["at"].as_f64().expect("at") + 40.0;
        v["at"] = at.into();
        if let Some(t) = v["token"]["t"].as_f64() {
            v["token"]["t"] = (t + 40.0).into();
        }
        let text = v.to_string().replace("trk-17", "trk-27");
        lines.push(text);
    }
    lines.join("\n")
}

fn held(addr: std::net::SocketAddr, cookie: &str, target: &str) -> serde_json::Value {
    for _ in 0..600 {
        let q = http(addr, "GET", "/api/queue", &[("Cookie", cookie)], b"").json();
        if let Some(c) = q
            .as_array()
            .into_iter()
            .flatten()
            .find(|c| c["label"] == "HeldConflict" && c["target"] == target)
        {
            return c.clone();
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    panic!("no HeldConflict for {target} appeared");
}

#[test]
fn an_operator_resolves_a_held_conflict_from_its_card() {
    let (addr, _) = start_custom("conflict", 4.0, &[], |c| c.inputs = Some(two_conflicts()));
    let (op, csrf) = login(addr, OPERATOR);
    let card = held(addr, &op, "trk-17");
    // The card: what it is decided under, and what it is held against, down to the report.
    assert_eq!(card["mission_type"], "conflict_resolution", "{card}");
    let against = &card["held_against"][0];
    assert_eq!(against["label"], "LikelyCivilianTraffic", "{card}");
    assert_eq!(
        against["reports"][0]["payload"]["uas_id"], "FIN87astrdge12k8",
        "{card}"
    );
    // Approving what the preview says it forms.
    assert_eq!(card["preview"][0]["label"], "CandidateTarget", "{card}");
    let json = ("Content-Type", "application/json");
    let auth = [
        json,
        ("Cookie", op.as_str()),
        ("X-CSRF-Token", csrf.as_str()),
    ];
    let path = format!("/api/queue/{}/decision", card["id"]);
    let body =
        br#"{"decision": "approve", "reason": "Remote ID declared spoofed: not registered here"}"#;
    let r = http(addr, "POST", &path, &auth, body);
    assert_eq!(r.status, 200, "{r:?}");
    let d = r.json();
    assert_eq!(d["mission_type"], "conflict_resolution", "{d}");
    assert!(
        d["produced"][0]
            .as_str()
            .is_some_and(|p| p.starts_with("CandidateTarget #")),
        "{d}"
    );
    assert!(d["unused"].is_null(), "{d}");
    // Decided once.
    assert_eq!(http(addr, "POST", &path, &auth, body).status, 409);
    // The second conflict, confirmed civilian: discarded, and nothing more forms for it.
    let card = held(addr, &op, "trk-27");
    let path = format!("/api/queue/{}/decision", card["id"]);
    let body = br#"{"decision": "deny", "reason": "Remote ID checked: a registered survey drone"}"#;
    let r = http(addr, "POST", &path, &auth, body);
    assert_eq!(r.status, 200, "{r:?}");
    assert!(
        r.json()["produced"][0]
            .as_str()
            .is_some_and(|p| p.starts_with("ConfirmedCivilian #")),
        "{r:?}"
    );
    // The record holds both resolutions as firings of the net's resolution transitions.
    let ev = http(
        addr,
        "GET",
        "/api/events?kind=fired&limit=500",
        &[("Cookie", &op)],
        b"",
    )
    .json();
    let text = ev.to_string();
    assert!(text.contains("t3s_resolved_spoofed"), "{ev}");
    assert!(text.contains("t3d_resolved_civilian"), "{ev}");
}
