//! Dissipative and lift forces of the hull: damping, cross-flow drag, hull lift and drag.

use nalgebra::{Matrix6, Vector6};

/// Linear plus quadratic damping force on the body, `−D(ν_r)·ν_r`, with optional per-DOF
/// fading of the linear part by `exp(−k·U_r)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Damping {
    pub linear: Matrix6<f64>,
    pub quadratic: Vector6<f64>,
    pub linear_decay: Vector6<f64>,
    /// D_L is diagonal (most files give it so): six products, not thirty-six.
    diagonal: bool,
    /// Some DOF's linear part fades.
    decays: bool,
}

impl Damping {
    pub fn new(linear: Matrix6<f64>, quadratic: Vector6<f64>, linear_decay: Vector6<f64>) -> Self {
        let diagonal = (0..6).all(|i| (0..6).all(|j| i == j || linear[(i, j)] == 0.0));
        Self {
            linear,
            quadratic,
            linear_decay,
            diagonal,
            decays: linear_decay.iter().any(|&k| k != 0.0),
        }
    }

    /// The damping force at ν_r (the fading, if any, by the speed through the water |ν_r,1..3|).
    pub fn force(&self, nu_r: &Vector6<f64>) -> Vector6<f64> {
        let mut lin = if self.diagonal {
            self.linear.diagonal().component_mul(nu_r)
        } else {
            self.linear * nu_r
        };
        if self.decays {
            // Only here: a square root an evaluation that most vehicles do not need.
            let speed_r = nu_r.fixed_rows::<3>(0).norm();
            for i in 0..6 {
                if self.linear_decay[i] != 0.0 {
                    lin[i] *= (-self.linear_decay[i] * speed_r).exp();
                }
            }
        }
        let quad = self
            .quadratic
            .component_mul(&nu_r.abs())
            .component_mul(nu_r);
        -(lin + quad)
    }
}

/// Hoerner's 2-D cross-flow drag coefficient against B/(2T) (Fossen 2021, Fig. 6.6; the
/// digitised curve of gnc.py's `Hoerner`), linearly interpolated and held at the ends.
pub fn hoerner(beam: f64, draft: f64) -> f64 {
    const B_OVER_2T: [f64; 20] = [
        0.0109, 0.1766, 0.3530, 0.4519, 0.4728, 0.4929, 0.4933, 0.5585, 0.6464, 0.8336, 0.9880,
        1.3081, 1.6392, 1.8600, 2.3129, 2.6000, 3.0088, 3.4508, 3.7379, 4.0031,
    ];
    const CD: [f64; 20] = [
        1.9661, 1.9657, 1.8976, 1.7872, 1.5837, 1.2786, 1.2108, 1.0836, 0.9986, 0.8796, 0.8284,
        0.7599, 0.6914, 0.6571, 0.6307, 0.5962, 0.5868, 0.5859, 0.5599, 0.5593,
    ];
    interp1(&B_OVER_2T, &CD, beam / (2.0 * draft))
}

/// Piecewise-linear interpolation on increasing `xs`, clamped at the ends.
pub fn interp1(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    if x <= xs[0] {
        return ys[0];
    }
    let last = xs.len() - 1;
    if x >= xs[last] {
        return ys[last];
    }
    let i = xs.partition_point(|&v| v <= x) - 1;
    let t = (x - xs[i]) / (xs[i + 1] - xs[i]);
    ys[i] + t * (ys[i + 1] - ys[i])
}

/// Strip-theory cross-flow drag in sway and yaw (Fossen 2021, eq. 6.128; `crossFlowDrag`):
/// `Y = −½ρ∫T·C_d·|v_r + x·r|(v_r + x·r) dx`, `N = −½ρ∫x·T·C_d·|…|(…) dx` over the length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrossFlowDrag {
    pub length: f64,
    pub draft: f64,
    pub drag_coefficient: f64,
    pub strips: usize,
    pub rule: StripRule,
}

/// How the strip integral is summed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StripRule {
    /// The trapezoidal rule over `strips` equal intervals: the integral over the length.
    Trapezoid,
    /// gnc.py's `crossFlowDrag`: the `strips + 1` node values each times a full strip width,
    /// i.e. a hull one strip longer (5 % more drag at 20 strips). For matching that model.
    NodeSum,
}

impl CrossFlowDrag {
    pub fn force(&self, nu_r: &Vector6<f64>, rho: f64) -> Vector6<f64> {
        let (v_r, r) = (nu_r[1], nu_r[5]);
        let n = self.strips.max(1) as f64;
        let dx = self.length / n;
        let x0 = -self.length / 2.0;
        // The local cross-flow g = v_r + x·r at the nodes x_i = x0 + i·dx is affine in i, so
        // |g|·g keeps its sign on each side of g's root, and there Σ|g|g and Σ x·|g|g are
        // polynomials in the number of nodes: two closed forms instead of a loop over the
        // nodes at every evaluation (four a step, for each hull). The constant ½ρT·C_d is
        // taken out.
        let nodes = Nodes {
            a: v_r + x0 * r,
            b: dx * r,
            x0,
            dx,
        };
        let split = nodes.sign_change(n);
        let (mut y, mut nm) = nodes.run_sums(0.0, split - 1.0);
        if split <= n {
            let (y2, nm2) = nodes.run_sums(split, n);
            y += y2;
            nm += nm2;
        }
        // Each node above was a full strip wide; the two ends have their own width.
        let end_width = match self.rule {
            StripRule::Trapezoid => 0.5 * dx,
            StripRule::NodeSum => dx,
        };
        let x1 = x0 + n * dx;
        let (c0, c1) = (nodes.cross(0.0), nodes.cross(n));
        let k = 0.5 * rho * self.draft * self.drag_coefficient;
        y = y * dx + (c0 + c1) * (end_width - dx);
        nm = nm * dx + (x0 * c0 + x1 * c1) * (end_width - dx);
        Vector6::new(0.0, -k * y, 0.0, 0.0, 0.0, -k * nm)
    }
}

/// The strip nodes of [`CrossFlowDrag`]: node i at x0 + i·dx, with local cross-flow
/// g(i) = a + b·i. Node numbers are whole f64s: converting an integer index to f64 at every
/// use cost more than the arithmetic (x86-64 has no one-instruction u64 → f64).
struct Nodes {
    a: f64,
    b: f64,
    x0: f64,
    dx: f64,
}

impl Nodes {
    fn g(&self, i: f64) -> f64 {
        self.a + self.b * i
    }

    fn cross(&self, i: f64) -> f64 {
        let g = self.g(i);
        g.abs() * g
    }

    /// The first node (1..=n) where g's sign differs from node 0's, or n + 1 if none. g is
    /// monotone in i, also as rounded, so it changes sign at most once, and only if the last
    /// node's sign is not the first's (not for r = 0, nor for a NaN flow, which stays NaN):
    /// then the root, truncated, and a step to the exact node.
    fn sign_change(&self, n: f64) -> f64 {
        let first = self.g(0.0) >= 0.0;
        if (self.g(n) >= 0.0) == first {
            return n + 1.0;
        }
        // `max` first: were the root NaN (an infinite flow), it would become 1.
        let mut at = ((-self.a / self.b).max(1.0).min(n) as i64) as f64;
        while at > 1.0 && (self.g(at - 1.0) >= 0.0) != first {
            at -= 1.0;
        }
        while at <= n && (self.g(at) >= 0.0) == first {
            at += 1.0;
        }
        at
    }

    /// Σ|g|g and Σ x·|g|g over the nodes lo..=hi, where g has one sign. Counted from the end
    /// nearer g's root, g_k = g₀ + c·k grows away from zero (g₀ and c of one sign), so the
    /// sums of g_k² and k·g_k² by the power sums of k have no cancellation.
    fn run_sums(&self, lo: f64, hi: f64) -> (f64, f64) {
        let (start, far, toward) = if self.g(lo).abs() <= self.g(hi).abs() {
            (lo, hi, 1.0)
        } else {
            (hi, lo, -1.0)
        };
        let m = hi - lo;
        // Σk⁰…Σk³ for k = 0..=m (exact in f64 for any hull's strip count).
        let q1 = m * (m + 1.0) / 2.0;
        let (q0, q2, q3) = (m + 1.0, q1 * (2.0 * m + 1.0) / 3.0, q1 * q1);
        let (g0, c) = (self.g(start), toward * self.b);
        let sum_g2 = g0 * g0 * q0 + 2.0 * g0 * c * q1 + c * c * q2;
        let sum_kg2 = g0 * g0 * q1 + 2.0 * g0 * c * q2 + c * c * q3;
        let sign = if self.g(far) >= 0.0 { 1.0 } else { -1.0 };
        let x_start = self.x0 + start * self.dx;
        (
            sign * sum_g2,
            sign * (x_start * sum_g2 + toward * self.dx * sum_kg2),
        )
    }
}

/// Lift and drag of a streamlined hull in the vertical plane (Beard & McLain 2012; Fossen's
/// `forceLiftDrag`): α = atan2(w_r, u_r), C_L = C_Lα·α with C_Lα = πA/(1 + √(1 + (A/2)²)),
/// C_D = C_D0 + C_L²/(π·e·A), A = b²/S.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HullLiftDrag {
    pub span: f64,
    pub area: f64,
    pub cd0: f64,
    pub oswald: f64,
}

impl HullLiftDrag {
    pub fn force(&self, nu_r: &Vector6<f64>, rho: f64) -> Vector6<f64> {
        let speed_sq = nu_r[0] * nu_r[0] + nu_r[1] * nu_r[1] + nu_r[2] * nu_r[2];
        if speed_sq == 0.0 {
            return Vector6::zeros();
        }
        let alpha = nu_r[2].atan2(nu_r[0]);
        let ar = self.span * self.span / self.area;
        let cl_alpha = std::f64::consts::PI * ar / (1.0 + (1.0 + (ar / 2.0).powi(2)).sqrt());
        let cl = cl_alpha * alpha;
        let cd = self.cd0 + cl * cl / (std::f64::consts::PI * self.oswald * ar);
        let q = 0.5 * rho * speed_sq * self.area;
        let (drag, lift) = (q * cd, q * cl);
        // sin α and cos α of α = atan2(w_r, u_r), from the flow itself (no sine and cosine
        // at every evaluation); with no flow in the x–z plane, α = atan2(0, 0) = 0.
        let speed_xz = (nu_r[0] * nu_r[0] + nu_r[2] * nu_r[2]).sqrt();
        let (sa, ca) = if speed_xz > 0.0 {
            (nu_r[2] / speed_xz, nu_r[0] / speed_xz)
        } else {
            (0.0, 1.0)
        };
        Vector6::new(
            -ca * drag + sa * lift,
            0.0,
            -sa * drag - ca * lift,
            0.0,
            0.0,
            0.0,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The strip sum as written in Fossen's `crossFlowDrag`: node by node, in order; and the
    /// sums of its terms' magnitudes (for a tolerance where bow and stern cancel).
    fn node_by_node(cf: &CrossFlowDrag, v_r: f64, r: f64, rho: f64) -> [f64; 4] {
        let n = cf.strips.max(1);
        let dx = cf.length / n as f64;
        let k = 0.5 * rho * cf.draft * cf.drag_coefficient;
        let (mut y, mut nm, mut y_abs, mut nm_abs) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..=n {
            let x = -cf.length / 2.0 + i as f64 * dx;
            let end = i == 0 || i == n;
            let w = if end && cf.rule == StripRule::Trapezoid {
                0.5 * dx
            } else {
                dx
            };
            let vl = v_r + x * r;
            y -= k * vl.abs() * vl * w;
            nm -= k * x * vl.abs() * vl * w;
            y_abs += k * vl * vl * w;
            nm_abs += k * (x * vl * vl * w).abs();
        }
        [y, nm, y_abs, nm_abs]
    }

    #[test]
    fn the_cross_flow_sum_is_the_strip_sum_node_by_node() {
        for rule in [StripRule::Trapezoid, StripRule::NodeSum] {
            for strips in [1, 2, 3, 4, 5, 7, 8, 20, 21] {
                let cf = CrossFlowDrag {
                    length: 2.0,
                    draft: 0.13,
                    drag_coefficient: 0.9,
                    strips,
                    rule,
                };
                // Sway alone, yaw alone, both with the sign change inside the hull, the root
                // exactly at a node (v_r = 0.1·r at 20 strips of 2 m: x = −0.1), and a spread.
                let mut cases = vec![
                    (0.3, 0.0),
                    (0.0, -0.4),
                    (0.2, 0.5),
                    (-0.7, 0.9),
                    (1e-3, -2.0),
                    (0.05, 0.5),
                    (-1.0, 1.0),
                    (0.0, 0.0),
                    (1e-12, 3.0),
                ];
                let mut x: u64 = 0x2545_F491_4F6C_DD1D;
                for _ in 0..400 {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    let u = |shift: u32| ((x >> shift) & 0xFFFF) as f64 / 32768.0 - 1.0;
                    cases.push((2.0 * u(0), 3.0 * u(16)));
                    cases.push((u(32) * 1e-4, u(48)));
                }
                for (v_r, r) in cases {
                    let nu = Vector6::new(1.0, v_r, 0.0, 0.0, 0.0, r);
                    let f = cf.force(&nu, 1025.0);
                    let [y, nm, y_abs, nm_abs] = node_by_node(&cf, v_r, r, 1025.0);
                    let close = |a: f64, b: f64, scale: f64| (a - b).abs() <= 1e-13 * scale;
                    assert!(
                        close(f[1], y, y_abs) && close(f[5], nm, nm_abs),
                        "{rule:?} {strips} v_r {v_r} r {r}: {f} vs {y} {nm}"
                    );
                    assert_eq!([f[0], f[2], f[3], f[4]], [0.0; 4]);
                }
                // A flow gone NaN stays NaN (for the blow-up check to see), and ends.
                let f = cf.force(&Vector6::new(0.0, f64::NAN, 0.0, 0.0, 0.0, 0.3), 1025.0);
                assert!(f[1].is_nan() && f[5].is_nan());
                let f = cf.force(
                    &Vector6::new(0.0, 0.2, 0.0, 0.0, 0.0, f64::INFINITY),
                    1025.0,
                );
                assert!(!f[1].is_finite());
            }
        }
    }

    /// The hull's lift and drag as Fossen's `forceLiftDrag` writes them, with the sine and
    /// cosine of α taken by the functions.
    #[test]
    fn hull_lift_and_drag_are_fossens_force_lift_drag() {
        let hull = HullLiftDrag {
            span: 0.19,
            area: 0.19 * 1.6,
            cd0: 0.42,
            oswald: 0.7,
        };
        let oracle = |nu: &Vector6<f64>| {
            let speed_sq = nu[0] * nu[0] + nu[1] * nu[1] + nu[2] * nu[2];
            let alpha = nu[2].atan2(nu[0]);
            let ar = hull.span * hull.span / hull.area;
            let cl_alpha = std::f64::consts::PI * ar / (1.0 + (1.0 + (ar / 2.0).powi(2)).sqrt());
            let cl = cl_alpha * alpha;
            let cd = hull.cd0 + cl * cl / (std::f64::consts::PI * hull.oswald * ar);
            let q = 0.5 * 1025.0 * speed_sq * hull.area;
            let (sa, ca) = alpha.sin_cos();
            [-ca * q * cd + sa * q * cl, -sa * q * cd - ca * q * cl]
        };
        let mut x: u64 = 0x1234_5678_9ABC_DEF1;
        let mut cases = vec![
            Vector6::new(0.0, 0.5, 0.0, 0.0, 0.0, 0.0),
            Vector6::new(-1.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            Vector6::new(0.0, 0.0, -0.3, 0.0, 0.0, 0.0),
        ];
        for _ in 0..1000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let u = |shift: u32| ((x >> shift) & 0xFFFF) as f64 / 16384.0 - 2.0;
            cases.push(Vector6::new(u(0), u(16), u(32), 0.0, 0.0, u(48)));
        }
        for nu in cases {
            let f = hull.force(&nu, 1025.0);
            let [fx, fz] = oracle(&nu);
            let scale = 1e-12 * (1.0 + fx.abs() + fz.abs());
            assert!(
                (f[0] - fx).abs() <= scale && (f[2] - fz).abs() <= scale,
                "{nu}: {f} vs {fx} {fz}"
            );
            assert_eq!([f[1], f[3], f[4], f[5]], [0.0; 4]);
        }
    }
}
