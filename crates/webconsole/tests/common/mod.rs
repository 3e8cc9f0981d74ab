//! A console on a free loopback port, with an operator and a viewer, and a plain HTTP/1.1
//! client (no client crate: these requests are what a browser or a script would send).

#![allow(dead_code)]

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::PathBuf;

pub const OPERATOR: (&str, &str) = ("lt.rossi", "rossi-pass-1");
pub const VIEWER: (&str, &str) = ("watch", "watch-pass-1");
pub const ENGINEER: (&str, &str) = ("eng.bruni", "bruni-pass-1");

pub fn start(tag: &str, speed: f64) -> (SocketAddr, PathBuf) {
    start_with(tag, speed, &[])
}

pub fn start_with(tag: &str, speed: f64, faults: scenario::FaultPlan) -> (SocketAddr, PathBuf) {
    start_custom(tag, speed, faults, |_| {})
}

/// A console whose configuration the test adjusts first (limits, login policy, inputs).
pub fn start_custom(
    tag: &str,
    speed: f64,
    faults: scenario::FaultPlan,
    edit: impl FnOnce(&mut webconsole::ConsoleConfig),
) -> (SocketAddr, PathBuf) {
    let dir = std::env::temp_dir().join(format!("gswarm-console-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let users = dir.join("users.toml");
    webconsole::users::Users::add(
        &users,
        OPERATOR.0,
        webconsole::users::Role::Operator,
        OPERATOR.1,
    )
    .expect("operator");
    webconsole::users::Users::add(&users, VIEWER.0, webconsole::users::Role::Viewer, VIEWER.1)
        .expect("viewer");
    webconsole::users::Users::add(
        &users,
        ENGINEER.0,
        webconsole::users::Role::Engineer,
        ENGINEER.1,
    )
    .expect("engineer");
    let mut cfg = webconsole::ConsoleConfig {
        listen: "127.0.0.1:0".parse().expect("addr"),
        db: dir.join("console.db"),
        users,
        keys_dir: dir.join("keys"),
        speed,
        secure_cookies: true,
        faults,
        key_valid: (authority::Utc(0), authority::Utc::END),
        inputs: None,
        limits: webconsole::http::Limits::default(),
        logins: webconsole::throttle::Policy::default(),
        replay: false,
        tak: None,
    };
    edit(&mut cfg);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let r = webconsole::serve(cfg, |a| {
            let _ = tx.send(a);
        });
        eprintln!("console ended: {r:?}");
    });
    let addr = rx
        .recv_timeout(std::time::Duration::from_secs(120))
        .expect("console started");
    (addr, dir)
}

#[derive(Debug)]
pub struct Reply {
    pub status: u16,
    pub headers: String,
    pub body: String,
}

impl Reply {
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_str(&self.body).unwrap_or(serde_json::Value::Null)
    }

    /// The first cookie this reply sets whose `name=value` starts with `prefix`.
    pub fn cookie(&self, prefix: &str) -> Option<String> {
        self.headers
            .lines()
            .filter_map(|l| {
                l.strip_prefix("set-cookie: ")
                    .or_else(|| l.strip_prefix("Set-Cookie: "))
            })
            .find(|c| c.starts_with(prefix))
            .and_then(|c| c.split(';').next())
            .map(str::to_string)
    }
}

pub fn http(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &[u8],
) -> Reply {
    let mut s = TcpStream::connect(addr).expect("connect");
    let mut req = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Length: {}\r\n",
        body.len()
    );
    for (k, v) in headers {
        req.push_str(&format!("{k}: {v}\r\n"));
    }
    req.push_str("\r\n");
    s.write_all(req.as_bytes()).expect("write");
    let _ = s.write_all(body);
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    let text = String::from_utf8_lossy(&out).into_owned();
    let (head, body) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    Reply {
        status,
        headers: head.to_string(),
        body: body.to_string(),
    }
}

/// One log-in attempt, as the page sends it.
pub fn login_attempt(addr: SocketAddr, user: &str, password: &str) -> Reply {
    let body = serde_json::json!({"user": user, "password": password}).to_string();
    http(
        addr,
        "POST",
        "/api/login",
        &[("Content-Type", "application/json")],
        body.as_bytes(),
    )
}

/// One log-in attempt; its status.
pub fn guess(addr: SocketAddr, user: &str, password: &str) -> u16 {
    login_attempt(addr, user, password).status
}

/// An operator's decision on threat `id`, as the page sends it.
pub fn decide(addr: SocketAddr, cookie: &str, csrf: &str, id: u64, body: &[u8]) -> Reply {
    http(
        addr,
        "POST",
        &format!("/api/queue/{id}/decision"),
        &[
            ("Content-Type", "application/json"),
            ("Cookie", cookie),
            ("X-CSRF-Token", csrf),
        ],
        body,
    )
}

/// The approval every test gives ("ROE 3.2"); the status is the caller's to check.
pub fn approve(addr: SocketAddr, cookie: &str, csrf: &str, id: u64) -> Reply {
    decide(
        addr,
        cookie,
        csrf,
        id,
        br#"{"decision": "approve", "reason": "ROE 3.2"}"#,
    )
}

/// Logs in; returns the cookie header value and the CSRF token.
pub fn login(addr: SocketAddr, who: (&str, &str)) -> (String, String) {
    let r = login_attempt(addr, who.0, who.1);
    assert_eq!(r.status, 200, "{r:?}");
    let cookie = r.cookie("").expect("a session cookie");
    (cookie, r.json()["csrf"].as_str().expect("csrf").to_string())
}

/// Waits until the queue holds a ConfirmedThreat; returns its token id.
pub fn threat(addr: SocketAddr, cookie: &str) -> u64 {
    for _ in 0..600 {
        let q = http(addr, "GET", "/api/queue", &[("Cookie", cookie)], b"").json();
        if let Some(id) = q.get(0).and_then(|t| t["id"].as_u64()) {
            return id;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    panic!("no ConfirmedThreat appeared");
}

pub const LIVE: usize = 50_000;

/// 50,000 radar reports of slow surface contacts (no transition takes them), each its own
/// track, live for ten minutes (the longest a radar report may live in the coastal net).
pub fn contacts(n: usize) -> String {
    (0..n)
        .map(|i| {
            let (e, north) = (-6000.0 + (i % 120) as f64 * 100.0, 500.0 + (i / 120) as f64 * 20.0);
            format!(
                r#"{{"at": 0.5, "token": {{"label": "RadarTrack", "topics": ["sensor/radar"], "source": "radar/coastal-1", "confidence": 0.8, "t": 0.5, "ttl_s": 600, "payload": {{"track_id": "sea-{i}", "altitude_m": 1.0, "speed_mps": 4.0, "range_m": 3000.0, "azimuth_deg": 10.0, "pos": {{"$pos": [{e}, {north}, 1.0]}}}}}}}}"#
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}
