//! Category 065, SDPS service status messages (edition 1.3): the tracker's heartbeat beside
//! its CAT062 tracks — its status, end of each batch of tracks, and service status reports.

use super::{
    be, decode_split, item, join_record, time_octets, AsterixError, Fmt, RawRecord, UapItem,
};
use serde::Serialize;

pub const CAT: u8 = 65;

const F1: Fmt = Fmt::Fixed(1);
const NONE: Fmt = Fmt::Undefined;

/// The UAP, FRN 1 to 14 (8 to 12 are spare).
pub const UAP: &[UapItem] = &[
    item("010", Fmt::Fixed(2)),
    item("000", F1),
    item("015", F1),
    item("030", Fmt::Fixed(3)),
    item("020", F1),
    item("040", F1),
    item("050", F1),
    item("-", NONE),
    item("-", NONE),
    item("-", NONE),
    item("-", NONE),
    item("-", NONE),
    item("RE", Fmt::Explicit),
    item("SP", Fmt::Explicit),
];

/// I065/040, the SDPS's configuration and status.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct SdpsStatus {
    /// 0 operational, 1 degraded, 2 not currently connected, 3 unknown.
    pub nogo: u8,
    pub overload: bool,
    pub time_source_invalid: bool,
    /// Processing system: 0 not applicable, 1–3 the SDPS selected.
    pub pss: u8,
}

/// One SDPS service message.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SdpsMessage {
    /// I065/010.
    pub sac: u8,
    pub sic: u8,
    /// I065/000: 1 SDPS status, 2 end of batch, 3 service status report.
    pub kind: u8,
    /// I065/015, the service.
    pub service: Option<u8>,
    /// I065/030, seconds since midnight UTC (LSB 1/128 s).
    pub tod_s: Option<f64>,
    /// I065/020, the batch just completed.
    pub batch: Option<u8>,
    /// I065/040.
    pub status: Option<SdpsStatus>,
    /// I065/050, the service status report's code (1 degradation … 16 all radars failed).
    pub report: Option<u8>,
    pub skipped: Vec<&'static str>,
}

fn decode(r: &RawRecord) -> Result<SdpsMessage, AsterixError> {
    let need = |n: &'static str| r.get(n).ok_or(AsterixError::Missing { item: n });
    let i010 = need("010")?;
    let mut m = SdpsMessage {
        sac: i010[0],
        sic: i010[1],
        kind: need("000")?[0],
        service: None,
        tod_s: None,
        batch: None,
        status: None,
        report: None,
        skipped: Vec::new(),
    };
    for (_, name, b) in &r.items {
        match *name {
            "010" | "000" => {}
            "015" => m.service = Some(b[0]),
            "030" => m.tod_s = Some(be(b) as f64 / 128.0),
            "020" => m.batch = Some(b[0]),
            "040" => {
                m.status = Some(SdpsStatus {
                    nogo: b[0] >> 6,
                    overload: b[0] & 0x20 != 0,
                    time_source_invalid: b[0] & 0x10 != 0,
                    pss: (b[0] >> 2) & 3,
                })
            }
            "050" => m.report = Some(b[0]),
            other => m.skipped.push(other),
        }
    }
    Ok(m)
}

/// Decodes a CAT065 data block.
pub fn decode_block(data: &[u8]) -> Result<Vec<Result<SdpsMessage, AsterixError>>, AsterixError> {
    decode_split(CAT, UAP, data, decode)
}

/// Encodes one message as a record.
pub fn encode(m: &SdpsMessage) -> Result<Vec<u8>, AsterixError> {
    let mut items: Vec<(&'static str, Vec<u8>)> =
        vec![("010", vec![m.sac, m.sic]), ("000", vec![m.kind])];
    if let Some(s) = m.service {
        items.push(("015", vec![s]));
    }
    if let Some(t) = m.tod_s {
        items.push(("030", time_octets(t, 3, "030")?));
    }
    if let Some(b) = m.batch {
        items.push(("020", vec![b]));
    }
    if let Some(s) = m.status {
        if s.nogo > 3 || s.pss > 3 {
            return Err(AsterixError::Range { item: "040" });
        }
        items.push((
            "040",
            vec![
                s.nogo << 6
                    | (s.overload as u8) << 5
                    | (s.time_source_invalid as u8) << 4
                    | s.pss << 2,
            ],
        ));
    }
    if let Some(r) = m.report {
        items.push(("050", vec![r]));
    }
    let mut out = Vec::new();
    join_record(UAP, &items, &mut out);
    Ok(out)
}
