//! The `supertwist` command: parses arguments, sets up logging, and calls the library.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use supertwist::config::{ConfigError, load_scenario};
use supertwist::control::ControllerKind;
use supertwist::run::{self, FlyOptions};

/// Exit status for a configuration file that cannot be used.
const EXIT_CONFIG: u8 = 2;
/// Exit status for a flight that diverged.
const EXIT_DIVERGED: u8 = 3;

#[derive(Parser)]
#[command(name = "supertwist", version, about = "A quadcopter SITL flying a super-twisting sliding-mode controller")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Fly one controller on a scenario headless: writes flight.csv, metrics.json and figures.
    Fly {
        /// Scenario file (mission/*.toml).
        scenario: PathBuf,
        /// Controller: st-smc, smc, it2-fuzzy or pid (default: the scenario's first).
        #[arg(long)]
        controller: Option<ControllerKind>,
        /// Airframe file to fly instead of the scenario's (sitl/*.toml).
        #[arg(long)]
        airframe: Option<PathBuf>,
        /// Output directory (default: out/<scenario>-<controller>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Skip the PNG figures.
        #[arg(long)]
        no_figures: bool,
    },
    /// Fly several controllers on the same scenario and compare them: comparison.json, comparison.md, figures.
    Compare {
        /// Scenario file (mission/*.toml).
        scenario: PathBuf,
        /// Comma-separated controllers (default: the scenario's list).
        #[arg(long, value_delimiter = ',')]
        controllers: Option<Vec<ControllerKind>>,
        /// Airframe file to fly instead of the scenario's (sitl/*.toml).
        #[arg(long)]
        airframe: Option<PathBuf>,
        /// Output directory (default: out/<scenario>-compare).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Skip the PNG figures.
        #[arg(long)]
        no_figures: bool,
    },
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.command {
        Command::Fly { scenario, controller, airframe, out, no_figures } => {
            let sc = match load_scenario(&scenario, airframe.as_deref()) {
                Ok(s) => s,
                Err(e) => return config_error(&e),
            };
            let kind = controller.unwrap_or(sc.controllers[0]);
            let dir = out.unwrap_or_else(|| PathBuf::from(format!("out/{}-{}", sc.name, kind.name())));
            let opts = FlyOptions { csv: true, figures: !no_figures, progress: true };
            match run::fly(&sc, kind, &dir, &opts) {
                Ok(r) => {
                    println!("{}", run::summary(&r.metrics, &r.dir));
                    if r.metrics.diverged { ExitCode::from(EXIT_DIVERGED) } else { ExitCode::SUCCESS }
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Compare { scenario, controllers, airframe, out, no_figures } => {
            let sc = match load_scenario(&scenario, airframe.as_deref()) {
                Ok(s) => s,
                Err(e) => return config_error(&e),
            };
            let kinds = controllers.unwrap_or_else(|| sc.controllers.clone());
            let dir = out.unwrap_or_else(|| PathBuf::from(format!("out/{}-compare", sc.name)));
            let opts = FlyOptions { csv: true, figures: !no_figures, progress: true };
            match run::compare(&sc, &kinds, &dir, &opts) {
                Ok(results) => {
                    for r in &results {
                        println!("{}", run::summary(&r.metrics, &r.dir));
                    }
                    println!("comparison: {}", dir.join("comparison.md").display());
                    if results.iter().any(|r| r.metrics.diverged) {
                        ExitCode::from(EXIT_DIVERGED)
                    } else {
                        ExitCode::SUCCESS
                    }
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::FAILURE
                }
            }
        }
    }
}

fn config_error(e: &ConfigError) -> ExitCode {
    eprintln!("error: {e}");
    ExitCode::from(EXIT_CONFIG)
}
