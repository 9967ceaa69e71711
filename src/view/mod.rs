//! What shows a run to a person. A view only reads a `&Simulation` (and what a link sent);
//! the physics and the links know nothing of it.

pub mod foxglove;

pub use self::foxglove::{ContactMsg, FleetSeat, FleetView, FoxgloveView, ViewError, ViewOptions};
