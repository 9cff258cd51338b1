//! One control interval of the plant: fixed-step RK4 with the command held, with
//! optional substeps, and the exact discrete sensitivities of that step.
//!
//! The plant state is always `[alpha, theta, pitch_rate, elevator]` (rad, rad, rad/s,
//! rad). With the ideal actuator the elevator component is the saturated command of
//! the last step (an output, not a dynamic state: `state_dim()` is 3); with the lag it
//! is the actuator's position and `state_dim()` is 4.

use nalgebra::{Matrix3, Matrix4, SMatrix, Vector3, Vector4};

use crate::elevator::{Elevator, Lag};
use crate::isa::dispatched;
use crate::model::{Coefficients, Model};
use crate::rk4::{self, Disturbed, Dynamics, Z};

/// Evaluates `$body` with the consts `$full` (the full model) and `$lag` (the lagged
/// actuator) set to `$plant`'s kind, so that the kernel is compiled branch-free for
/// each of the four.
macro_rules! by_kind {
    ($plant:expr, |$full:ident, $lag:ident| $body:expr) => {
        match ($plant.model, $plant.elevator.has_lag()) {
            (Model::Affine, false) => {
                const $full: bool = false;
                const $lag: bool = false;
                $body
            }
            (Model::Full, false) => {
                const $full: bool = true;
                const $lag: bool = false;
                $body
            }
            (Model::Affine, true) => {
                const $full: bool = false;
                const $lag: bool = true;
                $body
            }
            (Model::Full, true) => {
                const $full: bool = true;
                const $lag: bool = true;
                $body
            }
        }
    };
}
pub(crate) use by_kind;

pub use crate::model::AIRSPEED_M_S;

pub type PlantState = Vector4<f64>;

pub const ELEVATOR: usize = 3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plant {
    pub model: Model,
    pub elevator: Elevator,
    /// Control interval: the command is held for this long.
    pub dt_s: f64,
    /// RK4 steps per control interval.
    pub substeps: u32,
}

impl Default for Plant {
    fn default() -> Self {
        Plant {
            model: Model::Affine,
            elevator: Elevator::default(),
            dt_s: 0.01,
            substeps: 1,
        }
    }
}

/// What one control interval produced besides the next state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput {
    pub state: PlantState,
    /// `1/2 integral (x^T Q x + R u^2) dt` over the interval.
    pub cost: f64,
    /// `integral V sin(theta - alpha) dt` over the interval, m.
    pub altitude_change_m: f64,
}

/// Exact derivatives of the discrete step `x+ = F(x, u)` with respect to the state
/// and to the saturated command (the derivative of the clip itself is left to the
/// caller, who knows whether its command was inside the limit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensitivities {
    pub dfdx: Matrix4<f64>,
    pub dfdu: Vector4<f64>,
}

/// Tangents of the 4-state with respect to (state at step start, command).
type Tangent = SMatrix<f64, 4, 5>;

impl Plant {
    pub fn state_dim(&self) -> usize {
        if self.elevator.has_lag() {
            4
        } else {
            3
        }
    }

    /// The plant state for an aircraft state with the elevator at neutral.
    pub fn initial_state(&self, aircraft: Vector3<f64>) -> PlantState {
        Vector4::new(aircraft[0], aircraft[1], aircraft[2], 0.0)
    }

    /// The RK4 step (exactly `dt_s` for one substep).
    #[inline(always)]
    pub(crate) fn h(&self) -> f64 {
        self.dt_s / self.substeps as f64
    }

    /// `(d zdot / dz, d zdot / dc)`, the aircraft's part from `model_jacobians`.
    #[inline(always)]
    fn ode_jacobian(
        &self,
        model_jacobians: impl Fn(&Vector3<f64>, f64) -> (Matrix3<f64>, Vector3<f64>),
        z: &Z,
        c: f64,
    ) -> (Matrix4<f64>, Vector4<f64>) {
        let (dfdx, dfdu) = model_jacobians(&Vector3::new(z[0], z[1], z[2]), z[3]);
        let (_, drate_dpos, drate_dcmd) = self.elevator.rate(z[3], c);
        let mut j = Matrix4::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&dfdx);
        j.fixed_view_mut::<3, 1>(0, 3).copy_from(&dfdu);
        j[(3, 3)] = drate_dpos;
        (j, Vector4::new(0.0, 0.0, 0.0, drate_dcmd))
    }

    /// The state the integration starts from: with the ideal actuator the tail jumps to
    /// the command.
    #[inline(always)]
    fn start<const LAG: bool>(state: &PlantState, c: f64) -> Z {
        [state[0], state[1], state[2], if LAG { state[3] } else { c }]
    }

    /// One control interval with the (saturated) command `c` held: the end state and,
    /// with `QUAD`, the cost and altitude change.
    #[inline(always)]
    fn interval<const FULL: bool, const LAG: bool, const QUAD: bool>(
        &self,
        state: &PlantState,
        c: f64,
    ) -> (Z, f64, f64) {
        self.interval_with::<rk4::Nominal<FULL>, LAG, QUAD>(
            rk4::Nominal::<FULL>,
            self.elevator.lag(),
            state,
            c,
        )
    }

    #[inline(always)]
    fn interval_with<D: Dynamics, const LAG: bool, const QUAD: bool>(
        &self,
        dynamics: D,
        lag: Lag,
        state: &PlantState,
        c: f64,
    ) -> (Z, f64, f64) {
        let z = Self::start::<LAG>(state, c);
        if self.substeps == 1 {
            // The paper's setting, without the loop's bookkeeping, and with the step
            // read as it is: `h()`'s division would head the chain of stages.
            let s = rk4::substep_with::<D, LAG, QUAD>(dynamics, lag, z, c, self.dt_s);
            return (s.z, s.cost, s.altitude_m);
        }
        let h = self.h();
        let mut z = z;
        let (mut cost, mut altitude) = (0.0, 0.0);
        for _ in 0..self.substeps {
            let s = rk4::substep_with::<D, LAG, QUAD>(dynamics, lag, z, c, h);
            z = s.z;
            cost += s.cost;
            altitude += s.altitude_m;
        }
        (z, cost, altitude)
    }

    /// `step` of a drawn plant in its air (`robust::World`): its own coefficients,
    /// gust (`w_g / V`) and elevator effectiveness, and the actuator's lag (its rate
    /// limit may have failed). `robust::lanes` is this over many plants at once.
    pub(crate) fn step_disturbed(
        &self,
        coefficients: &Coefficients,
        gust_rad: f64,
        effectiveness: f64,
        lag: Lag,
        state: &PlantState,
        command_rad: f64,
    ) -> StepOutput {
        let c = self.elevator.saturate(command_rad);
        let (z, cost, altitude_change_m) = by_kind!(self, |FULL, LAG| {
            let dynamics = Disturbed::<FULL> {
                coefficients: *coefficients,
                gust_rad,
                effectiveness,
            };
            self.interval_with::<Disturbed<FULL>, LAG, true>(dynamics, lag, state, c)
        });
        StepOutput {
            state: PlantState::from(z),
            cost,
            altitude_change_m,
        }
    }

    dispatched! {
        /// The next state only: the fast path.
        pub fn next_state(&self, state: &PlantState, command_rad: f64) -> PlantState
            = next_state_kernel, next_state_avx2;
    }

    dispatched! {
        /// The next state with the cost and altitude change over the interval,
        /// integrated by the same RK4 as the state.
        pub fn step(&self, state: &PlantState, command_rad: f64) -> StepOutput
            = step_kernel, step_avx2;
    }

    #[inline(always)]
    fn next_state_kernel(&self, state: &PlantState, command_rad: f64) -> PlantState {
        let c = self.elevator.saturate(command_rad);
        let (z, _, _) = by_kind!(self, |FULL, LAG| self
            .interval::<FULL, LAG, false>(state, c));
        PlantState::from(z)
    }

    #[inline(always)]
    fn step_kernel(&self, state: &PlantState, command_rad: f64) -> StepOutput {
        let c = self.elevator.saturate(command_rad);
        let (z, cost, altitude_change_m) =
            by_kind!(self, |FULL, LAG| self.interval::<FULL, LAG, true>(state, c));
        StepOutput {
            state: PlantState::from(z),
            cost,
            altitude_change_m,
        }
    }

    /// The next state and the exact sensitivities of the RK4 map (the tangent of every
    /// stage is propagated, so these are the derivatives of what `next_state`
    /// computes, not of the continuous flow).
    pub fn step_with_sensitivities(
        &self,
        state: &PlantState,
        command_rad: f64,
    ) -> (PlantState, Sensitivities) {
        let lag = self.elevator.lag();
        self.sensitivities_by(
            |x, u| self.model.jacobians(x, u),
            |z, c, h| {
                by_kind!(self, |FULL, LAG| rk4::substep::<FULL, LAG, false>(
                    lag, z, c, h
                ))
            },
            state,
            command_rad,
        )
    }

    /// `step_with_sensitivities` of a drawn plant (`robust::RobustRules::draw`'s
    /// coefficients) in still air with a sound elevator: the next state is the one the
    /// drawn plant's env steps to (`robust::World` without turbulence or a fault), and
    /// the sensitivities are that plant's.
    pub fn step_with_sensitivities_of(
        &self,
        coefficients: &Coefficients,
        state: &PlantState,
        command_rad: f64,
    ) -> (PlantState, Sensitivities) {
        let lag = self.elevator.lag();
        self.sensitivities_by(
            |x, u| self.model.jacobians_with(coefficients, x, u),
            |z, c, h| {
                by_kind!(self, |FULL, LAG| {
                    let dynamics = Disturbed::<FULL> {
                        coefficients: *coefficients,
                        gust_rad: 0.0,
                        effectiveness: 1.0,
                    };
                    rk4::substep_with::<Disturbed<FULL>, LAG, false>(dynamics, lag, z, c, h)
                })
            },
            state,
            command_rad,
        )
    }

    /// The RK4 tangent propagation of both: `substep` is the model's RK4 substep,
    /// `model_jacobians` its ODE's Jacobians.
    #[inline(always)]
    fn sensitivities_by(
        &self,
        model_jacobians: impl Fn(&Vector3<f64>, f64) -> (Matrix3<f64>, Vector3<f64>),
        substep: impl Fn(Z, f64, f64) -> rk4::Substep,
        state: &PlantState,
        command_rad: f64,
    ) -> (PlantState, Sensitivities) {
        let c = self.elevator.saturate(command_rad);
        let h = self.h();
        let has_lag = self.elevator.has_lag();
        let mut z = if has_lag {
            Self::start::<true>(state, c)
        } else {
            Self::start::<false>(state, c)
        };
        let mut t = Tangent::zeros();
        if has_lag {
            t.fixed_view_mut::<4, 4>(0, 0)
                .copy_from(&Matrix4::identity());
        } else {
            // The tail takes the command: the old deflection does not matter.
            for i in 0..3 {
                t[(i, i)] = 1.0;
            }
            t[(3, 4)] = 1.0;
        }
        let stage_tangent = |y: &Z, ty: &Tangent| -> Tangent {
            let (j, jc) = self.ode_jacobian(&model_jacobians, y, c);
            let mut tk = j * ty;
            for i in 0..4 {
                tk[(i, 4)] += jc[i];
            }
            tk
        };
        for _ in 0..self.substeps {
            let s = substep(z, c, h);
            let [y1, y2, y3, y4] = s.stages;
            let t1 = stage_tangent(&y1, &t);
            let t2 = stage_tangent(&y2, &(t + t1 * (0.5 * h)));
            let t3 = stage_tangent(&y3, &(t + t2 * (0.5 * h)));
            let t4 = stage_tangent(&y4, &(t + t3 * h));
            t += (t1 + (t2 + t3) * 2.0 + t4) * (h / 6.0);
            z = s.z;
        }
        let sens = Sensitivities {
            dfdx: t.fixed_view::<4, 4>(0, 0).into_owned(),
            dfdu: t.column(4).into_owned(),
        };
        (PlantState::from(z), sens)
    }
}

/// One plant of each kind the kernels specialise on (model, ideal or lagged elevator,
/// one or several substeps), for tests that compare two ways of stepping them.
#[cfg(test)]
pub(crate) fn test_plants() -> [Plant; 4] {
    use crate::elevator::Actuator;
    let lag = Actuator::Lag {
        tau_s: 0.05,
        rate_limit_deg_s: Some(60.0),
    };
    [
        (Model::Affine, Actuator::Ideal, 1),
        (Model::Full, Actuator::Ideal, 3),
        (Model::Affine, lag, 1),
        (Model::Full, lag, 2),
    ]
    .map(|(model, actuator, substeps)| Plant {
        model,
        elevator: Elevator {
            actuator,
            ..Elevator::default()
        },
        substeps,
        ..Plant::default()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_agrees_with_next_state() {
        let plant = Plant {
            substeps: 3,
            ..Plant::default()
        };
        let x = Vector4::new(0.4, 0.1, -0.2, 0.0);
        let out = plant.step(&x, 0.1);
        assert_eq!(out.state, plant.next_state(&x, 0.1));
        assert_eq!(plant.step_with_sensitivities(&x, 0.1).0, out.state);
        assert!(out.cost > 0.0);
    }

    /// Every coefficient moved off its nominal value by a different factor.
    fn drawn() -> Coefficients {
        let mut c = Coefficients::NOMINAL;
        for (k, slot) in c.slots().into_iter().enumerate() {
            *slot *= 1.0 + 0.3 * (1.7 * k as f64 + 0.4).sin();
        }
        c
    }

    /// States (and commands within the lag's rate limit, where the step is smooth).
    fn smooth_points() -> impl Iterator<Item = (PlantState, f64)> {
        (0..25).map(|i| {
            let f = i as f64 / 25.0;
            let x = Vector4::new(0.7 * f - 0.1, 0.3 - 0.5 * f, (5.0 * f).sin(), 0.3 - 0.5 * f);
            (x, x[3] + 0.02 * (9.0 * f).cos())
        })
    }

    #[test]
    fn drawn_sensitivities_of_the_nominal_coefficients_are_the_nominal_ones() {
        for plant in test_plants() {
            for (x, u) in smooth_points() {
                let (next, sens) = plant.step_with_sensitivities(&x, u);
                let (drawn_next, drawn) =
                    plant.step_with_sensitivities_of(&Coefficients::NOMINAL, &x, u);
                assert_eq!(drawn_next, next);
                if plant.model == Model::Affine {
                    assert_eq!(drawn, sens);
                } else {
                    // 3 * 0.63 is not the literal 1.89 to the last bit.
                    assert!((drawn.dfdx - sens.dfdx).amax() < 1e-14);
                    assert!((drawn.dfdu - sens.dfdu).amax() < 1e-14);
                }
            }
        }
    }

    /// The sensitivities of a drawn plant are the derivatives of that plant's own step
    /// (the env's `step_disturbed` in still air), not the nominal plant's.
    #[test]
    fn drawn_sensitivities_are_the_drawn_plants_by_finite_differences() {
        let c = drawn();
        for plant in test_plants() {
            let lag = plant.elevator.lag();
            let step = |x: &PlantState, u: f64| plant.step_disturbed(&c, 0.0, 1.0, lag, x, u).state;
            for (x, u) in smooth_points() {
                let (next, sens) = plant.step_with_sensitivities_of(&c, &x, u);
                assert_eq!(next, step(&x, u));
                let h = 1e-6;
                let mut fd = Matrix4::zeros();
                for j in 0..plant.state_dim() {
                    let mut e = Vector4::zeros();
                    e[j] = h;
                    fd.set_column(j, &((step(&(x + e), u) - step(&(x - e), u)) / (2.0 * h)));
                }
                let fd_u = (step(&x, u + h) - step(&x, u - h)) / (2.0 * h);
                let n = plant.state_dim();
                let dfdx = sens.dfdx.view((0, 0), (4, n)).into_owned();
                let fd_x = fd.view((0, 0), (4, n)).into_owned();
                assert!((dfdx - fd_x).amax() < 1e-7, "{plant:?} at {x:?}");
                assert!((sens.dfdu - fd_u).amax() < 1e-7, "{plant:?} at {x:?}");
                let nominal = plant.step_with_sensitivities(&x, u).1;
                assert!((nominal.dfdu - sens.dfdu).amax() > 1e-4);
                assert!((nominal.dfdx - sens.dfdx).amax() > 1e-5);
            }
        }
    }

    /// The AVX2 build (where this CPU has it) and the portable one compute the same
    /// bits: the kernel called directly here is compiled for the test's target.
    #[test]
    fn the_avx2_build_is_bit_for_bit_the_portable_one() {
        for plant in test_plants() {
            for i in 0..200 {
                let f = i as f64 / 200.0;
                let x = Vector4::new(0.7 * f - 0.2, 0.3 - 0.5 * f, (7.0 * f).sin(), 0.4 - 0.8 * f);
                let command = (13.0 * f).cos() * 0.6;
                assert_eq!(
                    plant.next_state(&x, command),
                    plant.next_state_kernel(&x, command)
                );
                assert_eq!(plant.step(&x, command), plant.step_kernel(&x, command));
            }
        }
    }
}
