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

/// The matrix `C(ν)` itself (needed where a model zeroes some of its entries).
pub fn coriolis_matrix(m_sym: &Matrix6<f64>, nu: &Vector6<f64>) -> Matrix6<f64> {
    let (p1, p2) = momenta(m_sym, nu);
    let mut c = Matrix6::zeros();
    let s1 = -skew(&p1);
    c.fixed_view_mut::<3, 3>(0, 3).copy_from(&s1);
    c.fixed_view_mut::<3, 3>(3, 0).copy_from(&s1);
    c.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-skew(&p2)));
    c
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
    let down_body = r_body_to_ned.transpose() * Vector3::z();
    let f_w = down_body * weight;
    let f_b = -down_body * buoyancy;
    wrench_at(&f_w, r_g) + wrench_at(&f_b, r_b)
}
