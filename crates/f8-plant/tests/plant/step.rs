//! The RK4 step: its exact sensitivities against finite differences of `next_state`,
//! the three step functions and the batch agreeing bit for bit, the elevator's limit.

use f8_plant::batch::{Batch, BatchOutputs};
use f8_plant::{Actuator, Elevator, Model, Plant, PlantState};
use proptest::prelude::*;

const LIMIT_RAD: f64 = 0.436_332_312_998_582_4; // 25 deg
const TAU_S: f64 = 0.05;
const RATE_LIMIT_DEG_S: f64 = 60.0;

fn plant(model: Model, actuator: Actuator, substeps: u32) -> Plant {
    Plant {
        model,
        elevator: Elevator {
            limit_rad: LIMIT_RAD,
            actuator,
        },
        dt_s: 0.01,
        substeps,
    }
}

fn lag(rate_limited: bool) -> Actuator {
    Actuator::Lag {
        tau_s: TAU_S,
        rate_limit_deg_s: rate_limited.then_some(RATE_LIMIT_DEG_S),
    }
}

fn models() -> impl Strategy<Value = Model> {
    prop_oneof![Just(Model::Affine), Just(Model::Full)]
}

fn substeps() -> impl Strategy<Value = u32> {
    prop_oneof![Just(1u32), Just(3u32)]
}

fn aircraft() -> impl Strategy<Value = (f64, f64, f64)> {
    (-0.8..0.8f64, -1.0..1.0f64, -2.0..2.0f64)
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

/// Checks `step_with_sensitivities` against central differences of `next_state` in
/// every state component and in the command (which must be inside the limit).
fn check_sensitivities(p: &Plant, s: &PlantState, command: f64) -> Result<(), TestCaseError> {
    let (next, sens) = p.step_with_sensitivities(s, command);
    prop_assert_eq!(next, p.next_state(s, command));
    let eps = 1e-6;
    for j in 0..4 {
        let mut e = PlantState::zeros();
        e[j] = eps;
        let fd = (p.next_state(&(s + e), command) - p.next_state(&(s - e), command)) / (2.0 * eps);
        for i in 0..4 {
            prop_assert!(
                close(sens.dfdx[(i, j)], fd[i], 1e-7),
                "dF{i}/dx{j}: exact {} vs finite difference {} ({p:?}, {s}, u = {command})",
                sens.dfdx[(i, j)],
                fd[i]
            );
        }
    }
    let fd_u = (p.next_state(s, command + eps) - p.next_state(s, command - eps)) / (2.0 * eps);
    for i in 0..4 {
        prop_assert!(
            close(sens.dfdu[i], fd_u[i], 1e-7),
            "dF{i}/du: exact {} vs finite difference {} ({p:?}, {s}, u = {command})",
            sens.dfdu[i],
            fd_u[i]
        );
    }
    Ok(())
}

proptest! {
    #[test]
    fn ideal_actuator_sensitivities(
        model in models(), n in substeps(), (a, t, q) in aircraft(),
        old in -0.4..0.4f64, command in -0.42..0.42f64,
    ) {
        let p = plant(model, Actuator::Ideal, n);
        let s = PlantState::new(a, t, q, old);
        check_sensitivities(&p, &s, command)?;
        // The tail takes the command: the previous deflection does not matter.
        let (next, sens) = p.step_with_sensitivities(&s, command);
        prop_assert_eq!(next[3], command);
        for i in 0..4 {
            prop_assert_eq!(sens.dfdx[(i, 3)], 0.0);
        }
        prop_assert_eq!(sens.dfdu[3], 1.0);
    }

    /// Command close to the position: the lag is linear all through the interval.
    #[test]
    fn lag_sensitivities_inside_the_rate_limit(
        model in models(), n in substeps(), (a, t, q) in aircraft(),
        position in -0.3..0.3f64, offset in -0.03..0.03f64, rate_limited in any::<bool>(),
    ) {
        let p = plant(model, lag(rate_limited), n);
        let s = PlantState::new(a, t, q, position);
        let command = position + offset;
        check_sensitivities(&p, &s, command)?;
        // Still inside: the deflection follows the command.
        let (_, sens) = p.step_with_sensitivities(&s, command);
        prop_assert!(sens.dfdu[3] > 0.0);
    }

    /// Command far from the position: the deflection moves at the rate limit at
    /// every stage, whatever the command.
    #[test]
    fn lag_sensitivities_on_the_rate_limit(
        model in models(), n in substeps(), (a, t, q) in aircraft(),
        position in -0.25..0.25f64, offset in 0.1..0.15f64, up in any::<bool>(),
    ) {
        let p = plant(model, lag(true), n);
        let s = PlantState::new(a, t, q, position);
        let command = if up { position + offset } else { position - offset };
        check_sensitivities(&p, &s, command)?;
        let (next, sens) = p.step_with_sensitivities(&s, command);
        let moved = (next[3] - position).abs();
        prop_assert!(close(moved, 0.01 * RATE_LIMIT_DEG_S.to_radians(), 1e-12), "moved {moved}");
        prop_assert_eq!(sens.dfdu[3], 0.0);
        prop_assert_eq!(sens.dfdx[(3, 3)], 1.0);
    }

    #[test]
    fn step_next_state_and_sensitivities_agree(
        model in models(), n in substeps(), kind in 0..3usize, (a, t, q) in aircraft(),
        e in -0.4..0.4f64, command in -1.0..1.0f64,
    ) {
        let actuator = [Actuator::Ideal, lag(false), lag(true)][kind];
        let p = plant(model, actuator, n);
        let s = PlantState::new(a, t, q, e);
        let out = p.step(&s, command);
        prop_assert_eq!(out.state, p.next_state(&s, command));
        prop_assert_eq!(out.state, p.step_with_sensitivities(&s, command).0);
        prop_assert!(out.cost > 0.0);
        prop_assert!(out.cost.is_finite() && out.altitude_change_m.is_finite());
    }

    #[test]
    fn batch_matches_single_plants_bit_for_bit(
        model in models(), n in substeps(), kind in 0..3usize,
        states in prop::collection::vec((aircraft(), -0.4..0.4f64, -1.0..1.0f64), 1..40),
    ) {
        let actuator = [Actuator::Ideal, lag(false), lag(true)][kind];
        let p = plant(model, actuator, n);
        let mut plain = Batch::new(p, states.len());
        for (i, ((a, t, q), e, _)) in states.iter().enumerate() {
            plain.set(i, &PlantState::new(*a, *t, *q, *e));
        }
        let mut with_quadratures = plain.clone();
        let commands: Vec<f64> = states.iter().map(|s| s.2).collect();
        let mut out = BatchOutputs::default();
        // Two steps, so that the second starts from the batch's own state.
        for _ in 0..2 {
            let before: Vec<PlantState> = (0..states.len()).map(|i| plain.get(i)).collect();
            plain.step(&commands);
            with_quadratures.step_with_quadratures(&commands, &mut out);
            for (i, s) in before.iter().enumerate() {
                let single = p.step(s, commands[i]);
                prop_assert_eq!(plain.get(i), single.state);
                prop_assert_eq!(with_quadratures.get(i), single.state);
                prop_assert_eq!(out.cost[i], single.cost);
                prop_assert_eq!(out.altitude_change_m[i], single.altitude_change_m);
            }
        }
    }

    /// Any command, however large, leaves the tail within the limit.
    #[test]
    fn ideal_elevator_never_exceeds_the_limit(
        model in models(), (a, t, q) in aircraft(),
        command in prop_oneof![-1e300..1e300f64, -10.0..10.0f64, Just(f64::INFINITY),
                               Just(f64::NEG_INFINITY), Just(f64::MAX), Just(f64::MIN)],
    ) {
        let p = plant(model, Actuator::Ideal, 1);
        let applied = p.next_state(&PlantState::new(a, t, q, 0.0), command)[3];
        prop_assert!(applied.abs() <= LIMIT_RAD, "applied {applied} for command {command}");
        prop_assert_eq!(applied, p.elevator.saturate(command));
        if command.abs() >= LIMIT_RAD {
            prop_assert_eq!(applied, LIMIT_RAD.copysign(command));
        } else {
            prop_assert_eq!(applied, command);
        }
    }

    /// The lagged tail moves towards the saturated command and never past the limit,
    /// with or without the rate limit, for as slow or fast a lag as the spec allows.
    #[test]
    fn lag_position_never_exceeds_the_limit(
        model in models(), n in substeps(), rate_limited in any::<bool>(),
        tau_scale in 0.5..50.0f64,
        start in -LIMIT_RAD..=LIMIT_RAD,
        commands in prop::collection::vec(
            prop_oneof![-1e6..1e6f64, -0.5..0.5f64, Just(f64::INFINITY), Just(f64::NEG_INFINITY)],
            1..60),
    ) {
        let h = 0.01 / n as f64;
        let actuator = Actuator::Lag {
            tau_s: tau_scale * h,
            rate_limit_deg_s: rate_limited.then_some(RATE_LIMIT_DEG_S),
        };
        let p = plant(model, actuator, n);
        let mut s = PlantState::new(0.1, 0.0, 0.0, start);
        for &c in commands.iter().cycle().take(300) {
            s = p.next_state(&s, c);
            prop_assert!(s[3].abs() <= LIMIT_RAD, "position {} after command {c}", s[3]);
        }
    }
}

#[test]
fn nan_command_stays_nan_rather_than_becoming_the_limit() {
    let e = Elevator::default();
    assert!(e.saturate(f64::NAN).is_nan());
}

#[test]
fn substeps_converge_to_the_flow() {
    // RK4's error falls as h^4: 1 -> 10 substeps shrinks it by ~1e4 (to rounding).
    let s = PlantState::new(0.45, 0.0, 0.0, 0.0);
    let fine = plant(Model::Affine, Actuator::Ideal, 1000);
    let truth = fine.next_state(&s, -0.1);
    let err = |n| (plant(Model::Affine, Actuator::Ideal, n).next_state(&s, -0.1) - truth).norm();
    assert!(err(1) > 0.0);
    assert!(err(10) < err(1) * 1e-3, "{} vs {}", err(10), err(1));
}

/// The classic RK4 on `Model::derivative` and the lag's `udot`, written plainly.
fn textbook_rk4(p: &Plant, s: &PlantState, command: f64) -> PlantState {
    let c = p.elevator.saturate(command);
    let f = |z: &PlantState| {
        let x = p.model.derivative(&z.xyz(), z[3]);
        PlantState::new(x[0], x[1], x[2], p.elevator.rate(z[3], c).0)
    };
    let h = p.dt_s / p.substeps as f64;
    let mut z = *s;
    if !p.elevator.has_lag() {
        z[3] = c;
    }
    for _ in 0..p.substeps {
        let k1 = f(&z);
        let k2 = f(&(z + k1 * (h / 2.0)));
        let k3 = f(&(z + k2 * (h / 2.0)));
        let k4 = f(&(z + k3 * h));
        z += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    z
}

proptest! {
    /// The fast kernel is RK4 on the documented model (to rounding).
    #[test]
    fn next_state_is_textbook_rk4(
        model in models(), n in substeps(), kind in 0..3usize, (a, t, q) in aircraft(),
        e in -0.4..0.4f64, command in -1.0..1.0f64,
    ) {
        let actuator = [Actuator::Ideal, lag(false), lag(true)][kind];
        let p = plant(model, actuator, n);
        let s = PlantState::new(a, t, q, e);
        let fast = p.next_state(&s, command);
        let plain = textbook_rk4(&p, &s, command);
        for i in 0..4 {
            prop_assert!(close(fast[i], plain[i], 1e-13), "component {i}: {} vs {}", fast[i], plain[i]);
        }
    }
}
