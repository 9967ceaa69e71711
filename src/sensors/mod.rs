//! Sensor models: what an autopilot's IMU, compass, barometer, GPS and depth sensor read,
//! from the simulation's truth. Noise is seeded (`--seed`) so a run reproduces bit for bit;
//! `--no-noise` gives the truth exactly. Knows nothing of MAVLink: links encode the samples.

mod magnetic;
mod noise;

pub use magnetic::{today_utc, MagneticModel};
pub use noise::Noise;

use crate::config::schema::SensorsSection;
use crate::math::{GeoPoint, LocalFrame};
use crate::physics::Environment;
use crate::sim::Kinematics;
use nalgebra::Vector3;

/// One IMU sample: specific force (m/s²) and rates (rad/s), body FRD.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    pub accel: Vector3<f64>,
    pub gyro: Vector3<f64>,
}

/// One barometer sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaroSample {
    /// Absolute pressure (Pa): air above the surface, atmosphere + ρ·g·depth below it.
    pub pressure_pa: f64,
    pub temperature_c: f64,
    /// Pressure altitude (m, ISA), as autopilots expect it in HIL_SENSOR.
    pub pressure_altitude_m: f64,
}

/// One GPS fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsFix {
    pub position: GeoPoint,
    pub velocity_ned: Vector3<f64>,
    /// 1σ horizontal and vertical position error (m).
    pub eph_m: f64,
    pub epv_m: f64,
    pub satellites: u8,
}

/// The sensors of one vehicle.
pub struct SensorSuite {
    config: SensorsSection,
    frame: LocalFrame,
    environment: Environment,
    noise: Noise,
    accel_bias: Vector3<f64>,
    gyro_bias: Vector3<f64>,
    magnetic: MagneticModel,
}

impl SensorSuite {
    pub fn new(
        config: SensorsSection,
        home: GeoPoint,
        environment: Environment,
        magnetic: MagneticModel,
        noise: Noise,
    ) -> Self {
        Self {
            config,
            frame: LocalFrame::new(home),
            environment,
            noise,
            accel_bias: Vector3::zeros(),
            gyro_bias: Vector3::zeros(),
            magnetic,
        }
    }

    pub fn frame(&self) -> &LocalFrame {
        &self.frame
    }

    /// IMU at CO: white noise of the configured density at the sample rate, plus a bias that
    /// random-walks between samples `dt` apart.
    pub fn imu(&mut self, k: &Kinematics, dt: f64) -> ImuSample {
        let c = &self.config.imu;
        let rate = 1.0 / dt.max(1e-6);
        self.accel_bias += self.noise.vector(c.accel_bias_random_walk * dt.sqrt());
        self.gyro_bias += self.noise.vector(c.gyro_bias_random_walk * dt.sqrt());
        ImuSample {
            accel: k.specific_force_body
                + self.accel_bias
                + self.noise.vector(c.accel_noise_density * rate.sqrt()),
            gyro: k.rates_body
                + self.gyro_bias
                + self.noise.vector(c.gyro_noise_density * rate.sqrt()),
        }
    }

    /// Earth's field in body axes (gauss), from the World Magnetic Model at the vehicle's
    /// position, plus white noise.
    pub fn magnetometer(&mut self, k: &Kinematics) -> Vector3<f64> {
        let geo = self.frame.ned_to_geo(&k.position_ned);
        let ned = self.magnetic.field_ned_gauss(&k.position_ned, &geo);
        k.attitude.inverse() * ned + self.noise.vector(self.config.magnetometer.noise_gauss)
    }

    /// Absolute pressure at the body origin, with noise.
    pub fn barometer(&mut self, k: &Kinematics) -> BaroSample {
        let env = &self.environment;
        let z = k.position_ned.z;
        let pressure = env.pressure_at(z) + self.noise.scalar(self.config.barometer.noise_pa);
        BaroSample {
            pressure_pa: pressure,
            temperature_c: if z >= 0.0 {
                env.water_temperature_c
            } else {
                env.air_temperature_c
            },
            pressure_altitude_m: pressure_altitude(pressure),
        }
    }

    /// A GPS fix, or `None` while the antenna is under water (no signal there).
    pub fn gps(&mut self, k: &Kinematics) -> Option<GpsFix> {
        let g = &self.config.gps;
        let antenna = k.position_ned + k.attitude * Vector3::from(g.antenna_m);
        if antenna.z > 0.0 {
            return None;
        }
        let (h, v, vel) = (
            g.horizontal_noise_m,
            g.vertical_noise_m,
            g.velocity_noise_m_s,
        );
        let noisy = antenna
            + Vector3::new(
                self.noise.scalar(h),
                self.noise.scalar(h),
                self.noise.scalar(v),
            );
        Some(GpsFix {
            position: self.frame.ned_to_geo(&noisy),
            velocity_ned: k.velocity_ned + self.noise.vector(vel),
            eph_m: h.max(0.01),
            epv_m: v.max(0.01),
            satellites: g.satellites,
        })
    }
}

/// ISA pressure altitude (m) of an absolute pressure (Pa).
pub fn pressure_altitude(pressure_pa: f64) -> f64 {
    44_330.0 * (1.0 - (pressure_pa / 101_325.0).powf(1.0 / 5.255))
}

impl SensorSuite {
    /// The sensors a vehicle file describes; `seed` = None for exact (noise-free) readings.
    /// Fails only on a bad `sensors.magnetometer.date`.
    pub fn for_vehicle(
        vehicle: &crate::vehicle::Vehicle,
        seed: Option<u64>,
    ) -> Result<Self, String> {
        let date = match &vehicle.sensors.magnetometer.date {
            None => today_utc(),
            Some(text) => MagneticModel::parse_date(text).ok_or_else(|| {
                format!("sensors.magnetometer.date = \"{text}\": expected a date YYYY-MM-DD")
            })?,
        };
        Ok(Self::new(
            vehicle.sensors.clone(),
            vehicle.home,
            vehicle.environment,
            MagneticModel::new(date),
            match seed {
                Some(s) => Noise::seeded(s),
                None => Noise::none(),
            },
        ))
    }
}
