//! The seeds' attitude formulas held against nalgebra's own conversions over many random
//! rotations, and the special cases (180°, gimbal lock) the seeds' formulas trip on.

use marine_sitl::math::*;
use nalgebra::{Matrix3, Quaternion, Rotation3, Unit, UnitQuaternion, Vector3};
use std::f64::consts::{FRAC_PI_2, PI};

/// SplitMix64: a tiny deterministic generator, so failures reproduce.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
    fn axis(&mut self) -> Unit<Vector3<f64>> {
        loop {
            let v = Vector3::new(
                self.range(-1., 1.),
                self.range(-1., 1.),
                self.range(-1., 1.),
            );
            if v.norm() > 0.1 && v.norm() <= 1.0 {
                return Unit::new_normalize(v);
            }
        }
    }
}

const N: usize = 5000;

fn close_m(a: &Matrix3<f64>, b: &Matrix3<f64>, tol: f64) -> bool {
    (a - b).abs().max() < tol
}

/// Same rotation (q and −q are the same rotation).
fn same_rotation(a: &Quaternion<f64>, b: &Quaternion<f64>, tol: f64) -> bool {
    (a - b).norm() < tol || (a + b).norm() < tol
}

#[test]
fn axis_angle_matrix_matches_nalgebra() {
    let mut rng = Rng(1);
    for _ in 0..N {
        let (n, a) = (rng.axis(), rng.range(-PI, PI));
        let ours = axis_angle_to_matrix(&n, a);
        let theirs = Rotation3::from_axis_angle(&n, a);
        assert!(
            close_m(&ours, theirs.matrix(), 1e-12),
            "axis {n:?} angle {a}"
        );
    }
}

#[test]
fn axis_angle_quaternion_matches_nalgebra_and_is_unit() {
    let mut rng = Rng(2);
    for _ in 0..N {
        let (n, a) = (rng.axis(), rng.range(-2.0 * PI, 2.0 * PI));
        let q = axis_angle_to_quaternion(&n, a);
        assert!((q.norm() - 1.0).abs() < 1e-14);
        let theirs = UnitQuaternion::from_axis_angle(&n, a);
        assert!(same_rotation(&q, theirs.quaternion(), 1e-12));
    }
}

#[test]
fn product_conjugate_and_rotation_match_nalgebra() {
    let mut rng = Rng(3);
    for _ in 0..N {
        let q1 = axis_angle_to_quaternion(&rng.axis(), rng.range(-PI, PI));
        let q2 = axis_angle_to_quaternion(&rng.axis(), rng.range(-PI, PI));
        let prod = quat_mul(&q1, &q2);
        assert!((prod - q1 * q2).norm() < 1e-12, "Hamilton product");
        // (Q1 ⊗ Q2)* = Q2* ⊗ Q1*
        let lhs = quat_conj(&prod);
        let rhs = quat_mul(&quat_conj(&q2), &quat_conj(&q1));
        assert!((lhs - rhs).norm() < 1e-12);
        // Q ⊗ Q* = |Q|·1_Q
        let id = quat_mul(&q1, &quat_conj(&q1));
        assert!((id - Quaternion::identity()).norm() < 1e-12);
        // V2 = Q ⊗ V1 ⊗ Q*
        let v = Vector3::new(rng.range(-5., 5.), rng.range(-5., 5.), rng.range(-5., 5.));
        let ours = rotate_vector(&q1, &v);
        let theirs = UnitQuaternion::from_quaternion(q1) * v;
        assert!((ours - theirs).norm() < 1e-12);
        // Q3 = Q2 ⊗ Q1 applies Q1 first.
        let twice = rotate_vector(&q2, &rotate_vector(&q1, &v));
        assert!((rotate_vector(&quat_mul(&q2, &q1), &v) - twice).norm() < 1e-11);
    }
}

#[test]
fn quaternion_and_matrix_round_trip_for_every_rotation() {
    let mut rng = Rng(4);
    for _ in 0..N {
        let q = axis_angle_to_quaternion(&rng.axis(), rng.range(-PI, PI));
        let r = quat_to_matrix(&q);
        let theirs = UnitQuaternion::from_quaternion(q).to_rotation_matrix();
        assert!(close_m(&r, theirs.matrix(), 1e-12));
        assert!(same_rotation(&matrix_to_quat(&r), &q, 1e-12));
    }
    // 180° about many axes: Tr R = −1, where the seeds' r = ½√(1+Tr R) is zero.
    for _ in 0..N {
        let n = rng.axis();
        let q = axis_angle_to_quaternion(&n, PI);
        let r = axis_angle_to_matrix(&n, PI);
        let back = matrix_to_quat(&r);
        assert!(back.norm().is_finite());
        assert!(same_rotation(&back, &q, 1e-12), "180° about {n:?}");
    }
    // And just short of it.
    let n = Unit::new_normalize(Vector3::new(0.3, -0.5, 0.8));
    let q = axis_angle_to_quaternion(&n, PI - 1e-9);
    assert!(same_rotation(
        &matrix_to_quat(&quat_to_matrix(&q)),
        &q,
        1e-9
    ));
}

#[test]
fn euler_conversions_match_nalgebra() {
    let mut rng = Rng(5);
    for _ in 0..N {
        let e = Euler {
            roll: rng.range(-PI, PI),
            pitch: rng.range(-FRAC_PI_2 + 1e-3, FRAC_PI_2 - 1e-3),
            yaw: rng.range(-PI, PI),
        };
        let r = euler_to_matrix(e);
        let theirs = Rotation3::from_euler_angles(e.roll, e.pitch, e.yaw);
        assert!(close_m(&r, theirs.matrix(), 1e-12));
        let q = euler_to_quat(e);
        assert!(same_rotation(
            &q,
            UnitQuaternion::from_euler_angles(e.roll, e.pitch, e.yaw).quaternion(),
            1e-12
        ));
        let back = quat_to_euler(&q);
        assert!(
            (back.roll - e.roll).abs() < 1e-9
                && (back.pitch - e.pitch).abs() < 1e-9
                && (back.yaw - e.yaw).abs() < 1e-9
        );
        let (nr, np, ny) = theirs.euler_angles();
        let m = matrix_to_euler(&r);
        assert!(
            (m.roll - nr).abs() < 1e-9 && (m.pitch - np).abs() < 1e-9 && (m.yaw - ny).abs() < 1e-9
        );
    }
}

#[test]
fn gimbal_lock_gives_back_the_same_rotation() {
    for pitch in [FRAC_PI_2, -FRAC_PI_2] {
        for (roll, yaw) in [(0.3, 1.2), (-2.0, 0.5), (1.0, -3.0)] {
            let e = Euler { roll, pitch, yaw };
            let r = euler_to_matrix(e);
            let back = matrix_to_euler(&r);
            assert!(back.roll.is_finite() && back.yaw.is_finite());
            assert_eq!(back.roll, 0.0, "roll folded into yaw at the lock");
            assert!((back.pitch - pitch).abs() < 1e-6);
            assert!(
                close_m(&euler_to_matrix(back), &r, 1e-9),
                "same rotation at θ = {pitch}"
            );
            let qb = quat_to_euler(&euler_to_quat(e));
            assert!(close_m(&euler_to_matrix(qb), &r, 1e-7));
        }
    }
}

#[test]
fn quaternion_kinematics_integrates_a_constant_rate_exactly() {
    // Q̇ = ½·Q ⊗ [0, ω]: for constant body rate ω, Q(t) = Q0 ⊗ exp(ω t/2).
    let omega = Vector3::new(0.3, -0.2, 0.5);
    let mut q = Quaternion::identity();
    let h = 1e-3;
    for _ in 0..2000 {
        let k1 = quat_derivative(&q, &omega);
        let k2 = quat_derivative(&(q + k1 * (h / 2.0)), &omega);
        let k3 = quat_derivative(&(q + k2 * (h / 2.0)), &omega);
        let k4 = quat_derivative(&(q + k3 * h), &omega);
        q += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    let expected = axis_angle_to_quaternion(&Unit::new_normalize(omega), omega.norm() * 2.0);
    assert!(same_rotation(&q, &expected, 1e-10));
}

#[test]
fn unwrap_angle_takes_the_angle_nearest_the_previous_one_near_and_far() {
    // Against the definition, previous + ((angle − previous + π) mod 2π) − π, from a small
    // difference to hundreds of turns, with the half-turn boundaries in between.
    let reference =
        |previous: f64, angle: f64| previous + (angle - previous + PI).rem_euclid(2.0 * PI) - PI;
    for &previous in &[0.0, 1.0, -2.5, 40.0, -1234.5] {
        let mut d = -700.0;
        while d < 700.0 {
            let got = unwrap_angle(previous, previous + d);
            let want = reference(previous, previous + d);
            assert!(
                (got - want).abs() < 1e-9,
                "previous {previous}, d {d}: {got} vs {want}"
            );
            assert!(
                (-PI..=PI).contains(&(got - previous)),
                "previous {previous}, d {d}"
            );
            d += 0.0137;
        }
        for k in [-3.0, -1.0, 1.0, 3.0] {
            let got = unwrap_angle(previous, previous + k * PI * (1.0 + 1e-12)) - previous;
            assert!((got.abs() - PI).abs() < 1e-9, "just past {k}π: {got}");
        }
    }
}
