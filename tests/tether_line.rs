//! The tether's line as RK4 integrates it: without drag its energy is kept to the integrator's
//! accuracy (fourth order: halving a step that resolves the line's fastest mode divides the
//! drift by about 16; at the sub-step a run takes, half the largest stable one, RK4 damps that
//! mode, as the internal damping would, and the test prints how much); a line thrown about
//! until its segments go slack never has a negative tension (under MoorDyn's rule the same run
//! has some, so the check can fail); and the step `check` prints is the one that holds (just
//! under it the line stays at rest but for its swing, just over it its fastest mode grows until
//! slack segments stop it).

use marine_sitl::physics::tether::line::{NodeForces, Stepper};
use marine_sitl::physics::tether::modes::Modes;
use marine_sitl::physics::tether::statics::{first_guess, settle};
use marine_sitl::physics::tether::{Cable, End, Line, LineProperties, NodeFlow, SlackRule, Water};
use nalgebra::Vector3;

const WATER: Water = Water {
    density: 1025.0,
    gravity: 9.81,
    seafloor_depth: 200.0,
};

/// The MoorDyn tests' line (0.5 kg/m, EA = 10 kN), 24 m of it in 20 segments.
fn line(drag: bool, damping: f64, slack: SlackRule) -> Line {
    Line {
        props: LineProperties {
            diameter: 0.01,
            mass_per_m: 0.5,
            ea: 1e4,
            internal_damping: damping,
            cd_normal: if drag { 1.2 } else { 0.0 },
            cd_tangential: if drag { 0.008 } else { 0.0 },
            // The same both ways: with a direction-dependent added mass M·ẍ = F is not
            // Lagrangian and keeps no energy (see `Line::energy`).
            ca_normal: 1.0,
            ca_tangential: 1.0,
            seabed_stiffness: 3e6,
            seabed_damping: 1e4,
            slack,
        },
        segments: 20,
        segment_length: 1.2,
    }
}

const TOP: Vector3<f64> = Vector3::new(20.0, 0.0, 5.0);
const ANCHOR: Vector3<f64> = Vector3::new(0.0, 0.0, 15.0);

/// At rest between the anchor and the top, then pushed sideways by a half sine of `push` m.
fn displaced(line: &Line, push: f64) -> Cable {
    let w = line.props.submerged_weight_per_m(&WATER);
    let mut c = first_guess(line, ANCHOR, TOP, Vector3::new(0.0, 0.0, w), &WATER);
    assert!(settle(line, &mut c, &NodeFlow::still(), &WATER, 1e-6, 1_000_000).converged);
    for i in 1..line.segments {
        let s = i as f64 / line.segments as f64;
        c.r[i].y += push * (std::f64::consts::PI * s).sin();
    }
    c
}

/// The largest energy drift over `seconds` at a sub-step of `h`, and the largest kinetic
/// energy the line had (its scale).
fn drift(h: f64, seconds: f64) -> (f64, f64) {
    let line = line(false, 0.0, SlackRule::NeverPush);
    let mut c = displaced(&line, 1.0);
    let ends = [End::fixed(ANCHOR), End::fixed(TOP)];
    let e0 = line.energy(&c, &WATER);
    let mut stepper = Stepper::new();
    let (mut worst, mut kinetic): (f64, f64) = (0.0, 0.0);
    for _ in 0..(seconds / h).round() as usize {
        stepper.advance(&line, &mut c, &ends, &NodeFlow::still(), &WATER, h, 1);
        worst = worst.max((line.energy(&c, &WATER) - e0).abs());
        let k: f64 = (1..20)
            .map(|i| 0.5 * (0.6 + 1025.0 * 7.854e-5 * 1.2) * c.v[i].norm_squared())
            .sum();
        kinetic = kinetic.max(k);
    }
    (worst, kinetic)
}

#[test]
fn without_drag_the_line_keeps_its_energy_to_fourth_order() {
    let line = line(false, 0.0, SlackRule::NeverPush);
    let modes = Modes::of(&line, &WATER, 50.0, false);
    // A tenth and a twentieth of the largest stable step: |λ·h| 0.28 and 0.14 on the fastest
    // mode, where RK4's own error is what remains.
    let h = modes.max_step / 10.0;
    let (coarse, kinetic) = drift(h, 10.0);
    let (fine, _) = drift(h / 2.0, 10.0);
    let (run, _) = drift(modes.substep, 10.0);
    let order = (coarse / fine).log2();
    println!(
        "energy drift over 10 s: {coarse:.3e} J at {:.3} ms, {fine:.3e} J at {:.3} ms (order {order:.2}), {run:.3e} J at a run's {:.3} ms; the swing's kinetic energy {kinetic:.3} J",
        h * 1e3,
        h * 5e2,
        modes.substep * 1e3
    );
    assert!(fine < 1e-4 * kinetic, "{fine} J of {kinetic} J");
    assert!(order > 3.5, "order {order}");
}

/// Every segment's tension over a run whose top end is thrown 3 m toward the anchor and back
/// every 3 s: the smallest, and how many times a segment was slack.
fn thrown(slack: SlackRule) -> (f64, usize) {
    let line = line(true, 50.0, slack);
    let mut c = displaced(&line, 0.0);
    let modes = Modes::of(&line, &WATER, 50.0, false);
    let (dt, period) = (0.005, 3.0);
    let mut stepper = Stepper::new();
    let (mut least, mut slack_count) = (f64::INFINITY, 0);
    let w = 2.0 * std::f64::consts::PI / period;
    let mut forces = NodeForces::new();
    for k in 0..(12.0 / dt) as usize {
        let t = k as f64 * dt;
        let top = End::Moving {
            position: TOP + Vector3::new(-3.0 * (1.0 - (w * t).cos()), 0.0, 0.0),
            velocity: Vector3::new(-3.0 * w * (w * t).sin(), 0.0, 0.0),
            acceleration: Vector3::new(-3.0 * w * w * (w * t).cos(), 0.0, 0.0),
        };
        let ends = [End::fixed(ANCHOR), top];
        stepper.advance(
            &line,
            &mut c,
            &ends,
            &NodeFlow::still(),
            &WATER,
            dt,
            modes.substeps(dt),
        );
        line.forces_into(&c, &ends, &NodeFlow::still(), &WATER, true, &mut forces);
        for &t in &forces.tension[..20] {
            least = least.min(t);
            slack_count += usize::from(t <= 0.0);
        }
    }
    (least, slack_count)
}

#[test]
fn a_tether_s_tension_is_never_negative_where_moordyn_s_would_be() {
    let (least, slack) = thrown(SlackRule::NeverPush);
    println!("a tether's rule: least tension {least} N, {slack} slack segment-steps");
    assert!(
        slack > 100,
        "the run must make segments slack to test anything"
    );
    assert!(least >= 0.0, "{least} N");
    let (least, _) = thrown(SlackRule::MoorDyn);
    println!("MoorDyn's rule: least tension {least:.3} N");
    assert!(
        least < 0.0,
        "MoorDyn's damping pushes on a slack segment: {least} N"
    );
}

/// The largest node speed after `seconds` at sub-step `h` of a line released from a push
/// that sets its fastest mode going too: every other node 1 mm along the line.
fn speed_after(h: f64, seconds: f64) -> f64 {
    let line = line(false, 0.0, SlackRule::NeverPush);
    let mut c = displaced(&line, 0.2);
    let along = (TOP - ANCHOR).normalize();
    for i in (1..20).step_by(2) {
        c.r[i] += along * 1e-3;
    }
    let ends = [End::fixed(ANCHOR), End::fixed(TOP)];
    let mut stepper = Stepper::new();
    for _ in 0..(seconds / h).round() as usize {
        stepper.advance(&line, &mut c, &ends, &NodeFlow::still(), &WATER, h, 1);
        if !c.is_finite() {
            return f64::INFINITY;
        }
    }
    (1..20).map(|i| c.v[i].norm()).fold(0.0, f64::max)
}

#[test]
fn the_largest_stable_step_is_the_one_check_prints() {
    let line = line(false, 0.0, SlackRule::NeverPush);
    let modes = Modes::of(&line, &WATER, 50.0, false);
    let (under, over) = (
        speed_after(0.95 * modes.max_step, 30.0),
        speed_after(1.1 * modes.max_step, 30.0),
    );
    println!(
        "largest stable step {:.3} ms: at 0.95× the nodes end at {under:.3} m/s, at 1.1× at {over:.3e} m/s",
        modes.max_step * 1e3
    );
    // Over it the fastest mode grows until its segments go slack, which bounds it: at speeds
    // no line at rest between fixed ends would have.
    assert!(under < 1.0, "{under}");
    assert!(over > 20.0 * under, "{over}");
}
