//! Controllers: one trait for the classical laws here and the adaptive critic's
//! policy in `ac-train`.

use nalgebra::{DMatrix, Vector3, Vector4};

use crate::cost::{q_matrix, R_WEIGHT};
use crate::lqr::lqr;
use crate::model::{a_matrix, b_vector};
use crate::plant::PlantState;

/// A state-feedback law: the elevator command (rad, before the elevator's
/// saturation) for a plant state `[alpha, theta, pitch_rate, elevator]`.
pub trait Controller: Send + Sync {
    fn name(&self) -> &str;
    fn command(&self, state: &PlantState) -> f64;

    /// `commands_rad[i] = command(&states[i])`, bit for bit. The batch flights (envelope
    /// scans, region maps, robust scores) ask for a step's commands at once, so a
    /// controller whose command costs more than a plant step can compute several
    /// together (the adaptive critic's action network takes sixteen in AVX-512 lanes, or
    /// eight in AVX2).
    fn command_many(&self, states: &[PlantState], commands_rad: &mut [f64]) {
        for (c, s) in commands_rad.iter_mut().zip(states) {
            *c = self.command(s);
        }
    }
}

/// `u = -K x` on `[alpha, theta, pitch_rate, elevator]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Linear {
    pub gain: Vector4<f64>,
}

/// The LQR gain of the linearised F-8 for the paper's Q and R, solved natively:
/// `u = -0.052559 x1 + 0.5 x2 + 0.521044 x3`.
pub fn paper_lqr_gain() -> Vector3<f64> {
    let a = DMatrix::from_iterator(3, 3, a_matrix().iter().copied());
    let b = DMatrix::from_iterator(3, 1, b_vector().iter().copied());
    let q = DMatrix::from_iterator(3, 3, q_matrix().iter().copied());
    let r = DMatrix::from_element(1, 1, R_WEIGHT);
    let (k, _) = lqr(&a, &b, &q, &r).expect("the F-8 linearisation is stabilisable");
    Vector3::new(k[(0, 0)], k[(0, 1)], k[(0, 2)])
}

impl Linear {
    pub fn paper() -> Linear {
        let k = paper_lqr_gain();
        Linear {
            gain: Vector4::new(k[0], k[1], k[2], 0.0),
        }
    }
}

impl Controller for Linear {
    fn name(&self) -> &str {
        "linear"
    }
    #[inline]
    fn command(&self, state: &PlantState) -> f64 {
        -self.gain.dot(state)
    }
}

/// Garrard and Jordan's power-series laws with the published coefficients:
/// `u_2nd = u_lin + 0.04 x1^2 - 0.048 x1 x2`,
/// `u_3rd = u_2nd + 0.374 x1^3 - 0.312 x1^2 x2`.
#[derive(Debug, Clone, PartialEq)]
pub struct GarrardJordan {
    pub linear: Linear,
    pub order: u8,
}

impl GarrardJordan {
    pub fn second_order() -> GarrardJordan {
        GarrardJordan {
            linear: Linear::paper(),
            order: 2,
        }
    }
    pub fn third_order() -> GarrardJordan {
        GarrardJordan {
            linear: Linear::paper(),
            order: 3,
        }
    }
}

impl Controller for GarrardJordan {
    fn name(&self) -> &str {
        if self.order == 2 {
            "2nd order"
        } else {
            "3rd order"
        }
    }
    #[inline]
    fn command(&self, state: &PlantState) -> f64 {
        let (x1, x2) = (state[0], state[1]);
        let mut u = self.linear.command(state) + 0.04 * x1 * x1 - 0.048 * x1 * x2;
        if self.order >= 3 {
            u += 0.374 * x1 * x1 * x1 - 0.312 * x1 * x1 * x2;
        }
        u
    }
}

/// The three classical laws of the paper's table, in its order.
pub fn classical() -> Vec<Box<dyn Controller>> {
    vec![
        Box::new(Linear::paper()),
        Box::new(GarrardJordan::second_order()),
        Box::new(GarrardJordan::third_order()),
    ]
}

impl<C: Controller + ?Sized> Controller for Box<C> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn command(&self, state: &PlantState) -> f64 {
        (**self).command(state)
    }
}

impl<C: Controller + ?Sized> Controller for &C {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn command(&self, state: &PlantState) -> f64 {
        (**self).command(state)
    }
}
