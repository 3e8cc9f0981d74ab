//! TLS with client certificates, as real TAK servers require, against `taky` with
//! `client_cert_required` and a `pytak` client with its own certificate: the event arrives
//! field by field; a node whose certificate another CA signed is refused by the server, and
//! the feed says so (under TLS 1.3 after its first write, which never arrives).

use bridges::cot::{Account, Entity, Site};
use std::time::{Duration, Instant};
use tak::target::TlsFiles;
use tak::{Feed, Target};
use testkit::taky::{certificates, Client, Server, ServerTls};

fn files(dir: &std::path::Path, who: &str) -> TlsFiles {
    TlsFiles {
        ca: dir.join("ca.crt"),
        cert: dir.join(format!("{who}.crt")),
        key: dir.join(format!("{who}.key")),
    }
}

fn next_event(c: &Client, uid: &str, limit: Duration) -> Option<serde_json::Value> {
    let until = Instant::now() + limit;
    while let Some(left) = until.checked_duration_since(Instant::now()) {
        let line = c.lines.recv_timeout(left).ok()?;
        let v: serde_json::Value = serde_json::from_str(&line).ok()?;
        if v["uid"] == uid {
            return Some(v);
        }
    }
    None
}

#[test]
fn the_feed_reaches_a_tls_tak_server_with_its_client_certificate_and_a_stranger_is_refused() {
    let dir = testkit::scratch("tak", "tls");
    certificates(&dir);
    let other = dir.join("other");
    std::fs::create_dir_all(&other).expect("dir");
    certificates(&other);
    let server = Server::start(
        &dir,
        Some(&ServerTls {
            ca: dir.join("ca.crt"),
            cert: dir.join("server.crt"),
            key: dir.join("server.key"),
        }),
    );
    let url = format!("ssl://127.0.0.1:{}", server.port);
    let client = Client::start(
        &format!("tls://127.0.0.1:{}", server.port),
        Some([
            &dir.join("ca.crt"),
            &dir.join("client.crt"),
            &dir.join("client.key"),
        ]),
    );
    let connected = client
        .lines
        .recv_timeout(Duration::from_secs(20))
        .expect("a line");
    assert!(connected.contains("connected"), "{connected}");
    let site = Site::new(tak::COASTAL, 1_800_000_000_000_000);
    let track = Entity::Track {
        track: "trk-tls".into(),
        affiliation: netspec::Affiliation::Hostile,
        pos: tbcspn::Position {
            e_m: 800.0,
            n_m: 2400.0,
            u_m: 120.0,
        },
        motion: None,
        t_s: 10.0,
        expiry_s: 3_600.0,
        account: Account {
            label: "ConfirmedThreat".into(),
            tokens: vec![9],
            ..Account::default()
        },
    };
    let e = bridges::cot::event_of(&track, &site);
    let feed = Feed::start(
        Target::parse(&url, Some(&files(&dir, "node"))).expect("target"),
        Duration::from_millis(100),
    )
    .expect("feed");
    feed.offer(std::slice::from_ref(&e), site.utc_us(11.0));
    let got = next_event(&client, "gswarm.track.trk-tls", Duration::from_secs(10))
        .unwrap_or_else(|| panic!("nothing arrived over TLS: {:?}", feed.stats()));
    assert_eq!(got["type"], "a-h-A");
    assert_eq!(
        got["stale"],
        bridges::cot::utc_text(e.stale_us).replace(".000000Z", ".000Z")
    );
    assert!(
        (got["lat"].as_f64().unwrap_or(0.0) - e.point.lat).abs() < 1e-5,
        "{got}"
    );
    assert_eq!(got["gswarm"]["tokens"], "9");
    assert!(feed.stats().connected);
    // A node with a certificate another CA signed (and trusting that CA): the server refuses
    // the handshake, the feed keeps trying and counts the failures; nothing arrives.
    let stranger = Feed::start(
        Target::parse(
            &url,
            Some(&TlsFiles {
                ca: dir.join("ca.crt"),
                ..files(&other, "node")
            }),
        )
        .expect("target"),
        Duration::from_millis(100),
    )
    .expect("feed");
    let mut e2 = e.clone();
    e2.uid = "gswarm.track.stranger".into();
    stranger.offer(&[e2], site.utc_us(11.0));
    assert!(next_event(&client, "gswarm.track.stranger", Duration::from_secs(3)).is_none());
    let s = stranger.stats();
    let alert = s.last_error.as_deref().unwrap_or("");
    assert!(
        !s.connected && s.failures > 0 && alert.contains("alert"),
        "{s:?}"
    );
}

#[test]
fn a_server_that_dribbles_its_handshake_cannot_hold_the_feed_or_the_node() {
    let dir = testkit::scratch("tak", "dribble");
    certificates(&dir);
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let url = format!("ssl://{}", l.local_addr().expect("addr"));
    std::thread::spawn(move || {
        // Reads the ClientHello, announces a 16 KiB handshake record, then a byte a second.
        while let Ok((mut s, _)) = l.accept() {
            std::thread::spawn(move || {
                let mut hello = [0u8; 512];
                let _ = std::io::Read::read(&mut s, &mut hello);
                let _ = std::io::Write::write_all(&mut s, &[0x16, 0x03, 0x03, 0x40, 0x00]);
                for _ in 0..30 {
                    std::thread::sleep(Duration::from_millis(500));
                    if std::io::Write::write_all(&mut s, &[0]).is_err() {
                        return;
                    }
                }
            });
        }
    });
    let feed = Feed::start(
        Target::parse(&url, Some(&files(&dir, "node"))).expect("target"),
        Duration::from_millis(100),
    )
    .expect("feed");
    let t = Instant::now();
    while feed.stats().failures == 0 {
        assert!(t.elapsed() < Duration::from_secs(5), "{:?}", feed.stats());
        std::thread::sleep(Duration::from_millis(20));
    }
    let why = feed.stats().last_error.unwrap_or_default();
    assert!(why.contains("did not finish in time"), "{why}");
    // And a node that ends lets its feed go at once (within a handshake's deadline).
    let t = Instant::now();
    drop(feed);
    assert!(t.elapsed() < Duration::from_secs(3), "{:?}", t.elapsed());
}
