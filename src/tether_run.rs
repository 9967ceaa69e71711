//! A tether in a simulation: its line's state, the water along it, the winch, and how its step
//! is coupled to the vehicle's (docs/tether.md, "Coupling").
//!
//! The line's axial mode is stiff (a few ms), the vehicle's step need not be: the line is
//! sub-stepped inside each vehicle step, and the vehicle feels the line's mean force over the
//! step. During the sub-steps the vehicle's end of the line is not a point dragged along a
//! guessed path but the vehicle's attachment point itself, integrated with the line: its
//! acceleration is the vehicle's there under everything else (from the vehicle's derivative at
//! the step's start, held over the step) plus the vehicle's inverse mass at that point
//! (Bᵀ·M⁻¹·B, from the 6×6 M) times the line's pull. So a taut tether stops the vehicle within
//! the step, not a step late; what the held forces leave out is put right at the step's end,
//! when the line's end is put back on the attachment point where the vehicle's own RK4 step
//! took it. Against the same run at a 0.2 ms vehicle step, 1 ms and 10 ms steps agree to
//! hundredths of a millimetre and 0.1 % of the pull through a snatch (tests/tether_sim.rs).

use crate::physics::tether::line::{NodeForces, Stepper, MAX_NODES, MAX_SEGMENTS};
use crate::physics::tether::modes::Modes;
use crate::physics::tether::statics::{first_guess, settle, Settled};
pub use crate::physics::tether::WinchWindow;
use crate::physics::tether::{Cable, End, Line, NodeFlow, Tether, Water, Winch};
use crate::physics::{BodyState, MarineBody};
use crate::sea::{Sea, WAVE_SAMPLE_US};
use crate::vehicle::{SimDerivative, Vehicle};
use nalgebra::{Matrix3, Matrix3x6, Vector3, Vector6};

/// The waves at every node at two sample times, interpolated between (as the vehicle's are:
/// src/sea/, every 20 ms); `from_us` is `None` until the first sample.
#[derive(Debug, Clone, Copy)]
struct NodeWaves {
    from_us: Option<u64>,
    at: [NodeFlow; 2],
}

/// How far from rest a settled line may be left: a millionth of what a node carries.
const SETTLE_TOLERANCE: f64 = 1e-6;
const SETTLE_ITERATIONS: usize = 200_000;

#[derive(Debug, Clone)]
pub struct TetherRun {
    tether: Tether,
    water: Water,
    /// The vehicle's inverse mass at the attachment point, body axes: Bᵀ·M⁻¹·B, B = [I; r×].
    inverse_mass_body: Matrix3<f64>,
    cable: Cable,
    /// The step's start, to fall back on if the step blows up.
    start: Cable,
    /// At rest with the vehicle at its start: where a reset puts the line back.
    initial: Cable,
    stepper: Stepper,
    flow: NodeFlow,
    /// Boxed once (6 kB), written in place: the step loop allocates nothing.
    waves: Box<NodeWaves>,
    length: f64,
    /// How the line came to rest at the start.
    settled: Settled,
    /// The sub-step and the length it was worked out for.
    modes: Modes,
    modes_length: f64,
    substeps: u32,
    /// The line's force on the vehicle at the current state and its mean over the last step,
    /// and on the top end's support (N, NED); each segment's tension (N).
    end_force: Vector3<f64>,
    mean_force: Vector3<f64>,
    top_force: Vector3<f64>,
    tensions: [f64; MAX_SEGMENTS],
}

/// The wrench (N, N·m; body axes at CO) of a force `f` (N, NED) at the body point `r` (FRD).
pub fn wrench_of(f: &Vector3<f64>, r: &Vector3<f64>, body: &BodyState) -> Vector6<f64> {
    let conj = crate::math::quat_conj(&body.attitude);
    let fb = crate::math::rotate_vector(&conj, f);
    let m = r.cross(&fb);
    Vector6::new(fb.x, fb.y, fb.z, m.x, m.y, m.z)
}

impl TetherRun {
    /// The vehicle's tether at rest, the vehicle held at `body`, in its file's still water (or
    /// its constant current); `None` without a tether or for a craft that is not marine.
    pub fn new(vehicle: &Vehicle, body: &BodyState) -> Option<Self> {
        let tether = vehicle.tether?;
        let marine = vehicle.marine()?;
        let water = Water::of(&vehicle.environment);
        let mut run = Self {
            tether,
            water,
            inverse_mass_body: inverse_mass_at(marine, &tether.attachment),
            cable: Cable::straight(tether.segments, tether.top, tether.top),
            start: Cable::straight(tether.segments, tether.top, tether.top),
            initial: Cable::straight(tether.segments, tether.top, tether.top),
            stepper: Stepper::new(),
            flow: NodeFlow::uniform(vehicle.environment.current_ned),
            waves: Box::new(NodeWaves {
                from_us: None,
                at: [NodeFlow::still(); 2],
            }),
            length: tether.length,
            settled: Settled {
                iterations: 0,
                residual: 0.0,
                converged: true,
            },
            modes: Modes::of(&tether.line(tether.length), &water, 0.0, false),
            modes_length: 0.0,
            substeps: 1,
            end_force: Vector3::zeros(),
            mean_force: Vector3::zeros(),
            top_force: Vector3::zeros(),
            tensions: [0.0; MAX_SEGMENTS],
        };
        run.settle(body);
        Some(run)
    }

    /// The line at rest between its top end and the vehicle held at `body`, in the water its
    /// nodes meet now (the current at their depths; waves are not steady and are left out).
    fn settle(&mut self, body: &BodyState) {
        let line = self.line();
        let bottom = self.tether.attachment_ned(body);
        let p = &line.props;
        // The load a metre of line carries, for the first guess: its weight in the water and
        // the current's drag across it.
        let u = self.flow.velocity[0];
        let drag = u * (0.5 * self.water.density * p.diameter * p.cd_normal * u.norm());
        let load = Vector3::new(0.0, 0.0, p.submerged_weight_per_m(&self.water)) + drag;
        let mut c = first_guess(&line, self.tether.top, bottom, load, &self.water);
        let tolerance = SETTLE_TOLERANCE * (load.norm() * line.segment_length).max(1e-3);
        self.settled = settle(
            &line,
            &mut c,
            &self.flow,
            &self.water,
            tolerance,
            SETTLE_ITERATIONS,
        );
        self.cable = c;
        self.initial = c;
        self.start = c;
        self.update_forces(body);
        self.mean_force = self.end_force;
        self.update_modes(true);
    }

    /// Settles the line again in a scenario's sea: its current along the line's length.
    pub fn settle_in(&mut self, sea: Option<&Sea>, vehicle: &Vehicle, body: &BodyState) {
        self.length = self.tether.length;
        self.flow_at(sea, vehicle, 0);
        self.settle(body);
    }

    /// Back to the start: the line at rest as it began, the length the file gives.
    pub fn reset(&mut self, body: &BodyState) {
        self.cable = self.initial;
        self.start = self.initial;
        self.length = self.tether.length;
        self.waves.from_us = None;
        self.update_modes(true);
        self.update_forces(body);
        self.mean_force = self.end_force;
    }

    /// Replaces the winch's timeline (what a scenario's `[[winch]]` gives).
    pub fn set_winch(&mut self, windows: &[WinchWindow]) {
        self.tether.winch = Winch::new(windows);
    }

    pub fn tether(&self) -> &Tether {
        &self.tether
    }

    fn line(&self) -> Line {
        self.tether.line(self.length)
    }

    /// The sub-step for the length out now, worked out again when the winch has changed it by
    /// more than 1 % (a shorter line's segments are stiffer).
    fn update_modes(&mut self, always: bool) {
        if always || (self.length - self.modes_length).abs() > 0.01 * self.modes_length {
            let t = &self.tether;
            let reaches_seabed = t.top.z + self.length >= self.water.seafloor_depth;
            let mean = self.tensions[..t.segments].iter().sum::<f64>() / t.segments as f64;
            self.modes = Modes::of(&self.line(), &self.water, mean, reaches_seabed);
            self.modes_length = self.length;
        }
    }

    /// The water at every node at `t_us`: the current at its depth (a scenario's profile, or
    /// the vehicle file's constant current) and the waves' orbital motion.
    fn flow_at(&mut self, sea: Option<&Sea>, vehicle: &Vehicle, t_us: u64) {
        let n = self.tether.segments;
        let Some(sea) = sea else {
            self.flow = NodeFlow::uniform(vehicle.environment.current_ned);
            return;
        };
        for i in 0..=n {
            self.flow.velocity[i] = sea.current_at_depth(self.cable.r[i].z);
        }
        if sea.seaway.is_none() {
            return;
        }
        let from_us = t_us - t_us % WAVE_SAMPLE_US;
        let w = &mut *self.waves;
        if w.from_us != Some(from_us) {
            // Each node's waves where it is now, at the interval's two ends; the start is the
            // last interval's end when the run goes on from it.
            let sample = |at_us: u64, c: &Cable, f: &mut NodeFlow| {
                for i in 0..=n {
                    if let Some((s, water)) = sea.waves_at_point(&c.r[i], at_us) {
                        f.velocity[i] = water.velocity;
                        f.acceleration[i] = water.acceleration;
                        f.surface[i] = s.elevation;
                    }
                }
            };
            if w.from_us.map(|t| t + WAVE_SAMPLE_US) == Some(from_us) {
                w.at[0] = w.at[1];
            } else {
                sample(from_us, &self.cable, &mut w.at[0]);
            }
            sample(from_us + WAVE_SAMPLE_US, &self.cable, &mut w.at[1]);
            w.from_us = Some(from_us);
        }
        let f = (t_us - from_us) as f64 / WAVE_SAMPLE_US as f64;
        let (a, b) = (&w.at[0], &w.at[1]);
        self.flow.accelerating = true;
        for i in 0..=n {
            self.flow.velocity[i] += a.velocity[i] + (b.velocity[i] - a.velocity[i]) * f;
            self.flow.acceleration[i] =
                a.acceleration[i] + (b.acceleration[i] - a.acceleration[i]) * f;
            self.flow.surface[i] = a.surface[i] + (b.surface[i] - a.surface[i]) * f;
        }
    }

    /// The line's end on the vehicle: where the attachment point is with the body at `body`,
    /// and how fast it moves (NED).
    fn attachment(&self, body: &BodyState) -> (Vector3<f64>, Vector3<f64>) {
        let r = crate::math::quat_to_matrix(&body.attitude);
        let arm = &self.tether.attachment;
        (
            body.position_ned + r * arm,
            r * (body.velocity_body + body.rates_body.cross(arm)),
        )
    }

    /// Puts the line's end on the attachment point and works out the forces there.
    fn update_forces(&mut self, body: &BodyState) {
        let n = self.tether.segments;
        let (p, v) = self.attachment(body);
        self.cable.r[n] = p;
        self.cable.v[n] = v;
        let line = self.line();
        let ends = [
            End::fixed(self.tether.top),
            End::Moving {
                position: p,
                velocity: v,
                acceleration: Vector3::zeros(),
            },
        ];
        let forces: &NodeForces =
            self.stepper
                .forces(&line, &self.cable, &ends, &self.flow, &self.water);
        self.end_force = forces.force[n];
        self.top_force = forces.force[0];
        self.tensions[..n].copy_from_slice(&forces.tension[..n]);
    }

    /// The line's force on the vehicle with the body at `body` (N, NED): the last one worked
    /// out, or again if the body is not where the line's end is (a state set from outside).
    fn force_on(&mut self, body: &BodyState) -> Vector3<f64> {
        let n = self.tether.segments;
        let (p, v) = self.attachment(body);
        if self.cable.r[n] != p || self.cable.v[n] != v {
            self.update_forces(body);
        }
        self.end_force
    }

    /// The wrench of the line's force `f` (NED) on the vehicle at `body`.
    pub fn wrench(&self, f: &Vector3<f64>, body: &BodyState) -> Vector6<f64> {
        wrench_of(f, &self.tether.attachment, body)
    }

    /// The line's step over the vehicle's step of `h` (s) from `t_us`, the vehicle at `body`
    /// with the derivative `d0` there under everything but the line: the winch, the water
    /// along the line, then the line in sub-steps with its end on the vehicle. Returns the
    /// line's mean force on the vehicle over the step (N, NED), what the vehicle's own step
    /// then feels.
    pub fn step(
        &mut self,
        vehicle: &Vehicle,
        body: &BodyState,
        d0: &SimDerivative,
        sea: Option<&Sea>,
        t_us: u64,
        h: f64,
    ) -> Vector3<f64> {
        // From where the body is (a state set from outside included).
        self.force_on(body);
        self.start = self.cable;
        let rate = self.tether.winch.rate_at(t_us);
        if rate != 0.0 {
            let t = &self.tether;
            self.length = (self.length + rate * h).clamp(t.min_length, t.max_length);
            self.update_modes(false);
        }
        self.flow_at(sea, vehicle, t_us);
        // The attachment point's acceleration under everything but the line, held over the
        // step: the body's at that point, a_P = R·(v̇ + ω×v + ω̇×r + ω×(ω×r)).
        let r = crate::math::quat_to_matrix(&body.attitude);
        let (arm, w) = (&self.tether.attachment, &body.rates_body);
        let a_body = d0.body.velocity_body
            + w.cross(&body.velocity_body)
            + d0.body.rates_body.cross(arm)
            + w.cross(&w.cross(arm));
        let inverse_mass = r * self.inverse_mass_body * r.transpose();
        let acceleration = r * a_body;
        let ends = [
            End::fixed(self.tether.top),
            End::OnBody {
                acceleration,
                inverse_mass,
            },
        ];
        self.substeps = self.modes.substeps(h);
        let line = self.line();
        let [_, mean] = self.stepper.advance(
            &line,
            &mut self.cable,
            &ends,
            &self.flow,
            &self.water,
            h,
            self.substeps,
        );
        self.mean_force = mean;
        mean
    }

    /// After the vehicle's step: the line's end back on the attachment point, where the
    /// vehicle's own step took it, and the forces there.
    pub fn finish(&mut self, body: &BodyState) {
        self.update_forces(body);
    }

    /// The step blew up: the line back where the step began.
    pub fn abort(&mut self) {
        self.cable = self.start;
    }

    pub fn is_finite(&self) -> bool {
        self.cable.is_finite()
    }

    /// The nodes' places (m, NED), top end first.
    pub fn nodes(&self) -> &[Vector3<f64>] {
        &self.cable.r[..=self.tether.segments]
    }

    /// Each segment's tension (N), top segment first.
    pub fn tensions(&self) -> &[f64] {
        &self.tensions[..self.tether.segments]
    }

    /// The line's force on the vehicle now, and its mean over the last step (N, NED).
    pub fn end_force(&self) -> Vector3<f64> {
        self.end_force
    }

    pub fn mean_force(&self) -> Vector3<f64> {
        self.mean_force
    }

    /// The line's force on the top end's support (N, NED).
    pub fn top_force(&self) -> Vector3<f64> {
        self.top_force
    }

    /// Unstretched length out (m).
    pub fn length(&self) -> f64 {
        self.length
    }

    pub fn modes(&self) -> &Modes {
        &self.modes
    }

    /// Sub-steps the line took in the last step.
    pub fn substeps(&self) -> u32 {
        self.substeps
    }

    /// One line for the status events: the tether and its pull at the start.
    pub fn summary(&self) -> String {
        let t = &self.tether;
        format!(
            "tether: {:.1} m from ({:.1}, {:.1}, {:.1}) m NED, {} segments, pulling {:.2} N at rest",
            self.length,
            t.top.x,
            t.top.y,
            t.top.z,
            t.segments,
            self.end_force.norm()
        )
    }

    /// What `check` prints of the tether, at rest with the vehicle at its start, for vehicle
    /// steps of `steps` (s, with what each is).
    pub fn describe(&self, steps: &[(f64, &str)]) -> String {
        use std::fmt::Write as _;
        let t = &self.tether;
        let p = &t.props;
        let line = self.line();
        let w = p.submerged_weight_per_m(&self.water);
        let mut o = String::new();
        let _ = writeln!(o, "\ntether (docs/tether.md)");
        let _ = writeln!(
            o,
            "  {:.2} m of {:.1} mm line, {:.3} kg/m in air ({:+.4} N/m in the water: it {}), EA {:.1} kN, BA {:.1} N·s, C_dn {:.2}, C_dt {:.3}, C_an {:.2}, C_at {:.2}; {} segments of {:.2} m",
            t.length,
            p.diameter * 1e3,
            p.mass_per_m,
            w,
            if w > 0.0 { "sinks" } else if w < 0.0 { "floats" } else { "is neutral" },
            p.ea * 1e-3,
            p.internal_damping,
            p.cd_normal,
            p.cd_tangential,
            p.ca_normal,
            p.ca_tangential,
            t.segments,
            line.segment_length
        );
        let n = t.segments;
        let end = self.cable.r[n];
        let _ = writeln!(
            o,
            "  from the top end at ({:.2}, {:.2}, {:.2}) m NED to ({:.2}, {:.2}, {:.2}) m FRD on the vehicle, {:.2} m apart at the start",
            t.top.x,
            t.top.y,
            t.top.z,
            t.attachment.x,
            t.attachment.y,
            t.attachment.z,
            (end - t.top).norm()
        );
        let pull = self.end_force;
        let s = &self.settled;
        let _ = writeln!(
            o,
            "  its shape at rest: {} after {} iterations of dynamic relaxation, {:.1e} N left on a node",
            if s.converged { "found" } else { "NOT found" },
            s.iterations,
            s.residual
        );
        if t.min_length < t.length || t.max_length > t.length {
            let _ = writeln!(
                o,
                "  a winch between {:.2} and {:.2} m (a scenario's [[winch]] pays out and hauls in)",
                t.min_length, t.max_length
            );
        }
        let m = &self.modes;
        let _ = writeln!(
            o,
            "  at rest: pull on the vehicle {:.2} N (N {:+.2}, E {:+.2}, D {:+.2}), on the top end {:.2} N; tension {:.2}–{:.2} N, {:.2} N on average",
            pull.norm(),
            pull.x,
            pull.y,
            pull.z,
            self.top_force.norm(),
            self.tensions().iter().copied().fold(f64::INFINITY, f64::min),
            self.tensions().iter().copied().fold(0.0, f64::max),
            m.mean_tension
        );
        let apart = (end - t.top).norm();
        let string = if m.first_string_period.is_finite() && apart >= 0.8 * self.length {
            format!(
                "first string mode across it {}",
                crate::stability::seconds(m.first_string_period)
            )
        } else {
            format!(
                "no string mode: slack ({apart:.2} m between the ends on {:.2} m), it swings as a chain",
                self.length
            )
        };
        let _ = writeln!(
            o,
            "  natural periods: highest axial mode {} (damping ratio {:.2}), first axial mode (taut) {}, {string}",
            crate::stability::seconds(m.highest_axial_period),
            m.highest_axial_damping,
            crate::stability::seconds(m.first_axial_period)
        );
        if let Some(rate) = m.seabed_rate {
            let _ = writeln!(
                o,
                "  seabed contact: |λ| = {rate:.1} /s (it can reach the seabed at {:.1} m)",
                self.water.seafloor_depth
            );
        }
        let per: Vec<String> = steps
            .iter()
            .map(|(h, what)| {
                format!(
                    "{} a {} step ({what})",
                    m.substeps(*h),
                    crate::stability::seconds(*h)
                )
            })
            .collect();
        let _ = writeln!(
            o,
            "  line's RK4 sub-step: stable to {}, takes {}: {}",
            crate::stability::seconds(m.max_step),
            crate::stability::seconds(m.substep),
            per.join(", ")
        );
        o
    }
}

/// Bᵀ·M⁻¹·B with B = [I; [r]×]: how a force at body point `r` accelerates that point (body
/// axes), velocity terms aside: a force f there is the wrench B·f, the body's response
/// ν̇ = M⁻¹·B·f, and the point's acceleration v̇ + ω̇×r = Bᵀ·ν̇ ([r]×ᵀ = −[r]×).
fn inverse_mass_at(body: &MarineBody, r: &Vector3<f64>) -> Matrix3<f64> {
    let mut b = Matrix3x6::zeros();
    b.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&Matrix3::identity());
    b.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&crate::math::skew(r).transpose());
    b * body.m_inv * b.transpose()
}

// The node arrays and the segment arrays hold the longest line the files allow.
const _: () = assert!(MAX_NODES == MAX_SEGMENTS + 1);
