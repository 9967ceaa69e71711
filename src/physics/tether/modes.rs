//! The tether's natural periods and the step its line needs, for `check` and for the
//! sub-stepping: the discrete line's stiffest modes and RK4's stability region
//! ([`crate::stability::rk4_max_step`]).
//!
//! The stiffest mode is axial: neighbouring nodes moving against each other on their
//! segments, λ² + 4·(BA/l)/m·λ + 4·(EA/l)/m = 0 with m = (μ + ρ·A·Cₐₜ)·l the node's mass along
//! the line; the seabed under a node adds λ² + (c_b·d/m')·λ + k_b·d/m' = 0 (m' with the normal
//! added mass). The slow ones are the whole line's: its first axial mode (fixed ends, taut),
//! 2L/√(EA/m_a), and its first string mode across, 2L/√(T/m_n), under its mean tension.

use super::line::{Line, Water};
use crate::stability::rk4_max_step;
use nalgebra::Complex;

/// The fraction of the stiffest mode's largest stable RK4 step the line takes: stable with
/// room for what the linearisation leaves out (drag grows with speed, a snatch raises the
/// tension), and accurate on everything slower.
pub const SUBSTEP_FRACTION: f64 = 0.5;

/// What `check` prints of a tether, and the sub-step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Modes {
    /// Period of the discrete line's highest axial mode (s) and its damping ratio.
    pub highest_axial_period: f64,
    pub highest_axial_damping: f64,
    /// The whole line's first axial period, taut, with fixed ends (s).
    pub first_axial_period: f64,
    /// The whole line's first string period across it under `mean_tension` (s); infinite when
    /// slack.
    pub first_string_period: f64,
    pub mean_tension: f64,
    /// The seabed contact's stiffest eigenvalue's magnitude (1/s), if the line reaches it.
    pub seabed_rate: Option<f64>,
    /// The longest stable RK4 step of the line (s), and the one it takes.
    pub max_step: f64,
    pub substep: f64,
}

/// λ of an oscillator λ² + 2ζω·λ + ω² = 0, the stiffer root when overdamped.
fn eigenvalue(omega: f64, zeta: f64) -> Complex<f64> {
    if zeta < 1.0 {
        Complex::new(-zeta * omega, omega * (1.0 - zeta * zeta).sqrt())
    } else {
        Complex::new(-omega * (zeta + (zeta * zeta - 1.0).sqrt()), 0.0)
    }
}

impl Modes {
    /// The modes of `line` under `mean_tension` (N), with the seabed's if it `reaches_seabed`.
    pub fn of(line: &Line, water: &Water, mean_tension: f64, reaches_seabed: bool) -> Self {
        let p = &line.props;
        let l = line.segment_length;
        let length = line.length();
        let displaced = water.density * p.area();
        let axial_per_m = p.mass_per_m + displaced * p.ca_tangential;
        let normal_per_m = p.mass_per_m + displaced * p.ca_normal;
        let (k, c, m) = (p.ea / l, p.internal_damping / l, axial_per_m * l);
        let omega = 2.0 * (k / m).sqrt();
        let zeta = 4.0 * c / m / (2.0 * omega);
        let axial = eigenvalue(omega, zeta);
        let m_n = normal_per_m * l;
        let (kb, cb) = (
            p.seabed_stiffness * p.diameter * l,
            p.seabed_damping * p.diameter * l,
        );
        let omega_b = (kb / m_n).sqrt();
        let seabed =
            reaches_seabed.then(|| eigenvalue(omega_b, cb / m_n / (2.0 * omega_b.max(1e-300))));
        let max_step = [Some(axial), seabed]
            .into_iter()
            .flatten()
            .filter_map(rk4_max_step)
            .fold(f64::INFINITY, f64::min);
        let string_speed = (mean_tension.max(0.0) / normal_per_m).sqrt();
        Self {
            highest_axial_period: 2.0 * std::f64::consts::PI / omega,
            highest_axial_damping: zeta,
            first_axial_period: 2.0 * length / (p.ea / axial_per_m).sqrt(),
            first_string_period: if string_speed > 0.0 {
                2.0 * length / string_speed
            } else {
                f64::INFINITY
            },
            mean_tension,
            seabed_rate: seabed.map(|l| l.norm()),
            max_step,
            substep: SUBSTEP_FRACTION * max_step,
        }
    }

    /// Sub-steps of the line in a vehicle step of `h` (s).
    pub fn substeps(&self, h: f64) -> u32 {
        if self.substep.is_finite() && self.substep > 0.0 {
            (h / self.substep).ceil().clamp(1.0, 1e6) as u32
        } else {
            1
        }
    }
}
