//! The stall-recovery protocol's metrics and the recovery envelope.

use f8_plant::env::{BatchPolicy, PolicyInput};
use f8_plant::envelope::{envelope, envelope_of, Envelope, EnvelopeOptions};
use f8_plant::protocol::{alpha_state, simulate};
use f8_plant::{
    classical, run, run_from_alpha, Controller, EnvSpec, GarrardJordan, Linear, PlantState,
    Recorder, STALL_ALPHA_DEG,
};

/// Flies the protocol by hand, step by step through a `Recorder`, summing the step
/// costs: what the Gymnasium env does.
fn by_hand(
    spec: &EnvSpec,
    controller: &dyn Controller,
    initial: &PlantState,
) -> (f8_plant::Metrics, f64) {
    let plant = spec.plant();
    let mut recorder = Recorder::new(spec, initial);
    let mut state = *initial;
    let mut cost = 0.0;
    for _ in 0..spec.max_episode_steps() {
        let command = controller.command(&state);
        let out = plant.step(&state, command);
        let applied = if plant.elevator.has_lag() {
            out.state[3]
        } else {
            plant.elevator.saturate(command)
        };
        let diverged = spec.divergence.diverged(&out.state);
        recorder.record(state[0], applied, &out, diverged);
        cost += out.cost;
        state = out.state;
        if diverged {
            break;
        }
    }
    (recorder.finish(), cost)
}

#[test]
fn recorder_step_by_step_equals_run() {
    // By hand: the nominal plant (a drawn one steps through `robust::World`).
    for spec in EnvSpec::builtin_all()
        .into_iter()
        .filter(|s| !s.is_stochastic())
    {
        for c in classical() {
            for alpha0 in [5.0, 20.0, 26.5, 30.0] {
                let initial = alpha_state(alpha0);
                let (m, cost) = by_hand(&spec, &c, &initial);
                assert_eq!(
                    m,
                    run(&spec, &c, &initial),
                    "{} {} {alpha0}",
                    spec.id,
                    c.name()
                );
                assert_eq!(m.cost, cost, "J is the sum of the step costs");
            }
        }
    }
}

#[test]
fn metrics_from_20_deg_recover() {
    let spec = EnvSpec::default();
    for c in classical() {
        let m = run_from_alpha(&spec, &c, 20.0);
        assert!(m.recovered && !m.diverged, "{}: {m:?}", c.name());
        assert_eq!(m.steps, spec.max_episode_steps());
        let t = m.recovery_time_s.expect("recovered, so settled");
        assert!(t > 0.0 && t <= spec.horizon_s, "{t}");
        assert!(m.cost > 0.0 && m.cost.is_finite());
        assert!(m.altitude_loss_m > 0.0, "the nose drops to recover: {m:?}");
        assert_eq!(m.time_above_stall_s, 0.0);
        assert!(m.peak_alpha_deg >= 20.0 && m.peak_alpha_deg < STALL_ALPHA_DEG);
        assert!(m.peak_elevator_deg > 0.0 && m.peak_elevator_deg <= 25.0);
    }
}

#[test]
fn the_linear_law_diverges_from_30_deg() {
    let spec = EnvSpec::default();
    let m = run_from_alpha(&spec, &Linear::paper(), 30.0);
    assert!(m.diverged && !m.recovered, "{m:?}");
    assert!(m.steps < spec.max_episode_steps());
    assert_eq!(m.recovery_time_s, None);
    assert!(m.time_above_stall_s > 0.0);
    assert!(m.peak_alpha_deg > spec.divergence.alpha_deg);
    assert!(m.altitude_loss_m >= 0.0);
}

#[test]
fn metrics_are_consistent_wherever_the_flight_starts() {
    for spec in EnvSpec::builtin_all() {
        let limit = spec.elevator_limit_deg;
        for c in classical() {
            for alpha0 in [0.0, 10.0, 23.0, 25.0, 27.0, 30.0, 35.0, 40.0] {
                let (m, history) = simulate(&spec, &c, &alpha_state(alpha0));
                let horizon = spec.max_episode_steps() as f64 * spec.dt_s;
                assert!(m.altitude_loss_m >= 0.0);
                assert!(m.peak_elevator_deg <= limit + 1e-9, "{m:?}");
                assert!(m.time_at_elevator_limit_s <= m.steps as f64 * spec.dt_s + 1e-9);
                assert!(m.time_above_stall_s <= m.steps as f64 * spec.dt_s + 1e-9);
                if let Some(t) = m.recovery_time_s {
                    assert!((0.0..=horizon + 1e-9).contains(&t), "{t}");
                }
                assert!(!m.recovered || m.recovery_time_s.is_some());
                assert!(!(m.recovered && m.diverged));
                if alpha0 > STALL_ALPHA_DEG {
                    assert!(m.time_above_stall_s > 0.0);
                }
                // The history: one sample per interval plus the final state.
                assert_eq!(history.len(), m.steps + 1);
                assert_eq!(history[0].state, alpha_state(alpha0));
                let peak = history.iter().map(|s| s.state[0]).fold(f64::MIN, f64::max);
                assert!((peak.to_degrees() - m.peak_alpha_deg).abs() < 1e-9);
                let min_h = history.iter().map(|s| s.altitude_m).fold(0.0, f64::min);
                assert!((m.altitude_loss_m + min_h).abs() < 1e-9);
                assert!((history.last().unwrap().cost - m.cost).abs() < 1e-12 * m.cost.max(1.0));
                for w in history.windows(2) {
                    assert!((w[1].t_s - w[0].t_s - spec.dt_s).abs() < 1e-9);
                    assert!(w[1].cost >= w[0].cost);
                }
            }
        }
    }
}

#[test]
fn recovered_means_inside_the_tolerance_at_the_end() {
    let spec = EnvSpec::default();
    let tol = spec.recovery.tolerance_deg.to_radians();
    for c in classical() {
        for alpha0 in [15.0, 25.0, 25.8, 26.5, 27.5] {
            let (m, history) = simulate(&spec, &c, &alpha_state(alpha0));
            let last = history.last().unwrap().state;
            let inside = (0..3).all(|i| last[i].abs() <= tol);
            assert_eq!(
                m.recovered,
                inside && !m.diverged,
                "{} {alpha0}: {m:?}",
                c.name()
            );
            // Recovery time: from then on within the band, and not just before.
            if let Some(t) = m.recovery_time_s {
                let band = spec.recovery.band_deg.to_radians();
                let k = (t / spec.dt_s).round() as usize;
                let within = |s: &PlantState| (0..3).all(|i| s[i].abs() <= band);
                assert!(history[k..].iter().all(|s| within(&s.state)));
                assert!(k == 0 || !within(&history[k - 1].state));
            }
        }
    }
}

#[test]
fn the_protocol_is_deterministic() {
    let spec = EnvSpec::builtin("F8StallLag-v0").unwrap();
    for c in classical() {
        let a = simulate(&spec, &c, &alpha_state(26.3));
        assert_eq!(a, simulate(&spec, &c, &alpha_state(26.3)));
    }
    let c = GarrardJordan::third_order();
    let opts = EnvelopeOptions::default();
    assert_eq!(
        envelope(&EnvSpec::default(), &c, &opts),
        envelope(&EnvSpec::default(), &c, &opts)
    );
}

// ---- The envelope -------------------------------------------------------------

#[test]
fn envelopes_match_the_paper() {
    let spec = EnvSpec::default();
    let opts = EnvelopeOptions::default();
    for (c, paper, tol) in [(0, 25.69, 0.1), (1, 25.99, 0.1), (2, 27.0, 0.15)] {
        let c = &classical()[c];
        let e = envelope(&spec, c, &opts);
        assert!(
            (e.alpha0_deg - paper).abs() <= tol,
            "{}: {} vs the paper's {paper}",
            c.name(),
            e.alpha0_deg
        );
        // Checked below the answer: every grid point recovers...
        let mut a = 0.0;
        while a <= e.alpha0_deg {
            assert!(
                run_from_alpha(&spec, c, a).recovered,
                "{} fails at {a}",
                c.name()
            );
            a += opts.scan_step_deg;
        }
        // ...and the answer brackets the boundary to the resolution.
        assert!(run_from_alpha(&spec, c, e.alpha0_deg).recovered);
        let fail = e.first_failure_deg.unwrap();
        assert!(!run_from_alpha(&spec, c, fail).recovered);
        assert!(fail - e.alpha0_deg <= 2.0 * opts.resolution_deg, "{e:?}");
        assert!(e.islands_deg.is_empty(), "{}: {e:?}", c.name());
    }
}

/// Recovers (flying the 3rd-order law) from alpha0 in `recoverable` and, elsewhere,
/// holds the elevator at 3 deg, which never settles. It learns each flight's alpha0
/// from the state it is shown at the flight's first step.
pub(crate) struct Holed {
    recoverable: fn(f64) -> bool,
    law: GarrardJordan,
    alpha0_deg: Vec<f64>,
}

impl Holed {
    pub(crate) fn new(recoverable: fn(f64) -> bool) -> Holed {
        Holed {
            recoverable,
            law: GarrardJordan::third_order(),
            alpha0_deg: Vec::new(),
        }
    }
}

impl BatchPolicy for Holed {
    type Error = std::convert::Infallible;
    fn commands(&mut self, input: &PolicyInput<'_>, out: &mut [f64]) -> Result<(), Self::Error> {
        self.alpha0_deg.resize(input.states.len(), 0.0);
        for (i, s) in input.states.iter().enumerate() {
            if input.episode_start[i] {
                self.alpha0_deg[i] = s[0].to_degrees();
            }
            out[i] = if (self.recoverable)(self.alpha0_deg[i]) {
                self.law.command(s)
            } else {
                3f64.to_radians()
            };
        }
        Ok(())
    }
}

fn holed_envelope(spec: &EnvSpec, c: &mut Holed, opts: &EnvelopeOptions) -> Envelope {
    envelope_of(spec, c, opts).expect("valid starts")
}

/// The islands found are the grid points expected, to rounding.
pub(crate) fn assert_islands(found: &[f64], expected: &[f64]) {
    assert_eq!(found.len(), expected.len(), "{found:?}");
    for (got, want) in found.iter().zip(expected) {
        assert!((got - want).abs() < 1e-9, "{got} vs {want}");
    }
}

#[test]
fn the_envelope_stops_at_a_hole_and_reports_islands_above_it() {
    let spec = EnvSpec::default();
    let opts = EnvelopeOptions {
        max_alpha0_deg: 26.0,
        ..EnvelopeOptions::default()
    };
    // Recoverable: [0, 12.013) and [14, 20) and [22.5, 23]; above 26 nothing is flown.
    let c = Holed::new(|a| a < 12.013 || (14.0..20.0).contains(&a) || (22.5..=23.0).contains(&a));
    let mut c = c;
    let e = holed_envelope(&spec, &mut c, &opts);
    assert_eq!(e.alpha0_deg, 12.01, "{e:?}");
    let fail = e.first_failure_deg.unwrap();
    assert!(
        (12.013..12.013 + opts.resolution_deg).contains(&fail),
        "{e:?}"
    );
    // Every recoverable grid point above the hole is an island, nothing else is.
    let expected: Vec<f64> = (0..=520)
        .map(|i| i as f64 * 0.05)
        .filter(|&a| a > fail && (c.recoverable)(a))
        .collect();
    assert_islands(&e.islands_deg, &expected);
    assert!(e.islands_deg.first().unwrap() >= &14.0 && e.islands_deg.last().unwrap() <= &23.0);
}

#[test]
fn the_envelope_reports_a_hole_at_trim_and_a_clean_sweep() {
    let spec = EnvSpec::default();
    let opts = EnvelopeOptions {
        max_alpha0_deg: 10.0,
        ..EnvelopeOptions::default()
    };
    let mut none = Holed::new(|_| false);
    let e = holed_envelope(&spec, &mut none, &opts);
    assert_eq!((e.alpha0_deg, e.first_failure_deg), (0.0, Some(0.0)));
    assert!(e.islands_deg.is_empty());
    // Failing from trim alone (as an agent that cycles about trim from rest may) hides
    // none of the recoveries above it: every grid point of (0, 5) is an island.
    let mut trim = Holed::new(|a| a > 0.01 && a < 5.0);
    let e = holed_envelope(&spec, &mut trim, &opts);
    assert_eq!((e.alpha0_deg, e.first_failure_deg), (0.0, Some(0.0)));
    let expected: Vec<f64> = (1..100).map(|i| i as f64 * 0.05).collect();
    assert_islands(&e.islands_deg, &expected);
    let mut all = Holed::new(|_| true);
    let e = holed_envelope(&spec, &mut all, &opts);
    assert_eq!((e.alpha0_deg, e.first_failure_deg), (10.0, None));
    assert!(e.islands_deg.is_empty());
}
