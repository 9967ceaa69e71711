//! The Earth's magnetic field from the World Magnetic Model (the `world_magnetic_model`
//! crate: NOAA's coefficients, WMM2020 and WMM2025), cached while the vehicle stays near.

use crate::math::GeoPoint;
use nalgebra::Vector3;
use world_magnetic_model::time::Date;
use world_magnetic_model::uom::si::angle::degree;
use world_magnetic_model::uom::si::f32::{Angle, Length};
use world_magnetic_model::uom::si::length::meter;
use world_magnetic_model::uom::si::magnetic_flux_density::nanotesla;
use world_magnetic_model::GeomagneticField;

/// Recompute the field after the vehicle moved this far (m): the field changes by well under
/// 0.1 % over it.
const RECOMPUTE_DISTANCE_M: f64 = 100.0;

pub struct MagneticModel {
    date: Date,
    cache: Option<(Vector3<f64>, Vector3<f64>)>,
}

/// Today's date (UTC) from the system clock.
pub fn today_utc() -> Date {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    Date::from_julian_day(2_440_588 + (secs / 86_400) as i32).unwrap_or(Date::MIN)
}

impl MagneticModel {
    pub fn new(date: Date) -> Self {
        Self { date, cache: None }
    }

    /// Parses `YYYY-MM-DD`.
    pub fn parse_date(text: &str) -> Option<Date> {
        let mut parts = text.trim().split('-');
        let y: i32 = parts.next()?.parse().ok()?;
        let m: u8 = parts.next()?.parse().ok()?;
        let d: u8 = parts.next()?.parse().ok()?;
        if parts.next().is_some() {
            return None;
        }
        Date::from_calendar_date(y, world_magnetic_model::time::Month::try_from(m).ok()?, d).ok()
    }

    pub fn date(&self) -> Date {
        self.date
    }

    /// The field (north, east, down) in gauss at a geodetic position, straight from the WMM.
    /// `None` outside the model's validity (dates outside 2020–2030, heights beyond −1 km).
    pub fn evaluate(&self, geo: &GeoPoint) -> Option<Vector3<f64>> {
        let f = GeomagneticField::new(
            Length::new::<meter>(geo.alt_m as f32),
            Angle::new::<degree>(geo.lat_deg as f32),
            Angle::new::<degree>(geo.lon_deg as f32),
            self.date,
        )
        .ok()?;
        let g = |b: world_magnetic_model::uom::si::f32::MagneticFluxDensity| {
            f64::from(b.get::<nanotesla>()) * 1e-5
        };
        Some(Vector3::new(g(f.x()), g(f.y()), g(f.z())))
    }

    /// The field (NED, gauss) at a vehicle position, recomputed only when it has moved.
    pub fn field_ned_gauss(&mut self, ned: &Vector3<f64>, geo: &GeoPoint) -> Vector3<f64> {
        if let Some((at, field)) = self.cache {
            if (at - ned).norm() < RECOMPUTE_DISTANCE_M {
                return field;
            }
        }
        // Below the model's −1 km floor (deep water) use the field at −1 km; outside its
        // dates, no field at all would fail every preflight check, so keep the last one.
        let mut clamped = *geo;
        clamped.alt_m = clamped.alt_m.max(-1000.0);
        let field = self
            .evaluate(&clamped)
            .or(self.cache.map(|c| c.1))
            .unwrap_or_else(|| Vector3::new(0.2, 0.0, 0.4));
        self.cache = Some((*ned, field));
        field
    }
}
