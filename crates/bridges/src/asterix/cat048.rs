//! Category 048, monoradar target reports (edition 1.21): the items a coastal radar uses
//! typed, the rest of the UAP skipped by format.

use super::{be, item, join_record, read_block, signed, walk_record, AsterixError, Fmt, UapItem};
use serde::Serialize;

pub const CAT: u8 = 48;

const F1: Fmt = Fmt::Fixed(1);

/// The UAP, FRN 1 to 28.
pub const UAP: &[UapItem] = &[
    item("010", Fmt::Fixed(2)),
    item("140", Fmt::Fixed(3)),
    item("020", Fmt::Variable(1)),
    item("040", Fmt::Fixed(4)),
    item("070", Fmt::Fixed(2)),
    item("090", Fmt::Fixed(2)),
    item("130", Fmt::Compound(&[F1, F1, F1, F1, F1, F1, F1])),
    item("220", Fmt::Fixed(3)),
    item("240", Fmt::Fixed(6)),
    item("250", Fmt::Repetitive(8)),
    item("161", Fmt::Fixed(2)),
    item("042", Fmt::Fixed(4)),
    item("200", Fmt::Fixed(4)),
    item("170", Fmt::Variable(1)),
    item("210", Fmt::Fixed(4)),
    item("030", Fmt::Variable(1)),
    item("080", Fmt::Fixed(2)),
    item("100", Fmt::Fixed(4)),
    item("110", Fmt::Fixed(2)),
    item("120", Fmt::Compound(&[Fmt::Fixed(2), Fmt::Repetitive(6)])),
    item("230", Fmt::Fixed(2)),
    item("260", Fmt::Fixed(7)),
    item("055", Fmt::Fixed(1)),
    item("050", Fmt::Fixed(2)),
    item("065", Fmt::Fixed(1)),
    item("060", Fmt::Fixed(2)),
    item("SP", Fmt::Explicit),
    item("RE", Fmt::Explicit),
];

/// I048/130, the plot's characteristics (the subfields a consultant uses).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Plot {
    /// SSR plot runlength, degrees (LSB 360/2^13).
    pub srl_deg: Option<f64>,
    /// Number of received SSR replies.
    pub srr: Option<u8>,
    /// Amplitude of received replies, dBm.
    pub sam_dbm: Option<i8>,
}

/// I048/170, track status.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct TrackStatus {
    /// Tentative (not yet confirmed) track.
    pub tentative: bool,
    /// 0 combined, 1 PSR, 2 SSR/Mode S, 3 invalid.
    pub rad: u8,
    pub doubtful: bool,
    pub manoeuvring: bool,
    /// Climbing/descending mode: 0 maintaining, 1 climbing, 2 descending, 3 unknown.
    pub cdm: u8,
}

/// The validity bits of a code item (I048/070's V, G, L; I048/090's V, G): a garbled or
/// unvalidated code is still reported, and must not be used as if it were sound.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Validity {
    /// V: the code has not been validated.
    pub not_validated: bool,
    /// G: the code is garbled.
    pub garbled: bool,
    /// L (I048/070 only): the code was not extracted in this scan but derived from the last.
    pub from_last_scan: bool,
}

impl Validity {
    /// Sound: validated, not garbled, extracted in this scan.
    pub fn sound(self) -> bool {
        !(self.not_validated || self.garbled || self.from_last_scan)
    }
    fn bits(self) -> u16 {
        (self.not_validated as u16) << 15
            | (self.garbled as u16) << 14
            | (self.from_last_scan as u16) << 13
    }
    fn of(v: u32) -> Validity {
        Validity {
            not_validated: v & 0x8000 != 0,
            garbled: v & 0x4000 != 0,
            from_last_scan: v & 0x2000 != 0,
        }
    }
}

/// One monoradar target report.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct TargetReport {
    /// I048/010.
    pub sac: u8,
    pub sic: u8,
    /// I048/140, time of day, seconds since midnight UTC (LSB 1/128 s).
    pub tod_s: f64,
    /// I048/020: detection type (0 none, 1 PSR, 2 SSR, 3 SSR+PSR, 4–7 Mode S …), simulated,
    /// RDP chain 2, special position, field monitor.
    pub typ: u8,
    pub sim: bool,
    pub rdp: bool,
    pub spi: bool,
    pub rab: bool,
    /// I048/040, measured position in polar coordinates: range (LSB 1/256 NM), azimuth
    /// (LSB 360/2^16 degrees).
    pub polar: Option<(f64, f64)>,
    /// I048/070, Mode-3/A code (12 bits; print with `{:04o}`).
    pub mode3a: Option<u16>,
    /// I048/070's validity bits.
    pub mode3a_validity: Validity,
    /// I048/090, flight level (LSB 1/4 FL).
    pub flight_level: Option<f64>,
    /// I048/090's validity bits (V and G; I048/090 has no L).
    pub flight_level_validity: Validity,
    /// I048/130.
    pub plot: Option<Plot>,
    /// I048/220, 24-bit ICAO aircraft address.
    pub aircraft_address: Option<u32>,
    /// I048/240, aircraft identification (8 characters).
    pub callsign: Option<Callsign>,
    /// I048/161, track number (12 bits).
    pub track_number: Option<u16>,
    /// I048/042, calculated position in Cartesian coordinates (LSB 1/128 NM).
    pub xy_nm: Option<(f64, f64)>,
    /// I048/200, calculated ground speed (knots; LSB 2^-14 NM/s) and heading (LSB 360/2^16).
    pub velocity: Option<(f64, f64)>,
    /// I048/170.
    pub track_status: Option<TrackStatus>,
    /// Items present that this codec does not interpret (skipped by their format).
    pub skipped: Skipped,
}

/// I048/240's eight characters (the IA-5 subset it carries: A–Z, 0–9, space), held inline
/// so that a Mode S report costs no allocation.
#[derive(Clone, Copy, Default, PartialEq, Eq)]
pub struct Callsign([u8; 8]);

impl Callsign {
    pub fn as_str(&self) -> &str {
        // Only ASCII is ever stored (see `From<&str>` and the decoder).
        std::str::from_utf8(&self.0).unwrap_or_default()
    }
}

/// The first eight characters, padded with spaces; a character I048/240 cannot carry
/// becomes a space, as the encoder sends it.
impl From<&str> for Callsign {
    fn from(s: &str) -> Callsign {
        let mut b = [b' '; 8];
        for (slot, c) in b.iter_mut().zip(s.chars()) {
            if c.is_ascii_uppercase() || c.is_ascii_digit() {
                *slot = c as u8;
            }
        }
        Callsign(b)
    }
}

impl std::fmt::Debug for Callsign {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

impl std::fmt::Display for Callsign {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Serialize for Callsign {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// The items of a record this codec skipped, by FRN (a bit each: the UAP has 28), so that a
/// record with an item we do not type costs no allocation either.
#[derive(Clone, Copy, Default, PartialEq, Eq)]
pub struct Skipped(u32);

impl Skipped {
    fn add(&mut self, frn: usize) {
        if (1..=32).contains(&frn) {
            self.0 |= 1 << (frn - 1);
        }
    }

    /// The skipped items' names, in FRN order.
    pub fn names(&self) -> Vec<&'static str> {
        UAP.iter()
            .enumerate()
            .filter(|(i, _)| self.0 & (1 << i) != 0)
            .map(|(_, it)| it.name)
            .collect()
    }

    pub fn is_empty(&self) -> bool {
        self.0 == 0
    }
}

impl std::fmt::Debug for Skipped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.names()).finish()
    }
}

impl Serialize for Skipped {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.names())
    }
}

const ANGLE: f64 = 360.0 / 65536.0;
const GS_KT: f64 = 3600.0 / 16384.0;

fn icao6(c: u8) -> char {
    match c {
        1..=26 => (b'A' + c - 1) as char,
        48..=57 => c as char,
        _ => ' ',
    }
}

fn to_icao6(c: char) -> u8 {
    match c {
        'A'..='Z' => c as u8 - b'A' + 1,
        '0'..='9' => c as u8,
        _ => 32,
    }
}

/// One item of a record into the report, by its FRN (the UAP's order).
fn field(t: &mut TargetReport, frn: usize, b: &[u8]) {
    match frn {
        1 => {
            t.sac = b[0];
            t.sic = b[1];
        }
        2 => t.tod_s = be(b) as f64 / 128.0,
        3 => {
            t.typ = b[0] >> 5;
            t.sim = b[0] & 0x10 != 0;
            t.rdp = b[0] & 0x08 != 0;
            t.spi = b[0] & 0x04 != 0;
            t.rab = b[0] & 0x02 != 0;
        }
        4 => t.polar = Some((be(&b[0..2]) as f64 / 256.0, be(&b[2..4]) as f64 * ANGLE)),
        5 => {
            t.mode3a = Some((be(b) & 0x0fff) as u16);
            t.mode3a_validity = Validity::of(be(b));
        }
        6 => {
            t.flight_level = Some(signed(be(b) & 0x3fff, 14) as f64 / 4.0);
            t.flight_level_validity = Validity {
                from_last_scan: false,
                ..Validity::of(be(b))
            };
        }
        7 => {
            // The walk has checked the primary subfield and every subfield it announces.
            let mut p = b.iter().position(|o| o & 1 == 0).map_or(b.len(), |i| i + 1);
            let mut plot = Plot::default();
            for k in 0..7 {
                if b[0] & (0x80 >> k) != 0 {
                    let v = b[p];
                    match k {
                        0 => plot.srl_deg = Some(v as f64 * 360.0 / 8192.0),
                        1 => plot.srr = Some(v),
                        2 => plot.sam_dbm = Some(v as i8),
                        _ => {}
                    }
                    p += 1;
                }
            }
            t.plot = Some(plot);
        }
        8 => t.aircraft_address = Some(be(b)),
        9 => {
            let bits = b.iter().fold(0u64, |a, x| (a << 8) | *x as u64);
            let mut cs = [b' '; 8];
            for (i, c) in cs.iter_mut().enumerate() {
                *c = icao6(((bits >> (42 - 6 * i)) & 0x3f) as u8) as u8;
            }
            t.callsign = Some(Callsign(cs));
        }
        11 => t.track_number = Some((be(b) & 0x0fff) as u16),
        12 => {
            t.xy_nm = Some((
                signed(be(&b[0..2]), 16) as f64 / 128.0,
                signed(be(&b[2..4]), 16) as f64 / 128.0,
            ))
        }
        13 => t.velocity = Some((be(&b[0..2]) as f64 * GS_KT, be(&b[2..4]) as f64 * ANGLE)),
        14 => {
            t.track_status = Some(TrackStatus {
                tentative: b[0] & 0x80 != 0,
                rad: (b[0] >> 5) & 3,
                doubtful: b[0] & 0x10 != 0,
                manoeuvring: b[0] & 0x08 != 0,
                cdm: (b[0] >> 1) & 3,
            })
        }
        _ => t.skipped.add(frn),
    }
}

/// Decodes a CAT048 data block. Each record is read straight from the block's octets into
/// its report: nothing is copied or allocated per record.
pub fn decode_block(data: &[u8]) -> Result<Vec<Result<TargetReport, AsterixError>>, AsterixError> {
    read_block(CAT, data, |at, out| {
        // Built where it stays: a report is ~250 bytes, and moving it into the vector cost
        // a fifth of the decode (107 → 87 ns a record).
        out.push(Ok(TargetReport::default()));
        let Some(Ok(t)) = out.last_mut() else {
            // Not reachable (pushed just above); ending the block is the safe answer.
            return Err(AsterixError::Truncated { at, needed: 0 });
        };
        // Which of the mandatory I048/010, 140 and 020 were there.
        let mut present = [false; 3];
        let walked = walk_record(UAP, data, at, |frn, _, b| {
            if frn <= 3 {
                present[frn - 1] = true;
            }
            field(t, frn, b);
        });
        let len = match walked {
            Ok(len) => len,
            Err(e) => {
                out.pop();
                return Err(e);
            }
        };
        if let Some((item, _)) = ["010", "140", "020"]
            .into_iter()
            .zip(present)
            .find(|(_, here)| !here)
        {
            if let Some(last) = out.last_mut() {
                *last = Err(AsterixError::Missing { item });
            }
        }
        Ok(len)
    })
}

fn q(v: f64, lsb: f64, min: f64, max: f64, item: &'static str) -> Result<i64, AsterixError> {
    let x = (v / lsb).round();
    if !x.is_finite() || x < min || x > max {
        return Err(AsterixError::Range { item });
    }
    Ok(x as i64)
}

/// Encodes one report as a record (FSPEC and items).
pub fn encode(t: &TargetReport) -> Result<Vec<u8>, AsterixError> {
    let mut items: Vec<(&'static str, Vec<u8>)> = vec![("010", vec![t.sac, t.sic])];
    let tod = q(t.tod_s, 1.0 / 128.0, 0.0, 16_777_215.0, "140")? as u32;
    items.push(("140", tod.to_be_bytes()[1..].to_vec()));
    let i020 = (t.typ & 7) << 5
        | (t.sim as u8) << 4
        | (t.rdp as u8) << 3
        | (t.spi as u8) << 2
        | (t.rab as u8) << 1;
    items.push(("020", vec![i020]));
    if let Some((rho, theta)) = t.polar {
        let r = q(rho, 1.0 / 256.0, 0.0, 65535.0, "040")? as u16;
        let a = (q(theta.rem_euclid(360.0), ANGLE, 0.0, 65536.0, "040")? % 65536) as u16;
        items.push(("040", [r.to_be_bytes(), a.to_be_bytes()].concat()));
    }
    if let Some(c) = t.mode3a {
        items.push((
            "070",
            ((c & 0x0fff) | t.mode3a_validity.bits())
                .to_be_bytes()
                .to_vec(),
        ));
    }
    if let Some(fl) = t.flight_level {
        let v = q(fl, 0.25, -8192.0, 8191.0, "090")? as i32 as u32 & 0x3fff;
        let flags = Validity {
            from_last_scan: false,
            ..t.flight_level_validity
        };
        items.push(("090", (v as u16 | flags.bits()).to_be_bytes().to_vec()));
    }
    if let Some(p) = &t.plot {
        let mut primary = 0u8;
        let mut subs = Vec::new();
        if let Some(s) = p.srl_deg {
            primary |= 0x80;
            subs.push(q(s, 360.0 / 8192.0, 0.0, 255.0, "130")? as u8);
        }
        if let Some(s) = p.srr {
            primary |= 0x40;
            subs.push(s);
        }
        if let Some(s) = p.sam_dbm {
            primary |= 0x20;
            subs.push(s as u8);
        }
        items.push(("130", [vec![primary], subs].concat()));
    }
    if let Some(a) = t.aircraft_address {
        if a > 0x00ff_ffff {
            return Err(AsterixError::Range { item: "220" });
        }
        items.push(("220", a.to_be_bytes()[1..].to_vec()));
    }
    if let Some(cs) = &t.callsign {
        let bits =
            cs.0.iter()
                .fold(0u64, |a, c| (a << 6) | to_icao6(*c as char) as u64);
        items.push(("240", bits.to_be_bytes()[2..].to_vec()));
    }
    if let Some(n) = t.track_number {
        items.push(("161", (n & 0x0fff).to_be_bytes().to_vec()));
    }
    if let Some((x, y)) = t.xy_nm {
        let x = q(x, 1.0 / 128.0, -32768.0, 32767.0, "042")? as i16;
        let y = q(y, 1.0 / 128.0, -32768.0, 32767.0, "042")? as i16;
        items.push(("042", [x.to_be_bytes(), y.to_be_bytes()].concat()));
    }
    if let Some((gs, hdg)) = t.velocity {
        let g = q(gs, GS_KT, 0.0, 65535.0, "200")? as u16;
        let h = (q(hdg.rem_euclid(360.0), ANGLE, 0.0, 65536.0, "200")? % 65536) as u16;
        items.push(("200", [g.to_be_bytes(), h.to_be_bytes()].concat()));
    }
    if let Some(s) = t.track_status {
        let o = (s.tentative as u8) << 7
            | (s.rad & 3) << 5
            | (s.doubtful as u8) << 4
            | (s.manoeuvring as u8) << 3
            | (s.cdm & 3) << 1;
        items.push(("170", vec![o]));
    }
    let mut out = Vec::new();
    join_record(UAP, &items, &mut out);
    Ok(out)
}

/// The confidence [`observation`] gives a report.
pub fn confidence(r: &TargetReport) -> f64 {
    let base = if r.track_status.is_some_and(|s| s.tentative) {
        0.6
    } else {
        0.8
    };
    let fl = if r.flight_level.is_some() && !r.flight_level_validity.sound() {
        0.5
    } else {
        1.0
    };
    let code = if r.mode3a.is_some() && !r.mode3a_validity.sound() {
        0.75
    } else {
        1.0
    };
    base * fl * code
}

/// The observation token of a target report, for a radar at `site` (local frame, metres):
/// a `RadarTrack` on `sensor/radar` as the coastal net's `radar_obs` place expects it.
/// Altitude comes from the flight level (standard atmosphere, FL × 100 ft); `t` is the
/// report's time of day relative to `epoch_s`, so sensor time and ingest time stay apart.
///
/// Confidence: 0.8 for a confirmed track, 0.6 for a tentative one; halved when the radar
/// marks the flight level garbled or not validated (the height, and so the plot's position,
/// is one nobody vouches for), and × 0.75 when the Mode-3/A code is (the identity behind the
/// plot is in doubt). The report is still used: dropping it would hide an object.
pub fn observation(
    r: &TargetReport,
    site: tbcspn::Position,
    epoch_s: f64,
    head: &std::sync::Arc<tbcspn::TokenHead>,
) -> Option<tbcspn::TokenDraft> {
    use std::sync::Arc;
    use tbcspn::{Payload, Position, Span, Time, Value};
    let (rho_nm, theta) = r.polar?;
    let range_m = rho_nm * 1852.0;
    let altitude_m = r.flight_level.map_or(0.0, |fl| fl * 100.0 * 0.3048);
    let (gs_kt, _) = r.velocity.unwrap_or((0.0, 0.0));
    let a = theta.to_radians();
    let pos = Position {
        e_m: site.e_m + range_m * a.sin(),
        n_m: site.n_m + range_m * a.cos(),
        u_m: altitude_m,
    };
    let track = r.track_number.map_or_else(
        || format!("plot-{}-{}", r.sac, r.sic),
        |n| format!("trk-{n}"),
    );
    let fields: Vec<(Arc<str>, Value)> = vec![
        (Arc::from("track_id"), Value::str(&track)),
        (Arc::from("altitude_m"), Value::Float(altitude_m)),
        (
            Arc::from("speed_mps"),
            Value::Float(gs_kt * 1852.0 / 3600.0),
        ),
        (Arc::from("range_m"), Value::Float(range_m)),
        (Arc::from("azimuth_deg"), Value::Float(theta)),
        (Arc::from("pos"), Value::Pos(pos)),
    ];
    Some(tbcspn::TokenDraft {
        head: head.clone(),
        confidence: confidence(r),
        t: Time::from_secs_f64(r.tod_s - epoch_s)?,
        ttl: Span::from_secs_f64(30.0)?,
        payload: Payload::new(fields),
    })
}
