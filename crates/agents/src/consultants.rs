//! Consultant agents: one per modality, each turning observations into interpretation tokens.
//!
//! Every consultant is an explicit model with its figures written down here and in
//! `docs/agents.md`: kinematic gates, signal thresholds, likelihood mappings and a refresh
//! interval. A consultant sees [`Observation`]s and nothing else; it keeps only its own memory
//! of what it has seen (per radar track, per bearing sector). Each token it emits cites the
//! observations it rests on in its `obs` payload field, so a mission's evidence tree reaches
//! the sensor reports.

use crate::obs::{EoClass, LinkSignature, ObsId, Observation, Reading, RfSignal};
use std::collections::BTreeMap;
use std::sync::Arc;
use tbcspn::{Payload, Position, Span, Time, TokenDraft, TokenHead, Topic, Value};

/// Turns observations into interpretation tokens.
pub trait Consultant {
    fn name(&self) -> &'static str;
    /// The tokens this observation gives rise to (often none: most reports only update the
    /// consultant's memory, or are rejected by its model).
    fn consult(&mut self, obs: &Observation, out: &mut Vec<TokenDraft>);
}

/// Interpretation tokens' topics: the places of a net subscribe to these.
pub mod topics {
    pub const POSSIBLE_UAV: &str = "interp/possible-uav";
    pub const SURFACE_SOURCE: &str = "interp/surface-source";
    pub const DRONE_LINK: &str = "interp/drone-link";
    pub const CIVILIAN: &str = "interp/civilian";
    pub const SPOOFING: &str = "interp/spoofing";
    pub const RF_STATUS: &str = "interp/rf-status";
    pub const PROPELLER: &str = "interp/propeller";
    pub const CONFIRMED_AERIAL: &str = "interp/confirmed-aerial";
}

fn span(s: f64) -> Span {
    Span::from_secs_f64(s).unwrap_or(Span(0))
}

fn obs_list(ids: &[ObsId]) -> Value {
    Value::List(ids.iter().map(|i| Value::Int(i.0 as i64)).collect())
}

/// What every consultant shares: cached token heads, and one constructor.
#[derive(Debug)]
struct Emitter {
    source: &'static str,
    heads: BTreeMap<&'static str, Arc<TokenHead>>,
}

impl Emitter {
    fn new(source: &'static str) -> Emitter {
        Emitter {
            source,
            heads: BTreeMap::new(),
        }
    }
    #[allow(clippy::too_many_arguments)]
    fn emit(
        &mut self,
        label: &'static str,
        topic: &'static str,
        confidence: f64,
        t: Time,
        ttl_s: f64,
        fields: Vec<(&str, Value)>,
        out: &mut Vec<TokenDraft>,
    ) {
        let source = self.source;
        let head = self
            .heads
            .entry(label)
            .or_insert_with(|| TokenHead::new(label, vec![Topic::new(topic)], source))
            .clone();
        out.push(TokenDraft {
            head,
            confidence: confidence.clamp(0.0, 1.0),
            t,
            ttl: span(ttl_s),
            payload: Payload::new(fields.into_iter().map(|(k, v)| (Arc::from(k), v)).collect()),
        });
    }
}

fn pos(p: Position) -> Value {
    Value::Pos(p)
}

fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

fn logistic(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

// ---------------------------------------------------------------------------------------------

/// The radar consultant's model.
///
/// A track is a **PossibleUAV** when it is mature (≥ `plots_min` plots), flies between
/// `altitude_min_m` and `altitude_max_m`, at `speed_min_mps`..`speed_max_mps`, and holds its
/// course: birds are rejected by their mean absolute course change between plots
/// (> `turn_max_deg`). Confidence = 0.5 + 0.3·maturity + 0.15·straightness, capped at 0.95.
/// A slow track near the sea surface is a **SurfaceSource**. Fast or high tracks (manned
/// aircraft) are rejected. A qualifying track is reported again every `refresh_s` so that a
/// net's evidence stays fresh while the track lives.
#[derive(Clone, Debug)]
pub struct RadarModel {
    pub plots_min: u32,
    pub altitude_min_m: f64,
    pub altitude_max_m: f64,
    pub speed_min_mps: f64,
    pub speed_max_mps: f64,
    pub turn_max_deg: f64,
    pub surface_altitude_max_m: f64,
    pub refresh_s: f64,
    pub ttl_s: f64,
}

impl Default for RadarModel {
    fn default() -> Self {
        RadarModel {
            plots_min: 3,
            altitude_min_m: 15.0,
            altitude_max_m: 500.0,
            speed_min_mps: 5.0,
            speed_max_mps: 40.0,
            turn_max_deg: 20.0,
            surface_altitude_max_m: 10.0,
            refresh_s: 4.0,
            ttl_s: 30.0,
        }
    }
}

#[derive(Debug, Default)]
struct TrackMemory {
    last_course: Option<f64>,
    turns: Vec<f64>,
    recent: Vec<ObsId>,
    last_emit: Option<Time>,
}

#[derive(Debug)]
pub struct RadarConsultant {
    pub model: RadarModel,
    tracks: BTreeMap<u32, TrackMemory>,
    emitter: Emitter,
}

impl RadarConsultant {
    pub fn new(model: RadarModel) -> RadarConsultant {
        RadarConsultant {
            model,
            tracks: BTreeMap::new(),
            emitter: Emitter::new("consultant/radar"),
        }
    }
}

impl Consultant for RadarConsultant {
    fn name(&self) -> &'static str {
        "radar"
    }
    fn consult(&mut self, obs: &Observation, out: &mut Vec<TokenDraft>) {
        let Reading::Radar(p) = &obs.reading else {
            return;
        };
        let m = &self.model;
        let mem = self.tracks.entry(p.track).or_default();
        if let Some(c) = mem.last_course {
            mem.turns.push(angle_diff(c, p.course_deg));
            if mem.turns.len() > 5 {
                mem.turns.remove(0);
            }
        }
        mem.last_course = Some(p.course_deg);
        mem.recent.push(obs.id);
        if mem.recent.len() > 3 {
            mem.recent.remove(0);
        }
        if p.track_plots < m.plots_min {
            return;
        }
        if mem
            .last_emit
            .is_some_and(|e| obs.t.distance(e).as_secs_f64() < m.refresh_s)
        {
            return;
        }
        let turn = if mem.turns.is_empty() {
            0.0
        } else {
            mem.turns.iter().sum::<f64>() / mem.turns.len() as f64
        };
        let at = p.position();
        let fields = |track: u32, recent: &[ObsId]| {
            vec![
                ("track_id", Value::str(&format!("R{track}"))),
                ("pos", pos(at)),
                ("speed_mps", Value::Float(p.speed_mps)),
                ("course_deg", Value::Float(p.course_deg)),
                ("obs", obs_list(recent)),
            ]
        };
        let aerial = (m.altitude_min_m..=m.altitude_max_m).contains(&p.altitude_m)
            && (m.speed_min_mps..=m.speed_max_mps).contains(&p.speed_mps);
        if aerial && turn <= m.turn_max_deg {
            let maturity = (p.track_plots.min(6) as f64) / 6.0;
            let straightness = 1.0 - turn / m.turn_max_deg;
            let conf = (0.5 + 0.3 * maturity + 0.15 * straightness).min(0.95);
            mem.last_emit = Some(obs.t);
            let f = fields(p.track, &mem.recent);
            self.emitter.emit(
                "PossibleUAV",
                topics::POSSIBLE_UAV,
                conf,
                obs.t,
                m.ttl_s,
                f,
                out,
            );
        } else if p.altitude_m <= m.surface_altitude_max_m && p.speed_mps <= 25.0 {
            mem.last_emit = Some(obs.t);
            let f = fields(p.track, &mem.recent);
            self.emitter.emit(
                "SurfaceSource",
                topics::SURFACE_SOURCE,
                0.7,
                obs.t,
                m.ttl_s,
                f,
                out,
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------

/// The passive-RF consultant's model.
///
/// A control-link emission at or above `snr_min_db` is a **LikelyDroneLink**; its confidence
/// is the signature's prior (FHSS 0.85, DSSS 0.8, OFDM 0.65: Wi-Fi-like links are common
/// ashore) times `logistic((snr − snr_min)/4)` rescaled to [0.5, 1]. A Remote ID broadcast
/// whose claimed position lies within `rid_bearing_tol_deg` of the measured bearing (or
/// within `rid_offset_min_m` across it: near the receiver, a claim's few metres of GNSS error
/// are many degrees) and within `rid_range_max_m` is **LikelyCivilianTraffic** at the claimed
/// position; one that does not is **PossibleSpoofing** (the signal does not come from where it
/// says it is). A jammed receiver says so (**RfJamming**) instead of going silent. One token
/// per receiver, band and 5° sector every `refresh_s`.
#[derive(Clone, Debug)]
pub struct RfModel {
    pub snr_min_db: f64,
    pub rid_bearing_tol_deg: f64,
    pub rid_range_max_m: f64,
    /// A Remote ID claim is off its bearing only if it is also this far across it (m).
    pub rid_offset_min_m: f64,
    pub refresh_s: f64,
    pub ttl_s: f64,
}

impl Default for RfModel {
    fn default() -> Self {
        RfModel {
            snr_min_db: 12.0,
            rid_bearing_tol_deg: 12.0,
            rid_range_max_m: 5000.0,
            rid_offset_min_m: 100.0,
            refresh_s: 3.0,
            ttl_s: 20.0,
        }
    }
}

#[derive(Debug)]
pub struct RfConsultant {
    pub model: RfModel,
    /// The last token per receiver, band, 5° sector and kind: receivers at different sites
    /// (the shore's, each UAV's) do not silence one another.
    last: BTreeMap<(String, u8, i32, &'static str), Time>,
    emitter: Emitter,
}

impl RfConsultant {
    pub fn new(model: RfModel) -> RfConsultant {
        RfConsultant {
            model,
            last: BTreeMap::new(),
            emitter: Emitter::new("consultant/rf"),
        }
    }
    fn due(&mut self, key: (String, u8, i32, &'static str), t: Time) -> bool {
        let refresh = self.model.refresh_s;
        match self.last.get(&key) {
            Some(&l) if t.distance(l).as_secs_f64() < refresh => false,
            _ => {
                self.last.insert(key, t);
                true
            }
        }
    }
}

impl RfConsultant {
    /// A Remote ID broadcast: civilian traffic at its claim when the claim lies on the
    /// measured bearing (or near the receiver), possible spoofing when it does not.
    #[allow(clippy::too_many_arguments)]
    fn remote_id(
        &mut self,
        obs: &Observation,
        r: &crate::obs::RfReport,
        uas_id: &str,
        claimed: &Position,
        claimed_speed_mps: f64,
        out: &mut Vec<TokenDraft>,
    ) {
        let m = self.model.clone();
        let sector = (r.bearing_deg / 5.0).floor() as i32;
        let band = r.band as u8;
        let ids = obs_list(&[obs.id]);
        if !self.due((r.sensor.clone(), band, sector, "rid"), obs.t) {
            return;
        }
        let rel = Position {
            e_m: claimed.e_m - r.site.e_m,
            n_m: claimed.n_m - r.site.n_m,
            u_m: 0.0,
        };
        let mismatch = angle_diff(rel.bearing_deg(), r.bearing_deg);
        let range = (rel.e_m * rel.e_m + rel.n_m * rel.n_m).sqrt();
        let fields = vec![
            ("uas_id", Value::str(uas_id)),
            ("pos", pos(*claimed)),
            ("bearing_deg", Value::Float(r.bearing_deg)),
            ("speed_mps", Value::Float(claimed_speed_mps)),
            ("mismatch_deg", Value::Float(mismatch)),
            ("site", pos(r.site)),
            ("obs", ids),
        ];
        // Close to the receiver a bearing says little (a claim's few metres of GNSS
        // error are degrees at 50 m): a claim is off only if it is off the measured
        // bearing by more than the tolerance *and* by `rid_offset_min_m` across it.
        // How far the claim lies from the measured bearing's ray: across it when in
        // front of the receiver, the whole range when behind it.
        let across = if mismatch < 90.0 {
            range * mismatch.to_radians().sin()
        } else {
            range
        };
        let off = mismatch > m.rid_bearing_tol_deg && across > m.rid_offset_min_m;
        if !off && range <= m.rid_range_max_m {
            let conf = 0.95 - 0.02 * mismatch;
            self.emitter.emit(
                "LikelyCivilianTraffic",
                topics::CIVILIAN,
                conf,
                obs.t,
                m.ttl_s,
                fields,
                out,
            );
        } else {
            let conf = (0.5 + mismatch / 90.0).min(0.95);
            self.emitter.emit(
                "PossibleSpoofing",
                topics::SPOOFING,
                conf,
                obs.t,
                m.ttl_s,
                fields,
                out,
            );
        }
    }
}

impl Consultant for RfConsultant {
    fn name(&self) -> &'static str {
        "rf"
    }
    fn consult(&mut self, obs: &Observation, out: &mut Vec<TokenDraft>) {
        let Reading::Rf(r) = &obs.reading else {
            return;
        };
        let m = self.model.clone();
        let sector = (r.bearing_deg / 5.0).floor() as i32;
        let band = r.band as u8;
        let ids = obs_list(&[obs.id]);
        match &r.signal {
            RfSignal::ControlLink { signature } => {
                if r.snr_db < m.snr_min_db
                    || !self.due((r.sensor.clone(), band, sector, "link"), obs.t)
                {
                    return;
                }
                let prior = match signature {
                    LinkSignature::Fhss => 0.85,
                    LinkSignature::Dsss => 0.8,
                    LinkSignature::Ofdm => 0.65,
                };
                let strength = 0.5 + 0.5 * logistic((r.snr_db - m.snr_min_db) / 4.0);
                let sig = match signature {
                    LinkSignature::Fhss => "fhss",
                    LinkSignature::Dsss => "dsss",
                    LinkSignature::Ofdm => "ofdm",
                };
                self.emitter.emit(
                    "LikelyDroneLink",
                    topics::DRONE_LINK,
                    prior * strength,
                    obs.t,
                    m.ttl_s,
                    vec![
                        ("bearing_deg", Value::Float(r.bearing_deg)),
                        ("band", Value::str(r.band.name())),
                        ("signature", Value::str(sig)),
                        ("site", pos(r.site)),
                        ("obs", ids),
                    ],
                    out,
                );
            }
            RfSignal::RemoteId {
                uas_id,
                claimed,
                claimed_speed_mps,
            } => self.remote_id(obs, r, uas_id, claimed, *claimed_speed_mps, out),
            RfSignal::Jammed { noise_rise_db } => {
                if !self.due((r.sensor.clone(), 0, 0, "jam"), obs.t) {
                    return;
                }
                self.emitter.emit(
                    "RfJamming",
                    topics::RF_STATUS,
                    0.9,
                    obs.t,
                    5.0,
                    vec![
                        ("noise_rise_db", Value::Float(*noise_rise_db)),
                        ("obs", ids),
                    ],
                    out,
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------

/// The acoustic consultant's model.
///
/// A harmonic series with a fundamental in `propeller_hz` (multirotor blade-pass rates), at
/// least `harmonics_min` lines and SNR ≥ `snr_min_db` is a **PropellerSignature** along the
/// buoy's bearing, confidence 0.4 + 0.05·(SNR − snr_min), capped at 0.85 (a bearing alone
/// says nothing of range). A fundamental in `engine_hz` (marine diesel and outboard firing
/// rates) is a **SurfaceSource**. One token per buoy and 10° sector every `refresh_s`.
#[derive(Clone, Debug)]
pub struct AcousticModel {
    pub propeller_hz: (f64, f64),
    pub engine_hz: (f64, f64),
    pub harmonics_min: u32,
    pub snr_min_db: f64,
    pub refresh_s: f64,
    pub ttl_s: f64,
}

impl Default for AcousticModel {
    fn default() -> Self {
        AcousticModel {
            propeller_hz: (80.0, 400.0),
            engine_hz: (8.0, 60.0),
            harmonics_min: 3,
            snr_min_db: 6.0,
            refresh_s: 3.0,
            ttl_s: 20.0,
        }
    }
}

#[derive(Debug)]
pub struct AcousticConsultant {
    pub model: AcousticModel,
    last: BTreeMap<(String, i32), Time>,
    emitter: Emitter,
}

impl AcousticConsultant {
    pub fn new(model: AcousticModel) -> AcousticConsultant {
        AcousticConsultant {
            model,
            last: BTreeMap::new(),
            emitter: Emitter::new("consultant/acoustic"),
        }
    }
}

impl Consultant for AcousticConsultant {
    fn name(&self) -> &'static str {
        "acoustic"
    }
    fn consult(&mut self, obs: &Observation, out: &mut Vec<TokenDraft>) {
        let Reading::Acoustic(a) = &obs.reading else {
            return;
        };
        let m = &self.model;
        if a.snr_db < m.snr_min_db || a.harmonics < m.harmonics_min {
            return;
        }
        let f = a.fundamental_hz;
        let (label, topic, conf) = if (m.propeller_hz.0..=m.propeller_hz.1).contains(&f) {
            let c = (0.4 + 0.05 * (a.snr_db - m.snr_min_db)).min(0.85);
            ("PropellerSignature", topics::PROPELLER, c)
        } else if (m.engine_hz.0..=m.engine_hz.1).contains(&f) {
            ("SurfaceSource", topics::SURFACE_SOURCE, 0.6)
        } else {
            return;
        };
        let key = (a.sensor.clone(), (a.bearing_deg / 10.0).floor() as i32);
        if let Some(&l) = self.last.get(&key) {
            if obs.t.distance(l).as_secs_f64() < m.refresh_s {
                return;
            }
        }
        self.last.insert(key, obs.t);
        let ttl = m.ttl_s;
        self.emitter.emit(
            label,
            topic,
            conf,
            obs.t,
            ttl,
            vec![
                ("bearing_deg", Value::Float(a.bearing_deg)),
                ("buoy", pos(a.site)),
                ("fundamental_hz", Value::Float(f)),
                ("obs", obs_list(&[obs.id])),
            ],
            out,
        );
    }
}

// ---------------------------------------------------------------------------------------------

/// The EO consultant's model: a `small_uav` detection with likelihood ≥ `likelihood_min` is a
/// **ConfirmedAerialObject** at the geolocated position, confidence = the likelihood, unless a
/// look of any camera in the last `contradict_s` classed something within `contradict_m` of it
/// as another definite class (bird, boat, aircraft; `unknown` contradicts nothing). Other
/// classes confirm nothing. At most one token per camera every `refresh_s`.
///
/// Why the contradiction rule: a classifier errs frame by frame, so a "small UAV" between two
/// "bird"s at the same spot is the bird misread once, not a drone (frame-to-frame consistency,
/// the confirmation logic of track-before-confirm: Blackman & Popoli 1999, ch. 7). A drone
/// seen as a drone on consecutive frames is confirmed as before; a single look with no history
/// is confirmed as before.
#[derive(Clone, Debug)]
pub struct EoModel {
    pub likelihood_min: f64,
    pub refresh_s: f64,
    pub ttl_s: f64,
    pub contradict_s: f64,
    pub contradict_m: f64,
}

impl Default for EoModel {
    fn default() -> Self {
        EoModel {
            likelihood_min: 0.7,
            refresh_s: 2.0,
            ttl_s: 20.0,
            contradict_s: 1.5,
            contradict_m: 100.0,
        }
    }
}

#[derive(Debug)]
pub struct EoConsultant {
    pub model: EoModel,
    last: BTreeMap<String, Time>,
    /// Recent looks that classed something as another definite class: when and where.
    others: std::collections::VecDeque<(Time, Position)>,
    emitter: Emitter,
}

impl EoConsultant {
    pub fn new(model: EoModel) -> EoConsultant {
        EoConsultant {
            model,
            last: BTreeMap::new(),
            others: Default::default(),
            emitter: Emitter::new("consultant/eo"),
        }
    }

    /// Whether a look at `at` moments ago saw something other than a small UAV there.
    fn contradicted(&self, t: Time, at: &Position) -> bool {
        self.others.iter().any(|(seen, p)| {
            t.distance(*seen).as_secs_f64() <= self.model.contradict_s
                && p.distance_m(at) <= self.model.contradict_m
        })
    }
}

impl Consultant for EoConsultant {
    fn name(&self) -> &'static str {
        "eo"
    }
    fn consult(&mut self, obs: &Observation, out: &mut Vec<TokenDraft>) {
        let Reading::Eo(e) = &obs.reading else {
            return;
        };
        let horizon = self.model.contradict_s;
        // Reports arrive in time order per camera, not across cameras: the window is pruned
        // by age, not by position in the queue alone.
        self.others
            .retain(|(seen, _)| obs.t.distance(*seen).as_secs_f64() <= horizon);
        match e.class {
            EoClass::SmallUav => {}
            EoClass::Unknown => return,
            EoClass::Bird | EoClass::Boat | EoClass::Aircraft => {
                self.others.push_back((obs.t, e.geolocated));
                return;
            }
        }
        let m = &self.model;
        if e.likelihood < m.likelihood_min || self.contradicted(obs.t, &e.geolocated) {
            return;
        }
        if let Some(&l) = self.last.get(&e.sensor) {
            if obs.t.distance(l).as_secs_f64() < m.refresh_s {
                return;
            }
        }
        self.last.insert(e.sensor.clone(), obs.t);
        let ttl = m.ttl_s;
        self.emitter.emit(
            "ConfirmedAerialObject",
            topics::CONFIRMED_AERIAL,
            e.likelihood,
            obs.t,
            ttl,
            vec![
                ("pos", pos(e.geolocated)),
                ("camera", Value::str(&e.sensor)),
                ("obs", obs_list(&[obs.id])),
            ],
            out,
        );
    }
}

/// The four consultants of the coastal deployment, with their default models.
#[derive(Debug)]
pub struct Panel {
    pub radar: RadarConsultant,
    pub rf: RfConsultant,
    pub acoustic: AcousticConsultant,
    pub eo: EoConsultant,
}

impl Default for Panel {
    fn default() -> Self {
        Panel {
            radar: RadarConsultant::new(RadarModel::default()),
            rf: RfConsultant::new(RfModel::default()),
            acoustic: AcousticConsultant::new(AcousticModel::default()),
            eo: EoConsultant::new(EoModel::default()),
        }
    }
}

impl Panel {
    /// Routes an observation to the consultant of its modality.
    pub fn consult(&mut self, obs: &Observation, out: &mut Vec<TokenDraft>) {
        match obs.reading {
            Reading::Radar(_) => self.radar.consult(obs, out),
            Reading::Rf(_) => self.rf.consult(obs, out),
            Reading::Acoustic(_) => self.acoustic.consult(obs, out),
            Reading::Eo(_) => self.eo.consult(obs, out),
        }
    }
}
