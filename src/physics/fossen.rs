//! The building blocks of Fossen's model, named as in his handbook and in the
//! PythonVehicleSimulator's `gnc.py` so a reader with either open can check each line.
//!
//! T. I. Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed., 2021.

use crate::math::skew;
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// `H(r)`: the system transformation matrix `[I₃ S(r)ᵀ; 0 I₃]` (Fossen 2021, eq. 3.29). With
/// r the CO→CG vector, `M_CO = H(r)ᵀ·M_CG·H(r)`.
pub fn hmtrx(r: &Vector3<f64>) -> Matrix6<f64> {
    let mut h = Matrix6::identity();
    h.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&skew(r).transpose());
    h
}

/// Rigid-body mass matrix about CO from the mass, the inertia about the CG and the CG offset
/// (Fossen 2021, eq. 3.44).
pub fn mass_matrix_rigid_body(
    mass: f64,
    inertia_cg: &Matrix3<f64>,
    r_g: &Vector3<f64>,
) -> Matrix6<f64> {
    let mut m_cg = Matrix6::zeros();
    m_cg.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(Matrix3::identity() * mass));
    m_cg.fixed_view_mut::<3, 3>(3, 3).copy_from(inertia_cg);
    let h = hmtrx(r_g);
    h.transpose() * m_cg * h
}

/// The two momenta `p₁ = M₁₁ν₁ + M₁₂ν₂`, `p₂ = M₂₁ν₁ + M₂₂ν₂` of a (symmetrised) mass matrix.
fn momenta(m_sym: &Matrix6<f64>, nu: &Vector6<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let p = m_sym * nu;
    (p.fixed_rows::<3>(0).into(), p.fixed_rows::<3>(3).into())
}

/// The Coriolis–centripetal force `C(ν)·ν` of a mass matrix M, from the Kirchhoff form
/// `C = [0, −S(p₁); −S(p₁), −S(p₂)]` (Fossen 2021, eq. 3.46; `m2c` in gnc.py) without
/// building the matrix: `C(ν)ν = [ω × p₁; ω × p₂ + v × p₁]`. Used for both C_RB and C_A;
/// it does no work (νᵀC(ν)ν = 0).
pub fn coriolis_force(m_sym: &Matrix6<f64>, nu: &Vector6<f64>) -> Vector6<f64> {
    let (p1, p2) = momenta(m_sym, nu);
    let v: Vector3<f64> = nu.fixed_rows::<3>(0).into();
    let w: Vector3<f64> = nu.fixed_rows::<3>(3).into();
    let f = w.cross(&p1);
    let t = w.cross(&p2) + v.cross(&p1);
    Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z)
}

/// The matrix `C(ν)` itself, for what needs its entries (the masked force is computed without
/// it: [`masked_coriolis_force`]).
pub fn coriolis_matrix(m_sym: &Matrix6<f64>, nu: &Vector6<f64>) -> Matrix6<f64> {
    let (p1, p2) = momenta(m_sym, nu);
    let mut c = Matrix6::zeros();
    let s1 = -skew(&p1);
    c.fixed_view_mut::<3, 3>(0, 3).copy_from(&s1);
    c.fixed_view_mut::<3, 3>(3, 0).copy_from(&s1);
    c.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-skew(&p2)));
    c
}

/// A mask on `C(ν)` (a 6×6 matrix multiplied entry by entry), kept as the three blocks that
/// hold C's entries: `(C(ν) ∘ mask)·ν` is then three masked cross products, not a 6×6 matrix
/// built, masked and multiplied at every evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoriolisMask {
    /// Rows 0–2 × columns 3–5, rows 3–5 × columns 0–2, rows 3–5 × columns 3–5.
    upper_right: Matrix3<f64>,
    lower_left: Matrix3<f64>,
    lower_right: Matrix3<f64>,
}

impl CoriolisMask {
    pub fn new(mask: &Matrix6<f64>) -> Self {
        Self {
            upper_right: mask.fixed_view::<3, 3>(0, 3).into(),
            lower_left: mask.fixed_view::<3, 3>(3, 0).into(),
            lower_right: mask.fixed_view::<3, 3>(3, 3).into(),
        }
    }
}

/// `(−S(p) ∘ m)·v`: one block of the Kirchhoff form, masked, times a velocity, summed in
/// column order as the matrix product was (the diagonal of S is zero).
fn masked_block(p: &Vector3<f64>, m: &Matrix3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(
        (p.z * m[(0, 1)]) * v.y + (-p.y * m[(0, 2)]) * v.z,
        (-p.z * m[(1, 0)]) * v.x + (p.x * m[(1, 2)]) * v.z,
        (p.y * m[(2, 0)]) * v.x + (-p.x * m[(2, 1)]) * v.y,
    )
}

/// `(C(ν) ∘ mask)·ν` of a (symmetrised) mass matrix, C in the Kirchhoff form of
/// [`coriolis_force`]: what [`coriolis_matrix`]`.component_mul(mask) * ν` gives, without the
/// matrix.
pub fn masked_coriolis_force(
    m_sym: &Matrix6<f64>,
    mask: &CoriolisMask,
    nu: &Vector6<f64>,
) -> Vector6<f64> {
    let (p1, p2) = momenta(m_sym, nu);
    let v: Vector3<f64> = nu.fixed_rows::<3>(0).into();
    let w: Vector3<f64> = nu.fixed_rows::<3>(3).into();
    let f = masked_block(&p1, &mask.upper_right, &w);
    let t = masked_block(&p1, &mask.lower_left, &v) + masked_block(&p2, &mask.lower_right, &w);
    Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z)
}

/// `½(M + Mᵀ)`.
pub fn symmetrize(m: &Matrix6<f64>) -> Matrix6<f64> {
    (m + m.transpose()) * 0.5
}

/// Generalised force of a force `f` (body axes) applied at `r` (from CO): `[f; r × f]`.
pub fn wrench_at(f: &Vector3<f64>, r: &Vector3<f64>) -> Vector6<f64> {
    let t = r.cross(f);
    Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z)
}

/// Restoring force of weight W at the CG and buoyancy B at the CB, as a force *on* the body
/// (so it enters the right-hand side as +τ, i.e. −g(η) in Fossen's notation; eq. 4.6).
/// Computed from the rotation matrix, so it holds at any attitude (no Euler singularity).
pub fn restoring_weight_buoyancy(
    r_body_to_ned: &Matrix3<f64>,
    weight: f64,
    buoyancy: f64,
    r_g: &Vector3<f64>,
    r_b: &Vector3<f64>,
) -> Vector6<f64> {
    // Rᵀ·e_z, the NED down axis in body axes: R's bottom row.
    let down_body = r_body_to_ned.row(2).transpose();
    let f_w = down_body * weight;
    let f_b = -down_body * buoyancy;
    wrench_at(&f_w, r_g) + wrench_at(&f_b, r_b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_masked_force_is_the_masked_matrix_s() {
        let m = symmetrize(&Matrix6::from_fn(|i, j| {
            1.0 + (i * 7 + j * 3) as f64 * 0.37
        }));
        let nu = Vector6::new(0.9, -0.4, 0.3, 0.2, -0.7, 0.5);
        let c = coriolis_matrix(&m, &nu);
        // No mask, one entry dropped, BlueROV2's twelve dropped, and weights that are not 0/1.
        let mut masks = vec![Matrix6::from_element(1.0)];
        for (row, col) in [(0, 4), (4, 0), (3, 5), (5, 1), (2, 3)] {
            let mut one = Matrix6::from_element(1.0);
            one[(row, col)] = 0.0;
            masks.push(one);
        }
        let mut rov = Matrix6::from_element(1.0);
        for (i, j) in [
            (3, 1),
            (1, 3),
            (3, 2),
            (2, 3),
            (4, 0),
            (0, 4),
            (4, 2),
            (2, 4),
        ] {
            rov[(i, j)] = 0.0;
        }
        for (i, j) in [(5, 0), (0, 5), (5, 1), (1, 5)] {
            rov[(i, j)] = 0.0;
        }
        masks.push(rov);
        masks.push(Matrix6::from_fn(|i, j| 0.1 * (i + 2 * j) as f64));
        for mask in masks {
            let expected = c.component_mul(&mask) * nu;
            let got = masked_coriolis_force(&m, &CoriolisMask::new(&mask), &nu);
            assert!(
                (expected - got).norm() < 1e-12,
                "{mask}: {expected} vs {got}"
            );
        }
        assert!(
            (masked_coriolis_force(&m, &CoriolisMask::new(&Matrix6::from_element(1.0)), &nu)
                - coriolis_force(&m, &nu))
            .norm()
                < 1e-12
        );
    }
}
