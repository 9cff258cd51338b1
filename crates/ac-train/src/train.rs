//! The training loop: LQR pre-training, then the paper's cycle (hold the critic, fit
//! the action network to the action targets; hold the action network, fit the critic
//! to the costate targets) until neither changes or the cycles run out.
//!
//! Every cycle draws from its own random stream (`seed`, stream = cycle), and the
//! networks and history are the whole state carried between cycles, so a run resumed
//! from a checkpoint ends bit for bit where an uninterrupted one does.
//!
//! On a spec with `[uncertainty]` every trajectory of a cycle flies its own drawn plant
//! ([`crate::drawn`]); the pre-training (the nominal LQR solution) and the progress
//! envelope stay on the nominal plant.

use nalgebra::{DMatrix, Matrix4, Vector4};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use f8_plant::cost::{Q_WEIGHT, R_WEIGHT};
use f8_plant::envelope::{envelope, EnvelopeOptions};
use f8_plant::lqr::dlqr;
use f8_plant::{EnvSpec, PlantState};

use crate::config::{ConfigError, Keep, TrainConfig};
use crate::dhp::{
    action_target, costate_targets, policy, rollout, ActionLaw, ActionSearch, Costate, Dynamics,
    LinearAction, LinearCostate, PlantDynamics, Rollout, Utility,
};
use crate::drawn::{nominal_spec, TrainingPlants};
use crate::fit::{fit, Dataset};
use crate::laws::{ActionNet, CriticNet};
use crate::net::{Network, Origin};
use crate::policy::{
    BestCycle, CycleRecord, FormatError, KeptNetworks, Policy, PolicyFile, PretrainRecord,
    TrainingState, SCHEMA, SCHEMA_VERSION,
};

/// A spec or configuration a training cannot start from.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("env spec: {0}")]
    Spec(#[source] f8_plant::SpecError),
    #[error("training config: {0}")]
    Config(#[source] ConfigError),
    /// Memory that follows from the spec and the config, refused before it is asked for.
    #[error("{what} = {value} with this spec and config: at most {max} ({hint})")]
    TooLarge {
        what: &'static str,
        value: u128,
        max: u128,
        hint: &'static str,
    },
}

/// Control steps of one training trajectory, at most.
pub const MAX_ROLLOUT_STEPS: u128 = 1_000_000;
/// Entries of a fit's Jacobian (samples x outputs x weights), at most: 2^25 f64 is
/// 256 MiB; the defaults need about 0.75 M.
pub const MAX_JACOBIAN_ENTRIES: u128 = 1 << 25;

/// The sizes that a spec and config imply, checked before anything is allocated.
pub fn check_sizes(spec: &EnvSpec, config: &TrainConfig) -> Result<(), TrainError> {
    let at_most = |what, value, max, hint| {
        if value <= max {
            Ok(())
        } else {
            Err(TrainError::TooLarge {
                what,
                value,
                max,
                hint,
            })
        }
    };
    let s = &config.sampling;
    let steps = |t: f64| (t / spec.dt_s).round() as u128;
    let rollout = steps(s.rollout_s);
    at_most(
        "sampling.rollout_s / dt_s",
        rollout,
        MAX_ROLLOUT_STEPS,
        "a shorter rollout_s or a longer dt_s",
    )?;
    let per_trajectory = rollout
        .min(steps(s.sample_until_s).max(1))
        .div_ceil(s.sample_every_steps as u128);
    let samples = s.trajectories as u128 * per_trajectory;
    let n = spec.plant().state_dim();
    let [a1, a2] = config.network.action_hidden;
    let [c1, c2] = config.network.critic_hidden;
    let weights = |sizes| Network::parameter_count(sizes) as u128;
    let entries =
        (samples * weights([n, a1, a2, 1])).max(samples * n as u128 * weights([n, c1, c2, n]));
    at_most(
        "training samples x outputs x weights",
        entries,
        MAX_JACOBIAN_ENTRIES,
        "fewer sampling.trajectories, a larger sample_every_steps or smaller networks",
    )
}

/// Input scales of the networks, `[alpha, theta, q, elevator / limit]`: the sizes the
/// states reach in a recovery from the stall region (rad, rad, rad/s).
const INPUT_SCALE: [f64; 3] = [0.5, 0.5, 1.0];

/// The discrete problem the networks are trained on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Problem {
    pub dynamics: PlantDynamics,
    pub utility: Utility,
}

impl Problem {
    /// `U = 1/2 (x^T Q x + R u^2) dt` on the interval's start (rectangle rule). With the
    /// lag the deflection is a state and carries R, as in the plant's cost; the command
    /// carries `lag_command_weight * R`.
    pub fn new(spec: &EnvSpec, config: &TrainConfig) -> Problem {
        let plant = spec.plant();
        let lag = plant.elevator.has_lag();
        let q = if lag {
            Vector4::new(Q_WEIGHT, Q_WEIGHT, Q_WEIGHT, R_WEIGHT)
        } else {
            Vector4::new(Q_WEIGHT, Q_WEIGHT, Q_WEIGHT, 0.0)
        };
        let r = if lag {
            config.dhp.lag_command_weight * R_WEIGHT
        } else {
            R_WEIGHT
        };
        Problem {
            dynamics: PlantDynamics {
                plant,
                straight_through: config.dhp.lag_straight_through,
                coefficients: None,
            },
            utility: Utility {
                q,
                r,
                dt_s: spec.dt_s,
            },
        }
    }

    pub fn state_dim(&self) -> usize {
        self.dynamics.state_dim()
    }

    /// `(P_d, K_d)` of the discrete Riccati equation of the RK4 map linearised at trim
    /// with `Q dt`, `R dt`: `lambda = P_d x`, `u = -K_d x`.
    pub fn lqr(&self) -> (Matrix4<f64>, Vector4<f64>) {
        let n = self.state_dim();
        let t = self.dynamics.transition(&PlantState::zeros(), 0.0);
        let a = DMatrix::from_fn(n, n, |i, j| t.dfdx[(i, j)]);
        let b = DMatrix::from_fn(n, 1, |i, _| t.dfdu[i]);
        let q = DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                self.utility.q[i] * self.utility.dt_s
            } else {
                0.0
            }
        });
        let r = DMatrix::from_element(1, 1, self.utility.r * self.utility.dt_s);
        let (k, p) = dlqr(&a, &b, &q, &r).expect("the linearised F-8 is stabilisable");
        let mut pm = Matrix4::zeros();
        let mut kv = Vector4::zeros();
        for i in 0..n {
            kv[i] = k[(0, i)];
            for j in 0..n {
                pm[(i, j)] = p[(i, j)];
            }
        }
        (pm, kv)
    }
}

fn cycle_rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

pub struct Trainer {
    pub spec: EnvSpec,
    pub config: TrainConfig,
    pub seed: u64,
    pub problem: Problem,
    pub action: Network,
    pub critic: Network,
    pub training: TrainingState,
}

impl Trainer {
    /// Fresh networks, pre-trained on the LQR solution so that the first policy is
    /// admissible.
    pub fn new(spec: &EnvSpec, config: &TrainConfig, seed: u64) -> Result<Trainer, TrainError> {
        spec.validate().map_err(TrainError::Spec)?;
        config.validate().map_err(TrainError::Config)?;
        check_sizes(spec, config)?;
        let problem = Problem::new(spec, config);
        let n = problem.state_dim();
        let limit = problem.dynamics.limit_rad();
        let mut input_scale = INPUT_SCALE.to_vec();
        if n == 4 {
            input_scale.push(limit);
        }
        let (p, k) = problem.lqr();
        // Costate scale: |P x| for x at the input scales.
        let critic_scale = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| (p[(i, j)] * input_scale[j]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .collect();
        let mut rng = cycle_rng(seed, 0);
        let [a1, a2] = config.network.action_hidden;
        let [c1, c2] = config.network.critic_hidden;
        // Both networks carry the discrete LQR solution as their fixed linear term and are
        // flat at trim: near trim the policy is the optimal -K_d x whatever the fits do.
        let mut action = Network::new(
            [n, a1, a2, 1],
            input_scale.clone(),
            vec![limit],
            Origin::Flat,
            1.0,
            &mut rng,
        );
        action.linear = (0..n).map(|j| -k[j]).collect();
        let mut critic = Network::new(
            [n, c1, c2, n],
            input_scale,
            critic_scale,
            Origin::Flat,
            1.0,
            &mut rng,
        );
        critic.linear = (0..n * n).map(|i| p[(i / n, i % n)]).collect();

        let mut trainer = Trainer {
            spec: spec.clone(),
            config: *config,
            seed,
            problem,
            action: action.clone(),
            critic: critic.clone(),
            training: TrainingState {
                cycles_done: 0,
                complete: false,
                pretrain: PretrainRecord {
                    action_fit: 0.0,
                    critic_fit: 0.0,
                    envelope_deg: 0.0,
                },
                history: vec![],
                best: None,
            },
        };
        let lqr_action = LinearAction(k);
        let lqr_critic = LinearCostate(p);
        // The LQR law's own envelope bounds the first sampling range.
        trainer.training.pretrain.envelope_deg = envelope(
            &nominal_spec(&trainer.spec),
            &f8_plant::Linear { gain: k },
            &trainer.envelope_options(),
        )
        .alpha0_deg;
        let starts = trainer.initial_states(&mut rng);
        let overshoot = config.dhp.target_overshoot * limit;
        let mut action_data = Dataset::new(n, 1);
        let mut critic_data = Dataset::new(n, n);
        for x0 in &starts {
            let r = trainer.fly(&trainer.problem.dynamics, &lqr_action, x0);
            for x in trainer.sampled(&r) {
                let v = lqr_action.preclip(x).clamp(-overshoot, overshoot);
                action_data.push(&x.as_slice()[..n], &[v]);
                critic_data.push(&x.as_slice()[..n], &lqr_critic.costate(x).as_slice()[..n]);
            }
        }
        let a = fit(&mut action, &action_data, &config.action_fit, &mut rng);
        let c = fit(&mut critic, &critic_data, &config.critic_fit, &mut rng);
        trainer.action = action;
        trainer.critic = critic;
        trainer.training.pretrain = PretrainRecord {
            action_fit: a.rms_after,
            critic_fit: c.rms_after,
            envelope_deg: trainer.coarse_envelope(),
        };
        Ok(trainer)
    }

    /// Continue from a checkpoint (whose sizes [`check_sizes`] has seen: a file may
    /// name any).
    pub fn from_file(file: PolicyFile) -> Result<Trainer, FormatError> {
        file.validate()?;
        Ok(Trainer {
            problem: Problem::new(&file.spec, &file.config),
            spec: file.spec,
            config: file.config,
            seed: file.seed,
            action: file.action,
            critic: file.critic,
            training: file.training,
        })
    }

    pub fn to_file(&self) -> PolicyFile {
        PolicyFile {
            schema: SCHEMA.into(),
            schema_version: SCHEMA_VERSION,
            spec: self.spec.clone(),
            seed: self.seed,
            config: self.config,
            action: self.action.clone(),
            critic: self.critic.clone(),
            training: self.training.clone(),
        }
    }

    pub fn policy(&self) -> Policy {
        Policy::from_file(self.to_file()).expect("the trainer's own state is consistent")
    }

    pub fn is_complete(&self) -> bool {
        self.training.complete
    }

    /// Stratified initial alpha over the training range; theta and q uniform over the
    /// spec's ranges; the elevator at neutral.
    fn initial_states(&self, rng: &mut ChaCha8Rng) -> Vec<PlantState> {
        let s = &self.spec.initial_state;
        let (lo, hi) = self.alpha0_range_deg();
        let m = self.config.sampling.trajectories;
        let mut draw = |r: [f64; 2]| r[0] + (r[1] - r[0]) * rng.random::<f64>();
        (0..m)
            .map(|i| {
                let alpha = lo + (hi - lo) * (i as f64 + draw([0.0, 1.0])) / m as f64;
                let theta = draw(s.theta_deg);
                let q = draw(s.pitch_rate_deg_s);
                PlantState::new(alpha.to_radians(), theta.to_radians(), q.to_radians(), 0.0)
            })
            .collect()
    }

    /// The initial alpha range of the next cycle, deg: up to the envelope so far plus
    /// the margin (continuation), at most up to `alpha0_max_deg`.
    pub fn alpha0_range_deg(&self) -> (f64, f64) {
        let sampling = &self.config.sampling;
        let lo = self.spec.initial_state.alpha_deg[0];
        let mut hi = self.spec.initial_state.alpha_deg[1].max(sampling.alpha0_max_deg);
        let reached = match self.training.history.last() {
            Some(r) => r.envelope_deg,
            None => Some(self.training.pretrain.envelope_deg),
        };
        if let (true, Some(e)) = (sampling.envelope_margin_deg > 0.0, reached) {
            hi = hi.min(e + sampling.envelope_margin_deg);
        }
        (lo, hi.max(lo))
    }

    /// Trajectories are cut where |alpha| passes the top of the initial range by
    /// `domain_margin_deg`, or `domain_alpha_deg`: the critic knows nothing beyond.
    fn alpha_bound_rad(&self) -> f64 {
        let sampling = &self.config.sampling;
        (self.alpha0_range_deg().1 + sampling.domain_margin_deg)
            .min(sampling.domain_alpha_deg)
            .to_radians()
    }

    fn fly<A: ActionLaw + ?Sized>(
        &self,
        dynamics: &PlantDynamics,
        action: &A,
        x0: &PlantState,
    ) -> Rollout {
        let steps = (self.config.sampling.rollout_s / self.spec.dt_s).round() as usize;
        let bound = self.alpha_bound_rad();
        let divergence = self.spec.divergence;
        rollout(dynamics, action, x0, steps, |x| {
            x[0].abs() > bound || divergence.diverged(x)
        })
    }

    /// The training states of a rollout: every `sample_every_steps`-th visited state.
    fn sampled<'r>(&self, r: &'r Rollout) -> impl Iterator<Item = &'r PlantState> {
        let every = self.config.sampling.sample_every_steps;
        r.states[..self.sampled_len(r)].iter().step_by(every)
    }

    fn sampled_len(&self, r: &Rollout) -> usize {
        let until = (self.config.sampling.sample_until_s / self.spec.dt_s).round() as usize;
        r.commands.len().min(until.max(1))
    }

    fn recoverable(&self, r: &Rollout) -> bool {
        let tol = self.config.sampling.recovered_within_deg.to_radians();
        let last = r.states.last().expect("a rollout has its initial state");
        !r.stopped && (0..3).all(|i| last[i].abs() <= tol)
    }

    /// One cycle of the paper; on a spec with `[uncertainty]` each trajectory on its
    /// own drawn plant ([`TrainingPlants`]).
    pub fn run_cycle(&mut self) -> CycleRecord {
        let plants = TrainingPlants::of(&self.spec, self.seed);
        self.run_cycle_with(plants.as_ref())
    }

    /// One cycle, the trajectories on `plants`' draws (`None`: the nominal plant).
    pub fn run_cycle_with(&mut self, plants: Option<&TrainingPlants>) -> CycleRecord {
        let cycle = self.training.cycles_done + 1;
        let mut rng = cycle_rng(self.seed, cycle as u64);
        let n = self.problem.state_dim();
        let limit = self.problem.dynamics.limit_rad();
        let dhp = self.config.dhp;
        let starts = self.initial_states(&mut rng);
        let nominal = self.problem.dynamics;
        let dynamics: Vec<PlantDynamics> = match plants {
            None => vec![nominal; starts.len()],
            Some(p) => p
                .cycle(cycle, starts.len())
                .into_iter()
                .map(|c| PlantDynamics {
                    coefficients: Some(c),
                    ..nominal
                })
                .collect(),
        };
        let search = ActionSearch {
            grid_points: dhp.action_grid_points,
            iterations: dhp.action_iterations,
            overshoot: dhp.target_overshoot,
        };

        // Hold the critic, fit the action network on u*.
        let mut action_data = Dataset::new(n, 1);
        let mut action_sq = 0.0;
        {
            let action = ActionNet::new(&self.action);
            let critic = CriticNet::new(&self.critic);
            for (x0, plant) in starts.iter().zip(&dynamics) {
                let r = self.fly(plant, &action, x0);
                for x in self.sampled(&r) {
                    let (u, _) = policy(&action, x, limit);
                    let t = action_target(plant, &self.problem.utility, &critic, x, u, &search);
                    action_sq += (action.preclip(x) - t.preclip).powi(2);
                    action_data.push(&x.as_slice()[..n], &[t.preclip]);
                }
            }
        }
        let action_fit = fit(
            &mut self.action,
            &action_data,
            &self.config.action_fit,
            &mut rng,
        );

        // Hold the action network, fit the critic on lambda* over recoverable trajectories.
        let mut critic_data = Dataset::new(n, n);
        let (mut diff_sq, mut target_sq) = (0.0, 0.0);
        let mut recoverable = 0usize;
        {
            let action = ActionNet::new(&self.action);
            let critic = CriticNet::new(&self.critic);
            for (x0, plant) in starts.iter().zip(&dynamics) {
                let r = self.fly(plant, &action, x0);
                if !self.recoverable(&r) {
                    continue;
                }
                recoverable += 1;
                let targets = costate_targets(&r, &self.problem.utility, &critic, dhp.trace_decay);
                let every = self.config.sampling.sample_every_steps;
                let len = self.sampled_len(&r);
                for (x, t) in r.states[..len].iter().zip(&targets).step_by(every) {
                    diff_sq += (critic.costate(x) - t).norm_squared();
                    target_sq += t.norm_squared();
                    critic_data.push(&x.as_slice()[..n], &t.as_slice()[..n]);
                }
            }
        }
        let critic_fit = fit(
            &mut self.critic,
            &critic_data,
            &self.config.critic_fit,
            &mut rng,
        );

        let envelope_deg =
            (self.config.progress.envelope_step_deg > 0.0).then(|| self.coarse_envelope());
        let samples = action_data.len().max(1) as f64;
        let record = CycleRecord {
            cycle,
            action_residual_deg: (action_sq / samples).sqrt().to_degrees(),
            action_fit_deg: (action_fit.rms_after * limit).to_degrees(),
            critic_residual: (diff_sq / target_sq.max(1e-300)).sqrt(),
            critic_fit: critic_fit.rms_after,
            recoverable_fraction: recoverable as f64 / starts.len() as f64,
            envelope_deg,
        };
        self.training.history.push(record);
        self.training.cycles_done = cycle;
        if dhp.keep == Keep::Best {
            self.remember_if_best(&record);
        }
        let converged = record.action_residual_deg < dhp.action_tolerance_deg
            && record.critic_residual < dhp.critic_tolerance;
        self.training.complete = converged || cycle >= dhp.cycles;
        if self.training.complete {
            self.return_best();
        }
        record
    }

    /// `dhp.keep = "best"`: the networks of a cycle whose progress envelope is at least
    /// the best so far (a tie goes to the later cycle, trained longer) are kept; the
    /// training itself goes on from the current ones.
    fn remember_if_best(&mut self, record: &CycleRecord) {
        let envelope_deg = record
            .envelope_deg
            .expect("dhp.keep = \"best\" is validated to have the progress scan");
        if self
            .training
            .best
            .as_ref()
            .is_some_and(|b| envelope_deg < b.envelope_deg)
        {
            return;
        }
        self.training.best = Some(BestCycle {
            cycle: record.cycle,
            envelope_deg,
            networks: Some(KeptNetworks {
                action: self.action.clone(),
                critic: self.critic.clone(),
            }),
        });
    }

    /// At the end of a run, the kept networks become the policy's.
    fn return_best(&mut self) {
        if let Some(kept) = self.training.best.as_mut().and_then(|b| b.networks.take()) {
            self.action = kept.action;
            self.critic = kept.critic;
        }
    }

    /// The envelope of the current policy on the progress grid, on the nominal plant.
    pub fn coarse_envelope(&self) -> f64 {
        envelope(
            &nominal_spec(&self.spec),
            &self.policy(),
            &self.envelope_options(),
        )
        .alpha0_deg
    }

    fn envelope_options(&self) -> EnvelopeOptions {
        let step = self.config.progress.envelope_step_deg.max(0.25);
        EnvelopeOptions {
            max_alpha0_deg: 45.0,
            scan_step_deg: step,
            resolution_deg: step / 4.0,
            ..EnvelopeOptions::default()
        }
    }

    /// Cycles until complete; `on_cycle` sees the trainer after each.
    pub fn train(&mut self, mut on_cycle: impl FnMut(&Trainer, &CycleRecord)) {
        let result = self.try_train(|t, r| {
            on_cycle(t, r);
            Ok::<(), std::convert::Infallible>(())
        });
        match result {
            Ok(()) => {}
            Err(never) => match never {},
        }
    }

    /// Cycles until complete or until `on_cycle` (which checkpoints) fails: a run that
    /// cannot save its progress stops at once instead of training on for nothing.
    pub fn try_train<E>(
        &mut self,
        mut on_cycle: impl FnMut(&Trainer, &CycleRecord) -> Result<(), E>,
    ) -> Result<(), E> {
        while !self.training.complete {
            let record = self.run_cycle();
            on_cycle(self, &record)?;
        }
        Ok(())
    }
}
