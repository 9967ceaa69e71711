//! The Foxglove view as Foxglove sees it: a client speaking Foxglove's WebSocket protocol
//! (written here from the protocol's description, on `tungstenite`), and MCAP recordings
//! read back with the `mcap` crate. Loopback only; every port is picked by the system.

mod common;
use common::*;
use foxglove::messages as fg;
use marine_sitl::view::{FoxgloveView, ViewError};
use marine_sitl::Simulation;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use prost::Message as _;
use std::collections::{BTreeMap, HashMap};
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

fn marine_sitl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(args)
        .current_dir(repo())
        .output()
        .unwrap()
}

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("marine-sitl-fg-{}-{name}", std::process::id()))
}

/// A Foxglove WebSocket client: handshake with the `foxglove.sdk.v1` subprotocol (the SDK's
/// name for the wire format of the older `foxglove.websocket.v1`, which it no longer accepts),
/// `serverInfo` and `advertise` (JSON text, schemas inline), `subscribe`, then binary message
/// data: opcode 0x01, u32 subscription id, u64 log time (ns), payload — all little-endian.
struct Client {
    ws: tungstenite::WebSocket<TcpStream>,
    /// topic → channel id, from `advertise`.
    channels: HashMap<String, u64>,
    /// subscription id → topic.
    subscriptions: HashMap<u32, String>,
    server_name: Option<String>,
}

impl Client {
    fn connect(addr: SocketAddr) -> Self {
        let stream = TcpStream::connect_timeout(&addr, Duration::from_secs(5)).unwrap();
        // Every read is bounded: a server that says nothing fails the test, never hangs it.
        stream
            .set_read_timeout(Some(Duration::from_secs(10)))
            .unwrap();
        let mut request = format!("ws://{addr}").into_client_request().unwrap();
        request
            .headers_mut()
            .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
        let (ws, response) = tungstenite::client(request, stream).unwrap();
        assert_eq!(
            response
                .headers()
                .get("Sec-WebSocket-Protocol")
                .map(|v| v.to_str().unwrap()),
            Some("foxglove.sdk.v1")
        );
        Self {
            ws,
            channels: HashMap::new(),
            subscriptions: HashMap::new(),
            server_name: None,
        }
    }

    /// Reads the server's JSON until `serverInfo` came and every topic was advertised.
    fn wait_for(&mut self, topics: &[&str]) {
        let deadline = Instant::now() + Duration::from_secs(10);
        while self.server_name.is_none() || topics.iter().any(|t| !self.channels.contains_key(*t)) {
            assert!(
                Instant::now() < deadline,
                "advertised only {:?}",
                self.channels
            );
            match self.ws.read().unwrap() {
                Message::Text(text) => self.on_text(&text),
                Message::Binary(_) => {}
                _ => {}
            }
        }
    }

    fn on_text(&mut self, text: &str) {
        let v: serde_json::Value = serde_json::from_str(text).unwrap();
        match v["op"].as_str() {
            Some("serverInfo") => {
                self.server_name = Some(v["name"].as_str().unwrap_or_default().to_string())
            }
            Some("advertise") => {
                for c in v["channels"].as_array().unwrap() {
                    self.channels.insert(
                        c["topic"].as_str().unwrap().to_string(),
                        c["id"].as_u64().unwrap(),
                    );
                }
            }
            _ => {}
        }
    }

    fn subscribe(&mut self, topics: &[&str]) {
        let subscriptions: Vec<serde_json::Value> = topics
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let id = i as u32 + 1;
                self.subscriptions.insert(id, t.to_string());
                serde_json::json!({"id": id, "channelId": self.channels[*t]})
            })
            .collect();
        let msg = serde_json::json!({"op": "subscribe", "subscriptions": subscriptions});
        self.ws.send(Message::text(msg.to_string())).unwrap();
    }

    /// The next message data: (topic, log time, payload).
    fn next_data(&mut self) -> (String, u64, Vec<u8>) {
        loop {
            match self.ws.read().unwrap() {
                Message::Binary(b) => {
                    assert_eq!(b[0], 0x01, "opcode of message data");
                    let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                    let ts = u64::from_le_bytes(b[5..13].try_into().unwrap());
                    return (self.subscriptions[&sub].clone(), ts, b[13..].to_vec());
                }
                Message::Text(text) => self.on_text(&text),
                _ => {}
            }
        }
    }
}

fn vector(v: &Option<fg::Vector3>) -> Vector3<f64> {
    let v = v.as_ref().unwrap();
    Vector3::new(v.x, v.y, v.z)
}

fn quaternion(q: &Option<fg::Quaternion>) -> UnitQuaternion<f64> {
    let q = q.as_ref().unwrap();
    UnitQuaternion::new_unchecked(Quaternion::new(q.w, q.x, q.y, q.z))
}

/// A /tf message as (world → ned, ned → base_link), checking the frames' names and order.
fn transforms(payload: &[u8]) -> (fg::FrameTransform, fg::FrameTransform) {
    let tf = fg::FrameTransforms::decode(payload).unwrap();
    assert_eq!(tf.transforms.len(), 2);
    let (a, b) = (tf.transforms[0].clone(), tf.transforms[1].clone());
    assert_eq!(
        (a.parent_frame_id.as_str(), a.child_frame_id.as_str()),
        ("world", "ned")
    );
    assert_eq!(
        (b.parent_frame_id.as_str(), b.child_frame_id.as_str()),
        ("ned", "base_link")
    );
    (a, b)
}

#[test]
fn a_live_client_sees_the_pose_and_state_the_simulation_has() {
    let mut sim = Simulation::new(load_at("remus100.toml", Some(20.0)), 1000);
    let propeller = sim.vehicle.actuator_index("propeller").unwrap();
    sim.set_command(propeller, 1.0);
    let mut view = FoxgloveView::open(Some("127.0.0.1:0".parse().unwrap()), None, &sim).unwrap();
    let addr = view.live_addr().unwrap();
    assert_ne!(addr.port(), 0, "the port the system picked, not 0");

    let client = std::thread::spawn(move || {
        let mut c = Client::connect(addr);
        c.wait_for(&["/tf", "/state", "/scene", "/actuators"]);
        let name = c.server_name.clone().unwrap();
        c.subscribe(&["/tf", "/state"]);
        let mut got: Vec<(String, u64, Vec<u8>)> = Vec::new();
        while got.iter().filter(|m| m.0 == "/tf").count() < 15
            || got.iter().filter(|m| m.0 == "/state").count() < 15
        {
            got.push(c.next_data());
        }
        (name, got)
    });

    // The truth at every instant the view may have published, paced so the run lasts long
    // enough for the client to subscribe.
    let mut truth: HashMap<u64, (Vector3<f64>, UnitQuaternion<f64>)> = HashMap::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    while !client.is_finished() {
        assert!(Instant::now() < deadline, "the client got too little");
        sim.advance(20_000);
        let b = &sim.state.body;
        truth.insert(sim.time_us, (b.position_ned, b.unit_attitude()));
        view.publish(&sim);
        std::thread::sleep(Duration::from_millis(2));
    }
    let (name, got) = client.join().unwrap();
    view.finish().unwrap();
    assert_eq!(name, "marine-sitl remus100");

    let mut states: BTreeMap<u64, serde_json::Value> = BTreeMap::new();
    for (topic, ts, payload) in &got {
        if topic == "/state" {
            let s: serde_json::Value = serde_json::from_slice(payload).unwrap();
            let t_us = (s["t"].as_f64().unwrap() * 1e6).round() as u64;
            let (p, _) = truth[&t_us];
            // Written exactly (shortest round-trip digits); serde_json's default parser may
            // be off in the last bit.
            let near = |key: &str, want: f64| {
                let got = s[key].as_f64().unwrap();
                assert!(
                    (got - want).abs() <= 1e-12 * want.abs().max(1.0),
                    "{key} {got} {want}"
                );
            };
            near("x", p.x);
            near("y", p.y);
            near("z", p.z);
            near("depth", p.z);
            states.insert(*ts, s);
        }
    }
    let first = states.values().next().unwrap()["x"].as_f64().unwrap();
    let last = states.values().last().unwrap()["x"].as_f64().unwrap();
    assert!(
        last > first,
        "full ahead, heading north: x grows ({first} → {last})"
    );

    let mut paired = 0;
    for (topic, ts, payload) in &got {
        if topic != "/tf" {
            continue;
        }
        let (world_ned, ned_body) = transforms(payload);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert_eq!(
            quaternion(&world_ned.rotation).coords.as_slice(),
            &[h, h, 0.0, 0.0],
            "world → ned: 180° about (x + y)/√2 ([x, y, z, w])"
        );
        let stamp = ned_body.timestamp.unwrap();
        assert_eq!(
            stamp.sec() as u64 * 1_000_000_000 + stamp.nsec() as u64,
            *ts,
            "the transform's time is its log time"
        );
        if let Some(s) = states.get(ts) {
            let t_us = (s["t"].as_f64().unwrap() * 1e6).round() as u64;
            let (p, q) = truth[&t_us];
            assert_eq!(vector(&ned_body.translation), p);
            assert_eq!(quaternion(&ned_body.rotation), q);
            paired += 1;
        }
    }
    assert!(paired >= 5, "only {paired} /tf messages had their /state");
}

struct Recording {
    messages: Vec<(String, u64, Vec<u8>)>,
    channels: BTreeMap<String, (String, String, String)>,
    summary: mcap::Summary,
}

/// Every message of an MCAP file (topic, log time, payload), its channels (topic →
/// message encoding, schema name, schema encoding) and its summary.
fn read_recording(path: &Path) -> Recording {
    let bytes = std::fs::read(path).unwrap();
    let mut messages = Vec::new();
    let mut channels = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        channels.insert(
            m.channel.topic.clone(),
            (
                m.channel.message_encoding.clone(),
                schema.name.clone(),
                schema.encoding.clone(),
            ),
        );
        messages.push((m.channel.topic.clone(), m.log_time, m.data.to_vec()));
    }
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a summary: the file was closed properly");
    Recording {
        messages,
        channels,
        summary,
    }
}

impl Recording {
    fn count(&self, topic: &str) -> usize {
        self.messages.iter().filter(|m| m.0 == topic).count()
    }

    fn json(&self, topic: &str) -> Vec<serde_json::Value> {
        self.messages
            .iter()
            .filter(|m| m.0 == topic)
            .map(|m| serde_json::from_slice(&m.2).unwrap())
            .collect()
    }

    fn payloads(&self, topic: &str) -> Vec<&[u8]> {
        self.messages
            .iter()
            .filter(|m| m.0 == topic)
            .map(|m| m.2.as_slice())
            .collect()
    }
}

#[test]
fn simulate_records_every_channel_at_its_rate() {
    let file = temp("rates.mcap");
    let o = marine_sitl(&[
        "simulate",
        "params/vehicles/remus100.toml",
        "--duration",
        "10",
        "--start",
        "0,0,20,90",
        "--set",
        "propeller=1",
        "--set",
        "rudder=0.3@5:10",
        "--record",
        file.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rec = read_recording(&file);
    let _ = std::fs::remove_file(&file);

    let expected: BTreeMap<String, (String, String, String)> = [
        (
            "/actuators",
            ("json", "marine_sitl.Actuators", "jsonschema"),
        ),
        ("/scene", ("protobuf", "foxglove.SceneUpdate", "protobuf")),
        ("/state", ("json", "marine_sitl.State", "jsonschema")),
        ("/tf", ("protobuf", "foxglove.FrameTransforms", "protobuf")),
    ]
    .into_iter()
    .map(|(t, (e, n, s))| (t.to_string(), (e.to_string(), n.to_string(), s.to_string())))
    .collect();
    assert_eq!(rec.channels, expected);
    assert_eq!(rec.summary.channels.len(), 4);

    // 10 s: t = 0, 0.02, …, 10 for the poses and time series, 0, 0.2, …, 10 for the scene.
    for topic in ["/tf", "/state", "/actuators"] {
        assert_eq!(rec.count(topic), 501, "{topic}");
    }
    assert_eq!(rec.count("/scene"), 51);
    let stats = rec.summary.stats.as_ref().unwrap();
    assert_eq!(stats.message_count as usize, rec.messages.len());

    // Log times: one clock, 20 ms apart, in order.
    let times: Vec<u64> = rec
        .messages
        .iter()
        .filter(|m| m.0 == "/state")
        .map(|m| m.1)
        .collect();
    assert!(times.windows(2).all(|w| w[1] - w[0] == 20_000_000));

    let states = rec.json("/state");
    let keys: Vec<&str> = states[0]
        .as_object()
        .unwrap()
        .keys()
        .map(|k| k.as_str())
        .collect();
    let mut want = vec![
        "t", "x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r", "depth",
    ];
    want.sort();
    let mut keys_sorted = keys.clone();
    keys_sorted.sort();
    assert_eq!(keys_sorted, want);
    assert_eq!(states[0]["t"].as_f64(), Some(0.0));
    assert_eq!(states[500]["t"].as_f64(), Some(10.0));

    let actuators = rec.json("/actuators");
    let before = &actuators[100]; // t = 2 s
    let after = &actuators[400]; // t = 8 s
    assert_eq!(before["command"]["propeller"].as_f64(), Some(1.0));
    assert_eq!(before["command"]["rudder"].as_f64(), Some(0.0));
    assert_eq!(after["command"]["rudder"].as_f64(), Some(0.3));
    // The state is the actuator's own: shaft speed (rpm) spinning up with its 1 s lag, the
    // rudder at 0.3 × 15°.
    let rpm = before["state"]["propeller"].as_f64().unwrap();
    assert!(rpm > 1000.0 && rpm < 1525.0, "{rpm}");
    let rudder = after["state"]["rudder"].as_f64().unwrap();
    assert!((rudder - 0.3 * 15f64.to_radians()).abs() < 1e-6, "{rudder}");

    // The last scene: the hull, an arrow per actuator, the track ending where the vehicle
    // is, the surface at 0 and the seafloor at the file's 200 m.
    let scene = fg::SceneUpdate::decode(*rec.payloads("/scene").last().unwrap()).unwrap();
    let entity = |id: &str| {
        scene
            .entities
            .iter()
            .find(|e| e.id == id)
            .unwrap_or_else(|| panic!("no entity {id}"))
    };
    let hull = entity("vehicle");
    assert_eq!(hull.frame_id, "base_link");
    assert_eq!(hull.cylinders.len(), 1, "REMUS is drawn as a cylinder");
    let size = vector(&hull.cylinders[0].size);
    assert!(
        (size.z - 1.6).abs() < 1e-9 && (size.x - 0.19).abs() < 1e-9,
        "{size}"
    );

    let arrows = &entity("actuators").arrows;
    assert_eq!(arrows.len(), 3, "propeller, rudder, stern plane");
    let propeller = &arrows[0];
    assert_eq!(
        vector(&propeller.pose.as_ref().unwrap().position),
        Vector3::new(-0.8, 0.0, 0.0)
    );
    assert!(propeller.shaft_length + propeller.head_length > 0.1);
    let along = quaternion(&propeller.pose.as_ref().unwrap().orientation) * Vector3::x();
    assert!(along.x > 0.999, "the propeller pushes forward: {along}");
    // The rudder, at 4.5° and speed, pushes sideways (a turn to starboard: the tail to port).
    let rudder = &arrows[1];
    let side = quaternion(&rudder.pose.as_ref().unwrap().orientation) * Vector3::x();
    assert!(rudder.shaft_length + rudder.head_length > 0.0);
    assert!(side.y < -0.5, "rudder force toward port: {side}");

    let last = states.last().unwrap();
    let track = &entity("trajectory").lines[0].points;
    assert!(track.len() > 10);
    let end = track.last().unwrap();
    // The same position, to the last bit but one: the /state JSON is read back by serde_json's
    // default parser, which is not correctly rounded (no `float_roundtrip`) and may land an ulp
    // off what was written (at 20 ms steps it does for this y).
    let state_end = [
        last["x"].as_f64().unwrap(),
        last["y"].as_f64().unwrap(),
        last["z"].as_f64().unwrap(),
    ];
    for (a, b) in [end.x, end.y, end.z].iter().zip(state_end) {
        assert!(
            (a - b).abs() <= 4.0 * f64::EPSILON * b.abs().max(1.0),
            "trajectory end {:?} against the last /state {state_end:?}",
            [end.x, end.y, end.z]
        );
    }
    let plane_z = |id: &str| {
        let e = entity(id);
        assert_eq!(e.frame_id, "ned");
        vector(&e.cubes[0].pose.as_ref().unwrap().position).z
    };
    assert_eq!(plane_z("water_surface"), 0.0);
    assert_eq!(plane_z("seafloor"), 200.0);
}

#[test]
fn the_tether_is_a_line_through_its_nodes_coloured_by_tension() {
    let file = temp("tether.mcap");
    // Driven away from its dock until the tether is taut.
    let args = tethered_rov_driven_away("40", "--record", &file);
    let o = marine_sitl(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rec = read_recording(&file);
    let _ = std::fs::remove_file(&file);
    let scenes = rec.payloads("/scene");
    let tether_of = |payload: &[u8]| {
        let scene = fg::SceneUpdate::decode(payload).unwrap();
        let e = scene
            .entities
            .into_iter()
            .find(|e| e.id == "tether")
            .unwrap();
        assert_eq!(e.frame_id, "ned");
        e.lines.into_iter().next().unwrap()
    };
    let (first, last) = (tether_of(scenes[0]), tether_of(scenes.last().unwrap()));
    for line in [&first, &last] {
        assert_eq!(line.points.len(), 21, "20 segments");
        assert_eq!(line.colors.len(), line.points.len());
        // From the dock (0, −10, −0.5) NED.
        let top = &line.points[0];
        assert_eq!([top.x, top.y, top.z], [0.0, -10.0, -0.5]);
    }
    // At the start it hangs slack in the current (blue); at the end it is taut, 50 m from the
    // dock, and the colour at the ROV has gone to red.
    let end = last.points.last().unwrap();
    let reach = (Vector3::new(end.x, end.y, end.z) - Vector3::new(0.0, -10.0, -0.5)).norm();
    assert!((reach - 50.0).abs() < 0.3, "{reach} m");
    let (slack, taut) = (first.colors.last().unwrap(), last.colors.last().unwrap());
    assert!(slack.b > slack.r, "{slack:?}");
    assert!(taut.r > 0.9 && taut.b < 0.3, "{taut:?}");
}

#[test]
fn a_vehicle_heading_east_moves_along_world_x_with_down_down() {
    let file = temp("east.mcap");
    let o = marine_sitl(&[
        "simulate",
        "params/vehicles/remus100.toml",
        "--duration",
        "20",
        "--start",
        "0,0,20,90",
        "--set",
        "propeller=1",
        "--record",
        file.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rec = read_recording(&file);
    let _ = std::fs::remove_file(&file);

    let states = rec.json("/state");
    for (payload, s) in rec.payloads("/tf").iter().zip(&states) {
        let (world_ned, ned_body) = transforms(payload);
        let q_wn = quaternion(&world_ned.rotation);
        let q_wb = q_wn * quaternion(&ned_body.rotation);
        let p_w = vector(&world_ned.translation) + q_wn * vector(&ned_body.translation);
        // README: world is ENU — x east, y north, z up.
        let (n, e, d) = (
            s["x"].as_f64().unwrap(),
            s["y"].as_f64().unwrap(),
            s["z"].as_f64().unwrap(),
        );
        assert!(
            (p_w - Vector3::new(e, n, -d)).norm() < 1e-9,
            "{p_w} for N {n} E {e} D {d}"
        );
        let forward = q_wb * Vector3::x();
        let down = q_wb * Vector3::z();
        assert!(forward.x > 0.99, "the bow points east (+x): {forward}");
        assert!(down.z < -0.99, "body down is down on screen (−z): {down}");
    }
    let (first, last) = (&states[0], states.last().unwrap());
    let east = last["y"].as_f64().unwrap() - first["y"].as_f64().unwrap();
    let north = last["x"].as_f64().unwrap() - first["x"].as_f64().unwrap();
    assert!(east > 15.0, "20 s full ahead: {east} m east");
    assert!(north.abs() < 0.05 * east, "and nowhere north: {north} m");
    let (world_ned, ned_body) = transforms(rec.payloads("/tf").last().unwrap());
    let end = quaternion(&world_ned.rotation) * vector(&ned_body.translation);
    assert!(
        end.x > 15.0 && end.y.abs() < 1.0 && (end.z + 20.0).abs() < 1.0,
        "{end}"
    );
}

#[test]
fn run_says_where_foxglove_listens_and_serves_its_channels() {
    let udp = UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = udp.local_addr().unwrap().port();
    drop(udp);
    let (mut child, addr) = run_until_foxglove_listens(&[
        "run",
        "params/vehicles/bluerov2.toml",
        "--port",
        &port.to_string(),
        "--foxglove",
        "127.0.0.1:0",
        "--exit-after",
        "20",
    ]);
    let mut c = Client::connect(addr);
    c.wait_for(&["/tf", "/scene", "/state", "/actuators"]);
    assert_eq!(c.server_name.as_deref(), Some("marine-sitl bluerov2"));
    let _ = child.kill();
    let _ = child.wait();
}

#[test]
fn foxglove_without_an_address_takes_the_instance_port() {
    // 8765 + 10·instance, as the autopilot ports step by instance; an instance no other test uses.
    let (mut child, addr) = run_until_foxglove_listens(&[
        "run",
        "params/vehicles/bluerov2.toml",
        "--instance",
        "713",
        "--foxglove",
        "--exit-after",
        "20",
    ]);
    let _ = child.kill();
    let _ = child.wait();
    assert_eq!(addr, "127.0.0.1:15895".parse().unwrap());
}

/// Starts `marine-sitl ARGS` and reads its stderr up to the line that says where Foxglove
/// listens.
fn run_until_foxglove_listens(args: &[&str]) -> (std::process::Child, SocketAddr) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args(args)
        .current_dir(repo())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = BufReader::new(child.stderr.take().unwrap());
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in stderr.lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let mut said = Vec::new();
    let addr = loop {
        let line = rx
            .recv_timeout(Duration::from_secs(10))
            .unwrap_or_else(|_| panic!("never said where Foxglove listens: {said:?}"));
        if let Some(rest) = line.strip_prefix("Foxglove: ws://") {
            break rest.split_whitespace().next().unwrap().parse().unwrap();
        }
        said.push(line);
    };
    (child, addr)
}

#[test]
fn the_mavlink_link_records_what_it_sent_the_autopilot() {
    use mavlink::dialects::ardupilotmega::*;
    let udp = UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = udp.local_addr().unwrap().port();
    drop(udp);
    let file = temp("hil.mcap");
    let mut child = Command::new(env!("CARGO_BIN_EXE_marine-sitl"))
        .args([
            "run",
            "params/vehicles/bluerov2.toml",
            "--link",
            &format!("mavlink:udpin:127.0.0.1:{port}"),
            "--speedup",
            "4",
            "--no-noise",
            "--exit-after",
            "3",
            "--record",
            file.to_str().unwrap(),
        ])
        .current_dir(repo())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stderr = BufReader::new(child.stderr.take().unwrap()).lines();
    let first = stderr.next().unwrap().unwrap();
    assert!(first.contains("MAVLink HIL on UDP"), "{first}");
    // A script's HEARTBEAT makes it our peer: the simulation then runs and sends it sensors.
    let script = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut buf = Vec::new();
    mavlink::write_versioned_msg(
        &mut buf,
        mavlink::MavlinkVersion::V2,
        mavlink::MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        },
        &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
    )
    .unwrap();
    script.send_to(&buf, ("127.0.0.1", port)).unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "did not stop after --exit-after");
        std::thread::sleep(Duration::from_millis(50));
    };
    let rest: Vec<String> = stderr.map_while(Result::ok).collect();
    assert!(status.success(), "{rest:?}");
    let rec = read_recording(&file);
    let _ = std::fs::remove_file(&file);

    assert_eq!(
        rec.channels.keys().map(String::as_str).collect::<Vec<_>>(),
        ["/actuators", "/scene", "/sensors", "/state", "/tf"]
    );
    let sensors = rec.json("/sensors");
    // About 3 s × 4 of simulated time at 50 Hz, less the wait for the heartbeat.
    assert!(sensors.len() > 200, "{} /sensors messages", sensors.len());
    // The readings of every HIL_SENSOR sent 20 ms apart, stamped with its time (4 ms steps).
    let times: Vec<u64> = sensors
        .iter()
        .map(|s| (s["t"].as_f64().unwrap() * 1e6).round() as u64)
        .collect();
    assert!(times.iter().all(|t| t % 4000 == 0), "{:?}", &times[..5]);
    // (The first comes one step later than the view's 20 ms grid: the link's first step.)
    assert!(
        times[1..].windows(2).all(|w| w[1] - w[0] == 20_000),
        "{:?}",
        &times[..5]
    );
    // BlueROV2 floating at rest, without noise: the accelerometer reads g upwards (−z,
    // tilted by the trim), the barometer the atmosphere plus its shallow water.
    let last = sensors.last().unwrap();
    let accel = Vector3::new(
        last["accel"]["x"].as_f64().unwrap(),
        last["accel"]["y"].as_f64().unwrap(),
        last["accel"]["z"].as_f64().unwrap(),
    );
    assert!(
        (accel.norm() - 9.81).abs() < 0.01 && accel.z < -9.7,
        "accel {accel}"
    );
    let hpa = last["pressure_hpa"].as_f64().unwrap();
    assert!(hpa > 1013.0 && hpa < 1100.0, "{hpa} hPa");
    assert!(
        last["gps"]["t"].as_f64().unwrap() > 0.0,
        "a HIL_GPS was sent: {last}"
    );
}

#[test]
fn a_client_that_never_reads_does_not_stall_the_simulation() {
    let file = temp("stuck.mcap");
    let mut sim = Simulation::new(load_at("remus100.toml", Some(20.0)), 1000);
    sim.set_command(0, 1.0);
    let mut view =
        FoxgloveView::open(Some("127.0.0.1:0".parse().unwrap()), Some(&file), &sim).unwrap();
    let mut stuck = Client::connect(view.live_addr().unwrap());
    stuck.wait_for(&["/tf", "/scene", "/state", "/actuators"]);
    stuck.subscribe(&["/tf", "/scene", "/state", "/actuators"]);
    // Subscribed, and from now on never reads: the server's queue for it and the socket
    // fill up within the first simulated minute (every scene carries the track).
    let deadline = Instant::now() + Duration::from_secs(10);
    while view.client_count() == 0 {
        assert!(Instant::now() < deadline);
        std::thread::sleep(Duration::from_millis(10));
    }
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let started = Instant::now();
        for _ in 0..300_000 {
            sim.step();
            view.publish(&sim);
        }
        view.finish().unwrap();
        tx.send(started.elapsed()).unwrap();
    });
    let took = rx
        .recv_timeout(Duration::from_secs(120))
        .expect("300 s of simulation stalled behind a client that does not read");
    eprintln!("300 s simulated with a stuck client in {took:?}");
    drop(stuck);
    let rec = read_recording(&file);
    let _ = std::fs::remove_file(&file);
    // The first step (1 ms), then every 20 ms to 300 s: the recording lost nothing.
    assert_eq!(rec.count("/state"), 15_001);
}

#[test]
fn bad_addresses_and_files_are_refused_with_the_reason() {
    let sim = Simulation::new(load("bluerov2.toml"), 1000);
    let taken = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap();
    let e = FoxgloveView::open(Some(addr), None, &sim).err().unwrap();
    assert!(matches!(e, ViewError::Listen { .. }));
    let text = e.to_string();
    assert!(
        text.contains(&addr.to_string()) && text.contains("in use"),
        "{text}"
    );

    let nowhere = Path::new("/nonexistent-marine-sitl-dir/run.mcap");
    let e = FoxgloveView::open(None, Some(nowhere), &sim).err().unwrap();
    let text = e.to_string();
    assert!(
        text.contains("/nonexistent-marine-sitl-dir/run.mcap"),
        "{text}"
    );
    assert!(text.contains("No such file or directory"), "{text}");

    // The same through the command line: the reason, exit status 1, no panic.
    let o = marine_sitl(&[
        "simulate",
        "params/vehicles/remus100.toml",
        "--duration",
        "1",
        "--record",
        "/nonexistent-marine-sitl-dir/run.mcap",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("/nonexistent-marine-sitl-dir/run.mcap: cannot record to it"),
        "{err}"
    );
    let o = marine_sitl(&[
        "run",
        "params/vehicles/bluerov2.toml",
        "--foxglove",
        &addr.to_string(),
        "--exit-after",
        "1",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!("cannot serve Foxglove on {addr}")),
        "{err}"
    );
    drop(taken);
    // `--foxglove` takes an optional value: a vehicle file after it is caught and explained.
    let o = marine_sitl(&["run", "--foxglove", "params/vehicles/bluerov2.toml"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("put the vehicle before --foxglove"), "{err}");
    let o = marine_sitl(&[
        "run",
        "params/vehicles/bluerov2.toml",
        "--foxglove",
        "nowhere",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("`nowhere` is not HOST:PORT"), "{err}");
}
