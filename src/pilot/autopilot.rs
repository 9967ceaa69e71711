//! What a pilot says to each autopilot, and how it reads the answer: the modes by name (the
//! numbers of ArduSub's, Rover's and PX4's own tables, as pymavlink has them), the sticks
//! (MANUAL_CONTROL or RC override, each autopilot's way), arming and mode commands.

use mavlink::dialects::ardupilotmega::*;

/// Which autopilot the pilot flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flavour {
    ArduSub,
    Rover,
    /// `uuv`: PX4's UUV airframes (1022): arms with the throttle low, no roll stick.
    Px4 {
        uuv: bool,
    },
}

impl Flavour {
    /// `ardusub`, `rover`, `px4` (as `tools/pilot.py --autopilot`); `px4-uuv` for a UUV.
    pub fn parse(text: &str) -> Result<Flavour, String> {
        match text {
            "ardusub" => Ok(Flavour::ArduSub),
            "rover" | "ardurover" => Ok(Flavour::Rover),
            "px4" => Ok(Flavour::Px4 { uuv: false }),
            "px4-uuv" => Ok(Flavour::Px4 { uuv: true }),
            other => Err(format!(
                "`{other}`: expected ardusub, rover, px4 or px4-uuv"
            )),
        }
    }

    pub fn is_px4(self) -> bool {
        matches!(self, Flavour::Px4 { .. })
    }

    /// The custom mode of a mode's name, or the names this autopilot knows.
    pub fn mode(self, name: &str) -> Result<u32, String> {
        let found = match self {
            Flavour::ArduSub => ARDUSUB_MODES.iter().find(|(n, _)| *n == name).map(|m| m.1),
            Flavour::Rover => ROVER_MODES.iter().find(|(n, _)| *n == name).map(|m| m.1),
            Flavour::Px4 { .. } => PX4_MODES
                .iter()
                .find(|(n, _, _)| *n == name)
                .map(|(_, main, sub)| px4_custom_mode(*main, *sub)),
        };
        found.ok_or_else(|| {
            let names: Vec<&str> = match self {
                Flavour::ArduSub => ARDUSUB_MODES.iter().map(|m| m.0).collect(),
                Flavour::Rover => ROVER_MODES.iter().map(|m| m.0).collect(),
                Flavour::Px4 { .. } => PX4_MODES.iter().map(|m| m.0).collect(),
            };
            format!("unknown mode `{name}` (known: {})", names.join(", "))
        })
    }

    /// Whether a heartbeat's custom mode is this mode (PX4: its main and sub mode only).
    pub fn in_mode(self, custom_mode: u32, mode: u32) -> bool {
        match self {
            Flavour::Px4 { .. } => custom_mode & 0xFFFF_0000 == mode & 0xFFFF_0000,
            _ => custom_mode == mode,
        }
    }

    /// The mission mode: ArduPilot's AUTO, PX4's MISSION.
    pub fn mission_mode(self) -> &'static str {
        if self.is_px4() {
            "MISSION"
        } else {
            "AUTO"
        }
    }
}

/// ArduSub's modes (ArduSub/mode.h).
const ARDUSUB_MODES: &[(&str, u32)] = &[
    ("STABILIZE", 0),
    ("ACRO", 1),
    ("ALT_HOLD", 2),
    ("AUTO", 3),
    ("GUIDED", 4),
    ("CIRCLE", 7),
    ("SURFACE", 9),
    ("POSHOLD", 16),
    ("MANUAL", 19),
];

/// Rover's modes (Rover/mode.h).
const ROVER_MODES: &[(&str, u32)] = &[
    ("MANUAL", 0),
    ("ACRO", 1),
    ("STEERING", 3),
    ("HOLD", 4),
    ("LOITER", 5),
    ("FOLLOW", 6),
    ("SIMPLE", 7),
    ("DOCK", 8),
    ("CIRCLE", 9),
    ("AUTO", 10),
    ("RTL", 11),
    ("SMART_RTL", 12),
    ("GUIDED", 15),
];

/// PX4's modes as main and sub mode (px4_custom_mode.h).
const PX4_MODES: &[(&str, u8, u8)] = &[
    ("MANUAL", 1, 0),
    ("ALTCTL", 2, 0),
    ("POSCTL", 3, 0),
    ("TAKEOFF", 4, 2),
    ("LOITER", 4, 3),
    ("MISSION", 4, 4),
    ("RTL", 4, 5),
    ("LAND", 4, 6),
    ("ACRO", 5, 0),
    ("OFFBOARD", 6, 0),
    ("STABILIZED", 7, 0),
];

/// PX4's custom mode word: main mode in bits 16–23, sub mode in 24–31.
fn px4_custom_mode(main: u8, sub: u8) -> u32 {
    (u32::from(main) << 16) | (u32::from(sub) << 24)
}

/// The sticks, each −1..1: forward, lateral (right), vertical (up), yaw (right).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sticks {
    pub forward: f64,
    pub lateral: f64,
    pub vertical: f64,
    pub yaw: f64,
}

impl Sticks {
    pub const CENTRED: Sticks = Sticks {
        forward: 0.0,
        lateral: 0.0,
        vertical: 0.0,
        yaw: 0.0,
    };
}

fn scaled(x: f64, k: f64) -> i16 {
    (x.clamp(-1.0, 1.0) * k).round() as i16
}

/// The sticks as the autopilot takes them from a ground station:
/// - ArduSub: MANUAL_CONTROL x, y = forward, lateral × 1000; z = 500 + 500 · vertical; r = yaw.
/// - Rover: RC_CHANNELS_OVERRIDE ch1 steering, ch3 throttle, ch4 lateral (1500 ± 500); the
///   rest 65535 (not overridden).
/// - PX4: MANUAL_CONTROL z = 500 + 500 · forward (the throttle: a rover's or boat's speed, a
///   UUV's forward thrust), y = yaw for rovers and boats (PX4 v1.16 steers them with the roll
///   stick; a UUV's roll stick is its roll torque), r = yaw. `arming`: a UUV's throttle low.
pub fn sticks(flavour: Flavour, target: u8, component: u8, s: Sticks, arming: bool) -> MavMessage {
    match flavour {
        Flavour::ArduSub => manual_control(
            target,
            scaled(s.forward, 1000.0),
            scaled(s.lateral, 1000.0),
            500 + scaled(s.vertical, 500.0),
            scaled(s.yaw, 1000.0),
        ),
        Flavour::Rover => {
            let pwm = |x: f64| (1500.0 + 500.0 * x.clamp(-1.0, 1.0)).round() as u16;
            rc_override(
                target,
                component,
                [pwm(s.yaw), 65535, pwm(s.forward), pwm(s.lateral)],
            )
        }
        Flavour::Px4 { uuv } => {
            let roll = if uuv { 0.0 } else { s.yaw };
            let throttle = if arming && uuv { -1.0 } else { s.forward };
            manual_control(
                target,
                0,
                scaled(roll, 1000.0),
                500 + scaled(throttle, 500.0),
                scaled(s.yaw, 1000.0),
            )
        }
    }
}

/// Hands the sticks back: Rover's override released (0 on every channel), centred sticks
/// otherwise (PX4 takes silence for a lost radio).
pub fn release(flavour: Flavour, target: u8, component: u8) -> MavMessage {
    match flavour {
        Flavour::Rover => rc_override(target, component, [0, 0, 0, 0]),
        _ => sticks(flavour, target, component, Sticks::CENTRED, false),
    }
}

fn manual_control(target: u8, x: i16, y: i16, z: i16, r: i16) -> MavMessage {
    MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
        x,
        y,
        z,
        r,
        buttons: 0,
        target,
        ..Default::default()
    })
}

/// Channels 1–4 as given; 5–18: 65535 (leave alone) where 1–4 override, 0 (release) where they
/// release.
fn rc_override(target: u8, component: u8, ch: [u16; 4]) -> MavMessage {
    let rest = if ch.iter().all(|&c| c == 0) { 0 } else { 65535 };
    MavMessage::RC_CHANNELS_OVERRIDE(RC_CHANNELS_OVERRIDE_DATA {
        chan1_raw: ch[0],
        chan2_raw: ch[1],
        chan3_raw: ch[2],
        chan4_raw: ch[3],
        chan5_raw: rest,
        chan6_raw: rest,
        chan7_raw: rest,
        chan8_raw: rest,
        target_system: target,
        target_component: component,
        chan9_raw: rest,
        chan10_raw: rest,
        chan11_raw: rest,
        chan12_raw: rest,
        chan13_raw: rest,
        chan14_raw: rest,
        chan15_raw: rest,
        chan16_raw: rest,
        chan17_raw: rest,
        chan18_raw: rest,
    })
}

/// COMMAND_LONG to the autopilot.
pub fn command(target: u8, component: u8, command: MavCmd, params: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: params[0],
        param2: params[1],
        param3: params[2],
        param4: params[3],
        param5: params[4],
        param6: params[5],
        param7: params[6],
        command,
        target_system: target,
        target_component: component,
        confirmation: 0,
    })
}

/// MAV_CMD_DO_SET_MODE with a custom mode (PX4: main and sub mode as params 2 and 3).
pub fn set_mode(flavour: Flavour, target: u8, component: u8, mode: u32) -> MavMessage {
    let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
    let (p2, p3) = if flavour.is_px4() {
        (((mode >> 16) & 0xFF) as f32, ((mode >> 24) & 0xFF) as f32)
    } else {
        (mode as f32, 0.0)
    };
    command(
        target,
        component,
        MavCmd::MAV_CMD_DO_SET_MODE,
        [custom, p2, p3, 0.0, 0.0, 0.0, 0.0],
    )
}

/// Arm (1) or disarm (0), with the autopilot's normal checks.
pub fn arm(target: u8, component: u8, on: bool) -> MavMessage {
    command(
        target,
        component,
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [f32::from(u8::from(on)), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

/// A ground station's heartbeat.
pub fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_by_name_as_each_autopilot_numbers_them() {
        assert_eq!(Flavour::ArduSub.mode("POSHOLD"), Ok(16));
        assert_eq!(Flavour::Rover.mode("AUTO"), Ok(10));
        let px4 = Flavour::Px4 { uuv: false };
        assert_eq!(px4.mode("MISSION"), Ok(0x0404_0000));
        assert_eq!(px4.mode("OFFBOARD"), Ok(0x0006_0000));
        assert!(px4.in_mode(0x0404_0000 | 0x12, 0x0404_0000));
        assert!(Flavour::Rover
            .mode("FLY")
            .unwrap_err()
            .contains("known: MANUAL"));
    }

    #[test]
    fn sticks_go_where_each_autopilot_reads_them() {
        let s = Sticks {
            forward: 0.5,
            lateral: 0.0,
            vertical: -0.6,
            yaw: 1.0,
        };
        match sticks(Flavour::ArduSub, 1, 1, s, false) {
            MavMessage::MANUAL_CONTROL(m) => assert_eq!((m.x, m.y, m.z, m.r), (500, 0, 200, 1000)),
            other => panic!("{other:?}"),
        }
        match sticks(Flavour::Rover, 1, 1, s, false) {
            MavMessage::RC_CHANNELS_OVERRIDE(m) => {
                assert_eq!((m.chan1_raw, m.chan3_raw, m.chan4_raw), (2000, 1750, 1500));
                assert_eq!(m.chan2_raw, 65535);
            }
            other => panic!("{other:?}"),
        }
        match sticks(Flavour::Px4 { uuv: true }, 1, 1, s, true) {
            MavMessage::MANUAL_CONTROL(m) => {
                assert_eq!((m.y, m.z), (0, 0), "a UUV arms at zero throttle")
            }
            other => panic!("{other:?}"),
        }
        match release(Flavour::Rover, 1, 1) {
            MavMessage::RC_CHANNELS_OVERRIDE(m) => assert_eq!((m.chan1_raw, m.chan9_raw), (0, 0)),
            other => panic!("{other:?}"),
        }
    }
}
