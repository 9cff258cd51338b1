//! The robustness tables of a spec, each optional and absent from the nominal ids:
//! `[uncertainty]` (the model's coefficients drawn per episode), `[turbulence]`
//! (vertical gusts), `[sensor]` (what the agent measures) and `[fault]` (the elevator
//! failing from a time on). docs/robustness.md gives the physics.

use serde::{Deserialize, Serialize};

use super::{limits, within, Interval, SpecError};

/// Relative perturbations, per group of coefficients: each coefficient of a group is
/// scaled by `1 + f`, `f` uniform in `[-fraction, fraction]`, drawn per episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Uncertainty {
    /// Heave and pitch damping: `z_alpha` (-0.877 alpha in alpha_dot) and `m_q`
    /// (-0.396 q in q_dot).
    #[serde(default)]
    pub damping: f64,
    /// Static stability: `m_alpha` (-4.208 alpha in q_dot).
    #[serde(default)]
    pub static_stability: f64,
    /// Control effectiveness: `z_elevator`, `m_elevator` and the full model's terms in u.
    #[serde(default)]
    pub control: f64,
    /// The nonlinear aerodynamic terms in alpha and q (alpha^2, alpha^3, alpha q,
    /// alpha^2 q).
    #[serde(default)]
    pub nonlinear: f64,
}

/// Vertical gusts: Dryden turbulence and a discrete 1 - cos gust, each off at zero
/// intensity (amplitude).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Turbulence {
    /// The Dryden vertical intensity sigma_w, m/s (0: no turbulence).
    #[serde(default)]
    pub sigma_w_m_s: f64,
    /// The Dryden vertical scale length L_w, m.
    #[serde(default = "default_scale_length")]
    pub scale_length_m: f64,
    /// The discrete gust's peak vertical velocity, m/s (0: none).
    #[serde(default)]
    pub gust_amplitude_m_s: f64,
    /// The discrete gust's length: `w = A/2 (1 - cos(2 pi x / length))` over
    /// `0 <= x <= length`, `x = V (t - start)`, m.
    #[serde(default = "default_gust_length")]
    pub gust_length_m: f64,
    /// When the aircraft enters the discrete gust, s.
    #[serde(default)]
    pub gust_start_s: f64,
}

/// MIL-F-8785C's Dryden vertical scale length above 2000 ft, L_w = 875 ft.
fn default_scale_length() -> f64 {
    266.7
}

fn default_gust_length() -> f64 {
    120.0
}

/// What the agent sees: each observed state with a bias and Gaussian noise, from a
/// number of control intervals back.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Sensor {
    /// Standard deviations of the noise on alpha, theta (deg) and q (deg/s).
    #[serde(default, deserialize_with = "triple")]
    pub noise_std_deg: [f64; 3],
    /// Constant offsets on alpha, theta (deg) and q (deg/s).
    #[serde(default, deserialize_with = "triple")]
    pub bias_deg: [f64; 3],
    /// The measurement is the state this many control intervals ago (the initial
    /// state before the episode has flown that many).
    #[serde(default)]
    pub delay_intervals: u32,
}

/// Exactly three numbers (alpha, theta, q).
fn triple<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    let values: Vec<f64> = Deserialize::deserialize(d)?;
    match values[..] {
        [a, t, q] => Ok([a, t, q]),
        _ => Err(serde::de::Error::invalid_length(
            values.len(),
            &"three numbers [alpha, theta, q]",
        )),
    }
}

/// A number, or a `[low, high]` range drawn uniformly per episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Drawn {
    Fixed(f64),
    Range([f64; 2]),
}

impl Drawn {
    /// The value for a uniform draw `u` in [0, 1).
    pub fn at(self, u: f64) -> f64 {
        match self {
            Drawn::Fixed(v) => v,
            Drawn::Range([lo, hi]) => lo + (hi - lo) * u,
        }
    }

    fn check(self, key: &'static str, allowed: Interval) -> Result<(), SpecError> {
        match self {
            Drawn::Fixed(v) => within(key, v, allowed),
            Drawn::Range([lo, hi]) => {
                if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                    return Err(SpecError::BadRange {
                        key,
                        low: lo,
                        high: hi,
                    });
                }
                within(key, lo, allowed)?;
                within(key, hi, allowed)
            }
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// The tail moves as commanded but produces only a fraction of its force and
    /// moment (battle damage, a partly separated surface).
    Effectiveness,
    /// The tail stays where it was at the fault time (a jammed actuator).
    Stuck,
    /// The lagged actuator's rate limit drops (a lost hydraulic system).
    RateLimit,
}

/// The elevator failing from `time_s` on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fault {
    pub kind: FaultKind,
    /// When it fails, s (a `[low, high]` range: drawn per episode).
    pub time_s: Drawn,
    /// `kind = "effectiveness"`: the fraction of the tail's effect left.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effectiveness: Option<Drawn>,
    /// `kind = "rate_limit"`: the rate limit after the fault, deg/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_limit_deg_s: Option<Drawn>,
}

/// `key = value` of a robustness table that does not fit the rest of the spec.
fn conflict(key: &'static str, value: String, detail: &'static str) -> SpecError {
    SpecError::Conflict { key, value, detail }
}

impl Uncertainty {
    pub fn validate(&self) -> Result<(), SpecError> {
        for (key, v) in [
            ("uncertainty.damping", self.damping),
            ("uncertainty.static_stability", self.static_stability),
            ("uncertainty.control", self.control),
            ("uncertainty.nonlinear", self.nonlinear),
        ] {
            within(key, v, limits::UNCERTAINTY_FRACTION)?;
        }
        Ok(())
    }
}

impl Turbulence {
    pub fn validate(&self) -> Result<(), SpecError> {
        within(
            "turbulence.sigma_w_m_s",
            self.sigma_w_m_s,
            limits::GUST_SPEED_M_S,
        )?;
        within(
            "turbulence.scale_length_m",
            self.scale_length_m,
            limits::GUST_LENGTH_M,
        )?;
        let top = limits::GUST_SPEED_M_S.max;
        within(
            "turbulence.gust_amplitude_m_s",
            self.gust_amplitude_m_s,
            Interval::closed(-top, top),
        )?;
        within(
            "turbulence.gust_length_m",
            self.gust_length_m,
            limits::GUST_LENGTH_M,
        )?;
        within(
            "turbulence.gust_start_s",
            self.gust_start_s,
            limits::EVENT_TIME_S,
        )
    }
}

impl Sensor {
    pub fn validate(&self) -> Result<(), SpecError> {
        for (i, &v) in self.noise_std_deg.iter().enumerate() {
            within(
                [
                    "sensor.noise_std_deg[alpha]",
                    "sensor.noise_std_deg[theta]",
                    "sensor.noise_std_deg[q]",
                ][i],
                v,
                limits::SENSOR_NOISE_DEG,
            )?;
        }
        for (i, &v) in self.bias_deg.iter().enumerate() {
            within(
                [
                    "sensor.bias_deg[alpha]",
                    "sensor.bias_deg[theta]",
                    "sensor.bias_deg[q]",
                ][i],
                v,
                limits::SENSOR_BIAS_DEG,
            )?;
        }
        within(
            "sensor.delay_intervals",
            self.delay_intervals.into(),
            limits::SENSOR_DELAY_INTERVALS,
        )
    }
}

impl Fault {
    pub fn validate(&self, has_lag: bool) -> Result<(), SpecError> {
        self.time_s.check("fault.time_s", limits::EVENT_TIME_S)?;
        let show = |d: &Option<Drawn>| match d {
            Some(Drawn::Fixed(v)) => format!("{v}"),
            Some(Drawn::Range([lo, hi])) => format!("[{lo}, {hi}]"),
            None => String::new(),
        };
        match self.kind {
            FaultKind::Effectiveness => {
                let e = self.effectiveness.ok_or_else(|| {
                    conflict(
                        "fault.effectiveness",
                        "missing".into(),
                        "kind = \"effectiveness\" needs the fraction of the tail's effect left",
                    )
                })?;
                e.check("fault.effectiveness", limits::EFFECTIVENESS)?;
            }
            FaultKind::Stuck | FaultKind::RateLimit if self.effectiveness.is_some() => {
                return Err(conflict(
                    "fault.effectiveness",
                    show(&self.effectiveness),
                    "a key of kind = \"effectiveness\" only",
                ));
            }
            _ => {}
        }
        match self.kind {
            FaultKind::RateLimit => {
                if !has_lag {
                    return Err(conflict(
                        "fault.kind",
                        "\"rate_limit\"".into(),
                        "needs the lag actuator (actuator.kind = \"lag\"): an ideal elevator has no rate",
                    ));
                }
                let r = self.rate_limit_deg_s.ok_or_else(|| {
                    conflict(
                        "fault.rate_limit_deg_s",
                        "missing".into(),
                        "kind = \"rate_limit\" needs the rate limit after the fault",
                    )
                })?;
                r.check("fault.rate_limit_deg_s", limits::RATE_LIMIT_DEG_S)?;
            }
            _ if self.rate_limit_deg_s.is_some() => {
                return Err(conflict(
                    "fault.rate_limit_deg_s",
                    show(&self.rate_limit_deg_s),
                    "a key of kind = \"rate_limit\" only",
                ));
            }
            _ => {}
        }
        Ok(())
    }
}
