//! The line at rest between two fixed ends: where a run starts (the vehicle held at its start
//! while the tether settles) and what the catenary tests compare with the closed forms.
//!
//! Dynamic relaxation with kinetic damping (Barnes, "Form finding and analysis of tension
//! structures by dynamic relaxation", Int. J. Space Structures 14(2), 1999): the line's own
//! static forces (weight, buoyancy, tension, the current's drag on nodes at rest, the seabed)
//! move nodes of fictitious mass, each the stiffness around it so that a unit step is stable;
//! whenever the kinetic energy passes a peak every velocity is zeroed. Robust where Newton's
//! method is not: a slack segment has no stiffness, and a neutrally buoyant line in still water
//! rests wherever it is put (it converges at once).

use super::catenary::ElasticCatenary;
use super::line::{Cable, End, Line, NodeFlow, NodeForces, Water};
use nalgebra::Vector3;

/// How the relaxation ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settled {
    pub iterations: usize,
    /// The largest net force left on an inner node (N).
    pub residual: f64,
    pub converged: bool,
}

/// A first guess of the shape between `top` and `bottom` under a load of `load` per metre
/// (N/m, NED: weight less buoyancy, and the current's drag): the elastic catenary in the plane
/// of the chord and the load, or the straight chord if the line cannot sag; above the seafloor.
pub fn first_guess(
    line: &Line,
    top: Vector3<f64>,
    bottom: Vector3<f64>,
    load: Vector3<f64>,
    water: &Water,
) -> Cable {
    let n = line.segments;
    let length = line.length();
    let mut c = Cable::straight(n, top, bottom);
    let chord = bottom - top;
    if chord.norm() < length {
        // The catenary's "up" is against the load; a line that weighs nothing and meets no
        // current sags as if it weighed a little (any slack shape is at rest).
        let down = if load.norm() > 1e-9 {
            load.normalize()
        } else {
            Vector3::z()
        };
        let up = -down;
        let rise = chord.dot(&up);
        let mut across = chord - up * rise;
        if across.norm() < 1e-3 * length {
            // Straight along the load: lean the plane a little to give the catenary a span.
            let side = if up.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            across = (side - up * side.dot(&up)).normalize() * (1e-3 * length);
        }
        let span = across.norm();
        let w = load.norm().max(1e-3);
        if let Some(cat) = ElasticCatenary::solve(span, rise, length, line.props.ea, w) {
            let (ex, ez) = (across / span, up);
            for i in 1..n {
                let (x, z) = cat.at(i as f64 * line.segment_length);
                c.r[i] = top + ex * x + ez * z;
            }
        }
    }
    for r in c.r.iter_mut().take(n + 1).skip(1) {
        r.z = r.z.min(water.seafloor_depth);
    }
    c.r[0] = top;
    c.r[n] = bottom;
    c
}

/// Relaxes `c` to rest with its ends fixed where they are, in the water `flow`, until no inner
/// node has a net force above `tolerance` (N) or `max_iterations` have passed.
pub fn settle(
    line: &Line,
    c: &mut Cable,
    flow: &NodeFlow,
    water: &Water,
    tolerance: f64,
    max_iterations: usize,
) -> Settled {
    let n = line.segments;
    let ends = [End::fixed(c.r[0]), End::fixed(c.r[n])];
    let p = &line.props;
    let l = line.segment_length;
    let mut forces = NodeForces::new();
    for v in c.v.iter_mut() {
        *v = Vector3::zeros();
    }
    c.t = 0.0;
    let mut kinetic_before = 0.0;
    let mut residual = f64::INFINITY;
    for iteration in 0..max_iterations {
        line.forces_into(c, &ends, flow, water, false, &mut forces);
        residual = (1..n).map(|i| forces.force[i].norm()).fold(0.0, f64::max);
        if residual <= tolerance {
            return Settled {
                iterations: iteration,
                residual,
                converged: true,
            };
        }
        // Each segment's stiffness along it and across it (EA/l, T/l), and the seabed's under
        // a node on it: a node's fictitious mass is what they add up to around it, twice over,
        // so that a unit step is stable (Gershgorin).
        let stiffness = |i: usize| {
            let stretched = (c.r[i + 1] - c.r[i]).norm().max(1e-9);
            p.ea / l + forces.tension[i] / stretched
        };
        let mut k_before = stiffness(0);
        let mut kinetic = 0.0;
        for i in 1..n {
            let k = stiffness(i);
            let seabed = if c.r[i].z > water.seafloor_depth - p.diameter {
                p.seabed_stiffness * p.diameter * l
            } else {
                0.0
            };
            let mass = k_before + k + seabed;
            k_before = k;
            c.v[i] += forces.force[i] / mass;
            kinetic += mass * c.v[i].norm_squared();
        }
        if kinetic < kinetic_before {
            // Past the peak: stop every node where it is and start again from rest.
            for v in c.v.iter_mut().take(n) {
                *v = Vector3::zeros();
            }
            kinetic_before = 0.0;
            continue;
        }
        kinetic_before = kinetic;
        for i in 1..n {
            let v = c.v[i];
            c.r[i] += v;
        }
    }
    for v in c.v.iter_mut() {
        *v = Vector3::zeros();
    }
    Settled {
        iterations: max_iterations,
        residual,
        converged: false,
    }
}
