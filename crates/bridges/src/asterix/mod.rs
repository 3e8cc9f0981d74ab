//! ASTERIX (EUROCONTROL All-purpose Structured Radar Information Exchange): data blocks,
//! records, FSPEC and UAP, handled generally; categories 048 (monoradar target reports,
//! edition 1.21), 034 (monoradar service messages, 1.27), 062 (system track data, 1.18) and
//! 065 (SDPS service messages, 1.3) typed on top; [`feed`] reads whole datagrams as radars
//! send them.
//!
//! A data block is `CAT` (1 octet), `LEN` (2 octets, the whole block) and records. A record
//! is an FSPEC — one bit per field reference number (FRN), seven per octet, the eighth bit
//! saying another FSPEC octet follows — then the items present, in FRN order. Every item's
//! length follows from its format in the category's UAP, so an item this codec does not
//! interpret is skipped and listed; an FRN the UAP leaves undefined cannot be skipped and is
//! an error for the record (the block's other records are still decoded).

pub mod cat034;
pub mod cat048;
pub mod cat062;
pub mod cat065;
pub mod feed;

use std::fmt;

/// How an item (or a compound's subfield) is laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fmt {
    /// `n` octets.
    Fixed(usize),
    /// Groups of `n` octets, each ending in an FX bit that says another follows.
    Variable(usize),
    /// A repetition factor octet, then that many groups of `n` octets.
    Repetitive(usize),
    /// A length octet (counting itself), then the rest.
    Explicit,
    /// A variable primary subfield whose bits say which of these subfields follow.
    Compound(&'static [Fmt]),
    /// An FRN the UAP does not define.
    Undefined,
}

/// One FRN of a UAP: the item's name and format.
#[derive(Clone, Copy, Debug)]
pub struct UapItem {
    pub name: &'static str,
    pub fmt: Fmt,
}

pub const fn item(name: &'static str, fmt: Fmt) -> UapItem {
    UapItem { name, fmt }
}

/// Why a block or record cannot be decoded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum AsterixError {
    /// Fewer octets than the structure needs, at byte offset `at`.
    Truncated { at: usize, needed: usize },
    /// The block's LEN disagrees with the octets given.
    BadLength { declared: usize, actual: usize },
    /// The category is not one this codec reads.
    Category { cat: u8 },
    /// The FSPEC sets an FRN the UAP does not define: its length is unknowable.
    UndefinedFrn { frn: usize, at: usize },
    /// An FSPEC that never ends within the record.
    FspecTooLong { at: usize },
    /// A compound item's primary subfield announces more subfields than it has.
    BadCompound { item: &'static str, at: usize },
    /// A repetitive or explicit item with an impossible count or length.
    BadCount { item: &'static str, at: usize },
    /// A mandatory item is missing from a record.
    Missing { item: &'static str },
    /// A value that cannot be encoded in its item (out of range).
    Range { item: &'static str },
}

impl fmt::Display for AsterixError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AsterixError::Truncated { at, needed } => {
                write!(f, "truncated at byte {at}: {needed} more needed")
            }
            AsterixError::BadLength { declared, actual } => {
                write!(f, "block LEN says {declared} octets, {actual} given")
            }
            AsterixError::Category { cat } => write!(f, "category {cat:03} is not decoded here"),
            AsterixError::UndefinedFrn { frn, at } => write!(
                f,
                "FSPEC sets FRN {frn}, which the UAP does not define (byte {at})"
            ),
            AsterixError::FspecTooLong { at } => write!(f, "FSPEC does not end (byte {at})"),
            AsterixError::BadCompound { item, at } => write!(
                f,
                "item {item}: compound announces an undefined subfield (byte {at})"
            ),
            AsterixError::BadCount { item, at } => {
                write!(f, "item {item}: impossible count or length (byte {at})")
            }
            AsterixError::Missing { item } => write!(f, "mandatory item {item} missing"),
            AsterixError::Range { item } => write!(f, "item {item}: value out of range"),
        }
    }
}

impl std::error::Error for AsterixError {}

fn need(data: &[u8], at: usize, n: usize) -> Result<(), AsterixError> {
    if data.len() < at + n {
        Err(AsterixError::Truncated {
            at,
            needed: at + n - data.len(),
        })
    } else {
        Ok(())
    }
}

/// The length of an item of format `fmt` starting at `data[at]`. The fixed and variable
/// formats (nearly every item of every UAP) are measured inline; the rest is a call
/// ([`item_len_nested`]: a compound item measures its subfields by this function).
#[inline]
pub fn item_len(
    name: &'static str,
    fmt: Fmt,
    data: &[u8],
    at: usize,
) -> Result<usize, AsterixError> {
    match fmt {
        Fmt::Fixed(n) => need(data, at, n).map(|_| n),
        Fmt::Variable(g) => {
            let mut len = 0;
            loop {
                need(data, at + len, g)?;
                len += g;
                if data[at + len - 1] & 1 == 0 {
                    return Ok(len);
                }
            }
        }
        other => item_len_nested(name, other, data, at),
    }
}

#[inline(never)]
fn item_len_nested(
    name: &'static str,
    fmt: Fmt,
    data: &[u8],
    at: usize,
) -> Result<usize, AsterixError> {
    match fmt {
        Fmt::Fixed(_) | Fmt::Variable(_) => item_len(name, fmt, data, at),
        Fmt::Repetitive(n) => {
            need(data, at, 1)?;
            let total = 1 + data[at] as usize * n;
            need(data, at, total).map(|_| total)
        }
        Fmt::Explicit => {
            need(data, at, 1)?;
            let total = data[at] as usize;
            if total == 0 {
                return Err(AsterixError::BadCount { item: name, at });
            }
            need(data, at, total).map(|_| total)
        }
        Fmt::Compound(subs) => {
            let primary = item_len(name, Fmt::Variable(1), data, at)?;
            let mut len = primary;
            for (i, octet) in data[at..at + primary].iter().enumerate() {
                for bit in 0..7 {
                    if octet & (0x80 >> bit) != 0 {
                        let k = i * 7 + bit;
                        let sub = *subs
                            .get(k)
                            .ok_or(AsterixError::BadCompound { item: name, at })?;
                        len += item_len(name, sub, data, at + len)?;
                    }
                }
            }
            Ok(len)
        }
        Fmt::Undefined => Err(AsterixError::BadCount { item: name, at }),
    }
}

/// A record split into its items: `(FRN, name, octets)` in FRN order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawRecord {
    pub items: Vec<(usize, &'static str, Vec<u8>)>,
}

impl RawRecord {
    pub fn get(&self, name: &str) -> Option<&[u8]> {
        self.items
            .iter()
            .find(|(_, n, _)| *n == name)
            .map(|(_, _, b)| b.as_slice())
    }
}

/// Walks one record at `data[at..]` by the UAP, handing each item present to `item` as
/// `(FRN, name, octets)` in FRN order, without copying; returns the record's length. Every
/// record of every category is split here (the typed decoders and [`split_record`] alike).
pub fn walk_record<'a>(
    uap: &[UapItem],
    data: &'a [u8],
    at: usize,
    mut item: impl FnMut(usize, &'static str, &'a [u8]),
) -> Result<usize, AsterixError> {
    // No UAP here needs more than 6 FSPEC octets (42 FRNs); one more is allowed, as the
    // length check below does, and anything longer is refused.
    let mut fspec = [0u8; 8];
    let mut octets = 0;
    let mut p = at;
    loop {
        need(data, p, 1)?;
        let o = data[p];
        p += 1;
        if octets == fspec.len() {
            return Err(AsterixError::FspecTooLong { at: p });
        }
        fspec[octets] = o;
        octets += 1;
        if o & 1 == 0 {
            break;
        }
        if octets * 7 > uap.len() + 7 {
            return Err(AsterixError::FspecTooLong { at: p });
        }
    }
    for (i, octet) in fspec[..octets].iter().enumerate() {
        for bit in 0..7 {
            if octet & (0x80 >> bit) == 0 {
                continue;
            }
            let frn = i * 7 + bit + 1;
            let it = uap.get(frn - 1).copied().unwrap_or(UapItem {
                name: "-",
                fmt: Fmt::Undefined,
            });
            if it.fmt == Fmt::Undefined {
                return Err(AsterixError::UndefinedFrn { frn, at: p });
            }
            let len = item_len(it.name, it.fmt, data, p)?;
            item(frn, it.name, &data[p..p + len]);
            p += len;
        }
    }
    Ok(p - at)
}

/// Splits one record at `data[at..]` by the UAP; returns it and its length.
pub fn split_record(
    uap: &[UapItem],
    data: &[u8],
    at: usize,
) -> Result<(RawRecord, usize), AsterixError> {
    let mut items = Vec::new();
    let len = walk_record(uap, data, at, |frn, name, b| {
        items.push((frn, name, b.to_vec()))
    })?;
    Ok((RawRecord { items }, len))
}

/// Joins items into a record: FSPEC, then the items in FRN order.
pub fn join_record(uap: &[UapItem], items: &[(&'static str, Vec<u8>)], out: &mut Vec<u8>) {
    let mut present: Vec<(usize, &Vec<u8>)> = items
        .iter()
        .filter_map(|(n, b)| uap.iter().position(|u| u.name == *n).map(|i| (i + 1, b)))
        .collect();
    present.sort_by_key(|(frn, _)| *frn);
    let last = present.last().map_or(1, |(frn, _)| *frn);
    let octets = last.div_ceil(7);
    let mut fspec = vec![0u8; octets];
    for (frn, _) in &present {
        fspec[(frn - 1) / 7] |= 0x80 >> ((frn - 1) % 7);
    }
    for o in fspec.iter_mut().take(octets - 1) {
        *o |= 1;
    }
    out.extend_from_slice(&fspec);
    for (_, b) in present {
        out.extend_from_slice(b);
    }
}

/// The records of one data block, each decoded or refused on its own.
#[derive(Clone, Debug, PartialEq)]
pub struct Block<R> {
    pub cat: u8,
    pub records: Vec<Result<R, AsterixError>>,
}

/// Splits a data block of category `cat` into raw records. A record that cannot be split
/// ends the block (its length is unknowable, so nothing after it can be found).
pub fn split_block(
    cat: u8,
    uap: &[UapItem],
    data: &[u8],
) -> Result<Vec<Result<RawRecord, AsterixError>>, AsterixError> {
    read_block(cat, data, |at, out| {
        let (r, len) = split_record(uap, data, at)?;
        out.push(Ok(r));
        Ok(len)
    })
}

/// Reads a data block of category `cat` record by record: `read(at, out)` pushes the
/// decoding of the record at `at` onto `out` (in place: a report is not moved once built)
/// and gives its length, or an error, pushing nothing, when the record cannot be split (its
/// length is unknowable, so the block ends there).
pub(crate) fn read_block<R>(
    cat: u8,
    data: &[u8],
    mut read: impl FnMut(usize, &mut Vec<Result<R, AsterixError>>) -> Result<usize, AsterixError>,
) -> Result<Vec<Result<R, AsterixError>>, AsterixError> {
    need(data, 0, 3)?;
    if data[0] != cat {
        return Err(AsterixError::Category { cat: data[0] });
    }
    let declared = u16::from_be_bytes([data[1], data[2]]) as usize;
    if declared != data.len() || declared < 3 {
        return Err(AsterixError::BadLength {
            declared,
            actual: data.len(),
        });
    }
    // Sized ahead for records of 16 octets (a plot with position, level, track number and
    // velocity is about 21): growing by doubling copied each ~250-byte report up to six
    // times, a fifth of the decode.
    let mut out = Vec::with_capacity((data.len() - 3) / 16 + 1);
    let mut p = 3;
    while p < data.len() {
        match read(p, &mut out) {
            Ok(len) => p += len,
            Err(e) => {
                out.push(Err(e));
                break;
            }
        }
    }
    Ok(out)
}

/// Decodes a block of category `cat` by splitting each record by `uap` and typing it with
/// `decode` (the categories without a walker of their own).
pub(crate) fn decode_split<R>(
    cat: u8,
    uap: &[UapItem],
    data: &[u8],
    decode: fn(&RawRecord) -> Result<R, AsterixError>,
) -> Result<Vec<Result<R, AsterixError>>, AsterixError> {
    Ok(split_block(cat, uap, data)?
        .into_iter()
        .map(|r| r.and_then(|r| decode(&r)))
        .collect())
}

/// A time in 1/128 s units as `octets` big-endian octets (ToD, rotation periods), refused
/// when it does not fit.
pub(crate) fn time_octets(
    t_s: f64,
    octets: usize,
    item: &'static str,
) -> Result<Vec<u8>, AsterixError> {
    let v = (t_s * 128.0).round();
    let max = ((1u64 << (8 * octets)) - 1) as f64;
    if !(0.0..=max).contains(&v) {
        return Err(AsterixError::Range { item });
    }
    Ok((v as u64).to_be_bytes()[8 - octets..].to_vec())
}

/// Wraps encoded records into a data block.
pub fn block(cat: u8, records: &[Vec<u8>]) -> Result<Vec<u8>, AsterixError> {
    let len = 3 + records.iter().map(Vec::len).sum::<usize>();
    let l = u16::try_from(len).map_err(|_| AsterixError::Range { item: "LEN" })?;
    let mut out = Vec::with_capacity(len);
    out.push(cat);
    out.extend_from_slice(&l.to_be_bytes());
    for r in records {
        out.extend_from_slice(r);
    }
    Ok(out)
}

/// Big-endian helpers over exact-length slices (lengths are guaranteed by the UAP split).
pub(crate) fn be(b: &[u8]) -> u32 {
    b.iter().fold(0u32, |a, x| (a << 8) | *x as u32)
}

pub(crate) fn signed(v: u32, bits: u32) -> i32 {
    let shift = 32 - bits;
    ((v << shift) as i32) >> shift
}

/// Which categories a datagram holds, by its first octet.
pub fn category(data: &[u8]) -> Option<u8> {
    data.first().copied()
}

/// Splits a datagram into its data blocks by their LEN fields: `(category, block)`. A block
/// whose LEN does not fit ends the split with an error.
pub fn blocks(data: &[u8]) -> Vec<Result<(u8, &[u8]), AsterixError>> {
    let mut out = Vec::new();
    let mut p = 0;
    while p < data.len() {
        if data.len() < p + 3 {
            out.push(Err(AsterixError::Truncated {
                at: p,
                needed: p + 3 - data.len(),
            }));
            break;
        }
        let len = u16::from_be_bytes([data[p + 1], data[p + 2]]) as usize;
        if len < 3 || p + len > data.len() {
            out.push(Err(AsterixError::BadLength {
                declared: len,
                actual: data.len() - p,
            }));
            break;
        }
        out.push(Ok((data[p], &data[p..p + len])));
        p += len;
    }
    out
}
