//! `ac-train`: train the adaptive critic, evaluate it in the stall-recovery protocol
//! beside the classical laws, fly one recovery to CSV.
//!
//! ```text
//! ac-train train [--env envs/F8Stall-v0.toml] [--config FILE] [--seed N] --out policy.json [--resume]
//! ac-train eval --policy policy.json [--alpha0-deg 25.69,...] [--json]
//! ac-train simulate --policy policy.json --alpha0-deg 35 --csv out.csv
//! ```

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use ac_train::policy::write_atomically;
use ac_train::{Policy, PolicyFile, TrainConfig, Trainer};
use f8_plant::protocol::simulate;
use f8_plant::report::{protocol_table, TableOptions, PAPER_ALPHA0_DEG};
use f8_plant::{classical, Controller, EnvSpec, PlantState};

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
        /// The policy file, rewritten whole after every cycle.
        #[arg(long)]
        out: PathBuf,
        /// Continue the interrupted run checkpointed in --out.
        #[arg(long)]
        resume: bool,
    },
    /// The stall-recovery table: the adaptive critic beside linear, 2nd and 3rd order.
    Eval {
        #[arg(long)]
        policy: PathBuf,
        /// Initial angles of attack of the table, deg (theta0 = q0 = 0).
        #[arg(long, value_delimiter = ',', default_values_t = PAPER_ALPHA0_DEG)]
        alpha0_deg: Vec<f64>,
        /// JSON instead of the human-readable table.
        #[arg(long)]
        json: bool,
    },
    /// Fly the policy from one initial state and write the time history.
    Simulate {
        #[arg(long)]
        policy: PathBuf,
        #[arg(long)]
        alpha0_deg: f64,
        #[arg(long, default_value_t = 0.0)]
        theta0_deg: f64,
        #[arg(long, default_value_t = 0.0)]
        pitch_rate0_deg_s: f64,
        /// Columns t_s, alpha_deg, theta_deg, pitch_rate_deg_s, elevator_deg, altitude_m, cost.
        #[arg(long)]
        csv: PathBuf,
    },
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
        } => eval(&policy, &alpha0_deg, json),
        Command::Simulate {
            policy,
            alpha0_deg,
            theta0_deg,
            pitch_rate0_deg_s,
            csv,
        } => simulate_to_csv(&policy, [alpha0_deg, theta0_deg, pitch_rate0_deg_s], &csv),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

fn train(
    env: Option<&Path>,
    config_path: Option<&Path>,
    seed: Option<u64>,
    out: &Path,
    resume: bool,
) -> Result<(), String> {
    let spec = env
        .map(EnvSpec::from_path)
        .transpose()
        .map_err(|e| e.to_string())?;
    let config = config_path.map(TrainConfig::from_path).transpose()?;
    let mut trainer = if resume {
        let file = PolicyFile::load(out).map_err(|e| format!("--resume: {e}"))?;
        if let Some(spec) = &spec {
            if *spec != file.spec {
                return Err(format!(
                    "--resume: --env {} is not the spec {:?} the checkpoint {} was trained for",
                    env.unwrap().display(),
                    file.spec.id,
                    out.display()
                ));
            }
        }
        if config.is_some_and(|c| c != file.config) {
            return Err(format!(
                "--resume: --config {} differs from the configuration in {}",
                config_path.unwrap().display(),
                out.display()
            ));
        }
        if let Some(seed) = seed.filter(|&s| s != file.seed) {
            return Err(format!(
                "--resume: --seed {seed} but {} was started with seed {}",
                out.display(),
                file.seed
            ));
        }
        Trainer::from_file(file).map_err(|e| format!("--resume: {}: {e}", out.display()))?
    } else {
        let spec = spec.unwrap_or_default();
        let trainer = Trainer::new(&spec, &config.unwrap_or_default(), seed.unwrap_or(0))?;
        trainer.to_file().save(out).map_err(|e| e.0)?;
        trainer
    };
    if trainer.is_complete() {
        println!(
            "{}: training already complete ({} cycles)",
            out.display(),
            trainer.training.cycles_done
        );
        return Ok(());
    }

    let bar = ProgressBar::new(trainer.config.dhp.cycles as u64);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] cycle {pos}/{len} {msg}")
            .expect("the template is valid")
            .progress_chars("=> "),
    );
    bar.set_position(trainer.training.cycles_done as u64);
    let mut save_error = None;
    trainer.train(|t, r| {
        bar.set_position(r.cycle as u64);
        let envelope = r.envelope_deg.map_or("-".into(), |e| format!("{e:.2} deg"));
        bar.set_message(format!(
            "action {:.4} deg, critic {:.4}, recoverable {:.0}%, envelope {envelope}",
            r.action_residual_deg,
            r.critic_residual,
            100.0 * r.recoverable_fraction
        ));
        if save_error.is_none() {
            save_error = t.to_file().save(out).err();
        }
    });
    bar.finish();
    if let Some(e) = save_error {
        return Err(e.0);
    }
    let last = trainer.training.history.last();
    println!(
        "{}: {} cycles, last action residual {:.4} deg, critic residual {:.4}",
        out.display(),
        trainer.training.cycles_done,
        last.map_or(0.0, |r| r.action_residual_deg),
        last.map_or(0.0, |r| r.critic_residual)
    );
    Ok(())
}

fn eval(path: &Path, alpha0_deg: &[f64], json: bool) -> Result<(), String> {
    if let Some(bad) = alpha0_deg
        .iter()
        .find(|a| !(a.is_finite() && **a >= 0.0 && **a < 90.0))
    {
        return Err(format!("--alpha0-deg {bad}: must be in [0, 90)"));
    }
    let policy = Policy::load(path).map_err(|e| e.0)?;
    if !policy.file().training.complete {
        eprintln!(
            "warning: {}: training is not complete (resume it with train --resume)",
            path.display()
        );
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
        println!(
            "{}",
            serde_json::to_string_pretty(&table).expect("the table serialises")
        );
    } else {
        print!("{}", table.to_text());
    }
    Ok(())
}

fn simulate_to_csv(path: &Path, initial_deg: [f64; 3], csv: &Path) -> Result<(), String> {
    for (name, v) in ["--alpha0-deg", "--theta0-deg", "--pitch-rate0-deg-s"]
        .iter()
        .zip(initial_deg)
    {
        if !(v.is_finite() && v.abs() < 90.0) {
            return Err(format!(
                "{name} {v}: must be a finite number of magnitude below 90"
            ));
        }
    }
    let policy = Policy::load(path).map_err(|e| e.0)?;
    let spec = policy.spec().clone();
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
    write_atomically(csv, text.as_bytes())
        .map_err(|e| format!("cannot write {}: {e}", csv.display()))?;
    println!(
        "{}: {} samples; recovered {}, J = {:.4}, recovery time {}, peak alpha {:.2} deg, peak elevator {:.2} deg",
        csv.display(),
        history.len(),
        metrics.recovered,
        metrics.cost,
        metrics.recovery_time_s.map_or("-".into(), |t| format!("{t:.2} s")),
        metrics.peak_alpha_deg,
        metrics.peak_elevator_deg
    );
    Ok(())
}
