//! How entries lie in the file: a commit's entries go into blocks, each one row of the
//! `blocks` table, its entries framed one after another and compressed (LZ4) together.
//!
//! Why blocks, not a row an entry: an SQLite row costs about 2.4 µs to insert on the machines
//! we measure on, whatever it holds, and an entry's ~500 bytes of JSON, written to the WAL and
//! again by its checkpoint, bound the rate by the disk; one row per few hundred entries,
//! compressed together (the bodies of one commit repeat their field names and much else),
//! costs neither. Each entry keeps its own sequence number, link hash and seal inside the
//! block, so verification still names the exact entry.
//!
//! This module owns only the framing; it must not judge an entry (the chain does that). It
//! never trusts a block: every length is checked against what is there, and a block that
//! claims to hold more than [`MAX_BLOCK`] bytes is refused before anything is allocated.

/// An entry as the file holds it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Sealed {
    pub seq: u64,
    pub kind: String,
    pub t_us: i64,
    pub body: String,
    /// Its link hash: BLAKE3 of the previous hash and this entry.
    pub hash: [u8; 32],
    /// Its keyed hash under the store's seal key.
    pub seal: [u8; 32],
}

/// A commit's entries go into blocks of about this many bytes: a commit of a few hundred
/// entries spans several, which a second thread compresses beside the chain. (1 MiB blocks
/// compress 13 % better and leave that thread nothing to do.)
pub const BLOCK_BYTES: usize = 64 << 10;

/// The largest entry body `append` takes.
pub const MAX_BODY: usize = 16 << 20;

/// The most a block may hold uncompressed: one full block plus one largest entry.
pub const MAX_BLOCK: usize = BLOCK_BYTES + MAX_BODY + 4096;

/// Appends one entry's frame to `buf` (uncompressed).
pub fn frame(
    buf: &mut Vec<u8>,
    seq: u64,
    t_us: i64,
    kind: &str,
    body: &str,
    hash: &[u8; 32],
    seal: &[u8; 32],
) {
    buf.extend_from_slice(&seq.to_le_bytes());
    buf.extend_from_slice(&t_us.to_le_bytes());
    buf.extend_from_slice(&(kind.len() as u32).to_le_bytes());
    buf.extend_from_slice(kind.as_bytes());
    buf.extend_from_slice(&(body.len() as u32).to_le_bytes());
    buf.extend_from_slice(body.as_bytes());
    buf.extend_from_slice(hash);
    buf.extend_from_slice(seal);
}

/// The row a block of frames is stored as: its uncompressed length, then the LZ4 block.
pub fn pack_block(frames: &[u8]) -> Vec<u8> {
    let mut row = vec![0u8; 4 + lz4_flex::block::get_maximum_output_size(frames.len())];
    row[..4].copy_from_slice(&(frames.len() as u32).to_le_bytes());
    // The bound above is LZ4's own worst case, so this cannot fail; were it to, the row holds
    // the frames' length and nothing after it, which reading refuses.
    let n = lz4_flex::block::compress_into(frames, &mut row[4..]).unwrap_or(0);
    row.truncate(4 + n);
    row
}

/// Compresses a commit's full blocks on a thread of its own while the commit goes on hashing
/// and framing the next: the chain is sequential, compression is not, and LZ4 costs about
/// as much as the hashing. Blocks come back in the order they were sent, with their buffer
/// for reuse.
pub(crate) struct Packer {
    to: std::sync::mpsc::Sender<Vec<u8>>,
    from: std::sync::mpsc::Receiver<(Vec<u8>, Vec<u8>)>,
    /// Blocks sent and not yet taken back.
    pub(crate) out: usize,
}

impl Packer {
    /// None when no thread can be had.
    pub(crate) fn spawn() -> Option<Packer> {
        let (to, jobs) = std::sync::mpsc::channel::<Vec<u8>>();
        let (done, from) = std::sync::mpsc::channel();
        std::thread::Builder::new()
            .name("store-packer".into())
            .spawn(move || {
                for frames in jobs {
                    if done.send((pack_block(&frames), frames)).is_err() {
                        break;
                    }
                }
            })
            .ok()?;
        Some(Packer { to, from, out: 0 })
    }

    /// Hands a full block over; false if the thread is gone.
    pub(crate) fn send(&mut self, frames: Vec<u8>) -> bool {
        let sent = self.to.send(frames).is_ok();
        self.out += usize::from(sent);
        sent
    }

    /// The oldest block packed, waiting for it if `wait`; None if there is none ready (or
    /// the thread is gone, which the caller sees as blocks still out).
    pub(crate) fn take(&mut self, wait: bool) -> Option<(Vec<u8>, Vec<u8>)> {
        if self.out == 0 {
            return None;
        }
        let got = if wait {
            self.from.recv().ok()
        } else {
            self.from.try_recv().ok()
        };
        self.out -= usize::from(got.is_some());
        got
    }
}

/// Reads a stored block back into its entries; says why when it cannot.
pub fn open_block(row: &[u8]) -> Result<Vec<Sealed>, String> {
    let (len, packed) = row
        .split_first_chunk::<4>()
        .ok_or("a block shorter than its header")?;
    let len = u32::from_le_bytes(*len) as usize;
    if len > MAX_BLOCK {
        return Err(format!(
            "a block claims {len} bytes, more than any store writes"
        ));
    }
    let frames = lz4_flex::block::decompress(packed, len)
        .map_err(|e| format!("a block does not decompress: {e}"))?;
    if frames.len() != len {
        return Err("a block is not the length its header says".into());
    }
    let mut r = Reader(&frames);
    let mut out = Vec::new();
    while !r.0.is_empty() {
        let seq = u64::from_le_bytes(r.array()?);
        let t_us = i64::from_le_bytes(r.array()?);
        let kind = r.text()?;
        let body = r.text()?;
        out.push(Sealed {
            seq,
            kind,
            t_us,
            body,
            hash: r.array()?,
            seal: r.array()?,
        });
    }
    Ok(out)
}

struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], String> {
        if self.0.len() < n {
            return Err("an entry runs past the end of its block".into());
        }
        let (head, rest) = self.0.split_at(n);
        self.0 = rest;
        Ok(head)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], String> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }

    fn text(&mut self) -> Result<String, String> {
        let n = u32::from_le_bytes(self.array()?) as usize;
        String::from_utf8(self.take(n)?.to_vec()).map_err(|_| "an entry that is not UTF-8".into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_block_reads_back_as_written() {
        let mut buf = Vec::new();
        frame(&mut buf, 7, -3, "engine", "{\"a\":1}", &[1; 32], &[2; 32]);
        frame(&mut buf, 8, 4, "input", "é", &[3; 32], &[4; 32]);
        let got = open_block(&pack_block(&buf)).expect("reads");
        assert_eq!(got.len(), 2);
        assert_eq!(
            (got[0].seq, got[0].t_us, got[0].kind.as_str()),
            (7, -3, "engine")
        );
        assert_eq!(
            (got[1].body.as_str(), got[1].hash, got[1].seal),
            ("é", [3; 32], [4; 32])
        );
    }

    #[test]
    fn a_block_that_lies_about_itself_is_refused_not_believed() {
        let mut buf = Vec::new();
        frame(&mut buf, 1, 0, "k", "body", &[0; 32], &[0; 32]);
        let row = pack_block(&buf);
        let mut huge = row.clone();
        huge[..4].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(open_block(&huge).expect_err("refused").contains("claims"));
        assert!(open_block(&row[..2]).is_err());
        // Every cut of a valid block is an error, never a panic.
        for n in 0..row.len() {
            let _ = open_block(&row[..n]);
        }
        // A frame whose length runs past the end.
        let mut bad = Vec::new();
        frame(&mut bad, 1, 0, "k", "body", &[0; 32], &[0; 32]);
        bad[16..20].copy_from_slice(&1000u32.to_le_bytes());
        assert!(open_block(&pack_block(&bad))
            .expect_err("refused")
            .contains("past the end"));
    }
}
