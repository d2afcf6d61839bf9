//! Helpers shared by the integration tests.
#![allow(dead_code)] // each test crate uses a part

/// A deterministic pseudo-random sequence (a 64-bit LCG).
pub struct Lcg(pub u64);

impl Lcg {
    /// The next 53 random bits.
    pub fn bits(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 11
    }

    /// The next value in [-1, 1).
    pub fn unit(&mut self) -> f64 {
        (self.bits() as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// The next integer in `0..n`.
    pub fn below(&mut self, n: usize) -> usize {
        (self.bits() % n as u64) as usize
    }
}

/// Equal to 1e-12, relative to the larger magnitude (absolute near 0).
pub fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
}
