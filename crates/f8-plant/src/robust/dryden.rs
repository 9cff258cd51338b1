//! Dryden vertical turbulence (MIL-F-8785C, MIL-HDBK-1797) sampled at the control
//! interval: the forming filter
//! `H(s) = K (1 + sqrt(3) T s) / (1 + T s)^2`, `T = L_w / V`, in state space,
//! discretised exactly (its transition matrix in closed form, the noise covariance
//! `P - Phi P Phi^T` from the stationary one), and started from its stationary
//! distribution. The samples are then exactly a stationary Gaussian sequence with the
//! Dryden autocorrelation `sigma^2 (1 - tau / (2T)) e^(-tau/T)` at the sample times.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Dryden {
    /// The transition over one control interval.
    phi: [[f64; 2]; 2],
    /// Lower Cholesky factor of the noise covariance over one interval.
    noise: [[f64; 2]; 2],
    /// Lower Cholesky factor of the stationary covariance.
    stationary: [[f64; 2]; 2],
    /// The output row: w_g = c x, m/s.
    c: [f64; 2],
    /// `T = L_w / V`, s.
    pub time_scale_s: f64,
    pub sigma_m_s: f64,
}

fn cholesky(a: [[f64; 2]; 2]) -> [[f64; 2]; 2] {
    let l11 = a[0][0].max(0.0).sqrt();
    let l21 = if l11 > 0.0 { a[1][0] / l11 } else { 0.0 };
    // Rounding may leave a hair below zero where the covariance is near rank one.
    let l22 = (a[1][1] - l21 * l21).max(0.0).sqrt();
    [[l11, 0.0], [l21, l22]]
}

impl Dryden {
    /// The filter of intensity `sigma_m_s` and scale length `scale_length_m` at
    /// airspeed `airspeed_m_s`, sampled every `dt_s`.
    pub fn new(sigma_m_s: f64, scale_length_m: f64, airspeed_m_s: f64, dt_s: f64) -> Dryden {
        let t = scale_length_m / airspeed_m_s;
        // x1'' + (2/T) x1' + x1 / T^2 = white noise of unit intensity: the
        // stationary covariance is diag(T^3 / 4, T / 4), and y = x1 + sqrt(3) T x2
        // has variance T^3; c scales it to sigma^2.
        let p = [[t * t * t / 4.0, 0.0], [0.0, t / 4.0]];
        let k = sigma_m_s / (t * t * t).sqrt();
        let c = [k, k * 3f64.sqrt() * t];
        // A double pole at -1/T: e^(A h) = e^(-h/T) (I + (A + I/T) h).
        let h = dt_s;
        let e = (-h / t).exp();
        let phi = [
            [e * (1.0 + h / t), e * h],
            [-e * h / (t * t), e * (1.0 - h / t)],
        ];
        // Q = P - Phi P Phi^T.
        let mut q = [[0.0; 2]; 2];
        for (i, row) in q.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                let phi_p_phi: f64 = (0..2).map(|k| phi[i][k] * p[k][k] * phi[j][k]).sum();
                *v = p[i][j] - phi_p_phi;
            }
        }
        Dryden {
            phi,
            noise: cholesky(q),
            stationary: cholesky(p),
            c,
            time_scale_s: t,
            sigma_m_s,
        }
    }

    /// A draw from the stationary distribution, from two standard normals.
    #[inline(always)]
    pub fn start(&self, [n1, n2]: [f64; 2]) -> [f64; 2] {
        let l = &self.stationary;
        [l[0][0] * n1, l[1][0] * n1 + l[1][1] * n2]
    }

    /// The state one control interval on, driven by two standard normals.
    #[inline(always)]
    pub fn next(&self, x: [f64; 2], [n1, n2]: [f64; 2]) -> [f64; 2] {
        let (f, l) = (&self.phi, &self.noise);
        [
            f[0][0] * x[0] + f[0][1] * x[1] + l[0][0] * n1,
            f[1][0] * x[0] + f[1][1] * x[1] + (l[1][0] * n1 + l[1][1] * n2),
        ]
    }

    /// The vertical gust velocity, m/s.
    #[inline(always)]
    pub fn output(&self, x: [f64; 2]) -> f64 {
        self.c[0] * x[0] + self.c[1] * x[1]
    }

    /// The Dryden autocorrelation at lag `tau_s`, as a fraction of the variance.
    pub fn correlation(&self, tau_s: f64) -> f64 {
        let r = tau_s.abs() / self.time_scale_s;
        (1.0 - 0.5 * r) * (-r).exp()
    }
}
