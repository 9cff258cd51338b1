//! The quadratic cost of the paper, `J = 1/2 integral (x^T Q x + R u^2) dt`, with
//! `Q = 0.25 I3` and `R = 1`.

use nalgebra::{Matrix3, Vector3};

pub const Q_WEIGHT: f64 = 0.25;
pub const R_WEIGHT: f64 = 1.0;

pub fn q_matrix() -> Matrix3<f64> {
    Matrix3::identity() * Q_WEIGHT
}

/// The integrand `1/2 (x^T Q x + R u^2)`.
#[inline(always)]
pub fn cost_rate(alpha: f64, theta: f64, q: f64, elevator_rad: f64) -> f64 {
    0.5 * (Q_WEIGHT * (alpha * alpha + theta * theta + q * q)
        + R_WEIGHT * elevator_rad * elevator_rad)
}

/// The utility of the discrete problem, `U(x, u) = 1/2 (x^T Q x + R u^2) dt`.
pub fn utility(x: &Vector3<f64>, elevator_rad: f64, dt_s: f64) -> f64 {
    cost_rate(x[0], x[1], x[2], elevator_rad) * dt_s
}
