//! Category 034, monoradar service messages (edition 1.27): the radar's north marker and
//! sector crossings, its antenna rotation period and its communications status, typed; the
//! rest of the UAP skipped by format. A radar interleaves these with its CAT048 plots; the
//! north markers are its heartbeat ([`super::feed::RadarWatch`] notices when they stop).

use super::{
    be, decode_split, item, item_len, join_record, time_octets, AsterixError, Fmt, RawRecord,
    UapItem,
};
use serde::Serialize;

pub const CAT: u8 = 34;

const F1: Fmt = Fmt::Fixed(1);
const SPARE: Fmt = Fmt::Undefined;

/// The UAP, FRN 1 to 14.
pub const UAP: &[UapItem] = &[
    item("010", Fmt::Fixed(2)),
    item("000", F1),
    item("030", Fmt::Fixed(3)),
    item("020", F1),
    item("041", Fmt::Fixed(2)),
    // COM, two spares, PSR, SSR, MDS (two octets), a spare.
    item(
        "050",
        Fmt::Compound(&[F1, SPARE, SPARE, F1, F1, Fmt::Fixed(2), SPARE]),
    ),
    // COM, two spares, PSR, SSR, MDS, a spare.
    item("060", Fmt::Compound(&[F1, SPARE, SPARE, F1, F1, F1, SPARE])),
    item("070", Fmt::Repetitive(2)),
    item("100", Fmt::Fixed(8)),
    item("110", F1),
    item("120", Fmt::Fixed(8)),
    item("090", Fmt::Fixed(2)),
    item("RE", Fmt::Explicit),
    item("SP", Fmt::Explicit),
];

/// I034/000.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum MessageType {
    NorthMarker,
    SectorCrossing,
    GeographicalFiltering,
    JammingStrobe,
    /// A value the edition does not define, kept as sent.
    Other(u8),
}

impl MessageType {
    pub fn code(self) -> u8 {
        match self {
            MessageType::NorthMarker => 1,
            MessageType::SectorCrossing => 2,
            MessageType::GeographicalFiltering => 3,
            MessageType::JammingStrobe => 4,
            MessageType::Other(c) => c,
        }
    }
    fn from_code(c: u8) -> MessageType {
        match c {
            1 => MessageType::NorthMarker,
            2 => MessageType::SectorCrossing,
            3 => MessageType::GeographicalFiltering,
            4 => MessageType::JammingStrobe,
            other => MessageType::Other(other),
        }
    }
}

/// I034/050's COM subfield: the radar's common part.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct ComStatus {
    /// Operational use inhibited: the data "shall be discarded by an operational SDPS".
    pub nogo: bool,
    /// RDP chain 2 selected (else chain 1).
    pub rdpc2: bool,
    /// The selected RDP chain was reset.
    pub rdp_reset: bool,
    pub rdp_overload: bool,
    pub transmission_overload: bool,
    pub monitoring_disconnected: bool,
    pub time_source_invalid: bool,
}

/// One service message.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ServiceMessage {
    /// I034/010.
    pub sac: u8,
    pub sic: u8,
    /// I034/000.
    pub kind: MessageType,
    /// I034/030, seconds since midnight UTC (LSB 1/128 s).
    pub tod_s: Option<f64>,
    /// I034/020, the sector's start azimuth (LSB 360/256 degrees).
    pub sector_deg: Option<f64>,
    /// I034/041, antenna rotation period (LSB 1/128 s).
    pub rotation_s: Option<f64>,
    /// I034/050 COM.
    pub com: Option<ComStatus>,
    /// Items present that this codec does not interpret (skipped by their format).
    pub skipped: Vec<&'static str>,
}

impl ServiceMessage {
    /// A north marker from radar `sac`/`sic` at `tod_s`, its antenna turning once in
    /// `rotation_s`.
    pub fn north_marker(sac: u8, sic: u8, tod_s: f64, rotation_s: f64) -> ServiceMessage {
        ServiceMessage {
            sac,
            sic,
            kind: MessageType::NorthMarker,
            tod_s: Some(tod_s),
            sector_deg: None,
            rotation_s: Some(rotation_s),
            com: Some(ComStatus::default()),
            skipped: Vec::new(),
        }
    }
}

const SECTOR: f64 = 360.0 / 256.0;

fn decode(r: &RawRecord) -> Result<ServiceMessage, AsterixError> {
    let need = |n: &'static str| r.get(n).ok_or(AsterixError::Missing { item: n });
    let i010 = need("010")?;
    let mut m = ServiceMessage {
        sac: i010[0],
        sic: i010[1],
        kind: MessageType::from_code(need("000")?[0]),
        tod_s: None,
        sector_deg: None,
        rotation_s: None,
        com: None,
        skipped: Vec::new(),
    };
    for (_, name, b) in &r.items {
        match *name {
            "010" | "000" => {}
            "030" => m.tod_s = Some(be(b) as f64 / 128.0),
            "020" => m.sector_deg = Some(b[0] as f64 * SECTOR),
            "041" => m.rotation_s = Some(be(b) as f64 / 128.0),
            "050" => {
                // The split has checked every announced subfield's length; COM is first.
                let primary = item_len("050", Fmt::Variable(1), b, 0)?;
                if b[0] & 0x80 != 0 {
                    let c = b[primary];
                    m.com = Some(ComStatus {
                        nogo: c & 0x80 != 0,
                        rdpc2: c & 0x40 != 0,
                        rdp_reset: c & 0x20 != 0,
                        rdp_overload: c & 0x10 != 0,
                        transmission_overload: c & 0x08 != 0,
                        monitoring_disconnected: c & 0x04 != 0,
                        time_source_invalid: c & 0x02 != 0,
                    });
                }
                if b[0] & 0x1c != 0 {
                    m.skipped.push("050/PSR-SSR-MDS");
                }
            }
            other => m.skipped.push(other),
        }
    }
    Ok(m)
}

/// Decodes a CAT034 data block.
pub fn decode_block(
    data: &[u8],
) -> Result<Vec<Result<ServiceMessage, AsterixError>>, AsterixError> {
    decode_split(CAT, UAP, data, decode)
}

/// Encodes one message as a record.
pub fn encode(m: &ServiceMessage) -> Result<Vec<u8>, AsterixError> {
    let mut items: Vec<(&'static str, Vec<u8>)> =
        vec![("010", vec![m.sac, m.sic]), ("000", vec![m.kind.code()])];
    if let Some(t) = m.tod_s {
        items.push(("030", time_octets(t, 3, "030")?));
    }
    if let Some(s) = m.sector_deg {
        let v = (s.rem_euclid(360.0) / SECTOR).round() as u32 % 256;
        items.push(("020", vec![v as u8]));
    }
    if let Some(r) = m.rotation_s {
        items.push(("041", time_octets(r, 2, "041")?));
    }
    if let Some(c) = m.com {
        let o = (c.nogo as u8) << 7
            | (c.rdpc2 as u8) << 6
            | (c.rdp_reset as u8) << 5
            | (c.rdp_overload as u8) << 4
            | (c.transmission_overload as u8) << 3
            | (c.monitoring_disconnected as u8) << 2
            | (c.time_source_invalid as u8) << 1;
        items.push(("050", vec![0x80, o]));
    }
    let mut out = Vec::new();
    join_record(UAP, &items, &mut out);
    Ok(out)
}
