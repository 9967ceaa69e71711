//! The slow randomness of the sea: first-order Gauss–Markov processes, ẋ = −x/τ + w, sampled
//! exactly at each step (x_{k+1} = φ·x_k + σ·√(1−φ²)·n, φ = e^{−Δt/τ}), so the statistics do
//! not depend on the step size: stationary at standard deviation σ, correlated over τ.

use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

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
