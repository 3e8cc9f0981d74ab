//! `gswarm net propose | apply | diff` on a recording node's store (issue 26): an engineer
//! narrows t3's window between the radar and RF reports; the node resumes on the changed net
//! and dispatches the mission; `net diff` shows the change, `explain` the version each firing
//! ran under, `replay` re-checks it; a change proposed with an operator's key is refused and
//! recorded so.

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
