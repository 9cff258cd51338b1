//! The RK4 substep that `Plant` and `Batch` both run, written once so that a batch
//! of plants and a single plant agree bit for bit.
//!
//! Flat `[f64; 4]` arithmetic, no branches (the model and actuator kind are const
//! parameters), so that the batch loop over plants vectorises; the last
//! combination is ordered for a short dependency chain, since a single plant's step
//! is latency-bound.

use crate::cost::cost_rate;
use crate::elevator::Lag;
use crate::model::{Coefficients, Model, AIRSPEED_M_S};

/// `[alpha, theta, pitch_rate, elevator]`.
pub(crate) type Z = [f64; 4];

/// One RK4 substep: the state it ends in, its stage points (for the sensitivities)
/// and, with `QUAD`, the cost and altitude change it integrates.
pub(crate) struct Substep {
    pub z: Z,
    pub stages: [Z; 4],
    pub cost: f64,
    pub altitude_m: f64,
}

/// The aircraft's equations of motion `(alpha_dot, theta_dot, q_dot)` at `z`.
pub(crate) trait Dynamics: Copy {
    fn derivative(&self, z: &Z) -> (f64, f64, f64);
}

/// The published model, its coefficients literals (`FULL`: the terms in u).
#[derive(Clone, Copy)]
pub(crate) struct Nominal<const FULL: bool>;

impl<const FULL: bool> Dynamics for Nominal<FULL> {
    #[inline(always)]
    fn derivative(&self, z: &Z) -> (f64, f64, f64) {
        let model = if FULL { Model::Full } else { Model::Affine };
        model.derivative_scalar(z[0], z[1], z[2], z[3])
    }
}

/// A drawn plant in its air: perturbed coefficients; the aerodynamic terms see the
/// angle of attack plus the gust's `w_g / V` and the deflection scaled by the
/// elevator's effectiveness (`FULL`: the terms in u). The single env's drawn plant
/// and the vector env's lanes of them (`robust::lanes`) step through this one type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Disturbed<const FULL: bool> {
    pub coefficients: Coefficients,
    pub gust_rad: f64,
    pub effectiveness: f64,
}

impl<const FULL: bool> Dynamics for Disturbed<FULL> {
    #[inline(always)]
    fn derivative(&self, z: &Z) -> (f64, f64, f64) {
        let model = if FULL { Model::Full } else { Model::Affine };
        model.derivative_with(
            &self.coefficients,
            z[0] + self.gust_rad,
            z[1],
            z[2],
            self.effectiveness * z[3],
        )
    }
}

/// `zdot`; without the lag the elevator is held (its rate is not even formed).
#[inline(always)]
fn ode<D: Dynamics, const LAG: bool>(dynamics: D, lag: Lag, z: &Z, c: f64) -> Z {
    let (a, t, q) = dynamics.derivative(z);
    let e = if LAG { lag.rate(z[3], c) } else { 0.0 };
    [a, t, q, e]
}

#[inline(always)]
fn axpy<const LAG: bool>(z: &Z, k: &Z, s: f64) -> Z {
    [
        z[0] + s * k[0],
        z[1] + s * k[1],
        z[2] + s * k[2],
        if LAG { z[3] + s * k[3] } else { z[3] },
    ]
}

/// `z + w (k1 + 2 (k2 + k3)) + w k4`: everything but `w k4` is ready before the
/// last stage.
#[inline(always)]
fn combine(z: f64, k1: f64, k2: f64, k3: f64, k4: f64, w: f64) -> f64 {
    (z + w * (k1 + 2.0 * (k2 + k3))) + w * k4
}

#[inline(always)]
fn quadratures(z: &Z) -> (f64, f64) {
    (
        cost_rate(z[0], z[1], z[2], z[3]),
        AIRSPEED_M_S * crate::sine::sin(z[1] - z[0]),
    )
}

#[inline(always)]
pub(crate) fn substep<const FULL: bool, const LAG: bool, const QUAD: bool>(
    lag: Lag,
    z: Z,
    c: f64,
    h: f64,
) -> Substep {
    substep_with::<Nominal<FULL>, LAG, QUAD>(Nominal::<FULL>, lag, z, c, h)
}

/// `substep` for any dynamics.
#[inline(always)]
pub(crate) fn substep_with<D: Dynamics, const LAG: bool, const QUAD: bool>(
    model: D,
    lag: Lag,
    z: Z,
    c: f64,
    h: f64,
) -> Substep {
    let half = 0.5 * h;
    let w = h / 6.0;
    let y1 = z;
    let k1 = ode::<D, LAG>(model, lag, &y1, c);
    let y2 = axpy::<LAG>(&z, &k1, half);
    let k2 = ode::<D, LAG>(model, lag, &y2, c);
    let y3 = axpy::<LAG>(&z, &k2, half);
    let k3 = ode::<D, LAG>(model, lag, &y3, c);
    let y4 = axpy::<LAG>(&z, &k3, h);
    let k4 = ode::<D, LAG>(model, lag, &y4, c);
    let next = [
        combine(z[0], k1[0], k2[0], k3[0], k4[0], w),
        combine(z[1], k1[1], k2[1], k3[1], k4[1], w),
        combine(z[2], k1[2], k2[2], k3[2], k4[2], w),
        if LAG {
            combine(z[3], k1[3], k2[3], k3[3], k4[3], w)
        } else {
            z[3]
        },
    ];
    let (cost, altitude_m) = if QUAD {
        let (c1, h1) = quadratures(&y1);
        let (c2, h2) = quadratures(&y2);
        let (c3, h3) = quadratures(&y3);
        let (c4, h4) = quadratures(&y4);
        (
            (c1 + 2.0 * (c2 + c3) + c4) * w,
            (h1 + 2.0 * (h2 + h3) + h4) * w,
        )
    } else {
        (0.0, 0.0)
    };
    Substep {
        z: next,
        stages: [y1, y2, y3, y4],
        cost,
        altitude_m,
    }
}
