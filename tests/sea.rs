//! The sea (src/sea/): the wave field against linear wave theory, craft in waves and wind
//! against what that theory and Fossen's wind formulas say, and the same seed giving the same
//! sea.

mod common;
use common::*;
use marine_sitl::sea::waves::{wave_number, Seaway, SeawaySpec, Spectrum};
use marine_sitl::sea::{CurrentLayer, CurrentProfile, CurrentSpec, SeaSpec, WindSpec};
use marine_sitl::Simulation;
use nalgebra::Vector3;
use std::f64::consts::PI;

const G: f64 = 9.81;

fn seaway(spectrum: Spectrum, depth: f64, seed: u64) -> Seaway {
    Seaway::new(
        SeawaySpec {
            spectrum,
            from_deg: 0.0,
            spreading: 0.0,
            components: 100,
            seed,
        },
        depth,
        G,
    )
}

fn regular(height: f64, period: f64) -> SeaSpec {
    SeaSpec {
        waves: Some(SeawaySpec {
            spectrum: Spectrum::Regular { height, period },
            from_deg: 0.0,
            spreading: 0.0,
            components: 1,
            seed: 1,
        }),
        ..Default::default()
    }
}

#[test]
fn an_elevation_record_has_the_spectrums_significant_height_and_peak_period() {
    for (hs, tp, gamma) in [(2.0, 8.0, 3.3), (1.0, 5.0, 1.0)] {
        let sea = seaway(Spectrum::Jonswap { hs, tp, gamma }, 1000.0, 7);
        // Two hours at 4 Hz at one point.
        let dt = 0.25;
        let zeta: Vec<f64> = (0..28_800)
            .map(|i| sea.surface(0.0, 0.0, i as f64 * dt).elevation)
            .collect();
        let n = zeta.len() as f64;
        let m0 = zeta.iter().map(|z| z * z).sum::<f64>() / n;
        let hs_measured = 4.0 * m0.sqrt();
        assert!(
            (hs_measured - hs).abs() / hs < 0.05,
            "Hs {hs_measured} for {hs}"
        );
        // Welch's estimate: the periodograms of 400 s segments (resolution 2π/400 rad/s)
        // averaged, then smoothed over three bins; its peak is ω_p.
        let seg = (400.0 / dt) as usize;
        let dw = 2.0 * PI / 400.0;
        let wp = 2.0 * PI / tp;
        let bins: Vec<f64> = (1..200)
            .map(|j| j as f64 * dw)
            .filter(|w| *w < 3.0 * wp)
            .collect();
        let mut power = vec![0.0; bins.len()];
        for chunk in zeta.chunks_exact(seg) {
            for (p, w) in power.iter_mut().zip(&bins) {
                let (mut re, mut im) = (0.0, 0.0);
                for (i, z) in chunk.iter().enumerate() {
                    let (s, c) = (w * i as f64 * dt).sin_cos();
                    re += z * c;
                    im += z * s;
                }
                *p += re * re + im * im;
            }
        }
        let smooth: Vec<f64> = (0..power.len())
            .map(|i| {
                power[i.saturating_sub(1)..(i + 2).min(power.len())]
                    .iter()
                    .sum()
            })
            .collect();
        let peak = (0..smooth.len())
            .max_by(|&a, &b| smooth[a].total_cmp(&smooth[b]))
            .unwrap();
        let omegas = bins;
        let tp_measured = 2.0 * PI / omegas[peak];
        eprintln!("Hs {hs_measured:.3} m for {hs}, Tp {tp_measured:.2} s for {tp}");
        assert!(
            (tp_measured - tp).abs() / tp < 0.05,
            "Tp {tp_measured} for {tp}"
        );
    }
}

#[test]
fn orbital_speed_decays_with_depth_as_linear_theory_says() {
    let (height, period) = (1.0, 6.0);
    let a = height / 2.0;
    let w = 2.0 * PI / period;
    // Deep water: a·ω·e^{−kd}.
    let deep = seaway(Spectrum::Regular { height, period }, 1000.0, 1);
    let k = w * w / G;
    for d in [0.0, 2.0, 10.0, 20.0] {
        let top = (0..600)
            .map(|i| {
                let m = deep.water(&Vector3::new(0.0, 0.0, d), i as f64 * period / 600.0);
                m.velocity.xy().norm()
            })
            .fold(0.0, f64::max);
        let expected = a * w * (-k * d).exp();
        assert!(
            (top - expected).abs() / expected < 0.01,
            "d {d}: {top} vs {expected}"
        );
    }
    // Finite depth h = 8 m: horizontal a·ω·cosh k(h−d)/sinh kh, vertical with sinh.
    let h = 8.0;
    let shallow = seaway(Spectrum::Regular { height, period }, h, 1);
    let k = wave_number(w, h, G);
    for d in [0.0, 4.0, 7.0] {
        let (mut top_u, mut top_w) = (0.0f64, 0.0f64);
        for i in 0..600 {
            let m = shallow.water(&Vector3::new(0.0, 0.0, d), i as f64 * period / 600.0);
            top_u = top_u.max(m.velocity.xy().norm());
            top_w = top_w.max(m.velocity.z.abs());
        }
        let eu = a * w * (k * (h - d)).cosh() / (k * h).sinh();
        let ew = a * w * (k * (h - d)).sinh() / (k * h).sinh();
        assert!((top_u - eu).abs() / eu < 0.01, "d {d}: u {top_u} vs {eu}");
        if ew > 0.01 {
            assert!((top_w - ew).abs() / ew < 0.01, "d {d}: w {top_w} vs {ew}");
        }
    }
}

/// Heave and pitch extremes over the last `window` seconds of `duration`.
fn heave_pitch(sim: &mut Simulation, duration: f64, window: f64) -> (f64, f64, f64, f64) {
    let steps = (duration * 1000.0) as usize;
    let from = ((duration - window) * 1000.0) as usize;
    let (mut z_lo, mut z_hi, mut p_lo, mut p_hi) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for i in 0..steps {
        sim.step();
        if i >= from {
            let b = &sim.state.body;
            let pitch = b.euler().pitch;
            z_lo = z_lo.min(b.position_ned.z);
            z_hi = z_hi.max(b.position_ned.z);
            p_lo = p_lo.min(pitch);
            p_hi = p_hi.max(pitch);
        }
    }
    (z_lo, z_hi, p_lo, p_hi)
}

#[test]
fn a_small_boat_rides_long_waves_heaving_with_them_and_pitching_with_their_slope() {
    // The Otter (2 m) in a 1 m, 12 s swell from ahead (λ = 225 m): it follows the surface.
    let mut sim = Simulation::new(load("otter.toml"), 1000);
    let (height, period) = (1.0, 12.0);
    sim.set_sea(regular(height, period));
    let (z_lo, z_hi, p_lo, p_hi) = heave_pitch(&mut sim, 60.0, 24.0);
    let heave = (z_hi - z_lo) / 2.0;
    assert!(
        (heave - height / 2.0).abs() / (height / 2.0) < 0.05,
        "heave ±{heave}"
    );
    let k = (2.0 * PI / period).powi(2) / G;
    let slope = (height / 2.0 * k).atan();
    let pitch = (p_hi - p_lo) / 2.0;
    eprintln!(
        "heave ±{heave:.4} m for ±{:.3}; pitch ±{:.3}° for a slope of {:.3}°",
        height / 2.0,
        pitch.to_degrees(),
        slope.to_degrees()
    );
    assert!(
        (pitch - slope).abs() / slope < 0.10,
        "pitch ±{pitch} vs slope {slope}"
    );
}

/// The Heavy at this depth over a 50 m seafloor.
fn heavy_at(depth: f64) -> marine_sitl::Vehicle {
    let text = std::fs::read_to_string(repo().join("params/vehicles/bluerov2_heavy.toml"))
        .unwrap()
        .replace("seafloor_depth_m = 10.0", "seafloor_depth_m = 50.0");
    let mut v = vehicle_from_str(&text);
    v.place(&marine_sitl::start::Start {
        north: 0.0,
        east: 0.0,
        down: depth,
        yaw_deg: None,
    })
    .unwrap();
    v
}

/// How far a vehicle gets from the path it would take in calm water, in `seconds` of this sea.
fn drift_from_calm(depth: f64, sea: SeaSpec, seconds: f64) -> f64 {
    let mut calm = Simulation::new(heavy_at(depth), 1000);
    let mut wavy = Simulation::new(heavy_at(depth), 1000);
    wavy.set_sea(sea);
    let mut worst = 0.0f64;
    for _ in 0..(seconds * 1000.0) as usize {
        calm.step();
        wavy.step();
        worst = worst.max((wavy.state.body.position_ned - calm.state.body.position_ned).norm());
    }
    worst
}

#[test]
fn a_deep_rov_does_not_feel_waves_that_move_a_shallow_one() {
    // 1 m waves of 4 s (λ = 25 m): e^{−kd} is 0.6 % at 20 m, 78 % at 1 m.
    let sea = regular(1.0, 4.0);
    let deep = drift_from_calm(20.0, sea.clone(), 20.0);
    let shallow = drift_from_calm(1.0, sea, 20.0);
    eprintln!("off the calm path: {deep:.4} m at 20 m, {shallow:.3} m at 1 m");
    assert!(deep < 0.01, "at 20 m it moved {deep} m off its calm path");
    assert!(shallow > 0.2, "at 1 m it moved only {shallow} m");
}

#[test]
fn the_wind_force_is_fossens_formula() {
    use marine_sitl::physics::wind_load::WindLoad;
    use marine_sitl::physics::{BodyState, Environment};
    let load = WindLoad {
        frontal_area: 0.4,
        lateral_area: 1.0,
        length: 2.0,
        c_x: 0.6,
        c_y: 0.8,
        c_n: 0.1,
        center: Vector3::new(0.0, 0.0, -0.3),
    };
    let s = BodyState {
        velocity_body: Vector3::new(1.0, 0.0, 0.0),
        ..Default::default()
    };
    let r = nalgebra::Matrix3::identity();
    // 8 m/s from the north-east (toward the south-west), the craft heading north at 1 m/s.
    let from = 45.0f64.to_radians();
    let wind = -8.0 * Vector3::new(from.cos(), from.sin(), 0.0);
    let env = Environment {
        wind_ned: wind,
        ..Default::default()
    };
    let tau = load.force(&s, &r, &env);
    let (u_rw, v_rw) = (1.0 - wind.x, 0.0 - wind.y);
    let gamma = -v_rw.atan2(u_rw);
    let q = 0.5 * 1.225 * (u_rw * u_rw + v_rw * v_rw);
    let x = q * 0.4 * (-0.6 * gamma.cos());
    let y = q * 1.0 * (0.8 * gamma.sin());
    let n = q * 1.0 * 2.0 * (0.1 * (2.0 * gamma).sin());
    assert!((tau[0] - x).abs() < 1e-9 && (tau[1] - y).abs() < 1e-9 && (tau[5] - n).abs() < 1e-9);
    // From the starboard bow: pushed back and to port, and heeled to port by a force 0.3 m
    // above CO (K = −z·Y, the lever's moment).
    assert!(tau[0] < 0.0 && tau[1] < 0.0, "{tau:?}");
    assert!((tau[3] - 0.3 * y).abs() < 1e-9, "{tau:?}");
}

#[test]
fn the_same_seed_gives_the_same_sea_bit_for_bit_and_another_a_different_one() {
    let spec = |seed: u64| SeaSpec {
        waves: Some(SeawaySpec {
            spectrum: Spectrum::Jonswap {
                hs: 1.0,
                tp: 6.0,
                gamma: 3.3,
            },
            from_deg: 30.0,
            spreading: 4.0,
            components: 100,
            seed,
        }),
        wind: Some(WindSpec {
            speed_m_s: 8.0,
            from_deg: 90.0,
            gusts: Some(marine_sitl::sea::Variation {
                speed_sigma_m_s: 1.5,
                direction_sigma_deg: 10.0,
                time_constant_s: 10.0,
            }),
        }),
        current: Some(CurrentSpec {
            speed_m_s: 0.5,
            toward_deg: 0.0,
            profile: CurrentProfile::Uniform,
            variation: Some(marine_sitl::sea::Variation {
                speed_sigma_m_s: 0.1,
                direction_sigma_deg: 10.0,
                time_constant_s: 60.0,
            }),
        }),
        seed,
    };
    let run = |seed: u64| {
        let mut sim = Simulation::new(load("otter.toml"), 1000);
        sim.set_sea(spec(seed));
        sim.advance(20_000_000);
        sim.state.body
    };
    let (a, b, c) = (run(3), run(3), run(4));
    assert_eq!(a.position_ned, b.position_ned);
    assert_eq!(a.attitude, b.attitude);
    assert_eq!(a.velocity_body, b.velocity_body);
    assert_ne!(a.position_ned, c.position_ned);
}

#[test]
fn a_current_profile_gives_each_depth_its_own_current() {
    let layers = SeaSpec {
        current: Some(CurrentSpec {
            speed_m_s: 0.0,
            toward_deg: 0.0,
            profile: CurrentProfile::Layers(vec![
                CurrentLayer {
                    depth_m: 0.0,
                    speed_m_s: 0.5,
                    toward_deg: 90.0,
                },
                CurrentLayer {
                    depth_m: 10.0,
                    speed_m_s: 0.1,
                    toward_deg: 0.0,
                },
            ]),
            variation: None,
        }),
        ..Default::default()
    };
    let mut sim = Simulation::new(load_at("remus100.toml", Some(5.0)), 1000);
    sim.set_sea(layers);
    sim.step();
    // Half way: the mean of (0, 0.5) east and (0.1, 0) north.
    let c = sim.local_sea.current;
    assert!((c - Vector3::new(0.05, 0.25, 0.0)).norm() < 1e-9, "{c:?}");
    let power = SeaSpec {
        current: Some(CurrentSpec {
            speed_m_s: 1.0,
            toward_deg: 0.0,
            profile: CurrentProfile::PowerLaw {
                exponent: 1.0 / 7.0,
            },
            variation: None,
        }),
        ..Default::default()
    };
    let mut sim = Simulation::new(load_at("remus100.toml", Some(5.0)), 1000);
    let h = sim.vehicle.environment.seafloor_depth;
    sim.set_sea(power);
    sim.step();
    let expected = ((h - 5.0) / h).powf(1.0 / 7.0);
    assert!((sim.local_sea.current.x - expected).abs() < 1e-9);
}

#[test]
fn one_pass_sea_samples_are_the_point_by_point_surface_and_water() {
    // A short-crested sea in deep and in finite water, a hull heading 30°, at two times.
    for depth in [1000.0, 6.0] {
        let sea = Seaway::new(
            SeawaySpec {
                spectrum: Spectrum::Jonswap {
                    hs: 1.2,
                    tp: 5.0,
                    gamma: 3.3,
                },
                from_deg: 45.0,
                spreading: 8.0,
                components: 100,
                seed: 11,
            },
            depth,
            G,
        );
        let (n, e, psi, half_l, half_b) = (12.0, -7.0, 30f64.to_radians(), 1.0, 0.54);
        let (s, c) = psi.sin_cos();
        for t in [3.1, 47.25] {
            let (z, water) = sea.waterplane(n, e, (c, s), half_l, half_b, t);
            let at = |fwd: f64, stbd: f64| {
                sea.surface(n + fwd * c - stbd * s, e + fwd * s + stbd * c, t)
                    .elevation
            };
            let close = |a: f64, b: f64| (a - b).abs() < 1e-12 * (1.0 + b.abs());
            assert!(close(z.centre, at(0.0, 0.0)), "{depth} m, {t} s");
            assert!(close(z.bow, at(half_l, 0.0)) && close(z.stern, at(-half_l, 0.0)));
            assert!(close(z.starboard, at(0.0, half_b)) && close(z.port, at(0.0, -half_b)));
            let centre = sea.water(&Vector3::new(n, e, 0.0), t);
            // And a submerged body's one pass: the surface above it, the water at its depth.
            let deep = Vector3::new(n, e, 3.5);
            let (above, at_depth) = sea.surface_and_water(&deep, t);
            let (s0, w0) = (sea.surface(n, e, t), sea.water(&deep, t));
            assert!(
                close(above.elevation, s0.elevation) && close(above.slope_north, s0.slope_north)
            );
            assert!(close(above.slope_east, s0.slope_east));
            for k in 0..3 {
                assert!(close(at_depth.velocity[k], w0.velocity[k]));
                assert!(close(at_depth.acceleration[k], w0.acceleration[k]));
            }
            for k in 0..3 {
                assert!(
                    close(water.velocity[k], centre.velocity[k]),
                    "{water:?} {centre:?}"
                );
                assert!(close(water.acceleration[k], centre.acceleration[k]));
            }
        }
    }
}
