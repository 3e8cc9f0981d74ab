//! The console stays up when attacked from this machine: half-open and idle sockets are timed
//! out and capped, password guessing locks out (for known and unknown names alike) without
//! slowing anyone else, a foreign `Host` is refused, every answer carries its security
//! headers, and the files it writes are its owner's only.
//!
//! Timings here are bounds on liveness (a request answered at all within seconds), never
//! speed claims: `cargo bench -p webconsole --bench load` measures the latencies.

mod common;
use common::*;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

fn raw(addr: std::net::SocketAddr, request: &str) -> String {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(20)))
        .expect("timeout");
    s.write_all(request.as_bytes()).expect("write");
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    String::from_utf8_lossy(&out).into_owned()
}

#[test]
fn every_answer_carries_its_security_headers_and_a_foreign_host_is_refused() {
    let (addr, _) = start("headers", 1.0);
    for path in ["/", "/console.js", "/api/state", "/api/nothing"] {
        let r = http(addr, "GET", path, &[], b"");
        let h = r.headers.to_ascii_lowercase();
        for want in [
            "content-security-policy: default-src 'none'; script-src 'self'",
            "frame-ancestors 'none'",
            "x-frame-options: deny",
            "x-content-type-options: nosniff",
            "referrer-policy: no-referrer",
        ] {
            assert!(h.contains(want), "{path} lacks {want}: {h}");
        }
    }
    // DNS rebinding: a page served elsewhere under a name that resolves to 127.0.0.1.
    let r = raw(
        addr,
        "GET /api/state HTTP/1.1\r\nHost: evil.example:8080\r\nConnection: close\r\n\r\n",
    );
    assert!(r.starts_with("HTTP/1.1 421"), "{r}");
    let port = addr.port();
    let r = raw(
        addr,
        &format!("GET / HTTP/1.1\r\nHost: localhost:{port}\r\nConnection: close\r\n\r\n"),
    );
    assert!(r.starts_with("HTTP/1.1 200"), "{r}");
}

#[test]
fn half_open_and_idle_connections_are_closed_and_capped() {
    let (addr, _) = start_custom("timeouts", 1.0, &[], |c| {
        c.limits.header_read = Duration::from_secs(1);
        c.limits.connections = 64;
    });
    // Half a request: the server closes it once the header-read timeout passes.
    let mut half = TcpStream::connect(addr).expect("connect");
    half.write_all(b"GET /api/state HTTP/1.1\r\nHost: x")
        .expect("write");
    half.set_read_timeout(Some(Duration::from_secs(15)))
        .expect("timeout");
    let t = Instant::now();
    let mut buf = [0u8; 512];
    let n = half.read(&mut buf).unwrap_or(0);
    assert!(
        t.elapsed() < Duration::from_secs(10),
        "a half-open connection stayed open {:?}",
        t.elapsed()
    );
    assert!(
        n == 0 || String::from_utf8_lossy(&buf[..n]).contains("408"),
        "{:?}",
        String::from_utf8_lossy(&buf[..n])
    );
    // A keep-alive connection left idle after one answer is closed too.
    let mut idle = TcpStream::connect(addr).expect("connect");
    idle.write_all(format!("GET /console.css HTTP/1.1\r\nHost: {addr}\r\n\r\n").as_bytes())
        .expect("write");
    idle.set_read_timeout(Some(Duration::from_secs(15)))
        .expect("timeout");
    let mut got = Vec::new();
    let t = Instant::now();
    loop {
        match idle.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => got.extend_from_slice(&buf[..n]),
        }
    }
    assert!(String::from_utf8_lossy(&got).starts_with("HTTP/1.1 200"));
    assert!(
        t.elapsed() < Duration::from_secs(10),
        "idle for {:?}",
        t.elapsed()
    );
    // A body that stalls: headers complete, then one byte of 16,000. Closed with a 408 once
    // the deadline passes, like a header that stalls.
    let mut body = TcpStream::connect(addr).expect("connect");
    body.write_all(
        format!("POST /api/login HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: 16000\r\n\r\n{{").as_bytes(),
    )
    .expect("write");
    body.set_read_timeout(Some(Duration::from_secs(15)))
        .expect("timeout");
    let t = Instant::now();
    let mut got = Vec::new();
    let _ = body.read_to_end(&mut got);
    assert!(
        t.elapsed() < Duration::from_secs(10),
        "a stalled body held {:?}",
        t.elapsed()
    );
    assert!(
        String::from_utf8_lossy(&got).starts_with("HTTP/1.1 408"),
        "{}",
        String::from_utf8_lossy(&got)
    );
    // At the cap, sockets that never sent a request are shed for new ones, oldest first: an
    // operator gets in at once while they hold every slot, and keeps getting in.
    let held: Vec<TcpStream> = (0..80)
        .filter_map(|_| TcpStream::connect(addr).ok())
        .collect();
    std::thread::sleep(Duration::from_millis(300));
    for _ in 0..5 {
        let t = Instant::now();
        assert_eq!(http(addr, "GET", "/", &[], b"").status, 200);
        assert!(t.elapsed() < Duration::from_secs(5), "{:?}", t.elapsed());
    }
    let mut closed = 0;
    for s in &held {
        s.set_read_timeout(Some(Duration::from_millis(50)))
            .expect("timeout");
        let mut b = [0u8; 1];
        if matches!((&*s).read(&mut b), Ok(0)) {
            closed += 1;
        }
    }
    assert!(closed >= 16, "only {closed} of 80 closed over a cap of 64");
}

#[test]
fn password_guessing_locks_the_account_and_the_address_alike_for_unknown_names() {
    let (addr, _) = start("lockout", 1.0);
    for i in 0..5 {
        assert_eq!(guess(addr, OPERATOR.0, "wrong-password"), 401, "guess {i}");
    }
    // Locked: even the right password is refused now, and nothing is hashed for it.
    assert_eq!(guess(addr, OPERATOR.0, OPERATOR.1), 429);
    // An unknown name locks exactly as a known one does: the answers say nothing of which
    // names exist.
    for _ in 0..5 {
        assert_eq!(guess(addr, "nobody-here", "wrong-password"), 401);
    }
    assert_eq!(guess(addr, "nobody-here", "wrong-password"), 429);
    // The address has 10 failures; ten more over other names lock it for every account.
    for i in 0..10 {
        assert_eq!(guess(addr, &format!("n{i}"), "wrong-password"), 401);
    }
    let r = login_attempt(addr, VIEWER.0, VIEWER.1);
    assert_eq!(r.status, 429, "{r:?}");
    assert!(r.body.contains("this address"), "{}", r.body);
}

#[test]
fn a_browser_that_logged_in_before_is_not_shut_out_by_a_guessing_neighbour() {
    let (addr, _) = start("device", 1.0);
    // The operator's browser logged in once: it holds a device cookie.
    let first = login_attempt(addr, VIEWER.0, VIEWER.1);
    assert_eq!(first.status, 200);
    let device = first.cookie("gs_device=").expect("a device cookie");
    // A process on this machine (the same address) locks 127.0.0.1 guessing at names.
    for i in 0..20 {
        guess(addr, &format!("nobody-{i}"), "wrong-password");
    }
    assert_eq!(guess(addr, VIEWER.0, VIEWER.1), 429);
    let with = |cookie: &str, password: &str| {
        let body = serde_json::json!({"user": VIEWER.0, "password": password}).to_string();
        http(
            addr,
            "POST",
            "/api/login",
            &[("Content-Type", "application/json"), ("Cookie", cookie)],
            body.as_bytes(),
        )
        .status
    };
    assert_eq!(with(&device, VIEWER.1), 200, "the known browser gets in");
    // For its own account only, and five wrong passwords from it end its trust.
    let other = serde_json::json!({"user": OPERATOR.0, "password": OPERATOR.1}).to_string();
    let r = http(
        addr,
        "POST",
        "/api/login",
        &[("Content-Type", "application/json"), ("Cookie", &device)],
        other.as_bytes(),
    );
    assert_eq!(r.status, 429, "{r:?}");
    for _ in 0..5 {
        assert_eq!(with(&device, "wrong-password"), 401);
    }
    assert_eq!(with(&device, VIEWER.1), 429);
}

#[test]
fn refusals_are_json_with_their_headers_and_an_origin_must_be_text() {
    let (addr, _) = start("refusals", 1.0);
    let (op, csrf) = login(addr, OPERATOR);
    for (method, path, body) in [
        ("GET", "/api/events?limit=abc", &b""[..]),
        ("GET", "/api/places/radar_obs?offset=-1", b""),
        ("PUT", "/api/state", b""),
        ("POST", "/api/control", &[b'x'; 20_000][..]),
    ] {
        let r = http(
            addr,
            method,
            path,
            &[("Cookie", &op), ("X-CSRF-Token", &csrf)],
            body,
        );
        assert!(r.status >= 400, "{path}: {r:?}");
        assert!(r.json()["error"].is_string(), "{method} {path}: {}", r.body);
        assert!(
            r.headers
                .to_ascii_lowercase()
                .contains("x-content-type-options: nosniff"),
            "{path}"
        );
    }
    let mut s = TcpStream::connect(addr).expect("connect");
    let body = br#"{"action": "pause"}"#;
    let mut req = format!(
        "POST /api/control HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Type: application/json\r\nCookie: {op}\r\nX-CSRF-Token: {csrf}\r\nContent-Length: {}\r\nOrigin: http://",
        body.len()
    )
    .into_bytes();
    req.extend_from_slice(&[0xe9, 0x76, 0x69, 0x6c]);
    req.extend_from_slice(b"\r\n\r\n");
    req.extend_from_slice(body);
    s.write_all(&req).expect("write");
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    assert!(
        String::from_utf8_lossy(&out).starts_with("HTTP/1.1 403"),
        "{}",
        String::from_utf8_lossy(&out)
    );
}

#[test]
fn an_operator_is_served_and_approves_while_2000_sockets_hang_and_six_loops_guess() {
    let (addr, _) = start("siege", 10.0);
    let (op, csrf) = login(addr, OPERATOR);
    let mut hung = Vec::new();
    for _ in 0..2000 {
        if let Ok(mut s) = TcpStream::connect(addr) {
            let _ = s.write_all(b"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ");
            hung.push(s);
        }
    }
    assert!(hung.len() >= 1900, "only {} sockets opened", hung.len());
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let guessers: Vec<_> = (0..6u32)
        .map(|k| {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let mut codes = std::collections::BTreeMap::<u16, u32>::new();
                let mut n = 0;
                // Until the operator is done, and at least until this loop is locked out.
                let t = Instant::now();
                while !stop.load(std::sync::atomic::Ordering::Relaxed)
                    || (!codes.contains_key(&429) && t.elapsed() < Duration::from_secs(120))
                {
                    let user = if k.is_multiple_of(2) {
                        OPERATOR.0.to_string()
                    } else {
                        format!("guess-{k}-{n}")
                    };
                    *codes
                        .entry(guess(addr, &user, &format!("try-{n}")))
                        .or_default() += 1;
                    n += 1;
                }
                codes
            })
        })
        .collect();
    // The operator polls and decides, all answered.
    let id = threat(addr, &op);
    for _ in 0..50 {
        assert_eq!(
            http(addr, "GET", "/api/state", &[("Cookie", &op)], b"").status,
            200
        );
    }
    let r = decide(
        addr,
        &op,
        &csrf,
        id,
        br#"{"decision": "approve", "reason": "ROE 3.2 under siege"}"#,
    );
    assert_eq!(r.status, 200, "{r:?}");
    assert!(!r.json()["missions"]
        .as_array()
        .expect("missions")
        .is_empty());
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    for g in guessers {
        let codes = g.join().expect("guesser");
        // Every loop ends locked out: most of its tries were refused before any hashing.
        assert!(codes.contains_key(&429), "never locked out: {codes:?}");
        assert!(!codes.contains_key(&200), "{codes:?}");
    }
    drop(hung);
}

#[cfg(unix)]
#[test]
fn users_and_keys_are_written_for_their_owner_only_and_a_bad_name_writes_nothing() {
    use std::os::unix::fs::PermissionsExt;
    use webconsole::users::{Role, Users};
    let dir = std::env::temp_dir().join(format!("gswarm-users-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("users.toml");
    Users::add(&path, "lt.rossi", Role::Operator, "rossi-pass-1").expect("added");
    let mode =
        |p: &std::path::Path| std::fs::metadata(p).expect("meta").permissions().mode() & 0o777;
    assert_eq!(mode(&path), 0o600);
    let before = std::fs::read_to_string(&path).expect("read");
    for bad in ["<img src=x>", "", "../etc", ".hidden", &"x".repeat(65)] {
        assert!(
            Users::add(&path, bad, Role::Operator, "long-enough-1").is_err(),
            "{bad:?}"
        );
    }
    assert_eq!(std::fs::read_to_string(&path).expect("read"), before);
    assert!(Users::load(&path).is_ok(), "the file still loads");
    // A link planted where the file is: refused, neither read nor written through.
    let target = dir.join("elsewhere.toml");
    std::fs::write(&target, "").expect("target");
    let linked = dir.join("linked.toml");
    std::os::unix::fs::symlink(&target, &linked).expect("symlink");
    let e = Users::add(&linked, "watch", Role::Viewer, "watch-pass-1").expect_err("refused");
    assert!(e.to_string().contains("symbolic link"), "{e}");
    assert!(Users::load(&linked).is_err());
    assert_eq!(std::fs::read_to_string(&target).expect("read"), "");
    // The console's operator keys too, in a directory only their owner may write.
    let (_, dir) = start("keys", 1.0);
    let key = dir.join("keys").join(format!("{}.key", OPERATOR.0));
    assert_eq!(mode(&key), 0o600);
    assert_eq!(mode(&dir.join("keys")), 0o700);
    assert_eq!(mode(&dir.join("users.toml")), 0o600);
    // A key someone else could have planted or read, or a keys directory that is a link, is
    // refused: the console does not start with it.
    let serve = |keys: std::path::PathBuf, tag: &str| {
        let d = std::env::temp_dir().join(format!("gswarm-planted-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("dir");
        let users = d.join("users.toml");
        Users::add(&users, OPERATOR.0, Role::Operator, OPERATOR.1).expect("added");
        webconsole::serve(
            webconsole::ConsoleConfig {
                listen: "127.0.0.1:0".parse().expect("addr"),
                db: d.join("c.db"),
                users,
                keys_dir: keys,
                speed: 1.0,
                secure_cookies: true,
                faults: &[],
                key_valid: (authority::Utc(0), authority::Utc::END),
                inputs: None,
                limits: webconsole::http::Limits::default(),
                logins: webconsole::throttle::Policy::default(),
                replay: false,
                tak: None,
            },
            |_| panic!("served with a planted key"),
        )
        .expect_err("refused")
        .to_string()
    };
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o666)).expect("chmod");
    let e = serve(dir.join("keys"), "mode");
    assert!(e.contains("lets others read or write it"), "{e}");
    let elsewhere =
        std::env::temp_dir().join(format!("gswarm-keys-elsewhere-{}", std::process::id()));
    std::fs::create_dir_all(&elsewhere).expect("dir");
    let link = std::env::temp_dir().join(format!("gswarm-keys-link-{}", std::process::id()));
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink(&elsewhere, &link).expect("symlink");
    let e = serve(link, "link");
    assert!(e.contains("symbolic link"), "{e}");
}
