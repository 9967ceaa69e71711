//! Servo outputs → actuator commands, through one of a vehicle's channel maps.

use crate::sim::Simulation;
use crate::vehicle::ChannelMap;

/// Which of the vehicle's channel maps a link drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PwmMapKind {
    /// `[ardupilot]`: ArduPilot's JSON backend.
    ArduPilot,
    /// `[mavlink_pwm]`: SERVO_OUTPUT_RAW over MAVLink.
    MavlinkPwm,
}

fn map_of(sim: &Simulation, kind: PwmMapKind) -> &[ChannelMap] {
    match kind {
        PwmMapKind::ArduPilot => &sim.vehicle.ardupilot_channels,
        PwmMapKind::MavlinkPwm => &sim.vehicle.mavlink_pwm_channels,
    }
}

/// Applies servo pulse widths (µs) to the mapped actuators. `pwm_us[i]` is channel
/// `first_channel + i`; mapped channels outside that range are left alone. A channel that
/// is not driven (0 µs) commands its actuator to 0.
pub fn apply_pwm(sim: &mut Simulation, kind: PwmMapKind, first_channel: usize, pwm_us: &[u16]) {
    for i in 0..map_of(sim, kind).len() {
        let ch = &map_of(sim, kind)[i];
        let Some(offset) = ch.channel.checked_sub(first_channel) else {
            continue;
        };
        let Some(&pwm) = pwm_us.get(offset) else {
            continue;
        };
        let command = if pwm == 0 {
            0.0
        } else {
            ch.pwm.to_command(f64::from(pwm))
        };
        let actuator = ch.actuator;
        sim.set_command(actuator, command);
    }
}

/// How long a channel's pulses must stay outside its map's range before we say so (µs).
const OUT_OF_RANGE_US: u64 = 2_000_000;
/// Pulses this close outside the range still count as in it (µs): an autopilot rounds.
const RANGE_SLACK_US: f64 = 10.0;

/// Watches the pulses an autopilot sends on mapped channels and says, once per channel, when
/// they stay outside the map's range for over 2 s of simulated time — the sign of servo
/// ranges that disagree with the vehicle file (ArduPilot's rover.parm sends 1000–2000 µs to
/// a map of 1100–1900: every command 25 % off). Reading pulses allocates nothing; only the
/// one message per channel does.
#[derive(Debug, Clone, Default)]
pub struct PwmRangeCheck {
    /// Since when each channel (index channel − 1) has been out of range.
    since_us: [Option<u64>; 32],
    /// Channels already reported (bit channel − 1).
    reported: u32,
}

impl PwmRangeCheck {
    /// Looks at one frame of pulses (`pwm_us[i]` is channel `first_channel + i`); returns a
    /// message for the first channel found out of range for long enough, if any.
    pub fn observe(
        &mut self,
        map: &[ChannelMap],
        first_channel: usize,
        pwm_us: &[u16],
        time_us: u64,
    ) -> Option<String> {
        for ch in map {
            let Some(&pwm) = ch
                .channel
                .checked_sub(first_channel)
                .and_then(|o| pwm_us.get(o))
            else {
                continue;
            };
            let bit = ch.channel - 1;
            if bit >= 32 || self.reported & (1 << bit) != 0 {
                continue;
            }
            let p = f64::from(pwm);
            let outside = pwm != 0
                && (p < ch.pwm.min_us - RANGE_SLACK_US || p > ch.pwm.max_us + RANGE_SLACK_US);
            if !outside {
                self.since_us[bit] = None;
                continue;
            }
            let since = *self.since_us[bit].get_or_insert(time_us);
            if time_us.saturating_sub(since) >= OUT_OF_RANGE_US {
                self.reported |= 1 << bit;
                let n = ch.channel;
                return Some(format!(
                    "SERVO{n} has sent {pwm} µs for {:.0} s, outside the vehicle file's {:.0}–{:.0} µs for this channel: the autopilot's servo range disagrees with the map (ArduPilot: set SERVO{n}_MIN {:.0}, SERVO{n}_TRIM {:.0}, SERVO{n}_MAX {:.0}, as params/ardupilot/<vehicle>.parm does)",
                    OUT_OF_RANGE_US as f64 * 1e-6,
                    ch.pwm.min_us,
                    ch.pwm.max_us,
                    ch.pwm.min_us,
                    ch.pwm.trim_us,
                    ch.pwm.max_us,
                ));
            }
        }
        None
    }
}
