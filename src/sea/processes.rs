//! The slow randomness of the sea: first-order Gauss–Markov processes, ẋ = −x/τ + w, sampled
//! exactly (x_{k+1} = φ·x_k + σ·√(1−φ²)·n, φ = e^{−Δt/τ}): stationary at standard deviation
//! σ, correlated over τ.
//!
//! [`SlowSea`] steps the sea's four (gust speed and direction, current speed and direction)
//! on a fixed tick of the world's clock, whatever step a vehicle takes, and interpolates in
//! between: every vehicle of a world with the same sea meets the same gust at the same time,
//! whether ArduPilot steps it at 1 kHz or PX4 at 250 Hz.

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

/// The slow processes' tick (µs): a tenth of a second, short against their time constants
/// (seconds to minutes), so the interpolation between ticks is smooth and exact at them.
pub const SLOW_TICK_US: u64 = 100_000;

/// The values of the slow processes at one time, in [`SlowSea`]'s order.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SlowValues {
    pub gust: f64,
    pub wind_turn: f64,
    pub current_speed: f64,
    pub current_turn: f64,
}

impl SlowValues {
    fn lerp(&self, b: &SlowValues, f: f64) -> SlowValues {
        let mix = |x: f64, y: f64| x + (y - x) * f;
        SlowValues {
            gust: mix(self.gust, b.gust),
            wind_turn: mix(self.wind_turn, b.wind_turn),
            current_speed: mix(self.current_speed, b.current_speed),
            current_turn: mix(self.current_turn, b.current_turn),
        }
    }
}

/// The sea's slow processes on the world's tick: each tick draws all four, in one order, from
/// one seeded generator, so the values at a time depend on the seed and the time alone.
#[derive(Debug, Clone, PartialEq)]
pub struct SlowSea {
    rng: Pcg64Mcg,
    processes: [GaussMarkov; 4],
    /// The tick at or before the time last asked for, and the values there and one tick on.
    tick: u64,
    at: SlowValues,
    next: SlowValues,
}

impl SlowSea {
    /// `(σ, τ)` of the gust's speed (m/s) and direction (deg), and of the current's.
    pub fn new(
        seed: u64,
        gust: (f64, f64),
        wind_turn: (f64, f64),
        current_speed: (f64, f64),
        current_turn: (f64, f64),
    ) -> Self {
        let p = |(sigma, tau): (f64, f64)| GaussMarkov::new(sigma, tau);
        let mut sea = SlowSea {
            rng: Pcg64Mcg::seed_from_u64(seed),
            processes: [p(gust), p(wind_turn), p(current_speed), p(current_turn)],
            tick: 0,
            at: SlowValues::default(),
            next: SlowValues::default(),
        };
        sea.next = sea.draw();
        sea
    }

    fn draw(&mut self) -> SlowValues {
        let dt = SLOW_TICK_US as f64 * 1e-6;
        let [a, b, c, d] = &mut self.processes;
        SlowValues {
            gust: a.step(dt, &mut self.rng),
            wind_turn: b.step(dt, &mut self.rng),
            current_speed: c.step(dt, &mut self.rng),
            current_turn: d.step(dt, &mut self.rng),
        }
    }

    /// The values at `t_us`, times asked for in order (an earlier time than the last: the
    /// caller starts a new sea).
    pub fn at(&mut self, t_us: u64) -> SlowValues {
        while (self.tick + 1) * SLOW_TICK_US <= t_us {
            self.tick += 1;
            self.at = self.next;
            self.next = self.draw();
        }
        let f = (t_us - self.tick * SLOW_TICK_US) as f64 / SLOW_TICK_US as f64;
        self.at.lerp(&self.next, f)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussMarkov {
    pub sigma: f64,
    pub time_constant_s: f64,
    pub value: f64,
}

impl GaussMarkov {
    /// Starts at 0 (the mean), as a scenario's numbers say what the sea is at t = 0.
    pub fn new(sigma: f64, time_constant_s: f64) -> Self {
        Self {
            sigma,
            time_constant_s,
            value: 0.0,
        }
    }

    pub fn step(&mut self, dt: f64, rng: &mut Pcg64Mcg) -> f64 {
        if self.sigma > 0.0 && self.time_constant_s > 0.0 && dt > 0.0 {
            let phi = (-dt / self.time_constant_s).exp();
            let n: f64 = StandardNormal.sample(rng);
            self.value = phi * self.value + self.sigma * (1.0 - phi * phi).sqrt() * n;
        }
        self.value
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn the_slow_sea_is_the_same_whatever_the_times_it_is_asked_at() {
        let mut fine = SlowSea::new(4, (1.5, 10.0), (10.0, 10.0), (0.05, 60.0), (5.0, 60.0));
        let mut coarse = fine.clone();
        let mut at_coarse = Vec::new();
        for k in 0..=1000u64 {
            at_coarse.push((k * 37_000, coarse.at(k * 37_000)));
        }
        let mut k = 0;
        for t in (0..=37_000_000u64).step_by(1000) {
            let v = fine.at(t);
            if at_coarse[k].0 == t {
                assert_eq!(v, at_coarse[k].1, "at {t} µs");
                k += 1;
            }
        }
        assert_eq!(k, at_coarse.len());
        // Continuous between ticks, and moving.
        let mut s = SlowSea::new(4, (1.5, 10.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0));
        let (a, b) = (s.at(SLOW_TICK_US - 1).gust, s.at(SLOW_TICK_US).gust);
        assert!((a - b).abs() < 1e-3 && b != 0.0, "{a} {b}");
    }

    #[test]
    fn the_process_is_stationary_at_sigma_whatever_the_step() {
        for dt in [0.001, 0.1] {
            let mut rng = Pcg64Mcg::seed_from_u64(3);
            let mut p = GaussMarkov::new(2.0, 5.0);
            let n = (20_000.0 / dt) as usize;
            let mut sum2 = 0.0;
            let mut count = 0.0;
            for i in 0..n {
                let x = p.step(dt, &mut rng);
                // One sample every 1 s: nearly independent draws well past the start.
                if i as f64 * dt > 50.0 && i % ((1.0 / dt) as usize) == 0 {
                    sum2 += x * x;
                    count += 1.0;
                }
            }
            let sd = (sum2 / count).sqrt();
            assert!((sd - 2.0).abs() < 0.15, "dt {dt}: σ {sd}");
        }
    }
}
