//! The incremental model of online DHP (Zhou, van Kampen and Chu): over one control
//! interval `x(t+1) - x(t) ~ F (x(t) - x(t-1)) + G (u(t) - u(t-1))`, with `F` and `G`
//! identified by recursive least squares with exponential forgetting from the
//! measured states and the commands given. `F` and `G` then stand in for the step
//! sensitivities `dF/dx`, `dF/du` in the DHP targets.
//!
//! The regressor is `[dx (n components), du]`: the state's components in slots
//! `0..n`, the command's increment in slot 4, whatever `n` (3, or 4 with the lag). The
//! unused slots have zero covariance and so never move.

use nalgebra::{Matrix4, SMatrix, SVector, Vector4};

type Regressor = SVector<f64, 5>;
type Covariance = SMatrix<f64, 5, 5>;
/// One column per predicted state component, one row per regressor slot.
type Parameters = SMatrix<f64, 5, 4>;

const U_SLOT: usize = 4;

#[derive(Debug, Clone, PartialEq)]
pub struct IncrementalModel {
    n: usize,
    theta: Parameters,
    covariance: Covariance,
    /// The covariance is divided by the forgetting factor only while its trace stays
    /// below the initial one: without excitation (near trim) it would grow without
    /// bound and the next sample would throw the estimate away.
    max_trace: f64,
    forgetting: f64,
    updates: usize,
}

impl IncrementalModel {
    /// The prior `F0`, `G0` (on the first `n` components) trusted as `covariance * I`.
    pub fn new(
        n: usize,
        f0: &Matrix4<f64>,
        g0: &Vector4<f64>,
        covariance: f64,
        forgetting: f64,
    ) -> IncrementalModel {
        assert!((1..=4).contains(&n), "state dimension {n}");
        let mut theta = Parameters::zeros();
        let mut p = Covariance::zeros();
        for r in 0..n {
            for c in 0..n {
                // theta's column r predicts component r: row c is dF_rc.
                theta[(c, r)] = f0[(r, c)];
            }
            theta[(U_SLOT, r)] = g0[r];
            p[(r, r)] = covariance;
        }
        p[(U_SLOT, U_SLOT)] = covariance;
        IncrementalModel {
            n,
            theta,
            max_trace: p.trace(),
            covariance: p,
            forgetting,
            updates: 0,
        }
    }

    fn regressor(&self, dx: &Vector4<f64>, du: f64) -> Regressor {
        let mut phi = Regressor::zeros();
        for i in 0..self.n {
            phi[i] = dx[i];
        }
        phi[U_SLOT] = du;
        phi
    }

    /// The predicted increment `F dx + G du`.
    pub fn predict(&self, dx: &Vector4<f64>, du: f64) -> Vector4<f64> {
        self.theta.transpose() * self.regressor(dx, du)
    }

    /// One sample: the increment `dx_next` that followed `dx`, `du`.
    pub fn update(&mut self, dx: &Vector4<f64>, du: f64, dx_next: &Vector4<f64>) {
        let phi = self.regressor(dx, du);
        let p_phi = self.covariance * phi;
        let gain = p_phi / (self.forgetting + phi.dot(&p_phi));
        let mut error = *dx_next - self.predict(dx, du);
        for i in self.n..4 {
            error[i] = 0.0;
        }
        self.theta += gain * error.transpose();
        self.covariance -= gain * p_phi.transpose();
        // Symmetric by construction, kept so against rounding.
        self.covariance = (self.covariance + self.covariance.transpose()) * 0.5;
        if self.covariance.trace() / self.forgetting <= self.max_trace {
            self.covariance /= self.forgetting;
        }
        self.updates += 1;
    }

    /// `F`, the estimate of `dF/dx` (zero beyond `n`).
    pub fn f(&self) -> Matrix4<f64> {
        let mut f = Matrix4::zeros();
        for r in 0..self.n {
            for c in 0..self.n {
                f[(r, c)] = self.theta[(c, r)];
            }
        }
        f
    }

    /// `G`, the estimate of `dF/du`.
    pub fn g(&self) -> Vector4<f64> {
        let mut g = Vector4::zeros();
        for r in 0..self.n {
            g[r] = self.theta[(U_SLOT, r)];
        }
        g
    }

    /// Samples taken since the prior.
    pub fn updates(&self) -> usize {
        self.updates
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A stable linear system `x+ = A x + B u` (Gershgorin: spectral radius below 0.95), driven by a random command: its
    /// increments obey `dx+ = A dx + B du` exactly. What is left of the (wrong) prior
    /// decays with the forgetting. One input excites the increments mostly along `B`,
    /// so `F`'s other directions are learnt slowly: below 1e-3 after 3000 samples.
    fn converges_on(
        n: usize,
        seed: u64,
        forgetting: f64,
    ) -> (Matrix4<f64>, Vector4<f64>, IncrementalModel) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut a = Matrix4::zeros();
        let mut b = Vector4::zeros();
        for r in 0..n {
            for c in 0..n {
                a[(r, c)] =
                    if r == c { 0.8 } else { 0.0 } + 0.05 * (2.0 * rng.random::<f64>() - 1.0);
            }
            b[r] = 2.0 * rng.random::<f64>() - 1.0;
        }
        // A deliberately wrong prior: the identity and no control effect.
        let mut model =
            IncrementalModel::new(n, &Matrix4::identity(), &Vector4::zeros(), 1e3, forgetting);
        let (mut x, mut u) = (Vector4::zeros(), 0.0);
        let (mut dx, mut du) = (Vector4::zeros(), 0.0);
        for _ in 0..3000 {
            let u_next: f64 = 2.0 * rng.random::<f64>() - 1.0;
            let x_next = a * x + b * u;
            let dx_next = x_next - x;
            model.update(&dx, du, &dx_next);
            du = u_next - u;
            (x, u, dx) = (x_next, u_next, dx_next);
        }
        (a, b, model)
    }

    #[test]
    fn rls_identifies_a_linear_system() {
        let (a, b, model) = converges_on(3, 1, 0.995);
        assert!((model.f() - a).abs().max() < 1e-3, "{} vs {}", model.f(), a);
        assert!((model.g() - b).abs().max() < 1e-3, "{} vs {}", model.g(), b);
        assert_eq!(model.updates(), 3000);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// On regressors that excite every direction, any `F`, `G` (of any size) is
        /// recovered from a wrong prior within 200 samples.
        #[test]
        fn rls_recovers_any_model_from_rich_data(n in 1usize..=4, seed in any::<u64>(), forgetting in 0.98f64..=1.0) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut f = Matrix4::zeros();
            let mut g = Vector4::zeros();
            for r in 0..n {
                for c in 0..n {
                    f[(r, c)] = 2.0 * rng.random::<f64>() - 1.0;
                }
                g[r] = 2.0 * rng.random::<f64>() - 1.0;
            }
            let mut model = IncrementalModel::new(n, &Matrix4::identity(), &Vector4::zeros(), 1e3, forgetting);
            for _ in 0..200 {
                let mut dx = Vector4::zeros();
                for v in dx.iter_mut().take(n) {
                    *v = 2.0 * rng.random::<f64>() - 1.0;
                }
                let du = 2.0 * rng.random::<f64>() - 1.0;
                model.update(&dx, du, &(f * dx + g * du));
            }
            prop_assert!((model.f() - f).abs().max() < 1e-4);
            prop_assert!((model.g() - g).abs().max() < 1e-4);
        }
    }

    #[test]
    fn without_excitation_the_covariance_stays_bounded() {
        let mut m = IncrementalModel::new(3, &Matrix4::identity(), &Vector4::zeros(), 10.0, 0.9);
        let zero = Vector4::zeros();
        for _ in 0..10_000 {
            m.update(&zero, 0.0, &zero);
        }
        assert!(m.covariance.trace() <= m.max_trace * (1.0 + 1e-12));
        assert_eq!(m.f(), {
            let mut f = Matrix4::identity();
            f[(3, 3)] = 0.0;
            f
        });
    }
}
