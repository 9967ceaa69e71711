//! A Doppler velocity log looking down (Water Linked A50 class): at each ping, the velocity of
//! its transducer over the seafloor in its own axes, and how far it is from the bottom, while
//! it has bottom lock.
//!
//! A real DVL measures velocity, not displacement: BlueOS's A50 driver turns each report into
//! a position delta as velocity × the time since the previous report, and so does this model.
//! The velocity is the transducer's over the ground, (p(t) − p(t − Δt))/Δt expressed in the
//! axes it has now, so the deltas add up to the true path however the vehicle moves, plus the
//! file's noise and bias.

use super::{Every, Noise};
use crate::config::schema::DvlSection;
use crate::physics::state::Kinematics;
use nalgebra::{UnitQuaternion, Vector3};

/// One velocity report with bottom lock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DvlReport {
    pub time_us: u64,
    /// Time since the previous ping, locked or not (µs): the A50's `time`.
    pub dt_us: u64,
    /// Velocity of the transducer over the ground, DVL (= body) axes, with noise and bias (m/s).
    pub velocity: Vector3<f64>,
    /// `velocity` × dt: what ArduPilot's VISION_POSITION_DELTA carries (m).
    pub position_delta: Vector3<f64>,
    /// The rotation since the previous ping, in the body axes it started from (rad, rotation
    /// vector).
    pub angle_delta: Vector3<f64>,
    /// Range to the seafloor along the DVL's axis (m).
    pub altitude_m: f64,
    /// Figure of merit: the 1σ of each velocity component (m/s).
    pub fom_m_s: f64,
}

impl DvlReport {
    /// Confidence (0–100 %) as BlueOS's A50 driver makes it from the figure of merit: a fom
    /// of 0 is 100 %, 0.4 m/s and worse 0 %.
    pub fn confidence_percent(&self) -> f64 {
        const FOM_AT_ZERO: f64 = 0.4;
        100.0 * (1.0 - self.fom_m_s.clamp(0.0, FOM_AT_ZERO) / FOM_AT_ZERO)
    }
}

/// Why a ping had no bottom lock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoLock {
    /// The transducer is out of the water.
    OutOfWater,
    /// Its axis is too far from the vertical, or points up.
    Tilted,
    /// The seafloor is beyond its range.
    TooHigh,
    /// The seafloor is nearer than its blanking distance.
    TooLow,
    /// Faster over the ground than it can track.
    TooFast,
}

impl NoLock {
    pub fn describe(self) -> &'static str {
        match self {
            NoLock::OutOfWater => "out of the water",
            NoLock::Tilted => "tilted beyond its limit",
            NoLock::TooHigh => "seafloor out of range",
            NoLock::TooLow => "seafloor too near",
            NoLock::TooFast => "too fast",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DvlPing {
    Lock(DvlReport),
    NoLock(NoLock),
}

/// Where the transducer was at the previous ping.
#[derive(Debug, Clone, Copy)]
struct Previous {
    time_us: u64,
    position_ned: Vector3<f64>,
    attitude: UnitQuaternion<f64>,
}

pub struct Dvl {
    config: DvlSection,
    mount: Vector3<f64>,
    bias: Vector3<f64>,
    /// NED depth of the seafloor (m).
    floor_z: f64,
    cos_max_tilt: f64,
    every: Every,
    previous: Option<Previous>,
    noise: Noise,
}

impl Dvl {
    pub fn new(config: &DvlSection, floor_z: f64, noise: Noise) -> Self {
        Self {
            mount: Vector3::from(config.position_m),
            bias: Vector3::from(config.velocity_bias_m_s),
            floor_z,
            cos_max_tilt: config.max_tilt_deg.to_radians().cos(),
            every: Every::hz(config.rate_hz),
            previous: None,
            noise,
            config: config.clone(),
        }
    }

    /// Time between pings (µs).
    pub fn period_us(&self) -> u64 {
        self.every.interval_us()
    }

    /// A new session (the simulation went back to time 0): ping at once, no previous ping.
    pub fn reset(&mut self) {
        self.every.restart();
        self.previous = None;
    }

    /// The ping due at this time, if one is. The first ping only sets the reference: a
    /// velocity needs a previous position.
    pub fn poll(&mut self, k: &Kinematics) -> Option<DvlPing> {
        if self.previous.is_some_and(|p| k.time_us < p.time_us) {
            self.reset();
        }
        if !self.every.due(k.time_us) {
            return None;
        }
        let position = k.position_ned + k.attitude * self.mount;
        let now = Previous {
            time_us: k.time_us,
            position_ned: position,
            attitude: k.attitude,
        };
        let previous = self.previous.replace(now)?;
        let dt_us = k.time_us - previous.time_us;
        if dt_us == 0 {
            return None;
        }
        Some(match self.lock(k, &position) {
            Err(reason) => DvlPing::NoLock(reason),
            Ok(altitude_m) => {
                let dt = dt_us as f64 * 1e-6;
                let true_velocity = k.attitude.inverse() * (position - previous.position_ned) / dt;
                let sigma = self.config.velocity_noise_m_s;
                let velocity = true_velocity + self.bias + self.noise.vector(sigma);
                DvlPing::Lock(DvlReport {
                    time_us: k.time_us,
                    dt_us,
                    velocity,
                    position_delta: velocity * dt,
                    angle_delta: (previous.attitude.inverse() * k.attitude).scaled_axis(),
                    altitude_m,
                    fom_m_s: sigma,
                })
            }
        })
    }

    /// The altitude along the DVL's axis (m) if it has bottom lock, else why not.
    fn lock(&self, k: &Kinematics, position: &Vector3<f64>) -> Result<f64, NoLock> {
        let c = &self.config;
        if position.z <= 0.0 {
            return Err(NoLock::OutOfWater);
        }
        let axis = k.attitude * Vector3::z();
        if axis.z < self.cos_max_tilt {
            return Err(NoLock::Tilted);
        }
        let altitude = (self.floor_z - position.z) / axis.z;
        if altitude > c.max_altitude_m {
            return Err(NoLock::TooHigh);
        }
        if altitude < c.min_altitude_m {
            return Err(NoLock::TooLow);
        }
        if k.velocity_ned.norm() > c.max_velocity_m_s {
            return Err(NoLock::TooFast);
        }
        Ok(altitude)
    }
}
