//! The equations of motion against the document's formulas, their analytic
//! Jacobians against central finite differences, and the trim.

use f8_plant::model::{a_matrix, b_vector};
use f8_plant::{Model, Plant, PlantState};
use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;

/// The model as `/work/shared/docs/f8-model.md` writes it, term by term.
fn reference(model: Model, x: &Vector3<f64>, u: f64) -> Vector3<f64> {
    let (x1, x2, x3) = (x[0], x[1], x[2]);
    let phi = Vector3::new(
        -x1 * x1 * x3 - 0.088 * x1 * x3 - 0.019 * x2 * x2 + 0.47 * x1 * x1 + 3.846 * x1 * x1 * x1,
        0.0,
        -0.47 * x1 * x1 - 3.564 * x1 * x1 * x1,
    );
    let mut f = a_matrix() * x + phi + b_vector() * u;
    if model == Model::Full {
        f[0] += 0.28 * x1 * x1 * u + 0.47 * x1 * u * u + 0.63 * u * u * u;
        f[2] += 6.265 * x1 * x1 * u + 46.0 * x1 * u * u + 61.4 * u * u * u;
    }
    f
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

fn models() -> impl Strategy<Value = Model> {
    prop_oneof![Just(Model::Affine), Just(Model::Full)]
}

/// Well past the protocol's states: alpha to 50 deg, q to 170 deg/s, u to 30 deg.
fn states() -> impl Strategy<Value = (Vector3<f64>, f64)> {
    (-0.9..0.9f64, -1.5..1.5f64, -3.0..3.0f64, -0.5..0.5f64)
        .prop_map(|(a, t, q, u)| (Vector3::new(a, t, q), u))
}

proptest! {
    #[test]
    fn derivative_is_the_documented_model(model in models(), (x, u) in states()) {
        let f = model.derivative(&x, u);
        let r = reference(model, &x, u);
        for i in 0..3 {
            prop_assert!(close(f[i], r[i], 1e-13), "component {i}: {} vs {}", f[i], r[i]);
        }
        let (a, t, q) = model.derivative_scalar(x[0], x[1], x[2], u);
        prop_assert_eq!(Vector3::new(a, t, q), f);
    }

    #[test]
    fn jacobians_match_central_differences(model in models(), (x, u) in states()) {
        let (dfdx, dfdu) = model.jacobians(&x, u);
        let eps = 1e-6;
        let mut fd = Matrix3::zeros();
        for j in 0..3 {
            let mut e = Vector3::zeros();
            e[j] = eps;
            fd.set_column(j, &((model.derivative(&(x + e), u) - model.derivative(&(x - e), u)) / (2.0 * eps)));
        }
        let fd_u = (model.derivative(&x, u + eps) - model.derivative(&x, u - eps)) / (2.0 * eps);
        for i in 0..3 {
            for j in 0..3 {
                prop_assert!(close(dfdx[(i, j)], fd[(i, j)], 1e-7),
                    "df{i}/dx{j}: analytic {} vs finite difference {}", dfdx[(i, j)], fd[(i, j)]);
            }
            prop_assert!(close(dfdu[i], fd_u[i], 1e-7),
                "df{i}/du: analytic {} vs finite difference {}", dfdu[i], fd_u[i]);
        }
    }
}

#[test]
fn linearisation_at_trim_is_a_and_b() {
    for model in [Model::Affine, Model::Full] {
        let (dfdx, dfdu) = model.jacobians(&Vector3::zeros(), 0.0);
        assert_eq!(dfdx, a_matrix());
        assert_eq!(dfdu, b_vector());
    }
    // The published A and b.
    assert_eq!(a_matrix()[(0, 0)], -0.877);
    assert_eq!(a_matrix()[(2, 0)], -4.208);
    assert_eq!(a_matrix()[(2, 2)], -0.396);
    assert_eq!(b_vector(), Vector3::new(-0.215, 0.0, -20.967));
}

#[test]
fn trim_is_an_equilibrium_of_the_models_and_the_plant() {
    for model in [Model::Affine, Model::Full] {
        assert_eq!(model.derivative(&Vector3::zeros(), 0.0), Vector3::zeros());
        for spec in f8_plant::EnvSpec::builtin_all() {
            let plant = Plant {
                model,
                ..spec.plant()
            };
            let mut s = PlantState::zeros();
            for _ in 0..1000 {
                s = plant.next_state(&s, 0.0);
            }
            assert_eq!(s, PlantState::zeros(), "{} with {model:?}", spec.id);
            assert_eq!(plant.step(&s, 0.0).cost, 0.0);
        }
    }
}

#[test]
fn models_parse_by_name() {
    assert_eq!("affine".parse::<Model>(), Ok(Model::Affine));
    assert_eq!("full".parse::<Model>(), Ok(Model::Full));
    let err = "linear".parse::<Model>().unwrap_err();
    assert!(err.contains("linear"), "{err}");
    assert_eq!(Model::Full.name(), "full");
}
