//! The F-8 short-period equations of motion: the control-affine model of the paper
//! (eq. 6) and Garrard and Jordan's full model with the terms in u.
//!
//! State x = [alpha, theta, pitch_rate] (rad, rad, rad/s), perturbations from trim;
//! u = elevator (tail) deflection in rad, positive nose down.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// True airspeed at Mach 0.85, 30,000 ft (ISA: a = 303.2 m/s), the flight condition
/// the coefficients below were linearised at.
pub const AIRSPEED_M_S: f64 = 257.7;

pub const ALPHA: usize = 0;
pub const THETA: usize = 1;
pub const PITCH_RATE: usize = 2;

/// The linearisation at trim, `A` of `xdot = A x + phi(x) + b u`.
pub fn a_matrix() -> Matrix3<f64> {
    Matrix3::new(-0.877, 0.0, 1.0, 0.0, 0.0, 1.0, -4.208, 0.0, -0.396)
}

/// The control column `b`.
pub fn b_vector() -> Vector3<f64> {
    Vector3::new(-0.215, 0.0, -20.967)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Model {
    /// The paper's `xdot = A x + phi(x) + b u`.
    #[default]
    Affine,
    /// Garrard and Jordan's model: the affine one plus the terms in u.
    Full,
}

impl Model {
    pub fn name(self) -> &'static str {
        match self {
            Model::Affine => "affine",
            Model::Full => "full",
        }
    }

    /// `(alpha_dot, theta_dot, pitch_rate_dot)` on scalars: the form the batch
    /// loops vectorise.
    ///
    /// The polynomials are grouped as balanced sums of short products rather than
    /// written term by term: a single plant's RK4 step is a chain of four of these,
    /// so their dependency depth, as much as their operation count, sets its speed.
    #[inline(always)]
    pub fn derivative_scalar(self, alpha: f64, theta: f64, q: f64, u: f64) -> (f64, f64, f64) {
        let a2 = alpha * alpha;
        // -0.877 a + q - 0.215 u - a^2 q - 0.088 a q - 0.019 theta^2 + 0.47 a^2 + 3.846 a^3
        let linear = (q - 0.877 * alpha) - (0.215 * u + (0.019 * theta) * theta);
        let cubic = a2 * (0.47 + 3.846 * alpha) - q * (a2 + 0.088 * alpha);
        // -4.208 a - 0.396 q - 20.967 u - 0.47 a^2 - 3.564 a^3
        let q_linear = (-0.396 * q - 20.967 * u) - 4.208 * alpha;
        let q_cubic = a2 * (0.47 + 3.564 * alpha);
        if self == Model::Full {
            // + 0.28 a^2 u + 0.47 a u^2 + 0.63 u^3 and + 6.265 a^2 u + 46 a u^2 + 61.4 u^3
            let u2 = u * u;
            let alpha_u = (0.28 * a2) * u + u2 * (0.47 * alpha + 0.63 * u);
            let q_u = (6.265 * a2) * u + u2 * (46.0 * alpha + 61.4 * u);
            ((linear + cubic) + alpha_u, q, (q_linear - q_cubic) + q_u)
        } else {
            (linear + cubic, q, q_linear - q_cubic)
        }
    }

    /// `xdot = f(x, u)`.
    #[inline]
    pub fn derivative(self, x: &Vector3<f64>, elevator_rad: f64) -> Vector3<f64> {
        let (a, t, q) = self.derivative_scalar(x[ALPHA], x[THETA], x[PITCH_RATE], elevator_rad);
        Vector3::new(a, t, q)
    }

    /// The analytic Jacobians `(df/dx, df/du)` at `(x, u)`.
    pub fn jacobians(self, x: &Vector3<f64>, elevator_rad: f64) -> (Matrix3<f64>, Vector3<f64>) {
        let (alpha, theta, q, u) = (x[ALPHA], x[THETA], x[PITCH_RATE], elevator_rad);
        let a2 = alpha * alpha;
        let mut dfdx = a_matrix();
        // phi's partial derivatives.
        dfdx[(0, 0)] += -2.0 * alpha * q - 0.088 * q + 0.94 * alpha + 11.538 * a2;
        dfdx[(0, 1)] += -0.038 * theta;
        dfdx[(0, 2)] += -a2 - 0.088 * alpha;
        dfdx[(2, 0)] += -0.94 * alpha - 10.692 * a2;
        let mut dfdu = b_vector();
        if self == Model::Full {
            let u2 = u * u;
            dfdx[(0, 0)] += 0.56 * alpha * u + 0.47 * u2;
            dfdx[(2, 0)] += 12.53 * alpha * u + 46.0 * u2;
            dfdu[0] += 0.28 * a2 + 0.94 * alpha * u + 1.89 * u2;
            dfdu[2] += 6.265 * a2 + 92.0 * alpha * u + 184.2 * u2;
        }
        (dfdx, dfdu)
    }
}

impl std::str::FromStr for Model {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "affine" => Ok(Model::Affine),
            "full" => Ok(Model::Full),
            other => Err(format!(
                "unknown model {other:?}: expected \"affine\" or \"full\""
            )),
        }
    }
}
