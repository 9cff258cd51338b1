//! Riccati equations, solved natively for any (A, B, Q, R).
//!
//! Continuous: the matrix-sign-function method on the Hamiltonian (Gardiner and Laub),
//! which needs no stabilising guess. Discrete: the structure-preserving doubling
//! algorithm, quadratically convergent even for a slow (small dt) discretisation.

use std::fmt;

use nalgebra::DMatrix;

/// Which of the two equations an error comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Riccati {
    Continuous,
    Discrete,
}

impl fmt::Display for Riccati {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Riccati::Continuous => "continuous",
            Riccati::Discrete => "discrete",
        })
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RiccatiError {
    /// `A` n x n, `B` n x m, `Q` n x n, `R` m x m, with n, m >= 1.
    #[error(
        "Riccati solver: {matrix} is {}x{}, expected {}x{}",
        .got.0, .got.1, .expected.0, .expected.1
    )]
    Dimensions {
        matrix: &'static str,
        got: (usize, usize),
        expected: (usize, usize),
    },
    /// A matrix the solver inverts, named as in its equations.
    #[error("Riccati solver: {matrix} is singular")]
    Singular { matrix: &'static str },
    #[error(
        "{equation} Riccati solver: no convergence in {iterations} iterations \
         (relative change {change:e})"
    )]
    NotConverged {
        equation: Riccati,
        iterations: usize,
        change: f64,
    },
    #[error("{equation} Riccati solver: no stabilising solution (is (A, B) stabilisable?)")]
    NoStabilisingSolution { equation: Riccati },
}

/// Past its iteration limit a solver has either stalled on rounding (a relative
/// change near 1e-15: the solution is good) or not converged at all; this is the line
/// between the two, far above rounding and far below any usable answer's error.
const STALLED_CHANGE: f64 = 1e-8;

fn inverse(m: &DMatrix<f64>, matrix: &'static str) -> Result<DMatrix<f64>, RiccatiError> {
    m.clone()
        .try_inverse()
        .ok_or(RiccatiError::Singular { matrix })
}

fn check_dimensions(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<(), RiccatiError> {
    let n = a.nrows().max(1);
    let m = b.ncols().max(1);
    for (matrix, x, expected) in [
        ("A", a, (n, n)),
        ("B", b, (n, m)),
        ("Q", q, (n, n)),
        ("R", r, (m, m)),
    ] {
        if x.shape() != expected {
            return Err(RiccatiError::Dimensions {
                matrix,
                got: x.shape(),
                expected,
            });
        }
    }
    Ok(())
}

/// `P` of `A^T P + P A - P B R^-1 B^T P + Q = 0`, the stabilising solution.
pub fn solve_care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, RiccatiError> {
    check_dimensions(a, b, q, r)?;
    let n = a.nrows();
    let g = b * inverse(r, "R")? * b.transpose();
    let mut z = DMatrix::zeros(2 * n, 2 * n);
    z.view_mut((0, 0), (n, n)).copy_from(a);
    z.view_mut((0, n), (n, n)).copy_from(&(-&g));
    z.view_mut((n, 0), (n, n)).copy_from(&(-q));
    z.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
    const ITERATIONS: usize = 200;
    let mut change = f64::INFINITY;
    for _ in 0..ITERATIONS {
        let zi = inverse(&z, "the Hamiltonian (an eigenvalue on the imaginary axis)")?;
        let det = z.determinant().abs();
        let c = det.powf(1.0 / (2.0 * n as f64));
        let c = if c.is_finite() && c > 0.0 { c } else { 1.0 };
        let next = (&z / c + zi * c) * 0.5;
        change = (&next - &z).norm() / z.norm();
        z = next;
        if change < 1e-14 {
            break;
        }
    }
    if change > STALLED_CHANGE {
        return Err(RiccatiError::NotConverged {
            equation: Riccati::Continuous,
            iterations: ITERATIONS,
            change,
        });
    }
    // [W12; W22 + I] P = -[W11 + I; W21]
    let eye = DMatrix::<f64>::identity(n, n);
    let mut lhs = DMatrix::zeros(2 * n, n);
    lhs.view_mut((0, 0), (n, n))
        .copy_from(&z.view((0, n), (n, n)));
    lhs.view_mut((n, 0), (n, n))
        .copy_from(&(z.view((n, n), (n, n)) + &eye));
    let mut rhs = DMatrix::zeros(2 * n, n);
    rhs.view_mut((0, 0), (n, n))
        .copy_from(&(-(z.view((0, 0), (n, n)) + &eye)));
    rhs.view_mut((n, 0), (n, n))
        .copy_from(&(-z.view((n, 0), (n, n))));
    let p = lhs
        .svd(true, true)
        .solve(&rhs, 1e-14)
        .expect("U and V are computed and the tolerance is not negative");
    let p = (&p + p.transpose()) * 0.5;
    // With a mode the input cannot reach, [W12; W22 + I] is rank-deficient and the
    // least-squares solve still returns a P, finite but not stabilising: the closed
    // loop tells.
    let closed_loop = a - &g * &p;
    if !p.iter().all(|v| v.is_finite())
        || !closed_loop.complex_eigenvalues().iter().all(|e| e.re < 0.0)
    {
        return Err(RiccatiError::NoStabilisingSolution {
            equation: Riccati::Continuous,
        });
    }
    Ok(p)
}

/// Gain `K = R^-1 B^T P` of `u = -K x` and the Riccati solution `P`.
pub fn lqr(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>), RiccatiError> {
    let p = solve_care(a, b, q, r)?;
    let k = inverse(r, "R")? * b.transpose() * &p;
    Ok((k, p))
}

/// `P` of `P = Q + A^T P A - A^T P B (R + B^T P B)^-1 B^T P A`.
pub fn solve_dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, RiccatiError> {
    check_dimensions(a, b, q, r)?;
    let n = a.nrows();
    let eye = DMatrix::<f64>::identity(n, n);
    let mut ak = a.clone();
    let mut gk = b * inverse(r, "R")? * b.transpose();
    let mut hk = q.clone();
    const ITERATIONS: usize = 100;
    let mut change = f64::INFINITY;
    for _ in 0..ITERATIONS {
        let w = inverse(&(&eye + &gk * &hk), "I + G H")?;
        let a_next = &ak * &w * &ak;
        let g_next = &gk + &ak * &w * &gk * ak.transpose();
        let h_next = &hk + ak.transpose() * &hk * &w * &ak;
        change = (&h_next - &hk).norm() / h_next.norm().max(1e-300);
        ak = a_next;
        gk = g_next;
        hk = h_next;
        if change < 1e-15 {
            break;
        }
    }
    if change > STALLED_CHANGE {
        return Err(RiccatiError::NotConverged {
            equation: Riccati::Discrete,
            iterations: ITERATIONS,
            change,
        });
    }
    let p = (&hk + hk.transpose()) * 0.5;
    if !p.iter().all(|v| v.is_finite()) {
        return Err(RiccatiError::NoStabilisingSolution {
            equation: Riccati::Discrete,
        });
    }
    Ok(p)
}

/// Gain `K = (R + B^T P B)^-1 B^T P A` of `u = -K x` and `P`.
pub fn dlqr(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>), RiccatiError> {
    let p = solve_dare(a, b, q, r)?;
    let s = r + b.transpose() * &p * b;
    let k = inverse(&s, "R + B^T P B")? * b.transpose() * &p * a;
    Ok((k, p))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cost::{q_matrix, R_WEIGHT};
    use crate::model::{a_matrix, b_vector};

    fn f8() -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let a = DMatrix::from_iterator(3, 3, a_matrix().iter().copied());
        let b = DMatrix::from_iterator(3, 1, b_vector().iter().copied());
        let q = DMatrix::from_iterator(3, 3, q_matrix().iter().copied());
        let r = DMatrix::from_element(1, 1, R_WEIGHT);
        (a, b, q, r)
    }

    #[test]
    fn f8_lqr_gains_match_the_paper() {
        let (a, b, q, r) = f8();
        let (k, p) = lqr(&a, &b, &q, &r).unwrap();
        // u = -K x = -0.052559 x1 + 0.5 x2 + 0.521044 x3
        let expected = [0.052559, -0.5, -0.521044];
        for i in 0..3 {
            assert!((k[(0, i)] - expected[i]).abs() < 1e-4, "K = {k}");
        }
        let residual = a.transpose() * &p + &p * &a
            - &p * &b * r.clone().try_inverse().unwrap() * b.transpose() * &p
            + &q;
        assert!(residual.norm() < 1e-9, "CARE residual {}", residual.norm());
    }

    #[test]
    fn dare_solution_satisfies_its_equation_and_tends_to_care() {
        let (a, b, q, r) = f8();
        let dt = 1e-3;
        // Forward-Euler discretisation: P_d / dt -> P as dt -> 0 for Q dt, R dt.
        let ad = DMatrix::identity(3, 3) + &a * dt;
        let bd = &b * dt;
        let (qd, rd) = (&q * dt, &r * dt);
        let p = solve_dare(&ad, &bd, &qd, &rd).unwrap();
        let s = &rd + bd.transpose() * &p * &bd;
        let rhs = &qd + ad.transpose() * &p * &ad
            - ad.transpose() * &p * &bd * s.try_inverse().unwrap() * bd.transpose() * &p * &ad;
        assert!((&rhs - &p).norm() < 1e-9 * p.norm());
        let pc = solve_care(&a, &b, &q, &r).unwrap();
        assert!((&p - &pc).norm() < 1e-2 * pc.norm());
    }
}
