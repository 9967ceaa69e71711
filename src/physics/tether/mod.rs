//! A tether: an ROV's umbilical (or any cable) from a fixed point topside to a point of the
//! vehicle, as a lumped-mass line in the water (docs/tether.md).
//!
//! - [`line`]: the lumped-mass model of Hall & Goupee (2015) — nodes with weight, buoyancy,
//!   added mass and Morison drag, segments with axial elasticity and internal damping that never
//!   push, seabed contact — and its state, which RK4 integrates.
//! - [`catenary`]: the closed forms of a cable at rest (the elastic catenary; a neutral cable
//!   across a current) the tests compare with, and the first guess of the shape at rest.
//! - [`statics`]: the shape at rest between two fixed ends (dynamic relaxation).
//! - [`modes`]: the natural periods and the sub-step the line needs.
//!
//! The coupling to the vehicle's step lives with the simulation (src/tether_run.rs): physics
//! knows neither the sea nor the links.

pub mod catenary;
pub mod line;
pub mod modes;
pub mod statics;

pub use line::{
    Cable, CableRate, End, Line, LineProperties, NodeFlow, SlackRule, Water, MAX_SEGMENTS,
};

use crate::physics::{BodyState, Environment};
use nalgebra::Vector3;

impl Water {
    /// The water of a vehicle's environment.
    pub fn of(env: &Environment) -> Self {
        Self {
            density: env.water_density,
            gravity: env.gravity,
            seafloor_depth: env.seafloor_depth,
        }
    }
}

/// A tether as a vehicle file (or a scenario) gives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tether {
    pub props: LineProperties,
    /// Unstretched length out at the start (m).
    pub length: f64,
    pub segments: usize,
    /// Where it is made fast on the vehicle (m, FRD from CO).
    pub attachment: Vector3<f64>,
    /// The fixed top end: a dock, a pier, a boat at anchor (m, NED from home).
    pub top: Vector3<f64>,
    /// What the winch can pay out to and haul in to (m): the drum's full length is the taut
    /// limit; without a winch both are the length.
    pub min_length: f64,
    pub max_length: f64,
    /// Pay-out and haul-in over the run (a scenario's `[[winch]]`).
    pub winch: Winch,
}

/// The most windows a winch's timeline may have.
pub const MAX_WINCH_WINDOWS: usize = 16;

/// Pay-out (positive) or haul-in at a rate over a window of the run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WinchWindow {
    pub from_us: u64,
    pub to_us: u64,
    pub rate_m_s: f64,
}

/// A winch's timeline: windows in a fixed array, so that a tether stays plain data.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Winch {
    windows: [WinchWindow; MAX_WINCH_WINDOWS],
    count: usize,
}

impl Winch {
    /// The first [`MAX_WINCH_WINDOWS`] of `windows` (a scenario refuses more).
    pub fn new(windows: &[WinchWindow]) -> Self {
        let mut w = Self::default();
        for (slot, window) in w.windows.iter_mut().zip(windows) {
            *slot = *window;
            w.count += 1;
        }
        w
    }

    pub fn windows(&self) -> &[WinchWindow] {
        &self.windows[..self.count]
    }

    /// The rate at `t_us` (m/s, + paying out): the sum of the windows open then.
    pub fn rate_at(&self, t_us: u64) -> f64 {
        self.windows()
            .iter()
            .filter(|w| w.from_us <= t_us && t_us < w.to_us)
            .map(|w| w.rate_m_s)
            .sum()
    }
}

impl Tether {
    /// The line with `length` out, in equal segments.
    pub fn line(&self, length: f64) -> Line {
        Line {
            props: self.props,
            segments: self.segments,
            segment_length: length / self.segments as f64,
        }
    }

    /// Where the attachment point is (m, NED) with the body at `body`.
    pub fn attachment_ned(&self, body: &BodyState) -> Vector3<f64> {
        body.position_ned + crate::math::rotate_vector(&body.attitude, &self.attachment)
    }

    /// Why the tether cannot work with the body starting at `body`, if it cannot: the key of
    /// `[tether]` at fault and the reason (its top end below the seafloor, or farther from the
    /// vehicle than the tether reaches).
    pub fn refusal(&self, body: &BodyState, water: &Water) -> Option<(&'static str, String)> {
        if self.top.z > water.seafloor_depth {
            return Some((
                "top_ned_m",
                format!(
                    "the top end is {:.2} m down, below the seafloor at {:.2} m",
                    self.top.z, water.seafloor_depth
                ),
            ));
        }
        let distance = (self.attachment_ned(body) - self.top).norm();
        if distance > self.length {
            return Some((
                "length_m",
                format!(
                    "the vehicle's attachment point starts {distance:.2} m from the top end at ({:.2}, {:.2}, {:.2}) m NED, farther than its {:.2} m of tether reach",
                    self.top.x, self.top.y, self.top.z, self.length
                ),
            ));
        }
        None
    }
}
