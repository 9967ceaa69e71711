//! The rigid-body state η, ν of the seeds, with the attitude as a quaternion.

use crate::math::{euler_of, Euler};
use nalgebra::{Quaternion, UnitQuaternion, Vector3, Vector6};

/// Position NED (m), attitude body→NED, body linear (m/s) and angular (rad/s) velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    pub position_ned: Vector3<f64>,
    /// Kept unit by the integrator (renormalised after every step).
    pub attitude: Quaternion<f64>,
    pub velocity_body: Vector3<f64>,
    pub rates_body: Vector3<f64>,
}

impl Default for BodyState {
    fn default() -> Self {
        Self {
            position_ned: Vector3::zeros(),
            attitude: Quaternion::identity(),
            velocity_body: Vector3::zeros(),
            rates_body: Vector3::zeros(),
        }
    }
}

impl BodyState {
    /// ν = [u v w p q r].
    pub fn nu(&self) -> Vector6<f64> {
        let v = &self.velocity_body;
        let w = &self.rates_body;
        Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
    }

    pub fn unit_attitude(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_quaternion(self.attitude)
    }

    pub fn euler(&self) -> Euler {
        euler_of(&self.unit_attitude())
    }

    /// Velocity in NED (m/s).
    pub fn velocity_ned(&self) -> Vector3<f64> {
        self.unit_attitude() * self.velocity_body
    }

    pub fn renormalize(&mut self) {
        let n = self.attitude.norm();
        if n > 0.0 && n.is_finite() {
            self.attitude /= n;
        } else {
            self.attitude = Quaternion::identity();
        }
    }
}

/// Time derivative of a [`BodyState`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyDerivative {
    pub position_ned: Vector3<f64>,
    pub attitude: Quaternion<f64>,
    pub velocity_body: Vector3<f64>,
    pub rates_body: Vector3<f64>,
}

impl BodyDerivative {
    pub fn zero() -> Self {
        Self {
            position_ned: Vector3::zeros(),
            attitude: Quaternion::new(0.0, 0.0, 0.0, 0.0),
            velocity_body: Vector3::zeros(),
            rates_body: Vector3::zeros(),
        }
    }

    /// ν̇.
    pub fn nu_dot(&self) -> Vector6<f64> {
        let v = &self.velocity_body;
        let w = &self.rates_body;
        Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
    }
}

impl BodyState {
    /// `self + h·d` (one RK stage).
    pub fn advanced(&self, d: &BodyDerivative, h: f64) -> BodyState {
        BodyState {
            position_ned: self.position_ned + d.position_ned * h,
            attitude: self.attitude + d.attitude * h,
            velocity_body: self.velocity_body + d.velocity_body * h,
            rates_body: self.rates_body + d.rates_body * h,
        }
    }
}

impl BodyDerivative {
    /// `Σ wᵢ·dᵢ` for the RK4 combination.
    pub fn weighted(ds: [&BodyDerivative; 4], w: [f64; 4]) -> BodyDerivative {
        let mut out = BodyDerivative::zero();
        for (d, wi) in ds.iter().zip(w) {
            out.position_ned += d.position_ned * wi;
            out.attitude += d.attitude * wi;
            out.velocity_body += d.velocity_body * wi;
            out.rates_body += d.rates_body * wi;
        }
        out
    }
}
