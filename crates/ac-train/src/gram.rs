//! The normal equations' products `J^T J` and `J^T r` of Levenberg-Marquardt, with
//! the very bits of nalgebra's `tr_mul`, several times faster.
//!
//! `tr_mul` takes every entry as nalgebra's dot product of two columns: eight partial
//! sums over the rows `i = 8t + k` (`k = 0..8`, `t` in order, each from zero), combined
//! as `((((0 + (s0 + s4)) + (s1 + s5)) + (s2 + s6)) + (s3 + s7))`, then the rows past
//! the last multiple of 8 added one by one. Here the same sums are formed for a tile of
//! 4 x 4 entries at once over the row-major `J` (a row is a sample's output: one cache
//! line serves a whole tile), a chunk of rows at a time so that the chunk stays in
//! cache, and only for the upper triangle (`J[i, a] J[i, b]` and `J[i, b] J[i, a]` are
//! one product, so the matrix is symmetric to the bit). Each entry still adds the
//! same products in the same order: the result is `tr_mul`'s exactly (tested).

use nalgebra::{DMatrix, DVector};

/// Entries of a tile side.
const TILE: usize = 4;
/// Rows of each class (`i mod 8`) per chunk: 8 x 32 rows of a 131-weight critic are
/// about 270 KB.
const CHUNK: usize = 32;

/// A Jacobian stored row-major with its rows padded to a multiple of [`TILE`] (the
/// padding is zero and never read back).
pub(crate) struct RowMajor {
    pub rows: usize,
    pub cols: usize,
    pub stride: usize,
    pub data: Vec<f64>,
}

impl RowMajor {
    pub fn zeros(rows: usize, cols: usize) -> RowMajor {
        let stride = cols.div_ceil(TILE) * TILE;
        RowMajor {
            rows,
            cols,
            stride,
            data: vec![0.0; rows * stride],
        }
    }

    pub fn row_mut(&mut self, i: usize) -> &mut [f64] {
        &mut self.data[i * self.stride..i * self.stride + self.cols]
    }

    fn at(&self, i: usize, a: usize) -> f64 {
        self.data[i * self.stride + a]
    }
}

/// nalgebra's dot product of two vectors of length `n` whose `i`-th products are
/// `product(i)`.
#[inline(always)]
fn nalgebra_dot(n: usize, product: impl Fn(usize) -> f64) -> f64 {
    let mut acc = [0.0; 8];
    let mut i = 0;
    while n - i >= 8 {
        for (k, acc) in acc.iter_mut().enumerate() {
            *acc += product(i + k);
        }
        i += 8;
    }
    let mut res = 0.0;
    res += acc[0] + acc[4];
    res += acc[1] + acc[5];
    res += acc[2] + acc[6];
    res += acc[3] + acc[7];
    for k in i..n {
        res += product(k);
    }
    res
}

/// `J^T r`, as `DMatrix::tr_mul` of the column-major `J`.
pub(crate) fn jtr(j: &RowMajor, r: &[f64]) -> DVector<f64> {
    assert_eq!(r.len(), j.rows);
    DVector::from_fn(j.cols, |a, _| nalgebra_dot(j.rows, |i| j.at(i, a) * r[i]))
}

/// The partial sums of one 4 x 4 tile over rows `8t + k`, `t` in `ts`, continued from
/// `acc`.
#[inline(always)]
fn tile_sums(
    j: &RowMajor,
    k: usize,
    ts: std::ops::Range<usize>,
    a0: usize,
    b0: usize,
    acc: &mut [[f64; TILE]; TILE],
) {
    for t in ts {
        let row = &j.data[(8 * t + k) * j.stride..(8 * t + k + 1) * j.stride];
        let ra: &[f64; TILE] = row[a0..a0 + TILE].try_into().expect("a tile of a row");
        let rb: &[f64; TILE] = row[b0..b0 + TILE].try_into().expect("a tile of a row");
        for (acc, ra) in acc.iter_mut().zip(ra) {
            for (acc, rb) in acc.iter_mut().zip(rb) {
                *acc += ra * rb;
            }
        }
    }
}

/// `J^T J`, as `DMatrix::tr_mul` of the column-major `J` by itself.
pub(crate) fn jtj(j: &RowMajor) -> DMatrix<f64> {
    let (p, s) = (j.cols, j.stride);
    let blocks = j.rows / 8;
    let tiles = s / TILE;
    // The partial sums of every class, upper tiles only: sums[k][a * s + b].
    let mut sums = vec![vec![0.0; s * s]; 8];
    for t0 in (0..blocks).step_by(CHUNK) {
        let ts = t0..(t0 + CHUNK).min(blocks);
        for ta in 0..tiles {
            for tb in ta..tiles {
                let (a0, b0) = (ta * TILE, tb * TILE);
                for (k, sums) in sums.iter_mut().enumerate() {
                    let mut acc = [[0.0; TILE]; TILE];
                    for (ia, acc) in acc.iter_mut().enumerate() {
                        acc.copy_from_slice(&sums[(a0 + ia) * s + b0..(a0 + ia) * s + b0 + TILE]);
                    }
                    tile_sums(j, k, ts.clone(), a0, b0, &mut acc);
                    for (ia, acc) in acc.iter().enumerate() {
                        sums[(a0 + ia) * s + b0..(a0 + ia) * s + b0 + TILE].copy_from_slice(acc);
                    }
                }
            }
        }
    }
    let mut out = DMatrix::zeros(p, p);
    for a in 0..p {
        for b in a..p {
            let e = a * s + b;
            let mut res = 0.0;
            res += sums[0][e] + sums[4][e];
            res += sums[1][e] + sums[5][e];
            res += sums[2][e] + sums[6][e];
            res += sums[3][e] + sums[7][e];
            for i in 8 * blocks..j.rows {
                res += j.at(i, a) * j.at(i, b);
            }
            out[(a, b)] = res;
            out[(b, a)] = res;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn products_are_nalgebras_to_the_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for (rows, cols) in [
            (1, 1),
            (7, 3),
            (8, 4),
            (9, 5),
            (63, 41),
            (300, 17),
            (1001, 131),
            (8 * CHUNK * 3 + 5, 9),
        ] {
            let mut j = RowMajor::zeros(rows, cols);
            let mut column_major = DMatrix::<f64>::zeros(rows, cols);
            for i in 0..rows {
                for (a, v) in j.row_mut(i).iter_mut().enumerate() {
                    // Mixed magnitudes, so that the order of the sums shows in the bits.
                    *v = rng.random_range(-1.0..1.0) * 10f64.powi(rng.random_range(-8..8));
                    column_major[(i, a)] = *v;
                }
            }
            let r: Vec<f64> = (0..rows).map(|_| rng.random_range(-1.0..1.0)).collect();
            let want = column_major.tr_mul(&column_major);
            let got = jtj(&j);
            for (w, g) in want.iter().zip(got.iter()) {
                assert_eq!(w.to_bits(), g.to_bits(), "{rows} x {cols}: {w} vs {g}");
            }
            let want = column_major.tr_mul(&DVector::from_column_slice(&r));
            let got = jtr(&j, &r);
            for (w, g) in want.iter().zip(got.iter()) {
                assert_eq!(w.to_bits(), g.to_bits(), "{rows} x {cols}: {w} vs {g}");
            }
        }
    }
}
