//! A hostile local process's moves on a store file, read from bytes: what the store fuzzer
//! (`crates/node/fuzz`, `scripts/fuzz`) and its seeded run in the tests drive. Each move is
//! one a process with write access to the file (and to its directory) but not the key can
//! make: flip or cut bytes, edit, delete, insert or swap entries, recompute the chain, rewrite
//! `meta`, remove or replace the key file. Then the store is read every way the tools read it
//! (open to write, open to read, verify, replay, explain every mission), none of which may
//! panic; and a store that verifies must hold exactly the entries it held before.
//!
//! It owns nothing of the store's format: every move goes through [`store::forgery`].

use crate::{explain, replay};
use std::path::Path;
use store::{forgery, Anchors, Store};

/// What reading an attacked store gave.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Outcome {
    /// Moves that applied (some fail on a store already broken; that is fine).
    pub moves: usize,
    pub opened_to_write: bool,
    pub verified: bool,
    pub replayed: bool,
    pub explained: usize,
}

/// Why an attack is a finding: verification accepted a store whose entries changed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Finding(pub String);

/// The bytes, as a cursor that never fails: past the end, zeros.
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn u8(&mut self) -> u8 {
        let (b, rest) = self.0.split_first().map_or((0, &[][..]), |(b, r)| (*b, r));
        self.0 = rest;
        b
    }
    fn u16(&mut self) -> u16 {
        u16::from(self.u8()) << 8 | u16::from(self.u8())
    }
    fn u32(&mut self) -> u32 {
        u32::from(self.u16()) << 16 | u32::from(self.u16())
    }
}

const KINDS: [&str; 12] = [
    "net",
    "registry",
    "deployment",
    "input",
    "call",
    "engine",
    "dispatch",
    "ack",
    "agent",
    "observation",
    "sealed",
    "unknown",
];

const BODIES: [&str; 8] = [
    "{}",
    "",
    "not json",
    "{\"mission_id\":\"M-trk-17-9\",\"token\":11}",
    "{\"n\":1,\"text\":\"{\\\"at\\\":1e308}\"}",
    "{\"text\":\"[[key]]\\nid = 1\"}",
    "{\"call\":\"advance\",\"to\":-1}",
    "é€😀\u{0}\u{202e}",
];

/// Applies the moves `data` spells to the store at `path` (with its key file beside it),
/// then reads it every way. `seed_entries` are its entries before the attack.
pub fn attack(path: &Path, seed_entries: &[store::Entry], data: &[u8]) -> Result<Outcome, Finding> {
    let mut b = Bytes(data);
    let mut out = Outcome::default();
    let n = seed_entries.len().max(1) as u64;
    let mut key_touched = false;
    for _ in 0..(data.len() / 4).clamp(1, 12) {
        let seq = u64::from(b.u16()) % (n + 2);
        let applied = match b.u8() % 12 {
            0 => flip(path, b.u32(), b.u8()),
            1 => std::fs::OpenOptions::new()
                .write(true)
                .open(path)
                .and_then(|f| {
                    let len = f.metadata()?.len().max(1);
                    f.set_len(u64::from(b.u32()) % len)
                })
                .is_ok(),
            2 => {
                let body = BODIES[usize::from(b.u8()) % BODIES.len()];
                forgery::set_body(path, seq, body).is_ok()
            }
            3 => forgery::rechain(path, seq.max(1)).is_ok(),
            4 => forgery::delete(path, seq).is_ok(),
            5 => {
                let kind = KINDS[usize::from(b.u8()) % KINDS.len()];
                let body = BODIES[usize::from(b.u8()) % BODIES.len()];
                forgery::insert(path, n + 1 + u64::from(b.u8() % 3), kind, body).is_ok()
            }
            6 => set_meta(path, &mut b),
            7 => {
                key_touched = true;
                let key = store::key_path(path);
                match b.u8() % 3 {
                    0 => std::fs::remove_file(key).is_ok(),
                    1 => std::fs::write(key, "not a key\n").is_ok(),
                    _ => std::fs::write(key, format!("{}\n", "11".repeat(32))).is_ok(),
                }
            }
            8 => {
                let body = BODIES[usize::from(b.u8()) % BODIES.len()];
                forgery::edit_and_rechain(path, seq.max(1), |_| body.to_string()).is_ok()
            }
            9 => {
                let other = u64::from(b.u16()) % (n + 1);
                swap(path, seq, other)
            }
            10 => forgery::truncate(path, seq).is_ok(),
            _ => body_char(path, &mut b, seq, seed_entries),
        };
        out.moves += usize::from(applied);
    }
    out.opened_to_write = Store::open(path).is_ok();
    let verified = store::verify(path, &Anchors::default());
    out.verified = verified.is_ok();
    if let Ok(s) = Store::read(path) {
        if out.verified {
            let now = s.entries(None).unwrap_or_default();
            if now != seed_entries {
                return Err(Finding(format!(
                    "verify accepted a store whose entries changed ({} entries before, {} now; key file touched: {key_touched})",
                    seed_entries.len(),
                    now.len()
                )));
            }
        }
        if let Ok(r) = replay(&s) {
            out.replayed = true;
            let entries = s.entries(None).unwrap_or_default();
            for (id, _) in explain::missions(&r) {
                if let Ok(x) = explain::explain(&r, &entries, &id, None) {
                    let _ = x.render();
                    let _ = x.to_json();
                    out.explained += 1;
                }
            }
        }
    }
    Ok(out)
}

/// One of the store's meta fields set to an edge value.
fn set_meta(path: &Path, b: &mut Bytes<'_>) -> bool {
    let key = [
        "head_seq",
        "head_hash",
        "store_key",
        "head_signature",
        "format",
    ][usize::from(b.u8()) % 5];
    let value = [
        "0".to_string(),
        "18446744073709551615".into(),
        "-1".into(),
        "0".repeat(64),
        "ab".repeat(64),
        String::new(),
    ][usize::from(b.u8()) % 6]
        .clone();
    forgery::set_meta(path, key, &value).is_ok()
}

/// A character inside entry `seq`'s body replaced, at a character boundary or not.
fn body_char(path: &Path, b: &mut Bytes<'_>, seq: u64, seed_entries: &[store::Entry]) -> bool {
    let at = usize::from(b.u16());
    let c = char::from(b.u8());
    seed_entries
        .get(usize::try_from(seq).unwrap_or(0).saturating_sub(1))
        .is_some_and(|e| {
            let mut body: Vec<char> = e.body.chars().collect();
            if body.is_empty() {
                return false;
            }
            let i = at % body.len();
            body[i] = c;
            forgery::set_body(path, e.seq, &body.into_iter().collect::<String>()).is_ok()
        })
}

fn flip(path: &Path, at: u32, xor: u8) -> bool {
    let _ = forgery::checkpoint_wal(path);
    let Ok(mut bytes) = std::fs::read(path) else {
        return false;
    };
    if bytes.is_empty() {
        return false;
    }
    let i = at as usize % bytes.len();
    bytes[i] ^= xor.max(1);
    std::fs::write(path, bytes).is_ok()
}

fn swap(path: &Path, a: u64, b: u64) -> bool {
    let Ok(s) = Store::read(path) else {
        return false;
    };
    let entries = s.entries(None).unwrap_or_default();
    drop(s);
    let body = |q: u64| entries.iter().find(|e| e.seq == q).map(|e| e.body.clone());
    match (body(a), body(b)) {
        (Some(x), Some(y)) => {
            forgery::set_body(path, a, &y).is_ok() && forgery::set_body(path, b, &x).is_ok()
        }
        _ => false,
    }
}

/// The run an attack's seed store records: a net, its registry and deployment, and the
/// input lines (the case study's, in the tests and the fuzzer).
#[derive(Clone, Copy, Debug)]
pub struct SeedRun<'a> {
    pub net_file: &'a str,
    pub net: &'a str,
    pub registry: &'a str,
    pub deployment: &'a authority::Deployment,
    pub inputs: &'a str,
}

/// A node's store of `run` (inputs, calls, events, an authorisation, a dispatch and its
/// acknowledgement, for the case study) at `path`, its WAL folded in so that the file and its
/// key are the whole store: the seed every attack starts from ([`copy_store`]).
pub fn seed_store(path: &Path, run: &SeedRun) -> Result<Vec<store::Entry>, crate::NodeError> {
    let inputs = run.inputs;
    let (mut n, _) = crate::Node::start_as(
        path,
        run.net_file,
        run.net,
        run.registry,
        Some(run.deployment),
        Box::new(|_, _, _| true),
    )?;
    for line in inputs.lines() {
        n.feed(line)?;
    }
    drop(n);
    forgery::checkpoint_wal(path)?;
    Ok(Store::read(path)?.entries(None)?)
}

/// A fresh copy of the seed store at `from` (file and key) at `to`, for one attack.
pub fn copy_store(from: &Path, to: &Path) -> std::io::Result<()> {
    for suffix in ["-wal", "-shm"] {
        let _ = std::fs::remove_file(format!("{}{suffix}", to.display()));
    }
    std::fs::copy(from, to)?;
    std::fs::copy(store::key_path(from), store::key_path(to))?;
    Ok(())
}
