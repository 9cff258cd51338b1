//! The stall-recovery protocol table of the classical controllers.
//!
//! `f8-protocol [--env envs/F8Stall-v0.toml | --env F8StallLag-v0] [--alpha0-deg 25.69,...] [--json]`

use std::io::Write;
use std::path::Path;
use std::process::ExitCode;

use clap::Parser;
use f8_plant::report::{protocol_table, TableOptions};
use f8_plant::spec::BUILTIN_SPEC_SOURCES;
use f8_plant::{classical, EnvSpec};

#[derive(Parser)]
#[command(
    version,
    about = "Fly the linear, 2nd and 3rd-order laws through the stall-recovery protocol"
)]
struct Args {
    /// Environment spec: a TOML file or a built-in id; the paper's setting when omitted.
    #[arg(long)]
    env: Option<String>,
    /// Initial angles of attack of the table, deg (theta0 = q0 = 0).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true,
          default_values_t = f8_plant::report::PAPER_ALPHA0_DEG)]
    alpha0_deg: Vec<f64>,
    /// Print JSON instead of the human-readable table.
    #[arg(long)]
    json: bool,
}

fn load(env: Option<&str>) -> Result<EnvSpec, String> {
    let Some(env) = env else {
        return Ok(EnvSpec::default());
    };
    let path = Path::new(env);
    let builtin = BUILTIN_SPEC_SOURCES.iter().any(|(id, _)| *id == env);
    if path.exists() || !builtin {
        EnvSpec::from_path(path).map_err(|e| {
            if path.exists() {
                e.to_string()
            } else {
                let ids: Vec<_> = BUILTIN_SPEC_SOURCES.iter().map(|(id, _)| *id).collect();
                format!("{e}; nor is {env:?} a built-in id {ids:?}")
            }
        })
    } else {
        EnvSpec::builtin(env).map_err(|e| e.to_string())
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    let spec = match load(args.env.as_deref()) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: --env: {e}");
            return ExitCode::from(2);
        }
    };
    let bound = spec.divergence.alpha_deg.min(90.0);
    if let Some(bad) = args
        .alpha0_deg
        .iter()
        .find(|a| !(a.is_finite() && **a >= 0.0 && **a < bound))
    {
        eprintln!(
            "error: --alpha0-deg {bad}: must be in [0, {bound}) (the divergence bound \
             divergence.alpha_deg of {})",
            spec.id
        );
        return ExitCode::from(2);
    }
    let controllers = classical();
    let table = protocol_table(
        &spec,
        &controllers,
        &TableOptions {
            alpha0_deg: args.alpha0_deg.clone(),
            ..TableOptions::default()
        },
    );
    let text = if args.json {
        serde_json::to_string_pretty(&table).expect("the table serialises") + "\n"
    } else {
        table.to_text()
    };
    // A closed pipe (`| head`) is not an error worth a panic.
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: writing the table: {e}");
            ExitCode::FAILURE
        }
    }
}
