//! What can be wrong with an env spec, one variant per kind of fault, each naming the
//! key and the value at fault. The messages are what a Python user reads (`str` of the
//! `ValueError`), so each says what was given and what is allowed.

use std::borrow::Cow;
use std::fmt;
use std::path::PathBuf;
use std::sync::Arc;

/// Quoted values are shown up to this many characters: a spec value pasted in by
/// mistake (a whole file as an id, say) should not bury the message.
pub const QUOTE_MAX_CHARS: usize = 80;

/// `s`, cut to [`QUOTE_MAX_CHARS`] characters (the cut marked with `...`).
pub fn cut(s: &str) -> Cow<'_, str> {
    if s.chars().count() <= QUOTE_MAX_CHARS {
        return Cow::Borrowed(s);
    }
    let end = s
        .char_indices()
        .nth(QUOTE_MAX_CHARS - 3)
        .map_or(s.len(), |(i, _)| i);
    Cow::Owned(format!("{}...", &s[..end]))
}

/// A spec number as the messages show it: as Rust prints it (`0.01`, `95`), but in
/// exponent form at the extremes, where the plain form runs to hundreds of digits.
#[derive(Debug, Clone, Copy)]
struct Num(f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = self.0.abs();
        if a.is_finite() && a != 0.0 && !(1e-9..1e16).contains(&a) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

/// The values a spec number may take: `(min, max]` and the like.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    pub min: f64,
    pub max: f64,
    pub min_open: bool,
    pub max_open: bool,
}

impl Interval {
    /// `[min, max]`.
    pub const fn closed(min: f64, max: f64) -> Interval {
        Interval {
            min,
            max,
            min_open: false,
            max_open: false,
        }
    }

    /// `(min, max]`.
    pub const fn above(min: f64, max: f64) -> Interval {
        Interval {
            min,
            max,
            min_open: true,
            max_open: false,
        }
    }

    /// `(min, max)`.
    pub const fn open(min: f64, max: f64) -> Interval {
        Interval {
            min,
            max,
            min_open: true,
            max_open: true,
        }
    }

    /// NaN is in no interval.
    pub fn contains(&self, v: f64) -> bool {
        let above_min = if self.min_open {
            v > self.min
        } else {
            v >= self.min
        };
        let below_max = if self.max_open {
            v < self.max
        } else {
            v <= self.max
        };
        above_min && below_max
    }
}

impl fmt::Display for Interval {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}{}, {}{}",
            if self.min_open { '(' } else { '[' },
            Num(self.min),
            Num(self.max),
            if self.max_open { ')' } else { ']' }
        )
    }
}

#[derive(Debug, Clone, thiserror::Error)]
#[non_exhaustive]
pub enum SpecError {
    /// Not TOML, a wrong type, a missing or an unknown key (serde names it).
    #[error("malformed env spec: {detail}")]
    Malformed { detail: String },

    #[error("cannot read env spec {}: {source}", .path.display())]
    Read {
        path: PathBuf,
        /// Shared, so that the error stays `Clone`.
        source: Arc<std::io::Error>,
    },

    /// What was wrong with the spec in the file `path`.
    #[error("{}: {source}", .path.display())]
    InFile {
        path: PathBuf,
        source: Box<SpecError>,
    },

    #[error("unknown env id {:?}: built-in ids are {known:?}", cut(.id))]
    UnknownId { id: String, known: Vec<String> },

    #[error("id = {:?}: must name the env", cut(.id))]
    EmptyId { id: String },

    #[error("{key} = {}: must be in {range}", Num(*.value))]
    OutOfRange {
        key: &'static str,
        value: f64,
        range: Interval,
    },

    /// A `[low, high]` pair that is not one.
    #[error(
        "{key} = [{}, {}]: must be [low, high] with finite low <= high",
        Num(*.low),
        Num(*.high)
    )]
    BadRange {
        key: &'static str,
        low: f64,
        high: f64,
    },

    /// An initial-state range that would start an episode already diverged.
    #[error(
        "{key} = [{}, {}]: reaches the divergence bound {}",
        Num(*.low),
        Num(*.high),
        Num(*.bound)
    )]
    ReachesDivergence {
        key: &'static str,
        low: f64,
        high: f64,
        bound: f64,
    },

    /// The horizon holds no decision (`action_repeat * dt_s`).
    #[error(
        "horizon_s = {}: shorter than {}",
        Num(*.horizon_s),
        one_decision(*.dt_s, *.action_repeat)
    )]
    HorizonTooShort {
        horizon_s: f64,
        dt_s: f64,
        action_repeat: u32,
    },

    #[error(
        "horizon_s = {}: {} control intervals of dt_s = {}, more than the {} allowed",
        Num(*.horizon_s),
        Num(*.steps),
        Num(*.dt_s),
        super::limits::MAX_EPISODE_STEPS
    )]
    TooManySteps {
        horizon_s: f64,
        dt_s: f64,
        steps: f64,
    },

    #[error(
        "actuator.tau_s = {}: below half the integration step (dt_s / substeps = {}), \
         where RK4 is unstable; raise substeps",
        Num(*.tau_s),
        Num(*.step_s)
    )]
    LagTooFast { tau_s: f64, step_s: f64 },

    /// A robustness table's key that does not fit the rest of the spec.
    #[error("{key} = {value}: {detail}")]
    Conflict {
        key: &'static str,
        value: String,
        detail: &'static str,
    },

    /// Overrides that are not JSON. `near_key` is the key the parser had reached.
    #[error("{}", malformed_overrides(.near_key.as_deref(), .token.as_deref(), .detail))]
    MalformedOverrides {
        near_key: Option<String>,
        /// `NaN` or `Infinity` when that is what the parser stopped at: Python's
        /// `json.dumps` writes them, JSON has no such numbers.
        token: Option<String>,
        detail: String,
    },

    #[error("overrides must be a JSON object, got {}", cut(.got))]
    NotAnObject { got: String },

    #[error("unknown option {:?}: the options are {known:?}", cut(.key))]
    UnknownOption { key: String, known: Vec<String> },

    /// One override that does not fit its key (a wrong type, an unknown field).
    #[error("option {key} = {}: {detail}", cut(.value))]
    BadOption {
        key: String,
        value: String,
        detail: String,
    },

    /// Overrides each fine alone but not together.
    #[error("bad options {}: {detail}", cut(.options))]
    BadOptions { options: String, detail: String },
}

fn one_decision(dt_s: f64, action_repeat: u32) -> String {
    if action_repeat == 1 {
        format!("one control interval (dt_s = {})", Num(dt_s))
    } else {
        format!(
            "one decision (action_repeat * dt_s = {action_repeat} * {} = {} s)",
            Num(dt_s),
            Num(f64::from(action_repeat) * dt_s)
        )
    }
}

fn malformed_overrides(near_key: Option<&str>, token: Option<&str>, detail: &str) -> String {
    match (near_key, token) {
        (Some(key), Some(token)) => format!(
            "option {} = {token}: not a finite number (malformed overrides: {detail})",
            cut(key)
        ),
        (Some(key), None) => format!("malformed overrides at option {:?}: {detail}", cut(key)),
        (None, _) => format!("malformed overrides: {detail}"),
    }
}

impl SpecError {
    /// The `key = value` at fault when there is one (the key as the spec file spells
    /// it, dotted within a table); the path of a file's error is looked through.
    pub fn key(&self) -> Option<&str> {
        match self {
            SpecError::InFile { source, .. } => source.key(),
            SpecError::EmptyId { .. } => Some("id"),
            SpecError::OutOfRange { key, .. }
            | SpecError::BadRange { key, .. }
            | SpecError::ReachesDivergence { key, .. }
            | SpecError::Conflict { key, .. } => Some(key),
            SpecError::HorizonTooShort { .. } | SpecError::TooManySteps { .. } => Some("horizon_s"),
            SpecError::LagTooFast { .. } => Some("actuator.tau_s"),
            SpecError::MalformedOverrides { near_key, .. } => near_key.as_deref(),
            SpecError::UnknownOption { key, .. } | SpecError::BadOption { key, .. } => Some(key),
            SpecError::Malformed { .. }
            | SpecError::Read { .. }
            | SpecError::UnknownId { .. }
            | SpecError::NotAnObject { .. }
            | SpecError::BadOptions { .. } => None,
        }
    }

    /// `overrides` failed to parse as JSON: the key the parser was in and, when it
    /// stopped at one, the non-finite number it could not read.
    pub(crate) fn malformed_overrides(overrides: &str, e: &serde_json::Error) -> SpecError {
        let at = byte_offset(overrides, e.line(), e.column());
        let rest = &overrides[at..];
        let negative = rest.starts_with('-') || overrides[..at].ends_with('-');
        let token = ["NaN", "Infinity"]
            .into_iter()
            .find(|t| rest.trim_start_matches('-').starts_with(t))
            .map(|t| {
                if negative {
                    format!("-{t}")
                } else {
                    t.to_owned()
                }
            });
        SpecError::MalformedOverrides {
            near_key: last_key(&overrides[..at]).map(str::to_owned),
            token,
            detail: e.to_string(),
        }
    }
}

/// The byte offset of serde_json's one-based `(line, column)` (column 0: the start of
/// the line), on a character boundary.
fn byte_offset(text: &str, line: usize, column: usize) -> usize {
    let line_start: usize = text
        .split_inclusive('\n')
        .take(line.saturating_sub(1))
        .map(str::len)
        .sum();
    let mut at = (line_start + column.saturating_sub(1)).min(text.len());
    while !text.is_char_boundary(at) {
        at -= 1;
    }
    at
}

/// The last `"key":` of `prefix`, the JSON read so far.
fn last_key(prefix: &str) -> Option<&str> {
    let colon = prefix.rfind(':')?;
    let before = prefix[..colon].trim_end().strip_suffix('"')?;
    let open = before.rfind('"')?;
    Some(&before[open + 1..])
}
