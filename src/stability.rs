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
    rk4_amplification_sqr(z).sqrt()
}

/// |R(z)|², what the step search compares.
fn rk4_amplification_sqr(z: Complex<f64>) -> f64 {
    let one = Complex::new(1.0, 0.0);
    (one + z * (one + z / 2.0 * (one + z / 3.0 * (one + z / 4.0)))).norm_sqr()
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
    // |R|² against (1 + 1e-13)²: no square root (hypot) in the hundreds of evaluations.
    let limit = (1.0 + 1e-13) * (1.0 + 1e-13);
    let grows = |x: f64| rk4_amplification_sqr(direction * x) > limit;
    // The region lies within |z| < 3; scan outward from where rounding no longer blurs
    // |R| − 1 (on the imaginary axis it departs from 1 as |z|⁶/144), then bisect. Steps of
    // 0.05 find the same first crossing as steps of 0.001 did (to 1 ulp, over 7000
    // directions from the negative real axis to within 1e-9 of the imaginary one) at a
    // twentieth of the cost, which was half of `simulate`'s start-up.
    let step = 0.05;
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

/// The fraction of the stiffest mode's largest stable RK4 step that `recommended_dt` takes.
///
/// A quarter, for two reasons. The linearisation is about rest: quadratic damping, cross-flow
/// drag and fin lift, zero there, make a vehicle under way stiffer, and a 4× margin covers
/// that for the catalogue at full speed. And a quarter of the limit is |λ·h| ≈ 0.70 on the
/// real axis and 0.71 on the imaginary, where RK4 is also accurate: a decaying mode is off
/// by 0.25 % of e^(λh) a step, an undamped one loses 0.08 % of its amplitude a step (0.9 % a
/// period) — not merely stable, which at the limit itself it only just is.
pub const STABILITY_FRACTION: f64 = 0.25;

/// `recommended_dt` takes at most τ / LAG_STEPS for the fastest actuator or joint lag τ.
///
/// A lag is stable under RK4 up to 2.785·τ, but stability is not the point: its response to a
/// command step is what turns a command into thrust or a deflection, and the step should
/// resolve it. At h = τ/2 RK4 follows e^(−t/τ) to 2.4e-4 of the remaining gap each step (at
/// τ/5 to 2.6e-6, at τ to 7e-3): the whole response is then within 3e-4 of the command step
/// at its worst, a hundredth of what the thrust tables themselves are good to. What falls
/// between steps (`simulate`'s rows every 20 ms) comes from RK4's continuous extension of
/// the step, not from more steps. `tests/fidelity.rs` holds every comparison with Fossen's
/// reference at this step and at 1 ms: the two differ by 2e-4 % of the reference at most
/// (the tolerances are 0.5–3 %).
/// A rate limit needs no bound of its own: at its rate the state moves at a constant speed,
/// which RK4 integrates exactly; the corner where the lag takes over again is what τ/2
/// resolves (a fin with a rate limit and no lag has the 10 ms one `Fin::deflection_rate`
/// gives it).
pub const LAG_STEPS: f64 = 2.0;

/// The longest step `recommended_dt` gives (µs): commands (`--set` windows) and faults take
/// effect at the first step starting at or after their time, and 50 ms is as coarse as that
/// timing should silently get; it still samples a 1 s wave twenty times a period.
pub const MAX_RECOMMENDED_DT_US: u64 = 50_000;

/// The longest step `recommended_dt` gives a vehicle on a tether (µs). The tether's line is
/// sub-stepped inside the vehicle's step with the vehicle's own forces held over it
/// (src/tether_run.rs): at 10 ms the BlueROV2 driven until its tether snatches follows the
/// 0.2 ms run to 0.06 mm and 0.1 % of the pull, at 50 ms it is 12 % off (tests/tether_sim.rs).
pub const TETHER_MAX_DT_US: u64 = 10_000;

/// The step `simulate` takes when `--dt` is not given, and why (see [`recommended_dt`]).
#[derive(Debug, Clone, PartialEq)]
pub struct StepAdvice {
    /// The step (µs), a "nice" value: 1, 2, 2.5, 4 or 5 × 10^k µs, whole µs.
    pub dt_us: u64,
    /// The stiffest mode and its bound, `STABILITY_FRACTION` × its largest stable step (s).
    pub stability: Option<(Mode, f64)>,
    /// The fastest actuator or joint lag: its name, τ (s) and bound τ / `LAG_STEPS` (s).
    pub lag: Option<(String, f64, f64)>,
    /// A tether's bound (s): [`TETHER_MAX_DT_US`].
    pub tether: Option<f64>,
}

impl StepAdvice {
    pub fn dt(&self) -> f64 {
        self.dt_us as f64 * 1e-6
    }

    /// What set the step, for `check` and `simulate`: "stiffest mode port lag τ = 100 ms,
    /// stable to 279 ms, × 0.25 = 69.6 ms; actuator lag port τ = 100 ms, / 2 = 50 ms; capped at 50 ms".
    pub fn reasons(&self) -> String {
        let mut parts = Vec::new();
        if let Some((m, bound)) = &self.stability {
            parts.push(format!(
                "stiffest mode {} τ = {}, stable to {}, × {} = {}",
                m.label,
                short_seconds(m.time_constant()),
                short_seconds(m.max_step.unwrap_or(f64::INFINITY)),
                STABILITY_FRACTION,
                short_seconds(*bound)
            ));
        }
        if let Some((name, tau, bound)) = &self.lag {
            parts.push(format!(
                "actuator lag {name} τ = {}, / {LAG_STEPS} = {}",
                short_seconds(*tau),
                short_seconds(*bound)
            ));
        }
        if let Some(bound) = self.tether {
            parts.push(format!(
                "tether: the vehicle's forces held over its line's sub-steps, ≤ {}",
                short_seconds(bound)
            ));
        }
        if self.unrounded() * 1e6 >= MAX_RECOMMENDED_DT_US as f64 {
            parts.push(format!("capped at {}", step_text(MAX_RECOMMENDED_DT_US)));
        }
        if parts.is_empty() {
            "nothing limits the step".into()
        } else {
            parts.join("; ")
        }
    }

    /// The smallest of the bounds (s), before the cap and the rounding.
    pub fn unrounded(&self) -> f64 {
        let a = self.stability.as_ref().map_or(f64::INFINITY, |s| s.1);
        let b = self.lag.as_ref().map_or(f64::INFINITY, |l| l.2);
        a.min(b).min(self.tether.unwrap_or(f64::INFINITY))
    }
}

/// The largest "nice" step not above `us` µs: 1, 2, 2.5, 4 or 5 × 10^k, in whole µs (so 2.5
/// only from 25 µs up); 1 µs, the shortest step there is, for anything shorter.
pub fn nice_step_us(us: f64) -> u64 {
    if us.is_nan() || us < 1.0 {
        return 1;
    }
    // A bound within rounding below a nice value is that value (τ/5 of a 0.1 s lag may
    // come out as 19 999.999 999 999 996 µs).
    let us = us * (1.0 + 1e-12);
    let mut p: u64 = 1;
    while (p as f64) * 10.0 <= us && p < u64::MAX / 100 {
        p *= 10;
    }
    let mut best = p;
    let two_and_a_half = if p >= 10 { 5 * p / 2 } else { 0 };
    for c in [2 * p, two_and_a_half, 4 * p, 5 * p] {
        if c > best && c as f64 <= us {
            best = c;
        }
    }
    best
}

/// Three significant figures and a unit: `100 ms`, `69.6 ms`, `2.79 s`, `699 µs`.
fn short_seconds(t: f64) -> String {
    if !t.is_finite() {
        return "∞".into();
    }
    let (x, unit) = if t >= 1.0 {
        (t, "s")
    } else if t >= 1e-3 {
        (t * 1e3, "ms")
    } else {
        (t * 1e6, "µs")
    };
    let decimals = if x >= 100.0 {
        0
    } else if x >= 10.0 {
        1
    } else {
        2
    };
    let text = format!("{x:.decimals$}");
    let text = if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.')
    } else {
        &text
    };
    format!("{text} {unit}")
}

/// A whole-µs step as a person writes it: `20 ms`, `2.5 ms`, `500 µs`, `1 s`.
pub fn step_text(us: u64) -> String {
    let trim = |x: f64| {
        let t = format!("{x:.3}");
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    };
    if us >= 1_000_000 {
        format!("{} s", trim(us as f64 * 1e-6))
    } else if us >= 1000 {
        format!("{} ms", trim(us as f64 * 1e-3))
    } else {
        format!("{us} µs")
    }
}

/// The step for `simulate` of this vehicle: the smallest of [`STABILITY_FRACTION`] × the
/// stiffest mode's largest stable RK4 step and τ / [`LAG_STEPS`] for its fastest actuator
/// lag (thrusters, propellers, fins) or wheel and steering joint lag, capped at
/// [`MAX_RECOMMENDED_DT_US`] and rounded down by [`nice_step_us`]. Sensors do not enter:
/// `simulate` has none, and the links step at their own frame.
pub fn recommended_dt(v: &Vehicle) -> Result<StepAdvice, String> {
    Ok(Stability::of(v)?.recommended_dt(v))
}

impl Stability {
    /// [`recommended_dt`] from this linearisation (which must be `v`'s).
    pub fn recommended_dt(&self, v: &Vehicle) -> StepAdvice {
        let stability = self
            .stiffest()
            .and_then(|m| m.max_step.map(|h| (m.clone(), STABILITY_FRACTION * h)));
        let lags: Vec<(String, f64)> = match &v.dynamics {
            Dynamics::Marine(_) => v
                .actuators
                .iter()
                .filter_map(|a| a.lag_time_constant().map(|t| (a.name.clone(), t)))
                .collect(),
            Dynamics::Wheeled(robot) => {
                let (nw, ns) = robot.kind.joint_counts();
                let mut l = Vec::new();
                if nw > 0 {
                    l.push(("wheels".to_string(), robot.wheel.effective_time_constant()));
                }
                if ns > 0 {
                    l.push((
                        "steering".to_string(),
                        robot.steering.effective_time_constant(),
                    ));
                }
                l
            }
        };
        let lag = lags
            .into_iter()
            .filter(|(_, t)| t.is_finite() && *t > 0.0)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(name, t)| (name, t, t / LAG_STEPS));
        let mut advice = StepAdvice {
            dt_us: 0,
            stability,
            lag,
            tether: v.tether.map(|_| TETHER_MAX_DT_US as f64 * 1e-6),
        };
        let bound_us = (advice.unrounded() * 1e6).min(MAX_RECOMMENDED_DT_US as f64);
        advice.dt_us = nice_step_us(bound_us);
        advice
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

    #[test]
    fn nice_steps_round_down_to_1_2_2_5_4_5() {
        let cases = [
            (0.3, 1),
            (1.0, 1),
            (2.9, 2),
            (3.0, 2),
            (4.2, 4),
            (9.99, 5),
            (10.0, 10),
            (24.9, 20),
            (25.0, 25),
            (39.0, 25),
            (69_632.0, 50_000),
            (20_000.0, 20_000),
            (19_999.999_999_99, 20_000),
            (19_990.0, 10_000),
            (700.0, 500),
            (2_500.0, 2_500),
            (3_999.0, 2_500),
        ];
        for (us, nice) in cases {
            assert_eq!(nice_step_us(us), nice, "{us} µs");
        }
        assert_eq!(step_text(20_000), "20 ms");
        assert_eq!(step_text(2_500), "2.5 ms");
        assert_eq!(step_text(15_625), "15.625 ms");
        assert_eq!(step_text(500), "500 µs");
        assert_eq!(step_text(1_000_000), "1 s");
    }
}
