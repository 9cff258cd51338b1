//! Many independent plants stepped together, laid out as structure-of-arrays so
//! that the loop over plants vectorises.

use crate::elevator::Elevator;
use crate::isa::dispatched;
use crate::model::Model;
use crate::plant::{by_kind, Plant, PlantState};
use crate::rk4::substep;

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
        PlantState::new(
            self.alpha[i],
            self.theta[i],
            self.pitch_rate[i],
            self.elevator[i],
        )
    }

    pub fn set(&mut self, i: usize, s: &PlantState) {
        self.alpha[i] = s[0];
        self.theta[i] = s[1];
        self.pitch_rate[i] = s[2];
        self.elevator[i] = s[3];
    }

    dispatched! {
        /// Step every plant over one control interval with its own command (rad).
        pub fn step(&mut self, commands_rad: &[f64]) = step_plain, step_plain_avx2, step_plain_avx512;
    }

    dispatched! {
        /// As `step`, also integrating each plant's cost and altitude change.
        pub fn step_with_quadratures(&mut self, commands_rad: &[f64], out: &mut BatchOutputs)
            = step_quad, step_quad_avx2, step_quad_avx512;
    }

    #[inline(always)]
    fn step_plain(&mut self, commands_rad: &[f64]) {
        assert_eq!(commands_rad.len(), self.len(), "one command per plant");
        self.step_any::<false>(commands_rad, None);
    }

    #[inline(always)]
    fn step_quad(&mut self, commands_rad: &[f64], out: &mut BatchOutputs) {
        assert_eq!(commands_rad.len(), self.len(), "one command per plant");
        out.cost.resize(self.len(), 0.0);
        out.altitude_change_m.resize(self.len(), 0.0);
        self.step_any::<true>(commands_rad, Some(out));
    }

    #[inline(always)]
    fn step_any<const QUAD: bool>(&mut self, commands_rad: &[f64], out: Option<&mut BatchOutputs>) {
        let plant = self.plant;
        by_kind!(plant, |FULL, LAG| self
            .step_kind::<FULL, LAG, QUAD>(commands_rad, out))
    }

    /// The loop over plants is the innermost one (substeps outside it) and its body is
    /// branch-free, so that it vectorises.
    #[inline(always)]
    fn step_kind<const FULL: bool, const LAG: bool, const QUAD: bool>(
        &mut self,
        commands_rad: &[f64],
        mut out: Option<&mut BatchOutputs>,
    ) {
        let elevator: Elevator = self.plant.elevator;
        let lag = elevator.lag();
        let h = self.plant.h();
        let n = self.len();
        let commands = &commands_rad[..n];
        let (alpha, theta, pitch_rate, elev) = (
            &mut self.alpha[..n],
            &mut self.theta[..n],
            &mut self.pitch_rate[..n],
            &mut self.elevator[..n],
        );
        if !LAG {
            // The tail takes the command for the whole interval.
            for (e, &command) in elev.iter_mut().zip(commands) {
                *e = elevator.saturate(command);
            }
        }
        if let Some(o) = out.as_deref_mut() {
            o.cost[..n].fill(0.0);
            o.altitude_change_m[..n].fill(0.0);
        }
        for _ in 0..self.plant.substeps {
            match out.as_deref_mut() {
                Some(o) if QUAD => {
                    let (cost, altitude) = (&mut o.cost[..n], &mut o.altitude_change_m[..n]);
                    for i in 0..n {
                        let c = elevator.saturate(commands[i]);
                        let z = [alpha[i], theta[i], pitch_rate[i], elev[i]];
                        let s = substep::<FULL, LAG, true>(lag, z, c, h);
                        [alpha[i], theta[i], pitch_rate[i], elev[i]] = s.z;
                        cost[i] += s.cost;
                        altitude[i] += s.altitude_m;
                    }
                }
                _ => {
                    for i in 0..n {
                        let c = elevator.saturate(commands[i]);
                        let z = [alpha[i], theta[i], pitch_rate[i], elev[i]];
                        let s = substep::<FULL, LAG, false>(lag, z, c, h);
                        [alpha[i], theta[i], pitch_rate[i], elev[i]] = s.z;
                    }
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
