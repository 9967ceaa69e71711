//! The sea a vehicle meets, beyond the flat calm of the vehicle file: waves, wind, a current
//! that changes with depth and with time. Knows no links and no vehicle dynamics: given where
//! the vehicle is, it says what the water and the air are doing there ([`LocalSea`]); the
//! physics (src/physics/marine.rs) turns that into forces.
//!
//! Waves are deterministic in space and time; wind gusts and the current's slow variation are
//! seeded Gauss–Markov processes on a fixed tick of the clock (`processes::SlowSea`): so they
//! too are the same at a time for every vehicle in the same sea, whatever its step. The wave kinematics at the
//! vehicle are sampled every 20 ms of simulated time and interpolated linearly in between: the
//! error is (ω·Δt)²/8, 0.1 % for a 4 s wave's highest components (3·ω_p), and it keeps a
//! 100-component sea cheap at 1 kHz.

pub mod processes;
pub mod waves;

use crate::physics::Environment;
use nalgebra::Vector3;
use processes::{SlowSea, SlowValues};

/// A horizontal velocity of `speed` toward `deg` (0 north, 90 east).
fn toward(speed: f64, deg: f64) -> Vector3<f64> {
    Environment::current_toward(speed, deg)
}
use waves::{Seaway, SeawaySpec, Surface, WaterMotion};

/// How often the wave kinematics at the vehicle are evaluated (µs).
pub const WAVE_SAMPLE_US: u64 = 20_000;

/// How the current changes with depth.
#[derive(Debug, Clone, PartialEq)]
pub enum CurrentProfile {
    /// The same at every depth.
    Uniform,
    /// v(d) = v_surface·((h − d)/h)^exponent down to the seafloor at h (1/7: a tidal flow's
    /// boundary layer).
    PowerLaw { exponent: f64 },
    /// Speed and direction at given depths, interpolated linearly (as velocity vectors)
    /// between them and held beyond the first and the last.
    Layers(Vec<CurrentLayer>),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurrentLayer {
    pub depth_m: f64,
    pub speed_m_s: f64,
    pub toward_deg: f64,
}

/// Slow wandering of a current or a wind about its mean.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variation {
    pub speed_sigma_m_s: f64,
    pub direction_sigma_deg: f64,
    pub time_constant_s: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct CurrentSpec {
    /// At the surface (or the profile's reference) (m/s).
    pub speed_m_s: f64,
    /// Where it flows toward (deg, 0 north, 90 east).
    pub toward_deg: f64,
    pub profile: CurrentProfile,
    pub variation: Option<Variation>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct WindSpec {
    /// Mean speed at the craft's height (m/s).
    pub speed_m_s: f64,
    /// Where it blows from (deg, 0 north, 90 east), as weather reports give it.
    pub from_deg: f64,
    /// Gusts on the speed, and a wandering direction.
    pub gusts: Option<Variation>,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct SeaSpec {
    pub waves: Option<SeawaySpec>,
    pub current: Option<CurrentSpec>,
    pub wind: Option<WindSpec>,
    /// Seeds the gusts and the current's variation (the waves have their own seed).
    pub seed: u64,
}

impl SeaSpec {
    /// Nothing that moves: the vehicle file's calm environment serves as it is.
    pub fn is_calm(&self) -> bool {
        self.waves.is_none() && self.current.is_none() && self.wind.is_none()
    }

    /// One line for the status events: what the vehicle is in.
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        if let Some(w) = &self.waves {
            let what = match w.spectrum {
                waves::Spectrum::Jonswap { hs, tp, gamma } => {
                    format!("JONSWAP Hs {hs} m Tp {tp} s γ {gamma}")
                }
                waves::Spectrum::PiersonMoskowitz { hs, tp } => {
                    format!("Pierson–Moskowitz Hs {hs} m Tp {tp} s")
                }
                waves::Spectrum::Regular { height, period } => {
                    format!("regular H {height} m T {period} s")
                }
            };
            parts.push(format!("waves {what} from {:03.0}°", w.from_deg));
        }
        if let Some(w) = &self.wind {
            parts.push(format!(
                "wind {} m/s from {:03.0}°{}",
                w.speed_m_s,
                w.from_deg,
                w.gusts
                    .map(|g| format!(" gusts σ {} m/s", g.speed_sigma_m_s))
                    .unwrap_or_default()
            ));
        }
        if let Some(c) = &self.current {
            let profile = match &c.profile {
                CurrentProfile::Uniform => String::new(),
                CurrentProfile::PowerLaw { exponent } => format!(", power law {exponent:.3}"),
                CurrentProfile::Layers(l) => format!(", {} layers", l.len()),
            };
            parts.push(format!(
                "current {} m/s toward {:03.0}°{profile}",
                c.speed_m_s, c.toward_deg
            ));
        }
        if parts.is_empty() {
            "calm".to_string()
        } else {
            parts.join(", ")
        }
    }
}

/// What the water and the air do at the vehicle, for one physics step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LocalSea {
    /// The water's velocity at the body origin: current plus wave orbital velocity, NED.
    pub water_velocity: Vector3<f64>,
    /// The water's acceleration there (the waves'), NED.
    pub water_acceleration: Vector3<f64>,
    /// The wave surface over the craft (its waterplane's mean, for a surface craft).
    pub surface: Surface,
    /// The air's velocity, NED (horizontal).
    pub wind: Vector3<f64>,
    /// The current alone, NED (for logs).
    pub current: Vector3<f64>,
}

/// The waves at the vehicle at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct WaveSample {
    t_us: u64,
    surface: Surface,
    velocity: Vector3<f64>,
    acceleration: Vector3<f64>,
}

impl WaveSample {
    fn lerp(&self, next: &WaveSample, t_us: u64) -> WaveSample {
        let span = next.t_us.saturating_sub(self.t_us).max(1) as f64;
        let f = ((t_us.saturating_sub(self.t_us)) as f64 / span).clamp(0.0, 1.0);
        let mix = |a: f64, b: f64| a + (b - a) * f;
        WaveSample {
            t_us,
            surface: Surface {
                elevation: mix(self.surface.elevation, next.surface.elevation),
                slope_north: mix(self.surface.slope_north, next.surface.slope_north),
                slope_east: mix(self.surface.slope_east, next.surface.slope_east),
            },
            velocity: self.velocity + (next.velocity - self.velocity) * f,
            acceleration: self.acceleration + (next.acceleration - self.acceleration) * f,
        }
    }
}

#[derive(Debug, Clone)]
pub struct Sea {
    pub spec: SeaSpec,
    pub seaway: Option<Seaway>,
    /// The vehicle file's constant current, where the spec gives none.
    base_current: Vector3<f64>,
    seafloor_depth: f64,
    gravity: f64,
    /// The craft's waterplane (length, beam) over which a surface craft feels the surface.
    waterplane: Option<[f64; 2]>,
    /// Whether the craft rides the surface (the surface is sampled at its waterline) or is
    /// submerged (the water's motion at its origin).
    surface_craft: bool,
    slow: SlowSea,
    /// The slow processes' values at the last time asked for.
    now: SlowValues,
    samples: Option<(WaveSample, WaveSample)>,
    last_t_us: u64,
}

impl Sea {
    pub fn new(
        spec: SeaSpec,
        environment: &crate::physics::Environment,
        surface_craft: bool,
        waterplane: Option<[f64; 2]>,
    ) -> Self {
        let (seafloor_depth, gravity) = (environment.seafloor_depth, environment.gravity);
        let seaway = spec
            .waves
            .clone()
            .map(|w| Seaway::new(w, seafloor_depth, gravity));
        let (cs, cd, ct) = spec
            .current
            .as_ref()
            .and_then(|c| c.variation)
            .map_or((0.0, 0.0, 0.0), |v| {
                (v.speed_sigma_m_s, v.direction_sigma_deg, v.time_constant_s)
            });
        let (gs, gd, gt) = spec
            .wind
            .as_ref()
            .and_then(|w| w.gusts)
            .map_or((0.0, 0.0, 0.0), |v| {
                (v.speed_sigma_m_s, v.direction_sigma_deg, v.time_constant_s)
            });
        Self {
            slow: SlowSea::new(spec.seed, (gs, gt), (gd, gt), (cs, ct), (cd, ct)),
            now: SlowValues::default(),
            spec,
            seaway,
            base_current: environment.current_ned,
            seafloor_depth,
            gravity,
            waterplane,
            surface_craft,
            samples: None,
            last_t_us: 0,
        }
    }

    /// A new run from time 0 (a link reset the vehicle): the same sea again, from its start.
    pub fn reset(&mut self) {
        let environment = crate::physics::Environment {
            seafloor_depth: self.seafloor_depth,
            gravity: self.gravity,
            current_ned: self.base_current,
            ..Default::default()
        };
        *self = Sea::new(
            self.spec.clone(),
            &environment,
            self.surface_craft,
            self.waterplane,
        );
    }

    /// The sea at the vehicle (origin `position`, heading `yaw`) at `t_us`. Call once per
    /// physics step, in time order (an earlier time starts the sea again).
    pub fn local(&mut self, position: &Vector3<f64>, yaw: f64, t_us: u64) -> LocalSea {
        if t_us < self.last_t_us {
            self.reset();
        }
        self.last_t_us = t_us;
        self.now = self.slow.at(t_us);
        let current = self.current_at_depth(position.z);
        let wind = self.wind_now();
        let mut waves = self.waves_at(position, yaw, t_us);
        // The waves build up over their first two peak periods, so that a vehicle placed at
        // rest (and an autopilot booting on it) is not struck by a sea already in motion: an
        // impulsive start would leave it a drift that the sea itself does not have.
        let ramp = self.ramp(t_us);
        if ramp < 1.0 {
            waves.surface.elevation *= ramp;
            waves.surface.slope_north *= ramp;
            waves.surface.slope_east *= ramp;
            waves.velocity *= ramp;
            waves.acceleration *= ramp;
        }
        LocalSea {
            water_velocity: current + waves.velocity,
            water_acceleration: waves.acceleration,
            surface: waves.surface,
            wind,
            current,
        }
    }

    /// 0 → 1 over two peak periods (a smoothstep, so the ramp's own rate starts and ends at 0).
    fn ramp(&self, t_us: u64) -> f64 {
        let Some(w) = &self.seaway else {
            return 1.0;
        };
        let x = (t_us as f64 * 1e-6 / (2.0 * w.spec.spectrum.peak_period())).clamp(0.0, 1.0);
        x * x * (3.0 - 2.0 * x)
    }

    /// The current at `depth` (m) now, its slow variation where the last step left it: what a
    /// tether meets along its length.
    pub fn current_at_depth(&self, depth: f64) -> Vector3<f64> {
        let Some(c) = &self.spec.current else {
            return self.base_current;
        };
        let (dv, dd) = (self.now.current_speed, self.now.current_turn);
        let d = depth.max(0.0);
        let base = match &c.profile {
            CurrentProfile::Uniform => toward(c.speed_m_s, c.toward_deg),
            CurrentProfile::PowerLaw { exponent } => {
                let h = self.seafloor_depth.max(1e-6);
                let f = ((h - d) / h).clamp(0.0, 1.0).powf(*exponent);
                toward(c.speed_m_s * f, c.toward_deg)
            }
            CurrentProfile::Layers(layers) => layer_velocity(layers, d),
        };
        // The variation scales the speed and turns the direction of whatever the profile
        // gives here.
        let speed = base.norm();
        if speed <= 0.0 {
            return base;
        }
        let direction = base.y.atan2(base.x).to_degrees() + dd;
        toward((speed + dv).max(0.0), direction)
    }

    fn wind_now(&self) -> Vector3<f64> {
        let Some(w) = &self.spec.wind else {
            return Vector3::zeros();
        };
        let (gust, turn) = (self.now.gust, self.now.wind_turn);
        toward((w.speed_m_s + gust).max(0.0), w.from_deg + turn + 180.0)
    }

    /// The wave surface above `p` and the water's orbital motion at `p` at `t_us`, built up
    /// over the soft start as the vehicle's are; `None` without waves.
    pub fn waves_at_point(&self, p: &Vector3<f64>, t_us: u64) -> Option<(Surface, WaterMotion)> {
        let seaway = self.seaway.as_ref()?;
        let (mut surface, mut water) = seaway.surface_and_water(p, t_us as f64 * 1e-6);
        let ramp = self.ramp(t_us);
        surface.elevation *= ramp;
        surface.slope_north *= ramp;
        surface.slope_east *= ramp;
        water.velocity *= ramp;
        water.acceleration *= ramp;
        Some((surface, water))
    }

    fn waves_at(&mut self, position: &Vector3<f64>, yaw: f64, t_us: u64) -> WaveSample {
        if self.seaway.is_none() {
            return WaveSample::default();
        }
        let needs_new = match &self.samples {
            None => true,
            Some((a, b)) => t_us < a.t_us || t_us > b.t_us,
        };
        if needs_new {
            let start = t_us - t_us % WAVE_SAMPLE_US;
            let previous = match &self.samples {
                Some((_, b)) if b.t_us == start => *b,
                _ => self.sample(position, yaw, start),
            };
            let next = self.sample(position, yaw, start + WAVE_SAMPLE_US);
            self.samples = Some((previous, next));
        }
        let (a, b) = self.samples.as_ref().expect("just set");
        a.lerp(b, t_us)
    }

    fn sample(&self, position: &Vector3<f64>, yaw: f64, t_us: u64) -> WaveSample {
        let seaway = self.seaway.as_ref().expect("waves");
        let t = t_us as f64 * 1e-6;
        let (surface, water) = match (self.surface_craft, self.waterplane) {
            (true, Some([length, beam])) => {
                waterplane_surface(seaway, position, yaw, length, beam, t)
            }
            // A surface craft's hull meets the water near the surface: its orbital motion at
            // the mean surface. A submerged body's, at its depth.
            (true, None) => seaway.surface_and_water(&Vector3::new(position.x, position.y, 0.0), t),
            (false, _) => seaway.surface_and_water(position, t),
        };
        WaveSample {
            t_us,
            surface,
            velocity: water.velocity,
            acceleration: water.acceleration,
        }
    }
}

/// The surface a waterplane of this length and beam feels: the mean elevation of its centre,
/// bow, stern and sides, and the slopes from bow to stern and side to side (turned back into
/// north and east), and the water's motion at the centre on the mean surface (where its hull
/// meets the water). Waves much longer than the craft give the point values; waves as short
/// as it average out, as they do on a real hull.
fn waterplane_surface(
    seaway: &Seaway,
    p: &Vector3<f64>,
    yaw: f64,
    length: f64,
    beam: f64,
    t: f64,
) -> (Surface, WaterMotion) {
    let (s, c) = yaw.sin_cos();
    let (z, water) = seaway.waterplane(p.x, p.y, (c, s), length / 2.0, beam / 2.0, t);
    let along = (z.bow - z.stern) / length;
    let across = (z.starboard - z.port) / beam;
    let surface = Surface {
        elevation: (z.centre + z.bow + z.stern + z.starboard + z.port) / 5.0,
        slope_north: along * c - across * s,
        slope_east: along * s + across * c,
    };
    (surface, water)
}

fn layer_velocity(layers: &[CurrentLayer], d: f64) -> Vector3<f64> {
    let v = |l: &CurrentLayer| toward(l.speed_m_s, l.toward_deg);
    match layers {
        [] => Vector3::zeros(),
        [first, ..] if d <= first.depth_m => v(first),
        [.., last] if d >= last.depth_m => v(last),
        _ => {
            let i = layers
                .windows(2)
                .position(|w| d >= w[0].depth_m && d <= w[1].depth_m)
                .unwrap_or(0);
            let (a, b) = (&layers[i], &layers[i + 1]);
            let f = (d - a.depth_m) / (b.depth_m - a.depth_m).max(1e-9);
            v(a) + (v(b) - v(a)) * f
        }
    }
}
