//! Fixed-step classical Runge–Kutta (RK4), and its continuous extension: the state anywhere
//! inside a step from the step's own four stages.

/// A state that RK4 can advance: `advanced` forms `s + h·d`, `combine` forms `Σ wᵢ·dᵢ`
/// (`(d₁ + 2d₂ + 2d₃ + d₄)/6` for the step itself), `after_step` restores invariants (unit
/// quaternion).
pub trait Integrable: Copy {
    type Derivative: Copy;
    fn advanced(&self, d: &Self::Derivative, h: f64) -> Self;
    fn combine(d: [&Self::Derivative; 4], w: [f64; 4]) -> Self::Derivative;
    fn after_step(&mut self) {}
}

/// RK4's weights of its four stages.
pub const RK4_WEIGHTS: [f64; 4] = [1.0 / 6.0, 2.0 / 6.0, 2.0 / 6.0, 1.0 / 6.0];

/// One RK4 step of length `h`, invariants restored (`after_step`).
pub fn rk4_step<S, F>(s: &S, h: f64, f: F) -> S
where
    S: Integrable,
    F: FnMut(&S) -> S::Derivative,
{
    let mut next = rk4_step_raw(s, h, f);
    next.after_step();
    next
}

/// One RK4 step of length `h` without `after_step`: the state as RK4 left it, so that a
/// caller can look at what renormalising would hide (a quaternion whose norm drifted, or
/// that became NaN, which renormalising replaces by the identity) before restoring it.
pub fn rk4_step_raw<S, F>(s: &S, h: f64, f: F) -> S
where
    S: Integrable,
    F: FnMut(&S) -> S::Derivative,
{
    let k = rk4_stages(s, h, f);
    s.advanced(&S::combine([&k[0], &k[1], &k[2], &k[3]], RK4_WEIGHTS), h)
}

/// RK4's four stage derivatives k₁…k₄ of a step of length `h` from `s`.
pub fn rk4_stages<S, F>(s: &S, h: f64, mut f: F) -> [S::Derivative; 4]
where
    S: Integrable,
    F: FnMut(&S) -> S::Derivative,
{
    let k1 = f(s);
    let k2 = f(&s.advanced(&k1, h / 2.0));
    let k3 = f(&s.advanced(&k2, h / 2.0));
    let k4 = f(&s.advanced(&k3, h));
    [k1, k2, k3, k4]
}

/// The weights bᵢ(θ) of RK4's continuous extension: the state at `t + θh` is
/// `s + h·Σ bᵢ(θ)·kᵢ` from the step's own stages, no further evaluation (Hairer, Nørsett &
/// Wanner, *Solving ODEs I*, §II.6, the classical method's dense output). It is third order
/// (the error inside the step is O(h⁴), against O(h⁵) at its ends, where it equals the step:
/// bᵢ(1) are RK4's weights) and continuous from step to step, so rows between steps are as
/// smooth as the trajectory and far more accurate than a straight line between its ends.
pub fn dense_weights(theta: f64) -> [f64; 4] {
    let (t2, t3) = (theta * theta, theta * theta * theta);
    let middle = t2 - 2.0 * t3 / 3.0;
    [
        theta - 1.5 * t2 + 2.0 * t3 / 3.0,
        middle,
        middle,
        -0.5 * t2 + 2.0 * t3 / 3.0,
    ]
}

/// A step as RK4 took it: its start, its length and its stages, from which the state at any
/// point inside it follows ([`dense_weights`]).
#[derive(Debug, Clone, Copy)]
pub struct Rk4Step<S: Integrable> {
    pub start: S,
    pub h: f64,
    pub k: [S::Derivative; 4],
}

impl<S: Integrable> Rk4Step<S> {
    /// The state at `θ·h` into the step (θ in 0..=1), invariants restored.
    pub fn at(&self, theta: f64) -> S {
        let k = &self.k;
        let d = S::combine([&k[0], &k[1], &k[2], &k[3]], dense_weights(theta));
        let mut s = self.start.advanced(&d, self.h);
        s.after_step();
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ẏ = A·y for a 2-state linear system (a damped oscillator), exact solution by the
    /// matrix exponential's series.
    #[derive(Debug, Clone, Copy, PartialEq)]
    struct Osc([f64; 2]);

    impl Integrable for Osc {
        type Derivative = [f64; 2];
        fn advanced(&self, d: &[f64; 2], h: f64) -> Osc {
            Osc([self.0[0] + h * d[0], self.0[1] + h * d[1]])
        }
        fn combine(d: [&[f64; 2]; 4], w: [f64; 4]) -> [f64; 2] {
            let mut out = [0.0; 2];
            for (dk, wk) in d.iter().zip(w) {
                out[0] += wk * dk[0];
                out[1] += wk * dk[1];
            }
            out
        }
    }

    const OMEGA: f64 = 9.0; // rad/s, about the Otter's pitch mode
    const ZETA: f64 = 0.35;

    fn f(s: &Osc) -> [f64; 2] {
        [
            s.0[1],
            -OMEGA * OMEGA * s.0[0] - 2.0 * ZETA * OMEGA * s.0[1],
        ]
    }

    fn exact(t: f64) -> f64 {
        // x(0) = 1, ẋ(0) = 0.
        let wd = OMEGA * (1.0 - ZETA * ZETA).sqrt();
        let a = ZETA * OMEGA;
        (-a * t).exp() * ((wd * t).cos() + a / wd * (wd * t).sin())
    }

    #[test]
    fn the_extension_ends_where_the_step_does_and_starts_where_it_starts() {
        let s = Osc([1.0, -0.3]);
        let h = 0.05;
        let step = Rk4Step {
            start: s,
            h,
            k: rk4_stages(&s, h, f),
        };
        assert_eq!(step.at(0.0), s);
        let end = rk4_step(&s, h, f);
        for (a, b) in step.at(1.0).0.iter().zip(end.0) {
            assert!((a - b).abs() <= 1e-15, "{a} vs {b}");
        }
        let sum: f64 = dense_weights(0.37).iter().sum();
        assert!(
            (sum - 0.37).abs() < 1e-15,
            "Σbᵢ(θ) = θ (consistency): {sum}"
        );
    }

    #[test]
    fn the_extension_is_third_order_inside_the_step() {
        // The worst error over points inside the steps of a run, at h and h/2: third order
        // means the ratio approaches 2⁴ = 16 (the local error inside a step is O(h⁴) and
        // does not accumulate; the steps' own ends are O(h⁴) globally too).
        let worst = |h: f64| {
            let mut s = Osc([1.0, 0.0]);
            let mut t = 0.0;
            let mut worst: f64 = 0.0;
            for _ in 0..(2.0 / h).round() as usize {
                let step = Rk4Step {
                    start: s,
                    h,
                    k: rk4_stages(&s, h, f),
                };
                for theta in [0.2, 0.4, 0.5, 0.6, 0.8] {
                    worst = worst.max((step.at(theta).0[0] - exact(t + theta * h)).abs());
                }
                s = step.at(1.0);
                t += h;
            }
            worst
        };
        let (coarse, fine) = (worst(0.04), worst(0.02));
        let order = (coarse / fine).log2();
        assert!(
            (3.6..4.6).contains(&order),
            "errors {coarse:.3e} at 40 ms, {fine:.3e} at 20 ms: order {order:.2}"
        );
        // And far better than a straight line between the step's ends would be: at 40 ms
        // the oscillator's chord is off by ~(ωh)²/8 ≈ 1.6 % of its amplitude.
        assert!(coarse < 1e-3, "{coarse:.3e}");
    }
}
