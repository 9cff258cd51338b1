//! Many independent plants stepped together, laid out as structure-of-arrays so
//! that the loop over plants vectorises.

use crate::cost::cost_rate;
use crate::elevator::Elevator;
use crate::model::Model;
use crate::plant::{Plant, PlantState, AIRSPEED_M_S};

/// N plants of one kind: `alpha[i], theta[i], pitch_rate[i], elevator[i]` are plant
/// i's state (see `plant` for the elevator component).
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    pub plant: Plant,
    pub alpha: Vec<f64>,
    pub theta: Vec<f64>,
    pub pitch_rate: Vec<f64>,
    pub elevator: Vec<f64>,
}

/// Per-plant outputs of a step with quadratures.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BatchOutputs {
    pub cost: Vec<f64>,
    pub altitude_change_m: Vec<f64>,
}

#[derive(Clone, Copy)]
struct Z {
    a: f64,
    t: f64,
    q: f64,
    e: f64,
}

impl Batch {
    pub fn new(plant: Plant, n: usize) -> Batch {
        Batch {
            plant,
            alpha: vec![0.0; n],
            theta: vec![0.0; n],
            pitch_rate: vec![0.0; n],
            elevator: vec![0.0; n],
        }
    }

    pub fn len(&self) -> usize {
        self.alpha.len()
    }

    pub fn is_empty(&self) -> bool {
        self.alpha.is_empty()
    }

    pub fn get(&self, i: usize) -> PlantState {
        PlantState::new(self.alpha[i], self.theta[i], self.pitch_rate[i], self.elevator[i])
    }

    pub fn set(&mut self, i: usize, s: &PlantState) {
        self.alpha[i] = s[0];
        self.theta[i] = s[1];
        self.pitch_rate[i] = s[2];
        self.elevator[i] = s[3];
    }

    /// Step every plant over one control interval with its own command (rad).
    pub fn step(&mut self, commands_rad: &[f64]) {
        assert_eq!(commands_rad.len(), self.len(), "one command per plant");
        match (self.plant.model, self.plant.elevator.has_lag()) {
            (Model::Affine, false) => self.step_kind::<false, false, false>(commands_rad, None),
            (Model::Full, false) => self.step_kind::<true, false, false>(commands_rad, None),
            (Model::Affine, true) => self.step_kind::<false, true, false>(commands_rad, None),
            (Model::Full, true) => self.step_kind::<true, true, false>(commands_rad, None),
        }
    }

    /// As `step`, also integrating each plant's cost and altitude change.
    pub fn step_with_quadratures(&mut self, commands_rad: &[f64], out: &mut BatchOutputs) {
        assert_eq!(commands_rad.len(), self.len(), "one command per plant");
        out.cost.resize(self.len(), 0.0);
        out.altitude_change_m.resize(self.len(), 0.0);
        match (self.plant.model, self.plant.elevator.has_lag()) {
            (Model::Affine, false) => self.step_kind::<false, false, true>(commands_rad, Some(out)),
            (Model::Full, false) => self.step_kind::<true, false, true>(commands_rad, Some(out)),
            (Model::Affine, true) => self.step_kind::<false, true, true>(commands_rad, Some(out)),
            (Model::Full, true) => self.step_kind::<true, true, true>(commands_rad, Some(out)),
        }
    }

    fn step_kind<const FULL: bool, const LAG: bool, const QUAD: bool>(
        &mut self,
        commands_rad: &[f64],
        out: Option<&mut BatchOutputs>,
    ) {
        let model = if FULL { Model::Full } else { Model::Affine };
        let elevator: Elevator = self.plant.elevator;
        let h = self.plant.dt_s / self.plant.substeps as f64;
        let substeps = self.plant.substeps;
        let ode = |z: Z, c: f64| -> Z {
            let (a, t, q) = model.derivative_scalar(z.a, z.t, z.q, z.e);
            let e = if LAG { elevator.rate(z.e, c).0 } else { 0.0 };
            Z { a, t, q, e }
        };
        let axpy = |z: Z, k: Z, s: f64| Z {
            a: z.a + s * k.a,
            t: z.t + s * k.t,
            q: z.q + s * k.q,
            e: z.e + s * k.e,
        };
        let quad = |z: Z| {
            (
                cost_rate(z.a, z.t, z.q, z.e),
                AIRSPEED_M_S * (z.t - z.a).sin(),
            )
        };
        let (mut cost_out, mut alt_out) = match out {
            Some(o) => (Some(&mut o.cost[..]), Some(&mut o.altitude_change_m[..])),
            None => (None, None),
        };
        let n = self.len();
        let (alpha, theta, pitch_rate, elev) = (
            &mut self.alpha[..n],
            &mut self.theta[..n],
            &mut self.pitch_rate[..n],
            &mut self.elevator[..n],
        );
        for i in 0..n {
            let c = elevator.saturate(commands_rad[i]);
            let mut z = Z {
                a: alpha[i],
                t: theta[i],
                q: pitch_rate[i],
                e: if LAG { elev[i] } else { c },
            };
            let (mut cost, mut alt) = (0.0, 0.0);
            for _ in 0..substeps {
                let k1 = ode(z, c);
                let y2 = axpy(z, k1, 0.5 * h);
                let k2 = ode(y2, c);
                let y3 = axpy(z, k2, 0.5 * h);
                let k3 = ode(y3, c);
                let y4 = axpy(z, k3, h);
                let k4 = ode(y4, c);
                if QUAD {
                    let (c1, h1) = quad(z);
                    let (c2, h2) = quad(y2);
                    let (c3, h3) = quad(y3);
                    let (c4, h4) = quad(y4);
                    cost += (c1 + 2.0 * (c2 + c3) + c4) * (h / 6.0);
                    alt += (h1 + 2.0 * (h2 + h3) + h4) * (h / 6.0);
                }
                let w = h / 6.0;
                z = Z {
                    a: z.a + w * (k1.a + 2.0 * (k2.a + k3.a) + k4.a),
                    t: z.t + w * (k1.t + 2.0 * (k2.t + k3.t) + k4.t),
                    q: z.q + w * (k1.q + 2.0 * (k2.q + k3.q) + k4.q),
                    e: z.e + w * (k1.e + 2.0 * (k2.e + k3.e) + k4.e),
                };
            }
            alpha[i] = z.a;
            theta[i] = z.t;
            pitch_rate[i] = z.q;
            elev[i] = z.e;
            if QUAD {
                if let Some(co) = cost_out.as_deref_mut() {
                    co[i] = cost;
                }
                if let Some(ao) = alt_out.as_deref_mut() {
                    ao[i] = alt;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::elevator::Actuator;

    #[test]
    fn batch_matches_single_plants_bit_for_bit() {
        for (model, actuator) in [
            (Model::Affine, Actuator::Ideal),
            (Model::Full, Actuator::Ideal),
            (
                Model::Affine,
                Actuator::Lag {
                    tau_s: 0.05,
                    rate_limit_deg_s: Some(60.0),
                },
            ),
        ] {
            let plant = Plant {
                model,
                elevator: Elevator {
                    actuator,
                    ..Elevator::default()
                },
                substeps: 2,
                ..Plant::default()
            };
            let mut batch = Batch::new(plant, 5);
            let states: Vec<PlantState> = (0..5)
                .map(|i| PlantState::new(0.1 * i as f64, -0.05 * i as f64, 0.02, 0.01 * i as f64))
                .collect();
            for (i, s) in states.iter().enumerate() {
                batch.set(i, s);
            }
            let commands: Vec<f64> = (0..5).map(|i| 0.3 * i as f64 - 0.6).collect();
            let mut out = BatchOutputs::default();
            batch.step_with_quadratures(&commands, &mut out);
            for i in 0..5 {
                let single = plant.step(&states[i], commands[i]);
                assert_eq!(batch.get(i), single.state);
                assert_eq!(out.cost[i], single.cost);
                assert_eq!(out.altitude_change_m[i], single.altitude_change_m);
            }
        }
    }
}
