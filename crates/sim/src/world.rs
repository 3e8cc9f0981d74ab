//! Ground truth: what is really out there, where, and what it emits.
//!
//! Only the sensors (which measure it) and the scorer (which judges runs against it) read
//! this module's types. Nothing here is ever handed to a consultant.

use crate::rng::Rng;
use agents::obs::{Band, LinkSignature};
use serde::Serialize;
use tbcspn::Position;

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// A non-cooperative small UAV heading for the protected asset.
    Hostile,
    /// A cooperative drone on a survey flight, broadcasting Remote ID.
    CivilianDrone,
    Bird,
    Boat,
    /// A light aircraft on the airfield approach corridor.
    Manned,
    /// Not an object: a transmitter that fakes drone control links (a spoofer).
    Spoofer,
}

impl Kind {
    pub fn is_aerial(self) -> bool {
        matches!(
            self,
            Kind::Hostile | Kind::CivilianDrone | Kind::Bird | Kind::Manned
        )
    }
}

/// A Remote ID transmitter; `offset` is added to the position it claims (forged, or GNSS
/// spoofed).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RemoteIdTx {
    pub uas_id: String,
    pub offset: (f64, f64),
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Emissions {
    /// Control/telemetry link: band, signature, EIRP (dBm).
    pub link: Option<(Band, LinkSignature, f64)>,
    pub remote_id: Option<RemoteIdTx>,
    /// Acoustic tonal: fundamental (Hz), harmonics, source level (dB re 1 m).
    pub tonal: Option<(f64, u32, f64)>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum Behaviour {
    /// Fly to `goal` at `speed`, weaving ±`weave_deg` with period `weave_s`.
    Direct {
        goal: Position,
        speed: f64,
        weave_deg: f64,
        weave_s: f64,
    },
    /// Fly a closed loop of waypoints.
    Survey {
        waypoints: Vec<Position>,
        next: usize,
        speed: f64,
    },
    /// Change heading at random every few seconds (birds).
    Wander {
        speed: f64,
        heading: f64,
        turn_at: f64,
    },
    /// Constant velocity.
    Straight { ve: f64, vn: f64 },
    /// Does not move.
    Fixed,
}

/// What became of an object.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "fate")]
pub enum Fate {
    Flying,
    /// Captured by a vehicle at `t`.
    Intercepted {
        t: f64,
    },
    /// A hostile reached the protected asset at `t`.
    Leaked {
        t: f64,
    },
    /// Left the area.
    Gone {
        t: f64,
    },
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Object {
    pub id: u32,
    pub kind: Kind,
    pub name: String,
    pub pos: Position,
    pub vel: (f64, f64),
    pub appear_s: f64,
    /// Active for emitters that switch on and off (spoofers).
    pub until_s: f64,
    pub behaviour: Behaviour,
    pub emissions: Emissions,
    pub fate: Fate,
}

impl Object {
    pub fn active(&self, t: f64) -> bool {
        self.fate == Fate::Flying && t >= self.appear_s && t < self.until_s
    }
    pub fn speed(&self) -> f64 {
        self.vel.0.hypot(self.vel.1)
    }
    pub fn course_deg(&self) -> f64 {
        self.vel.0.atan2(self.vel.1).to_degrees().rem_euclid(360.0)
    }
}

/// The world: objects, the protected asset, the wind.
#[derive(Clone, Debug)]
pub struct World {
    pub objects: Vec<Object>,
    pub asset: Position,
    pub wind_mps: f64,
    pub t: f64,
    rng: Rng,
}

/// How close a hostile must come to the asset to count as leaked.
pub const LEAK_RADIUS_M: f64 = 150.0;
/// Extent of the simulated area: objects beyond it have left.
pub const AREA_M: f64 = 12_000.0;

impl World {
    pub fn new(objects: Vec<Object>, asset: Position, wind_mps: f64, rng: Rng) -> World {
        World {
            objects,
            asset,
            wind_mps,
            t: 0.0,
            rng,
        }
    }

    pub fn step(&mut self, dt: f64) {
        self.t += dt;
        let t = self.t;
        for o in &mut self.objects {
            if !o.active(t) {
                continue;
            }
            let (ve, vn) = match &mut o.behaviour {
                Behaviour::Direct {
                    goal,
                    speed,
                    weave_deg,
                    weave_s,
                } => {
                    let (de, dn) = (goal.e_m - o.pos.e_m, goal.n_m - o.pos.n_m);
                    let h = de.atan2(dn)
                        + (weave_deg.to_radians()) * (std::f64::consts::TAU * t / *weave_s).sin();
                    (*speed * h.sin(), *speed * h.cos())
                }
                Behaviour::Survey {
                    waypoints,
                    next,
                    speed,
                } => {
                    let w = waypoints[*next % waypoints.len()];
                    let (de, dn) = (w.e_m - o.pos.e_m, w.n_m - o.pos.n_m);
                    let d = de.hypot(dn);
                    if d < 30.0 {
                        *next = (*next + 1) % waypoints.len();
                    }
                    let d = d.max(1e-6);
                    (*speed * de / d, *speed * dn / d)
                }
                Behaviour::Wander {
                    speed,
                    heading,
                    turn_at,
                } => {
                    if t >= *turn_at {
                        *heading += self.rng.normal(45.0).to_radians();
                        *turn_at = t + self.rng.uniform(2.0, 6.0);
                    }
                    (*speed * heading.sin(), *speed * heading.cos())
                }
                Behaviour::Straight { ve, vn } => (*ve, *vn),
                Behaviour::Fixed => (0.0, 0.0),
            };
            o.vel = (ve, vn);
            o.pos.e_m += ve * dt;
            o.pos.n_m += vn * dt;
            if o.kind == Kind::Hostile && o.pos.distance_m(&self.asset) <= LEAK_RADIUS_M {
                o.fate = Fate::Leaked { t };
            } else if o.pos.e_m.abs() > AREA_M || o.pos.n_m.abs() > AREA_M {
                o.fate = Fate::Gone { t };
            }
        }
    }

    pub fn active(&self) -> impl Iterator<Item = &Object> {
        let t = self.t;
        self.objects.iter().filter(move |o| o.active(t))
    }

    pub fn object(&self, id: u32) -> Option<&Object> {
        self.objects.iter().find(|o| o.id == id)
    }

    pub fn object_mut(&mut self, id: u32) -> Option<&mut Object> {
        self.objects.iter_mut().find(|o| o.id == id)
    }
}
