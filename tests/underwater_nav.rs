//! Underwater navigation for ArduSub: the DVL and acoustic positioning models and the MAVLink
//! side channel that carries them (VISION_POSITION_DELTA, DISTANCE_SENSOR, GPS_INPUT), judged
//! on the bytes a scripted ArduPilot receives; over real loopback sockets, through an
//! ArduPilot that goes away and comes back. PX4's view of the same DVL is the HIL link's
//! ODOMETRY.

mod common;
use common::*;
use marine_sitl::link::ardupilot_mavlink::{SideChannel, COMPONENT_ID};
use marine_sitl::link::mavlink_codec::MavDecoder;
use marine_sitl::math::LocalFrame;
use marine_sitl::sensors::{DvlPing, NoLock, SensorSuite};
use marine_sitl::Simulation;
use mavlink::dialects::ardupilotmega::*;
use mavlink::{MavHeader, Message};
use nalgebra::{UnitQuaternion, Vector3, Vector6};
use std::net::TcpListener;
use std::time::{Duration, Instant};

/// 2026-12-12 00:00 UTC, for GPS time.
const UTC_US: u64 = 1_797_033_600_000_000;

fn decode(bytes: &[u8], decoder: &mut MavDecoder) -> Vec<(MavHeader, MavMessage)> {
    decoder.push(bytes);
    let mut v = Vec::new();
    while let Some(m) = decoder.next_message() {
        v.push(m.expect("a well-formed frame"));
    }
    v
}

/// The bluerov2 file with some of its text replaced.
fn bluerov2_with(replacements: &[(&str, &str)]) -> marine_sitl::Vehicle {
    let mut text = std::fs::read_to_string(repo().join("params/vehicles/bluerov2.toml")).unwrap();
    for (from, to) in replacements {
        assert!(text.contains(from), "bluerov2.toml has no `{from}`");
        text = text.replace(from, to);
    }
    vehicle_from_str(&text)
}

fn channel(sim: &Simulation, seed: Option<u64>) -> SideChannel {
    SideChannel::new(
        SensorSuite::for_vehicle(&sim.vehicle, seed).unwrap(),
        UTC_US,
    )
    .unwrap()
}

/// Each message the channel sends while the simulation runs `seconds` in frames of
/// `frame_us`, with the time it was sent and the truth then; `each` may move the vehicle
/// before each frame (a test's crane).
fn fly(
    sim: &mut Simulation,
    side: &mut SideChannel,
    seconds: f64,
    frame_us: u64,
    mut each: impl FnMut(&mut Simulation),
) -> Vec<(u64, marine_sitl::sim::Kinematics, MavMessage)> {
    let mut decoder = MavDecoder::new();
    let mut out = Vec::new();
    let end = sim.time_us + (seconds * 1e6) as u64;
    while sim.time_us < end {
        each(sim);
        sim.advance(frame_us);
        let k = sim.kinematics();
        for (header, msg) in decode(side.emit(sim), &mut decoder) {
            assert_eq!(header.component_id, COMPONENT_ID);
            out.push((sim.time_us, k, msg));
        }
        side.sent();
    }
    out
}

/// Holds the vehicle at a position, level, at rest (or moving north at `speed`).
fn crane(position: Vector3<f64>, speed: f64) -> impl FnMut(&mut Simulation) {
    move |sim: &mut Simulation| {
        let t = sim.time_us as f64 * 1e-6;
        let b = &mut sim.state.body;
        b.position_ned = position + Vector3::new(speed * t, 0.0, 0.0);
        b.attitude = nalgebra::Quaternion::identity();
        b.velocity_body = Vector3::new(speed, 0.0, 0.0);
        b.rates_body = Vector3::zeros();
    }
}

#[test]
fn dvl_deltas_add_up_to_the_path_in_body_axes() {
    let mut sim = Simulation::new(load_at("bluerov2.toml", Some(5.0)), 1000);
    // Forward and turning: 25 N ahead (about 1 m/s), 0.02 N·m of yaw (about 0.1 rad/s).
    sim.external_wrench = Vector6::new(25.0, 0.0, 0.0, 0.0, 0.0, 0.02);
    let mut side = channel(&sim, Some(7));
    let dvl_at = |k: &marine_sitl::sim::Kinematics| {
        k.position_ned + k.attitude * Vector3::new(-0.12, 0.0, 0.13)
    };
    // The first ping only sets the DVL's reference.
    sim.advance(2500);
    let reference = sim.kinematics();
    side.emit(&sim);
    side.sent();
    let sent = fly(&mut sim, &mut side, 20.0, 2500, |_| {});
    let deltas: Vec<_> = sent
        .iter()
        .filter_map(|(t, k, m)| match m {
            MavMessage::VISION_POSITION_DELTA(d) => Some((*t, *k, d.clone())),
            _ => None,
        })
        .collect();
    // 8 Hz of simulation time, each covering the 125 ms since the previous report.
    assert_eq!(deltas.len(), 160);
    // The DVL's clock keeps its phase from time 0: the first report came 122.5 ms after the
    // reference ping at 2.5 ms, every later one 125 ms after the one before.
    assert_eq!(deltas[0].2.time_delta_usec, 122_500);
    for (t, _, d) in &deltas[1..] {
        assert_eq!(d.time_delta_usec, 125_000, "at {t} µs");
        assert_eq!(d.time_usec, *t);
        assert!((d.confidence - 98.75).abs() < 1e-3, "{}", d.confidence);
    }
    // Each delta is in the body axes of its moment: rotated back to NED, they add up to the
    // DVL's path over the ground. Noise 5 mm/s × 125 ms per delta, √160 of them: 8 mm (1σ).
    let mut sum_ned = Vector3::zeros();
    let mut yaw = 0.0;
    for (_, k, d) in &deltas {
        let p = Vector3::new(
            d.position_delta[0],
            d.position_delta[1],
            d.position_delta[2],
        );
        sum_ned += k.attitude * p.cast::<f64>();
        yaw += f64::from(d.angle_delta[2]);
    }
    let last = deltas.last().unwrap().1;
    let path = dvl_at(&last) - dvl_at(&reference);
    let error = (sum_ned - path).norm();
    assert!(path.norm() > 10.0, "the vehicle went somewhere: {path}");
    assert!(
        error < 0.03,
        "Σ deltas {sum_ned} vs path {path}: {error:.4} m"
    );
    // And the angle deltas add up to the turn (nearly level: nearly all of it about body z).
    let turned = last.euler.yaw - reference.euler.yaw;
    assert!(turned.abs() > 0.5, "it turned: {turned}");
    assert!((yaw - turned).abs() < 0.01, "Σ dψ {yaw} vs {turned}");
}

#[test]
fn the_dvl_reports_nothing_without_bottom_lock() {
    // A DVL that reaches 3 m: at 5 m depth over the 10 m floor it sees nothing, at 8 m it
    // locks (altitude along its axis: 10 − 8 − 0.13 = 1.87 m).
    let vehicle = bluerov2_with(&[("max_altitude_m = 50.0", "max_altitude_m = 3.0")]);
    let mut sim = Simulation::new(vehicle, 1000);
    let mut side = channel(&sim, Some(1));
    let high = fly(
        &mut sim,
        &mut side,
        3.0,
        2500,
        crane(Vector3::new(0.0, 0.0, 5.0), 0.0),
    );
    let dvl = |m: &MavMessage| {
        matches!(
            m,
            MavMessage::VISION_POSITION_DELTA(_) | MavMessage::DISTANCE_SENSOR(_)
        )
    };
    assert!(!high.iter().any(|(_, _, m)| dvl(m)));
    assert!(side.stats.dvl_no_lock >= 22, "{:?}", side.stats);
    assert_eq!(side.stats.last_no_lock, Some(NoLock::TooHigh));
    let low = fly(
        &mut sim,
        &mut side,
        3.0,
        2500,
        crane(Vector3::new(0.0, 0.0, 8.0), 0.0),
    );
    let ranges: Vec<_> = low
        .iter()
        .filter_map(|(_, _, m)| match m {
            MavMessage::DISTANCE_SENSOR(d) => Some(d.clone()),
            _ => None,
        })
        .collect();
    assert!((22..=25).contains(&ranges.len()), "{}", ranges.len());
    for d in &ranges {
        assert_eq!(d.current_distance, 187);
        assert_eq!((d.min_distance, d.max_distance), (5, 300));
        assert_eq!(
            d.orientation,
            MavSensorOrientation::MAV_SENSOR_ROTATION_PITCH_270
        );
    }
    let deltas = low
        .iter()
        .filter(|(_, _, m)| matches!(m, MavMessage::VISION_POSITION_DELTA(_)))
        .count();
    assert_eq!(deltas, ranges.len());
}

#[test]
fn bottom_lock_needs_water_a_level_axis_and_a_trackable_speed() {
    let vehicle = load("bluerov2.toml");
    let config = vehicle.sensors.dvl.clone().unwrap();
    let sim = Simulation::new(vehicle, 1000);
    let mut dvl =
        marine_sitl::sensors::Dvl::new(&config, 10.0, marine_sitl::sensors::Noise::none());
    let base = sim.kinematics();
    let at = |t_s: f64, z: f64, roll_deg: f64, speed: f64| {
        let mut k = base;
        k.time_us = (t_s * 1e6) as u64;
        k.position_ned = Vector3::new(speed * t_s, 0.0, z);
        k.attitude = UnitQuaternion::from_euler_angles(roll_deg.to_radians(), 0.0, 0.0);
        k.velocity_ned = Vector3::new(speed, 0.0, 0.0);
        k.velocity_body = k.attitude.inverse() * k.velocity_ned;
        k
    };
    // The first ping only takes a reference.
    assert_eq!(dvl.poll(&at(0.0, 5.0, 0.0, 0.0)), None);
    let cases = [
        (-0.5, 0.0, 0.0, Some(NoLock::OutOfWater)),
        (5.0, 35.0, 0.0, Some(NoLock::Tilted)),
        (5.0, 25.0, 0.0, None),
        (9.85, 0.0, 0.0, Some(NoLock::TooLow)),
        (5.0, 0.0, 3.5, Some(NoLock::TooFast)),
        (5.0, 0.0, 2.0, None),
    ];
    for (i, (z, roll, speed, expected)) in cases.iter().enumerate() {
        let t = 0.125 * (i + 1) as f64;
        let ping = dvl.poll(&at(t, *z, *roll, *speed)).expect("a ping is due");
        match (ping, expected) {
            (DvlPing::NoLock(why), Some(e)) => assert_eq!(why, *e, "case {i}"),
            (DvlPing::Lock(r), None) => {
                // Tilted 25°: the range along the axis is the slant one.
                let axis = at(t, *z, *roll, *speed).attitude * Vector3::z();
                let dvl_z =
                    z + (at(t, *z, *roll, *speed).attitude * Vector3::new(-0.12, 0.0, 0.13)).z;
                assert!(
                    (r.altitude_m - (10.0 - dvl_z) / axis.z).abs() < 1e-9,
                    "case {i}"
                );
            }
            (p, e) => panic!("case {i}: {p:?}, expected {e:?}"),
        }
    }
}

#[test]
fn gps_input_comes_from_the_surface_gps_or_the_acoustics_by_depth() {
    // bluerov2: GPS antenna 15 cm above CO, acoustic locator 13 cm above it, fixes from 1 m.
    let mut sim = Simulation::new(load("bluerov2.toml"), 1000);
    let mut side = channel(&sim, Some(3));
    let gps_inputs = |sent: &[(u64, marine_sitl::sim::Kinematics, MavMessage)]| {
        sent.iter()
            .filter_map(|(t, k, m)| match m {
                MavMessage::GPS_INPUT(g) => Some((*t, *k, g.clone())),
                _ => None,
            })
            .collect::<Vec<_>>()
    };
    let frame = LocalFrame::new(sim.vehicle.home);
    let ned_of = |g: &GPS_INPUT_DATA| {
        frame.geo_to_ned(&marine_sitl::math::GeoPoint {
            lat_deg: f64::from(g.lat) * 1e-7,
            lon_deg: f64::from(g.lon) * 1e-7,
            alt_m: 0.0,
        })
    };

    // Awash: the vehicle's own GPS, 5 Hz, everything given.
    let surface = gps_inputs(&fly(
        &mut sim,
        &mut side,
        4.0,
        2500,
        crane(Vector3::new(3.0, -2.0, 0.0), 0.0),
    ));
    assert!((19..=21).contains(&surface.len()), "{}", surface.len());
    for (_, _, g) in &surface {
        assert_eq!(g.ignore_flags, GpsInputIgnoreFlags::empty());
        assert_eq!(g.fix_type, GpsFixType::GPS_FIX_TYPE_3D_FIX);
        assert!(g.time_week > 2400 && g.time_week_ms < 604_800_000);
        assert!((ned_of(g).xy() - Vector3::new(3.0, -2.0, 0.0).xy()).norm() < 2.0);
    }

    // Antenna under, locator too shallow for the acoustics: nothing at all.
    let between = gps_inputs(&fly(
        &mut sim,
        &mut side,
        4.0,
        2500,
        crane(Vector3::new(0.0, 0.0, 0.6), 0.0),
    ));
    assert!(between.is_empty(), "{between:?}");

    // Deep: acoustic fixes at 4 Hz, position only, a metre of noise, half a second late.
    let mut sim = Simulation::new(load("bluerov2.toml"), 1000);
    let mut side = channel(&sim, Some(3));
    let deep = gps_inputs(&fly(
        &mut sim,
        &mut side,
        20.0,
        2500,
        crane(Vector3::new(0.0, 0.0, 6.0), 0.5),
    ));
    assert!((78..=80).contains(&deep.len()), "{}", deep.len());
    let expected_flags = GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_ALT
        | GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_VDOP
        | GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_VEL_HORIZ
        | GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_VEL_VERT
        | GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY
        | GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_VERTICAL_ACCURACY;
    let mut errors_now = Vec::new();
    let mut errors_then = Vec::new();
    for (t, k, g) in &deep {
        assert_eq!(g.ignore_flags, expected_flags);
        assert_eq!(g.horiz_accuracy, 1.0);
        assert_eq!(g.satellites_visible, 12);
        let fix = ned_of(g);
        errors_now.push(fix.x - k.position_ned.x);
        // Where it was 0.5 s before (moving north at 0.5 m/s).
        errors_then.push(fix.x - (k.position_ned.x - 0.25));
        let _ = t;
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    assert!(
        mean(&errors_then).abs() < 0.35,
        "the fixes lag 0.5 s: mean {}",
        mean(&errors_then)
    );
    assert!(
        (mean(&errors_now) + 0.25).abs() < 0.35,
        "{}",
        mean(&errors_now)
    );
    assert!(
        (0.75..1.3).contains(&rms(&errors_then)),
        "1σ = 1 m: {}",
        rms(&errors_then)
    );

    // Out of the topside's range (300 m): nothing.
    let far = gps_inputs(&fly(
        &mut sim,
        &mut side,
        3.0,
        2500,
        crane(Vector3::new(350.0, 0.0, 6.0), 0.0),
    ));
    // Fixes taken before the move may still arrive for half a second.
    assert!(
        far.iter().all(|(t, _, _)| *t <= sim.time_us - 2_400_000),
        "{far:?}"
    );
}

#[test]
fn the_rates_are_the_simulations_whatever_the_frame_rate() {
    let count = |frame_us: u64| {
        let mut sim = Simulation::new(load("bluerov2.toml"), 1000);
        let mut side = channel(&sim, None);
        let sent = fly(
            &mut sim,
            &mut side,
            10.0,
            frame_us,
            crane(Vector3::new(0.0, 0.0, 5.0), 0.0),
        );
        let n = |f: fn(&MavMessage) -> bool| sent.iter().filter(|(_, _, m)| f(m)).count();
        (
            n(|m| matches!(m, MavMessage::VISION_POSITION_DELTA(_))),
            n(|m| matches!(m, MavMessage::GPS_INPUT(_))),
            n(|m| matches!(m, MavMessage::HEARTBEAT(_))),
        )
    };
    // Over 10 s, from the first frame to t = 10 s included: the 8 Hz DVL's 80 periods (its
    // first ping at the first frame only sets the reference), the 4 Hz acoustics' fixes
    // taken up to 9.5 s (the last half second is still in flight), 11 heartbeats at 1 Hz.
    for frame_us in [1000, 2500, 20_000] {
        let (dvl, gps, hb) = count(frame_us);
        assert_eq!(dvl, 80, "frames of {frame_us} µs");
        assert!((38..=39).contains(&gps), "frames of {frame_us} µs: {gps}");
        assert_eq!(hb, 11, "frames of {frame_us} µs");
    }
}

#[test]
fn a_time_that_goes_back_starts_a_new_session() {
    let mut sim = Simulation::new(load("bluerov2.toml"), 1000);
    let mut side = channel(&sim, Some(2));
    fly(
        &mut sim,
        &mut side,
        5.0,
        2500,
        crane(Vector3::new(0.0, 0.0, 5.0), 0.0),
    );
    sim.reset();
    let again = fly(
        &mut sim,
        &mut side,
        1.0,
        2500,
        crane(Vector3::new(0.0, 0.0, 5.0), 0.0),
    );
    let first = again
        .iter()
        .find_map(|(_, _, m)| match m {
            MavMessage::VISION_POSITION_DELTA(d) => Some(d.clone()),
            _ => None,
        })
        .expect("deltas again");
    assert!(
        first.time_delta_usec <= 125_000,
        "{}",
        first.time_delta_usec
    );
    assert!(first.time_usec <= 250_000, "{}", first.time_usec);
}

#[test]
fn a_vehicle_without_a_dvl_or_acoustics_has_nothing_to_send() {
    let sim = Simulation::new(load("bluerov2_heavy.toml"), 1000);
    let err = SideChannel::new(
        SensorSuite::for_vehicle(&sim.vehicle, None).unwrap(),
        UTC_US,
    )
    .err()
    .unwrap();
    assert!(err.contains("[sensors.dvl]"), "{err}");
}

#[test]
fn bad_dvl_and_acoustic_sections_are_named() {
    let cases = [
        (
            "max_altitude_m = 50.0",
            "max_altitude_m = 0.01",
            "sensors.dvl.max_altitude_m",
        ),
        (
            "max_tilt_deg = 30.0",
            "max_tilt_deg = 95.0",
            "sensors.dvl.max_tilt_deg",
        ),
        ("rate_hz = 8.0", "rate_hz = 0.0", "sensors.dvl.rate_hz"),
        (
            "latency_s = 0.5",
            "latency_s = -1.0",
            "sensors.acoustic.latency_s",
        ),
        (
            "rate_hz = 4.0",
            "rate_hz = 400.0",
            "sensors.acoustic.rate_hz",
        ),
        ("noise_m = 1.0", "noise_cm = 1.0", "noise_cm"),
    ];
    let text = std::fs::read_to_string(repo().join("params/vehicles/bluerov2.toml")).unwrap();
    for (from, to, key) in cases {
        let path = repo().join("params/vehicles/test.toml");
        let bad = text.replace(from, to);
        let err = marine_sitl::config::parse_vehicle_str(&bad, &path)
            .and_then(|f| marine_sitl::config::build_vehicle(&f, &path).map(|_| ()))
            .unwrap_err()
            .to_string();
        assert!(err.contains(key), "{to}: {err}");
    }
}

/// ArduPilot's side of the side channel: a TCP server, as SITL's SERIAL1.
struct FakeSerialPort {
    listener: TcpListener,
}

impl FakeSerialPort {
    fn bind(port: u16) -> FakeSerialPort {
        FakeSerialPort {
            listener: TcpListener::bind(("127.0.0.1", port)).unwrap(),
        }
    }

    fn port(&self) -> u16 {
        self.listener.local_addr().unwrap().port()
    }

    /// Waits for marine-sitl to connect; reads its messages while `ap` keeps the JSON link
    /// going, until `enough` says so (or 15 s pass).
    fn collect(
        &self,
        ap: &FakeArduPilot,
        frame: &mut u32,
        enough: impl Fn(&[(MavHeader, MavMessage)]) -> bool,
    ) -> Vec<(MavHeader, MavMessage)> {
        use std::io::Read;
        self.listener.set_nonblocking(true).unwrap();
        let started = Instant::now();
        let mut stream = None;
        let mut decoder = MavDecoder::new();
        let mut got = Vec::new();
        let mut buf = [0u8; 4096];
        while started.elapsed() < Duration::from_secs(15) && !enough(&got) {
            for _ in 0..20 {
                ap.exchange(400, *frame, &[1500; 6]);
                *frame += 1;
            }
            std::thread::sleep(Duration::from_millis(1));
            if stream.is_none() {
                if let Ok((s, _)) = self.listener.accept() {
                    s.set_read_timeout(Some(Duration::from_millis(5))).unwrap();
                    stream = Some(s);
                }
                continue;
            }
            let s = stream.as_mut().unwrap();
            // Our own heartbeat, as ArduPilot sends one on every MAVLink port.
            use std::io::Write;
            let mut enc = marine_sitl::link::mavlink_codec::MavEncoder::new(1, 1);
            let mut hb = Vec::new();
            enc.encode(
                &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                    mavtype: MavType::MAV_TYPE_SUBMARINE,
                    autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                    ..Default::default()
                }),
                &mut hb,
            );
            let _ = s.write_all(&hb);
            if let Ok(n) = s.read(&mut buf) {
                got.extend(decode(&buf[..n], &mut decoder));
            }
        }
        got
    }
}

#[test]
fn the_side_channel_reaches_ardupilot_over_tcp_and_survives_its_restart() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let serial = FakeSerialPort::bind(0);
    let serial_port = serial.port();
    let mut child = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args([
            "run",
            "params/vehicles/bluerov2.toml",
            "--port",
            "0",
            "--start",
            "0,0,5",
            "--exit-after",
            "60",
            "--ardupilot-mavlink",
            &format!("tcp:127.0.0.1:{serial_port}"),
        ])
        .current_dir(repo())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let first = lines.next().unwrap().unwrap();
    let addr = address_in(&first);
    let side = lines.next().unwrap().unwrap();
    assert!(
        side.contains("side channel") && side.contains(&serial_port.to_string()),
        "{side}"
    );
    let ap = FakeArduPilot::new(addr);
    let mut frame = 0;
    let has =
        |got: &[(MavHeader, MavMessage)], f: fn(&MavMessage) -> bool| got.iter().any(|(_, m)| f(m));
    let complete = |got: &[(MavHeader, MavMessage)]| {
        has(got, |m| matches!(m, MavMessage::VISION_POSITION_DELTA(_)))
            && has(got, |m| matches!(m, MavMessage::GPS_INPUT(_)))
            && has(got, |m| matches!(m, MavMessage::DISTANCE_SENSOR(_)))
            && got
                .iter()
                .filter(|(_, m)| matches!(m, MavMessage::HEARTBEAT(_)))
                .count()
                >= 2
    };
    let got = serial.collect(&ap, &mut frame, complete);
    assert!(
        complete(&got),
        "{:?}",
        got.iter()
            .map(|(_, m)| m.message_name())
            .collect::<Vec<_>>()
    );
    for (h, _) in &got {
        assert_eq!((h.system_id, h.component_id), (1, COMPONENT_ID));
    }

    // ArduPilot restarts: its port closes, its frame count starts again, its port reopens.
    drop(got);
    drop(serial);
    let restart_at = Instant::now();
    std::thread::sleep(Duration::from_millis(300));
    let serial = FakeSerialPort::bind(serial_port);
    let mut frame = 0;
    let got = serial.collect(&ap, &mut frame, complete);
    assert!(complete(&got), "after the restart: {} messages", got.len());
    assert!(restart_at.elapsed() < Duration::from_secs(10));
    // A new session: the deltas' clock started again with the JSON link's, at frame 0 of
    // 400 Hz (had it not, they would be stamped after the first session's end).
    let session_end_us = u64::from(frame) * 2500;
    for (_, m) in &got {
        if let MavMessage::VISION_POSITION_DELTA(d) = m {
            assert!(
                d.time_usec <= session_end_us,
                "{} µs after {frame} frames",
                d.time_usec
            );
        }
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    assert!(
        rest.iter().any(|l| l.contains("went away"))
            && rest
                .iter()
                .filter(|l| l.contains("side channel: connected"))
                .count()
                >= 2,
        "{rest:?}"
    );
}

/// ArduPilot's serial port as a UDP client (`--serial1 udpclient:127.0.0.1:PORT`): marine-sitl
/// listens (`udpin:`), answers whoever sent last, and sends nothing before it has heard one.
#[test]
fn the_side_channel_also_speaks_udp() {
    use std::io::{BufRead, BufReader};
    use std::net::UdpSocket;
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args([
            "run",
            "params/vehicles/bluerov2.toml",
            "--port",
            "0",
            "--start",
            "0,0,5",
            "--exit-after",
            "30",
            "--ardupilot-mavlink",
            "udpin:127.0.0.1:0",
        ])
        .current_dir(repo())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let first = lines.next().unwrap().unwrap();
    let addr = address_in(&first);
    let side = lines.next().unwrap().unwrap();
    let side_addr = address_in(&side);
    let ap = FakeArduPilot::new(addr);
    let serial = UdpSocket::bind("127.0.0.1:0").unwrap();
    serial.set_nonblocking(true).unwrap();
    let mut enc = marine_sitl::link::mavlink_codec::MavEncoder::new(1, 1);
    let mut hb = Vec::new();
    enc.encode(
        &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_SUBMARINE,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            ..Default::default()
        }),
        &mut hb,
    );
    let mut decoder = MavDecoder::new();
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    let mut frame = 0u32;
    // 3 s of simulated time before ArduPilot's first heartbeat: nothing may arrive.
    for _ in 0..1200 {
        ap.exchange(400, frame, &[1500; 6]);
        frame += 1;
    }
    std::thread::sleep(Duration::from_millis(50));
    let before = serial.recv_from(&mut buf).is_ok();
    assert!(!before, "sent before hearing from ArduPilot");
    // Then 10 s, ArduPilot heartbeating once a second of its time.
    for _ in 0..4000 {
        if frame.is_multiple_of(400) {
            serial.send_to(&hb, side_addr).unwrap();
        }
        ap.exchange(400, frame, &[1500; 6]);
        frame += 1;
        while let Ok(n) = serial.recv(&mut buf) {
            got.extend(decode(&buf[..n], &mut decoder));
        }
    }
    std::thread::sleep(Duration::from_millis(50));
    while let Ok(n) = serial.recv(&mut buf) {
        got.extend(decode(&buf[..n], &mut decoder));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let count = |f: fn(&MavMessage) -> bool| got.iter().filter(|(_, m)| f(m)).count();
    let deltas = count(|m| matches!(m, MavMessage::VISION_POSITION_DELTA(_)));
    let fixes = count(|m| matches!(m, MavMessage::GPS_INPUT(_)));
    let ranges = count(|m| matches!(m, MavMessage::DISTANCE_SENSOR(_)));
    // 8 Hz DVL, 4 Hz fixes over 10 s (the first after the acoustic latency).
    assert!((75..=81).contains(&deltas), "{deltas} deltas");
    assert!((36..=41).contains(&fixes), "{fixes} fixes");
    assert_eq!(ranges, deltas);
    for (h, _) in &got {
        assert_eq!((h.system_id, h.component_id), (1, COMPONENT_ID));
    }
}
