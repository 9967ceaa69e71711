//! A pilot and ground station in Rust, for the machines that run cases (no Python there):
//! it arms a real autopilot (ArduSub, Rover, PX4) with its normal checks, changes modes, flies
//! stick phases through MANUAL_CONTROL or RC override, uploads and flies a mission, and notes in
//! the autopilot's own clock when each thing happened (`Flight`), for the interop matrix and
//! the campaigns to judge on the simulator's truth. `marine-sitl pilot` is its command line.
//!
//! `autopilot.rs`: each autopilot's modes, sticks and commands; `plan.rs`: phases and mission
//! files; `fly.rs`: the flight.

pub mod autopilot;
pub mod fly;
pub mod plan;

pub use autopilot::{Flavour, Sticks};
pub use fly::{fly, Flight, Options};
pub use plan::{Phase, Waypoint};
