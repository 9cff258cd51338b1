//! The elevator between the controller's command and the tail: saturation at the
//! deflection limit and, optionally, a first-order lag with a rate limit.

use serde::{Deserialize, Serialize};

/// Parsed through [`ActuatorTable`]: serde's `deny_unknown_fields` does not reach the
/// unit variant of an internally tagged enum, so `kind = "ideal"` with a stray key
/// would otherwise be accepted silently.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", try_from = "ActuatorTable")]
pub enum Actuator {
    /// The tail takes the (saturated) command at once.
    Ideal,
    /// `udot = (u_cmd - u) / tau`, its magnitude clipped to the rate limit when one is
    /// given. The deflection is then part of the plant state.
    Lag {
        tau_s: f64,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        rate_limit_deg_s: Option<f64>,
    },
}

/// The `[actuator]` table as written, every key of every kind.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorTable {
    pub kind: String,
    pub tau_s: Option<f64>,
    pub rate_limit_deg_s: Option<f64>,
}

impl TryFrom<ActuatorTable> for Actuator {
    type Error = String;

    fn try_from(t: ActuatorTable) -> Result<Actuator, String> {
        match t.kind.as_str() {
            "ideal" => {
                for (key, value) in [("tau_s", t.tau_s), ("rate_limit_deg_s", t.rate_limit_deg_s)] {
                    if let Some(v) = value {
                        return Err(format!(
                            "actuator.{key} = {v}: not a key of kind = \"ideal\" (use kind = \"lag\")"
                        ));
                    }
                }
                Ok(Actuator::Ideal)
            }
            "lag" => Ok(Actuator::Lag {
                tau_s: t
                    .tau_s
                    .ok_or("actuator.tau_s missing: kind = \"lag\" needs its time constant")?,
                rate_limit_deg_s: t.rate_limit_deg_s,
            }),
            other => Err(format!(
                "actuator.kind = {other:?}: expected \"ideal\" or \"lag\""
            )),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Elevator {
    pub limit_rad: f64,
    pub actuator: Actuator,
}

impl Default for Elevator {
    fn default() -> Self {
        Elevator {
            limit_rad: 25f64.to_radians(),
            actuator: Actuator::Ideal,
        }
    }
}

impl Elevator {
    /// The command the tail can follow: clipped to +-limit. NaN stays NaN so that the
    /// caller's validation, not the clip, decides what to do with it (comparisons, not
    /// `f64::max`, which would turn NaN into the limit; and no panic on a bad limit).
    #[inline(always)]
    pub fn saturate(&self, command_rad: f64) -> f64 {
        clip(command_rad, self.limit_rad)
    }

    /// The lag's constants as the integrator uses them.
    #[inline(always)]
    pub(crate) fn lag(&self) -> Lag {
        match self.actuator {
            Actuator::Ideal => Lag {
                inv_tau: 0.0,
                rate_limit_rad_s: f64::INFINITY,
            },
            Actuator::Lag {
                tau_s,
                rate_limit_deg_s,
            } => Lag {
                inv_tau: 1.0 / tau_s,
                rate_limit_rad_s: rate_limit_deg_s.map_or(f64::INFINITY, f64::to_radians),
            },
        }
    }

    pub fn has_lag(&self) -> bool {
        matches!(self.actuator, Actuator::Lag { .. })
    }

    /// Deflection rate of the lagged actuator and its partials
    /// `(rate, d rate / d position, d rate / d command)`; zeros for the ideal one.
    #[inline]
    pub fn rate(&self, position_rad: f64, command_rad: f64) -> (f64, f64, f64) {
        match self.actuator {
            Actuator::Ideal => (0.0, 0.0, 0.0),
            Actuator::Lag { .. } => {
                let lag = self.lag();
                let raw = lag.raw_rate(position_rad, command_rad);
                if raw.abs() > lag.rate_limit_rad_s {
                    (lag.rate(position_rad, command_rad), 0.0, 0.0)
                } else {
                    (raw, -lag.inv_tau, lag.inv_tau)
                }
            }
        }
    }
}

/// `x` clipped to `[-limit, limit]`, NaN kept.
#[inline(always)]
fn clip(x: f64, limit: f64) -> f64 {
    let x = if x < -limit { -limit } else { x };
    if x > limit {
        limit
    } else {
        x
    }
}

/// The first-order lag with its rate limit (infinite when there is none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Lag {
    pub inv_tau: f64,
    pub rate_limit_rad_s: f64,
}

impl Lag {
    #[inline(always)]
    fn raw_rate(self, position_rad: f64, command_rad: f64) -> f64 {
        (command_rad - position_rad) * self.inv_tau
    }

    /// The deflection rate, clipped to the rate limit (branch-free).
    #[inline(always)]
    pub fn rate(self, position_rad: f64, command_rad: f64) -> f64 {
        clip(
            self.raw_rate(position_rad, command_rad),
            self.rate_limit_rad_s,
        )
    }
}
