//! How long a step RK4 can take on a vehicle: its dynamics linearised about rest, the
//! eigenvalues of that linearisation, and RK4's region of absolute stability.
//!
//! A mode with eigenvalue λ is integrated without growing while |R(λ·h)| ≤ 1, where
//! R(z) = 1 + z + z²/2 + z³/6 + z⁴/24 is RK4's amplification factor: on the negative real
//! axis that is |λ·h| ≤ 2.785, on the imaginary axis |λ·h| ≤ 2√2. The stiffest mode of a
//! marine body is usually a small inertia against a large linear damping (λ ≈ −d/m) or
//! against a stiff restoring (λ ≈ ±i·√(k/m)); an actuator lag τ adds λ = −1/τ.
//!
//! About rest only: quadratic damping, cross-flow drag and fin lift are zero there and grow
//! with speed, so a vehicle at full speed is somewhat stiffer than this says.

use crate::actuators::PerActuator;
use crate::vehicle::{Dynamics, SimState, Vehicle};
use nalgebra::{Complex, DMatrix, DVector, Schur, UnitQuaternion, Vector3};
use std::fmt;

/// RK4's stability limit on the negative real axis: the real root of
/// 1 + z/2 + z²/6 + z³/24 = 0, where R(z) returns to 1.
pub const RK4_REAL_AXIS_LIMIT: f64 = 2.785_293_563_405_282;

/// One mode of the linearised dynamics.
#[derive(Debug, Clone, PartialEq)]
pub struct Mode {
    pub eigenvalue: Complex<f64>,
    /// What moves most in it: a degree of freedom (surge … yaw), an actuator's lag, a joint.
    pub label: String,
    /// The longest RK4 step under which it does not grow (s); `None` for a neutral mode
    /// (λ = 0: a free drift or heading) or one that grows at any step (unstable at rest).
    pub max_step: Option<f64>,
    /// A mode of the rigid body in the water (not an actuator's or a wheel's lag).
    pub body: bool,
}

impl Mode {
    /// 1/|λ| (s): the time scale of the mode.
    pub fn time_constant(&self) -> f64 {
        1.0 / self.eigenvalue.norm()
    }

    /// Grows by itself, whatever the step: Re λ > 1e-6 /s (slower growth than that, a
    /// doubling in eight days, is rounding in a neutral mode such as the heading).
    pub fn is_unstable(&self) -> bool {
        self.eigenvalue.re > 1e-6
    }
}

/// λ as `−998.0` or `−3.2 ± 41.0i` (1/s).
pub struct ShowEigenvalue(pub Complex<f64>);

impl fmt::Display for ShowEigenvalue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let l = self.0;
        let sig = |x: f64| {
            if x.abs() >= 1e6 {
                format!("{x:.3e}")
            } else if x.abs() >= 100.0 {
                format!("{x:.1}")
            } else {
                format!("{x:.3}")
            }
        };
        if l.im.abs() <= 1e-9 * l.norm() {
            write!(f, "{} /s", sig(l.re))
        } else {
            write!(f, "{} ± {}i /s", sig(l.re), sig(l.im.abs()))
        }
    }
}

/// The vehicle's modes about rest, and what they allow.
#[derive(Debug, Clone, PartialEq)]
pub struct Stability {
    pub modes: Vec<Mode>,
}

/// RK4's amplification factor |R(z)| for one step on y' = λ·y, z = λ·h.
pub fn rk4_amplification(z: Complex<f64>) -> f64 {
    let one = Complex::new(1.0, 0.0);
    (one + z * (one + z / 2.0 * (one + z / 3.0 * (one + z / 4.0)))).norm()
}

/// The longest step h for which every shorter step keeps |R(λ·h)| ≤ 1; `None` for λ = 0
/// (nothing to keep from growing) or Re λ > 0 (it grows whatever the step).
pub fn rk4_max_step(lambda: Complex<f64>) -> Option<f64> {
    let r = lambda.norm();
    if !(r.is_finite() && r > 0.0) {
        return None;
    }
    // Within rounding of the imaginary axis: an undamped oscillation (RK4 damps it slightly
    // up to 2√2).
    let direction = if lambda.re.abs() <= 1e-9 * r {
        Complex::new(0.0, lambda.im.signum())
    } else if lambda.re > 0.0 {
        return None;
    } else {
        lambda / r
    };
    let grows = |x: f64| rk4_amplification(direction * x) > 1.0 + 1e-13;
    // The region lies within |z| < 3; scan outward from where rounding no longer blurs
    // |R| − 1 (on the imaginary axis it departs from 1 as |z|⁶/144), then bisect.
    let step = 1e-3;
    let mut x = 0.05;
    while x < 4.0 {
        if grows(x + step) {
            let (mut lo, mut hi) = (x, x + step);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if grows(mid) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            return Some(lo / r);
        }
        x += step;
    }
    Some(4.0 / r)
}

const DOF: [&str; 6] = ["surge", "sway", "heave", "roll", "pitch", "yaw"];

impl Stability {
    /// Linearises the vehicle about rest at its initial pose, commands zero. An error says
    /// why it could not (a derivative that is not finite there).
    pub fn of(v: &Vehicle) -> Result<Self, String> {
        let mut rest = v.initial_state();
        rest.body.velocity_body = Vector3::zeros();
        rest.body.rates_body = Vector3::zeros();
        Self::at(v, &rest, &[0.0; crate::actuators::MAX_ACTUATORS])
    }

    /// Linearises the vehicle about any state under these commands: in motion, quadratic
    /// damping, drag and fin lift, zero at rest, count too (a blow-up's diagnosis looks at
    /// the last finite state this way).
    pub fn at(v: &Vehicle, state: &SimState, commands: &PerActuator) -> Result<Self, String> {
        let mut modes = Vec::new();
        // A full battery and nothing wrong: the linearisation is of the vehicle itself.
        let drive = v.drive(commands, 0.0);
        let targets = drive.targets;
        let rest = state;

        match &v.dynamics {
            Dynamics::Marine(_) => {
                let a = body_jacobian(v, rest, &drive)?;
                modes.extend(body_modes(&a)?);
                for (i, act) in v.actuators.iter().enumerate() {
                    if act.is_instant() {
                        continue;
                    }
                    // Each actuator's state moves towards its own target only: its rows of
                    // the Jacobian are diagonal, so its eigenvalue is d(rate)/d(state).
                    let x = rest.actuators[i];
                    let e = 1e-6 * x.abs().max(1.0);
                    let d = (act.state_rate(x + e, targets[i]) - act.state_rate(x - e, targets[i]))
                        / (2.0 * e);
                    modes.push(mode(
                        Complex::new(d, 0.0),
                        format!("{} lag", act.name),
                        false,
                    )?);
                }
            }
            Dynamics::Wheeled(robot) => {
                let (nw, ns) = robot.kind.joint_counts();
                for k in 0..nw + ns {
                    let e = 1e-6;
                    let rate = |x: f64| {
                        let mut j = rest.joints;
                        j[k] = x;
                        robot.joint_rates(commands, &j)[k]
                    };
                    let x = rest.joints[k];
                    let d = (rate(x + e) - rate(x - e)) / (2.0 * e);
                    let label = if k < nw {
                        format!("wheel {} lag", k + 1)
                    } else {
                        format!("steering {} lag", k - nw + 1)
                    };
                    modes.push(mode(Complex::new(d, 0.0), label, false)?);
                }
            }
        }
        Ok(Self { modes })
    }

    /// The mode that allows the shortest step.
    pub fn stiffest(&self) -> Option<&Mode> {
        stiffest_of(self.modes.iter())
    }

    /// The rigid body's own stiffest mode (what its inertia, damping and restoring allow,
    /// whatever the actuators' lags).
    pub fn stiffest_body(&self) -> Option<&Mode> {
        stiffest_of(self.modes.iter().filter(|m| m.body))
    }

    /// The longest stable RK4 step (s), if any mode limits it.
    pub fn max_step(&self) -> Option<f64> {
        self.stiffest().and_then(|m| m.max_step)
    }

    /// Modes that grow at rest whatever the step.
    pub fn unstable(&self) -> impl Iterator<Item = &Mode> {
        self.modes.iter().filter(|m| m.is_unstable())
    }

    /// The lines `check` prints: the stiffest mode, and the step it allows against `dt`
    /// (s), the step that will be used; and when that mode is an actuator's lag, the body's
    /// own stiffest mode and its step.
    pub fn describe(&self, dt: f64) -> Vec<String> {
        let mut lines = self.describe_stiffest(dt).to_vec();
        if let (Some(m), Some(b)) = (self.stiffest(), self.stiffest_body()) {
            if !m.body {
                lines.push(format!(
                    "stiffest body mode {}: λ = {}, time constant {}, largest step {}",
                    b.label,
                    ShowEigenvalue(b.eigenvalue),
                    seconds(b.time_constant()),
                    seconds(b.max_step.unwrap_or(f64::INFINITY))
                ));
            }
        }
        lines
    }

    fn describe_stiffest(&self, dt: f64) -> [String; 2] {
        match self.stiffest() {
            None => [
                "stiffest mode      none: nothing here limits the step".to_string(),
                "largest RK4 step   unlimited by the dynamics at rest".to_string(),
            ],
            Some(m) => {
                let h = m.max_step.unwrap_or(f64::INFINITY);
                [
                    format!(
                        "stiffest mode      {}: λ = {}, time constant 1/|λ| = {}",
                        m.label,
                        ShowEigenvalue(m.eigenvalue),
                        seconds(m.time_constant())
                    ),
                    format!(
                        "largest RK4 step   {} (|λ·h| ≤ {:.3}{}): a step of {} is {}",
                        seconds(h),
                        h * m.eigenvalue.norm(),
                        if m.eigenvalue.im.abs() <= 1e-9 * m.eigenvalue.norm() {
                            ", RK4's limit on the real axis"
                        } else {
                            " along this λ; 2.785 on the real axis"
                        },
                        seconds(dt),
                        if dt <= h {
                            "within it"
                        } else {
                            "ABOVE it and will blow up"
                        }
                    ),
                ]
            }
        }
    }
}

fn stiffest_of<'a>(modes: impl Iterator<Item = &'a Mode>) -> Option<&'a Mode> {
    modes
        .filter(|m| m.max_step.is_some() && !m.is_unstable())
        .min_by(|a, b| a.max_step.partial_cmp(&b.max_step).unwrap())
}

/// `1.234 ms`, `12.3 µs`, `0.250 s`.
pub fn seconds(t: f64) -> String {
    if !t.is_finite() {
        "∞".into()
    } else if t >= 1.0 {
        format!("{t:.3} s")
    } else if t >= 1e-3 {
        format!("{:.3} ms", t * 1e3)
    } else if t >= 1e-6 {
        format!("{:.3} µs", t * 1e6)
    } else {
        format!("{t:.3e} s")
    }
}

fn mode(eigenvalue: Complex<f64>, label: String, body: bool) -> Result<Mode, String> {
    if !(eigenvalue.re.is_finite() && eigenvalue.im.is_finite()) {
        return Err(format!("the {label} mode's eigenvalue is not finite"));
    }
    Ok(Mode {
        eigenvalue,
        label,
        max_step: rk4_max_step(eigenvalue),
        body,
    })
}

/// The 12×12 Jacobian of [ṗ, δθ̇, v̇, ω̇] with respect to [p, δθ, v, ω] at `rest`, by central
/// differences of the vehicle's own derivative (everything it models enters: damping,
/// restoring, breaching, contact, the actuators' flow terms); δθ is a body-axis rotation,
/// whose rate at rest is ω.
fn body_jacobian(
    v: &Vehicle,
    rest: &SimState,
    drive: &crate::vehicle::Drive,
) -> Result<DMatrix<f64>, String> {
    let external = nalgebra::Vector6::zeros();
    let f = |s: &SimState| -> DVector<f64> {
        let (d, _) = v.derivative(s, drive, &external);
        let b = &d.body;
        let w = &s.body.rates_body;
        DVector::from_column_slice(&[
            b.position_ned.x,
            b.position_ned.y,
            b.position_ned.z,
            w.x,
            w.y,
            w.z,
            b.velocity_body.x,
            b.velocity_body.y,
            b.velocity_body.z,
            b.rates_body.x,
            b.rates_body.y,
            b.rates_body.z,
        ])
    };
    let perturbed = |j: usize, e: f64| -> SimState {
        let mut s = *rest;
        let b = &mut s.body;
        match j {
            0..=2 => b.position_ned[j] += e,
            3..=5 => {
                let mut axis = Vector3::zeros();
                axis[j - 3] = e;
                b.attitude *= UnitQuaternion::from_scaled_axis(axis).into_inner();
            }
            6..=8 => b.velocity_body[j - 6] += e,
            _ => b.rates_body[j - 9] += e,
        }
        s
    };
    let mut a = DMatrix::zeros(12, 12);
    for j in 0..12 {
        let e = if j < 3 {
            1e-6 * rest.body.position_ned[j].abs().max(1.0)
        } else {
            1e-6
        };
        let col = (f(&perturbed(j, e)) - f(&perturbed(j, -e))) / (2.0 * e);
        a.set_column(j, &col);
    }
    // δθ̇ = ω − ω₀ × δθ for a body-axis perturbation: the rows above gave the ω part; the
    // turning of the perturbation with the body is a rotation at |ω₀| (zero at rest).
    let w0 = rest.body.rates_body;
    let skew = nalgebra::Matrix3::new(0.0, -w0.z, w0.y, w0.z, 0.0, -w0.x, -w0.y, w0.x, 0.0);
    for r in 0..3 {
        for c in 0..3 {
            a[(3 + r, 3 + c)] = -skew[(r, c)];
        }
    }
    if a.iter().all(|x| x.is_finite()) {
        Ok(a)
    } else {
        Err("the dynamics are not finite at rest".into())
    }
}

/// Eigenvalues of the body's Jacobian, each labelled by the degree of freedom its
/// eigenvector moves most (position and velocity rows of a DOF together).
fn body_modes(a: &DMatrix<f64>) -> Result<Vec<Mode>, String> {
    let n = a.nrows();
    let schur = Schur::try_new(a.clone(), 1e-15, 100_000)
        .ok_or("the eigenvalue iteration did not converge")?;
    let ac = a.map(|x| Complex::new(x, 0.0));
    let scale = a.abs().max().max(1.0);
    let mut modes = Vec::with_capacity(n);
    for lambda in schur.complex_eigenvalues().iter() {
        // One complex conjugate of each pair is enough.
        if lambda.im < 0.0 {
            continue;
        }
        // Inverse iteration, shifted off λ so that the system is solvable.
        let shift = *lambda + Complex::new(1e-7 * scale, 1e-7 * scale);
        let m = &ac - DMatrix::from_diagonal_element(n, n, shift);
        let lu = m.lu();
        let mut x = DVector::from_element(n, Complex::new(1.0, 0.0));
        for _ in 0..3 {
            match lu.solve(&x) {
                Some(y) => {
                    let norm = y.norm();
                    if !(norm.is_finite() && norm > 0.0) {
                        break;
                    }
                    x = y / Complex::new(norm, 0.0);
                }
                None => break,
            }
        }
        let dof = (0..6)
            .max_by(|&i, &j| {
                let s = |k: usize| x[k].norm() + x[k + 6].norm();
                s(i).partial_cmp(&s(j)).unwrap_or(std::cmp::Ordering::Equal)
            })
            .unwrap_or(0);
        modes.push(mode(*lambda, DOF[dof].to_string(), true)?);
    }
    Ok(modes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rk4_limit_on_the_real_axis_is_2_785() {
        let z = Complex::new(-RK4_REAL_AXIS_LIMIT, 0.0);
        assert!((rk4_amplification(z) - 1.0).abs() < 1e-12);
        let h = rk4_max_step(Complex::new(-1000.0, 0.0)).unwrap();
        assert!((h * 1000.0 - RK4_REAL_AXIS_LIMIT).abs() < 1e-9, "{h}");
    }

    #[test]
    fn rk4_limit_on_the_imaginary_axis_is_2_sqrt_2() {
        let h = rk4_max_step(Complex::new(0.0, 10.0)).unwrap();
        assert!((h * 10.0 - 8f64.sqrt()).abs() < 1e-6, "{h}");
    }

    #[test]
    fn neutral_and_growing_modes_limit_nothing() {
        assert_eq!(rk4_max_step(Complex::new(0.0, 0.0)), None);
        assert_eq!(rk4_max_step(Complex::new(1.0, 3.0)), None);
        assert_eq!(rk4_max_step(Complex::new(f64::NAN, 0.0)), None);
    }
}
