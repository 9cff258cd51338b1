//! The DHP targets against the hand-worked case: on the linearised plant, the discrete
//! Riccati solution for the same control interval (`lambda = P_d x`, `u = -K_d x`) is a
//! fixed point of both targets, for the one-step target and the chained DHP(beta) ones.

use ac_train::dhp::{
    action_target, costate_targets, critic_target, rollout, ActionSearch, Dynamics, LinearAction,
    LinearCostate, LinearDynamics,
};
use ac_train::train::Problem;
use ac_train::TrainConfig;
use f8_plant::{EnvSpec, PlantState};
use nalgebra::Vector4;

fn states(n: usize) -> Vec<PlantState> {
    let mut v = vec![];
    for i in 0..20 {
        let s = i as f64;
        let mut x = PlantState::new(
            0.05 * (s * 0.7).sin(),
            0.04 * (s * 1.3).cos(),
            0.1 * (s * 0.4).sin(),
            0.0,
        );
        if n == 4 {
            x[3] = 0.02 * (s * 2.1).cos();
        }
        v.push(x);
    }
    v
}

fn check(spec: &EnvSpec) {
    let problem = Problem::new(spec, &TrainConfig::default());
    let n = problem.state_dim();
    let (p, k) = problem.lqr();
    // The linearised RK4 map at trim: its sensitivities are A_d and B_d.
    let t = problem.dynamics.transition(&PlantState::zeros(), 0.0);
    let linear = LinearDynamics {
        n,
        a: t.dfdx,
        b: t.dfdu,
        limit_rad: problem.dynamics.limit_rad(),
    };
    let critic = LinearCostate(p);
    let action = LinearAction(k);
    let u = &problem.utility;
    for x in states(n) {
        let lqr_u = -k.dot(&x);
        let lambda = p * x;
        // Start the action iteration away from the answer: it must find it.
        let search = ActionSearch {
            grid_points: 17,
            iterations: 4,
            overshoot: 1.5,
        };
        let target = action_target(&linear, u, &critic, &x, 0.0, &search);
        assert!(
            (target.preclip - lqr_u).abs() < 1e-12,
            "{}: u* {} vs -K_d x {}",
            spec.id,
            target.preclip,
            lqr_u
        );
        assert!(target.gradient.abs() < 1e-14);
        let c = critic_target(&linear, u, &critic, &action, &x);
        assert!(
            (c - lambda).norm() < 1e-12 * (1.0 + lambda.norm()),
            "{}: lambda* {c} vs P_d x {lambda}",
            spec.id
        );
        assert!(c.rows(n, 4 - n).iter().all(|v| *v == 0.0));
    }
    // Chained along a trajectory of u = -K_d x.
    let r = rollout(&linear, &action, &states(n)[3], 300, |_| false);
    for beta in [0.0, 0.5, 1.0] {
        let targets = costate_targets(&r, u, &critic, beta);
        for (x, t) in r.states.iter().zip(&targets) {
            let lambda = p * x;
            assert!(
                (t - lambda).norm() < 1e-12,
                "{} beta {beta}: {t} vs {lambda}",
                spec.id
            );
        }
    }
    // A critic that is not the Riccati solution is not a fixed point.
    let wrong = LinearCostate(p * 1.1);
    let x = states(n)[5];
    let c = critic_target(&linear, u, &wrong, &action, &x);
    assert!((c - wrong.0 * x).norm() > 1e-6);
}

#[test]
fn riccati_solution_is_a_fixed_point_of_the_targets_for_every_spec() {
    for spec in EnvSpec::builtin_all() {
        check(&spec);
    }
}

#[test]
fn on_the_plant_the_targets_tend_to_the_riccati_solution_near_trim() {
    let spec = EnvSpec::default();
    let problem = Problem::new(&spec, &TrainConfig::default());
    let (p, k) = problem.lqr();
    let critic = LinearCostate(p);
    for scale in [1e-3, 1e-4] {
        let x = PlantState::new(scale, -0.5 * scale, 2.0 * scale, 0.0);
        let search = ActionSearch {
            grid_points: 0,
            iterations: 8,
            overshoot: 1.5,
        };
        let target = action_target(
            &problem.dynamics,
            &problem.utility,
            &critic,
            &x,
            0.0,
            &search,
        );
        let lqr_u = -k.dot(&x);
        // The plant's nonlinearity is quadratic: the relative error shrinks with the state.
        assert!(
            (target.preclip - lqr_u).abs() < 20.0 * scale * lqr_u.abs(),
            "{scale}: {} vs {lqr_u}",
            target.preclip
        );
        let c = critic_target(
            &problem.dynamics,
            &problem.utility,
            &critic,
            &LinearAction(k),
            &x,
        );
        let lambda: Vector4<f64> = p * x;
        assert!(
            (c - lambda).norm() < 20.0 * scale * lambda.norm(),
            "{scale}: {c} vs {lambda}"
        );
    }
}
