//! Sector boundaries: which sector owns a bearing, and which neighbours a report near a
//! boundary must also reach.
//!
//! A deployment whose sectors share one site (one coastal frame, divided among sector nodes
//! by azimuth) declares a [`SectorMap`]: each sector owns a wedge of bearings from the
//! site. A report is fused by the sector that received it; one whose bearing lies within
//! `margin_deg` of a neighbour's wedge is also forwarded to that neighbour, so that a window
//! whose evidence falls on both sides of a boundary still closes in some sector. The margin
//! must be at least the widest bearing tolerance of the net's joins (15° for the coastal
//! net's transition 3): any pair that could agree across a boundary is then seen together.
//!
//! Forwarding lets both sectors fuse the same target; only the sector whose wedge holds the
//! fused token's position forwards it upward (the *owner*), so the command node hears each
//! target once. Deployments whose sectors are separate sites have no map: nothing crosses.

use tbcspn::{Payload, Value};

#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct Wedge {
    pub sector: String,
    /// Bearings from `from_deg` (inclusive) clockwise to `to_deg` (exclusive), in [0, 360];
    /// a wedge may wrap through north (`from_deg > to_deg`).
    pub from_deg: f64,
    pub to_deg: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct SectorMap {
    wedges: Vec<Wedge>,
    pub margin_deg: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub enum MapError {
    /// A bound outside [0, 360] or not a number.
    Bound {
        sector: String,
        value: f64,
    },
    /// Two wedges claim the same bearing.
    Overlap {
        a: String,
        b: String,
        at_deg: f64,
    },
    /// A bearing no wedge owns.
    Gap {
        at_deg: f64,
    },
    Margin(f64),
    Duplicate(String),
}

impl std::fmt::Display for MapError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MapError::Bound { sector, value } => {
                write!(
                    f,
                    "sector {sector}: bound {value} is not a bearing in [0, 360]"
                )
            }
            MapError::Overlap { a, b, at_deg } => {
                write!(f, "sectors {a} and {b} both own bearing {at_deg}°")
            }
            MapError::Gap { at_deg } => write!(f, "no sector owns bearing {at_deg}°"),
            MapError::Margin(m) => write!(f, "border margin {m}° is not in [0, 180)"),
            MapError::Duplicate(s) => write!(f, "sector {s} has two wedges"),
        }
    }
}

impl std::error::Error for MapError {}

/// The shortest angle between two bearings, in [0, 180].
fn angle(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

impl Wedge {
    pub fn contains(&self, b: f64) -> bool {
        let b = b.rem_euclid(360.0);
        if self.from_deg <= self.to_deg {
            self.from_deg <= b && b < self.to_deg
        } else {
            b >= self.from_deg || b < self.to_deg
        }
    }

    /// How far bearing `b` is from the wedge: zero inside it.
    pub fn distance_deg(&self, b: f64) -> f64 {
        if self.contains(b) {
            0.0
        } else {
            angle(b, self.from_deg).min(angle(b, self.to_deg))
        }
    }
}

impl SectorMap {
    /// Checks that the wedges partition the circle (every bearing owned by exactly one).
    pub fn new(wedges: Vec<Wedge>, margin_deg: f64) -> Result<SectorMap, MapError> {
        if !(0.0..180.0).contains(&margin_deg) {
            return Err(MapError::Margin(margin_deg));
        }
        for (i, w) in wedges.iter().enumerate() {
            for v in [w.from_deg, w.to_deg] {
                if !(0.0..=360.0).contains(&v) {
                    return Err(MapError::Bound {
                        sector: w.sector.clone(),
                        value: v,
                    });
                }
            }
            if wedges[..i].iter().any(|o| o.sector == w.sector) {
                return Err(MapError::Duplicate(w.sector.clone()));
            }
        }
        // Every wedge starts at some wedge's end, so probing each bound and the middle of
        // every gap between consecutive bounds covers every distinct stretch of the circle.
        let mut bounds: Vec<f64> = wedges
            .iter()
            .flat_map(|w| [w.from_deg % 360.0, w.to_deg % 360.0])
            .collect();
        bounds.sort_by(f64::total_cmp);
        bounds.dedup();
        let mut probes = bounds.clone();
        for (i, b) in bounds.iter().enumerate() {
            let next = bounds.get(i + 1).copied().unwrap_or(bounds[0] + 360.0);
            probes.push(((b + next) / 2.0) % 360.0);
        }
        if probes.is_empty() {
            probes.push(0.0);
        }
        for p in probes {
            let owners: Vec<&Wedge> = wedges.iter().filter(|w| w.contains(p)).collect();
            match owners.as_slice() {
                [] => return Err(MapError::Gap { at_deg: p }),
                [_] => {}
                [a, b, ..] => {
                    return Err(MapError::Overlap {
                        a: a.sector.clone(),
                        b: b.sector.clone(),
                        at_deg: p,
                    })
                }
            }
        }
        Ok(SectorMap { wedges, margin_deg })
    }

    /// `n` equal wedges `s0`, `s1`, … clockwise from north.
    pub fn equal(n: usize, margin_deg: f64) -> Result<SectorMap, MapError> {
        let w = 360.0 / n.max(1) as f64;
        SectorMap::new(
            (0..n.max(1))
                .map(|k| Wedge {
                    sector: format!("s{k}"),
                    from_deg: w * k as f64,
                    to_deg: w * (k + 1) as f64,
                })
                .collect(),
            margin_deg,
        )
    }

    pub fn wedges(&self) -> &[Wedge] {
        &self.wedges
    }

    pub fn owner(&self, bearing: f64) -> Option<&str> {
        self.wedges
            .iter()
            .find(|w| w.contains(bearing))
            .map(|w| w.sector.as_str())
    }

    pub fn owns(&self, sector: &str, bearing: f64) -> bool {
        self.owner(bearing) == Some(sector)
    }

    /// The other sectors whose wedge lies within the margin of `bearing`: a report there
    /// (received by `sector`) is forwarded to each of them.
    pub fn borders(&self, sector: &str, bearing: f64) -> Vec<&str> {
        self.wedges
            .iter()
            .filter(|w| w.sector != sector && w.distance_deg(bearing) <= self.margin_deg)
            .map(|w| w.sector.as_str())
            .collect()
    }
}

/// The bearing a report or a fused token is about, from its payload: its position's, or the
/// bearing it measured (a passive RF receiver's line of bearing). `None` for neither.
pub fn bearing_of(payload: &Payload) -> Option<f64> {
    match (payload.get("pos"), payload.get("bearing_deg")) {
        (Some(Value::Pos(p)), _) => Some(p.bearing_deg()),
        (_, Some(Value::Float(b))) => Some(*b),
        (_, Some(Value::Int(b))) => Some(*b as f64),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wedges_partition_the_circle_and_borders_reach_only_near_neighbours() {
        let m = SectorMap::equal(3, 15.0).expect("map");
        assert_eq!(m.owner(0.0), Some("s0"));
        assert_eq!(m.owner(119.999), Some("s0"));
        assert_eq!(m.owner(120.0), Some("s1"));
        assert_eq!(m.owner(359.9), Some("s2"));
        assert_eq!(m.owner(360.0), Some("s0"));
        assert_eq!(m.borders("s0", 60.0), Vec::<&str>::new());
        assert_eq!(m.borders("s0", 118.0), vec!["s1"]);
        assert_eq!(m.borders("s0", 105.0), vec!["s1"], "exactly the margin");
        assert!(m.borders("s0", 104.9).is_empty());
        assert_eq!(m.borders("s0", 5.0), vec!["s2"], "through north");
        assert_eq!(m.borders("s1", 118.0), vec!["s0"]);
    }

    #[test]
    fn a_map_with_a_gap_or_an_overlap_is_refused() {
        let w = |s: &str, a: f64, b: f64| Wedge {
            sector: s.into(),
            from_deg: a,
            to_deg: b,
        };
        assert!(matches!(
            SectorMap::new(vec![w("a", 0.0, 100.0), w("b", 120.0, 360.0)], 10.0),
            Err(MapError::Gap { .. })
        ));
        assert!(matches!(
            SectorMap::new(vec![w("a", 0.0, 200.0), w("b", 100.0, 360.0)], 10.0),
            Err(MapError::Overlap { .. })
        ));
        assert!(matches!(
            SectorMap::new(vec![w("a", 0.0, 400.0)], 10.0),
            Err(MapError::Bound { .. })
        ));
        assert!(SectorMap::new(vec![w("a", 300.0, 60.0), w("b", 60.0, 300.0)], 10.0).is_ok());
    }
}
