//! Every way of tampering with a store is caught by `verify`, at the right entry.

use rusqlite::Connection;
use std::path::{Path, PathBuf};
use store::forgery::rewrite;
use store::{verify, Anchors, Broken, SignedHead, Store, StoreError};

fn fresh(name: &str) -> PathBuf {
    let path = blank(name);
    let mut s = Store::create(&path).expect("created");
    // Kept "elsewhere": one signed head per commit, as `gswarm node --checkpoints` writes.
    s.checkpoint_to(&path.with_file_name("checkpoints"))
        .expect("checkpoints");
    for batch in 0..4 {
        let entries: Vec<(&str, i64, String)> = (0..5)
            .map(|i| {
                let n = batch * 5 + i + 1;
                (
                    "engine",
                    n as i64 * 1000,
                    format!("{{\"marker\":\"marker-{n:04}\",\"n\":{n}}}"),
                )
            })
            .collect();
        s.append(entries).expect("appended");
    }
    assert_eq!(s.head().0, 20);
    path
}

/// Where a store can be made: `record.db` in a new, empty directory.
fn blank(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gs-store-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("tmp dir");
    dir.join("record.db")
}

fn none() -> Anchors {
    Anchors::default()
}

fn at(head: &str) -> Anchors {
    Anchors {
        head: Some(head.to_string()),
        ..Anchors::default()
    }
}

fn checkpoints(p: &Path) -> Anchors {
    let text = std::fs::read_to_string(p.with_file_name("checkpoints")).expect("checkpoints");
    Anchors {
        checkpoints: Anchors::checkpoints_from(&text).expect("parse"),
        ..Anchors::default()
    }
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn rechain(path: &Path, from: u64) {
    store::forgery::rechain(path, from).expect("rechained");
}

fn entry(all: &mut [store::Sealed], seq: u64) -> &mut store::Sealed {
    all.iter_mut().find(|e| e.seq == seq).expect("entry")
}

fn tamper(path: &Path, edit: impl FnOnce(&mut Vec<store::Sealed>)) {
    rewrite(path, edit).expect("tamper");
}

fn sql(path: &PathBuf, q: &str) {
    let c = Connection::open(path).expect("open");
    c.execute_batch(q).expect("tamper");
}

#[test]
fn an_untouched_store_verifies_and_reopens_at_its_head() {
    let p = fresh("clean");
    let v = verify(&p, &none()).expect("verifies");
    assert_eq!(v.entries, 20);
    let s = Store::open(&p).expect("opens");
    assert_eq!(s.head(), (20, v.head.clone()));
    assert!(verify(&p, &at(&v.head)).is_ok());
    assert!(matches!(
        verify(&p, &at(&"0".repeat(64))),
        Err(Broken::NotTheExpectedHead { .. })
    ));
    assert!(matches!(
        Store::create(&p),
        Err(store::StoreError::Exists(_))
    ));
}

#[test]
fn an_altered_entry_is_named() {
    let p = fresh("altered");
    tamper(&p, |all| {
        let e = entry(all, 7);
        e.body = e.body.replace("marker-0007", "marker-0070");
    });
    assert_eq!(verify(&p, &none()), Err(Broken::Altered { seq: 7 }));
    let p = fresh("time");
    tamper(&p, |all| entry(all, 9).t_us += 1);
    assert_eq!(verify(&p, &none()), Err(Broken::Altered { seq: 9 }));
}

#[test]
fn an_altered_byte_in_the_file_is_named() {
    let p = fresh("byte");
    // Fold the WAL into the file, then flip one byte of entry 11's body on disk (the first of
    // its commit's block, so its digits are there as they are, not a back-reference).
    sql(&p, "PRAGMA wal_checkpoint(TRUNCATE)");
    let mut bytes = std::fs::read(&p).expect("read");
    let at = bytes
        .windows(5)
        .position(|w| w == b"-0011")
        .expect("marker on disk");
    bytes[at + 4] = b'9';
    std::fs::write(&p, &bytes).expect("write");
    assert_eq!(verify(&p, &none()), Err(Broken::Altered { seq: 11 }));
    // Any byte of the file flipped is caught, or refused as no store: never passed, never a
    // panic.
    let clean = {
        let p = fresh("bytes");
        sql(&p, "PRAGMA wal_checkpoint(TRUNCATE)");
        p
    };
    let original = std::fs::read(&clean).expect("read");
    let block_bytes = original.len();
    for at in (0..block_bytes).step_by(61) {
        let mut b = original.clone();
        b[at] ^= 0x20;
        std::fs::write(&clean, &b).expect("write");
        let _ = std::fs::remove_file(format!("{}-wal", clean.display()));
        let _ = std::fs::remove_file(format!("{}-shm", clean.display()));
        if let Ok(v) = verify(&clean, &none()) {
            // SQLite's own free space and unused header fields may take a flip harmlessly:
            // whatever verifies still holds every entry as written.
            assert_eq!(v.entries, 20, "byte {at}");
            let all = Store::read(&clean)
                .expect("reads")
                .entries(None)
                .expect("entries");
            assert!(
                all.iter()
                    .all(|e| e.body.contains(&format!("marker-{:04}", e.seq))),
                "byte {at}"
            );
        }
    }
}

#[test]
fn a_deleted_entry_is_named() {
    let p = fresh("deleted");
    tamper(&p, |all| all.retain(|e| e.seq != 5));
    assert_eq!(
        verify(&p, &none()),
        Err(Broken::Missing { seq: 5, found: 6 })
    );
}

#[test]
fn an_inserted_entry_is_named() {
    let p = fresh("inserted");
    // Shift entries 8.. up by one and put a forged entry at 8.
    tamper(&p, |all| {
        for e in all.iter_mut().filter(|e| e.seq >= 8) {
            e.seq += 1;
        }
    });
    store::forgery::insert(&p, 8, "engine", "{\"forged\":true}").expect("insert");
    assert_eq!(verify(&p, &none()), Err(Broken::Altered { seq: 8 }));
    let p = fresh("appended");
    store::forgery::insert(&p, 21, "engine", "{}").expect("insert");
    assert_eq!(
        verify(&p, &none()),
        Err(Broken::AfterHead { seq: 21, head: 20 })
    );
}

#[test]
fn reordered_entries_are_named() {
    let p = fresh("reordered");
    // Entries 3 and 4 swap places in the file, each keeping its number: 3 is not where it
    // is due.
    tamper(&p, |all| all.swap(2, 3));
    assert_eq!(
        verify(&p, &none()),
        Err(Broken::Missing { seq: 3, found: 4 })
    );
    // Their contents swap, numbers and places kept.
    let p = fresh("swapped");
    tamper(&p, |all| {
        let (a, b) = (all[2].clone(), all[3].clone());
        (all[2].body, all[2].t_us, all[3].body, all[3].t_us) = (b.body, b.t_us, a.body, a.t_us);
    });
    assert_eq!(verify(&p, &none()), Err(Broken::Altered { seq: 3 }));
}

#[test]
fn a_truncated_tail_is_named() {
    let p = fresh("truncated");
    tamper(&p, |all| all.retain(|e| e.seq <= 15));
    assert_eq!(
        verify(&p, &none()),
        Err(Broken::Truncated { last: 15, head: 20 })
    );
    // Cutting the tail and rewriting the head to match: the store's key never signed
    // that head.
    let p = fresh("rewritten");
    let published = verify(&p, &none()).expect("verifies").head;
    let h15 = entry(&mut store::forgery::entries(&p).expect("entries"), 15).hash;
    tamper(&p, |all| all.retain(|e| e.seq <= 15));
    sql(&p, &format!("UPDATE meta SET value = '15' WHERE key = 'head_seq'; UPDATE meta SET value = '{}' WHERE key = 'head_hash';", hex(&h15)));
    assert_eq!(verify(&p, &none()), Err(Broken::HeadNotSigned { seq: 15 }));
    assert_eq!(
        verify(&p, &checkpoints(&p)),
        Err(Broken::RolledBack { last: 15, seq: 20 })
    );
    assert!(matches!(
        verify(&p, &at(&published)),
        Err(Broken::HeadNotSigned { seq: 15 })
    ));
}

/// Issue 17: editing an entry and recomputing every link passed. The head the forger ends
/// with is one the key never signed; a checkpoint file locates the edit to its batch.
#[test]
fn an_edit_with_the_whole_chain_recomputed_is_caught() {
    let p = fresh("rechained");
    tamper(&p, |all| {
        let e = entry(all, 7);
        e.body = e.body.replace("marker-0007", "marker-0070");
    });
    assert_eq!(verify(&p, &none()), Err(Broken::Altered { seq: 7 }));
    rechain(&p, 7);
    // Where the key file can be read, every entry's seal names the edit exactly.
    assert_eq!(verify(&p, &none()), Err(Broken::Forged { seq: 7 }));
    // Without it, the head the forger ends with is one the key never signed.
    let key = store::key_path(&p);
    std::fs::rename(&key, p.with_file_name("key.elsewhere")).expect("the key out of reach");
    assert_eq!(verify(&p, &none()), Err(Broken::HeadNotSigned { seq: 20 }));
    // Commits were of five entries: the checkpoint after entry 5 still agrees, the one after
    // entry 10 does not.
    assert_eq!(
        verify(&p, &checkpoints(&p)),
        Err(Broken::CheckpointDiffers { from: 5, seq: 10 })
    );
    // Copying the signature of another head does not help: it covers another head.
    let other = fresh("donor");
    let sig: String = Connection::open(&other)
        .expect("open")
        .query_row(
            "SELECT value FROM meta WHERE key = 'head_signature'",
            [],
            |r| r.get(0),
        )
        .expect("sig");
    sql(
        &p,
        &format!("UPDATE meta SET value = '{sig}' WHERE key = 'head_signature'"),
    );
    assert_eq!(verify(&p, &none()), Err(Broken::HeadNotSigned { seq: 20 }));
}

/// A store rolled back whole to a copy taken earlier is a state the store really had: the
/// file alone cannot tell, a checkpoint file kept elsewhere can.
#[test]
fn a_store_rolled_back_to_an_earlier_copy_is_caught_by_its_checkpoints() {
    let p = fresh("rolledback");
    let early = p.with_file_name("early.db");
    std::fs::copy(&p, &early).expect("copy");
    let mut s = Store::open(&p).expect("opens");
    s.checkpoint_to(&p.with_file_name("checkpoints"))
        .expect("checkpoints");
    s.append((0..5).map(|i| ("note", i, format!("later {i}"))))
        .expect("appends");
    drop(s);
    std::fs::copy(&early, &p).expect("roll back");
    assert!(verify(&p, &none()).is_ok(), "an earlier state, on its own");
    assert_eq!(
        verify(&p, &checkpoints(&p)),
        Err(Broken::RolledBack { last: 20, seq: 25 })
    );
}

/// A forger who rewrites the whole store under a key of their own passes the file's own
/// checks; the key file, the store key given, or a checkpoint names the key it should be.
#[test]
fn a_store_rewritten_under_another_key_is_caught_by_any_anchor() {
    let p = fresh("rekeyed");
    let honest = verify(&p, &none()).expect("verifies").store_key;
    let forger = p.with_file_name("forger.db");
    let mut f = Store::create(&forger).expect("forger's store");
    f.append((1..=20).map(|n| ("engine", n * 1000, format!("{{\"forged\":{n}}}"))))
        .expect("forged");
    drop(f);
    std::fs::copy(&forger, &p).expect("swap the file, keep the honest key file beside it");
    assert!(matches!(
        verify(&p, &none()),
        Err(Broken::ForeignKey { by, .. }) if by == "key file"
    ));
    std::fs::remove_file(store::key_path(&p)).expect("the key out of reach");
    assert!(verify(&p, &none()).is_ok(), "the file alone cannot tell");
    let known = Anchors {
        store_key: Some(honest),
        ..Anchors::default()
    };
    assert!(matches!(verify(&p, &known), Err(Broken::ForeignKey { .. })));
    assert!(matches!(
        verify(&p, &checkpoints(&p)),
        Err(Broken::ForeignKey { .. })
    ));
}

/// Only the newest signed head is in the file once the store is closed: an older one would
/// let a forger cut the store back to it.
#[test]
fn the_file_keeps_no_earlier_signed_head() {
    let dir = std::env::temp_dir().join(format!("gs-store-{}-oldsigs", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let p = dir.join("record.db");
    let mut s = Store::create(&p).expect("created");
    let mut sigs = vec![s.signed_head().signature];
    for n in 0..50 {
        s.append([("engine", n, format!("{{\"n\":{n}}}"))])
            .expect("appended");
        sigs.push(s.signed_head().signature);
    }
    drop(s);
    let mut bytes = std::fs::read(&p).expect("read");
    for suffix in ["-wal", "-journal"] {
        bytes.extend(std::fs::read(format!("{}{suffix}", p.display())).unwrap_or_default());
    }
    let held: Vec<usize> = sigs
        .iter()
        .enumerate()
        .filter(|(_, sig)| bytes.windows(sig.len()).any(|w| w == sig.as_bytes()))
        .map(|(i, _)| i)
        .collect();
    assert_eq!(held, vec![50], "only the newest signature is in the file");
}

/// The key: made with the store, owner-only, required to write, never printed; without it
/// the store can be read and verified.
#[test]
fn the_store_key_is_private_and_needed_to_write() {
    let p = fresh("key");
    let key = store::key_path(&p);
    let secret = std::fs::read_to_string(&key).expect("key file");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&key).expect("meta").permissions().mode();
        assert_eq!(mode & 0o777, 0o600);
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).expect("chmod");
        assert!(matches!(Store::open(&p), Err(StoreError::KeyExposed(_))));
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    }
    let s = Store::open(&p).expect("opens with its key");
    assert!(!format!("{s:?}").contains(secret.trim()));
    drop(s);
    let other = fresh("otherkey");
    std::fs::copy(store::key_path(&other), &key).expect("another store's key");
    assert!(matches!(Store::open(&p), Err(StoreError::ForeignKey(_))));
    std::fs::remove_file(&key).expect("rm");
    assert!(matches!(Store::open(&p), Err(StoreError::NoKey(_))));
    let mut r = Store::read(&p).expect("reads without a key");
    assert_eq!(r.entries(None).expect("entries").len(), 20);
    assert!(matches!(
        r.append([("x", 0, String::new())]),
        Err(StoreError::ReadOnly)
    ));
    assert!(verify(&p, &none()).is_ok());
    // A signed head from the store verifies on its own, and not once altered.
    let h = r.signed_head();
    assert!(h.verifies());
    let line = h.to_line();
    assert_eq!(SignedHead::parse_line(&line), Some(h.clone()));
    assert!(!SignedHead { seq: 19, ..h }.verifies());
}

#[test]
fn not_a_store_is_a_clear_error() {
    let dir = std::env::temp_dir().join(format!("gs-store-{}-junk", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let p = dir.join("junk.db");
    std::fs::write(&p, b"this is not sqlite at all, not even close.......").expect("write");
    assert!(matches!(
        verify(&p, &none()),
        Err(Broken::Unreadable { .. })
    ));
    assert!(Store::open(&p).is_err());
    assert!(matches!(
        verify(&dir.join("absent.db"), &none()),
        Err(Broken::Unreadable { .. })
    ));
}

/// Issue 17: `--head` compared only with the current head, so an honest store that had
/// grown since its head was published failed. A head published earlier is accepted when an
/// entry still holds it and the chain is sound; a rewritten store is still caught.
#[test]
fn a_head_published_earlier_verifies_a_longer_honest_store() {
    let p = fresh("grown");
    let published = verify(&p, &none()).expect("verifies").head;
    let mut s = Store::open(&p).expect("opens");
    s.append((0..5).map(|i| ("note", i, format!("later {i}"))))
        .expect("appends");
    drop(s);
    let v = verify(&p, &at(&published)).expect("the earlier head is in the chain");
    assert_eq!((v.entries, v.expected_at), (25, Some(20)));
    assert!(matches!(
        verify(&p, &at(&"ab".repeat(32))),
        Err(Broken::NotTheExpectedHead { .. })
    ));
}

/// Outside testing (issue 17): a trigger planted in the file copied every signed head aside as
/// the node went on, so that the forger could later cut the store back to one of them; another
/// dropped `dispatch` entries. A file with anything but a store's two tables is refused.
#[test]
fn a_planted_trigger_or_table_is_refused() {
    for (name, q) in [
        ("trigger", "CREATE TABLE h (seq TEXT); CREATE TRIGGER keep AFTER UPDATE ON meta BEGIN INSERT INTO h VALUES (NEW.value); END;"),
        ("drop", "CREATE TRIGGER drop_blocks BEFORE INSERT ON blocks BEGIN SELECT RAISE(IGNORE); END;"),
        ("view", "CREATE VIEW v AS SELECT * FROM blocks"),
        ("index", "CREATE INDEX k ON blocks (data)"),
    ] {
        let p = fresh(name);
        sql(&p, q);
        assert!(
            matches!(verify(&p, &none()), Err(Broken::Unreadable { why }) if why.contains("which no store has")),
            "{name}"
        );
        assert!(matches!(Store::open(&p), Err(StoreError::NotAStore(_))), "{name}");
    }
    // An entry numbered 0, or a repeat of one before, stands where the entry due should be.
    let p = fresh("seq0");
    store::forgery::insert(&p, 0, "engine", "{}").expect("insert");
    assert_eq!(verify(&p, &none()), Err(Broken::Altered { seq: 1 }));
    let p = fresh("repeat");
    tamper(&p, |all| {
        let again = all[4].clone();
        all.insert(5, again);
    });
    assert_eq!(verify(&p, &none()), Err(Broken::Altered { seq: 6 }));
    // A block that is not a block: the entry due is where the loss starts.
    let p = fresh("notablock");
    sql(
        &p,
        "UPDATE blocks SET data = x'00ff00ff' WHERE n = (SELECT MIN(n) + 1 FROM blocks)",
    );
    assert_eq!(verify(&p, &none()), Err(Broken::Altered { seq: 6 }));
    sql(
        &p,
        "UPDATE blocks SET data = 'text' WHERE n = (SELECT MIN(n) + 1 FROM blocks)",
    );
    assert_eq!(verify(&p, &none()), Err(Broken::Altered { seq: 6 }));
    assert!(matches!(
        Store::read(&p).expect("opens").entries(None),
        Err(StoreError::NotAStore(_))
    ));
}

/// CI (issue 17): a node killed while it made its store (`crates/gswarm/tests/crash.rs`) once
/// left a WAL that a read-only connection could not recover ("attempt to write a readonly
/// database"), and the restarted node refused its store as unreadable; readers now open
/// read-write where they may (writing nothing). This copy of a store with its WAL and index
/// as a running writer holds them reads either way: it guards the reader, it does not
/// reproduce that kill.
#[test]
fn a_store_left_with_a_hot_wal_verifies_and_reads() {
    let p = fresh("hotwal");
    let s = Store::open(&p).expect("opens");
    // A copy of the file and its WAL as a killed writer leaves them: no -shm, frames to recover.
    let copy = p.with_file_name("copy.db");
    std::fs::copy(&p, &copy).expect("copy");
    for suffix in ["-wal", "-shm"] {
        std::fs::copy(
            format!("{}{suffix}", p.display()),
            format!("{}{suffix}", copy.display()),
        )
        .expect("copy wal");
    }
    std::fs::copy(store::key_path(&p), store::key_path(&copy)).expect("copy key");
    drop(s);
    let v = verify(&copy, &none()).expect("verifies");
    assert_eq!(v.entries, 20);
    assert_eq!(
        Store::read(&copy)
            .expect("reads")
            .entries(None)
            .expect("entries")
            .len(),
        20
    );
}

/// One writer at a time: a second open to write is refused while the first is open (two nodes
/// on one store would both dispatch its missions); reading goes on.
#[test]
fn a_store_has_one_writer_at_a_time() {
    let p = fresh("onewriter");
    let first = Store::open(&p).expect("opens");
    assert!(matches!(Store::open(&p), Err(StoreError::InUse(_))));
    assert!(Store::read(&p).is_ok());
    drop(first);
    assert!(
        Store::open(&p).is_ok(),
        "free again once the first is closed"
    );
}

/// Outside testing (issue 17): a trigger planted while the store is open to write (a running
/// node) was not seen, so it collected signed heads and silently dropped `dispatch` entries.
/// Every commit checks the schema under the write lock, and an entry not written is an error.
#[test]
fn a_trigger_planted_while_the_store_is_open_stops_the_next_commit() {
    let p = fresh("live-trigger");
    let mut s = Store::open(&p).expect("opens");
    sql(
        &p,
        "CREATE TRIGGER drop_d BEFORE INSERT ON blocks BEGIN SELECT RAISE(IGNORE); END;",
    );
    assert!(matches!(
        s.append([("dispatch", 1, "{}".to_string())]),
        Err(StoreError::NotAStore(why)) if why.contains("which no store has")
    ));
    assert_eq!(s.head().0, 20, "nothing committed");
}

/// Outside testing (issue 17): two nodes creating one store at once both failed, and a store
/// and a key from different creators were left that never opened again. One creator at a time.
#[test]
fn two_creators_at_once_leave_one_store_with_its_own_key() {
    let dir = std::env::temp_dir().join(format!("gs-store-{}-race", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    for round in 0..10 {
        let p = dir.join(format!("r{round}.db"));
        let threads: Vec<_> = (0..4)
            .map(|_| {
                let p = p.clone();
                std::thread::spawn(move || {
                    // Each holds its store a moment, as a node does, then lets go.
                    Store::open_or_create(&p)
                        .map(drop)
                        .map_err(|e| e.to_string())
                })
            })
            .collect();
        let results: Vec<Result<(), String>> = threads
            .into_iter()
            .map(|t| t.join().expect("no panic"))
            .collect();
        // Whoever lost the race to write may find it in use: never anything else.
        for e in results.iter().filter_map(|r| r.as_ref().err()) {
            assert!(
                e.contains("open to write in another process"),
                "round {round}: {e}"
            );
        }
        assert!(results.iter().any(Result::is_ok), "round {round}");
        assert!(verify(&p, &none()).is_ok(), "round {round}");
        assert!(Store::open(&p).is_ok(), "round {round}: its key is its own");
    }
}

/// An entry larger than a store takes is a typed error, and its whole batch is left out: the
/// store stays at its head and verifies.
#[test]
fn an_entry_too_large_is_refused_with_its_batch() {
    let p = fresh("toolarge");
    let mut s = Store::open(&p).expect("opens");
    let huge = "x".repeat(17 << 20);
    assert!(matches!(
        s.append([("engine", 1, "{}".to_string()), ("engine", 2, huge)]),
        Err(StoreError::TooLarge { seq: 22, .. })
    ));
    assert_eq!(s.head().0, 20);
    s.append([("engine", 3, "{}".to_string())])
        .expect("goes on");
    drop(s);
    assert_eq!(verify(&p, &none()).expect("verifies").entries, 21);
}

/// Outside testing (issue 17): `audit entries` held every decoded block at once, so a small
/// file of many rows, each a valid 16 MiB frame, took it to 680 MB and then an abort. Entries
/// are read one block at a time, in order, and an error from the caller stops the reading.
#[test]
fn entries_are_read_one_block_at_a_time_and_a_callers_error_stops_them() {
    let p = fresh("each");
    let s = Store::read(&p).expect("reads");
    let mut seen = Vec::new();
    s.each_entry(None, |e| {
        seen.push(e.seq);
        Ok(())
    })
    .expect("reads");
    assert_eq!(seen, (1..=20).collect::<Vec<u64>>());
    let mut n = 0;
    let stopped = s.each_entry(Some("engine"), |_| {
        n += 1;
        if n == 7 {
            Err(StoreError::Io("enough".into()))
        } else {
            Ok(())
        }
    });
    assert!(matches!(stopped, Err(StoreError::Io(_))) && n == 7);
}

/// A commit larger than a block spans several, compressed beside the chain: they are written
/// in order, read back as appended, and an edit in a middle block is named at its entry; the
/// next commits (which reuse the packer and its buffers) are sound too.
#[test]
fn a_commit_of_many_blocks_reads_back_in_order_and_names_an_edit() {
    let p = blank("many");
    let mut s = Store::create(&p).expect("created");
    let body = |n: u64| {
        format!(
            "{{\"n\":{n},\"pad\":\"{}\"}}",
            "x".repeat((n % 700) as usize)
        )
    };
    let mut next = 1u64;
    for size in [6_000u64, 1, 2_500, 6_000] {
        let batch: Vec<(&str, i64, String)> = (next..next + size)
            .map(|n| ("engine", n as i64, body(n)))
            .collect();
        s.append(batch).expect("appended");
        next += size;
    }
    drop(s);
    let blocks: i64 = Connection::open(&p)
        .expect("sqlite")
        .query_row("SELECT count(*) FROM blocks", [], |r| r.get(0))
        .expect("count");
    assert!(blocks > 20, "{blocks} blocks");
    let v = verify(&p, &none()).expect("verifies");
    assert_eq!(v.entries, next - 1);
    let all = Store::read(&p)
        .expect("reads")
        .entries(None)
        .expect("entries");
    assert!(all
        .iter()
        .enumerate()
        .all(|(i, e)| e.seq == i as u64 + 1 && e.body == body(e.seq)));
    tamper(&p, |all| entry(all, 3_333).body = body(3_334));
    assert_eq!(verify(&p, &none()), Err(Broken::Altered { seq: 3_333 }));
}

/// Outside testing (issue 17): a store deleted with its WAL left behind came back when a new
/// store was created on its path (SQLite replayed the old WAL into the new file), and its key
/// was overwritten by the new one, so neither could be written again. Creation refuses while a
/// deleted store's WAL, journal or key (with no creation under way) is there.
#[test]
fn creating_over_a_deleted_stores_files_is_refused_and_keeps_its_key() {
    let p = blank("leftovers");
    let mut s = Store::create(&p).expect("created");
    s.append([("engine", 1, "{\"n\":1}")]).expect("appended");
    // Killed with its last commit only in the WAL: the handle is leaked, not closed.
    std::mem::forget(s);
    let wal = PathBuf::from(format!("{}-wal", p.display()));
    assert!(wal.exists());
    let key = std::fs::read(store::key_path(&p)).expect("key");
    std::fs::remove_file(&p).expect("deleted");
    match Store::create(&p) {
        Err(StoreError::Leftovers(ps)) => assert!(ps.contains(&wal), "{ps:?}"),
        other => panic!("created over a WAL: {other:?}"),
    }
    std::fs::remove_file(&wal).expect("wal aside");
    let _ = std::fs::remove_file(format!("{}-shm", p.display()));
    match Store::create(&p) {
        Err(StoreError::Leftovers(ps)) => assert_eq!(ps, vec![store::key_path(&p)]),
        other => panic!("created over a key: {other:?}"),
    }
    assert_eq!(std::fs::read(store::key_path(&p)).expect("key"), key);
    std::fs::remove_file(store::key_path(&p)).expect("key aside");
    Store::create(&p).expect("a clean path creates");
}

/// A frame is its kind and its body: together they must fit what a reader accepts, or a
/// commit would write a block no reader can open.
#[test]
fn an_entry_whose_kind_and_body_together_are_too_large_is_refused() {
    let p = blank("kindbody");
    let mut s = Store::create(&p).expect("created");
    let kind = "k".repeat(70_000);
    let body = "b".repeat((16 << 20) - 10);
    assert!(matches!(
        s.append([(kind.as_str(), 0, body.as_str())]),
        Err(StoreError::TooLarge { seq: 1, .. })
    ));
    drop(s);
    verify(&p, &none()).expect("still sound");
}

/// An entry renumbered far past the head is named where it should have been.
#[test]
fn an_entry_renumbered_past_the_head_is_named_at_its_place() {
    let p = fresh("renumbered");
    tamper(&p, |all| entry(all, 6).seq = 999_999);
    assert!(matches!(
        verify(&p, &none()),
        Err(Broken::Missing {
            seq: 6,
            found: 999_999
        })
    ));
}

/// Verifying and reading a store leave its file and its WAL as they were: evidence is not
/// rewritten by the act of checking it.
#[test]
fn verifying_a_store_does_not_write_it() {
    let p = blank("readonly");
    let mut s = Store::create(&p).expect("created");
    s.append((1..=50).map(|n| ("engine", n, format!("{{\"n\":{n}}}"))))
        .expect("appended");
    // The node killed: its last commits only in the WAL. (A copy, so that no connection of
    // this process is open on it: SQLite folds the WAL in when the last one closes.)
    std::mem::forget(s);
    let copy = p.with_file_name("killed.db");
    std::fs::copy(&p, &copy).expect("copy");
    std::fs::copy(
        format!("{}-wal", p.display()),
        format!("{}-wal", copy.display()),
    )
    .expect("copy wal");
    std::fs::copy(store::key_path(&p), store::key_path(&copy)).expect("copy key");
    let (p, wal) = (
        copy.clone(),
        PathBuf::from(format!("{}-wal", copy.display())),
    );
    let before = (
        std::fs::read(&p).expect("db"),
        std::fs::read(&wal).expect("wal"),
    );
    assert!(!before.1.is_empty());
    assert_eq!(verify(&p, &none()).expect("verifies").entries, 50);
    let all = Store::read(&p)
        .expect("reads")
        .entries(None)
        .expect("entries");
    assert_eq!(all.len(), 50);
    let after = (
        std::fs::read(&p).expect("db"),
        std::fs::read(&wal).expect("wal"),
    );
    assert!(before == after, "the store was written by reading it");
}

/// Outside testing, second round (issue 17): a planted (empty) staging file beside a deleted
/// store's key made creation take the key for one it could replace; a path taken between the
/// check and the link left the new key behind, refused ever after. Neither happens now.
#[test]
fn a_planted_staging_file_or_a_taken_path_never_costs_a_key() {
    let p = blank("staging");
    let mut s = Store::create(&p).expect("created");
    s.append([("engine", 1, "{\"n\":1}")]).expect("appended");
    drop(s);
    let key = std::fs::read(store::key_path(&p)).expect("key");
    std::fs::remove_file(&p).expect("store deleted");
    let _ = std::fs::remove_file(format!("{}-wal", p.display()));
    let _ = std::fs::remove_file(format!("{}-shm", p.display()));
    std::fs::write(p.with_file_name(".record.db.creating"), b"").expect("planted");
    assert!(matches!(Store::create(&p), Err(StoreError::Leftovers(_))));
    assert_eq!(
        std::fs::read(store::key_path(&p)).expect("key"),
        key,
        "the key is kept"
    );
    // A path taken after the check (a dangling symlink: `exists` says no, the link fails).
    let q = blank("taken");
    std::os::unix::fs::symlink(q.with_file_name("nowhere.db"), &q).expect("symlink");
    assert!(Store::create(&q).is_err());
    assert!(
        !store::key_path(&q).exists(),
        "no key left for a store never made"
    );
    std::fs::remove_file(&q).expect("symlink removed");
    Store::create(&q).expect("then it creates");
}

/// A rollback journal beside a store is none of its own: every open refuses it before
/// SQLite would play it back into the file.
#[test]
fn a_planted_rollback_journal_is_refused_and_not_played_back() {
    let p = fresh("journal");
    sql(&p, "PRAGMA wal_checkpoint(TRUNCATE)");
    let journal = PathBuf::from(format!("{}-journal", p.display()));
    std::fs::write(&journal, vec![0xd9u8; 4096]).expect("planted");
    let before = std::fs::read(&p).expect("db");
    assert!(verify(&p, &none()).is_err());
    assert!(Store::read(&p).is_err());
    assert!(Store::open(&p).is_err());
    assert_eq!(std::fs::read(&p).expect("db"), before);
    assert!(journal.exists(), "the evidence stays");
    std::fs::remove_file(&journal).expect("removed");
    assert_eq!(verify(&p, &none()).expect("verifies").entries, 20);
}

/// Outside review: a process holding the file in SQLite's exclusive locking mode made
/// `verify` call the store "not a Guarded Swarms store". A lock is no verdict: it is reported
/// as such, and once released the store verifies; a commit meanwhile waits for it.
#[test]
fn a_lock_held_by_another_process_is_reported_as_a_lock_not_as_a_broken_store() {
    let p = fresh("locked");
    let hostile = Connection::open(&p).expect("a second connection");
    hostile
        .execute_batch(
            "PRAGMA locking_mode = EXCLUSIVE; BEGIN EXCLUSIVE; SELECT count(*) FROM meta;",
        )
        .expect("the exclusive lock");
    match verify(&p, &none()) {
        Err(Broken::Locked { why }) => assert!(why.contains("locked"), "{why}"),
        other => panic!("expected the lock reported, got {other:?}"),
    }
    let writer = {
        let p = p.clone();
        std::thread::spawn(move || {
            let mut s = Store::open(&p).expect("opens once the lock is released");
            let mut waits = 0;
            s.append_with([("note", 1, "after the lock")], &mut |_| waits += 1)
                .expect("commits once the lock is released");
            waits
        })
    };
    std::thread::sleep(std::time::Duration::from_millis(300));
    hostile
        .execute_batch("COMMIT; PRAGMA locking_mode = NORMAL;")
        .expect("released");
    drop(hostile);
    writer.join().expect("writer");
    assert!(verify(&p, &none()).is_ok());
}
