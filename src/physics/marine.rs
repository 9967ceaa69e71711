//! Fossen's 6-DOF model of a marine craft:
//!
//! `M·ν̇_r + C_RB(ν_r)·ν_r + C_A(ν_r)·ν_r + D(ν_r)·ν_r + g(η) = τ`, `M = M_RB + M_A`,
//!
//! with ν_r = ν − ν_c the velocity relative to a constant, irrotational current (for which
//! `M_RB·ν̇ + C_RB(ν)·ν = M_RB·ν̇_r + C_RB(ν_r)·ν_r`, Fossen 2021 Property 10.1), and the
//! kinematics `ṗ = R(q)·ν₁`, `q̇ = ½·q ⊗ [0, ν₂]`.

use super::fossen::{
    coriolis_force, masked_coriolis_force, restoring_weight_buoyancy, symmetrize, wrench_at,
    CoriolisMask,
};
use super::hydrodynamics::{CrossFlowDrag, Damping, HullLiftDrag};
use super::wind_load::WindLoad;
use super::{BodyDerivative, BodyState, Environment};
use crate::math::{matrix_to_euler, quat_derivative, quat_to_matrix, roll_pitch_of};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// How the water holds the craft up.
// The matrix stays inline (no Box): it is read every evaluation, and there is one per vehicle.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Restoring {
    /// Weight at the CG, buoyancy ρ·g·V at the CB, scaled by the submerged fraction of a hull
    /// of this height as it breaches the surface.
    Submerged { height: f64 },
    /// A surface craft: `−G·η` about its equilibrium (z, φ, θ from the attitude; Fossen 2021
    /// eq. 4.36), plus weights that are not part of that equilibrium.
    Surface {
        g_matrix: Matrix6<f64>,
        unbalanced_weights: Vec<(f64, Vector3<f64>)>,
        heave: HeaveForce,
    },
}

/// Which way a surface craft's hydrostatic heave force `−(G·η)₃` acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HeaveForce {
    /// Along the vertical: buoyancy is vertical whatever the craft's trim, so a weight on a
    /// trimmed hull and the buoyancy that carries it leave no horizontal force.
    #[default]
    Vertical,
    /// Along the body's z axis, as Fossen's otter.py applies G·η: on a trimmed hull it leaves
    /// the horizontal part of any unbalanced weight uncompensated (the reference Otter creeps
    /// forward at 0.083 m/s with its propellers off). For reproducing that model only.
    BodyAxis,
}

/// Spring–damper contact with a flat seafloor at a set of body points.
#[derive(Debug, Clone, PartialEq)]
pub struct SeafloorContact {
    pub points: Vec<Vector3<f64>>,
    /// Per point (N/m, N·s/m).
    pub stiffness: f64,
    pub damping: f64,
    /// Coulomb friction coefficient (the tangential force is viscous up to μ·N).
    pub friction: f64,
}

impl SeafloorContact {
    /// The farthest point from the CO (m): none can touch while the CO is higher than this
    /// above the seafloor.
    pub fn reach(&self) -> f64 {
        self.points.iter().map(|p| p.norm()).fold(0.0, f64::max)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct MarineBody {
    pub mass: f64,
    pub inertia_cg: Matrix3<f64>,
    pub r_g: Vector3<f64>,
    pub r_b: Vector3<f64>,
    pub volume: f64,
    pub m_rb: Matrix6<f64>,
    pub m_a: Matrix6<f64>,
    /// `M_RB + M_A` and its inverse (computed once, when the vehicle is loaded).
    pub m_total: Matrix6<f64>,
    pub m_inv: Matrix6<f64>,
    m_rb_sym: Matrix6<f64>,
    m_a_sym: Matrix6<f64>,
    /// Their sum: C(M)·ν is linear in M, so C_RB·ν + C_A·ν is one C(M_RB + M_A)·ν when no
    /// mask drops terms of C_A (one 6×6 product an evaluation instead of two).
    m_sym: Matrix6<f64>,
    /// Multiplies C_A(ν_r) entry by entry (0 where a model drops a term), if any: set
    /// through [`Self::set_ca_mask`], which keeps it in the blocks the force is computed from.
    ca_mask: Option<(Matrix6<f64>, CoriolisMask)>,
    pub damping: Damping,
    pub cross_flow: Option<CrossFlowDrag>,
    pub hull_lift_drag: Option<HullLiftDrag>,
    pub restoring: Restoring,
    /// Set through [`Self::set_contact`], which keeps its reach.
    contact: SeafloorContact,
    /// [`SeafloorContact::reach`], kept: the contact is skipped while the body is higher
    /// than that above the seafloor.
    contact_reach: f64,
    /// Wind on the topsides (surface craft whose file gives it).
    pub wind_load: Option<WindLoad>,
    /// A surface craft's waterplane (length, beam, m): the span over which it feels the wave
    /// surface.
    pub waterplane: Option<[f64; 2]>,
}

/// What every force of one evaluation starts from, computed once for all of them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flow {
    /// Body to NED.
    pub r: Matrix3<f64>,
    /// The current in body axes.
    pub v_c: Vector3<f64>,
    /// ν_r = ν − [v_c; 0].
    pub nu_r: Vector6<f64>,
}

/// Quantities of one evaluation that outputs (IMU, logs) reuse.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarineEval {
    pub derivative: BodyDerivative,
    /// Submerged fraction of the hull (1 for surface craft).
    pub submerged_fraction: f64,
}

impl MarineBody {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        mass: f64,
        inertia_cg: Matrix3<f64>,
        r_g: Vector3<f64>,
        r_b: Vector3<f64>,
        volume: f64,
        m_a: Matrix6<f64>,
        damping: Damping,
        restoring: Restoring,
        contact: SeafloorContact,
    ) -> Option<Self> {
        let m_rb = super::fossen::mass_matrix_rigid_body(mass, &inertia_cg, &r_g);
        let m_total = m_rb + m_a;
        let m_inv = m_total.try_inverse()?;
        Some(Self {
            mass,
            inertia_cg,
            r_g,
            r_b,
            volume,
            m_rb,
            m_a,
            m_total,
            m_inv,
            m_rb_sym: symmetrize(&m_rb),
            m_a_sym: symmetrize(&m_a),
            m_sym: symmetrize(&m_rb) + symmetrize(&m_a),
            ca_mask: None,
            damping,
            cross_flow: None,
            hull_lift_drag: None,
            restoring,
            contact_reach: contact.reach(),
            contact,
            wind_load: None,
            waterplane: None,
        })
    }

    /// The mask on C_A(ν_r), if any.
    pub fn ca_mask(&self) -> Option<&Matrix6<f64>> {
        self.ca_mask.as_ref().map(|(m, _)| m)
    }

    /// Multiplies C_A(ν_r) by `mask` entry by entry (0 drops a term, as Fossen's models do
    /// for some).
    pub fn set_ca_mask(&mut self, mask: Matrix6<f64>) {
        self.ca_mask = Some((mask, CoriolisMask::new(&mask)));
    }

    /// The seafloor contact points.
    pub fn contact(&self) -> &SeafloorContact {
        &self.contact
    }

    pub fn set_contact(&mut self, contact: SeafloorContact) {
        self.contact_reach = contact.reach();
        self.contact = contact;
    }

    /// Weight W = m·g (N).
    pub fn weight(&self, env: &Environment) -> f64 {
        self.mass * env.gravity
    }

    /// Buoyancy when fully submerged, B = ρ·g·V (N).
    pub fn buoyancy(&self, env: &Environment) -> f64 {
        env.water_density * env.gravity * self.volume
    }

    /// The current in body axes and ν_r = ν − [v_c; 0].
    pub fn relative_velocity(
        &self,
        s: &BodyState,
        r: &Matrix3<f64>,
        env: &Environment,
    ) -> (Vector3<f64>, Vector6<f64>) {
        let v_c = r.transpose() * env.current_ned;
        let mut nu_r = s.nu();
        nu_r[0] -= v_c.x;
        nu_r[1] -= v_c.y;
        nu_r[2] -= v_c.z;
        (v_c, nu_r)
    }

    /// The attitude matrix and the velocity relative to the water at a state.
    pub fn flow(&self, s: &BodyState, env: &Environment) -> Flow {
        let r = quat_to_matrix(&s.attitude);
        let (v_c, nu_r) = self.relative_velocity(s, &r, env);
        Flow { r, v_c, nu_r }
    }

    /// Submerged fraction of a hull whose CB is `z_cb` below the water's surface (0 above, 1
    /// below).
    pub fn submerged_fraction(&self, z_cb: f64) -> f64 {
        match self.restoring {
            Restoring::Submerged { height } => ((z_cb + height / 2.0) / height).clamp(0.0, 1.0),
            Restoring::Surface { .. } => 1.0,
        }
    }

    /// Forces of gravity and the water's support on the body (+τ side), body axes at CO, and
    /// the submerged fraction: what holds the body at rest when nothing else acts.
    pub fn restoring_force(
        &self,
        s: &BodyState,
        r: &Matrix3<f64>,
        env: &Environment,
    ) -> (Vector6<f64>, f64) {
        match &self.restoring {
            Restoring::Submerged { .. } => {
                // Below the local surface: a wave crest covers a body the trough uncovers.
                let z_cb =
                    s.position_ned.z + r.row(2).dot(&self.r_b.transpose()) + env.surface_elevation;
                let frac = self.submerged_fraction(z_cb);
                let f = restoring_weight_buoyancy(
                    r,
                    self.weight(env),
                    self.buoyancy(env) * frac,
                    &self.r_g,
                    &self.r_b,
                );
                (f, frac)
            }
            Restoring::Surface {
                g_matrix,
                unbalanced_weights,
                heave,
            } => {
                // About the local wave surface (first order: the Froude–Krylov force of waves
                // long against the hull): the craft's height above it, and its roll and pitch
                // against the surface's slope across and along the hull.
                let (roll, pitch, cos_pitch) = roll_pitch_of(r);
                let [sn, se] = env.surface_slope_ned;
                let (roll_surface, pitch_surface) = if sn == 0.0 && se == 0.0 {
                    (0.0, 0.0)
                } else {
                    // The heading's cosine and sine are the body x axis's horizontal
                    // direction (ψ = atan2(R₂₁, R₁₁)); at the lock, from matrix_to_euler.
                    let (sy, cy) = if cos_pitch > 1e-9 {
                        (r[(1, 0)] / cos_pitch, r[(0, 0)] / cos_pitch)
                    } else {
                        matrix_to_euler(r).yaw.sin_cos()
                    };
                    let along = sn * cy + se * sy;
                    let across = -sn * sy + se * cy;
                    (-across.atan(), along.atan())
                };
                // −G·η with η = (0, 0, z, φ, θ, 0): only G's three columns that meet a
                // non-zero (the zeros' products added nothing but instructions).
                let (z, phi, theta) = (
                    s.position_ned.z + env.surface_elevation,
                    roll - roll_surface,
                    pitch - pitch_surface,
                );
                let mut f = -(g_matrix.column(2) * z
                    + g_matrix.column(3) * phi
                    + g_matrix.column(4) * theta);
                let down_body = r.row(2).transpose();
                if *heave == HeaveForce::Vertical {
                    let heave_force = f[2];
                    f[0] += down_body.x * heave_force;
                    f[1] += down_body.y * heave_force;
                    f[2] = down_body.z * heave_force;
                }
                for (m, pos) in unbalanced_weights {
                    f += wrench_at(&(down_body * (m * env.gravity)), pos);
                }
                (f, 1.0)
            }
        }
    }

    /// Seafloor reaction at the contact points (+τ side).
    fn contact_force(&self, s: &BodyState, r: &Matrix3<f64>, env: &Environment) -> Vector6<f64> {
        let mut tau = Vector6::zeros();
        if s.position_ned.z + self.contact_reach < env.seafloor_depth {
            return tau;
        }
        let c = &self.contact;
        for p in &c.points {
            let p_ned = s.position_ned + r * p;
            let penetration = p_ned.z - env.seafloor_depth;
            if penetration <= 0.0 {
                continue;
            }
            let v_ned = r * (s.velocity_body + s.rates_body.cross(p));
            let normal = (c.stiffness * penetration + c.damping * v_ned.z).max(0.0);
            let mut tangential = Vector3::new(-c.damping * v_ned.x, -c.damping * v_ned.y, 0.0);
            let limit = c.friction * normal;
            let t_norm = tangential.norm();
            if t_norm > limit && t_norm > 0.0 {
                tangential *= limit / t_norm;
            }
            let f_ned = tangential - Vector3::z() * normal;
            tau += wrench_at(&(r.transpose() * f_ned), p);
        }
        tau
    }

    /// The state derivative under the generalised force `tau` (actuators and any external
    /// wrench, body axes at CO).
    pub fn evaluate(&self, s: &BodyState, tau: &Vector6<f64>, env: &Environment) -> MarineEval {
        self.evaluate_in(s, &self.flow(s, env), tau, env)
    }

    /// [`Self::evaluate`] with the state's [`Flow`] already at hand.
    pub fn evaluate_in(
        &self,
        s: &BodyState,
        flow: &Flow,
        tau: &Vector6<f64>,
        env: &Environment,
    ) -> MarineEval {
        let Flow { r, v_c, nu_r } = *flow;

        let coriolis = match &self.ca_mask {
            None => coriolis_force(&self.m_sym, &nu_r),
            Some((_, mask)) => {
                coriolis_force(&self.m_rb_sym, &nu_r)
                    + masked_coriolis_force(&self.m_a_sym, mask, &nu_r)
            }
        };
        let mut rhs = tau - coriolis + self.damping.force(&nu_r);
        if let Some(cf) = &self.cross_flow {
            rhs += cf.force(&nu_r, env.water_density);
        }
        if let Some(hl) = &self.hull_lift_drag {
            rhs += hl.force(&nu_r, env.water_density);
        }
        let (restoring, frac) = self.restoring_force(s, &r, env);
        rhs += restoring + self.contact_force(s, &r, env);
        if let Some(w) = &self.wind_load {
            rhs += w.force(s, &r, env);
        }
        // Accelerating water (waves): the craft's own equation is M_RB·ν̇ = forces, so in
        // ν_r form it gives up M_RB·ν̇_c; the water's pressure gradient (Froude–Krylov) gives
        // ρ∇·a back at the centre of buoyancy — all of it for a submerged body, the horizontal
        // part for a surface craft (whose vertical part is the hydrostatics about the wave
        // surface above). The added mass acts on ν̇_r: its share of the wave force is there.
        let accelerating = env.water_acceleration_ned != Vector3::zeros();
        let a_c = if accelerating {
            r.transpose() * env.water_acceleration_ned
        } else {
            Vector3::zeros()
        };
        if accelerating {
            rhs -= self.m_rb.fixed_columns::<3>(0) * a_c;
            rhs += match self.restoring {
                Restoring::Submerged { .. } => {
                    wrench_at(&(a_c * (env.water_density * self.volume * frac)), &self.r_b)
                }
                Restoring::Surface { .. } => {
                    let horizontal = Vector3::new(
                        env.water_acceleration_ned.x,
                        env.water_acceleration_ned.y,
                        0.0,
                    );
                    wrench_at(&(r.transpose() * horizontal * self.mass), &Vector3::zeros())
                }
            };
        }

        let nu_r_dot = self.m_inv * rhs;
        // ν̇ = ν̇_r + ν̇_c: the water's own acceleration, and a current constant in NED turns
        // in body axes (−ω × v_c).
        let v_c_dot = a_c - s.rates_body.cross(&v_c);
        MarineEval {
            derivative: BodyDerivative {
                position_ned: r * s.velocity_body,
                attitude: quat_derivative(&s.attitude, &s.rates_body),
                velocity_body: nu_r_dot.fixed_rows::<3>(0) + v_c_dot,
                rates_body: nu_r_dot.fixed_rows::<3>(3).into(),
            },
            submerged_fraction: frac,
        }
    }

    /// Kinetic energy ½·ν_rᵀ·M·ν_r (J), rigid body and added mass.
    pub fn kinetic_energy(&self, s: &BodyState) -> f64 {
        let nu = s.nu();
        0.5 * (nu.transpose() * self.m_total * nu)[0]
    }
}
