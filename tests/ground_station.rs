//! The ground-station view (`run --gcs`) and the telemetry log (`run --tlog`) as a ground
//! station sees them: pymavlink (tests/scripts/gcs_probe.py) over real loopback sockets
//! against the binary, on both links, and a ground station that never reads.

mod common;
use common::*;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, TcpStream};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The binary, and the addresses its first status lines name (in order).
fn start(args: &[&str]) -> (Child, Vec<SocketAddr>, impl Iterator<Item = String>) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(args)
        .current_dir(repo())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap())
        .lines()
        .map_while(Result::ok);
    let mut addrs = Vec::new();
    for _ in 0..2 {
        let line = lines.next().unwrap_or_default();
        addrs.extend(
            line.split_whitespace()
                .filter_map(|w| w.trim_end_matches([',', ')']).parse::<SocketAddr>().ok()),
        );
    }
    (child, addrs, lines)
}

fn probe(connection: &str, seconds: f64) -> Value {
    let out = Command::new("python3")
        .arg("tests/scripts/gcs_probe.py")
        .args([connection, &seconds.to_string()])
        .current_dir(repo())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.trim())
        .unwrap_or_else(|e| panic!("{e}: {text}\n{}", String::from_utf8_lossy(&out.stderr)))
}

/// ArduPilot in lockstep at 400 Hz (of wall time, roughly) with these pulses, until stopped.
fn ardupilot_driving(
    to: SocketAddr,
    pwm: Vec<u16>,
) -> (Arc<AtomicBool>, std::thread::JoinHandle<u32>) {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let handle = std::thread::spawn(move || {
        let ap = FakeArduPilot::new(to);
        let mut frame = 0;
        while !flag.load(Ordering::Relaxed) {
            ap.exchange(400, frame, &pwm);
            frame += 1;
            std::thread::sleep(Duration::from_micros(2500));
        }
        frame
    });
    (stop, handle)
}

fn message<'a>(report: &'a Value, name: &str) -> &'a Value {
    &report["messages"][name]
}

#[test]
fn a_ground_station_sees_the_simulator_as_a_vehicle_and_the_tlog_has_it_all() {
    if !pymavlink_available("the ground-station test") {
        return;
    }
    let tlog = std::env::temp_dir().join(format!("marine-sitl-gcs-{}.tlog", std::process::id()));
    let (mut child, addrs, _) = start(&[
        "run",
        "params/vehicles/bluerov2.toml",
        "--port",
        "0",
        "--start",
        "0,0,5",
        "--gcs",
        "udpin:127.0.0.1:0",
        "--tlog",
        tlog.to_str().unwrap(),
        "--exit-after",
        "30",
    ]);
    let (gcs, json) = (addrs[0], addrs[1]);
    // Forward on the four horizontal thrusters (bluerov2's vectored frame).
    let pwm = vec![1400, 1400, 1600, 1600, 1500, 1500];
    let (stop, ap) = ardupilot_driving(json, pwm);
    let report = probe(&format!("udpout:{gcs}"), 3.0);
    stop.store(true, Ordering::Relaxed);
    let frames = ap.join().unwrap();
    assert!(frames > 100, "{frames} frames");
    // SIGINT-free stop: give it time to flush the log's last second.
    std::thread::sleep(Duration::from_millis(1200));
    child.kill().unwrap();
    child.wait().unwrap();

    // A vehicle of its own: system 250, component 1, a submarine, a generic autopilot.
    assert_eq!(report["sysid"], 250);
    assert_eq!(report["component"], 1);
    assert_eq!(report["type"], 12, "MAV_TYPE_SUBMARINE");
    assert_eq!(report["autopilot"], 0, "MAV_AUTOPILOT_GENERIC");
    // The streams at about 10 Hz of wall time.
    for name in [
        "GLOBAL_POSITION_INT",
        "ATTITUDE",
        "VFR_HUD",
        "SCALED_PRESSURE",
        "SERVO_OUTPUT_RAW",
    ] {
        let rate = message(&report, name)["rate_hz"].as_f64().unwrap_or(0.0);
        assert!((8.0..=12.0).contains(&rate), "{name} at {rate} Hz");
    }
    // Where the vehicle is: near home, 5 m down (altitude −5), moving north.
    let pos = &message(&report, "GLOBAL_POSITION_INT")["last"];
    let lat = pos["lat"].as_f64().unwrap() * 1e-7;
    let lon = pos["lon"].as_f64().unwrap() * 1e-7;
    assert!(
        (lat + 35.363262).abs() < 1e-4 && (lon - 149.165237).abs() < 1e-4,
        "{pos}"
    );
    let rel = pos["relative_alt"].as_f64().unwrap() / 1000.0;
    assert!(
        (-5.5..-4.0).contains(&rel),
        "depth as negative altitude: {rel}"
    );
    assert!(pos["vx"].as_f64().unwrap() > 5.0, "northward: {pos}");
    let hud = &message(&report, "VFR_HUD")["last"];
    assert!((hud["alt"].as_f64().unwrap() - rel).abs() < 0.2, "{hud}");
    // What the thrusters received, on ArduPilot's channels.
    let servos = &message(&report, "SERVO_OUTPUT_RAW")["last"];
    assert_eq!(servos["servo1_raw"], 1400, "{servos}");
    assert_eq!(servos["servo3_raw"], 1600, "{servos}");
    assert_eq!(servos["servo5_raw"], 1500, "{servos}");
    let pressure = message(&report, "SCALED_PRESSURE")["last"]["press_abs"]
        .as_f64()
        .unwrap();
    // 1013 hPa of air and about 98 hPa a metre of sea water.
    assert!(
        (1450.0..1520.0).contains(&pressure),
        "{pressure} hPa at ~5 m"
    );

    // Its answers: AUTOPILOT_VERSION, three read-only parameters (and the write refused by
    // answering the value unchanged), empty mission, fence and rally lists, the arm command
    // unsupported.
    assert_eq!(message(&report, "AUTOPILOT_VERSION")["count"], 1);
    let params = message(&report, "PARAM_VALUE")["all"].as_array().unwrap();
    assert_eq!(params.len(), 4, "{params:?}");
    assert!(params.iter().all(|p| p["param_count"] == 3));
    assert_eq!(params[3]["param_id"], "MS_SYSID");
    assert_eq!(params[3]["param_value"], 250.0);
    let counts = message(&report, "MISSION_COUNT")["all"].as_array().unwrap();
    let types: Vec<i64> = counts
        .iter()
        .map(|c| c["mission_type"].as_i64().unwrap())
        .collect();
    assert_eq!(types, [0, 1, 2]);
    assert!(counts.iter().all(|c| c["count"] == 0));
    let acks = message(&report, "COMMAND_ACK")["all"].as_array().unwrap();
    let ack = |cmd: i64| {
        acks.iter()
            .find(|a| a["command"] == cmd)
            .map(|a| a["result"].as_i64().unwrap())
    };
    assert_eq!(ack(512), Some(0), "REQUEST_MESSAGE accepted");
    assert_eq!(ack(400), Some(3), "ARM unsupported");
    // MAVProxy's FTP try at the parameters is refused at once (NAK, FileNotFound, in answer
    // to OpenFileRO, seq + 1), so it lists them the plain way without a timeout.
    let ftp = message(&report, "FILE_TRANSFER_PROTOCOL")["all"]
        .as_array()
        .unwrap();
    assert_eq!(ftp.len(), 1, "{ftp:?}");
    assert_eq!(ftp[0]["target_system"], 255);
    let header: Vec<u64> = ftp[0]["payload"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b.as_u64().unwrap())
        .collect();
    // seq 42, session 0, NAK (129), size 1, req_opcode OpenFileRO (4), ..., error 10.
    assert_eq!(&header[..6], &[42, 0, 0, 129, 1, 4], "{header:?}");
    assert_eq!(header[12], 10, "FileNotFound: {header:?}");

    // The telemetry log, read back with pymavlink: both directions, whole frames.
    let read = Command::new("python3")
        .args([
            "-c",
            "import sys, json\n\
             from pymavlink import mavutil\n\
             m = mavutil.mavlink_connection(sys.argv[1])\n\
             c = {}\n\
             last = 0\n\
             ordered = True\n\
             while True:\n\
             \x20   x = m.recv_match()\n\
             \x20   if x is None: break\n\
             \x20   if x.get_type() == 'BAD_DATA': c['BAD_DATA'] = c.get('BAD_DATA', 0) + 1; continue\n\
             \x20   k = '%d:%s' % (x.get_srcSystem(), x.get_type())\n\
             \x20   c[k] = c.get(k, 0) + 1\n\
             \x20   ordered = ordered and x._timestamp >= last - 0.01\n\
             \x20   last = x._timestamp\n\
             print(json.dumps({'counts': c, 'ordered': ordered}))",
            tlog.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&tlog);
    let text = String::from_utf8_lossy(&read.stdout);
    let log: Value = serde_json::from_str(text.trim())
        .unwrap_or_else(|e| panic!("{e}: {text} {}", String::from_utf8_lossy(&read.stderr)));
    let count = |k: &str| log["counts"][k].as_u64().unwrap_or(0);
    assert_eq!(count("BAD_DATA"), 0, "{log}");
    assert!(count("250:GLOBAL_POSITION_INT") >= 25, "{log}");
    assert!(count("250:HEARTBEAT") >= 3, "{log}");
    assert_eq!(count("255:PARAM_REQUEST_LIST"), 1, "{log}");
    assert_eq!(count("255:MISSION_REQUEST_LIST"), 3, "{log}");
    assert!(count("255:HEARTBEAT") >= 2, "{log}");
    assert_eq!(log["ordered"], true, "{log}");
}

#[test]
fn the_view_and_the_tlog_work_on_the_mavlink_link_too_over_tcp() {
    if !pymavlink_available("the ground-station test") {
        return;
    }
    let tlog =
        std::env::temp_dir().join(format!("marine-sitl-gcs-hil-{}.tlog", std::process::id()));
    let (mut child, addrs, _) = start(&[
        "run",
        "params/vehicles/otter.toml",
        "--link",
        "mavlink:udpin:127.0.0.1:0",
        "--speedup",
        "2",
        "--gcs",
        "tcpin:127.0.0.1:0",
        "--gcs-sysid",
        "77",
        "--tlog",
        tlog.to_str().unwrap(),
        "--exit-after",
        "30",
    ]);
    let (gcs, hil) = (addrs[0], addrs[1]);
    // A script as the autopilot (SERVO_OUTPUT_RAW over UDP), while the ground station looks.
    let mut script = Command::new("python3")
        .args([
            "tools/mavlink_drive.py",
            "--connect",
            &format!("udpout:{hil}"),
            "--pwm",
            "1800,1800",
            "--duration",
            "4",
        ])
        .current_dir(repo())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let report = probe(&format!("tcp:{gcs}"), 2.5);
    script.wait().unwrap();
    std::thread::sleep(Duration::from_millis(1200));
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(report["sysid"], 77);
    assert_eq!(report["type"], 11, "MAV_TYPE_SURFACE_BOAT");
    let rate = message(&report, "ATTITUDE")["rate_hz"]
        .as_f64()
        .unwrap_or(0.0);
    assert!((8.0..=12.0).contains(&rate), "ATTITUDE at {rate} Hz");
    // [mavlink_pwm] defaults to the [ardupilot] map: the pulses come back as sent.
    let servos = &message(&report, "SERVO_OUTPUT_RAW")["last"];
    assert_eq!(servos["servo1_raw"], 1800, "{servos}");

    let read = Command::new("python3")
        .args([
            "-c",
            "import sys\n\
             from pymavlink import mavutil\n\
             m = mavutil.mavlink_connection(sys.argv[1])\n\
             c = {}\n\
             while True:\n\
             \x20   x = m.recv_match()\n\
             \x20   if x is None: break\n\
             \x20   c[x.get_type()] = c.get(x.get_type(), 0) + 1\n\
             print(' '.join('%s=%d' % kv for kv in sorted(c.items())))",
            tlog.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&tlog);
    let text = String::from_utf8_lossy(&read.stdout).to_string();
    let count = |k: &str| {
        text.split_whitespace()
            .find_map(|w| w.strip_prefix(&format!("{k}=")))
            .and_then(|n| n.parse::<u64>().ok())
            .unwrap_or(0)
    };
    // The HIL link both ways, and the view.
    assert!(count("SERVO_OUTPUT_RAW") > 50, "{text}");
    assert!(count("HIL_SENSOR") > 100, "{text}");
    assert!(count("HIL_STATE_QUATERNION") > 50, "{text}");
    assert!(count("VFR_HUD") >= 20, "{text}");
    assert_eq!(count("BAD_DATA"), 0, "{text}");
}

#[test]
fn a_ground_station_that_never_reads_does_not_hold_the_lockstep_back() {
    // A TCP ground station that connects and never reads, and a UDP one nobody listens to
    // (its datagrams are refused): ArduPilot's every frame is answered in time.
    let (mut child, addrs, mut lines) = start(&[
        "run",
        "params/vehicles/bluerov2.toml",
        "--port",
        "0",
        "--gcs",
        "tcpin:127.0.0.1:0",
        "--gcs",
        "udpout:127.0.0.1:9",
        "--exit-after",
        "60",
    ]);
    let (gcs, json) = (addrs[0], addrs[2]);
    let silent = TcpStream::connect(gcs).unwrap();
    let ap = FakeArduPilot::new(json);
    let started = Instant::now();
    let mut frame = 0;
    while started.elapsed() < Duration::from_secs(4) {
        for _ in 0..100 {
            ap.exchange(1200, frame, &[1500; 6]);
            frame += 1;
        }
    }
    assert!(frame > 1000, "{frame} frames in 4 s");
    drop(silent);
    child.kill().unwrap();
    child.wait().unwrap();
    let rest: Vec<String> = lines.by_ref().take(3).collect();
    assert!(
        rest.iter().any(|l| l.contains("ground station")),
        "{rest:?}"
    );
}

#[test]
fn a_socket_whose_reader_has_stopped_drops_bytes_and_never_blocks() {
    // The view's socket with a connected client that never reads: the kernel's buffers fill,
    // then what does not fit is dropped and counted, and no exchange waits.
    use marine_sitl::link::peer_socket::{PeerAddr, PeerEvent, PeerSocket};
    let mut socket = PeerSocket::open(&PeerAddr::TcpIn("127.0.0.1:0".into())).unwrap();
    let addr: SocketAddr = socket
        .describe()
        .trim_start_matches("tcp on ")
        .parse()
        .unwrap();
    let _silent = TcpStream::connect(addr).unwrap();
    let mut incoming = Vec::new();
    let chunk = vec![0xFDu8; 64 * 1024];
    let mut connected = false;
    let mut slowest = Duration::ZERO;
    // 64 MB offered: far more than any loopback socket buffers.
    for _ in 0..1024 {
        let t = Instant::now();
        if socket.exchange(&chunk, &mut incoming) != PeerEvent::None {
            connected = true;
        }
        slowest = slowest.max(t.elapsed());
    }
    assert!(connected && socket.connected());
    assert!(
        socket.stats.dropped_bytes > 32 * 1024 * 1024,
        "{:?}",
        socket.stats
    );
    // Not a timing test of speed: a blocking write would wait forever (the reader never
    // reads), so any finite answer shows it did not block; the figure is for the record.
    eprintln!("slowest exchange {slowest:?}");
}
