//! The tether's lumped-mass line at rest against the closed forms (src/physics/tether/
//! catenary.rs): a cable hanging between two points against Irvine's elastic catenary, and a
//! neutrally buoyant one across a uniform current against the drag catenary — the shape (each
//! node against the point of the closed form at its arc length, as a fraction of the sag) and
//! the tension at each end, within 1 %. `--nocapture` prints the errors (docs/tether.md quotes
//! them).

use marine_sitl::physics::tether::catenary::{DragCatenary, ElasticCatenary};
use marine_sitl::physics::tether::line::NodeForces;
use marine_sitl::physics::tether::statics::{first_guess, settle};
use marine_sitl::physics::tether::{End, Line, LineProperties, NodeFlow, SlackRule, Water};
use nalgebra::Vector3;

const WATER: Water = Water {
    density: 1025.0,
    gravity: 9.81,
    seafloor_depth: 200.0,
};

fn props(diameter: f64, mass_per_m: f64, ea: f64, cd_tangential: f64) -> LineProperties {
    LineProperties {
        diameter,
        mass_per_m,
        ea,
        internal_damping: 0.0,
        cd_normal: 1.2,
        cd_tangential,
        ca_normal: 1.0,
        ca_tangential: 0.0,
        seabed_stiffness: 3e6,
        seabed_damping: 0.0,
        slack: SlackRule::NeverPush,
    }
}

/// The line settled between `top` and `bottom` in `flow`: its nodes and the force at each end.
fn at_rest(
    line: &Line,
    top: Vector3<f64>,
    bottom: Vector3<f64>,
    flow: &NodeFlow,
    load: Vector3<f64>,
) -> (Vec<Vector3<f64>>, [f64; 2]) {
    let mut cable = first_guess(line, top, bottom, load, &WATER);
    // At rest to a billionth of the line's weight in the water, or of its drag.
    let tolerance = 1e-9 * load.norm() * line.length();
    let settled = settle(line, &mut cable, flow, &WATER, tolerance, 2_000_000);
    println!(
        "  relaxed in {} iterations to {:.1e} N",
        settled.iterations, settled.residual
    );
    assert!(settled.converged, "{settled:?}");
    let mut forces = NodeForces::new();
    let ends = [End::fixed(top), End::fixed(bottom)];
    line.forces_into(&cable, &ends, flow, &WATER, false, &mut forces);
    let n = line.segments;
    (
        cable.r[..=n].to_vec(),
        [forces.force[0].norm(), forces.force[n].norm()],
    )
}

/// The closed form a case is held against: the point at unstretched arc `s` from the top end,
/// the tension at the top and at the bottom end, and the sag the shape's error is a fraction of.
struct Exact<'a> {
    what: &'a str,
    at: &'a dyn Fn(f64) -> Vector3<f64>,
    tension: [f64; 2],
    sag: f64,
}

/// Settles the line of `props` and `length` in 20 and in 50 segments and holds its nodes and
/// end tensions against `exact`, within 1 %.
#[allow(clippy::too_many_arguments)]
fn against(
    props: LineProperties,
    length: f64,
    top: Vector3<f64>,
    bottom: Vector3<f64>,
    flow: &NodeFlow,
    load: Vector3<f64>,
    exact: &Exact,
) {
    for segments in [20, 50] {
        let line = Line {
            props,
            segments,
            segment_length: length / segments as f64,
        };
        println!("{}, {segments} segments:", exact.what);
        let (nodes, tension) = at_rest(&line, top, bottom, flow, load);
        let worst = nodes
            .iter()
            .enumerate()
            .map(|(i, r)| (r - (exact.at)(i as f64 * line.segment_length)).norm())
            .fold(0.0, f64::max);
        let error = [0, 1].map(|k| (tension[k] - exact.tension[k]) / exact.tension[k]);
        println!(
            "  shape: {worst:.3e} m at worst = {:.3} % of the {:.2} m sag; top tension {:.3} N vs {:.3} N ({:+.3} %), bottom {:.3} N vs {:.3} N ({:+.3} %)",
            100.0 * worst / exact.sag,
            exact.sag,
            tension[0],
            exact.tension[0],
            100.0 * error[0],
            tension[1],
            exact.tension[1],
            100.0 * error[1]
        );
        assert!(
            worst / exact.sag < 0.01,
            "{segments} segments: shape off by {worst} m"
        );
        assert!(
            error.iter().all(|e| e.abs() < 0.01),
            "{segments} segments: {error:?}"
        );
    }
}

#[test]
fn a_cable_hanging_between_two_points_is_the_elastic_catenary() {
    // A 40 m, 10 mm line of 0.5 kg/m (4.1 N/m in the water) from 10 m down to a point 30 m
    // away and 10 m deeper, stiff enough (EA = 100 kN) to stretch by a few tenths of a percent.
    let p = props(0.01, 0.5, 1e5, 0.008);
    let (top, bottom) = (Vector3::new(0.0, 0.0, 10.0), Vector3::new(30.0, 0.0, 20.0));
    let w = p.submerged_weight_per_m(&WATER);
    let length = 40.0;
    // End A of the closed form is the lower end (the bottom), B the top: 30 m across, 10 m up.
    let cat = ElasticCatenary::solve(30.0, 10.0, length, p.ea, w).unwrap();
    let sag = (0..=1000)
        .map(|i| {
            let (x, z) = cat.at(length * i as f64 / 1000.0);
            // Below the chord from A (0, 0) to B (30, 10).
            (x * 10.0 / 30.0 - z) * 30.0 / (30.0f64.powi(2) + 10.0f64.powi(2)).sqrt()
        })
        .fold(0.0, f64::max);
    let at = |s: f64| {
        let (x, z) = cat.at(length - s);
        bottom + Vector3::new(-x, 0.0, -z)
    };
    let exact = Exact {
        what: "hanging",
        at: &at,
        tension: [cat.tension(length), cat.tension(0.0)],
        sag,
    };
    let load = Vector3::new(0.0, 0.0, w);
    against(p, length, top, bottom, &NodeFlow::still(), load, &exact);
}

#[test]
fn a_neutral_cable_across_a_uniform_current_is_the_drag_catenary() {
    // The Fathom tether's 7.6 mm, made exactly neutral, 30 m of it between two points 25 m
    // apart at 10 m depth, a 0.5 m/s current at right angles to them; normal drag only
    // (C_dt = 0), so the closed form holds.
    let d = 0.0076;
    let area = std::f64::consts::PI * d * d / 4.0;
    let p = props(d, WATER.density * area, 5e4, 0.0);
    let (top, bottom) = (Vector3::new(0.0, 0.0, 10.0), Vector3::new(25.0, 0.0, 10.0));
    let current = Vector3::new(0.0, 0.5, 0.0);
    let load = 0.5 * WATER.density * d * p.cd_normal * current.norm_squared();
    let length = 30.0;
    let cat = DragCatenary::solve(25.0, length, p.ea, load).unwrap();
    let at = |s: f64| {
        let (x, y) = cat.at(s);
        top + Vector3::new(x + 12.5, y, 0.0)
    };
    let exact = Exact {
        what: "across a current",
        at: &at,
        tension: [cat.tension; 2],
        sag: cat.sag(),
    };
    let flow = NodeFlow::uniform(current);
    against(
        p,
        length,
        top,
        bottom,
        &flow,
        Vector3::new(0.0, load, 0.0),
        &exact,
    );
}
