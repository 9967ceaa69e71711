//! Acoustic positioning from a topside array (Water Linked Underwater GPS class): the
//! locator's horizontal position at a few hertz, a metre or so off, and late — the sound has
//! to travel and the topside has to solve for it.
//!
//! A fix is taken at each period while the locator is deep enough and within range of the
//! topside array, and delivered `latency_s` later, describing where the vehicle was when it
//! was taken. Near the surface (shallower than `min_depth_m`) and out of range there is none.

use super::{Every, Noise};
use crate::config::schema::AcousticSection;
use crate::sim::Kinematics;
use nalgebra::Vector3;
use std::collections::VecDeque;

/// One fix, as delivered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AcousticFix {
    /// When the vehicle was where the fix says (µs of simulation time).
    pub measured_us: u64,
    /// The locator's position (m, NED from home): north and east with the fix's error, down
    /// as it was (the topside takes the depth from the vehicle's own sensor).
    pub position_ned: Vector3<f64>,
    /// 1σ of the north and east error (m).
    pub sigma_m: f64,
    /// Slant range from the topside array (m).
    pub range_m: f64,
}

/// What the latest fix period found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AcousticOutcome {
    Fix,
    TooShallow,
    OutOfRange,
}

pub struct AcousticPositioning {
    config: AcousticSection,
    topside: Vector3<f64>,
    locator: Vector3<f64>,
    latency_us: u64,
    every: Every,
    /// Fixes taken and not yet delivered, oldest first.
    pending: VecDeque<AcousticFix>,
    last_time_us: u64,
    pub last_outcome: Option<AcousticOutcome>,
    noise: Noise,
}

impl AcousticPositioning {
    pub fn new(config: &AcousticSection, noise: Noise) -> Self {
        let every = Every::hz(config.rate_hz);
        let latency_us = (config.latency_s * 1e6).round() as u64;
        // Room for every fix in flight (at most latency / period + 1 of them).
        let capacity = (latency_us / every.interval_us().max(1)) as usize + 2;
        Self {
            topside: Vector3::from(config.topside_ned_m),
            locator: Vector3::from(config.locator_m),
            latency_us,
            every,
            pending: VecDeque::with_capacity(capacity),
            last_time_us: 0,
            last_outcome: None,
            noise,
            config: config.clone(),
        }
    }

    pub fn period_us(&self) -> u64 {
        self.every.interval_us()
    }

    pub fn latency_us(&self) -> u64 {
        self.latency_us
    }

    /// A new session: nothing in flight, a fix period at once.
    pub fn reset(&mut self) {
        self.every.restart();
        self.pending.clear();
        self.last_outcome = None;
        self.last_time_us = 0;
    }

    /// Takes a fix if one is due, and returns the oldest fix whose latency has passed.
    pub fn poll(&mut self, k: &Kinematics) -> Option<AcousticFix> {
        if k.time_us < self.last_time_us {
            self.reset();
        }
        self.last_time_us = k.time_us;
        if self.every.due(k.time_us) {
            let outcome = self.take(k);
            self.last_outcome = Some(outcome);
        }
        let ready = self
            .pending
            .front()
            .is_some_and(|f| f.measured_us + self.latency_us <= k.time_us);
        if ready {
            self.pending.pop_front()
        } else {
            None
        }
    }

    fn take(&mut self, k: &Kinematics) -> AcousticOutcome {
        let c = &self.config;
        let locator = k.position_ned + k.attitude * self.locator;
        if locator.z < c.min_depth_m {
            return AcousticOutcome::TooShallow;
        }
        let range = (locator - self.topside).norm();
        if range > c.max_range_m {
            return AcousticOutcome::OutOfRange;
        }
        let error = Vector3::new(
            self.noise.scalar(c.noise_m),
            self.noise.scalar(c.noise_m),
            0.0,
        );
        if self.pending.len() == self.pending.capacity() {
            self.pending.pop_front();
        }
        self.pending.push_back(AcousticFix {
            measured_us: k.time_us,
            position_ned: locator + error,
            sigma_m: c.noise_m,
            range_m: range,
        });
        AcousticOutcome::Fix
    }
}
