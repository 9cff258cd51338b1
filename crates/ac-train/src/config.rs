//! The training configuration: TOML, unknown keys rejected, every value defaulted
//! (`configs/ac-train.toml` lists them all with their meaning).

use std::fmt;
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::fit::{FitConfig, Optimizer};
use crate::store::read_to_string_bounded;

/// A config (or env spec) file is read up to this size; the documented one is 6 KiB.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;
use crate::quote;

/// `[T; N]` from exactly N elements: serde's own fixed-size arrays take the first N
/// of a longer TOML array and drop the rest without a word.
macro_rules! exact_array {
    ($name:ident, $n:literal, $key:literal) => {
        fn $name<'de, D, T>(d: D) -> Result<[T; $n], D::Error>
        where
            D: serde::Deserializer<'de>,
            T: Deserialize<'de>,
        {
            let v = Vec::<T>::deserialize(d)?;
            let len = v.len();
            v.try_into().map_err(|_| {
                serde::de::Error::invalid_length(
                    len,
                    &concat!("exactly ", $n, " elements for ", $key),
                )
            })
        }
    };
}

exact_array!(action_hidden, 2, "network.action_hidden");
exact_array!(critic_hidden, 2, "network.critic_hidden");

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkConfig {
    /// Hidden layer widths of the action network (the paper: 4, 4).
    #[serde(deserialize_with = "action_hidden")]
    pub action_hidden: [usize; 2],
    /// Hidden layer widths of the critic (the paper: 6, 6; 8, 8 by default: with 6, 6
    /// the critic's fit stalls in a local minimum for some seeds, see the README).
    #[serde(deserialize_with = "critic_hidden")]
    pub critic_hidden: [usize; 2],
}

impl Default for NetworkConfig {
    fn default() -> Self {
        NetworkConfig {
            action_hidden: [4, 4],
            critic_hidden: [8, 8],
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SamplingConfig {
    /// Trajectories flown per cycle (and for the LQR pre-training).
    pub trajectories: usize,
    /// Initial alpha is drawn (stratified) from the spec's lower bound up to the larger
    /// of the spec's upper bound and this, deg: the stall region up to the physical limit.
    pub alpha0_max_deg: f64,
    /// Continuation: initial alpha is drawn only up to the envelope of the policy so far
    /// plus this, deg, so that the critic extrapolates only a little beyond the states
    /// it was fitted on (0: always the full range).
    pub envelope_margin_deg: f64,
    /// Length of each training trajectory, s.
    pub rollout_s: f64,
    /// Every this many control intervals a visited state becomes a training state ...
    pub sample_every_steps: usize,
    /// ... up to this time into the trajectory, s (the rest, near trim, still carries the
    /// costate back to the sampled states).
    pub sample_until_s: f64,
    /// A trajectory is cut where |alpha| passes the top of the cycle's initial range by
    /// this, deg ...
    pub domain_margin_deg: f64,
    /// ... or this bound, deg: neither network learns from departed states, where the
    /// critic could only extrapolate.
    pub domain_alpha_deg: f64,
    /// A trajectory is recoverable (its states give critic targets) when it ends with
    /// |alpha|, |theta| (deg) and |q| (deg/s) within this and never left the domain.
    pub recovered_within_deg: f64,
}

impl Default for SamplingConfig {
    fn default() -> Self {
        SamplingConfig {
            trajectories: 48,
            alpha0_max_deg: 38.5,
            envelope_margin_deg: 3.0,
            rollout_s: 8.0,
            sample_every_steps: 10,
            sample_until_s: 4.0,
            domain_margin_deg: 2.0,
            domain_alpha_deg: 42.0,
            recovered_within_deg: 1.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DhpConfig {
    /// Training cycles (action fit, then critic fit) at most.
    pub cycles: usize,
    /// Converged (training stops early) when the action targets are within this of the
    /// held action network (RMS, deg) ...
    pub action_tolerance_deg: f64,
    /// ... and the critic targets within this of the held critic (RMS, relative).
    pub critic_tolerance: f64,
    /// beta of DHP(beta): 0 is the paper's one-step critic target, 1 the held policy's
    /// exact costate along each trajectory (same fixed point, faster propagation).
    pub trace_decay: f64,
    /// Grid over [-limit, limit] on which the action target's objective is compared
    /// before the Gauss-Newton refinement (it need not be convex in u); below 2: none.
    pub action_grid_points: usize,
    /// Gauss-Newton iterations of the action target per state (x+ depends on u).
    pub action_iterations: usize,
    /// Beyond the elevator limit the action target is kept up to this multiple of it
    /// (the policy clips; the sign past the limit is what carries the optimality).
    pub target_overshoot: f64,
    /// With the actuator lag: weight of the command in U, relative to R (the plant's
    /// cost weighs the actual deflection, a state; this keeps the action target
    /// well-posed).
    pub lag_command_weight: f64,
    /// With a rate-limited lag: action-target sensitivities of the lag without its rate
    /// limit (the exact ones vanish while the rate limit binds).
    pub lag_straight_through: bool,
    /// Which cycle's networks the finished run returns. Written only when not the
    /// default, so that files trained without it keep their bytes.
    #[serde(skip_serializing_if = "Keep::is_last")]
    pub keep: Keep,
}

/// The networks a finished training returns.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Keep {
    /// The last cycle's (the paper's).
    #[default]
    Last,
    /// Those of the cycle with the highest progress envelope (the coarse scan on the
    /// nominal plant after each cycle), the later cycle on a tie: checkpoint selection
    /// on the trainer's own model-based check, as the training does not settle at the
    /// edge of the envelope.
    Best,
}

impl Keep {
    pub fn is_last(&self) -> bool {
        *self == Keep::Last
    }

    /// The config's spelling.
    pub fn name(&self) -> &'static str {
        match self {
            Keep::Last => "last",
            Keep::Best => "best",
        }
    }
}

impl Default for DhpConfig {
    fn default() -> Self {
        DhpConfig {
            cycles: 15,
            action_tolerance_deg: 0.02,
            critic_tolerance: 2e-3,
            trace_decay: 1.0,
            action_grid_points: 17,
            action_iterations: 8,
            target_overshoot: 1.5,
            lag_command_weight: 1.0,
            lag_straight_through: true,
            keep: Keep::Last,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProgressConfig {
    /// Grid of the coarse envelope scan after every cycle, deg (0 turns it off, and with
    /// it the continuation of sampling.envelope_margin_deg).
    pub envelope_step_deg: f64,
}

impl Default for ProgressConfig {
    fn default() -> Self {
        ProgressConfig {
            envelope_step_deg: 0.25,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    pub network: NetworkConfig,
    pub sampling: SamplingConfig,
    pub dhp: DhpConfig,
    pub action_fit: FitConfig,
    pub critic_fit: FitConfig,
    pub progress: ProgressConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            network: NetworkConfig::default(),
            sampling: SamplingConfig::default(),
            dhp: DhpConfig::default(),
            action_fit: FitConfig::default(),
            critic_fit: FitConfig {
                optimizer: Optimizer::LevenbergMarquardt,
                ..FitConfig::default()
            },
            progress: ProgressConfig::default(),
        }
    }
}

/// What is wrong with a training configuration; every variant names the key or the
/// file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Not TOML, an unknown key, or a value of the wrong type.
    #[error("malformed training config: {0}")]
    Syntax(String),
    /// A value outside its range: `key = value: rule`.
    #[error("{key} = {value}: {rule}")]
    Invalid {
        key: String,
        value: String,
        rule: &'static str,
    },
    #[error("cannot read config {}: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {source}", path.display())]
    InFile {
        path: PathBuf,
        #[source]
        source: Box<ConfigError>,
    },
}

impl ConfigError {
    pub(crate) fn invalid(
        key: impl Into<String>,
        value: impl fmt::Debug,
        rule: &'static str,
    ) -> Self {
        ConfigError::Invalid {
            key: key.into(),
            value: format!("{value:?}"),
            rule,
        }
    }
}

fn positive(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            key,
            v,
            "must be a positive finite number",
        ))
    }
}

/// Counts and sizes are bounded: memory and time follow from them, and a typo
/// (`trajectories = 1000000000`) must be an error, not an abort in an allocation.
fn count_in(
    key: &str,
    v: usize,
    range: RangeInclusive<usize>,
    rule: &'static str,
) -> Result<(), ConfigError> {
    if range.contains(&v) {
        Ok(())
    } else {
        Err(ConfigError::invalid(key, v, rule))
    }
}

fn seconds_up_to(key: &str, v: f64, max: f64, rule: &'static str) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 && v <= max {
        Ok(())
    } else {
        Err(ConfigError::invalid(key, v, rule))
    }
}

/// The largest values of the bounded counts (the defaults are far below).
pub mod limits {
    pub const HIDDEN_WIDTH: usize = 256;
    pub const TRAJECTORIES: usize = 10_000;
    pub const ROLLOUT_S: f64 = 600.0;
    pub const SAMPLE_EVERY_STEPS: usize = 100_000;
    pub const CYCLES: usize = 10_000;
    pub const ACTION_GRID_POINTS: usize = 10_000;
    pub const ACTION_ITERATIONS: usize = 1_000;
    pub const FIT_ITERATIONS: usize = 100_000;
    pub const ADAM_BATCH_SIZE: usize = 1_000_000;
}

impl TrainConfig {
    pub fn from_toml_str(text: &str) -> Result<TrainConfig, ConfigError> {
        let c: TrainConfig =
            toml::from_str(text).map_err(|e| ConfigError::Syntax(quote::toml_error(text, &e)))?;
        c.validate()?;
        Ok(c)
    }

    /// At most [`MAX_CONFIG_BYTES`] are read.
    pub fn from_path(path: &Path) -> Result<TrainConfig, ConfigError> {
        let text =
            read_to_string_bounded(path, MAX_CONFIG_BYTES).map_err(|source| ConfigError::Read {
                path: path.to_path_buf(),
                source,
            })?;
        TrainConfig::from_toml_str(&text).map_err(|e| ConfigError::InFile {
            path: path.to_path_buf(),
            source: Box::new(e),
        })
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let n = &self.network;
        for (key, h) in [
            ("network.action_hidden", n.action_hidden),
            ("network.critic_hidden", n.critic_hidden),
        ] {
            if h.contains(&0) || h.iter().any(|&w| w > limits::HIDDEN_WIDTH) {
                return Err(ConfigError::invalid(key, h, "widths must be in 1..=256"));
            }
        }
        let s = &self.sampling;
        count_in(
            "sampling.trajectories",
            s.trajectories,
            1..=limits::TRAJECTORIES,
            "must be in 1..=10000",
        )?;
        count_in(
            "sampling.sample_every_steps",
            s.sample_every_steps,
            1..=limits::SAMPLE_EVERY_STEPS,
            "must be in 1..=100000",
        )?;
        seconds_up_to(
            "sampling.rollout_s",
            s.rollout_s,
            limits::ROLLOUT_S,
            "must be in (0, 600] s",
        )?;
        if !(s.envelope_margin_deg.is_finite() && s.envelope_margin_deg >= 0.0) {
            return Err(ConfigError::invalid(
                "sampling.envelope_margin_deg",
                s.envelope_margin_deg,
                "must be >= 0 (0: always the full range)",
            ));
        }
        positive("sampling.recovered_within_deg", s.recovered_within_deg)?;
        seconds_up_to(
            "sampling.sample_until_s",
            s.sample_until_s,
            limits::ROLLOUT_S,
            "must be in (0, 600] s",
        )?;
        positive("sampling.domain_margin_deg", s.domain_margin_deg)?;
        positive("sampling.domain_alpha_deg", s.domain_alpha_deg)?;
        if !(s.alpha0_max_deg.is_finite()
            && s.alpha0_max_deg > 0.0
            && s.alpha0_max_deg < s.domain_alpha_deg)
        {
            return Err(ConfigError::invalid(
                "sampling.alpha0_max_deg",
                s.alpha0_max_deg,
                "must be positive and below sampling.domain_alpha_deg",
            ));
        }
        let d = &self.dhp;
        count_in(
            "dhp.cycles",
            d.cycles,
            1..=limits::CYCLES,
            "must be in 1..=10000",
        )?;
        count_in(
            "dhp.action_grid_points",
            d.action_grid_points,
            0..=limits::ACTION_GRID_POINTS,
            "must be in 0..=10000 (below 2: no grid)",
        )?;
        positive("dhp.action_tolerance_deg", d.action_tolerance_deg)?;
        positive("dhp.critic_tolerance", d.critic_tolerance)?;
        if !(0.0..=1.0).contains(&d.trace_decay) {
            return Err(ConfigError::invalid(
                "dhp.trace_decay",
                d.trace_decay,
                "must be in [0, 1]",
            ));
        }
        count_in(
            "dhp.action_iterations",
            d.action_iterations,
            1..=limits::ACTION_ITERATIONS,
            "must be in 1..=1000",
        )?;
        if !(d.target_overshoot.is_finite() && d.target_overshoot >= 1.0) {
            return Err(ConfigError::invalid(
                "dhp.target_overshoot",
                d.target_overshoot,
                "must be at least 1",
            ));
        }
        positive("dhp.lag_command_weight", d.lag_command_weight)?;
        self.action_fit.validate("action_fit")?;
        self.critic_fit.validate("critic_fit")?;
        let e = self.progress.envelope_step_deg;
        if !(e.is_finite() && e >= 0.0) {
            return Err(ConfigError::invalid(
                "progress.envelope_step_deg",
                e,
                "must be >= 0 (0 turns the scan off)",
            ));
        }
        if d.keep == Keep::Best && e == 0.0 {
            return Err(ConfigError::invalid(
                "dhp.keep",
                "best",
                "needs the progress scan (progress.envelope_step_deg > 0) to rank the cycles",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_documented_file_is_the_default() {
        let text = include_str!("../../../configs/ac-train.toml");
        assert_eq!(
            TrainConfig::from_toml_str(text).unwrap(),
            TrainConfig::default()
        );
    }

    /// The per-spec configurations (`configs/ac-<id>.toml`) parse, name a built-in spec
    /// and differ from the defaults (else the default would serve).
    #[test]
    fn the_per_spec_configs_parse_and_are_not_the_default() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let mut seen = vec![];
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            let Some(id) = name
                .strip_prefix("ac-")
                .and_then(|n| n.strip_suffix(".toml"))
            else {
                continue;
            };
            if id == "train" {
                continue;
            }
            assert!(
                f8_plant::EnvSpec::builtin(id).is_ok(),
                "{name}: not a built-in spec id"
            );
            let config = TrainConfig::from_path(&path).unwrap();
            assert_ne!(config, TrainConfig::default(), "{name}");
            seen.push(id.to_string());
        }
        seen.sort();
        assert_eq!(
            seen,
            [
                "F8Stall-v0",
                "F8StallFull-v0",
                "F8StallLag-v0",
                "F8StallRobust-v0"
            ]
        );
    }

    #[test]
    fn bad_values_and_unknown_keys_are_named() {
        let err = |text: &str| TrainConfig::from_toml_str(text).unwrap_err();
        assert!(matches!(
            err("[dhp]\ntrace_decay = 1.5\n"),
            ConfigError::Invalid { key, value, .. } if key == "dhp.trace_decay" && value == "1.5"
        ));
        for (text, needle) in [
            (
                "[dhp]\ntrace_decay = 1.5\n",
                "dhp.trace_decay = 1.5: must be in [0, 1]",
            ),
            (
                "[dhp]\ncycels = 3\n",
                "line 2, column 1: unknown field `cycels`",
            ),
            (
                "[network]\naction_hidden = [0, 4]\n",
                "network.action_hidden = [0, 4]",
            ),
            ("[action_fit]\noptimizer = \"sgd\"\n", "sgd"),
            (
                "[sampling]\nrollout_s = -1.0\n",
                "sampling.rollout_s = -1.0",
            ),
            (
                "[critic_fit]\nadam_batch_size = 0\n",
                "critic_fit.adam_batch_size = 0",
            ),
            ("[dhp]\nkeep = \"first\"\n", "unknown variant `first`"),
            ("[dhp]\nkeep = 1\n", "line 2, column 8: wanted string"),
            (
                "[dhp]\nkeep = \"best\"\n[progress]\nenvelope_step_deg = 0.0\n",
                "dhp.keep = \"best\": needs the progress scan",
            ),
        ] {
            let e = err(text).to_string();
            assert!(e.contains(needle), "{needle:?} not in {e:?}");
        }
    }

    #[test]
    fn a_long_unknown_key_is_cut_in_the_message() {
        let key = "k".repeat(5000);
        let e = TrainConfig::from_toml_str(&format!("[dhp]\n{key} = 1\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains(&"k".repeat(80)), "{e}");
        assert!(!e.contains(&"k".repeat(81)), "{e}");
        assert!(e.len() < 1000, "{} chars", e.len());
    }

    #[test]
    fn a_file_error_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.toml");
        std::fs::write(&path, "[dhp]\ncycles = 0.5\n").unwrap();
        let e = TrainConfig::from_path(&path).unwrap_err();
        assert!(
            matches!(&e, ConfigError::InFile { source, .. } if matches!(**source, ConfigError::Syntax(_)))
        );
        assert!(
            e.to_string().starts_with(&path.display().to_string()),
            "{e}"
        );
        let e = TrainConfig::from_path(&dir.path().join("none.toml")).unwrap_err();
        assert!(
            matches!(&e, ConfigError::Read { source, .. } if source.kind() == std::io::ErrorKind::NotFound)
        );
        assert!(e.to_string().contains("none.toml"), "{e}");
    }
}
