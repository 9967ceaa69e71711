//! The guard against numerical blow-ups: after every step the simulation looks at the new
//! state (finite, the quaternion's norm before renormalising, speeds and rates below bounds
//! no vehicle reaches) and, if it is not sane, keeps the last sane state and stops, with a
//! [`BlowUp`] that says where, when and why.
//!
//! Absurd but valid-looking vehicle files (a tiny inertia, a huge damping) and a `--dt` far
//! above the stiffest mode's limit make RK4 grow without bound: a factor of 20 a step is
//! typical, so the state goes from normal to 1e300 and NaN in a few dozen steps. Without the
//! guard, NaN would reach the autopilot as a state, the CSV and the status line.

use crate::actuators::PerActuator;
use crate::stability::{seconds, ShowEigenvalue, Stability};
use crate::vehicle::{SimState, Vehicle};
use std::fmt;

/// Beyond this speed (m/s) a state is exploding, not moving: no marine craft or ground
/// robot gets within an order of magnitude of it.
pub const MAX_SPEED_M_S: f64 = 1e3;
/// Beyond this body rate (rad/s) a state is exploding (160 turns a second).
pub const MAX_RATE_RAD_S: f64 = 1e3;
/// Largest drift of the attitude quaternion's norm in one step before it is renormalised.
/// RK4 drifts it by about (ω·h/2)⁶/144: 1e-3 is a rotation of 1.6 rad in one step.
pub const MAX_NORM_DRIFT: f64 = 1e-3;

/// What was wrong with the state a step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Finding {
    /// A component that is NaN or infinite: which one.
    NotFinite(&'static str),
    /// Speed through the water or over the ground beyond [`MAX_SPEED_M_S`] (m/s).
    Speed(f64),
    /// Body rate beyond [`MAX_RATE_RAD_S`] (rad/s).
    Rate(f64),
    /// The quaternion's norm drifted from 1 by this much in one step.
    AttitudeNorm(f64),
}

impl fmt::Display for Finding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Finding::NotFinite(what) => write!(f, "the {what} became NaN or infinite"),
            Finding::Speed(s) => write!(f, "the speed reached {s:.3e} m/s (limit {MAX_SPEED_M_S:.0})"),
            Finding::Rate(r) => write!(
                f,
                "the body rate reached {r:.3e} rad/s (limit {MAX_RATE_RAD_S:.0})"
            ),
            Finding::AttitudeNorm(d) => write!(
                f,
                "the attitude quaternion's norm drifted by {d:.3e} in one step (limit {MAX_NORM_DRIFT:.0e})"
            ),
        }
    }
}

/// Checks the state one step produced, before the quaternion is renormalised. Cheap on the
/// common path: one sum and three comparisons; only a bad state is looked at closely.
pub fn check_state(s: &SimState) -> Option<Finding> {
    let b = &s.body;
    let speed2 = b.velocity_body.norm_squared();
    let rate2 = b.rates_body.norm_squared();
    let norm = b.attitude.norm();
    let sum = b.position_ned.x
        + b.position_ned.y
        + b.position_ned.z
        + speed2
        + rate2
        + s.actuators.iter().sum::<f64>()
        + s.joints.iter().sum::<f64>();
    // NaN fails every comparison, so it falls through to the close look.
    if sum.is_finite()
        && speed2 <= MAX_SPEED_M_S * MAX_SPEED_M_S
        && rate2 <= MAX_RATE_RAD_S * MAX_RATE_RAD_S
        && (norm - 1.0).abs() <= MAX_NORM_DRIFT
    {
        return None;
    }
    let finite3 = |v: &nalgebra::Vector3<f64>| v.iter().all(|x| x.is_finite());
    if !finite3(&b.position_ned) {
        return Some(Finding::NotFinite("position"));
    }
    if !b.attitude.coords.iter().all(|x| x.is_finite()) {
        return Some(Finding::NotFinite("attitude"));
    }
    if !finite3(&b.velocity_body) {
        return Some(Finding::NotFinite("velocity"));
    }
    if !finite3(&b.rates_body) {
        return Some(Finding::NotFinite("body rates"));
    }
    if !s.actuators.iter().all(|x| x.is_finite()) {
        return Some(Finding::NotFinite("actuator state"));
    }
    if !s.joints.iter().all(|x| x.is_finite()) {
        return Some(Finding::NotFinite("wheel joint state"));
    }
    // Everything is finite (the sum may only have overflowed): the bounds, on numbers that
    // compare. A square that overflowed is a norm above 1e154: the largest component says
    // enough.
    let speed = if speed2.is_finite() {
        speed2.sqrt()
    } else {
        b.velocity_body.amax()
    };
    if speed > MAX_SPEED_M_S {
        return Some(Finding::Speed(speed));
    }
    let rate = if rate2.is_finite() {
        rate2.sqrt()
    } else {
        b.rates_body.amax()
    };
    if rate > MAX_RATE_RAD_S {
        return Some(Finding::Rate(rate));
    }
    if (norm - 1.0).abs() > MAX_NORM_DRIFT {
        return Some(Finding::AttitudeNorm((norm - 1.0).abs()));
    }
    None
}

/// Why and where a simulation stopped. The simulation holds `last_finite` (and its time)
/// from then on, until it is reset.
#[derive(Debug, Clone, PartialEq)]
pub struct BlowUp {
    /// The step that failed: one more than the steps the simulation had taken
    /// (`Simulation::steps`, which a reset does not zero).
    pub step: u64,
    /// Simulated time of the last sane state (µs): the failed step started there.
    pub time_us: u64,
    /// The failed step's length (s).
    pub h: f64,
    pub finding: Finding,
    pub last_finite: SimState,
    /// The vehicle's modes about rest, as `check` prints them, for the likely cause
    /// (`None` if it could not be linearised).
    pub stability: Option<Stability>,
    /// Its modes about the last finite state under the commands of the failed step: in
    /// motion, damping, drag and fin lift that are zero at rest count.
    pub in_motion: Option<Stability>,
}

impl BlowUp {
    pub(crate) fn new(
        vehicle: &Vehicle,
        commands: &PerActuator,
        step: u64,
        time_us: u64,
        h: f64,
        finding: Finding,
        last_finite: SimState,
    ) -> Self {
        Self {
            step,
            time_us,
            h,
            finding,
            last_finite,
            stability: Stability::of(vehicle).ok(),
            in_motion: Stability::at(vehicle, &last_finite, commands).ok(),
        }
    }

    /// A few words for a status line.
    pub fn headline(&self) -> String {
        format!(
            "numerical blow-up at step {}, t = {:.6} s",
            self.step,
            self.time_us as f64 * 1e-6
        )
    }

    /// The likely cause, in one sentence.
    pub fn cause(&self) -> String {
        let limit_of = |st: &Option<Stability>| {
            st.as_ref()
                .and_then(|s| s.stiffest().cloned())
                .and_then(|m| m.max_step.map(|h| (m, h)))
        };
        // Too large a step for the vehicle as `check` sees it, at rest.
        if let Some((m, limit)) = limit_of(&self.stability) {
            if self.h > limit {
                return format!(
                    "the step {} is too large for the stiffest mode ({}, λ = {}, time constant {}): \
                     RK4 is stable up to {} — {}; see `marine-sitl check`",
                    seconds(self.h),
                    m.label,
                    ShowEigenvalue(m.eigenvalue),
                    seconds(m.time_constant()),
                    seconds(limit),
                    remedy(limit)
                );
            }
        }
        // Too large for the vehicle as it was moving just before.
        if let Some((m, limit)) = limit_of(&self.in_motion) {
            if self.h > limit {
                return format!(
                    "the step {} is within the limit at rest, but not in motion: at the last finite \
                     state the stiffest mode is {} (λ = {}), stable up to {} (damping, drag and \
                     fin lift grow with speed) — {}",
                    seconds(self.h),
                    m.label,
                    ShowEigenvalue(m.eigenvalue),
                    seconds(limit),
                    remedy(limit)
                );
            }
        }
        // The attitude turned too far within one step (the body rate × the step).
        if let Finding::AttitudeNorm(_) = self.finding {
            let w = self.last_finite.body.rates_body.norm();
            if w * self.h > 0.5 {
                return format!(
                    "the body turned {:.2} rad in one step ({:.1} rad/s × {}): the attitude needs \
                     well under a radian a step — use --dt {} or less",
                    w * self.h,
                    w,
                    seconds(self.h),
                    short_seconds(0.5 / w)
                );
            }
        }
        if self.stability.is_none() {
            return "the vehicle could not be linearised to say which mode is too stiff; \
                    try a smaller --dt and check the file's inertia and damping"
                .into();
        }
        format!(
            "the step {} is within every limit the linearisation finds, at rest and at the last \
             finite state, so something grew faster than linearly: try a smaller --dt",
            seconds(self.h)
        )
    }
}

/// What to do about a limit of `limit` s.
fn remedy(limit: f64) -> String {
    if limit * 0.9 >= 1e-6 {
        format!(
            "use --dt {} or less, or make that mode slower (more inertia or added mass, less \
             damping or stiffness)",
            short_seconds(limit * 0.9)
        )
    } else {
        "no --dt can hold it (the smallest is 1 µs): make that mode slower (more inertia or \
         added mass, less damping or stiffness), or check the file for a number off by orders \
         of magnitude"
            .into()
    }
}

/// A step to suggest for `--dt`, in seconds, rounded down to two significant digits.
fn short_seconds(t: f64) -> String {
    if !(t.is_finite() && t > 0.0) {
        return "a smaller one".into();
    }
    let e = t.log10().floor();
    let scale = 10f64.powf(e - 1.0);
    let v = (t / scale).floor() * scale;
    format!("{v:.12}")
        .trim_end_matches('0')
        .trim_end_matches('.')
        .to_string()
}

impl fmt::Display for BlowUp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let b = &self.last_finite.body;
        let e = b.euler();
        write!(
            f,
            "{}: {} in a step of {}. Stopped at the last finite state (N {:.3} E {:.3} D {:.3} m, \
             roll {:.1}° pitch {:.1}° yaw {:.1}°, speed {:.3} m/s, body rate {:.3} rad/s). \
             Likely cause: {}",
            self.headline(),
            self.finding,
            seconds(self.h),
            b.position_ned.x,
            b.position_ned.y,
            b.position_ned.z,
            e.roll.to_degrees(),
            e.pitch.to_degrees(),
            e.yaw.to_degrees(),
            b.velocity_body.norm(),
            b.rates_body.norm(),
            self.cause()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::BodyState;

    fn state() -> SimState {
        SimState {
            body: BodyState::default(),
            actuators: [0.0; crate::actuators::MAX_ACTUATORS],
            joints: [0.0; crate::physics::wheeled::MAX_JOINTS],
        }
    }

    #[test]
    fn a_sane_state_passes_and_each_bad_one_is_named() {
        assert_eq!(check_state(&state()), None);
        let mut s = state();
        s.body.position_ned.y = f64::NAN;
        assert_eq!(check_state(&s), Some(Finding::NotFinite("position")));
        let mut s = state();
        s.actuators[3] = f64::INFINITY;
        assert_eq!(check_state(&s), Some(Finding::NotFinite("actuator state")));
        let mut s = state();
        s.body.velocity_body.x = 2e3;
        assert_eq!(check_state(&s), Some(Finding::Speed(2e3)));
        let mut s = state();
        s.body.rates_body.z = -5e3;
        assert_eq!(check_state(&s), Some(Finding::Rate(5e3)));
        let mut s = state();
        s.body.attitude *= 1.01;
        assert!(
            matches!(check_state(&s), Some(Finding::AttitudeNorm(d)) if (d - 0.01).abs() < 1e-9)
        );
    }

    #[test]
    fn far_but_finite_positions_are_sane() {
        // The sum overflows, but each number is finite and the vehicle is at rest.
        let mut s = state();
        s.body.position_ned.x = 1e308;
        s.body.position_ned.y = 1e308;
        assert_eq!(check_state(&s), None);
    }

    #[test]
    fn suggested_steps_are_rounded_down() {
        assert_eq!(short_seconds(0.002_507), "0.0025");
        assert_eq!(short_seconds(0.000_369), "0.00036");
        assert_eq!(short_seconds(1.37), "1.3");
    }
}
