//! Attitude math as written in the seeds (II – Models, a) Representation formalism).
//!
//! Conventions (DESIGN.md): Hamilton quaternions, scalar first `[a, b, c, d] = [w, x, y, z]`,
//! rotating body (FRD) vectors into NED; Euler angles roll φ, pitch θ, yaw ψ in ZYX order,
//! `R = Rz(ψ)·Ry(θ)·Rx(φ)`.
//!
//! The functions are written from the seeds' closed forms rather than by calling nalgebra's
//! own conversions, so the tests can hold one against the other.

use nalgebra::{Matrix3, Quaternion, Unit, UnitQuaternion, Vector3};

/// `∧(n)`: the skew-symmetric matrix with `skew(a)·b = a × b` (the seeds' `Q`, Fossen's `S(a)`).
pub fn skew(n: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -n.z, n.y, n.z, 0.0, -n.x, -n.y, n.x, 0.0)
}

/// Rotation of angle `alpha` about the unit axis `n`: `R = P + cos α·(I − P) + sin α·Q`,
/// with `P = n·nᵀ` and `Q = ∧(n)`.
pub fn axis_angle_to_matrix(n: &Unit<Vector3<f64>>, alpha: f64) -> Matrix3<f64> {
    let p = n.as_ref() * n.transpose();
    let q = skew(n.as_ref());
    p + (Matrix3::identity() - p) * alpha.cos() + q * alpha.sin()
}

/// `Q = [cos(α/2), nᵀ·sin(α/2)]ᵀ`.
pub fn axis_angle_to_quaternion(n: &Unit<Vector3<f64>>, alpha: f64) -> Quaternion<f64> {
    let (s, c) = (alpha / 2.0).sin_cos();
    Quaternion::new(c, n.x * s, n.y * s, n.z * s)
}

/// Hamilton product `q1 ⊗ q2` (so `Q3 = Q2 ⊗ Q1` applies Q1 first, then Q2).
pub fn quat_mul(q1: &Quaternion<f64>, q2: &Quaternion<f64>) -> Quaternion<f64> {
    let (a1, b1, c1, d1) = (q1.w, q1.i, q1.j, q1.k);
    let (a2, b2, c2, d2) = (q2.w, q2.i, q2.j, q2.k);
    Quaternion::new(
        a1 * a2 - b1 * b2 - c1 * c2 - d1 * d2,
        a1 * b2 + b1 * a2 + c1 * d2 - d1 * c2,
        a1 * c2 - b1 * d2 + c1 * a2 + d1 * b2,
        a1 * d2 + b1 * c2 - c1 * b2 + d1 * a2,
    )
}

/// `Q* = [a, −b, −c, −d]`.
pub fn quat_conj(q: &Quaternion<f64>) -> Quaternion<f64> {
    Quaternion::new(q.w, -q.i, -q.j, -q.k)
}

/// `V₂ = Q ⊗ V₁ ⊗ Q*` with `V = [0, vᵀ]ᵀ`.
pub fn rotate_vector(q: &Quaternion<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let v1 = Quaternion::new(0.0, v.x, v.y, v.z);
    let v2 = quat_mul(&quat_mul(q, &v1), &quat_conj(q));
    Vector3::new(v2.i, v2.j, v2.k)
}

/// The seeds' rotation matrix of a unit quaternion `[a, b, c, d]`.
pub fn quat_to_matrix(q: &Quaternion<f64>) -> Matrix3<f64> {
    let (a, b, c, d) = (q.w, q.i, q.j, q.k);
    Matrix3::new(
        a * a + b * b - c * c - d * d,
        2.0 * (b * c - a * d),
        2.0 * (a * c + b * d),
        2.0 * (a * d + b * c),
        a * a - b * b + c * c - d * d,
        2.0 * (c * d - a * b),
        2.0 * (b * d - a * c),
        2.0 * (a * b + c * d),
        a * a - b * b - c * c + d * d,
    )
}

/// Quaternion of a rotation matrix, valid for every rotation.
///
/// The seeds give `a = r = ½√(1 + Tr R)`, `b = (R₃₂ − R₂₃)/(4r)`, … which divides by zero at
/// 180° (Tr R = −1) and loses precision near it. Shepperd's method uses the same identities
/// but starts from whichever of `a, b, c, d` is largest (each is `½√(1 ± R₁₁ ± R₂₂ ± R₃₃)`),
/// so the divisor is never below ½. The result has `a ≥ 0`.
pub fn matrix_to_quat(r: &Matrix3<f64>) -> Quaternion<f64> {
    let tr = r.trace();
    let (r11, r22, r33) = (r[(0, 0)], r[(1, 1)], r[(2, 2)]);
    let q = if tr >= r11 && tr >= r22 && tr >= r33 {
        let a = 0.5 * (1.0 + tr).max(0.0).sqrt();
        let k = 0.25 / a;
        Quaternion::new(
            a,
            k * (r[(2, 1)] - r[(1, 2)]),
            k * (r[(0, 2)] - r[(2, 0)]),
            k * (r[(1, 0)] - r[(0, 1)]),
        )
    } else if r11 >= r22 && r11 >= r33 {
        let b = 0.5 * (1.0 + r11 - r22 - r33).max(0.0).sqrt();
        let k = 0.25 / b;
        Quaternion::new(
            k * (r[(2, 1)] - r[(1, 2)]),
            b,
            k * (r[(0, 1)] + r[(1, 0)]),
            k * (r[(0, 2)] + r[(2, 0)]),
        )
    } else if r22 >= r33 {
        let c = 0.5 * (1.0 - r11 + r22 - r33).max(0.0).sqrt();
        let k = 0.25 / c;
        Quaternion::new(
            k * (r[(0, 2)] - r[(2, 0)]),
            k * (r[(0, 1)] + r[(1, 0)]),
            c,
            k * (r[(1, 2)] + r[(2, 1)]),
        )
    } else {
        let d = 0.5 * (1.0 - r11 - r22 + r33).max(0.0).sqrt();
        let k = 0.25 / d;
        Quaternion::new(
            k * (r[(1, 0)] - r[(0, 1)]),
            k * (r[(0, 2)] + r[(2, 0)]),
            k * (r[(1, 2)] + r[(2, 1)]),
            d,
        )
    };
    let q = q / q.norm();
    if q.w < 0.0 {
        -q
    } else {
        q
    }
}

/// Euler angles (ZYX).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Euler {
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
}

/// `R_zyx(φ, θ, ψ)` as in the seeds' `R_cin^eul` block.
pub fn euler_to_matrix(e: Euler) -> Matrix3<f64> {
    let (sf, cf) = e.roll.sin_cos();
    let (st, ct) = e.pitch.sin_cos();
    let (sp, cp) = e.yaw.sin_cos();
    Matrix3::new(
        cp * ct,
        cp * st * sf - sp * cf,
        cp * st * cf + sp * sf,
        sp * ct,
        sp * st * sf + cp * cf,
        sp * st * cf - cp * sf,
        -st,
        ct * sf,
        ct * cf,
    )
}

/// Quaternion of ZYX Euler angles: `Q = Q_z(ψ) ⊗ Q_y(θ) ⊗ Q_x(φ)`.
pub fn euler_to_quat(e: Euler) -> Quaternion<f64> {
    let (sf, cf) = (e.roll / 2.0).sin_cos();
    let (st, ct) = (e.pitch / 2.0).sin_cos();
    let (sp, cp) = (e.yaw / 2.0).sin_cos();
    Quaternion::new(
        cf * ct * cp + sf * st * sp,
        sf * ct * cp - cf * st * sp,
        cf * st * cp + sf * ct * sp,
        cf * ct * sp - sf * st * cp,
    )
}

/// ZYX Euler angles of a rotation matrix.
///
/// Gimbal lock: at θ = ±π/2 (|R₃₁| = 1) only ψ ∓ φ is defined. We then report φ = 0 and put
/// the whole rotation about the vertical into ψ, so that `euler_to_matrix` of the result gives
/// back the same matrix. Near the lock, θ is taken from `atan2(−R₃₁, √(R₁₁² + R₂₁²))`, which
/// stays accurate where `asin(−R₃₁)` would not.
pub fn matrix_to_euler(r: &Matrix3<f64>) -> Euler {
    let (roll, pitch, cos_pitch) = roll_pitch_of(r);
    if cos_pitch > 1e-9 {
        Euler {
            roll,
            pitch,
            yaw: r[(1, 0)].atan2(r[(0, 0)]),
        }
    } else {
        // θ = +π/2: R = [[0, −sin(ψ−φ), cos(ψ−φ)], [0, cos(ψ−φ), sin(ψ−φ)], [−1, 0, 0]];
        // θ = −π/2: R = [[0, −sin(ψ+φ), −cos(ψ+φ)], [0, cos(ψ+φ), −sin(ψ+φ)], [1, 0, 0]].
        // With φ = 0 both read ψ = atan2(−R₁₂, R₂₂).
        Euler {
            roll: 0.0,
            pitch,
            yaw: (-r[(0, 1)]).atan2(r[(1, 1)]),
        }
    }
}

/// φ, θ and cos θ of [`matrix_to_euler`], without ψ's arctangent: what a surface craft's
/// hydrostatics needs at every evaluation (cos θ gives ψ's sine and cosine where a sloping
/// sea needs them).
pub fn roll_pitch_of(r: &Matrix3<f64>) -> (f64, f64, f64) {
    let cos_pitch = (r[(0, 0)].powi(2) + r[(1, 0)].powi(2)).sqrt();
    let pitch = (-r[(2, 0)]).atan2(cos_pitch);
    let roll = if cos_pitch > 1e-9 {
        r[(2, 1)].atan2(r[(2, 2)])
    } else {
        0.0
    };
    (roll, pitch, cos_pitch)
}

/// ZYX Euler angles of a unit quaternion (through the rotation matrix, so the gimbal-lock
/// handling is the same as [`matrix_to_euler`]).
pub fn quat_to_euler(q: &Quaternion<f64>) -> Euler {
    matrix_to_euler(&quat_to_matrix(q))
}

/// Quaternion kinematics `Q̇ = ½·Q ⊗ [0, ω]` with ω the body rates `[p, q, r]`.
pub fn quat_derivative(q: &Quaternion<f64>, omega_body: &Vector3<f64>) -> Quaternion<f64> {
    let w = Quaternion::new(0.0, omega_body.x, omega_body.y, omega_body.z);
    quat_mul(q, &w) * 0.5
}

/// Convenience: Euler angles of a nalgebra unit quaternion.
pub fn euler_of(q: &UnitQuaternion<f64>) -> Euler {
    quat_to_euler(q.quaternion())
}

/// Convenience: nalgebra unit quaternion of Euler angles.
pub fn unit_quat_of(e: Euler) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(euler_to_quat(e))
}

/// Unwraps an angle sequence: returns the value of `angle` closest to `previous` modulo 2π.
pub fn unwrap_angle(previous: f64, angle: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let d = angle - previous;
    // Within a turn or so (a controller's wheel angle against its target, ψ from one row to
    // the next) one add is enough; rem_euclid is a software fmod of some 200 instructions,
    // run at every RK4 stage of a steered wheel.
    let wrapped = if (-PI..PI).contains(&d) {
        d
    } else if (PI..3.0 * PI).contains(&d) {
        d - TAU
    } else if (-3.0 * PI..-PI).contains(&d) {
        d + TAU
    } else {
        (d + PI).rem_euclid(TAU) - PI
    };
    previous + wrapped
}
