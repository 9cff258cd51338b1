//! Online adaptation: the trained policy keeps learning in flight, by incremental DHP
//! (Zhou, van Kampen and Chu, "Incremental model based online dual heuristic
//! programming"). Each control interval it
//!
//! 1. updates the incremental model `dx(t+1) ~ F dx(t) + G du(t)` by recursive least
//!    squares on the measured transition (`crate::rls`; the prior is the nominal
//!    plant's step Jacobians at trim, prior knowledge the trainer had too, never the
//!    flown plant);
//! 2. takes one critic step towards the DHP target built on `F`, `G`:
//!    `lambda*(x) = dU/dx + (du/dx)^T dU/du + (F + G du/dx)^T lambda(x+)` at the
//!    previous state `x`, `x+` the state measured now;
//! 3. takes one action step towards the Gauss-Newton solution of
//!    `dU/du + G^T lambda(x^+) = 0`, `x^+ = x + F dx + G du` the model's prediction;
//! 4. commands `clip(action(x))`.
//!
//! The steps are normalised (each moves its network's output a fraction of the way to
//! its target), both wait for the model to have seen `warmup_updates` excited
//! samples, and each network's weights stay within a ball of relative radius
//! `max_weight_change` around the trained ones: where adaptation cannot help it can
//! only do little harm. The controller sees only the measured state (the sensors'),
//! and its own commands.

use nalgebra::{Matrix4, Vector4};
use serde::{Deserialize, Serialize};

use f8_plant::{PlantState, StatefulController};

use crate::dhp::{Dynamics, Utility};
use crate::net::{Network, PreparedWeights};
use crate::policy::Policy;
use crate::rls::IncrementalModel;
use crate::train::Problem;

/// The adaptation's parameters (`f8stall.load_policy(path, adapt=True,
/// adaptation={...})` takes the same keys).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptConfig {
    /// RLS forgetting factor per control interval (0.995: a memory of about 200
    /// intervals, 2 s at dt = 0.01 s).
    pub forgetting: f64,
    /// The prior's covariance, `p0 I`: how little the nominal Jacobians are trusted.
    pub initial_covariance: f64,
    /// A transition updates the model, and the networks step, only when its regressor
    /// `[dx, du]` is at least this long (rad, rad/s): below it the sensor noise would
    /// dominate the increments.
    pub excitation: f64,
    /// Excited samples the model takes before the networks move.
    pub warmup_updates: usize,
    /// Fraction of the critic's error to its target removed per interval.
    pub critic_rate: f64,
    /// Fraction of the action network's error to its target removed per interval.
    pub actor_rate: f64,
    /// Each network's weights stay within this fraction of the trained weights' norm
    /// of them.
    pub max_weight_change: f64,
}

impl Default for AdaptConfig {
    fn default() -> Self {
        AdaptConfig {
            forgetting: 0.995,
            initial_covariance: 1e3,
            excitation: 0.01,
            warmup_updates: 10,
            critic_rate: 0.001,
            actor_rate: 0.001,
            max_weight_change: 0.2,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AdaptError {
    #[error("adaptation.{key} = {value}: must be in {range}")]
    OutOfRange {
        key: &'static str,
        value: f64,
        range: &'static str,
    },
    #[error("adaptation: {0}")]
    Parse(String),
}

impl AdaptConfig {
    pub fn validate(&self) -> Result<(), AdaptError> {
        let checks: [(&'static str, f64, bool, &'static str); 6] = [
            (
                "forgetting",
                self.forgetting,
                self.forgetting > 0.5 && self.forgetting <= 1.0,
                "(0.5, 1]",
            ),
            (
                "initial_covariance",
                self.initial_covariance,
                self.initial_covariance > 0.0 && self.initial_covariance <= 1e12,
                "(0, 1e12]",
            ),
            (
                "excitation",
                self.excitation,
                (0.0..=1.0).contains(&self.excitation),
                "[0, 1]",
            ),
            (
                "critic_rate",
                self.critic_rate,
                (0.0..=1.0).contains(&self.critic_rate),
                "[0, 1]",
            ),
            (
                "actor_rate",
                self.actor_rate,
                (0.0..=1.0).contains(&self.actor_rate),
                "[0, 1]",
            ),
            (
                "max_weight_change",
                self.max_weight_change,
                (0.0..=10.0).contains(&self.max_weight_change),
                "[0, 10]",
            ),
        ];
        for (key, value, ok, range) in checks {
            if !ok {
                return Err(AdaptError::OutOfRange { key, value, range });
            }
        }
        if self.warmup_updates > 1_000_000 {
            return Err(AdaptError::OutOfRange {
                key: "warmup_updates",
                value: self.warmup_updates as f64,
                range: "0..=1000000",
            });
        }
        Ok(())
    }

    /// A JSON object of some of the keys (the others at their defaults); an unknown
    /// key or a bad value is an error naming it.
    pub fn from_json(text: &str) -> Result<AdaptConfig, AdaptError> {
        let c: AdaptConfig =
            serde_json::from_str(text).map_err(|e| AdaptError::Parse(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }
}

/// A network being adapted: its weights, their trained values, and the prepared form
/// the evaluations use (prepared again after each step).
#[derive(Debug, Clone, PartialEq)]
struct Adapted {
    trained: Network,
    trained_norm: f64,
    prepared: PreparedWeights,
}

impl Adapted {
    fn new(net: &Network) -> Adapted {
        Adapted {
            trained_norm: norm(&net.weights),
            prepared: net.prepare_weights(),
            trained: net.clone(),
        }
    }

    fn forward(&self, x: &[f64]) -> Vec<f64> {
        self.prepared.prepared.forward(x)
    }

    fn forward_with_input_jacobian(&self, x: &[f64]) -> (Vec<f64>, Vec<f64>) {
        self.prepared.prepared.forward_with_input_jacobian(x)
    }

    /// One normalised least-squares step at `x`: the outputs move towards `target`
    /// by about `rate` of the error, the weights stay in the trust ball.
    fn step(&mut self, x: &[f64], target: &[f64], rate: f64, max_change: f64) {
        let (y, jac) = self.prepared.forward_with_weight_jacobian(x);
        let p = self.trained.parameters();
        let scale = rate / (1e-12 + jac.iter().map(|v| v * v).sum::<f64>());
        let mut weights = self.prepared.prepared.network().weights.clone();
        for (k, (y, t)) in y.iter().zip(target).enumerate() {
            let e = t - y;
            for (w, j) in weights.iter_mut().zip(&jac[k * p..(k + 1) * p]) {
                *w += scale * e * j;
            }
        }
        let radius = max_change * self.trained_norm;
        let drift: Vec<f64> = weights
            .iter()
            .zip(&self.trained.weights)
            .map(|(w, w0)| w - w0)
            .collect();
        let d = norm(&drift);
        if d > radius {
            for ((w, w0), d_i) in weights.iter_mut().zip(&self.trained.weights).zip(&drift) {
                *w = w0 + d_i * radius / d;
            }
        }
        let mut net = self.trained.clone();
        net.weights = weights;
        self.prepared = net.prepare_weights();
    }

    fn reset(&mut self) {
        self.prepared = self.trained.prepare_weights();
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|w| w * w).sum::<f64>().sqrt()
}

/// What the controller remembers of the last interval.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Last {
    x: Vector4<f64>,
    u: f64,
    du_dx: Vector4<f64>,
    /// `x - x_before`, `u - u_before` (`None` at the episode's first interval).
    increment: Option<(Vector4<f64>, f64)>,
}

/// The trained policy adapting online (module docs): an `f8_plant::StatefulController`
/// whose `reset` returns it to the trained networks and the prior model.
#[derive(Debug, Clone, PartialEq)]
pub struct AdaptingPolicy {
    config: AdaptConfig,
    n: usize,
    limit_rad: f64,
    utility: Utility,
    prior: IncrementalModel,
    model: IncrementalModel,
    action: Adapted,
    critic: Adapted,
    last: Option<Last>,
    /// Action and critic steps taken since the reset.
    steps: usize,
}

impl AdaptingPolicy {
    pub fn new(policy: &Policy, config: AdaptConfig) -> Result<AdaptingPolicy, AdaptError> {
        config.validate()?;
        let file = policy.file();
        let problem = Problem::new(&file.spec, &file.config);
        let n = problem.state_dim();
        let trim = problem.dynamics.transition(&PlantState::zeros(), 0.0);
        let prior = IncrementalModel::new(
            n,
            &trim.dfdx,
            &trim.dfdu,
            config.initial_covariance,
            config.forgetting,
        );
        Ok(AdaptingPolicy {
            config,
            n,
            limit_rad: problem.dynamics.limit_rad(),
            utility: problem.utility,
            model: prior.clone(),
            prior,
            action: Adapted::new(&file.action),
            critic: Adapted::new(&file.critic),
            last: None,
            steps: 0,
        })
    }

    pub fn config(&self) -> &AdaptConfig {
        &self.config
    }

    /// The incremental model as it stands.
    pub fn model(&self) -> &IncrementalModel {
        &self.model
    }

    /// Action and critic steps taken since the last reset.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The action network's weights as they stand.
    pub fn action_weights(&self) -> &[f64] {
        &self.action.prepared.prepared.network().weights
    }

    fn masked(&self, state: &PlantState) -> Vector4<f64> {
        let mut x = Vector4::zeros();
        x.rows_mut(0, self.n).copy_from(&state.rows(0, self.n));
        x
    }

    fn costate(&self, x: &Vector4<f64>) -> Vector4<f64> {
        let mut l = Vector4::zeros();
        let y = self.critic.forward(&x.as_slice()[..self.n]);
        l.rows_mut(0, self.n).copy_from_slice(&y);
        l
    }

    fn costate_jacobian(&self, x: &Vector4<f64>) -> (Vector4<f64>, Matrix4<f64>) {
        let n = self.n;
        let (y, jac) = self.critic.forward_with_input_jacobian(&x.as_slice()[..n]);
        let mut l = Vector4::zeros();
        let mut j = Matrix4::zeros();
        for r in 0..n {
            l[r] = y[r];
            for c in 0..n {
                j[(r, c)] = jac[r * n + c];
            }
        }
        (l, j)
    }

    /// The command (clipped) and `du/dx` (zero where the clip holds).
    fn policy(&self, x: &Vector4<f64>) -> (f64, f64, Vector4<f64>) {
        let (y, jac) = self
            .action
            .forward_with_input_jacobian(&x.as_slice()[..self.n]);
        let v = y[0];
        let mut g = Vector4::zeros();
        if v.abs() < self.limit_rad {
            g.rows_mut(0, self.n).copy_from_slice(&jac);
        }
        (v, v.clamp(-self.limit_rad, self.limit_rad), g)
    }

    /// The critic's step at the last state, its target bootstrapped from `x` (now).
    fn critic_step(&mut self, last: &Last, x: &Vector4<f64>) {
        let (f, g) = (self.model.f(), self.model.g());
        let lambda_next = self.costate(x);
        let closed = f + g * last.du_dx.transpose();
        let target = self.utility.dx(&last.x)
            + last.du_dx * self.utility.du(last.u)
            + closed.transpose() * lambda_next;
        self.critic.step(
            &last.x.as_slice()[..self.n],
            &target.as_slice()[..self.n],
            self.config.critic_rate,
            self.config.max_weight_change,
        );
    }

    /// The action network's step at `x`, `dx = x - last.x`.
    fn action_step(&mut self, last: &Last, x: &Vector4<f64>) {
        let (f, g) = (self.model.f(), self.model.g());
        let (v, u, _) = self.policy(x);
        let predicted = x + f * (x - last.x) + g * (u - last.u);
        let (lambda, jac) = self.costate_jacobian(&predicted);
        let rdt = self.utility.r * self.utility.dt_s;
        let slope = self.utility.du(u) + g.dot(&lambda);
        let sym = (jac + jac.transpose()) * 0.5;
        let curvature = rdt + g.dot(&(sym * g)).max(0.0);
        let target = u - slope / curvature;
        let limit = self.limit_rad;
        // Pushed further against the limit it already holds: nothing to learn.
        if v.abs() >= limit && target.abs() >= limit && v.signum() == target.signum() {
            return;
        }
        self.action.step(
            &x.as_slice()[..self.n],
            &[target.clamp(-limit, limit)],
            self.config.actor_rate,
            self.config.max_weight_change,
        );
    }
}

impl StatefulController for AdaptingPolicy {
    fn name(&self) -> &str {
        "adaptive critic (online)"
    }

    fn reset(&mut self) {
        self.model = self.prior.clone();
        self.action.reset();
        self.critic.reset();
        self.last = None;
        self.steps = 0;
    }

    fn command(&mut self, measured: &PlantState) -> f64 {
        let x = self.masked(measured);
        let mut increment = None;
        if let Some(last) = self.last {
            let dx = x - last.x;
            let mut excited = false;
            if let Some((dx_before, du_before)) = last.increment {
                let excitation = (dx_before.norm_squared() + du_before * du_before).sqrt();
                excited = excitation >= self.config.excitation;
                if excited {
                    self.model.update(&dx_before, du_before, &dx);
                }
            }
            // Near trim the measured increments are the sensors' noise: the networks
            // learn only from the transitions the model learns from.
            if excited && self.model.updates() >= self.config.warmup_updates {
                self.critic_step(&last, &x);
                self.action_step(&last, &x);
                self.steps += 1;
            }
            increment = Some(dx);
        }
        let (_, u, du_dx) = self.policy(&x);
        self.last = Some(Last {
            x,
            u,
            du_dx,
            increment: increment.map(|dx| (dx, u - self.last.map_or(0.0, |l| l.u))),
        });
        u
    }
}
