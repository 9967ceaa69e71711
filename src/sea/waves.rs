//! An irregular seaway as a sum of linear (Airy) wave components (Fossen 2021 ch. 10;
//! Faltinsen 1990 ch. 2): elevation, slope, particle velocity and acceleration anywhere, in
//! deep water or finite depth.
//!
//! Component i has amplitude a_i = √(2·S(ω_i)·Δω), frequency ω_i, wave number k_i from the
//! dispersion relation ω² = g·k·tanh(k·h), direction of travel β_i and a random phase ε_i.
//! With θ_i = ω_i·t − k_i·(x·cos β_i + y·sin β_i) + ε_i (x north, y east):
//!
//! - elevation ζ = Σ a_i·cos θ_i (up positive)
//! - horizontal velocity along β_i: a_i·ω_i·C_i(d)·cos θ_i, vertical (up):
//!   −a_i·ω_i·S_i(d)·sin θ_i (at the surface ∂ζ/∂t, as the kinematic condition wants)
//! - with C(d) = cosh k(h−d) / sinh kh, S(d) = sinh k(h−d) / sinh kh at depth d below the
//!   mean surface (both e^{−kd} in deep water, kh > π).
//!
//! Frequencies are drawn at random within equal bands, so the record never repeats (equal
//! spacing Δω would repeat every 2π/Δω, a few minutes). Each component takes one direction
//! drawn from the spreading function (a short-crested sea without phase locking).

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use std::f64::consts::PI;

/// Above this k·h the deep-water forms are exact to 0.4 %, and cosh/sinh would overflow for
/// short waves over a deep floor.
const DEEP_KH: f64 = PI;

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Spectrum {
    /// JONSWAP with significant height Hs (m), peak period Tp (s) and peak enhancement γ.
    Jonswap { hs: f64, tp: f64, gamma: f64 },
    /// Pierson–Moskowitz (JONSWAP with γ = 1), in its Hs–Tp form.
    PiersonMoskowitz { hs: f64, tp: f64 },
    /// One regular wave of height H (crest to trough, m) and period T (s).
    Regular { height: f64, period: f64 },
}

impl Spectrum {
    /// The shape of S(ω) (m²·s) before it is scaled to the significant height.
    fn shape(&self, w: f64) -> f64 {
        let (tp, gamma) = match *self {
            Spectrum::Jonswap { tp, gamma, .. } => (tp, gamma),
            Spectrum::PiersonMoskowitz { tp, .. } => (tp, 1.0),
            Spectrum::Regular { .. } => return 0.0,
        };
        let wp = 2.0 * PI / tp;
        let sigma = if w <= wp { 0.07 } else { 0.09 };
        let r = (-((w - wp) * (w - wp)) / (2.0 * sigma * sigma * wp * wp)).exp();
        w.powi(-5) * (-1.25 * (wp / w).powi(4)).exp() * gamma.powf(r)
    }

    pub fn significant_height(&self) -> f64 {
        match *self {
            Spectrum::Jonswap { hs, .. } | Spectrum::PiersonMoskowitz { hs, .. } => hs,
            Spectrum::Regular { height, .. } => height,
        }
    }

    pub fn peak_period(&self) -> f64 {
        match *self {
            Spectrum::Jonswap { tp, .. } | Spectrum::PiersonMoskowitz { tp, .. } => tp,
            Spectrum::Regular { period, .. } => period,
        }
    }
}

/// What the seaway is made of.
#[derive(Debug, Clone, PartialEq)]
pub struct SeawaySpec {
    pub spectrum: Spectrum,
    /// Mean direction the waves come from (deg, 0 north, 90 east), as wave reports give it.
    pub from_deg: f64,
    /// Directional spreading exponent s of D(β) ∝ cos^{2s}((β − β̄)/2); 0: long-crested.
    pub spreading: f64,
    pub components: usize,
    pub seed: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Component {
    amplitude: f64,
    omega: f64,
    k: f64,
    /// k·cos β, k·sin β: the wave-number vector, toward where the component travels.
    kx: f64,
    ky: f64,
    phase: f64,
    /// Finite depth: k·h and 1/sinh(k·h); deep water when `deep`.
    kh: f64,
    inv_sinh_kh: f64,
    /// cosh(kh)/sinh(kh): the horizontal motion's growth at the surface, where boats meet it.
    surface_coth_kh: f64,
    deep: bool,
}

/// The kinematics of the water at one point and time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WaterMotion {
    /// Particle velocity, NED (m/s).
    pub velocity: Vector3<f64>,
    /// Particle acceleration (local, ∂v/∂t), NED (m/s²).
    pub acceleration: Vector3<f64>,
}

/// The surface at one point: elevation (up) and its gradient along north and east.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Surface {
    pub elevation: f64,
    pub slope_north: f64,
    pub slope_east: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Seaway {
    pub spec: SeawaySpec,
    components: Vec<Component>,
}

/// Solves ω² = g·k·tanh(k·h) for k (Newton from the deep-water k = ω²/g).
pub fn wave_number(omega: f64, depth: f64, g: f64) -> f64 {
    let k_deep = omega * omega / g;
    // tanh(20) = 1 − 8e-18: deep water to the last bit.
    if k_deep * depth > 20.0 {
        return k_deep;
    }
    let mut k = k_deep.max(omega / (g * depth).sqrt());
    for _ in 0..50 {
        let t = (k * depth).tanh();
        let f = g * k * t - omega * omega;
        let df = g * t + g * k * depth * (1.0 - t * t);
        let step = f / df;
        k -= step;
        if step.abs() < 1e-14 * k {
            break;
        }
    }
    k
}

impl Seaway {
    /// Discretises the spectrum over [0.5·ω_p, 3·ω_p] (99 % of a JONSWAP's energy) into
    /// `components` bands, scaled so that 4·√m₀ is the spectrum's Hs exactly.
    pub fn new(spec: SeawaySpec, depth: f64, g: f64) -> Self {
        let mut rng = Pcg64Mcg::seed_from_u64(spec.seed);
        let toward = (spec.from_deg + 180.0).to_radians();
        let make = |amplitude: f64, omega: f64, beta: f64, phase: f64| {
            let k = wave_number(omega, depth, g);
            let kh = k * depth;
            let deep = kh > DEEP_KH;
            Component {
                amplitude,
                omega,
                k,
                kx: k * beta.cos(),
                ky: k * beta.sin(),
                phase,
                kh,
                inv_sinh_kh: if deep { 0.0 } else { 1.0 / kh.sinh() },
                surface_coth_kh: if deep { 1.0 } else { 1.0 / kh.tanh() },
                deep,
            }
        };
        let components = match spec.spectrum {
            Spectrum::Regular { height, period } => {
                vec![make(height / 2.0, 2.0 * PI / period, toward, 0.0)]
            }
            s => {
                let n = spec.components.max(1);
                let wp = 2.0 * PI / s.peak_period();
                let (lo, hi) = (0.5 * wp, 3.0 * wp);
                let dw = (hi - lo) / n as f64;
                let mut comps: Vec<Component> = (0..n)
                    .map(|i| {
                        let w = lo + (i as f64 + rng.random::<f64>()) * dw;
                        let beta = toward + spread_sample(&mut rng, spec.spreading);
                        let phase = rng.random::<f64>() * 2.0 * PI;
                        make((2.0 * s.shape(w) * dw).sqrt(), w, beta, phase)
                    })
                    .collect();
                // Scale to the significant height: m₀ = Σ a²/2, Hs = 4√m₀.
                let m0: f64 = comps.iter().map(|c| c.amplitude * c.amplitude / 2.0).sum();
                let scale = if m0 > 0.0 {
                    s.significant_height() / (4.0 * m0.sqrt())
                } else {
                    0.0
                };
                for c in &mut comps {
                    c.amplitude *= scale;
                }
                comps
            }
        };
        Self { spec, components }
    }

    pub fn component_count(&self) -> usize {
        self.components.len()
    }

    /// Elevation and slope at (north, east) and time t.
    pub fn surface(&self, north: f64, east: f64, t: f64) -> Surface {
        let mut s = Surface::default();
        self.each_phase(north, east, t, |c, sin, cos| s += c.surface_at(sin, cos));
        s
    }

    /// `each(component, sin θ, cos θ)` for every component in order, θ its phase at (north,
    /// east) and t; the sines and cosines four at a time ([`sin_cos4`]).
    fn each_phase(
        &self,
        north: f64,
        east: f64,
        t: f64,
        mut each: impl FnMut(&Component, f64, f64),
    ) {
        for chunk in self.components.chunks(4) {
            let mut theta = [0.0; 4];
            for (th, c) in theta.iter_mut().zip(chunk) {
                *th = c.phase_at(north, east, t);
            }
            let (sin, cos) = sin_cos4(theta);
            for (i, c) in chunk.iter().enumerate() {
                each(c, sin[i], cos[i]);
            }
        }
    }

    /// [`Self::surface`] above a point and [`Self::water`] at it, in one pass: both have the
    /// same phase there, so one sine-cosine a component serves both.
    pub fn surface_and_water(&self, p: &Vector3<f64>, t: f64) -> (Surface, WaterMotion) {
        let d = p.z.max(0.0);
        let mut s = Surface::default();
        let mut m = WaterMotion::default();
        self.each_phase(p.x, p.y, t, |c, sin, cos| {
            s += c.surface_at(sin, cos);
            m += c.motion_at(d, sin, cos);
        });
        (s, m)
    }

    /// What a surface craft's waterplane meets, in one pass over the components: the
    /// elevation at its centre, bow, stern and sides (`half_length`, `half_beam` from the
    /// centre along and across `heading` = (cos ψ, sin ψ)) and the water's motion at the
    /// centre on the mean surface. The same as [`Self::surface`] at the five points and
    /// [`Self::water`] at the centre, with three sine-cosines a component instead of six:
    /// a point ±δ along the hull has the phase θ ∓ k·δ, and cos(θ ∓ φ) = cos θ cos φ ± sin θ sin φ.
    pub fn waterplane(
        &self,
        north: f64,
        east: f64,
        heading: (f64, f64),
        half_length: f64,
        half_beam: f64,
        t: f64,
    ) -> (WaterplaneElevations, WaterMotion) {
        let (c, s) = heading;
        let mut z = WaterplaneElevations::default();
        let mut m = WaterMotion::default();
        for chunk in self.components.chunks(4) {
            let (mut theta, mut along, mut across) = ([0.0; 4], [0.0; 4], [0.0; 4]);
            for (i, w) in chunk.iter().enumerate() {
                theta[i] = w.phase_at(north, east, t);
                along[i] = (w.kx * c + w.ky * s) * half_length;
                across[i] = (-w.kx * s + w.ky * c) * half_beam;
            }
            let (sin, cos) = sin_cos4(theta);
            let (sin_a, cos_a) = sin_cos4(along);
            let (sin_b, cos_b) = sin_cos4(across);
            for (i, w) in chunk.iter().enumerate() {
                let (sin, cos) = (sin[i], cos[i]);
                let a = w.amplitude;
                z.centre += a * cos;
                // Bow θ − δ_a, stern θ + δ_a; starboard θ − δ_b, port θ + δ_b.
                z.bow += a * (cos * cos_a[i] + sin * sin_a[i]);
                z.stern += a * (cos * cos_a[i] - sin * sin_a[i]);
                z.starboard += a * (cos * cos_b[i] + sin * sin_b[i]);
                z.port += a * (cos * cos_b[i] - sin * sin_b[i]);
                m += w.motion_at(0.0, sin, cos);
            }
        }
        (z, m)
    }

    /// Particle velocity and acceleration at NED (north, east, down) and time t. Above the
    /// mean surface (down < 0) the kinematics are those at the mean surface (the simplest
    /// of the stretching rules: no growth above z = 0).
    pub fn water(&self, p: &Vector3<f64>, t: f64) -> WaterMotion {
        let d = p.z.max(0.0);
        let mut m = WaterMotion::default();
        self.each_phase(p.x, p.y, t, |c, sin, cos| m += c.motion_at(d, sin, cos));
        m
    }
}

/// The sines and cosines of four angles at once: wide's `f64x4::sin_cos` (Agner Fog's
/// vector class library: Cody–Waite reduction in three parts and minimax polynomials, within
/// an ulp or two of libm's `sincos` for the phases a run meets), a quarter of libm's cost.
/// Libm's `sincos` was two thirds of a boat's step in waves of 100 components.
fn sin_cos4(x: [f64; 4]) -> ([f64; 4], [f64; 4]) {
    let (s, c) = wide::f64x4::from(x).sin_cos();
    (s.to_array(), c.to_array())
}

/// The five elevations of [`Seaway::waterplane`] (m, up).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WaterplaneElevations {
    pub centre: f64,
    pub bow: f64,
    pub stern: f64,
    pub starboard: f64,
    pub port: f64,
}

impl Component {
    /// Its phase θ = ωt − k·x + φ at (north, east) and time t.
    fn phase_at(&self, north: f64, east: f64, t: f64) -> f64 {
        self.omega * t - self.kx * north - self.ky * east + self.phase
    }

    /// Its elevation and slope where its phase has the sine and cosine given (∂ζ/∂x =
    /// a·kx·sin θ).
    fn surface_at(&self, sin: f64, cos: f64) -> Surface {
        Surface {
            elevation: self.amplitude * cos,
            slope_north: self.amplitude * self.kx * sin,
            slope_east: self.amplitude * self.ky * sin,
        }
    }

    /// This component's particle velocity and acceleration at depth `d` (≥ 0) where its
    /// phase has the sine and cosine given.
    fn motion_at(&self, d: f64, sin: f64, cos: f64) -> WaterMotion {
        let c = self;
        let (horizontal, vertical) = if c.deep {
            // At the surface (where a boat's hull meets the water) e^0: skip the exp.
            let e = if d == 0.0 { 1.0 } else { (-c.k * d).exp() };
            (e, e)
        } else if d == 0.0 {
            // At the surface: coth(kh) and 1, kept from the start.
            (c.surface_coth_kh, 1.0)
        } else {
            let arg = (c.kh - c.k * d).max(0.0);
            (arg.cosh() * c.inv_sinh_kh, arg.sinh() * c.inv_sinh_kh)
        };
        let aw = c.amplitude * c.omega;
        let u = aw * horizontal * cos;
        // Up positive (∂ζ/∂t at the surface); NED's z is down.
        let w_up = -aw * vertical * sin;
        let du = -aw * c.omega * horizontal * sin;
        let dw_up = -aw * c.omega * vertical * cos;
        let (ux, uy) = (c.kx / c.k, c.ky / c.k);
        WaterMotion {
            velocity: Vector3::new(u * ux, u * uy, -w_up),
            acceleration: Vector3::new(du * ux, du * uy, -dw_up),
        }
    }
}

impl std::ops::AddAssign for WaterMotion {
    fn add_assign(&mut self, o: WaterMotion) {
        self.velocity += o.velocity;
        self.acceleration += o.acceleration;
    }
}

impl std::ops::AddAssign for Surface {
    fn add_assign(&mut self, o: Surface) {
        self.elevation += o.elevation;
        self.slope_north += o.slope_north;
        self.slope_east += o.slope_east;
    }
}

/// A direction offset (rad) drawn from D(β) ∝ cos^{2s}(β/2) on (−π, π) by rejection; 0 for a
/// long-crested sea.
fn spread_sample(rng: &mut Pcg64Mcg, s: f64) -> f64 {
    if s <= 0.0 {
        return 0.0;
    }
    loop {
        let beta = (rng.random::<f64>() * 2.0 - 1.0) * PI;
        if rng.random::<f64>() <= (beta / 2.0).cos().powf(2.0 * s) {
            return beta;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_vector_sines_and_cosines_are_libms_to_an_ulp_or_two() {
        // Phases as a run meets them: ω·t − k·x + ε up to an hour of a 2.4 rad/s wave, and a
        // kilometre away.
        let mut rng = Pcg64Mcg::seed_from_u64(5);
        let mut worst: f64 = 0.0;
        for _ in 0..100_000 {
            let x: [f64; 4] = std::array::from_fn(|_| (rng.random::<f64>() - 0.5) * 2e4);
            let (s, c) = sin_cos4(x);
            for i in 0..4 {
                let (ls, lc) = x[i].sin_cos();
                worst = worst.max((s[i] - ls).abs()).max((c[i] - lc).abs());
            }
        }
        assert!(worst <= 2.0 * f64::EPSILON, "worst difference {worst:e}");
        eprintln!(
            "worst difference from libm {worst:e} ({:.2} ε)",
            worst / f64::EPSILON
        );
    }

    #[test]
    fn the_dispersion_relation_holds_in_deep_and_shallow_water() {
        let g = 9.81;
        for (w, h) in [(1.0, 1000.0), (1.0, 5.0), (0.5, 2.0), (3.0, 10.0)] {
            let k = wave_number(w, h, g);
            assert!((g * k * (k * h).tanh() - w * w).abs() < 1e-9, "{w} {h}");
        }
        // Shallow: c → √(g·h).
        let k = wave_number(0.05, 2.0, g);
        assert!((0.05 / k - (g * 2.0f64).sqrt()).abs() < 0.01);
    }
}
