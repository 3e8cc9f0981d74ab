//! The coordination node under SIGKILL: killed at 20 seeded random points while it works
//! through a steady input stream, it never loses a mission, never dispatches one twice, and
//! its chain verifies after every kill.

use authority::Key;
use testkit::records;

use node::kind;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

mod common;
use store::Store;
use tbcspn::Time;

/// The deployment the test's node is created as: its authorisations are signed for it.
const DEPLOYMENT: &str = "crash-test";

/// `gswarm node` on store `db`, fed `events`, with `registry`, as the test's deployment;
/// stdout discarded, stderr kept (callers add the rest).
fn node_command(db: &Path, events: &Path, registry: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_gswarm"));
    c.args(["node", "--db"])
        .arg(db)
        .arg("--events")
        .arg(events)
        .arg("--registry")
        .arg(registry)
        .args(["--deployment", DEPLOYMENT])
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

/// Thirty targets, each seen by radar, RF and EO, each authorised by a test key, the
/// authorisation signed for the ConfirmedThreat the node will have formed by then.
fn long_stream(key: &Key, registry: &str, targets: usize) -> String {
    let registry = authority::Registry::parse("registry", registry).expect("registry");
    let mut out = String::new();
    for k in 0..targets {
        let t0 = 10.0 + 40.0 * k as f64;
        let trk = format!("trk-{k}");
        out.push_str(&format!("{{\"at\": {t0}, \"token\": {{\"label\": \"RadarTrack\", \"topics\": [\"sensor/radar\"], \"source\": \"radar/coastal-1\", \"confidence\": 0.72, \"ttl_s\": 30, \"payload\": {{\"track_id\": \"{trk}\", \"altitude_m\": 120.0, \"speed_mps\": 18.0, \"pos\": {{\"$pos\": [800.0, 2400.0, 120.0]}}}}}}}}\n"));
        out.push_str(&format!("{{\"at\": {}, \"token\": {{\"label\": \"RfDetection\", \"topics\": [\"sensor/rf\"], \"source\": \"rf/passive-1\", \"confidence\": 0.65, \"ttl_s\": 30, \"payload\": {{\"band\": \"2.4GHz\", \"signature\": \"fhss\", \"bearing_deg\": 20.0, \"remote_id\": false}}}}}}\n", t0 + 1.5));
        out.push_str(&format!("{{\"at\": {}, \"token\": {{\"label\": \"EoDetection\", \"topics\": [\"sensor/eo\"], \"source\": \"eo/uav-2\", \"confidence\": 0.9, \"ttl_s\": 20, \"payload\": {{\"class\": \"small_uav\", \"class_likelihood\": 0.86, \"pos\": {{\"$pos\": [820.0, 2380.0, 118.0]}}}}}}}}\n", t0 + 8.0));
        let at = Time::from_secs_f64(t0 + 15.0).expect("t");
        let until = Time::from_secs_f64(t0 + 135.0).expect("t");
        let dep = authority::Deployment::new(DEPLOYMENT, scenario::EPOCH);
        let approval =
            common::approval_of_threat(key, &registry, &dep, &out, (at, until), &format!("n-{k}"));
        out.push_str(&netspec::draft_line(at, &approval));
        out.push('\n');
        out.push_str(&format!("{{\"at\": {}}}\n", t0 + 20.0));
    }
    out
}

fn missions(db: &Path) -> Vec<String> {
    let mut v: Vec<String> = records::bodies(db, kind::ENGINE)
        .iter()
        .filter(|b| {
            b.contains("\"kind\":\"fired\"") && b.contains("\"transition\":\"t6_mission_release\"")
        })
        .filter_map(|b| {
            b.split("\"mission_id\":\"")
                .nth(1)
                .and_then(|r| r.split('"').next())
                .map(str::to_string)
        })
        .collect();
    v.sort();
    v
}

/// A registry with the test key, and the 30-mission input stream it authorises.
fn stream_files(d: &Path) -> (PathBuf, PathBuf) {
    stream_files_of(d, 30)
}

/// A registry with the test key, and a stream of `targets` missions it authorises (the first
/// thirty are those of [`stream_files`]).
fn stream_files_of(d: &Path, targets: usize) -> (PathBuf, PathBuf) {
    let key = Key::from_seed("crash-test", "operator/test", [42; 32]);
    let registry = d.join("registry.toml");
    let text = common::one_key_registry("crash-test", "operator/test", &key.public_hex());
    std::fs::write(&registry, &text).expect("registry");
    let events = d.join("events.jsonl");
    std::fs::write(&events, long_stream(&key, &text, targets)).expect("events");
    (registry, events)
}

#[test]
fn killed_at_twenty_random_points_the_node_loses_nothing_and_dispatches_nothing_twice() {
    let d = testkit::scratch("gs-crash", "crash");
    let (registry, events) = stream_files(&d);
    let db = d.join("node.db");
    let node = |pace: &str| {
        node_command(&db, &events, &registry)
            .args(["--pace-ms", pace])
            .spawn()
            .expect("node starts")
    };
    // A seeded sequence of kill delays.
    let mut rng = testkit::XorShift::new(0x2545_F491_4F6C_DD1D);
    let mut seen: Vec<String> = Vec::new();
    // Restarts that found a mission between its two phases (formed, or dispatched but not
    // acknowledged) and completed it.
    let mut recovered_phase_two = 0;
    for round in 0..20 {
        let after = std::time::Duration::from_millis(15 + rng.below(60));
        let mut child = node("1");
        std::thread::sleep(after);
        let _ = child.kill();
        if let Ok(out) = child.wait_with_output() {
            let log = String::from_utf8_lossy(&out.stderr).into_owned();
            recovered_phase_two +=
                usize::from(log.contains("dispatched now [\"") || log.contains("redelivered [\""));
        }
        if !db.exists() {
            continue;
        }
        let v = store::verify(&db, &store::Anchors::default());
        assert!(v.is_ok(), "round {round}: {v:?}");
        let now = missions(&db);
        for m in &seen {
            assert!(now.contains(m), "round {round}: mission {m} lost");
        }
        seen = now;
    }
    // Let it finish.
    let out = node("0").wait_with_output().expect("finishes");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("restarts that completed a half-dispatched mission: {recovered_phase_two}");
    assert!(store::verify(&db, &store::Anchors::default()).is_ok());
    let all = missions(&db);
    assert_eq!(all.len(), 30, "every target became a mission");
    let dispatches: Vec<String> = Store::read(&db)
        .expect("open")
        .entries(Some(kind::DISPATCH))
        .expect("d")
        .into_iter()
        .map(|e| e.body)
        .collect();
    for m in &all {
        let n = dispatches
            .iter()
            .filter(|b| b.contains(&format!("\"mission_id\":\"{m}\"")))
            .count();
        assert_eq!(n, 1, "{m} dispatched {n} times");
    }
    assert_eq!(records::count(&db, Some(kind::ACK)), 30);
    assert!(
        seen.len() < 30,
        "the kills really interrupted the run ({} missions before the end)",
        seen.len()
    );
}

#[test]
fn a_crash_between_the_two_phases_is_completed_on_restart_exactly_once() {
    let d = testkit::scratch("gs-crash", "phases");
    let (registry, events) = stream_files(&d);
    for (flag, expect) in [
        ("--crash-after-formed", "dispatched now [\""),
        ("--crash-after-dispatch", "redelivered [\""),
    ] {
        let db = d.join(format!("{flag}.db"));
        let run = |extra: &[&str]| {
            node_command(&db, &events, &registry)
                .args(extra)
                .output()
                .expect("runs")
        };
        let crashed = run(&[flag, "3"]);
        assert!(!crashed.status.success(), "{flag}: the node aborted");
        assert!(store::verify(&db, &store::Anchors::default()).is_ok());
        assert_eq!(
            missions(&db).len(),
            3,
            "{flag}: three missions formed before the crash"
        );
        let resumed = run(&[]);
        assert!(resumed.status.success());
        let log = String::from_utf8_lossy(&resumed.stderr);
        assert!(log.contains(expect), "{flag}: {log}");
        assert_eq!(missions(&db).len(), 30);
        assert_eq!(
            records::count(&db, Some(kind::DISPATCH)),
            30,
            "{flag}: one dispatch per mission"
        );
        assert_eq!(records::count(&db, Some(kind::ACK)), 30);
    }
}

/// Issue 17: a node killed while it creates its store used to leave a file that could never
/// be opened again ("no such table: meta"; 109 of 120 kills 1–30 ms after the first start).
/// Creation is now all or nothing: killed at 30 seeded points from 0 to 29 ms after start,
/// the node started again on the same path always opens or creates its store, finishes the
/// stream, and its chain verifies.
#[test]
fn a_kill_during_store_creation_never_leaves_a_store_that_cannot_be_opened() {
    let d = testkit::scratch("gs-crash", "creation");
    let (registry, events) = stream_files(&d);
    let node = |db: &Path| node_command(db, &events, &registry);
    // Seeded delays: 0..29 ms, shuffled by a fixed LCG so that the order is not monotone.
    let mut x: u64 = 17;
    let mut delays: Vec<u64> = (0..30).collect();
    for i in (1..delays.len()).rev() {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        delays.swap(i, (x >> 33) as usize % (i + 1));
    }
    let mut killed_early = 0;
    for (k, ms) in delays.iter().enumerate() {
        let db = d.join(format!("c{k}.db"));
        let mut child = node(&db).spawn().expect("spawns");
        std::thread::sleep(std::time::Duration::from_millis(*ms));
        let _ = child.kill();
        let _ = child.wait();
        if !db.exists() || records::count_or_zero(&db, None) < 3 {
            killed_early += 1;
        }
        let out = node(&db).output().expect("runs again");
        assert!(
            out.status.success(),
            "killed at {ms} ms, the restart failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            store::verify(&db, &store::Anchors::default()).is_ok(),
            "killed at {ms} ms"
        );
        assert_eq!(missions(&db).len(), 30, "killed at {ms} ms");
        assert_eq!(
            records::count(&db, Some(kind::DISPATCH)),
            30,
            "killed at {ms} ms"
        );
    }
    // The kills did land while the store was being made (else the test shows nothing).
    assert!(
        killed_early >= 10,
        "only {killed_early} kills came before the store was set up"
    );
}

/// Issue 17: kills during start-up, while the node verifies and replays its store. A store
/// that recorded 30 missions is resumed on a feed of 45; each of 20 seeded kills lands
/// between spawn and the end of start-up (measured first); after each, the chain and the
/// signed head verify and no mission is lost. Then the node finishes: 45 missions, each
/// dispatched once and acknowledged once.
#[test]
fn killed_during_start_up_replay_the_node_resumes_and_dispatches_once() {
    let d = testkit::scratch("gs-crash", "startup");
    let (registry, events) = stream_files_of(&d, 45);
    let first: String = std::fs::read_to_string(&events)
        .expect("events")
        .lines()
        .take(30 * 5)
        .map(|l| format!("{l}\n"))
        .collect();
    let thirty = d.join("thirty.jsonl");
    std::fs::write(&thirty, first).expect("events");
    let db = d.join("node.db");
    let node = |feed: &Path| node_command(&db, feed, &registry);
    let out = node(&thirty).output().expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(missions(&db).len(), 30);
    // How long start-up takes: spawn until it says it resumed (read from its stderr).
    let started = std::time::Instant::now();
    let mut probe = node(&thirty).spawn().expect("spawns");
    let mut line = String::new();
    {
        use std::io::BufRead;
        let err = probe.stderr.take().expect("stderr");
        let mut r = std::io::BufReader::new(err);
        while r.read_line(&mut line).is_ok_and(|n| n > 0) && !line.contains("node on ") {
            line.clear();
        }
    }
    let startup = started.elapsed();
    let _ = probe.wait();
    assert!(
        line.contains("30 inputs") || line.contains("150 inputs"),
        "{line}"
    );
    let mut rng = testkit::XorShift::new(0x5851_F42D_4C95_7F2D);
    let mut during = 0;
    for round in 0..20 {
        let after = startup.mul_f64(rng.below(1000) as f64 / 1000.0);
        let mut child = node(&events).spawn().expect("spawns");
        std::thread::sleep(after);
        let _ = child.kill();
        let out = child.wait_with_output().expect("waits");
        during += usize::from(!String::from_utf8_lossy(&out.stderr).contains("node on "));
        let v = store::verify(&db, &store::Anchors::default());
        assert!(v.is_ok(), "round {round}, killed after {after:?}: {v:?}");
        assert!(missions(&db).len() >= 30, "round {round}: a mission lost");
    }
    let out = node(&events).output().expect("finishes");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(store::verify(&db, &store::Anchors::default()).is_ok());
    let all = missions(&db);
    assert_eq!(all.len(), 45);
    let bodies = |k: &str| -> Vec<String> {
        Store::read(&db)
            .expect("open")
            .entries(Some(k))
            .expect("entries")
            .into_iter()
            .map(|e| e.body)
            .collect()
    };
    let (dispatches, acks) = (bodies(kind::DISPATCH), bodies(kind::ACK));
    for m in &all {
        let of = |v: &[String]| {
            v.iter()
                .filter(|b| b.contains(&format!("\"mission_id\":\"{m}\"")))
                .count()
        };
        assert_eq!((of(&dispatches), of(&acks)), (1, 1), "{m}");
    }
    eprintln!("start-up took {startup:?}; {during} of 20 kills landed before it ended");
    assert!(
        during >= 10,
        "only {during} of 20 kills landed during start-up"
    );
}

/// Outside testing (issue 17): after a SIGKILL the newest commits are in the WAL; deleting it
/// (or cutting it) leaves the main file at an earlier head the store's key really signed, and a
/// node restarted on it dispatched again what it had dispatched. With its checkpoint file
/// (kept where the store's writers cannot reach), the node refuses such a store, and refuses
/// to start afresh on a store that was deleted.
#[test]
fn a_store_rolled_back_by_deleting_its_wal_is_refused_against_its_checkpoints() {
    let d = testkit::scratch("gs-crash", "wal");
    let (registry, events) = stream_files(&d);
    let db = d.join("node.db");
    let ckpt = d.join("node.ckpt");
    let node = |pace: &str| {
        let mut c = node_command(&db, &events, &registry);
        c.args(["--pace-ms", pace])
            .arg("--checkpoints")
            .arg(&ckpt)
            .stdout(Stdio::piped());
        c
    };
    let mut child = node("3").spawn().expect("spawns");
    // Until a few missions are out.
    let wal = PathBuf::from(format!("{}-wal", db.display()));
    let started = std::time::Instant::now();
    while records::count_or_zero(&db, Some(kind::DISPATCH)) < 3
        && started.elapsed() < std::time::Duration::from_secs(60)
    {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
    assert!(wal.exists(), "the newest commits are in the WAL");
    let _ = std::fs::remove_file(&wal);
    let _ = std::fs::remove_file(format!("{}-shm", db.display()));
    let out = node("0").output().expect("runs");
    assert!(!out.status.success(), "resumed on a rolled-back store");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("the store was rolled back"), "{err}");
    assert!(
        String::from_utf8_lossy(&out.stdout).is_empty(),
        "nothing dispatched again"
    );
    std::fs::remove_file(&db).expect("the store deleted");
    let out = node("0").output().expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("it was deleted"));
}
