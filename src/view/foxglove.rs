//! Foxglove: the run shown live over Foxglove's WebSocket protocol and recorded to an MCAP
//! file, both from the same channels (README, "Watching in Foxglove").
//!
//! The channels are a contract (`tools/plot.py` reads them):
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransforms` | `world` → `ned` (fixed) and `ned` → `base_link` (the vehicle's pose) |
//! | `/scene` | `foxglove.SceneUpdate` | the hull, one arrow per actuator, the trajectory, the tether (a line through its nodes, coloured by tension), the water surface and the seafloor (or the ground) |
//! | `/state` | JSON | `t, x, y, z, phi, theta, psi, u, v, w, p, q, r, depth`: the CSV's columns |
//! | `/actuators` | JSON | `t`, `command` and `state` by actuator name |
//! | `/sensors` | JSON | what the last HIL_SENSOR and HIL_GPS carried (MAVLink HIL link only) |
//!
//! Frames. Foxglove's 3-D panel is z-up, so `world` is ENU — x east, y north, z up, as ROS's
//! REP 103 has it — and `ned` is the simulator's NED frame at home, hung under it by the
//! rotation that takes (north, east, down) to (east, north, up): 180° about the axis halfway
//! between x and y. `base_link` is the body frame, FRD at CO, posed in `ned` exactly as the
//! simulator holds it (position NED, the body→NED quaternion). So a vehicle heading east moves
//! along the grid's +x (Foxglove's red axis), north is +y, and down is down.
//!
//! A fleet ([`FleetView`]: `run --world`, `launch --world`, `simulate --world --record`) is one
//! scene, served and recorded once: each vehicle's channels under its name (`/<name>/tf`,
//! `/<name>/scene`, `/<name>/state`, …), its body frame `ned` → `<name>`, its entities
//! `<name>/vehicle`, …; the water, the seafloor and the compass drawn once, by the first; and
//! `/contacts` (JSON: `t, a, b, event, depth_m, force_n`), each contact's start and end.
//!
//! Rates are of simulated time, so a recording has the same rows whatever the run's speed:
//! poses and time series every 20 ms, the scene every 200 ms (it carries the whole
//! trajectory). Nothing is encoded for a channel nobody listens to, and a live client that
//! reads slowly loses its oldest messages (the SDK's bounded, lossy queue): the simulation
//! never waits for a viewer.

use crate::actuators::{ActuatorKind, FlowContext};
use crate::hull::Hull;
use crate::link::hil::HilReadings;
use crate::math::unwrap_angle;
use crate::sensors::Every;
use crate::sim::Simulation;
use crate::vehicle::{Dynamics, Vehicle};
use ::foxglove::messages as fg;
use ::foxglove::{
    Channel, Context, FoxgloveError, McapWriteOptions, McapWriterHandle, PartialMetadata,
    RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};
use nalgebra::{UnitQuaternion, Vector3};
use serde::ser::{Serialize, SerializeMap, Serializer};
use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// The fixed, z-up frame Foxglove draws in: ENU (x east, y north, z up).
pub const WORLD_FRAME: &str = "world";
/// The simulator's NED frame at home.
pub const NED_FRAME: &str = "ned";
/// The vehicle's body frame: FRD at CO.
pub const BODY_FRAME: &str = "base_link";

/// world (ENU) → ned: (n, e, d) ↦ (e, n, −d), 180° about (x + y)/√2. Half-turns are their own
/// inverse, so there is no sign to get wrong between "parent to child" and "child to parent".
pub fn world_to_ned() -> UnitQuaternion<f64> {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(0.0, h, h, 0.0))
}

/// How often the view publishes, in simulated time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ViewOptions {
    /// `/tf`, `/state`, `/actuators` and `/sensors` (µs).
    pub pose_period_us: u64,
    /// `/scene` (µs).
    pub scene_period_us: u64,
}

impl Default for ViewOptions {
    fn default() -> Self {
        Self {
            pose_period_us: 20_000,
            scene_period_us: 200_000,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    #[error("cannot serve Foxglove on {addr}: {reason}")]
    Listen { addr: SocketAddr, reason: String },
    #[error("{}: cannot record to it: {source}", path.display())]
    Record {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: the recording could not be finished: {reason}", path.display())]
    Finish { path: PathBuf, reason: String },
    #[error("Foxglove channel {topic}: {reason}")]
    Channel { topic: String, reason: String },
}

/// The live server and the runtime its connections run on (its own thread: the simulation's
/// loop never drives it).
struct Live {
    server: WebSocketServerHandle,
    runtime: tokio::runtime::Runtime,
    addr: SocketAddr,
}

/// One vehicle's view in a fleet's scene.
#[derive(Debug, Clone)]
struct Member {
    name: String,
    /// The first draws the water, the seafloor and the compass, and hangs `ned` in `world`.
    first: bool,
    /// The fleet is recorded: every due message is written (see `wall_allows`).
    recorded: bool,
    /// The fleet's log time of simulated time 0 (UTC, ns).
    epoch_ns: u64,
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

pub struct FoxgloveView {
    member: Option<Member>,
    /// The body frame's name: `base_link`, or the vehicle's name in a fleet.
    body_frame: String,
    tf: Channel<fg::FrameTransforms>,
    scene: Channel<fg::SceneUpdate>,
    state: Arc<RawChannel>,
    actuators: Arc<RawChannel>,
    /// Made on the first HIL readings, so that a run without them has no empty channel.
    sensors: Option<Arc<RawChannel>>,
    /// The channels log into this context's sinks (the server's clients, the recording).
    context: Arc<Context>,
    live: Option<Live>,
    recording: Option<(McapWriterHandle<BufWriter<File>>, PathBuf)>,
    options: ViewOptions,
    pose_every: Every,
    scene_every: Every,
    sensors_every: Every,
    /// Live only: the wall-clock time of the last pose and scene, to cap a fast run's rate.
    last_pose_wall: Instant,
    last_scene_wall: Instant,
    /// UTC (ns) that simulated time 0 of the first session is logged at; later sessions
    /// (a reset) continue after the previous one, so log times never go back.
    epoch_ns: u64,
    session_offset_ns: u64,
    last_time_us: u64,
    last_psi: Option<f64>,
    names: Vec<String>,
    hull: Hull,
    /// Metres of arrow per newton of actuator force.
    arrow_m_per_n: f64,
    trajectory: VecDeque<Vector3<f64>>,
    trajectory_spacing: f64,
    json: Vec<u8>,
}

/// Most points the trajectory line keeps (every scene message carries them all).
const TRAJECTORY_POINTS: usize = 300;

impl FoxgloveView {
    /// A view with the default rates: live on `live` (port 0 picks a free one), recorded to
    /// `record` (created or truncated), or both.
    pub fn open(
        live: Option<SocketAddr>,
        record: Option<&Path>,
        sim: &Simulation,
    ) -> Result<Self, ViewError> {
        Self::open_with(live, record, sim, ViewOptions::default())
    }

    pub fn open_with(
        live: Option<SocketAddr>,
        record: Option<&Path>,
        sim: &Simulation,
        options: ViewOptions,
    ) -> Result<Self, ViewError> {
        let context = Context::new();
        let live = match live {
            None => None,
            Some(addr) => Some(start_server(&context, addr, &sim.vehicle.name)?),
        };
        let recording = match record {
            None => None,
            Some(path) => Some((
                start_recording(&context, path, vehicle_metadata(&sim.vehicle))?,
                path.into(),
            )),
        };
        Self::on_context(context, None, live, recording, sim, options)
    }

    fn on_context(
        context: Arc<Context>,
        member: Option<Member>,
        live: Option<Live>,
        recording: Option<(McapWriterHandle<BufWriter<File>>, PathBuf)>,
        sim: &Simulation,
        options: ViewOptions,
    ) -> Result<Self, ViewError> {
        let prefix = member
            .as_ref()
            .map_or(String::new(), |m| format!("/{}", m.name));
        let topic = |t: &str| format!("{prefix}{t}");
        let tf = context
            .channel_builder(topic("/tf"))
            .build::<fg::FrameTransforms>();
        let scene = context
            .channel_builder(topic("/scene"))
            .build::<fg::SceneUpdate>();
        let names: Vec<String> = sim
            .vehicle
            .actuators
            .iter()
            .map(|a| a.name.clone())
            .collect();
        let state = json_channel(
            &context,
            &topic("/state"),
            "marine_sitl.State",
            state_schema(),
        )?;
        let actuators = json_channel(
            &context,
            &topic("/actuators"),
            "marine_sitl.Actuators",
            actuators_schema(&sim.vehicle),
        )?;

        let hull = Hull::of(&sim.vehicle);
        // A fleet's members log on its clock, so that their times line up.
        let epoch_ns = member.as_ref().map_or_else(now_ns, |m| m.epoch_ns);
        let wall_past = Instant::now()
            .checked_sub(Duration::from_secs(1))
            .unwrap_or_else(Instant::now);
        Ok(Self {
            body_frame: member
                .as_ref()
                .map_or(BODY_FRAME.to_string(), |m| m.name.clone()),
            member,
            tf,
            scene,
            state,
            actuators,
            sensors: None,
            context,
            live,
            recording,
            options,
            pose_every: Every::new(options.pose_period_us.max(1)),
            scene_every: Every::new(options.scene_period_us.max(1)),
            sensors_every: Every::new(options.pose_period_us.max(1)),
            last_pose_wall: wall_past,
            last_scene_wall: wall_past,
            epoch_ns,
            session_offset_ns: 0,
            last_time_us: 0,
            last_psi: None,
            names,
            arrow_m_per_n: arrow_scale(&sim.vehicle, &hull),
            trajectory_spacing: (hull.size.x / 4.0).max(0.05),
            hull,
            trajectory: VecDeque::with_capacity(TRAJECTORY_POINTS),
            json: Vec::with_capacity(1024),
        })
    }

    /// Where the live view listens, if it does.
    pub fn live_addr(&self) -> Option<SocketAddr> {
        self.live.as_ref().map(|l| l.addr)
    }

    /// The recording's file, if there is one.
    pub fn recording_path(&self) -> Option<&Path> {
        self.recording.as_ref().map(|(_, p)| p.as_path())
    }

    /// Live clients connected now.
    pub fn client_count(&self) -> usize {
        self.live.as_ref().map_or(0, |l| l.server.client_count())
    }

    /// After every advance of the simulation: publishes what is due.
    pub fn publish(&mut self, sim: &Simulation) {
        let t = sim.time_us;
        if t < self.last_time_us {
            self.new_session();
        }
        self.last_time_us = t;
        let stamp = self.stamp(t);
        if self.pose_every.due(t) && self.wall_allows(Which::Pose) {
            self.extend_trajectory(&sim.state.body.position_ned);
            self.publish_tf(sim, stamp);
            self.publish_state(sim, stamp);
            self.publish_actuators(sim, stamp);
        }
        if self.scene_every.due(t) && self.wall_allows(Which::Scene) && self.scene.has_sinks() {
            let update = self.scene_update(sim, stamp);
            self.scene.log_with_time(&update, stamp);
        }
    }

    /// On the MAVLink HIL link, after [`FoxgloveView::publish`]: what the autopilot was last
    /// sent, on `/sensors`, logged at the time it was sent (the step before this one).
    pub fn publish_sensors(&mut self, sim: &Simulation, readings: &HilReadings) {
        if !self.sensors_every.due(sim.time_us) || readings.time_us == 0 {
            return;
        }
        if self.sensors.is_none() {
            let topic = match &self.member {
                Some(m) => format!("/{}/sensors", m.name),
                None => "/sensors".to_string(),
            };
            match json_channel(
                &self.context,
                &topic,
                "marine_sitl.Sensors",
                sensors_schema(),
            ) {
                Ok(c) => self.sensors = Some(c),
                // Only a duplicate topic fails, and this view makes it once.
                Err(_) => return,
            }
        }
        let Some(channel) = &self.sensors else {
            return;
        };
        if !channel.has_sinks() {
            return;
        }
        let msg = SensorsMsg::from(readings);
        self.json.clear();
        if serde_json::to_writer(&mut self.json, &msg).is_ok() {
            channel.log_with_meta(
                &self.json,
                PartialMetadata::with_log_time(self.stamp(readings.time_us)),
            );
        }
    }

    /// Stops the live server and closes the recording (its summary and index written).
    pub fn finish(mut self) -> Result<(), ViewError> {
        if let Some(live) = self.live.take() {
            live.stop();
        }
        if let Some((handle, path)) = self.recording.take() {
            let fail = |reason: String| ViewError::Finish {
                path: path.clone(),
                reason,
            };
            let mut writer = handle.close().map_err(|e| fail(e.to_string()))?;
            writer.flush().map_err(|e| fail(e.to_string()))?;
        }
        Ok(())
    }

    fn new_session(&mut self) {
        // Continue the log clock one pose period after the last session's end.
        self.session_offset_ns += (self.last_time_us + self.options.pose_period_us) * 1000;
        self.pose_every.restart();
        self.scene_every.restart();
        self.sensors_every.restart();
        self.trajectory.clear();
        self.last_psi = None;
    }

    fn stamp(&self, t_us: u64) -> u64 {
        self.epoch_ns + self.session_offset_ns + t_us * 1000
    }

    /// With a recording, every due message is written; live only, a run many times faster
    /// than real time is also held to twice the rate in wall-clock time, which is all a
    /// screen can show.
    fn wall_allows(&mut self, which: Which) -> bool {
        if self.recording.is_some() || self.member.as_ref().is_some_and(|m| m.recorded) {
            return true;
        }
        let (last, period_us) = match which {
            Which::Pose => (&mut self.last_pose_wall, self.options.pose_period_us),
            Which::Scene => (&mut self.last_scene_wall, self.options.scene_period_us),
        };
        if last.elapsed() < Duration::from_micros(period_us / 2) {
            return false;
        }
        *last = Instant::now();
        true
    }

    fn extend_trajectory(&mut self, p: &Vector3<f64>) {
        let far_enough = self
            .trajectory
            .back()
            .is_none_or(|last| (p - last).norm() >= self.trajectory_spacing);
        if far_enough && p.iter().all(|x| x.is_finite()) {
            if self.trajectory.len() == TRAJECTORY_POINTS {
                self.trajectory.pop_front();
            }
            self.trajectory.push_back(*p);
        }
    }

    fn publish_tf(&self, sim: &Simulation, stamp: u64) {
        if !self.tf.has_sinks() {
            return;
        }
        let b = &sim.state.body;
        let body = fg::FrameTransform {
            timestamp: Some(timestamp(stamp)),
            parent_frame_id: NED_FRAME.into(),
            child_frame_id: self.body_frame.clone(),
            translation: Some(fg_vector(&b.position_ned)),
            rotation: Some(fg_quaternion(&b.unit_attitude())),
        };
        let mut transforms = Vec::with_capacity(2);
        if self.draws_world() {
            transforms.push(fg::FrameTransform {
                timestamp: Some(timestamp(stamp)),
                parent_frame_id: WORLD_FRAME.into(),
                child_frame_id: NED_FRAME.into(),
                translation: Some(fg_vector(&Vector3::zeros())),
                rotation: Some(fg_quaternion(&world_to_ned())),
            });
        }
        transforms.push(body);
        let msg = fg::FrameTransforms { transforms };
        self.tf.log_with_time(&msg, stamp);
    }

    fn publish_state(&mut self, sim: &Simulation, stamp: u64) {
        let b = &sim.state.body;
        let e = b.euler();
        // ψ unwrapped as in the CSV, so a turning vehicle's heading plots continuously.
        let psi = self
            .last_psi
            .map_or(e.yaw, |prev| unwrap_angle(prev, e.yaw));
        self.last_psi = Some(psi);
        if !self.state.has_sinks() {
            return;
        }
        let (p, v, w) = (&b.position_ned, &b.velocity_body, &b.rates_body);
        let msg = StateMsg {
            t: sim.time_us as f64 * 1e-6,
            x: p.x,
            y: p.y,
            z: p.z,
            phi: e.roll,
            theta: e.pitch,
            psi,
            u: v.x,
            v: v.y,
            w: v.z,
            p: w.x,
            q: w.y,
            r: w.z,
            depth: p.z,
        };
        self.json.clear();
        if serde_json::to_writer(&mut self.json, &msg).is_ok() {
            self.state
                .log_with_meta(&self.json, PartialMetadata::with_log_time(stamp));
        }
    }

    fn publish_actuators(&mut self, sim: &Simulation, stamp: u64) {
        if !self.actuators.has_sinks() {
            return;
        }
        let n = self.names.len();
        let msg = ActuatorsMsg {
            t: sim.time_us as f64 * 1e-6,
            command: Named(&self.names, &sim.commands()[..n]),
            state: Named(&self.names, &sim.state.actuators[..n]),
        };
        self.json.clear();
        if serde_json::to_writer(&mut self.json, &msg).is_ok() {
            self.actuators
                .log_with_meta(&self.json, PartialMetadata::with_log_time(stamp));
        }
    }

    /// Alone, or the first of a fleet: it draws the water, the floor and the compass.
    fn draws_world(&self) -> bool {
        self.member.as_ref().is_none_or(|m| m.first)
    }

    fn scene_update(&self, sim: &Simulation, stamp: u64) -> fg::SceneUpdate {
        let named = |id: &str| match &self.member {
            Some(m) => format!("{}/{id}", m.name),
            None => id.to_string(),
        };
        let entity = |id: &str, frame: &str| fg::SceneEntity {
            timestamp: Some(timestamp(stamp)),
            frame_id: frame.into(),
            id: named(id),
            frame_locked: true,
            ..Default::default()
        };
        let body_frame = self.body_frame.as_str();
        let mut vehicle = entity("vehicle", body_frame);
        self.hull.draw(&mut vehicle);
        if let Some(m) = &self.member {
            // Its name over it, so that a fleet's vehicles can be told apart.
            vehicle.texts.push(fg::TextPrimitive {
                pose: Some(identity_pose(&Vector3::new(
                    0.0,
                    0.0,
                    -self.hull.size.z.max(0.5) * 1.5,
                ))),
                billboard: true,
                font_size: 14.0,
                scale_invariant: true,
                color: Some(rgba(1.0, 1.0, 1.0, 1.0)),
                text: m.name.clone(),
            });
        }

        let mut actuators = entity("actuators", body_frame);
        actuators.arrows = self.arrows(sim);

        let mut trajectory = entity("trajectory", NED_FRAME);
        let mut points: Vec<fg::Point3> = self.trajectory.iter().map(fg_point).collect();
        points.push(fg_point(&sim.state.body.position_ned));
        trajectory.lines.push(fg::LinePrimitive {
            r#type: fg::line_primitive::Type::LineStrip as i32,
            pose: Some(identity_pose(&Vector3::zeros())),
            thickness: 2.0,
            scale_invariant: true,
            points,
            color: Some(rgba(1.0, 0.45, 0.1, 1.0)),
            ..Default::default()
        });

        // The planes follow the vehicle in steps of a quarter of their size, so it always
        // has at least a quarter on every side.
        let size = (40.0 * self.hull.size.x).max(100.0);
        let step = size / 4.0;
        let p = &sim.state.body.position_ned;
        let centre = Vector3::new(
            (p.x / step).round() * step,
            (p.y / step).round() * step,
            0.0,
        );
        let plane = |z: f64, color: fg::Color| fg::CubePrimitive {
            pose: Some(identity_pose(&Vector3::new(centre.x, centre.y, z))),
            size: Some(fg_vector(&Vector3::new(size, size, 0.002))),
            color: Some(color),
        };
        let mut entities = vec![vehicle, actuators, trajectory];
        if let Some(t) = sim.tether() {
            let mut tether = entity("tether", NED_FRAME);
            tether.lines.push(tether_line(t));
            entities.push(tether);
        }
        if !self.draws_world() {
            return fg::SceneUpdate {
                deletions: Vec::new(),
                entities,
            };
        }
        let floor_z = sim.vehicle.floor_z();
        match sim.vehicle.dynamics {
            Dynamics::Marine(_) => {
                let mut water = entity("water_surface", NED_FRAME);
                water.cubes.push(plane(0.0, rgba(0.25, 0.55, 0.95, 0.25)));
                let mut floor = entity("seafloor", NED_FRAME);
                floor
                    .cubes
                    .push(plane(floor_z, rgba(0.72, 0.62, 0.42, 0.9)));
                entities.push(water);
                entities.push(floor);
            }
            Dynamics::Wheeled(_) => {
                let mut ground = entity("ground", NED_FRAME);
                ground
                    .cubes
                    .push(plane(floor_z, rgba(0.45, 0.45, 0.45, 0.9)));
                entities.push(ground);
            }
        }
        entities.push(self.compass(&centre, stamp));
        fg::SceneUpdate {
            deletions: Vec::new(),
            entities,
        }
    }

    /// One arrow per actuator at its place, along the force it puts on the body now, of
    /// length proportional to it (nothing shows while it pushes nothing). Command inputs of a
    /// wheeled robot have no place and no force: they have no arrow.
    fn arrows(&self, sim: &Simulation) -> Vec<fg::ArrowPrimitive> {
        let Dynamics::Marine(body) = &sim.vehicle.dynamics else {
            return Vec::new();
        };
        let wrenches = sim
            .vehicle
            .actuator_wrenches(body, &sim.state, &sim.drive());
        let max_len = 2.0 * self.hull.size.x.max(self.hull.size.y);
        let diameter = 0.04 * self.hull.size.x.max(self.hull.size.y);
        let mut arrows = Vec::with_capacity(self.names.len());
        for (a, w) in sim.vehicle.actuators.iter().zip(wrenches.iter()) {
            let Some(position) = a.position() else {
                continue;
            };
            let force = Vector3::new(w[0], w[1], w[2]);
            let magnitude = force.norm();
            let length = (magnitude * self.arrow_m_per_n).min(max_len);
            let length = if length.is_finite() { length } else { 0.0 };
            let orientation = if magnitude > 0.0 {
                UnitQuaternion::rotation_between(&Vector3::x(), &force).unwrap_or_else(|| {
                    // Straight back along −x: any half-turn about an axis normal to x.
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
                })
            } else {
                UnitQuaternion::identity()
            };
            let head = (0.3 * length).min(2.0 * diameter);
            arrows.push(fg::ArrowPrimitive {
                pose: Some(fg::Pose {
                    position: Some(fg_vector(position)),
                    orientation: Some(fg_quaternion(&orientation)),
                }),
                shaft_length: length - head,
                shaft_diameter: if length > 0.0 { diameter } else { 0.0 },
                head_length: head,
                head_diameter: if length > 0.0 { 2.0 * diameter } else { 0.0 },
                color: Some(match a.kind {
                    ActuatorKind::Fin(_) => rgba(0.2, 0.9, 0.9, 1.0),
                    _ => rgba(1.0, 0.2, 0.2, 1.0),
                }),
            });
        }
        arrows
    }

    /// "N" and "E" on the surface (or the ground) near the vehicle: Foxglove's grid has no
    /// compass of its own.
    fn compass(&self, centre: &Vector3<f64>, stamp: u64) -> fg::SceneEntity {
        let d = (3.0 * self.hull.size.x).max(2.0);
        let mut e = fg::SceneEntity {
            timestamp: Some(timestamp(stamp)),
            frame_id: NED_FRAME.into(),
            id: "compass".into(),
            frame_locked: true,
            ..Default::default()
        };
        for (label, dir) in [("N", Vector3::x()), ("E", Vector3::y())] {
            e.arrows.push(fg::ArrowPrimitive {
                pose: Some(fg::Pose {
                    position: Some(fg_vector(centre)),
                    orientation: Some(fg_quaternion(
                        &UnitQuaternion::rotation_between(&Vector3::x(), &dir)
                            .unwrap_or_else(UnitQuaternion::identity),
                    )),
                }),
                shaft_length: 0.85 * d,
                shaft_diameter: 0.02 * d,
                head_length: 0.15 * d,
                head_diameter: 0.06 * d,
                color: Some(rgba(1.0, 1.0, 1.0, 0.8)),
            });
            e.texts.push(fg::TextPrimitive {
                pose: Some(identity_pose(&(centre + dir * 1.1 * d))),
                billboard: true,
                font_size: 18.0,
                scale_invariant: true,
                color: Some(rgba(1.0, 1.0, 1.0, 1.0)),
                text: label.into(),
            });
        }
        e
    }
}

impl Drop for FoxgloveView {
    fn drop(&mut self) {
        // Without finish (an error path): stop the server without waiting; the recording's
        // handle closes the file itself when dropped.
        if let Some(live) = self.live.take() {
            live.stop();
        }
    }
}

/// A fleet's one scene: the live server and the recording that every vehicle's view
/// ([`FleetView::member`]) logs into, each under its own name.
pub struct FleetView {
    context: Arc<Context>,
    live: Option<Live>,
    recording: Option<(McapWriterHandle<BufWriter<File>>, PathBuf)>,
    members: usize,
    epoch_ns: u64,
    /// `/contacts`: each contact's start and end between two vehicles.
    contacts: Arc<RawChannel>,
    json: Vec<u8>,
}

/// A contact between two hulls, on `/contacts`.
#[derive(serde::Serialize)]
pub struct ContactMsg<'a> {
    pub t: f64,
    pub a: &'a str,
    pub b: &'a str,
    /// `start` or `end`.
    pub event: &'a str,
    pub depth_m: f64,
    pub force_n: f64,
}

/// What a vehicle's view needs of its fleet's: made by [`FleetView::seat`], sent to the
/// vehicle's thread, opened there with [`FoxgloveView::in_fleet`].
#[derive(Clone)]
pub struct FleetSeat {
    context: Arc<Context>,
    member: Member,
}

impl std::fmt::Debug for FleetSeat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "FleetSeat({:?})", self.member)
    }
}

impl FleetView {
    /// Live on `live`, recorded to `record`, or both; `vehicles`: (name, file) of each, for
    /// the recording's metadata.
    pub fn open(
        live: Option<SocketAddr>,
        record: Option<&Path>,
        world: &str,
        vehicles: &[(String, String)],
    ) -> Result<FleetView, ViewError> {
        let context = Context::new();
        let live = match live {
            None => None,
            Some(addr) => Some(start_server(&context, addr, world)?),
        };
        let recording = match record {
            None => None,
            Some(path) => {
                let mut about = BTreeMap::new();
                about.insert("world".to_string(), world.to_string());
                about.insert(
                    "vehicles".to_string(),
                    vehicles
                        .iter()
                        .map(|(n, f)| format!("{n} ({f})"))
                        .collect::<Vec<_>>()
                        .join(", "),
                );
                about.insert(
                    "frames".to_string(),
                    "world: ENU (x east, y north, z up); ned: NED at home; <name>: each vehicle's body FRD at CO".into(),
                );
                Some((start_recording(&context, path, about)?, path.into()))
            }
        };
        let contacts = json_channel(
            &context,
            "/contacts",
            "marine_sitl.Contact",
            serde_json::json!({
                "type": "object",
                "properties": {
                    "t": number("simulated time (s)"),
                    "a": {"type": "string", "description": "one vehicle"},
                    "b": {"type": "string", "description": "the other"},
                    "event": {"type": "string", "description": "start or end"},
                    "depth_m": number("how far the hulls are into each other (m)"),
                    "force_n": number("the contact force between them (N)"),
                }
            }),
        )?;
        Ok(FleetView {
            context,
            live,
            recording,
            members: 0,
            epoch_ns: now_ns(),
            contacts,
            json: Vec::with_capacity(256),
        })
    }

    /// A contact's start or end, on `/contacts` at its time.
    pub fn contact(&mut self, msg: &ContactMsg<'_>) {
        if !self.contacts.has_sinks() {
            return;
        }
        self.json.clear();
        if serde_json::to_writer(&mut self.json, msg).is_ok() {
            let stamp = self.epoch_ns + (msg.t * 1e9).round() as u64;
            self.contacts
                .log_with_meta(&self.json, PartialMetadata::with_log_time(stamp));
        }
    }

    /// The next vehicle's seat in the scene (the first draws the water and the floor).
    pub fn seat(&mut self, name: &str) -> FleetSeat {
        self.members += 1;
        FleetSeat {
            context: self.context.clone(),
            member: Member {
                name: name.to_string(),
                first: self.members == 1,
                recorded: self.recording.is_some(),
                epoch_ns: self.epoch_ns,
            },
        }
    }

    pub fn live_addr(&self) -> Option<SocketAddr> {
        self.live.as_ref().map(|l| l.addr)
    }

    /// Stops the live server and closes the recording, once every member is done.
    pub fn finish(mut self) -> Result<(), ViewError> {
        if let Some(live) = self.live.take() {
            live.stop();
        }
        if let Some((handle, path)) = self.recording.take() {
            let fail = |reason: String| ViewError::Finish {
                path: path.clone(),
                reason,
            };
            let mut writer = handle.close().map_err(|e| fail(e.to_string()))?;
            writer.flush().map_err(|e| fail(e.to_string()))?;
        }
        Ok(())
    }
}

impl FoxgloveView {
    /// A vehicle's view in its fleet's scene: its channels under its name; the fleet serves
    /// and records them.
    pub fn in_fleet(
        seat: FleetSeat,
        sim: &Simulation,
        options: ViewOptions,
    ) -> Result<Self, ViewError> {
        Self::on_context(seat.context, Some(seat.member), None, None, sim, options)
    }
}

impl Live {
    fn stop(self) {
        drop(self.server.stop());
        // Never blocks, even when called from inside another runtime.
        self.runtime.shutdown_background();
    }
}

#[derive(Clone, Copy)]
enum Which {
    Pose,
    Scene,
}

fn start_server(context: &Arc<Context>, addr: SocketAddr, name: &str) -> Result<Live, ViewError> {
    let fail = |reason: String| ViewError::Listen { addr, reason };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("foxglove")
        .enable_all()
        .build()
        .map_err(|e| fail(format!("no runtime for the server: {e}")))?;
    // IPv6 hosts need their brackets: the SDK joins host and port with a colon.
    let host = match addr {
        SocketAddr::V4(a) => a.ip().to_string(),
        SocketAddr::V6(a) => format!("[{}]", a.ip()),
    };
    let builder: WebSocketServer = context
        .websocket_server()
        .name(format!("marine-sitl {name}"))
        .bind(host, addr.port());
    // Started on the runtime's own thread of control: block_on would refuse to run on a
    // thread that is already inside a runtime (the MAVLink link's loop is one).
    let started = std::thread::scope(|s| {
        s.spawn(|| runtime.block_on(builder.start()))
            .join()
            .map_err(|_| FoxgloveError::ValueError("the server's start panicked".into()))?
    });
    let server = started.map_err(|e| {
        fail(match e {
            FoxgloveError::Bind(io) => io.to_string(),
            other => other.to_string(),
        })
    })?;
    let port = server.port();
    Ok(Live {
        server,
        runtime,
        addr: SocketAddr::new(addr.ip(), port),
    })
}

/// A recording's metadata for one vehicle.
fn vehicle_metadata(vehicle: &Vehicle) -> BTreeMap<String, String> {
    let mut about = BTreeMap::new();
    about.insert("vehicle".to_string(), vehicle.name.clone());
    about.insert("description".to_string(), vehicle.description.clone());
    about.insert(
        "frames".to_string(),
        "world: ENU (x east, y north, z up); ned: NED at home; base_link: body FRD at CO".into(),
    );
    about
}

fn start_recording(
    context: &Arc<Context>,
    path: &Path,
    about: BTreeMap<String, String>,
) -> Result<McapWriterHandle<BufWriter<File>>, ViewError> {
    let fail = |source| ViewError::Record {
        path: path.into(),
        source,
    };
    let file = File::create(path).map_err(fail)?;
    // Uncompressed chunks: the SDK's compressors are C libraries this build leaves out, and
    // Foxglove and the mcap tools read plain chunks as well.
    let handle = context
        .mcap_writer_with_options(McapWriteOptions::default().compression(None))
        .create(BufWriter::new(file))
        .map_err(|e| fail(std::io::Error::other(e.to_string())))?;
    handle
        .write_metadata("marine-sitl", about)
        .map_err(|e| fail(std::io::Error::other(e.to_string())))?;
    Ok(handle)
}

fn json_channel(
    context: &Arc<Context>,
    topic: &str,
    schema_name: &str,
    schema: serde_json::Value,
) -> Result<Arc<RawChannel>, ViewError> {
    context
        .channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(
            schema_name,
            "jsonschema",
            serde_json::to_vec(&schema).unwrap_or_default(),
        ))
        .build_raw()
        .map_err(|e| ViewError::Channel {
            topic: topic.into(),
            reason: e.to_string(),
        })
}

/// How the view draws a hull (`crate::hull::Hull`: the box, or the cylinder of a torpedo AUV).
impl Hull {
    fn draw(&self, e: &mut fg::SceneEntity) {
        let color = Some(rgba(1.0, 0.8, 0.1, 0.9));
        if self.torpedo {
            // Foxglove's cylinder stands along its z: lay it along x, 90° about y.
            let along_x =
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
            e.cylinders.push(fg::CylinderPrimitive {
                pose: Some(fg::Pose {
                    position: Some(fg_vector(&Vector3::zeros())),
                    orientation: Some(fg_quaternion(&along_x)),
                }),
                // Its own x is the body's −z after the turn, its z the body's x.
                size: Some(fg_vector(&Vector3::new(
                    self.size.z,
                    self.size.y,
                    self.size.x,
                ))),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color,
            });
        } else {
            e.cubes.push(fg::CubePrimitive {
                pose: Some(identity_pose(&Vector3::zeros())),
                size: Some(fg_vector(&self.size)),
                color,
            });
        }
    }
}

/// Metres of arrow per newton: the strongest actuator at full command, at rest, is drawn
/// half the hull's length. Fins push nothing at rest and so do not set the scale.
fn arrow_scale(vehicle: &Vehicle, hull: &Hull) -> f64 {
    let rest = FlowContext {
        velocity_r: Vector3::zeros(),
        rates: Vector3::zeros(),
        water_density: vehicle.environment.water_density,
        voltage: vehicle.voltage(&[0.0; crate::actuators::MAX_ACTUATORS]),
    };
    let strongest = vehicle
        .actuators
        .iter()
        .flat_map(|a| {
            [-1.0, 1.0].map(|c| {
                let w = a.wrench(a.target(c, rest.voltage), &rest);
                Vector3::new(w[0], w[1], w[2]).norm()
            })
        })
        .filter(|f| f.is_finite())
        .fold(0.0, f64::max);
    let strongest = if strongest > 1e-9 { strongest } else { 1.0 };
    0.5 * hull.size.x.max(hull.size.y) / strongest
}

#[derive(serde::Serialize)]
struct StateMsg {
    t: f64,
    x: f64,
    y: f64,
    z: f64,
    phi: f64,
    theta: f64,
    psi: f64,
    u: f64,
    v: f64,
    w: f64,
    p: f64,
    q: f64,
    r: f64,
    depth: f64,
}

#[derive(serde::Serialize)]
struct ActuatorsMsg<'a> {
    t: f64,
    command: Named<'a>,
    state: Named<'a>,
}

/// `{"name": value, …}` without building a map.
struct Named<'a>(&'a [String], &'a [f64]);

impl Serialize for Named<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.0.len()))?;
        for (name, value) in self.0.iter().zip(self.1) {
            map.serialize_entry(name, value)?;
        }
        map.end()
    }
}

#[derive(serde::Serialize)]
struct Xyz {
    x: f64,
    y: f64,
    z: f64,
}

impl From<&Vector3<f64>> for Xyz {
    fn from(v: &Vector3<f64>) -> Self {
        Self {
            x: v.x,
            y: v.y,
            z: v.z,
        }
    }
}

#[derive(serde::Serialize)]
struct SensorsMsg {
    t: f64,
    accel: Xyz,
    gyro: Xyz,
    mag: Xyz,
    pressure_hpa: f64,
    pressure_alt_m: f64,
    temperature_c: f64,
    gps: Option<GpsMsg>,
}

#[derive(serde::Serialize)]
struct GpsMsg {
    t: f64,
    fix: bool,
    lat: Option<f64>,
    lon: Option<f64>,
    alt: Option<f64>,
    vn: Option<f64>,
    ve: Option<f64>,
    vd: Option<f64>,
    eph: Option<f64>,
    epv: Option<f64>,
    satellites: u8,
}

impl From<&HilReadings> for SensorsMsg {
    fn from(r: &HilReadings) -> Self {
        Self {
            t: r.time_us as f64 * 1e-6,
            accel: (&r.accel).into(),
            gyro: (&r.gyro).into(),
            mag: (&r.mag).into(),
            pressure_hpa: r.pressure_hpa,
            pressure_alt_m: r.pressure_alt_m,
            temperature_c: r.temperature_c,
            gps: r.gps.map(|g| {
                let f = g.fix;
                GpsMsg {
                    t: g.time_us as f64 * 1e-6,
                    fix: f.is_some(),
                    lat: f.map(|f| f.position.lat_deg),
                    lon: f.map(|f| f.position.lon_deg),
                    alt: f.map(|f| f.position.alt_m),
                    vn: f.map(|f| f.velocity_ned.x),
                    ve: f.map(|f| f.velocity_ned.y),
                    vd: f.map(|f| f.velocity_ned.z),
                    eph: f.map(|f| f.eph_m),
                    epv: f.map(|f| f.epv_m),
                    satellites: f.map_or(0, |f| f.satellites),
                }
            }),
        }
    }
}

fn number(description: &str) -> serde_json::Value {
    serde_json::json!({"type": "number", "description": description})
}

fn state_schema() -> serde_json::Value {
    let fields = [
        ("t", "simulation time (s)"),
        ("x", "north of home (m, NED)"),
        ("y", "east of home (m, NED)"),
        ("z", "down from the surface (m, NED)"),
        ("phi", "roll (rad, Euler ZYX)"),
        ("theta", "pitch (rad, Euler ZYX)"),
        (
            "psi",
            "heading (rad, Euler ZYX, unwrapped: continuous through turns)",
        ),
        ("u", "surge velocity (m/s, body FRD)"),
        ("v", "sway velocity (m/s, body FRD)"),
        ("w", "heave velocity (m/s, body FRD)"),
        ("p", "roll rate (rad/s, body FRD)"),
        ("q", "pitch rate (rad/s, body FRD)"),
        ("r", "yaw rate (rad/s, body FRD)"),
        ("depth", "depth of CO below the surface (m): z"),
    ];
    let properties: serde_json::Map<String, serde_json::Value> = fields
        .iter()
        .map(|(k, d)| (k.to_string(), number(d)))
        .collect();
    serde_json::json!({
        "title": "marine-sitl state (truth)",
        "type": "object",
        "properties": properties,
        "required": fields.iter().map(|(k, _)| *k).collect::<Vec<_>>(),
    })
}

fn actuators_schema(vehicle: &Vehicle) -> serde_json::Value {
    let by_name = |what: &dyn Fn(&crate::actuators::Actuator) -> String| {
        let properties: serde_json::Map<String, serde_json::Value> = vehicle
            .actuators
            .iter()
            .map(|a| (a.name.clone(), number(&what(a))))
            .collect();
        serde_json::json!({"type": "object", "properties": properties})
    };
    serde_json::json!({
        "title": "marine-sitl actuators",
        "type": "object",
        "properties": {
            "t": number("simulation time (s)"),
            "command": by_name(&|_| "normalised command, −1..1".to_string()),
            "state": by_name(&|a| state_description(a).to_string()),
        },
        "required": ["t", "command", "state"],
    })
}

fn state_description(a: &crate::actuators::Actuator) -> &'static str {
    match &a.kind {
        ActuatorKind::TableThruster(_) => "thrust (N)",
        ActuatorKind::Propeller(p) if (p.to_rev_per_s - 1.0 / 60.0).abs() < 1e-12 => {
            "shaft speed (rpm)"
        }
        ActuatorKind::Propeller(p) if (p.to_rev_per_s - 1.0).abs() < 1e-12 => "shaft speed (rev/s)",
        ActuatorKind::Propeller(_) => "shaft speed (rad/s)",
        ActuatorKind::Fin(_) => "deflection (rad)",
        ActuatorKind::Input => "command as the wheels' controller reads it, −1..1",
    }
}

fn sensors_schema() -> serde_json::Value {
    let xyz = |d: &str| {
        serde_json::json!({"type": "object", "description": d, "properties": {
            "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}})
    };
    let maybe = |d: &str| serde_json::json!({"type": ["number", "null"], "description": d});
    serde_json::json!({
        "title": "marine-sitl HIL sensors (what the autopilot was sent)",
        "type": "object",
        "properties": {
            "t": number("simulation time of the HIL_SENSOR (s)"),
            "accel": xyz("specific force (m/s², body FRD)"),
            "gyro": xyz("angular rate (rad/s, body FRD)"),
            "mag": xyz("magnetic field (gauss, body FRD)"),
            "pressure_hpa": number("absolute pressure (hPa)"),
            "pressure_alt_m": number("pressure altitude (m)"),
            "temperature_c": number("temperature (°C)"),
            "gps": {"type": ["object", "null"], "description": "the last HIL_GPS", "properties": {
                "t": number("simulation time of the HIL_GPS (s)"),
                "fix": {"type": "boolean", "description": "3-D fix (false: none, under water)"},
                "lat": maybe("latitude (deg)"),
                "lon": maybe("longitude (deg)"),
                "alt": maybe("altitude (m)"),
                "vn": maybe("velocity north (m/s)"),
                "ve": maybe("velocity east (m/s)"),
                "vd": maybe("velocity down (m/s)"),
                "eph": maybe("horizontal error, 1σ (m)"),
                "epv": maybe("vertical error, 1σ (m)"),
                "satellites": {"type": "integer"},
            }},
        },
        "required": ["t", "accel", "gyro", "mag", "pressure_hpa", "gps"],
    })
}

/// The tether as a line strip through its nodes, each point coloured by the tension there
/// (the mean of the segments on either side): blue slack, through green, to red at a strain
/// of 0.1 % (EA/1000), a taut tether's.
fn tether_line(t: &crate::tether_run::TetherRun) -> fg::LinePrimitive {
    let taut = t.tether().props.ea * 1e-3;
    let tensions = t.tensions();
    let n = tensions.len();
    let colors = (0..=n)
        .map(|i| {
            let here = match i {
                0 => tensions[0],
                i if i == n => tensions[n - 1],
                i => 0.5 * (tensions[i - 1] + tensions[i]),
            };
            let x = (here / taut).clamp(0.0, 1.0);
            // Blue (0) → green (½) → red (1).
            let (r, g, b) = if x < 0.5 {
                (0.0, 2.0 * x, 1.0 - 2.0 * x)
            } else {
                (2.0 * x - 1.0, 2.0 - 2.0 * x, 0.0)
            };
            rgba(0.2 + 0.8 * r, 0.2 + 0.8 * g, 0.2 + 0.8 * b, 1.0)
        })
        .collect();
    fg::LinePrimitive {
        r#type: fg::line_primitive::Type::LineStrip as i32,
        pose: Some(identity_pose(&Vector3::zeros())),
        thickness: 3.0,
        scale_invariant: true,
        points: t.nodes().iter().map(fg_point).collect(),
        colors,
        ..Default::default()
    }
}

fn timestamp(ns: u64) -> fg::Timestamp {
    fg::Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn fg_vector(v: &Vector3<f64>) -> fg::Vector3 {
    fg::Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn fg_point(v: &Vector3<f64>) -> fg::Point3 {
    fg::Point3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn fg_quaternion(q: &UnitQuaternion<f64>) -> fg::Quaternion {
    fg::Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

fn identity_pose(position: &Vector3<f64>) -> fg::Pose {
    fg::Pose {
        position: Some(fg_vector(position)),
        orientation: Some(fg_quaternion(&UnitQuaternion::identity())),
    }
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> fg::Color {
    fg::Color { r, g, b, a }
}
