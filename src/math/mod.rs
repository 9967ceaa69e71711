//! Attitude representations (the seeds' representation formalism) and geodesy.
//!
//! Everything here is pure math on nalgebra types: no physics, no protocol.

pub mod attitude;
pub mod geodesy;

pub use attitude::*;
pub use geodesy::{GeoPoint, LocalFrame};
