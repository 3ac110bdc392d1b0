//! The `imstwin` command line. Exit codes: 0 done, 1 a run failed, 2 bad
//! input (scenario, override, MJCF, arguments), 130 interrupted.

use clap::{Parser, Subcommand};
use imstwin::app;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "imstwin",
    version,
    about = "Digital twin of a hydraulic excavator front with independent metering: \
             MuJoCo dynamics, our hydraulics, the paper's controller and baselines, MCAP logs."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a PNG of the machine headless (OSMesa), at home or at a time
    /// of a scenario.
    Snapshot {
        /// Scenario to run up to --time (default: the machine at home).
        scenario: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 640)]
        width: u32,
        #[arg(long, default_value_t = 480)]
        height: u32,
        /// Simulated time of the picture [s] (needs a scenario).
        #[arg(long)]
        time: Option<f64>,
        /// Fixed camera in the MJCF.
        #[arg(long, default_value = "overview")]
        camera: String,
        #[arg(long)]
        controller: Option<String>,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Snapshot {
            scenario,
            out,
            width,
            height,
            time,
            camera,
            controller,
            set,
        } => app::snapshot(&app::SnapshotArgs {
            scenario,
            out,
            width,
            height,
            time,
            camera,
            controller,
            set,
        }),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("imstwin: error: {e}");
            let mut source = std::error::Error::source(&e);
            while let Some(s) = source {
                let text = s.to_string();
                if !e.to_string().contains(&text) {
                    eprintln!("  caused by: {text}");
                }
                source = s.source();
            }
            ExitCode::from(e.exit_code() as u8)
        }
    }
}
