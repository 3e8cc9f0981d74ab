//! Issue 17, as a forger with write access to a store file but no key would try it: every
//! rewrite of a recorded run (an authorisation's reason or signature, the registry, a safety
//! or input entry, the tail), each followed by recomputing the whole chain, is caught by
//! `gswarm audit verify`, `replay` and `explain`, the first bad entry named; and a store run
//! with an attacker's own registry is caught against the registry an auditor trusts.

use std::path::{Path, PathBuf};

mod common;
use common::gswarm;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gs-tamper-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("dir");
    d
}

fn root(p: &str) -> String {
    format!("{}/../../{p}", env!("CARGO_MANIFEST_DIR"))
}

/// The case study recorded into a fresh store.
fn case_store(d: &Path) -> PathBuf {
    let db = d.join("case.db");
    // The compromised-worker run: an authorisation, a mission, and safety interventions.
    let (ok, _, err) = gswarm(&[
        "run",
        "--scenario",
        "compromised-worker",
        "--db",
        &db.display().to_string(),
    ]);
    assert!(ok, "{err}");
    db
}

/// The first entry of `kind` whose body contains `needle`.
fn entry_with(db: &Path, kind: &str, needle: &str) -> u64 {
    store::Store::read(db)
        .expect("store")
        .entries(Some(kind))
        .expect("entries")
        .into_iter()
        .find(|e| e.body.contains(needle))
        .unwrap_or_else(|| panic!("no {kind} entry with {needle}"))
        .seq
}

/// Every way of reading the store: each must fail and say `why`.
fn all_refuse(db: &Path, why: &str) {
    let db = db.display().to_string();
    for args in [
        vec!["audit", "verify", &db],
        vec!["replay", &db],
        vec!["explain", &db, "M-trk-17-9"],
    ] {
        let (ok, out, err) = gswarm(&args);
        assert!(!ok, "{args:?} passed: {out}");
        assert!(err.contains(why), "{args:?}: expected {why:?} in: {err}");
    }
}

/// With the key file out of the forger's reach (and the auditor's), the signed head still
/// catches the rewrite.
fn without_key_file(db: &Path) {
    std::fs::rename(store::key_path(db), db.with_file_name("key.elsewhere")).expect("move key");
    let (ok, _, err) = gswarm(&["audit", "verify", &db.display().to_string()]);
    assert!(!ok);
    assert!(err.contains("is not signed by the store's key"), "{err}");
}

#[test]
fn an_untouched_case_store_verifies_with_every_signature() {
    let d = dir("clean");
    let db = case_store(&d);
    let dbs = db.display().to_string();
    let (ok, out, err) = gswarm(&[
        "audit",
        "verify",
        &dbs,
        "--registry",
        &root("keys/registry.toml"),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("anchored by key file"), "{out}");
    assert!(out.contains("authorisations admitted: 1, every signature verifies against the recorded registry and"), "{out}");
    let (ok, out, err) = gswarm(&["explain", &dbs, "M-trk-17-9"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("against the recorded registry, signature verifies: key lt.rossi-2027-04 (operator/lt.rossi"),
        "{out}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_forged_reason_with_the_chain_recomputed_is_caught() {
    let d = dir("reason");
    let db = case_store(&d);
    // The call holds the input line as a JSON string: its quotes are escaped.
    let reason = r#"\"reason\":\""#;
    let seq = entry_with(&db, "call", reason);
    store::forgery::edit_and_rechain(&db, seq, |b| {
        b.replacen(reason, &format!("{reason}on the admiral's orders; "), 1)
    })
    .expect("forged");
    all_refuse(&db, &format!("entry {seq} was not written by this store"));
    without_key_file(&db);
    // Replay re-checks the signature on the gate's path: the forged reason is not what was
    // signed, so the authorisation is refused and the record no longer follows.
    let (ok, _, err) = gswarm(&["replay", &db.display().to_string()]);
    assert!(!ok);
    assert!(err.contains("not signed by the store's key"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn an_altered_signature_with_the_chain_recomputed_is_caught() {
    let d = dir("signature");
    let db = case_store(&d);
    let signature = r#"\"signature\":\""#;
    let seq = entry_with(&db, "call", signature);
    store::forgery::edit_and_rechain(&db, seq, |b| {
        let at = b.find(signature).expect("signature") + signature.len();
        let mut s = b.to_string();
        let c = if &b[at..at + 1] == "0" { "1" } else { "0" };
        s.replace_range(at..at + 1, c);
        s
    })
    .expect("forged");
    all_refuse(&db, &format!("entry {seq} was not written by this store"));
    without_key_file(&db);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn edited_safety_and_input_entries_with_the_chain_recomputed_are_caught() {
    let d = dir("safety");
    let db = case_store(&d);
    let seq = entry_with(&db, "safety", "\"vehicle\"");
    store::forgery::edit_and_rechain(&db, seq, |b| {
        b.replacen("\"vehicle\":\"", "\"vehicle\":\"x", 1)
    })
    .expect("forged");
    all_refuse(&db, &format!("entry {seq} was not written by this store"));
    without_key_file(&db);
    // A node's store: its input lines are what it was fed. One edited and rechained is
    // named by the seals, and without them by replay, which re-derives every line's calls.
    let live = d.join("live.db");
    let (ok, _, err) = gswarm(&[
        "node",
        "--db",
        &live.display().to_string(),
        "--events",
        &root("scenarios/coastal/nominal.jsonl"),
        "--deployment",
        "guarded-swarms/case-study",
    ]);
    assert!(ok, "{err}");
    let seq = entry_with(&live, "input", "RadarTrack");
    store::forgery::edit_and_rechain(&live, seq, |b| b.replacen("RadarTrack", "RadarTrackX", 1))
        .expect("forged");
    let l = live.display().to_string();
    let (ok, _, err) = gswarm(&["audit", "verify", &l]);
    assert!(
        !ok && err.contains(&format!("entry {seq} was not written by this store")),
        "{err}"
    );
    std::fs::rename(store::key_path(&live), d.join("live.key.elsewhere")).expect("move key");
    // Without the key file: the head is not signed; and past the chain, replay names the
    // first call the edited line no longer makes.
    let (ok, _, err) = gswarm(&["audit", "verify", &l]);
    assert!(
        !ok && err.contains("is not signed by the store's key"),
        "{err}"
    );
    let s = store::Store::read(&live).expect("store");
    match node::replay(&s) {
        Err(node::NodeError::Diverged(dv)) => assert_eq!(dv.seq, seq + 1, "{dv}"),
        other => panic!("expected a divergence right after input {seq}, got {other:?}"),
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_cut_tail_with_the_head_rewritten_is_caught() {
    let d = dir("tail");
    let db = case_store(&d);
    let n = store::Store::read(&db).expect("store").head().0;
    store::forgery::truncate(&db, n - 5).expect("cut");
    let (ok, _, err) = gswarm(&["audit", "verify", &db.display().to_string()]);
    assert!(!ok);
    assert!(
        err.contains(&format!(
            "the head (entry {}) is not signed by the store's key",
            n - 5
        )),
        "{err}"
    );
    all_refuse(&db, "is not signed by the store's key");
    let _ = std::fs::remove_dir_all(&d);
}

/// A forger's own key, registered under the real operator's key id and name, signs an
/// approval; the run with that registry is internally consistent. Against the registry the
/// auditor trusts, its signature fails, at its entry. Swapping the honest registry text back
/// into the store (and recomputing the chain) is caught like any other edit.
#[test]
fn an_attackers_registry_is_caught_swapped_back_or_not() {
    let d = dir("registry");
    let key = d.join("attacker.key");
    let (ok, out, err) = gswarm(&[
        "keys",
        "new",
        "--id",
        "lt.rossi-2027-04",
        "--holder",
        "operator/lt.rossi",
        "--out",
        &key.display().to_string(),
    ]);
    assert!(ok, "{err}");
    let public = out
        .lines()
        .find_map(|l| l.strip_prefix("public key "))
        .expect("public key");
    let registry = d.join("attacker-registry.toml");
    std::fs::write(
        &registry,
        common::one_key_registry("lt.rossi-2027-04", "operator/lt.rossi", public),
    )
    .expect("registry");
    let sensors: String = std::fs::read_to_string(root("scenarios/coastal/nominal.jsonl"))
        .expect("nominal")
        .lines()
        .filter(|l| !l.contains("\"Authorisation\""))
        .map(|l| format!("{l}\n"))
        .collect();
    let events = d.join("sensors.jsonl");
    std::fs::write(&events, &sensors).expect("events");
    let (ok, line, err) = gswarm(&[
        "auth",
        "sign",
        "--key",
        &key.display().to_string(),
        "--at",
        "25",
        "--subject",
        "9",
        "--events",
        &events.display().to_string(),
        "--registry",
        &registry.display().to_string(),
        "--reason",
        "forged",
    ]);
    assert!(ok, "{err}");
    let (head, last) = sensors.trim_end().rsplit_once('\n').expect("lines");
    let with = d.join("with.jsonl");
    std::fs::write(&with, format!("{head}\n{line}{last}\n")).expect("events");
    let db = d.join("attacked.db");
    let dbs = db.display().to_string();
    let (ok, run, err) = gswarm(&[
        "run",
        "--events",
        &with.display().to_string(),
        "--registry",
        &registry.display().to_string(),
        "--db",
        &dbs,
    ]);
    assert!(ok && run.contains("t6_mission_release fired"), "{run}{err}");
    // Consistent on its own terms...
    let (ok, _, err) = gswarm(&["audit", "verify", &dbs]);
    assert!(ok, "{err}");
    // ...but not against the registry the auditor trusts.
    let trusted = root("keys/registry.toml");
    let seq = entry_with(&db, "call", r#"\"reason\":\"forged"#);
    let (ok, out, err) = gswarm(&["audit", "verify", &dbs, "--registry", &trusted]);
    assert!(!ok, "{out}");
    assert!(err.contains(&format!("the first at entry {seq}")), "{err}");
    assert!(
        out.contains("signature does NOT verify: bad signature")
            || out.contains("signature does NOT verify"),
        "{out}"
    );
    let (ok, out, err) = gswarm(&["explain", &dbs, "M-trk-17-9", "--registry", &trusted]);
    // The tree is printed, and the command fails: the authorisation does not verify against
    // the registry the auditor trusts.
    assert!(!ok, "{out}");
    assert!(
        err.contains("1 of the mission's 1 authorisation(s) do not verify"),
        "{err}"
    );
    assert!(
        out.contains("against the recorded registry, signature verifies"),
        "{out}"
    );
    assert!(out.contains("signature does NOT verify"), "{out}");
    // Swapped back: the honest registry's text written over the attacker's, chain recomputed.
    let honest = std::fs::read_to_string(&trusted).expect("honest registry");
    let reg_seq = entry_with(&db, "registry", "lt.rossi-2027-04");
    store::forgery::edit_and_rechain(&db, reg_seq, |_| {
        serde_json::json!({ "text": honest }).to_string()
    })
    .expect("swapped");
    all_refuse(
        &db,
        &format!("entry {reg_seq} was not written by this store"),
    );
    without_key_file(&db);
    // And without the key file, replay: the honest registry does not admit the attacker's
    // approval, so the record no longer follows.
    let s = store::Store::read(&db).expect("store");
    assert!(matches!(
        node::replay(&s),
        Err(node::NodeError::Diverged(_))
    ));
    let _ = std::fs::remove_dir_all(&d);
}

/// Replay and explain take the anchors audit verify takes, and check them before they read:
/// a store key the auditor knows refuses a store another key signed (found by outside
/// testing: with the key file gone, a store rewritten whole under another key explained
/// with exit 0, and nothing said it was anchored by nothing beyond the file).
#[test]
fn replay_and_explain_check_the_anchors_an_auditor_gives_and_say_when_there_are_none() {
    let d = dir("anchors");
    let db = case_store(&d);
    let dbs = db.display().to_string();
    let (ok, head, err) = gswarm(&["audit", "head", &dbs]);
    assert!(ok, "{err}");
    let key = head
        .split_whitespace()
        .nth(2)
        .expect("store key")
        .to_string();
    let other = "ab".repeat(32);
    for cmd in [vec!["replay", &dbs], vec!["explain", &dbs, "M-trk-17-9"]] {
        let with = |k: &str| {
            let mut args = cmd.clone();
            args.extend(["--store-key", k]);
            gswarm(&args)
        };
        let (ok, _, err) = with(&key);
        assert!(ok, "{cmd:?} with the store's own key: {err}");
        assert!(!err.contains("anchored by"), "{err}");
        let (ok, _, err) = with(&other);
        assert!(!ok, "{cmd:?} passed with another store key");
        assert!(
            err.contains("not the one the store key given gives"),
            "{err}"
        );
    }
    std::fs::rename(store::key_path(&db), d.join("key.elsewhere")).expect("move key");
    for cmd in [vec!["replay", &dbs], vec!["explain", &dbs, "M-trk-17-9"]] {
        let (ok, _, err) = gswarm(&cmd);
        assert!(ok, "{cmd:?}: {err}");
        assert!(
            err.contains(
                "anchored by nothing beyond the file (give --store-key, --head or --checkpoints)"
            ),
            "{cmd:?}: {err}"
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}
