//! `gswarm node --tak`: a recording node on the case study's input file streams its picture
//! to the `taky` TAK server, and a `pytak` client connected there sees the threat as hostile
//! (stale at its token's expiry) and its mission with who authorised it, before the node
//! exits.

use std::process::Command;
use std::time::{Duration, Instant};
use testkit::taky::{Client, Server};

#[test]
fn a_recording_nodes_picture_reaches_a_tak_client_before_it_exits() {
    let dir = testkit::scratch("gswarm-tak", "node");
    let server = Server::start(&dir, None);
    let url = format!("tcp://127.0.0.1:{}", server.port);
    let client = Client::start(&url, None);
    let first = client
        .lines
        .recv_timeout(Duration::from_secs(30))
        .expect("a line");
    assert!(first.contains("connected"), "{first}");
    // The node on the case study's feed, recording into the one store.
    let node = || {
        let out = Command::new(env!("CARGO_BIN_EXE_gswarm"))
            .args(["node", "--db"])
            .arg(dir.join("n.db"))
            .arg("--events")
            .arg(testkit::root().join("scenarios/coastal/nominal.jsonl"))
            .args(["--deployment", scenario::DEPLOYMENT, "--tak", &url])
            .output()
            .expect("gswarm node");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    let has = |seen: &[serde_json::Value], uid: &str, kind: &str| {
        seen.iter()
            .rev()
            .find(|e| e["uid"] == uid && e["type"] == kind)
            .cloned()
    };
    // What the client sees until `uid` of `kind` comes (within 10 s).
    let until_seen = |uid: &str, kind: &str| {
        let mut seen: Vec<serde_json::Value> = Vec::new();
        let until = Instant::now() + Duration::from_secs(10);
        while has(&seen, uid, kind).is_none() {
            let left = until.saturating_duration_since(Instant::now());
            let line = client
                .lines
                .recv_timeout(left)
                .unwrap_or_else(|_| panic!("no {uid} ({kind}) in {seen:#?}"));
            seen.extend(serde_json::from_str::<serde_json::Value>(&line));
        }
        seen
    };
    node();
    let mut seen = until_seen("gswarm.mission.M-trk-17-9", "b-m-p-w-GOTO");
    while let Ok(line) = client.lines.recv_timeout(Duration::from_millis(500)) {
        seen.extend(serde_json::from_str::<serde_json::Value>(&line));
    }
    let threat = has(&seen, "gswarm.track.trk-17", "a-h-A").expect("the hostile track");
    // The ConfirmedThreat: t = 18 s, ttl = 300 s, on the case study's epoch.
    assert_eq!(threat["stale"], "2027-03-14T09:05:18.000Z", "{threat}");
    assert_eq!(threat["gswarm"]["label"], "ConfirmedThreat");
    let mission = has(&seen, "gswarm.mission.M-trk-17-9", "b-m-p-w-GOTO").expect("mission");
    assert_eq!(
        mission["gswarm"]["authorised_by"], "operator/lt.rossi",
        "{mission}"
    );
    // Started again on its store with nothing new to read, the node still sends the picture
    // its record holds (an outsider's restarted node sent nothing to its new connection).
    node();
    until_seen("gswarm.track.trk-17", "a-h-A");
    drop(server);
}

#[test]
fn a_tak_address_or_site_that_cannot_be_right_is_refused_before_the_node_starts() {
    let dir = testkit::scratch("gswarm-tak", "refused");
    for (args, says) in [
        (vec!["--tak", "tcp://127.0.0.1:0"], "is not tcp://HOST:PORT"),
        (
            vec!["--tak", "tcp://user@127.0.0.1:8087"],
            "is not tcp://HOST:PORT",
        ),
        (
            vec!["--tak", "tcp://256.256.256.256:8087"],
            "is not tcp://HOST:PORT",
        ),
        (vec!["--tak", "ssl://127.0.0.1:8089"], "TLS needs the CA"),
        (
            vec!["--tak", "tcp://127.0.0.1:8087", "--site", "0,0,1e308"],
            "altitude -500 to 9000 m",
        ),
        (
            vec!["--tak", "tcp://127.0.0.1:8087", "--site", "-91,0,0"],
            "is not LAT,LON,ALT",
        ),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_gswarm"))
            .args(["node", "--db"])
            .arg(dir.join("n.db"))
            .arg("--events")
            .arg(testkit::root().join("scenarios/coastal/nominal.jsonl"))
            .args(&args)
            .output()
            .expect("gswarm node");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(says),
            "{args:?}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}
