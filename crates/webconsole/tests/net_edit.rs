//! Traced editing of the live net from the console (issue 26): an inspector's edit is checked
//! before anything is signed — its diff, whether it compiles (with the error's place) and
//! whether every property of the deployment's input space holds (with the counterexample of
//! the one it breaks) — and only an engineer's signed change applies, recorded with its diff.

mod common;
use common::*;
use serde_json::json;

const T3_NARROWED: &str = "angle_diff(bearing_deg(u.payload.pos), l.payload.bearing_deg) <= 10.0 && noisy_or(u.confidence, l.confidence) >= 0.8";

#[test]
fn an_engineers_checked_edit_applies_and_a_breaking_one_is_refused_with_its_counterexample() {
    let (addr, dir) = start("net-edit", 1.0);
    let (eng, ecsrf) = login(addr, ENGINEER);
    let (op, ocsrf) = login(addr, OPERATOR);
    let ctype = ("Content-Type", "application/json");
    let as_eng = [
        ctype,
        ("Cookie", eng.as_str()),
        ("X-CSRF-Token", ecsrf.as_str()),
    ];
    let as_op = [
        ctype,
        ("Cookie", op.as_str()),
        ("X-CSRF-Token", ocsrf.as_str()),
    ];
    let post = |path: &str, who: &[(&str, &str)], body: serde_json::Value| {
        http(addr, "POST", path, who, body.to_string().as_bytes())
    };
    let narrow = json!({"transition": "t3_candidate_target", "guard": T3_NARROWED});
    // 1. Checked: the diff, and every property holds.
    let r = post("/api/net/check", &as_eng, json!({"edit": narrow}));
    assert_eq!(r.status, 200, "{r:?}");
    let c = r.json();
    assert_eq!(c["ok"], true, "{c}");
    let diff = c["diff"].as_str().expect("diff");
    assert!(
        diff.contains(
            "-guard = \"angle_diff(bearing_deg(u.payload.pos), l.payload.bearing_deg) <= 15.0"
        ),
        "{diff}"
    );
    assert!(
        diff.contains(
            "+guard = \"angle_diff(bearing_deg(u.payload.pos), l.payload.bearing_deg) <= 10.0"
        ),
        "{diff}"
    );
    // 2. An edit that does not compile: refused with the place of the error.
    let broken =
        json!({"edit": {"transition": "t3_candidate_target", "guard": "u.payload.nope >"}});
    let c = post("/api/net/check", &as_eng, broken).json();
    assert_eq!(c["ok"], false, "{c}");
    assert!(
        c["why"]
            .as_str()
            .is_some_and(|w| w.contains("does not compile") && w.contains("net:")),
        "{c}"
    );
    // 3. An edit that breaks a property: t2 no longer tells a Remote ID broadcast from a
    // drone link, so a CandidateTarget could rest on a civilian's report. The counterexample
    // is the input schedule that shows it.
    let t2 = json!({"edit": {"transition": "t2_rf_suspicious",
        "guard": "f.payload.signature != \"none\" && f.confidence >= 0.4"}});
    let c = post("/api/net/check", &as_eng, t2.clone()).json();
    assert_eq!(c["ok"], false, "{c}");
    assert!(
        c["why"]
            .as_str()
            .is_some_and(|w| w.contains("descends(CandidateTarget, RfDetection, remote_id = true)")),
        "{c}"
    );
    assert!(
        c["counterexample"]
            .as_str()
            .is_some_and(|x| x.contains("remote_id")),
        "{c}"
    );
    // ... and the engineer who signs it anyway is refused by the node, recorded.
    let mut signed = t2.clone();
    signed["reason"] = json!("merge the RF consultants");
    let r = post("/api/net/change", &as_eng, signed).json();
    assert_eq!(r["applied"], false, "{r}");
    assert!(r["counterexample"].is_string(), "{r}");
    // 4. An operator cannot change the net; a bad body is a typed error.
    let mut body = json!({"edit": narrow, "reason": "tighter bearings"});
    assert_eq!(post("/api/net/change", &as_op, body.clone()).status, 403);
    assert_eq!(
        post(
            "/api/net/change",
            &as_eng,
            json!({"edit": {"transition": "t3_candidate_target", "colour": "red"}, "reason": "x"})
        )
        .status,
        400
    );
    assert_eq!(
        post(
            "/api/net/change",
            &as_eng,
            json!({"edit": {"transition": "t99"}, "reason": "x"})
        )
        .status,
        422
    );
    // Read strictly: an unknown member, a member twice, a control character in a guard.
    let strict = [
        (
            r#"{"edit": {"transition": "t3_candidate_target"}, "reason": "x", "force": true}"#,
            400,
        ),
        (
            r#"{"edit": {"transition": "t3_candidate_target", "transition": "t6_mission_release"}, "reason": "x"}"#,
            400,
        ),
        (
            r#"{"edit": {"transition": "t3_candidate_target", "guard": "true\u0000"}, "reason": "x"}"#,
            422,
        ),
    ];
    for (body, code) in strict {
        assert_eq!(
            http(addr, "POST", "/api/net/change", &as_eng, body.as_bytes()).status,
            code,
            "{body}"
        );
    }
    // ... and an engineer cannot decide.
    assert_eq!(
        post(
            "/api/queue/1/decision",
            &as_eng,
            json!({"decision": "approve", "reason": "x"})
        )
        .status,
        403
    );
    // 5. The engineer's change applies: the net is at version 1, the inspector shows the new
    // guard, and the change is listed with its diff, who signed it and why.
    let r = post("/api/net/change", &as_eng, body.take()).json();
    assert_eq!(r["applied"], true, "{r}");
    assert_eq!(r["version"], 1, "{r}");
    let t = http(
        addr,
        "GET",
        "/api/transitions/t3_candidate_target",
        &[("Cookie", &op)],
        b"",
    )
    .json();
    assert_eq!(t["guard"], T3_NARROWED, "{t}");
    // Both requests are in the list: the refused one with why, the applied one as version 1.
    let listed = |addr, cookie: &str| {
        let changes = http(addr, "GET", "/api/net/changes", &[("Cookie", cookie)], b"").json();
        assert!(
            changes[1]["diff"]
                .as_str()
                .is_some_and(|d| d.contains("+guard") && d.contains("<= 10.0")),
            "{changes}"
        );
        assert!(
            changes[0]["why"].as_str().is_some_and(
                |w| w.contains("descends(CandidateTarget, RfDetection, remote_id = true)")
            ),
            "{changes}"
        );
        changes
            .as_array()
            .into_iter()
            .flatten()
            .map(|c| (c["applied"] == true, c["version"].clone(), c["by"].clone()))
            .collect::<Vec<_>>()
    };
    let by = json!("engineer/eng.bruni");
    let expected = vec![(false, json!(null), by.clone()), (true, json!(1), by)];
    assert_eq!(listed(addr, &op), expected);
    // The same edit again changes nothing.
    let c = post("/api/net/check", &as_eng, json!({"edit": narrow})).json();
    assert_eq!(c["ok"], false, "{c}");
    // A console started again on this record (a copy of its store, with the same keys)
    // runs the net in force and lists the same changes, read from the store.
    let copy = dir.join("again.db");
    store::copy(&dir.join("console.db"), &copy).expect("copied");
    // The store's own signing key goes with it, as it stays with a store that is restarted.
    std::fs::copy(dir.join("console.db.key"), dir.join("again.db.key")).expect("store key");
    let keys = dir.join("keys");
    let (again, _) = start_custom("net-edit-again", 1.0, &[], |c| {
        c.db = copy.clone();
        c.keys_dir = keys.clone();
    });
    let (op2, _) = login(again, OPERATOR);
    let t = http(
        again,
        "GET",
        "/api/transitions/t3_candidate_target",
        &[("Cookie", &op2)],
        b"",
    )
    .json();
    assert_eq!(t["guard"], T3_NARROWED, "{t}");
    assert_eq!(t["net_version"], 1, "{t}");
    assert_eq!(listed(again, &op2), expected);
    // A replay of the store lists them too (it listed none: an outside review's).
    let replayed = dir.join("replayed.db");
    store::copy(&copy, &replayed).expect("copied");
    let (replay, _) = start_custom("net-edit-replay", 1.0, &[], |c| {
        c.db = replayed.clone();
        c.replay = true;
    });
    let (op3, _) = login(replay, OPERATOR);
    assert_eq!(listed(replay, &op3), expected);
}
