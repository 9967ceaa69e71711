//! Wheeled ground robots, simulated kinematically from the seeds' actuation models
//! (II – Models, c): wheel speeds and steering angles are the robot's joints, each with a
//! first-order lag and speed/angle/rate limits; the body twist follows from them.
//!
//! - unicycle (differential drive): u = R(ω_L + ω_R)/2, r = R(ω_L − ω_R)/track, v = 0;
//! - car: rear-wheel drive, Ackermann front wheels placed on the instantaneous centre of
//!   rotation; the steering joint is the mean angle (δ_L + δ_R)/2, as in the seeds;
//! - omni3: Swedish wheels at α = π/3, −π/3, π, w = −(1/R)·A⁻¹·ν;
//! - Mecanum: w = (1/R)·A⁻¹·ν with the seeds' ±1, −(L1 + L2) matrix;
//! - pseudo-omni: four independently steered and driven wheels (Neobotix MPO700); wheel
//!   angles and speeds from the commanded twist through the ICR, the twist back from the
//!   wheels by least squares.
//!
//! Frames: NED at home, body FRD; r > 0 turns clockwise seen from above. The body origin
//! CO is at the centre of the robot (for the car, the middle of the rear axle), `height`
//! above the ground.

use nalgebra::{Matrix3, SMatrix, Vector2, Vector3};

/// Most joints (wheel speeds and steering angles) a robot has.
pub const MAX_JOINTS: usize = 8;
pub type Joints = [f64; MAX_JOINTS];

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WheeledKind {
    Unicycle,
    Ackermann,
    Omni3,
    Mecanum,
    PseudoOmni,
}

impl WheeledKind {
    /// The command inputs, in order (these are the vehicle's "actuators").
    pub fn inputs(self) -> &'static [&'static str] {
        match self {
            WheeledKind::Unicycle => &["left", "right"],
            WheeledKind::Ackermann => &["steering", "throttle"],
            WheeledKind::Omni3 => &["wheel1", "wheel2", "wheel3"],
            WheeledKind::Mecanum => &["wheel1", "wheel2", "wheel3", "wheel4"],
            WheeledKind::PseudoOmni => &["forward", "lateral", "yaw"],
        }
    }

    /// (wheel joints, steering joints).
    pub fn joint_counts(self) -> (usize, usize) {
        match self {
            WheeledKind::Unicycle => (2, 0),
            WheeledKind::Ackermann => (1, 1),
            WheeledKind::Omni3 => (3, 0),
            WheeledKind::Mecanum => (4, 0),
            WheeledKind::PseudoOmni => (4, 4),
        }
    }
}

/// Limits and lag of a joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointDynamics {
    pub time_constant: f64,
    /// Largest value (rad/s for wheels, rad for steering).
    pub max: f64,
    /// Largest rate (rad/s² for wheels, rad/s for steering); infinite when unlimited.
    pub max_rate: f64,
}

impl JointDynamics {
    /// The lag `rate` integrates (s): the file's, but never under 1 ms (a joint with none
    /// follows its target that fast rather than jumping).
    pub fn effective_time_constant(&self) -> f64 {
        self.time_constant.max(1e-3)
    }

    fn rate(&self, value: f64, target: f64) -> f64 {
        let target = target.clamp(-self.max, self.max);
        let tau = self.effective_time_constant();
        ((target - value) / tau).clamp(-self.max_rate, self.max_rate)
    }
}

/// A step's wishes of the pseudo-omni's controller for its four steered wheels
/// ([`WheeledRobot::steer_plan`]): heading (rad) and speed (rad/s), `None` for a wheel the
/// commanded twist leaves at rest.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SteerPlan {
    wheels: [Option<(f64, f64)>; 4],
}

#[derive(Debug, Clone, PartialEq)]
pub struct WheeledRobot {
    pub kind: WheeledKind,
    pub wheel_radius: f64,
    /// Distance between left and right wheels (m).
    pub track: f64,
    /// Distance between front and rear axles (m).
    pub wheelbase: f64,
    /// Omni3: distance of each wheel from the centre (m).
    pub center_distance: f64,
    pub wheel: JointDynamics,
    pub steering: JointDynamics,
    /// Pseudo-omni: twist at full command (m/s, rad/s).
    pub max_speed: f64,
    pub max_yaw_rate: f64,
    /// Height of CO above the ground (m).
    pub height: f64,
    /// Pseudo-omni wheel positions (x, y) in the body.
    pub wheel_positions: [Vector2<f64>; 4],
    /// Twist from joints, precomputed (omni3: 3×3; Mecanum: 3×4 least squares; pseudo-omni:
    /// 3×8 least squares of the wheels' velocity vectors).
    omni3_forward: Matrix3<f64>,
    mecanum_forward: SMatrix<f64, 3, 4>,
    pseudo_forward: SMatrix<f64, 3, 8>,
}

/// The seeds' omni3 wheel angles.
pub const OMNI3_ALPHA: [f64; 3] = [
    std::f64::consts::FRAC_PI_3,
    -std::f64::consts::FRAC_PI_3,
    std::f64::consts::PI,
];

impl WheeledRobot {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        kind: WheeledKind,
        wheel_radius: f64,
        track: f64,
        wheelbase: f64,
        center_distance: f64,
        wheel: JointDynamics,
        steering: JointDynamics,
        max_speed: f64,
        max_yaw_rate: f64,
        height: f64,
    ) -> Option<Self> {
        let (a, b) = (wheelbase / 2.0, track / 2.0);
        let wheel_positions = [
            Vector2::new(a, -b),
            Vector2::new(a, b),
            Vector2::new(-a, -b),
            Vector2::new(-a, b),
        ];
        let mut omni_inv = Matrix3::zeros();
        for (i, alpha) in OMNI3_ALPHA.iter().enumerate() {
            omni_inv[(i, 0)] = -alpha.sin();
            omni_inv[(i, 1)] = alpha.cos();
            omni_inv[(i, 2)] = center_distance;
        }
        // w = −(1/R)·A⁻¹·ν  ⇒  ν = −R·(A⁻¹)⁻¹·w.
        let omni3_forward = match kind {
            WheeledKind::Omni3 => omni_inv.try_inverse()? * -wheel_radius,
            _ => Matrix3::zeros(),
        };
        let mecanum_inverse = Self::mecanum_matrix(a + b);
        let mecanum_forward = match kind {
            WheeledKind::Mecanum => (mecanum_inverse.transpose() * mecanum_inverse)
                .try_inverse()
                .map(|m| m * mecanum_inverse.transpose() * wheel_radius)?,
            _ => SMatrix::zeros(),
        };
        let mut a8 = SMatrix::<f64, 8, 3>::zeros();
        for (i, p) in wheel_positions.iter().enumerate() {
            a8[(2 * i, 0)] = 1.0;
            a8[(2 * i, 2)] = -p.y;
            a8[(2 * i + 1, 1)] = 1.0;
            a8[(2 * i + 1, 2)] = p.x;
        }
        let pseudo_forward = match kind {
            WheeledKind::PseudoOmni => (a8.transpose() * a8)
                .try_inverse()
                .map(|m| m * a8.transpose())?,
            _ => SMatrix::zeros(),
        };
        Some(Self {
            kind,
            wheel_radius,
            track,
            wheelbase,
            center_distance,
            wheel,
            steering,
            max_speed,
            max_yaw_rate,
            height,
            wheel_positions,
            omni3_forward,
            mecanum_forward,
            pseudo_forward,
        })
    }

    /// The seeds' Mecanum matrix (wheel speed × R per unit twist).
    pub fn mecanum_matrix(l: f64) -> SMatrix<f64, 4, 3> {
        SMatrix::<f64, 4, 3>::from_row_slice(&[
            1.0, 1.0, -l, //
            -1.0, 1.0, -l, //
            1.0, -1.0, -l, //
            -1.0, -1.0, -l,
        ])
    }

    /// Wheel speeds (rad/s) for a twist (u, v, r), by the seeds' inverse kinematics.
    pub fn wheel_speeds_for(&self, u: f64, v: f64, r: f64) -> Joints {
        let mut w = [0.0; MAX_JOINTS];
        let rr = self.wheel_radius;
        match self.kind {
            WheeledKind::Unicycle => {
                w[0] = (u + r * self.track / 2.0) / rr;
                w[1] = (u - r * self.track / 2.0) / rr;
            }
            WheeledKind::Omni3 => {
                for (i, alpha) in OMNI3_ALPHA.iter().enumerate() {
                    w[i] = -(-alpha.sin() * u + alpha.cos() * v + self.center_distance * r) / rr;
                }
            }
            WheeledKind::Mecanum => {
                let m = Self::mecanum_matrix(self.wheelbase / 2.0 + self.track / 2.0);
                let s = m * Vector3::new(u, v, r) / rr;
                w[..4].copy_from_slice(s.as_slice());
            }
            WheeledKind::Ackermann | WheeledKind::PseudoOmni => {}
        }
        w
    }

    /// Curvature k = 1/R (1/m, > 0 to the right) of a car whose front wheels, placed on the
    /// ICR, have the mean angle `delta`: solves (atan(Lk/(1 − kt/2)) + atan(Lk/(1 + kt/2)))/2 = δ.
    ///
    /// In closed form: the sum of the two arctangents is 2δ, so (tangent of a sum)
    /// tan 2δ·(1 − c·k²) = 2L·k with c = L² + t²/4, whose root through k = 0 is
    /// k = sin 2δ / (L·cos 2δ + √(L²·cos² 2δ + c·sin² 2δ)) (continuous through δ = 45°). It
    /// replaced a Newton iteration of up to 60 arctangent pairs, in every twist the car's
    /// step takes.
    pub fn ackermann_curvature(&self, delta: f64) -> f64 {
        let (l, t) = (self.wheelbase, self.track);
        let (s, co) = (2.0 * delta).sin_cos();
        let c = l * l + t * t / 4.0;
        s / (l * co + (l * l * co * co + c * s * s).sqrt())
    }

    /// [`Self::ackermann_curvature`] and its derivative dk/dδ (from the same closed form).
    fn ackermann_curvature_and_slope(&self, delta: f64) -> (f64, f64) {
        let (l, t) = (self.wheelbase, self.track);
        let (s, co) = (2.0 * delta).sin_cos();
        let c = l * l + t * t / 4.0;
        let root = (l * l * co * co + c * s * s).sqrt();
        let den = l * co + root;
        // d(den)/dδ = −2L·sin 2δ + 2·sin 2δ·cos 2δ·(c − L²)/root
        let den_slope = -2.0 * l * s + 2.0 * s * co * (c - l * l) / root;
        (s / den, (2.0 * co * den - s * den_slope) / (den * den))
    }

    /// Front wheel angles (left, right) of the car for a curvature, from the ICR.
    pub fn ackermann_wheel_angles(&self, k: f64) -> (f64, f64) {
        let (l, t) = (self.wheelbase, self.track);
        (
            (l * k / (1.0 + k * t / 2.0)).atan(),
            (l * k / (1.0 - k * t / 2.0)).atan(),
        )
    }

    /// Body twist (u, v, r) from the joints.
    pub fn twist(&self, j: &Joints) -> Vector3<f64> {
        let rr = self.wheel_radius;
        match self.kind {
            WheeledKind::Unicycle => Vector3::new(
                rr * (j[0] + j[1]) / 2.0,
                0.0,
                rr * (j[0] - j[1]) / self.track,
            ),
            WheeledKind::Ackermann => {
                let u = rr * j[0];
                Vector3::new(u, 0.0, u * self.ackermann_curvature(j[1]))
            }
            WheeledKind::Omni3 => self.omni3_forward * Vector3::new(j[0], j[1], j[2]),
            WheeledKind::Mecanum => {
                self.mecanum_forward * nalgebra::Vector4::new(j[0], j[1], j[2], j[3])
            }
            WheeledKind::PseudoOmni => {
                let mut b = SMatrix::<f64, 8, 1>::zeros();
                for i in 0..4 {
                    let (s, c) = j[4 + i].sin_cos();
                    b[2 * i] = rr * j[i] * c;
                    b[2 * i + 1] = rr * j[i] * s;
                }
                self.pseudo_forward * b
            }
        }
    }

    /// The twist and its rate of change as the joints move at `rates`, in closed form (the
    /// linear models: the twist of the rates; the car: through dk/dδ; the steered wheels:
    /// through each wheel's turning velocity vector).
    pub fn twist_and_rate(&self, j: &Joints, rates: &Joints) -> (Vector3<f64>, Vector3<f64>) {
        let rr = self.wheel_radius;
        match self.kind {
            WheeledKind::Unicycle | WheeledKind::Omni3 | WheeledKind::Mecanum => {
                (self.twist(j), self.twist(rates))
            }
            WheeledKind::Ackermann => {
                let (k, dk) = self.ackermann_curvature_and_slope(j[1]);
                let (u, du) = (rr * j[0], rr * rates[0]);
                (
                    Vector3::new(u, 0.0, u * k),
                    Vector3::new(du, 0.0, du * k + u * dk * rates[1]),
                )
            }
            WheeledKind::PseudoOmni => {
                let (mut b, mut db) =
                    (SMatrix::<f64, 8, 1>::zeros(), SMatrix::<f64, 8, 1>::zeros());
                for i in 0..4 {
                    let (s, c) = j[4 + i].sin_cos();
                    let (w, dw, dth) = (j[i], rates[i], rates[4 + i]);
                    b[2 * i] = rr * w * c;
                    b[2 * i + 1] = rr * w * s;
                    db[2 * i] = rr * (dw * c - w * s * dth);
                    db[2 * i + 1] = rr * (dw * s + w * c * dth);
                }
                (self.pseudo_forward * b, self.pseudo_forward * db)
            }
        }
    }

    /// Joint targets for the commands (−1..1 each, in [`WheeledKind::inputs`] order).
    pub fn targets(&self, commands: &[f64], j: &Joints) -> Joints {
        self.targets_planned(commands, &self.steer_plan(commands), j)
    }

    /// [`Self::targets`] with the step's [`SteerPlan`] for these commands at hand.
    pub fn targets_planned(&self, commands: &[f64], plan: &SteerPlan, j: &Joints) -> Joints {
        let mut t = [0.0; MAX_JOINTS];
        let wmax = self.wheel.max;
        match self.kind {
            WheeledKind::Unicycle | WheeledKind::Omni3 | WheeledKind::Mecanum => {
                let n = self.kind.joint_counts().0;
                for i in 0..n {
                    t[i] = commands[i] * wmax;
                }
            }
            WheeledKind::Ackermann => {
                t[1] = commands[0] * self.steering.max;
                t[0] = commands[1] * wmax;
            }
            WheeledKind::PseudoOmni => self.pseudo_omni_targets(plan, j, &mut t),
        }
        t
    }

    /// What the MPO700-style embedded controller wants of each steered wheel under the
    /// commands: the heading and speed (rad/s) of the wheel's velocity for the commanded twist
    /// (ICR at (−v/r, u/r)), `None` where the ICR sits on its steering axis. It depends on the
    /// commands alone, which hold for a step: found once a step, not at each of the four RK4
    /// stages (sixteen arctangents a step before). Empty for the other kinds.
    pub fn steer_plan(&self, commands: &[f64]) -> SteerPlan {
        let mut plan = SteerPlan::default();
        if self.kind != WheeledKind::PseudoOmni {
            return plan;
        }
        let (u, v, r) = (
            commands[0] * self.max_speed,
            commands[1] * self.max_speed,
            commands[2] * self.max_yaw_rate,
        );
        for (i, p) in self.wheel_positions.iter().enumerate() {
            let vel = Vector2::new(u - r * p.y, v + r * p.x);
            let speed = vel.norm();
            if speed >= 1e-6 {
                plan.wheels[i] = Some((vel.y.atan2(vel.x), speed / self.wheel_radius));
            }
        }
        plan
    }

    /// The controller at the joints `j`: each wheel steered the short way to its planned
    /// heading (reversing the wheel rather than turning it past ±90°). A wheel without a
    /// heading (its velocity is zero and its angle undefined) holds its angle and stops, so
    /// nothing is NaN or unbounded.
    fn pseudo_omni_targets(&self, plan: &SteerPlan, j: &Joints, t: &mut Joints) {
        let mut speeds = [0.0; 4];
        for (i, wheel) in plan.wheels.iter().enumerate() {
            let current = j[4 + i];
            let Some((heading, speed)) = *wheel else {
                t[4 + i] = current;
                speeds[i] = 0.0;
                continue;
            };
            let (mut angle, mut s) = (heading, speed);
            let err = crate::math::unwrap_angle(current, angle) - current;
            if err.abs() > std::f64::consts::FRAC_PI_2 {
                angle += std::f64::consts::PI;
                s = -s;
            }
            let angle = crate::math::unwrap_angle(current, angle)
                .clamp(-self.steering.max, self.steering.max);
            // Drive only as much as the wheel already points the right way.
            speeds[i] = s * (angle - current).cos().max(0.0);
            t[4 + i] = angle;
        }
        // Keep the twist's direction when a wheel would exceed its speed limit.
        let peak = speeds.iter().fold(0.0f64, |m, s| m.max(s.abs()));
        let scale = if peak > self.wheel.max {
            self.wheel.max / peak
        } else {
            1.0
        };
        for i in 0..4 {
            t[i] = speeds[i] * scale;
        }
    }

    /// Joint rates: first-order lag towards the targets, then the rate limits.
    pub fn joint_rates(&self, commands: &[f64], j: &Joints) -> Joints {
        self.joint_rates_planned(commands, &self.steer_plan(commands), j)
    }

    /// [`Self::joint_rates`] with the step's [`SteerPlan`] for these commands at hand.
    pub fn joint_rates_planned(&self, commands: &[f64], plan: &SteerPlan, j: &Joints) -> Joints {
        let t = self.targets_planned(commands, plan, j);
        let (nw, ns) = self.kind.joint_counts();
        let mut d = [0.0; MAX_JOINTS];
        for i in 0..nw {
            d[i] = self.wheel.rate(j[i], t[i]);
        }
        for i in nw..nw + ns {
            d[i] = self.steering.rate(j[i], t[i]);
        }
        d
    }

    /// The joints clamped to their limits (the rate limits keep them near; this makes sure).
    pub fn clamp_joints(&self, j: &mut Joints) {
        let (nw, ns) = self.kind.joint_counts();
        for x in j.iter_mut().take(nw) {
            *x = x.clamp(-self.wheel.max, self.wheel.max);
        }
        for x in j.iter_mut().skip(nw).take(ns) {
            *x = x.clamp(-self.steering.max, self.steering.max);
        }
    }
}
