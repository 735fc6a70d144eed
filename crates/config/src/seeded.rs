//! [`Seeded`]: the one seeded generator of the cell's random draws (fidelity scenes,
//! experiment participants, the plant's sensor noise).

use rand::distr::Open01;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// A reproducible generator: xoshiro256++ (`rand_xoshiro`) seeded from a `u64` through
/// SplitMix64. The same seed gives the same draws on every platform and in every build;
/// the state is four words inline, so drawing never allocates.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Seeded(Xoshiro256PlusPlus);

impl Seeded {
    /// The generator of `seed` (any value, zero included).
    pub fn new(seed: u64) -> Self {
        Seeded(Xoshiro256PlusPlus::seed_from_u64(seed))
    }

    /// Uniform in [0, 1), 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        self.0.random()
    }

    /// Uniform in [`lo`, `hi`): `lo + (hi − lo) · u`, `u` from [`Seeded::uniform`]; `lo`
    /// when the two are equal.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// A seed for another generator, drawn from this one (64 random bits), so that the
    /// two streams are not the same one shifted.
    pub fn seed(&mut self) -> u64 {
        rand::Rng::next_u64(&mut self.0)
    }

    /// Standard normal (mean 0, standard deviation 1), Box–Muller on two uniform draws.
    pub fn gauss(&mut self) -> f64 {
        // Open at 0, so that the logarithm is finite.
        let a: f64 = self.0.sample(Open01);
        let b = self.uniform();
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::Seeded;

    #[test]
    fn a_seed_gives_its_draws_and_another_seed_others() {
        let draws = |seed| {
            let mut g = Seeded::new(seed);
            (0..8).map(|_| g.uniform()).collect::<Vec<_>>()
        };
        assert_eq!(draws(7), draws(7));
        assert_ne!(draws(7), draws(8));
        assert!(draws(0).iter().all(|u| (0.0..1.0).contains(u)));
    }

    #[test]
    fn ranges_and_gaussians_have_their_moments() {
        let mut g = Seeded::new(2026);
        let n = 100_000;
        let r: Vec<f64> = (0..n).map(|_| g.range(-2.0, 3.0)).collect();
        assert!(r.iter().all(|v| (-2.0..3.0).contains(v)));
        let mean = r.iter().sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 0.02, "{mean}");
        assert_eq!(g.range(1.5, 1.5), 1.5);
        let z: Vec<f64> = (0..n).map(|_| g.gauss()).collect();
        let mean = z.iter().sum::<f64>() / n as f64;
        let var = z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        assert!(z.iter().all(|v| v.is_finite()));
        assert!(mean.abs() < 0.02 && (var - 1.0).abs() < 0.02, "mean {mean}, variance {var}");
    }
}
