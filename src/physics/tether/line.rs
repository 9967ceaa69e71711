//! The lumped-mass line of Hall & Goupee (2015), as MoorDyn computes it: N straight segments
//! between N + 1 nodes; each node carries half of each segment next to it — its mass, weight,
//! buoyancy, added mass and drag — and the segments pull on their two nodes with the axial
//! tension `EA·ε + BA·ε̇` (ε = stretched / unstretched length − 1), never pushing.
//!
//! What differs from MoorDyn, and why ([`SlackRule`]): a segment's internal damping cannot make
//! it push (MoorDyn lets `BA·ε̇` of a shortening segment push even when it is slack, so its
//! tension can go negative; a tether cannot push); the seabed only pushes (MoorDyn's contact
//! damping can pull a node leaving the bottom fast). With [`SlackRule::MoorDyn`] the line
//! follows MoorDyn's rules instead, for the comparison with it. And a node near the surface
//! loses its buoyancy and its drag in proportion to how much of it is out of the water (a band
//! one diameter thick).
//!
//! Frames and units: NED (z down), SI. Node 0 is the top end (the topside), node N the end on
//! the vehicle; each end is either moved (a fixed point, or a prescribed motion in tests) or
//! integrated with the line as a point of a body ([`End::OnBody`]).

use crate::physics::integrator::{rk4_advance, rk4_stages, Integrable, RK4_WEIGHTS};
use nalgebra::{Matrix3, Vector3};
use std::f64::consts::PI;

/// The most segments a line may have (the file allows 10–50; the model any count up to this).
pub const MAX_SEGMENTS: usize = 50;
/// Nodes of the longest line: one more than its segments.
pub const MAX_NODES: usize = MAX_SEGMENTS + 1;

/// What the line is made of. Drag and added-mass coefficients as MoorDyn's line types give
/// them: the normal ones on the projected area d·l, the tangential drag on the wetted area
/// π·d·l (MoorDyn's `CdAx`), the added masses on the displaced volume.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineProperties {
    /// Outer diameter (m): the volume that displaces water and the area that meets it.
    pub diameter: f64,
    /// Mass per metre in air (kg/m).
    pub mass_per_m: f64,
    /// Axial stiffness EA (N).
    pub ea: f64,
    /// Internal damping BA (N·s): a segment pulls with BA·ε̇ on top of EA·ε.
    pub internal_damping: f64,
    pub cd_normal: f64,
    pub cd_tangential: f64,
    pub ca_normal: f64,
    pub ca_tangential: f64,
    /// Seabed contact per unit of a node's d·l footprint: stiffness (Pa/m) and damping
    /// (Pa·s/m), MoorDyn's `kBot`, `cBot`.
    pub seabed_stiffness: f64,
    pub seabed_damping: f64,
    pub slack: SlackRule,
}

/// What a line does where a cable cannot push.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SlackRule {
    /// A tether's: a segment's tension `EA·ε + BA·ε̇` is never below zero and nothing while it
    /// is slack; the seabed pushes and never pulls.
    #[default]
    NeverPush,
    /// MoorDyn's (Line.cpp): the damping `BA·ε̇` acts taut or slack, so a slack segment that
    /// shortens pushes, and the seabed's damping pulls a node that leaves it fast. Only for
    /// comparing with MoorDyn.
    MoorDyn,
}

impl LineProperties {
    /// Cross-section π·d²/4 (m²).
    pub fn area(&self) -> f64 {
        PI * self.diameter * self.diameter / 4.0
    }

    /// Weight less buoyancy per metre, fully submerged (N/m, positive when it sinks).
    pub fn submerged_weight_per_m(&self, water: &Water) -> f64 {
        (self.mass_per_m - water.density * self.area()) * water.gravity
    }

    /// BA for a damping ratio ζ of the discrete line's highest axial mode with segments of
    /// `segment_length` (MoorDyn's `BA = −ζ`): the mode in which neighbouring nodes move
    /// against each other, ω = 2·√(EA/(μ·l²)), damped by BA·ε̇.
    pub fn damping_for_ratio(&self, ratio: f64, segment_length: f64) -> f64 {
        ratio * segment_length * (self.ea * self.mass_per_m).sqrt()
    }
}

/// The water the line is in: what is constant over a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Water {
    pub density: f64,
    pub gravity: f64,
    /// Depth of the flat seafloor (m, NED z).
    pub seafloor_depth: f64,
}

/// The water's motion at each node over a step: the current and the waves' orbital velocity,
/// their acceleration, and the wave surface above the node (m, up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeFlow {
    pub velocity: [Vector3<f64>; MAX_NODES],
    pub acceleration: [Vector3<f64>; MAX_NODES],
    pub surface: [f64; MAX_NODES],
    /// Whether any node's water accelerates (waves): otherwise its Froude–Krylov force is
    /// left out without looking.
    pub accelerating: bool,
}

impl NodeFlow {
    /// Still water under a flat surface.
    pub fn still() -> Self {
        Self::uniform(Vector3::zeros())
    }

    /// The same current everywhere, no waves.
    pub fn uniform(current: Vector3<f64>) -> Self {
        Self {
            velocity: [current; MAX_NODES],
            acceleration: [Vector3::zeros(); MAX_NODES],
            surface: [0.0; MAX_NODES],
            accelerating: false,
        }
    }
}

/// How an end of the line moves during a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum End {
    /// As p + v·t + ½·a·t² from the step's start (t in the line's own clock,
    /// [`Cable::t`]): a fixed point has v = a = 0.
    Moving {
        position: Vector3<f64>,
        velocity: Vector3<f64>,
        acceleration: Vector3<f64>,
    },
    /// A point of a body: integrated with the line, its acceleration that of the body's point
    /// under everything but the line (held over the step), plus `inverse_mass` times the line's
    /// force on it — the body's response at that point, from its 6×6 mass matrix.
    OnBody {
        acceleration: Vector3<f64>,
        inverse_mass: Matrix3<f64>,
    },
}

impl End {
    pub fn fixed(position: Vector3<f64>) -> Self {
        End::Moving {
            position,
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
        }
    }

    /// Position and velocity at line time `t`, or `None` if the line integrates this end.
    fn at(&self, t: f64) -> Option<(Vector3<f64>, Vector3<f64>)> {
        match self {
            End::Moving {
                position,
                velocity,
                acceleration,
            } => Some((
                position + velocity * t + acceleration * (0.5 * t * t),
                velocity + acceleration * t,
            )),
            End::OnBody { .. } => None,
        }
    }
}

/// The line's state: every node's position and velocity (NED), including the ends (what an
/// end's [`End`] sets is written over them), and the time since the step began, advanced by
/// the integrator so that every stage knows where a moving end is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cable {
    pub nodes: usize,
    pub t: f64,
    pub r: [Vector3<f64>; MAX_NODES],
    pub v: [Vector3<f64>; MAX_NODES],
}

/// The rate of a [`Cable`], and the line's force on each end at that state (N, NED): on the
/// top end's support and on the body at the other end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CableRate {
    pub r: [Vector3<f64>; MAX_NODES],
    pub v: [Vector3<f64>; MAX_NODES],
    pub end_force: [Vector3<f64>; 2],
}

impl Default for CableRate {
    fn default() -> Self {
        Self {
            r: [Vector3::zeros(); MAX_NODES],
            v: [Vector3::zeros(); MAX_NODES],
            end_force: [Vector3::zeros(); 2],
        }
    }
}

impl Cable {
    /// Nodes evenly along the straight line from `top` to `bottom`, at rest.
    pub fn straight(segments: usize, top: Vector3<f64>, bottom: Vector3<f64>) -> Self {
        let mut c = Self {
            nodes: segments + 1,
            t: 0.0,
            r: [Vector3::zeros(); MAX_NODES],
            v: [Vector3::zeros(); MAX_NODES],
        };
        for i in 0..=segments {
            c.r[i] = top + (bottom - top) * (i as f64 / segments as f64);
        }
        c
    }

    pub fn segments(&self) -> usize {
        self.nodes - 1
    }

    /// Every position and velocity finite.
    pub fn is_finite(&self) -> bool {
        let mut sum = 0.0;
        for i in 0..self.nodes {
            sum += self.r[i].sum() + self.v[i].sum();
        }
        sum.is_finite()
    }
}

impl Integrable for Cable {
    type Derivative = CableRate;

    fn advance_into<const N: usize>(
        &self,
        d: [&CableRate; N],
        w: [f64; N],
        h: f64,
        out: &mut Cable,
    ) {
        out.nodes = self.nodes;
        out.t = self.t + h * w.iter().sum::<f64>();
        for i in 0..self.nodes {
            let (mut dr, mut dv) = (Vector3::zeros(), Vector3::zeros());
            for (dk, wk) in d.iter().zip(w) {
                dr += dk.r[i] * wk;
                dv += dk.v[i] * wk;
            }
            out.r[i] = self.r[i] + dr * h;
            out.v[i] = self.v[i] + dv * h;
        }
    }
}

/// A line of a given make, cut into `segments` of `segment_length` (m, unstretched).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    pub props: LineProperties,
    pub segments: usize,
    pub segment_length: f64,
}

/// What one evaluation works out at every node: the net force of the line and the water on
/// it (N, NED), its tangent, and the water its submerged part displaces (kg) for its added
/// mass.
#[derive(Debug, Clone)]
pub struct NodeForces {
    pub force: [Vector3<f64>; MAX_NODES],
    pub tangent: [Vector3<f64>; MAX_NODES],
    pub displaced_mass: [f64; MAX_NODES],
    /// Each segment's tension (N; ≥ 0 but under [`SlackRule::MoorDyn`]).
    pub tension: [f64; MAX_SEGMENTS],
}

impl NodeForces {
    pub fn new() -> Self {
        Self {
            force: [Vector3::zeros(); MAX_NODES],
            tangent: [Vector3::zeros(); MAX_NODES],
            displaced_mass: [0.0; MAX_NODES],
            tension: [0.0; MAX_SEGMENTS],
        }
    }
}

impl Default for NodeForces {
    fn default() -> Self {
        Self::new()
    }
}

impl Line {
    /// Unstretched length (m).
    pub fn length(&self) -> f64 {
        self.segment_length * self.segments as f64
    }

    /// The length of line a node carries: half of each segment next to it.
    fn node_length(&self, i: usize) -> f64 {
        if i == 0 || i == self.segments {
            0.5 * self.segment_length
        } else {
            self.segment_length
        }
    }

    /// A segment's tension (N) at this stretched length and rate of stretch: `EA·ε + BA·ε̇`
    /// while stretched, never below zero; zero slack (under [`SlackRule::MoorDyn`], the
    /// damping whatever the stretch).
    pub fn tension(&self, stretched: f64, rate: f64) -> f64 {
        let l = self.segment_length;
        let p = &self.props;
        let damping = p.internal_damping * rate / l;
        match (stretched > l, p.slack) {
            (true, SlackRule::NeverPush) => (p.ea * (stretched - l) / l + damping).max(0.0),
            (false, SlackRule::NeverPush) => 0.0,
            (true, SlackRule::MoorDyn) => p.ea * (stretched - l) / l + damping,
            (false, SlackRule::MoorDyn) => damping,
        }
    }

    /// The net force on every node at state `c` with the ends where `ends` puts them, in the
    /// water `flow`; with `with_velocity` false the nodes are taken at rest (the static
    /// problem: drag from the current alone, no damping).
    ///
    /// One pass over the nodes: segment i is worked out at node i (it needs node i + 1, which
    /// node i's tangent needs too) and carried to node i + 1, so nothing but the output is
    /// stored.
    pub fn forces_into(
        &self,
        c: &Cable,
        ends: &[End; 2],
        flow: &NodeFlow,
        water: &Water,
        with_velocity: bool,
        out: &mut NodeForces,
    ) {
        let n = self.segments;
        let p = &self.props;
        let (top, bottom) = (ends[0].at(c.t), ends[1].at(c.t));
        // A node's position and velocity, with a moving end where its motion puts it.
        let node = |i: usize| -> (Vector3<f64>, Vector3<f64>) {
            let end = if i == 0 {
                top
            } else if i == n {
                bottom
            } else {
                None
            };
            let (r, v) = end.unwrap_or((c.r[i], c.v[i]));
            (r, if with_velocity { v } else { Vector3::zeros() })
        };
        // Segment i from node i to node i + 1: its pull on node i (toward i + 1) and direction.
        let segment = |a: &(Vector3<f64>, Vector3<f64>), b: &(Vector3<f64>, Vector3<f64>)| {
            let d = b.0 - a.0;
            let stretched = d.norm();
            let q = if stretched > 0.0 {
                d / stretched
            } else {
                Vector3::zeros()
            };
            let t = self.tension(stretched, q.dot(&(b.1 - a.1)));
            (q * t, q, t)
        };

        let area = p.area();
        let rho = water.density;
        let half_rho_d = 0.5 * rho * p.diameter;
        let waves = flow.accelerating;
        let (mut previous, mut here) = (node(0), node(0));
        let mut next = node(1);
        let (mut pull_before, mut along_before) = (Vector3::zeros(), Vector3::zeros());
        for i in 0..=n {
            let (r, v) = here;
            let (pull, along) = if i < n {
                let (pull, along, t) = segment(&here, &next);
                out.tension[i] = t;
                (pull, along)
            } else {
                (Vector3::zeros(), along_before)
            };
            // The tangent: along the chord between the node's neighbours (an end: its segment).
            let q = if i == 0 {
                along
            } else if i == n {
                along_before
            } else {
                let d = next.0 - previous.0;
                let len = d.norm();
                if len > 0.0 {
                    d / len
                } else {
                    along
                }
            };
            out.tangent[i] = q;
            let length = self.node_length(i);
            // In the water by the fraction of one diameter of it below the local surface.
            let depth = r.z + flow.surface[i];
            let wet = (depth / p.diameter + 0.5).clamp(0.0, 1.0);
            let wet_length = length * wet;
            let displaced = rho * area * wet_length;
            out.displaced_mass[i] = displaced;

            let mut f = pull - pull_before;
            f.z += (p.mass_per_m * length - displaced) * water.gravity;
            if wet > 0.0 {
                let relative = flow.velocity[i] - v;
                // Along the line and across it: |vq| is |q·u|, no square root.
                let along_flow = q.dot(&relative);
                let vq = q * along_flow;
                let vp = relative - vq;
                let shared = half_rho_d * wet_length;
                f += vp * (vp.norm() * p.cd_normal * shared);
                f += vq * (along_flow.abs() * p.cd_tangential * PI * shared);
                if waves {
                    // Froude–Krylov and the water's added mass on its acceleration.
                    let a = &flow.acceleration[i];
                    let aq = q * q.dot(a);
                    let ap = a - aq;
                    f += ap * (displaced * (1.0 + p.ca_normal))
                        + aq * (displaced * (1.0 + p.ca_tangential));
                }
            }
            let below = r.z - water.seafloor_depth;
            if below > 0.0 {
                let footprint = p.diameter * length;
                let push = (below * p.seabed_stiffness + v.z * p.seabed_damping) * footprint;
                f.z -= match p.slack {
                    SlackRule::NeverPush => push.max(0.0),
                    SlackRule::MoorDyn => push,
                };
            }
            out.force[i] = f;
            if i < n {
                previous = here;
                here = next;
                if i + 2 <= n {
                    next = node(i + 2);
                }
                (pull_before, along_before) = (pull, along);
            }
        }
    }

    /// The rate of the line's state (velocities, accelerations) at `c`, and the line's force
    /// on each end. Each inner node accelerates as M⁻¹·F, with M = m·I + ρV·(Cₐₙ·(I − q·qᵀ) +
    /// Cₐₜ·q·qᵀ): of the form a·I + b·q·qᵀ, whose inverse is (I − b/(a + b)·q·qᵀ)/a
    /// (Sherman–Morrison), so no 3×3 is inverted.
    pub fn rates_into(
        &self,
        c: &Cable,
        ends: &[End; 2],
        flow: &NodeFlow,
        water: &Water,
        scratch: &mut NodeForces,
        out: &mut CableRate,
    ) {
        self.forces_into(c, ends, flow, water, true, scratch);
        let n = self.segments;
        let p = &self.props;
        for i in 1..n {
            let (f, q) = (scratch.force[i], scratch.tangent[i]);
            let a = p.mass_per_m * self.segment_length + scratch.displaced_mass[i] * p.ca_normal;
            let b = scratch.displaced_mass[i] * (p.ca_tangential - p.ca_normal);
            out.r[i] = c.v[i];
            out.v[i] = (f - q * (b / (a + b) * q.dot(&f))) / a;
        }
        for (k, i) in [(0, 0), (1, n)] {
            let force = scratch.force[i];
            out.end_force[k] = force;
            match ends[k] {
                End::Moving {
                    velocity,
                    acceleration,
                    ..
                } => {
                    out.r[i] = velocity + acceleration * c.t;
                    out.v[i] = acceleration;
                }
                End::OnBody {
                    acceleration,
                    inverse_mass,
                } => {
                    out.r[i] = c.v[i];
                    out.v[i] = acceleration + inverse_mass * force;
                }
            }
        }
    }

    /// The line's energy at `c` (J), for the conservation test: kinetic (inner nodes, added
    /// mass included), gravity less buoyancy (z down: −w·z), and elastic (½·EA/l·Δl² of each
    /// stretched segment). Conserved without drag, damping or seabed and with the ends fixed,
    /// if the added mass does not depend on the direction (Cₐₙ = Cₐₜ: otherwise M depends on
    /// the shape and M·ẍ = F is not a Lagrangian system).
    pub fn energy(&self, c: &Cable, water: &Water) -> f64 {
        let n = self.segments;
        let p = &self.props;
        let l = self.segment_length;
        let mut e = 0.0;
        for i in 0..=n {
            let length = self.node_length(i);
            let m = p.mass_per_m * length;
            let displaced = water.density * p.area() * length;
            e -= (m - displaced) * water.gravity * c.r[i].z;
            if i > 0 && i < n {
                e += 0.5 * (m + displaced * p.ca_normal) * c.v[i].norm_squared();
            }
        }
        for i in 0..n {
            let stretch = (c.r[i + 1] - c.r[i]).norm() - l;
            if stretch > 0.0 {
                e += 0.5 * p.ea / l * stretch * stretch;
            }
        }
        e
    }
}

/// What RK4 needs to step a line, kept from step to step (the step loop allocates nothing):
/// the four stages and the forces' scratch.
#[derive(Debug, Clone)]
pub struct Stepper {
    stages: [CableRate; 4],
    scratch: NodeForces,
}

impl Default for Stepper {
    fn default() -> Self {
        Self::new()
    }
}

impl Stepper {
    pub fn new() -> Self {
        Self {
            stages: [CableRate::default(); 4],
            scratch: NodeForces::new(),
        }
    }

    /// Advances `c` by `h` (s) in `substeps` RK4 steps, its ends moving as `ends` say from
    /// the step's start (the line's clock starts again at 0), in the water `flow`. A moving end
    /// is put exactly where its motion is at the end. Returns the line's mean force on each
    /// end over the step (N, NED): each sub-step's RK4-weighted stages, which is what the
    /// body at an [`End::OnBody`] end felt.
    #[allow(clippy::too_many_arguments)]
    pub fn advance(
        &mut self,
        line: &Line,
        c: &mut Cable,
        ends: &[End; 2],
        flow: &NodeFlow,
        water: &Water,
        h: f64,
        substeps: u32,
    ) -> [Vector3<f64>; 2] {
        let n = substeps.max(1);
        let dt = h / f64::from(n);
        c.t = 0.0;
        let mut mean = [Vector3::zeros(); 2];
        let scratch = &mut self.scratch;
        for _ in 0..n {
            rk4_stages(c, dt, &mut self.stages, |s, out| {
                line.rates_into(s, ends, flow, water, scratch, out);
            });
            let start = *c;
            rk4_advance(&start, &self.stages, dt, c);
            for (k, w) in self.stages.iter().zip(RK4_WEIGHTS) {
                mean[0] += k.end_force[0] * w;
                mean[1] += k.end_force[1] * w;
            }
        }
        for (k, i) in [(0, 0), (1, line.segments)] {
            if let Some((r, v)) = ends[k].at(h) {
                c.r[i] = r;
                c.v[i] = v;
            }
        }
        c.t = 0.0;
        mean.map(|f| f / f64::from(n))
    }

    /// The forces at `c` (a finished step's state, ends where they are): each segment's
    /// tension and the line's force on each end, for what a run reports between steps.
    pub fn forces(
        &mut self,
        line: &Line,
        c: &Cable,
        ends: &[End; 2],
        flow: &NodeFlow,
        water: &Water,
    ) -> &NodeForces {
        line.forces_into(c, ends, flow, water, true, &mut self.scratch);
        &self.scratch
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wire() -> Line {
        Line {
            props: LineProperties {
                diameter: 0.01,
                mass_per_m: 0.5,
                ea: 1e5,
                internal_damping: 0.0,
                cd_normal: 1.2,
                cd_tangential: 0.008,
                ca_normal: 1.0,
                ca_tangential: 0.0,
                seabed_stiffness: 3e6,
                seabed_damping: 0.0,
                slack: SlackRule::NeverPush,
            },
            segments: 10,
            segment_length: 1.0,
        }
    }

    const WATER: Water = Water {
        density: 1025.0,
        gravity: 9.81,
        seafloor_depth: 100.0,
    };

    #[test]
    fn a_slack_segment_pulls_nothing_and_a_taut_one_never_pushes() {
        let line = wire();
        assert_eq!(line.tension(0.99, -5.0), 0.0);
        assert!((line.tension(1.01, 0.0) - 1000.0).abs() < 1e-9);
        let damped = Line {
            props: LineProperties {
                internal_damping: 1e4,
                ..line.props
            },
            ..line
        };
        // Shortening fast while stretched: the damping would push; the tension stops at 0.
        assert_eq!(damped.tension(1.001, -1.0), 0.0);
    }

    #[test]
    fn the_forces_balance_over_a_line_at_rest_in_still_water() {
        // A straight, stretched line hanging between two fixed points: the ends' forces and
        // the inner nodes' are the line's weight less buoyancy and nothing else.
        let line = wire();
        let (top, bottom) = (Vector3::new(0.0, 0.0, 10.0), Vector3::new(8.0, 0.0, 16.5));
        let c = Cable::straight(10, top, bottom);
        let mut forces = NodeForces::new();
        let ends = [End::fixed(top), End::fixed(bottom)];
        line.forces_into(&c, &ends, &NodeFlow::still(), &WATER, true, &mut forces);
        let total: Vector3<f64> = forces.force.iter().take(11).sum();
        let w = line.props.submerged_weight_per_m(&WATER) * line.length();
        assert!((total - Vector3::new(0.0, 0.0, w)).norm() < 1e-9, "{total}");
    }
}
