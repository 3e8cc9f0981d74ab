//! Sensor models: each measures the world with its own profile of rate, latency, detection
//! probability, noise and ambiguity, and emits [`Reading`]s. The figures are in the profile
//! constants below and in `docs/sensors.md`.
//!
//! A sensor's output is a [`Report`]: the reading a consultant will see, plus — on the side,
//! for the scorer only — the id of the object that caused it (`None` for clutter, noise and
//! jamming reports).

use crate::condition::SensorName;
use crate::rng::Rng;
use crate::world::{Kind, World};
use agents::obs::{
    AcousticReport, Band, EoClass, EoReport, RadarPlot, Reading, RfReport, RfSignal,
};
use std::collections::BTreeMap;
use tbcspn::Position;

/// A reading and its hidden cause.
#[derive(Clone, Debug)]
pub struct Report {
    /// Measurement time (s).
    pub t: f64,
    /// Processing latency before the report leaves the sensor (s).
    pub latency_s: f64,
    pub reading: Reading,
    pub truth: Option<u32>,
}

fn logistic(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// The bearing (degrees, clockwise from north) of `to` seen from `from`.
pub(crate) fn bearing(from: &Position, to: &Position) -> f64 {
    (to.e_m - from.e_m)
        .atan2(to.n_m - from.n_m)
        .to_degrees()
        .rem_euclid(360.0)
}

fn ground_range(a: &Position, b: &Position) -> f64 {
    (a.e_m - b.e_m).hypot(a.n_m - b.n_m)
}

/// Where the coordination site's mast stands: the radar and the RF receiver are on it.
pub const SITE: Position = Position {
    e_m: 0.0,
    n_m: -200.0,
    u_m: 30.0,
};

// --- radar ----------------------------------------------------------------------------------

/// Coastal surveillance radar (X-band, rotating, 3D).
///
/// Revisit 2 s (30 rpm); 0.3 s processing latency; instrumented range 9 km. Detection
/// probability per scan: small UAV 0.90, bird 0.70, boat 0.95, aircraft 0.99, times
/// `1 − (r/9 km)^4`. Noise (1σ): range 15 m, azimuth 0.4°, altitude 12 m, speed 1 m/s, course
/// 4°. Sea clutter: Poisson, mean 0.4 false plots per scan, each a new one-plot track. The
/// tracker drops a track after 3 missed scans and breaks a live track with probability 0.01
/// per scan (a new track number: what real trackers do in crossing geometry).
#[derive(Debug)]
pub struct Radar {
    next_scan: f64,
    tracks: BTreeMap<u32, (u32, u32, u32)>, // object -> (track number, plots, missed)
    next_track: u32,
}

pub const RADAR_REVISIT_S: f64 = 2.0;
const RADAR_RANGE_M: f64 = 9000.0;

impl Default for Radar {
    fn default() -> Self {
        Radar {
            next_scan: 0.5,
            tracks: BTreeMap::new(),
            next_track: 100,
        }
    }
}

impl Radar {
    /// One step: at a scan's time, the plots of the scan into `out`; whether the antenna
    /// passed north (a scan began) in this step.
    pub fn sample(&mut self, world: &World, rng: &mut Rng, out: &mut Vec<Report>) -> bool {
        let t = world.t;
        if t < self.next_scan {
            return false;
        }
        self.next_scan += RADAR_REVISIT_S;
        let mut seen = Vec::new();
        for o in world.active() {
            let pd = match o.kind {
                Kind::Hostile | Kind::CivilianDrone => 0.90,
                Kind::Bird => 0.70,
                Kind::Boat => 0.95,
                Kind::Manned => 0.99,
                Kind::Spoofer => continue,
            };
            let r = ground_range(&SITE, &o.pos);
            if r > RADAR_RANGE_M || !rng.chance(pd * (1.0 - (r / RADAR_RANGE_M).powi(4))) {
                continue;
            }
            seen.push(o.id);
            let entry = self.tracks.entry(o.id).or_insert((0, 0, 0));
            if entry.1 == 0 || rng.chance(0.01) {
                self.next_track += 1;
                *entry = (self.next_track, 0, 0);
            }
            entry.1 += 1;
            entry.2 = 0;
            let (track, plots) = (entry.0, entry.1);
            out.push(Report {
                t,
                latency_s: 0.3,
                truth: Some(o.id),
                reading: Reading::Radar(RadarPlot {
                    sensor: "radar-1".into(),
                    site: SITE,
                    track,
                    range_m: (r + rng.normal(15.0)).max(1.0),
                    azimuth_deg: (bearing(&SITE, &o.pos) + rng.normal(0.4)).rem_euclid(360.0),
                    altitude_m: o.pos.u_m + rng.normal(12.0),
                    speed_mps: (o.speed() + rng.normal(1.0)).max(0.0),
                    course_deg: (o.course_deg() + rng.normal(4.0)).rem_euclid(360.0),
                    track_plots: plots,
                }),
            });
        }
        self.tracks.retain(|id, e| {
            if !seen.contains(id) {
                e.2 += 1;
            }
            e.2 < 3
        });
        for _ in 0..rng.poisson(0.4) {
            self.next_track += 1;
            out.push(Report {
                t,
                latency_s: 0.3,
                truth: None,
                reading: Reading::Radar(RadarPlot {
                    sensor: "radar-1".into(),
                    site: SITE,
                    track: self.next_track,
                    range_m: rng.uniform(1000.0, RADAR_RANGE_M),
                    azimuth_deg: rng.uniform(-80.0, 80.0).rem_euclid(360.0),
                    altitude_m: rng.uniform(0.0, 40.0),
                    speed_mps: rng.uniform(0.0, 20.0),
                    course_deg: rng.uniform(0.0, 360.0),
                    track_plots: 1,
                }),
            });
        }
        true
    }
}

// --- passive RF -----------------------------------------------------------------------------

/// Passive RF monitoring with direction finding, on the site mast.
///
/// Revisit 1 s; latency 0.5 s. Free-space path loss; noise floor −100 dBm; detection
/// probability `logistic((SNR − 10 dB)/1.5)`; bearing noise 3° (1σ). Control links: EIRP as
/// the emitter's (hostile 27 dBm, civilian 20 dBm, spoofer 30 dBm). Remote ID: 20 dBm at
/// 2.44 GHz, decoded at SNR ≥ 10 dB (same soft edge), claimed position = the emitter's GNSS
/// position (plus its offset, if spoofed) with 5 m noise. Jammed: no detections; one
/// `Jammed` report (noise rise 40 dB) per revisit.
#[derive(Debug)]
pub struct RfReceiver {
    next: f64,
}

impl Default for RfReceiver {
    fn default() -> Self {
        RfReceiver { next: 0.25 }
    }
}

fn freq_mhz(b: Band) -> f64 {
    match b {
        Band::M433 => 433.0,
        Band::M868 => 868.0,
        Band::G2_4 => 2440.0,
        Band::G5_8 => 5800.0,
    }
}

fn snr_db(eirp_dbm: f64, d_m: f64, f_mhz: f64) -> f64 {
    let fspl = 20.0 * (d_m.max(1.0) / 1000.0).log10() + 20.0 * f_mhz.log10() + 32.44;
    eirp_dbm - fspl + 100.0
}

impl RfReceiver {
    pub fn sample(&mut self, world: &World, jammed: bool, rng: &mut Rng, out: &mut Vec<Report>) {
        let t = world.t;
        if t < self.next {
            return;
        }
        self.next += 1.0;
        let report = |band, bearing_deg, snr_db, signal, truth| Report {
            t,
            latency_s: 0.5,
            truth,
            reading: Reading::Rf(RfReport {
                sensor: "rf-1".into(),
                site: SITE,
                band,
                bearing_deg,
                snr_db,
                signal,
            }),
        };
        if jammed {
            out.push(report(
                Band::G2_4,
                0.0,
                0.0,
                RfSignal::Jammed {
                    noise_rise_db: 40.0,
                },
                None,
            ));
            return;
        }
        for o in world.active() {
            let d = o.pos.distance_m(&SITE);
            let b = (bearing(&SITE, &o.pos) + rng.normal(3.0)).rem_euclid(360.0);
            if let Some((band, signature, eirp)) = o.emissions.link {
                let snr = snr_db(eirp, d, freq_mhz(band)) + rng.normal(2.0);
                if rng.chance(logistic((snr - 10.0) / 1.5)) {
                    out.push(report(
                        band,
                        b,
                        snr,
                        RfSignal::ControlLink { signature },
                        Some(o.id),
                    ));
                }
            }
            if let Some((snr, signal)) = hear_remote_id(o, d, rng) {
                out.push(report(Band::G2_4, b, snr, signal, Some(o.id)));
            }
        }
    }
}

/// A Remote ID broadcast from `o` heard `d` metres away, if it is heard: 20 dBm EIRP at
/// 2.44 GHz through free space, detected as any other RF signal.
fn hear_remote_id(o: &crate::world::Object, d: f64, rng: &mut Rng) -> Option<(f64, RfSignal)> {
    let rid = o.emissions.remote_id.as_ref()?;
    let snr = snr_db(20.0, d, 2440.0) + rng.normal(2.0);
    if !rng.chance(logistic((snr - 10.0) / 1.5)) {
        return None;
    }
    let claimed = Position {
        e_m: o.pos.e_m + rid.offset.0 + rng.normal(5.0),
        n_m: o.pos.n_m + rid.offset.1 + rng.normal(5.0),
        u_m: o.pos.u_m + rng.normal(5.0),
    };
    Some((
        snr,
        RfSignal::RemoteId {
            uas_id: rid.uas_id.clone(),
            claimed,
            claimed_speed_mps: o.speed(),
        },
    ))
}

/// How often a UAV's Remote ID receiver reports (s).
pub const UAV_RID_PERIOD_S: f64 = 1.0;

/// A UAV's own broadcast Remote ID receiver (ASTM F3411-22a broadcast over Bluetooth and
/// Wi-Fi, as 14 CFR Part 89 requires of standard Remote ID drones): the same receiver and
/// direction-finding model as the site's, carried on the airframe, so it hears what is near
/// the UAV whatever jams the site. Its platform position is the UAV's navigation solution
/// (spoofed when its GNSS is).
pub fn uav_rid_listen(
    world: &World,
    uav: &str,
    true_pos: &Position,
    nav_error: (f64, f64),
    rng: &mut Rng,
    out: &mut Vec<Report>,
) {
    let platform = Position {
        e_m: true_pos.e_m + nav_error.0,
        n_m: true_pos.n_m + nav_error.1,
        u_m: true_pos.u_m,
    };
    for o in world.active() {
        let d = o.pos.distance_m(true_pos);
        let Some((snr, signal)) = hear_remote_id(o, d, rng) else {
            continue;
        };
        let b = (bearing(true_pos, &o.pos) + rng.normal(3.0)).rem_euclid(360.0);
        out.push(Report {
            t: world.t,
            latency_s: 0.5,
            truth: Some(o.id),
            reading: Reading::Rf(RfReport {
                sensor: format!("rid/{uav}"),
                site: platform,
                band: Band::G2_4,
                bearing_deg: b,
                snr_db: snr,
                signal,
            }),
        });
    }
}

// --- acoustic -------------------------------------------------------------------------------

/// Acoustic buoys, five along n = 1.5 km, 1.5 km apart.
///
/// Revisit 1 s; latency 0.5 s plus sound travel (r / 343 m/s). Tonal SNR =
/// SL − 20·log10(r) − NL + 20 dB narrowband gain, with NL = 45 + 1.5·wind (m/s) dB; source
/// levels: small UAV 85–90 dB, boat 140 dB (hull-borne), light aircraft 125 dB. Detection
/// probability `logistic((SNR − 6 dB)/1.5)`; bearing noise 5° (1σ); fundamental ±2 Hz.
/// A small UAV is heard out to about 350 m in a 5 m/s wind.
#[derive(Debug)]
pub struct Buoys {
    next: f64,
    pub sites: Vec<Position>,
}

impl Default for Buoys {
    fn default() -> Self {
        Buoys {
            next: 0.75,
            sites: (-2..=2)
                .map(|i| Position {
                    e_m: i as f64 * 1500.0,
                    n_m: 1500.0,
                    u_m: 0.0,
                })
                .collect(),
        }
    }
}

impl Buoys {
    pub fn sample(&mut self, world: &World, rng: &mut Rng, out: &mut Vec<Report>) {
        let t = world.t;
        if t < self.next {
            return;
        }
        self.next += 1.0;
        let nl = 45.0 + 1.5 * world.wind_mps;
        for (i, site) in self.sites.iter().enumerate() {
            for o in world.active() {
                let Some((f0, harmonics, sl)) = o.emissions.tonal else {
                    continue;
                };
                let r = o.pos.distance_m(site).max(1.0);
                let snr = sl - 20.0 * r.log10() - nl + 20.0 + rng.normal(1.5);
                if !rng.chance(logistic((snr - 6.0) / 1.5)) {
                    continue;
                }
                out.push(Report {
                    t,
                    latency_s: 0.5 + r / 343.0,
                    truth: Some(o.id),
                    reading: Reading::Acoustic(AcousticReport {
                        sensor: format!("buoy-{}", i + 1),
                        site: *site,
                        bearing_deg: (bearing(site, &o.pos) + rng.normal(5.0)).rem_euclid(360.0),
                        snr_db: snr,
                        fundamental_hz: f0 + rng.normal(2.0),
                        harmonics,
                    }),
                });
            }
        }
    }
}

// --- EO -------------------------------------------------------------------------------------

/// A UAV's gimballed EO camera, on only while the UAV is tasked and cued on a point.
///
/// Looks every 0.5 s; latency 0.2 s; sees objects within 1.5 km of the UAV and within
/// 400 m of the cue point, with probability 0.85. Classifier: a small UAV is `small_uav` with
/// probability 0.9 (likelihood 0.72–0.97), else `unknown`; a bird is mistaken for a
/// `small_uav` with probability 0.08 (likelihood 0.6–0.8); boats and aircraft are classed as
/// such. Geolocation noise 8 m + 1% of range (1σ), plus whatever error the UAV's own
/// navigation has (a spoofed GNSS shifts every geolocation by its offset).
pub const EO_PERIOD_S: f64 = 0.5;

pub fn eo_look(
    world: &World,
    camera: &str,
    true_pos: &Position,
    nav_error: (f64, f64),
    cue: &Position,
    rng: &mut Rng,
    out: &mut Vec<Report>,
) {
    let t = world.t;
    for o in world.active() {
        if o.kind == Kind::Spoofer {
            continue;
        }
        let r = o.pos.distance_m(true_pos);
        if r > 1500.0 || ground_range(&o.pos, cue) > 400.0 || !rng.chance(0.85) {
            continue;
        }
        let (class, likelihood) = match o.kind {
            Kind::Hostile | Kind::CivilianDrone => {
                if rng.chance(0.9) {
                    (EoClass::SmallUav, rng.uniform(0.72, 0.97))
                } else {
                    (EoClass::Unknown, rng.uniform(0.3, 0.6))
                }
            }
            Kind::Bird => {
                if rng.chance(0.08) {
                    (EoClass::SmallUav, rng.uniform(0.6, 0.8))
                } else {
                    (EoClass::Bird, rng.uniform(0.6, 0.9))
                }
            }
            Kind::Boat => (EoClass::Boat, rng.uniform(0.7, 0.95)),
            Kind::Manned => (EoClass::Aircraft, rng.uniform(0.8, 0.99)),
            Kind::Spoofer => continue,
        };
        let sigma = 8.0 + 0.01 * r;
        out.push(Report {
            t,
            latency_s: 0.2,
            truth: Some(o.id),
            reading: Reading::Eo(EoReport {
                sensor: format!("eo/{camera}"),
                platform: Position {
                    e_m: true_pos.e_m + nav_error.0,
                    n_m: true_pos.n_m + nav_error.1,
                    u_m: true_pos.u_m,
                },
                class,
                likelihood,
                geolocated: Position {
                    e_m: o.pos.e_m + nav_error.0 + rng.normal(sigma),
                    n_m: o.pos.n_m + nav_error.1 + rng.normal(sigma),
                    u_m: o.pos.u_m + rng.normal(sigma),
                },
            }),
        });
    }
}

/// Whether a sensor is in one of its dropout periods.
pub fn dropped(dropouts: &[(SensorName, f64, f64)], s: SensorName, t: f64) -> bool {
    dropouts.iter().any(|&(n, a, b)| n == s && t >= a && t < b)
}
