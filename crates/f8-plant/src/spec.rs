//! Environment specs: `envs/*.toml`, the one source of truth for the plant, the
//! Gymnasium env and the trainer. Unknown keys are rejected and every bad value is
//! named in the error.

use std::path::Path;
use std::sync::Arc;

use nalgebra::Vector3;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::elevator::{Actuator, Elevator};
use crate::model::Model;
use crate::plant::{Plant, PlantState};

mod error;
pub mod limits;
pub mod robust;
pub use error::{cut, Interval, SpecError, QUOTE_MAX_CHARS};
pub use robust::{Drawn, Fault, FaultKind, Sensor, Turbulence, Uncertainty};

/// The optional robustness tables: absent from a spec (and from its serialised form)
/// unless given.
pub const ROBUST_TABLES: [&str; 4] = ["uncertainty", "turbulence", "sensor", "fault"];

/// The specs shipped with the crate (and so inside the Python wheel).
pub const BUILTIN_SPEC_SOURCES: [(&str, &str); 5] = [
    ("F8Stall-v0", include_str!("../../../envs/F8Stall-v0.toml")),
    (
        "F8StallFull-v0",
        include_str!("../../../envs/F8StallFull-v0.toml"),
    ),
    (
        "F8StallLag-v0",
        include_str!("../../../envs/F8StallLag-v0.toml"),
    ),
    (
        "F8StallRobust-v0",
        include_str!("../../../envs/F8StallRobust-v0.toml"),
    ),
    (
        "F8StallFault-v0",
        include_str!("../../../envs/F8StallFault-v0.toml"),
    ),
];

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialState {
    /// `[low, high]`, drawn uniformly.
    #[serde(deserialize_with = "low_high")]
    pub alpha_deg: [f64; 2],
    #[serde(deserialize_with = "low_high")]
    pub theta_deg: [f64; 2],
    #[serde(deserialize_with = "low_high")]
    pub pitch_rate_deg_s: [f64; 2],
}

/// A `[low, high]` pair, exactly two numbers: serde's own `[f64; 2]` would read the
/// first two of a longer list and drop the rest without a word.
fn low_high<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 2], D::Error> {
    let values: Vec<f64> = Deserialize::deserialize(d)?;
    match values[..] {
        [low, high] => Ok([low, high]),
        _ => Err(serde::de::Error::invalid_length(
            values.len(),
            &"a [low, high] pair of numbers",
        )),
    }
}

impl Default for InitialState {
    fn default() -> Self {
        InitialState {
            alpha_deg: [10.0, 35.0],
            theta_deg: [-5.0, 5.0],
            pitch_rate_deg_s: [-5.0, 5.0],
        }
    }
}

/// Magnitudes past which the aircraft has departed: the episode ends.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Divergence {
    pub alpha_deg: f64,
    pub theta_deg: f64,
    pub pitch_rate_deg_s: f64,
}

impl Default for Divergence {
    fn default() -> Self {
        Divergence {
            alpha_deg: 60.0,
            theta_deg: 90.0,
            pitch_rate_deg_s: 200.0,
        }
    }
}

impl Divergence {
    pub fn bounds_rad(&self) -> Vector3<f64> {
        Vector3::new(
            self.alpha_deg.to_radians(),
            self.theta_deg.to_radians(),
            self.pitch_rate_deg_s.to_radians(),
        )
    }

    /// Past a bound, or not a number. Branch-free: the vector env checks thousands
    /// of sub-envs per step.
    #[inline]
    pub fn diverged(&self, state: &PlantState) -> bool {
        let b = self.bounds_rad();
        !((state[0].abs() <= b[0]) & (state[1].abs() <= b[1]) & (state[2].abs() <= b[2]))
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recovery {
    /// Recovered: |alpha|, |theta| (deg) and |q| (deg/s) all within this at the end.
    pub tolerance_deg: f64,
    /// Recovery time: from when on the state stays within this band.
    pub band_deg: f64,
}

impl Default for Recovery {
    fn default() -> Self {
        Recovery {
            tolerance_deg: 0.1,
            band_deg: 1.0,
        }
    }
}

/// What a step pays besides the paper's cost and the divergence penalty: a documented
/// reward variant for learning agents. Every score (J, the envelopes) is still the
/// paper's cost; only the env's reward sees it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Reward {
    /// Weight (1/s) of an L1 term: each control interval also pays
    /// `l1_weight * dt_s * (|alpha| + |theta| + |q|)` (rad, rad/s) at its end. The
    /// quadratic cost fades near trim (a 0.5 deg error costs 1e-5 per second), so an
    /// agent has little reason to remove a small steady bias; the L1 term keeps a
    /// gradient there. 0: the paper's cost alone.
    #[serde(default)]
    pub l1_weight: f64,
    /// Paid (per second: `tolerance_bonus_per_s * dt_s` a control interval) for each
    /// interval that ends inside the recovery tolerance, the strict test's box. The L1
    /// term's pull on a steady pitch offset of a few tenths of a degree is a few
    /// thousandths per second; this prices the last tenths on their own. Tried on PPO
    /// it did not remove that offset (docs/baselines.md). 0: none.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub tolerance_bonus_per_s: f64,
}

// A spec written before the bonus existed keeps its bytes (policy files embed theirs).
fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

fn default_dt() -> f64 {
    0.01
}
fn default_substeps() -> u32 {
    1
}
fn default_action_repeat() -> u32 {
    1
}
fn default_horizon() -> f64 {
    30.0
}
fn default_limit() -> f64 {
    25.0
}
fn default_penalty() -> f64 {
    100.0
}
fn default_actuator() -> Actuator {
    Actuator::Ideal
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvSpec {
    pub id: String,
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub model: Model,
    /// Control interval, s.
    #[serde(default = "default_dt")]
    pub dt_s: f64,
    #[serde(default = "default_substeps")]
    pub substeps: u32,
    /// Control intervals over which one env step holds the agent's command: the agent
    /// decides every [`EnvSpec::decision_interval_s`]. The protocol flies its
    /// controllers through the env, so they decide at this interval too; the trainer
    /// decides every `dt_s`.
    #[serde(default = "default_action_repeat")]
    pub action_repeat: u32,
    #[serde(default = "default_horizon")]
    pub horizon_s: f64,
    #[serde(default = "default_limit")]
    pub elevator_limit_deg: f64,
    /// Added to the cost (subtracted from the return) when the state diverges.
    #[serde(default = "default_penalty")]
    pub divergence_penalty: f64,
    #[serde(default = "default_actuator")]
    pub actuator: Actuator,
    #[serde(default)]
    pub initial_state: InitialState,
    #[serde(default)]
    pub divergence: Divergence,
    #[serde(default)]
    pub recovery: Recovery,
    #[serde(default)]
    pub reward: Reward,
    /// The model's coefficients drawn per episode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<Uncertainty>,
    /// Vertical gusts in the angle of attack the aerodynamics see.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turbulence: Option<Turbulence>,
    /// What the agent measures (the rules score the true state).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor: Option<Sensor>,
    /// The elevator failing from a time on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault: Option<Fault>,
}

impl Default for EnvSpec {
    fn default() -> Self {
        EnvSpec::builtin("F8Stall-v0").expect("the paper's spec is built in")
    }
}

fn within(key: &'static str, value: f64, range: Interval) -> Result<(), SpecError> {
    if range.contains(value) {
        Ok(())
    } else {
        Err(SpecError::OutOfRange { key, value, range })
    }
}

fn range(key: &'static str, r: [f64; 2]) -> Result<(), SpecError> {
    if r[0].is_finite() && r[1].is_finite() && r[0] <= r[1] {
        Ok(())
    } else {
        Err(SpecError::BadRange {
            key,
            low: r[0],
            high: r[1],
        })
    }
}

impl EnvSpec {
    pub fn from_toml_str(text: &str) -> Result<EnvSpec, SpecError> {
        let spec: EnvSpec = toml::from_str(text).map_err(|e| SpecError::Malformed {
            detail: e.to_string(),
        })?;
        spec.validate()?;
        Ok(spec)
    }

    /// A spec from its JSON form (`serde_json::to_string` of an `EnvSpec`), checked as
    /// a file is.
    pub fn from_json_str(text: &str) -> Result<EnvSpec, SpecError> {
        let spec: EnvSpec = serde_json::from_str(text).map_err(|e| SpecError::Malformed {
            detail: format!("JSON: {e}"),
        })?;
        spec.validate()?;
        Ok(spec)
    }

    pub fn from_path(path: &Path) -> Result<EnvSpec, SpecError> {
        let text = std::fs::read_to_string(path).map_err(|e| SpecError::Read {
            path: path.to_owned(),
            source: Arc::new(e),
        })?;
        EnvSpec::from_toml_str(&text).map_err(|e| SpecError::InFile {
            path: path.to_owned(),
            source: Box::new(e),
        })
    }

    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("a spec always serialises")
    }

    pub fn builtin(id: &str) -> Result<EnvSpec, SpecError> {
        let (_, text) = BUILTIN_SPEC_SOURCES
            .iter()
            .find(|(name, _)| *name == id)
            .ok_or_else(|| SpecError::UnknownId {
                id: id.to_owned(),
                known: BUILTIN_SPEC_SOURCES
                    .iter()
                    .map(|(n, _)| (*n).to_owned())
                    .collect(),
            })?;
        EnvSpec::from_toml_str(text)
    }

    pub fn builtin_all() -> Vec<EnvSpec> {
        BUILTIN_SPEC_SOURCES
            .iter()
            .map(|(_, t)| EnvSpec::from_toml_str(t).expect("built-in specs are valid"))
            .collect()
    }

    /// This spec with some top-level keys replaced (a JSON object, as the Python
    /// keyword arguments arrive); the result goes through the same checks as a file.
    /// A table other than `actuator` may be given in part (`{"recovery":
    /// {"band_deg": 2}}` keeps the tolerance); `actuator` is replaced whole, since its
    /// keys depend on its kind. Each key is checked on its own first, so that an error
    /// names the option at fault.
    pub fn with_overrides_json(&self, overrides: &str) -> Result<EnvSpec, SpecError> {
        let patch: serde_json::Value = serde_json::from_str(overrides)
            .map_err(|e| SpecError::malformed_overrides(overrides, &e))?;
        let serde_json::Value::Object(patch) = patch else {
            return Err(SpecError::NotAnObject {
                got: patch.to_string(),
            });
        };
        let base = serde_json::to_value(self).expect("a spec always serialises");
        let mut known: Vec<String> = base
            .as_object()
            .expect("a spec is an object")
            .keys()
            .cloned()
            .collect();
        for table in ROBUST_TABLES {
            if !known.iter().any(|k| k == table) {
                known.push(table.to_owned());
            }
        }
        let apply = |spec: &mut serde_json::Value, key: &str, value: &serde_json::Value| {
            let object = spec.as_object_mut().expect("a spec is an object");
            let slot = object
                .entry(key.to_owned())
                .or_insert(serde_json::Value::Null);
            match (slot, value) {
                (serde_json::Value::Object(table), serde_json::Value::Object(part))
                    if key != "actuator" && key != "fault" =>
                {
                    for (k, v) in part {
                        table.insert(k.clone(), v.clone());
                    }
                }
                (slot, _) => *slot = value.clone(),
            }
        };
        let mut merged = base.clone();
        for (key, value) in &patch {
            if !known.contains(key) {
                return Err(SpecError::UnknownOption {
                    key: key.clone(),
                    known,
                });
            }
            let mut alone = base.clone();
            apply(&mut alone, key, value);
            if let Err(e) = serde_json::from_value::<EnvSpec>(alone) {
                return Err(SpecError::BadOption {
                    key: key.clone(),
                    value: value.to_string(),
                    detail: e.to_string(),
                });
            }
            apply(&mut merged, key, value);
        }
        let spec: EnvSpec = serde_json::from_value(merged).map_err(|e| SpecError::BadOptions {
            options: serde_json::Value::Object(patch).to_string(),
            detail: e.to_string(),
        })?;
        spec.validate()?;
        Ok(spec)
    }

    pub fn validate(&self) -> Result<(), SpecError> {
        if self.id.trim().is_empty() {
            return Err(SpecError::EmptyId {
                id: self.id.clone(),
            });
        }
        within(
            "action_repeat",
            self.action_repeat.into(),
            limits::ACTION_REPEAT,
        )?;
        // Before dt_s's own bound: a horizon shorter than one decision is the fault to
        // name whatever dt_s was meant to be (`dt_s = 1, horizon_s = 0.5` reads as a
        // horizon too short).
        if self.dt_s > 0.0 && self.horizon_s > 0.0 && self.horizon_s < self.decision_interval_s() {
            return Err(SpecError::HorizonTooShort {
                horizon_s: self.horizon_s,
                dt_s: self.dt_s,
                action_repeat: self.action_repeat,
            });
        }
        within("dt_s", self.dt_s, limits::DT_S)?;
        within("horizon_s", self.horizon_s, limits::HORIZON_S)?;
        within("substeps", self.substeps.into(), limits::SUBSTEPS)?;
        let steps = (self.horizon_s / self.dt_s).round();
        if steps > limits::MAX_EPISODE_STEPS as f64 {
            return Err(SpecError::TooManySteps {
                horizon_s: self.horizon_s,
                dt_s: self.dt_s,
                steps,
            });
        }
        within(
            "elevator_limit_deg",
            self.elevator_limit_deg,
            limits::ELEVATOR_LIMIT_DEG,
        )?;
        within(
            "divergence_penalty",
            self.divergence_penalty,
            limits::DIVERGENCE_PENALTY,
        )?;
        if let Actuator::Lag {
            tau_s,
            rate_limit_deg_s,
        } = self.actuator
        {
            within("actuator.tau_s", tau_s, limits::TAU_S)?;
            // RK4 on udot = (c - u) / tau keeps u between its start and the command
            // only for h <= 2.78 tau; beyond it the tail overshoots past the limit.
            let h = self.dt_s / self.substeps as f64;
            if tau_s < 0.5 * h {
                return Err(SpecError::LagTooFast { tau_s, step_s: h });
            }
            if let Some(r) = rate_limit_deg_s {
                within("actuator.rate_limit_deg_s", r, limits::RATE_LIMIT_DEG_S)?;
            }
        }
        within(
            "reward.l1_weight",
            self.reward.l1_weight,
            limits::REWARD_L1_WEIGHT,
        )?;
        within(
            "reward.tolerance_bonus_per_s",
            self.reward.tolerance_bonus_per_s,
            limits::REWARD_TOLERANCE_BONUS_PER_S,
        )?;
        let s = &self.initial_state;
        range("initial_state.alpha_deg", s.alpha_deg)?;
        range("initial_state.theta_deg", s.theta_deg)?;
        range("initial_state.pitch_rate_deg_s", s.pitch_rate_deg_s)?;
        let d = &self.divergence;
        within(
            "divergence.alpha_deg",
            d.alpha_deg,
            limits::DIVERGENCE_ANGLE_DEG,
        )?;
        within(
            "divergence.theta_deg",
            d.theta_deg,
            limits::DIVERGENCE_ANGLE_DEG,
        )?;
        within(
            "divergence.pitch_rate_deg_s",
            d.pitch_rate_deg_s,
            limits::DIVERGENCE_PITCH_RATE_DEG_S,
        )?;
        for (key, r, bound) in [
            ("initial_state.alpha_deg", s.alpha_deg, d.alpha_deg),
            ("initial_state.theta_deg", s.theta_deg, d.theta_deg),
            (
                "initial_state.pitch_rate_deg_s",
                s.pitch_rate_deg_s,
                d.pitch_rate_deg_s,
            ),
        ] {
            if r[0].abs() >= bound || r[1].abs() >= bound {
                return Err(SpecError::ReachesDivergence {
                    key,
                    low: r[0],
                    high: r[1],
                    bound,
                });
            }
        }
        within(
            "recovery.tolerance_deg",
            self.recovery.tolerance_deg,
            limits::RECOVERY_DEG,
        )?;
        within(
            "recovery.band_deg",
            self.recovery.band_deg,
            limits::RECOVERY_DEG,
        )?;
        if let Some(u) = &self.uncertainty {
            u.validate()?;
        }
        if let Some(t) = &self.turbulence {
            t.validate()?;
        }
        if let Some(s) = &self.sensor {
            s.validate()?;
        }
        if let Some(f) = &self.fault {
            f.validate(self.elevator().has_lag())?;
        }
        Ok(())
    }

    /// Some robustness table is given: each episode then draws its plant (and its
    /// gusts and sensor noise) from an episode seed.
    pub fn is_stochastic(&self) -> bool {
        self.uncertainty.is_some()
            || self.turbulence.is_some()
            || self.sensor.is_some()
            || self.fault.is_some()
    }

    pub fn elevator(&self) -> Elevator {
        Elevator {
            limit_rad: self.elevator_limit_deg.to_radians(),
            actuator: self.actuator,
        }
    }

    pub fn plant(&self) -> Plant {
        Plant {
            model: self.model,
            elevator: self.elevator(),
            dt_s: self.dt_s,
            substeps: self.substeps,
        }
    }

    /// How long one env step holds the agent's command, s: `action_repeat` control
    /// intervals.
    pub fn decision_interval_s(&self) -> f64 {
        f64::from(self.action_repeat) * self.dt_s
    }

    /// Control intervals in the horizon (at most [`limits::MAX_EPISODE_STEPS`] in a
    /// valid spec).
    pub fn max_episode_steps(&self) -> usize {
        (self.horizon_s / self.dt_s).round() as usize
    }

    /// Env steps in the horizon: the last one may hold its command over fewer
    /// intervals, so that the episode ends at the horizon in plant time.
    pub fn horizon_steps(&self) -> usize {
        self.max_episode_steps()
            .div_ceil(self.action_repeat.max(1) as usize)
    }

    /// A draw from the initial-state distribution (elevator at neutral).
    pub fn sample_initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> PlantState {
        let s = &self.initial_state;
        let mut draw = |r: [f64; 2]| (r[0] + (r[1] - r[0]) * rng.random::<f64>()).to_radians();
        let x = Vector3::new(
            draw(s.alpha_deg),
            draw(s.theta_deg),
            draw(s.pitch_rate_deg_s),
        );
        self.plant().initial_state(x)
    }
}
