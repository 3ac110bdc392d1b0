//! The `imstwin` command line. Exit codes: 0 done, 1 a run failed, 2 bad
//! input (scenario, override, MJCF, arguments), 130 interrupted.

use clap::{Parser, Subcommand};
use imstwin::{app, output, perf, sweep};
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
enum SweepAction {
    /// Merge shard files (`sweep --shard K/N`) into the unsharded sweep's
    /// lines and summary; refuses overlapping or missing shards.
    Merge {
        /// The shards' .jsonl files (their .summary.json beside them).
        #[arg(required = true)]
        parts: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Subcommand)]
enum Command {
    /// Run one scenario: MCAP log, metrics JSON, summary table.
    Run {
        /// Scenario file (scenarios/*.toml).
        scenario: PathBuf,
        /// Controller: c1, c2, pid or open-loop (default: the scenario's).
        #[arg(long)]
        controller: Option<String>,
        /// MCAP log to write.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Metrics JSON to write.
        #[arg(long)]
        metrics: Option<PathBuf>,
        /// Override a scenario key: --set sim.physics_dt=0.0005 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Message encoding of the MCAP: json, protobuf (Foxglove's
        /// schemas, 20 % smaller) or ros2 (CDR, for ROS 2 tools).
        #[arg(long, default_value = "json")]
        encoding: imstwin::log::Encoding,
        /// Serve the run to Foxglove over its WebSocket protocol while it
        /// runs (default address 127.0.0.1:8765; port 0 picks a free one).
        #[arg(long, value_name = "HOST:PORT", num_args = 0..=1, default_missing_value = imstwin::log::live::DEFAULT_ADDR)]
        live: Option<String>,
        /// Pace the run to the wall clock (one simulated second per second).
        #[arg(long)]
        realtime: bool,
    },
    /// Run one scenario under several controllers; metrics, table and plots.
    Compare {
        scenario: PathBuf,
        /// Comma-separated controllers.
        #[arg(long, default_value = "c1,c2,pid", value_delimiter = ',')]
        controllers: Vec<String>,
        /// Output folder (created).
        #[arg(long)]
        out_dir: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        #[arg(long)]
        quiet: bool,
        /// Runs per controller on seeds base..base+N, with paired statistics (>= 1).
        #[arg(long, default_value_t = 1)] // seeds:
        seeds: usize, // seeds:
        /// Message encoding of the MCAPs: json, protobuf or ros2.
        #[arg(long, default_value = "json")]
        encoding: imstwin::log::Encoding,
    },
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
    /// Measure the full twin against bare mj_step of the same model.
    Bench {
        /// Print the figures as JSON.
        #[arg(long)]
        json: bool,
        /// Scenario to run (default: scenarios/flat-ground.toml).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Repetitions of each measurement.
        #[arg(long, default_value_t = 3)]
        reps: usize,
    },
    /// Monte-Carlo robustness sweep over the scenario's [sweep] distributions
    /// (`sweep merge PARTS... --out S.jsonl` joins shards).
    #[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
    Sweep {
        #[command(subcommand)]
        action: Option<SweepAction>,
        #[arg(required = true)]
        scenario: Option<PathBuf>,
        /// Runs in the whole sweep (all shards).
        #[arg(long, required = true)]
        runs: Option<usize>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Run only shard K of N (1-based), e.g. 2/8.
        #[arg(long)]
        shard: Option<String>,
        /// Replay only run I (0-based), identically to its line in the full sweep.
        #[arg(long = "run")]
        only: Option<usize>,
        /// JSON lines output (one line per run, in run order; the summary
        /// goes to OUT's .summary.json).
        #[arg(long, required = true)]
        out: Option<PathBuf>,
        #[arg(long)]
        controller: Option<String>,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    // export: one table per MCAP channel, Parquet or CSV (src/export.rs).
    /// Export an MCAP log: one Parquet or CSV table per channel.
    Export {
        /// The MCAP file.
        file: PathBuf,
        /// parquet or csv.
        #[arg(long, default_value = "parquet")]
        format: imstwin::export::Format,
        /// Output folder (created).
        #[arg(long)]
        out: PathBuf,
    },
    /// Replay a log of valve commands on the twin (open loop, or closed loop
    /// on its reference) and report the fit per signal (docs/calibration.md).
    Replay {
        /// The log: CSV, Parquet or MCAP.
        log: PathBuf,
        /// Which column is what (MAP.toml).
        #[arg(long)]
        map: PathBuf,
        /// Folder for replay.mcap, fit.json, fit.md and the overlay plots (created).
        #[arg(long)]
        out_dir: Option<PathBuf>,
        /// Override a scenario key after the map's (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Compare from this time of the replay on [s].
        #[arg(long, default_value_t = 0.0)]
        from: f64,
    },
    /// Fit plant parameters (FIT.toml) to a log by replaying it; writes them
    /// as a scenario fragment (docs/calibration.md).
    Calibrate {
        /// The log: CSV, Parquet or MCAP.
        log: PathBuf,
        #[arg(long)]
        map: PathBuf,
        /// The parameters to fit, their bounds, the signals.
        #[arg(long)]
        fit: PathBuf,
        /// The scenario fragment to write (TOML).
        #[arg(long)]
        out: PathBuf,
        /// The full report (estimates, uncertainty, correlations, fit before and after) as JSON.
        #[arg(long)]
        report: Option<PathBuf>,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Run a scenario and write what a rig's logger records (commands,
    /// sensor readings, reference) as CSV or Parquet, with its map.
    RigLog {
        scenario: PathBuf,
        /// LOG.csv or LOG.parquet.
        #[arg(long)]
        out: PathBuf,
        /// The map of the log to write (MAP.toml).
        #[arg(long)]
        map_out: Option<PathBuf>,
        #[arg(long)]
        controller: Option<String>,
        /// The log's machine: overrides not repeated in the map.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// The map's initial averaging window [s] (the log starts at rest).
        #[arg(long, default_value_t = 0.0)]
        initial_average: f64,
    },
    /// Parse and validate a scenario against its model, run nothing.
    Check {
        scenario: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
}

fn main() -> ExitCode {
    // A write past `ulimit -f` fails with "File too large" (EFBIG) and is
    // handled like a full disk (docs/errors.md), instead of the kernel's
    // SIGXFSZ killing the process without a word.
    // SAFETY: setting a standard signal's disposition to "ignore" before
    // any thread is started.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    let cli = Cli::parse();
    let stop = app::install_signal_handlers();
    // The environment's settings are input too: refused before any work.
    let result = if let Err(e) = imstwin::log::WriteMode::from_env() {
        Err(imstwin::Error::Usage(e.to_string()))
    } else {
        command(cli, stop)
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // eprint ignores a closed or full stderr: the exit code still tells.
            let mut text = format!("imstwin: error: {e}\n");
            let mut source = std::error::Error::source(&e);
            while let Some(s) = source {
                let cause = s.to_string();
                if !e.to_string().contains(&cause) {
                    text += &format!("  caused by: {cause}\n");
                }
                source = s.source();
            }
            output::eprint(&text);
            ExitCode::from(e.exit_code() as u8)
        }
    }
}

/// Run the command line's command.
fn command(cli: Cli, stop: app::StopFlag) -> Result<(), imstwin::Error> {
    match cli.command {
        Command::Run {
            scenario,
            controller,
            out,
            metrics,
            set,
            quiet,
            encoding,
            live,
            realtime,
        } => app::run(&app::RunArgs {
            scenario,
            controller,
            out,
            metrics,
            set,
            progress: !quiet,
            stop,
            encoding,
            live,
            realtime,
        }),
        Command::Compare {
            scenario,
            controllers,
            out_dir,
            set,
            quiet,
            seeds, // seeds:
            encoding,
        } => app::compare(
            &scenario,
            &controllers,
            &out_dir,
            &set,
            !quiet,
            stop,
            seeds,
            encoding,
        ),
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
            stop,
            scenario,
            out,
            width,
            height,
            time,
            camera,
            controller,
            set,
        }),
        Command::Bench {
            json,
            scenario,
            reps,
        } => perf::bench(scenario, reps, json, stop),
        Command::Sweep {
            action: Some(SweepAction::Merge { parts, out }),
            ..
        } => sweep::merge(&parts, &out),
        Command::Sweep {
            action: None,
            scenario,
            runs,
            jobs,
            shard,
            only,
            out,
            controller,
            set,
        } => sweep::sweep(&sweep::SweepArgs {
            scenario: scenario.unwrap_or_default(),
            runs: runs.unwrap_or_default(),
            jobs,
            shard,
            only,
            out: out.unwrap_or_default(),
            controller,
            set,
            stop,
        }),
        Command::Check { scenario, set } => app::check(&scenario, &set),
        Command::Calibrate {
            log,
            map,
            fit,
            out,
            report,
            set,
        } => imstwin::replay::calibrate(&imstwin::replay::CalibrateArgs {
            log,
            map,
            fit,
            out,
            report,
            set,
        }),
        Command::RigLog {
            scenario,
            out,
            map_out,
            controller,
            set,
            initial_average,
        } => imstwin::replay::rig_log(&imstwin::replay::RigLogArgs {
            scenario,
            out,
            map_out,
            controller,
            set,
            initial_average_s: initial_average,
            stop,
        }),
        Command::Replay {
            log,
            map,
            out_dir,
            set,
            from,
        } => imstwin::replay::replay(&imstwin::replay::ReplayArgs {
            log,
            map,
            out_dir,
            set,
            from_s: from,
            stop,
        }),
        // export:
        Command::Export { file, format, out } => {
            let files = imstwin::export::export(&file, format, &out)?;
            let mut text = String::new();
            for f in files {
                text += &format!("{}\n", f.display());
            }
            output::print(&text)
        }
    }
}
