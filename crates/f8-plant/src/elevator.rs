//! The elevator between the controller's command and the tail: saturation at the
//! deflection limit and, optionally, a first-order lag with a rate limit.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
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
    /// caller's validation, not the clip, decides what to do with it.
    #[inline(always)]
    pub fn saturate(&self, command_rad: f64) -> f64 {
        command_rad.max(-self.limit_rad).min(self.limit_rad)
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
            Actuator::Lag {
                tau_s,
                rate_limit_deg_s,
            } => {
                let rate = (command_rad - position_rad) / tau_s;
                match rate_limit_deg_s.map(f64::to_radians) {
                    Some(limit) if rate.abs() > limit => (limit.copysign(rate), 0.0, 0.0),
                    _ => (rate, -1.0 / tau_s, 1.0 / tau_s),
                }
            }
        }
    }
}
