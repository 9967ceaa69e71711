//! The MAVLink HIL protocol as PX4 (SITL and HITL) and MAVLink scripts use it
//! (PROTOCOLS.md §2), without any I/O: bytes in, bytes out, the simulation in between.
//!
//! Out: HIL_SENSOR every sensor step (4 ms; accel and gyro always, mag at 100 Hz, baro at
//! 50 Hz, `fields_updated` exactly per group), HIL_GPS at 5 Hz (no fix under water),
//! HIL_STATE_QUATERNION at the rate asked (default 50 Hz), ODOMETRY for underwater vehicles
//! (the truth at 50 Hz, or the DVL's reports when the vehicle file has `[sensors.dvl]`),
//! DISTANCE_SENSOR, SCALED_PRESSURE2 and a HEARTBEAT. In: HIL_ACTUATOR_CONTROLS,
//! SERVO_OUTPUT_RAW, SET_MESSAGE_INTERVAL (answered with COMMAND_ACK), HEARTBEAT.
//!
//! Sensor faults (`gps:loss`, `compass:bias`, … see [`crate::faults`]) and link faults
//! (`link:drop`, `link:latency`) of the simulation's timeline act here, at each step's time.

use super::channels::{apply_pwm, PwmMapKind};
use super::mavlink_codec::{sign_endpoint, FrameError, MavDecoder, MavEncoder};
use super::ranging::downward_range;
use super::signing::{LinkSigning, Refusals};
use crate::config::schema::VehicleKind;
use crate::faults::LinkImpairment;
use crate::sensors::{DvlPing, DvlReport, Every, GpsFix, SensorSuite};
use crate::sim::{Kinematics, Simulation};
use mavlink::dialects::ardupilotmega::*;
use nalgebra::Vector3;

/// HIL_SENSOR period: PX4's clock advances by this much per message.
pub const SENSOR_STEP_US: u64 = 4000;

// fields_updated groups (a group counts only with all its bits).
const FIELDS_ACCEL: u32 = 0x7;
const FIELDS_GYRO: u32 = 0x38;
const FIELDS_MAG: u32 = 0x1C0;
const FIELDS_BARO: u32 = 0x200 | 0x800 | 0x1000;

/// What the session has seen and done, for the status line and tests.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HilStats {
    pub sensor_messages: u64,
    pub actuator_messages: u64,
    pub servo_messages: u64,
    pub messages_in: u64,
    pub malformed: u64,
    pub lockstep_timeouts: u64,
    /// Sensor sets (one step's messages) lost to a `link:drop` fault.
    pub sensor_sets_dropped: u64,
    /// Times the autopilot fell silent for longer than the autopilot timeout, with the
    /// actuators then set neutral.
    pub autopilot_timeouts: u64,
    pub last_error: Option<String>,
    pub peer_system: Option<u32>,
}

/// What the last HIL_SENSOR and HIL_GPS carried, in SI units (sent as f32 and protocol
/// units): for what shows a run, which should see what the autopilot saw.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HilReadings {
    /// Simulation time of the last HIL_SENSOR (µs); 0 before the first.
    pub time_us: u64,
    /// Specific force (m/s²) and rates (rad/s), body FRD, with noise and bias.
    pub accel: Vector3<f64>,
    pub gyro: Vector3<f64>,
    /// Magnetic field (gauss), body FRD, as last sampled (100 Hz).
    pub mag: Vector3<f64>,
    /// Barometer as last sampled (50 Hz): absolute pressure (hPa), pressure altitude (m), °C.
    pub pressure_hpa: f64,
    pub pressure_alt_m: f64,
    pub temperature_c: f64,
    /// The last HIL_GPS, if one was sent.
    pub gps: Option<GpsSent>,
}

/// One HIL_GPS: its simulation time and the fix, or none (fix type 1: under water).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsSent {
    pub time_us: u64,
    pub fix: Option<GpsFix>,
}

pub struct HilSession {
    encoder: MavEncoder,
    decoder: MavDecoder,
    pub sensors: SensorSuite,
    out: Vec<u8>,
    mag: Every,
    baro: Every,
    gps: Every,
    state_quaternion: Every,
    odometry: Every,
    distance: Every,
    pressure: Every,
    heartbeat: Every,
    last_mag: Vector3<f64>,
    last_baro: (f64, f64, f64),
    readings: HilReadings,
    /// UTC (µs since the Unix epoch) at simulation time 0, for HIL_GPS.
    utc_at_zero_us: u64,
    mav_type: MavType,
    /// Latest HIL_ACTUATOR_CONTROLS said armed (`mode & 128`).
    pub armed: bool,
    /// Latest HIL_ACTUATOR_CONTROLS asked for lockstep (`flags & 1`).
    pub lockstep_requested: bool,
    /// An actuator message (HIL_ACTUATOR_CONTROLS or SERVO_OUTPUT_RAW) has arrived since the
    /// peer connected: until then the simulation runs free.
    pub got_actuators: bool,
    pub stats: HilStats,
    /// A copy of the bytes sent and received, for a telemetry log (`--tlog`); `None`
    /// unless asked for, so that nothing is copied otherwise.
    pub tap: Option<Tap>,
    /// Link faults: drop draws and the history latency reads from.
    impairment: LinkImpairment,
}

/// The bytes a session sent and received since its owner last took them.
#[derive(Debug, Default)]
pub struct Tap {
    pub sent: Vec<u8>,
    pub received: Vec<u8>,
}

impl HilSession {
    pub fn new(sensors: SensorSuite, kind: VehicleKind, utc_at_zero_us: u64) -> Self {
        let submerged = kind == VehicleKind::Submerged;
        let has_dvl = sensors.dvl.is_some();
        Self {
            encoder: MavEncoder::new(1, 51),
            decoder: MavDecoder::new(),
            sensors,
            out: Vec::with_capacity(1024),
            mag: Every::new(10_000),
            baro: Every::new(20_000),
            gps: Every::new(200_000),
            state_quaternion: Every::new(20_000),
            // PX4's UUV airframes navigate on external vision: ODOMETRY for what dives —
            // the truth, as a tank's motion capture would give it, unless the vehicle has a
            // DVL, whose reports then are the ODOMETRY (see `dvl_odometry_message`).
            odometry: Every::new(if submerged && !has_dvl { 20_000 } else { 0 }),
            distance: Every::new(50_000),
            pressure: Every::new(100_000),
            heartbeat: Every::new(1_000_000),
            last_mag: Vector3::zeros(),
            last_baro: (1013.25, 0.0, 15.0),
            readings: HilReadings::default(),
            utc_at_zero_us,
            mav_type: match kind {
                VehicleKind::Submerged => MavType::MAV_TYPE_SUBMARINE,
                VehicleKind::Surface => MavType::MAV_TYPE_SURFACE_BOAT,
                VehicleKind::Ground => MavType::MAV_TYPE_GROUND_ROVER,
            },
            armed: false,
            lockstep_requested: false,
            got_actuators: false,
            stats: HilStats::default(),
            tap: None,
            impairment: LinkImpairment::default(),
        }
    }

    /// Signs what the session sends and takes only frames signed with the same key
    /// (`None`: unsigned, as without a key).
    pub fn sign_with(&mut self, signing: Option<std::sync::Arc<LinkSigning>>) {
        sign_endpoint(&mut self.encoder, &mut self.decoder, signing);
    }

    /// What a signed session refused (`None` without a key).
    pub fn refused(&self) -> Option<&Refusals> {
        self.decoder.refused()
    }

    /// A (re)connected peer: free-run again until its first actuator message, every stream
    /// due at once, a fresh decoder (its signature checks kept: a replay after a reconnection
    /// is still a replay).
    pub fn on_connect(&mut self) {
        self.got_actuators = false;
        self.lockstep_requested = false;
        self.armed = false;
        self.decoder.reset();
        for e in [
            &mut self.mag,
            &mut self.baro,
            &mut self.gps,
            &mut self.state_quaternion,
            &mut self.odometry,
            &mut self.distance,
            &mut self.pressure,
            &mut self.heartbeat,
        ] {
            e.restart();
        }
    }

    /// Feeds received bytes; applies what they ask. Returns the number of actuator messages
    /// (HIL_ACTUATOR_CONTROLS or SERVO_OUTPUT_RAW) among them. Replies (COMMAND_ACK) are
    /// queued for the next [`HilSession::emit`].
    pub fn receive(&mut self, bytes: &[u8], sim: &mut Simulation) -> usize {
        if let Some(tap) = self.tap.as_mut() {
            tap.received.extend_from_slice(bytes);
        }
        self.decoder.push(bytes);
        let mut actuators = 0;
        while let Some(item) = self.decoder.next_message() {
            match item {
                // Counted by the decoder, by reason.
                Err(FrameError::Refused(_)) => {}
                Err(e) => {
                    self.stats.malformed += 1;
                    self.stats.last_error = Some(e.to_string());
                }
                Ok((header, msg)) => {
                    self.stats.messages_in += 1;
                    if self.handle(header.system_id, msg, sim) {
                        actuators += 1;
                    }
                }
            }
        }
        actuators
    }

    fn handle(&mut self, system: u32, msg: MavMessage, sim: &mut Simulation) -> bool {
        match msg {
            MavMessage::HEARTBEAT(_) => {
                self.stats.peer_system = Some(system);
                false
            }
            MavMessage::HIL_ACTUATOR_CONTROLS(m) => {
                self.stats.actuator_messages += 1;
                self.armed = m.mode.bits() & 128 != 0;
                self.lockstep_requested = m.flags.bits() & 1 != 0;
                self.got_actuators = true;
                apply_controls(sim, &m.controls);
                true
            }
            MavMessage::SERVO_OUTPUT_RAW(m) => {
                self.stats.servo_messages += 1;
                self.got_actuators = true;
                let pwm = [
                    m.servo1_raw,
                    m.servo2_raw,
                    m.servo3_raw,
                    m.servo4_raw,
                    m.servo5_raw,
                    m.servo6_raw,
                    m.servo7_raw,
                    m.servo8_raw,
                    m.servo9_raw,
                    m.servo10_raw,
                    m.servo11_raw,
                    m.servo12_raw,
                    m.servo13_raw,
                    m.servo14_raw,
                    m.servo15_raw,
                    m.servo16_raw,
                ];
                // port 0 carries channels 1–16, port 1 channels 17–32.
                let first = 1 + 16 * usize::from(m.port);
                apply_pwm(sim, PwmMapKind::MavlinkPwm, first, &pwm);
                true
            }
            MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let target = match c.param1 as u32 {
                    115 => Some(&mut self.state_quaternion),
                    331 => Some(&mut self.odometry),
                    113 => Some(&mut self.gps),
                    132 => Some(&mut self.distance),
                    137 => Some(&mut self.pressure),
                    0 => Some(&mut self.heartbeat),
                    _ => None,
                };
                let result = match target {
                    Some(e) => {
                        e.set(c.param2);
                        MavResult::MAV_RESULT_ACCEPTED
                    }
                    None => MavResult::MAV_RESULT_UNSUPPORTED,
                };
                let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                    command: c.command,
                    result,
                    target_system: system as u8,
                    target_component: 0,
                    ..Default::default()
                });
                self.encoder.encode(&ack, &mut self.out);
                false
            }
            _ => false,
        }
    }

    /// Encodes everything due at the simulation's current time: always a HIL_SENSOR, and
    /// whichever other streams are due. The returned bytes stay valid until the next call.
    ///
    /// Under the simulation's faults: the sensor faults in force shape the readings, a
    /// latency makes them of the vehicle as it was that long ago (the time stamps stay now:
    /// see [`LinkImpairment`]), and a drop loses this step's messages (replies to commands
    /// queued since the last call are still sent).
    pub fn emit(&mut self, sim: &Simulation) -> &[u8] {
        let plan = sim.faults();
        let k = self.impairment.delayed(sim.kinematics(), plan);
        let t = sim.time_us;
        let dt = SENSOR_STEP_US as f64 * 1e-6;
        self.sensors.faults = plan.sensors();
        let replies_end = self.out.len();

        let imu = self.sensors.imu(&k, dt);
        let mut fields = FIELDS_ACCEL | FIELDS_GYRO;
        if self.mag.due(t) {
            self.last_mag = self.sensors.magnetometer(&k);
            fields |= FIELDS_MAG;
        }
        if self.baro.due(t) {
            let b = self.sensors.barometer(&k);
            self.last_baro = (
                b.pressure_pa / 100.0,
                b.pressure_altitude_m,
                b.temperature_c,
            );
            fields |= FIELDS_BARO;
        }
        let sensor = MavMessage::HIL_SENSOR(HIL_SENSOR_DATA {
            time_usec: t,
            xacc: imu.accel.x as f32,
            yacc: imu.accel.y as f32,
            zacc: imu.accel.z as f32,
            xgyro: imu.gyro.x as f32,
            ygyro: imu.gyro.y as f32,
            zgyro: imu.gyro.z as f32,
            xmag: self.last_mag.x as f32,
            ymag: self.last_mag.y as f32,
            zmag: self.last_mag.z as f32,
            abs_pressure: self.last_baro.0 as f32,
            diff_pressure: 0.0,
            pressure_alt: self.last_baro.1 as f32,
            temperature: self.last_baro.2 as f32,
            fields_updated: HilSensorUpdatedFlags::from_bits_truncate(fields),
            ..Default::default()
        });
        self.encoder.encode(&sensor, &mut self.out);
        self.stats.sensor_messages += 1;
        self.readings = HilReadings {
            time_us: t,
            accel: imu.accel,
            gyro: imu.gyro,
            mag: self.last_mag,
            pressure_hpa: self.last_baro.0,
            pressure_alt_m: self.last_baro.1,
            temperature_c: self.last_baro.2,
            gps: self.readings.gps,
        };

        if self.gps.due(t) {
            let msg = self.gps_message(&k, t);
            self.encoder.encode(&msg, &mut self.out);
        }
        if self.state_quaternion.due(t) {
            let msg = self.state_quaternion_message(&k);
            self.encoder.encode(&msg, &mut self.out);
        }
        if self.odometry.due(t) {
            let msg = odometry_message(&k);
            self.encoder.encode(&msg, &mut self.out);
        }
        if let Some(DvlPing::Lock(r)) = self.sensors.dvl.as_mut().and_then(|d| d.poll(&k)) {
            let msg = dvl_odometry_message(&r);
            self.encoder.encode(&msg, &mut self.out);
        }
        if self.distance.due(t) {
            let range = downward_range(&k, sim.vehicle.floor_z(), 50.0)
                .filter(|_| !self.sensors.faults.rangefinder_off);
            let msg = MavMessage::DISTANCE_SENSOR(DISTANCE_SENSOR_DATA {
                time_boot_ms: (t / 1000) as u32,
                min_distance: 20,
                max_distance: 5000,
                current_distance: range.map_or(5001, |r| (r * 100.0).round() as u16),
                mavtype: MavDistanceSensor::MAV_DISTANCE_SENSOR_ULTRASOUND,
                id: 0,
                orientation: MavSensorOrientation::MAV_SENSOR_ROTATION_PITCH_270,
                covariance: 1,
                ..Default::default()
            });
            self.encoder.encode(&msg, &mut self.out);
        }
        if self.pressure.due(t) {
            // The depth sensor, as ArduSub shows it to a ground station (instance 2).
            let b = self.sensors.barometer(&k);
            let msg = MavMessage::SCALED_PRESSURE2(SCALED_PRESSURE2_DATA {
                time_boot_ms: (t / 1000) as u32,
                press_abs: (b.pressure_pa / 100.0) as f32,
                press_diff: 0.0,
                temperature: (b.temperature_c * 100.0).round() as i16,
                ..Default::default()
            });
            self.encoder.encode(&msg, &mut self.out);
        }
        if self.heartbeat.due(t) {
            let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: self.mav_type,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            });
            self.encoder.encode(&msg, &mut self.out);
        }
        if self.impairment.drop_now(plan) {
            self.out.truncate(replies_end);
            self.stats.sensor_sets_dropped += 1;
        }
        &self.out
    }

    /// What the last HIL_SENSOR and HIL_GPS carried.
    pub fn readings(&self) -> &HilReadings {
        &self.readings
    }

    /// Clears the output buffer once its bytes have been sent.
    pub fn sent(&mut self) {
        if let Some(tap) = self.tap.as_mut() {
            tap.sent.extend_from_slice(&self.out);
        }
        self.out.clear();
    }

    fn gps_message(&mut self, k: &Kinematics, t: u64) -> MavMessage {
        let time_usec = self.utc_at_zero_us + t;
        let fix = self.sensors.gps(k);
        self.readings.gps = Some(GpsSent { time_us: t, fix });
        match fix {
            Some(fix) => {
                let v = fix.velocity_ned;
                let ground = v.xy().norm();
                let cog = if ground > 0.05 {
                    (v.y.atan2(v.x).to_degrees().rem_euclid(360.0) * 100.0).round() as u16 % 36000
                } else {
                    u16::MAX
                };
                MavMessage::HIL_GPS(HIL_GPS_DATA {
                    time_usec,
                    lat: (fix.position.lat_deg * 1e7).round() as i32,
                    lon: (fix.position.lon_deg * 1e7).round() as i32,
                    alt: (fix.position.alt_m * 1000.0).round() as i32,
                    // PX4 reads eph/epv as centimetres of error.
                    eph: (fix.eph_m * 100.0).round().min(65534.0) as u16,
                    epv: (fix.epv_m * 100.0).round().min(65534.0) as u16,
                    vel: (ground * 100.0).round().min(65534.0) as u16,
                    vn: cm_s(v.x),
                    ve: cm_s(v.y),
                    vd: cm_s(v.z),
                    cog,
                    fix_type: 3,
                    satellites_visible: fix.satellites,
                    ..Default::default()
                })
            }
            // Under water: no fix, no position.
            None => MavMessage::HIL_GPS(HIL_GPS_DATA {
                time_usec,
                eph: u16::MAX,
                epv: u16::MAX,
                vel: u16::MAX,
                cog: u16::MAX,
                fix_type: 1,
                satellites_visible: 0,
                ..Default::default()
            }),
        }
    }

    fn state_quaternion_message(&self, k: &Kinematics) -> MavMessage {
        let geo = self.sensors.frame().ned_to_geo(&k.position_ned);
        let q = k.attitude.quaternion();
        let acc = |a: f64| (a * 1000.0).round().clamp(-32767.0, 32767.0) as i16;
        let speed = (k.velocity_body.norm() * 100.0).round().min(65534.0) as u16;
        MavMessage::HIL_STATE_QUATERNION(HIL_STATE_QUATERNION_DATA {
            time_usec: k.time_us,
            attitude_quaternion: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
            rollspeed: k.rates_body.x as f32,
            pitchspeed: k.rates_body.y as f32,
            yawspeed: k.rates_body.z as f32,
            lat: (geo.lat_deg * 1e7).round() as i32,
            lon: (geo.lon_deg * 1e7).round() as i32,
            alt: (geo.alt_m * 1000.0).round() as i32,
            vx: cm_s(k.velocity_ned.x),
            vy: cm_s(k.velocity_ned.y),
            vz: cm_s(k.velocity_ned.z),
            ind_airspeed: speed,
            true_airspeed: speed,
            // m/s² × 1000, as every implementation sends it (the spec says mG).
            xacc: acc(k.specific_force_body.x),
            yacc: acc(k.specific_force_body.y),
            zacc: acc(k.specific_force_body.z),
        })
    }
}

/// A speed in the cm/s of MAVLink's integer fields, saturated.
pub(crate) fn cm_s(v: f64) -> i16 {
    (v * 100.0).round().clamp(-32767.0, 32767.0) as i16
}

/// ODOMETRY in the local NED frame, velocity and rates in body FRD, small known covariances.
fn odometry_message(k: &Kinematics) -> MavMessage {
    let q = k.attitude.quaternion();
    let mut pose = [0.0f32; 21];
    let mut vel = [0.0f32; 21];
    // Diagonal of the upper-triangular 6×6: indices 0, 6, 11, 15, 18, 20.
    for (i, d) in [0usize, 6, 11, 15, 18, 20].iter().enumerate() {
        pose[*d] = if i < 3 { 1e-4 } else { 1e-5 };
        vel[*d] = if i < 3 { 1e-4 } else { 1e-5 };
    }
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: k.time_us,
        x: k.position_ned.x as f32,
        y: k.position_ned.y as f32,
        z: k.position_ned.z as f32,
        q: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
        vx: k.velocity_body.x as f32,
        vy: k.velocity_body.y as f32,
        vz: k.velocity_body.z as f32,
        rollspeed: k.rates_body.x as f32,
        pitchspeed: k.rates_body.y as f32,
        yawspeed: k.rates_body.z as f32,
        pose_covariance: pose,
        velocity_covariance: vel,
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 0,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_VISION,
        quality: 100,
    })
}

/// A DVL's report as ODOMETRY: velocity over the ground in body FRD with its variance, and
/// nothing else (position, attitude and rates NaN: PX4 takes only what is finite). Sent only
/// with bottom lock, at the DVL's rate, as a DVL driver for PX4 would.
fn dvl_odometry_message(r: &DvlReport) -> MavMessage {
    let nan = f32::NAN;
    let variance = (r.fom_m_s * r.fom_m_s).max(1e-6) as f32;
    let mut velocity_covariance = [nan; 21];
    for d in [0usize, 6, 11] {
        velocity_covariance[d] = variance;
    }
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: r.time_us,
        x: nan,
        y: nan,
        z: nan,
        q: [nan; 4],
        vx: r.velocity.x as f32,
        vy: r.velocity.y as f32,
        vz: r.velocity.z as f32,
        rollspeed: nan,
        pitchspeed: nan,
        yawspeed: nan,
        pose_covariance: [nan; 21],
        velocity_covariance,
        frame_id: MavFrame::MAV_FRAME_LOCAL_FRD,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 0,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_VISION,
        quality: r.confidence_percent().round() as i8,
    })
}

/// HIL_ACTUATOR_CONTROLS `controls[i]` → actuators through the `[px4]` map, or, without one,
/// control i to actuator i in file order.
fn apply_controls(sim: &mut Simulation, controls: &[f32; 16]) {
    if sim.vehicle.px4_controls.is_empty() {
        let n = sim.vehicle.actuators.len().min(16);
        for (i, c) in controls.iter().enumerate().take(n) {
            sim.set_command(i, f64::from(*c));
        }
        return;
    }
    for i in 0..sim.vehicle.px4_controls.len() {
        let m = &sim.vehicle.px4_controls[i];
        let value = f64::from(controls[m.index]);
        let (actuator, command) = (m.actuator, if m.reversed { -value } else { value });
        sim.set_command(actuator, command);
    }
}
