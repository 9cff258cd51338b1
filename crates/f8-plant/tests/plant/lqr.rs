//! Riccati solvers: the paper's gains, random systems, and the discrete LQR of the
//! plant's own RK4 step tending to the continuous one.

use f8_plant::controller::paper_lqr_gain;
use f8_plant::cost::{q_matrix, R_WEIGHT};
use f8_plant::lqr::{dlqr, lqr, solve_care, solve_dare, Riccati, RiccatiError};
use f8_plant::model::{a_matrix, b_vector};
use f8_plant::{Controller, EnvSpec, Linear, Plant, PlantState};
use nalgebra::DMatrix;
use proptest::prelude::*;

fn dm3(m: impl Iterator<Item = f64>, rows: usize, cols: usize) -> DMatrix<f64> {
    DMatrix::from_iterator(rows, cols, m)
}

fn f8() -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    (
        dm3(a_matrix().iter().copied(), 3, 3),
        dm3(b_vector().iter().copied(), 3, 1),
        dm3(q_matrix().iter().copied(), 3, 3),
        DMatrix::from_element(1, 1, R_WEIGHT),
    )
}

#[test]
fn the_papers_lqr_law() {
    // u = -0.052559 x1 + 0.5 x2 + 0.521044 x3
    let k = paper_lqr_gain();
    for (got, want) in k.iter().zip([0.052559, -0.5, -0.521044]) {
        assert!((got - want).abs() < 1e-4, "K = {k}");
    }
    let x = PlantState::new(0.1, 0.2, 0.3, 0.4);
    let u = Linear::paper().command(&x);
    assert!((u - (-0.052559 * 0.1 + 0.5 * 0.2 + 0.521044 * 0.3)).abs() < 1e-4);
}

/// The discrete plant `x+ = Ad x + Bd u`: the plant's own RK4 step linearised at trim.
fn discretised(dt_s: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let plant = Plant {
        dt_s,
        ..EnvSpec::default().plant()
    };
    let (_, sens) = plant.step_with_sensitivities(&PlantState::zeros(), 0.0);
    let ad = DMatrix::from_fn(3, 3, |i, j| sens.dfdx[(i, j)]);
    let bd = DMatrix::from_fn(3, 1, |i, _| sens.dfdu[i]);
    (ad, bd)
}

#[test]
fn discrete_lqr_of_the_rk4_step_tends_to_the_continuous_one() {
    let (a, b, q, r) = f8();
    let (kc, pc) = lqr(&a, &b, &q, &r).unwrap();
    let mut errors = vec![];
    for dt in [0.01, 0.001] {
        let (ad, bd) = discretised(dt);
        // The utility U = 1/2 (x'Qx + R u^2) dt of the adaptive critic.
        let (kd, pd) = dlqr(&ad, &bd, &(&q * dt), &(&r * dt)).unwrap();
        let residual = &q * dt + ad.transpose() * &pd * &ad
            - ad.transpose()
                * &pd
                * &bd
                * (&r * dt + bd.transpose() * &pd * &bd)
                    .try_inverse()
                    .unwrap()
                * bd.transpose()
                * &pd
                * &ad
            - &pd;
        assert!(
            residual.norm() < 1e-9 * pd.norm(),
            "DARE residual {}",
            residual.norm()
        );
        let closed = &ad - &bd * &kd;
        let radius = closed
            .complex_eigenvalues()
            .iter()
            .map(|e| e.norm())
            .fold(0.0, f64::max);
        assert!(radius < 1.0, "closed loop not stable: {radius}");
        let err = (&kd - &kc).amax() / kc.amax();
        // The fast pitch mode (b3 K3 ~ 11 /s) makes the O(dt) term about 5 dt.
        assert!(err < 10.0 * dt, "dt = {dt}: K_d = {kd} vs K = {kc}");
        assert!((&pd - &pc).amax() / pc.amax() < 10.0 * dt);
        errors.push(err);
    }
    // First order in dt.
    assert!(errors[1] < errors[0] / 5.0, "{errors:?}");
}

fn systems() -> impl Strategy<Value = (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> {
    (
        prop::collection::vec(-2.0..2.0f64, 9),
        prop::collection::vec(-2.0..2.0f64, 3),
        prop::collection::vec(0.1..3.0f64, 3),
        0.1..3.0f64,
    )
        .prop_map(|(a, b, q, r)| {
            (
                DMatrix::from_vec(3, 3, a),
                DMatrix::from_vec(3, 1, b),
                DMatrix::from_diagonal(&nalgebra::DVector::from_vec(q)),
                DMatrix::from_element(1, 1, r),
            )
        })
}

/// Controllable enough that the Riccati solution is well conditioned. At 1e-2 the
/// discrete solution reached norms of 1e6 (with an eigenvalue of A near -3.8), where
/// the solver's relative residual, 1.1e-6 to 1.4e-6, failed the bound below in about
/// one run of 400; at 5e-2 none of 4000 runs did.
fn controllable(a: &DMatrix<f64>, b: &DMatrix<f64>) -> bool {
    let mut c = DMatrix::zeros(3, 3);
    c.set_column(0, &b.column(0));
    c.set_column(1, &(a * b).column(0));
    c.set_column(2, &(a * a * b).column(0));
    let s = c.singular_values();
    s.min() > 5e-2 * s.max()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn care_solves_random_systems((a, b, q, r) in systems()) {
        prop_assume!(controllable(&a, &b));
        let p = solve_care(&a, &b, &q, &r).unwrap();
        let ri = r.clone().try_inverse().unwrap();
        let residual = a.transpose() * &p + &p * &a - &p * &b * &ri * b.transpose() * &p + &q;
        prop_assert!(residual.norm() < 1e-7 * (1.0 + p.norm()), "residual {}", residual.norm());
        prop_assert!(p.symmetric_eigenvalues().min() > 0.0);
        let (k, _) = lqr(&a, &b, &q, &r).unwrap();
        let closed = &a - &b * &k;
        for e in closed.complex_eigenvalues().iter() {
            prop_assert!(e.re < 0.0, "closed-loop eigenvalue {e}");
        }
    }

    #[test]
    fn dare_solves_random_systems((a, b, q, r) in systems()) {
        prop_assume!(controllable(&a, &b));
        let p = solve_dare(&a, &b, &q, &r).unwrap();
        let s = &r + b.transpose() * &p * &b;
        let residual = &q + a.transpose() * &p * &a
            - a.transpose() * &p * &b * s.try_inverse().unwrap() * b.transpose() * &p * &a
            - &p;
        // Relative to the size of the equation's terms (its backward error): with an
        // eigenvalue of A near -3, A'PA is ten times P and cancels to a few digits.
        let scale = 1.0 + q.norm() + p.norm() * (1.0 + a.norm().powi(2));
        prop_assert!(
            residual.norm() < 1e-6 * scale,
            "residual {} against terms of {scale}",
            residual.norm()
        );
        let (k, _) = dlqr(&a, &b, &q, &r).unwrap();
        let closed = &a - &b * &k;
        for e in closed.complex_eigenvalues().iter() {
            prop_assert!(e.norm() < 1.0, "closed-loop eigenvalue {e}");
        }
    }
}

#[test]
fn singular_r_is_an_error_not_a_panic() {
    let (a, b, q, _) = f8();
    let r = DMatrix::zeros(1, 1);
    assert!(lqr(&a, &b, &q, &r).unwrap_err().to_string().contains('R'));
    assert!(dlqr(&a, &b, &q, &r).is_err());
}

#[test]
fn solver_errors_name_the_matrix_at_fault() {
    let (a, b, q, r) = f8();
    let singular = DMatrix::zeros(1, 1);
    assert_eq!(
        lqr(&a, &b, &q, &singular).unwrap_err(),
        RiccatiError::Singular { matrix: "R" }
    );
    assert_eq!(
        solve_dare(&a, &b, &q, &singular).unwrap_err(),
        RiccatiError::Singular { matrix: "R" }
    );
    let q2 = DMatrix::identity(2, 2);
    for e in [
        solve_care(&a, &b, &q2, &r).unwrap_err(),
        solve_dare(&a, &b, &q2, &r).unwrap_err(),
    ] {
        assert_eq!(
            e,
            RiccatiError::Dimensions {
                matrix: "Q",
                got: (2, 2),
                expected: (3, 3)
            }
        );
        assert_eq!(e.to_string(), "Riccati solver: Q is 2x2, expected 3x3");
    }
    let b_wide = DMatrix::zeros(2, 1);
    assert!(matches!(
        lqr(&a, &b_wide, &q, &r),
        Err(RiccatiError::Dimensions { matrix: "B", .. })
    ));
    let r_big = DMatrix::identity(2, 2);
    assert!(matches!(
        dlqr(&a, &b, &q, &r_big),
        Err(RiccatiError::Dimensions { matrix: "R", .. })
    ));
    let empty = DMatrix::zeros(0, 0);
    assert!(matches!(
        solve_care(&empty, &b, &q, &r),
        Err(RiccatiError::Dimensions { matrix: "A", .. })
    ));
}

#[test]
fn an_unstabilisable_system_is_an_error() {
    // An unstable mode that the input cannot reach: no stabilising solution exists.
    let a = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1.0]);
    let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    let q = DMatrix::identity(2, 2);
    let r = DMatrix::identity(1, 1);
    let e = solve_care(&a, &b, &q, &r).unwrap_err();
    assert_eq!(
        e,
        RiccatiError::NoStabilisingSolution {
            equation: Riccati::Continuous
        }
    );
    assert!(lqr(&a, &b, &q, &r).is_err());
    let ad = DMatrix::from_row_slice(2, 2, &[1.5, 0.0, 0.0, 0.5]);
    let e = solve_dare(&ad, &b, &q, &r).unwrap_err();
    assert!(
        matches!(
            e,
            RiccatiError::NoStabilisingSolution {
                equation: Riccati::Discrete
            } | RiccatiError::NotConverged {
                equation: Riccati::Discrete,
                ..
            }
        ),
        "{e:?}"
    );
}
