//! A node whose input lines are placed by its own clock (`--clock node`, the default for the
//! deployment a node makes) judges an authorisation at the time it really arrived: one held
//! back past its real expiry, its line stamped with an `at` inside its validity, is refused
//! as expired, and no mission is released (found by outside testing: under the feed's clock
//! alone, such an approval released a mission and the record showed nothing amiss). The
//! same feed on the feed's clock, a rehearsal, admits it; both stores replay.

use authority::{Deployment, Key, Utc};
use std::path::Path;
use std::time::{Duration, SystemTime, UNIX_EPOCH};
use tbcspn::Time;

mod common;
use common::gswarm;

fn utc_now_us() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as i64)
}

fn t(s: f64) -> Time {
    Time::from_secs_f64(s).expect("time")
}

/// The three reports that form ConfirmedThreat `trk-0` by 1.5 s, and an approval of it
/// valid from 2.0 s to 3.0 s of engine time, its line at 2.5 s, then a last advance.
fn feeds(key: &Key, registry: &str, dep: &Deployment) -> (String, String) {
    let sensors = [
        "{\"at\": 0.5, \"token\": {\"label\": \"RadarTrack\", \"topics\": [\"sensor/radar\"], \"source\": \"radar/coastal-1\", \"confidence\": 0.72, \"ttl_s\": 30, \"payload\": {\"track_id\": \"trk-0\", \"altitude_m\": 120.0, \"speed_mps\": 18.0, \"pos\": {\"$pos\": [800.0, 2400.0, 120.0]}}}}",
        "{\"at\": 1.0, \"token\": {\"label\": \"RfDetection\", \"topics\": [\"sensor/rf\"], \"source\": \"rf/passive-1\", \"confidence\": 0.65, \"ttl_s\": 30, \"payload\": {\"band\": \"2.4GHz\", \"signature\": \"fhss\", \"bearing_deg\": 20.0, \"remote_id\": false}}}",
        "{\"at\": 1.5, \"token\": {\"label\": \"EoDetection\", \"topics\": [\"sensor/eo\"], \"source\": \"eo/uav-2\", \"confidence\": 0.9, \"ttl_s\": 29, \"payload\": {\"class\": \"small_uav\", \"class_likelihood\": 0.86, \"pos\": {\"$pos\": [820.0, 2380.0, 118.0]}}}}",
    ]
    .map(|l| format!("{l}\n"))
    .concat();
    let registry = authority::Registry::parse("registry", registry).expect("registry");
    let approval =
        common::approval_of_threat(key, &registry, dep, &sensors, (t(2.0), t(3.0)), "clock-1");
    let full = format!(
        "{sensors}{}\n{{\"at\": 4}}\n",
        netspec::draft_line(t(2.5), &approval)
    );
    (sensors, full)
}

fn node(db: &Path, events: &Path, registry: &Path, dep: &Deployment, clock: &str) -> String {
    let (ok, out, err) = gswarm(&[
        "node",
        "--db",
        &db.display().to_string(),
        "--events",
        &events.display().to_string(),
        "--registry",
        &registry.display().to_string(),
        "--deployment",
        &dep.id,
        "--epoch",
        &dep.epoch.to_string(),
        "--clock",
        clock,
    ]);
    assert!(ok, "{err}");
    assert!(
        err.contains(&format!("inputs by the {clock}'s clock")),
        "{err}"
    );
    out
}

#[test]
fn an_authorisation_held_back_past_its_real_expiry_is_refused_by_the_nodes_clock() {
    let d = std::env::temp_dir().join(format!("gs-clock-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("dir");
    // Engine time 0 is three whole seconds from now: the reports are on time by either
    // clock, and the approval's validity (2 s to 3 s) is over, by the node's clock, once
    // 5 s of engine time have passed (its 2 s of tolerance included).
    let epoch = Utc((utc_now_us() / 1_000_000 + 3) * 1_000_000);
    let dep = Deployment::new("clock-test", epoch);
    let key = Key::from_seed("clock-test", "operator/test", [7; 32]);
    let registry = d.join("registry.toml");
    let text = format!("[[key]]\nid = \"clock-test\"\nholder = \"operator/test\"\npublic = \"{}\"\nmission_types = [\"intercept\"]\nvalid_from = \"2026-01-01T00:00:00Z\"\nvalid_until = \"2036-01-01T00:00:00Z\"\n", key.public_hex());
    std::fs::write(&registry, &text).expect("registry");
    let (sensors, full) = feeds(&key, &text, &dep);
    let (sensors_file, full_file) = (d.join("sensors.jsonl"), d.join("full.jsonl"));
    std::fs::write(&sensors_file, sensors).expect("feed");
    std::fs::write(&full_file, &full).expect("feed");

    // The reports arrive on time.
    let live = d.join("live.db");
    let out = node(&live, &sensors_file, &registry, &dep, "node");
    assert!(!out.contains("dispatched"), "{out}");
    // The rehearsal: the same feed on the feed's clock, all at once, releases the mission.
    let rehearsal = d.join("rehearsal.db");
    let out = node(&rehearsal, &full_file, &registry, &dep, "feed");
    assert!(out.contains("dispatched M-trk-0-"), "{out}");

    // The approval is held back until its validity is over by the node's clock.
    while dep.utc(t(6.0)).0 > utc_now_us() {
        std::thread::sleep(Duration::from_millis(100));
    }
    let out = node(&live, &full_file, &registry, &dep, "node");
    assert!(!out.contains("dispatched"), "a mission was released: {out}");
    // Placed when it arrived, past its own expiry: the engine drops it at the door.
    let engine = testkit::records::bodies(&live, node::kind::ENGINE);
    assert!(
        engine
            .iter()
            .any(|b| b.contains("\"kind\":\"token_dropped\"")
                && b.contains("\"label\":\"Authorisation\"")
                && b.contains("\"why\":\"expired_on_arrival\"")),
        "the approval is refused as expired: {engine:?}"
    );
    // The record says when the node received each line, and replays as it ran.
    let inputs = testkit::records::bodies(&live, node::kind::INPUT);
    assert_eq!(inputs.len(), 5);
    assert!(
        inputs.iter().all(|b| b.contains("\"received_utc_us\":")),
        "{inputs:?}"
    );
    // A store keeps its clock: started insisting on the other, it is refused.
    let (ok, _, err) = gswarm(&[
        "node",
        "--db",
        &live.display().to_string(),
        "--events",
        &full_file.display().to_string(),
        "--registry",
        &registry.display().to_string(),
        "--clock",
        "feed",
    ]);
    assert!(
        !ok && err.contains("placed by the node's clock, and keeps it"),
        "{err}"
    );
    for db in [&live, &rehearsal] {
        let (ok, out, err) = gswarm(&["audit", "verify", &db.display().to_string()]);
        assert!(ok, "{err}");
        assert!(out.contains(": ok,"), "{out}");
    }
    let _ = std::fs::remove_dir_all(&d);
}
