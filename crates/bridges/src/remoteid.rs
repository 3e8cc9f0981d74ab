//! Remote ID broadcast messages (ASTM F3411-22a / ASD-STAN prEN 4709-002, the Open Drone ID
//! message set): Basic ID, Location/Vector, Authentication (carried, not interpreted), Self
//! ID, System, Operator ID and message packs, as a passive receiver's frames deliver them.
//!
//! Each message is 25 octets: a header (message type in the high nibble, protocol version in
//! the low) and 24 octets of payload, multi-octet fields little-endian. A pack (type 0xF)
//! carries a message size (25), a count (at most 9) and that many messages.

use crate::geo::LocalFrame;
use agents::obs::{Band, RfReport, RfSignal};
use serde::Serialize;
use std::fmt;

pub const MESSAGE_LEN: usize = 25;
pub const PROTOCOL_VERSION: u8 = 2;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Location {
    /// 0 undeclared, 1 ground, 2 airborne, 3 emergency, 4 remote ID failure.
    pub status: u8,
    /// Track direction over ground, degrees (0–359); `None`: unknown (sent as 361°).
    pub direction_deg: Option<u16>,
    /// Horizontal speed, m/s (0.25 m/s steps up to 63.75, then 0.75 m/s steps).
    pub speed_h_mps: Option<f64>,
    /// Vertical speed, m/s (0.5 m/s steps, up positive, ±62); `None`: unknown (sent as 63).
    pub speed_v_mps: Option<f64>,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Pressure and geodetic altitudes, height (m, 0.5 m steps, −1000 offset); `None`: unknown.
    pub alt_baro_m: Option<f64>,
    pub alt_geo_m: Option<f64>,
    pub height_m: Option<f64>,
    /// Height above take-off (false) or above ground (true).
    pub height_agl: bool,
    pub h_accuracy: u8,
    pub v_accuracy: u8,
    pub baro_accuracy: u8,
    pub speed_accuracy: u8,
    /// Tenths of seconds since the full hour; `None`: unknown.
    pub tenths_since_hour: Option<u16>,
    pub ts_accuracy: u8,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct System {
    pub operator_location_type: u8,
    pub classification_type: u8,
    pub operator_lat_deg: f64,
    pub operator_lon_deg: f64,
    pub area_count: u16,
    /// Area radius, m (10 m steps).
    pub area_radius_m: u16,
    pub area_ceiling_m: Option<f64>,
    pub area_floor_m: Option<f64>,
    pub category: u8,
    pub class: u8,
    pub operator_alt_geo_m: Option<f64>,
    /// Seconds since 2019-01-01T00:00:00Z.
    pub timestamp_s: u32,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "message")]
pub enum Message {
    BasicId {
        id_type: u8,
        ua_type: u8,
        uas_id: String,
    },
    Location(Location),
    /// Authentication pages are carried whole; checking them needs the issuer's keys.
    Authentication {
        page: [u8; 24],
    },
    SelfId {
        description_type: u8,
        text: String,
    },
    System(System),
    OperatorId {
        id_type: u8,
        operator_id: String,
    },
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RidError {
    /// Not a whole message (25 octets) or pack.
    Length { got: usize },
    /// A message type this version does not define.
    UnknownType { message_type: u8 },
    /// A pack with a message size other than 25, or more than 9 messages, or a count that
    /// does not fit the octets.
    BadPack { why: &'static str },
    /// A pack inside a pack.
    NestedPack,
    /// A value that cannot be encoded (out of range, an over-long text).
    Range { field: &'static str },
}

impl fmt::Display for RidError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RidError::Length { got } => write!(f, "{got} octets: not a 25-octet message or a pack"),
            RidError::UnknownType { message_type } => {
                write!(f, "message type {message_type:#x} is not defined")
            }
            RidError::BadPack { why } => write!(f, "bad message pack: {why}"),
            RidError::NestedPack => write!(f, "a message pack inside a pack"),
            RidError::Range { field } => write!(f, "{field}: value out of range"),
        }
    }
}

impl std::error::Error for RidError {}

fn text(b: &[u8]) -> String {
    b.iter()
        .take_while(|c| **c != 0)
        .map(|c| {
            if c.is_ascii_graphic() || *c == b' ' {
                *c as char
            } else {
                '?'
            }
        })
        .collect()
}

fn put_text(out: &mut [u8], s: &str, field: &'static str) -> Result<(), RidError> {
    let b = s.as_bytes();
    if b.len() > out.len() || !s.is_ascii() {
        return Err(RidError::Range { field });
    }
    out[..b.len()].copy_from_slice(b);
    Ok(())
}

fn le16(b: &[u8]) -> u16 {
    u16::from_le_bytes([b[0], b[1]])
}
fn le32(b: &[u8]) -> u32 {
    u32::from_le_bytes([b[0], b[1], b[2], b[3]])
}

/// The horizontal speed that means unknown (m/s), as the OpenDroneID reference has it.
const SPEED_H_UNKNOWN: f64 = 255.0;
/// The vertical speed that means unknown (m/s).
const SPEED_V_UNKNOWN: f64 = 63.0;

/// Altitudes: 0.5 m steps with a −1000 m offset; 0 means unknown.
fn alt(raw: u16) -> Option<f64> {
    (raw != 0).then_some(raw as f64 * 0.5 - 1000.0)
}
fn put_alt(v: Option<f64>, field: &'static str) -> Result<u16, RidError> {
    match v {
        None => Ok(0),
        Some(a) => {
            let r = ((a + 1000.0) / 0.5).round();
            if !(1.0..=65535.0).contains(&r) {
                return Err(RidError::Range { field });
            }
            Ok(r as u16)
        }
    }
}
fn coord(raw: u32) -> f64 {
    raw as i32 as f64 / 1e7
}
fn put_coord(v: f64, max: f64, field: &'static str) -> Result<[u8; 4], RidError> {
    if !(v.is_finite() && v.abs() <= max) {
        return Err(RidError::Range { field });
    }
    Ok(((v * 1e7).round() as i32).to_le_bytes())
}

fn decode_one(m: &[u8]) -> Result<Message, RidError> {
    let p = &m[1..];
    Ok(match m[0] >> 4 {
        0x0 => Message::BasicId {
            id_type: p[0] >> 4,
            ua_type: p[0] & 0x0f,
            uas_id: text(&p[1..21]),
        },
        0x1 => {
            let flags = p[0];
            let ew = flags & 0x02 != 0;
            let mult = flags & 0x01 != 0;
            // As the OpenDroneID reference decodes them: direction = raw + 180 × E/W, unknown
            // above 360 (it encodes unknown as 361: 181 with E/W set); horizontal speed
            // unknown only as 255 m/s (raw 255 with the multiplier: raw 255 without it is
            // 63.75 m/s); vertical speed unknown as 63 m/s (raw 126).
            let direction_deg = Some(p[1] as u16 + if ew { 180 } else { 0 })
                .filter(|d| *d <= 360)
                .map(|d| d % 360);
            let speed_h_mps = Some(if mult {
                p[2] as f64 * 0.75 + 255.0 * 0.25
            } else {
                p[2] as f64 * 0.25
            })
            .filter(|v| *v != SPEED_H_UNKNOWN);
            let speed_v_mps = Some(p[3] as i8 as f64 * 0.5).filter(|v| *v != SPEED_V_UNKNOWN);
            Message::Location(Location {
                status: flags >> 4,
                direction_deg,
                speed_h_mps,
                speed_v_mps,
                lat_deg: coord(le32(&p[4..8])),
                lon_deg: coord(le32(&p[8..12])),
                alt_baro_m: alt(le16(&p[12..14])),
                alt_geo_m: alt(le16(&p[14..16])),
                height_m: alt(le16(&p[16..18])),
                height_agl: flags & 0x04 != 0,
                v_accuracy: p[18] >> 4,
                h_accuracy: p[18] & 0x0f,
                baro_accuracy: p[19] >> 4,
                speed_accuracy: p[19] & 0x0f,
                tenths_since_hour: (le16(&p[20..22]) != 0xffff).then(|| le16(&p[20..22])),
                ts_accuracy: p[22] & 0x0f,
            })
        }
        0x2 => {
            let mut page = [0u8; 24];
            page.copy_from_slice(p);
            Message::Authentication { page }
        }
        0x3 => Message::SelfId {
            description_type: p[0],
            text: text(&p[1..24]),
        },
        0x4 => Message::System(System {
            operator_location_type: p[0] & 0x03,
            classification_type: (p[0] >> 2) & 0x07,
            operator_lat_deg: coord(le32(&p[1..5])),
            operator_lon_deg: coord(le32(&p[5..9])),
            area_count: le16(&p[9..11]),
            area_radius_m: p[11] as u16 * 10,
            area_ceiling_m: alt(le16(&p[12..14])),
            area_floor_m: alt(le16(&p[14..16])),
            category: p[16] >> 4,
            class: p[16] & 0x0f,
            operator_alt_geo_m: alt(le16(&p[17..19])),
            timestamp_s: le32(&p[19..23]),
        }),
        0x5 => Message::OperatorId {
            id_type: p[0],
            operator_id: text(&p[1..21]),
        },
        0xf => return Err(RidError::NestedPack),
        t => return Err(RidError::UnknownType { message_type: t }),
    })
}

/// Decodes a frame's payload: one message, or a pack of them.
pub fn decode(frame: &[u8]) -> Result<Vec<Message>, RidError> {
    if frame.len() < MESSAGE_LEN {
        return Err(RidError::Length { got: frame.len() });
    }
    if frame[0] >> 4 != 0xf {
        if frame.len() != MESSAGE_LEN {
            return Err(RidError::Length { got: frame.len() });
        }
        return decode_one(frame).map(|m| vec![m]);
    }
    let (size, count) = (frame[1] as usize, frame[2] as usize);
    if size != MESSAGE_LEN {
        return Err(RidError::BadPack {
            why: "message size is not 25",
        });
    }
    if count > 9 {
        return Err(RidError::BadPack {
            why: "more than 9 messages",
        });
    }
    if frame.len() < 3 + count * MESSAGE_LEN {
        return Err(RidError::BadPack {
            why: "count does not fit the octets",
        });
    }
    frame[3..3 + count * MESSAGE_LEN]
        .chunks(MESSAGE_LEN)
        .map(decode_one)
        .collect()
}

/// A Location/Vector message's 24 octets after its header, with the reference's "unknown"
/// encodings (direction 361° as 181 with E/W set, horizontal speed 255 m/s, vertical 63 m/s,
/// no timestamp 0xFFFF).
fn put_location(p: &mut [u8], l: &Location) -> Result<(), RidError> {
    let (dir, ew) = match l.direction_deg {
        // 361°, the reference's unknown: 181 with E/W set.
        None => (181u8, true),
        Some(d) if d >= 360 => {
            return Err(RidError::Range {
                field: "direction_deg",
            })
        }
        Some(d) if d >= 180 => ((d - 180) as u8, true),
        Some(d) => (d as u8, false),
    };
    let (spd, mult) = match l.speed_h_mps {
        // 255 m/s, the reference's unknown: raw 255 with the multiplier.
        None => (255u8, true),
        Some(s) if s < 0.0 => {
            return Err(RidError::Range {
                field: "speed_h_mps",
            })
        }
        Some(s) if (s / 0.25).round() <= 254.0 => ((s / 0.25).round() as u8, false),
        Some(s) => {
            let r = ((s - 63.75) / 0.75).round();
            if r > 254.0 {
                return Err(RidError::Range {
                    field: "speed_h_mps",
                });
            }
            (r as u8, true)
        }
    };
    let vs = match l.speed_v_mps {
        // 63 m/s, the reference's unknown, in 0.5 m/s steps.
        None => (SPEED_V_UNKNOWN / 0.5) as i8,
        Some(v) => {
            // The standard's range is ±62 m/s.
            let r = (v / 0.5).round();
            if !(-124.0..=124.0).contains(&r) {
                return Err(RidError::Range {
                    field: "speed_v_mps",
                });
            }
            r as i8
        }
    };
    p[0] = (l.status & 0x0f) << 4 | (l.height_agl as u8) << 2 | (ew as u8) << 1 | mult as u8;
    p[1] = dir;
    p[2] = spd;
    p[3] = vs as u8;
    p[4..8].copy_from_slice(&put_coord(l.lat_deg, 90.0, "lat_deg")?);
    p[8..12].copy_from_slice(&put_coord(l.lon_deg, 180.0, "lon_deg")?);
    p[12..14].copy_from_slice(&put_alt(l.alt_baro_m, "alt_baro_m")?.to_le_bytes());
    p[14..16].copy_from_slice(&put_alt(l.alt_geo_m, "alt_geo_m")?.to_le_bytes());
    p[16..18].copy_from_slice(&put_alt(l.height_m, "height_m")?.to_le_bytes());
    p[18] = (l.v_accuracy & 0x0f) << 4 | (l.h_accuracy & 0x0f);
    p[19] = (l.baro_accuracy & 0x0f) << 4 | (l.speed_accuracy & 0x0f);
    let ts = match l.tenths_since_hour {
        None => 0xffff,
        Some(x) if x > 36000 => {
            return Err(RidError::Range {
                field: "tenths_since_hour",
            })
        }
        Some(x) => x,
    };
    p[20..22].copy_from_slice(&ts.to_le_bytes());
    p[22] = l.ts_accuracy & 0x0f;
    Ok(())
}

/// Encodes one message (25 octets).
pub fn encode(m: &Message) -> Result<[u8; MESSAGE_LEN], RidError> {
    let mut o = [0u8; MESSAGE_LEN];
    let (t, p) = o.split_at_mut(1);
    let kind = match m {
        Message::BasicId {
            id_type,
            ua_type,
            uas_id,
        } => {
            p[0] = (id_type & 0x0f) << 4 | (ua_type & 0x0f);
            put_text(&mut p[1..21], uas_id, "uas_id")?;
            0x0
        }
        Message::Location(l) => {
            put_location(p, l)?;
            0x1
        }
        Message::Authentication { page } => {
            p.copy_from_slice(page);
            0x2
        }
        Message::SelfId {
            description_type,
            text,
        } => {
            p[0] = *description_type;
            put_text(&mut p[1..24], text, "text")?;
            0x3
        }
        Message::System(s) => {
            p[0] = (s.classification_type & 0x07) << 2 | (s.operator_location_type & 0x03);
            p[1..5].copy_from_slice(&put_coord(s.operator_lat_deg, 90.0, "operator_lat_deg")?);
            p[5..9].copy_from_slice(&put_coord(s.operator_lon_deg, 180.0, "operator_lon_deg")?);
            p[9..11].copy_from_slice(&s.area_count.to_le_bytes());
            if s.area_radius_m % 10 != 0 || s.area_radius_m > 2550 {
                return Err(RidError::Range {
                    field: "area_radius_m",
                });
            }
            p[11] = (s.area_radius_m / 10) as u8;
            p[12..14].copy_from_slice(&put_alt(s.area_ceiling_m, "area_ceiling_m")?.to_le_bytes());
            p[14..16].copy_from_slice(&put_alt(s.area_floor_m, "area_floor_m")?.to_le_bytes());
            p[16] = (s.category & 0x0f) << 4 | (s.class & 0x0f);
            p[17..19].copy_from_slice(
                &put_alt(s.operator_alt_geo_m, "operator_alt_geo_m")?.to_le_bytes(),
            );
            p[19..23].copy_from_slice(&s.timestamp_s.to_le_bytes());
            0x4
        }
        Message::OperatorId {
            id_type,
            operator_id,
        } => {
            p[0] = *id_type;
            put_text(&mut p[1..21], operator_id, "operator_id")?;
            0x5
        }
    };
    t[0] = kind << 4 | PROTOCOL_VERSION;
    Ok(o)
}

/// Encodes a message pack.
pub fn encode_pack(ms: &[Message]) -> Result<Vec<u8>, RidError> {
    if ms.len() > 9 {
        return Err(RidError::BadPack {
            why: "more than 9 messages",
        });
    }
    let mut out = vec![0xf0 | PROTOCOL_VERSION, MESSAGE_LEN as u8, ms.len() as u8];
    for m in ms {
        out.extend_from_slice(&encode(m)?);
    }
    Ok(out)
}

/// What a passive receiver says about one Remote ID frame: where it heard it from.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Reception {
    pub receiver: String,
    pub site: tbcspn::Position,
    pub bearing_deg: f64,
    pub snr_db: f64,
}

/// The RF observation of a frame whose messages include a Basic ID and a Location: the
/// emitter's claims (its id, position in the local frame, speed) and the receiver's own
/// bearing to it, which the RF consultant compares.
pub fn observation(msgs: &[Message], rx: &Reception, frame: &LocalFrame) -> Option<RfReport> {
    let id = msgs.iter().find_map(|m| match m {
        Message::BasicId { uas_id, .. } => Some(uas_id.clone()),
        _ => None,
    })?;
    let loc = msgs.iter().find_map(|m| match m {
        Message::Location(l) => Some(l),
        _ => None,
    })?;
    let alt = loc.alt_geo_m.or(loc.height_m).unwrap_or(0.0);
    Some(RfReport {
        sensor: rx.receiver.clone(),
        site: rx.site,
        band: Band::G2_4,
        bearing_deg: rx.bearing_deg,
        snr_db: rx.snr_db,
        signal: RfSignal::RemoteId {
            uas_id: id,
            claimed: frame.to_local(loc.lat_deg, loc.lon_deg, alt),
            claimed_speed_mps: loc.speed_h_mps.unwrap_or(0.0),
        },
    })
}
