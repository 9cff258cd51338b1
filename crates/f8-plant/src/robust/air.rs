//! The per-interval random parts of many drawn plants, as structure-of-arrays: the
//! Dryden filters' states, the faults' switching times and the sensors' last
//! measurements of a chunk of sub-envs, advanced for all of them in one branch-free
//! pass each (AVX-512 or AVX2 where the CPU has it, `crate::isa`), their normals
//! drawn by `gauss::fill_states` from each stream's SplitMix64 state, which a lane
//! keeps and moves on by a stride.
//!
//! Each lane is the `World` of its sub-env, operation for operation: the same
//! `Dryden::next`, the same `measured`, the same counter-addressed normals, so a
//! sub-env stepped here and the single env seeded alike agree bit for bit. The lanes
//! take over from a fresh `World` at each reset.
//!
//! They serve the tables as the built-in ids use them: Dryden turbulence, an
//! effectiveness or rate-limit fault, sensors without delay. A discrete gust, a stuck
//! elevator or a delayed sensor keep the per-sub-env `World` path
//! ([`AirLanes::serves`]).

use crate::batch::Batch;
use crate::model::AIRSPEED_M_S;
use crate::plant::PlantState;
use crate::spec::FaultKind;

use super::lanes::DrawnLanes;
use super::{gauss, measured, wide, RobustRules, World};
use crate::isa::dispatched;

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct AirLanes {
    /// The `gauss::state` of the next gust pair (pair `k + 1` after `k` intervals):
    /// one stride on per interval flown, a 64-bit add where the counter would cost a
    /// multiply.
    gust_state: Vec<u64>,
    gust_x0: Vec<f64>,
    gust_x1: Vec<f64>,
    /// Control intervals flown this episode, as a double for the time (AVX2 has no
    /// conversion from 64-bit integers, which would break the loop's vectorisation).
    intervals_f64: Vec<f64>,
    /// From when the fault acts (infinite without one), and the effectiveness and
    /// rate limit after it.
    fault_time_s: Vec<f64>,
    effectiveness_after: Vec<f64>,
    rate_limit_after_rad_s: Vec<f64>,
    /// The `gauss::state` of the next measurement's first pair (`2k` after `k`
    /// measurements; its second is one stride on).
    sensor_state: Vec<u64>,
    measured: [Vec<f64>; 3],
    /// Scratch: the normals of one draw.
    normals: [Vec<f32>; 4],
    /// Whether the spec has sensors (else the agent sees the state itself).
    sensed: bool,
}

impl AirLanes {
    /// Whether the lanes can step these tables (else the `World`s do).
    pub(crate) fn serves(rules: &RobustRules) -> bool {
        let discrete_gust = rules
            .turbulence
            .is_some_and(|t| t.gust_amplitude_m_s != 0.0);
        let stuck = rules.fault.is_some_and(|f| f.kind == FaultKind::Stuck);
        let delayed = rules.sensor.is_some_and(|s| s.delay_intervals > 0);
        !(discrete_gust || stuck || delayed)
    }

    pub(crate) fn new(rules: &RobustRules, n: usize) -> AirLanes {
        AirLanes {
            gust_state: vec![0; n],
            gust_x0: vec![0.0; n],
            gust_x1: vec![0.0; n],
            intervals_f64: vec![0.0; n],
            fault_time_s: vec![f64::INFINITY; n],
            effectiveness_after: vec![1.0; n],
            rate_limit_after_rad_s: vec![f64::INFINITY; n],
            sensor_state: vec![0; n],
            measured: std::array::from_fn(|_| vec![0.0; n]),
            normals: std::array::from_fn(|_| vec![0.0; n]),
            sensed: rules.sensor.is_some(),
        }
    }

    /// Lane `j` takes over `world`, fresh from `World::new`.
    pub(crate) fn reset(&mut self, rules: &RobustRules, j: usize, world: &World) {
        let base_rate_rad_s = rules.plant.elevator.lag().rate_limit_rad_s;
        if let Some(g) = world.gust() {
            [self.gust_x0[j], self.gust_x1[j]] = g.x;
            // Its first interval draws pair 1 (the stationary start took pair 0).
            self.gust_state[j] = gauss::state(g.key, 1);
        }
        self.intervals_f64[j] = 0.0;
        let fault = world.draw.fault;
        self.fault_time_s[j] = fault.map_or(f64::INFINITY, |f| f.time_s);
        self.effectiveness_after[j] = fault.map_or(1.0, |f| f.effectiveness_after());
        self.rate_limit_after_rad_s[j] = fault.map_or(base_rate_rad_s, |f| {
            f.rate_limit_after_rad_s(base_rate_rad_s)
        });
        if let Some((key, measurements, m)) = world.sensor() {
            self.sensor_state[j] = gauss::state(key, 2 * measurements);
            for (i, v) in m.into_iter().enumerate() {
                self.measured[i][j] = v;
            }
        }
    }

    /// Whether the spec has sensors: then the chunk's outputs show `measured`.
    pub(crate) fn sensed(&self) -> bool {
        self.sensed
    }

    /// The last measurement of alpha, theta and q of each lane.
    pub(crate) fn measured(&self) -> &[Vec<f64>; 3] {
        &self.measured
    }

    /// What lane `j` shows of `state` (its true one), as `World::observed`.
    pub(crate) fn observed(&self, j: usize, state: &PlantState) -> PlantState {
        if !self.sensed {
            return *state;
        }
        let m = &self.measured;
        PlantState::new(m[0][j], m[1][j], m[2][j], state[3])
    }

    dispatched! {
        /// `World::prepare` and `World::record` of every lane where `flying` is not
        /// 0: its gust and fault over the coming interval written into `lanes`, its
        /// filter advanced, one more interval counted.
        pub fn prepare(&mut self, rules: &RobustRules, flying: &[f64], lanes: &mut DrawnLanes)
            = prepare_kernel, prepare_avx2, prepare_avx512;
    }

    #[inline(always)]
    fn prepare_kernel(&mut self, rules: &RobustRules, flying: &[f64], lanes: &mut DrawnLanes) {
        let n = self.intervals_f64.len();
        let flying = &flying[..n];
        if let Some(d) = &rules.dryden {
            let [n1, n2, _, _] = &mut self.normals;
            let states = &mut self.gust_state[..n];
            gauss::fill_states(states, 0, n1, n2);
            let (n1, n2) = (&n1[..n], &n2[..n]);
            let (x0, x1) = (&mut self.gust_x0[..n], &mut self.gust_x1[..n]);
            let gust_rad = &mut lanes.gust_rad[..n];
            for j in 0..n {
                let on = flying[j] != 0.0;
                let x = [x0[j], x1[j]];
                let w = d.output(x);
                let next = d.next(x, wide([n1[j], n2[j]]));
                gust_rad[j] = w / AIRSPEED_M_S;
                x0[j] = if on { next[0] } else { x0[j] };
                x1[j] = if on { next[1] } else { x1[j] };
                states[j] = states[j].wrapping_add(if on { gauss::STRIDE } else { 0 });
            }
        }
        if rules.fault.is_some() {
            let base_rate_rad_s = rules.plant.elevator.lag().rate_limit_rad_s;
            let (time, eff, rate) = (
                &self.fault_time_s[..n],
                &self.effectiveness_after[..n],
                &self.rate_limit_after_rad_s[..n],
            );
            let intervals_f64 = &self.intervals_f64[..n];
            let (effectiveness, rate_limit) = (
                &mut lanes.effectiveness[..n],
                &mut lanes.rate_limit_rad_s[..n],
            );
            for j in 0..n {
                let failed = intervals_f64[j] * rules.dt_s >= time[j];
                effectiveness[j] = if failed { eff[j] } else { 1.0 };
                rate_limit[j] = if failed { rate[j] } else { base_rate_rad_s };
            }
        }
        // The count serves only the fault's time.
        if rules.fault.is_some() {
            for (k, &f) in self.intervals_f64[..n].iter_mut().zip(flying) {
                *k += if f != 0.0 { 1.0 } else { 0.0 };
            }
        }
    }

    dispatched! {
        /// `World::measure` of every lane where `stepped` is not 0: the state of
        /// `batch` (the sensors have no delay here) with its bias and fresh noise.
        pub fn measure(&mut self, rules: &RobustRules, stepped: &[f64], batch: &Batch)
            = measure_kernel, measure_avx2, measure_avx512;
    }

    #[inline(always)]
    fn measure_kernel(&mut self, rules: &RobustRules, stepped: &[f64], batch: &Batch) {
        let Some(spec) = rules.sensor.as_ref() else {
            return;
        };
        let n = self.sensor_state.len();
        let stepped = &stepped[..n];
        let [a, b, c, spare] = &mut self.normals;
        // `sensor_noise`: pairs 2k and 2k + 1.
        let draws = &mut self.sensor_state[..n];
        gauss::fill_states(draws, 0, a, b);
        gauss::fill_states(draws, gauss::STRIDE, c, spare);
        let (x0, x1, x2) = (&batch.alpha[..n], &batch.theta[..n], &batch.pitch_rate[..n]);
        let (n0, n1, n2) = (&a[..n], &b[..n], &c[..n]);
        let [m0, m1, m2] = &mut self.measured;
        let (m0, m1, m2) = (&mut m0[..n], &mut m1[..n], &mut m2[..n]);
        let (bias, std) = (spec.bias_deg, spec.noise_std_deg);
        // One pass for the three channels and the streams' advance.
        for j in 0..n {
            let on = stepped[j] != 0.0;
            let v0 = measured(x0[j], bias[0], std[0], n0[j] as f64);
            let v1 = measured(x1[j], bias[1], std[1], n1[j] as f64);
            let v2 = measured(x2[j], bias[2], std[2], n2[j] as f64);
            m0[j] = if on { v0 } else { m0[j] };
            m1[j] = if on { v1 } else { m1[j] };
            m2[j] = if on { v2 } else { m2[j] };
            draws[j] = draws[j].wrapping_add(if on { gauss::STRIDE.wrapping_mul(2) } else { 0 });
        }
    }
}
