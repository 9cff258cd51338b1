//! The env core: `Env` against the plant it steps, `VectorEnv` against N `Env`s (bit
//! for bit, for random actions, resets and specs), the batched flights and the
//! envelope search against the protocol, and the errors.

use f8_plant::elevator::Actuator;
use f8_plant::env::{
    fly_batch, initial_state, Autoreset, ControllerPolicy, Env, EnvError, StateError, VectorEnv,
    MAX_ENVS,
};
use f8_plant::protocol::{alpha_state, fly_one};
use f8_plant::{
    classical, envelope, Controller, Criterion, EnvSpec, EnvelopeOptions, GarrardJordan, Model,
    PlantState,
};
use proptest::prelude::*;

pub(crate) fn spec_with(
    model: Model,
    lag: bool,
    dt_s: f64,
    action_repeat: u32,
    horizon_s: f64,
) -> EnvSpec {
    let spec = EnvSpec {
        model,
        dt_s,
        action_repeat,
        horizon_s,
        actuator: if lag {
            Actuator::Lag {
                tau_s: 0.05,
                rate_limit_deg_s: Some(60.0),
            }
        } else {
            Actuator::Ideal
        },
        ..EnvSpec::default()
    };
    spec.validate().expect("a valid spec");
    spec
}

pub(crate) fn state(alpha_deg: f64, theta_deg: f64, q_deg_s: f64) -> PlantState {
    PlantState::new(
        alpha_deg.to_radians(),
        theta_deg.to_radians(),
        q_deg_s.to_radians(),
        0.0,
    )
}

#[test]
fn one_env_step_is_the_plant_step_with_its_reward_and_metrics() {
    let spec = EnvSpec::default();
    let plant = spec.plant();
    let mut env = Env::new(&spec);
    let s0 = state(30.0, 0.0, 0.0);
    env.reset(s0);
    let t = env.step(-0.4).unwrap();
    let out = plant.step(&s0, -0.4 * 25f64.to_radians());
    assert_eq!(*env.state(), out.state);
    assert_eq!(t.reward, -out.cost);
    assert!(!t.terminated && !t.truncated);
    assert_eq!(t.elevator_rad, -0.4 * 25f64.to_radians());
    assert_eq!(env.metrics().unwrap().steps, 1);
    // Clipped to the limit, not refused.
    let t = env.step(7.0).unwrap();
    assert_eq!(t.elevator_rad, 25f64.to_radians());
}

#[test]
fn the_env_refuses_steps_out_of_order_and_non_finite_actions() {
    let spec = EnvSpec::default();
    let mut env = Env::new(&spec);
    assert_eq!(env.step(0.0), Err(EnvError::NotReset));
    assert_eq!(env.metrics(), Err(EnvError::NotReset));
    env.reset(state(20.0, 0.0, 0.0));
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let err = env.step(bad).unwrap_err();
        assert!(err.to_string().contains("not a finite number"), "{err}");
    }
    assert_eq!(env.steps(), 0, "a refused action changes nothing");
    env.set_max_steps(Some(2)).unwrap();
    env.reset(state(20.0, 0.0, 0.0));
    env.step(0.0).unwrap();
    assert!(env.step(0.0).unwrap().truncated);
    assert_eq!(env.step(0.0), Err(EnvError::EpisodeEnded));
    assert_eq!(
        env.set_max_steps(Some(0)),
        Err(EnvError::ZeroEpisodeSteps(0))
    );
}

#[test]
fn action_repeat_holds_the_command_over_k_intervals_and_sums_their_rewards() {
    let spec = spec_with(Model::Affine, false, 0.01, 7, 30.0);
    let plant = spec.plant();
    let mut env = Env::new(&spec);
    let s0 = state(28.0, 1.0, -2.0);
    env.reset(s0);
    let t = env.step(0.3).unwrap();
    let (mut s, mut reward) = (s0, 0.0);
    for k in 0..7 {
        let out = plant.step(&s, 0.3 * 25f64.to_radians());
        reward = if k == 0 { -out.cost } else { reward - out.cost };
        s = out.state;
    }
    assert_eq!(*env.state(), s);
    assert_eq!(t.reward, reward);
    assert_eq!(env.intervals(), 7);
    // 3000 intervals in 30 s: 428 steps of 7 and a last one of 4.
    let mut steps = 1;
    while !env.step(0.0).unwrap().truncated {
        steps += 1;
    }
    assert_eq!(steps + 1, 429);
    assert_eq!(env.metrics().unwrap().steps, 3000);
}

#[test]
fn the_l1_reward_variant_pays_its_term_per_interval_and_leaves_the_metrics_alone() {
    let mut spec = spec_with(Model::Affine, false, 0.01, 5, 30.0);
    let plain = spec.clone();
    spec.reward.l1_weight = 1.0;
    let (mut env, mut paper) = (Env::new(&spec), Env::new(&plain));
    let s0 = state(30.0, 2.0, -3.0);
    env.reset(s0);
    paper.reset(s0);
    let plant = spec.plant();
    let (mut s, mut reward) = (s0, 0.0);
    for _ in 0..5 {
        let out = plant.step(&s, 0.2 * 25f64.to_radians());
        s = out.state;
        reward += -out.cost - 0.01 * (s[0].abs() + s[1].abs() + s[2].abs());
    }
    let (t, p) = (env.step(0.2).unwrap(), paper.step(0.2).unwrap());
    assert!(
        (t.reward - reward).abs() < 1e-15,
        "{} vs {reward}",
        t.reward
    );
    assert!(
        t.reward < p.reward - 0.01,
        "the L1 term is paid: {} vs {}",
        t.reward,
        p.reward
    );
    loop {
        let (t, p) = (env.step(-0.3).unwrap(), paper.step(-0.3).unwrap());
        assert_eq!((t.terminated, t.truncated), (p.terminated, p.truncated));
        if t.terminated || t.truncated {
            break;
        }
    }
    // The scores are the paper's: same J, same recovery, whatever the reward.
    assert_eq!(env.metrics().unwrap(), paper.metrics().unwrap());
}

#[test]
fn the_tolerance_bonus_is_paid_for_each_interval_that_ends_inside_the_tolerance() {
    for lag in [false, true] {
        let mut spec = spec_with(Model::Affine, lag, 0.01, 1, 30.0);
        spec.reward.l1_weight = 2.0;
        let plain = spec.clone();
        spec.reward.tolerance_bonus_per_s = 0.1;
        let tolerance = spec.recovery.tolerance_deg.to_radians();
        let (mut env, mut without) = (Env::new(&spec), Env::new(&plain));
        let mut counts = [0; 2];
        // From inside the tolerance, from a start that leaves it and from one outside.
        for s0 in [
            state(0.05, -0.05, 0.02),
            state(0.09, 0.0, 0.09),
            state(0.0, 0.3, 0.0),
        ] {
            env.reset(s0);
            without.reset(s0);
            for _ in 0..20 {
                let (t, w) = (env.step(0.01).unwrap(), without.step(0.01).unwrap());
                let s = env.state();
                let inside = s
                    .iter()
                    .take(if lag { 4 } else { 3 })
                    .all(|x| x.abs() <= tolerance);
                counts[inside as usize] += 1;
                let bonus = if inside { 0.1 * 0.01 } else { 0.0 };
                assert_eq!(t.reward, if inside { w.reward + bonus } else { w.reward });
            }
            assert_eq!(env.metrics().unwrap(), without.metrics().unwrap());
        }
        assert!(counts[0] > 0 && counts[1] > 0, "lag {lag}: {counts:?}");
    }
    // Without the bonus a spec's JSON has no such key: the files written before it
    // (policies embed their spec) keep their bytes.
    let spec = spec_with(Model::Affine, false, 0.01, 1, 30.0);
    assert!(!serde_json::to_string(&spec)
        .unwrap()
        .contains("tolerance_bonus"));
}

#[test]
fn a_departure_within_a_repeated_step_ends_it_there() {
    let spec = spec_with(Model::Affine, false, 0.01, 50, 30.0);
    let mut env = Env::new(&spec);
    env.reset(state(40.0, 0.0, 0.0));
    let mut t = env.step(-1.0).unwrap();
    while !t.terminated {
        assert!(!t.truncated);
        t = env.step(-1.0).unwrap();
    }
    let m = env.metrics().unwrap();
    assert!(m.diverged && !m.steps.is_multiple_of(50), "{m:?}");
    assert!(t.reward < -spec.divergence_penalty);
}

#[test]
fn the_protocol_flies_through_the_env_and_a_batch_flies_as_the_protocol() {
    for spec in [
        EnvSpec::default(),
        EnvSpec::builtin("F8StallFull-v0").unwrap(),
        EnvSpec::builtin("F8StallLag-v0").unwrap(),
    ] {
        for law in classical() {
            let starts: Vec<_> = [0.0, 12.0, 25.69, 27.0, 30.0, 41.0]
                .map(alpha_state)
                .to_vec();
            let batch = fly_batch(&spec, &starts, &mut ControllerPolicy(&law)).unwrap();
            for (s, f) in starts.iter().zip(&batch) {
                assert_eq!(*f, fly_one(&spec, &law, s), "{} from {s:?}", law.name());
            }
        }
    }
}

/// The envelopes and a flight's metrics, pinned to the bit: the values the protocol
/// gave before the env core was rewritten (bf19cc5), which it must keep.
#[test]
fn pinned_envelopes_and_costs() {
    let spec = EnvSpec::default();
    let laws = classical();
    let found: Vec<f64> = laws
        .iter()
        .map(|l| envelope(&spec, l, &EnvelopeOptions::default()).alpha0_deg)
        .collect();
    assert_eq!(found, [25.75, 26.0, 27.12]);
    let m = fly_one(&spec, &GarrardJordan::third_order(), &alpha_state(27.0)).metrics;
    assert!(m.recovered);
    assert_eq!(m.steps, 3000);
    let pinned = [
        (m.cost, 0x3fc0_7597_355a_e37du64),
        (m.altitude_loss_m, 0x4089_0c32_6c22_b0d7u64),
    ];
    for (value, bits) in pinned {
        assert_eq!(value.to_bits(), bits, "{value} = {:#x}", value.to_bits());
    }
}

#[test]
fn the_criteria_nest_and_name_themselves() {
    let spec = EnvSpec::default();
    let law = GarrardJordan::third_order();
    let mut last = 0.0;
    for c in Criterion::ALL {
        assert_eq!(Criterion::from_name(c.name()), Ok(c));
        let options = EnvelopeOptions {
            criterion: c,
            ..EnvelopeOptions::default()
        };
        let e = envelope(&spec, &law, &options);
        assert_eq!(e.criterion, c);
        assert!(e.alpha0_deg >= last, "{c:?}: {e:?}");
        last = e.alpha0_deg;
    }
    let err = Criterion::from_name("lenient").unwrap_err();
    assert!(err.to_string().contains("\"lenient\""), "{err}");
    let bad = EnvelopeOptions {
        max_alpha0_deg: 60.0,
        ..EnvelopeOptions::default()
    };
    assert!(bad
        .validate(&spec)
        .unwrap_err()
        .to_string()
        .contains("divergence bound"));
    let huge = EnvelopeOptions {
        scan_step_deg: 1e-9,
        ..EnvelopeOptions::default()
    };
    assert!(huge
        .validate(&spec)
        .unwrap_err()
        .to_string()
        .contains("grid points"));
}

#[test]
fn initial_states_are_checked_against_the_spec() {
    let spec = EnvSpec::default();
    assert!(initial_state(&spec, &[0.1, 0.0, 0.0]).is_ok());
    assert!(matches!(
        initial_state(&spec, &[0.1, 0.0]),
        Err(StateError::Length { len: 2, .. })
    ));
    assert!(matches!(
        initial_state(&spec, &[f64::NAN, 0.0, 0.0]),
        Err(StateError::NotFinite { .. })
    ));
    assert!(matches!(
        initial_state(&spec, &[2.0, 0.0, 0.0]),
        Err(StateError::Diverged { .. })
    ));
    let lag = EnvSpec::builtin("F8StallLag-v0").unwrap();
    assert!(initial_state(&lag, &[0.1, 0.0, 0.0, 0.1]).is_ok());
    assert!(matches!(
        initial_state(&lag, &[0.1, 0.0, 0.0, 1.0]),
        Err(StateError::ElevatorPastLimit { .. })
    ));
}

#[test]
fn the_vector_env_refuses_what_it_cannot_hold_or_step() {
    let spec = EnvSpec::default();
    let too_many = MAX_ENVS + 1;
    assert_eq!(
        VectorEnv::new(&spec, 0, None, Autoreset::NextStep).unwrap_err(),
        EnvError::NoEnvs(0)
    );
    assert_eq!(
        VectorEnv::new(&spec, too_many, None, Autoreset::NextStep).unwrap_err(),
        EnvError::TooManyEnvs(too_many)
    );
    let mut v = VectorEnv::new(&spec, 3, None, Autoreset::NextStep).unwrap();
    assert_eq!(
        v.step(&[0.0; 3]).unwrap_err(),
        EnvError::NoInitialState { index: 0 }
    );
    for i in 0..3 {
        assert!(!v.started(i).unwrap());
        v.push_initial_states(i, &[state(20.0, 0.0, 0.0); 2])
            .unwrap();
        assert!(!v.started(i).unwrap(), "a queued state is not a reset");
        v.reset_env(i, None).unwrap();
        assert!(v.started(i).unwrap());
    }
    assert!(matches!(
        v.started(3),
        Err(EnvError::NoSuchEnv {
            index: 3,
            num_envs: 3
        })
    ));
    assert_eq!(
        v.step(&[0.0; 2]).unwrap_err(),
        EnvError::ActionCount {
            got: 2,
            num_envs: 3
        }
    );
    let err = v.step(&[0.0, f64::NAN, 0.0]).unwrap_err();
    assert!(matches!(
        err,
        EnvError::NonFiniteSubEnvAction { index: 1, value } if value.is_nan()
    ));
    assert!(err.to_string().contains("sub-env 1"), "{err}");
    assert!(matches!(
        v.reset_env(3, None),
        Err(EnvError::NoSuchEnv {
            index: 3,
            num_envs: 3
        })
    ));
}

/// What a single env reports over a step, to compare with a sub-env's.
#[derive(Debug, PartialEq)]
struct Seen {
    obs: Vec<f32>,
    reward: u64,
    terminated: bool,
    truncated: bool,
    elevator_deg: u64,
    altitude_m: u64,
    ended: Option<(f8_plant::Metrics, u64, usize)>,
}

/// Drives N single envs by the vector env's rules (autoreset by hand) and the vector
/// env itself with the same actions and initial states; every output must agree to
/// the bit.
pub(crate) fn vector_matches_singles(
    spec: &EnvSpec,
    n: usize,
    max_steps: Option<usize>,
    autoreset: Autoreset,
    starts: &[Vec<PlantState>],
    actions: &[Vec<f64>],
) {
    vector_matches_seeded_singles(spec, n, max_steps, autoreset, starts, &[], actions);
}

/// `vector_matches_singles` with an episode seed per initial state (0 where `seeds`
/// has none): the drawn plants, gusts and sensor noise must agree too.
pub(crate) fn vector_matches_seeded_singles(
    spec: &EnvSpec,
    n: usize,
    max_steps: Option<usize>,
    autoreset: Autoreset,
    starts: &[Vec<PlantState>],
    seeds: &[Vec<u64>],
    actions: &[Vec<f64>],
) {
    let mut vector = VectorEnv::new(spec, n, max_steps, autoreset).unwrap();
    let mut singles: Vec<Env> = (0..n).map(|_| Env::new(spec)).collect();
    let seed_of = |i: usize, k: usize| seeds.get(i).and_then(|s| s.get(k)).copied().unwrap_or(0);
    let mut queues: Vec<std::collections::VecDeque<(PlantState, u64)>> = starts
        .iter()
        .enumerate()
        .map(|(i, s)| {
            s.iter()
                .enumerate()
                .map(|(k, x)| (*x, seed_of(i, k)))
                .collect()
        })
        .collect();
    for (i, single) in singles.iter_mut().enumerate() {
        let all: Vec<u64> = (0..starts[i].len()).map(|k| seed_of(i, k)).collect();
        vector.push_initial_draws(i, &starts[i], &all).unwrap();
        vector.reset_env(i, None).unwrap();
        single.set_max_steps(max_steps).unwrap();
        let (s, seed) = queues[i].pop_front().unwrap();
        single.reset_seeded(s, seed);
    }
    let mut pending = vec![false; n];
    let d = spec.plant().state_dim();
    for a in actions {
        if autoreset == Autoreset::Disabled {
            for (i, single) in singles.iter_mut().enumerate() {
                if single.ended() {
                    let (s, seed) = queues[i].pop_front().unwrap();
                    single.reset_seeded(s, seed);
                    vector.reset_env(i, Some(s)).unwrap();
                }
            }
        }
        let b = vector.step(a).unwrap();
        for i in 0..n {
            let mut obs = vec![0f32; d];
            let seen = if pending[i] {
                pending[i] = false;
                let (s, seed) = queues[i].pop_front().unwrap();
                singles[i].reset_seeded(s, seed);
                singles[i].observe(&mut obs);
                Seen {
                    obs,
                    reward: 0f64.to_bits(),
                    terminated: false,
                    truncated: false,
                    elevator_deg: 0f64.to_bits(),
                    altitude_m: 0f64.to_bits(),
                    ended: None,
                }
            } else {
                let t = singles[i].step(a[i]).unwrap();
                singles[i].observe(&mut obs);
                let altitude_m = singles[i].altitude_m().to_bits();
                let ended = (t.terminated || t.truncated).then(|| {
                    (
                        singles[i].metrics().unwrap(),
                        singles[i].episode_return().to_bits(),
                        singles[i].steps(),
                    )
                });
                if ended.is_some() {
                    match autoreset {
                        Autoreset::SameStep => {
                            let (s, seed) = queues[i].pop_front().unwrap();
                            singles[i].reset_seeded(s, seed);
                            singles[i].observe(&mut obs);
                        }
                        Autoreset::NextStep => pending[i] = true,
                        Autoreset::Disabled => {}
                    }
                }
                Seen {
                    obs,
                    reward: t.reward.to_bits(),
                    terminated: t.terminated,
                    truncated: t.truncated,
                    elevator_deg: t.elevator_rad.to_degrees().to_bits(),
                    altitude_m,
                    ended,
                }
            };
            let ending = b.endings.iter().find(|e| e.index == i);
            let got = Seen {
                obs: b.observations.row(i).to_vec(),
                reward: b.rewards[i].to_bits(),
                terminated: b.terminated[i],
                truncated: b.truncated[i],
                elevator_deg: b.elevator_deg[i].to_bits(),
                altitude_m: b.altitude_m[i].to_bits(),
                ended: ending.map(|e| (e.metrics, e.episode_return.to_bits(), e.steps)),
            };
            assert_eq!(got, seen, "sub-env {i}");
        }
    }
}

fn arb_spec() -> impl Strategy<Value = EnvSpec> {
    (
        prop_oneof![Just(Model::Affine), Just(Model::Full)],
        any::<bool>(),
        prop_oneof![Just(0.01), Just(0.02), Just(0.005)],
        1u32..6,
        0.2f64..0.6,
        prop_oneof![Just(0.0), 0.0f64..5.0],
    )
        .prop_map(|(model, lag, dt, repeat, horizon, l1_weight)| {
            let mut spec = spec_with(model, lag, dt, repeat, horizon);
            spec.reward.l1_weight = l1_weight;
            spec
        })
}

fn arb_run(n: usize) -> impl Strategy<Value = (Vec<Vec<PlantState>>, Vec<Vec<f64>>)> {
    let start = (0.0f64..45.0, -10.0f64..10.0, -30.0f64..30.0).prop_map(|(a, t, q)| state(a, t, q));
    (
        prop::collection::vec(prop::collection::vec(start, 100), n),
        prop::collection::vec(
            prop::collection::vec(
                prop_oneof![-1.5f64..1.5, Just(1.0), Just(-1.0), Just(0.0)],
                n,
            ),
            1..90,
        ),
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn sub_env_i_is_bit_for_bit_a_single_env(
        spec in arb_spec(),
        (starts, actions) in arb_run(5),
        max_steps in prop_oneof![Just(None), (1usize..30).prop_map(Some)],
        autoreset in prop_oneof![
            Just(Autoreset::NextStep),
            Just(Autoreset::SameStep),
            Just(Autoreset::Disabled)
        ],
    ) {
        vector_matches_singles(&spec, 5, max_steps, autoreset, &starts, &actions);
    }
}

/// 700 sub-envs step as chunks one after the other on the calling thread, 2101 split
/// over the pool's threads (chunks of unequal length in both).
#[test]
fn a_vector_split_into_chunks_is_still_bit_for_bit_single_envs() {
    for n in [700, 2101] {
        split_vector_matches_singles(n);
    }
}

fn split_vector_matches_singles(n: usize) {
    let spec = spec_with(Model::Full, true, 0.01, 3, 0.3);
    let starts: Vec<Vec<PlantState>> = (0..n)
        .map(|i| {
            (0..12)
                .map(|k| state((i * 7 + k * 13) as f64 % 44.0, 2.0, -(i as f64 % 9.0)))
                .collect()
        })
        .collect();
    let actions: Vec<Vec<f64>> = (0..40)
        .map(|t| {
            (0..n)
                .map(|i| (((i * 31 + t * 17) % 23) as f64 / 11.0) - 1.0)
                .collect()
        })
        .collect();
    for autoreset in [Autoreset::NextStep, Autoreset::SameStep] {
        vector_matches_singles(&spec, n, Some(25), autoreset, &starts, &actions);
    }
}

/// `step_into` writes every element of the arrays it is given, whatever they held
/// (the Python binding hands it numpy's uninitialised `empty` arrays, which the
/// chunks write without zeroing first): filled with NaN and `true` first, they come
/// out as `step`'s own, for a vector small enough for one chunk, one split into
/// chunks, and one split over threads; for the nominal plant, the lag's four
/// observations, and the drawn plants with sensors (in lanes, and one by one where
/// a delay and a discrete gust keep them out of the lanes).
#[test]
fn step_into_overwrites_every_output() {
    let mut delayed = EnvSpec::builtin("F8StallRobust-v0").unwrap();
    let turbulence = delayed.turbulence.as_mut().unwrap();
    (turbulence.gust_amplitude_m_s, turbulence.gust_length_m) = (5.0, 120.0);
    delayed.sensor.as_mut().unwrap().delay_intervals = 2;
    delayed.validate().unwrap();
    let specs = [
        spec_with(Model::Affine, false, 0.01, 1, 0.3),
        spec_with(Model::Full, true, 0.01, 2, 0.3),
        EnvSpec::builtin("F8StallRobust-v0").unwrap(),
        delayed,
    ];
    for spec in &specs {
        for n in [5, 700, 2101] {
            overwrites_every_output(spec, n);
        }
    }
}

fn overwrites_every_output(spec: &EnvSpec, n: usize) {
    use f8_plant::env::StepViews;
    use ndarray::{Array1, Array2};
    use std::mem::MaybeUninit;
    {
        let starts: Vec<PlantState> = (0..4 * n)
            .map(|k| state((k * 7) as f64 % 40.0, 1.0, -((k % 5) as f64)))
            .collect();
        let make = || {
            let mut v = VectorEnv::new(spec, n, Some(3), Autoreset::NextStep).unwrap();
            for i in 0..n {
                v.push_initial_states(i, &starts[4 * i + 1..4 * i + 4])
                    .unwrap();
                v.reset_env_seeded(i, starts[4 * i], i as u64).unwrap();
            }
            v
        };
        let (mut owned, mut into) = (make(), make());
        for t in 0..5 {
            let actions: Vec<f64> = (0..n).map(|i| ((i + t) % 7) as f64 / 3.0 - 1.0).collect();
            let want = owned.step(&actions).unwrap();
            let nan32 = MaybeUninit::new(f32::NAN);
            let (nan, yes) = (MaybeUninit::new(f64::NAN), MaybeUninit::new(true));
            let mut obs = Array2::from_elem((n, want.observations.ncols()), nan32);
            let mut f = [(); 3].map(|_| Array1::from_elem(n, nan));
            let mut b = [(); 3].map(|_| Array1::from_elem(n, yes));
            let [rewards, elevator, altitude] = &mut f;
            let [terminated, truncated, stepped] = &mut b;
            let ends = into
                .step_into(
                    &actions,
                    StepViews {
                        observations: obs.view_mut(),
                        rewards: rewards.view_mut(),
                        terminated: terminated.view_mut(),
                        truncated: truncated.view_mut(),
                        elevator_deg: elevator.view_mut(),
                        altitude_m: altitude.view_mut(),
                        stepped: stepped.view_mut(),
                    },
                )
                .unwrap();
            // SAFETY: every element was initialised above (and, the test checks,
            // overwritten by the step).
            let read =
                |a: &Array1<MaybeUninit<f64>>| a.map(|x| unsafe { x.assume_init() }.to_bits());
            let flag = |a: &Array1<MaybeUninit<bool>>| a.map(|x| unsafe { x.assume_init() });
            let bits = |a: &Array1<f64>| a.map(|x| x.to_bits());
            assert_eq!(read(rewards), bits(&want.rewards), "n {n} step {t}");
            assert_eq!(read(elevator), bits(&want.elevator_deg), "n {n} step {t}");
            assert_eq!(read(altitude), bits(&want.altitude_m), "n {n} step {t}");
            assert_eq!(flag(terminated), want.terminated, "n {n} step {t}");
            assert_eq!(flag(truncated), want.truncated, "n {n} step {t}");
            assert_eq!(flag(stepped), want.stepped, "n {n} step {t}");
            let o = obs.map(|x| unsafe { x.assume_init() }.to_bits());
            assert_eq!(o, want.observations.map(|x| x.to_bits()), "n {n} step {t}");
            assert_eq!(ends.endings, want.endings);
            assert_eq!(ends.hungry, want.hungry);
        }
    }
}

#[test]
fn an_env_snapshot_goes_on_as_the_original_and_a_tampered_one_is_refused() {
    let spec = EnvSpec::builtin("F8StallLag-v0").unwrap();
    let mut env = Env::new(&spec);
    env.reset(state(33.0, 2.0, 1.0));
    for k in 0..50 {
        env.step((k as f64 * 0.37).sin()).unwrap();
    }
    let text = serde_json::to_string(&env).unwrap();
    let mut copy: Env = serde_json::from_str(&text).unwrap();
    assert_eq!(copy, env);
    for k in 0..50 {
        assert_eq!(copy.step(k as f64 * 0.01), env.step(k as f64 * 0.01));
    }
    let tampered = text.replacen("\"dt_s\":0.01", "\"dt_s\":-1.0", 1);
    assert_ne!(tampered, text);
    assert!(serde_json::from_str::<Env>(&tampered).is_err());
}
