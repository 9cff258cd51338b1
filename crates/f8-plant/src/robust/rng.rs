//! The episode's random streams: SplitMix64 (Steele, Lea and Flood 2014), one
//! stream per table, all from the episode seed. Each table has its own stream, so
//! that turning the sensor noise on does not change the plant drawn, nor the gusts.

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
    /// The second normal of the last polar pair.
    spare: Option<f64>,
}

const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

impl Stream {
    pub fn new(seed: u64, purpose: Purpose) -> Stream {
        let mut s = Stream {
            state: seed ^ (purpose as u64).wrapping_mul(0xD1B5_4A32_D192_ED03),
            spare: None,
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

    /// Standard normal (Marsaglia's polar method).
    #[inline]
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        loop {
            let u = 2.0 * self.uniform() - 1.0;
            let v = 2.0 * self.uniform() - 1.0;
            let s = u * u + v * v;
            if s > 0.0 && s < 1.0 {
                let k = (-2.0 * s.ln() / s).sqrt();
                self.spare = Some(v * k);
                return u * k;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_have_unit_variance_and_streams_differ() {
        let mut s = Stream::new(7, Purpose::Sensor);
        let n = 200_000;
        let (mut sum, mut sq) = (0.0, 0.0);
        for _ in 0..n {
            let z = s.normal();
            sum += z;
            sq += z * z;
        }
        let mean = sum / n as f64;
        let var = sq / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.01, "{var}");
        let a = Stream::new(7, Purpose::Sensor).next_u64();
        let b = Stream::new(7, Purpose::Turbulence).next_u64();
        let c = Stream::new(8, Purpose::Sensor).next_u64();
        assert!(a != b && a != c);
    }
}
