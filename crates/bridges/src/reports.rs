//! Two documented JSON-lines detection reports, for sensors whose vendors speak no standard:
//! passive-RF detections of non-cooperative control/telemetry links, and acoustic array
//! detections. One JSON object per line; blank lines and `#` comments are skipped.
//!
//! ```text
//! {"t": 11.5, "receiver": "rf-1", "site": [0, -200, 30], "band": "2.4GHz", "signature": "fhss",
//!  "rssi_dbm": -71.0, "snr_db": 14.0, "bearing_deg": 20.0}
//! {"t": 12.0, "array": "buoy-3", "site": [0, 1500, 0], "bearing_deg": 31.0, "snr_db": 9.0,
//!  "signature_class": "propeller", "fundamental_hz": 180.0, "harmonics": 5}
//! ```
//!
//! RF: `band` one of `433MHz`, `868MHz`, `2.4GHz`, `5.8GHz`; `signature` one of `fhss`,
//! `dsss`, `ofdm`; optional `confidence`, `remote_id` (bool) and `noise_rise_db` (the
//! receiver is jammed: no link is reported). Acoustic: `signature_class` is the array's own label, kept for the record;
//! the consultant judges by `fundamental_hz` and `harmonics`. `t` is the sensor's time (s).

use agents::obs::{AcousticReport, Band, LinkSignature, Reading, RfReport, RfSignal};
use serde::Deserialize;
use std::fmt;
use tbcspn::Position;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RfLine {
    t: f64,
    receiver: String,
    site: [f64; 3],
    band: String,
    signature: String,
    #[serde(default)]
    rssi_dbm: Option<f64>,
    snr_db: f64,
    bearing_deg: f64,
    /// The receiver's own detection confidence, when it gives one.
    #[serde(default)]
    confidence: Option<f64>,
    /// Whether the emission decoded as Remote ID.
    #[serde(default)]
    remote_id: Option<bool>,
    /// Set when the receiver reports it is jammed: its noise-floor rise (dB); the line then
    /// reports no link.
    #[serde(default)]
    noise_rise_db: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RemoteIdLine {
    t: f64,
    receiver: String,
    site: [f64; 3],
    band: String,
    bearing_deg: f64,
    snr_db: f64,
    /// The received ASTM F3411 message or message pack, as hex.
    frame: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AcousticLine {
    t: f64,
    array: String,
    site: [f64; 3],
    bearing_deg: f64,
    snr_db: f64,
    #[serde(default)]
    signature_class: Option<String>,
    fundamental_hz: f64,
    harmonics: u32,
}

/// A line that is not a report, with its number and what was wrong.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ReportError {
    pub line: usize,
    pub message: String,
}

impl fmt::Display for ReportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}: {}", self.line, self.message)
    }
}

impl std::error::Error for ReportError {}

fn pos(s: [f64; 3]) -> Position {
    Position {
        e_m: s[0],
        n_m: s[1],
        u_m: s[2],
    }
}

fn finite(line: usize, xs: &[(&str, f64)]) -> Result<(), ReportError> {
    match xs.iter().find(|(_, x)| !x.is_finite()) {
        Some((k, _)) => Err(ReportError {
            line,
            message: format!("`{k}` is not a finite number"),
        }),
        None => Ok(()),
    }
}

fn band(line: usize, name: &str) -> Result<Band, ReportError> {
    match name {
        "433MHz" => Ok(Band::M433),
        "868MHz" => Ok(Band::M868),
        "2.4GHz" => Ok(Band::G2_4),
        "5.8GHz" => Ok(Band::G5_8),
        other => Err(ReportError {
            line,
            message: format!("unknown band {other:?}"),
        }),
    }
}

/// Parses a Remote ID receiver's reports: one JSON object per received frame, its envelope
/// the receiver's own (name, site, band, its bearing to the emitter and the SNR) around the
/// frame as hex (a message or a message pack, [`crate::remoteid`]):
///
/// ```text
/// {"t": 12.0, "receiver": "rf-1", "site": [0, 0, 30], "band": "2.4GHz", "bearing_deg": 41.5,
///  "snr_db": 22.0, "frame": "f219..."}
/// ```
///
/// A frame without a Basic ID and a Location says nothing the consultants use, and is
/// refused; so is a frame that is not hex (any non-hex character, odd length) or not F3411.
pub fn remote_id_lines(
    text: &str,
    frame: &crate::geo::LocalFrame,
) -> Vec<Result<(f64, Reading), ReportError>> {
    lines(text, |line, s| {
        let bad = |message: String| ReportError { line, message };
        let r: RemoteIdLine = serde_json::from_str(s).map_err(|e| bad(e.to_string()))?;
        finite(
            line,
            &[
                ("t", r.t),
                ("snr_db", r.snr_db),
                ("bearing_deg", r.bearing_deg),
            ],
        )?;
        let band = band(line, &r.band)?;
        let bytes = hex::decode(&r.frame).map_err(|e| bad(format!("`frame`: {e}")))?;
        let msgs = crate::remoteid::decode(&bytes).map_err(|e| bad(format!("`frame`: {e}")))?;
        let rx = crate::remoteid::Reception {
            receiver: r.receiver,
            site: pos(r.site),
            bearing_deg: r.bearing_deg.rem_euclid(360.0),
            snr_db: r.snr_db,
        };
        let mut rf = crate::remoteid::observation(&msgs, &rx, frame)
            .ok_or_else(|| bad("`frame` holds no Basic ID and Location".into()))?;
        rf.band = band;
        Ok((r.t, Reading::Rf(rf)))
    })
}

/// The report line of one received Remote ID frame ([`remote_id_lines`] reads it back).
pub fn remote_id_line(t: f64, rx: &crate::remoteid::Reception, band: Band, frame: &[u8]) -> String {
    serde_json::json!({
        "t": t,
        "receiver": rx.receiver,
        "site": [rx.site.e_m, rx.site.n_m, rx.site.u_m],
        "band": band.name(),
        "bearing_deg": rx.bearing_deg,
        "snr_db": rx.snr_db,
        "frame": hex::encode(frame),
    })
    .to_string()
}

/// Parses passive-RF link detections: `(t, reading)` per good line, an error per bad one.
pub fn rf_lines(text: &str) -> Vec<Result<(f64, Reading), ReportError>> {
    lines(text, |line, s| {
        let r: RfLine = serde_json::from_str(s).map_err(|e| ReportError {
            line,
            message: e.to_string(),
        })?;
        finite(
            line,
            &[
                ("t", r.t),
                ("snr_db", r.snr_db),
                ("bearing_deg", r.bearing_deg),
                ("rssi_dbm", r.rssi_dbm.unwrap_or(0.0)),
            ],
        )?;
        let band = band(line, &r.band)?;
        let signature = match r.signature.as_str() {
            "fhss" => LinkSignature::Fhss,
            "dsss" => LinkSignature::Dsss,
            "ofdm" => LinkSignature::Ofdm,
            other => {
                return Err(ReportError {
                    line,
                    message: format!("unknown signature {other:?}"),
                })
            }
        };
        let signal = match r.noise_rise_db {
            Some(noise_rise_db) if noise_rise_db.is_finite() => RfSignal::Jammed { noise_rise_db },
            _ => RfSignal::ControlLink { signature },
        };
        Ok((
            r.t,
            Reading::Rf(RfReport {
                sensor: r.receiver,
                site: pos(r.site),
                band,
                bearing_deg: r.bearing_deg.rem_euclid(360.0),
                snr_db: r.snr_db,
                signal,
            }),
        ))
    })
}

/// One RF report line as the coastal case study's `RfDetection` token (`sensor/rf`): band,
/// signature, bearing, RSSI and the Remote ID flag, at the receiver's confidence (0.5 when
/// it gives none). `t` is relative to `epoch_s`.
/// The report line of an `RfDetection` token ([`rf_detection`] reads it back): what the
/// receiver named in its source (`rf/<receiver>`) would send, its signature reduced to the
/// class the format carries, and an SNR over a −100 dBm noise floor when the token has an
/// RSSI.
pub fn rf_detection_line(d: &tbcspn::TokenDraft) -> String {
    use tbcspn::Value;
    let text = |k: &str| match d.payload.get(k) {
        Some(Value::Str(s)) => s.to_string(),
        _ => String::new(),
    };
    let num = |k: &str| match d.payload.get(k) {
        Some(Value::Float(x)) => Some(*x),
        Some(Value::Int(i)) => Some(*i as f64),
        _ => None,
    };
    let sig = text("signature");
    let class = ["fhss", "dsss"]
        .into_iter()
        .find(|c| sig.contains(c))
        .unwrap_or("ofdm");
    serde_json::json!({
        "t": d.t.as_secs_f64(),
        "receiver": d.head.source().trim_start_matches("rf/"),
        "site": [0.0, 0.0, 0.0],
        "band": text("band"),
        "signature": class,
        "rssi_dbm": num("rssi_dbm"),
        "snr_db": num("rssi_dbm").map_or(10.0, |r| r + 100.0),
        "bearing_deg": num("bearing_deg"),
        "confidence": d.confidence,
        "remote_id": matches!(d.payload.get("remote_id"), Some(Value::Bool(true))),
    })
    .to_string()
}

pub fn rf_detection(line: &str, epoch_s: f64) -> Result<tbcspn::TokenDraft, ReportError> {
    use std::sync::Arc;
    use tbcspn::{Payload, Span, Time, TokenDraft, TokenHead, Topic, Value};
    let r: RfLine = serde_json::from_str(line).map_err(|e| ReportError {
        line: 1,
        message: e.to_string(),
    })?;
    finite(
        1,
        &[
            ("t", r.t),
            ("snr_db", r.snr_db),
            ("bearing_deg", r.bearing_deg),
        ],
    )?;
    let bad = |m: &str| ReportError {
        line: 1,
        message: m.to_string(),
    };
    let fields: Vec<(Arc<str>, Value)> = vec![
        (Arc::from("band"), Value::str(&r.band)),
        (Arc::from("signature"), Value::str(&r.signature)),
        (
            Arc::from("bearing_deg"),
            Value::Float(r.bearing_deg.rem_euclid(360.0)),
        ),
        (
            Arc::from("rssi_dbm"),
            Value::Float(r.rssi_dbm.unwrap_or(f64::NAN).max(-200.0)),
        ),
        (
            Arc::from("remote_id"),
            Value::Bool(r.remote_id.unwrap_or(false)),
        ),
    ];
    Ok(TokenDraft {
        head: TokenHead::new(
            "RfDetection",
            vec![Topic::new("sensor/rf")],
            &format!("rf/{}", r.receiver),
        ),
        confidence: r.confidence.unwrap_or(0.5).clamp(0.0, 1.0),
        t: Time::from_secs_f64(r.t - epoch_s).ok_or_else(|| bad("`t` out of range"))?,
        ttl: Span::from_secs_f64(30.0).ok_or_else(|| bad("ttl"))?,
        payload: Payload::new(fields),
    })
}

/// Parses acoustic array detections.
pub fn acoustic_lines(text: &str) -> Vec<Result<(f64, Reading), ReportError>> {
    lines(text, |line, s| {
        let a: AcousticLine = serde_json::from_str(s).map_err(|e| ReportError {
            line,
            message: e.to_string(),
        })?;
        finite(
            line,
            &[
                ("t", a.t),
                ("snr_db", a.snr_db),
                ("bearing_deg", a.bearing_deg),
                ("fundamental_hz", a.fundamental_hz),
            ],
        )?;
        let _ = a.signature_class;
        Ok((
            a.t,
            Reading::Acoustic(AcousticReport {
                sensor: a.array,
                site: pos(a.site),
                bearing_deg: a.bearing_deg.rem_euclid(360.0),
                snr_db: a.snr_db,
                fundamental_hz: a.fundamental_hz,
                harmonics: a.harmonics,
            }),
        ))
    })
}

fn lines(
    text: &str,
    f: impl Fn(usize, &str) -> Result<(f64, Reading), ReportError>,
) -> Vec<Result<(f64, Reading), ReportError>> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .map(|(i, l)| f(i + 1, l))
        .collect()
}

/// The report line of an RF reading (what a receiver sends; [`rf_lines`] reads it back).
/// A Remote ID reading has its own format ([`crate::remoteid`]) and is refused here.
pub fn rf_line(t: f64, r: &RfReport) -> Option<String> {
    let (signature, noise) = match &r.signal {
        RfSignal::ControlLink { signature } => (*signature, None),
        RfSignal::Jammed { noise_rise_db } => (LinkSignature::Fhss, Some(*noise_rise_db)),
        RfSignal::RemoteId { .. } => return None,
    };
    let sig = match signature {
        LinkSignature::Fhss => "fhss",
        LinkSignature::Dsss => "dsss",
        LinkSignature::Ofdm => "ofdm",
    };
    Some(
        serde_json::json!({
            "t": t,
            "receiver": r.sensor,
            "site": [r.site.e_m, r.site.n_m, r.site.u_m],
            "band": r.band.name(),
            "signature": sig,
            "snr_db": r.snr_db,
            "bearing_deg": r.bearing_deg,
            "noise_rise_db": noise,
        })
        .to_string(),
    )
}

/// The report line of an acoustic reading ([`acoustic_lines`] reads it back).
pub fn acoustic_line(t: f64, a: &AcousticReport) -> String {
    serde_json::json!({
        "t": t,
        "array": a.sensor,
        "site": [a.site.e_m, a.site.n_m, a.site.u_m],
        "bearing_deg": a.bearing_deg,
        "snr_db": a.snr_db,
        "fundamental_hz": a.fundamental_hz,
        "harmonics": a.harmonics,
    })
    .to_string()
}
