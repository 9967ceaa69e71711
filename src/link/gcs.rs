//! The simulator as its own vehicle on a ground station (`run --gcs ADDR`): the truth, beside
//! what the autopilot believes, without I/O.
//!
//! QGroundControl makes a vehicle of a HEARTBEAT from component 1 (MAV_COMP_ID_AUTOPILOT1)
//! of a nonzero system whose MAV_TYPE is not a GCS, onboard controller, gimbal or ADS-B
//! (MultiVehicleManager::_vehicleHeartbeatInfo); MAV_AUTOPILOT_GENERIC gets its generic
//! firmware plugin. On a new vehicle it asks for AUTOPILOT_VERSION and PROTOCOL_VERSION
//! (MAV_CMD_REQUEST_MESSAGE), the parameters (PARAM_REQUEST_LIST) and the mission, fence and
//! rally lists (MISSION_REQUEST_LIST); each gets an answer here, so it shows the vehicle
//! without timeouts. MAVProxy first tries the parameters over MAVLink FTP: refused at once
//! (the view has no files), it lists them the plain way. Everything else is acknowledged as
//! unsupported. The view is read-only:
//! a parameter write is answered with the value unchanged, an upload with MISSION_ACK
//! UNSUPPORTED, a command (arm, mode) with MAV_RESULT_UNSUPPORTED.
//!
//! Its streams run on the wall clock (about 10 Hz whatever the speed-up: a ground station
//! draws at its own pace), stamped with the simulation's time.

use super::hil::cm_s;
use super::mavlink_codec::{sign_endpoint, FrameError, MavDecoder, MavEncoder};
use super::signing::{LinkSigning, Refusals};
use crate::config::schema::VehicleKind;
use crate::math::LocalFrame;
use crate::sensors::Every;
use crate::sim::Simulation;
use crate::vehicle::ChannelMap;
use mavlink::dialects::ardupilotmega::*;
use mavlink::MavHeader;

/// The view's system id unless `--gcs-sysid` says otherwise: far from the autopilots' 1.
pub const DEFAULT_SYSTEM_ID: u8 = 250;
/// QGroundControl only makes vehicles of the autopilot component.
const COMPONENT_ID: u8 = 1;
/// Position, attitude, HUD, pressure and servos: every 100 ms of wall time.
pub const STREAM_PERIOD_US: u64 = 100_000;
const HEARTBEAT_PERIOD_US: u64 = 1_000_000;
/// MAV_CMD_REQUEST_MESSAGE's param1 for AUTOPILOT_VERSION.
const AUTOPILOT_VERSION_ID: u32 = 148;

/// The read-only parameters a ground station lists: what the view is (all floats, as
/// MAVLink parameters are).
const PARAMS: [&str; 3] = ["MS_SYSID", "MS_DT_US", "MS_ACTUATORS"];

/// What the view received and answered.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct GcsStats {
    pub received: u64,
    pub malformed: u64,
    pub commands: u64,
    pub param_requests: u64,
    pub mission_requests: u64,
    /// Messages sent.
    pub sent: u64,
}

pub struct GcsView {
    encoder: MavEncoder,
    decoder: MavDecoder,
    system_id: u8,
    frame: LocalFrame,
    mav_type: MavType,
    /// On the wall clock (µs since the view started), not the simulation's.
    stream: Every,
    heartbeat: Every,
    /// Answers to requests, sent with the next [`GcsView::emit`].
    replies: Vec<u8>,
    pub stats: GcsStats,
}

impl GcsView {
    pub fn new(sim: &Simulation, system_id: u8) -> Self {
        let mav_type = match sim.vehicle.kind {
            VehicleKind::Submerged => MavType::MAV_TYPE_SUBMARINE,
            VehicleKind::Surface => MavType::MAV_TYPE_SURFACE_BOAT,
            VehicleKind::Ground => MavType::MAV_TYPE_GROUND_ROVER,
        };
        Self {
            encoder: MavEncoder::new(system_id, COMPONENT_ID),
            decoder: MavDecoder::new(),
            system_id,
            frame: LocalFrame::new(sim.vehicle.home),
            mav_type,
            stream: Every::new(STREAM_PERIOD_US),
            heartbeat: Every::new(HEARTBEAT_PERIOD_US),
            replies: Vec::with_capacity(1024),
            stats: GcsStats::default(),
        }
    }

    /// Signs the view's frames and answers only ground stations that sign with the same key
    /// (`None`: unsigned).
    pub fn sign_with(&mut self, signing: Option<std::sync::Arc<LinkSigning>>) {
        sign_endpoint(&mut self.encoder, &mut self.decoder, signing);
    }

    /// What a signed view refused (`None` without a key).
    pub fn refused(&self) -> Option<&Refusals> {
        self.decoder.refused()
    }

    pub fn system_id(&self) -> u8 {
        self.system_id
    }

    /// Appends to `out` what is due at this wall-clock time (µs since the view started):
    /// the answers to what was received, and the streams when their period has passed, with
    /// the simulation's state now.
    pub fn emit(&mut self, sim: &Simulation, wall_us: u64, out: &mut Vec<u8>) {
        out.append(&mut self.replies);
        if self.heartbeat.due(wall_us) {
            let msg = self.heartbeat();
            self.encode(&msg, out);
        }
        if self.stream.due(wall_us) {
            for msg in self.streams(sim) {
                self.encode(&msg, out);
            }
        }
    }

    /// Feeds what ground stations sent; the answers go out with the next [`GcsView::emit`].
    pub fn receive(&mut self, bytes: &[u8], sim: &Simulation) {
        self.decoder.push(bytes);
        while let Some(next) = self.decoder.next_message() {
            match next {
                Ok((header, msg)) => {
                    self.stats.received += 1;
                    self.answer(&header, &msg, sim);
                }
                // Counted by the decoder, by reason.
                Err(FrameError::Refused(_)) => {}
                Err(_) => self.stats.malformed += 1,
            }
        }
    }

    fn encode(&mut self, msg: &MavMessage, out: &mut Vec<u8>) {
        self.encoder.encode(msg, out);
        self.stats.sent += 1;
    }

    /// Queues an answer.
    fn push(&mut self, msg: &MavMessage) {
        self.encoder.encode(msg, &mut self.replies);
        self.stats.sent += 1;
    }

    fn heartbeat(&self) -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: self.mav_type,
            autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
            // Never armed: the view has no controls of its own.
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    /// The truth as a vehicle reports itself.
    fn streams(&self, sim: &Simulation) -> [MavMessage; 5] {
        let k = sim.kinematics();
        let t_ms = (k.time_us / 1000) as u32;
        let geo = self.frame.ned_to_geo(&k.position_ned);
        let e = k.euler;
        let heading_deg = e.yaw.to_degrees().rem_euclid(360.0);
        let v = k.velocity_ned;
        let ground_speed = v.xy().norm();
        // Speed through the water: what a boat's log (or an ROV's DVL-less autopilot) calls
        // its airspeed.
        let through_water = (v - sim.vehicle.environment.current_ned).xy().norm();
        let env = &sim.vehicle.environment;
        let pressure_pa = env.pressure_at(k.position_ned.z);
        let temperature_c = if k.position_ned.z >= 0.0 {
            env.water_temperature_c
        } else {
            env.air_temperature_c
        };
        [
            MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                time_boot_ms: t_ms,
                lat: (geo.lat_deg * 1e7).round() as i32,
                lon: (geo.lon_deg * 1e7).round() as i32,
                alt: (geo.alt_m * 1000.0).round() as i32,
                // Depth as negative altitude above home, as ArduSub reports it.
                relative_alt: (-k.position_ned.z * 1000.0).round() as i32,
                vx: cm_s(v.x),
                vy: cm_s(v.y),
                vz: cm_s(v.z),
                hdg: (heading_deg * 100.0).round() as u16 % 36000,
            }),
            MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: t_ms,
                roll: e.roll as f32,
                pitch: e.pitch as f32,
                yaw: e.yaw as f32,
                rollspeed: k.rates_body.x as f32,
                pitchspeed: k.rates_body.y as f32,
                yawspeed: k.rates_body.z as f32,
            }),
            MavMessage::VFR_HUD(VFR_HUD_DATA {
                airspeed: through_water as f32,
                groundspeed: ground_speed as f32,
                alt: -k.position_ned.z as f32,
                climb: -v.z as f32,
                heading: heading_deg.round() as i16 % 360,
                throttle: 0,
            }),
            MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA {
                time_boot_ms: t_ms,
                press_abs: (pressure_pa / 100.0) as f32,
                press_diff: 0.0,
                temperature: (temperature_c * 100.0).round() as i16,
                ..Default::default()
            }),
            servo_output_raw(sim, k.time_us),
        ]
    }

    fn answer(&mut self, header: &MavHeader, msg: &MavMessage, sim: &Simulation) {
        let ours = |target: u8| target == 0 || target == self.system_id;
        match msg {
            MavMessage::COMMAND_LONG(c) if ours(c.target_system) => {
                self.stats.commands += 1;
                self.command(header, c);
            }
            MavMessage::PARAM_REQUEST_LIST(p) if ours(p.target_system) => {
                self.stats.param_requests += 1;
                for i in 0..PARAMS.len() {
                    let m = self.param_value(i, sim);
                    self.push(&m);
                }
            }
            MavMessage::PARAM_REQUEST_READ(p) if ours(p.target_system) => {
                self.stats.param_requests += 1;
                let id = param_name(&p.param_id[..]);
                let index = if p.param_index >= 0 {
                    Some(p.param_index as usize).filter(|&i| i < PARAMS.len())
                } else {
                    PARAMS.iter().position(|n| *n == id)
                };
                if let Some(i) = index {
                    let m = self.param_value(i, sim);
                    self.push(&m);
                }
            }
            // Read-only: the answer to a write is the value as it stays.
            MavMessage::PARAM_SET(p) if ours(p.target_system) => {
                let id = param_name(&p.param_id[..]);
                if let Some(i) = PARAMS.iter().position(|n| *n == id) {
                    let m = self.param_value(i, sim);
                    self.push(&m);
                }
            }
            MavMessage::MISSION_REQUEST_LIST(r) if ours(r.target_system) => {
                self.stats.mission_requests += 1;
                let m = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                    count: 0,
                    target_system: header.system_id as u8,
                    target_component: header.component_id,
                    mission_type: r.mission_type,
                    ..Default::default()
                });
                self.push(&m);
            }
            MavMessage::FILE_TRANSFER_PROTOCOL(f) if ours(f.target_system) => {
                let m = ftp_answer(header, f);
                self.push(&m);
            }
            MavMessage::MISSION_COUNT(c) if ours(c.target_system) => {
                let m = MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                    target_system: header.system_id as u8,
                    target_component: header.component_id,
                    mavtype: MavMissionResult::MAV_MISSION_UNSUPPORTED,
                    mission_type: c.mission_type,
                    ..Default::default()
                });
                self.push(&m);
            }
            _ => {}
        }
    }

    fn command(&mut self, header: &MavHeader, c: &COMMAND_LONG_DATA) {
        let requested = |id: u32| c.param1 as u32 == id;
        let result = match c.command {
            // The old way of asking (QGroundControl before 4.x, MAVProxy).
            #[allow(deprecated)]
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                let m = self.autopilot_version();
                self.push(&m);
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE if requested(AUTOPILOT_VERSION_ID) => {
                let m = self.autopilot_version();
                self.push(&m);
                MavResult::MAV_RESULT_ACCEPTED
            }
            // PROTOCOL_VERSION (deprecated) and the rest: QGroundControl takes UNSUPPORTED
            // as an answer and carries on (on MAVLink 2, which it sees we speak).
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        };
        let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: c.command,
            result,
            target_system: header.system_id as u8,
            target_component: header.component_id,
            ..Default::default()
        });
        self.push(&ack);
    }

    fn autopilot_version(&self) -> MavMessage {
        MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
            capabilities: MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT,
            flight_sw_version: version_word(),
            uid: u64::from(self.system_id),
            ..Default::default()
        })
    }

    fn param_value(&self, index: usize, sim: &Simulation) -> MavMessage {
        let value = match index {
            0 => f32::from(self.system_id),
            1 => sim.dt_us as f32,
            _ => sim.vehicle.actuators.len() as f32,
        };
        MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: value,
            param_count: PARAMS.len() as u16,
            param_index: index as u16,
            param_id: PARAMS[index].into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    }
}

/// MAVLink FTP opcodes and errors (the FTP microservice's header: seq u16, session, opcode,
/// size, req_opcode, burst_complete, padding, offset u32, then the data).
const FTP_TERMINATE_SESSION: u8 = 1;
const FTP_RESET_SESSIONS: u8 = 2;
const FTP_READ_FILE: u8 = 5;
const FTP_WRITE_FILE: u8 = 7;
const FTP_BURST_READ_FILE: u8 = 15;
const FTP_CREATE_FILE: u8 = 6;
const FTP_CREATE_DIRECTORY: u8 = 9;
const FTP_OPEN_FILE_WO: u8 = 11;
const FTP_ACK: u8 = 128;
const FTP_NAK: u8 = 129;
const FTP_ERR_INVALID_SESSION: u8 = 4;
const FTP_ERR_FILE_PROTECTED: u8 = 9;
const FTP_ERR_FILE_NOT_FOUND: u8 = 10;

/// The view has no files. MAVProxy fetches parameters over FTP first (`@PARAM/param.pck`)
/// and falls back to PARAM_REQUEST_LIST only when that fails: a NAK at once, rather than
/// silence, spares it a timeout ("FTP: request timed out") before it lists the parameters.
/// Sessions are "closed" with an ACK, reads and writes name no session, opens and lists find
/// nothing, creating is refused.
fn ftp_answer(header: &MavHeader, request: &FILE_TRANSFER_PROTOCOL_DATA) -> MavMessage {
    let q = &request.payload;
    let seq = u16::from_le_bytes([q[0], q[1]]).wrapping_add(1);
    let (session, opcode) = (q[2], q[3]);
    let mut payload = [0u8; 251];
    payload[..2].copy_from_slice(&seq.to_le_bytes());
    payload[2] = session;
    payload[5] = opcode;
    let error = match opcode {
        FTP_TERMINATE_SESSION | FTP_RESET_SESSIONS => None,
        FTP_READ_FILE | FTP_WRITE_FILE | FTP_BURST_READ_FILE => Some(FTP_ERR_INVALID_SESSION),
        FTP_CREATE_FILE | FTP_CREATE_DIRECTORY | FTP_OPEN_FILE_WO => Some(FTP_ERR_FILE_PROTECTED),
        _ => Some(FTP_ERR_FILE_NOT_FOUND),
    };
    match error {
        None => payload[3] = FTP_ACK,
        Some(e) => {
            payload[3] = FTP_NAK;
            payload[4] = 1;
            payload[12] = e;
        }
    }
    MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
        target_network: 0,
        target_system: header.system_id as u8,
        target_component: header.component_id,
        payload,
    })
}

fn param_name(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

/// Our crate version as MAVLink's flight_sw_version: major, minor, patch, release type (255:
/// official).
fn version_word() -> u32 {
    let mut parts = env!("CARGO_PKG_VERSION")
        .split('.')
        .map(|p| p.parse::<u32>().unwrap_or(0).min(255));
    let (a, b, c) = (
        parts.next().unwrap_or(0),
        parts.next().unwrap_or(0),
        parts.next().unwrap_or(0),
    );
    (a << 24) | (b << 16) | (c << 8) | 255
}

/// What the actuators received, as pulse widths on the channels the autopilot drove them
/// through: the `[ardupilot]` map, else `[mavlink_pwm]`, else actuator i on servo i + 1 at
/// 1100–1500–1900 µs (PX4's normalised controls have no pulses of their own).
fn servo_output_raw(sim: &Simulation, time_us: u64) -> MavMessage {
    let v = &sim.vehicle;
    let map: &[ChannelMap] = if !v.ardupilot_channels.is_empty() {
        &v.ardupilot_channels
    } else {
        &v.mavlink_pwm_channels
    };
    let commands = sim.commands();
    let mut pwm = [0u16; 16];
    if map.is_empty() {
        let default = crate::actuators::PwmMap::default();
        for (i, c) in commands.iter().take(v.actuators.len().min(16)).enumerate() {
            pwm[i] = default.to_pwm(*c).round() as u16;
        }
    } else {
        for ch in map.iter().filter(|c| (1..=16).contains(&c.channel)) {
            pwm[ch.channel - 1] = ch.pwm.to_pwm(commands[ch.actuator]).round() as u16;
        }
    }
    MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
        time_usec: time_us as u32,
        port: 0,
        servo1_raw: pwm[0],
        servo2_raw: pwm[1],
        servo3_raw: pwm[2],
        servo4_raw: pwm[3],
        servo5_raw: pwm[4],
        servo6_raw: pwm[5],
        servo7_raw: pwm[6],
        servo8_raw: pwm[7],
        servo9_raw: pwm[8],
        servo10_raw: pwm[9],
        servo11_raw: pwm[10],
        servo12_raw: pwm[11],
        servo13_raw: pwm[12],
        servo14_raw: pwm[13],
        servo15_raw: pwm[14],
        servo16_raw: pwm[15],
    })
}
