//! A scripted ArduPilot against the JSON link over real UDP sockets on loopback: servo
//! packets byte for byte as SIM_JSON.cpp sends them, replies read as its parser reads them.

mod common;
use common::*;
use marine_sitl::link::ardupilot::encode_servo_packet;
use std::net::SocketAddr;
use std::time::Duration;

fn timestamp(reply: &str) -> f64 {
    ap_field(reply, "timestamp")[0]
}

const NEUTRAL6: [u16; 16] = [
    1500, 1500, 1500, 1500, 1500, 1500, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
];

#[test]
fn replies_are_framed_compact_json_that_ardupilots_parser_reads() {
    let server = Server::start("remus100.toml", Some(10.0));
    let ap = FakeArduPilot::new(server.addr);
    let reply = ap.exchange(1200, 0, &[1500; 16]);
    assert!(
        reply.starts_with("\n{") && reply.ends_with("}\n"),
        "framed as \\n{{...}}\\n: {reply:?}"
    );
    assert_eq!(
        reply.matches('{').count(),
        2,
        "one object with the imu inside"
    );
    assert!(
        !reply.contains(": ") && !reply.contains(" :"),
        "no space around a colon"
    );
    assert!(
        !reply.contains("true") && !reply.contains("false"),
        "booleans would be 1/0"
    );
    let v: serde_json::Value = serde_json::from_str(reply.trim()).expect("valid JSON");
    for key in ["timestamp", "imu", "position", "velocity", "quaternion"] {
        assert!(v.get(key).is_some(), "{key}");
        // No other key contains a real key's name (ArduPilot finds keys by substring).
        assert_eq!(
            reply.matches(&format!("{key}\"")).count(),
            1,
            "{key} appears once"
        );
    }
    assert_eq!(timestamp(&reply), 0.0);
    // Level and still: the accelerometer reads −g on z.
    let acc = ap_field(&reply, "accel_body");
    assert!(
        (acc[0]).abs() < 1e-6 && (acc[1]).abs() < 1e-6 && (acc[2] + 9.81).abs() < 1e-6,
        "{acc:?}"
    );
    assert_eq!(ap_field(&reply, "gyro"), vec![0.0, 0.0, 0.0]);
    let q = ap_field(&reply, "quaternion");
    assert_eq!(q.len(), 4);
    assert!((q[0] - 1.0).abs() < 1e-9);
    assert_eq!(ap_field(&reply, "position"), vec![0.0, 0.0, 10.0]);
    // Seafloor at 200 m, the vehicle at 10 m: the downward rangefinder sees 190 m, capped at 50.
    assert_eq!(ap_field(&reply, "rng_1"), vec![50.0]);
    server.finish();
}

#[test]
fn lockstep_duplicate_gap_and_restart() {
    let server = Server::start("bluerov2.toml", Some(3.0));
    let ap = FakeArduPilot::new(server.addr);
    let r0 = ap.exchange(1000, 0, &NEUTRAL6);
    let r1 = ap.exchange(1000, 1, &NEUTRAL6);
    assert_eq!(timestamp(&r1) - timestamp(&r0), 0.001);
    // Duplicate: exactly the same bytes, no step.
    let dup = ap.exchange(1000, 1, &NEUTRAL6);
    assert_eq!(dup, r1);
    // Gap: frames 2..4 missed, frame 5 arrives: physics steps all of them.
    let r5 = ap.exchange(1000, 5, &NEUTRAL6);
    assert!((timestamp(&r5) - 0.005).abs() < 1e-9, "{}", timestamp(&r5));
    for f in 6..400 {
        ap.exchange(1000, f, &NEUTRAL6);
    }
    let before = ap.exchange(1000, 400, &NEUTRAL6);
    assert!(
        ap_field(&before, "position")[2] < 3.0,
        "the buoyant ROV has started to rise"
    );
    // Restart: a lower frame count puts the vehicle back at its initial state.
    let again = ap.exchange(1000, 0, &NEUTRAL6);
    assert_eq!(timestamp(&again), 0.0);
    assert_eq!(ap_field(&again, "position"), vec![0.0, 0.0, 3.0]);
    let (_, stats) = server.finish();
    assert_eq!(stats.duplicates, 1);
    assert_eq!(stats.missed, 3);
    assert_eq!(stats.restarts, 1);
    assert_eq!(stats.frames, 1 + 1 + 1 + 394 + 1 + 1);
}

#[test]
fn frame_times_stay_exact_at_1200_hz() {
    let server = Server::start("bluerov2.toml", Some(3.0));
    let ap = FakeArduPilot::new(server.addr);
    let mut last = String::new();
    for f in 0..=1200 {
        last = ap.exchange(1200, f, &NEUTRAL6);
    }
    assert_eq!(
        timestamp(&last),
        1.0,
        "1200 frames of 1/1200 s are one second"
    );
    server.finish();
}

/// Runs `secs` of frames at 400 Hz with a fixed PWM and returns the last reply.
fn fly(pwm: &[u16], secs: f64) -> String {
    let server = Server::start("bluerov2.toml", Some(3.0));
    let ap = FakeArduPilot::new(server.addr);
    let n = (secs * 400.0) as u32;
    let mut reply = String::new();
    for f in 0..=n {
        reply = ap.exchange(400, f, pwm);
    }
    server.finish();
    reply
}

#[test]
fn the_physics_answers_as_ardusub_expects() {
    // Pure forward, as ArduSub's mixer sends it.
    let fwd = fly(&[1380, 1380, 1620, 1620, 1500, 1500], 2.0);
    let (p, v) = (ap_field(&fwd, "position"), ap_field(&fwd, "velocity"));
    assert!(
        p[0] > 0.3 && p[0] > 5.0 * p[1].abs(),
        "forward along its heading (north): {p:?}"
    );
    assert!(v[0] > 0.3, "{v:?}");
    // Neutral: the positively buoyant ROV rises (NED z decreases).
    let neutral = fly(&NEUTRAL6, 2.0);
    let z_neutral = ap_field(&neutral, "position")[2];
    assert!(z_neutral < 3.0, "rises: z = {z_neutral}");
    // ArduSub "up": throttle factor −1 on the verticals, PWM below 1500.
    let up = fly(&[1500, 1500, 1500, 1500, 1300, 1300], 2.0);
    let z_up = ap_field(&up, "position")[2];
    assert!(
        z_up < z_neutral - 0.2,
        "rises faster: {z_up} vs {z_neutral}"
    );
    // The IMU is the body's specific force: while rising the accelerometer z is not −g.
    assert!(ap_field(&up, "accel_body")[2].is_finite());
    // And the rangefinder sees the seafloor (10 m) below.
    let rng = ap_field(&up, "rng_1")[0];
    assert!(
        (rng - (10.0 - z_up)).abs() < 0.05,
        "rng_1 {rng} vs {}",
        10.0 - z_up
    );
}

#[test]
fn a_32_channel_packet_is_served_and_malformed_ones_are_dropped() {
    let server = Server::start("bluerov2_heavy.toml", Some(3.0));
    let ap = FakeArduPilot::new(server.addr);
    let mut pwm32 = [1500u16; 32];
    pwm32[20] = 1900; // a channel beyond 16: unmapped here, harmless
    let bytes = encode_servo_packet(1200, 0, &pwm32);
    assert_eq!(bytes.len(), 72);
    assert_eq!(u16::from_le_bytes([bytes[0], bytes[1]]), 29569);
    ap.send_raw(&bytes);
    let r0 = ap.recv().expect("32-channel packets are answered");
    assert_eq!(timestamp(&r0), 0.0);
    // Garbage: wrong length, wrong magic, zero rate. No reply, no harm.
    ap.sock
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    ap.send_raw(&[1, 2, 3]);
    let mut bad_magic = encode_servo_packet(1200, 1, &[1500; 16]);
    bad_magic[0] = 0;
    ap.send_raw(&bad_magic);
    ap.send_raw(&encode_servo_packet(0, 1, &[1500; 16]));
    let mut long = encode_servo_packet(1200, 1, &[1500; 16]);
    long.push(0);
    ap.send_raw(&long);
    assert!(ap.recv().is_none(), "malformed packets get no reply");
    ap.sock
        .set_read_timeout(Some(Duration::from_secs(2)))
        .unwrap();
    let r1 = ap.exchange(1200, 1, &pwm32);
    assert!(
        (timestamp(&r1) - 1.0 / 1200.0).abs() < 1e-6,
        "the session carried on"
    );
    let (_, stats) = server.finish();
    assert_eq!(stats.malformed, 4);
    assert!(stats.last_error.unwrap().contains("bytes"));
}

#[test]
fn two_instances_on_two_ports_at_once() {
    let a = Server::start("bluerov2.toml", Some(3.0));
    let b = Server::start("bluerov2_heavy.toml", Some(5.0));
    assert_ne!(a.addr.port(), b.addr.port());
    let (ap_a, ap_b) = (FakeArduPilot::new(a.addr), FakeArduPilot::new(b.addr));
    for f in 0..200 {
        let ra = ap_a.exchange(400, f, &[1380, 1380, 1620, 1620, 1500, 1500]);
        let rb = ap_b.exchange(400, f, &[1500; 8]);
        if f == 199 {
            assert!(
                ap_field(&ra, "position")[0] > 0.02,
                "instance A moves forward"
            );
            assert!(
                ap_field(&rb, "position")[0].abs() < 1e-3,
                "instance B stays"
            );
            assert!((ap_field(&rb, "position")[2] - 5.0).abs() < 0.1);
        }
    }
    a.finish();
    b.finish();
}

#[test]
fn ardupilot_restarting_mid_run_gets_a_fresh_vehicle_on_its_new_port() {
    let server = Server::start("bluerov2.toml", Some(3.0));
    let first = FakeArduPilot::new(server.addr);
    for f in 0..300 {
        first.exchange(400, f, &[1380, 1380, 1620, 1620, 1500, 1500]);
    }
    drop(first);
    // A new process: new ephemeral port, frame count from 0 again.
    let second = FakeArduPilot::new(server.addr);
    let r = second.exchange(400, 0, &NEUTRAL6);
    assert_eq!(timestamp(&r), 0.0);
    assert_eq!(ap_field(&r, "position"), vec![0.0, 0.0, 3.0]);
    let r = second.exchange(400, 1, &NEUTRAL6);
    assert_eq!(timestamp(&r), 0.0025);
    let (_, stats) = server.finish();
    assert_eq!(stats.restarts, 1);
}

#[test]
fn the_run_command_serves_ardupilot_end_to_end() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let log = std::env::temp_dir().join(format!("marine-sitl-run-{}.csv", std::process::id()));
    let mut child = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args([
            "run",
            "params/vehicles/bluerov2.toml",
            "--port",
            "0",
            "--exit-after",
            "20",
            "--log",
        ])
        .arg(&log)
        .current_dir(repo())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let first = lines.next().unwrap().unwrap();
    let addr = address_in(&first);
    let ap = FakeArduPilot::new(addr);
    for f in 0..=400 {
        ap.exchange(400, f, &[1380, 1380, 1620, 1620, 1500, 1500]);
    }
    // Every socket it binds, named once at start: by default only the JSON link's.
    let listening = lines.next().unwrap().unwrap();
    assert_eq!(listening, format!("listening: udp {addr} (ArduPilot JSON)"));
    let connected = lines.next().unwrap().unwrap();
    assert!(connected.contains("connected from"), "{connected}");
    child.kill().unwrap();
    child.wait().unwrap();
    let text = std::fs::read_to_string(&log).unwrap();
    let header = text.lines().next().unwrap();
    assert_eq!(
        header,
        "t,x,y,z,phi,theta,psi,u,v,w,p,q,r,motor1,motor2,motor3,motor4,motor5,motor6,zeta,current_n,current_e,wind_speed_rel,wind_angle_rel,faults"
    );
    let _ = std::fs::remove_file(log);
}

#[test]
fn servo_ranges_that_disagree_with_the_map_are_named_once() {
    // rover.parm drives SERVO1/SERVO3 over 1000–2000 µs; the boat's map is 1100–1900.
    let mut sim = marine_sitl::Simulation::new(load("asv_twin.toml"), 1000);
    let mut link = marine_sitl::link::ardupilot::ArduPilotLink::new();
    let from: SocketAddr = "127.0.0.1:5501".parse().unwrap();
    let mut pwm = [0u16; 16];
    let mut notices = Vec::new();
    // Full reverse on SERVO1 at rover.parm's 1000 µs for 3 s at 400 Hz; SERVO3 in range.
    for frame in 0..1200u32 {
        pwm[0] = 1000;
        pwm[2] = 1700;
        let packet = encode_servo_packet(400, frame, &pwm);
        link.handle(&packet, from, &mut sim).unwrap();
        if let Some(n) = link.notice.take() {
            notices.push((frame, n));
        }
    }
    assert_eq!(notices.len(), 1, "{notices:?}");
    let (frame, text) = &notices[0];
    assert!((800..=805).contains(frame), "after 2 s: frame {frame}");
    assert!(
        text.contains("SERVO1 has sent 1000 µs for 2 s, outside the vehicle file's 1100–1900 µs")
            && text.contains("set SERVO1_MIN 1100, SERVO1_TRIM 1500, SERVO1_MAX 1900"),
        "{text}"
    );
    // Pulses a few µs outside (rounding) and brief excursions say nothing.
    let mut sim = marine_sitl::Simulation::new(load("asv_twin.toml"), 1000);
    let mut link = marine_sitl::link::ardupilot::ArduPilotLink::new();
    for frame in 0..2000u32 {
        pwm[0] = if frame % 500 < 300 { 1095 } else { 1000 };
        pwm[2] = 1905;
        link.handle(&encode_servo_packet(400, frame, &pwm), from, &mut sim)
            .unwrap();
        assert!(link.notice.is_none(), "frame {frame}: {:?}", link.notice);
    }
}

#[test]
fn without_ardupilot_the_lockstep_waits_and_says_so_after_two_seconds() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args([
            "run",
            "params/vehicles/bluerov2.toml",
            "--port",
            "0",
            "--exit-after",
            "20",
        ])
        .current_dir(repo())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let stderr = child.stderr.take().unwrap();
    std::thread::spawn(move || {
        // Events end in newlines; the status line's carriage returns split it further.
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            for part in line.split('\r') {
                let _ = tx.send(part.to_string());
            }
        }
    });
    let first = rx.recv_timeout(std::time::Duration::from_secs(10)).unwrap();
    let addr = address_in(&first);
    let ap = FakeArduPilot::new(addr);
    let wait_for = |what: &str, within: std::time::Duration| -> Option<String> {
        let until = std::time::Instant::now() + within;
        while let Some(left) = until.checked_duration_since(std::time::Instant::now()) {
            match rx.recv_timeout(left) {
                Ok(l) if l.contains(what) => return Some(l),
                Ok(_) => {}
                Err(_) => return None,
            }
        }
        None
    };
    let mut frame = 0;
    for _ in 0..50 {
        ap.exchange(400, frame, &[1500; 6]);
        frame += 1;
    }
    // Nothing for 1.5 s: not yet.
    assert!(wait_for(
        "waiting for ArduPilot",
        std::time::Duration::from_millis(1500)
    )
    .is_none());
    let waiting = wait_for("waiting for ArduPilot", std::time::Duration::from_secs(3))
        .expect("a waiting message after 2 s");
    // Held still at the last frame's time: 49 steps of 2.5 ms after the first frame.
    assert!(waiting.contains("t = 0.12"), "{waiting}");
    for _ in 0..10 {
        ap.exchange(400, frame, &[1500; 6]);
        frame += 1;
    }
    assert!(wait_for("ArduPilot is back", std::time::Duration::from_secs(3)).is_some());
    child.kill().unwrap();
    child.wait().unwrap();
}
