//! The values each spec number may take. Every bound keeps a spec inside what the
//! plant integrates meaningfully and what a caller can afford to run; the reason is
//! given with each.

use super::Interval;

/// The control interval, s. With the command held over each interval the closed
/// loop is sampled-data: the 3rd-order law (RK4, one substep) still settles from 1
/// and 25 deg starts at 0.15 s (0.12 s with the 0.05 s elevator lag) but no longer at
/// 0.2 s, against short-period time constants of ~0.3 s. 0.1 s keeps a margin below
/// that; and from anywhere inside the widest divergence bounds one step at 0.1 s
/// stays finite (so a departure ends the episode on numbers, not NaN).
pub const DT_S: Interval = Interval::above(0.0, 0.1);

/// RK4 steps per control interval. 1000 at the largest `dt_s` is a 1e-4 s step, far
/// finer than the dynamics need, and tens of microseconds per control interval: more only
/// holds the caller (Python's GIL, for one) for nothing.
pub const SUBSTEPS: Interval = Interval::closed(1.0, 1000.0);

/// Control intervals (`dt_s`) over which one env step holds the agent's command. As
/// with `SUBSTEPS`: at 1000 one decision spans 100 s at the largest `dt_s`, longer
/// than any recovery, and more is one env step holding its caller for nothing.
pub const ACTION_REPEAT: Interval = Interval::closed(1.0, 1000.0);

/// The episode length, s. A stall recovery takes seconds; an hour is far past any
/// use and keeps the control intervals of an episode countable.
pub const HORIZON_S: Interval = Interval::above(0.0, 3600.0);

/// Control intervals in the horizon (`horizon_s / dt_s`). A recorded flight keeps a
/// sample per interval (64 bytes): 1e7 of them is ~640 MB, the most an episode may
/// cost in memory.
pub const MAX_EPISODE_STEPS: usize = 10_000_000;

/// The elevator's saturation, deg. Past 90 deg the tail points the other way: no
/// deflection limit.
pub const ELEVATOR_LIMIT_DEG: Interval = Interval::open(0.0, 90.0);

/// The cost added at divergence. Recovery costs are O(0.1-10); at 1e6 a float32
/// return (the RL libraries' type) still resolves them to 1e6 * 2^-24 = 0.06, above
/// that the penalty drowns the cost it is meant to sit beside.
pub const DIVERGENCE_PENALTY: Interval = Interval::closed(0.0, 1e6);

/// The elevator lag's time constant, s. Real actuators are ~0.05 s; 10 s is 30 times
/// the short period's time constants, a tail that barely moves within a recovery:
/// beyond that it is no actuator. (The lower end is set by the integration step:
/// see `SpecError::LagTooFast`.)
pub const TAU_S: Interval = Interval::above(0.0, 10.0);

/// The elevator's rate limit, deg/s. At 1e4 deg/s the full 50 deg of travel takes
/// 5 ms, no limit at all at these time scales: leave the key out instead.
pub const RATE_LIMIT_DEG_S: Interval = Interval::above(0.0, 1e4);

/// `recovery.tolerance_deg` and `recovery.band_deg`. The stall angle is 23.5 deg: a
/// state "recovered" within more than 45 deg of trim says nothing.
pub const RECOVERY_DEG: Interval = Interval::above(0.0, 45.0);

/// `divergence.alpha_deg` and `divergence.theta_deg`. The states are unwrapped
/// perturbation angles: past 180 deg the aircraft has turned over, departed by any
/// reading.
pub const DIVERGENCE_ANGLE_DEG: Interval = Interval::above(0.0, 180.0);

/// `divergence.pitch_rate_deg_s`: 10 revolutions a second, beyond any airframe.
/// Together with the angle bounds, the box from which one step at the largest
/// `dt_s` stays finite.
pub const DIVERGENCE_PITCH_RATE_DEG_S: Interval = Interval::above(0.0, 3600.0);

/// `reward.l1_weight`, 1/s. At 100 a 1 deg error pays 1.7 per second, a thousand times
/// the quadratic cost's 1.5e-4: the variant already outweighs the paper's cost by far,
/// and more only drowns it.
pub const REWARD_L1_WEIGHT: Interval = Interval::closed(0.0, 100.0);

/// `reward.tolerance_bonus_per_s`, 1/s. A recovery from 35 deg costs about 0.3 (J);
/// at 100 a second inside the tolerance is worth 300 of them, and more only drowns the
/// paper's cost further.
pub const REWARD_TOLERANCE_BONUS_PER_S: Interval = Interval::closed(0.0, 100.0);

/// `uncertainty.*`: the fraction each coefficient may move. At 0.5 a coefficient is
/// anywhere from half to one and a half times its value, past any wind-tunnel or
/// flight-test uncertainty of a fitted model; at 1 a coefficient could vanish or
/// double, and the aircraft is no longer the F-8.
pub const UNCERTAINTY_FRACTION: Interval = Interval::closed(0.0, 0.5);

/// `turbulence.sigma_w_m_s` and `|turbulence.gust_amplitude_m_s|`: 30 m/s is past
/// the severe turbulence (10^-5 probability of exceedance) of MIL-F-8785C at any
/// altitude (about 6 m/s at 30,000 ft), and 7 deg of angle of attack at 257.7 m/s.
pub const GUST_SPEED_M_S: Interval = Interval::closed(0.0, 30.0);

/// `turbulence.scale_length_m` and `turbulence.gust_length_m`: from a metre (shorter
/// than the airframe) to 100 km (a correlation time of minutes).
pub const GUST_LENGTH_M: Interval = Interval::closed(1.0, 1e5);

/// `turbulence.gust_start_s` and `fault.time_s`: within the longest horizon.
pub const EVENT_TIME_S: Interval = Interval::closed(0.0, 3600.0);

/// `sensor.noise_std_deg`: 10 deg (deg/s) of noise is no sensor.
pub const SENSOR_NOISE_DEG: Interval = Interval::closed(0.0, 10.0);

/// `sensor.bias_deg`: +-10 deg (deg/s).
pub const SENSOR_BIAS_DEG: Interval = Interval::closed(-10.0, 10.0);

/// `sensor.delay_intervals`: 100 control intervals is a second at the paper's dt,
/// three times the short period's time constants; each sub-env keeps that many past
/// states.
pub const SENSOR_DELAY_INTERVALS: Interval = Interval::closed(0.0, 100.0);

/// `fault.effectiveness`: the fraction of the tail's effect left, from none to all.
pub const EFFECTIVENESS: Interval = Interval::closed(0.0, 1.0);
