//! When an autopilot is ready to be flown, read from its own MAVLink without I/O: its
//! HEARTBEAT (who it is), then SYS_STATUS's pre-arm bit (`MAV_SYS_STATUS_PREARM_CHECK`).
//!
//! - ArduPilot (GCS_MAVLink/GCS.cpp) marks the bit *present* always, *enabled* while any arming
//!   check is on, and *healthy* while they pass (or it is armed); with every check off it is
//!   never enabled, and there is nothing to wait for.
//! - PX4 (mavlink/streams/SYS_STATUS.hpp) sets only the pre-arm bit's *health*, when its
//!   health report says it can arm in the current mode; and it marks each sensor and
//!   controller it has unhealthy while the health report holds an arming-check error or
//!   warning for it. Ready: the pre-arm bit, or every enabled component healthy but the RC
//!   receiver — the manual control a ground station or joystick gives once it connects. (The
//!   BlueROV2 Heavy boots into Hold, where a UUV with no position cannot arm; a pilot arms it
//!   in MANUAL once it sends MANUAL_CONTROL.)
//!
//! The latest `PreArm:`/`Preflight` STATUSTEXT is kept as the reason it is not ready yet;
//! every STATUSTEXT is handed on for the run's log.
//!
//! With a signing key, the watcher gives it to the autopilot once it is heard (SETUP_SIGNING,
//! MAVLink's own way, as MAVProxy's `signing setup` does) and signs what it sends from the
//! start: ArduPilot takes signed frames before it has a key, and only signed ones after. It
//! reads the autopilot's frames signed or not, since it must hear the first heartbeat before
//! the autopilot has the key; it only reads, and only to say when the vehicle is ready.

use crate::link::mavlink_codec::{MavDecoder, MavEncoder};
use crate::link::signing::{timestamp_now, LinkSigning, SigningKey};
use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavState, MavSysStatusSensor, MavType,
    COMMAND_LONG_DATA, HEARTBEAT_DATA, SETUP_SIGNING_DATA,
};
use std::sync::Arc;

/// The signature link id of launch's own connection (the simulator's endpoints have 1–3).
pub const LAUNCH_LINK_ID: u8 = 4;

/// SYS_STATUS's message id, for SET_MESSAGE_INTERVAL.
const SYS_STATUS_ID: f32 = 1.0;
/// How often we ask for SYS_STATUS (µs), and send our heartbeat (the watcher's clock, s).
const SYS_STATUS_INTERVAL_US: f32 = 500_000.0;

/// What the watcher knows so far.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Stage {
    /// No heartbeat from an autopilot yet.
    Booting,
    /// Heard it; its pre-arm checks have not passed (the latest reason it gave, if any).
    PreArm(Option<String>),
    /// Its pre-arm checks pass: a pilot can arm it.
    Ready,
}

/// Follows one autopilot's MAVLink stream until it is ready.
pub struct Readiness {
    decoder: MavDecoder,
    encoder: MavEncoder,
    /// The autopilot's system and component id, and which autopilot it is.
    autopilot: Option<(u8, u8, MavAutopilot)>,
    status_seen: bool,
    ready: bool,
    reason: Option<String>,
    /// STATUSTEXTs since the last [`Readiness::take_texts`].
    texts: Vec<String>,
    /// Frames dropped (bad checksum or payload).
    pub malformed: u64,
    last_request_s: Option<f64>,
    /// The key to give the autopilot, until it is given.
    setup_signing: Option<SigningKey>,
    /// SETUP_SIGNING was sent.
    pub signing_sent: bool,
}

impl Default for Readiness {
    fn default() -> Self {
        Self::new()
    }
}

impl Readiness {
    pub fn new() -> Self {
        Self {
            decoder: MavDecoder::new(),
            // A ground station's ids, as MAVProxy's (255, 190): the autopilot answers it.
            encoder: MavEncoder::new(255, 190),
            autopilot: None,
            status_seen: false,
            ready: false,
            reason: None,
            texts: Vec::new(),
            malformed: 0,
            last_request_s: None,
            setup_signing: None,
            signing_sent: false,
        }
    }

    /// Signs what the watcher sends with `key` and gives the autopilot the key once it is heard.
    pub fn with_signing(mut self, key: SigningKey) -> Self {
        let signing = Arc::new(LinkSigning::new(&key, LAUNCH_LINK_ID));
        self.encoder.sign_with(Some(signing));
        self.setup_signing = Some(key);
        self
    }

    /// Feeds what the autopilot sent.
    pub fn receive(&mut self, bytes: &[u8]) {
        self.decoder.push(bytes);
        while let Some(item) = self.decoder.next_message() {
            let Ok((header, msg)) = item else {
                self.malformed += 1;
                continue;
            };
            let from = (header.system_id as u8, header.component_id);
            match msg {
                MavMessage::HEARTBEAT(h) => {
                    // An autopilot's own: not a ground station's, nor a companion's it forwards.
                    let autopilot = h.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
                        && h.mavtype != MavType::MAV_TYPE_GCS;
                    if autopilot && self.autopilot.is_none() {
                        self.autopilot = Some((from.0, from.1, h.autopilot));
                    }
                }
                MavMessage::SYS_STATUS(s) if self.is_autopilot(from) => {
                    self.status_seen = true;
                    let bit = MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
                    let enabled = s.onboard_control_sensors_enabled.contains(bit);
                    let healthy = s.onboard_control_sensors_health.contains(bit);
                    self.ready = match self.autopilot {
                        Some((_, _, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA)) => {
                            !enabled || healthy
                        }
                        _ => {
                            let unhealthy = s.onboard_control_sensors_enabled
                                - s.onboard_control_sensors_health
                                - MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_RC_RECEIVER;
                            healthy || unhealthy.is_empty()
                        }
                    };
                }
                MavMessage::STATUSTEXT(t) if self.is_autopilot_system(from.0) => {
                    let text = t.text.to_str().unwrap_or("").trim_end_matches('\0');
                    let text = text.trim().to_string();
                    let lower = text.to_ascii_lowercase();
                    if lower.starts_with("prearm") || lower.starts_with("preflight") {
                        self.reason = Some(text.clone());
                    }
                    self.texts.push(text);
                }
                _ => {}
            }
        }
    }

    fn is_autopilot(&self, from: (u8, u8)) -> bool {
        self.autopilot.is_some_and(|(s, c, _)| (s, c) == from)
    }

    fn is_autopilot_system(&self, system: u8) -> bool {
        self.autopilot.is_some_and(|(s, _, _)| s == system)
    }

    /// Where it is.
    pub fn stage(&self) -> Stage {
        match (self.autopilot, self.ready) {
            (None, _) => Stage::Booting,
            (Some(_), true) => Stage::Ready,
            (Some(_), false) => Stage::PreArm(self.reason.clone()),
        }
    }

    /// The autopilot's system id, once heard.
    pub fn system_id(&self) -> Option<u8> {
        self.autopilot.map(|(s, _, _)| s)
    }

    /// What to send at `now_s` (any monotonic clock, in s): once a second a ground station's
    /// heartbeat and, until SYS_STATUS comes, the request for it at 2 Hz (ArduPilot's SERIAL2
    /// streams nothing by default; the request applies to the link it came in on).
    pub fn requests(&mut self, now_s: f64, out: &mut Vec<u8>) {
        if self
            .last_request_s
            .is_some_and(|t| now_s - t < 1.0 && now_s >= t)
        {
            return;
        }
        self.last_request_s = Some(now_s);
        self.encoder.encode(
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: MavType::MAV_TYPE_GCS,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }),
            out,
        );
        let to_set_up = match self.autopilot {
            Some((system, component, _)) => {
                self.setup_signing.take().map(|k| (system, component, k))
            }
            None => None,
        };
        if let Some((system, component, key)) = to_set_up {
            // Its clock, not ours, gives a new stream's timestamps their floor: now.
            self.encoder.encode(
                &MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
                    initial_timestamp: timestamp_now(),
                    target_system: system,
                    target_component: component,
                    secret_key: *key.bytes(),
                }),
                out,
            );
            self.signing_sent = true;
        }
        if let (Some((system, component, _)), false) = (self.autopilot, self.status_seen) {
            self.encoder.encode(
                &MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                    param1: SYS_STATUS_ID,
                    param2: SYS_STATUS_INTERVAL_US,
                    param3: 0.0,
                    param4: 0.0,
                    param5: 0.0,
                    param6: 0.0,
                    param7: 0.0,
                    command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                    target_system: system,
                    target_component: component,
                    confirmation: 0,
                }),
                out,
            );
        }
    }

    /// The STATUSTEXTs heard since the last call.
    pub fn take_texts(&mut self) -> Vec<String> {
        std::mem::take(&mut self.texts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{MavSeverity, STATUSTEXT_DATA, SYS_STATUS_DATA};

    fn frame(system: u8, component: u8, msg: &MavMessage) -> Vec<u8> {
        let mut out = Vec::new();
        MavEncoder::new(system, component).encode(msg, &mut out);
        out
    }

    fn heartbeat(autopilot: MavAutopilot, mavtype: MavType) -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype,
            autopilot,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        })
    }

    fn sys_status(enabled: bool, healthy: bool) -> MavMessage {
        let bit = MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
        let pick = |on: bool| if on { bit } else { MavSysStatusSensor::empty() };
        MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            onboard_control_sensors_present: bit,
            onboard_control_sensors_enabled: pick(enabled),
            onboard_control_sensors_health: pick(healthy),
            ..Default::default()
        })
    }

    #[test]
    fn ardupilot_is_ready_when_its_prearm_bit_is_healthy() {
        let mut r = Readiness::new();
        // A ground station's heartbeat on the same port is not the autopilot.
        r.receive(&frame(
            255,
            190,
            &heartbeat(MavAutopilot::MAV_AUTOPILOT_INVALID, MavType::MAV_TYPE_GCS),
        ));
        assert_eq!(r.stage(), Stage::Booting);
        r.receive(&frame(
            1,
            1,
            &heartbeat(
                MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                MavType::MAV_TYPE_SUBMARINE,
            ),
        ));
        assert_eq!(r.stage(), Stage::PreArm(None));
        let text = MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity: MavSeverity::MAV_SEVERITY_CRITICAL,
            text: "PreArm: AHRS: waiting for home".into(),
            id: 0,
            chunk_seq: 0,
        });
        r.receive(&frame(1, 1, &text));
        r.receive(&frame(1, 1, &sys_status(true, false)));
        assert_eq!(
            r.stage(),
            Stage::PreArm(Some("PreArm: AHRS: waiting for home".into()))
        );
        assert_eq!(r.take_texts(), vec!["PreArm: AHRS: waiting for home"]);
        // Another component's SYS_STATUS (a companion's) says nothing of the autopilot.
        r.receive(&frame(1, 197, &sys_status(false, true)));
        assert!(r.stage() != Stage::Ready);
        r.receive(&frame(1, 1, &sys_status(true, true)));
        assert_eq!(r.stage(), Stage::Ready);
        // Checks turned off altogether (ARMING_CHECK 0): nothing to wait for.
        let mut off = Readiness::new();
        off.receive(&frame(
            1,
            1,
            &heartbeat(
                MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                MavType::MAV_TYPE_GROUND_ROVER,
            ),
        ));
        off.receive(&frame(1, 1, &sys_status(false, false)));
        assert_eq!(off.stage(), Stage::Ready);
    }

    #[test]
    fn px4_is_ready_on_the_health_bit_or_every_component_but_rc_healthy() {
        let mut r = Readiness::new();
        r.receive(&frame(
            1,
            1,
            &heartbeat(
                MavAutopilot::MAV_AUTOPILOT_PX4,
                MavType::MAV_TYPE_SURFACE_BOAT,
            ),
        ));
        let gyro = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO;
        let rc = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_RC_RECEIVER;
        let status = |enabled: MavSysStatusSensor, health: MavSysStatusSensor| {
            MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                onboard_control_sensors_present: enabled,
                onboard_control_sensors_enabled: enabled,
                onboard_control_sensors_health: health,
                ..Default::default()
            })
        };
        // The gyro enabled and unhealthy (an arming-check error on it): not ready.
        r.receive(&frame(1, 1, &status(gyro | rc, rc)));
        assert_eq!(r.stage(), Stage::PreArm(None));
        // Only the RC receiver missing (what the 1022 showed at 5 m, in Hold): ready.
        r.receive(&frame(1, 1, &status(gyro | rc, gyro)));
        assert_eq!(r.stage(), Stage::Ready);
        // The pre-arm bit for the current mode says so as well.
        r.receive(&frame(
            1,
            1,
            &status(gyro, MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK),
        ));
        assert_eq!(r.stage(), Stage::Ready);
    }

    #[test]
    fn asks_for_sys_status_until_it_comes_and_survives_junk() {
        let mut r = Readiness::new();
        let mut out = Vec::new();
        r.requests(0.0, &mut out);
        let heartbeat_only = out.len();
        assert!(heartbeat_only > 0);
        out.clear();
        r.requests(0.5, &mut out);
        assert!(out.is_empty(), "at most once a second");
        r.receive(&[0xFD, 0x09, 0x00, 0x00, 0x00, 0x01]); // a frame cut short, then junk
        r.receive(&frame(
            1,
            1,
            &heartbeat(
                MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                MavType::MAV_TYPE_SUBMARINE,
            ),
        ));
        r.requests(1.0, &mut out);
        assert!(out.len() > heartbeat_only, "heartbeat and the request");
        out.clear();
        r.receive(&frame(1, 1, &sys_status(true, true)));
        r.requests(2.0, &mut out);
        assert_eq!(
            out.len(),
            heartbeat_only,
            "no more requests once it streams"
        );
    }
}
#[cfg(test)]
mod signing_tests {
    use super::*;

    #[test]
    fn the_key_goes_to_the_autopilot_once_it_is_heard() {
        let key = SigningKey::new([7; 32]);
        let mut r = Readiness::new().with_signing(key.clone());
        let mut out = Vec::new();
        r.requests(0.0, &mut out);
        assert!(!r.signing_sent, "not before its heartbeat");
        let mut hb = Vec::new();
        MavEncoder::new(1, 1).encode(
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                mavtype: MavType::MAV_TYPE_SUBMARINE,
                ..Default::default()
            }),
            &mut hb,
        );
        r.receive(&hb);
        out.clear();
        r.requests(1.5, &mut out);
        assert!(r.signing_sent);
        let mut d = MavDecoder::new();
        d.push(&out);
        let mut setup = None;
        while let Some(Ok((_, m))) = d.next_message() {
            if let MavMessage::SETUP_SIGNING(s) = m {
                setup = Some(s);
            }
        }
        let s = setup.expect("SETUP_SIGNING sent");
        assert_eq!((s.target_system, s.target_component), (1, 1));
        assert_eq!(&s.secret_key, key.bytes());
        assert!(s.initial_timestamp > 0);
        // Every frame it sends is signed.
        assert!(out[2] & 1 == 1);
    }
}
