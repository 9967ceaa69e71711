//! The tether's lumped-mass line in motion against MoorDyn (Hall & Goupee 2015): the same
//! line, the same start, the same ends, from tests/reference/moordyn_tether_*.csv (made by
//! tests/reference/tether_moordyn.py; README there). Every node's place and the tension at
//! each end over the whole run, within 5 %: a node's distance from MoorDyn's as a fraction of
//! the farthest any node moves in the run, an end's tension off by a fraction of its largest.
//! Two runs keep the line taut, where MoorDyn's rules and a tether's agree; the third lets it
//! go slack, and is replayed under MoorDyn's rule (its damping pushes on a slack segment:
//! `SlackRule`), and under ours to say how far apart the two rules take it.
//! `--nocapture` prints the errors (docs/tether.md quotes them); with `TETHER_TRACE=1` also
//! both tensions every 0.5 s beside MoorDyn's.

mod common;
use common::reference;
use marine_sitl::physics::tether::line::Stepper;
use marine_sitl::physics::tether::modes::Modes;
use marine_sitl::physics::tether::{Cable, End, Line, LineProperties, NodeFlow, SlackRule, Water};
use nalgebra::Vector3;

struct Reference {
    line: Line,
    water: Water,
    coupling_dt: f64,
    row_dt: f64,
    period: f64,
    swing: Vector3<f64>,
    top: Vector3<f64>,
    current: Vector3<f64>,
    initial_velocity: Vec<Vector3<f64>>,
}

fn reference_case(name: &str, slack: SlackRule) -> Reference {
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(reference("moordyn_tether.json")).unwrap())
            .unwrap();
    let l = &meta["line"];
    let num = |v: &serde_json::Value| v.as_f64().unwrap();
    let vec3 = |v: &serde_json::Value| Vector3::new(num(&v[0]), num(&v[1]), num(&v[2]));
    let segments = l["segments"].as_u64().unwrap() as usize;
    let case = &meta["cases"][name];
    let moving = case["current"].is_null();
    Reference {
        line: Line {
            props: LineProperties {
                diameter: num(&l["diameter_m"]),
                mass_per_m: num(&l["mass_per_m_kg"]),
                ea: num(&l["ea_n"]),
                internal_damping: num(&l["internal_damping_n_s"]),
                cd_normal: num(&l["cd_normal"]),
                cd_tangential: num(&l["cd_tangential"]),
                ca_normal: num(&l["ca_normal"]),
                ca_tangential: num(&l["ca_tangential"]),
                seabed_stiffness: num(&l["seabed_stiffness_pa_m"]),
                seabed_damping: num(&l["seabed_damping_pa_s_m"]),
                slack,
            },
            segments,
            segment_length: num(&case["length_m"]) / segments as f64,
        },
        water: Water {
            density: num(&meta["water"]["density_kg_m3"]),
            gravity: num(&meta["water"]["gravity_m_s2"]),
            seafloor_depth: num(&meta["water"]["depth_m"]),
        },
        coupling_dt: num(&meta["coupling_dt_s"]),
        row_dt: num(&meta["row_dt_s"]),
        period: if moving { num(&case["period_s"]) } else { 1.0 },
        swing: if moving {
            vec3(&case["swing_ned_m"])
        } else {
            Vector3::zeros()
        },
        top: vec3(&meta["top_ned_m"]),
        current: vec3(&meta["current_ned_m_s"]),
        initial_velocity: case["initial_velocity_ned_m_s"]
            .as_array()
            .unwrap()
            .iter()
            .map(vec3)
            .collect(),
    }
}

/// The rows of a reference CSV: t, top (3), tension at the anchor and at the top, the nodes.
fn rows(name: &str) -> Vec<Vec<f64>> {
    std::fs::read_to_string(reference(&format!("moordyn_tether_{name}.csv")))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with('t'))
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect()
}

/// The top end's motion as the script gives it (NED), and its velocity.
fn top_motion(r: &Reference, t: f64) -> (Vector3<f64>, Vector3<f64>) {
    let w = 2.0 * std::f64::consts::PI / r.period;
    let (c, s) = ((w * t).cos(), (w * t).sin());
    let a = r.swing;
    (
        r.top + Vector3::new(a.x * (1.0 - c), a.y * s * (1.0 - c) / 2.0, a.z * (1.0 - c)),
        Vector3::new(
            a.x * w * s,
            a.y * w * (c * (1.0 - c) + s * s) / 2.0,
            a.z * w * s,
        ),
    )
}

/// The top end over a coupling step from `t`: as MoorDyn moves a coupled point, from its place
/// at its velocity, both given at the step's start; or fixed.
fn top_end(r: &Reference, t: f64, moving: bool) -> End {
    if !moving {
        return End::fixed(r.top);
    }
    let (p, v) = top_motion(r, t);
    End::Moving {
        position: p,
        velocity: v,
        acceleration: Vector3::zeros(),
    }
}

struct Errors {
    position: f64,
    motion: f64,
    tension: [f64; 2],
    largest: [f64; 2],
}

fn replay(name: &str, moving_top: bool, slack: SlackRule) -> Errors {
    let r = reference_case(name, slack);
    let table = rows(name);
    let line = r.line;
    let n = line.segments;
    let node = |row: &[f64], i: usize| Vector3::new(row[7 + 3 * i], row[8 + 3 * i], row[9 + 3 * i]);
    let mut cable = Cable::straight(n, Vector3::zeros(), Vector3::zeros());
    for i in 0..=n {
        cable.r[i] = node(&table[0], i);
        cable.v[i] = r.initial_velocity[i];
    }
    let flow = if moving_top {
        NodeFlow::still()
    } else {
        NodeFlow::uniform(r.current)
    };
    let modes = Modes::of(&line, &r.water, 10.0, true);
    let substeps = modes.substeps(r.coupling_dt);
    println!(
        "{name} ({slack:?}): line sub-step {:.3} ms (stable to {:.3} ms), {substeps} a {} ms coupling step",
        modes.substep * 1e3,
        modes.max_step * 1e3,
        r.coupling_dt * 1e3
    );
    let anchor = End::fixed(cable.r[0]);
    let mut stepper = Stepper::new();
    let every = (r.row_dt / r.coupling_dt).round() as usize;
    let mut e = Errors {
        position: 0.0,
        motion: 0.0,
        tension: [0.0; 2],
        largest: [0.0; 2],
    };
    for (k, row) in table.iter().enumerate() {
        let t = row[0];
        let top_now = top_end(&r, t, moving_top);
        for i in 0..=n {
            let theirs = node(row, i);
            e.position = e.position.max((cable.r[i] - theirs).norm());
            e.motion = e.motion.max((theirs - node(&table[0], i)).norm());
        }
        // MoorDyn's tensions come from its last evaluation: none at t = 0.
        if k > 0 {
            let forces = stepper.forces(&line, &cable, &[anchor, top_now], &flow, &r.water);
            let ours = [forces.tension[0], forces.tension[n - 1]];
            if std::env::var_os("TETHER_TRACE").is_some() && k % 10 == 0 {
                println!(
                    "t {t:.2} anchor {:.3} vs {:.3}  top {:.3} vs {:.3}  node10 {:.3} m off",
                    ours[0],
                    row[4],
                    ours[1],
                    row[5],
                    (cable.r[n / 2] - node(row, n / 2)).norm()
                );
            }
            for j in 0..2 {
                e.tension[j] = e.tension[j].max((ours[j] - row[4 + j]).abs());
                e.largest[j] = e.largest[j].max(row[4 + j]);
            }
        }
        if k + 1 == table.len() {
            break;
        }
        // To the next row, in coupling steps over which the top end moves as MoorDyn moves
        // a coupled point: from its place, at its velocity, both given at the step's start.
        for j in 0..every {
            let top = top_end(&r, t + j as f64 * r.coupling_dt, moving_top);
            stepper.advance(
                &line,
                &mut cable,
                &[anchor, top],
                &flow,
                &r.water,
                r.coupling_dt,
                substeps,
            );
        }
        assert!(cable.is_finite(), "{name}: not finite at {t} s");
    }
    println!(
        "  nodes: {:.2e} m at worst, {:.3} % of the {:.2} m the farthest node moves; tension at the anchor {:.2e} N off at worst ({:.3} % of its largest, {:.2} N), at the top {:.2e} N ({:.3} % of {:.2} N)",
        e.position,
        100.0 * e.position / e.motion,
        e.motion,
        e.tension[0],
        100.0 * e.tension[0] / e.largest[0],
        e.largest[0],
        e.tension[1],
        100.0 * e.tension[1] / e.largest[1],
        e.largest[1]
    );
    e
}

fn within_five_percent(e: &Errors) {
    assert!(
        e.position / e.motion < 0.05,
        "nodes off by {} m",
        e.position
    );
    for j in 0..2 {
        assert!(
            e.tension[j] / e.largest[j] < 0.05,
            "tension {j} off by {} N",
            e.tension[j]
        );
    }
}

#[test]
fn a_line_whose_top_end_moves_through_a_sinusoid_follows_moordyn() {
    within_five_percent(&replay("top_sinusoid", true, SlackRule::NeverPush));
}

#[test]
fn a_line_settling_in_a_current_follows_moordyn() {
    within_five_percent(&replay("settling_current", false, SlackRule::NeverPush));
}

#[test]
fn a_line_that_goes_slack_follows_moordyn_under_moordyn_s_rule() {
    within_five_percent(&replay("slack_sinusoid", true, SlackRule::MoorDyn));
    // Under a tether's rule its slack segments do not push: how far that takes it from
    // MoorDyn is a difference of models, said in docs/tether.md, not an error of either.
    let ours = replay("slack_sinusoid", true, SlackRule::NeverPush);
    assert!(ours.position.is_finite());
}
