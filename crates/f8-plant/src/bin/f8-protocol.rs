//! The stall-recovery protocol table of the classical controllers.
//!
//! `f8-protocol [--env envs/F8Stall-v0.toml] [--alpha0-deg 25.69,...] [--json]`

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use f8_plant::report::{protocol_table, TableOptions};
use f8_plant::{classical, EnvSpec};

#[derive(Parser)]
#[command(version, about = "Fly the linear, 2nd and 3rd-order laws through the stall-recovery protocol")]
struct Args {
    /// Environment spec (TOML); the paper's setting when omitted.
    #[arg(long)]
    env: Option<PathBuf>,
    /// Initial angles of attack of the table, deg (theta0 = q0 = 0).
    #[arg(long, value_delimiter = ',', default_values_t = f8_plant::report::PAPER_ALPHA0_DEG)]
    alpha0_deg: Vec<f64>,
    /// Print JSON instead of the human-readable table.
    #[arg(long)]
    json: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let spec = match &args.env {
        Some(path) => match EnvSpec::from_path(path) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(2);
            }
        },
        None => EnvSpec::default(),
    };
    if let Some(bad) = args.alpha0_deg.iter().find(|a| !(a.is_finite() && **a >= 0.0 && **a < 90.0)) {
        eprintln!("error: --alpha0-deg {bad}: must be in [0, 90)");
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
    if args.json {
        println!("{}", serde_json::to_string_pretty(&table).expect("the table serialises"));
    } else {
        print!("{}", table.to_text());
    }
    ExitCode::SUCCESS
}
