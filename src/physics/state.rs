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

impl Default for BodyDerivative {
    fn default() -> Self {
        Self::zero()
    }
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
    /// `out = self + h·Σ wᵢ·dᵢ` ([`crate::physics::integrator::Integrable::advance_into`]).
    /// Always inlined into the simulator state's: called apart, its 13 numbers went through
    /// the stack, and whether LLVM inlined it changed with unrelated edits (±300 instructions
    /// a step).
    #[inline(always)]
    pub fn advance_into<const N: usize>(
        &self,
        ds: [&BodyDerivative; N],
        w: [f64; N],
        h: f64,
        out: &mut BodyState,
    ) {
        // Σ wᵢ·dᵢ first, then one addition to the state: a position of kilometres takes the
        // step's increment once, not four rounded parts of it.
        let mut sum = BodyDerivative::zero();
        for (d, wi) in ds.iter().zip(w) {
            sum.position_ned += d.position_ned * wi;
            sum.attitude += d.attitude * wi;
            sum.velocity_body += d.velocity_body * wi;
            sum.rates_body += d.rates_body * wi;
        }
        out.position_ned = self.position_ned + sum.position_ned * h;
        out.attitude = self.attitude + sum.attitude * h;
        out.velocity_body = self.velocity_body + sum.velocity_body * h;
        out.rates_body = self.rates_body + sum.rates_body * h;
    }
}

/// What the outside world can observe of the vehicle at one instant (truth, no noise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    pub time_us: u64,
    pub position_ned: Vector3<f64>,
    pub attitude: UnitQuaternion<f64>,
    pub euler: Euler,
    pub velocity_ned: Vector3<f64>,
    pub velocity_body: Vector3<f64>,
    pub rates_body: Vector3<f64>,
    /// Acceleration of CO in the inertial frame, body axes (m/s²).
    pub acceleration_body: Vector3<f64>,
    /// What an accelerometer at CO reads: acceleration minus gravity, body axes (m/s²).
    pub specific_force_body: Vector3<f64>,
    pub submerged_fraction: f64,
}
