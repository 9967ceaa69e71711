//! Seeded Gaussian noise (PCG64, reproducible across platforms), or none at all.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

pub struct Noise {
    rng: Option<Pcg64Mcg>,
}

impl Noise {
    pub fn seeded(seed: u64) -> Self {
        Self {
            rng: Some(Pcg64Mcg::seed_from_u64(seed)),
        }
    }

    /// No noise: every draw is 0.
    pub fn none() -> Self {
        Self { rng: None }
    }

    /// An independent stream for another sensor, seeded from this one (none from none), so
    /// that adding a sensor to a file leaves the others' noise as it was.
    pub fn fork(&mut self, salt: u64) -> Noise {
        match &self.rng {
            Some(rng) => {
                let mut copy = rng.clone();
                let seed: u64 = rand::Rng::random(&mut copy);
                Noise::seeded(seed ^ salt)
            }
            None => Noise::none(),
        }
    }

    /// True for the stream that never draws (`--no-noise`).
    pub fn is_none(&self) -> bool {
        self.rng.is_none()
    }

    pub fn scalar(&mut self, sigma: f64) -> f64 {
        match &mut self.rng {
            Some(rng) if sigma > 0.0 => {
                let z: f64 = StandardNormal.sample(rng);
                sigma * z
            }
            _ => 0.0,
        }
    }

    pub fn vector(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.scalar(sigma), self.scalar(sigma), self.scalar(sigma))
    }
}
