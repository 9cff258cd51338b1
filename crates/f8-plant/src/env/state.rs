//! Initial states, checked against the spec before an episode starts from them.

use crate::env::error::StateError;
use crate::plant::PlantState;
use crate::spec::EnvSpec;

/// A plant state from `[alpha, theta, q]` (rad, rad, rad/s), or with a lagged actuator
/// optionally `[alpha, theta, q, elevator]`, inside the spec's divergence bounds.
pub fn initial_state(spec: &EnvSpec, values: &[f64]) -> Result<PlantState, StateError> {
    let lag = spec.elevator().has_lag();
    if !(values.len() == 3 || (lag && values.len() == 4)) {
        return Err(StateError::Length {
            values: values.iter().copied().take(8).collect(),
            len: values.len(),
            expected: if lag {
                "3 values [alpha, theta, q] or 4 [alpha, theta, q, elevator]"
            } else {
                "3 values [alpha, theta, q]"
            },
        });
    }
    if let Some(&bad) = values.iter().find(|v| !v.is_finite()) {
        return Err(StateError::NotFinite {
            values: values.to_vec(),
            bad,
        });
    }
    let mut state = PlantState::new(values[0], values[1], values[2], 0.0);
    if values.len() == 4 {
        let limit_rad = spec.elevator_limit_deg.to_radians();
        if values[3].abs() > limit_rad {
            return Err(StateError::ElevatorPastLimit {
                values: values.to_vec(),
                elevator_rad: values[3],
                limit_rad,
                limit_deg: spec.elevator_limit_deg,
            });
        }
        state[3] = values[3];
    }
    if spec.divergence.diverged(&state) {
        let d = &spec.divergence;
        return Err(StateError::Diverged {
            values: values.to_vec(),
            env_id: spec.id.clone(),
            alpha_deg: d.alpha_deg,
            theta_deg: d.theta_deg,
            pitch_rate_deg_s: d.pitch_rate_deg_s,
        });
    }
    Ok(state)
}
