//! The networks of the paper's sizes on the stack: the same forward pass and input
//! Jacobian as [`crate::net`]'s general code, with the layer widths known at compile
//! time, so that a command or a costate allocates nothing.
//!
//! Every value is computed by the very operations of the general code, in the same
//! order (the same [`dot`], the same accumulations from zero), so the two agree bit for
//! bit: a policy commands, and a training run writes, exactly what the general code
//! would (pinned by the tests here and by `tests/pinned.rs`).

use crate::net::{dot, Network};

/// `[inputs, hidden 1, hidden 2, outputs]` of a network with its trim terms, unpacked.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Fixed<const N: usize, const H1: usize, const H2: usize, const M: usize> {
    input_scale: [f64; N],
    w1: [[f64; N]; H1],
    b1: [f64; H1],
    w2: [[f64; H1]; H2],
    b2: [f64; H2],
    w3: [[f64; H2]; M],
    b3: [f64; M],
    output_scale: [f64; M],
    offset: [f64; M],
    /// The prepared linear term (less the slope at trim when flat), row-major.
    linear: [[f64; N]; M],
    /// `w1` and `w2` by columns: a column's entries for every unit of the layer, as the
    /// lanes over the units take them.
    w1_cols: [[f64; H1]; N],
    w2_cols: [[f64; H2]; H1],
}

fn rows<const R: usize, const C: usize>(w: &[f64]) -> [[f64; C]; R] {
    std::array::from_fn(|r| std::array::from_fn(|c| w[r * C + c]))
}

fn array<const K: usize>(v: &[f64]) -> [f64; K] {
    std::array::from_fn(|i| v[i])
}

impl<const N: usize, const H1: usize, const H2: usize, const M: usize> Fixed<N, H1, H2, M> {
    fn new(net: &Network, offset: &[f64], linear: &[f64]) -> Self {
        debug_assert_eq!(net.sizes, [N, H1, H2, M]);
        let w = &net.weights;
        let (w1_at, b1_at) = (0, H1 * N);
        let w2_at = b1_at + H1;
        let b2_at = w2_at + H2 * H1;
        let w3_at = b2_at + H2;
        let b3_at = w3_at + M * H2;
        let w1: [[f64; N]; H1] = rows(&w[w1_at..b1_at]);
        let w2: [[f64; H1]; H2] = rows(&w[w2_at..b2_at]);
        Fixed {
            input_scale: array(&net.input_scale),
            w1_cols: std::array::from_fn(|c| std::array::from_fn(|i| w1[i][c])),
            w2_cols: std::array::from_fn(|i| std::array::from_fn(|j| w2[j][i])),
            w1,
            b1: array(&w[b1_at..w2_at]),
            w2,
            b2: array(&w[b2_at..w3_at]),
            w3: rows(&w[w3_at..b3_at]),
            b3: array(&w[b3_at..]),
            output_scale: array(&net.output_scale),
            offset: array(offset),
            linear: rows(linear),
        }
    }

    /// The hidden activations (as `Network::raw_pass`).
    #[inline(always)]
    fn hidden(&self, x: &[f64; N]) -> ([f64; H1], [f64; H2]) {
        let z0: [f64; N] = std::array::from_fn(|c| x[c] / self.input_scale[c]);
        let h1: [f64; H1] = std::array::from_fn(|i| (self.b1[i] + dot(&self.w1[i], &z0)).tanh());
        let h2: [f64; H2] = std::array::from_fn(|j| (self.b2[j] + dot(&self.w2[j], &h1)).tanh());
        (h1, h2)
    }

    /// The output from the last hidden layer (as `raw_pass`, then `Prepared::finish`).
    #[inline(always)]
    fn output(&self, x: &[f64; N], h2: &[f64; H2]) -> [f64; M] {
        std::array::from_fn(|k| {
            let mut y = self.output_scale[k] * (self.b3[k] + dot(&self.w3[k], h2));
            y += dot(&self.linear[k], x) - self.offset[k];
            y
        })
    }

    #[inline(always)]
    fn forward(&self, x: &[f64; N]) -> [f64; M] {
        let (_, h2) = self.hidden(x);
        self.output(x, &h2)
    }

    /// The outputs and `dy/dx` (as `raw_input_jacobian` plus the prepared linear term).
    // The index loops are the general code's, one for one: that is what keeps every
    // accumulation in its order.
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    fn forward_with_input_jacobian(&self, x: &[f64; N]) -> ([f64; M], [[f64; N]; M]) {
        let (h1, h2) = self.hidden(x);
        let mut d1 = [[0.0; N]; H1];
        for i in 0..H1 {
            let g = 1.0 - h1[i] * h1[i];
            for c in 0..N {
                d1[i][c] = g * self.w1[i][c] / self.input_scale[c];
            }
        }
        let mut d2 = [[0.0; N]; H2];
        for j in 0..H2 {
            let g = 1.0 - h2[j] * h2[j];
            for i in 0..H1 {
                let a = g * self.w2[j][i];
                for c in 0..N {
                    d2[j][c] += a * d1[i][c];
                }
            }
        }
        let mut jac = [[0.0; N]; M];
        for k in 0..M {
            for j in 0..H2 {
                let a = self.output_scale[k] * self.w3[k][j];
                for c in 0..N {
                    jac[k][c] += a * d2[j][c];
                }
            }
            for c in 0..N {
                jac[k][c] += self.linear[k][c];
            }
        }
        (self.output(x, &h2), jac)
    }

    fn forward_into(&self, x: &[f64], y: &mut [f64]) {
        y.copy_from_slice(&self.forward(&array(x)));
    }

    fn forward_with_input_jacobian_into(&self, x: &[f64], y: &mut [f64], jac: &mut [f64]) {
        let (out, j) = self.forward_with_input_jacobian(&array(x));
        y.copy_from_slice(&out);
        for (row, j) in jac.chunks_exact_mut(N).zip(&j) {
            row.copy_from_slice(j);
        }
    }
}

/// The action network's command for `G` groups of `WIDTH` states in lanes of one
/// register width (`crate::lanes::ymm` or `zmm`), each group's lanes interleaved with
/// the others' so that their dependency chains (two `tanh` layers) overlap; each lane
/// the scalar [`Fixed::forward`]'s bits (the same operations in the same order, and
/// the C library's `tanh`).
#[cfg(target_arch = "x86_64")]
macro_rules! forward_lanes {
    ($name:ident, $width:ident, $features:literal) => {
        // The index loops walk the weights and the lanes' arrays together.
        #[allow(clippy::needless_range_loop)]
        #[target_feature(enable = $features)]
        fn $name<const G: usize>(
            &self,
            x: &[[[f64; 4]; crate::lanes::$width::WIDTH]; G],
        ) -> [[f64; crate::lanes::$width::WIDTH]; G] {
            use crate::lanes::$width::{
                add, div, load, mul, splat, store, sub, tanh_mostly_common as tanh, V, WIDTH,
            };
            #[inline]
            #[target_feature(enable = $features)]
            fn dot<const G: usize>(w: &[f64], v: &[[V; G]]) -> [V; G] {
                // `net::dot`: the products summed in order from -0.0 (f64's `Sum`).
                let mut acc = [splat(-0.0); G];
                for (w, v) in w.iter().zip(v) {
                    for g in 0..G {
                        acc[g] = add(acc[g], mul(splat(*w), v[g]));
                    }
                }
                acc
            }
            let zero = [splat(0.0); G];
            let mut xs = [zero; N];
            let mut z0 = [zero; N];
            for c in 0..N {
                for g in 0..G {
                    let column: [f64; WIDTH] = std::array::from_fn(|l| x[g][l][c]);
                    xs[c][g] = load(&column);
                    z0[c][g] = div(xs[c][g], splat(self.input_scale[c]));
                }
            }
            let mut h1 = [zero; H1];
            for i in 0..H1 {
                let d = dot(&self.w1[i], &z0);
                for g in 0..G {
                    h1[i][g] = tanh(add(splat(self.b1[i]), d[g]));
                }
            }
            let mut h2 = [zero; H2];
            for j in 0..H2 {
                let d = dot(&self.w2[j], &h1);
                for g in 0..G {
                    h2[j][g] = tanh(add(splat(self.b2[j]), d[g]));
                }
            }
            let (d3, dl) = (dot(&self.w3[0], &h2), dot(&self.linear[0], &xs));
            std::array::from_fn(|g| {
                let y = mul(splat(self.output_scale[0]), add(splat(self.b3[0]), d3[g]));
                store(add(y, sub(dl[g], splat(self.offset[0]))))
            })
        }
    };
}

/// The action networks' commands for many states at once, in lanes ([`crate::lanes`]).
#[cfg(target_arch = "x86_64")]
impl<const N: usize, const H1: usize, const H2: usize> Fixed<N, H1, H2, 1> {
    forward_lanes!(forward_lanes, ymm, "avx2,fma");
    forward_lanes!(forward_lanes_x8, zmm, "avx512f,avx512dq");
}

/// The command for one state with a layer's four units in the four lanes of an AVX2
/// register (`crate::lanes::ymm`, or `ymm_vl` with AVX-512VL's masks): one vector
/// `tanh` a layer where the scalar code makes four calls, each unit's dot product
/// summed in the scalar code's order, so [`Fixed::forward`]'s bits. Why: two vector
/// `tanh` are a quarter of eight calls' work, so commands that do not wait for each
/// other (a training's, a batch's remainder) take about 1.4x less time; a command in
/// flight still waits for two `tanh` latencies, which the lanes do not shorten (they
/// compute every branch of fdlibm's, where the C library's predicted branches skip).
#[cfg(target_arch = "x86_64")]
macro_rules! forward_across_units {
    ($name:ident, $lanes:ident, $features:literal) => {
        #[target_feature(enable = $features)]
        fn $name(&self, x: &[f64; N]) -> [f64; 1] {
            use crate::lanes::$lanes::{add, lanes_of, load, mul, splat, store, tanh};
            let z0: [f64; N] = std::array::from_fn(|c| x[c] / self.input_scale[c]);
            // Lane i sums unit i's products over the inputs in order (`dot`, whose
            // first sum, -0.0 + p, is p itself).
            let mut d = mul(load(&self.w1_cols[0]), splat(z0[0]));
            for c in 1..N {
                d = add(d, mul(load(&self.w1_cols[c]), splat(z0[c])));
            }
            let h1 = lanes_of(tanh(add(load(&self.b1), d)));
            let mut d = mul(load(&self.w2_cols[0]), h1[0]);
            for i in 1..4 {
                d = add(d, mul(load(&self.w2_cols[i]), h1[i]));
            }
            let h2 = tanh(add(load(&self.b2), d));
            // `output`, with the products of w3 in lanes.
            let p = store(mul(load(&self.w3[0]), h2));
            let y = self.output_scale[0] * (self.b3[0] + (((p[0] + p[1]) + p[2]) + p[3]));
            [y + (dot(&self.linear[0], x) - self.offset[0])]
        }
    };
}

#[cfg(target_arch = "x86_64")]
impl<const N: usize> Fixed<N, 4, 4, 1> {
    forward_across_units!(forward_across_units, ymm, "avx2,fma");
    forward_across_units!(forward_across_units_vl, ymm_vl, "avx512f,avx512dq,avx512vl");

    /// The command across the units in the lanes this CPU takes, if any.
    #[inline]
    fn forward_in_lanes(&self, x: &[f64; N]) -> Option<[f64; 1]> {
        if crate::lanes::available_x8() {
            // SAFETY: `available_x8` has checked AVX-512F, DQ and VL.
            Some(unsafe { self.forward_across_units_vl(x) })
        } else if crate::lanes::available() {
            // SAFETY: `available` has checked AVX2 and FMA.
            Some(unsafe { self.forward_across_units(x) })
        } else {
            None
        }
    }
}

/// The sizes with a fixed-size kernel: the default networks (`action_hidden = [4, 4]`,
/// `critic_hidden = [8, 8]`) of the 3-state plant and of the lag's 4 states.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Kernel {
    Action3(Box<Fixed<3, 4, 4, 1>>),
    Action4(Box<Fixed<4, 4, 4, 1>>),
    Critic3(Box<Fixed<3, 8, 8, 3>>),
    Critic4(Box<Fixed<4, 8, 8, 4>>),
}

macro_rules! each {
    ($kernel:expr, $k:ident => $body:expr) => {
        match $kernel {
            Kernel::Action3($k) => $body,
            Kernel::Action4($k) => $body,
            Kernel::Critic3($k) => $body,
            Kernel::Critic4($k) => $body,
        }
    };
}

impl Kernel {
    /// The kernel of a network's sizes, if it has one.
    pub(crate) fn of(net: &Network, offset: &[f64], linear: &[f64]) -> Option<Kernel> {
        Some(match net.sizes {
            [3, 4, 4, 1] => Kernel::Action3(Box::new(Fixed::new(net, offset, linear))),
            [4, 4, 4, 1] => Kernel::Action4(Box::new(Fixed::new(net, offset, linear))),
            [3, 8, 8, 3] => Kernel::Critic3(Box::new(Fixed::new(net, offset, linear))),
            [4, 8, 8, 4] => Kernel::Critic4(Box::new(Fixed::new(net, offset, linear))),
            _ => return None,
        })
    }

    /// An action network's outputs for four inputs (rows, the first `inputs` used) in
    /// lanes, where this CPU takes them ([`crate::lanes::available`]); `None` for a
    /// critic or without the lanes.
    #[inline]
    pub(crate) fn action_lanes<const G: usize>(
        &self,
        x: &[[[f64; 4]; 4]; G],
    ) -> Option<[[f64; 4]; G]> {
        #[cfg(target_arch = "x86_64")]
        if crate::lanes::available() {
            // SAFETY: `available` has checked AVX2 and FMA.
            return match self {
                Kernel::Action3(k) => Some(unsafe { k.forward_lanes(x) }),
                Kernel::Action4(k) => Some(unsafe { k.forward_lanes(x) }),
                _ => None,
            };
        }
        let _ = x;
        None
    }

    /// [`Kernel::action_lanes`] for eight inputs a group in AVX-512 lanes, where this
    /// CPU takes them ([`crate::lanes::available_x8`]).
    #[inline]
    pub(crate) fn action_lanes_x8<const G: usize>(
        &self,
        x: &[[[f64; 4]; 8]; G],
    ) -> Option<[[f64; 8]; G]> {
        #[cfg(target_arch = "x86_64")]
        if crate::lanes::available_x8() {
            // SAFETY: `available_x8` has checked AVX-512F and DQ.
            return match self {
                Kernel::Action3(k) => Some(unsafe { k.forward_lanes_x8(x) }),
                Kernel::Action4(k) => Some(unsafe { k.forward_lanes_x8(x) }),
                _ => None,
            };
        }
        let _ = x;
        None
    }

    /// An action network's output for one input (the first `inputs` used) with each
    /// layer's units in lanes, where this CPU takes them; `None` for a critic or
    /// without the lanes. For commands that do not wait for each other: in flight the
    /// scalar code's is as soon or sooner (`Kernel::forward_into`).
    #[inline]
    pub(crate) fn action_across_units(&self, x: &[f64; 4]) -> Option<f64> {
        #[cfg(target_arch = "x86_64")]
        return match self {
            Kernel::Action3(k) => k.forward_in_lanes(&array(x)).map(|[y]| y),
            Kernel::Action4(k) => k.forward_in_lanes(&array(x)).map(|[y]| y),
            _ => None,
        };
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = x;
            None
        }
    }

    #[inline]
    pub(crate) fn forward_into(&self, x: &[f64], y: &mut [f64]) {
        each!(self, k => k.forward_into(x, y))
    }

    /// `dy/dx` row-major (`outputs x inputs`).
    #[inline]
    pub(crate) fn forward_with_input_jacobian_into(
        &self,
        x: &[f64],
        y: &mut [f64],
        jac: &mut [f64],
    ) {
        each!(self, k => k.forward_with_input_jacobian_into(x, y, jac))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::net::Origin;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|v| v.to_bits()).collect()
    }

    #[test]
    fn kernels_give_the_general_codes_bits_at_every_state() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for sizes in [[3, 4, 4, 1], [4, 4, 4, 1], [3, 8, 8, 3], [4, 8, 8, 4]] {
            for origin in [Origin::Free, Origin::Zero, Origin::Flat] {
                let [n, _, _, m] = sizes;
                let input_scale = (0..n).map(|_| rng.random_range(0.1..2.0)).collect();
                let output_scale = (0..m).map(|_| rng.random_range(0.1..2.0)).collect();
                let mut net = Network::new(sizes, input_scale, output_scale, origin, 1.0, &mut rng);
                net.weights
                    .iter_mut()
                    .for_each(|w| *w += rng.random_range(-0.5..0.5));
                net.linear = (0..n * m).map(|_| rng.random_range(-3.0..3.0)).collect();
                let fast = net.prepare();
                let general = net.prepare_general();
                assert!(fast.kernel.is_some() && general.kernel.is_none());
                for i in 0..5000 {
                    // Trim, small, the stall region and far beyond (saturated tanh).
                    let spread = [0.0, 1e-6, 0.3, 1.0, 30.0][i % 5];
                    let x: Vec<f64> = (0..n)
                        .map(|_| spread * rng.random_range(-1.0..1.0))
                        .collect();
                    assert_eq!(bits(&fast.forward(&x)), bits(&general.forward(&x)));
                    let (fy, fj) = fast.forward_with_input_jacobian(&x);
                    let (gy, gj) = general.forward_with_input_jacobian(&x);
                    assert_eq!(bits(&fy), bits(&gy), "{sizes:?} {origin:?} {x:?}");
                    assert_eq!(bits(&fj), bits(&gj), "{sizes:?} {origin:?} {x:?}");
                }
            }
        }
    }

    /// The action kernels' lanes (four states in AVX2, eight in AVX-512, and one state
    /// with a layer's units across the lanes) give each state the scalar forward's
    /// bits, on random networks of every origin, at trim, small, stall-region and
    /// saturating states.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn action_lanes_give_the_scalar_bits() {
        if !crate::lanes::available() {
            return; // no lanes on this CPU: the callers take the scalar code
        }
        let wide = crate::lanes::available_x8();
        assert_eq!(
            wide,
            is_x86_feature_detected!("avx512f")
                && is_x86_feature_detected!("avx512dq")
                && is_x86_feature_detected!("avx512vl")
        );
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        for sizes in [[3, 4, 4, 1], [4, 4, 4, 1]] {
            for origin in [Origin::Free, Origin::Zero, Origin::Flat] {
                let n = sizes[0];
                let input_scale = (0..n).map(|_| rng.random_range(0.1..2.0)).collect();
                let mut net = Network::new(sizes, input_scale, vec![0.7], origin, 1.0, &mut rng);
                net.weights
                    .iter_mut()
                    .for_each(|w| *w += rng.random_range(-0.5..0.5));
                net.linear = (0..n).map(|_| rng.random_range(-3.0..3.0)).collect();
                let fast = net.prepare();
                let kernel = fast.kernel.as_ref().unwrap();
                let scalar = |row: &[f64; 4]| {
                    let mut y = [0.0];
                    kernel.forward_into(&row[..n], &mut y);
                    y[0]
                };
                for i in 0..20_000 {
                    let rows: [[f64; 4]; 8] = std::array::from_fn(|r| {
                        let spread = [0.0, 1e-6, 0.3, 1.0, 30.0][(i + r) % 5];
                        std::array::from_fn(|_| spread * rng.random_range(-1.0..1.0))
                    });
                    let four = [[rows[0], rows[1], rows[2], rows[3]]];
                    let lanes = kernel.action_lanes(&four).unwrap()[0];
                    for (row, y) in four[0].iter().zip(lanes) {
                        let want = scalar(row);
                        assert_eq!(y.to_bits(), want.to_bits(), "{sizes:?} {origin:?} {row:?}");
                    }
                    for row in &rows {
                        let y = [kernel.action_across_units(row).unwrap()];
                        // And the AVX2 lanes across the units where AVX-512's serve.
                        // SAFETY: `available` has checked AVX2 and FMA.
                        let avx2 = match kernel {
                            Kernel::Action3(k) => unsafe { k.forward_across_units(&array(row)) },
                            Kernel::Action4(k) => unsafe { k.forward_across_units(&array(row)) },
                            _ => unreachable!(),
                        };
                        let want = scalar(row);
                        for got in [y[0], avx2[0]] {
                            assert_eq!(
                                got.to_bits(),
                                want.to_bits(),
                                "{sizes:?} {origin:?} {row:?}"
                            );
                        }
                    }
                    if wide {
                        let lanes = kernel.action_lanes_x8(&[rows]).unwrap()[0];
                        for (row, y) in rows.iter().zip(lanes) {
                            let want = scalar(row);
                            assert_eq!(y.to_bits(), want.to_bits(), "{sizes:?} {origin:?} {row:?}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn other_sizes_take_the_general_code() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let net = Network::new(
            [3, 5, 3, 1],
            vec![1.0; 3],
            vec![1.0],
            Origin::Flat,
            1.0,
            &mut rng,
        );
        assert!(net.prepare().kernel.is_none());
    }
}
