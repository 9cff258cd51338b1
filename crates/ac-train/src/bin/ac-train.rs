//! `ac-train`: train the adaptive critic, evaluate it in the stall-recovery protocol
//! beside the classical laws, fly one recovery to CSV.
//!
//! ```text
//! ac-train train [--env envs/F8Stall-v0.toml] [--config FILE] [--seed N] --out policy.json [--resume]
//! ac-train eval --policy policy.json [--alpha0-deg 25.69,...] [--json] [--allow-incomplete]
//! ac-train simulate --policy policy.json --alpha0-deg 35 --csv out.csv [--allow-incomplete]
//! ```
//!
//! Exit status: 0 done; 1 a file could not be written (a full disk, permissions);
//! 2 a flag or an input file is wrong (clap's own usage errors are 2 as well); 3 another
//! run holds the lock of the same `--out`.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use ac_train::config::MAX_CONFIG_BYTES;
use ac_train::run::{Run, RunError};
use ac_train::store::{self, write_atomically, LockError};
use ac_train::{ConfigError, Policy, PolicyError, TrainConfig};
use f8_plant::protocol::simulate;
use f8_plant::report::{protocol_table, TableOptions, PAPER_ALPHA0_DEG};
use f8_plant::{classical, Controller, EnvSpec, PlantState, SpecError};

#[derive(Parser)]
#[command(
    version,
    about = "The adaptive critic (dual heuristic programming) for F-8 stall recovery"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Pre-train on the LQR solution, then run the DHP cycles; checkpoint after each.
    Train {
        /// Environment spec (TOML); the paper's setting (F8Stall-v0) when omitted.
        #[arg(long)]
        env: Option<PathBuf>,
        /// Training configuration (TOML); every key defaults (configs/ac-train.toml).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Seed of every random draw (0 when omitted).
        #[arg(long)]
        seed: Option<u64>,
        /// The policy file, written when training is complete; until then the run
        /// checkpoints to OUT.ckpt after every cycle and holds the lock OUT.lock.
        #[arg(long)]
        out: PathBuf,
        /// Continue the interrupted run from OUT.ckpt.
        #[arg(long)]
        resume: bool,
    },
    /// The stall-recovery table: the adaptive critic beside linear, 2nd and 3rd order.
    Eval {
        /// The policy file of `train --out`.
        #[arg(long)]
        policy: PathBuf,
        /// Initial angles of attack of the table, deg (theta0 = q0 = 0), each in
        /// [0, the spec's divergence bound on alpha).
        #[arg(long, value_delimiter = ',', default_values_t = PAPER_ALPHA0_DEG)]
        alpha0_deg: Vec<f64>,
        /// JSON instead of the human-readable table.
        #[arg(long)]
        json: bool,
        /// Fly a policy whose training is not complete (a checkpoint) instead of refusing.
        #[arg(long)]
        allow_incomplete: bool,
    },
    /// Fly the policy from one initial state and write the time history.
    Simulate {
        /// The policy file of `train --out`.
        #[arg(long)]
        policy: PathBuf,
        /// Initial angle of attack, deg; below the spec's divergence bound in magnitude.
        #[arg(long)]
        alpha0_deg: f64,
        /// Initial pitch angle, deg; below the spec's divergence bound in magnitude.
        #[arg(long, default_value_t = 0.0)]
        theta0_deg: f64,
        /// Initial pitch rate, deg/s; below the spec's divergence bound in magnitude.
        #[arg(long, default_value_t = 0.0, visible_alias = "q0-deg-s")]
        pitch_rate0_deg_s: f64,
        /// Columns t_s, alpha_deg, theta_deg, pitch_rate_deg_s, elevator_deg, altitude_m, cost.
        #[arg(long)]
        csv: PathBuf,
        /// Fly a policy whose training is not complete (a checkpoint) instead of refusing.
        #[arg(long)]
        allow_incomplete: bool,
    },
}

/// Everything the commands can fail with, and the exit status of each.
#[derive(Debug, thiserror::Error)]
enum CliError {
    #[error(transparent)]
    Run(#[from] RunError),
    #[error(transparent)]
    Policy(#[from] PolicyError),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("cannot read env spec {}: {source}", path.display())]
    ReadSpec {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {source}", path.display())]
    Spec {
        path: PathBuf,
        #[source]
        source: SpecError,
    },
    #[error("{flag} {value}: {rule}")]
    Flag {
        flag: &'static str,
        value: f64,
        rule: String,
    },
    /// `--resume` with a flag that contradicts the checkpoint.
    #[error("--resume: {flag} {given} but {} was started with {recorded}", checkpoint.display())]
    ResumeConflict {
        flag: &'static str,
        given: String,
        checkpoint: PathBuf,
        recorded: String,
    },
    #[error("cannot write {}: {source}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write to standard output: {0}")]
    Stdout(#[source] std::io::Error),
}

/// Standard output, flushed: a full or closed stdout (`> /dev/full`) is an error of
/// the command, not a panic in `println!`.
fn say(text: std::fmt::Arguments) -> Result<(), CliError> {
    let mut stdout = std::io::stdout().lock();
    stdout
        .write_fmt(text)
        .and_then(|()| stdout.flush())
        .map_err(CliError::Stdout)
}

/// Standard error, best effort: there is nowhere left to report its own failure.
fn warn(text: std::fmt::Arguments) {
    let _ = std::io::stderr().lock().write_fmt(text);
}

const EXIT_WRITE: u8 = 1;
const EXIT_INPUT: u8 = 2;
const EXIT_LOCKED: u8 = 3;

impl CliError {
    fn exit_code(&self) -> u8 {
        match self {
            CliError::Run(RunError::Lock(LockError::Held { .. })) => EXIT_LOCKED,
            CliError::Run(
                RunError::Lock(LockError::Io { .. })
                | RunError::Policy(PolicyError::Write { .. })
                | RunError::RemoveCheckpoint { .. },
            )
            | CliError::Policy(PolicyError::Write { .. })
            | CliError::Write { .. }
            | CliError::Stdout(_) => EXIT_WRITE,
            _ => EXIT_INPUT,
        }
    }
}

fn main() -> ExitCode {
    let result = match Cli::parse().command {
        Command::Train {
            env,
            config,
            seed,
            out,
            resume,
        } => train(env.as_deref(), config.as_deref(), seed, &out, resume),
        Command::Eval {
            policy,
            alpha0_deg,
            json,
            allow_incomplete,
        } => eval(&policy, &alpha0_deg, json, allow_incomplete),
        Command::Simulate {
            policy,
            alpha0_deg,
            theta0_deg,
            pitch_rate0_deg_s,
            csv,
            allow_incomplete,
        } => simulate_to_csv(
            &policy,
            [alpha0_deg, theta0_deg, pitch_rate0_deg_s],
            &csv,
            allow_incomplete,
        ),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            warn(format_args!("error: {e}\n"));
            ExitCode::from(e.exit_code())
        }
    }
}

fn train(
    env: Option<&Path>,
    config_path: Option<&Path>,
    seed: Option<u64>,
    out: &Path,
    resume: bool,
) -> Result<(), CliError> {
    let spec = env.map(read_spec).transpose()?;
    let config = config_path.map(TrainConfig::from_path).transpose()?;
    let mut run = Run::open(out)?;
    let mut trainer = if resume {
        let (checkpoint, trainer) = run.resume()?;
        let conflict = |flag, given: String, recorded: String| CliError::ResumeConflict {
            flag,
            given,
            checkpoint: checkpoint.clone(),
            recorded,
        };
        if let (Some(path), Some(spec)) = (env, &spec) {
            if *spec != trainer.spec {
                return Err(conflict(
                    "--env",
                    path.display().to_string(),
                    format!("the spec {:?}", trainer.spec.id),
                ));
            }
        }
        if let (Some(path), Some(config)) = (config_path, config) {
            if config != trainer.config {
                return Err(conflict(
                    "--config",
                    path.display().to_string(),
                    "another configuration".into(),
                ));
            }
        }
        if let Some(seed) = seed.filter(|&s| s != trainer.seed) {
            return Err(conflict(
                "--seed",
                seed.to_string(),
                format!("seed {}", trainer.seed),
            ));
        }
        trainer
    } else {
        if run.files().checkpoint.exists() {
            warn(format_args!(
                "warning: {}: discarding the checkpoint of an interrupted run (--resume \
                 continues one)\n",
                run.files().checkpoint.display()
            ));
        }
        run.start(
            &spec.unwrap_or_default(),
            &config.unwrap_or_default(),
            seed.unwrap_or(0),
        )?
    };
    if run.is_finished(&trainer) {
        say(format_args!(
            "{}: training already complete ({} cycles)\n",
            out.display(),
            trainer.training.cycles_done
        ))?;
        return Ok(());
    }

    if trainer.spec.uncertainty.is_some() {
        warn(format_args!(
            "{}: robust training, each trajectory on a plant drawn from [uncertainty]\n",
            trainer.spec.id
        ));
    }
    let untrained = ac_train::drawn::untrained_tables(&trainer.spec);
    if !untrained.is_empty() {
        warn(format_args!(
            "note: {}'s [{}] not flown in training (docs/adaptive-critic.md#robust-training)\n",
            trainer.spec.id,
            untrained.join("], [")
        ));
    }
    let bar = ProgressBar::new(trainer.config.dhp.cycles as u64);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] cycle {pos}/{len} {msg}")
            .expect("the template is valid")
            .progress_chars("=> "),
    );
    bar.set_position(trainer.training.cycles_done as u64);
    let result = run.train(&mut trainer, |_, r| {
        bar.set_position(r.cycle as u64);
        let envelope = r.envelope_deg.map_or("-".into(), |e| format!("{e:.2} deg"));
        bar.set_message(format!(
            "action {:.4} deg, critic {:.4}, recoverable {:.0}%, envelope {envelope}",
            r.action_residual_deg,
            r.critic_residual,
            100.0 * r.recoverable_fraction
        ));
    });
    bar.finish();
    result?;
    let last = trainer.training.history.last();
    say(format_args!(
        "{}: {} cycles, last action residual {:.4} deg, critic residual {:.4}\n",
        out.display(),
        trainer.training.cycles_done,
        last.map_or(0.0, |r| r.action_residual_deg),
        last.map_or(0.0, |r| r.critic_residual)
    ))?;
    if let Some(best) = &trainer.training.best {
        say(format_args!(
            "kept cycle {}'s networks (dhp.keep = \"best\": progress envelope {:.2} deg)\n",
            best.cycle, best.envelope_deg
        ))?;
    }
    Ok(())
}

/// The env spec at `path`, read up to the size of a config (`EnvSpec::from_path` reads
/// `/dev/zero` until memory runs out).
fn read_spec(path: &Path) -> Result<EnvSpec, CliError> {
    let text = store::read_to_string_bounded(path, MAX_CONFIG_BYTES).map_err(|source| {
        CliError::ReadSpec {
            path: path.to_path_buf(),
            source,
        }
    })?;
    EnvSpec::from_toml_str(&text).map_err(|source| CliError::Spec {
        path: path.to_path_buf(),
        source,
    })
}

/// The policy at `path`; with `allow_incomplete` an unfinished one too, said aloud.
fn load_policy(path: &Path, allow_incomplete: bool) -> Result<Policy, PolicyError> {
    let policy = Policy::load_with(path, allow_incomplete)?;
    if !policy.file().training.complete {
        warn(format_args!(
            "warning: {}: training is not complete, flying the policy as it stands \
             (train --resume finishes it)\n",
            path.display()
        ));
    }
    Ok(policy)
}

fn eval(
    path: &Path,
    alpha0_deg: &[f64],
    json: bool,
    allow_incomplete: bool,
) -> Result<(), CliError> {
    let policy = load_policy(path, allow_incomplete)?;
    let bound = policy.spec().divergence.alpha_deg;
    if let Some(&value) = alpha0_deg
        .iter()
        .find(|a| !(a.is_finite() && **a >= 0.0 && **a < bound))
    {
        return Err(CliError::Flag {
            flag: "--alpha0-deg",
            value,
            rule: format!(
                "must be in [0, {bound}) (the divergence bound of the policy's spec {:?})",
                policy.spec().id
            ),
        });
    }
    let spec = policy.spec().clone();
    let mut controllers: Vec<Box<dyn Controller>> = classical();
    controllers.push(Box::new(policy));
    let table = protocol_table(
        &spec,
        &controllers,
        &TableOptions {
            alpha0_deg: alpha0_deg.to_vec(),
            ..TableOptions::default()
        },
    );
    if json {
        say(format_args!(
            "{}\n",
            serde_json::to_string_pretty(&table).expect("the table serialises")
        ))?;
    } else {
        say(format_args!("{}", table.to_text()))?;
    }
    Ok(())
}

fn simulate_to_csv(
    path: &Path,
    initial_deg: [f64; 3],
    csv: &Path,
    allow_incomplete: bool,
) -> Result<(), CliError> {
    let policy = load_policy(path, allow_incomplete)?;
    let spec = policy.spec().clone();
    let d = spec.divergence;
    for ((flag, value), bound) in ["--alpha0-deg", "--theta0-deg", "--pitch-rate0-deg-s"]
        .into_iter()
        .zip(initial_deg)
        .zip([d.alpha_deg, d.theta_deg, d.pitch_rate_deg_s])
    {
        if !(value.is_finite() && value.abs() < bound) {
            return Err(CliError::Flag {
                flag,
                value,
                rule: format!(
                    "must be of magnitude below {bound} (the divergence bound of the \
                     policy's spec {:?})",
                    spec.id
                ),
            });
        }
    }
    let [a, t, q] = initial_deg.map(f64::to_radians);
    let initial = PlantState::new(a, t, q, 0.0);
    let (metrics, history) = simulate(&spec, &policy, &initial);
    let mut text =
        String::from("t_s,alpha_deg,theta_deg,pitch_rate_deg_s,elevator_deg,altitude_m,cost\n");
    for s in &history {
        let _ = writeln!(
            text,
            "{},{},{},{},{},{},{}",
            s.t_s,
            s.state[0].to_degrees(),
            s.state[1].to_degrees(),
            s.state[2].to_degrees(),
            s.elevator_rad.to_degrees(),
            s.altitude_m,
            s.cost
        );
    }
    write_atomically(csv, text.as_bytes()).map_err(|source| CliError::Write {
        path: csv.to_path_buf(),
        source,
    })?;
    say(format_args!(
        "{}: {} samples; recovered {}, J = {:.4}, recovery time {}, peak alpha {:.2} deg, peak elevator {:.2} deg\n",
        csv.display(),
        history.len(),
        metrics.recovered,
        metrics.cost,
        metrics.recovery_time_s.map_or("-".into(), |t| format!("{t:.2} s")),
        metrics.peak_alpha_deg,
        metrics.peak_elevator_deg
    ))?;
    Ok(())
}
