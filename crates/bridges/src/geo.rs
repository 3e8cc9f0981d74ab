//! WGS-84 to the local metric frame of the coordination site (east, north, up), for the
//! bridges whose wire formats speak latitude and longitude.
//!
//! A local tangent plane by the meridional and parallel radii at the origin
//! (metres per degree: 111132.92 − 559.82 cos 2φ + 1.175 cos 4φ north, 111412.84 cos φ −
//! 93.5 cos 3φ east). Over the 10 km of a coastal perimeter the flattening error is below
//! 10 m, under the sensors' own errors; beyond that, use a proper projection.

use serde::Serialize;
use tbcspn::Position;

/// The coastal case study's frame: the coordination site (radar, RF receiver) at the origin.
pub const COASTAL: LocalFrame = LocalFrame {
    lat0_deg: 43.70,
    lon0_deg: 10.30,
    alt0_m: 0.0,
};

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LocalFrame {
    pub lat0_deg: f64,
    pub lon0_deg: f64,
    pub alt0_m: f64,
}

impl LocalFrame {
    fn scale(&self) -> (f64, f64) {
        let p = self.lat0_deg.to_radians();
        let north = 111_132.92 - 559.82 * (2.0 * p).cos() + 1.175 * (4.0 * p).cos();
        let east = 111_412.84 * p.cos() - 93.5 * (3.0 * p).cos();
        (north, east)
    }
    pub fn to_local(&self, lat_deg: f64, lon_deg: f64, alt_m: f64) -> Position {
        let (n, e) = self.scale();
        Position {
            e_m: (lon_deg - self.lon0_deg) * e,
            n_m: (lat_deg - self.lat0_deg) * n,
            u_m: alt_m - self.alt0_m,
        }
    }
    pub fn to_geo(&self, p: &Position) -> (f64, f64, f64) {
        let (n, e) = self.scale();
        (
            self.lat0_deg + p.n_m / n,
            self.lon0_deg + p.e_m / e,
            p.u_m + self.alt0_m,
        )
    }
}

/// WGS84's semi-major axis (m) and first eccentricity squared.
const WGS84_A: f64 = 6_378_137.0;
const WGS84_E2: f64 = 6.694_379_990_141_317e-3;

fn ecef(lat_deg: f64, lon_deg: f64, h: f64) -> [f64; 3] {
    let (p, l) = (lat_deg.to_radians(), lon_deg.to_radians());
    let n = WGS84_A / (1.0 - WGS84_E2 * p.sin().powi(2)).sqrt();
    [
        (n + h) * p.cos() * l.cos(),
        (n + h) * p.cos() * l.sin(),
        (n * (1.0 - WGS84_E2) + h) * p.sin(),
    ]
}

/// A position east, north, up of `frame`'s origin (metres, on the origin's tangent plane)
/// as WGS84 latitude, longitude (degrees) and height above the ellipsoid (metres), exactly:
/// through Earth-centred coordinates, latitude found by iteration to below a micrometre.
/// Finite for every finite position, over a pole and at the Earth's centre too: the latitude
/// step is `atan2(z + e²N sin φ, r)` and the height `r cos φ + z sin φ − a²/N`, which divide
/// by nothing that can vanish (the earlier `r / cos φ − N` and `N / (N + h)` gave NaN at the
/// centre, and over a pole).
pub fn enu_to_geodetic(frame: &LocalFrame, p: &Position) -> (f64, f64, f64) {
    let o = ecef(frame.lat0_deg, frame.lon0_deg, frame.alt0_m);
    let (sp, cp) = frame.lat0_deg.to_radians().sin_cos();
    let (sl, cl) = frame.lon0_deg.to_radians().sin_cos();
    let (e, n, u) = (p.e_m, p.n_m, p.u_m);
    let x = o[0] - sl * e - sp * cl * n + cp * cl * u;
    let y = o[1] + cl * e - sp * sl * n + cp * sl * u;
    let z = o[2] + cp * n + sp * u;
    let lon = y.atan2(x);
    let r = x.hypot(y);
    let radius = |lat: f64| WGS84_A / (1.0 - WGS84_E2 * lat.sin().powi(2)).sqrt();
    // Each step shrinks the error by about e²·a/(distance from the centre): at the surface
    // by 0.0067, so twelve take it far below a micrometre. Deep inside the Earth (which the
    // engine refuses: `Position::DEPTH_MAX_M`) it may not converge, and stays finite.
    let mut lat = z.atan2(r * (1.0 - WGS84_E2));
    for _ in 0..12 {
        lat = (z + WGS84_E2 * radius(lat) * lat.sin()).atan2(r);
    }
    let (s, c) = lat.sin_cos();
    let h = r * c + z * s - WGS84_A * WGS84_A / radius(lat);
    (lat.to_degrees(), lon.to_degrees(), h)
}
