//! A store is verified through the connection it is then read or written through: a file
//! put at its path after it was opened (an atomic rename, as a hostile local process would
//! do it) is neither what is verified nor what is read. Checking the path and then opening
//! the path again let an outside reviewer resume a node on a rolled-back copy its
//! checkpoints refuse (and dispatch its missions again), and have `audit verify`, `replay`
//! and `explain` report another store than the one they verified.

use std::path::{Path, PathBuf};
use store::{verify, Anchors, Broken, Store};

/// A new, empty directory for one test.
fn dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gs-swap-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("tmp dir");
    dir
}

/// Appends `n` entries marked `tag`.
fn grow(s: &mut Store, tag: &str, n: usize) {
    let entries: Vec<(&str, i64, String)> = (0..n)
        .map(|i| ("engine", i as i64, format!("{{\"marker\":\"{tag}-{i}\"}}")))
        .collect();
    s.append(entries).expect("appended");
}

fn markers(s: &Store) -> Vec<String> {
    s.entries(None)
        .expect("entries")
        .into_iter()
        .map(|e| e.body)
        .collect()
}

fn checkpoints(file: &Path) -> Anchors {
    let text = std::fs::read_to_string(file).expect("checkpoints");
    Anchors {
        checkpoints: Anchors::checkpoints_from(&text).expect("parse"),
        ..Anchors::default()
    }
}

#[test]
fn a_store_read_verified_is_read_as_verified_whatever_is_put_at_its_path() {
    let d = dir("read");
    let (genuine, other) = (d.join("record.db"), d.join("other.db"));
    grow(&mut Store::create(&genuine).expect("created"), "genuine", 6);
    grow(&mut Store::create(&other).expect("created"), "other", 9);
    let want = markers(&Store::read(&genuine).expect("read"));

    let (s, v) = Store::read_verified(&genuine, &Anchors::default()).expect("verifies");
    // Another store is put at the path once it has been verified.
    std::fs::rename(&other, &genuine).expect("swapped");
    assert_eq!(markers(&s), want, "what is read is the store verified");
    assert_eq!((s.head().0, s.head().1), (v.entries, v.head.clone()));
    assert_eq!(v.entries, 6);
    // What is at the path now is another store, refused by the key file beside it.
    assert!(matches!(
        verify(&genuine, &Anchors::default()),
        Err(Broken::ForeignKey { .. })
    ));
}

#[test]
fn a_store_open_to_write_verifies_the_file_it_holds_not_the_one_at_its_path() {
    let d = dir("write");
    let (path, cp) = (d.join("record.db"), d.join("checkpoints"));
    let mut s = Store::create(&path).expect("created");
    s.checkpoint_to(&cp).expect("checkpoints");
    grow(&mut s, "first", 5);
    // An earlier copy, as a forger keeps one; then the store goes on.
    let old = d.join("old.db");
    store::copy(&path, &old).expect("copied");
    grow(&mut s, "later", 5);
    drop(s);
    let anchors = checkpoints(&cp);

    // The node opens its path while the rolled-back copy is there, and the genuine store is
    // put back at the path straight after: a check of the path would pass it.
    let genuine = d.join("genuine.db");
    std::fs::rename(&path, &genuine).expect("moved aside");
    std::fs::rename(&old, &path).expect("rolled back");
    let mut opened = Store::open(&path).expect("opens: its key is beside it");
    std::fs::rename(&genuine, &path).expect("put back");
    assert!(
        verify(&path, &anchors).is_ok(),
        "the path holds the genuine store"
    );
    assert!(
        matches!(
            opened.verify(&anchors),
            Err(Broken::RolledBack { last: 5, seq: 10 })
        ),
        "the store it holds is the rolled-back copy"
    );

    // The genuine store, opened, verifies through its own connection and goes on from the
    // head it verified.
    drop(opened);
    let mut s = Store::open(&path).expect("opens");
    let v = s.verify(&anchors).expect("verifies");
    assert_eq!(v.entries, 10);
    assert_eq!(v.anchored_by[0], "key file (every entry's seal)");
    grow(&mut s, "after", 1);
    assert_eq!(s.head().0, 11);
    drop(s);
    assert_eq!(
        verify(&path, &checkpoints(&cp)).expect("verifies").entries,
        11
    );
}

/// What a caller goes on with after a verification is the very entries verified, read once
/// (`Store::verified_entries`; `Store::visit_verified` tells each as it is read, before it is
/// checked, up to the first that breaks the chain): reading the file again after verifying
/// it, even inside one read transaction, read what a forger had written into the file itself
/// meanwhile (found by outside testing: a node replayed a store whose clock had been flipped
/// to the feed's and released a mission on an expired approval). And a writer's next commit
/// refuses a file whose head another process moved (`StoreError::Moved`).
#[test]
fn what_is_used_after_a_verification_is_the_bytes_verified() {
    let d = dir("snapshot");
    let path = d.join("record.db");
    let mut s = Store::create(&path).expect("created");
    for k in 0..5 {
        grow(&mut s, &format!("b{k}"), 2);
    }
    drop(s);
    let mut s = Store::open(&path).expect("opens");
    let (v, entries) = s.verified_entries(&Anchors::default()).expect("verifies");
    assert_eq!((v.entries, entries.len()), (10, 10));
    assert_eq!(
        entries.iter().map(|e| e.body.clone()).collect::<Vec<_>>(),
        markers(&s)
    );
    // A forger moves the head behind the writer's back.
    let forger = rusqlite::Connection::open(&path).expect("opens");
    forger
        .execute_batch(
            "DELETE FROM blocks WHERE n > 2; UPDATE meta SET value = '4' WHERE key = 'head_seq'",
        )
        .expect("forged");
    assert!(matches!(
        s.append([("engine", 0, "{}")]),
        Err(store::StoreError::Moved { ours: 10, file: 4 })
    ));
    drop(s);

    // An entry altered: visited (so an auditor sees it), then refused, and nothing after it.
    let d = dir("visit");
    let path = d.join("record.db");
    let mut s = Store::create(&path).expect("created");
    grow(&mut s, "a", 6);
    drop(s);
    store::forgery::set_body(&path, 3, "{\"marker\":\"forged\"}").expect("forged");
    let mut seen = Vec::new();
    let verdict = Store::read(&path)
        .expect("reads")
        .visit_verified(&Anchors::default(), &mut |e| seen.push((e.seq, e.body)));
    assert!(
        matches!(verdict, Err(Broken::Altered { seq: 3 })),
        "{verdict:?}"
    );
    assert_eq!(
        seen.last(),
        Some(&(3, "{\"marker\":\"forged\"}".to_string()))
    );
}

/// A checkpoint line's hex is read as the store writes it, lower case: an upper-case head was
/// read as another hash, and a genuine store called altered.
#[test]
fn a_checkpoint_line_has_one_spelling() {
    let d = dir("spelling");
    let path = d.join("record.db");
    let mut s = Store::create(&path).expect("created");
    grow(&mut s, "a", 3);
    let line = s.signed_head().to_line();
    assert!(store::SignedHead::parse_line(&line).is_some());
    for field in ["head", "signature", "store_key"] {
        let v: serde_json::Value = serde_json::from_str(&line).expect("json");
        let mut v = v.clone();
        let upper = v[field].as_str().expect("hex").to_ascii_uppercase();
        v[field] = serde_json::Value::String(upper);
        assert!(
            store::SignedHead::parse_line(&v.to_string()).is_none(),
            "{field}"
        );
    }
}
