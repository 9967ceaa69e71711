//! Local NED ↔ WGS-84 geodetic coordinates around a home point.
//!
//! Exact conversions through Earth-centred, Earth-fixed (ECEF) coordinates, so the error is
//! that of floating point (well under a millimetre at 10 km), not of a flat-Earth
//! approximation. NED here is the tangent plane at home: "down" is along home's normal.

use nalgebra::{Matrix3, Vector3};

/// WGS-84 semi-major axis (m).
const WGS84_A: f64 = 6_378_137.0;
/// WGS-84 flattening.
const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// A geodetic position: latitude and longitude in degrees, altitude in metres above the
/// WGS-84 ellipsoid (the simulator treats it as MSL; no geoid model is applied).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoPoint {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

fn e2() -> f64 {
    WGS84_F * (2.0 - WGS84_F)
}

/// Geodetic → ECEF (m).
pub fn geodetic_to_ecef(p: &GeoPoint) -> Vector3<f64> {
    let (slat, clat) = p.lat_deg.to_radians().sin_cos();
    let (slon, clon) = p.lon_deg.to_radians().sin_cos();
    let n = WGS84_A / (1.0 - e2() * slat * slat).sqrt();
    Vector3::new(
        (n + p.alt_m) * clat * clon,
        (n + p.alt_m) * clat * slon,
        (n * (1.0 - e2()) + p.alt_m) * slat,
    )
}

/// ECEF (m) → geodetic, by Bowring's iteration (converges to below a micrometre in three
/// passes anywhere outside the Earth's centre).
pub fn ecef_to_geodetic(x: &Vector3<f64>) -> GeoPoint {
    let e2 = e2();
    let lon = x.y.atan2(x.x);
    let p = (x.x * x.x + x.y * x.y).sqrt();
    let mut lat = x.z.atan2(p * (1.0 - e2));
    let mut alt = 0.0;
    for _ in 0..5 {
        let slat = lat.sin();
        let n = WGS84_A / (1.0 - e2 * slat * slat).sqrt();
        alt = if lat.cos().abs() > 1e-6 {
            p / lat.cos() - n
        } else {
            x.z.abs() / slat.abs() - n * (1.0 - e2)
        };
        lat = x.z.atan2(p * (1.0 - e2 * n / (n + alt)));
    }
    GeoPoint {
        lat_deg: lat.to_degrees(),
        lon_deg: lon.to_degrees(),
        alt_m: alt,
    }
}

/// The local NED frame at a home point.
#[derive(Debug, Clone, Copy)]
pub struct LocalFrame {
    pub home: GeoPoint,
    home_ecef: Vector3<f64>,
    /// Rows are the N, E, D unit vectors in ECEF: `ned = ecef_to_ned · (x − x_home)`.
    ecef_to_ned: Matrix3<f64>,
}

impl LocalFrame {
    pub fn new(home: GeoPoint) -> Self {
        let (slat, clat) = home.lat_deg.to_radians().sin_cos();
        let (slon, clon) = home.lon_deg.to_radians().sin_cos();
        let ecef_to_ned = Matrix3::new(
            -slat * clon,
            -slat * slon,
            clat,
            -slon,
            clon,
            0.0,
            -clat * clon,
            -clat * slon,
            -slat,
        );
        Self {
            home,
            home_ecef: geodetic_to_ecef(&home),
            ecef_to_ned,
        }
    }

    /// NED offset from home (m) → geodetic position.
    pub fn ned_to_geo(&self, ned: &Vector3<f64>) -> GeoPoint {
        ecef_to_geodetic(&(self.home_ecef + self.ecef_to_ned.transpose() * ned))
    }

    /// Geodetic position → NED offset from home (m).
    pub fn geo_to_ned(&self, p: &GeoPoint) -> Vector3<f64> {
        self.ecef_to_ned * (geodetic_to_ecef(p) - self.home_ecef)
    }
}
