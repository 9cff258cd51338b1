//! The policy file and the trained policy as a controller.
//!
//! The file is JSON: a schema name and version, the env spec the policy was trained
//! for, the seed and training configuration, both networks, and the training state. A
//! run's checkpoint ([`crate::run`]) is a file of the same form whose training is not
//! complete yet; [`Policy::load`] refuses such a file unless asked not to. Files are
//! written whole or not at all ([`crate::store::write_atomically`]).

use std::path::{Path, PathBuf};

use nalgebra::Vector4;
use serde::{Deserialize, Serialize};

use f8_plant::{Controller, EnvSpec, PlantState};

use crate::config::{ConfigError, Keep, TrainConfig};
use crate::dhp::{ActionLaw, Costate};
use crate::laws::{ActionNet, CriticNet};
use crate::net::{Network, NetworkError};
use crate::quote::{cut_quoted, quoted};
use crate::store::{read_to_string_bounded, write_atomically};

pub const SCHEMA: &str = "ac-train/policy";
pub const SCHEMA_VERSION: u32 = 1;

/// A policy file is read up to this size: the largest the config's bounds allow
/// (256-wide layers, 10000 cycles of history) is a few MiB.
pub const MAX_POLICY_BYTES: u64 = 64 << 20;

/// A JSON value in which no object has a key twice (`serde_json::Value` keeps the last
/// and says nothing): the second one is an error naming the key.
struct Strict(serde_json::Value);

impl<'de> Deserialize<'de> for Strict {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(StrictVisitor).map(Strict)
    }
}

struct StrictVisitor;

impl<'de> serde::de::Visitor<'de> for StrictVisitor {
    type Value = serde_json::Value;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a JSON value")
    }

    fn visit_bool<E>(self, v: bool) -> Result<Self::Value, E> {
        Ok(v.into())
    }

    fn visit_i64<E>(self, v: i64) -> Result<Self::Value, E> {
        Ok(v.into())
    }

    fn visit_u64<E>(self, v: u64) -> Result<Self::Value, E> {
        Ok(v.into())
    }

    fn visit_f64<E>(self, v: f64) -> Result<Self::Value, E> {
        Ok(serde_json::Number::from_f64(v).map_or(serde_json::Value::Null, Into::into))
    }

    fn visit_str<E>(self, v: &str) -> Result<Self::Value, E> {
        Ok(v.into())
    }

    fn visit_string<E>(self, v: String) -> Result<Self::Value, E> {
        Ok(v.into())
    }

    fn visit_unit<E>(self) -> Result<Self::Value, E> {
        Ok(serde_json::Value::Null)
    }

    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut items = Vec::new();
        while let Some(Strict(v)) = seq.next_element()? {
            items.push(v);
        }
        Ok(items.into())
    }

    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let mut obj = serde_json::Map::new();
        while let Some(key) = map.next_key::<String>()? {
            if obj.contains_key(&key) {
                return Err(serde::de::Error::custom(format_args!(
                    "duplicate key {}",
                    quoted(&key)
                )));
            }
            let Strict(v) = map.next_value()?;
            obj.insert(key, v);
        }
        Ok(obj.into())
    }
}

/// The keys of a policy file, in the order they are written.
pub const KEYS: [&str; 8] = [
    "schema",
    "schema_version",
    "spec",
    "seed",
    "config",
    "action",
    "critic",
    "training",
];

/// A policy file that could not be read, written or used.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    #[error("cannot read policy file {}: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write policy file {}: {source}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {source}", path.display())]
    Invalid {
        path: PathBuf,
        #[source]
        source: Box<FormatError>,
    },
    /// A checkpoint (or a file of an interrupted run): its policy is not the trained one.
    #[error(
        "{}: training is not complete ({cycles_done} of at most {cycles} cycles): finish it \
         with `ac-train train --resume`, or allow an incomplete policy explicitly",
        path.display()
    )]
    Incomplete {
        path: PathBuf,
        cycles_done: usize,
        cycles: usize,
    },
}

/// What is wrong inside a policy file's text; every variant names the key and, where
/// the file gives one, the value (cut to 80 characters).
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    #[error("malformed or truncated policy file: {0}")]
    Json(String),
    #[error("no \"schema\" key: not an ac-train policy (expected {SCHEMA:?})")]
    NoSchema,
    #[error("schema = {found}: not an ac-train policy (expected {SCHEMA:?})")]
    Schema { found: String },
    #[error("no integer \"schema_version\" key")]
    NoSchemaVersion,
    #[error("schema_version = {found}: this build reads version {SCHEMA_VERSION}")]
    SchemaVersion { found: u64 },
    #[error("unknown key {key} (expected {KEYS:?})")]
    UnknownKey { key: String },
    #[error("missing key {key:?}")]
    MissingKey { key: &'static str },
    /// A part that does not parse as its type: serde's message, quoted values cut.
    #[error("{key}: {message}")]
    Part { key: &'static str, message: String },
    #[error("spec: {0}")]
    Spec(#[source] f8_plant::SpecError),
    #[error("config: {0}")]
    Config(#[source] ConfigError),
    #[error("{which} network: {source}")]
    Network {
        which: &'static str,
        #[source]
        source: NetworkError,
    },
    #[error(
        "{which} network sizes = {got:?}: spec {spec} (state dimension {state_dim}) and the \
         config need {want:?}"
    )]
    NetworkSizes {
        which: &'static str,
        got: [usize; 4],
        want: [usize; 4],
        spec: String,
        state_dim: usize,
    },
    #[error("training.cycles_done = {cycles_done} but the history has {history} cycles")]
    CyclesDone { cycles_done: usize, history: usize },
    #[error("training.history[{index}].cycle = {found}: expected {}", index + 1)]
    HistoryCycle { index: usize, found: usize },
    /// `training.best` inconsistent with the config or the history.
    #[error("training.best: {problem}")]
    Best { problem: String },
}

/// The residuals of one training cycle (and where the policy stood after it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CycleRecord {
    pub cycle: usize,
    /// RMS of (action target - held action network) before the fit, deg.
    pub action_residual_deg: f64,
    /// The same after the fit, deg.
    pub action_fit_deg: f64,
    /// RMS |critic target - held critic| / RMS |critic target| before the fit.
    pub critic_residual: f64,
    /// The same after the fit.
    pub critic_fit: f64,
    /// Share of the cycle's trajectories that recovered (and gave critic targets).
    pub recoverable_fraction: f64,
    /// Coarse envelope of the policy after the cycle, deg (`None`: scan turned off).
    pub envelope_deg: Option<f64>,
}

/// The LQR pre-training's scaled RMS residuals after the fits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PretrainRecord {
    pub action_fit: f64,
    pub critic_fit: f64,
    /// Coarse envelope of the discrete LQR law, deg: where the sampling starts.
    pub envelope_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingState {
    pub cycles_done: usize,
    /// Converged or out of cycles: nothing left to resume.
    pub complete: bool,
    pub pretrain: PretrainRecord,
    pub history: Vec<CycleRecord>,
    /// With `dhp.keep = "best"`: the best cycle so far. Absent otherwise, so that such
    /// files keep their bytes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub best: Option<BestCycle>,
}

/// The cycle with the highest progress envelope so far (`dhp.keep = "best"`). A
/// checkpoint carries its networks, to be returned when the run ends; the finished
/// file's own networks are that cycle's, and the record names it without them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BestCycle {
    pub cycle: usize,
    pub envelope_deg: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub networks: Option<KeptNetworks>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeptNetworks {
    pub action: Network,
    pub critic: Network,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyFile {
    pub schema: String,
    pub schema_version: u32,
    /// The env the policy was trained for (its elevator limit is the policy's).
    pub spec: EnvSpec,
    pub seed: u64,
    pub config: TrainConfig,
    pub action: Network,
    pub critic: Network,
    pub training: TrainingState,
}

impl PolicyFile {
    /// Every inconsistency between the parts of a file, named.
    pub fn validate(&self) -> Result<(), FormatError> {
        if self.schema != SCHEMA {
            return Err(FormatError::Schema {
                found: quoted(&self.schema),
            });
        }
        if self.schema_version != SCHEMA_VERSION {
            return Err(FormatError::SchemaVersion {
                found: self.schema_version.into(),
            });
        }
        self.spec.validate().map_err(FormatError::Spec)?;
        self.config.validate().map_err(FormatError::Config)?;
        self.validate_networks(&self.action, &self.critic)?;
        let t = &self.training;
        if t.history.len() != t.cycles_done {
            return Err(FormatError::CyclesDone {
                cycles_done: t.cycles_done,
                history: t.history.len(),
            });
        }
        if let Some((index, r)) = t.history.iter().enumerate().find(|(i, r)| r.cycle != i + 1) {
            return Err(FormatError::HistoryCycle {
                index,
                found: r.cycle,
            });
        }
        self.validate_best()
    }

    /// Networks that are sound and of the sizes the spec and the config need.
    fn validate_networks(&self, action: &Network, critic: &Network) -> Result<(), FormatError> {
        for (which, net) in [("action", action), ("critic", critic)] {
            net.validate()
                .map_err(|source| FormatError::Network { which, source })?;
        }
        let n = self.spec.plant().state_dim();
        let [a1, a2] = self.config.network.action_hidden;
        let [c1, c2] = self.config.network.critic_hidden;
        for (which, got, want) in [
            ("action", action.sizes, [n, a1, a2, 1]),
            ("critic", critic.sizes, [n, c1, c2, n]),
        ] {
            if got != want {
                return Err(FormatError::NetworkSizes {
                    which,
                    got,
                    want,
                    spec: quoted(&self.spec.id),
                    state_dim: n,
                });
            }
        }
        Ok(())
    }

    /// `training.best` is there exactly when `dhp.keep = "best"` and a cycle is done,
    /// names a cycle of the history with its envelope, and carries networks (of the
    /// config's sizes) exactly while the training is not complete.
    fn validate_best(&self) -> Result<(), FormatError> {
        let t = &self.training;
        let bad = |problem: String| Err(FormatError::Best { problem });
        let wanted = self.config.dhp.keep == Keep::Best && t.cycles_done > 0;
        let Some(best) = &t.best else {
            return if wanted {
                bad(format!(
                    "missing: dhp.keep = \"best\" and {} cycles done",
                    t.cycles_done
                ))
            } else {
                Ok(())
            };
        };
        if !wanted {
            return bad(format!(
                "present (cycle {}) but dhp.keep = {:?} with {} cycles done",
                best.cycle,
                self.config.dhp.keep.name(),
                t.cycles_done
            ));
        }
        let Some(record) = best.cycle.checked_sub(1).and_then(|i| t.history.get(i)) else {
            return bad(format!(
                "cycle = {}: not among the {} cycles done",
                best.cycle, t.cycles_done
            ));
        };
        if record.envelope_deg != Some(best.envelope_deg) {
            return bad(format!(
                "envelope_deg = {}: cycle {}'s is {:?}",
                best.envelope_deg, best.cycle, record.envelope_deg
            ));
        }
        match (&best.networks, t.complete) {
            (Some(_), true) => {
                bad("networks in a complete file (its own are the kept ones)".into())
            }
            (None, false) => bad("no networks in an unfinished file".into()),
            (Some(kept), false) => {
                self.validate_networks(&kept.action, &kept.critic)
                    .map_err(|e| FormatError::Best {
                        problem: format!("networks: {e}"),
                    })
            }
            (None, true) => Ok(()),
        }
    }

    pub fn from_json(text: &str) -> Result<PolicyFile, FormatError> {
        // The schema first, so that another JSON file is named as such rather than by
        // its first missing field.
        let value = serde_json::from_str::<Strict>(text)
            .map_err(|e| FormatError::Json(cut_quoted(&e.to_string())))?
            .0;
        match value.get("schema") {
            Some(serde_json::Value::String(s)) if s == SCHEMA => {}
            Some(serde_json::Value::String(other)) => {
                return Err(FormatError::Schema {
                    found: quoted(other),
                })
            }
            Some(other) => {
                return Err(FormatError::Schema {
                    found: quoted(&other.to_string()),
                })
            }
            None => return Err(FormatError::NoSchema),
        }
        match value.get("schema_version").and_then(|s| s.as_u64()) {
            Some(v) if v == u64::from(SCHEMA_VERSION) => {}
            Some(found) => return Err(FormatError::SchemaVersion { found }),
            None => return Err(FormatError::NoSchemaVersion),
        }
        let serde_json::Value::Object(obj) = value else {
            unreachable!("only an object has a schema key")
        };
        if let Some(k) = obj.keys().find(|k| !KEYS.contains(&k.as_str())) {
            return Err(FormatError::UnknownKey { key: quoted(k) });
        }
        // Part by part, so that a bad value is named by the part it sits in.
        fn part<T: serde::de::DeserializeOwned>(
            obj: &serde_json::Map<String, serde_json::Value>,
            key: &'static str,
        ) -> Result<T, FormatError> {
            let v = obj.get(key).ok_or(FormatError::MissingKey { key })?;
            T::deserialize(v).map_err(|e| FormatError::Part {
                key,
                message: cut_quoted(&e.to_string()),
            })
        }
        let file = PolicyFile {
            schema: SCHEMA.into(),
            schema_version: SCHEMA_VERSION,
            spec: part(&obj, "spec")?,
            seed: part(&obj, "seed")?,
            config: part(&obj, "config")?,
            action: part(&obj, "action")?,
            critic: part(&obj, "critic")?,
            training: part(&obj, "training")?,
        };
        file.validate()?;
        Ok(file)
    }

    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).expect("a policy file always serialises");
        s.push('\n');
        s
    }

    /// Read and check a file, complete or not (a checkpoint is read this way). At most
    /// [`MAX_POLICY_BYTES`] are read (`/dev/zero` is not read until memory runs out).
    pub fn load(path: &Path) -> Result<PolicyFile, PolicyError> {
        let text =
            read_to_string_bounded(path, MAX_POLICY_BYTES).map_err(|source| PolicyError::Read {
                path: path.to_path_buf(),
                source,
            })?;
        PolicyFile::from_json(&text).map_err(|source| PolicyError::Invalid {
            path: path.to_path_buf(),
            source: Box::new(source),
        })
    }

    /// Whole or not at all.
    pub fn save(&self, path: &Path) -> Result<(), PolicyError> {
        write_atomically(path, self.to_json().as_bytes()).map_err(|source| PolicyError::Write {
            path: path.to_path_buf(),
            source,
        })
    }
}

/// A trained adaptive-critic policy: `u = clip(action(x))` with the spec's elevator
/// limit, so |u| never exceeds it. The critic comes along for inspection.
#[derive(Debug, Clone, PartialEq)]
pub struct Policy {
    file: PolicyFile,
    limit_rad: f64,
    action: ActionNet,
    critic: CriticNet,
}

impl Policy {
    /// Read and check the policy of a finished training run: a checkpoint, or the file
    /// of a run that stopped early, is refused ([`PolicyError::Incomplete`]).
    pub fn load(path: impl AsRef<Path>) -> Result<Policy, PolicyError> {
        Policy::load_with(path, false)
    }

    /// [`Policy::load`], or with `allow_incomplete` the policy of an unfinished run as it
    /// stands.
    pub fn load_with(
        path: impl AsRef<Path>,
        allow_incomplete: bool,
    ) -> Result<Policy, PolicyError> {
        let path = path.as_ref();
        let file = PolicyFile::load(path)?;
        if !(allow_incomplete || file.training.complete) {
            return Err(PolicyError::Incomplete {
                path: path.to_path_buf(),
                cycles_done: file.training.cycles_done,
                cycles: file.config.dhp.cycles,
            });
        }
        Ok(Policy::from_file_unchecked(file))
    }

    /// Any consistent file, complete or not (the trainer's own policy mid-run).
    pub fn from_file(file: PolicyFile) -> Result<Policy, FormatError> {
        file.validate()?;
        Ok(Policy::from_file_unchecked(file))
    }

    fn from_file_unchecked(file: PolicyFile) -> Policy {
        Policy {
            limit_rad: file.spec.elevator_limit_deg.to_radians(),
            action: ActionNet::new(&file.action),
            critic: CriticNet::new(&file.critic),
            file,
        }
    }

    /// The env spec the policy was trained for.
    pub fn spec(&self) -> &EnvSpec {
        &self.file.spec
    }

    pub fn file(&self) -> &PolicyFile {
        &self.file
    }

    /// Inputs of the networks: 3, or 4 with the actuator lag.
    pub fn state_dim(&self) -> usize {
        self.file.action.inputs()
    }

    /// The command before the clip.
    pub fn preclip(&self, state: &PlantState) -> f64 {
        self.action.preclip(state)
    }

    /// The critic's costate estimate `lambda(x) ~ dJ/dx`.
    pub fn costate(&self, state: &PlantState) -> Vector4<f64> {
        self.critic.costate(state)
    }
}

impl Controller for Policy {
    fn name(&self) -> &str {
        "adaptive critic"
    }

    fn command(&self, state: &PlantState) -> f64 {
        self.preclip(state).clamp(-self.limit_rad, self.limit_rad)
    }

    /// Sixteen at a time in AVX-512 lanes, or eight in AVX2 lanes, and the rest with a
    /// layer's units in lanes, where the CPU takes them (`command`'s bits each).
    fn command_many(&self, states: &[PlantState], commands_rad: &mut [f64]) {
        let clip = |u: f64| u.clamp(-self.limit_rad, self.limit_rad);
        let n = states.len().min(commands_rad.len());
        let (states, commands_rad) = (&states[..n], &mut commands_rad[..n]);
        let mut done = 0;
        while states.len() - done >= 16 {
            let Some(u) = self.action.preclip_lanes_x8::<2>(&states[done..]) else {
                break;
            };
            for (c, u) in commands_rad[done..done + 16]
                .iter_mut()
                .zip(u.iter().flatten())
            {
                *c = clip(*u);
            }
            done += 16;
        }
        while states.len() - done >= 8 {
            let Some(u) = self.action.preclip_lanes::<2>(&states[done..]) else {
                break;
            };
            for (c, u) in commands_rad[done..done + 8]
                .iter_mut()
                .zip(u.iter().flatten())
            {
                *c = clip(*u);
            }
            done += 8;
        }
        // The rest one at a time, each with a layer's units in lanes: these commands
        // wait for none of the others, so the lanes' throughput counts.
        for (c, s) in commands_rad[done..].iter_mut().zip(&states[done..]) {
            *c = match self.action.preclip_across_units(s) {
                Some(u) => clip(u),
                None => self.command(s),
            };
        }
    }
}
