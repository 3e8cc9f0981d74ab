//! `gswarm net propose | apply | diff` on a recording node's store (issue 26): an engineer
//! narrows t3's window between the radar and RF reports; the node resumes on the changed net
//! and dispatches the mission; `net diff` shows the change, `explain` the version each firing
//! ran under, `replay` re-checks it; a change proposed with an operator's key is refused and
//! recorded so; a track whose only token left at the change is retracted on TAK when the
//! node restarts, however fast its input runs.

mod common;
use common::gswarm;
use std::path::Path;

fn key(dir: &Path, id: &str, holder: &str) -> (String, String) {
    let path = dir.join(format!("{id}.key")).display().to_string();
    let (ok, out, err) = gswarm(&[
        "keys", "new", "--id", id, "--holder", holder, "--out", &path,
    ]);
    assert!(ok, "{err}");
    let public = out
        .lines()
        .find_map(|l| l.strip_prefix("public key "))
        .expect("public key")
        .to_string();
    (path, public)
}

fn entry(id: &str, holder: &str, public: &str, rights: &str) -> String {
    format!("\n[[key]]\nid = \"{id}\"\nholder = \"{holder}\"\npublic = \"{public}\"\n{rights}\nvalid_from = \"2020-01-01T00:00:00Z\"\nvalid_until = \"2100-01-01T00:00:00Z\"\n")
}

#[test]
fn an_engineers_change_applies_to_a_stored_node_and_an_operators_is_refused() {
    let dir = testkit::scratch("gswarm-net-change", "cli");
    let root = testkit::root();
    let (eng, eng_pub) = key(&dir, "eng-1", "engineer/eng.bianchi");
    let (op, op_pub) = key(&dir, "op-1", "operator/op.verdi");
    let registry = dir.join("registry.toml");
    let coastal = std::fs::read_to_string(root.join("nets/coastal.toml")).expect("net");
    std::fs::write(
        &registry,
        format!(
            "{}{}{}",
            std::fs::read_to_string(root.join("keys/registry.toml")).expect("registry"),
            entry(
                "eng-1",
                "engineer/eng.bianchi",
                &eng_pub,
                "mission_types = []\nnet_changes = true"
            ),
            entry(
                "op-1",
                "operator/op.verdi",
                &op_pub,
                "mission_types = [\"intercept\"]"
            ),
        ),
    )
    .expect("registry");
    let nominal =
        std::fs::read_to_string(root.join("scenarios/coastal/nominal.jsonl")).expect("events");
    // The feed up to the two radar reports (its comment line and two lines), then all of it.
    let first: String = nominal.lines().take(3).map(|l| format!("{l}\n")).collect();
    assert_eq!(
        first.lines().filter(|l| l.contains("RadarTrack")).count(),
        2
    );
    let (events_2, events_all) = (
        dir.join("first.jsonl"),
        root.join("scenarios/coastal/nominal.jsonl"),
    );
    std::fs::write(&events_2, first).expect("events");
    let db = dir.join("n.db").display().to_string();
    let node = |events: &Path| {
        gswarm(&[
            "node",
            "--db",
            &db,
            "--events",
            &events.display().to_string(),
            "--registry",
            &registry.display().to_string(),
            "--deployment",
            "guarded-swarms/case-study",
        ])
    };
    let (ok, _, err) = node(&events_2);
    assert!(ok, "{err}");
    // The engineer proposes t3 at 2 s; the node's store applies it after verifying.
    let narrowed = dir.join("narrowed.toml");
    std::fs::write(
        &narrowed,
        coastal.replacen(
            "window = { rule = \"expiry\", ths_s = 5.0 }",
            "window = { rule = \"expiry\", ths_s = 2.0 }",
            1,
        ),
    )
    .expect("net");
    let space = root
        .join("verify/coastal-schedule.toml")
        .display()
        .to_string();
    let propose = |k: &str, nonce: &str, out: &str| {
        gswarm(&[
            "net",
            "propose",
            "--key",
            k,
            "--db",
            &db,
            "--net",
            &narrowed.display().to_string(),
            "--space",
            &space,
            "--reason",
            "narrow t3 after the 24 Dec review",
            "--nonce",
            nonce,
            "--out",
            out,
        ])
    };
    let by_op = dir.join("by-op.json").display().to_string();
    let (ok, _, err) = propose(&op, "op-change", &by_op);
    assert!(ok, "{err}");
    let (ok, _, err) = gswarm(&[
        "net", "apply", "--db", &db, "--change", &by_op, "--space", &space,
    ]);
    assert!(!ok && err.contains("may not change the net"), "{err}");
    let change = dir.join("change.json").display().to_string();
    let (ok, _, err) = propose(&eng, "eng-change-1", &change);
    assert!(ok, "{err}");
    let (ok, out, err) = gswarm(&[
        "net", "apply", "--db", &db, "--change", &change, "--space", &space,
    ]);
    assert!(ok && out.contains("is now version 1"), "{out}{err}");
    // The same request twice: applied once.
    let (ok, _, err) = gswarm(&[
        "net", "apply", "--db", &db, "--change", &change, "--space", &space,
    ]);
    assert!(!ok && err.contains("another version of the net"), "{err}");
    // The node resumes on the changed net and dispatches the mission.
    let (ok, out, err) = node(&events_all);
    assert!(ok, "{err}");
    assert!(out.contains("dispatched M-trk-17-9"), "{out}{err}");
    let (ok, out, _) = gswarm(&["net", "diff", "--db", &db]);
    assert!(ok, "{out}");
    assert!(
        out.contains("applied as version 1") && out.contains("signed by engineer/eng.bianchi"),
        "{out}"
    );
    assert!(
        out.contains("-window = { rule = \"expiry\", ths_s = 5.0 }")
            && out.contains("+window = { rule = \"expiry\", ths_s = 2.0 }"),
        "{out}"
    );
    assert!(out.contains("refused: key \"op-1\""), "{out}");
    let (ok, out, err) = gswarm(&["explain", &db, "M-trk-17-9"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("by t3_candidate_target under version 1"),
        "{out}"
    );
    let (ok, out, err) = gswarm(&["replay", &db]);
    assert!(ok, "{out}{err}");
    assert!(out.contains("1 changes of the net re-checked"), "{out}");
}

/// The CoT events a plain TCP sink on 127.0.0.1 receives, as text, until the test drops it.
struct Sink {
    url: String,
    events: std::sync::Arc<std::sync::Mutex<Vec<String>>>,
}

fn sink() -> Sink {
    sink_on("127.0.0.1:0")
}

/// A sink listening on `addr`.
fn sink_on(addr: &str) -> Sink {
    use std::io::Read;
    let l = std::net::TcpListener::bind(addr).expect("bind");
    let url = format!("tcp://{}", l.local_addr().expect("addr"));
    let events = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let seen = events.clone();
    std::thread::spawn(move || {
        for conn in l.incoming() {
            let Ok(mut c) = conn else { return };
            let seen = seen.clone();
            std::thread::spawn(move || {
                let (mut buf, mut chunk) = (String::new(), [0u8; 8192]);
                while let Ok(n) = c.read(&mut chunk) {
                    if n == 0 {
                        return;
                    }
                    buf.push_str(&String::from_utf8_lossy(&chunk[..n]));
                    while let Some(i) = buf.find("</event>") {
                        let rest = buf.split_off(i + "</event>".len());
                        seen.lock()
                            .expect("sink")
                            .push(std::mem::replace(&mut buf, rest));
                    }
                }
            });
        }
    });
    Sink { url, events }
}

impl Sink {
    /// The attribute `name` of each event received for `uid`, in order.
    fn of(&self, uid: &str, name: &str) -> Vec<String> {
        let uid = format!("uid=\"{uid}\"");
        let name = format!(" {name}=\"");
        self.events
            .lock()
            .expect("sink")
            .iter()
            .filter(|e| e.contains(&uid))
            .filter_map(|e| {
                let at = e.find(&name)? + name.len();
                Some(e[at..].split('"').next()?.to_string())
            })
            .collect()
    }
}

/// Proposes `net` for the store `db` with the engineer's key `eng` and applies it: its
/// version.
fn change(dir: &Path, eng: &str, db: &str, net: &Path, nonce: &str) -> String {
    let space = testkit::root()
        .join("verify/coastal-schedule.toml")
        .display()
        .to_string();
    let request = dir.join(format!("{nonce}.json")).display().to_string();
    let net = net.display().to_string();
    let (ok, _, err) = gswarm(&[
        "net",
        "propose",
        "--key",
        eng,
        "--db",
        db,
        "--net",
        &net,
        "--space",
        &space,
        "--reason",
        "a change of feeds",
        "--nonce",
        nonce,
        "--out",
        &request,
    ]);
    assert!(ok, "{err}");
    let (ok, out, err) = gswarm(&[
        "net", "apply", "--db", db, "--change", &request, "--space", &space,
    ]);
    assert!(ok, "{out}{err}");
    out
}

/// Outside reviews' cases: a track held only by a place that a change of net removes. The
/// store starts on the coastal net; a first change adds a hostile legacy feed, on which the
/// node draws a track hostile on TAK; with the node stopped, a second change retires that
/// feed (and adds a successor's place). The node is started again on a feed that runs
/// unpaced, its clock past the retraction's stale time before its TAK connection is up. The
/// server must hear the track go stale, by the wall clock: it kept it hostile until its old
/// stale time (a first review, one change); a restart knew no place of a net that was
/// neither the first nor the last (a second review, two changes).
#[test]
fn a_track_whose_only_token_left_at_an_applied_change_is_retracted_when_the_node_restarts() {
    let dir = testkit::scratch("gswarm-net-change", "retract");
    let root = testkit::root();
    let (eng, eng_pub) = key(&dir, "eng-1", "engineer/eng.bianchi");
    let registry = dir.join("registry.toml");
    std::fs::write(
        &registry,
        std::fs::read_to_string(root.join("keys/registry.toml")).expect("registry")
            + &entry(
                "eng-1",
                "engineer/eng.bianchi",
                &eng_pub,
                "mission_types = []\nnet_changes = true",
            ),
    )
    .expect("registry");
    let coastal_path = root.join("nets/coastal.toml");
    let coastal = std::fs::read_to_string(&coastal_path).expect("net");
    let legacy = "[[place]]\nname = \"legacy_obs\"\ndoc = \"a legacy feed the net reads as hostile\"\ntopics = [\"sensor/legacy\"]\ncapacity = 1000\nttl_max_s = 600.0\nschema = { track_id = \"string\", pos = \"position\" }\naffiliation = \"hostile\"\n\n[[place]]";
    let (with_legacy, with_successor) = (dir.join("legacy.toml"), dir.join("successor.toml"));
    std::fs::write(&with_legacy, coastal.replacen("[[place]]", legacy, 1)).expect("net");
    let successor = legacy
        .replace("legacy_obs", "successor_obs")
        .replace("sensor/legacy", "sensor/successor");
    std::fs::write(
        &with_successor,
        coastal.replacen("[[place]]", &successor, 1),
    )
    .expect("net");
    // Each run is fed the feed before it again (a restarted node is), then what follows.
    let lines = [
        "{\"at\": 5.0}\n".to_string(),
        r#"{"at": 10.0, "token": {"label": "Legacy", "topics": ["sensor/legacy"], "source": "legacy/1", "confidence": 0.9, "ttl_s": 500, "payload": {"track_id": "lone-1", "pos": {"$pos": [820.0, 2380.0, 50.0]}}}}
{"at": 11.0, "token": {"label": "Legacy", "topics": ["sensor/legacy"], "source": "legacy/1", "confidence": 0.9, "ttl_s": 500, "payload": {"track_id": "both-1", "pos": {"$pos": [900.0, 2380.0, 50.0]}}}}
{"at": 12.0, "token": {"label": "RadarTrack", "topics": ["sensor/radar"], "source": "radar/coastal-1", "confidence": 0.72, "ttl_s": 20, "payload": {"track_id": "both-1", "altitude_m": 2.0, "speed_mps": 10.0, "pos": {"$pos": [900.0, 2380.0, 50.0]}}}}
{"at": 20.0}
"#
        .to_string(),
        r#"{"at": 30.0, "token": {"label": "Successor", "topics": ["sensor/successor"], "source": "successor/1", "confidence": 0.9, "ttl_s": 500, "payload": {"track_id": "next-1", "pos": {"$pos": [700.0, 2300.0, 50.0]}}}}
{"at": 45.0}
"#
        .to_string(),
    ];
    let db = dir.join("n.db").display().to_string();
    let node = |upto: usize, tak: Option<&str>| {
        let events = dir.join(format!("feed-{upto}.jsonl"));
        std::fs::write(&events, lines[..=upto].concat()).expect("events");
        let events = events.display().to_string();
        let mut args = vec![
            "node",
            "--db",
            &db,
            "--net",
            coastal_path.to_str().expect("path"),
            "--events",
            &events,
            "--registry",
            registry.to_str().expect("path"),
        ];
        if let Some(url) = tak {
            args.extend(["--tak", url]);
        }
        let (ok, _, err) = gswarm(&args);
        assert!(ok, "{err}");
    };
    node(0, None);
    assert!(change(&dir, &eng, &db, &with_legacy, "add-legacy").contains("version 1"));
    let before = sink();
    node(1, Some(&before.url));
    let uid = "gswarm.track.lone-1";
    assert_eq!(before.of(uid, "type"), ["a-h-A"], "hostile on TAK first");
    let hostile_until = before.of(uid, "stale");
    assert!(change(&dir, &eng, &db, &with_successor, "retire-legacy").contains("version 2"));
    // The server comes up a second after the node starts (the node waits for it before it
    // exits), so that the unpaced replay's clock is past what it offers first.
    let addr = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .to_string();
    let started = std::time::SystemTime::now();
    let after = std::thread::scope(|s| {
        let run = s.spawn(|| node(2, Some(&format!("tcp://{addr}"))));
        std::thread::sleep(std::time::Duration::from_millis(1000));
        let after = sink_on(&addr);
        run.join().expect("the node ran");
        after
    });
    let stale = after.of(uid, "stale");
    assert_eq!(stale.len(), 1, "retracted once: {stale:?}");
    assert!(
        stale[0] < hostile_until[0],
        "{stale:?} against {hostile_until:?}"
    );
    // Stale by the wall clock: within a second or so of the run (the node's own clock is
    // its epoch plus 45 s, ahead of the wall's).
    let by_wall = chrono_like(&stale[0]);
    let run_s = started
        .duration_since(std::time::UNIX_EPOCH)
        .expect("clock")
        .as_secs_f64();
    assert!(
        by_wall > run_s - 1.0 && by_wall < run_s + 10.0,
        "stale {} against the run's start {run_s}",
        stale[0]
    );
    let time = after.of(uid, "time");
    assert!(
        stale[0] > time[0],
        "an event stale after its own time: {time:?} {stale:?}"
    );
    // A track that kept a report falls back to it, pending, its stale time shortened to
    // the report's (engine 32 s), which the unpaced restart's clock passes before the
    // connection is up: it is still sent, so that the server drops the hostile version it
    // holds until 511 s (a third review).
    assert_eq!(
        before
            .of("gswarm.track.both-1", "type")
            .last()
            .map(String::as_str),
        Some("a-h-A")
    );
    assert_eq!(after.of("gswarm.track.both-1", "type"), ["a-p-A"]);
    // The TAK picture reads by the net in force: a place the change added is drawn, with
    // the reading the new net gives it.
    assert_eq!(after.of("gswarm.track.next-1", "type"), ["a-h-A"]);
}

/// A CoT time (`2026-12-25T05:51:28.971059Z`) as seconds since 1970 (UTC; the days from the
/// civil date by the usual algorithm).
fn chrono_like(t: &str) -> f64 {
    let num = |a: usize, b: usize| t.get(a..b).and_then(|x| x.parse::<i64>().ok()).expect(t);
    let (y, m, d) = (num(0, 4), num(5, 7), num(8, 10));
    let (hh, mm) = (num(11, 13), num(14, 16));
    let ss: f64 = t[17..t.len() - 1].parse().expect(t);
    let (y, m) = if m <= 2 { (y - 1, m + 12) } else { (y, m) };
    let days = 365 * y + y / 4 - y / 100 + y / 400 + (153 * (m - 3) + 2) / 5 + d - 719_469;
    (days * 86_400 + hh * 3600 + mm * 60) as f64 + ss
}
