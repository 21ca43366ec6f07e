//! Seeded, deterministic uniform noise.

use super::error::{SimError, check_nonneg};

/// Uniform noise on \[-bound, bound\] from a SplitMix64 generator: the same seed gives the same
/// sequence on every run and machine (integer arithmetic plus one exactly rounded affine map).
///
/// ```
/// use gearforge_core::sim::Noise;
/// let mut a = Noise::new(42, 0.1).unwrap();
/// let mut b = Noise::new(42, 0.1).unwrap();
/// let x = a.sample();
/// assert_eq!(x, b.sample());
/// assert!(x.abs() <= 0.1);
/// ```
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Noise {
    seed: u64,
    state: u64,
    bound_bits: u64,
}

impl Noise {
    /// A generator with the given seed and bound (finite, >= 0).
    pub fn new(seed: u64, bound: f64) -> Result<Self, SimError> {
        check_nonneg("noise bound", bound)?;
        Ok(Noise {
            seed,
            state: seed,
            bound_bits: bound.to_bits(),
        })
    }

    /// The bound.
    pub fn bound(&self) -> f64 {
        f64::from_bits(self.bound_bits)
    }

    /// The seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// A generator with the same bound and another seed, at the start of its sequence.
    ///
    /// ```
    /// use gearforge_core::sim::Noise;
    /// let a = Noise::new(1, 0.1).unwrap();
    /// assert_eq!(a.reseeded(2), Noise::new(2, 0.1).unwrap());
    /// ```
    pub fn reseeded(&self, seed: u64) -> Noise {
        Noise {
            seed,
            state: seed,
            bound_bits: self.bound_bits,
        }
    }

    /// Restarts the sequence from the seed.
    pub fn reset(&mut self) {
        self.state = self.seed;
    }

    /// The next raw 64-bit SplitMix64 output.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// The next uniform value on \[0, 1) with 53 random bits.
    pub fn next_unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// The next uniform value on \[-bound, bound\].
    pub fn sample(&mut self) -> f64 {
        let b = self.bound();
        (2.0 * self.next_unit() - 1.0) * b
    }
}
