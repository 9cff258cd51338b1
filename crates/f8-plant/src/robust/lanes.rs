//! Many drawn plants stepped in one pass: each one's coefficients, gust, elevator
//! effectiveness and rate limit as structure-of-arrays beside the batch's state, so
//! that the loop over plants vectorises as the nominal batch's does (AVX-512 or
//! AVX2 where the CPU has it, `crate::isa`). Per plant it is `Plant::step_disturbed`'s arithmetic, operation for
//! operation (the same `rk4::substep_with` on the same `Disturbed` dynamics), so a
//! plant stepped here and one stepped alone agree bit for bit.
//!
//! The random draws stay outside: `World::prepare` per plant before the pass,
//! `World::record` after it.
//!
//! While every plant flies the nominal coefficients (a spec without `[uncertainty]`,
//! such as `F8StallFault-v0`) the pass reads them as the model's constants, as the
//! nominal kernel does, rather than 17 columns of copies: the same values, so the same
//! bits, without the loads.

use crate::batch::{Batch, BatchOutputs};
use crate::elevator::Lag;
use crate::model::{Coefficients, Model};
use crate::plant::{by_kind, Plant};
use crate::rk4::{substep_with, Disturbed};

use super::Air;
use crate::isa::dispatched;

/// The number of coefficients of `Coefficients::named`.
const COEFFICIENTS: usize = 17;

/// The distance between two coefficient columns of `n` plants: `n` rounded up to a
/// cache line and one line more, so that plant i's coefficients fall in 17 different
/// sets of the L1 cache. (At a power-of-two stride, 1024 plants' columns 8 KiB apart,
/// all 17 map to one set of an 8-way cache and evict each other.)
fn stride(n: usize) -> usize {
    n.next_multiple_of(8) + 8
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct DrawnLanes {
    /// Coefficient k (in `Coefficients::named`'s order) of plant i at
    /// `k * stride(n) + i`; empty while every plant has `Coefficients::NOMINAL`.
    coefficients: Vec<f64>,
    pub(super) gust_rad: Vec<f64>,
    pub(super) effectiveness: Vec<f64>,
    pub(super) rate_limit_rad_s: Vec<f64>,
}

impl DrawnLanes {
    /// `n` nominal plants in still air.
    pub(crate) fn new(plant: &Plant, n: usize) -> DrawnLanes {
        DrawnLanes {
            coefficients: Vec::new(),
            gust_rad: vec![0.0; n],
            effectiveness: vec![1.0; n],
            rate_limit_rad_s: vec![plant.elevator.lag().rate_limit_rad_s; n],
        }
    }

    /// Whether every plant flies the nominal coefficients.
    pub(crate) fn nominal(&self) -> bool {
        self.coefficients.is_empty()
    }

    fn len(&self) -> usize {
        self.gust_rad.len()
    }

    /// Plant `i`'s coefficients (an episode's draw). The first plant whose draw is
    /// not the nominal one, bit for bit, gives every plant its own columns.
    pub(crate) fn set_coefficients(&mut self, i: usize, c: &Coefficients) {
        let n = self.len();
        if self.nominal() {
            if same_bits(c, &Coefficients::NOMINAL) {
                return;
            }
            let nominal = Coefficients::NOMINAL.named();
            self.coefficients = nominal
                .iter()
                .flat_map(|&(_, value)| std::iter::repeat_n(value, stride(n)))
                .collect();
        }
        for (k, (_, value)) in c.named().into_iter().enumerate() {
            self.coefficients[k * stride(n) + i] = value;
        }
    }

    /// Plant `i`'s air over the coming interval (its command is the caller's).
    pub(crate) fn set_air(&mut self, i: usize, air: &Air) {
        self.gust_rad[i] = air.gust_rad;
        self.effectiveness[i] = air.effectiveness;
        self.rate_limit_rad_s[i] = air.rate_limit_rad_s;
    }

    dispatched! {
        /// One control interval of every plant of `batch` (`batch.plant`'s kind) with
        /// its own command (rad) and air: `Plant::step_disturbed` on each.
        pub fn step(&self, batch: &mut Batch, commands_rad: &[f64], out: &mut BatchOutputs)
            = step_kernel, step_avx2, step_avx512;
    }

    #[inline(always)]
    fn step_kernel(&self, batch: &mut Batch, commands_rad: &[f64], out: &mut BatchOutputs) {
        let n = self.len();
        assert_eq!(batch.len(), n, "one set of coefficients per plant");
        assert_eq!(commands_rad.len(), n, "one command per plant");
        out.cost.resize(n, 0.0);
        out.altitude_change_m.resize(n, 0.0);
        let plant = batch.plant;
        // `DRAWN` false: the columns (empty) are not read.
        macro_rules! pass {
            ($drawn:literal) => {
                by_kind!(plant, |FULL, LAG| lanes_pass::<FULL, LAG, $drawn>(
                    &plant,
                    &mut batch.alpha,
                    &mut batch.theta,
                    &mut batch.pitch_rate,
                    &mut batch.elevator,
                    &mut out.cost,
                    &mut out.altitude_change_m,
                    commands_rad,
                    &self.coefficients,
                    &self.gust_rad,
                    &self.effectiveness,
                    &self.rate_limit_rad_s,
                ))
            };
        }
        if self.nominal() {
            pass!(false)
        } else {
            pass!(true)
        }
    }
}

/// Whether two sets of coefficients are the same numbers to the bit (`==` would take
/// -0.0 for 0.0).
fn same_bits(a: &Coefficients, b: &Coefficients) -> bool {
    a.named()
        .iter()
        .zip(b.named())
        .all(|(&(_, x), (_, y))| x.to_bits() == y.to_bits())
}

/// The pass over plants, branch-free; every array its own argument so that the
/// compiler knows none aliases another (as `env::chunk`'s tally pass). As
/// `Plant::interval_with`: one substep of exactly `dt_s`, or `substeps` of `h()`
/// summed from zero; the ideal tail starts at the saturated command. `DRAWN`: each
/// plant's coefficients from `coefficients`' columns, else the nominal constants
/// (`coefficients` unread).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn lanes_pass<const FULL: bool, const LAG: bool, const DRAWN: bool>(
    plant: &Plant,
    alpha: &mut [f64],
    theta: &mut [f64],
    pitch_rate: &mut [f64],
    elev: &mut [f64],
    cost: &mut [f64],
    altitude_m: &mut [f64],
    commands: &[f64],
    coefficients: &[f64],
    gust_rad: &[f64],
    effectiveness: &[f64],
    rate_limit_rad_s: &[f64],
) {
    let n = gust_rad.len();
    let (alpha, theta, pitch_rate, elev) = (
        &mut alpha[..n],
        &mut theta[..n],
        &mut pitch_rate[..n],
        &mut elev[..n],
    );
    let (cost, altitude_m, commands) = (&mut cost[..n], &mut altitude_m[..n], &commands[..n]);
    let (effectiveness, rate_limit_rad_s) = (&effectiveness[..n], &rate_limit_rad_s[..n]);
    let n_drawn = if DRAWN { n } else { 0 };
    let column = if DRAWN { stride(n) } else { 0 };
    let coefficients = &coefficients[..COEFFICIENTS * column];
    // One column per coefficient, each of length n: no closure and no bounds check
    // in the loops (neither would be vectorised).
    let z_alpha = &coefficients[..n_drawn];
    let z_elevator = &coefficients[column..][..n_drawn];
    let z_alpha2 = &coefficients[2 * column..][..n_drawn];
    let z_alpha3 = &coefficients[3 * column..][..n_drawn];
    let z_alpha2_q = &coefficients[4 * column..][..n_drawn];
    let z_alpha_q = &coefficients[5 * column..][..n_drawn];
    let m_alpha = &coefficients[6 * column..][..n_drawn];
    let m_q = &coefficients[7 * column..][..n_drawn];
    let m_elevator = &coefficients[8 * column..][..n_drawn];
    let m_alpha2 = &coefficients[9 * column..][..n_drawn];
    let m_alpha3 = &coefficients[10 * column..][..n_drawn];
    let z_alpha2_u = &coefficients[11 * column..][..n_drawn];
    let z_alpha_u2 = &coefficients[12 * column..][..n_drawn];
    let z_u3 = &coefficients[13 * column..][..n_drawn];
    let m_alpha2_u = &coefficients[14 * column..][..n_drawn];
    let m_alpha_u2 = &coefficients[15 * column..][..n_drawn];
    let m_u3 = &coefficients[16 * column..][..n_drawn];
    let elevator = plant.elevator;
    let inv_tau = elevator.lag().inv_tau;
    if !LAG {
        for (e, &command) in elev.iter_mut().zip(commands) {
            *e = elevator.saturate(command);
        }
    }
    // Plant i's dynamics and lag.
    macro_rules! lane {
        ($i:expr) => {
            (
                Disturbed::<FULL> {
                    coefficients: if !DRAWN {
                        Coefficients::NOMINAL
                    } else {
                        Coefficients {
                            z_alpha: z_alpha[$i],
                            z_elevator: z_elevator[$i],
                            z_alpha2: z_alpha2[$i],
                            z_alpha3: z_alpha3[$i],
                            z_alpha2_q: z_alpha2_q[$i],
                            z_alpha_q: z_alpha_q[$i],
                            m_alpha: m_alpha[$i],
                            m_q: m_q[$i],
                            m_elevator: m_elevator[$i],
                            m_alpha2: m_alpha2[$i],
                            m_alpha3: m_alpha3[$i],
                            z_alpha2_u: z_alpha2_u[$i],
                            z_alpha_u2: z_alpha_u2[$i],
                            z_u3: z_u3[$i],
                            m_alpha2_u: m_alpha2_u[$i],
                            m_alpha_u2: m_alpha_u2[$i],
                            m_u3: m_u3[$i],
                        }
                    },
                    gust_rad: gust_rad[$i],
                    effectiveness: effectiveness[$i],
                },
                Lag {
                    inv_tau,
                    rate_limit_rad_s: rate_limit_rad_s[$i],
                },
            )
        };
    }
    if plant.substeps == 1 {
        let h = plant.dt_s;
        for i in 0..n {
            let c = elevator.saturate(commands[i]);
            let (dynamics, lag) = lane!(i);
            let z = [alpha[i], theta[i], pitch_rate[i], elev[i]];
            let s = substep_with::<Disturbed<FULL>, LAG, true>(dynamics, lag, z, c, h);
            [alpha[i], theta[i], pitch_rate[i], elev[i]] = s.z;
            cost[i] = s.cost;
            altitude_m[i] = s.altitude_m;
        }
        return;
    }
    let h = plant.h();
    cost.fill(0.0);
    altitude_m.fill(0.0);
    for _ in 0..plant.substeps {
        for i in 0..n {
            let c = elevator.saturate(commands[i]);
            let (dynamics, lag) = lane!(i);
            let z = [alpha[i], theta[i], pitch_rate[i], elev[i]];
            let s = substep_with::<Disturbed<FULL>, LAG, true>(dynamics, lag, z, c, h);
            [alpha[i], theta[i], pitch_rate[i], elev[i]] = s.z;
            cost[i] += s.cost;
            altitude_m[i] += s.altitude_m;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::PlantState;

    /// Each lane is bit for bit `Plant::step_disturbed` with its own coefficients,
    /// gust, effectiveness and rate limit, for every kind of plant and substeps, on
    /// every instruction set this CPU runs: every plant drawn, none (the nominal
    /// constants' pass), and one drawn among nominal ones (the columns made then).
    #[test]
    fn lanes_are_bit_for_bit_single_disturbed_plants() {
        for isa in crate::isa::available() {
            let before = crate::isa::cap(isa);
            lanes_match_single_disturbed_plants(|_| true, false);
            lanes_match_single_disturbed_plants(|_| false, true);
            lanes_match_single_disturbed_plants(|i| i == 5, false);
            crate::isa::cap(before);
        }
    }

    /// A draw one ulp off the nominal coefficients is another plant: the lanes take
    /// their columns, and the other plants keep the nominal values in them.
    #[test]
    fn a_draw_one_ulp_off_is_a_drawn_plant() {
        let plant = crate::plant::test_plants()[0];
        let mut lanes = DrawnLanes::new(&plant, 3);
        lanes.set_coefficients(1, &Coefficients::NOMINAL);
        assert!(lanes.nominal());
        let mut c = Coefficients::NOMINAL;
        c.m_q = f64::from_bits(c.m_q.to_bits() + 1);
        lanes.set_coefficients(1, &c);
        assert!(!lanes.nominal());
        let m_q = 7; // `Coefficients::named`'s index of m_q
        let at = m_q * stride(3);
        assert_eq!(lanes.coefficients[at + 1], c.m_q);
        assert_eq!(lanes.coefficients[at], Coefficients::NOMINAL.m_q);
        assert_eq!(lanes.coefficients[at + 2], Coefficients::NOMINAL.m_q);
    }

    fn lanes_match_single_disturbed_plants(drawn: impl Fn(usize) -> bool, nominal: bool) {
        for plant in crate::plant::test_plants() {
            let n = 37;
            let mut batch = Batch::new(plant, n);
            let mut lanes = DrawnLanes::new(&plant, n);
            let mut expected = Vec::new();
            let mut commands = Vec::new();
            for i in 0..n {
                let f = i as f64 / n as f64;
                let state =
                    PlantState::new(0.7 * f - 0.2, 0.3 - 0.5 * f, (7.0 * f).sin(), 0.4 - 0.8 * f);
                let mut c = Coefficients::NOMINAL;
                for (k, slot) in c.slots().into_iter().enumerate() {
                    if drawn(i) {
                        *slot *= 1.0 + 0.2 * ((k as f64 + 3.0 * f) * 1.7).sin();
                    }
                }
                let air = Air {
                    gust_rad: 0.01 * (11.0 * f).cos(),
                    effectiveness: 0.25 + 0.75 * f,
                    rate_limit_rad_s: (20.0 + 80.0 * f).to_radians(),
                    command_rad: (13.0 * f).cos() * 0.6,
                };
                batch.set(i, &state);
                lanes.set_coefficients(i, &c);
                lanes.set_air(i, &air);
                commands.push(air.command_rad);
                let mut l = plant.elevator.lag();
                l.rate_limit_rad_s = air.rate_limit_rad_s;
                expected.push(plant.step_disturbed(
                    &c,
                    air.gust_rad,
                    air.effectiveness,
                    l,
                    &state,
                    air.command_rad,
                ));
            }
            assert_eq!(lanes.nominal(), nominal);
            let mut out = BatchOutputs::default();
            lanes.step(&mut batch, &commands, &mut out);
            for (i, e) in expected.iter().enumerate() {
                assert_eq!(
                    batch.get(i),
                    e.state,
                    "{:?} {:?} lane {i}",
                    plant.model,
                    plant.elevator.actuator
                );
                assert_eq!(out.cost[i].to_bits(), e.cost.to_bits());
                assert_eq!(
                    out.altitude_change_m[i].to_bits(),
                    e.altitude_change_m.to_bits()
                );
            }
        }
    }
}
