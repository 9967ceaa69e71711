//! Sensor models: what an autopilot's IMU, compass, barometer, GPS and depth sensor read, and
//! what a DVL and an acoustic positioning system report, from the simulation's truth. Noise is
//! seeded (`--seed`) so a run reproduces bit for bit; `--no-noise` gives the truth exactly.
//! Knows nothing of MAVLink: links encode the samples.

mod acoustic;
mod dvl;
mod every;
mod magnetic;
mod noise;

pub use acoustic::{
    AcousticFix, AcousticOutcome, AcousticPositioning, MovingTopside, TopsidePose, TopsideSource,
};
pub use dvl::{Dvl, DvlPing, DvlReport, NoLock};
pub use every::Every;
pub use magnetic::{today_utc, MagneticModel};
pub use noise::Noise;

use crate::config::schema::{SensorsSection, VehicleKind};
use crate::math::{GeoPoint, LocalFrame};
use crate::physics::state::Kinematics;
use crate::physics::Environment;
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

/// What is wrong with the sensors now: the sensor faults of a timeline (`crate::faults`) at
/// one instant, as plain numbers. The default is nothing wrong. The link sets it before it
/// samples; the sensors apply it where each reading is made.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorFaults {
    /// No fix at all, as under water.
    pub gps_loss: bool,
    /// A constant error added to the GPS position (NED, m).
    pub gps_offset_ned: Vector3<f64>,
    /// White noise added to the GPS position, per axis (m, 1σ).
    pub gps_noise_m: f64,
    /// Heading bias of the compass (rad, clockwise seen from above): the Earth's field is
    /// turned about the vertical so that a heading computed from it reads this much more.
    pub compass_bias_rad: f64,
    /// Added to the barometer's pressure (Pa): a drift ramped since its start.
    pub baro_offset_pa: f64,
    /// The barometer repeats its last reading.
    pub baro_frozen: bool,
    /// Added to the accelerometer (m/s², body axes).
    pub accel_bias: Vector3<f64>,
    /// The downward rangefinder reports nothing (out of range).
    pub rangefinder_off: bool,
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
    /// The faults in force now; none unless a link sets them.
    pub faults: SensorFaults,
    /// Noise of the faults themselves (`gps:noise`): its own seeded stream, drawn even with
    /// `--no-noise`, since a fault asked for is not the sensors' own noise.
    fault_noise: Noise,
    /// The barometer's last reading, which a frozen barometer repeats.
    last_baro: Option<BaroSample>,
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
        let fault_noise = match noise.fork(0xFA17) {
            n if n.is_none() => Noise::seeded(0xFA17),
            n => n,
        };
        Self {
            faults: SensorFaults::default(),
            fault_noise,
            last_baro: None,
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
                + self.faults.accel_bias
                + self.accel_bias
                + self.noise.vector(c.accel_noise_density * rate.sqrt()),
            gyro: k.rates_body
                + self.gyro_bias
                + self.noise.vector(c.gyro_noise_density * rate.sqrt()),
        }
    }

    /// Earth's field in body axes (gauss), from the World Magnetic Model at the vehicle's
    /// position, plus white noise. A compass bias turns the field about the vertical by
    /// minus the bias: the field's horizontal part then points that much further
    /// anticlockwise, so the heading measured against it reads the bias more.
    pub fn magnetometer(&mut self, k: &Kinematics) -> Vector3<f64> {
        let geo = self.frame.ned_to_geo(&k.position_ned);
        let mut ned = self.magnetic.field_ned_gauss(&k.position_ned, &geo);
        if self.faults.compass_bias_rad != 0.0 {
            ned = nalgebra::Rotation3::from_axis_angle(
                &Vector3::z_axis(),
                -self.faults.compass_bias_rad,
            ) * ned;
        }
        k.attitude.inverse() * ned + self.noise.vector(self.config.magnetometer.noise_gauss)
    }

    /// Absolute pressure at the body origin, with noise (and a fault's drift); a frozen
    /// barometer repeats its last reading.
    pub fn barometer(&mut self, k: &Kinematics) -> BaroSample {
        if let (true, Some(last)) = (self.faults.baro_frozen, self.last_baro) {
            return last;
        }
        let env = &self.environment;
        let z = k.position_ned.z;
        let pressure =
            env.pressure_at(z) + self.noise.scalar(self.baro_noise_pa) + self.faults.baro_offset_pa;
        let sample = BaroSample {
            pressure_pa: pressure,
            temperature_c: if z >= 0.0 {
                env.water_temperature_c
            } else {
                env.air_temperature_c
            },
            pressure_altitude_m: pressure_altitude(pressure),
        };
        self.last_baro = Some(sample);
        sample
    }

    /// A GPS fix, or `None` while the antenna is under water (no signal there) or the GPS is
    /// lost (a fault).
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
        if antenna.z > 0.0 || self.faults.gps_loss {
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
        let mut noisy = antenna + self.gps_error + self.noise.vector(GPS_JITTER_M.min(h));
        if self.faults.gps_noise_m > 0.0 {
            noisy += self.fault_noise.vector(self.faults.gps_noise_m);
        }
        noisy += self.faults.gps_offset_ned;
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
