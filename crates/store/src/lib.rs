//! The durable record: an append-only, hash-chained event store on SQLite.
//!
//! This crate owns the store's file format, its chain, its durability policy and its
//! verification. It knows nothing of nets, agents or vehicles: an entry is a kind, a time and
//! a JSON body, and callers decide what they mean. It must not interpret bodies.
//!
//! **Chain.** Entry `n` (from 1) carries `hash_n = BLAKE3(hash_{n−1} ‖ n ‖ t_us ‖ kind ‖
//! body)`, with `hash_0 = BLAKE3("guarded-swarms/store/v1")`. The head (last sequence number and
//! hash) is kept in the `meta` table, written in the same transaction as the entries. Any
//! altered byte of an entry, a deleted, inserted or reordered entry, or a truncated tail breaks
//! the chain or its agreement with the head, and [`verify`] names the first bad entry. A
//! forger who rewrites the whole file consistently is caught only against a head published
//! elsewhere (`gswarm audit head`, then `gswarm audit verify --head`).
//!
//! **Durability.** WAL journal, `synchronous = FULL`: a batch ([`Store::append`]) is one
//! transaction, and once `append` returns it has been fsynced and survives a crash or a power
//! cut. A crash loses at most the batch being written, which then simply is not there: the
//! chain stays valid and ends one batch earlier. Callers batch what must stand or fall
//! together (an input and everything the engine did with it).

use rusqlite::{params, Connection, OpenFlags, OptionalExtension};
use std::fmt;
use std::path::{Path, PathBuf};

/// One stored entry.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Entry {
    pub seq: u64,
    pub kind: String,
    /// Time of the entry in microseconds of the run's clock.
    pub t_us: i64,
    pub body: String,
}

#[derive(Debug)]
pub enum StoreError {
    Sqlite(rusqlite::Error),
    /// A file operation of store creation (the staging file, its link into place).
    Io(String),
    /// `create` on a path that exists.
    Exists(PathBuf),
    /// The file opens but is not a store of this format.
    NotAStore(String),
}

impl fmt::Display for StoreError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StoreError::Sqlite(e) => write!(f, "store: {e}"),
            StoreError::Io(e) => write!(f, "store: {e}"),
            StoreError::Exists(p) => write!(f, "{} exists already", p.display()),
            StoreError::NotAStore(why) => write!(f, "not a Guarded Swarms store: {why}"),
        }
    }
}

impl std::error::Error for StoreError {}

impl From<rusqlite::Error> for StoreError {
    fn from(e: rusqlite::Error) -> Self {
        StoreError::Sqlite(e)
    }
}

const FORMAT: &str = "guarded-swarms/store/v1";

fn genesis() -> [u8; 32] {
    *blake3::hash(FORMAT.as_bytes()).as_bytes()
}

fn link(prev: &[u8; 32], seq: u64, t_us: i64, kind: &str, body: &str) -> [u8; 32] {
    let mut h = blake3::Hasher::new();
    h.update(prev);
    h.update(&seq.to_le_bytes());
    h.update(&t_us.to_le_bytes());
    h.update(&(kind.len() as u64).to_le_bytes());
    h.update(kind.as_bytes());
    h.update(body.as_bytes());
    *h.finalize().as_bytes()
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// An open store, positioned at its head.
#[derive(Debug)]
pub struct Store {
    conn: Connection,
    seq: u64,
    head: [u8; 32],
}

fn pragmas(conn: &Connection) -> Result<(), StoreError> {
    conn.pragma_update(None, "journal_mode", "WAL")?;
    conn.pragma_update(None, "synchronous", "FULL")?;
    Ok(())
}

impl Store {
    /// Creates a new store at `path`; refuses a path that exists.
    ///
    /// All or nothing, whenever the process dies: the store is built under a staging name
    /// beside `path` (schema and head in one transaction, then closed and synced), and only
    /// then linked to `path` (a hard link, which fails rather than replace a store that
    /// appeared meanwhile) and the directory synced. A kill before the link leaves no store at
    /// `path` (the next creation starts again); after it, a complete one.
    pub fn create(path: &Path) -> Result<Store, StoreError> {
        if path.exists() {
            return Err(StoreError::Exists(path.to_path_buf()));
        }
        let io = |what: &str, e: std::io::Error| StoreError::Io(format!("{what}: {e}"));
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_else(|| "store".into());
        let staging = path.with_file_name(format!(".{name}.creating"));
        let clear = |p: &Path| {
            for suffix in ["", "-wal", "-shm", "-journal"] {
                let f = PathBuf::from(format!("{}{suffix}", p.display()));
                let _ = std::fs::remove_file(f);
            }
        };
        // What a creation killed before its link left behind.
        clear(&staging);
        {
            let mut conn = Connection::open(&staging)?;
            pragmas(&conn)?;
            let tx = conn.transaction()?;
            tx.execute_batch(
                "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
                 CREATE TABLE entries (
                     seq INTEGER PRIMARY KEY,
                     kind TEXT NOT NULL,
                     t_us INTEGER NOT NULL,
                     body TEXT NOT NULL,
                     hash BLOB NOT NULL
                 );",
            )?;
            let g = genesis();
            tx.execute(
                "INSERT INTO meta (key, value) VALUES ('format', ?1), ('head_seq', '0'), ('head_hash', ?2)",
                params![FORMAT, hex(&g)],
            )?;
            tx.commit()?;
            // Everything into the main file, so that it alone is the store.
            conn.pragma_update(None, "journal_mode", "DELETE")?;
        }
        std::fs::File::open(&staging)
            .and_then(|f| f.sync_all())
            .map_err(|e| io("syncing the new store", e))?;
        let linked = std::fs::hard_link(&staging, path);
        clear(&staging);
        match linked {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                return Err(StoreError::Exists(path.to_path_buf()))
            }
            Err(e) => return Err(io(&format!("linking {}", path.display()), e)),
        }
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            let _ = std::fs::File::open(dir).and_then(|d| d.sync_all());
        }
        Store::open(path)
    }

    /// Opens an existing store at its recorded head. It does not verify the chain: use
    /// [`verify`] for that.
    pub fn open(path: &Path) -> Result<Store, StoreError> {
        if !path.exists() {
            return Err(StoreError::NotAStore(format!(
                "{} does not exist",
                path.display()
            )));
        }
        let conn = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_WRITE)?;
        pragmas(&conn)?;
        let (seq, head) = read_head(&conn)?;
        Ok(Store { conn, seq, head })
    }

    /// Opens the store at `path`, creating it if there is none.
    pub fn open_or_create(path: &Path) -> Result<Store, StoreError> {
        if path.exists() {
            Store::open(path)
        } else {
            Store::create(path)
        }
    }

    /// The last sequence number, and the head hash in hex.
    pub fn head(&self) -> (u64, String) {
        (self.seq, hex(&self.head))
    }

    /// Appends a batch in one durable transaction; returns the last sequence number.
    pub fn append<'a>(
        &mut self,
        batch: impl IntoIterator<Item = (&'a str, i64, String)>,
    ) -> Result<u64, StoreError> {
        let tx = self.conn.transaction()?;
        let (mut seq, mut head) = (self.seq, self.head);
        {
            let mut ins = tx.prepare_cached(
                "INSERT INTO entries (seq, kind, t_us, body, hash) VALUES (?1, ?2, ?3, ?4, ?5)",
            )?;
            for (kind, t_us, body) in batch {
                seq += 1;
                head = link(&head, seq, t_us, kind, &body);
                ins.execute(params![seq as i64, kind, t_us, body, &head[..]])?;
            }
        }
        tx.execute(
            "UPDATE meta SET value = ?1 WHERE key = 'head_seq'",
            params![seq.to_string()],
        )?;
        tx.execute(
            "UPDATE meta SET value = ?1 WHERE key = 'head_hash'",
            params![hex(&head)],
        )?;
        tx.commit()?;
        self.seq = seq;
        self.head = head;
        Ok(seq)
    }

    /// Every entry, in order (optionally of one kind).
    pub fn entries(&self, kind: Option<&str>) -> Result<Vec<Entry>, StoreError> {
        let mut q = self.conn.prepare(
            "SELECT seq, kind, t_us, body FROM entries WHERE ?1 IS NULL OR kind = ?1 ORDER BY seq",
        )?;
        let rows = q.query_map(params![kind], |r| {
            Ok(Entry {
                seq: r.get::<_, i64>(0)? as u64,
                kind: r.get(1)?,
                t_us: r.get(2)?,
                body: r.get(3)?,
            })
        })?;
        Ok(rows.collect::<Result<Vec<_>, _>>()?)
    }
}

fn read_head(conn: &Connection) -> Result<(u64, [u8; 32]), StoreError> {
    let get = |k: &str| -> Result<Option<String>, StoreError> {
        conn.query_row("SELECT value FROM meta WHERE key = ?1", params![k], |r| {
            r.get(0)
        })
        .optional()
        .map_err(|e| StoreError::NotAStore(e.to_string()))
    };
    if get("format")?.as_deref() != Some(FORMAT) {
        return Err(StoreError::NotAStore(
            "no `format` entry of this version".into(),
        ));
    }
    let seq = get("head_seq")?
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| StoreError::NotAStore("unreadable head_seq".into()))?;
    let hash = get("head_hash")?
        .and_then(|s| unhex(&s))
        .ok_or_else(|| StoreError::NotAStore("unreadable head_hash".into()))?;
    Ok((seq, hash))
}

fn unhex(s: &str) -> Option<[u8; 32]> {
    if s.len() != 64 {
        return None;
    }
    let mut out = [0u8; 32];
    for (i, b) in out.iter_mut().enumerate() {
        *b = u8::from_str_radix(s.get(2 * i..2 * i + 2)?, 16).ok()?;
    }
    Some(out)
}

/// A store that verifies: how many entries, and its head.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Verified {
    pub entries: u64,
    pub head: String,
    /// The entry whose hash is the expected head, when one was given: a head published
    /// earlier is the hash of an entry the longer store still holds, the chain sound from it.
    pub expected_at: Option<u64>,
}

/// Why a store does not verify, and the first entry concerned.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Broken {
    /// The file cannot be read as a store at all.
    Unreadable { why: String },
    /// Entry `seq`'s content or position does not match the chain (altered, reordered, or a
    /// forged insertion).
    Altered { seq: u64 },
    /// Entry `seq` is missing: the next one stored is `found`.
    Missing { seq: u64, found: u64 },
    /// The entries end at `last`, but the head says `head`: the tail was cut.
    Truncated { last: u64, head: u64 },
    /// Entries go on after the recorded head (`head`), from `seq`.
    AfterHead { seq: u64, head: u64 },
    /// The chain is sound but its head is not the one expected (`--head`).
    NotTheExpectedHead { head: String },
}

impl fmt::Display for Broken {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Broken::Unreadable { why } => write!(f, "unreadable: {why}"),
            Broken::Altered { seq } => write!(f, "entry {seq} does not match the chain: altered, reordered or inserted"),
            Broken::Missing { seq, found } => write!(f, "entry {seq} is missing (the next stored is {found})"),
            Broken::Truncated { last, head } => write!(f, "the entries end at {last} but the head says {head}: the tail was cut after entry {last}"),
            Broken::AfterHead { seq, head } => write!(f, "entry {seq} lies after the recorded head ({head})"),
            Broken::NotTheExpectedHead { head } => write!(f, "the chain is sound (head {head}) but no entry of it has the expected hash: the store was rewritten since that head was published"),
        }
    }
}

/// Verifies the whole chain of the store at `path`; `expected_head` (hex), if given, must
/// be the hash of one of its entries (its head now, or a head published earlier: the store
/// has grown since, and the chain from that entry on is sound).
pub fn verify(path: &Path, expected_head: Option<&str>) -> Result<Verified, Broken> {
    let unreadable = |e: &dyn fmt::Display| Broken::Unreadable { why: e.to_string() };
    if !path.exists() {
        return Err(unreadable(&format!("{} does not exist", path.display())));
    }
    let conn = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY)
        .map_err(|e| unreadable(&e))?;
    let (head_seq, head_hash) = read_head(&conn).map_err(|e| unreadable(&e))?;
    let mut q = conn
        .prepare("SELECT seq, kind, t_us, body, hash FROM entries ORDER BY seq")
        .map_err(|e| unreadable(&e))?;
    let mut rows = q.query([]).map_err(|e| unreadable(&e))?;
    let (mut expect, mut prev) = (1u64, genesis());
    let wanted = expected_head.map(|e| e.to_ascii_lowercase());
    let mut expected_at = None;
    loop {
        let row = match rows.next() {
            Ok(Some(r)) => r,
            Ok(None) => break,
            Err(e) => return Err(unreadable(&e)),
        };
        let get =
            |row: &rusqlite::Row<'_>| -> rusqlite::Result<(i64, String, i64, String, Vec<u8>)> {
                Ok((
                    row.get(0)?,
                    row.get(1)?,
                    row.get(2)?,
                    row.get(3)?,
                    row.get(4)?,
                ))
            };
        let Ok((seq, kind, t_us, body, hash)) = get(row) else {
            return Err(Broken::Altered { seq: expect });
        };
        let seq = seq as u64;
        if seq > head_seq {
            return Err(Broken::AfterHead {
                seq,
                head: head_seq,
            });
        }
        if seq != expect {
            return Err(Broken::Missing {
                seq: expect,
                found: seq,
            });
        }
        let h = link(&prev, seq, t_us, &kind, &body);
        if hash != h {
            return Err(Broken::Altered { seq });
        }
        if wanted.as_deref() == Some(hex(&h).as_str()) {
            expected_at = Some(seq);
        }
        prev = h;
        expect += 1;
    }
    let last = expect - 1;
    if last < head_seq {
        return Err(Broken::Truncated {
            last,
            head: head_seq,
        });
    }
    if prev != head_hash {
        return Err(Broken::Altered { seq: last });
    }
    let head = hex(&prev);
    if wanted.is_some() && expected_at.is_none() {
        return Err(Broken::NotTheExpectedHead { head });
    }
    Ok(Verified {
        entries: last,
        head,
        expected_at,
    })
}
