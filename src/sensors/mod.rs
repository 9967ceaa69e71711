//! Sensor models: what an autopilot's IMU, compass, barometer, GPS and depth sensor read, and
//! what a DVL and an acoustic positioning system report, from the simulation's truth. Noise is
//! seeded (`--seed`) so a run reproduces bit for bit; `--no-noise` gives the truth exactly.
//! Knows nothing of MAVLink: links encode the samples.

mod acoustic;
mod dvl;
mod every;
mod magnetic;
mod noise;

pub use acoustic::{AcousticFix, AcousticOutcome, AcousticPositioning};
pub use dvl::{Dvl, DvlPing, DvlReport, NoLock};
pub use every::Every;
pub use magnetic::{today_utc, MagneticModel};
pub use noise::Noise;

use crate::config::schema::{SensorsSection, VehicleKind};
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
    /// The barometer's white noise (Pa), by the kind of sensor the vehicle carries.
    baro_noise_pa: f64,
    /// The GPS position error now (NED, m) and when it was last drawn (µs).
    gps_error: Vector3<f64>,
    gps_error_time_us: Option<u64>,
    /// The file's DVL and acoustic positioning, if it has them.
    pub dvl: Option<Dvl>,
    pub acoustic: Option<AcousticPositioning>,
}

/// White noise on top of the GPS's wandering error (m, 1σ): a receiver's fix-to-fix jitter.
const GPS_JITTER_M: f64 = 0.02;

impl SensorSuite {
    pub fn new(
        config: SensorsSection,
        kind: VehicleKind,
        home: GeoPoint,
        environment: Environment,
        magnetic: MagneticModel,
        mut noise: Noise,
    ) -> Self {
        // Their own noise streams: the IMU, compass, barometer and GPS draw as without them.
        let dvl = config
            .dvl
            .as_ref()
            .map(|d| Dvl::new(d, environment.seafloor_depth, noise.fork(0xD71)));
        let acoustic = config
            .acoustic
            .as_ref()
            .map(|a| AcousticPositioning::new(a, noise.fork(0xAC0)));
        Self {
            dvl,
            acoustic,
            baro_noise_pa: config.barometer.noise_for(kind),
            config,
            frame: LocalFrame::new(home),
            environment,
            noise,
            accel_bias: Vector3::zeros(),
            gyro_bias: Vector3::zeros(),
            magnetic,
            gps_error: Vector3::zeros(),
            gps_error_time_us: None,
        }
    }

    pub fn frame(&self) -> &LocalFrame {
        &self.frame
    }

    /// The vehicle file's `[sensors]`.
    pub fn config(&self) -> &SensorsSection {
        &self.config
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
        let pressure = env.pressure_at(z) + self.noise.scalar(self.baro_noise_pa);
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
    ///
    /// A receiver's position error is not white: multipath, the atmosphere and the
    /// satellites' geometry make metres that wander over a minute. It is modelled as a
    /// first-order Gauss–Markov process per axis (stationary 1σ = the file's noise figures,
    /// correlation time `correlation_time_s`, as the Gazebo GPS plugin PX4 was tuned against),
    /// plus a couple of centimetres of fix-to-fix jitter. White noise of the same size would
    /// look like a receiver moving at metres per second, and PX4's preflight check refuses to
    /// arm on that ("GPS Horizontal Pos Drift too high").
    pub fn gps(&mut self, k: &Kinematics) -> Option<GpsFix> {
        let g = &self.config.gps;
        let antenna = k.position_ned + k.attitude * Vector3::from(g.antenna_m);
        if antenna.z > 0.0 {
            return None;
        }
        let (h, v, vel, tau) = (
            g.horizontal_noise_m,
            g.vertical_noise_m,
            g.velocity_noise_m_s,
            g.correlation_time_s,
        );
        let sigma = Vector3::new(h, h, v);
        // Keep the fraction `a` of the error over the time since the last fix, and draw the
        // rest so that the error's variance stays σ²; the first fix draws it whole.
        let a = match self.gps_error_time_us {
            Some(t) if tau > 0.0 => (-(k.time_us.saturating_sub(t) as f64 * 1e-6) / tau).exp(),
            _ => 0.0,
        };
        let fresh = (1.0 - a * a).sqrt();
        for i in 0..3 {
            self.gps_error[i] = a * self.gps_error[i] + fresh * self.noise.scalar(sigma[i]);
        }
        self.gps_error_time_us = Some(k.time_us);
        let noisy = antenna + self.gps_error + self.noise.vector(GPS_JITTER_M.min(h));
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
            vehicle.kind,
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
