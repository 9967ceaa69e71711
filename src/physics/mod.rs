//! Vehicle physics: Fossen's 6-DOF marine model, the environment it lives in, and the
//! integrator. Knows nothing of links, PWM or MAVLink: forces in, motion out.

pub mod environment;
pub mod equilibrium;
pub mod fossen;
pub mod hydrodynamics;
pub mod integrator;
pub mod marine;
pub mod state;
pub mod tether;
pub mod wheeled;
pub mod wind_load;

pub use environment::Environment;
pub use marine::{HeaveForce, MarineBody, Restoring};
pub use state::{BodyDerivative, BodyState};
