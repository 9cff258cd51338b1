//! The recovery envelope over many drawn plants: the envelope of `envelope::envelope_of`
//! on each plant (its episode seed fixes its coefficients, fault, gusts and sensor
//! noise for every alpha0 flown on it), with their median and 5th percentile, and the
//! fraction of plants that meet the criterion at each alpha0 of the scan (the
//! recovery probability against alpha0).
//!
//! Every plant's scan is flown in one batch (the vector env, over the cores), then
//! the bisection rounds of all plants together, one flight per plant a round.

use serde::{Deserialize, Serialize};

use crate::env::fly::{fly_batch_seeded, BatchPolicy, FlyError};
use crate::envelope::{islands_above, Envelope, EnvelopeOptions};
use crate::protocol::alpha_state;
use crate::spec::EnvSpec;

/// One plant's envelope.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantEnvelope {
    pub seed: u64,
    pub envelope: Envelope,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustEnvelope {
    pub plants: Vec<PlantEnvelope>,
    /// The median of the plants' envelopes, deg.
    pub median_deg: f64,
    /// Their 5th percentile (linear between order statistics, numpy's default), deg.
    pub p5_deg: f64,
    /// The scan's grid, deg.
    pub alpha0_deg: Vec<f64>,
    /// The fraction of plants that meet the criterion from each grid point.
    pub recovery_probability: Vec<f64>,
}

/// The `q`-quantile of `values` (sorted here), linear between order statistics.
pub fn quantile(values: &[f64], q: f64) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    let pos = q * (v.len() - 1) as f64;
    let (lo, frac) = (pos.floor() as usize, pos.fract());
    if lo + 1 < v.len() {
        v[lo] + frac * (v[lo + 1] - v[lo])
    } else {
        v[lo]
    }
}

/// The envelope of `policy` on the plant of each of `seeds` (options checked by the
/// caller: `EnvelopeOptions::validate`).
pub fn robust_envelope_of<P: BatchPolicy>(
    spec: &EnvSpec,
    policy: &mut P,
    seeds: &[u64],
    options: &EnvelopeOptions,
) -> Result<RobustEnvelope, FlyError<P::Error>> {
    let criterion = options.criterion;
    let n = (options.max_alpha0_deg / options.scan_step_deg).round() as usize;
    let grid = |i: usize| i as f64 * options.scan_step_deg;
    let points = n + 1;
    let mut starts = Vec::with_capacity(points * seeds.len());
    let mut flight_seeds = Vec::with_capacity(points * seeds.len());
    for &seed in seeds {
        for i in 0..points {
            starts.push(alpha_state(grid(i)));
            flight_seeds.push(seed);
        }
    }
    let met: Vec<bool> = fly_batch_seeded(spec, &starts, &flight_seeds, policy)?
        .iter()
        .map(|f| criterion.met(&f.metrics))
        .collect();
    let met: Vec<&[bool]> = met.chunks(points).collect();
    // Per plant: the bracket still open, or the envelope when there is none.
    let mut brackets: Vec<Option<(f64, f64)>> = Vec::with_capacity(seeds.len());
    let mut done: Vec<Option<Envelope>> = Vec::with_capacity(seeds.len());
    for m in &met {
        match m.iter().position(|&ok| !ok) {
            None => {
                brackets.push(None);
                done.push(Some(Envelope {
                    alpha0_deg: options.max_alpha0_deg,
                    first_failure_deg: None,
                    islands_deg: vec![],
                    criterion,
                }));
            }
            Some(0) => {
                brackets.push(None);
                done.push(Some(Envelope {
                    alpha0_deg: 0.0,
                    first_failure_deg: Some(0.0),
                    islands_deg: islands_above(m, 0, grid),
                    criterion,
                }));
            }
            Some(fail) => {
                brackets.push(Some((grid(fail - 1), grid(fail))));
                done.push(None);
            }
        }
    }
    loop {
        let open: Vec<usize> = (0..seeds.len())
            .filter(|&k| brackets[k].is_some_and(|(lo, hi)| hi - lo > options.resolution_deg * 0.5))
            .collect();
        if open.is_empty() {
            break;
        }
        let mids: Vec<f64> = open
            .iter()
            .map(|&k| {
                let (lo, hi) = brackets[k].expect("open");
                0.5 * (lo + hi)
            })
            .collect();
        let states: Vec<_> = mids.iter().map(|&m| alpha_state(m)).collect();
        let round_seeds: Vec<u64> = open.iter().map(|&k| seeds[k]).collect();
        let flights = fly_batch_seeded(spec, &states, &round_seeds, policy)?;
        for ((&k, &mid), f) in open.iter().zip(&mids).zip(&flights) {
            let (lo, hi) = brackets[k].expect("open");
            brackets[k] = Some(if criterion.met(&f.metrics) {
                (mid, hi)
            } else {
                (lo, mid)
            });
        }
    }
    let plants: Vec<PlantEnvelope> = (0..seeds.len())
        .map(|k| {
            let envelope = done[k].take().unwrap_or_else(|| {
                let (lo, hi) = brackets[k].expect("a bracket where no envelope is done");
                let fail = met[k].iter().position(|&ok| !ok).expect("a failure");
                Envelope {
                    alpha0_deg: (lo / options.resolution_deg).floor()
                        / options.resolution_deg.recip(),
                    first_failure_deg: Some(hi),
                    islands_deg: islands_above(met[k], fail, grid),
                    criterion,
                }
            });
            PlantEnvelope {
                seed: seeds[k],
                envelope,
            }
        })
        .collect();
    let values: Vec<f64> = plants.iter().map(|p| p.envelope.alpha0_deg).collect();
    let recovery_probability = (0..points)
        .map(|i| met.iter().filter(|m| m[i]).count() as f64 / seeds.len().max(1) as f64)
        .collect();
    Ok(RobustEnvelope {
        median_deg: quantile(&values, 0.5),
        p5_deg: quantile(&values, 0.05),
        plants,
        alpha0_deg: (0..points).map(grid).collect(),
        recovery_probability,
    })
}
