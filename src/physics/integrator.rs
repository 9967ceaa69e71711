//! Fixed-step classical Runge–Kutta (RK4), and its continuous extension: the state anywhere
//! inside a step from the step's own four stages.

/// A state that RK4 can advance. Written in place (`advance_into`), because a simulator's
/// state is a few hundred bytes: built and returned by value at every stage, it was copied
/// through `memcpy` a dozen times a step.
pub trait Integrable: Copy {
    type Derivative: Copy;
    /// `out = self + h·Σ wᵢ·dᵢ`: one RK stage (one derivative, weight 1), the step itself
    /// (RK4's four stages and [`RK4_WEIGHTS`]) or a point inside it ([`dense_weights`]).
    fn advance_into<const N: usize>(
        &self,
        d: [&Self::Derivative; N],
        w: [f64; N],
        h: f64,
        out: &mut Self,
    );
    /// Restores invariants after a step (unit quaternion).
    fn after_step(&mut self) {}
}

/// RK4's weights of its four stages.
pub const RK4_WEIGHTS: [f64; 4] = [1.0 / 6.0, 2.0 / 6.0, 2.0 / 6.0, 1.0 / 6.0];

/// One RK4 step of length `h`, invariants restored (`after_step`). `f(s, out)` writes the
/// derivative at `s` into `out`.
pub fn rk4_step<S, F>(s: &S, h: f64, f: F) -> S
where
    S: Integrable,
    F: FnMut(&S, &mut S::Derivative),
    S::Derivative: Default,
{
    let mut k = [S::Derivative::default(); 4];
    rk4_stages(s, h, &mut k, f);
    let mut next = *s;
    rk4_advance(s, &k, h, &mut next);
    next.after_step();
    next
}

/// The end of the step whose stages are `k`, without `after_step`: the state as RK4 left it,
/// so that a caller can look at what renormalising would hide (a quaternion whose norm
/// drifted, or that became NaN, which renormalising replaces by the identity) before
/// restoring it.
pub fn rk4_advance<S: Integrable>(s: &S, k: &[S::Derivative; 4], h: f64, out: &mut S) {
    s.advance_into([&k[0], &k[1], &k[2], &k[3]], RK4_WEIGHTS, h, out);
}

/// RK4's four stage derivatives k₁…k₄ of a step of length `h` from `s`, into `k`.
pub fn rk4_stages<S, F>(s: &S, h: f64, k: &mut [S::Derivative; 4], mut f: F)
where
    S: Integrable,
    F: FnMut(&S, &mut S::Derivative),
{
    let [k1, k2, k3, k4] = k;
    let mut stage = *s;
    f(s, k1);
    s.advance_into([&*k1], [1.0], h / 2.0, &mut stage);
    f(&stage, k2);
    s.advance_into([&*k2], [1.0], h / 2.0, &mut stage);
    f(&stage, k3);
    s.advance_into([&*k3], [1.0], h, &mut stage);
    f(&stage, k4);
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
        let mut s = self.start;
        self.start.advance_into(
            [&k[0], &k[1], &k[2], &k[3]],
            dense_weights(theta),
            self.h,
            &mut s,
        );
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
        fn advance_into<const N: usize>(
            &self,
            d: [&[f64; 2]; N],
            w: [f64; N],
            h: f64,
            out: &mut Osc,
        ) {
            *out = *self;
            for (dk, wk) in d.iter().zip(w) {
                out.0[0] += h * wk * dk[0];
                out.0[1] += h * wk * dk[1];
            }
        }
    }

    const OMEGA: f64 = 9.0; // rad/s, about the Otter's pitch mode
    const ZETA: f64 = 0.35;

    fn f(s: &Osc, out: &mut [f64; 2]) {
        *out = [
            s.0[1],
            -OMEGA * OMEGA * s.0[0] - 2.0 * ZETA * OMEGA * s.0[1],
        ];
    }

    fn stages(s: &Osc, h: f64) -> [[f64; 2]; 4] {
        let mut k = [[0.0; 2]; 4];
        rk4_stages(s, h, &mut k, f);
        k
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
            k: stages(&s, h),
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
                    k: stages(&s, h),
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
