//! Numerical blow-ups: a vehicle file with a tiny roll inertia (tests/vehicles/tiny_inertia.toml)
//! and a step above its stiffest mode's RK4 limit stop with a clear error, never NaN; `check`
//! predicts that limit (a step just under it stays finite for seconds, a step above it blows
//! up); the links keep answering with the last finite state.

mod common;
use common::*;
use marine_sitl::link::ardupilot::{encode_servo_packet, ArduPilotLink};
use marine_sitl::link::hil::HilSession;
use marine_sitl::link::mavlink_codec::MavDecoder;
use marine_sitl::sensors::SensorSuite;
use marine_sitl::stability::Stability;
use marine_sitl::Simulation;
use mavlink::dialects::ardupilotmega::MavMessage;
use std::process::Command;

const TINY: &str = "tests/vehicles/tiny_inertia.toml";

fn marine_sitl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(args)
        .current_dir(repo())
        .output()
        .unwrap()
}

fn tiny() -> marine_sitl::Vehicle {
    marine_sitl::config::load_vehicle(&repo().join(TINY)).unwrap()
}

/// The largest stable step `check` prints, in seconds.
fn printed_limit(vehicle: &str) -> f64 {
    let o = marine_sitl(&["check", vehicle]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with("largest RK4 step"))
        .unwrap_or_else(|| panic!("no stability line in\n{text}"));
    let mut words = line.split_whitespace().skip(3);
    let value: f64 = words.next().unwrap().parse().unwrap();
    let unit = words.next().unwrap();
    value
        * match unit {
            "s" => 1.0,
            "ms" => 1e-3,
            "µs" => 1e-6,
            u => panic!("unit {u} in {line}"),
        }
}

fn simulate(dt: f64, out: Option<&std::path::Path>) -> std::process::Output {
    let dt = format!("{dt:.6}");
    let mut args = vec![
        "simulate",
        TINY,
        "--duration",
        "5",
        "--dt",
        &dt,
        "--torque",
        "0.01,0,0",
    ];
    let out_s;
    if let Some(p) = out {
        out_s = p.to_str().unwrap().to_string();
        args.extend(["--out", &out_s]);
    }
    marine_sitl(&args)
}

#[test]
fn check_names_the_stiffest_mode_and_its_step() {
    let o = marine_sitl(&["check", TINY]);
    let text = String::from_utf8(o.stdout).unwrap();
    let mode = text
        .lines()
        .find(|l| l.contains("stiffest mode"))
        .expect("a stiffest-mode line");
    // λ ≈ −d/I = −1 / 0.001 (the CG offset and added mass change it by under 1 %).
    assert!(mode.contains("roll: λ = -99"), "{mode}");
    assert!(mode.contains("time constant 1/|λ| = 1.00"), "{mode}");
    let limit = printed_limit(TINY);
    assert!((limit - 2.795e-3).abs() < 2e-5, "{limit}");
    assert!(text.contains("a step of 1.000 ms is within it"), "{text}");
}

#[test]
fn a_step_just_under_the_printed_limit_stays_finite_for_seconds() {
    let limit = printed_limit(TINY);
    let o = simulate(0.9 * limit, None);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("time         5.00"), "{stdout}");
    assert!(
        !stdout.contains("NaN") && !stdout.contains("inf"),
        "{stdout}"
    );
}

#[test]
fn twice_the_printed_limit_blows_up_with_a_clear_error_not_nan() {
    let limit = printed_limit(TINY);
    let csv = std::env::temp_dir().join(format!("marine-sitl-blowup-{}.csv", std::process::id()));
    let o = simulate(2.0 * limit, Some(&csv));
    assert!(!o.status.success(), "it must exit non-zero");
    let err = String::from_utf8(o.stderr).unwrap();
    for part in [
        "numerical blow-up at step ",
        "the body rate reached",
        "Stopped at the last finite state",
        "Likely cause: the step 5.590 ms is too large for the stiffest mode (roll",
        "RK4 is stable up to 2.795 ms — use --dt 0.0025 or less",
    ] {
        assert!(err.contains(part), "{part:?} missing from: {err}");
    }
    assert!(!err.contains("NaN"), "{err}");
    // The rows written before it are all finite.
    let text = std::fs::read_to_string(&csv).unwrap();
    let _ = std::fs::remove_file(&csv);
    assert!(text.lines().count() >= 2, "{text}");
    for line in text.lines().skip(1) {
        // The last column, `faults`, is text (empty here).
        let (numbers, _faults) = line.rsplit_once(',').unwrap();
        for x in numbers.split(',') {
            assert!(x.parse::<f64>().unwrap().is_finite(), "{line}");
        }
    }
}

#[test]
fn a_fifth_above_the_limit_blows_up_too() {
    // The prediction is sharp: RK4 grows by |R(−3.35)| ≈ 2.2 a step there.
    let limit = printed_limit(TINY);
    let o = simulate(1.2 * limit, None);
    assert!(!o.status.success());
    let err = String::from_utf8(o.stderr).unwrap();
    assert!(err.contains("numerical blow-up"), "{err}");
}

#[test]
fn the_simulation_holds_its_last_finite_state_until_reset() {
    let limit = Stability::of(&tiny()).unwrap().max_step().unwrap();
    let dt_us = (2.0 * limit * 1e6) as u64;
    let mut sim = Simulation::new(tiny(), dt_us);
    sim.external_wrench[3] = 0.01;
    for _ in 0..1000 {
        sim.step();
    }
    let b = sim.blow_up().expect("it blew up").clone();
    assert!(b.step < 50, "within a few dozen steps: {}", b.step);
    assert_eq!(sim.steps, b.step - 1);
    assert_eq!(sim.time_us, b.time_us);
    assert_eq!(sim.state, b.last_finite);
    // Refuses to go on: neither step nor advance moves it.
    let held = (sim.state, sim.time_us);
    sim.step();
    sim.advance(1_000_000);
    assert_eq!((sim.state, sim.time_us), held);
    let k = sim.kinematics();
    for x in k
        .position_ned
        .iter()
        .chain(k.velocity_ned.iter())
        .chain(k.rates_body.iter())
        .chain(k.specific_force_body.iter())
    {
        assert!(x.is_finite(), "{k:?}");
    }
    // A reset (the autopilot restarted) starts over.
    sim.reset();
    assert!(sim.blow_up().is_none());
    sim.step();
    assert_eq!(sim.time_us, dt_us);
}

#[test]
fn advance_stops_at_the_sub_step_that_blew_up() {
    let limit = Stability::of(&tiny()).unwrap().max_step().unwrap();
    let dt_us = (2.0 * limit * 1e6) as u64;
    let mut sim = Simulation::new(tiny(), dt_us);
    sim.external_wrench[3] = 0.01;
    sim.advance(1_000_000);
    let b = sim.blow_up().expect("it blew up");
    assert!(sim.time_us < 1_000_000 && sim.time_us == b.time_us);
    let n = 1_000_000u64.div_ceil(dt_us);
    assert!((b.h - 1.0 / n as f64).abs() < 1e-15, "{} s", b.h);
}

#[test]
fn the_ardupilot_link_keeps_answering_with_the_last_finite_state() {
    // 100 Hz frames of 10 ms: two sub-steps of 5 ms each, above the 2.8 ms limit.
    let mut sim = Simulation::new(tiny(), 5_000);
    let mut link = ArduPilotLink::new();
    let from = "127.0.0.1:5600".parse().unwrap();
    let mut last = String::new();
    for frame in 0..200u32 {
        let packet = encode_servo_packet(100, frame, &[1900]);
        sim.external_wrench[3] = if frame > 2 { 0.01 } else { 0.0 };
        let (reply, _) = link.handle(&packet, from, &mut sim).unwrap();
        let reply = std::str::from_utf8(reply.expect("no fault withholds a reply here")).unwrap();
        assert!(
            !reply.contains("NaN") && !reply.contains("inf"),
            "frame {frame}: {reply}"
        );
        last = reply.to_string();
    }
    let b = sim.blow_up().expect("it blew up");
    // The timestamp stands at the last finite state: ArduPilot sees time stop, not garbage.
    let t = ap_field(&last, "timestamp")[0];
    assert!((t - b.time_us as f64 * 1e-6).abs() < 1e-9, "{t} {last}");
}

#[test]
fn the_mavlink_link_sends_no_nan_after_a_blow_up() {
    let vehicle = tiny();
    let sensors = SensorSuite::for_vehicle(&vehicle, None).unwrap();
    let mut session = HilSession::new(sensors, vehicle.kind, 0);
    let mut sim = Simulation::new(vehicle, 6_000);
    sim.external_wrench[3] = 0.01;
    let mut decoder = MavDecoder::new();
    for _ in 0..500 {
        sim.advance(4_000);
        decoder.push(session.emit(&sim));
        session.sent();
    }
    assert!(sim.blow_up().is_some());
    let mut sensor_messages = 0;
    while let Some(m) = decoder.next_message() {
        if let (_, MavMessage::HIL_SENSOR(s)) = m.unwrap() {
            sensor_messages += 1;
            for x in [
                s.xacc,
                s.yacc,
                s.zacc,
                s.xgyro,
                s.ygyro,
                s.zgyro,
                s.abs_pressure,
            ] {
                assert!(x.is_finite(), "{s:?}");
            }
        }
    }
    assert_eq!(sensor_messages, 500);
}

#[test]
fn the_run_command_reports_a_blow_up_once_and_keeps_serving() {
    use std::io::{BufRead, BufReader};
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args([
            "run",
            TINY,
            "--port",
            "0",
            "--dt",
            "0.006",
            "--exit-after",
            "20",
        ])
        .current_dir(repo())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let first = lines.next().unwrap().unwrap();
    let addr = address_in(&first);
    let ap = FakeArduPilot::new(addr);
    for f in 0..300 {
        let reply = ap.exchange(100, f, &[1900]);
        assert!(!reply.contains("NaN"), "{reply}");
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    let told: Vec<&String> = rest
        .iter()
        .filter(|l| l.contains("numerical blow-up at step"))
        .collect();
    assert_eq!(told.len(), 1, "{rest:?}");
    // 100 Hz frames of 10 ms in two sub-steps of 5 ms (no longer than --dt 6 ms).
    assert!(
        told[0].contains("Likely cause: the step 5.000 ms is too large"),
        "{}",
        told[0]
    );
}

#[test]
fn the_catalogue_is_within_its_limits_at_the_default_step() {
    for name in catalogue() {
        let v = load(&name);
        let st = Stability::of(&v).unwrap_or_else(|e| panic!("{name}: {e}"));
        let h = st.max_step().unwrap_or(f64::INFINITY);
        assert!(h > 1e-3, "{name}: {h} s");
        assert_eq!(st.unstable().count(), 0, "{name}: {:?}", st.modes);
    }
}

#[test]
fn the_free_running_mavlink_link_does_not_flood_after_a_blow_up() {
    use marine_sitl::link::hil_runner::ClockOptions;
    use marine_sitl::link::transport::LinkSpec;
    use std::time::{Duration, Instant};

    // Real time, 4 ms sensor steps on a body stable only up to 2.8 ms: it blows up within
    // a tenth of a second, and its time then stands still.
    let vehicle = tiny();
    let mut sim = Simulation::new(vehicle, 6_000);
    sim.external_wrench[3] = 0.01;
    let sensors = SensorSuite::for_vehicle(&sim.vehicle, None).unwrap();
    let session = HilSession::new(sensors, sim.vehicle.kind, 0);
    let clock = ClockOptions {
        speedup: Some(1.0),
        lockstep_timeout: Duration::from_millis(10),
        ..ClockOptions::default()
    };
    let run = HilRun::start(sim, session, LinkSpec::UdpIn("127.0.0.1:0".into()), clock);
    let to = run.addr.unwrap();
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(20)))
        .unwrap();
    let mut hello = Vec::new();
    let mut encoder = marine_sitl::link::mavlink_codec::MavEncoder::new(1, 1);
    encoder.encode(
        &MavMessage::HEARTBEAT(mavlink::dialects::ardupilotmega::HEARTBEAT_DATA::default()),
        &mut hello,
    );
    sock.send_to(&hello, to).unwrap();
    let started = Instant::now();
    let mut decoder = MavDecoder::new();
    let mut buf = [0u8; 65536];
    let (mut late, mut stamps) = (0, Vec::new());
    while started.elapsed() < Duration::from_millis(1200) {
        if let Ok((n, _)) = sock.recv_from(&mut buf) {
            decoder.push(&buf[..n]);
        }
        while let Some(m) = decoder.next_message() {
            if let Ok((_, MavMessage::HIL_SENSOR(s))) = m {
                if started.elapsed() > Duration::from_millis(700) {
                    late += 1;
                }
                stamps.push(s.time_usec);
            }
        }
    }
    let (sim, _) = run.finish();
    assert!(sim.blow_up().is_some(), "it blew up");
    // The last half second: the frozen state at the sensor rate (250 Hz), not a flood.
    assert!(
        late > 20 && late < 250,
        "{late} HIL_SENSOR in the last 0.5 s"
    );
    assert!(
        stamps.windows(2).all(|w| w[1] >= w[0]),
        "time never goes back"
    );
}
