//! Observations: what a translation bridge delivers from a sensor, in the local metric frame.
//!
//! These types are the consultants' whole view of the world. They hold what a sensor
//! measures (ranges, bearings, signal levels, classifications, the sensor's own track
//! numbers) and never what is true: there is no field through which a simulator could hand
//! a consultant the identity or kind of the object behind a report. The simulator keeps
//! that association in its own side table, keyed by [`ObsId`], for scoring only.

use serde::Serialize;
use tbcspn::{Position, Time};

/// A report's number, unique within a run; interpretation tokens cite it as evidence.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub struct ObsId(pub u64);

/// A radar frequency band or RF link band.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Band {
    #[serde(rename = "433MHz")]
    M433,
    #[serde(rename = "868MHz")]
    M868,
    #[serde(rename = "2.4GHz")]
    G2_4,
    #[serde(rename = "5.8GHz")]
    G5_8,
}

impl Band {
    pub fn name(self) -> &'static str {
        match self {
            Band::M433 => "433MHz",
            Band::M868 => "868MHz",
            Band::G2_4 => "2.4GHz",
            Band::G5_8 => "5.8GHz",
        }
    }
}

/// What a passive RF receiver's classifier says a detected emission looks like.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum RfSignal {
    /// A frequency-hopping or DSSS control/telemetry link of the kind small UAS use.
    ControlLink { signature: LinkSignature },
    /// A decoded Remote ID broadcast (ASTM F3411): the emitter's own claims.
    RemoteId {
        uas_id: String,
        claimed: Position,
        claimed_speed_mps: f64,
    },
    /// The receiver's noise floor is raised across its bands: it cannot see links now.
    Jammed { noise_rise_db: f64 },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkSignature {
    Fhss,
    Dsss,
    Ofdm,
}

/// The class an EO camera's detector assigns.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EoClass {
    SmallUav,
    Bird,
    Aircraft,
    Boat,
    Unknown,
}

/// One radar plot, already associated by the radar's own tracker to a track number.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RadarPlot {
    pub sensor: String,
    /// The radar's site in the local frame.
    pub site: Position,
    /// The radar tracker's track number: an artefact of the sensor, not an identity.
    pub track: u32,
    pub range_m: f64,
    pub azimuth_deg: f64,
    pub altitude_m: f64,
    pub speed_mps: f64,
    pub course_deg: f64,
    /// Plots the tracker has associated to this track so far.
    pub track_plots: u32,
}

impl RadarPlot {
    /// The plot's position in the local frame.
    pub fn position(&self) -> Position {
        let a = self.azimuth_deg.to_radians();
        Position {
            e_m: self.site.e_m + self.range_m * a.sin(),
            n_m: self.site.n_m + self.range_m * a.cos(),
            u_m: self.altitude_m,
        }
    }
}

/// One passive RF detection with direction finding.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RfReport {
    pub sensor: String,
    pub site: Position,
    pub band: Band,
    pub bearing_deg: f64,
    pub snr_db: f64,
    pub signal: RfSignal,
}

/// One acoustic buoy detection: a tonal line set with a bearing.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AcousticReport {
    pub sensor: String,
    pub site: Position,
    pub bearing_deg: f64,
    pub snr_db: f64,
    /// Fundamental of the detected harmonic series (blade-pass or engine firing rate).
    pub fundamental_hz: f64,
    pub harmonics: u32,
}

/// One EO detection from a UAV's gimballed camera, geolocated with the UAV's own navigation.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EoReport {
    pub sensor: String,
    /// Where the carrying UAV believes it is.
    pub platform: Position,
    pub class: EoClass,
    pub likelihood: f64,
    pub geolocated: Position,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "modality")]
pub enum Reading {
    Radar(RadarPlot),
    Rf(RfReport),
    Acoustic(AcousticReport),
    Eo(EoReport),
}

/// A report as a consultant receives it: its number, when it was measured, what it says.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Observation {
    pub id: ObsId,
    /// Measurement time (the sensor's clock), not arrival time.
    pub t: Time,
    pub reading: Reading,
}
