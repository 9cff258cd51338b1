//! The normal equations' products `J^T J` and `J^T r` of Levenberg-Marquardt, with
//! the very bits of nalgebra's `tr_mul`, several times faster.
//!
//! `tr_mul` takes every entry as nalgebra's dot product of two columns: eight partial
//! sums over the rows `i = 8t + k` (`k = 0..8`, `t` in order, each from zero), combined
//! as `((((0 + (s0 + s4)) + (s1 + s5)) + (s2 + s6)) + (s3 + s7))`, then the rows past
//! the last multiple of 8 added one by one. Here the same sums are formed for a tile of
//! 4 x 4 entries at once over a packed `J` (4 columns side by side, the rows of a class
//! in a run), a chunk of rows at a time so that the chunk stays in cache, and only for
//! the upper triangle (`J[i, a] J[i, b]` and `J[i, b] J[i, a]` are one product, so the
//! matrix is symmetric to the bit). Each entry still adds the same products in the
//! same order: the result is `tr_mul`'s exactly (tested). Nearly all of a default
//! training's time was `tr_mul` (about 70 %).

use nalgebra::{DMatrix, DVector};

/// Entries of a tile side.
const TILE: usize = 4;
/// Rows of each class (`i mod 8`) per chunk: the tiles of a chunk then read a panel's
/// 4 KB of a class from cache (timed against 32: about 1.3x faster).
const CHUNK: usize = 128;

/// A Jacobian packed for the tiles: [`TILE`] columns at a time (a panel, zero-padded),
/// and within a panel the rows by class, `i = 8t + k` at `k T + t` (`T = rows / 8`),
/// the rows past `8 T` last in order, so that a tile reads two panels front to back.
pub(crate) struct Packed {
    pub rows: usize,
    pub cols: usize,
    blocks: usize,
    data: Vec<f64>,
}

impl Packed {
    pub fn zeros(rows: usize, cols: usize) -> Packed {
        Packed {
            rows,
            cols,
            blocks: rows / 8,
            data: vec![0.0; rows * cols.div_ceil(TILE) * TILE],
        }
    }

    #[inline]
    fn index(&self, i: usize, a: usize) -> usize {
        let position = if i < 8 * self.blocks {
            (i % 8) * self.blocks + i / 8
        } else {
            i
        };
        ((a / TILE) * self.rows + position) * TILE + a % TILE
    }

    #[inline]
    pub fn set(&mut self, i: usize, a: usize, value: f64) {
        let at = self.index(i, a);
        self.data[at] = value;
    }

    fn at(&self, i: usize, a: usize) -> f64 {
        self.data[self.index(i, a)]
    }

    /// Rows `8t + k`, `t` in `ts`, of the panel of columns `g TILE ..`.
    fn panel(&self, g: usize, k: usize, ts: &std::ops::Range<usize>) -> &[f64] {
        let start = g * self.rows + k * self.blocks;
        &self.data[(start + ts.start) * TILE..(start + ts.end) * TILE]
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
pub(crate) fn jtr(j: &Packed, r: &[f64]) -> DVector<f64> {
    assert_eq!(r.len(), j.rows);
    DVector::from_fn(j.cols, |a, _| nalgebra_dot(j.rows, |i| j.at(i, a) * r[i]))
}

/// The partial sums of one 4 x 4 tile over the rows of two panels, continued from
/// `acc`: two lanes of SSE2 (x86-64's baseline) per pair of products, each lane the
/// same IEEE multiply and add as the scalar code (which LLVM keeps in scalar
/// registers, spilling).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "sse2")]
fn tile_sums(pa: &[f64], pb: &[f64], acc: [[f64; TILE]; TILE]) -> [[f64; TILE]; TILE] {
    use std::arch::x86_64::{
        _mm_add_pd, _mm_cvtsd_f64, _mm_mul_pd, _mm_set1_pd, _mm_set_pd, _mm_unpackhi_pd,
    };
    let mut v = [[_mm_set1_pd(0.0); 2]; TILE];
    for (v, r) in v.iter_mut().zip(&acc) {
        *v = [_mm_set_pd(r[1], r[0]), _mm_set_pd(r[3], r[2])];
    }
    for (ra, rb) in pa.chunks_exact(TILE).zip(pb.chunks_exact(TILE)) {
        let (lo, hi) = (_mm_set_pd(rb[1], rb[0]), _mm_set_pd(rb[3], rb[2]));
        for (v, ra) in v.iter_mut().zip(ra) {
            let ra = _mm_set1_pd(*ra);
            v[0] = _mm_add_pd(v[0], _mm_mul_pd(ra, lo));
            v[1] = _mm_add_pd(v[1], _mm_mul_pd(ra, hi));
        }
    }
    let mut out = [[0.0; TILE]; TILE];
    for (out, [lo, hi]) in out.iter_mut().zip(v) {
        *out = [
            _mm_cvtsd_f64(lo),
            _mm_cvtsd_f64(_mm_unpackhi_pd(lo, lo)),
            _mm_cvtsd_f64(hi),
            _mm_cvtsd_f64(_mm_unpackhi_pd(hi, hi)),
        ];
    }
    out
}

#[cfg(not(target_arch = "x86_64"))]
fn tile_sums(pa: &[f64], pb: &[f64], mut acc: [[f64; TILE]; TILE]) -> [[f64; TILE]; TILE] {
    for (ra, rb) in pa.chunks_exact(TILE).zip(pb.chunks_exact(TILE)) {
        for (acc, ra) in acc.iter_mut().zip(ra) {
            for (acc, rb) in acc.iter_mut().zip(rb) {
                *acc += ra * rb;
            }
        }
    }
    acc
}

#[inline(always)]
fn partial_sums(pa: &[f64], pb: &[f64], acc: [[f64; TILE]; TILE]) -> [[f64; TILE]; TILE] {
    // SAFETY: SSE2 is part of every x86-64 target (its baseline).
    #[cfg(target_arch = "x86_64")]
    let sums = unsafe { tile_sums(pa, pb, acc) };
    #[cfg(not(target_arch = "x86_64"))]
    let sums = tile_sums(pa, pb, acc);
    sums
}

/// `J^T J`, as `DMatrix::tr_mul` of the column-major `J` by itself.
pub(crate) fn jtj(j: &Packed) -> DMatrix<f64> {
    let p = j.cols;
    let s = p.div_ceil(TILE) * TILE;
    let blocks = j.blocks;
    let tiles = s / TILE;
    // The partial sums of every class, upper tiles only: sums[k][a * s + b].
    let mut sums = vec![vec![0.0; s * s]; 8];
    for t0 in (0..blocks).step_by(CHUNK) {
        let ts = t0..(t0 + CHUNK).min(blocks);
        for ta in 0..tiles {
            for (k, sums) in sums.iter_mut().enumerate() {
                let pa = j.panel(ta, k, &ts);
                for tb in ta..tiles {
                    let (a0, b0) = (ta * TILE, tb * TILE);
                    let mut acc = [[0.0; TILE]; TILE];
                    for (ia, acc) in acc.iter_mut().enumerate() {
                        acc.copy_from_slice(&sums[(a0 + ia) * s + b0..(a0 + ia) * s + b0 + TILE]);
                    }
                    acc = partial_sums(pa, j.panel(tb, k, &ts), acc);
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
            let mut j = Packed::zeros(rows, cols);
            let mut column_major = DMatrix::<f64>::zeros(rows, cols);
            for i in 0..rows {
                for a in 0..cols {
                    // Mixed magnitudes, so that the order of the sums shows in the bits.
                    let v = rng.random_range(-1.0..1.0) * 10f64.powi(rng.random_range(-8..8));
                    j.set(i, a, v);
                    column_major[(i, a)] = v;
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
