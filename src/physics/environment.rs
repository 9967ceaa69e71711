//! The world a vehicle moves in: water, gravity, current, seafloor, air.

use nalgebra::Vector3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Environment {
    /// Water density ρ (kg/m³).
    pub water_density: f64,
    /// Gravity g (m/s²).
    pub gravity: f64,
    /// The water's velocity at the vehicle, NED (m/s): the file's constant current, or in a
    /// scenario's sea the current at the vehicle's depth plus the waves' orbital velocity
    /// (set every step by src/sea/).
    pub current_ned: Vector3<f64>,
    /// The water's acceleration at the vehicle, NED (m/s²): the waves' (0 in calm water).
    pub water_acceleration_ned: Vector3<f64>,
    /// The wave surface over the vehicle: elevation above the mean level (m, up) and its
    /// slopes toward north and east (0 in calm water).
    pub surface_elevation: f64,
    pub surface_slope_ned: [f64; 2],
    /// The air's velocity, NED (m/s): the wind (0 in calm air).
    pub wind_ned: Vector3<f64>,
    /// Air density ρ_a (kg/m³).
    pub air_density: f64,
    /// Depth of the flat seafloor (m, positive down from the surface at z = 0).
    pub seafloor_depth: f64,
    /// Air pressure at the surface (Pa).
    pub air_pressure: f64,
    pub water_temperature_c: f64,
    pub air_temperature_c: f64,
}

impl Default for Environment {
    fn default() -> Self {
        Self {
            water_density: 1025.0,
            gravity: 9.81,
            current_ned: Vector3::zeros(),
            water_acceleration_ned: Vector3::zeros(),
            surface_elevation: 0.0,
            surface_slope_ned: [0.0; 2],
            wind_ned: Vector3::zeros(),
            air_density: 1.225,
            seafloor_depth: 100.0,
            air_pressure: 101_325.0,
            water_temperature_c: 15.0,
            air_temperature_c: 20.0,
        }
    }
}

impl Environment {
    /// A current of `speed` (m/s) flowing toward `direction_deg` (0 north, 90 east), level.
    pub fn current_toward(speed: f64, direction_deg: f64) -> Vector3<f64> {
        let d = direction_deg.to_radians();
        Vector3::new(speed * d.cos(), speed * d.sin(), 0.0)
    }

    /// Absolute pressure at a NED depth z (Pa): the atmosphere plus ρ·g·z below the surface;
    /// above it, the barometric formula (≈ 12 Pa/m near sea level).
    pub fn pressure_at(&self, z_ned: f64) -> f64 {
        if z_ned >= 0.0 {
            self.air_pressure + self.water_density * self.gravity * z_ned
        } else {
            let altitude = -z_ned;
            // ISA troposphere: p = p0·(1 − L·h/T0)^(g·M/(R·L)).
            let t0 = self.air_temperature_c + 273.15;
            self.air_pressure * (1.0 - 0.0065 * altitude / t0).powf(5.255_88)
        }
    }
}
