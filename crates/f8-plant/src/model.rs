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

/// The model's coefficients, as magnitudes with the signs of the equations in
/// `Model::derivative_with` (`z_`: the angle-of-attack equation, `m_`: the pitching
/// moment one). The kinematic `q` of alpha_dot and the gravity term in theta^2 are not
/// aerodynamic coefficients and stay out: no uncertainty draws them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Coefficients {
    pub z_alpha: f64,
    pub z_elevator: f64,
    pub z_alpha2: f64,
    pub z_alpha3: f64,
    pub z_alpha2_q: f64,
    pub z_alpha_q: f64,
    pub m_alpha: f64,
    pub m_q: f64,
    pub m_elevator: f64,
    pub m_alpha2: f64,
    pub m_alpha3: f64,
    /// The full model's terms in u (zero effect in the affine model).
    pub z_alpha2_u: f64,
    pub z_alpha_u2: f64,
    pub z_u3: f64,
    pub m_alpha2_u: f64,
    pub m_alpha_u2: f64,
    pub m_u3: f64,
}

impl Coefficients {
    /// Garrard and Jordan's values.
    pub const NOMINAL: Coefficients = Coefficients {
        z_alpha: 0.877,
        z_elevator: 0.215,
        z_alpha2: 0.47,
        z_alpha3: 3.846,
        z_alpha2_q: 1.0,
        z_alpha_q: 0.088,
        m_alpha: 4.208,
        m_q: 0.396,
        m_elevator: 20.967,
        m_alpha2: 0.47,
        m_alpha3: 3.564,
        z_alpha2_u: 0.28,
        z_alpha_u2: 0.47,
        z_u3: 0.63,
        m_alpha2_u: 6.265,
        m_alpha_u2: 46.0,
        m_u3: 61.4,
    };

    /// The coefficients as `(name, value)` in a fixed order (the order the
    /// uncertainty draws them in).
    pub fn named(&self) -> [(&'static str, f64); 17] {
        [
            ("z_alpha", self.z_alpha),
            ("z_elevator", self.z_elevator),
            ("z_alpha2", self.z_alpha2),
            ("z_alpha3", self.z_alpha3),
            ("z_alpha2_q", self.z_alpha2_q),
            ("z_alpha_q", self.z_alpha_q),
            ("m_alpha", self.m_alpha),
            ("m_q", self.m_q),
            ("m_elevator", self.m_elevator),
            ("m_alpha2", self.m_alpha2),
            ("m_alpha3", self.m_alpha3),
            ("z_alpha2_u", self.z_alpha2_u),
            ("z_alpha_u2", self.z_alpha_u2),
            ("z_u3", self.z_u3),
            ("m_alpha2_u", self.m_alpha2_u),
            ("m_alpha_u2", self.m_alpha_u2),
            ("m_u3", self.m_u3),
        ]
    }

    /// Mutable access in the order of `named`.
    pub fn slots(&mut self) -> [&mut f64; 17] {
        [
            &mut self.z_alpha,
            &mut self.z_elevator,
            &mut self.z_alpha2,
            &mut self.z_alpha3,
            &mut self.z_alpha2_q,
            &mut self.z_alpha_q,
            &mut self.m_alpha,
            &mut self.m_q,
            &mut self.m_elevator,
            &mut self.m_alpha2,
            &mut self.m_alpha3,
            &mut self.z_alpha2_u,
            &mut self.z_alpha_u2,
            &mut self.z_u3,
            &mut self.m_alpha2_u,
            &mut self.m_alpha_u2,
            &mut self.m_u3,
        ]
    }
}

impl Default for Coefficients {
    fn default() -> Self {
        Coefficients::NOMINAL
    }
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
    #[inline(always)]
    pub fn derivative_scalar(self, alpha: f64, theta: f64, q: f64, u: f64) -> (f64, f64, f64) {
        self.derivative_with(&Coefficients::NOMINAL, alpha, theta, q, u)
    }

    /// As `derivative_scalar` with the coefficients `c` (a perturbed plant). With
    /// [`Coefficients::NOMINAL`], a constant, the compiler folds them back into the
    /// literals (the unit ones drop out exactly), so the nominal kernel is the one it
    /// always was, bit for bit and as fast.
    ///
    /// The polynomials are grouped as balanced sums of short products rather than
    /// written term by term: a single plant's RK4 step is a chain of four of these,
    /// so their dependency depth, as much as their operation count, sets its speed.
    #[inline(always)]
    pub fn derivative_with(
        self,
        c: &Coefficients,
        alpha: f64,
        theta: f64,
        q: f64,
        u: f64,
    ) -> (f64, f64, f64) {
        let a2 = alpha * alpha;
        // -0.877 a + q - 0.215 u - a^2 q - 0.088 a q - 0.019 theta^2 + 0.47 a^2 + 3.846 a^3
        let linear = (q - c.z_alpha * alpha) - (c.z_elevator * u + (0.019 * theta) * theta);
        let cubic =
            a2 * (c.z_alpha2 + c.z_alpha3 * alpha) - q * (c.z_alpha2_q * a2 + c.z_alpha_q * alpha);
        // -4.208 a - 0.396 q - 20.967 u - 0.47 a^2 - 3.564 a^3
        let q_linear = (-c.m_q * q - c.m_elevator * u) - c.m_alpha * alpha;
        let q_cubic = a2 * (c.m_alpha2 + c.m_alpha3 * alpha);
        if self == Model::Full {
            // + 0.28 a^2 u + 0.47 a u^2 + 0.63 u^3 and + 6.265 a^2 u + 46 a u^2 + 61.4 u^3
            let u2 = u * u;
            let alpha_u = (c.z_alpha2_u * a2) * u + u2 * (c.z_alpha_u2 * alpha + c.z_u3 * u);
            let q_u = (c.m_alpha2_u * a2) * u + u2 * (c.m_alpha_u2 * alpha + c.m_u3 * u);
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

    /// [`Model::jacobians`] of the model with the coefficients `c` (a drawn plant).
    /// Each term is `jacobians`' own with its literal written as the coefficient it
    /// comes from, in the same order, so for [`Coefficients::NOMINAL`] the two agree
    /// bit for bit but in the full model's `3 * 0.63 u^2` (the literal 1.89 is not the
    /// product's rounding).
    pub fn jacobians_with(
        self,
        c: &Coefficients,
        x: &Vector3<f64>,
        elevator_rad: f64,
    ) -> (Matrix3<f64>, Vector3<f64>) {
        let (alpha, theta, q, u) = (x[ALPHA], x[THETA], x[PITCH_RATE], elevator_rad);
        let a2 = alpha * alpha;
        let mut dfdx = Matrix3::new(-c.z_alpha, 0.0, 1.0, 0.0, 0.0, 1.0, -c.m_alpha, 0.0, -c.m_q);
        dfdx[(0, 0)] += -2.0 * c.z_alpha2_q * alpha * q - c.z_alpha_q * q
            + 2.0 * c.z_alpha2 * alpha
            + 3.0 * c.z_alpha3 * a2;
        dfdx[(0, 1)] += -0.038 * theta;
        dfdx[(0, 2)] += -c.z_alpha2_q * a2 - c.z_alpha_q * alpha;
        dfdx[(2, 0)] += -2.0 * c.m_alpha2 * alpha - 3.0 * c.m_alpha3 * a2;
        let mut dfdu = Vector3::new(-c.z_elevator, 0.0, -c.m_elevator);
        if self == Model::Full {
            let u2 = u * u;
            dfdx[(0, 0)] += 2.0 * c.z_alpha2_u * alpha * u + c.z_alpha_u2 * u2;
            dfdx[(2, 0)] += 2.0 * c.m_alpha2_u * alpha * u + c.m_alpha_u2 * u2;
            dfdu[0] += c.z_alpha2_u * a2 + 2.0 * c.z_alpha_u2 * alpha * u + 3.0 * c.z_u3 * u2;
            dfdu[2] += c.m_alpha2_u * a2 + 2.0 * c.m_alpha_u2 * alpha * u + 3.0 * c.m_u3 * u2;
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
