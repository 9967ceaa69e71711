//! Links to autopilots. A link turns the autopilot's outputs into actuator commands and the
//! simulation's kinematics into the autopilot's sensor messages; it knows nothing of
//! hydrodynamics (it only calls [`crate::sim::Simulation`]).

pub mod ardupilot;
pub mod ardupilot_mavlink;
pub mod channels;
pub mod gcs;
pub mod hil;
pub mod hil_runner;
pub mod mavlink_codec;
pub mod peer_socket;
pub mod ranging;
pub mod signing;
pub mod signing_key;
pub mod tlog;
pub mod transport;
