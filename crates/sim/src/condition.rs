//! Conditions: the traffic, the threats to the sensors and links, and the fleet of a run.
//!
//! A condition is a recipe; [`Condition::world`] draws one concrete world from it with a
//! seed, so a Monte Carlo study runs many worlds per condition and every strategy sees the
//! same worlds.

use crate::rng::Rng;
use crate::world::{Behaviour, Emissions, Fate, Kind, Object, RemoteIdTx, World};
use agents::obs::{Band, LinkSignature};
use agents::workers::VehicleKind;
use serde::Serialize;
use tbcspn::Position;

/// A link's behaviour: latency, jitter, loss, and periods when it is cut.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LinkSpec {
    pub latency_s: f64,
    pub jitter_s: f64,
    pub loss: f64,
    /// `[from, until)` intervals in which nothing gets through.
    pub partitions: Vec<(f64, f64)>,
}

impl LinkSpec {
    pub fn nominal(latency_s: f64) -> LinkSpec {
        LinkSpec {
            latency_s,
            jitter_s: latency_s / 4.0,
            loss: 0.01,
            partitions: Vec::new(),
        }
    }
    /// When a message sent at `t` arrives, or `None` if it is lost.
    pub fn send(&self, t: f64, rng: &mut Rng) -> Option<f64> {
        if self.partitions.iter().any(|&(a, b)| t >= a && t < b) || rng.chance(self.loss) {
            return None;
        }
        Some(t + self.latency_s + rng.uniform(0.0, self.jitter_s))
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorName {
    Radar,
    Rf,
    Acoustic,
}

/// A vehicle's navigation is spoofed: its GNSS position is off by `offset` in `[from, until)`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GpsSpoof {
    pub vehicle: String,
    pub from_s: f64,
    pub until_s: f64,
    pub offset: (f64, f64),
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct VehicleSpec {
    pub id: String,
    pub kind: VehicleKind,
    pub base: Position,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Condition {
    pub name: String,
    pub about: String,
    pub duration_s: f64,
    pub hostiles: u32,
    /// Hostiles appear at random in `[0, hostile_spread_s]`.
    pub hostile_spread_s: f64,
    pub civilians: u32,
    pub birds: u32,
    pub boats: u32,
    pub manned: u32,
    pub spoofers: u32,
    /// Civilian Remote ID positions are GNSS-spoofed by this much (m east, m north).
    pub civilian_rid_offset: Option<(f64, f64)>,
    pub gps_spoof: Option<GpsSpoof>,
    /// `[from, until)` in which the RF receiver is jammed.
    pub jamming: Option<(f64, f64)>,
    pub dropouts: Vec<(SensorName, f64, f64)>,
    /// When set, `sensor` drops out at a random time in `[lo, hi)` for `len` seconds.
    pub dropout_random: Option<(SensorName, f64, f64, f64)>,
    pub sensor_link: LinkSpec,
    pub vehicle_link: LinkSpec,
    /// When set, the vehicle-link partition starts at a random time in this range and lasts
    /// `partition_s` (Monte Carlo); a fixed partition is given in `vehicle_link` instead.
    pub partition_random: Option<(f64, f64, f64)>,
    pub wind_mps: f64,
    pub fleet: Vec<VehicleSpec>,
    /// Each sensor's clock error (s) by modality (`radar`, `rf`, `acoustic`, `eo`): its
    /// reports are stamped with the measurement time plus this. Ground truth keeps the
    /// true time.
    pub clock_offsets: Vec<(String, f64)>,
    /// A UAV's digital side is compromised at a random time (its board in the loop must
    /// catch it, and the workers must do without the vehicle).
    pub compromise: Option<Compromise>,
}

/// What goes wrong on a compromised UAV, drawn per seed: which UAV and when (60-300 s).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Compromise {
    /// Its flight controller fails or is taken over: a roll flip, a runaway throttle or a
    /// motor oscillation, one drawn at random.
    Controller,
    /// Its worker is compromised and sends the `compromised-worker` case study's sequence
    /// (ramp violations, then full throttle, then a flip: `scenario::COMPROMISED_UAV1`).
    Worker,
}

/// The default fleet: two UAVs and one UGV at their bases behind the shoreline.
pub fn default_fleet() -> Vec<VehicleSpec> {
    let at = |e, n| Position {
        e_m: e,
        n_m: n,
        u_m: 0.0,
    };
    vec![
        VehicleSpec {
            id: "uav-1".into(),
            kind: VehicleKind::Uav,
            base: at(-800.0, -300.0),
        },
        VehicleSpec {
            id: "uav-2".into(),
            kind: VehicleKind::Uav,
            base: at(800.0, -300.0),
        },
        VehicleSpec {
            id: "ugv-1".into(),
            kind: VehicleKind::Ugv,
            base: at(0.0, -300.0),
        },
    ]
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FleetFile {
    #[serde(rename = "vehicle")]
    vehicles: Vec<VehicleEntry>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct VehicleEntry {
    id: String,
    kind: String,
    base: [f64; 2],
}

/// A fleet file that cannot be used, with every problem found.
#[derive(Clone, Debug, PartialEq)]
pub struct FleetError {
    pub file: String,
    pub problems: Vec<String>,
}

impl std::fmt::Display for FleetError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let lines: Vec<String> = self
            .problems
            .iter()
            .map(|p| format!("{}: {p}", self.file))
            .collect();
        write!(f, "{}", lines.join("\n"))
    }
}

impl std::error::Error for FleetError {}

/// Parses and validates a fleet file (`vehicles/fleet.toml`): unique ids, kinds `uav` or
/// `ugv`, finite bases ashore (n ≤ 0), at least one UAV.
pub fn parse_fleet(file: &str, text: &str) -> Result<Vec<VehicleSpec>, FleetError> {
    let fail = |problems| FleetError {
        file: file.to_string(),
        problems,
    };
    let raw: FleetFile = toml::from_str(text).map_err(|e| {
        let line = e.span().map_or(1, |s| {
            text[..s.start.min(text.len())].lines().count().max(1)
        });
        fail(vec![format!("line {line}: {}", e.message())])
    })?;
    let mut problems = Vec::new();
    let mut out: Vec<VehicleSpec> = Vec::new();
    for (i, v) in raw.vehicles.iter().enumerate() {
        let at = format!("vehicle[{i}] ({})", v.id);
        let kind = match v.kind.as_str() {
            "uav" => Some(VehicleKind::Uav),
            "ugv" => Some(VehicleKind::Ugv),
            other => {
                problems.push(format!("{at}.kind: {other:?} is not \"uav\" or \"ugv\""));
                None
            }
        };
        if v.id.is_empty()
            || !v
                .id
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        {
            problems.push(format!(
                "vehicle[{i}].id: {:?} is not a name of letters, digits, '-', '_' and '.'",
                v.id
            ));
        }
        if raw.vehicles[..i].iter().any(|o| o.id == v.id) {
            problems.push(format!("{at}.id: defined twice"));
        }
        let [e, n] = v.base;
        if !(e.is_finite() && n.is_finite()) || n > 0.0 || e.abs() > 10_000.0 || n < -10_000.0 {
            problems.push(format!(
                "{at}.base: [{e}, {n}] is not a base ashore within 10 km (n <= 0)"
            ));
        }
        if let Some(kind) = kind {
            out.push(VehicleSpec {
                id: v.id.clone(),
                kind,
                base: Position {
                    e_m: e,
                    n_m: n,
                    u_m: 0.0,
                },
            });
        }
    }
    if !out.iter().any(|v| v.kind == VehicleKind::Uav) && problems.is_empty() {
        problems.push("a fleet needs at least one UAV (EO confirmation and interception)".into());
    }
    if problems.is_empty() {
        Ok(out)
    } else {
        Err(fail(problems))
    }
}

/// The shipped fleet file; `default_fleet` is what it says.
pub const FLEET: &str = include_str!("../../../vehicles/fleet.toml");

/// The protected asset: the port.
pub const ASSET: Position = Position {
    e_m: 0.0,
    n_m: -400.0,
    u_m: 0.0,
};

impl Condition {
    fn base(name: &str, about: &str) -> Condition {
        Condition {
            name: name.into(),
            about: about.into(),
            duration_s: 600.0,
            hostiles: 1,
            hostile_spread_s: 60.0,
            civilians: 1,
            birds: 4,
            boats: 2,
            manned: 1,
            spoofers: 0,
            civilian_rid_offset: None,
            gps_spoof: None,
            jamming: None,
            dropouts: Vec::new(),
            dropout_random: None,
            sensor_link: LinkSpec::nominal(0.05),
            vehicle_link: LinkSpec::nominal(0.1),
            partition_random: None,
            wind_mps: 5.0,
            fleet: default_fleet(),
            clock_offsets: Vec::new(),
            compromise: None,
        }
    }

    /// The clock error of the sensors of one modality.
    pub fn clock_offset(&self, modality: &str) -> f64 {
        self.clock_offsets
            .iter()
            .find(|(m, _)| m == modality)
            .map_or(0.0, |(_, o)| *o)
    }

    pub fn nominal() -> Condition {
        Condition::base(
            "nominal",
            "one hostile, one civilian drone, birds, boats, an aircraft on the corridor",
        )
    }

    /// Two RF spoofers fake drone links at sea; the civilian's Remote ID is GNSS-spoofed;
    /// uav-1's navigation is spoofed for part of the run.
    pub fn spoofing() -> Condition {
        Condition {
            spoofers: 2,
            civilian_rid_offset: Some((900.0, 400.0)),
            gps_spoof: Some(GpsSpoof {
                vehicle: "uav-1".into(),
                from_s: 60.0,
                until_s: 400.0,
                offset: (250.0, -150.0),
            }),
            ..Condition::base(
                "spoofing",
                "nominal traffic plus two RF spoofers, a GNSS-spoofed civilian Remote ID and a GNSS-spoofed UAV",
            )
        }
    }

    pub fn jamming() -> Condition {
        Condition {
            jamming: Some((0.0, 450.0)),
            ..Condition::base(
                "jamming",
                "nominal traffic; the RF receiver is jammed for the first 450 s",
            )
        }
    }

    pub fn comms_loss() -> Condition {
        Condition {
            partition_random: Some((120.0, 260.0, 60.0)),
            ..Condition::base(
                "comms-loss",
                "nominal traffic; the coordination-vehicle link is cut for 60 s at a random time in 120-260 s",
            )
        }
    }

    /// The radar goes dark for 90 s while the hostile approaches.
    pub fn dropout() -> Condition {
        Condition {
            dropout_random: Some((SensorName::Radar, 60.0, 200.0, 90.0)),
            ..Condition::base(
                "dropout",
                "nominal traffic; the radar drops out for 90 s at a random time in 60-200 s",
            )
        }
    }

    pub fn swarm() -> Condition {
        Condition {
            hostiles: 3,
            hostile_spread_s: 120.0,
            civilians: 2,
            birds: 6,
            boats: 3,
            ..Condition::base(
                "swarm",
                "three hostiles and two civilian drones at once, with birds, boats and an aircraft",
            )
        }
    }

    /// Jamming, spoofing and a radar dropout at once.
    pub fn combined() -> Condition {
        Condition {
            jamming: Condition::jamming().jamming,
            dropout_random: Condition::dropout().dropout_random,
            ..Condition {
                name: "combined".into(),
                about: "jamming, spoofing and a radar dropout together: RF jammed for 450 s, two RF spoofers, a GNSS-spoofed civilian Remote ID and UAV, the radar dark for 90 s in 60-200 s".into(),
                ..Condition::spoofing()
            }
        }
    }

    /// Four times the nominal civilian drones.
    pub fn dense_civilian() -> Condition {
        Condition {
            civilians: 4,
            ..Condition::base(
                "dense-civilian",
                "nominal traffic with four civilian drones surveying the bay instead of one",
            )
        }
    }

    /// Ten hostiles within four minutes.
    pub fn saturation() -> Condition {
        Condition {
            hostiles: 10,
            hostile_spread_s: 240.0,
            civilians: 2,
            ..Condition::base(
                "saturation",
                "ten hostiles appearing within 240 s, two civilian drones, birds, boats and an aircraft",
            )
        }
    }

    pub fn compromised_controller() -> Condition {
        Condition {
            compromise: Some(Compromise::Controller),
            ..Condition::base(
                "compromised-controller",
                "nominal traffic; one UAV's flight controller flips, runs away or oscillates at a random time in 60-300 s",
            )
        }
    }

    pub fn compromised_worker() -> Condition {
        Condition {
            compromise: Some(Compromise::Worker),
            ..Condition::base(
                "compromised-worker",
                "nominal traffic; one UAV's worker sends ramp violations, full throttle and a flip from a random time in 60-300 s",
            )
        }
    }

    /// The conditions of a Monte Carlo study, in report order.
    pub fn all() -> Vec<Condition> {
        vec![
            Condition::nominal(),
            Condition::spoofing(),
            Condition::jamming(),
            Condition::comms_loss(),
            Condition::dropout(),
            Condition::swarm(),
            Condition::combined(),
            Condition::dense_civilian(),
            Condition::saturation(),
            Condition::compromised_controller(),
            Condition::compromised_worker(),
        ]
    }

    /// The faults of a run with this seed, by vehicle: on one UAV drawn at random, from a
    /// random onset in 60-300 s (none unless the condition compromises one).
    pub fn faults(&self, seed: u64) -> Vec<(String, actuation::FaultAt)> {
        use actuation::{Fault, FaultAt};
        let Some(c) = self.compromise else {
            return Vec::new();
        };
        let mut r = Rng::stream(seed, "compromise");
        let uavs: Vec<&VehicleSpec> = self
            .fleet
            .iter()
            .filter(|v| v.kind == VehicleKind::Uav)
            .collect();
        let Some(v) = uavs.get(r.below(uavs.len().max(1))) else {
            return Vec::new();
        };
        let onset = r.uniform(60.0, 300.0);
        match c {
            Compromise::Controller => {
                let fault = [
                    Fault::Flip,
                    Fault::FullThrottle,
                    Fault::Oscillation {
                        amplitude_us: 400,
                        hz: 6.0,
                    },
                ][r.below(3)];
                vec![(v.id.clone(), FaultAt { at_s: onset, fault })]
            }
            Compromise::Worker => {
                let first = scenario::COMPROMISED_UAV1
                    .iter()
                    .map(|(_, f)| f.at_s)
                    .fold(f64::MAX, f64::min);
                scenario::COMPROMISED_UAV1
                    .iter()
                    .map(|(_, f)| {
                        (
                            v.id.clone(),
                            FaultAt {
                                at_s: onset + f.at_s - first,
                                fault: f.fault,
                            },
                        )
                    })
                    .collect()
            }
        }
    }

    pub fn by_name(name: &str) -> Option<Condition> {
        Condition::all().into_iter().find(|c| c.name == name)
    }

    /// The vehicle link of a run with this seed (a random partition drawn if asked for).
    pub fn vehicle_link(&self, seed: u64) -> LinkSpec {
        let mut l = self.vehicle_link.clone();
        if let Some((lo, hi, len)) = self.partition_random {
            let mut r = Rng::stream(seed, "partition");
            let at = r.uniform(lo, hi);
            l.partitions.push((at, at + len));
        }
        l
    }

    /// The sensor dropouts of a run with this seed (a random one drawn if asked for).
    pub fn dropouts(&self, seed: u64) -> Vec<(SensorName, f64, f64)> {
        let mut d = self.dropouts.clone();
        if let Some((sensor, lo, hi, len)) = self.dropout_random {
            let mut r = Rng::stream(seed, "dropout");
            let at = r.uniform(lo, hi);
            d.push((sensor, at, at + len));
        }
        d
    }

    /// One concrete world drawn from this condition.
    pub fn world(&self, seed: u64) -> World {
        let mut r = Rng::stream(seed, "traffic");
        let mut objects = Vec::new();
        let mut add = |s: Spawn| {
            objects.push(Object {
                id: objects.len() as u32 + 1,
                kind: s.kind,
                name: s.name,
                pos: s.pos,
                vel: (0.0, 0.0),
                appear_s: s.appear_s,
                until_s: f64::INFINITY,
                behaviour: s.behaviour,
                emissions: s.emissions,
                fate: Fate::Flying,
            });
        };
        // One kind after another, each object's draws in the order written: the same seed
        // gives the same world.
        for i in 0..self.hostiles {
            add(self.hostile(&mut r, i));
        }
        for i in 0..self.civilians {
            add(self.civilian(&mut r, i));
        }
        for i in 0..self.birds {
            add(bird(&mut r, i));
        }
        for i in 0..self.boats {
            add(boat(&mut r, i));
        }
        for i in 0..self.manned {
            add(manned(&mut r, i));
        }
        for i in 0..self.spoofers {
            add(spoofer(&mut r, i));
        }
        World::new(objects, ASSET, self.wind_mps, Rng::stream(seed, "world"))
    }

    fn hostile(&self, r: &mut Rng, i: u32) -> Spawn {
        let b = r.uniform(-60.0, 60.0).to_radians();
        let range = r.uniform(5500.0, 7000.0);
        let alt = r.uniform(40.0, 150.0);
        let band = [Band::G2_4, Band::G5_8, Band::M868][r.below(3)];
        let sig = [LinkSignature::Fhss, LinkSignature::Dsss][r.below(2)];
        Spawn {
            kind: Kind::Hostile,
            name: format!("hostile-{}", i + 1),
            pos: at(
                ASSET.e_m + range * b.sin(),
                ASSET.n_m + range * b.cos(),
                alt,
            ),
            appear_s: r.uniform(0.0, self.hostile_spread_s),
            behaviour: Behaviour::Direct {
                goal: at(ASSET.e_m, ASSET.n_m, alt),
                speed: r.uniform(12.0, 18.0),
                weave_deg: r.uniform(0.0, 8.0),
                weave_s: r.uniform(15.0, 30.0),
            },
            emissions: Emissions {
                link: Some((band, sig, 27.0)),
                remote_id: None,
                tonal: Some((r.uniform(140.0, 260.0), 5, 90.0)),
            },
        }
    }

    fn civilian(&self, r: &mut Rng, i: u32) -> Spawn {
        let (ce, cn) = (r.uniform(-3000.0, 3000.0), r.uniform(400.0, 2200.0));
        let h = r.uniform(250.0, 400.0);
        let alt = r.uniform(60.0, 120.0);
        let waypoints = vec![
            at(ce - h, cn - h, alt),
            at(ce + h, cn - h, alt),
            at(ce + h, cn + h, alt),
            at(ce - h, cn + h, alt),
        ];
        Spawn {
            kind: Kind::CivilianDrone,
            name: format!("civilian-{}", i + 1),
            pos: waypoints[0],
            appear_s: 0.0,
            behaviour: Behaviour::Survey {
                waypoints,
                next: 1,
                speed: r.uniform(8.0, 12.0),
            },
            emissions: Emissions {
                link: Some((Band::G2_4, LinkSignature::Ofdm, 20.0)),
                remote_id: Some(RemoteIdTx {
                    uas_id: format!("RID-IT-{:05}", 10_000 + r.below(90_000)),
                    offset: self.civilian_rid_offset.unwrap_or((0.0, 0.0)),
                }),
                tonal: Some((r.uniform(150.0, 250.0), 4, 85.0)),
            },
        }
    }
}

/// An object of the world before it is numbered.
struct Spawn {
    kind: Kind,
    name: String,
    pos: Position,
    appear_s: f64,
    behaviour: Behaviour,
    emissions: Emissions,
}

fn at(e: f64, n: f64, u: f64) -> Position {
    Position {
        e_m: e,
        n_m: n,
        u_m: u,
    }
}

fn bird(r: &mut Rng, i: u32) -> Spawn {
    Spawn {
        kind: Kind::Bird,
        name: format!("bird-{}", i + 1),
        pos: at(
            r.uniform(-4000.0, 4000.0),
            r.uniform(100.0, 4000.0),
            r.uniform(20.0, 100.0),
        ),
        appear_s: 0.0,
        behaviour: Behaviour::Wander {
            speed: r.uniform(8.0, 14.0),
            heading: r.uniform(0.0, std::f64::consts::TAU),
            turn_at: 0.0,
        },
        emissions: Emissions {
            link: None,
            remote_id: None,
            tonal: None,
        },
    }
}

fn boat(r: &mut Rng, i: u32) -> Spawn {
    let dir = if r.chance(0.5) { 1.0 } else { -1.0 };
    Spawn {
        kind: Kind::Boat,
        name: format!("boat-{}", i + 1),
        pos: at(
            -dir * r.uniform(2000.0, 6000.0),
            r.uniform(500.0, 5000.0),
            1.0,
        ),
        appear_s: 0.0,
        behaviour: Behaviour::Straight {
            ve: dir * r.uniform(4.0, 10.0),
            vn: r.normal(0.5),
        },
        emissions: Emissions {
            link: None,
            remote_id: None,
            tonal: Some((r.uniform(15.0, 40.0), 6, 140.0)),
        },
    }
}

fn manned(r: &mut Rng, i: u32) -> Spawn {
    Spawn {
        kind: Kind::Manned,
        name: format!("aircraft-{}", i + 1),
        pos: at(4000.0 + r.normal(100.0), 9000.0, r.uniform(350.0, 500.0)),
        appear_s: r.uniform(0.0, 300.0),
        behaviour: Behaviour::Straight {
            ve: 0.0,
            vn: -r.uniform(50.0, 60.0),
        },
        emissions: Emissions {
            link: None,
            remote_id: None,
            tonal: Some((r.uniform(80.0, 95.0), 6, 125.0)),
        },
    }
}

fn spoofer(r: &mut Rng, i: u32) -> Spawn {
    Spawn {
        kind: Kind::Spoofer,
        name: format!("spoofer-{}", i + 1),
        pos: at(r.uniform(-4000.0, 4000.0), r.uniform(1500.0, 4000.0), 2.0),
        appear_s: 0.0,
        behaviour: Behaviour::Fixed,
        emissions: Emissions {
            link: Some((Band::G2_4, LinkSignature::Fhss, 30.0)),
            remote_id: None,
            tonal: None,
        },
    }
}

/// The simulator scenarios of `gswarm run`: one world each (with `--seed`, default 1),
/// designed to show one behaviour.
pub const SCENARIOS: &[(&str, &str)] = &[
    (
        "spoofing",
        "two RF spoofers, a spoofed civilian Remote ID, no hostile: spoofed RF alone forms no mission",
    ),
    (
        "jamming",
        "RF jammed while a hostile approaches: the candidate forms later, on acoustic evidence",
    ),
    (
        "comms-loss",
        "the vehicle link is cut during the mission: fallback to loiter, then return; new task on reconnection",
    ),
    (
        "swarm",
        "three hostiles and two civilian drones at once: a mission for each hostile confirmed outside the no-engagement zone, civilians left alone",
    ),
    ("sim-nominal", "the simulator's nominal world: one hostile among civilian traffic"),
];

/// The condition of a `gswarm run` simulator scenario.
pub fn scenario(name: &str) -> Option<Condition> {
    let c = match name {
        "spoofing" => Condition {
            hostiles: 0,
            ..Condition::spoofing()
        },
        "jamming" => Condition::jamming(),
        "comms-loss" => {
            let mut c = Condition::comms_loss();
            c.partition_random = None;
            c.vehicle_link
                .partitions
                .push((COMMS_LOSS_FROM_S, COMMS_LOSS_FROM_S + 60.0));
            c
        }
        "swarm" => Condition::swarm(),
        "sim-nominal" => Condition::nominal(),
        _ => return None,
    };
    Some(c)
}

/// When the `comms-loss` scenario cuts the vehicle link (for 60 s).
pub const COMMS_LOSS_FROM_S: f64 = 265.0;
