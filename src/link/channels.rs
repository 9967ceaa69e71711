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
