//! The targets of dual heuristic programming (DHP), for any discrete dynamics
//! `x+ = F(x, u)` with exact sensitivities, any critic `lambda(x)` and any action law.
//!
//! With `U(x, u) = 1/2 (x^T Q x + r u^2) dt`:
//! - action target: the stationary point of `U(x, u) + J(F(x, u))` in u,
//!   `dU/du + (dF/du)^T lambda(x+) = 0`, which for a quadratic `U` is the paper's
//!   `u* = -(r dt)^-1 (dF/du)^T lambda(x+)`. `x+` depends on u, so it is solved by
//!   Gauss-Newton steps (the curvature is `r dt + dF/du^T (d lambda/dx) dF/du`, the
//!   critic's Jacobian standing in for the Hessian of J), each projected onto the
//!   elevator limit;
//! - critic target: `lambda*(x) = dU/dx + (dF/dx)^T lambda(x+)
//!   + (du/dx)^T [dU/du + (dF/du)^T lambda(x+)]`.
//!
//! Along a trajectory of the held action network the critic target can be chained:
//! `lambda(x+)` is replaced by `(1 - beta) lambda(x+) + beta lambda*(x+)` (DHP(beta), the
//! value-gradient learning of Fairbank and Alonso). `beta = 0` is the paper's one-step
//! target; `beta = 1` is the exact costate of the held policy along the trajectory,
//! bootstrapped by the critic only at its end. Every `beta` has the same fixed point:
//! the costate of the optimal policy.

use nalgebra::{Matrix4, Vector4};

use f8_plant::model::Coefficients;
use f8_plant::{Plant, PlantState, Sensitivities};

/// One step of the dynamics: the next state and the sensitivities of the step, on the
/// first `state_dim()` components (the others are zero).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    pub next: PlantState,
    pub dfdx: Matrix4<f64>,
    pub dfdu: Vector4<f64>,
}

pub trait Dynamics {
    /// 3, or 4 when the elevator position is a state.
    fn state_dim(&self) -> usize;
    /// The elevator limit, rad: the command is clipped to +-this.
    fn limit_rad(&self) -> f64;
    /// `F(x, clip(u))` and its derivatives with respect to x and to the clipped u.
    fn transition(&self, x: &PlantState, command_rad: f64) -> Transition;
}

/// Keep the top-left `n x n` block and the first `n` entries.
fn truncate(n: usize, dfdx: Matrix4<f64>, dfdu: Vector4<f64>) -> (Matrix4<f64>, Vector4<f64>) {
    let mut a = Matrix4::zeros();
    let mut b = Vector4::zeros();
    a.view_mut((0, 0), (n, n))
        .copy_from(&dfdx.view((0, 0), (n, n)));
    b.rows_mut(0, n).copy_from(&dfdu.rows(0, n));
    (a, b)
}

/// The plant's RK4 map. With the ideal actuator the plant's 4th component is the
/// applied command, not a state, and is dropped. With a rate-limited lag the exact
/// `dF/du` vanishes whenever the rate limit binds (the command then has no local
/// effect), which would leave the action target without a gradient; `straight_through`
/// takes the sensitivities of the same lag without the rate limit instead (the next
/// state stays the true one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantDynamics {
    pub plant: Plant,
    pub straight_through: bool,
    /// A drawn plant's coefficients (robust training, `crate::drawn`); `None`: the
    /// published model, stepped by its own kernels.
    pub coefficients: Option<Coefficients>,
}

impl PlantDynamics {
    fn step(&self, plant: &Plant, x: &PlantState, command_rad: f64) -> (PlantState, Sensitivities) {
        match &self.coefficients {
            None => plant.step_with_sensitivities(x, command_rad),
            Some(c) => plant.step_with_sensitivities_of(c, x, command_rad),
        }
    }
}

impl Dynamics for PlantDynamics {
    fn state_dim(&self) -> usize {
        self.plant.state_dim()
    }

    fn limit_rad(&self) -> f64 {
        self.plant.elevator.limit_rad
    }

    fn transition(&self, x: &PlantState, command_rad: f64) -> Transition {
        let (next, sens) = self.step(&self.plant, x, command_rad);
        let sens = match self.plant.elevator.actuator {
            f8_plant::Actuator::Lag {
                tau_s,
                rate_limit_deg_s: Some(_),
            } if self.straight_through => {
                let mut free = self.plant;
                free.elevator.actuator = f8_plant::Actuator::Lag {
                    tau_s,
                    rate_limit_deg_s: None,
                };
                self.step(&free, x, command_rad).1
            }
            _ => sens,
        };
        let (dfdx, dfdu) = truncate(self.state_dim(), sens.dfdx, sens.dfdu);
        Transition { next, dfdx, dfdu }
    }
}

/// A linear map `x+ = A x + B clip(u)`: the linearised plant of the Riccati tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearDynamics {
    pub n: usize,
    pub a: Matrix4<f64>,
    pub b: Vector4<f64>,
    pub limit_rad: f64,
}

impl Dynamics for LinearDynamics {
    fn state_dim(&self) -> usize {
        self.n
    }

    fn limit_rad(&self) -> f64 {
        self.limit_rad
    }

    fn transition(&self, x: &PlantState, command_rad: f64) -> Transition {
        let u = command_rad.clamp(-self.limit_rad, self.limit_rad);
        let mut masked = Vector4::zeros();
        masked.rows_mut(0, self.n).copy_from(&x.rows(0, self.n));
        Transition {
            next: self.a * masked + self.b * u,
            dfdx: self.a,
            dfdu: self.b,
        }
    }
}

/// `U(x, u) = 1/2 (sum_i q_i x_i^2 + r u^2) dt`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Utility {
    /// Diagonal of Q over the state (zero beyond the state's dimension).
    pub q: Vector4<f64>,
    pub r: f64,
    pub dt_s: f64,
}

impl Utility {
    pub fn value(&self, x: &PlantState, u: f64) -> f64 {
        0.5 * (self.q.component_mul(x).dot(x) + self.r * u * u) * self.dt_s
    }

    pub fn dx(&self, x: &PlantState) -> Vector4<f64> {
        self.q.component_mul(x) * self.dt_s
    }

    pub fn du(&self, u: f64) -> f64 {
        self.r * u * self.dt_s
    }
}

/// `lambda(x)` and its Jacobian.
pub trait Costate {
    fn costate(&self, x: &PlantState) -> Vector4<f64>;
    fn costate_with_jacobian(&self, x: &PlantState) -> (Vector4<f64>, Matrix4<f64>);
}

/// The command before the elevator's clip, `v(x)`, and `dv/dx`; the policy is
/// `u = clip(v(x))`.
pub trait ActionLaw {
    fn preclip(&self, x: &PlantState) -> f64;
    fn preclip_with_gradient(&self, x: &PlantState) -> (f64, Vector4<f64>);
}

/// `lambda = P x`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearCostate(pub Matrix4<f64>);

impl Costate for LinearCostate {
    fn costate(&self, x: &PlantState) -> Vector4<f64> {
        self.0 * x
    }
    fn costate_with_jacobian(&self, x: &PlantState) -> (Vector4<f64>, Matrix4<f64>) {
        (self.0 * x, self.0)
    }
}

/// `v = -K x`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearAction(pub Vector4<f64>);

impl ActionLaw for LinearAction {
    fn preclip(&self, x: &PlantState) -> f64 {
        -self.0.dot(x)
    }
    fn preclip_with_gradient(&self, x: &PlantState) -> (f64, Vector4<f64>) {
        (-self.0.dot(x), -self.0)
    }
}

/// The policy's command and `du/dx`: zero where the clip is active.
pub fn policy<A: ActionLaw + ?Sized>(
    action: &A,
    x: &PlantState,
    limit_rad: f64,
) -> (f64, Vector4<f64>) {
    let (v, g) = action.preclip_with_gradient(x);
    if v.abs() < limit_rad {
        (v, g)
    } else {
        (limit_rad.copysign(v), Vector4::zeros())
    }
}

/// The action target at `x`: the unprojected solution `v*` of the stationarity
/// condition (its clip is the constrained optimum: beyond the limit it only says which
/// way the elevator is pushed, and is returned as far as `overshoot * limit`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActionTarget {
    pub preclip: f64,
    /// `dU/du + dF/du^T lambda(x+)` at the clipped target: zero inside the limit.
    pub gradient: f64,
}

/// How the action target is searched.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActionSearch {
    /// Points of the grid over `[-limit, limit]` on which `Q(u) = U(x, u) + J(F(x, u))`
    /// is compared (by integrating its slope, the critic giving `dJ/dx`); fewer than 2:
    /// no grid, Gauss-Newton from `start`. The grid finds the global minimum where `Q`
    /// is not convex in u (the full model: at high alpha a large deflection loses
    /// effectiveness).
    pub grid_points: usize,
    /// Gauss-Newton refinements after the grid.
    pub iterations: usize,
    pub overshoot: f64,
}

/// Slope and Gauss-Newton curvature of `Q(u)` (the critic's Jacobian standing in for
/// the Hessian of J).
fn slope<D: Dynamics + ?Sized, C: Costate + ?Sized>(
    dynamics: &D,
    utility: &Utility,
    critic: &C,
    x: &PlantState,
    u: f64,
) -> (f64, f64) {
    let t = dynamics.transition(x, u);
    let (lambda, jac) = critic.costate_with_jacobian(&t.next);
    let gradient = utility.du(u) + t.dfdu.dot(&lambda);
    let sym = (jac + jac.transpose()) * 0.5;
    let curvature = utility.r * utility.dt_s + t.dfdu.dot(&(sym * t.dfdu)).max(0.0);
    (gradient, curvature)
}

pub fn action_target<D: Dynamics + ?Sized, C: Costate + ?Sized>(
    dynamics: &D,
    utility: &Utility,
    critic: &C,
    x: &PlantState,
    start_rad: f64,
    search: &ActionSearch,
) -> ActionTarget {
    let limit = dynamics.limit_rad();
    let (mut lo, mut hi) = (-limit, limit);
    let mut u = start_rad.clamp(-limit, limit);
    if search.grid_points >= 2 {
        let m = search.grid_points - 1;
        let grid = |i: usize| -limit + 2.0 * limit * i as f64 / m as f64;
        let mut q = 0.0;
        let mut previous = slope(dynamics, utility, critic, x, grid(0)).0;
        let (mut best, mut best_q) = (0, 0.0);
        for i in 1..=m {
            let g = slope(dynamics, utility, critic, x, grid(i)).0;
            q += 0.5 * (previous + g) * (grid(i) - grid(i - 1));
            previous = g;
            if q < best_q {
                best = i;
                best_q = q;
            }
        }
        u = grid(best);
        lo = grid(best.saturating_sub(1));
        hi = grid((best + 1).min(m));
    }
    let mut unconstrained = u;
    let mut gradient = 0.0;
    for _ in 0..search.iterations.max(1) {
        let (g, h) = slope(dynamics, utility, critic, x, u);
        gradient = g;
        unconstrained = u - g / h;
        let next = unconstrained.clamp(lo, hi);
        let moved = (next - u).abs();
        u = next;
        if moved < 1e-12 {
            break;
        }
    }
    // Only at the limit does the unconstrained step point past it.
    let preclip = if u.abs() < limit { u } else { unconstrained };
    ActionTarget {
        preclip: preclip.clamp(-search.overshoot * limit, search.overshoot * limit),
        gradient,
    }
}

/// The paper's one-step critic target at `x` for the held action law.
pub fn critic_target<D, C, A>(
    dynamics: &D,
    utility: &Utility,
    critic: &C,
    action: &A,
    x: &PlantState,
) -> Vector4<f64>
where
    D: Dynamics + ?Sized,
    C: Costate + ?Sized,
    A: ActionLaw + ?Sized,
{
    let (u, du_dx) = policy(action, x, dynamics.limit_rad());
    let t = dynamics.transition(x, u);
    let next = critic.costate(&t.next);
    chain(utility, x, u, &du_dx, &t, &next)
}

/// `dU/dx + dF/dx^T l + du/dx [dU/du + dF/du^T l]`.
fn chain(
    utility: &Utility,
    x: &PlantState,
    u: f64,
    du_dx: &Vector4<f64>,
    t: &Transition,
    next: &Vector4<f64>,
) -> Vector4<f64> {
    let bracket = utility.du(u) + t.dfdu.dot(next);
    utility.dx(x) + t.dfdx.transpose() * next + du_dx * bracket
}

/// One flown trajectory of the held action law, with what the targets need.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollout {
    /// `x_0 .. x_N`.
    pub states: Vec<PlantState>,
    /// The clipped commands `u_0 .. u_{N-1}`.
    pub commands: Vec<f64>,
    pub policy_gradients: Vec<Vector4<f64>>,
    pub transitions: Vec<Transition>,
    /// Stopped early by `stop` (left the domain or diverged).
    pub stopped: bool,
}

/// Fly `action` from `x0` for `steps` intervals or until `stop(state)`.
pub fn rollout<D, A>(
    dynamics: &D,
    action: &A,
    x0: &PlantState,
    steps: usize,
    stop: impl Fn(&PlantState) -> bool,
) -> Rollout
where
    D: Dynamics + ?Sized,
    A: ActionLaw + ?Sized,
{
    let mut r = Rollout {
        states: vec![*x0],
        commands: Vec::with_capacity(steps),
        policy_gradients: Vec::with_capacity(steps),
        transitions: Vec::with_capacity(steps),
        stopped: false,
    };
    let mut x = *x0;
    for _ in 0..steps {
        let (u, g) = policy(action, &x, dynamics.limit_rad());
        let t = dynamics.transition(&x, u);
        r.commands.push(u);
        r.policy_gradients.push(g);
        r.transitions.push(t);
        x = t.next;
        r.states.push(x);
        if stop(&x) {
            r.stopped = true;
            break;
        }
    }
    r
}

/// DHP(beta) critic targets at `x_0 .. x_{N-1}` of a rollout.
pub fn costate_targets<C: Costate + ?Sized>(
    rollout: &Rollout,
    utility: &Utility,
    critic: &C,
    beta: f64,
) -> Vec<Vector4<f64>> {
    let n = rollout.commands.len();
    let mut targets = vec![Vector4::zeros(); n];
    let mut chained = critic.costate(&rollout.states[n]);
    for k in (0..n).rev() {
        let next = if beta >= 1.0 {
            chained
        } else {
            let own = critic.costate(&rollout.states[k + 1]);
            if beta <= 0.0 {
                own
            } else {
                own * (1.0 - beta) + chained * beta
            }
        };
        chained = chain(
            utility,
            &rollout.states[k],
            rollout.commands[k],
            &rollout.policy_gradients[k],
            &rollout.transitions[k],
            &next,
        );
        targets[k] = chained;
    }
    targets
}
