//! Acoustic positioning from a topside array (Water Linked Underwater GPS class): the
//! locator's horizontal position at a few hertz, a metre or so off, and late — the sound has
//! to travel and the topside has to solve for it.
//!
//! A fix is taken at each period while the locator is deep enough and within range of the
//! topside array, and delivered `latency_s` later, describing where the vehicle was when it
//! was taken. Near the surface (shallower than `min_depth_m`) and out of range there is none.
//!
//! The array is fixed (`topside_ned_m`) or, in a world, on another vehicle ([`MovingTopside`]):
//! then the topside solves as a survey boat does, from its own GNSS position, heading and
//! attitude and the acoustic bearing and range to the locator; the errors of its heading and
//! attitude (and of its motion sensor's lag while it rolls) turn the relative vector, so the
//! fix's error grows with range and with the boat's motion.

use super::{Every, Noise};
use crate::config::schema::AcousticSection;
use crate::physics::state::Kinematics;
use nalgebra::{UnitQuaternion, Vector3};
use std::collections::VecDeque;
use std::sync::Arc;

/// Where a moving topside is now: its CO (m, NED from home), attitude (body→NED) and body
/// rates (rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TopsidePose {
    pub position_ned: Vector3<f64>,
    pub attitude: UnitQuaternion<f64>,
    pub rates_body: Vector3<f64>,
}

/// What says where the topside vehicle is (in a world: the shared world's latest pose of it).
pub trait TopsideSource: Send + Sync + std::fmt::Debug {
    fn pose(&self) -> Option<TopsidePose>;
}

/// An array on another vehicle, and how well that vehicle knows its own pose.
#[derive(Debug, Clone)]
pub struct MovingTopside {
    /// The topside vehicle's name (for messages).
    pub vehicle: String,
    /// The array (m, FRD from the topside's CO).
    pub lever_arm_m: Vector3<f64>,
    /// Its GNSS's horizontal error, 1σ per axis (m): not white but wandering over
    /// `gnss_correlation_s`, as a receiver's error does (multipath, the atmosphere).
    pub gnss_noise_m: f64,
    pub gnss_correlation_s: f64,
    /// Its heading's error, 1σ (deg), per fix.
    pub heading_noise_deg: f64,
    /// Its roll's and pitch's error, 1σ (deg), per fix.
    pub attitude_noise_deg: f64,
    /// How late its motion sensor's attitude is (s): a rolling boat's error grows with its
    /// rates.
    pub motion_lag_s: f64,
    /// The acoustic bearing's error, 1σ (deg): the part of the relative fix's error that
    /// grows with range (UGPS-class arrays: about 1 % of the range).
    pub bearing_noise_deg: f64,
    pub source: Arc<dyn TopsideSource>,
}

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
    /// In a world: the array on another vehicle (else fixed at `topside`).
    moving: Option<MovingTopside>,
    /// That vehicle's GNSS error now (m, north and east), and when it was drawn (µs).
    gnss_error: (f64, f64),
    gnss_error_us: Option<u64>,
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
            moving: None,
            gnss_error: (0.0, 0.0),
            gnss_error_us: None,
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

    /// Mounts the array on another vehicle of a world.
    pub fn mount_on(&mut self, topside: MovingTopside) {
        self.moving = Some(topside);
    }

    pub fn period_us(&self) -> u64 {
        self.every.interval_us()
    }

    pub fn latency_us(&self) -> u64 {
        self.latency_us
    }

    /// A new session: nothing in flight, a fix period at once.
    pub fn reset(&mut self) {
        self.gnss_error_us = None;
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
        let min_depth = self.config.min_depth_m;
        let locator = k.position_ned + k.attitude * self.locator;
        if locator.z < min_depth {
            return AcousticOutcome::TooShallow;
        }
        // Taken out for the solution and put back: no copy of it a fix.
        let solved = match self.moving.take() {
            None => self.fixed_solution(&locator),
            Some(m) => {
                // The topside has not said where it is yet: no array, no fix.
                let solved = m
                    .source
                    .pose()
                    .and_then(|pose| self.moving_solution(&m, &pose, &locator, k.time_us));
                self.moving = Some(m);
                solved
            }
        };
        let Some((position_ned, sigma_m, range_m)) = solved else {
            return AcousticOutcome::OutOfRange;
        };
        if self.pending.len() == self.pending.capacity() {
            self.pending.pop_front();
        }
        self.pending.push_back(AcousticFix {
            measured_us: k.time_us,
            position_ned,
            sigma_m,
            range_m,
        });
        AcousticOutcome::Fix
    }

    /// From the fixed array: the locator's position with the fix's own error.
    fn fixed_solution(&mut self, locator: &Vector3<f64>) -> Option<(Vector3<f64>, f64, f64)> {
        let c = &self.config;
        let range = (locator - self.topside).norm();
        if range > c.max_range_m {
            return None;
        }
        let error = Vector3::new(
            self.noise.scalar(c.noise_m),
            self.noise.scalar(c.noise_m),
            0.0,
        );
        Some((locator + error, c.noise_m, range))
    }

    /// From an array on a vehicle: its GNSS position, its heading and attitude as its own
    /// sensors have them, and the acoustic fix relative to the array, each with its error.
    fn moving_solution(
        &mut self,
        m: &MovingTopside,
        pose: &TopsidePose,
        locator: &Vector3<f64>,
        t_us: u64,
    ) -> Option<(Vector3<f64>, f64, f64)> {
        let array = pose.position_ned + pose.attitude * m.lever_arm_m;
        let relative = locator - array;
        let range = relative.norm();
        if range > self.config.max_range_m {
            return None;
        }
        let deg = std::f64::consts::PI / 180.0;
        // The relative vector as the array measures it (its own axes): a bearing's error
        // turns it, the fix's own noise adds to it.
        let in_array = pose.attitude.inverse() * relative;
        let bearing = UnitQuaternion::from_euler_angles(
            self.noise.scalar(m.bearing_noise_deg * deg),
            self.noise.scalar(m.bearing_noise_deg * deg),
            self.noise.scalar(m.bearing_noise_deg * deg),
        );
        let n = self.config.noise_m;
        let measured =
            bearing * in_array + Vector3::new(self.noise.scalar(n), self.noise.scalar(n), 0.0);
        // The boat's attitude as its motion sensor has it: late by its lag (turned back by the
        // rates over it), and off by its errors.
        let lag = -pose.rates_body * m.motion_lag_s;
        let believed = pose.attitude
            * UnitQuaternion::from_euler_angles(
                lag.x + self.noise.scalar(m.attitude_noise_deg * deg),
                lag.y + self.noise.scalar(m.attitude_noise_deg * deg),
                lag.z + self.noise.scalar(m.heading_noise_deg * deg),
            );
        // Keep the fraction `a` of the GNSS error over the time since the last fix and draw
        // the rest, so that its variance stays σ² (the first fix draws it whole).
        let a = match self.gnss_error_us {
            Some(t) if m.gnss_correlation_s > 0.0 => {
                (-(t_us.saturating_sub(t) as f64 * 1e-6) / m.gnss_correlation_s).exp()
            }
            _ => 0.0,
        };
        let fresh = (1.0 - a * a).sqrt();
        self.gnss_error = (
            a * self.gnss_error.0 + fresh * self.noise.scalar(m.gnss_noise_m),
            a * self.gnss_error.1 + fresh * self.noise.scalar(m.gnss_noise_m),
        );
        self.gnss_error_us = Some(t_us);
        let gnss = pose.position_ned + Vector3::new(self.gnss_error.0, self.gnss_error.1, 0.0);
        let mut fix = gnss + believed * m.lever_arm_m + believed * measured;
        // The depth is the vehicle's own sensor's (the topside takes it from there).
        fix.z = locator.z;
        let angular = (m.heading_noise_deg.powi(2)
            + m.attitude_noise_deg.powi(2)
            + m.bearing_noise_deg.powi(2))
        .sqrt()
            * deg;
        let sigma = (n * n + m.gnss_noise_m.powi(2) + (range * angular).powi(2)).sqrt();
        Some((fix, sigma, range))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug)]
    struct Still(TopsidePose);

    impl TopsideSource for Still {
        fn pose(&self) -> Option<TopsidePose> {
            Some(self.0)
        }
    }

    fn config() -> AcousticSection {
        toml::from_str("noise_m = 0.0\nlatency_s = 0.0\nmax_range_m = 500.0").unwrap()
    }

    fn boat(heading_noise_deg: f64, rates: Vector3<f64>) -> MovingTopside {
        MovingTopside {
            vehicle: "ship".into(),
            lever_arm_m: Vector3::new(1.0, 0.0, 0.5),
            gnss_noise_m: 0.0,
            gnss_correlation_s: 60.0,
            heading_noise_deg,
            attitude_noise_deg: 0.0,
            motion_lag_s: 0.1,
            bearing_noise_deg: 0.0,
            source: Arc::new(Still(TopsidePose {
                position_ned: Vector3::new(10.0, 20.0, 0.0),
                attitude: UnitQuaternion::from_euler_angles(0.05, 0.0, 1.0),
                rates_body: rates,
            })),
        }
    }

    fn vehicle_at(p: Vector3<f64>, t_us: u64) -> Kinematics {
        Kinematics {
            time_us: t_us,
            position_ned: p,
            attitude: UnitQuaternion::identity(),
            euler: crate::math::Euler {
                roll: 0.0,
                pitch: 0.0,
                yaw: 0.0,
            },
            velocity_ned: Vector3::zeros(),
            velocity_body: Vector3::zeros(),
            rates_body: Vector3::zeros(),
            acceleration_body: Vector3::zeros(),
            specific_force_body: Vector3::zeros(),
            submerged_fraction: 1.0,
        }
    }

    /// The rms horizontal error of fixes at `distance` north of the boat's array.
    fn rms_error(topside: MovingTopside, distance: f64) -> f64 {
        let mut a = AcousticPositioning::new(&config(), Noise::seeded(3));
        a.mount_on(topside);
        let truth = Vector3::new(10.0 + distance, 20.0, 30.0);
        let mut sum = 0.0;
        let mut n = 0.0;
        for i in 0..400u64 {
            if let Some(f) = a.poll(&vehicle_at(truth, i * 500_000)) {
                let e = f.position_ned - truth;
                assert_eq!(e.z, 0.0, "the depth is the vehicle's own");
                sum += e.x * e.x + e.y * e.y;
                n += 1.0;
            }
        }
        assert!(n > 100.0);
        (sum / n).sqrt()
    }

    #[test]
    fn a_still_boat_that_knows_its_pose_fixes_the_locator_where_it_is() {
        let e = rms_error(boat(0.0, Vector3::zeros()), 50.0);
        assert!(e < 1e-9, "{e}");
    }

    #[test]
    fn the_error_grows_with_range_and_with_the_boats_motion() {
        let near = rms_error(boat(1.0, Vector3::zeros()), 20.0);
        let far = rms_error(boat(1.0, Vector3::zeros()), 200.0);
        // A heading error of 1° turns a 200 m vector by 3.5 m, a 20 m one by 0.35 m.
        assert!((far / near - 10.0).abs() < 1.5, "near {near} far {far}");
        assert!((far - 200.0 * 1f64.to_radians()).abs() < 0.8, "far {far}");
        // Rolling at 0.2 rad/s with a 0.1 s lag: a 0.02 rad error over 100 m.
        let rolling = rms_error(boat(0.0, Vector3::new(0.0, 0.0, 0.2)), 100.0);
        assert!((rolling - 2.0).abs() < 0.2, "rolling {rolling}");
    }

    #[test]
    fn the_boats_gnss_error_wanders_rather_than_jumps() {
        let mut b = boat(0.0, Vector3::zeros());
        b.gnss_noise_m = 0.5;
        let mut a = AcousticPositioning::new(&config(), Noise::seeded(9));
        a.mount_on(b);
        let truth = Vector3::new(20.0, 20.0, 30.0);
        let (mut sum, mut step, mut n, mut last) = (0.0, 0.0, 0.0, None::<Vector3<f64>>);
        for i in 0..20_000u64 {
            if let Some(f) = a.poll(&vehicle_at(truth, i * 500_000)) {
                let e = f.position_ned - truth;
                sum += e.x * e.x + e.y * e.y;
                if let Some(l) = last {
                    step += (e - l).norm_squared();
                }
                last = Some(e);
                n += 1.0;
            }
        }
        let (rms, step_rms) = ((sum / n).sqrt(), (step / n).sqrt());
        // Stationary at 0.5 m per axis; from fix to fix (0.5 s of a 60 s correlation) about
        // 0.5·√(2·(1 − e^(−1/120)))·√2 = 0.09 m.
        assert!((rms - 0.5 * 2f64.sqrt()).abs() < 0.12, "rms {rms}");
        assert!((step_rms - 0.091).abs() < 0.02, "fix to fix {step_rms}");
    }

    #[test]
    fn out_of_range_of_the_moving_array_there_is_no_fix() {
        let mut a = AcousticPositioning::new(&config(), Noise::seeded(3));
        a.mount_on(boat(0.0, Vector3::zeros()));
        assert!(a
            .poll(&vehicle_at(Vector3::new(600.0, 20.0, 10.0), 0))
            .is_none());
        assert_eq!(a.last_outcome, Some(AcousticOutcome::OutOfRange));
    }
}
