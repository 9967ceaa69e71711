//! A propeller driven at a shaft speed n (with a first-order lag on n), as Fossen's Otter and
//! REMUS 100 models have it.

use nalgebra::{Unit, Vector3};

#[derive(Debug, Clone, PartialEq)]
pub enum PropellerThrust {
    /// T = k·n·|n|, k forward or reverse (n in the file's unit).
    Quadratic { k_forward: f64, k_reverse: f64 },
    /// Open water: T = ρ·D⁴·(K_T0·|n|n + s_T·(V_a/D)·|n|) for n > 0 (K_T linear in
    /// J = V_a/(nD) with slope s_T), ρ·D⁴·K_T0·|n|n in reverse; torque likewise with D⁵.
    /// n in rev/s.
    OpenWater {
        diameter: f64,
        kt0: f64,
        kt_slope: f64,
        kq0: f64,
        kq_slope: f64,
        wake_fraction: f64,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Propeller {
    pub position: Vector3<f64>,
    pub direction: Unit<Vector3<f64>>,
    /// Shaft speed limits in the file's unit.
    pub shaft_speed_max: f64,
    pub shaft_speed_min: f64,
    /// Converts the file's unit to rev/s.
    pub to_rev_per_s: f64,
    pub time_constant: f64,
    pub thrust: PropellerThrust,
    pub thrust_deduction: f64,
    pub torque_reaction_factor: f64,
}

impl Propeller {
    /// Commanded shaft speed of a normalised command.
    pub fn target(&self, command: f64) -> f64 {
        if command >= 0.0 {
            command * self.shaft_speed_max
        } else {
            -command * self.shaft_speed_min
        }
    }

    /// Thrust (N) and shaft torque (N·m) at shaft speed `n` and speed through water `speed`.
    pub fn thrust_torque(&self, n: f64, speed: f64, rho: f64) -> (f64, f64) {
        let n = n.clamp(self.shaft_speed_min, self.shaft_speed_max);
        match self.thrust {
            PropellerThrust::Quadratic {
                k_forward,
                k_reverse,
            } => {
                let k = if n > 0.0 { k_forward } else { k_reverse };
                (k * n * n.abs(), 0.0)
            }
            PropellerThrust::OpenWater {
                diameter: d,
                kt0,
                kt_slope,
                kq0,
                kq_slope,
                wake_fraction,
            } => {
                let n_rps = n * self.to_rev_per_s;
                let d4 = rho * d.powi(4);
                if n_rps > 0.0 {
                    let va_over_d = (1.0 - wake_fraction) * speed / d;
                    let t = d4 * (kt0 * n_rps * n_rps + kt_slope * va_over_d * n_rps);
                    let q = d4 * d * (kq0 * n_rps * n_rps + kq_slope * va_over_d * n_rps);
                    (t, q)
                } else {
                    (
                        d4 * kt0 * n_rps.abs() * n_rps,
                        d4 * d * kq0 * n_rps.abs() * n_rps,
                    )
                }
            }
        }
    }
}
