//! The durable record: an append-only, hash-chained event store on SQLite, whose head its
//! own key signs.
//!
//! This crate owns the store's file format, its chain, its key, its durability policy and its
//! verification. It knows nothing of nets, agents or vehicles: an entry is a kind, a time and
//! a JSON body, and callers decide what they mean. It must not interpret bodies.
//!
//! **Chain.** Entry `n` (from 1) carries `hash_n = BLAKE3(hash_{n−1} ‖ n ‖ t_us ‖ kind ‖
//! body)`, with `hash_0 = BLAKE3("guarded-swarms/store/v3" ‖ store key)`: the genesis binds
//! the store's public key. Any altered byte of an entry, a deleted, inserted or reordered
//! entry breaks the chain, and [`verify`] names the first bad entry.
//!
//! **Signed head.** Each store has its own Ed25519 key, made with it and kept beside it in
//! `<store>.key` (mode 0600, never printed). Every commit writes, in its own transaction, the
//! head (last sequence number and hash) and the key's signature of it. Only the newest
//! signature is kept: a signature per commit would hand a forger a valid head for every
//! earlier length. So a forger with write access to the file but not the key who cuts the
//! tail, or edits an entry and recomputes every link, is left with a head the signature does
//! not cover, and [`verify`] says so. Each entry also carries a seal (a keyed hash under a key
//! derived from the store's): where the key file can be read, an edited entry is named
//! exactly even after the chain was recomputed. What the file alone cannot show (a store rolled back to
//! a head it once had, or rewritten whole under a new key) a head kept elsewhere shows: the
//! key file, a published head, or a checkpoint file of signed heads ([`Anchors`]).
//! docs/store.md gives the threat model.
//!
//! **Blocks.** A commit's entries are framed together, each with its sequence number, hash
//! and seal, and compressed into rows of the `blocks` table of about 64 KiB each (see
//! `block`; a second thread compresses the full ones while the chain goes on): a row an
//! entry bounded the rate by SQLite's cost per row and by the bytes.
//!
//! **Durability.** WAL journal, `synchronous = FULL`: a batch ([`Store::append`]) is one
//! transaction, and once `append` returns it has been fsynced and survives a crash or a power
//! cut. A crash loses at most the batch being written, which then simply is not there: the
//! chain stays valid, signed, and ends one batch earlier. Callers batch what must stand or
//! fall together (an input and everything the engine did with it).

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

use ed25519_dalek::{Signature, Signer, SigningKey, VerifyingKey};
use rusqlite::{params, Connection, OpenFlags, OptionalExtension};
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

mod block;
pub use block::Sealed;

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
    /// A file operation of store creation (the staging file, its link into place) or of the
    /// checkpoint file.
    Io(String),
    /// `create` on a path that exists.
    Exists(PathBuf),
    /// `create` on a path where a store's own files lie without the store (its WAL or
    /// journal, which SQLite would replay into the new file, or its key with no creation
    /// under way): a store deleted, not one never made. Creating over them would bring the
    /// old entries back under a new key, or destroy the old key.
    Leftovers(Vec<PathBuf>),
    /// The file opens but is not a store of this format.
    NotAStore(String),
    /// The store's key file is missing or unreadable: the store can be read and verified,
    /// not written.
    NoKey(PathBuf),
    /// The key file can be read by others than its owner (as ssh refuses such a key).
    KeyExposed(PathBuf),
    /// The key file is not this store's key (its public half is not the one in the genesis).
    ForeignKey(PathBuf),
    /// `append` on a store opened with [`Store::read`].
    ReadOnly,
    /// Another process (or handle) has the store open to write.
    InUse(PathBuf),
    /// The checkpoint file is kept by another process: a second writer of the same record
    /// (a store copied to the path of one that is running, and started again) is refused.
    HeadsInUse(PathBuf),
    /// An entry (`seq`, as it would have been) larger than a store takes
    /// ([`MAX_BODY`](block::MAX_BODY), 16 MiB): nothing of its batch was written.
    TooLarge {
        seq: u64,
        bytes: usize,
    },
    /// The file's head is not the one this writer last committed (or verified): another
    /// process wrote to the store, which has one writer. Nothing of the commit was written.
    Moved {
        ours: u64,
        file: u64,
    },
}

impl StoreError {
    /// A failure that may pass if the same commit is tried again: another process holds the
    /// file's write lock (SQLite's BUSY or LOCKED, after its own wait). Nothing of the commit
    /// was kept, and the store's head is unchanged.
    pub fn is_transient(&self) -> bool {
        matches!(self, StoreError::Sqlite(e) if is_lock(e))
    }
}

/// SQLite's refusal because another connection holds a lock (BUSY or LOCKED).
fn is_lock(e: &rusqlite::Error) -> bool {
    matches!(
        e,
        rusqlite::Error::SqliteFailure(f, _)
            if matches!(f.code, rusqlite::ErrorCode::DatabaseBusy | rusqlite::ErrorCode::DatabaseLocked)
    )
}

impl fmt::Display for StoreError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StoreError::Sqlite(e) => write!(f, "store: {e}"),
            StoreError::Io(e) => write!(f, "store: {e}"),
            StoreError::Exists(p) => write!(f, "{} exists already", p.display()),
            StoreError::Leftovers(ps) => write!(
                f,
                "a deleted store's files are still there ({}): move them aside, or restore the store",
                ps.iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            StoreError::NotAStore(why) => write!(f, "not a Guarded Swarms store: {why}"),
            StoreError::NoKey(p) => write!(
                f,
                "the store's key {} is missing or unreadable: the store can be read, not written",
                p.display()
            ),
            StoreError::KeyExposed(p) => write!(
                f,
                "the store's key {} is readable by others (chmod 600 it)",
                p.display()
            ),
            StoreError::ForeignKey(p) => write!(
                f,
                "{} is not this store's key (its public key is not the one in the store's genesis)",
                p.display()
            ),
            StoreError::ReadOnly => write!(f, "the store was opened to read, not to write"),
            StoreError::TooLarge { seq, bytes } => write!(
                f,
                "entry {seq} holds {bytes} bytes, more than a store takes (16 MiB): its batch was not written"
            ),
            StoreError::Moved { ours, file } => write!(
                f,
                "the store's head moved under its writer (entry {file} in the file, {ours} as this writer left it): another process wrote to it; nothing was written"
            ),
            StoreError::HeadsInUse(p) => write!(
                f,
                "the checkpoint file {} is kept by another process: this record already has a writer",
                p.display()
            ),
            StoreError::InUse(p) => write!(
                f,
                "{} is open to write in another process (one writer at a time)",
                p.display()
            ),
        }
    }
}

impl std::error::Error for StoreError {}

impl From<rusqlite::Error> for StoreError {
    fn from(e: rusqlite::Error) -> Self {
        StoreError::Sqlite(e)
    }
}

const FORMAT: &str = "guarded-swarms/store/v3";

/// The file's page size.
const PAGE_BYTES: i64 = 16 << 10;
const HEAD_CONTEXT: &[u8] = b"guarded-swarms/store/head/v2";

fn genesis(store_key: &[u8; 32]) -> [u8; 32] {
    let mut h = blake3::Hasher::new();
    h.update(FORMAT.as_bytes());
    h.update(store_key);
    *h.finalize().as_bytes()
}

fn link(prev: &[u8; 32], seq: u64, t_us: i64, kind: &str, body: &str) -> [u8; 32] {
    // The fixed-size part in one piece: the hasher's cost per call shows at a million entries.
    let mut fixed = [0u8; 56];
    fixed[..32].copy_from_slice(prev);
    fixed[32..40].copy_from_slice(&seq.to_le_bytes());
    fixed[40..48].copy_from_slice(&t_us.to_le_bytes());
    fixed[48..].copy_from_slice(&(kind.len() as u64).to_le_bytes());
    let mut h = blake3::Hasher::new();
    h.update(&fixed);
    h.update(kind.as_bytes());
    h.update(body.as_bytes());
    *h.finalize().as_bytes()
}

/// Chains, seals and frames a commit's entries (numbered from `seq + 1`) into blocks of
/// about [`block::BLOCK_BYTES`], handing each block's row to `put` in order; returns the new
/// head. Full blocks are compressed by the packer while the chain goes on (the chain is
/// sequential, compression is not, and it costs about as much); the last is compressed here
/// while the packer finishes the others. (Digesting the bodies on that thread as well was
/// tried and was slower: the chain then waits on it once a block, and on the machines we
/// measure on a woken thread costs more than a block's digests.)
fn chain<B: AsRef<str>>(
    batch: &[(&str, i64, B)],
    seq: u64,
    mut head: [u8; 32],
    seal_key: &[u8; 32],
    buffers: &mut Buffers,
    mut put: impl FnMut(Vec<u8>) -> Result<(), StoreError>,
) -> Result<[u8; 32], StoreError> {
    let mut frames = std::mem::take(&mut buffers.frames);
    frames.clear();
    for (i, (kind, t_us, body)) in batch.iter().enumerate() {
        let (n, body) = (seq + 1 + i as u64, body.as_ref());
        head = link(&head, n, *t_us, kind, body);
        let sealed = seal(seal_key, n, &head);
        block::frame(&mut frames, n, *t_us, kind, body, &head, &sealed);
        if frames.len() < block::BLOCK_BYTES {
            continue;
        }
        let p = match buffers.packer.as_mut() {
            Some(p) => p,
            None => buffers.packer.insert(block::Packer::spawn().ok_or_else(|| {
                StoreError::Io("no thread to compress the store's blocks".into())
            })?),
        };
        let spare = buffers.spare.pop().unwrap_or_default();
        if !p.send(std::mem::replace(&mut frames, spare)) {
            return Err(packer_stopped());
        }
        drain(p, false, &mut buffers.spare, &mut put)?;
    }
    let last = (!frames.is_empty()).then(|| block::pack_block(&frames));
    if let Some(p) = buffers.packer.as_mut() {
        drain(p, true, &mut buffers.spare, &mut put)?;
    }
    if let Some(row) = last {
        put(row)?;
    }
    frames.clear();
    buffers.frames = frames;
    buffers.spare.truncate(4);
    Ok(head)
}

/// Writes the blocks the packer has finished, in order, keeping their buffers for the next;
/// with `all`, waits until it has finished every block it was given.
fn drain(
    p: &mut block::Packer,
    all: bool,
    spare: &mut Vec<Vec<u8>>,
    put: &mut impl FnMut(Vec<u8>) -> Result<(), StoreError>,
) -> Result<(), StoreError> {
    while p.out > 0 {
        match p.take(all) {
            Some((row, mut f)) => {
                put(row)?;
                f.clear();
                spare.push(f);
            }
            None if all => return Err(packer_stopped()),
            None => break,
        }
    }
    Ok(())
}

fn packer_stopped() -> StoreError {
    StoreError::Io("the store's packer stopped".into())
}

/// Syncs the directory holding `path`, so that a link made in it survives a power cut.
fn sync_dir(path: &Path) {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        let _ = std::fs::File::open(dir).and_then(|d| d.sync_all());
    }
}

/// What commits reuse: the block being framed, full blocks' buffers back from the packer, and
/// the packer itself (made by the first commit that fills a block).
#[derive(Default)]
struct Buffers {
    frames: Vec<u8>,
    spare: Vec<Vec<u8>>,
    packer: Option<block::Packer>,
}

/// Each entry's seal: a keyed BLAKE3 of its sequence number and its link hash (which binds
/// its content and everything before it), under a key derived from the store's. One
/// compression an entry, where a signature each would cost ~20 µs; only the key's holder can
/// make or check one, so with the key an entry edited and the whole chain recomputed is named
/// exactly.
fn seal_key(key: &SigningKey) -> [u8; 32] {
    blake3::derive_key("guarded-swarms/store/entry-seal/v2", &key.to_bytes())
}

fn seal(k: &[u8; 32], seq: u64, hash: &[u8; 32]) -> [u8; 32] {
    let mut m = [0u8; 40];
    m[..8].copy_from_slice(&seq.to_le_bytes());
    m[8..].copy_from_slice(hash);
    *blake3::keyed_hash(k, &m).as_bytes()
}

/// What the store's key signs at each commit: the key itself, the sequence number and the
/// head hash, under a context no other signature of the project uses.
fn head_message(store_key: &[u8; 32], seq: u64, head: &[u8; 32]) -> Vec<u8> {
    let mut m = Vec::with_capacity(HEAD_CONTEXT.len() + 72);
    m.extend_from_slice(HEAD_CONTEXT);
    m.extend_from_slice(store_key);
    m.extend_from_slice(&seq.to_le_bytes());
    m.extend_from_slice(head);
    m
}

fn hex(b: &[u8]) -> String {
    hex::encode(b)
}

/// Exactly `2 N` hex digits (the `hex` crate: `u8::from_str_radix`, used here before,
/// also took a sign, so "+f" read as 0x0f and one key had several spellings).
fn unhex<const N: usize>(s: &str) -> Option<[u8; N]> {
    let mut out = [0u8; N];
    hex::decode_to_slice(s, &mut out).ok()?;
    Some(out)
}

/// Where the key of the store at `path` lives.
pub fn key_path(path: &Path) -> PathBuf {
    PathBuf::from(format!("{}.key", path.display()))
}

/// A head and the store key's signature of it: what every commit writes, what a checkpoint
/// file keeps (one JSON line each), what `gswarm audit checkpoint` prints.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SignedHead {
    pub seq: u64,
    /// Hex.
    pub head: String,
    /// The store's public key, hex.
    pub store_key: String,
    /// Hex.
    pub signature: String,
}

impl SignedHead {
    /// True when the signature is the store key's over this sequence number and head.
    pub fn verifies(&self) -> bool {
        let (Some(k), Some(h), Some(s)) = (
            unhex::<32>(&self.store_key),
            unhex::<32>(&self.head),
            unhex::<64>(&self.signature),
        ) else {
            return false;
        };
        VerifyingKey::from_bytes(&k)
            .map(|vk| {
                vk.verify_strict(&head_message(&k, self.seq, &h), &Signature::from_bytes(&s))
                    .is_ok()
            })
            .unwrap_or(false)
    }

    /// One line of a checkpoint file.
    pub fn to_line(&self) -> String {
        format!(
            "{{\"seq\":{},\"head\":\"{}\",\"store_key\":\"{}\",\"signature\":\"{}\"}}",
            self.seq, self.head, self.store_key, self.signature
        )
    }

    /// Reads one line of a checkpoint file.
    pub fn parse_line(line: &str) -> Option<SignedHead> {
        let v: serde_json::Value = serde_json::from_str(line).ok()?;
        // Hex as the store writes it, lower case: one spelling of a head (an upper-case one
        // was read as a different hash and a genuine store called altered).
        let text = |k: &str| {
            let t = v.get(k)?.as_str()?;
            (!t.bytes().any(|b| b.is_ascii_uppercase())).then(|| t.to_string())
        };
        Some(SignedHead {
            seq: v.get("seq")?.as_u64()?,
            head: text("head")?,
            store_key: text("store_key")?,
            signature: text("signature")?,
        })
    }
}

/// An open store, positioned at its head.
pub struct Store {
    conn: Connection,
    /// Where it was opened: its key file is beside it.
    path: PathBuf,
    seq: u64,
    head: [u8; 32],
    store_key: [u8; 32],
    signature: String,
    /// The key and its seal key, when the store was opened to write.
    key: Option<(SigningKey, [u8; 32])>,
    /// The key file, held locked while the store is open to write.
    _lock: Option<std::fs::File>,
    checkpoints: Option<std::fs::File>,
    /// Kept between commits (see `chain`).
    buffers: Buffers,
}

impl fmt::Debug for Store {
    // The key is never printed.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Store")
            .field("seq", &self.seq)
            .field("head", &hex(&self.head))
            .field("store_key", &hex(&self.store_key))
            .field("writable", &self.key.is_some())
            .finish_non_exhaustive()
    }
}

fn pragmas(conn: &Connection) -> Result<(), StoreError> {
    conn.pragma_update(None, "journal_mode", "WAL")?;
    conn.pragma_update(None, "synchronous", "FULL")?;
    // An overwritten head signature is zeroed, not left in a free cell of the file for a
    // forger to roll the store back to.
    conn.pragma_update(None, "secure_delete", "ON")?;
    Ok(())
}

fn new_key() -> Result<SigningKey, StoreError> {
    let mut seed = [0u8; 32];
    getrandom::getrandom(&mut seed)
        .map_err(|e| StoreError::Io(format!("no randomness for the store's key: {e}")))?;
    Ok(SigningKey::from_bytes(&seed))
}

/// Writes a new key file at `path`, readable by its owner only, synced.
fn write_key(path: &Path, key: &SigningKey) -> Result<(), StoreError> {
    let io = |e: std::io::Error| StoreError::Io(format!("writing {}: {e}", path.display()));
    let _ = std::fs::remove_file(path);
    let mut o = std::fs::OpenOptions::new();
    o.write(true).create_new(true);
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::mode(&mut o, 0o600);
    let mut f = o.open(path).map_err(io)?;
    f.write_all(format!("{}\n", hex(&key.to_bytes())).as_bytes())
        .map_err(io)?;
    f.sync_all().map_err(io)
}

/// Reads the key of the store at `store`, refusing one others can read or that is not the
/// genesis's, and holds it locked (an exclusive advisory lock on the key file, for as long as
/// the returned file is open): one writer at a time, so two nodes on one store cannot both
/// dispatch its missions.
fn read_key(store: &Path, store_key: &[u8; 32]) -> Result<(SigningKey, std::fs::File), StoreError> {
    let path = key_path(store);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        if let Ok(m) = std::fs::metadata(&path) {
            if m.permissions().mode() & 0o077 != 0 {
                return Err(StoreError::KeyExposed(path));
            }
        }
    }
    let mut file = std::fs::File::open(&path).map_err(|_| StoreError::NoKey(path.clone()))?;
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            return Err(StoreError::InUse(store.to_path_buf()))
        }
        Err(std::fs::TryLockError::Error(e)) => {
            return Err(StoreError::Io(format!("locking {}: {e}", path.display())))
        }
    }
    let mut text = String::new();
    std::io::Read::read_to_string(&mut file, &mut text)
        .map_err(|_| StoreError::NoKey(path.clone()))?;
    let seed = unhex::<32>(text.trim()).ok_or_else(|| StoreError::ForeignKey(path.clone()))?;
    let key = SigningKey::from_bytes(&seed);
    if key.verifying_key().to_bytes() != *store_key {
        return Err(StoreError::ForeignKey(path));
    }
    Ok((key, file))
}

/// A checkpoint file, held with an exclusive advisory lock for as long as this value (or the
/// store it is handed to) lives. The store's own key file is locked too, but that lock is on
/// the file a name points to: copies of a running node's store and key put at its paths, and
/// a second node started on them, took the copies' locks, and a vehicle flew its task twice
/// (found by outside testing). The checkpoint file lives where the store's writer cannot
/// write, so its lock names the record itself: one writer per record.
#[derive(Debug)]
pub struct HeadsFile {
    file: std::fs::File,
}

impl HeadsFile {
    /// Opens (creating if need be) and locks the checkpoint file at `path`; refused with
    /// [`StoreError::HeadsInUse`] while another process keeps it.
    pub fn take(path: &Path) -> Result<HeadsFile, StoreError> {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| StoreError::Io(format!("opening {}: {e}", path.display())))?;
        match file.try_lock() {
            Ok(()) => Ok(HeadsFile { file }),
            Err(std::fs::TryLockError::WouldBlock) => {
                Err(StoreError::HeadsInUse(path.to_path_buf()))
            }
            Err(std::fs::TryLockError::Error(e)) => {
                Err(StoreError::Io(format!("locking {}: {e}", path.display())))
            }
        }
    }
}

impl Store {
    /// Creates a new store at `path`, with its key at [`key_path`]; refuses a path that
    /// exists.
    ///
    /// All or nothing, whenever the process dies: the key is written and synced first, the
    /// store built under a staging name beside `path` (schema, key and signed head in one
    /// transaction, then closed and synced), the key moved into place, and only then the
    /// store linked to `path` (a hard link, which fails rather than replace a store that
    /// appeared meanwhile) and the directory synced. A kill before the link leaves no store at
    /// `path` (the next creation starts again, with a new key); after it, a complete one.
    pub fn create(path: &Path) -> Result<Store, StoreError> {
        if path.exists() {
            return Err(StoreError::Exists(path.to_path_buf()));
        }
        let io = |what: &str, e: std::io::Error| StoreError::Io(format!("{what}: {e}"));
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_else(|| "store".into());
        // One creator at a time (two nodes started on one new path): the second waits, then
        // finds the store made. The lock file stays, empty.
        let lock = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(path.with_file_name(format!(".{name}.lock")))
            .map_err(|e| io("opening the creation lock", e))?;
        lock.lock().map_err(|e| io("taking the creation lock", e))?;
        if path.exists() {
            return Err(StoreError::Exists(path.to_path_buf()));
        }
        let staging = path.with_file_name(format!(".{name}.creating"));
        let staging_key = path.with_file_name(format!(".{name}.key.creating"));
        let clear = |p: &Path| {
            for suffix in ["", "-wal", "-shm", "-journal"] {
                let f = PathBuf::from(format!("{}{suffix}", p.display()));
                let _ = std::fs::remove_file(f);
            }
        };
        // A deleted store's WAL or journal (SQLite would replay it into the new file). An
        // empty WAL, which any reader leaves, holds nothing.
        let mut leftovers: Vec<PathBuf> = ["-wal", "-journal"]
            .iter()
            .map(|x| PathBuf::from(format!("{}{x}", path.display())))
            .filter(|p| std::fs::symlink_metadata(p).is_ok_and(|m| !m.is_file() || m.len() > 0))
            .collect();
        // A key beside no store: either a creation killed between moving its key into place
        // and linking its store, which left its staging store (complete, at its genesis, and
        // made for that very key), and is finished now; or a store deleted, whose key is its
        // only way back and is never replaced (outside testing: a planted staging file
        // made creation overwrite it).
        let key_at = key_path(path);
        if std::fs::symlink_metadata(&key_at).is_ok() {
            if leftovers.is_empty() && Store::unfinished(&staging, path) {
                std::fs::hard_link(&staging, path)
                    .map_err(|e| io(&format!("linking {}", path.display()), e))?;
                clear(&staging);
                sync_dir(path);
                return Store::open(path);
            }
            leftovers.push(key_at.clone());
        }
        if !leftovers.is_empty() {
            return Err(StoreError::Leftovers(leftovers));
        }
        // What a creation killed before its key moved left behind.
        clear(&staging);
        let key = new_key()?;
        write_key(&staging_key, &key)?;
        let store_key = key.verifying_key().to_bytes();
        {
            let mut conn = Connection::open(&staging)?;
            // Set before the first table, for good: a commit writes its blocks as pages of the
            // WAL, one write each, and at 4 KiB those writes were a fifth of a commit's time.
            conn.pragma_update(None, "page_size", PAGE_BYTES)?;
            pragmas(&conn)?;
            let tx = conn.transaction()?;
            tx.execute_batch(&format!("{META_TABLE}; {BLOCKS_TABLE};"))?;
            let g = genesis(&store_key);
            let sig = key.sign(&head_message(&store_key, 0, &g));
            tx.execute(
                "INSERT INTO meta (key, value) VALUES ('format', ?1), ('store_key', ?2),
                 ('head_seq', '0'), ('head_hash', ?3), ('head_signature', ?4)",
                params![FORMAT, hex(&store_key), hex(&g), hex(&sig.to_bytes())],
            )?;
            tx.commit()?;
            // Everything into the main file, so that it alone is the store. It stays a WAL
            // database: switching it to a rollback journal here made the first open switch it
            // back, through a journal that a kill at that moment left beside the store (and
            // every open refuses a journal: see `no_journal`).
            conn.query_row("PRAGMA wal_checkpoint(TRUNCATE)", [], |_| Ok(()))?;
        }
        std::fs::File::open(&staging)
            .and_then(|f| f.sync_all())
            .map_err(|e| io("syncing the new store", e))?;
        // The key goes into place before the store does: a store at `path` always has it. A
        // link, not a rename: it never replaces a key that appeared meanwhile. A kill between
        // the two leaves the key and the staging store, which the next creation finishes.
        std::fs::hard_link(&staging_key, &key_at)
            .map_err(|e| io("moving the store's key into place", e))?;
        let _ = std::fs::remove_file(&staging_key);
        let linked = std::fs::hard_link(&staging, path);
        if linked.is_err() {
            // Something took the path meanwhile: the key just placed is this creation's own,
            // for a store that never came to be, and goes with it.
            let _ = std::fs::remove_file(&key_at);
        }
        clear(&staging);
        match linked {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                return Err(StoreError::Exists(path.to_path_buf()))
            }
            Err(e) => return Err(io(&format!("linking {}", path.display()), e)),
        }
        sync_dir(path);
        Store::open(path)
    }

    /// Whether `staging` is the store a creation of `path` made and was killed before linking:
    /// a complete store, at its genesis, whose key is the one now beside `path`.
    fn unfinished(staging: &Path, path: &Path) -> bool {
        let Ok(m) = std::fs::symlink_metadata(staging) else {
            return false;
        };
        if !m.is_file() {
            return false;
        }
        match Store::read(staging) {
            Ok(s) => s.seq == 0 && read_key(path, &s.store_key).is_ok(),
            Err(_) => false,
        }
    }

    /// Opens an existing store at its recorded head, to write: its key must be beside it,
    /// readable by its owner only, and the genesis's. It does not verify the chain: use
    /// [`verify`] for that.
    pub fn open(path: &Path) -> Result<Store, StoreError> {
        let mut s = Store::open_as(path, OpenFlags::SQLITE_OPEN_READ_WRITE)?;
        let (key, lock) = read_key(path, &s.store_key)?;
        let sk = seal_key(&key);
        s.key = Some((key, sk));
        s._lock = Some(lock);
        Ok(s)
    }

    /// Opens an existing store to read (no key needed; `append` is refused).
    pub fn read(path: &Path) -> Result<Store, StoreError> {
        Store::open_as(path, OpenFlags::SQLITE_OPEN_READ_ONLY)
    }

    /// Opens an existing store to read, verified ([`verify`]'s checks) on the connection it is
    /// then read through, and held at the commit verified for as long as it is open: what
    /// is read from it is what was verified, whatever is put at the path meanwhile and
    /// whatever a node appends.
    pub fn read_verified(path: &Path, anchors: &Anchors) -> Result<(Store, Verified), Broken> {
        let conn = reader_at(path)?;
        // Never ended: every later read is of this transaction's commit.
        conn.execute_batch("BEGIN")
            .map_err(|e| locked_or_unreadable(StoreError::Sqlite(e)))?;
        let (m, verified) = verify_conn(&conn, path, None, anchors)?;
        Ok((Store::on(conn, path, m), verified))
    }

    /// A store open on `conn` at the head `m` read there, not yet holding its key.
    fn on(conn: Connection, path: &Path, m: Meta) -> Store {
        Store {
            conn,
            path: path.to_path_buf(),
            seq: m.seq,
            head: m.head,
            store_key: m.store_key,
            signature: m.signature,
            key: None,
            _lock: None,
            checkpoints: None,
            buffers: Buffers::default(),
        }
    }

    /// [`Store::verify`], waiting while another process's lock keeps the store from being
    /// read, as [`verify_patiently`] does.
    pub fn verify_patiently(&mut self, anchors: &Anchors) -> Result<Verified, Broken> {
        verdict_through_locks(|| self.verify(anchors))
    }

    /// [`Store::read_verified`], handing back the entries verified, read once: what the
    /// caller replays or explains is the very bytes verified (reading the file again, even at
    /// the commit held, reads what a process writing to the file itself has put there).
    pub fn read_verified_entries(
        path: &Path,
        anchors: &Anchors,
    ) -> Result<(Store, Verified, Vec<Entry>), Broken> {
        let conn = reader_at(path)?;
        let m = read_meta(&conn).map_err(locked_or_unreadable)?;
        let mut s = Store::on(conn, path, m);
        let (v, entries) = s.verified_entries(anchors)?;
        Ok((s, v, entries))
    }

    /// Verifies this open store as [`verify`] does the file at a path, through its own
    /// connection: the file verified is the one this store reads and writes, not whatever
    /// is at its path now. A store open to write is checked with the key it holds locked,
    /// and goes on from the head verified.
    pub fn verify(&mut self, anchors: &Anchors) -> Result<Verified, Broken> {
        self.verify_visiting(anchors, &mut |_| {})
    }

    /// Verifies this open store ([`Store::verify`], waiting out another process's lock) and
    /// hands back the entries it verified, read once: what the caller goes on with (a
    /// replay) is the very bytes the chain and the seals were checked on. Reading the file
    /// again, even in the same read transaction, reads what a process writing to the file
    /// itself (not through SQLite) has put there since.
    pub fn verified_entries(
        &mut self,
        anchors: &Anchors,
    ) -> Result<(Verified, Vec<Entry>), Broken> {
        verdict_through_locks(|| {
            let mut entries = Vec::new();
            let verified = self.visit_verified(anchors, &mut |e| entries.push(e))?;
            Ok((verified, entries))
        })
    }

    /// Verifies this store, telling `visit` every entry as it is read and before it is
    /// checked: what `visit` is told is the very bytes the verdict is on, up to the first
    /// entry that breaks the chain, that one included (an auditor reads a broken store too).
    /// One block is in memory at a time.
    pub fn visit_verified(
        &mut self,
        anchors: &Anchors,
        visit: &mut dyn FnMut(Entry),
    ) -> Result<Verified, Broken> {
        self.verify_visiting(anchors, &mut |e| visit(entry_of(e)))
    }

    /// The one verification of an open store, in one read of one commit, `visit` told every
    /// entry as it is read; the store goes on from the head verified.
    fn verify_visiting(
        &mut self,
        anchors: &Anchors,
        visit: &mut dyn FnMut(&Sealed),
    ) -> Result<Verified, Broken> {
        let held = self.key.as_ref().map(|(k, seal)| (k, *seal));
        let (m, verified) =
            self.in_one_read(|s| verify_walk(&s.conn, &s.path, held, anchors, visit))?;
        (self.seq, self.head, self.signature) = (m.seq, m.head, m.signature);
        Ok(verified)
    }

    /// Runs `f` on this store inside one read transaction (of one commit), ended after.
    fn in_one_read<R>(&self, f: impl FnOnce(&Store) -> Result<R, Broken>) -> Result<R, Broken> {
        let sql = |e: rusqlite::Error| locked_or_unreadable(StoreError::Sqlite(e));
        self.conn.execute_batch("BEGIN").map_err(sql)?;
        let r = f(self);
        self.conn.execute_batch("COMMIT").map_err(sql)?;
        r
    }

    fn open_as(path: &Path, flags: OpenFlags) -> Result<Store, StoreError> {
        if !path.exists() {
            return Err(StoreError::NotAStore(format!(
                "{} does not exist",
                path.display()
            )));
        }
        no_journal(path).map_err(StoreError::NotAStore)?;
        let writer = flags.contains(OpenFlags::SQLITE_OPEN_READ_WRITE);
        let conn = if writer {
            Connection::open_with_flags(path, flags)?
        } else {
            reader(path)?
        };
        if writer {
            pragmas(&conn)?;
        }
        let m = read_meta(&conn)?;
        Ok(Store::on(conn, path, m))
    }

    /// Opens the store at `path`, creating it if there is none.
    pub fn open_or_create(path: &Path) -> Result<Store, StoreError> {
        if path.exists() {
            return Store::open(path);
        }
        match Store::create(path) {
            // Another creator made it meanwhile.
            Err(StoreError::Exists(_)) => Store::open(path),
            other => other,
        }
    }

    /// After every commit, appends the signed head to the file at `path` (created if need
    /// be), which an operator can keep, or copy, elsewhere: `verify` with it as an anchor
    /// catches a store rolled back to an earlier head, and locates an edit to a batch. A line
    /// is written after its commit is durable, so a checkpoint never names a head the store
    /// could lose. The file is held locked ([`HeadsFile::take`]).
    pub fn checkpoint_to(&mut self, path: &Path) -> Result<(), StoreError> {
        self.keep_heads(HeadsFile::take(path)?)
    }

    /// [`Store::checkpoint_to`] with a checkpoint file already taken (a writer takes it
    /// before it opens its store, so that a second writer of the same record stops before it
    /// does anything).
    pub fn keep_heads(&mut self, heads: HeadsFile) -> Result<(), StoreError> {
        self.checkpoints = Some(heads.file);
        self.write_checkpoint()
    }

    fn write_checkpoint(&mut self) -> Result<(), StoreError> {
        let line = self.signed_head().to_line();
        if let Some(f) = self.checkpoints.as_mut() {
            f.write_all(format!("{line}\n").as_bytes())
                .map_err(|e| StoreError::Io(format!("writing a checkpoint: {e}")))?;
            // Synced before the commit counts as done: an unsynced line lost to a power cut
            // left the file a commit behind its store, and a copy of the store from before
            // that commit then passed it (an outside review's).
            f.sync_data()
                .map_err(|e| StoreError::Io(format!("syncing a checkpoint: {e}")))?;
        }
        Ok(())
    }

    /// The last sequence number, and the head hash in hex.
    pub fn head(&self) -> (u64, String) {
        (self.seq, hex(&self.head))
    }

    /// The head with the store key's signature, as the file holds it.
    pub fn signed_head(&self) -> SignedHead {
        SignedHead {
            seq: self.seq,
            head: hex(&self.head),
            store_key: hex(&self.store_key),
            signature: self.signature.clone(),
        }
    }

    /// Appends a batch in one durable transaction, the new head signed in it; returns the
    /// last sequence number.
    /// Bodies may be borrowed: the store copies each into its block and keeps nothing else.
    pub fn append<'a, B: AsRef<str>>(
        &mut self,
        batch: impl IntoIterator<Item = (&'a str, i64, B)>,
    ) -> Result<u64, StoreError> {
        self.append_with(batch, &mut |_| {})
    }

    /// [`Store::append`], telling `on_wait` each time another process's lock refused the
    /// commit: it is tried again until it goes through ([`patiently`]).
    pub fn append_with<'a, B: AsRef<str>>(
        &mut self,
        batch: impl IntoIterator<Item = (&'a str, i64, B)>,
        on_wait: &mut dyn FnMut(&StoreError),
    ) -> Result<u64, StoreError> {
        let batch: Vec<(&str, i64, B)> = batch.into_iter().collect();
        patiently(|| self.commit(&batch), on_wait)
    }

    fn commit<B: AsRef<str>>(&mut self, batch: &[(&str, i64, B)]) -> Result<u64, StoreError> {
        let Some((key, seal_key)) = self.key.as_ref() else {
            return Err(StoreError::ReadOnly);
        };
        // The write lock first, then the schema: nothing planted in the file since it was
        // opened (a trigger copying each signed head aside, or dropping entries) sees a commit.
        let tx = self
            .conn
            .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        // (`read_meta` checks the schema.) The head this writer chains from must be the
        // file's: a store has one writer, and a commit on top of another process's would hide
        // what that process did.
        let m = read_meta(&tx)?;
        if (m.seq, m.head) != (self.seq, self.head) {
            return Err(StoreError::Moved {
                ours: self.seq,
                file: m.seq,
            });
        }
        let mut seq = self.seq;
        for (kind, _, body) in batch {
            seq += 1;
            // Kind and body together: a frame must fit the largest block a reader accepts.
            let bytes = body.as_ref().len() + kind.len();
            if bytes > block::MAX_BODY {
                return Err(StoreError::TooLarge { seq, bytes });
            }
        }
        let head = {
            let mut ins = tx.prepare_cached("INSERT INTO blocks (data) VALUES (?1)")?;
            let put = |row: Vec<u8>| -> Result<(), StoreError> {
                let written = ins.execute(params![row])?;
                if written != 1 {
                    return Err(StoreError::NotAStore(format!(
                        "a block of the commit up to entry {seq} was not written ({written} rows): something in the file intercepts writes"
                    )));
                }
                Ok(())
            };
            // A commit that fails may leave blocks with the packer: its buffers go with it.
            let mut buffers = std::mem::take(&mut self.buffers);
            let head = chain(batch, self.seq, self.head, seal_key, &mut buffers, put)?;
            self.buffers = buffers;
            head
        };
        let signature = hex(&key
            .sign(&head_message(&self.store_key, seq, &head))
            .to_bytes());
        {
            let mut set = tx.prepare_cached("UPDATE meta SET value = ?1 WHERE key = ?2")?;
            set.execute(params![seq.to_string(), "head_seq"])?;
            set.execute(params![hex(&head), "head_hash"])?;
            set.execute(params![signature, "head_signature"])?;
        }
        tx.commit()?;
        self.seq = seq;
        self.head = head;
        self.signature = signature;
        self.write_checkpoint()?;
        Ok(seq)
    }

    /// Every entry, in order (optionally of one kind). A block that cannot be read is an
    /// error: [`verify`] names the entry where it starts.
    pub fn entries(&self, kind: Option<&str>) -> Result<Vec<Entry>, StoreError> {
        let mut out = Vec::new();
        self.each_entry(kind, |e| {
            out.push(e);
            Ok(())
        })?;
        Ok(out)
    }

    /// Calls `f` with every entry in order (optionally of one kind), one block in memory at a
    /// time: a store of many large blocks is read without holding them all (outside testing,
    /// issue 17: 40 rows of 66 kB, each a valid 16 MiB frame, took `audit entries` to 680 MB).
    pub fn each_entry(
        &self,
        kind: Option<&str>,
        mut f: impl FnMut(Entry) -> Result<(), StoreError>,
    ) -> Result<(), StoreError> {
        for_each_block(&self.conn, |n, row| {
            let entries = block::open_block(row)
                .map_err(|why| StoreError::NotAStore(format!("block {n}: {why}")))?;
            for e in entries
                .into_iter()
                .filter(|e| kind.is_none_or(|k| e.kind == k))
            {
                f(Entry {
                    seq: e.seq,
                    kind: e.kind,
                    t_us: e.t_us,
                    body: e.body,
                })?;
            }
            Ok::<_, StoreError>(())
        })
    }
}

/// An entry as callers read it, from the entry as sealed in its block.
fn entry_of(e: &Sealed) -> Entry {
    Entry {
        seq: e.seq,
        kind: e.kind.clone(),
        t_us: e.t_us,
        body: e.body.clone(),
    }
}

/// Calls `f` with each block's number and row, in order, stopping at its first error.
fn for_each_block<E: From<rusqlite::Error>>(
    conn: &Connection,
    mut f: impl FnMut(i64, &[u8]) -> Result<(), E>,
) -> Result<(), E> {
    let mut q = conn.prepare("SELECT n, data FROM blocks ORDER BY n")?;
    let mut rows = q.query([])?;
    while let Some(r) = rows.next()? {
        let n: i64 = r.get(0)?;
        // A value of another type where a block should be reads as no block at all.
        let data = match r.get_ref(1)? {
            rusqlite::types::ValueRef::Blob(b) => b,
            _ => &[],
        };
        f(n, data)?;
    }
    Ok(())
}

/// A connection to read the store at `path`. Read-write where this process may write the file
/// (nothing is written through it), because a store whose writer was killed has a WAL that
/// SQLite must recover before anything can be read, which a read-only connection cannot do
/// ("attempt to write a readonly database"); read-only where it may not (an auditor's copy).
/// A store is a WAL database from its creation on: a rollback journal beside it is none of
/// its own (stores made before 2026-12-22 were switched to WAL by their first open, through
/// one), and SQLite would play it back into the file on open (outside testing: a planted journal made
/// `audit verify` rewrite the store it checked, and delete the journal). It is refused, by
/// every open, before SQLite sees the file.
fn no_journal(path: &Path) -> Result<(), String> {
    let j = PathBuf::from(format!("{}-journal", path.display()));
    match std::fs::symlink_metadata(&j) {
        Ok(m) if !m.is_file() || m.len() > 0 => Err(format!(
            "a rollback journal lies beside the store ({}), which no store writes: refused rather than played back into it",
            j.display()
        )),
        _ => Ok(()),
    }
}

/// A reader on the store at `path`, refused if there is no file or a rollback journal lies
/// beside it.
fn reader_at(path: &Path) -> Result<Connection, Broken> {
    if !path.exists() {
        return Err(unreadable(&format!("{} does not exist", path.display())));
    }
    no_journal(path).map_err(|e| unreadable(&e))?;
    reader(path).map_err(|e| locked_or_unreadable(StoreError::Sqlite(e)))
}

fn reader(path: &Path) -> Result<Connection, rusqlite::Error> {
    match Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_WRITE) {
        Ok(c) => {
            c.pragma_update(None, "query_only", "ON")?;
            // Reading must leave the file as it found it: the last connection to close
            // would otherwise fold the WAL into the file (found by outside testing: `audit
            // verify` rewrote the store it checked).
            c.set_db_config(
                rusqlite::config::DbConfig::SQLITE_DBCONFIG_NO_CKPT_ON_CLOSE,
                true,
            )?;
            Ok(c)
        }
        Err(_) => Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY),
    }
}

struct Meta {
    seq: u64,
    head: [u8; 32],
    store_key: [u8; 32],
    signature: String,
}

const META_TABLE: &str = "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)";
const BLOCKS_TABLE: &str = "CREATE TABLE blocks (n INTEGER PRIMARY KEY, data BLOB NOT NULL)";

/// The file holds exactly a store's schema: its two tables as created, the index SQLite makes
/// for `meta`'s key, and nothing else. A trigger (one that copied every signed head aside, to
/// roll the store back to later, or that dropped `dispatch` entries), a view or another table
/// is refused.
/// A read that failed: the file is not a store, unless another process's lock refused the
/// read, which is no verdict on the file (kept as the SQLite error, [`StoreError::is_transient`]).
fn not_a_store(e: rusqlite::Error) -> StoreError {
    if is_lock(&e) {
        StoreError::Sqlite(e)
    } else {
        StoreError::NotAStore(e.to_string())
    }
}

/// The longest pause between two tries of an operation another process's lock refused.
const LOCK_PAUSE_MAX: std::time::Duration = std::time::Duration::from_secs(1);

/// Runs `op` until it succeeds or fails for a reason other than another process holding
/// the store's lock ([`StoreError::is_transient`]); each refusal is told to `on_wait`, and
/// the next try comes after a pause that doubles up to a second. A process on the machine can
/// delay the store this way, never cut it.
pub fn patiently<T>(
    op: impl FnMut() -> Result<T, StoreError>,
    on_wait: &mut dyn FnMut(&StoreError),
) -> Result<T, StoreError> {
    wait_out_locks(op, StoreError::is_transient, on_wait)
}

/// [`verify`], waiting while another process's lock keeps the store from being read
/// ([`Broken::Locked`]): a lock is no verdict, so it neither passes the store nor refuses it.
pub fn verify_patiently(path: &Path, anchors: &Anchors) -> Result<Verified, Broken> {
    verdict_through_locks(|| verify(path, anchors))
}

/// [`Store::read_verified_entries`], waiting while another process's lock keeps the store
/// from being read ([`Broken::Locked`]).
pub fn read_verified_entries_patiently(
    path: &Path,
    anchors: &Anchors,
) -> Result<(Store, Verified, Vec<Entry>), Broken> {
    verdict_through_locks(|| Store::read_verified_entries(path, anchors))
}

/// `op`, a verification, tried again while another process's lock keeps the store from
/// being read ([`Broken::Locked`]): a lock is no verdict, so it neither passes the store nor
/// refuses it.
fn verdict_through_locks<T>(op: impl FnMut() -> Result<T, Broken>) -> Result<T, Broken> {
    wait_out_locks(op, |b| matches!(b, Broken::Locked { .. }), &mut |_| {})
}

/// The one retry loop behind [`patiently`] and [`verify_patiently`].
fn wait_out_locks<T, E>(
    mut op: impl FnMut() -> Result<T, E>,
    locked: impl Fn(&E) -> bool,
    on_wait: &mut dyn FnMut(&E),
) -> Result<T, E> {
    let mut pause = std::time::Duration::from_millis(50);
    loop {
        match op() {
            Err(e) if locked(&e) => {
                on_wait(&e);
                std::thread::sleep(pause);
                pause = (pause * 2).min(LOCK_PAUSE_MAX);
            }
            other => return other,
        }
    }
}

fn check_schema(conn: &Connection) -> Result<(), StoreError> {
    let bad = |why: String| StoreError::NotAStore(why);
    let mut q = conn
        .prepare("SELECT type, name, sql FROM sqlite_master ORDER BY name")
        .map_err(not_a_store)?;
    let rows: Vec<(String, String, Option<String>)> = q
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
        .and_then(|r| r.collect())
        .map_err(not_a_store)?;
    let squash = |s: &str| s.split_whitespace().collect::<Vec<_>>().join(" ");
    for (kind, name, sql) in &rows {
        let expected = match (kind.as_str(), name.as_str()) {
            ("table", "meta") => Some(META_TABLE),
            ("table", "blocks") => Some(BLOCKS_TABLE),
            ("index", "sqlite_autoindex_meta_1") => None,
            _ => {
                return Err(bad(format!(
                    "the file holds {kind} `{name}`, which no store has (a store holds only its tables `meta` and `blocks`)"
                )))
            }
        };
        if let Some(want) = expected {
            if sql.as_deref().map(squash) != Some(squash(want)) {
                return Err(bad(format!("table `{name}` is not as a store creates it")));
            }
        }
    }
    if rows.len() != 3 {
        return Err(bad("the file lacks a store's tables".into()));
    }
    Ok(())
}

fn read_meta(conn: &Connection) -> Result<Meta, StoreError> {
    check_schema(conn)?;
    let get = |k: &str| -> Result<Option<String>, StoreError> {
        conn.query_row("SELECT value FROM meta WHERE key = ?1", params![k], |r| {
            r.get(0)
        })
        .optional()
        .map_err(not_a_store)
    };
    if get("format")?.as_deref() != Some(FORMAT) {
        return Err(StoreError::NotAStore(
            "no `format` entry of this version".into(),
        ));
    }
    let unreadable = |k: &str| StoreError::NotAStore(format!("unreadable {k}"));
    Ok(Meta {
        seq: get("head_seq")?
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| unreadable("head_seq"))?,
        head: get("head_hash")?
            .and_then(|s| unhex(&s))
            .ok_or_else(|| unreadable("head_hash"))?,
        store_key: get("store_key")?
            .and_then(|s| unhex(&s))
            .ok_or_else(|| unreadable("store_key"))?,
        signature: get("head_signature")?.unwrap_or_default(),
    })
}

/// What an auditor trusts beyond the file itself. With none, `verify` still checks the
/// chain and that the head is signed by the key the genesis names; each anchor closes what
/// the file alone cannot show.
#[derive(Clone, Debug, Default)]
pub struct Anchors {
    /// A head published earlier (hex): it must be the hash of one of the store's entries.
    pub head: Option<String>,
    /// The store's public key (hex) as the auditor knows it: a store rewritten whole under
    /// another key fails. The key file beside the store, when this process can read it,
    /// anchors the same way without being asked.
    pub store_key: Option<String>,
    /// Signed heads kept elsewhere (a checkpoint file's lines): each must be signed by the
    /// store's key and name an entry the store holds, with that hash.
    pub checkpoints: Vec<SignedHead>,
}

impl Anchors {
    /// The anchors a writer resumes the store at `db` against: the signed heads of its
    /// checkpoint file's text `checkpoints` (none yet: a new store). A store rolled back (a
    /// deleted or cut WAL, an old copy) then fails its start as [`Broken::RolledBack`], and a
    /// store that is gone while its checkpoints name entries is [`Broken::Deleted`]. Every
    /// writer that keeps checkpoints (a node, a mesh sector, a command node, a vehicle) takes
    /// its anchors here.
    pub fn for_resuming(db: &Path, checkpoints: Option<&str>) -> Result<Anchors, Broken> {
        let checkpoints = match checkpoints {
            Some(text) => Anchors::checkpoints_from(text)?,
            None => Vec::new(),
        };
        let recorded = checkpoints.iter().map(|c| c.seq).max().unwrap_or(0);
        if recorded > 0 && !db.exists() {
            return Err(Broken::Deleted { recorded });
        }
        Ok(Anchors {
            checkpoints,
            ..Anchors::default()
        })
    }

    /// Anchors from a checkpoint file's text; a line that does not parse is refused, with
    /// its number.
    pub fn checkpoints_from(text: &str) -> Result<Vec<SignedHead>, Broken> {
        text.lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| {
                SignedHead::parse_line(l).ok_or(Broken::BadCheckpoint {
                    line: i + 1,
                    why: "not a signed head".into(),
                })
            })
            .collect()
    }
}

/// A store that verifies: how many entries, its head, and what anchored it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Verified {
    pub entries: u64,
    pub head: String,
    /// The store's public key (hex), as its genesis names it.
    pub store_key: String,
    /// The entry whose hash is the expected head, when one was given: a head published
    /// earlier is the hash of an entry the longer store still holds, the chain sound from it.
    pub expected_at: Option<u64>,
    /// What beyond the file vouched for it: "key file", "store key", "published head",
    /// "N checkpoints".
    pub anchored_by: Vec<String>,
}

/// Why a store does not verify, and the first entry concerned.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Broken {
    /// The file cannot be read as a store at all.
    Unreadable { why: String },
    /// Another process holds a lock that keeps the store from being read now: no verdict on
    /// the store (try again once it lets go).
    Locked { why: String },
    /// Entry `seq`'s content or position does not match the chain (altered, reordered, or a
    /// forged insertion).
    Altered { seq: u64 },
    /// Entry `seq` is missing: the next one stored is `found`.
    Missing { seq: u64, found: u64 },
    /// The entries end at `last`, but the head says `head`: the tail was cut.
    Truncated { last: u64, head: u64 },
    /// Entries go on after the recorded head (`head`), from `seq`.
    AfterHead { seq: u64, head: u64 },
    /// Entry `seq` links into the chain but its seal is not the store key's: it was edited
    /// (or inserted) and the chain recomputed from it. Found only with the key file.
    Forged { seq: u64 },
    /// The chain is sound up to entry `seq`, but the store's key did not sign that head: the
    /// tail after it was cut, or entries up to it edited and every link recomputed.
    HeadNotSigned { seq: u64 },
    /// The genesis names key `found`, not the one the auditor trusts (`by`): the store was
    /// rewritten whole under another key.
    ForeignKey { found: String, by: String },
    /// The chain is sound but its head is not the one expected (`--head`).
    NotTheExpectedHead { head: String },
    /// A checkpoint line is not a head signed by this store's key.
    BadCheckpoint { line: usize, why: String },
    /// There is no store, but its checkpoints say it held `recorded` entries: it was
    /// deleted (starting afresh would act on what it had recorded again).
    Deleted { recorded: u64 },
    /// A checkpoint names entry `seq`, past the store's last (`last`): the store was rolled
    /// back to an earlier head.
    RolledBack { last: u64, seq: u64 },
    /// Entry `seq`'s hash is not the one checkpointed for it: an entry after `from` (the last
    /// checkpoint that still agrees; 0 for none), up to `seq`, was altered and the chain
    /// recomputed.
    CheckpointDiffers { from: u64, seq: u64 },
}

impl fmt::Display for Broken {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Broken::Unreadable { why } => write!(f, "unreadable: {why}"),
            Broken::Locked { why } => write!(f, "locked by another process, so not read ({why}): no verdict on the store; try again once the lock is released"),
            Broken::Altered { seq } => write!(f, "entry {seq} does not match the chain: altered, reordered or inserted"),
            Broken::Missing { seq, found } => write!(f, "entry {seq} is missing (the next stored is {found})"),
            Broken::Truncated { last, head } => write!(f, "the entries end at {last} but the head says {head}: the tail was cut after entry {last}"),
            Broken::AfterHead { seq, head } => write!(f, "entry {seq} lies after the recorded head ({head})"),
            Broken::Forged { seq } => write!(f, "entry {seq} was not written by this store (its seal is not the store key's): edited or inserted, and the chain recomputed from it"),
            Broken::HeadNotSigned { seq } => write!(f, "the head (entry {seq}) is not signed by the store's key: entries after {seq} were cut, or entries up to {seq} edited and the chain recomputed"),
            Broken::ForeignKey { found, by } => write!(f, "the store's genesis names key {found}, not the one the {by} gives: the store was rewritten under another key"),
            Broken::NotTheExpectedHead { head } => write!(f, "the chain is sound (head {head}) but no entry of it has the expected hash: the store was rewritten since that head was published"),
            Broken::BadCheckpoint { line, why } => write!(f, "checkpoint line {line}: {why}"),
            Broken::Deleted { recorded } => write!(f, "there is no store, but its checkpoints say it held {recorded} entries: it was deleted (starting afresh would act on what it recorded again)"),
            Broken::RolledBack { last, seq } => write!(f, "the store ends at entry {last} but a checkpoint names entry {seq}: the store was rolled back (entries {}..={seq} at least are gone)", last + 1),
            Broken::CheckpointDiffers { from, seq } => write!(f, "entry {seq}'s hash is not the one checkpointed: an entry in {}..={seq} was altered and the chain recomputed", from + 1),
        }
    }
}

/// Copies the store at `from` to a new file `to` as of one commit, even while a node is
/// appending to it (SQLite's `VACUUM INTO`, a single read transaction): what an auditor or a
/// replay takes away. The store's key file is not copied; the copy verifies against the
/// public key in its genesis and its signed head.
pub fn copy(from: &Path, to: &Path) -> Result<(), StoreError> {
    if to.exists() {
        return Err(StoreError::Io(format!("{} exists already", to.display())));
    }
    let target = to
        .to_str()
        .ok_or_else(|| StoreError::Io(format!("{} is not UTF-8", to.display())))?;
    Connection::open_with_flags(from, OpenFlags::SQLITE_OPEN_READ_ONLY)?
        .execute("VACUUM INTO ?1", params![target])?;
    Ok(())
}

/// Verifies the store at `path`: its whole chain, its signed head, and every anchor given
/// (and the key file beside it, when readable). Names the first bad entry it can.
///
/// What is verified is only what this call read: to go on and read or write the store, use
/// [`Store::read_verified`] or [`Store::verify`], which verify the very file they then hold
/// open (a file swapped in at the path between a check by path and an open by path was
/// read instead of the one verified: found by outside testing).
pub fn verify(path: &Path, anchors: &Anchors) -> Result<Verified, Broken> {
    Store::read_verified(path, anchors).map(|(_, v)| v)
}

/// Verifies the store open on `conn`, inside a read transaction the caller began (so the
/// head and the blocks are of one commit, even while a node appends): its chain, its signed
/// head and every anchor. `held` is the seal key of a store open to write (its key file held
/// locked since it was opened); without it the key file beside `path` is read, when it can be.
fn verify_conn(
    conn: &Connection,
    path: &Path,
    held: Option<(&SigningKey, [u8; 32])>,
    anchors: &Anchors,
) -> Result<(Meta, Verified), Broken> {
    verify_walk(conn, path, held, anchors, &mut |_| {})
}

/// [`verify_conn`], telling `visit` every entry as it is read.
fn verify_walk(
    conn: &Connection,
    path: &Path,
    held: Option<(&SigningKey, [u8; 32])>,
    anchors: &Anchors,
    visit: &mut dyn FnMut(&Sealed),
) -> Result<(Meta, Verified), Broken> {
    let meta = read_meta(conn).map_err(locked_or_unreadable)?;
    let found = hex(&meta.store_key);
    let (seals, mut anchored_by) = match held {
        Some((key, seal)) => {
            if hex(&key.verifying_key().to_bytes()) != found {
                return Err(Broken::ForeignKey {
                    found,
                    by: "key file".into(),
                });
            }
            let (_, mut by) = key_anchors(None, &found, anchors)?;
            by.insert(0, "key file (every entry's seal)".to_string());
            (Some(seal), by)
        }
        None => key_anchors(Some(path), &found, anchors)?,
    };
    let checkpoints = signed_checkpoints(&found, &anchors.checkpoints)?;
    let mut walk = Walk {
        store_head_seq: meta.seq,
        seals,
        pending: checkpoints.iter().copied().peekable(),
        agreed: 0,
        prev: genesis(&meta.store_key),
        expect: 1,
        wanted: anchors.head.as_ref().map(|e| e.to_ascii_lowercase()),
        expected_at: None,
        visit,
    };
    let genesis_hash = walk.prev;
    walk.checkpoint(0, &genesis_hash)?;
    walk.blocks(conn)?;
    let (last, head, expected_at) = walk.finish(&meta)?;
    let signed = SignedHead {
        seq: last,
        head: head.clone(),
        store_key: found.clone(),
        signature: meta.signature.clone(),
    };
    if !signed.verifies() {
        return Err(Broken::HeadNotSigned { seq: last });
    }
    if anchors.head.is_some() {
        if expected_at.is_none() {
            return Err(Broken::NotTheExpectedHead { head });
        }
        anchored_by.push("published head".to_string());
    }
    if !checkpoints.is_empty() {
        anchored_by.push(format!("{} checkpoints", checkpoints.len()));
    }
    let verified = Verified {
        entries: last,
        head,
        store_key: found,
        expected_at,
        anchored_by,
    };
    Ok((meta, verified))
}

fn unreadable(e: &dyn fmt::Display) -> Broken {
    Broken::Unreadable { why: e.to_string() }
}

/// Another process's lock is no verdict on the file: [`Broken::Locked`], not unreadable.
fn locked_or_unreadable(e: StoreError) -> Broken {
    if e.is_transient() {
        Broken::Locked { why: e.to_string() }
    } else {
        unreadable(&e)
    }
}

/// The anchors that name the store's key: the key file beside it (when this process may read
/// it, the strongest of all: it names the key, and its seal key checks every entry) and the
/// key the auditor gives. Returns the seal key, when the key file was read, and what anchored.
fn key_anchors(
    path: Option<&Path>,
    found: &str,
    anchors: &Anchors,
) -> Result<(Option<[u8; 32]>, Vec<String>), Broken> {
    let mut anchored_by = Vec::new();
    let mut seals = None;
    if let Some(Ok(text)) = path.map(|p| std::fs::read_to_string(key_path(p))) {
        let key = unhex::<32>(text.trim()).map(|s| SigningKey::from_bytes(&s));
        match key {
            Some(k) if hex(&k.verifying_key().to_bytes()) == found => {
                seals = Some(seal_key(&k));
            }
            _ => {
                return Err(Broken::ForeignKey {
                    found: found.to_string(),
                    by: "key file".into(),
                })
            }
        }
        anchored_by.push("key file (every entry's seal)".to_string());
    }
    if let Some(k) = &anchors.store_key {
        if k.to_ascii_lowercase() != found {
            return Err(Broken::ForeignKey {
                found: found.to_string(),
                by: "store key given".into(),
            });
        }
        anchored_by.push("store key".to_string());
    }
    Ok((seals, anchored_by))
}

/// The checkpoints, each checked to be signed by the store's key, in entry order.
fn signed_checkpoints<'a>(
    found: &str,
    given: &'a [SignedHead],
) -> Result<Vec<&'a SignedHead>, Broken> {
    for (i, c) in given.iter().enumerate() {
        if c.store_key != found {
            return Err(Broken::ForeignKey {
                found: found.to_string(),
                by: format!("checkpoint {}", i + 1),
            });
        }
        if !c.verifies() {
            return Err(Broken::BadCheckpoint {
                line: i + 1,
                why: "its signature is not the store key's".into(),
            });
        }
    }
    let mut sorted: Vec<&SignedHead> = given.iter().collect();
    sorted.sort_by_key(|c| c.seq);
    Ok(sorted)
}

/// The walk down the chain: the entry due next, the link it must extend, the checkpoints not
/// yet reached.
struct Walk<'a, I: Iterator<Item = &'a SignedHead>> {
    store_head_seq: u64,
    seals: Option<[u8; 32]>,
    pending: std::iter::Peekable<I>,
    /// The last checkpoint that agreed (0 for none).
    agreed: u64,
    prev: [u8; 32],
    expect: u64,
    wanted: Option<String>,
    expected_at: Option<u64>,
    /// Told every entry as it is read, before it is checked: a caller that goes on to use the
    /// entries (a replay, a print) uses the very bytes verified, read once, whatever is
    /// written to the file afterwards (a write to the file itself, not through SQLite, is
    /// seen even inside one read transaction: found by outside testing).
    visit: &'a mut dyn FnMut(&Sealed),
}

impl<'a, I: Iterator<Item = &'a SignedHead>> Walk<'a, I> {
    /// Every checkpoint up to `seq` passed; the one at `seq`, if any, must name hash `h`.
    fn checkpoint(&mut self, seq: u64, h: &[u8; 32]) -> Result<(), Broken> {
        while let Some(c) = self.pending.next_if(|c| c.seq <= seq) {
            if c.seq == seq && c.head != hex(h) {
                return Err(Broken::CheckpointDiffers {
                    from: self.agreed,
                    seq,
                });
            }
            self.agreed = c.seq;
        }
        Ok(())
    }

    fn blocks(&mut self, conn: &Connection) -> Result<(), Broken> {
        let mut q = conn
            .prepare("SELECT data FROM blocks ORDER BY n")
            .map_err(|e| unreadable(&e))?;
        let mut rows = q.query([]).map_err(|e| unreadable(&e))?;
        while let Some(row) = rows.next().map_err(|e| unreadable(&e))? {
            // A block that cannot be read loses every entry in it, from the one due.
            let entries = match row.get_ref(0) {
                Ok(rusqlite::types::ValueRef::Blob(b)) => block::open_block(b).ok(),
                _ => None,
            };
            let Some(entries) = entries else {
                return Err(Broken::Altered { seq: self.expect });
            };
            for e in entries {
                (self.visit)(&e);
                self.entry(&e)?;
            }
        }
        Ok(())
    }

    fn entry(&mut self, e: &Sealed) -> Result<(), Broken> {
        let seq = e.seq;
        // A number below the one due (0, a repeat) is an entry out of place where the entry
        // due should be.
        if seq < self.expect {
            return Err(Broken::Altered { seq: self.expect });
        }
        // Past the signed head only when the entry due is: an entry renumbered far ahead is
        // named where it should have been.
        if self.expect > self.store_head_seq {
            return Err(Broken::AfterHead {
                seq,
                head: self.store_head_seq,
            });
        }
        if seq != self.expect {
            return Err(Broken::Missing {
                seq: self.expect,
                found: seq,
            });
        }
        let h = link(&self.prev, seq, e.t_us, &e.kind, &e.body);
        if e.hash != h {
            return Err(Broken::Altered { seq });
        }
        if let Some(k) = &self.seals {
            if e.seal != seal(k, seq, &h) {
                return Err(Broken::Forged { seq });
            }
        }
        self.checkpoint(seq, &h)?;
        if self.wanted.as_deref() == Some(hex(&h).as_str()) {
            self.expected_at = Some(seq);
        }
        self.prev = h;
        self.expect += 1;
        Ok(())
    }

    /// The chain's end against the head the file records: returns the last entry, its hash
    /// (hex) and the entry the expected head named.
    fn finish(mut self, meta: &Meta) -> Result<(u64, String, Option<u64>), Broken> {
        let last = self.expect - 1;
        if let Some(c) = self.pending.by_ref().last() {
            return Err(Broken::RolledBack { last, seq: c.seq });
        }
        if last < meta.seq {
            return Err(Broken::Truncated {
                last,
                head: meta.seq,
            });
        }
        if self.prev != meta.head {
            return Err(Broken::Altered { seq: last });
        }
        Ok((last, hex(&self.prev), self.expected_at))
    }
}

/// What a forger with write access to the file, and this format's documentation, but not the
/// key, can do to a store: the tamper tests of every crate (and the store fuzzer) attack with
/// these, so that each is shown to be caught. Nothing here needs or touches the key.
pub mod forgery {
    use super::{block, for_each_block, genesis, hex, link, unhex, Sealed, StoreError};
    use rusqlite::{params, Connection};
    use std::path::Path;

    /// Every entry as the file holds it (sequence number, link hash and seal included), in
    /// the file's order.
    pub fn entries(path: &Path) -> Result<Vec<Sealed>, StoreError> {
        let c = Connection::open(path)?;
        let mut out = Vec::new();
        for_each_block(&c, |n, row| {
            out.extend(
                block::open_block(row)
                    .map_err(|why| StoreError::NotAStore(format!("block {n}: {why}")))?,
            );
            Ok::<_, StoreError>(())
        })?;
        Ok(out)
    }

    /// Replaces every block with `entries`, in the order given (a block per 1,000), as a
    /// forger who knows the format writes them; the head is left as it was.
    pub fn write(path: &Path, entries: &[Sealed]) -> Result<(), StoreError> {
        let mut c = Connection::open(path)?;
        let tx = c.transaction()?;
        tx.execute("DELETE FROM blocks", [])?;
        for (i, chunk) in entries.chunks(1000).enumerate() {
            let mut frames = Vec::new();
            for e in chunk {
                block::frame(
                    &mut frames,
                    e.seq,
                    e.t_us,
                    &e.kind,
                    &e.body,
                    &e.hash,
                    &e.seal,
                );
            }
            tx.execute(
                "INSERT INTO blocks (n, data) VALUES (?1, ?2)",
                params![i as i64 + 1, block::pack_block(&frames)],
            )?;
        }
        tx.commit()?;
        Ok(())
    }

    /// Reads every entry, lets `edit` change them (bodies, times, sequence numbers, order,
    /// hashes, seals), and writes them back; no link is recomputed.
    pub fn rewrite(path: &Path, edit: impl FnOnce(&mut Vec<Sealed>)) -> Result<(), StoreError> {
        let mut all = entries(path)?;
        edit(&mut all);
        write(path, &all)
    }

    /// Recomputes every link from entry `from` on, and rewrites the head to match (its
    /// signature, which the forger cannot make, is left as it was).
    pub fn rechain(path: &Path, from: u64) -> Result<(), StoreError> {
        let mut all = entries(path)?;
        let c = Connection::open(path)?;
        let mut prev: [u8; 32] = if from <= 1 {
            let key: String =
                c.query_row("SELECT value FROM meta WHERE key = 'store_key'", [], |r| {
                    r.get(0)
                })?;
            genesis(&unhex(&key).ok_or_else(|| StoreError::NotAStore("store_key".into()))?)
        } else {
            all.iter()
                .find(|e| e.seq == from - 1)
                .map(|e| e.hash)
                .ok_or_else(|| StoreError::NotAStore(format!("no entry {}", from - 1)))?
        };
        let mut last = from.saturating_sub(1);
        for e in all.iter_mut().filter(|e| e.seq >= from) {
            prev = link(&prev, e.seq, e.t_us, &e.kind, &e.body);
            e.hash = prev;
            last = e.seq;
        }
        write(path, &all)?;
        c.execute(
            "UPDATE meta SET value = ?1 WHERE key = 'head_seq'",
            params![last.to_string()],
        )?;
        c.execute(
            "UPDATE meta SET value = ?1 WHERE key = 'head_hash'",
            params![hex(&prev)],
        )?;
        Ok(())
    }

    /// Rewrites entry `seq`'s body with `edit` and recomputes the chain from it.
    pub fn edit_and_rechain(
        path: &Path,
        seq: u64,
        edit: impl FnOnce(&str) -> String,
    ) -> Result<(), StoreError> {
        rewrite(path, |all| {
            if let Some(e) = all.iter_mut().find(|e| e.seq == seq) {
                e.body = edit(&e.body);
            }
        })?;
        rechain(path, seq)
    }

    /// Sets entry `seq`'s body, leaving its hash (no rechain).
    pub fn set_body(path: &Path, seq: u64, body: &str) -> Result<(), StoreError> {
        rewrite(path, |all| {
            if let Some(e) = all.iter_mut().find(|e| e.seq == seq) {
                e.body = body.to_string();
            }
        })
    }

    /// Deletes entry `seq` (no rechain).
    pub fn delete(path: &Path, seq: u64) -> Result<(), StoreError> {
        rewrite(path, |all| all.retain(|e| e.seq != seq))
    }

    /// Inserts an entry at `seq` (in sequence order, before the first entry numbered above
    /// it) with a hash and seal of zeros.
    pub fn insert(path: &Path, seq: u64, kind: &str, body: &str) -> Result<(), StoreError> {
        rewrite(path, |all| {
            let at = all.iter().position(|e| e.seq > seq).unwrap_or(all.len());
            all.insert(
                at,
                Sealed {
                    seq,
                    kind: kind.to_string(),
                    t_us: 0,
                    body: body.to_string(),
                    hash: [0; 32],
                    seal: [0; 32],
                },
            );
        })
    }

    /// Sets one `meta` value (the head, the store key, the format, the signature).
    pub fn set_meta(path: &Path, key: &str, value: &str) -> Result<(), StoreError> {
        Connection::open(path)?.execute(
            "UPDATE meta SET value = ?1 WHERE key = ?2",
            params![value, key],
        )?;
        Ok(())
    }

    /// Folds the WAL into the main file, so that the file alone is the store (for byte-level
    /// tampering).
    pub fn checkpoint_wal(path: &Path) -> Result<(), StoreError> {
        Connection::open(path)?.execute_batch("PRAGMA wal_checkpoint(TRUNCATE)")?;
        Ok(())
    }

    /// Cuts every entry after `keep` and rewrites the head to entry `keep`'s.
    pub fn truncate(path: &Path, keep: u64) -> Result<(), StoreError> {
        rewrite(path, |all| all.retain(|e| e.seq <= keep))?;
        rechain(path, keep + 1)
    }
}
