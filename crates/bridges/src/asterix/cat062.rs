//! Category 062, system track data (edition 1.18): the items a coastal tracker uses typed,
//! the rest of the UAP skipped by format.

use super::{
    be, decode_split, item, item_len, join_record, signed, AsterixError, Fmt, RawRecord, UapItem,
};
use serde::Serialize;

pub const CAT: u8 = 62;

const F1: Fmt = Fmt::Fixed(1);
const F2: Fmt = Fmt::Fixed(2);

/// The subfields of I062/290, system track update ages, in order.
pub const AGES: [&str; 10] = [
    "TRK", "PSR", "SSR", "MDS", "ADS", "ES", "VDL", "UAT", "LOP", "MLT",
];

/// The UAP, FRN 1 to 35.
pub const UAP: &[UapItem] = &[
    item("010", F2),
    item("-", Fmt::Undefined),
    item("015", F1),
    item("070", Fmt::Fixed(3)),
    item("105", Fmt::Fixed(8)),
    item("100", Fmt::Fixed(6)),
    item("185", Fmt::Fixed(4)),
    item("210", F2),
    item("060", F2),
    item("245", Fmt::Fixed(7)),
    item(
        "380",
        Fmt::Compound(&[
            Fmt::Fixed(3),
            Fmt::Fixed(6),
            F2,
            F2,
            F2,
            F2,
            F2,
            Fmt::Variable(1),
            Fmt::Repetitive(15),
            F2,
            F2,
            Fmt::Fixed(7),
            F2,
            F2,
            F2,
            F2,
            F2,
            F2,
            F1,
            Fmt::Fixed(8),
            F1,
            Fmt::Fixed(6),
            F2,
            F1,
            Fmt::Repetitive(8),
            F2,
            F2,
            F2,
        ]),
    ),
    item("040", F2),
    item("080", Fmt::Variable(1)),
    item(
        "290",
        Fmt::Compound(&[F1, F1, F1, F1, F2, F1, F1, F1, F1, F1]),
    ),
    item("200", F1),
    item("295", Fmt::Compound(&[F1; 31])),
    item("136", F2),
    item("130", F2),
    item("135", F2),
    item("220", F2),
    item(
        "390",
        Fmt::Compound(&[
            F2,
            Fmt::Fixed(7),
            Fmt::Fixed(4),
            F1,
            Fmt::Fixed(4),
            F1,
            Fmt::Fixed(4),
            Fmt::Fixed(4),
            Fmt::Fixed(3),
            F2,
            F2,
            Fmt::Repetitive(4),
            Fmt::Fixed(6),
            F1,
            Fmt::Fixed(7),
            Fmt::Fixed(7),
            F2,
            Fmt::Fixed(7),
        ]),
    ),
    item("270", Fmt::Variable(1)),
    item("300", F1),
    item(
        "110",
        Fmt::Compound(&[F1, Fmt::Fixed(4), Fmt::Fixed(6), F2, F2, F1, F1]),
    ),
    item("120", F2),
    item("510", Fmt::Variable(3)),
    item(
        "500",
        Fmt::Compound(&[Fmt::Fixed(4), F2, Fmt::Fixed(4), F1, F1, F2, F2, F1]),
    ),
    item("340", Fmt::Compound(&[F2, Fmt::Fixed(4), F2, F2, F2, F1])),
    item("-", Fmt::Undefined),
    item("-", Fmt::Undefined),
    item("-", Fmt::Undefined),
    item("-", Fmt::Undefined),
    item("-", Fmt::Undefined),
    item("RE", Fmt::Explicit),
    item("SP", Fmt::Explicit),
];

/// I062/080, track status (first octet).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct TrackStatus {
    /// Monosensor track.
    pub mon: bool,
    pub spi: bool,
    /// Most reliable height: barometric (false) or geometric (true).
    pub mrh: bool,
    /// Source of calculated track altitude (0–7).
    pub src: u8,
    /// Tentative track.
    pub tentative: bool,
}

/// I062/340, measured information of the last update (the subfields used here).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Measured {
    /// SID: the sensor (SAC, SIC).
    pub sensor: Option<(u8, u8)>,
    /// POS: range (NM, LSB 1/256) and azimuth (degrees, LSB 360/2^16).
    pub polar: Option<(f64, f64)>,
    /// HEI: 3D height (ft, LSB 25).
    pub height_ft: Option<f64>,
    /// TYP: report type octet.
    pub typ: Option<u8>,
}

/// One system track.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SystemTrack {
    /// I062/010.
    pub sac: u8,
    pub sic: u8,
    /// I062/015, service identification.
    pub service: Option<u8>,
    /// I062/070, time of track information (s, LSB 1/128).
    pub tod_s: f64,
    /// I062/105, WGS-84 latitude and longitude (degrees, LSB 180/2^25).
    pub wgs84: Option<(f64, f64)>,
    /// I062/100, Cartesian position (m, LSB 0.5).
    pub xy_m: Option<(f64, f64)>,
    /// I062/185, Cartesian velocity (m/s, LSB 0.25).
    pub velocity_mps: Option<(f64, f64)>,
    /// I062/136, measured flight level (LSB 1/4 FL).
    pub flight_level: Option<f64>,
    /// I062/040, track number.
    pub track_number: u16,
    /// I062/080.
    pub status: Option<TrackStatus>,
    /// I062/290, ages (s, LSB 1/4) by subfield name (`AGES`).
    pub ages_s: Vec<(&'static str, f64)>,
    /// I062/340.
    pub measured: Option<Measured>,
    pub skipped: Vec<&'static str>,
}

const ANGLE: f64 = 360.0 / 65536.0;
const LATLON: f64 = 180.0 / 33_554_432.0;

fn subfields<'a>(
    name: &'static str,
    subs: &[Fmt],
    b: &'a [u8],
) -> Result<Vec<(usize, &'a [u8])>, AsterixError> {
    let primary = item_len(name, Fmt::Variable(1), b, 0)?;
    let mut p = primary;
    let mut out = Vec::new();
    for (i, octet) in b[..primary].iter().enumerate() {
        for bit in 0..7 {
            if octet & (0x80 >> bit) != 0 {
                let k = i * 7 + bit;
                let f = *subs
                    .get(k)
                    .ok_or(AsterixError::BadCompound { item: name, at: p })?;
                let len = item_len(name, f, b, p)?;
                out.push((k, &b[p..p + len]));
                p += len;
            }
        }
    }
    Ok(out)
}

fn decode(r: &RawRecord) -> Result<SystemTrack, AsterixError> {
    let need = |n: &'static str| r.get(n).ok_or(AsterixError::Missing { item: n });
    let i010 = need("010")?;
    let mut t = SystemTrack {
        sac: i010[0],
        sic: i010[1],
        tod_s: be(need("070")?) as f64 / 128.0,
        track_number: be(need("040")?) as u16,
        ..SystemTrack::default()
    };
    for (_, name, b) in &r.items {
        match *name {
            "010" | "070" | "040" => {}
            "015" => t.service = Some(b[0]),
            "105" => {
                t.wgs84 = Some((
                    signed(be(&b[0..4]), 32) as f64 * LATLON,
                    signed(be(&b[4..8]), 32) as f64 * LATLON,
                ))
            }
            "100" => {
                t.xy_m = Some((
                    signed(be(&b[0..3]), 24) as f64 * 0.5,
                    signed(be(&b[3..6]), 24) as f64 * 0.5,
                ))
            }
            "185" => {
                t.velocity_mps = Some((
                    signed(be(&b[0..2]), 16) as f64 * 0.25,
                    signed(be(&b[2..4]), 16) as f64 * 0.25,
                ))
            }
            "136" => t.flight_level = Some(signed(be(b), 16) as f64 / 4.0),
            "080" => {
                t.status = Some(TrackStatus {
                    mon: b[0] & 0x80 != 0,
                    spi: b[0] & 0x40 != 0,
                    mrh: b[0] & 0x20 != 0,
                    src: (b[0] >> 2) & 7,
                    tentative: b[0] & 0x02 != 0,
                })
            }
            "290" => {
                let Fmt::Compound(subs) = UAP[13].fmt else {
                    continue;
                };
                for (k, v) in subfields("290", subs, b)? {
                    t.ages_s.push((AGES[k], be(v) as f64 / 4.0));
                }
            }
            "340" => {
                let Fmt::Compound(subs) = UAP[27].fmt else {
                    continue;
                };
                let mut m = Measured::default();
                for (k, v) in subfields("340", subs, b)? {
                    match k {
                        0 => m.sensor = Some((v[0], v[1])),
                        1 => {
                            m.polar =
                                Some((be(&v[0..2]) as f64 / 256.0, be(&v[2..4]) as f64 * ANGLE))
                        }
                        2 => m.height_ft = Some(signed(be(v), 16) as f64 * 25.0),
                        5 => m.typ = Some(v[0]),
                        _ => {}
                    }
                }
                t.measured = Some(m);
            }
            other => t.skipped.push(other),
        }
    }
    Ok(t)
}

/// Decodes a CAT062 data block.
pub fn decode_block(data: &[u8]) -> Result<Vec<Result<SystemTrack, AsterixError>>, AsterixError> {
    decode_split(CAT, UAP, data, decode)
}

fn q(v: f64, lsb: f64, bits: u32, signed: bool, item: &'static str) -> Result<i64, AsterixError> {
    let x = (v / lsb).round();
    let (lo, hi) = if signed {
        (
            -(1i64 << (bits - 1)) as f64,
            ((1i64 << (bits - 1)) - 1) as f64,
        )
    } else {
        (0.0, ((1i64 << bits) - 1) as f64)
    };
    if !x.is_finite() || x < lo || x > hi {
        return Err(AsterixError::Range { item });
    }
    Ok(x as i64)
}

fn bytes(v: i64, n: usize) -> Vec<u8> {
    v.to_be_bytes()[8 - n..].to_vec()
}

/// Encodes one track as a record.
pub fn encode(t: &SystemTrack) -> Result<Vec<u8>, AsterixError> {
    let mut items: Vec<(&'static str, Vec<u8>)> = vec![("010", vec![t.sac, t.sic])];
    if let Some(s) = t.service {
        items.push(("015", vec![s]));
    }
    items.push(("070", bytes(q(t.tod_s, 1.0 / 128.0, 24, false, "070")?, 3)));
    if let Some((lat, lon)) = t.wgs84 {
        items.push((
            "105",
            [
                bytes(q(lat, LATLON, 32, true, "105")?, 4),
                bytes(q(lon, LATLON, 32, true, "105")?, 4),
            ]
            .concat(),
        ));
    }
    if let Some((x, y)) = t.xy_m {
        items.push((
            "100",
            [
                bytes(q(x, 0.5, 24, true, "100")?, 3),
                bytes(q(y, 0.5, 24, true, "100")?, 3),
            ]
            .concat(),
        ));
    }
    if let Some((vx, vy)) = t.velocity_mps {
        items.push((
            "185",
            [
                bytes(q(vx, 0.25, 16, true, "185")?, 2),
                bytes(q(vy, 0.25, 16, true, "185")?, 2),
            ]
            .concat(),
        ));
    }
    if let Some(fl) = t.flight_level {
        items.push(("136", bytes(q(fl, 0.25, 16, true, "136")?, 2)));
    }
    items.push(("040", t.track_number.to_be_bytes().to_vec()));
    if let Some(s) = t.status {
        let o = (s.mon as u8) << 7
            | (s.spi as u8) << 6
            | (s.mrh as u8) << 5
            | (s.src & 7) << 2
            | (s.tentative as u8) << 1;
        items.push(("080", vec![o]));
    }
    if !t.ages_s.is_empty() {
        let mut present: [Option<Vec<u8>>; 10] = Default::default();
        for (name, age) in &t.ages_s {
            let k = AGES
                .iter()
                .position(|a| a == name)
                .ok_or(AsterixError::Range { item: "290" })?;
            let width = if k == 4 { 2 } else { 1 };
            present[k] = Some(bytes(q(*age, 0.25, 8 * width as u32, false, "290")?, width));
        }
        let (mut p0, mut p1) = (0u8, 0u8);
        let mut subs = Vec::new();
        for (k, v) in present.iter().enumerate() {
            if let Some(v) = v {
                if k < 7 {
                    p0 |= 0x80 >> k;
                } else {
                    p1 |= 0x80 >> (k - 7);
                }
                subs.extend_from_slice(v);
            }
        }
        let primary = if p1 != 0 { vec![p0 | 1, p1] } else { vec![p0] };
        items.push(("290", [primary, subs].concat()));
    }
    if let Some(m) = &t.measured {
        let mut p = 0u8;
        let mut subs = Vec::new();
        if let Some((sac, sic)) = m.sensor {
            p |= 0x80;
            subs.extend_from_slice(&[sac, sic]);
        }
        if let Some((rho, theta)) = m.polar {
            p |= 0x40;
            subs.extend(bytes(q(rho, 1.0 / 256.0, 16, false, "340")?, 2));
            subs.extend(bytes(
                q(theta.rem_euclid(360.0), ANGLE, 17, false, "340")? % 65536,
                2,
            ));
        }
        if let Some(h) = m.height_ft {
            p |= 0x20;
            subs.extend(bytes(q(h, 25.0, 16, true, "340")?, 2));
        }
        if let Some(typ) = m.typ {
            p |= 0x04;
            subs.push(typ);
        }
        items.push(("340", [vec![p], subs].concat()));
    }
    let mut out = Vec::new();
    join_record(UAP, &items, &mut out);
    Ok(out)
}
