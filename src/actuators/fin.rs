//! A control surface (rudder, fin, stern plane): lift and drag from its section coefficients.
//!
//! Two ways to find the angle of attack, chosen per fin in the vehicle file:
//! - **local flow** (the default, the physically fuller model): the surface sees the water's
//!   velocity at its own place, v + ω × r, so a turning or pitching hull's sideslip at the tail
//!   changes the fin's angle of attack, and lift is perpendicular to that flow;
//! - **deflection only**, as Fossen's REMUS 100 model (`remus100.py`) computes it: α = δ, the
//!   dynamic pressure from the body's velocity in the fin's plane without the rotation
//!   (U² = u² + v² for a rudder, u² + w² for a stern plane), lift along the body axis normal to
//!   the chord at rest and drag along the chord. It ignores the hull's own incidence at the fin,
//!   which the reference's hydrodynamic derivatives account for elsewhere.

use super::foil::FoilCoefficients;
use crate::math::unwrap_angle;
use crate::physics::fossen::wrench_at;
use nalgebra::{Unit, Vector3, Vector6};

/// How a fin's angle of attack and dynamic pressure are found (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Incidence {
    #[default]
    LocalFlow,
    DeflectionOnly,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Fin {
    pub position: Vector3<f64>,
    /// Span axis; positive deflection turns the chord right-handed about it.
    pub hinge_axis: Unit<Vector3<f64>>,
    /// Chord (towards the leading edge) at zero deflection, perpendicular to the hinge.
    pub chord: Unit<Vector3<f64>>,
    pub area: f64,
    pub chord_length: f64,
    pub max_deflection: f64,
    /// rad/s; infinite when not limited.
    pub rate_limit: f64,
    pub time_constant: f64,
    pub coefficients: FoilCoefficients,
    pub incidence: Incidence,
}

/// Lift, drag and angle of attack of one evaluation (for logs and tests).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FinForces {
    pub wrench: Vector6<f64>,
    pub alpha: f64,
    pub lift: f64,
    pub drag: f64,
}

impl Fin {
    /// Chord direction at deflection δ (Rodrigues' rotation about the hinge).
    pub fn chord_at(&self, delta: f64) -> Vector3<f64> {
        let s = self.hinge_axis.as_ref();
        let c = self.chord.as_ref();
        c * delta.cos() + s.cross(c) * delta.sin()
    }

    /// Forces at deflection δ (rad) for the body's velocity relative to the water `v_r`
    /// (body axes) and rates ω.
    pub fn forces(
        &self,
        delta: f64,
        v_r: &Vector3<f64>,
        omega: &Vector3<f64>,
        rho: f64,
    ) -> FinForces {
        let s = self.hinge_axis.as_ref();
        // Velocity of the surface through the water, without its spanwise part.
        let v_surface = match self.incidence {
            Incidence::LocalFlow => v_r + omega.cross(&self.position),
            Incidence::DeflectionOnly => *v_r,
        };
        let v_plane = v_surface - s * s.dot(&v_surface);
        let speed_sq = v_plane.norm_squared();
        if speed_sq < 1e-12 {
            return FinForces {
                wrench: Vector6::zeros(),
                alpha: 0.0,
                lift: 0.0,
                drag: 0.0,
            };
        }
        // The water comes at the surface from the direction it moves in; in the
        // deflection-only model, always along the chord at rest, so that the angle between
        // the two is the deflection itself (wrapped, as the arctangent would give it): no
        // sine, cosine and arctangent at every stage.
        let (towards_flow, alpha) = match self.incidence {
            Incidence::LocalFlow => {
                let towards_flow = v_plane / speed_sq.sqrt();
                let chord = self.chord_at(delta);
                let alpha = s
                    .dot(&towards_flow.cross(&chord))
                    .atan2(towards_flow.dot(&chord));
                (towards_flow, alpha)
            }
            Incidence::DeflectionOnly => (*self.chord.as_ref(), unwrap_angle(0.0, delta)),
        };
        let (cl, cd, cm) = self.coefficients.at(alpha);
        let q = 0.5 * rho * speed_sq * self.area;
        let lift_dir = s.cross(&towards_flow);
        let force = lift_dir * (q * cl) - towards_flow * (q * cd);
        let mut wrench = wrench_at(&force, &self.position);
        if cm != 0.0 {
            let m = s * (q * self.chord_length * cm);
            wrench[3] += m.x;
            wrench[4] += m.y;
            wrench[5] += m.z;
        }
        FinForces {
            wrench,
            alpha,
            lift: q * cl,
            drag: q * cd,
        }
    }

    /// The lag the deflection follows (s): the file's, or without one 10 ms, so that a
    /// rate-limited servo slews to its target without chattering around it.
    pub fn effective_time_constant(&self) -> f64 {
        if self.time_constant > 0.0 {
            self.time_constant
        } else {
            0.01
        }
    }
}
