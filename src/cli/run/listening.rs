//! The one line that names every socket the simulator binds, at start:
//! `listening: udp 127.0.0.1:9002 (ArduPilot JSON), tcp 127.0.0.1:8765 (Foxglove, no
//! authentication)`. A socket bound to anything but loopback also says what anyone who
//! reaches it gets, and whether its MAVLink is signed: a person should see at a glance what
//! the run exposes to the network.

use std::net::SocketAddr;

/// One bound socket.
pub struct Listening {
    /// `udp` or `tcp`.
    pub kind: &'static str,
    pub addr: SocketAddr,
    /// `ArduPilot JSON`, `MAVLink HIL`, `Foxglove, no authentication`.
    pub what: String,
    /// What anyone who reaches it can do (said only off loopback).
    pub exposes: &'static str,
    /// `signed, key file …`, `not signed`, or why it cannot be (said only off loopback).
    pub signed: String,
}

/// What the JSON link gives anyone who reaches it.
pub const JSON_EXPOSES: &str = "servo outputs in (they move the thrusters), the vehicle's pose out";
/// The MAVLink HIL link's.
pub const HIL_EXPOSES: &str =
    "actuator commands in (HIL_ACTUATOR_CONTROLS, SERVO_OUTPUT_RAW), the sensors and the truth out";
/// The ground-station view's.
pub const GCS_EXPOSES: &str =
    "the vehicle's truth out; parameter, mission and command requests in (answered, never obeyed)";
/// The side channel's.
pub const SIDE_CHANNEL_EXPOSES: &str =
    "what the autopilot sends in; the DVL and the positioning (GPS_INPUT) out";
/// Foxglove's.
pub const FOXGLOVE_EXPOSES: &str = "the whole run (pose, actuators, sensors) to anyone";

/// `listening: …` (nothing when nothing is bound).
pub fn line(sockets: &[Listening]) -> Option<String> {
    if sockets.is_empty() {
        return None;
    }
    let parts: Vec<String> = sockets
        .iter()
        .map(|s| {
            if s.addr.ip().is_loopback() {
                format!("{} {} ({})", s.kind, s.addr, s.what)
            } else {
                format!(
                    "{} {} ({}; NOT LOOPBACK: {}; {})",
                    s.kind, s.addr, s.what, s.exposes, s.signed
                )
            }
        })
        .collect();
    Some(format!("listening: {}", parts.join(", ")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_loopback_says_what_it_exposes_and_whether_it_is_signed() {
        let socket = |addr: &str, what: &str, signed: &str| Listening {
            kind: "udp",
            addr: addr.parse().unwrap(),
            what: what.into(),
            exposes: HIL_EXPOSES,
            signed: signed.into(),
        };
        assert_eq!(line(&[]), None);
        assert_eq!(
            line(&[socket("127.0.0.1:14560", "MAVLink HIL", "not signed")]).unwrap(),
            "listening: udp 127.0.0.1:14560 (MAVLink HIL)"
        );
        let off = line(&[socket("0.0.0.0:14560", "MAVLink HIL", "signed, key file k")]).unwrap();
        assert!(off.contains("NOT LOOPBACK: actuator commands in"), "{off}");
        assert!(off.ends_with("; signed, key file k)"), "{off}");
    }
}
