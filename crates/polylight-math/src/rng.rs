//! A small, fully specified pseudo-random generator (PCG32, O'Neill 2014),
//! seeded by SplitMix64 hashing of a key such as `(pixel, sample, seed)`.
//!
//! We keep our own rather than a crate's so that the streams behind seeded
//! results (the SH lobe set, Monte Carlo references) can never change under a
//! dependency upgrade; the algorithm is ten lines and its output is pinned by a
//! golden-value test below.

/// SplitMix64 finaliser: a bijective 64-bit hash with good avalanche.
#[inline]
#[must_use]
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Hashes a key of several integers into one 64-bit seed.
#[must_use]
pub fn hash_key(parts: &[u64]) -> u64 {
    parts.iter().fold(0x243F_6A88_85A3_08D3, |h, &p| splitmix64(h ^ splitmix64(p)))
}

/// PCG32 (XSH-RR output, 64-bit LCG state).
#[derive(Debug, Clone)]
pub struct Pcg32 {
    state: u64,
    inc: u64,
}

impl Pcg32 {
    const MULT: u64 = 6_364_136_223_846_793_005;

    /// A generator for `seed` on stream `stream`.
    #[must_use]
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut rng = Self { state: 0, inc: (stream << 1) | 1 };
        rng.next_u32();
        rng.state = rng.state.wrapping_add(seed);
        rng.next_u32();
        rng
    }

    /// A generator keyed by several integers (e.g. `[pixel, sample, seed]`).
    #[must_use]
    pub fn from_key(parts: &[u64]) -> Self {
        let h = hash_key(parts);
        Self::new(h, splitmix64(h))
    }

    /// The next 32 random bits.
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(Self::MULT).wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        let hi = u64::from(self.next_u32()) << 21;
        let lo = u64::from(self.next_u32()) >> 11;
        ((hi | lo) as f64) * (1.0 / (1u64 << 53) as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pins the stream: the PCG32 reference implementation (pcg32-demo,
    /// seed 42, stream 54) prints these first six outputs.
    #[test]
    fn pcg32_matches_reference_stream() {
        let mut rng = Pcg32::new(42, 54);
        let got: Vec<u32> = (0..6).map(|_| rng.next_u32()).collect();
        assert_eq!(got, [0xa15c02b7, 0x7b47f409, 0xba1d3330, 0x83d2f293, 0xbfa4784b, 0xcbed606e]);
    }

    #[test]
    fn next_f64_is_in_unit_interval_with_mean_one_half() {
        let mut rng = Pcg32::from_key(&[1, 2, 3]);
        let n = 100_000;
        let mut sum = 0.0;
        for _ in 0..n {
            let u = rng.next_f64();
            assert!((0.0..1.0).contains(&u));
            sum += u;
        }
        // Standard error of the mean is sqrt(1/12/n) ≈ 9.1e-4; allow 5σ.
        assert!((sum / n as f64 - 0.5).abs() < 5.0 * 9.2e-4);
    }
}
