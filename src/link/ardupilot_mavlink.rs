//! The MAVLink side channel to ArduPilot: what a companion computer sends an ArduSub that has
//! no GPS under water (PROTOCOLS.md §1b), without any I/O. The JSON link drives the vehicle;
//! this channel, connected to one of the same ArduPilot's serial ports, carries the sensors
//! ArduPilot's SITL cannot make from our state:
//!
//! - the DVL as BlueOS's Water Linked A50 driver sends it: VISION_POSITION_DELTA (body-frame
//!   position and angle deltas since the previous report, `time_delta_usec`, its confidence
//!   from the figure of merit) at every report with bottom lock and nothing without, and a downward
//!   DISTANCE_SENSOR from the same beams;
//! - GPS_INPUT as the Water Linked Underwater GPS extension sends it: under water, the
//!   acoustic fixes (latitude and longitude only, `horiz_accuracy` the fix's 1σ); at the
//!   surface, the vehicle's own GPS with its usual accuracy; in between, nothing;
//! - a HEARTBEAT, as a component of the autopilot's system.

use super::mavlink_codec::{sign_endpoint, FrameError, MavDecoder, MavEncoder};
use super::signing::{LinkSigning, Refusals};
use crate::sensors::{AcousticFix, DvlPing, DvlReport, Every, GpsFix, NoLock, SensorSuite};
use crate::sim::Simulation;
use mavlink::dialects::ardupilotmega::*;

/// Our component id: MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY, a companion's odometry source.
pub const COMPONENT_ID: u8 = 197;
/// The vehicle's own GPS at the surface: 5 Hz, as AP_GPS expects of a receiver (it calls
/// one slower than 245 ms per fix unhealthy).
const SURFACE_GPS_US: u64 = 200_000;
/// GPS time began 1980-01-06 (Unix 315 964 800 s) and is 18 leap seconds ahead of UTC.
const GPS_EPOCH_UNIX_S: u64 = 315_964_800;
const GPS_LEAP_S: u64 = 18;
const WEEK_MS: u64 = 604_800_000;

/// Where the latest GPS_INPUT came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PositionSource {
    #[default]
    None,
    Surface,
    Acoustic,
}

/// What the channel has sent and seen.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SideStats {
    pub dvl_deltas: u64,
    pub dvl_no_lock: u64,
    pub last_no_lock: Option<NoLock>,
    pub last_altitude_m: Option<f64>,
    pub acoustic_fixes: u64,
    pub surface_fixes: u64,
    pub source: PositionSource,
    pub messages_in: u64,
    pub malformed: u64,
    pub last_error: Option<String>,
    /// The autopilot's system id, from its HEARTBEAT.
    pub peer_system: Option<u32>,
}

pub struct SideChannel {
    encoder: MavEncoder,
    decoder: MavDecoder,
    sensors: SensorSuite,
    surface_gps: Every,
    heartbeat: Every,
    /// UTC (µs since the Unix epoch) at simulation time 0, for GPS time.
    utc_at_zero_us: u64,
    last_time_us: u64,
    dvl_range_cm: (u16, u16),
    out: Vec<u8>,
    pub stats: SideStats,
}

impl SideChannel {
    /// A channel for a vehicle whose sensors have a DVL or acoustic positioning (else there
    /// would be nothing to send: `Err` with the reason).
    pub fn new(sensors: SensorSuite, utc_at_zero_us: u64) -> Result<Self, String> {
        if sensors.dvl.is_none() && sensors.acoustic.is_none() {
            return Err(
                "has neither [sensors.dvl] nor [sensors.acoustic]: the side channel would have nothing to send"
                    .into(),
            );
        }
        let dvl_range_cm = sensors.config().dvl.as_ref().map_or((0, 0), |d| {
            (
                (d.min_altitude_m * 100.0).round().min(65535.0) as u16,
                (d.max_altitude_m * 100.0).round().min(65535.0) as u16,
            )
        });
        Ok(Self {
            encoder: MavEncoder::new(1, COMPONENT_ID),
            decoder: MavDecoder::new(),
            sensors,
            surface_gps: Every::new(SURFACE_GPS_US),
            heartbeat: Every::new(1_000_000),
            utc_at_zero_us,
            last_time_us: 0,
            dvl_range_cm,
            out: Vec::with_capacity(512),
            stats: SideStats::default(),
        })
    }

    /// Signs what the channel sends (GPS_INPUT, VISION_POSITION_DELTA, …) and takes only
    /// frames signed with the same key (`None`: unsigned).
    pub fn sign_with(&mut self, signing: Option<std::sync::Arc<LinkSigning>>) {
        sign_endpoint(&mut self.encoder, &mut self.decoder, signing);
    }

    /// What a signed channel refused (`None` without a key).
    pub fn refused(&self) -> Option<&Refusals> {
        self.decoder.refused()
    }

    /// A (re)connected autopilot: a fresh decoder (its signature checks kept), a heartbeat at
    /// once.
    pub fn on_connect(&mut self) {
        self.decoder.reset();
        self.heartbeat.restart();
    }

    /// Feeds what the autopilot sent: its HEARTBEAT gives the system id we join.
    pub fn receive(&mut self, bytes: &[u8]) {
        self.decoder.push(bytes);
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
                    // Only an autopilot's heartbeat: a ground station's on the same port
                    // must not make us part of its system.
                    if let MavMessage::HEARTBEAT(h) = msg {
                        if h.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
                            && self.stats.peer_system != Some(header.system_id)
                        {
                            self.stats.peer_system = Some(header.system_id);
                            self.encoder.set_system_id(header.system_id as u8);
                        }
                    }
                }
            }
        }
    }

    /// Encodes everything due at the simulation's time. The bytes stay valid until
    /// [`SideChannel::sent`].
    pub fn emit(&mut self, sim: &Simulation) -> &[u8] {
        let t = sim.time_us;
        if t < self.last_time_us {
            // The JSON link reset the vehicle (ArduPilot restarted): a new session.
            self.new_session();
        }
        self.last_time_us = t;
        let k = sim.kinematics();
        if self.heartbeat.due(t) {
            let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            });
            self.encoder.encode(&msg, &mut self.out);
        }
        let ping = self.sensors.dvl.as_mut().and_then(|d| d.poll(&k));
        match ping {
            Some(DvlPing::Lock(r)) => {
                self.stats.dvl_deltas += 1;
                self.stats.last_no_lock = None;
                self.stats.last_altitude_m = Some(r.altitude_m);
                let (delta, distance) = self.dvl_messages(&r);
                self.encoder.encode(&delta, &mut self.out);
                self.encoder.encode(&distance, &mut self.out);
            }
            Some(DvlPing::NoLock(why)) => {
                // BlueOS's driver drops a report without lock: ArduPilot's EKF sees the
                // odometry stop and dead-reckons (AP_VisualOdom calls it unhealthy at 300 ms).
                self.stats.dvl_no_lock += 1;
                self.stats.last_no_lock = Some(why);
                self.stats.last_altitude_m = None;
            }
            None => {}
        }
        let fix = self.sensors.acoustic.as_mut().and_then(|a| a.poll(&k));
        if let Some(fix) = fix {
            let msg = self.acoustic_message(&fix, t);
            self.encoder.encode(&msg, &mut self.out);
            self.stats.acoustic_fixes += 1;
            self.stats.source = PositionSource::Acoustic;
        }
        if self.surface_gps.due(t) {
            match self.sensors.gps(&k) {
                Some(gps) => {
                    let msg = self.surface_message(&gps, t);
                    self.encoder.encode(&msg, &mut self.out);
                    self.stats.surface_fixes += 1;
                    self.stats.source = PositionSource::Surface;
                }
                None if self.stats.source == PositionSource::Surface => {
                    self.stats.source = PositionSource::None;
                }
                None => {}
            }
        }
        if self.stats.source == PositionSource::Acoustic && self.acoustic_silent() {
            self.stats.source = PositionSource::None;
        }
        &self.out
    }

    /// Clears the output once its bytes have been sent (or given up on).
    pub fn sent(&mut self) {
        self.out.clear();
    }

    /// One line for the status line: DVL lock and altitude, the position source.
    pub fn summary(&self) -> String {
        let dvl = match (&self.sensors.dvl, self.stats.last_altitude_m) {
            (None, _) => String::new(),
            (Some(_), Some(alt)) => format!("dvl lock {alt:.1} m"),
            (Some(_), None) => match self.stats.last_no_lock {
                Some(why) => format!("dvl no lock ({})", why.describe()),
                None => "dvl —".to_string(),
            },
        };
        let pos = match self.stats.source {
            PositionSource::None => "no fix",
            PositionSource::Surface => "surface gps",
            PositionSource::Acoustic => "acoustic fix",
        };
        if dvl.is_empty() {
            pos.to_string()
        } else {
            format!("{dvl}, {pos}")
        }
    }

    fn new_session(&mut self) {
        if let Some(d) = self.sensors.dvl.as_mut() {
            d.reset();
        }
        if let Some(a) = self.sensors.acoustic.as_mut() {
            a.reset();
        }
        self.surface_gps.restart();
        self.heartbeat.restart();
        self.stats.source = PositionSource::None;
    }

    /// No acoustic fix taken in the latest period.
    fn acoustic_silent(&self) -> bool {
        self.sensors
            .acoustic
            .as_ref()
            .is_none_or(|a| a.last_outcome != Some(crate::sensors::AcousticOutcome::Fix))
    }

    fn dvl_messages(&self, r: &DvlReport) -> (MavMessage, MavMessage) {
        let confidence = r.confidence_percent();
        let f = |v: nalgebra::Vector3<f64>| [v.x as f32, v.y as f32, v.z as f32];
        let delta = MavMessage::VISION_POSITION_DELTA(VISION_POSITION_DELTA_DATA {
            time_usec: r.time_us,
            time_delta_usec: r.dt_us,
            angle_delta: f(r.angle_delta),
            position_delta: f(r.position_delta),
            confidence: confidence as f32,
        });
        let (min_cm, max_cm) = self.dvl_range_cm;
        let distance = MavMessage::DISTANCE_SENSOR(DISTANCE_SENSOR_DATA {
            time_boot_ms: (r.time_us / 1000) as u32,
            min_distance: min_cm,
            max_distance: max_cm,
            current_distance: (r.altitude_m * 100.0).round().clamp(0.0, 65534.0) as u16,
            // What BlueOS's driver calls the A50's beams.
            mavtype: MavDistanceSensor::MAV_DISTANCE_SENSOR_LASER,
            id: 0,
            orientation: MavSensorOrientation::MAV_SENSOR_ROTATION_PITCH_270,
            covariance: 0,
            signal_quality: confidence.round().max(1.0) as u8,
            ..Default::default()
        });
        (delta, distance)
    }

    /// GPS week and milliseconds of the week at simulation time `t_us`.
    fn gps_time(&self, t_us: u64) -> (u16, u32) {
        let unix_ms = (self.utc_at_zero_us + t_us) / 1000;
        let gps_ms = unix_ms.saturating_sub(GPS_EPOCH_UNIX_S * 1000) + GPS_LEAP_S * 1000;
        ((gps_ms / WEEK_MS) as u16, (gps_ms % WEEK_MS) as u32)
    }

    fn acoustic_message(&self, fix: &AcousticFix, t: u64) -> MavMessage {
        let geo = self.sensors.frame().ned_to_geo(&fix.position_ned);
        let (week, week_ms) = self.gps_time(fix.measured_us);
        let satellites = self.sensors.config().gps.satellites;
        // Position only: no altitude (the depth sensor has it), no velocity (the DVL has
        // it), as the Underwater GPS extension sends it. Its hdop is the topside GPS's.
        let ignore = GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_ALT
            | GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_VDOP
            | GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_VEL_HORIZ
            | GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_VEL_VERT
            | GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY
            | GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_VERTICAL_ACCURACY;
        MavMessage::GPS_INPUT(GPS_INPUT_DATA {
            time_usec: t,
            time_week_ms: week_ms,
            time_week: week,
            gps_id: 0,
            ignore_flags: ignore,
            fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
            lat: (geo.lat_deg * 1e7).round() as i32,
            lon: (geo.lon_deg * 1e7).round() as i32,
            hdop: 1.0,
            horiz_accuracy: fix.sigma_m as f32,
            satellites_visible: satellites,
            ..Default::default()
        })
    }

    fn surface_message(&self, gps: &GpsFix, t: u64) -> MavMessage {
        let (week, week_ms) = self.gps_time(t);
        let v = gps.velocity_ned;
        MavMessage::GPS_INPUT(GPS_INPUT_DATA {
            time_usec: t,
            time_week_ms: week_ms,
            time_week: week,
            gps_id: 0,
            ignore_flags: GpsInputIgnoreFlags::empty(),
            fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
            lat: (gps.position.lat_deg * 1e7).round() as i32,
            lon: (gps.position.lon_deg * 1e7).round() as i32,
            alt: gps.position.alt_m as f32,
            hdop: 0.8,
            vdop: 1.2,
            vn: v.x as f32,
            ve: v.y as f32,
            vd: v.z as f32,
            speed_accuracy: (3.0 * self.sensors.config().gps.velocity_noise_m_s).max(0.1) as f32,
            horiz_accuracy: gps.eph_m as f32,
            vert_accuracy: gps.epv_m as f32,
            satellites_visible: gps.satellites,
            ..Default::default()
        })
    }
}
