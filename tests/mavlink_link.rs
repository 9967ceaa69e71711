//! A scripted PX4 (and scripts) against the MAVLink HIL link over real sockets on loopback
//! and a pseudo-terminal pair. The peer side reads with the `mavlink` crate's own reader and
//! writes with its own writer, so our framing is checked against an independent one.

mod common;
use common::*;
use marine_sitl::link::hil::HilSession;
use marine_sitl::link::hil_runner::ClockOptions;
use marine_sitl::link::transport::LinkSpec;
use marine_sitl::sensors::{MagneticModel, SensorSuite};
use marine_sitl::Simulation;
use mavlink::dialects::ardupilotmega::*;
use mavlink::{MavHeader, MavlinkVersion};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::time::{Duration, Instant};

type Running = HilRun;

/// Starts the HIL link for a catalogue vehicle in its own thread (a tokio current-thread
/// runtime).
fn start(
    vehicle: &str,
    spec: LinkSpec,
    depth: Option<f64>,
    noise_seed: Option<u64>,
    clock: ClockOptions,
) -> Running {
    start_vehicle(load_at(vehicle, depth), spec, noise_seed, clock)
}

fn start_vehicle(
    vehicle: marine_sitl::Vehicle,
    spec: LinkSpec,
    noise_seed: Option<u64>,
    clock: ClockOptions,
) -> Running {
    let sim = Simulation::new(vehicle, 1000);
    let sensors = SensorSuite::for_vehicle(&sim.vehicle, noise_seed).unwrap();
    let session = HilSession::new(sensors, sim.vehicle.kind, 1_700_000_000_000_000);
    HilRun::start(sim, session, spec, clock)
}

fn header(seq: u8) -> MavHeader {
    MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: seq,
    }
}

fn actuator_controls(time_usec: u64, controls: [f32; 16], armed: bool) -> MavMessage {
    MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
        time_usec,
        flags: HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
        controls,
        mode: if armed {
            MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
        } else {
            MavModeFlag::empty()
        },
    })
}

/// PX4's side of simulator_mavlink over TCP: connect, HEARTBEAT, ask for
/// HIL_STATE_QUATERNION at 200 Hz, then answer each HIL_SENSOR with HIL_ACTUATOR_CONTROLS.
struct FakePx4 {
    writer: TcpStream,
    reader: mavlink::MavlinkReader<TcpStream>,
    seq: u8,
}

impl FakePx4 {
    fn connect(addr: SocketAddr) -> Self {
        let stream = TcpStream::connect(addr).unwrap();
        stream.set_nodelay(true).unwrap();
        stream
            .set_read_timeout(Some(Duration::from_secs(3)))
            .unwrap();
        let writer = stream.try_clone().unwrap();
        let mut px4 = Self {
            writer,
            reader: mavlink::MavlinkReader::new(stream),
            seq: 0,
        };
        px4.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_SUBMARINE,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            ..Default::default()
        }));
        px4.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            param1: 115.0,
            param2: 5000.0,
            ..Default::default()
        }));
        px4
    }

    fn send(&mut self, msg: &MavMessage) {
        let mut buf = Vec::new();
        mavlink::write_versioned_msg(&mut buf, MavlinkVersion::V2, header(self.seq), msg).unwrap();
        self.seq = self.seq.wrapping_add(1);
        self.writer.write_all(&buf).unwrap();
    }

    fn next(&mut self) -> MavMessage {
        self.reader
            .read_any_message::<MavMessage>()
            .expect("a message from the simulator")
            .1
    }

    /// Reads until the next HIL_SENSOR, collecting what came before it.
    fn next_sensor(&mut self, others: &mut Vec<MavMessage>) -> HIL_SENSOR_DATA {
        loop {
            match self.next() {
                MavMessage::HIL_SENSOR(s) => return s,
                m => others.push(m),
            }
        }
    }
}

/// A lockstep TCP link without noise and a scripted PX4 connected to it.
fn px4_session(vehicle: &str, depth: Option<f64>) -> (Running, FakePx4) {
    let run = start(
        vehicle,
        LinkSpec::TcpIn("127.0.0.1:0".into()),
        depth,
        None,
        no_noise_lockstep(),
    );
    let px4 = FakePx4::connect(run.addr.unwrap());
    (run, px4)
}

/// The HIL_GPS messages among those received.
fn hil_gps(messages: &[MavMessage]) -> Vec<&HIL_GPS_DATA> {
    messages
        .iter()
        .filter_map(|m| {
            if let MavMessage::HIL_GPS(g) = m {
                Some(g)
            } else {
                None
            }
        })
        .collect()
}

fn no_noise_lockstep() -> ClockOptions {
    ClockOptions {
        speedup: None,
        lockstep_timeout: Duration::from_millis(500),
        ..ClockOptions::default()
    }
}

#[test]
fn px4_lockstep_over_tcp_gets_the_sensor_stream_it_needs() {
    let (run, mut px4) = px4_session("remus100.toml", Some(10.0));
    let mut others = Vec::new();
    let mut sensors = Vec::new();
    for _ in 0..750 {
        let s = px4.next_sensor(&mut others);
        px4.send(&actuator_controls(s.time_usec, [0.0; 16], false));
        sensors.push(s);
    }
    // Time: strictly monotonic, exactly 4000 µs a step, never 0.
    assert!(sensors[0].time_usec > 0);
    for w in sensors.windows(2) {
        assert_eq!(w[1].time_usec - w[0].time_usec, 4000);
    }
    // fields_updated: accel + gyro in every message; mag at 100 Hz, baro at 50 Hz, each
    // group complete; no differential pressure (no airspeed sensor).
    let mut mag = 0;
    let mut baro = 0;
    for s in &sensors {
        let f = s.fields_updated.bits();
        assert_eq!(f & 0x3F, 0x3F);
        assert!(
            f & 0x1C0 == 0 || f & 0x1C0 == 0x1C0,
            "mag group whole: {f:#x}"
        );
        assert!(
            f & 0x1A00 == 0 || f & 0x1A00 == 0x1A00,
            "baro group whole: {f:#x}"
        );
        assert_eq!(f & 0x400, 0);
        mag += usize::from(f & 0x1C0 != 0);
        baro += usize::from(f & 0x1A00 != 0);
    }
    let secs = 750.0 * 0.004;
    assert!(
        (mag as f64 / secs - 100.0).abs() < 2.0,
        "mag at {} Hz",
        mag as f64 / secs
    );
    assert!(
        (baro as f64 / secs - 50.0).abs() < 1.0,
        "baro at {} Hz",
        baro as f64 / secs
    );
    // At rest, level, no noise: the accelerometer reads (0, 0, −g).
    let s = &sensors[10];
    assert!(
        s.xacc.abs() < 1e-4 && s.yacc.abs() < 1e-4 && (s.zacc + 9.81).abs() < 1e-4,
        "{s:?}"
    );
    // Water pressure at 10 m: about 10 kPa per metre on top of the atmosphere.
    let with_baro = sensors
        .iter()
        .find(|s| s.fields_updated.bits() & 0x200 != 0)
        .unwrap();
    let expected_hpa = (101_325.0 + 1026.0 * 9.81 * 10.0) / 100.0;
    assert!(
        (f64::from(with_baro.abs_pressure) - expected_hpa).abs() < 0.1,
        "{}",
        with_baro.abs_pressure
    );

    // HIL_STATE_QUATERNION at the 200 Hz PX4 asked for; ODOMETRY for the underwater vehicle;
    // GPS at 5 Hz with no fix under water; SCALED_PRESSURE2 for depth; a COMMAND_ACK.
    let count = |f: &dyn Fn(&MavMessage) -> bool| others.iter().filter(|m| f(m)).count();
    let sq = count(&|m| matches!(m, MavMessage::HIL_STATE_QUATERNION(_)));
    assert!(
        (sq as f64 / secs - 200.0).abs() < 5.0,
        "HIL_STATE_QUATERNION at {} Hz",
        sq as f64 / secs
    );
    assert!(count(&|m| matches!(m, MavMessage::ODOMETRY(_))) > 100);
    let gps: Vec<&HIL_GPS_DATA> = hil_gps(&others);
    assert!((gps.len() as f64 / secs - 5.0).abs() < 0.5);
    assert!(
        gps.iter()
            .all(|g| g.fix_type < 2 && g.lat == 0 && g.satellites_visible == 0),
        "no fix at 10 m depth"
    );
    assert!(
        count(
            &|m| matches!(m, MavMessage::SCALED_PRESSURE2(p) if (f64::from(p.press_abs) - expected_hpa).abs() < 0.1)
        ) > 0
    );
    assert!(
        count(
            &|m| matches!(m, MavMessage::COMMAND_ACK(a) if a.result == MavResult::MAV_RESULT_ACCEPTED)
        ) == 1
    );
    let (_, stats) = run.finish();
    assert_eq!(stats.malformed, 0);
    assert!(stats.actuator_messages >= 749);
}

#[test]
fn the_magnetometer_matches_the_world_magnetic_model_at_home() {
    // With noise on (defaults): average over a second of samples.
    let run = start(
        "asv_twin.toml",
        LinkSpec::TcpIn("127.0.0.1:0".into()),
        None,
        Some(7),
        no_noise_lockstep(),
    );
    let mut px4 = FakePx4::connect(run.addr.unwrap());
    let mut others = Vec::new();
    let mut sum = nalgebra::Vector3::zeros();
    let mut n = 0.0;
    let mut accel_z = 0.0;
    for i in 0..500 {
        let s = px4.next_sensor(&mut others);
        px4.send(&actuator_controls(s.time_usec, [0.0; 16], false));
        if i >= 250 && s.fields_updated.bits() & 0x1C0 != 0 {
            sum += nalgebra::Vector3::new(f64::from(s.xmag), f64::from(s.ymag), f64::from(s.zmag));
            n += 1.0;
        }
        if i >= 250 {
            accel_z += f64::from(s.zacc) / 250.0;
        }
    }
    let (sim, _) = run.finish();
    let mean = sum / n;
    let wmm = MagneticModel::new(marine_sitl::sensors::today_utc())
        .evaluate(&sim.vehicle.home)
        .unwrap();
    let incl = |v: &nalgebra::Vector3<f64>| v.z.atan2(v.xy().norm());
    // The catamaran floats level at rest, heading north: body axes = NED here.
    assert!(
        (mean.norm() - wmm.norm()).abs() / wmm.norm() < 0.01,
        "{} vs {} G",
        mean.norm(),
        wmm.norm()
    );
    assert!(
        (incl(&mean) - incl(&wmm)).abs() / incl(&wmm).abs() < 0.01,
        "inclination {} vs {}",
        incl(&mean).to_degrees(),
        incl(&wmm).to_degrees()
    );
    assert!(
        (accel_z + 9.81).abs() < 0.05,
        "noisy but unbiased accel: {accel_z}"
    );
    // At the surface the GPS has a fix, at home.
    let fixes: Vec<&HIL_GPS_DATA> = hil_gps(&others);
    assert!(
        !fixes.is_empty()
            && fixes
                .iter()
                .all(|g| g.fix_type == 3 && g.satellites_visible > 0)
    );
    let g = fixes.last().unwrap();
    assert!((f64::from(g.lat) * 1e-7 - sim.vehicle.home.lat_deg).abs() < 1e-4);
    assert!(g.eph > 0 && g.eph < 200, "eph in cm: {}", g.eph);
    assert!(g.time_usec > 1_600_000_000_000_000, "UTC time");
    assert!(
        !others.iter().any(|m| matches!(m, MavMessage::ODOMETRY(_))),
        "no ODOMETRY for a boat"
    );
}

#[test]
fn lockstep_never_deadlocks_when_px4_goes_quiet() {
    let clock = ClockOptions {
        speedup: None,
        lockstep_timeout: Duration::from_millis(10),
        ..ClockOptions::default()
    };
    let run = start(
        "bluerov2_heavy.toml",
        LinkSpec::TcpIn("127.0.0.1:0".into()),
        Some(3.0),
        None,
        clock,
    );
    let mut px4 = FakePx4::connect(run.addr.unwrap());
    let mut others = Vec::new();
    let mut last = 0;
    for _ in 0..50 {
        let s = px4.next_sensor(&mut others);
        px4.send(&actuator_controls(s.time_usec, [0.0; 16], true));
        last = s.time_usec;
    }
    // PX4 busy arming: no replies for a while. The simulator waits a bounded time per step
    // and carries on with the last controls.
    let started = Instant::now();
    let mut quiet = Vec::new();
    for _ in 0..20 {
        quiet.push(px4.next_sensor(&mut others).time_usec);
    }
    assert!(started.elapsed() < Duration::from_secs(2));
    assert_eq!(quiet[0], last + 4000);
    for w in quiet.windows(2) {
        assert_eq!(w[1] - w[0], 4000);
    }
    let (_, stats) = run.finish();
    assert!(stats.lockstep_timeouts >= 19);
}

#[test]
fn px4_reconnecting_is_accepted_and_time_never_goes_back() {
    let run = start(
        "bluerov2_heavy.toml",
        LinkSpec::TcpIn("127.0.0.1:0".into()),
        Some(3.0),
        None,
        no_noise_lockstep(),
    );
    let addr = run.addr.unwrap();
    let mut others = Vec::new();
    let mut last = 0;
    {
        let mut px4 = FakePx4::connect(addr);
        for _ in 0..100 {
            let s = px4.next_sensor(&mut others);
            px4.send(&actuator_controls(s.time_usec, [0.0; 16], false));
            last = s.time_usec;
        }
    }
    std::thread::sleep(Duration::from_millis(100));
    let mut px4 = FakePx4::connect(addr);
    let mut times = Vec::new();
    for _ in 0..50 {
        let s = px4.next_sensor(&mut others);
        px4.send(&actuator_controls(s.time_usec, [0.0; 16], false));
        times.push(s.time_usec);
    }
    assert!(times[0] > last, "time went on: {} after {last}", times[0]);
    for w in times.windows(2) {
        assert_eq!(w[1] - w[0], 4000, "lockstep again after the reconnect");
    }
    run.finish();
}

#[test]
fn px4_heavy_controls_drive_the_thrusters_through_the_airframe_map() {
    // Airframe 1022: all eight thrusters +0.3 on controls 0..3 (horizontal) in PX4's geometry
    // push forward (each horizontal axis has +x).
    let (run, mut px4) = px4_session("bluerov2_heavy.toml", Some(3.0));
    let mut others = Vec::new();
    let mut c = [0.0f32; 16];
    c[..4].copy_from_slice(&[0.4, 0.4, 0.4, 0.4]);
    for _ in 0..500 {
        let s = px4.next_sensor(&mut others);
        px4.send(&actuator_controls(s.time_usec, c, true));
    }
    let (sim, stats) = run.finish();
    assert!(stats.actuator_messages >= 499);
    let v = sim.state.body.velocity_body;
    assert!(
        v.x > 0.2 && v.y.abs() < 0.05 * v.x.max(0.01) + 0.02,
        "forward: {v:?}"
    );
}

/// The Heavy with a DVL this far above the seafloor at most, placed at rest at 3 m (7 m above
/// the 10 m seafloor), over lockstep TCP without noise.
fn heavy_with_dvl(max_altitude_m: f64) -> (Running, FakePx4) {
    let text = std::fs::read_to_string(repo().join("params/vehicles/bluerov2_heavy.toml"))
        .unwrap()
        + &format!(
            "\n[sensors.dvl]\nrate_hz = 10.0\nposition_m = [-0.12, 0.0, 0.13]\nmax_altitude_m = {max_altitude_m}\n"
        );
    let mut vehicle = vehicle_from_str(&text);
    vehicle
        .place(&marine_sitl::start::Start {
            north: 0.0,
            east: 0.0,
            down: 3.0,
            yaw_deg: None,
        })
        .unwrap();
    let run = start_vehicle(
        vehicle,
        LinkSpec::TcpIn("127.0.0.1:0".into()),
        None,
        no_noise_lockstep(),
    );
    let px4 = FakePx4::connect(run.addr.unwrap());
    (run, px4)
}

/// 8 s forward at 0.4 on the horizontal thrusters; what arrived besides HIL_SENSOR.
fn drive_heavy_forward(px4: &mut FakePx4) -> Vec<MavMessage> {
    let mut others = Vec::new();
    let mut c = [0.0f32; 16];
    c[..4].copy_from_slice(&[0.4, 0.4, 0.4, 0.4]);
    for _ in 0..2000 {
        let s = px4.next_sensor(&mut others);
        px4.send(&actuator_controls(s.time_usec, c, true));
    }
    others
}

#[test]
fn px4_gets_the_dvl_as_odometry_with_bottom_lock_only() {
    // In range: ODOMETRY at the DVL's 10 Hz (no truth ODOMETRY beside it), only the body
    // velocity (of the transducer) and its variance finite, and that velocity the truth's.
    let (run, mut px4) = heavy_with_dvl(20.0);
    let others = drive_heavy_forward(&mut px4);
    drop(run.finish());
    let odometry: Vec<&ODOMETRY_DATA> = others
        .iter()
        .filter_map(|m| match m {
            MavMessage::ODOMETRY(o) => Some(o),
            _ => None,
        })
        .collect();
    assert!(
        (79..=81).contains(&odometry.len()),
        "{} in 8 s",
        odometry.len()
    );
    let truth: Vec<&HIL_STATE_QUATERNION_DATA> = others
        .iter()
        .filter_map(|m| match m {
            MavMessage::HIL_STATE_QUATERNION(q) => Some(q),
            _ => None,
        })
        .collect();
    let mut compared = 0;
    for o in &odometry {
        assert!(o.x.is_nan() && o.y.is_nan() && o.z.is_nan() && o.q[0].is_nan());
        assert!(o.rollspeed.is_nan() && o.pose_covariance[0].is_nan());
        assert!(o.velocity_covariance[0] > 0.0 && o.velocity_covariance[0] < 1e-4);
        assert_eq!(o.frame_id, MavFrame::MAV_FRAME_LOCAL_FRD);
        assert_eq!(o.child_frame_id, MavFrame::MAV_FRAME_BODY_FRD);
        assert!(o.quality >= 95, "confidence {}", o.quality);
        // A DVL's velocity is its mean over the ping (100 ms): against HIL_STATE_QUATERNION
        // half a ping earlier, its NED velocity (cm/s) into body axes.
        let Some(t) = truth
            .iter()
            .find(|t| (t.time_usec + 50_000).abs_diff(o.time_usec) <= 2_000)
        else {
            continue;
        };
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            f64::from(t.attitude_quaternion[0]),
            f64::from(t.attitude_quaternion[1]),
            f64::from(t.attitude_quaternion[2]),
            f64::from(t.attitude_quaternion[3]),
        ));
        let ned = nalgebra::Vector3::new(f64::from(t.vx), f64::from(t.vy), f64::from(t.vz)) / 100.0;
        let body = q.inverse() * ned;
        let w = nalgebra::Vector3::new(
            f64::from(t.rollspeed),
            f64::from(t.pitchspeed),
            f64::from(t.yawspeed),
        );
        let at_dvl = body + w.cross(&nalgebra::Vector3::new(-0.12, 0.0, 0.13));
        let dvl = nalgebra::Vector3::new(f64::from(o.vx), f64::from(o.vy), f64::from(o.vz));
        // HIL_STATE_QUATERNION's velocity is whole cm/s.
        assert!((dvl - at_dvl).norm() < 0.015, "{dvl:?} vs {at_dvl:?}");
        compared += 1;
    }
    assert!(compared > 70, "{compared} compared");
    let last = odometry.last().unwrap();
    assert!(last.vx > 0.3, "driving forward: {}", last.vx);

    // Out of range (7 m above the floor, a 2 m DVL): nothing, and no truth ODOMETRY instead.
    let (run, mut px4) = heavy_with_dvl(2.0);
    let others = drive_heavy_forward(&mut px4);
    drop(run.finish());
    assert!(!others.iter().any(|m| matches!(m, MavMessage::ODOMETRY(_))));
}

#[test]
fn a_script_drives_a_vehicle_with_servo_output_raw_over_udp() {
    let clock = ClockOptions {
        speedup: Some(20.0),
        lockstep_timeout: Duration::from_millis(10),
        ..ClockOptions::default()
    };
    let run = start(
        "bluerov2.toml",
        LinkSpec::UdpIn("127.0.0.1:0".into()),
        Some(3.0),
        None,
        clock,
    );
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(5)))
        .unwrap();
    let to = run.addr.unwrap();
    let servo = |port: u8, v1: u16| {
        MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
            port,
            servo1_raw: v1,
            servo2_raw: v1,
            servo3_raw: 3000 - v1,
            servo4_raw: 3000 - v1,
            servo5_raw: 1500,
            servo6_raw: 1500,
            ..Default::default()
        })
    };
    let started = Instant::now();
    let mut last_state = None;
    let mut seq = 0u8;
    let mut buf = [0u8; 4096];
    while started.elapsed() < Duration::from_millis(300) {
        // Alternate MAVLink 1 and 2 frames: both are accepted.
        let mut frame = Vec::new();
        let v = if seq.is_multiple_of(2) {
            MavlinkVersion::V1
        } else {
            MavlinkVersion::V2
        };
        mavlink::write_versioned_msg(&mut frame, v, header(seq), &servo(0, 1380)).unwrap();
        seq = seq.wrapping_add(1);
        sock.send_to(&frame, to).unwrap();
        let drain_until = Instant::now() + Duration::from_millis(10);
        while Instant::now() < drain_until {
            let Ok((n, _)) = sock.recv_from(&mut buf) else {
                break;
            };
            let mut r = mavlink::MavlinkReader::new(&buf[..n]);
            while let Ok((_, m)) = r.read_any_message::<MavMessage>() {
                if let MavMessage::HIL_STATE_QUATERNION(s) = m {
                    last_state = Some(s);
                }
            }
        }
    }
    let (sim, stats) = run.finish();
    assert!(stats.servo_messages > 10);
    assert!(
        sim.time_us > 2_000_000,
        "20× real time: {} µs simulated",
        sim.time_us
    );
    let s = last_state.expect("HIL_STATE_QUATERNION came back");
    assert!(s.vx > 20, "moving north (forward) at {} cm/s", s.vx);
    assert!(sim.state.body.velocity_body.x > 0.2);
}

#[test]
fn garbage_and_bad_checksums_are_counted_and_dropped() {
    let (run, mut px4) = px4_session("remus100.toml", Some(10.0));
    let mut others = Vec::new();
    let s = px4.next_sensor(&mut others);
    let mut frame = Vec::new();
    mavlink::write_versioned_msg(
        &mut frame,
        MavlinkVersion::V2,
        header(9),
        &actuator_controls(s.time_usec, [0.0; 16], false),
    )
    .unwrap();
    let n = frame.len();
    frame[n - 1] ^= 0xFF; // checksum broken
    px4.writer.write_all(b"\x00\x01garbage\xfe").unwrap();
    px4.writer.write_all(&frame).unwrap();
    px4.send(&actuator_controls(s.time_usec, [0.0; 16], false));
    for _ in 0..20 {
        let s = px4.next_sensor(&mut others);
        px4.send(&actuator_controls(s.time_usec, [f32::NAN; 16], false));
    }
    let (sim, stats) = run.finish();
    assert!(stats.malformed >= 1, "{stats:?}");
    assert!(stats.actuator_messages >= 20);
    assert!(
        sim.input_stats.commands_not_finite > 0,
        "NaN controls clamped and counted"
    );
    assert!(sim.state.body.position_ned.iter().all(|x| x.is_finite()));
}

#[test]
fn hitl_over_a_pseudo_terminal_pair() {
    use serialport::{SerialPort, TTYPort};
    let (mut board, mut sim_side) = TTYPort::pair().expect("a pty pair");
    let name = sim_side.name().expect("pty name");
    // The simulator opens the device by name, as it would a board's /dev/ttyACM0; our handle
    // on that side holds an exclusive lock, so let it go first (the master keeps the pty).
    sim_side.set_exclusive(false).unwrap();
    drop(sim_side);
    let run = start(
        "bluerov2_heavy.toml",
        LinkSpec::Serial {
            path: name,
            baud: 921_600,
        },
        Some(3.0),
        None,
        no_noise_lockstep(),
    );
    board.set_timeout(Duration::from_secs(3)).unwrap();
    let mut reader = mavlink::MavlinkReader::new(board.try_clone_native().unwrap());
    let mut sensors = 0;
    let mut last_time = 0;
    let mut seq = 0u8;
    while sensors < 100 {
        let (_, m) = reader
            .read_any_message::<MavMessage>()
            .expect("frames over the pty");
        if let MavMessage::HIL_SENSOR(s) = m {
            assert!(s.time_usec > last_time);
            last_time = s.time_usec;
            sensors += 1;
            let mut frame = Vec::new();
            mavlink::write_versioned_msg(
                &mut frame,
                MavlinkVersion::V2,
                header(seq),
                &actuator_controls(s.time_usec, [0.0; 16], false),
            )
            .unwrap();
            seq = seq.wrapping_add(1);
            board.write_all(&frame).unwrap();
        }
    }
    let (_, stats) = run.finish();
    assert!(stats.actuator_messages >= 90, "{stats:?}");
    let _ = board.read(&mut [0u8; 16]);
}

/// tools/mavlink_drive.py (pymavlink) against the real binary over UDP: runs when pymavlink
/// is installed (`pip install -r tools/requirements.txt`, which .ci/run does).
#[test]
fn the_pymavlink_script_drives_the_binary() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    if !pymavlink_available("the script test") {
        return;
    }
    // Find a free UDP port for the simulator to bind.
    let port = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut sim = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args([
            "run",
            "params/vehicles/bluerov2.toml",
            "--link",
            &format!("mavlink:udpin:127.0.0.1:{port}"),
            "--speedup",
            "4",
            "--exit-after",
            "30",
        ])
        .current_dir(repo())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(sim.stderr.take().unwrap()).lines();
    let first = err.next().unwrap().unwrap();
    assert!(first.contains("MAVLink HIL on UDP"), "{first}");
    let out = Command::new("python3")
        .args([
            "tools/mavlink_drive.py",
            "--connect",
            &format!("udpout:127.0.0.1:{port}"),
            "--pwm",
            "1380,1380,1620,1620,1500,1500",
            "--duration",
            "2.5",
        ])
        .current_dir(repo())
        .output()
        .unwrap();
    sim.kill().unwrap();
    sim.wait().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "script failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let last = stdout.lines().last().unwrap();
    assert!(last.starts_with("final"), "{stdout}");
    let vn: f64 = last
        .split_whitespace()
        .find_map(|w| w.strip_prefix("vn="))
        .unwrap()
        .parse()
        .unwrap();
    assert!(vn > 0.2, "the forward pattern moves the ROV north: {last}");
    assert!(
        stdout.contains("p="),
        "depth (SCALED_PRESSURE2) printed: {stdout}"
    );
}

#[test]
fn an_autopilot_that_falls_silent_leaves_neutral_actuators_until_it_is_back() {
    // Free-running at 4× real time, a script drives forward, then stops sending for a second
    // (it crashed): after the 0.3 s timeout every actuator is at 0 while time goes on; when
    // it sends again, it drives again.
    let clock = ClockOptions {
        speedup: Some(4.0),
        autopilot_timeout: Duration::from_millis(300),
        ..ClockOptions::default()
    };
    let run = start(
        "bluerov2.toml",
        LinkSpec::UdpIn("127.0.0.1:0".into()),
        Some(3.0),
        None,
        clock,
    );
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let to = run.addr.unwrap();
    let forward = MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
        servo1_raw: 1380,
        servo2_raw: 1380,
        servo3_raw: 1620,
        servo4_raw: 1620,
        servo5_raw: 1500,
        servo6_raw: 1500,
        ..Default::default()
    });
    let send_for = |ms: u64, seq: &mut u8| {
        let until = Instant::now() + Duration::from_millis(ms);
        while Instant::now() < until {
            let mut frame = Vec::new();
            mavlink::write_versioned_msg(&mut frame, MavlinkVersion::V2, header(*seq), &forward)
                .unwrap();
            *seq = seq.wrapping_add(1);
            sock.send_to(&frame, to).unwrap();
            std::thread::sleep(Duration::from_millis(10));
        }
    };
    let mut seq = 0;
    send_for(500, &mut seq);
    std::thread::sleep(Duration::from_millis(1000));
    let (sim, stats) = run.finish();
    assert_eq!(stats.autopilot_timeouts, 1);
    assert!(
        sim.commands().iter().all(|c| *c == 0.0),
        "neutral: {:?}",
        &sim.commands()[..6]
    );
    // 1.5 s of wall time at 4×: time went on through the silence.
    assert!(sim.time_us > 4_000_000, "{} µs", sim.time_us);

    // Back again: the same script drives once more.
    let run = start(
        "bluerov2.toml",
        LinkSpec::UdpIn("127.0.0.1:0".into()),
        Some(3.0),
        None,
        clock,
    );
    let to2 = run.addr.unwrap();
    let mut seq = 0;
    let until = Instant::now() + Duration::from_millis(1400);
    let mut phase = 0;
    while Instant::now() < until {
        // Send 0–300 ms, silent 300–900 ms, send 900–1400 ms.
        let t = 1400 - until.duration_since(Instant::now()).as_millis() as u64;
        phase = if (300..900).contains(&t) { 0 } else { 1 };
        if phase == 1 {
            let mut frame = Vec::new();
            mavlink::write_versioned_msg(&mut frame, MavlinkVersion::V2, header(seq), &forward)
                .unwrap();
            seq = seq.wrapping_add(1);
            sock.send_to(&frame, to2).unwrap();
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(phase, 1);
    let (sim, stats) = run.finish();
    assert_eq!(stats.autopilot_timeouts, 1);
    // 1380 µs on a 1100–1500–1900 map.
    assert!(
        (sim.commands()[0] + 0.3).abs() < 1e-9,
        "driving again: {:?}",
        &sim.commands()[..6]
    );
}
