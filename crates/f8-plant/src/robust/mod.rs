//! The robustness suite's per-episode part: the plant an episode draws from its seed
//! (coefficients, the fault), the air it flies in (Dryden turbulence, a discrete
//! gust) and what its sensors show. A spec without the robustness tables never builds
//! any of this: its envs step the nominal kernels as they always did.
//!
//! - [`rng`]: the episode's random streams (its per-episode draws);
//! - [`gauss`]: its per-interval normals, addressed by counter;
//! - [`dryden`]: the turbulence filter;
//! - [`envelope`]: the recovery envelope over many drawn plants;
//! - [`lanes`]: many drawn plants stepped in one vectorised pass;
//! - `air`: their per-interval draws (gusts, faults, sensors) as lanes;
//!
//! One `World` steps one episode; the single env and each sub-env of the vector env
//! hold their own. The single env's `World::interval` is `prepare` (the fault, the
//! gust's draws), the plant step and `record`; the vector env runs `prepare` per
//! sub-env, one vectorised pass of the same RK4 with the same dynamics over all of
//! them ([`lanes`]), then `record` per sub-env; for the tables the built-in ids use,
//! `air` does `prepare` and `record` of all sub-envs as lanes instead. Each sub-env's
//! streams are its own and every normal is addressed by its counter, so sub-env i
//! stays bit for bit the single env seeded alike.

pub(crate) mod air;
pub mod dryden;
pub mod envelope;
pub mod gauss;
pub mod lanes;
pub mod rng;

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::elevator::Lag;
use crate::model::{Coefficients, AIRSPEED_M_S};
use crate::plant::{Plant, PlantState, StepOutput};
use crate::spec::{EnvSpec, Fault, FaultKind, Sensor, Turbulence, Uncertainty};
use dryden::Dryden;
use rng::{Purpose, Stream};

/// The robustness tables of a spec, resolved once.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustRules {
    pub plant: Plant,
    pub uncertainty: Option<Uncertainty>,
    pub turbulence: Option<Turbulence>,
    pub dryden: Option<Dryden>,
    pub sensor: Option<Sensor>,
    pub fault: Option<Fault>,
    pub dt_s: f64,
}

/// The group each coefficient belongs to (in `Coefficients::named`'s order): 0
/// damping, 1 static stability, 2 control, 3 nonlinear.
const GROUP: [usize; 17] = [0, 2, 3, 3, 3, 3, 1, 0, 2, 3, 3, 2, 2, 2, 2, 2, 2];

impl RobustRules {
    /// `None` for a spec without robustness tables.
    pub fn new(spec: &EnvSpec) -> Option<RobustRules> {
        if !spec.is_stochastic() {
            return None;
        }
        let dryden = spec
            .turbulence
            .filter(|t| t.sigma_w_m_s > 0.0)
            .map(|t| Dryden::new(t.sigma_w_m_s, t.scale_length_m, AIRSPEED_M_S, spec.dt_s));
        Some(RobustRules {
            plant: spec.plant(),
            uncertainty: spec.uncertainty,
            turbulence: spec.turbulence,
            dryden,
            sensor: spec.sensor,
            fault: spec.fault,
            dt_s: spec.dt_s,
        })
    }

    /// The plant an episode seeded `seed` flies.
    pub fn draw(&self, seed: u64) -> PlantDraw {
        let mut coefficients = Coefficients::NOMINAL;
        if let Some(u) = &self.uncertainty {
            let fractions = [u.damping, u.static_stability, u.control, u.nonlinear];
            let mut rng = Stream::new(seed, Purpose::Uncertainty);
            for (slot, group) in coefficients.slots().into_iter().zip(GROUP) {
                // Every coefficient draws, whatever its group's fraction: the draws of
                // one group do not move when another is switched on.
                let f = fractions[group] * (2.0 * rng.uniform() - 1.0);
                *slot *= 1.0 + f;
            }
        }
        let fault = self.fault.map(|f| {
            let mut rng = Stream::new(seed, Purpose::Fault);
            let time_s = f.time_s.at(rng.uniform());
            let u = rng.uniform();
            let value = match f.kind {
                FaultKind::Effectiveness => f.effectiveness.map(|e| e.at(u)),
                FaultKind::RateLimit => f.rate_limit_deg_s.map(|r| r.at(u)),
                FaultKind::Stuck => None,
            };
            DrawnFault {
                kind: f.kind,
                time_s,
                value,
            }
        });
        PlantDraw {
            seed,
            coefficients,
            fault,
        }
    }
}

/// What a drawn plant's air and faults make of one control interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Air {
    /// The gust's angle of attack, `w_g / V`.
    pub gust_rad: f64,
    pub effectiveness: f64,
    /// The lag's rate limit (infinite without one).
    pub rate_limit_rad_s: f64,
    /// The command the tail is given.
    pub command_rad: f64,
}

/// A fault as drawn for one episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DrawnFault {
    pub kind: FaultKind,
    pub time_s: f64,
    /// The effectiveness left, or the rate limit after the fault (deg/s).
    pub value: Option<f64>,
}

impl DrawnFault {
    /// The elevator effectiveness once the fault acts.
    #[inline]
    pub(crate) fn effectiveness_after(&self) -> f64 {
        match self.kind {
            FaultKind::Effectiveness => self.value.unwrap_or(1.0),
            _ => 1.0,
        }
    }

    /// The lag's rate limit once the fault acts, from `rate_limit_rad_s` before it.
    #[inline]
    pub(crate) fn rate_limit_after_rad_s(&self, rate_limit_rad_s: f64) -> f64 {
        match self.kind {
            FaultKind::RateLimit => self.value.map_or(rate_limit_rad_s, f64::to_radians),
            _ => rate_limit_rad_s,
        }
    }
}

/// What an episode's seed decided about its plant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlantDraw {
    pub seed: u64,
    pub coefficients: Coefficients,
    pub fault: Option<DrawnFault>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SensorState {
    /// The key of the sensors' normals; measurement k draws pairs `2k` and `2k + 1`.
    key: u64,
    /// Measurements taken so far.
    measurements: u64,
    /// The true aircraft states of the last `delay + 1` interval ends (the initial
    /// one first while fewer have been flown).
    history: VecDeque<[f64; 3]>,
    /// The last measurement of alpha, theta, q.
    measured: [f64; 3],
}

/// The Dryden filter's state and the key of its normals: the stationary start draws
/// pair 0, interval k pair `k + 1`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(crate) struct Gust {
    pub(crate) x: [f64; 2],
    pub(crate) key: u64,
}

/// One episode's plant, air and sensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct World {
    pub draw: PlantDraw,
    gust: Option<Gust>,
    sensor: Option<SensorState>,
    /// The deflection a stuck elevator holds, from the fault on.
    stuck_rad: Option<f64>,
    intervals: u64,
}

/// A normal pair as the plant's `f64`.
#[inline(always)]
pub(crate) fn wide([a, b]: [f32; 2]) -> [f64; 2] {
    [a as f64, b as f64]
}

/// The three sensor noises of measurement `k` (alpha, theta, q; standard normal).
#[inline(always)]
pub(crate) fn sensor_noise(key: u64, k: u64) -> [f64; 3] {
    let [a, b] = wide(gauss::pair(key, 2 * k));
    let [c, _] = wide(gauss::pair(key, 2 * k + 1));
    [a, b, c]
}

/// One measured component: the true `x` (rad or rad/s) with its bias and noise.
#[inline(always)]
pub(crate) fn measured(x: f64, bias_deg: f64, noise_std_deg: f64, noise: f64) -> f64 {
    x + (bias_deg + noise_std_deg * noise).to_radians()
}

impl World {
    /// The episode seeded `seed`, starting at `initial`.
    pub fn new(rules: &RobustRules, seed: u64, initial: &PlantState) -> World {
        let gust = rules.dryden.as_ref().map(|d| {
            let key = gauss::key(seed, Purpose::Turbulence as u64);
            Gust {
                x: d.start(wide(gauss::pair(key, 0))),
                key,
            }
        });
        let sensor = rules.sensor.map(|_| SensorState {
            key: gauss::key(seed, Purpose::Sensor as u64),
            measurements: 0,
            history: VecDeque::from([[initial[0], initial[1], initial[2]]]),
            measured: [0.0; 3],
        });
        let mut world = World {
            draw: rules.draw(seed),
            gust,
            sensor,
            stuck_rad: None,
            intervals: 0,
        };
        world.measure(rules);
        world
    }

    /// The turbulence filter's state, if any.
    pub(crate) fn gust(&self) -> Option<Gust> {
        self.gust
    }

    /// The sensors' key, measurements taken and last measurement, if any.
    pub(crate) fn sensor(&self) -> Option<(u64, u64, [f64; 3])> {
        self.sensor
            .as_ref()
            .map(|s| (s.key, s.measurements, s.measured))
    }

    /// The vertical gust over the coming interval (m/s), advancing the filter.
    fn gust_m_s(&mut self, rules: &RobustRules, t_s: f64) -> f64 {
        let mut w = 0.0;
        if let (Some(g), Some(d)) = (self.gust.as_mut(), rules.dryden.as_ref()) {
            w = d.output(g.x);
            g.x = d.next(g.x, wide(gauss::pair(g.key, self.intervals + 1)));
        }
        if let Some(t) = &rules.turbulence {
            if t.gust_amplitude_m_s != 0.0 {
                let x_m = AIRSPEED_M_S * (t_s - t.gust_start_s);
                if (0.0..=t.gust_length_m).contains(&x_m) {
                    let phase = std::f64::consts::TAU * x_m / t.gust_length_m;
                    w += 0.5 * t.gust_amplitude_m_s * (1.0 - phase.cos());
                }
            }
        }
        w
    }

    /// One control interval from `state` with `command_rad`: what the plant gave and
    /// the command the tail was given (a stuck elevator's own, from the fault on).
    pub fn interval(
        &mut self,
        rules: &RobustRules,
        state: &PlantState,
        command_rad: f64,
    ) -> (StepOutput, f64) {
        let plant = &rules.plant;
        let air = self.prepare(rules, state[3], command_rad);
        let mut lag: Lag = plant.elevator.lag();
        lag.rate_limit_rad_s = air.rate_limit_rad_s;
        let out = plant.step_disturbed(
            &self.draw.coefficients,
            air.gust_rad,
            air.effectiveness,
            lag,
            state,
            air.command_rad,
        );
        self.record(rules, &out.state);
        (out, air.command_rad)
    }

    /// The first half of `interval`, before the plant step: the fault's effect and
    /// the gust over the coming interval (drawing the turbulence's normals).
    /// `elevator_rad` is the plant state's elevator component at the interval's start.
    /// The vector env runs this per sub-env, then steps all of them in one pass
    /// (`lanes::DrawnLanes`), then `record`s each.
    #[inline]
    pub(crate) fn prepare(
        &mut self,
        rules: &RobustRules,
        elevator_rad: f64,
        command_rad: f64,
    ) -> Air {
        let t_s = self.intervals as f64 * rules.dt_s;
        let mut air = Air {
            gust_rad: 0.0,
            effectiveness: 1.0,
            rate_limit_rad_s: rules.plant.elevator.lag().rate_limit_rad_s,
            command_rad,
        };
        if let Some(f) = self.draw.fault.filter(|f| t_s >= f.time_s) {
            air.effectiveness = f.effectiveness_after();
            air.rate_limit_rad_s = f.rate_limit_after_rad_s(air.rate_limit_rad_s);
            if f.kind == FaultKind::Stuck {
                // The ideal tail's component is the deflection it last took.
                air.command_rad = *self.stuck_rad.get_or_insert(elevator_rad);
            }
        }
        air.gust_rad = self.gust_m_s(rules, t_s) / AIRSPEED_M_S;
        air
    }

    /// The second half of `interval`, after the plant step that ended in `state`.
    #[inline]
    pub(crate) fn record(&mut self, rules: &RobustRules, state: &PlantState) {
        self.intervals += 1;
        if let (Some(s), Some(spec)) = (self.sensor.as_mut(), rules.sensor.as_ref()) {
            s.history.push_back([state[0], state[1], state[2]]);
            if s.history.len() > spec.delay_intervals as usize + 1 {
                s.history.pop_front();
            }
        }
    }

    /// A new measurement (after a reset or a step): the state `delay` intervals back,
    /// biased, with fresh noise.
    pub fn measure(&mut self, rules: &RobustRules) {
        if let (Some(s), Some(spec)) = (self.sensor.as_mut(), rules.sensor.as_ref()) {
            let x = s.history.front().copied().unwrap_or([0.0; 3]);
            let noise = sensor_noise(s.key, s.measurements);
            s.measurements += 1;
            for (i, m) in s.measured.iter_mut().enumerate() {
                *m = measured(x[i], spec.bias_deg[i], spec.noise_std_deg[i], noise[i]);
            }
        }
    }

    /// What the agent sees of `state` (the true one): the last measurement with the
    /// sensors, the state itself without. The elevator component is the true one.
    pub fn observed(&self, state: &PlantState) -> PlantState {
        match &self.sensor {
            Some(s) => PlantState::new(s.measured[0], s.measured[1], s.measured[2], state[3]),
            None => *state,
        }
    }
}
