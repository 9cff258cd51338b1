//! Least-squares fits of a network to targets: Levenberg-Marquardt (the optimiser of
//! the paper's MATLAB toolbox, `trainlm`) and Adam.
//!
//! The residual of output `k` is divided by the network's output scale, so that every
//! output weighs the same whatever its units and the damping means the same for every
//! network.

use nalgebra::{DMatrix, DVector};
use rand::seq::SliceRandom;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::config::limits::{ADAM_BATCH_SIZE, FIT_ITERATIONS};
use crate::config::ConfigError;
use crate::gram::{self, Packed};
use crate::net::Network;

/// Inputs and targets, sample-major.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Dataset {
    pub inputs: Vec<f64>,
    pub targets: Vec<f64>,
    pub n_in: usize,
    pub n_out: usize,
}

impl Dataset {
    pub fn new(n_in: usize, n_out: usize) -> Dataset {
        Dataset {
            n_in,
            n_out,
            ..Dataset::default()
        }
    }

    pub fn push(&mut self, x: &[f64], target: &[f64]) {
        debug_assert_eq!(x.len(), self.n_in);
        debug_assert_eq!(target.len(), self.n_out);
        self.inputs.extend_from_slice(x);
        self.targets.extend_from_slice(target);
    }

    pub fn len(&self) -> usize {
        self.inputs.len().checked_div(self.n_in).unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn input(&self, i: usize) -> &[f64] {
        &self.inputs[i * self.n_in..(i + 1) * self.n_in]
    }

    pub fn target(&self, i: usize) -> &[f64] {
        &self.targets[i * self.n_out..(i + 1) * self.n_out]
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Optimizer {
    /// Levenberg-Marquardt on the normal equations (`J^T J + mu I`), mu adapted by 10x.
    #[serde(rename = "levenberg-marquardt")]
    LevenbergMarquardt,
    /// Adam on shuffled mini-batches.
    #[serde(rename = "adam")]
    Adam,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FitConfig {
    pub optimizer: Optimizer,
    /// Accepted Levenberg-Marquardt steps per fit at most.
    pub lm_iterations: usize,
    /// Initial damping mu of Levenberg-Marquardt.
    pub lm_damping: f64,
    /// Passes over the data per Adam fit.
    pub adam_epochs: usize,
    pub adam_learning_rate: f64,
    pub adam_batch_size: usize,
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig {
            optimizer: Optimizer::LevenbergMarquardt,
            lm_iterations: 30,
            lm_damping: 1e-3,
            adam_epochs: 60,
            adam_learning_rate: 3e-3,
            adam_batch_size: 32,
        }
    }
}

impl FitConfig {
    pub fn validate(&self, section: &str) -> Result<(), ConfigError> {
        let key = |name: &str| format!("{section}.{name}");
        for (name, v, max, rule) in [
            (
                "lm_iterations",
                self.lm_iterations,
                FIT_ITERATIONS,
                "must be in 1..=100000",
            ),
            (
                "adam_epochs",
                self.adam_epochs,
                FIT_ITERATIONS,
                "must be in 1..=100000",
            ),
            (
                "adam_batch_size",
                self.adam_batch_size,
                ADAM_BATCH_SIZE,
                "must be in 1..=1000000",
            ),
        ] {
            if !(1..=max).contains(&v) {
                return Err(ConfigError::invalid(key(name), v, rule));
            }
        }
        if !(self.lm_damping.is_finite() && self.lm_damping > 0.0) {
            return Err(ConfigError::invalid(
                key("lm_damping"),
                self.lm_damping,
                "must be positive",
            ));
        }
        if !(self.adam_learning_rate.is_finite() && self.adam_learning_rate > 0.0) {
            return Err(ConfigError::invalid(
                key("adam_learning_rate"),
                self.adam_learning_rate,
                "must be positive",
            ));
        }
        Ok(())
    }
}

/// Root-mean-square scaled residual before and after a fit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    pub rms_before: f64,
    pub rms_after: f64,
}

/// `1/2 sum r^2` over the data.
fn loss(net: &Network, data: &Dataset) -> f64 {
    let prepared = net.prepare();
    let mut s = 0.0;
    for i in 0..data.len() {
        let y = prepared.forward(data.input(i));
        for ((y, t), scale) in y.iter().zip(data.target(i)).zip(&net.output_scale) {
            s += ((y - t) / scale).powi(2);
        }
    }
    0.5 * s
}

fn rms(loss: f64, data: &Dataset) -> f64 {
    (2.0 * loss / (data.len() * data.n_out).max(1) as f64).sqrt()
}

pub fn fit<R: Rng + ?Sized>(
    net: &mut Network,
    data: &Dataset,
    config: &FitConfig,
    rng: &mut R,
) -> FitReport {
    assert_eq!(net.inputs(), data.n_in);
    assert_eq!(net.outputs(), data.n_out);
    let before = loss(net, data);
    if data.is_empty() {
        return FitReport {
            rms_before: 0.0,
            rms_after: 0.0,
        };
    }
    let after = match config.optimizer {
        Optimizer::LevenbergMarquardt => levenberg_marquardt(net, data, config, before),
        Optimizer::Adam => adam(net, data, config, rng),
    };
    FitReport {
        rms_before: rms(before, data),
        rms_after: rms(after, data),
    }
}

/// `J^T J` and `J^T r` of the scaled residuals, bit for bit nalgebra's `tr_mul` of
/// the column-major Jacobian (see [`crate::gram`]: the same sums, blocked).
fn normal_equations(net: &Network, data: &Dataset) -> (DMatrix<f64>, DVector<f64>) {
    let p = net.parameters();
    let rows = data.len() * data.n_out;
    let mut jacobian = Packed::zeros(rows, p);
    let mut residual = vec![0.0; rows];
    let prepared = net.prepare_weights();
    for i in 0..data.len() {
        let (y, jac) = prepared.forward_with_weight_jacobian(data.input(i));
        for k in 0..data.n_out {
            let s = net.output_scale[k];
            let r = i * data.n_out + k;
            residual[r] = (y[k] - data.target(i)[k]) / s;
            for (a, v) in jac[k * p..(k + 1) * p].iter().enumerate() {
                jacobian.set(r, a, v / s);
            }
        }
    }
    (gram::jtj(&jacobian), gram::jtr(&jacobian, &residual))
}

fn levenberg_marquardt(
    net: &mut Network,
    data: &Dataset,
    config: &FitConfig,
    mut current: f64,
) -> f64 {
    let mut mu = config.lm_damping;
    let p = net.parameters();
    for _ in 0..config.lm_iterations {
        let (jtj, jtr) = normal_equations(net, data);
        let mut accepted = false;
        while mu < 1e10 {
            let mut a = jtj.clone();
            for d in 0..p {
                a[(d, d)] += mu;
            }
            let Some(chol) = a.cholesky() else {
                mu *= 10.0;
                continue;
            };
            let step = chol.solve(&jtr);
            let mut trial = net.clone();
            for (w, s) in trial.weights.iter_mut().zip(step.iter()) {
                *w -= s;
            }
            let l = loss(&trial, data);
            if l.is_finite() && l < current {
                *net = trial;
                let gain = (current - l) / current.max(1e-300);
                current = l;
                mu = (mu * 0.1).max(1e-12);
                accepted = true;
                if gain < 1e-10 {
                    return current;
                }
                break;
            }
            mu *= 10.0;
        }
        if !accepted {
            break;
        }
    }
    current
}

fn adam<R: Rng + ?Sized>(
    net: &mut Network,
    data: &Dataset,
    config: &FitConfig,
    rng: &mut R,
) -> f64 {
    let p = net.parameters();
    let (beta1, beta2, eps) = (0.9f64, 0.999f64, 1e-8);
    let mut m = vec![0.0; p];
    let mut v = vec![0.0; p];
    let mut order: Vec<usize> = (0..data.len()).collect();
    let mut t = 0i32;
    let mut grad = vec![0.0; p];
    for _ in 0..config.adam_epochs {
        order.shuffle(rng);
        for batch in order.chunks(config.adam_batch_size) {
            grad.iter_mut().for_each(|g| *g = 0.0);
            let prepared = net.prepare_weights();
            for &i in batch {
                let (y, jac) = prepared.forward_with_weight_jacobian(data.input(i));
                for k in 0..data.n_out {
                    let s = net.output_scale[k];
                    let r = (y[k] - data.target(i)[k]) / (s * s);
                    for (g, j) in grad.iter_mut().zip(&jac[k * p..(k + 1) * p]) {
                        *g += r * j;
                    }
                }
            }
            t += 1;
            let (c1, c2) = (1.0 - beta1.powi(t), 1.0 - beta2.powi(t));
            let inv = 1.0 / batch.len() as f64;
            for q in 0..p {
                let g = grad[q] * inv;
                m[q] = beta1 * m[q] + (1.0 - beta1) * g;
                v[q] = beta2 * v[q] + (1.0 - beta2) * g * g;
                net.weights[q] -=
                    config.adam_learning_rate * (m[q] / c1) / ((v[q] / c2).sqrt() + eps);
            }
        }
    }
    loss(net, data)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::net::Origin;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn sine_data() -> Dataset {
        let mut d = Dataset::new(2, 2);
        for i in 0..200 {
            let a = -1.0 + 2.0 * (i % 20) as f64 / 19.0;
            let b = -1.0 + 2.0 * (i / 20) as f64 / 9.0;
            d.push(&[a, b], &[(2.0 * a).sin() * b, a * a - 0.5 * b]);
        }
        d
    }

    #[test]
    fn both_optimisers_reduce_the_residual() {
        for optimizer in [Optimizer::LevenbergMarquardt, Optimizer::Adam] {
            let mut rng = ChaCha8Rng::seed_from_u64(1);
            let mut net = Network::new(
                [2, 8, 8, 2],
                vec![1.0; 2],
                vec![1.0; 2],
                Origin::Free,
                1.0,
                &mut rng,
            );
            let config = FitConfig {
                optimizer,
                lm_iterations: 100,
                adam_epochs: 300,
                ..FitConfig::default()
            };
            let report = fit(&mut net, &sine_data(), &config, &mut rng);
            assert!(
                report.rms_after < 0.05 && report.rms_after < 0.2 * report.rms_before,
                "{optimizer:?}: {report:?}"
            );
        }
    }

    #[test]
    fn normal_equations_match_the_weight_jacobian() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let net = Network::new(
            [2, 3, 3, 2],
            vec![1.0; 2],
            vec![0.5, 2.0],
            Origin::Flat,
            1.0,
            &mut rng,
        );
        let data = sine_data();
        let (jtj, jtr) = normal_equations(&net, &data);
        // The gradient of the loss by central differences is J^T r.
        let h = 1e-6;
        for q in 0..net.parameters() {
            let (mut a, mut b) = (net.clone(), net.clone());
            a.weights[q] += h;
            b.weights[q] -= h;
            let fd = (loss(&a, &data) - loss(&b, &data)) / (2.0 * h);
            assert!(
                (fd - jtr[q]).abs() < 1e-5 * (1.0 + fd.abs()),
                "{q}: {fd} vs {}",
                jtr[q]
            );
        }
        assert!((&jtj - jtj.transpose()).norm() < 1e-12 * jtj.norm());
    }
}
