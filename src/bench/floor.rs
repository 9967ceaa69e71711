//! The floor of a physics step: `tools/floors/floor6dof.c` in Rust, the same hand-written
//! 6-DOF Fossen RK4 step with the same arithmetic in the same order (M⁻¹ precomputed,
//! C_RB + C_A, linear + quadratic damping, restoring from the quaternion, fixed thrusters
//! through a 6×N allocation matrix, once-per-step actuator update, quaternion renormalised).
//! Not a simulator: the least one step can cost on this machine, against which a vehicle's
//! step is read as a ratio. The thruster count is a parameter (the C file's is 8) so that
//! each vehicle is held against a floor with as many actuators as it has.

// The C file's loops, index for index: the same arithmetic in the same order.
#![allow(clippy::needless_range_loop)]

/// One floor body with `N` thrusters. `N` is a compile-time constant, as the C file's 8 is:
/// its loops are then as unrollable as the C compiler's.
#[derive(Debug, Clone)]
pub struct Floor6Dof<const N: usize> {
    minv: [[f64; 6]; 6],
    a: [[f64; N]; 6],
    dl: [f64; 6],
    dq: [f64; 6],
    m: f64,
    w: f64,
    b: f64,
    rg: [f64; 3],
    rb: [f64; 3],
    ma: [f64; 6],
    i: [f64; 3],
    thrust: [f64; N],
    /// pos(3) quat(4) nu(6)
    s: [f64; 13],
    n: u64,
}

/// A floor of any thruster count, behind one call per step (an indirect call costs about a
/// nanosecond against the step's hundreds).
pub trait FloorStep {
    fn step(&mut self);
    /// The state: position, quaternion [w x y z], ν.
    fn state(&self) -> &[f64; 13];
    fn thrusters(&self) -> usize;
}

impl<const N: usize> Default for Floor6Dof<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Floor6Dof<N> {
    /// The C file's body: a BlueROV2 Heavy-sized 13.5 kg, 1 % buoyant, CG 2 cm below CO.
    pub fn new() -> Self {
        let m = 13.5;
        let w = m * 9.81;
        let ma = [6.36, 7.12, 18.68, 0.189, 0.135, 0.222];
        let i = [0.26, 0.23, 0.37];
        let mut minv = [[0.0; 6]; 6];
        for (r, row) in minv.iter_mut().enumerate() {
            for (c, x) in row.iter_mut().enumerate() {
                *x = if r == c {
                    1.0 / ((if r < 3 { m } else { i[r - 3] }) + ma[r])
                } else {
                    1e-4
                };
            }
        }
        let mut dl = [0.0; 6];
        let mut dq = [0.0; 6];
        for k in 0..6 {
            dl[k] = 5.0 + k as f64;
            dq[k] = 20.0 + k as f64;
        }
        let mut a = [[0.0; N]; 6];
        for (r, row) in a.iter_mut().enumerate() {
            for (c, x) in row.iter_mut().enumerate() {
                *x = (((r + c) % 3) as f64 - 1.0) * 0.5;
            }
        }
        Self {
            minv,
            a,
            dl,
            dq,
            m,
            w,
            b: 1.01 * w,
            rg: [0.0, 0.0, 0.02],
            rb: [0.0, 0.0, 0.0],
            ma,
            i,
            thrust: [0.0; N],
            s: [
                0.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            ],
            n: 0,
        }
    }

    #[inline(always)]
    fn deriv(&self, s: &[f64; 13], ds: &mut [f64; 13]) {
        let (w, x, y, z) = (s[3], s[4], s[5], s[6]);
        let nu = &s[7..13];
        let r = [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - w * z),
                2.0 * (x * z + w * y),
            ],
            [
                2.0 * (x * y + w * z),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - w * x),
            ],
            [
                2.0 * (x * z - w * y),
                2.0 * (y * z + w * x),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ];
        for k in 0..3 {
            ds[k] = r[k][0] * nu[0] + r[k][1] * nu[1] + r[k][2] * nu[2];
        }
        let (p, qq, rr) = (nu[3], nu[4], nu[5]);
        ds[3] = 0.5 * (-x * p - y * qq - z * rr);
        ds[4] = 0.5 * (w * p + y * rr - z * qq);
        ds[5] = 0.5 * (w * qq + z * p - x * rr);
        ds[6] = 0.5 * (w * rr + x * qq - y * p);
        let mut tau = [0.0; 6];
        for (k, t) in tau.iter_mut().enumerate() {
            for j in 0..N {
                *t += self.a[k][j] * self.thrust[j];
            }
        }
        // Coriolis: rigid body (CG at rg) + added mass, Fossen's skew forms.
        let (m, rg, inertia, ma) = (self.m, &self.rg, &self.i, &self.ma);
        let v = [nu[0], nu[1], nu[2]];
        let om = [p, qq, rr];
        let mv = [m * v[0], m * v[1], m * v[2]];
        let omxrg = cross(&om, rg);
        let iom = [inertia[0] * p, inertia[1] * qq, inertia[2] * rr];
        let t1 = cross(&om, &mv);
        let omxomxrg = cross(&om, &omxrg);
        let mut f = [0.0; 3];
        for k in 0..3 {
            f[k] = t1[k] + m * omxomxrg[k];
        }
        let t2 = cross(&om, &iom);
        let rgxf = cross(rg, &t1);
        let mut mo = [0.0; 3];
        for k in 0..3 {
            mo[k] = t2[k] + rgxf[k];
        }
        let a1 = [ma[0] * v[0], ma[1] * v[1], ma[2] * v[2]];
        let a2 = [ma[3] * p, ma[4] * qq, ma[5] * rr];
        let (ca1, ca2, ca3) = (cross(&om, &a1), cross(&v, &a1), cross(&om, &a2));
        for k in 0..3 {
            f[k] += ca1[k];
            mo[k] += ca2[k] + ca3[k];
        }
        // Restoring: weight at rg, buoyancy at rb, gravity direction in body = Rᵀ e_z.
        let gz = [r[2][0], r[2][1], r[2][2]];
        let mut fg = [0.0; 3];
        let mut fb3 = [0.0; 3];
        for k in 0..3 {
            fg[k] = self.w * gz[k];
            fb3[k] = -self.b * gz[k];
        }
        let tg = cross(rg, &fg);
        let tb = cross(&self.rb, &fb3);
        let mut rhs = [0.0; 6];
        for k in 0..3 {
            rhs[k] =
                tau[k] - f[k] - (self.dl[k] + self.dq[k] * nu[k].abs()) * nu[k] + fg[k] + fb3[k];
            rhs[k + 3] = tau[k + 3]
                - mo[k]
                - (self.dl[k + 3] + self.dq[k + 3] * nu[k + 3].abs()) * nu[k + 3]
                + tg[k]
                + tb[k];
        }
        for k in 0..6 {
            let mut acc = 0.0;
            for j in 0..6 {
                acc += self.minv[k][j] * rhs[j];
            }
            ds[7 + k] = acc;
        }
    }
}

#[inline(always)]
fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

impl<const N: usize> FloorStep for Floor6Dof<N> {
    fn step(&mut self) {
        const DT: f64 = 0.001;
        // The actuator update, once per step.
        for j in 0..N {
            self.thrust[j] = 10.0 * (1e-4 * self.n as f64 + j as f64).sin();
        }
        let s = self.s;
        let (mut k1, mut k2, mut k3, mut k4, mut tmp) =
            ([0.0; 13], [0.0; 13], [0.0; 13], [0.0; 13], [0.0; 13]);
        self.deriv(&s, &mut k1);
        for k in 0..13 {
            tmp[k] = s[k] + 0.5 * DT * k1[k];
        }
        self.deriv(&tmp, &mut k2);
        for k in 0..13 {
            tmp[k] = s[k] + 0.5 * DT * k2[k];
        }
        self.deriv(&tmp, &mut k3);
        for k in 0..13 {
            tmp[k] = s[k] + DT * k3[k];
        }
        self.deriv(&tmp, &mut k4);
        let mut s = s;
        for k in 0..13 {
            s[k] += DT / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k]);
        }
        let qn = (s[3] * s[3] + s[4] * s[4] + s[5] * s[5] + s[6] * s[6]).sqrt();
        for x in &mut s[3..7] {
            *x /= qn;
        }
        self.s = s;
        self.n += 1;
    }

    fn state(&self) -> &[f64; 13] {
        &self.s
    }

    fn thrusters(&self) -> usize {
        N
    }
}

/// The floor with `thrusters` thrusters (1 to [`crate::actuators::MAX_ACTUATORS`]); `None`
/// outside that range.
pub fn floor(thrusters: usize) -> Option<Box<dyn FloorStep + Send>> {
    macro_rules! counts {
        ($($n:literal)*) => {
            match thrusters {
                $($n => Some(Box::new(Floor6Dof::<$n>::new())),)*
                _ => None,
            }
        };
    }
    counts!(1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_actuator_count_has_a_floor() {
        assert!(floor(0).is_none());
        for n in 1..=crate::actuators::MAX_ACTUATORS {
            assert_eq!(floor(n).unwrap().thrusters(), n);
        }
        assert!(floor(crate::actuators::MAX_ACTUATORS + 1).is_none());
    }

    /// The C file's state after 10 000 steps (its loop cut to 10 000 and the state printed
    /// with %.17g; `cc -O2`, without `-march=native`, whose fused multiply-adds change the
    /// last digits): the port is the same arithmetic.
    #[test]
    // As the C program printed them: %.17g gives back the same f64.
    #[allow(clippy::excessive_precision)]
    fn the_port_steps_as_the_c_floor_does() {
        let c = [
            1.5572064337012739,
            2.9053871482819269,
            -0.51166309367178642,
            0.010173335195038592,
            0.22877429329964716,
            0.81662889159783469,
            -0.52978871202013023,
            -0.21771683936871611,
            0.44091588954462452,
            -0.18031161271380314,
            -0.11132894026383131,
            0.31384605540203592,
            -0.078610917174572872,
        ];
        let mut f = Floor6Dof::<8>::new();
        for _ in 0..10_000 {
            f.step();
        }
        for (i, (rust, c)) in f.state().iter().zip(c).enumerate() {
            assert!(
                (rust - c).abs() < 1e-12,
                "state {i}: {rust} against C's {c}"
            );
        }
    }

    #[test]
    fn the_floor_stays_a_unit_quaternion_and_finite() {
        let mut f = Floor6Dof::<8>::new();
        for _ in 0..10_000 {
            f.step();
        }
        let s = f.state();
        assert!(s.iter().all(|x| x.is_finite()));
        let qn = s[3..7].iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((qn - 1.0).abs() < 1e-12);
    }
}
