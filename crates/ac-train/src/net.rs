//! Feed-forward networks of the adaptive critic: two tanh hidden layers and a
//! linear output, `y = s_out * (W3 tanh(W2 tanh(W1 (x / s_in) + b1) + b2) + b3)`.
//!
//! The fixed input and output scales keep the weights O(1) whatever the units of the
//! state and of the costate; they are part of the network (and of the policy file), not
//! of the optimiser. Besides the output, a network gives its Jacobian with respect to
//! the weights (for the fits) and to its input (for the DHP targets: `du/dx` of the
//! action network, `d lambda / dx` of the critic).

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::fixed::Kernel;

/// Layer widths above this are refused: no policy needs them, and the weight count of
/// the sizes stays far from overflowing.
pub const MAX_LAYER_WIDTH: usize = 4096;

/// An inconsistency in a network as a policy file stores it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NetworkError {
    #[error("sizes = {sizes:?}: layer {layer} must have 1..={MAX_LAYER_WIDTH} units")]
    LayerWidth { sizes: [usize; 4], layer: usize },
    #[error("{got} weights for sizes {sizes:?}, which need {need}")]
    WeightCount {
        got: usize,
        sizes: [usize; 4],
        need: usize,
    },
    #[error("{name} has {got} entries for {need} {of}")]
    ScaleCount {
        name: &'static str,
        got: usize,
        need: usize,
        of: &'static str,
    },
    #[error("{name}[{index}] = {value}: must be positive and finite")]
    BadScale {
        name: &'static str,
        index: usize,
        value: f64,
    },
    #[error("linear has {got} entries for {outputs} outputs x {inputs} inputs")]
    LinearCount {
        got: usize,
        outputs: usize,
        inputs: usize,
    },
    #[error("{name}[{index}] = {value}: not a finite number")]
    NotFinite {
        name: &'static str,
        index: usize,
        value: f64,
    },
}

/// How the network is tied to trim (x = 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Origin {
    /// `f(x)`.
    Free,
    /// `f(x) - f(0)`: zero at trim.
    Zero,
    /// `f(x) - f(0) - f'(0) x`: zero with zero slope at trim, so that the linear term
    /// alone sets the behaviour near trim (the networks then learn only the nonlinear
    /// part, as Garrard and Jordan's power series add to the LQR law).
    Flat,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Network {
    /// `[inputs, hidden 1, hidden 2, outputs]`.
    pub sizes: [usize; 4],
    /// Each input is divided by its scale before the first layer.
    pub input_scale: Vec<f64>,
    /// Each output of the last (linear) layer is multiplied by its scale.
    pub output_scale: Vec<f64>,
    /// `W1, b1, W2, b2, W3, b3`, each `W` row-major (one row per unit).
    pub weights: Vec<f64>,
    pub origin: Origin,
    /// A fixed (untrained) linear term `L x` added to the output, row-major
    /// (`outputs x inputs`): the LQR solution, `-K_d` or `P_d`.
    pub linear: Vec<f64>,
}

/// Where each block of the weight vector starts.
#[derive(Debug, Clone, Copy)]
struct Layout {
    n: usize,
    h1: usize,
    h2: usize,
    m: usize,
    w1: usize,
    b1: usize,
    w2: usize,
    b2: usize,
    w3: usize,
    b3: usize,
    total: usize,
}

impl Layout {
    fn of(sizes: [usize; 4]) -> Layout {
        let [n, h1, h2, m] = sizes;
        let w1 = 0;
        let b1 = w1 + h1 * n;
        let w2 = b1 + h1;
        let b2 = w2 + h2 * h1;
        let w3 = b2 + h2;
        let b3 = w3 + m * h2;
        Layout {
            n,
            h1,
            h2,
            m,
            w1,
            b1,
            w2,
            b2,
            w3,
            b3,
            total: b3 + m,
        }
    }
}

/// The hidden activations of one forward pass, kept for the Jacobians.
struct Pass {
    z0: Vec<f64>,
    h1: Vec<f64>,
    h2: Vec<f64>,
    y: Vec<f64>,
}

impl Network {
    /// Weight count of a network of these sizes.
    pub fn parameter_count(sizes: [usize; 4]) -> usize {
        Layout::of(sizes).total
    }

    /// Glorot-uniform weights (the output layer's scaled by `output_gain`), zero biases,
    /// no linear term.
    pub fn new<R: Rng + ?Sized>(
        sizes: [usize; 4],
        input_scale: Vec<f64>,
        output_scale: Vec<f64>,
        origin: Origin,
        output_gain: f64,
        rng: &mut R,
    ) -> Network {
        let l = Layout::of(sizes);
        let mut weights = vec![0.0; l.total];
        let mut fill = |start: usize, rows: usize, cols: usize| {
            let bound = (6.0 / (rows + cols) as f64).sqrt();
            for w in &mut weights[start..start + rows * cols] {
                *w = bound * (2.0 * rng.random::<f64>() - 1.0);
            }
        };
        fill(l.w1, l.h1, l.n);
        fill(l.w2, l.h2, l.h1);
        fill(l.w3, l.m, l.h2);
        weights[l.w3..l.b3]
            .iter_mut()
            .for_each(|w| *w *= output_gain);
        Network {
            sizes,
            input_scale,
            output_scale,
            weights,
            origin,
            linear: vec![0.0; l.m * l.n],
        }
    }

    pub fn inputs(&self) -> usize {
        self.sizes[0]
    }

    pub fn outputs(&self) -> usize {
        self.sizes[3]
    }

    pub fn parameters(&self) -> usize {
        self.weights.len()
    }

    /// Every inconsistency a file could carry, named.
    pub fn validate(&self) -> Result<(), NetworkError> {
        if let Some(layer) = self
            .sizes
            .iter()
            .position(|&s| s == 0 || s > MAX_LAYER_WIDTH)
        {
            return Err(NetworkError::LayerWidth {
                sizes: self.sizes,
                layer,
            });
        }
        let l = Layout::of(self.sizes);
        if self.weights.len() != l.total {
            return Err(NetworkError::WeightCount {
                got: self.weights.len(),
                sizes: self.sizes,
                need: l.total,
            });
        }
        for (name, v, need, of) in [
            ("input_scale", &self.input_scale, l.n, "inputs"),
            ("output_scale", &self.output_scale, l.m, "outputs"),
        ] {
            if v.len() != need {
                return Err(NetworkError::ScaleCount {
                    name,
                    got: v.len(),
                    need,
                    of,
                });
            }
        }
        for (name, v) in [
            ("input_scale", &self.input_scale),
            ("output_scale", &self.output_scale),
        ] {
            if let Some((index, &value)) = v
                .iter()
                .enumerate()
                .find(|(_, s)| !(s.is_finite() && **s > 0.0))
            {
                return Err(NetworkError::BadScale { name, index, value });
            }
        }
        if self.linear.len() != l.m * l.n {
            return Err(NetworkError::LinearCount {
                got: self.linear.len(),
                outputs: l.m,
                inputs: l.n,
            });
        }
        for (name, v) in [("weights", &self.weights), ("linear", &self.linear)] {
            if let Some((index, &value)) = v.iter().enumerate().find(|(_, w)| !w.is_finite()) {
                return Err(NetworkError::NotFinite { name, index, value });
            }
        }
        Ok(())
    }

    /// The trim terms evaluated once, for many evaluations at the same weights; the
    /// paper's sizes get a fixed-size kernel (same bits as the general code, no
    /// allocation per evaluation).
    pub fn prepare(&self) -> Prepared {
        let mut p = self.prepare_general();
        p.kernel = Kernel::of(self, &p.offset, &p.linear);
        p
    }

    /// [`Network::prepare`] without the fixed-size kernel: the general code that every
    /// size runs, kept beside the kernels to pin them bit for bit and to time them.
    #[doc(hidden)]
    pub fn prepare_general(&self) -> Prepared {
        let (n, m) = (self.inputs(), self.outputs());
        let mut offset = vec![0.0; m];
        let mut linear = self.linear.clone();
        if self.origin != Origin::Free {
            let zero = self.raw_pass(&vec![0.0; n]);
            offset = zero.y.clone();
            if self.origin == Origin::Flat {
                let slope = self.raw_input_jacobian(&zero);
                linear.iter_mut().zip(&slope).for_each(|(a, b)| *a -= b);
            }
        }
        Prepared {
            net: self.clone(),
            offset,
            linear,
            kernel: None,
        }
    }

    /// As [`Network::prepare`], with what the weight Jacobian needs too.
    pub fn prepare_weights(&self) -> PreparedWeights {
        let n = self.inputs();
        let zero = self.raw_pass(&vec![0.0; n]);
        let (_, mut at_zero) = self.raw_weight_jacobian(&zero);
        if self.origin == Origin::Free {
            at_zero.iter_mut().for_each(|v| *v = 0.0);
        }
        let slope = if self.origin == Origin::Flat {
            (0..n)
                .map(|c| {
                    let mut e = vec![0.0; n];
                    e[c] = 1.0;
                    self.slope_weight_jacobian(&zero, &e)
                })
                .collect()
        } else {
            vec![]
        };
        PreparedWeights {
            prepared: self.prepare(),
            at_zero,
            slope,
        }
    }

    /// `f(x)` without the offset.
    fn raw_pass(&self, x: &[f64]) -> Pass {
        let l = Layout::of(self.sizes);
        let w = &self.weights;
        debug_assert_eq!(x.len(), l.n);
        let z0: Vec<f64> = x
            .iter()
            .zip(&self.input_scale)
            .map(|(x, s)| x / s)
            .collect();
        let h1: Vec<f64> = (0..l.h1)
            .map(|i| {
                let row = &w[l.w1 + i * l.n..l.w1 + (i + 1) * l.n];
                (w[l.b1 + i] + dot(row, &z0)).tanh()
            })
            .collect();
        let h2: Vec<f64> = (0..l.h2)
            .map(|j| {
                let row = &w[l.w2 + j * l.h1..l.w2 + (j + 1) * l.h1];
                (w[l.b2 + j] + dot(row, &h1)).tanh()
            })
            .collect();
        let y = (0..l.m)
            .map(|k| {
                let row = &w[l.w3 + k * l.h2..l.w3 + (k + 1) * l.h2];
                self.output_scale[k] * (w[l.b3 + k] + dot(row, &h2))
            })
            .collect();
        Pass { z0, h1, h2, y }
    }

    /// The outputs at `x` (for many inputs, [`Network::prepare`] once).
    pub fn forward(&self, x: &[f64]) -> Vec<f64> {
        self.prepare().forward(x)
    }

    /// The outputs and `dy/dx`, row-major (`outputs x inputs`).
    pub fn forward_with_input_jacobian(&self, x: &[f64]) -> (Vec<f64>, Vec<f64>) {
        self.prepare().forward_with_input_jacobian(x)
    }

    /// The outputs and `dy/dw`, row-major (`outputs x parameters`).
    pub fn forward_with_weight_jacobian(&self, x: &[f64]) -> (Vec<f64>, Vec<f64>) {
        self.prepare_weights().forward_with_weight_jacobian(x)
    }

    /// `d f / dx` of the bare network.
    fn raw_input_jacobian(&self, p: &Pass) -> Vec<f64> {
        let l = Layout::of(self.sizes);
        let w = &self.weights;
        // d h1 / d x: (h1 x n)
        let mut d1 = vec![0.0; l.h1 * l.n];
        for i in 0..l.h1 {
            let g = 1.0 - p.h1[i] * p.h1[i];
            for c in 0..l.n {
                d1[i * l.n + c] = g * w[l.w1 + i * l.n + c] / self.input_scale[c];
            }
        }
        // d h2 / d x: (h2 x n)
        let mut d2 = vec![0.0; l.h2 * l.n];
        for j in 0..l.h2 {
            let g = 1.0 - p.h2[j] * p.h2[j];
            for i in 0..l.h1 {
                let a = g * w[l.w2 + j * l.h1 + i];
                for c in 0..l.n {
                    d2[j * l.n + c] += a * d1[i * l.n + c];
                }
            }
        }
        let mut jac = vec![0.0; l.m * l.n];
        for k in 0..l.m {
            for j in 0..l.h2 {
                let a = self.output_scale[k] * w[l.w3 + k * l.h2 + j];
                for c in 0..l.n {
                    jac[k * l.n + c] += a * d2[j * l.n + c];
                }
            }
        }
        jac
    }

    /// `d (f'(0) x) / dw` at the trim pass `zero`, row-major (`outputs x parameters`).
    fn slope_weight_jacobian(&self, zero: &Pass, x: &[f64]) -> Vec<f64> {
        let l = Layout::of(self.sizes);
        let w = &self.weights;
        let (h1, h2) = (&zero.h1, &zero.h2);
        let g1: Vec<f64> = h1.iter().map(|h| 1.0 - h * h).collect();
        let g2: Vec<f64> = h2.iter().map(|h| 1.0 - h * h).collect();
        let z: Vec<f64> = x
            .iter()
            .zip(&self.input_scale)
            .map(|(x, s)| x / s)
            .collect();
        // f'(0) x = s W3 (g2 .* (W2 (g1 .* (W1 z)))): e = W1 z, d = g1 .* e, f = W2 d.
        let e: Vec<f64> = (0..l.h1)
            .map(|i| dot(&w[l.w1 + i * l.n..l.w1 + (i + 1) * l.n], &z))
            .collect();
        let d: Vec<f64> = (0..l.h1).map(|i| g1[i] * e[i]).collect();
        let f: Vec<f64> = (0..l.h2)
            .map(|j| dot(&w[l.w2 + j * l.h1..l.w2 + (j + 1) * l.h1], &d))
            .collect();
        let mut jac = vec![0.0; l.m * l.total];
        for k in 0..l.m {
            let row = &mut jac[k * l.total..(k + 1) * l.total];
            let s = self.output_scale[k];
            let mut gamma = vec![0.0; l.h2];
            let mut rho = vec![0.0; l.h2];
            for j in 0..l.h2 {
                let beta = s * w[l.w3 + k * l.h2 + j];
                row[l.w3 + k * l.h2 + j] = s * g2[j] * f[j];
                gamma[j] = beta * g2[j];
                // d g2 / d a2 = -2 h2 g2.
                rho[j] = beta * f[j] * (-2.0 * h2[j] * g2[j]);
                row[l.b2 + j] = rho[j];
                for i in 0..l.h1 {
                    row[l.w2 + j * l.h1 + i] = gamma[j] * d[i] + rho[j] * h1[i];
                }
            }
            for i in 0..l.h1 {
                let through_f: f64 = (0..l.h2).map(|j| gamma[j] * w[l.w2 + j * l.h1 + i]).sum();
                let through_a2: f64 = (0..l.h2).map(|j| rho[j] * w[l.w2 + j * l.h1 + i]).sum();
                row[l.b1 + i] = through_f * e[i] * (-2.0 * h1[i] * g1[i]) + through_a2 * g1[i];
                for c in 0..l.n {
                    row[l.w1 + i * l.n + c] = through_f * g1[i] * z[c];
                }
            }
        }
        jac
    }

    fn raw_weight_jacobian(&self, p: &Pass) -> (Vec<f64>, Vec<f64>) {
        let l = Layout::of(self.sizes);
        let w = &self.weights;
        let mut jac = vec![0.0; l.m * l.total];
        let mut delta2 = vec![0.0; l.h2];
        for k in 0..l.m {
            let row = &mut jac[k * l.total..(k + 1) * l.total];
            let s = self.output_scale[k];
            row[l.b3 + k] = s;
            for j in 0..l.h2 {
                row[l.w3 + k * l.h2 + j] = s * p.h2[j];
                delta2[j] = s * w[l.w3 + k * l.h2 + j] * (1.0 - p.h2[j] * p.h2[j]);
                row[l.b2 + j] = delta2[j];
                for i in 0..l.h1 {
                    row[l.w2 + j * l.h1 + i] = delta2[j] * p.h1[i];
                }
            }
            for i in 0..l.h1 {
                let back: f64 = (0..l.h2).map(|j| delta2[j] * w[l.w2 + j * l.h1 + i]).sum();
                let delta1 = back * (1.0 - p.h1[i] * p.h1[i]);
                row[l.b1 + i] = delta1;
                for c in 0..l.n {
                    row[l.w1 + i * l.n + c] = delta1 * p.z0[c];
                }
            }
        }
        (p.y.clone(), jac)
    }
}

/// A network with its trim terms evaluated: `y = f(x) - offset + linear x`.
#[derive(Debug, Clone, PartialEq)]
pub struct Prepared {
    net: Network,
    offset: Vec<f64>,
    /// The fixed linear term less the bare network's slope at trim when flat.
    linear: Vec<f64>,
    pub(crate) kernel: Option<Kernel>,
}

impl Prepared {
    pub fn network(&self) -> &Network {
        &self.net
    }

    fn finish(&self, x: &[f64], y: &mut [f64]) {
        let n = self.net.inputs();
        for (k, y) in y.iter_mut().enumerate() {
            *y += dot(&self.linear[k * n..(k + 1) * n], x) - self.offset[k];
        }
    }

    pub fn forward(&self, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; self.net.outputs()];
        self.forward_into(x, &mut y);
        y
    }

    pub fn forward_with_input_jacobian(&self, x: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let (n, m) = (self.net.inputs(), self.net.outputs());
        let (mut y, mut jac) = (vec![0.0; m], vec![0.0; m * n]);
        self.forward_with_input_jacobian_into(x, &mut y, &mut jac);
        (y, jac)
    }

    /// [`Prepared::forward`] into `y` (`outputs()` long): no allocation at the paper's
    /// sizes.
    pub fn forward_into(&self, x: &[f64], y: &mut [f64]) {
        assert_eq!(x.len(), self.net.inputs());
        assert_eq!(y.len(), self.net.outputs());
        match &self.kernel {
            Some(k) => k.forward_into(x, y),
            None => {
                y.copy_from_slice(&self.net.raw_pass(x).y);
                self.finish(x, y);
            }
        }
    }

    /// [`Prepared::forward_with_input_jacobian`] into `y` and `jac` (row-major,
    /// `outputs x inputs`): no allocation at the paper's sizes.
    pub fn forward_with_input_jacobian_into(&self, x: &[f64], y: &mut [f64], jac: &mut [f64]) {
        assert_eq!(x.len(), self.net.inputs());
        assert_eq!(y.len(), self.net.outputs());
        assert_eq!(jac.len(), self.net.outputs() * self.net.inputs());
        match &self.kernel {
            Some(k) => k.forward_with_input_jacobian_into(x, y, jac),
            None => {
                let (general_y, general_jac) = self.general_forward_with_input_jacobian(x);
                y.copy_from_slice(&general_y);
                jac.copy_from_slice(&general_jac);
            }
        }
    }

    fn general_forward_with_input_jacobian(&self, x: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let p = self.net.raw_pass(x);
        let mut jac = self.net.raw_input_jacobian(&p);
        jac.iter_mut().zip(&self.linear).for_each(|(a, b)| *a += b);
        let mut y = p.y;
        self.finish(x, &mut y);
        (y, jac)
    }
}

/// A prepared network with the trim terms of its weight Jacobian.
#[derive(Debug, Clone, PartialEq)]
pub struct PreparedWeights {
    pub prepared: Prepared,
    at_zero: Vec<f64>,
    /// `d (f'(0) e_c) / dw` per input c (flat networks only).
    slope: Vec<Vec<f64>>,
}

impl PreparedWeights {
    pub fn forward_with_weight_jacobian(&self, x: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let net = &self.prepared.net;
        let p = net.raw_pass(x);
        let (_, mut jac) = net.raw_weight_jacobian(&p);
        jac.iter_mut().zip(&self.at_zero).for_each(|(a, b)| *a -= b);
        for (xc, t) in x.iter().zip(&self.slope) {
            jac.iter_mut().zip(t).for_each(|(a, b)| *a -= xc * b);
        }
        let mut y = p.y;
        self.prepared.finish(x, &mut y);
        (y, jac)
    }
}

/// The dot product of every layer: a sequential sum (the fixed-size kernels call this
/// very function, so that their sums are the general code's).
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn net(sizes: [usize; 4], origin: Origin) -> Network {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let input_scale = (0..sizes[0]).map(|i| 0.3 + 0.2 * i as f64).collect();
        let output_scale = (0..sizes[3]).map(|k| 0.5 + k as f64).collect();
        let mut n = Network::new(sizes, input_scale, output_scale, origin, 1.0, &mut rng);
        n.linear = (0..sizes[0] * sizes[3])
            .map(|i| 0.1 * i as f64 - 0.2)
            .collect();
        // Non-zero biases, so that the bias paths are exercised too.
        for w in n.weights.iter_mut() {
            *w += 0.1 * (2.0 * rng.random::<f64>() - 1.0);
        }
        n
    }

    #[test]
    fn jacobians_match_central_differences() {
        for (sizes, origin) in [
            ([3, 4, 4, 1], Origin::Free),
            ([3, 6, 6, 3], Origin::Zero),
            ([4, 5, 3, 4], Origin::Flat),
            ([3, 4, 4, 1], Origin::Flat),
        ] {
            let n = net(sizes, origin);
            if origin != Origin::Free {
                assert!(n.forward(&vec![0.0; sizes[0]]).iter().all(|y| *y == 0.0));
            }
            if origin == Origin::Flat {
                // The slope at trim is the linear term alone.
                let (_, j0) = n.forward_with_input_jacobian(&vec![0.0; sizes[0]]);
                for (a, b) in j0.iter().zip(&n.linear) {
                    assert!((a - b).abs() < 1e-15);
                }
            }
            let x: Vec<f64> = (0..sizes[0]).map(|i| 0.3 - 0.25 * i as f64).collect();
            let (y, jx) = n.forward_with_input_jacobian(&x);
            let (y2, jw) = n.forward_with_weight_jacobian(&x);
            assert_eq!(y, y2);
            assert_eq!(y, n.forward(&x));
            let h = 1e-6;
            for c in 0..sizes[0] {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[c] += h;
                xm[c] -= h;
                let (fp, fm) = (n.forward(&xp), n.forward(&xm));
                for k in 0..sizes[3] {
                    let fd = (fp[k] - fm[k]) / (2.0 * h);
                    let an = jx[k * sizes[0] + c];
                    assert!(
                        (fd - an).abs() < 1e-7 * (1.0 + an.abs()),
                        "dy{k}/dx{c}: {an} vs {fd}"
                    );
                }
            }
            let p = n.parameters();
            for q in 0..p {
                let (mut np, mut nm) = (n.clone(), n.clone());
                np.weights[q] += h;
                nm.weights[q] -= h;
                let (fp, fm) = (np.forward(&x), nm.forward(&x));
                for k in 0..sizes[3] {
                    let fd = (fp[k] - fm[k]) / (2.0 * h);
                    let an = jw[k * p + q];
                    assert!(
                        (fd - an).abs() < 1e-7 * (1.0 + an.abs()),
                        "dy{k}/dw{q}: {an} vs {fd}"
                    );
                }
            }
        }
    }

    #[test]
    fn validate_names_the_inconsistency() {
        let mut n = net([3, 4, 4, 1], Origin::Flat);
        assert!(n.validate().is_ok());
        n.weights.pop();
        assert!(n.validate().unwrap_err().to_string().contains("40 weights"));
        let mut n = net([3, 4, 4, 1], Origin::Flat);
        n.weights[5] = f64::NAN;
        assert!(matches!(
            n.validate(),
            Err(NetworkError::NotFinite {
                name: "weights",
                index: 5,
                ..
            })
        ));
        let mut n = net([3, 4, 4, 1], Origin::Flat);
        n.input_scale[1] = 0.0;
        assert!(n
            .validate()
            .unwrap_err()
            .to_string()
            .contains("input_scale[1] = 0"));
        let mut n = net([3, 4, 4, 1], Origin::Flat);
        n.sizes = [3, usize::MAX, usize::MAX, 1];
        assert_eq!(
            n.validate(),
            Err(NetworkError::LayerWidth {
                sizes: n.sizes,
                layer: 1
            })
        );
    }
}
