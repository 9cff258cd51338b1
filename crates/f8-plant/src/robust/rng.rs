//! The episode's random streams: SplitMix64 (Steele, Lea and Flood 2014), one
//! stream per table, all from the episode seed. Each table has its own stream, so
//! that turning the sensor noise on does not change the plant drawn, nor the gusts.
//! The per-episode draws (the coefficients, the fault) take uniforms in order from a
//! `Stream`; the per-interval normals (turbulence, sensors) are addressed by counter
//! (`gauss`), from a key of the same seed and purpose.

use serde::{Deserialize, Serialize};

/// Which table a stream serves.
#[derive(Debug, Clone, Copy)]
pub enum Purpose {
    Uncertainty = 1,
    Fault = 2,
    Turbulence = 3,
    Sensor = 4,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stream {
    state: u64,
}

pub(crate) const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

impl Stream {
    pub fn new(seed: u64, purpose: Purpose) -> Stream {
        let mut s = Stream {
            state: seed ^ (purpose as u64).wrapping_mul(0xD1B5_4A32_D192_ED03),
        };
        // One output first: seeds that differ in few bits start far apart.
        s.state = s.next_u64();
        s
    }

    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1), 53 bits.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniforms_are_uniform_and_streams_differ() {
        let mut s = Stream::new(7, Purpose::Uncertainty);
        let n = 200_000;
        let (mut sum, mut sq) = (0.0, 0.0);
        for _ in 0..n {
            let u = s.uniform();
            assert!((0.0..1.0).contains(&u));
            sum += u;
            sq += u * u;
        }
        let mean = sum / n as f64;
        let var = sq / n as f64 - mean * mean;
        // Sampling errors: 0.00065 and 0.00019; five of them is the bound.
        assert!((mean - 0.5).abs() < 0.0033, "{mean}");
        assert!((var - 1.0 / 12.0).abs() < 0.001, "{var}");
        let a = Stream::new(7, Purpose::Sensor).next_u64();
        let b = Stream::new(7, Purpose::Turbulence).next_u64();
        let c = Stream::new(8, Purpose::Sensor).next_u64();
        assert!(a != b && a != c);
    }
}
