//! One control interval of the plant: fixed-step RK4 with the command held, with
//! optional substeps, and the exact discrete sensitivities of that step.
//!
//! The plant state is always `[alpha, theta, pitch_rate, elevator]` (rad, rad, rad/s,
//! rad). With the ideal actuator the elevator component is the saturated command of
//! the last step (an output, not a dynamic state: `state_dim()` is 3); with the lag it
//! is the actuator's position and `state_dim()` is 4.

use nalgebra::{Matrix4, SMatrix, Vector3, Vector4};

use crate::cost::cost_rate;
use crate::elevator::Elevator;
use crate::model::Model;

/// True airspeed at Mach 0.85, 30,000 ft (ISA: a = 303.2 m/s).
pub const AIRSPEED_M_S: f64 = 257.7;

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

    #[inline(always)]
    fn h(&self) -> f64 {
        self.dt_s / self.substeps as f64
    }

    /// `zdot` of the 4-state with the (saturated) command `c`.
    #[inline(always)]
    fn ode(&self, z: &PlantState, c: f64) -> PlantState {
        let (a, t, q) = self.model.derivative_scalar(z[0], z[1], z[2], z[3]);
        let (rate, _, _) = self.elevator.rate(z[3], c);
        Vector4::new(a, t, q, rate)
    }

    /// `(d zdot / dz, d zdot / dc)`.
    #[inline(always)]
    fn ode_jacobian(&self, z: &PlantState, c: f64) -> (Matrix4<f64>, Vector4<f64>) {
        let (dfdx, dfdu) = self.model.jacobians(&z.xyz(), z[3]);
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
    fn start(&self, state: &PlantState, c: f64) -> PlantState {
        let mut z = *state;
        if !self.elevator.has_lag() {
            z[3] = c;
        }
        z
    }

    #[inline(always)]
    fn quadratures(z: &PlantState) -> (f64, f64) {
        (
            cost_rate(z[0], z[1], z[2], z[3]),
            AIRSPEED_M_S * (z[1] - z[0]).sin(),
        )
    }

    /// The next state only: the fast path.
    #[inline]
    pub fn next_state(&self, state: &PlantState, command_rad: f64) -> PlantState {
        let c = self.elevator.saturate(command_rad);
        let h = self.h();
        let mut z = self.start(state, c);
        for _ in 0..self.substeps {
            let k1 = self.ode(&z, c);
            let k2 = self.ode(&(z + k1 * (0.5 * h)), c);
            let k3 = self.ode(&(z + k2 * (0.5 * h)), c);
            let k4 = self.ode(&(z + k3 * h), c);
            z += (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
        }
        z
    }

    /// The next state with the cost and altitude change over the interval, integrated
    /// by the same RK4 as the state.
    pub fn step(&self, state: &PlantState, command_rad: f64) -> StepOutput {
        let c = self.elevator.saturate(command_rad);
        let h = self.h();
        let mut z = self.start(state, c);
        let (mut cost, mut altitude) = (0.0, 0.0);
        for _ in 0..self.substeps {
            let z2 = |k: &PlantState, s: f64| z + k * s;
            let k1 = self.ode(&z, c);
            let (c1, h1) = Self::quadratures(&z);
            let y2 = z2(&k1, 0.5 * h);
            let k2 = self.ode(&y2, c);
            let (c2, h2) = Self::quadratures(&y2);
            let y3 = z2(&k2, 0.5 * h);
            let k3 = self.ode(&y3, c);
            let (c3, h3) = Self::quadratures(&y3);
            let y4 = z2(&k3, h);
            let k4 = self.ode(&y4, c);
            let (c4, h4) = Self::quadratures(&y4);
            z += (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
            cost += (c1 + 2.0 * (c2 + c3) + c4) * (h / 6.0);
            altitude += (h1 + 2.0 * (h2 + h3) + h4) * (h / 6.0);
        }
        StepOutput {
            state: z,
            cost,
            altitude_change_m: altitude,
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
        let c = self.elevator.saturate(command_rad);
        let h = self.h();
        let mut z = self.start(state, c);
        let mut t = Tangent::zeros();
        if self.elevator.has_lag() {
            t.fixed_view_mut::<4, 4>(0, 0).copy_from(&Matrix4::identity());
        } else {
            for i in 0..3 {
                t[(i, i)] = 1.0;
            }
            t[(3, 4)] = 1.0;
        }
        let stage = |y: &PlantState, ty: &Tangent| -> (PlantState, Tangent) {
            let (j, jc) = self.ode_jacobian(y, c);
            let mut tk = j * ty;
            for i in 0..4 {
                tk[(i, 4)] += jc[i];
            }
            (self.ode(y, c), tk)
        };
        for _ in 0..self.substeps {
            let (k1, t1) = stage(&z, &t);
            let (k2, t2) = stage(&(z + k1 * (0.5 * h)), &(t + t1 * (0.5 * h)));
            let (k3, t3) = stage(&(z + k2 * (0.5 * h)), &(t + t2 * (0.5 * h)));
            let (k4, t4) = stage(&(z + k3 * h), &(t + t3 * h));
            z += (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
            t += (t1 + (t2 + t3) * 2.0 + t4) * (h / 6.0);
        }
        let sens = Sensitivities {
            dfdx: t.fixed_view::<4, 4>(0, 0).into_owned(),
            dfdu: t.column(4).into_owned(),
        };
        (z, sens)
    }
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
}
