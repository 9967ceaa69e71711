//! marine-sitl: a software-in-the-loop simulator for marine craft (and, kinematically,
//! wheeled robots) that autopilots fly, drive and dive against.
//!
//! The library is the simulator; `main.rs` only parses the command line. See
//! `ARCHITECTURE.md` for the map of the modules and the rules between them.

pub mod actuators;
pub mod bench;
pub mod blow_up;
pub mod campaign;
pub mod catalogue;
pub mod cli;
pub mod commands;
pub mod config;
pub mod decimal;
pub mod faults;
#[doc(hidden)]
pub mod fuzz_harness;
pub mod hull;
pub mod launch;
pub mod link;
pub mod math;
pub mod output;
pub mod physics;
pub mod pilot;
pub mod scenario;
pub mod sea;
pub mod sensors;
pub mod sim;
pub mod stability;
pub mod start;
pub mod tether_run;
pub mod vehicle;
pub mod view;
pub mod world;

pub use sim::Simulation;
pub use vehicle::Vehicle;
