//! WGS-84 to the local metric frame of the coordination site (east, north, up), for the
//! bridges whose wire formats speak latitude and longitude.
//!
//! A local tangent plane by the meridional and parallel radii at the origin
//! (metres per degree: 111132.92 − 559.82 cos 2φ + 1.175 cos 4φ north, 111412.84 cos φ −
//! 93.5 cos 3φ east). Over the 10 km of a coastal perimeter the flattening error is below
//! 10 m, under the sensors' own errors; beyond that, use a proper projection.

use serde::Serialize;
use tbcspn::Position;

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
