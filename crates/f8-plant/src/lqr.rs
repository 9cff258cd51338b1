//! Riccati equations, solved natively for any (A, B, Q, R).
//!
//! Continuous: the matrix-sign-function method on the Hamiltonian (Gardiner and Laub),
//! which needs no stabilising guess. Discrete: the structure-preserving doubling
//! algorithm, quadratically convergent even for a slow (small dt) discretisation.

use nalgebra::DMatrix;

use crate::spec::SpecError;

fn inverse(m: &DMatrix<f64>, what: &str) -> Result<DMatrix<f64>, SpecError> {
    m.clone()
        .try_inverse()
        .ok_or_else(|| SpecError(format!("Riccati solver: {what} is singular")))
}

/// `P` of `A^T P + P A - P B R^-1 B^T P + Q = 0`, the stabilising solution.
pub fn solve_care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, SpecError> {
    let n = a.nrows();
    let g = b * inverse(r, "R")? * b.transpose();
    let mut z = DMatrix::zeros(2 * n, 2 * n);
    z.view_mut((0, 0), (n, n)).copy_from(a);
    z.view_mut((0, n), (n, n)).copy_from(&(-&g));
    z.view_mut((n, 0), (n, n)).copy_from(&(-q));
    z.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
    for _ in 0..200 {
        let zi = inverse(&z, "the Hamiltonian (an eigenvalue on the imaginary axis)")?;
        let det = z.determinant().abs();
        let c = det.powf(1.0 / (2.0 * n as f64));
        let c = if c.is_finite() && c > 0.0 { c } else { 1.0 };
        let next = (&z / c + zi * c) * 0.5;
        let change = (&next - &z).norm() / z.norm();
        z = next;
        if change < 1e-14 {
            break;
        }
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
        .map_err(|e| SpecError(format!("Riccati solver: {e}")))?;
    let p = (&p + p.transpose()) * 0.5;
    if !p.iter().all(|v| v.is_finite()) {
        return Err(SpecError(
            "Riccati solver: no stabilising solution (is (A, B) stabilisable?)".into(),
        ));
    }
    Ok(p)
}

/// Gain `K = R^-1 B^T P` of `u = -K x` and the Riccati solution `P`.
pub fn lqr(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>), SpecError> {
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
) -> Result<DMatrix<f64>, SpecError> {
    let n = a.nrows();
    let eye = DMatrix::<f64>::identity(n, n);
    let mut ak = a.clone();
    let mut gk = b * inverse(r, "R")? * b.transpose();
    let mut hk = q.clone();
    for _ in 0..100 {
        let w = inverse(&(&eye + &gk * &hk), "I + G H")?;
        let a_next = &ak * &w * &ak;
        let g_next = &gk + &ak * &w * &gk * ak.transpose();
        let h_next = &hk + ak.transpose() * &hk * &w * &ak;
        let change = (&h_next - &hk).norm() / h_next.norm().max(1e-300);
        ak = a_next;
        gk = g_next;
        hk = h_next;
        if change < 1e-15 {
            break;
        }
    }
    let p = (&hk + hk.transpose()) * 0.5;
    if !p.iter().all(|v| v.is_finite()) {
        return Err(SpecError(
            "discrete Riccati solver diverged (is (A, B) stabilisable?)".into(),
        ));
    }
    Ok(p)
}

/// Gain `K = (R + B^T P B)^-1 B^T P A` of `u = -K x` and `P`.
pub fn dlqr(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>), SpecError> {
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
