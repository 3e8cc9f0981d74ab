//! Every way of tampering with a store is caught by `verify`, at the right entry.

use rusqlite::{params, Connection};
use std::path::PathBuf;
use store::{verify, Broken, Store};

fn fresh(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gs-store-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let path = dir.join("record.db");
    let mut s = Store::create(&path).expect("created");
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

fn sql(path: &PathBuf, q: &str) {
    let c = Connection::open(path).expect("open");
    c.execute_batch(q).expect("tamper");
}

#[test]
fn an_untouched_store_verifies_and_reopens_at_its_head() {
    let p = fresh("clean");
    let v = verify(&p, None).expect("verifies");
    assert_eq!(v.entries, 20);
    let s = Store::open(&p).expect("opens");
    assert_eq!(s.head(), (20, v.head.clone()));
    assert!(verify(&p, Some(&v.head)).is_ok());
    assert!(matches!(
        verify(&p, Some(&"0".repeat(64))),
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
    sql(
        &p,
        "UPDATE entries SET body = replace(body, 'marker-0007', 'marker-0070') WHERE seq = 7",
    );
    assert_eq!(verify(&p, None), Err(Broken::Altered { seq: 7 }));
    let p = fresh("time");
    sql(&p, "UPDATE entries SET t_us = t_us + 1 WHERE seq = 9");
    assert_eq!(verify(&p, None), Err(Broken::Altered { seq: 9 }));
}

#[test]
fn an_altered_byte_in_the_file_is_named() {
    let p = fresh("byte");
    // Fold the WAL into the file, then flip one byte of entry 12's body on disk.
    sql(&p, "PRAGMA wal_checkpoint(TRUNCATE)");
    let mut bytes = std::fs::read(&p).expect("read");
    let at = bytes
        .windows(11)
        .position(|w| w == b"marker-0012")
        .expect("marker on disk");
    bytes[at + 10] = b'9';
    std::fs::write(&p, &bytes).expect("write");
    assert_eq!(verify(&p, None), Err(Broken::Altered { seq: 12 }));
}

#[test]
fn a_deleted_entry_is_named() {
    let p = fresh("deleted");
    sql(&p, "DELETE FROM entries WHERE seq = 5");
    assert_eq!(verify(&p, None), Err(Broken::Missing { seq: 5, found: 6 }));
}

#[test]
fn an_inserted_entry_is_named() {
    let p = fresh("inserted");
    // Shift entries 8.. up by one and put a forged entry at 8.
    sql(&p, "UPDATE entries SET seq = -seq WHERE seq >= 8; UPDATE entries SET seq = 1 - seq WHERE seq < 0;");
    {
        let c = Connection::open(&p).expect("open");
        c.execute(
            "INSERT INTO entries (seq, kind, t_us, body, hash) VALUES (8, 'engine', 7500, '{\"forged\":true}', ?1)",
            params![vec![0u8; 32]],
        )
        .expect("insert");
    }
    assert_eq!(verify(&p, None), Err(Broken::Altered { seq: 8 }));
    let p = fresh("appended");
    {
        let c = Connection::open(&p).expect("open");
        c.execute(
            "INSERT INTO entries (seq, kind, t_us, body, hash) VALUES (21, 'engine', 1, '{}', ?1)",
            params![vec![0u8; 32]],
        )
        .expect("insert");
    }
    assert_eq!(
        verify(&p, None),
        Err(Broken::AfterHead { seq: 21, head: 20 })
    );
}

#[test]
fn reordered_entries_are_named() {
    let p = fresh("reordered");
    sql(
        &p,
        "UPDATE entries SET seq = -3 WHERE seq = 3; UPDATE entries SET seq = 3 WHERE seq = 4; UPDATE entries SET seq = 4 WHERE seq = -3;",
    );
    assert_eq!(verify(&p, None), Err(Broken::Altered { seq: 3 }));
}

#[test]
fn a_truncated_tail_is_named() {
    let p = fresh("truncated");
    sql(&p, "DELETE FROM entries WHERE seq > 15");
    assert_eq!(
        verify(&p, None),
        Err(Broken::Truncated { last: 15, head: 20 })
    );
    // Cutting the tail and rewriting the head is caught against a published head.
    let p = fresh("rewritten");
    let published = verify(&p, None).expect("verifies").head;
    let c = Connection::open(&p).expect("open");
    let h15: Vec<u8> = c
        .query_row("SELECT hash FROM entries WHERE seq = 15", [], |r| r.get(0))
        .expect("hash");
    let hex: String = h15.iter().map(|b| format!("{b:02x}")).collect();
    c.execute_batch(&format!("DELETE FROM entries WHERE seq > 15; UPDATE meta SET value = '15' WHERE key = 'head_seq'; UPDATE meta SET value = '{hex}' WHERE key = 'head_hash';")).expect("rewrite");
    drop(c);
    assert!(verify(&p, None).is_ok(), "consistent on its own");
    assert!(matches!(
        verify(&p, Some(&published)),
        Err(Broken::NotTheExpectedHead { .. })
    ));
}

#[test]
fn not_a_store_is_a_clear_error() {
    let dir = std::env::temp_dir().join(format!("gs-store-{}-junk", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let p = dir.join("junk.db");
    std::fs::write(&p, b"this is not sqlite at all, not even close.......").expect("write");
    assert!(matches!(verify(&p, None), Err(Broken::Unreadable { .. })));
    assert!(Store::open(&p).is_err());
    assert!(matches!(
        verify(&dir.join("absent.db"), None),
        Err(Broken::Unreadable { .. })
    ));
}

/// Issue 17: `--head` compared only with the current head, so an honest store that had
/// grown since its head was published failed. A head published earlier is accepted when an
/// entry still holds it and the chain is sound; a rewritten store is still caught.
#[test]
fn a_head_published_earlier_verifies_a_longer_honest_store() {
    let p = fresh("grown");
    let published = verify(&p, None).expect("verifies").head;
    let mut s = Store::open(&p).expect("opens");
    s.append((0..5).map(|i| ("note", i, format!("later {i}"))))
        .expect("appends");
    drop(s);
    let v = verify(&p, Some(&published)).expect("the earlier head is in the chain");
    assert_eq!((v.entries, v.expected_at), (25, Some(20)));
    assert!(matches!(
        verify(&p, Some(&"ab".repeat(32))),
        Err(Broken::NotTheExpectedHead { .. })
    ));
}
