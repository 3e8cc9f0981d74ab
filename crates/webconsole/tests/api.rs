//! Every route of the API, against the OpenAPI file and on the wire: what a session may
//! read, what only an operator with the CSRF token may change, and every malformed or
//! oversized body refused with a clear 4xx and nothing changed.

mod common;
use common::*;

#[test]
fn the_openapi_file_documents_exactly_the_routes_served() {
    let doc: serde_json::Value =
        serde_json::from_str(webconsole::api::OPENAPI).expect("OpenAPI is JSON");
    let mut documented: Vec<(String, String)> = Vec::new();
    for (path, ops) in doc["paths"].as_object().expect("paths") {
        for method in ops.as_object().expect("operations").keys() {
            documented.push((method.to_uppercase(), path.clone()));
        }
    }
    documented.sort();
    let mut served: Vec<(String, String)> = webconsole::api::ROUTES
        .iter()
        .map(|(m, p)| (m.to_string(), p.to_string()))
        .collect();
    served.sort();
    assert_eq!(documented, served);
    // And the router really answers each of them (not 404 "no such route").
    let (addr, _) = start("routes", 1.0);
    let (cookie, _) = login(addr, OPERATOR);
    for (m, p) in webconsole::api::ROUTES {
        let path = p
            .replace("{place}", "radar_obs")
            .replace("{name}", "t1_radar_suspicious")
            .replace("{id}", "1");
        if *p == "/api/stream" {
            continue; // streams: checked below
        }
        let r = http(addr, m, &path, &[("Cookie", &cookie)], b"");
        assert!(
            r.body != r#"{"error":"no such route"}"#,
            "{m} {path}: {r:?}"
        );
    }
}

#[test]
fn reading_needs_a_session_and_a_session_reads_everything() {
    let (addr, _) = start("read", 20.0);
    for path in [
        "/api/session",
        "/api/state",
        "/api/net",
        "/api/places/radar_obs",
        "/api/transitions/t6_mission_release",
        "/api/tokens/1/evidence",
        "/api/queue",
        "/api/missions",
        "/api/events",
        "/api/map",
        "/api/stream",
    ] {
        let r = http(addr, "GET", path, &[], b"");
        assert_eq!(r.status, 401, "{path} without a session: {r:?}");
        let r = http(addr, "GET", path, &[("Cookie", "gs_session=forged")], b"");
        assert_eq!(r.status, 401, "{path} with a forged session: {r:?}");
    }
    for path in ["/", "/console.js", "/console.css", "/api/openapi.json"] {
        assert_eq!(http(addr, "GET", path, &[], b"").status, 200, "{path}");
    }
    let (cookie, _) = login(addr, VIEWER);
    let c = [("Cookie", cookie.as_str())];
    threat(addr, &cookie);
    let s = http(addr, "GET", "/api/state", &c, b"").json();
    assert!(s["counts"]["confirmed_threat"] == 1, "{s}");
    let net = http(addr, "GET", "/api/net", &c, b"").json();
    assert_eq!(net["transitions"].as_array().map(Vec::len), Some(13));
    let p = http(addr, "GET", "/api/places/confirmed_threat", &c, b"").json();
    assert_eq!(p["tokens"][0]["label"], "ConfirmedThreat");
    assert!(p["tokens"][0]["provenance"]
        .as_array()
        .is_some_and(|v| v.len() == 2));
    assert_eq!(
        http(addr, "GET", "/api/places/nowhere", &c, b"").status,
        404
    );
    let t = http(addr, "GET", "/api/transitions/t6_mission_release", &c, b"").json();
    assert_eq!(t["why_not"]["blocked"]["why"], "missing_token", "{t}");
    assert_eq!(t["why_not"]["blocked"]["place"], "authorisation", "{t}");
    assert_eq!(
        http(addr, "GET", "/api/transitions/t99", &c, b"").status,
        404
    );
    let id = p["tokens"][0]["id"].as_u64().expect("id");
    let e = http(addr, "GET", &format!("/api/tokens/{id}/evidence"), &c, b"").json();
    assert_eq!(e["token"]["label"], "ConfirmedThreat");
    assert_eq!(
        http(addr, "GET", "/api/tokens/x/evidence", &c, b"").status,
        400
    );
    assert_eq!(
        http(addr, "GET", "/api/tokens/999999/evidence", &c, b"").status,
        404
    );
    let ev = http(
        addr,
        "GET",
        "/api/events?kind=fired&q=t5_confirmed",
        &c,
        b"",
    )
    .json();
    assert_eq!(ev["total"], 1, "{ev}");
    let m = http(addr, "GET", "/api/map", &c, b"").json();
    assert_eq!(m["tracks"][0]["interpretation"], "ConfirmedThreat", "{m}");
    assert!(m["zones"].as_array().is_some_and(|z| z.len() == 2));
    // The stream answers as server-sent events, with the current version first.
    let mut s = std::net::TcpStream::connect(addr).expect("connect");
    use std::io::{Read, Write};
    write!(
        s,
        "GET /api/stream HTTP/1.1\r\nHost: {addr}\r\nCookie: {cookie}\r\n\r\n"
    )
    .expect("write");
    s.set_read_timeout(Some(std::time::Duration::from_secs(5)))
        .expect("timeout");
    let mut buf = vec![0u8; 4096];
    let n = s.read(&mut buf).expect("read");
    let head = String::from_utf8_lossy(&buf[..n]);
    assert!(head.contains("text/event-stream"), "{head}");
}

#[test]
fn deciding_needs_an_operator_a_csrf_token_and_a_well_formed_body() {
    let (addr, _) = start("decide", 20.0);
    let (op, csrf) = login(addr, OPERATOR);
    let (viewer, vcsrf) = login(addr, VIEWER);
    let id = threat(addr, &op);
    let path = format!("/api/queue/{id}/decision");
    let ok_body = br#"{"decision": "approve", "reason": "ROE 3.2"}"#;
    let head =
        |c: &str| http(addr, "GET", "/api/state", &[("Cookie", c)], b"").json()["head"].clone();
    let before = head(&op);
    let json = ("Content-Type", "application/json");
    type Case<'a> = (&'a str, Vec<(&'a str, &'a str)>, Vec<u8>, u16);
    let cases: Vec<Case> = vec![
        ("no session", vec![json], ok_body.to_vec(), 401),
        (
            "no CSRF token",
            vec![json, ("Cookie", &op)],
            ok_body.to_vec(),
            403,
        ),
        (
            "wrong CSRF token",
            vec![json, ("Cookie", &op), ("X-CSRF-Token", "00")],
            ok_body.to_vec(),
            403,
        ),
        (
            "another origin",
            vec![
                json,
                ("Cookie", &op),
                ("X-CSRF-Token", &csrf),
                ("Origin", "http://evil.example"),
            ],
            ok_body.to_vec(),
            403,
        ),
        (
            "a viewer",
            vec![json, ("Cookie", &viewer), ("X-CSRF-Token", &vcsrf)],
            ok_body.to_vec(),
            403,
        ),
        (
            "not JSON",
            vec![json, ("Cookie", &op), ("X-CSRF-Token", &csrf)],
            b"approve!".to_vec(),
            400,
        ),
        (
            "not an object",
            vec![json, ("Cookie", &op), ("X-CSRF-Token", &csrf)],
            b"[1,2]".to_vec(),
            400,
        ),
        (
            "no decision",
            vec![json, ("Cookie", &op), ("X-CSRF-Token", &csrf)],
            br#"{"reason": "x"}"#.to_vec(),
            400,
        ),
        (
            "a strange decision",
            vec![json, ("Cookie", &op), ("X-CSRF-Token", &csrf)],
            br#"{"decision": "maybe", "reason": "x"}"#.to_vec(),
            400,
        ),
        (
            "no reason",
            vec![json, ("Cookie", &op), ("X-CSRF-Token", &csrf)],
            br#"{"decision": "approve"}"#.to_vec(),
            400,
        ),
        (
            "oversized",
            vec![json, ("Cookie", &op), ("X-CSRF-Token", &csrf)],
            format!(
                r#"{{"decision": "approve", "reason": "{}"}}"#,
                "x".repeat(20_000)
            )
            .into_bytes(),
            413,
        ),
    ];
    for (what, headers, body, code) in &cases {
        let r = http(addr, "POST", &path, headers, body);
        assert_eq!(r.status, *code, "{what}: {r:?}");
        if *code != 413 {
            assert!(r.json()["error"].is_string(), "{what}: a JSON error: {r:?}");
        }
    }
    let auth = [
        json,
        ("Cookie", op.as_str()),
        ("X-CSRF-Token", csrf.as_str()),
    ];
    assert_eq!(
        http(addr, "POST", "/api/queue/abc/decision", &auth, ok_body).status,
        400
    );
    assert_eq!(
        http(addr, "POST", "/api/queue/424242/decision", &auth, ok_body).status,
        409
    );
    // Nothing of that reached the store: only the clock's advances, no input line refused
    // or admitted, no decision.
    let ev = http(
        addr,
        "GET",
        "/api/events?kind=input_rejected",
        &[("Cookie", &op)],
        b"",
    )
    .json();
    assert_eq!(ev["total"], 0, "{ev}");
    assert_eq!(ev["decisions"].as_array().map(Vec::len), Some(0));
    assert!(head(&op).as_u64() >= before.as_u64());
    // The operator's signed approval releases the mission.
    let r = http(addr, "POST", &path, &auth, ok_body);
    assert_eq!(r.status, 200, "{r:?}");
    assert_eq!(r.json()["missions"][0], "M-trk-17-9", "{r:?}");
    let m = http(addr, "GET", "/api/missions", &[("Cookie", &op)], b"").json();
    assert_eq!(m[0]["authorised_by"], "operator/lt.rossi");
    // The threat is consumed: deciding again is a conflict.
    assert_eq!(http(addr, "POST", &path, &auth, ok_body).status, 409);
}

#[test]
fn login_refuses_wrong_passwords_and_malformed_bodies() {
    let (addr, _) = start("login", 1.0);
    let json = ("Content-Type", "application/json");
    for (body, code) in [
        (
            br#"{"user": "lt.rossi", "password": "wrong-pass"}"#.to_vec(),
            401,
        ),
        (
            br#"{"user": "nobody", "password": "rossi-pass-1"}"#.to_vec(),
            401,
        ),
        (br#"{"user": "lt.rossi"}"#.to_vec(), 400),
        (b"user=lt.rossi".to_vec(), 400),
        (vec![b'{'; 20_000], 413),
    ] {
        let r = http(addr, "POST", "/api/login", &[json], &body);
        assert_eq!(r.status, code, "{r:?}");
        assert!(!r.headers.to_lowercase().contains("set-cookie"), "{r:?}");
    }
    let (cookie, csrf) = login(addr, OPERATOR);
    assert!(cookie.starts_with("gs_session="));
    let r = http(
        addr,
        "POST",
        "/api/logout",
        &[("Cookie", &cookie), ("X-CSRF-Token", &csrf)],
        b"",
    );
    assert_eq!(r.status, 204);
    assert_eq!(
        http(addr, "GET", "/api/state", &[("Cookie", &cookie)], b"").status,
        401
    );
}

#[test]
fn a_compromised_workers_safety_interventions_reach_the_record_view() {
    let (addr, _) = start_with("safety", 20.0, scenario::COMPROMISED_UAV1);
    let (op, csrf) = login(addr, OPERATOR);
    let id = threat(addr, &op);
    let r = approve(addr, &op, &csrf, id);
    assert_eq!(r.status, 200, "{r:?}");
    let ev = http(addr, "GET", "/api/events?limit=1", &[("Cookie", &op)], b"").json();
    let safety = ev["safety"].as_array().expect("safety list");
    assert!(!safety.is_empty(), "{ev}");
    assert!(safety.iter().all(|s| s["vehicle"] == "uav-1"), "{safety:?}");
    assert!(safety.iter().any(|s| s["action"] == "CUT"), "{safety:?}");
    // The cut vehicle shows CUT, not the task it was given, and the alert list says so.
    let map = http(addr, "GET", "/api/map", &[("Cookie", &op)], b"").json();
    let uav1 = map["vehicles"]
        .as_array()
        .and_then(|v| v.iter().find(|v| v["id"] == "uav-1"))
        .expect("uav-1 on the map");
    assert_eq!(uav1["mode"], "CUT", "{uav1}");
    // uav-2 flies its shadowing task: it leaves its base as its executor's flight says.
    let t = std::time::Instant::now();
    loop {
        let map = http(addr, "GET", "/api/map", &[("Cookie", &op)], b"").json();
        let uav2 = map["vehicles"]
            .as_array()
            .and_then(|v| v.iter().find(|v| v["id"] == "uav-2").cloned())
            .expect("uav-2 on the map");
        if uav2["pos"][1].as_f64() > Some(-250.0) {
            assert!(uav2["pos"][2].as_f64() > Some(10.0), "{uav2}");
            break;
        }
        assert!(t.elapsed() < std::time::Duration::from_secs(20), "{uav2}");
        std::thread::sleep(std::time::Duration::from_millis(300));
    }
    let alerts = http(addr, "GET", "/api/alerts", &[("Cookie", &op)], b"").json();
    assert!(
        alerts.as_array().is_some_and(|a| a
            .iter()
            .any(|a| a["action"] == "CUT" && a["level"] == "alarm")),
        "{alerts}"
    );
}

#[test]
fn an_operator_pauses_steps_and_resumes_the_live_node_and_a_viewer_cannot() {
    let (addr, _) = start("control", 1.0);
    let (op, csrf) = login(addr, OPERATOR);
    let (viewer, vcsrf) = login(addr, VIEWER);
    let control = |cookie: &str, csrf: &str, action: &str| {
        http(
            addr,
            "POST",
            "/api/control",
            &[
                ("Content-Type", "application/json"),
                ("Cookie", cookie),
                ("X-CSRF-Token", csrf),
            ],
            format!(r#"{{"action": "{action}"}}"#).as_bytes(),
        )
    };
    assert_eq!(control(&viewer, &vcsrf, "pause").status, 403);
    assert_eq!(control(&op, "wrong", "pause").status, 403);
    assert_eq!(control(&op, &csrf, "rewind").status, 400);
    let paused = control(&op, &csrf, "pause");
    assert_eq!(paused.status, 200, "{paused:?}");
    assert_eq!(paused.json()["paused"], true);
    let state = || http(addr, "GET", "/api/state", &[("Cookie", &op)], b"").json();
    let before = state();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let still = state();
    assert_eq!(before["clock"], still["clock"], "the clock stands still");
    assert_eq!(before["events"], still["events"]);
    // A step feeds exactly the next sensor report, and the clock moves to it.
    let next = still["next_report"].as_f64().expect("a report is due");
    let stepped = control(&op, &csrf, "step").json();
    assert_eq!(stepped["paused"], true);
    let after = state();
    assert!(
        after["events"].as_u64() > still["events"].as_u64(),
        "{after}"
    );
    assert!(after["clock"].as_f64() >= Some(next), "{after}");
    assert_ne!(after["next_report"], still["next_report"]);
    let resumed = control(&op, &csrf, "resume").json();
    assert_eq!(resumed["paused"], false);
    std::thread::sleep(std::time::Duration::from_millis(1200));
    assert!(state()["clock"].as_f64() > after["clock"].as_f64());
}

#[test]
fn an_unanswered_threat_expires_as_a_visible_recorded_not_answered_decision() {
    // ConfirmedThreats live 300 s: at 100 simulated seconds a second, three.
    let (addr, dir) = start("unanswered", 100.0);
    let (op, _) = login(addr, OPERATOR);
    let id = threat(addr, &op);
    let t = std::time::Instant::now();
    let missed = loop {
        let ev = http(addr, "GET", "/api/events?limit=1", &[("Cookie", &op)], b"").json();
        if let Some(d) = ev["decisions"]
            .as_array()
            .and_then(|ds| ds.iter().find(|d| d["threat"] == id).cloned())
        {
            break d;
        }
        assert!(t.elapsed() < std::time::Duration::from_secs(30), "{ev}");
        std::thread::sleep(std::time::Duration::from_millis(200));
    };
    assert_eq!(missed["decision"], "not answered", "{missed}");
    assert!(http(addr, "GET", "/api/queue", &[("Cookie", &op)], b"")
        .json()
        .as_array()
        .is_some_and(Vec::is_empty));
    // In the store too, as the console's act: a consistent copy read back.
    let copy = dir.join("copy.db");
    store::copy(&dir.join("console.db"), &copy).expect("copied");
    let agents = store::Store::read(&copy)
        .expect("reads")
        .entries(Some("agent"))
        .expect("entries");
    assert!(
        agents.iter().any(
            |e| e.body.contains("not_answered") && e.body.contains(&format!("\"threat\":{id}"))
        ),
        "{agents:?}"
    );
}

#[test]
fn the_record_filters_by_token_mission_time_and_kind_and_pages_back() {
    let (addr, _) = start("filters", 10.0);
    let (op, csrf) = login(addr, OPERATOR);
    let id = threat(addr, &op);
    let r = approve(addr, &op, &csrf, id);
    assert_eq!(r.status, 200, "{r:?}");
    let mission = r.json()["missions"][0]
        .as_str()
        .expect("a mission")
        .to_string();
    let get = |q: &str| {
        http(
            addr,
            "GET",
            &format!("/api/events?{q}"),
            &[("Cookie", &op)],
            b"",
        )
        .json()
    };
    let all = get("limit=500");
    let total = all["total"].as_u64().expect("total");
    // The page's own request: an empty kind and an empty search mean everything.
    assert_eq!(get("q=&kind=&limit=500")["total"], total);
    let by_token = get(&format!("token={id}&limit=500"));
    let evs = by_token["events"].as_array().expect("events");
    assert!(!evs.is_empty() && (evs.len() as u64) < total);
    assert!(
        evs.iter().all(|e| e.to_string().contains(&format!("{id}"))),
        "{by_token}"
    );
    let by_mission = get(&format!("mission={mission}"));
    assert!(by_mission["total"].as_u64() > Some(0), "{by_mission}");
    // Exact, never a prefix: one digit more matches nothing.
    assert_eq!(get(&format!("mission={mission}0"))["total"], 0);
    let window = get("from=10&to=12&limit=500");
    assert!(window["events"]
        .as_array()
        .expect("events")
        .iter()
        .all(|e| (10.0..=12.0).contains(&e["t"].as_f64().unwrap_or(-1.0))));
    let fired = get("kind=fired&limit=500");
    assert!(fired["events"]
        .as_array()
        .expect("events")
        .iter()
        .all(|e| e["kind"] == "fired"));
    // Pages: newest first, `before` continues where the last page ended, no overlap.
    let p1 = get("limit=5");
    let before = p1["before"].as_u64().expect("more pages");
    let p2 = get(&format!("limit=5&before={before}"));
    let seqs = |p: &serde_json::Value| -> Vec<u64> {
        p["events"]
            .as_array()
            .expect("events")
            .iter()
            .filter_map(|e| e["seq"].as_u64())
            .collect()
    };
    let (a, b) = (seqs(&p1), seqs(&p2));
    assert_eq!((a.len(), b.len()), (5, 5));
    assert!(
        a.windows(2).all(|w| w[0] > w[1]) && a[4] > b[0],
        "{a:?} {b:?}"
    );
}

#[test]
fn a_threat_is_decided_once_and_an_approval_the_net_cannot_use_says_so() {
    // At 100 simulated seconds a second, the threat outlives t6's 120-s window.
    let (addr, _) = start("late", 100.0);
    let (op, csrf) = login(addr, OPERATOR);
    let id = threat(addr, &op);
    std::thread::sleep(std::time::Duration::from_millis(1600));
    let r = decide(
        addr,
        &op,
        &csrf,
        id,
        br#"{"decision": "approve", "reason": "late"}"#,
    );
    assert_eq!(r.status, 200, "{r:?}");
    let d = r.json();
    assert!(d["missions"].as_array().is_some_and(Vec::is_empty), "{d}");
    assert!(
        d["unused"].as_str().is_some_and(|u| u.contains("t6")),
        "{d}"
    );
    let again = decide(
        addr,
        &op,
        &csrf,
        id,
        br#"{"decision": "deny", "reason": "changed my mind"}"#,
    );
    assert_eq!(again.status, 409, "{again:?}");
    assert!(again.body.contains("decided already"), "{}", again.body);
}

/// Outside review: a cookie header with one non-ASCII byte, or a `gs_session` planted ahead
/// of the real one (a browser sends every server's cookies on 127.0.0.1, whatever the port),
/// locked the operator out. The real session is found among them; none of them alone logs
/// anyone in.
#[test]
fn a_planted_or_non_ascii_cookie_neither_locks_the_operator_out_nor_logs_anyone_in() {
    let (addr, _) = start("cookies", 20.0);
    let (cookie, _) = login(addr, OPERATOR);
    let status =
        |header: &str| http(addr, "GET", "/api/session", &[("Cookie", header)], b"").status;
    assert_eq!(status(&cookie), 200);
    assert_eq!(
        status(&format!("a=é; {cookie}")),
        200,
        "a non-ASCII neighbour"
    );
    assert_eq!(
        status(&format!("gs_session=0000; {cookie}")),
        200,
        "a planted session first"
    );
    assert_eq!(status(&format!("{cookie}; gs_session=0000")), 200);
    assert_eq!(status("gs_session=0000; a=é"), 401);
    assert_eq!(status("gs_session=; gs_session=\"\""), 401);
    assert_eq!(status("x=\"gs_session=0000\""), 401);
    let bare = cookie.trim_start_matches("gs_session=");
    assert_eq!(status(bare), 401, "the id without its name is no session");
}
