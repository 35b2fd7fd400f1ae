//! The `rover-fw` command line: the flags, and the words of errors that name them
//! (the library's errors do not know how their values were given).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Parser, Subcommand};

use super::check;
use super::drive::{WaypointError, failure_line, parse_waypoints};
use super::drive_command::{self, DriveSummary};
use crate::config::Config;

/// Onboard firmware for the rover's PC/104 computer.
#[derive(Parser)]
#[command(name = "rover-fw", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Open every configured device and report what answers; exit status 0 only
    /// when every device answered.
    Check {
        /// The rover's config file (see rover-fw/rover.toml).
        #[arg(long)]
        config: PathBuf,
        /// Take relative device paths of the config relative to this directory
        /// (for hal-sim: the directory given to `hal-sim --dir`).
        #[arg(long)]
        device_dir: Option<PathBuf>,
    },
    /// Drive a path with the onboard stack (no obstacle avoidance); the last line
    /// on stdout is a JSON report, the exit status non-zero when the path was not
    /// completed.
    Drive {
        /// The rover's config file (see rover-fw/rover.toml).
        #[arg(long)]
        config: PathBuf,
        /// Take relative device paths of the config relative to this directory;
        /// its `control.sock`, when present, gives the simulator's ground truth.
        #[arg(long)]
        device_dir: Option<PathBuf>,
        /// Waypoints "x1,y1 x2,y2 ..." in metres, from a start at (0,0) facing +x.
        #[arg(long, allow_hyphen_values = true)]
        waypoints: String,
    },
    /// Run as a mission agent: start the navigation stack, connect to the base
    /// station the config names and carry out its commands until SIGTERM or
    /// SIGINT (exit status 0 after stopping the wheels). Prints one JSON line on
    /// stdout once the devices are open and the stack is up.
    Run {
        /// The rover's config file (see rover-fw/deploy/rover.toml).
        #[arg(long)]
        config: PathBuf,
        /// Take relative device paths of the config relative to this directory
        /// (for hal-sim: the directory given to `hal-sim --dir`).
        #[arg(long)]
        device_dir: Option<PathBuf>,
    },
    /// Drive to one goal through the navigation loop (cameras, obstacle map,
    /// re-planning); the last line on stdout is a JSON report, the exit status
    /// non-zero when the goal was not reached.
    Navigate {
        /// The rover's config file (see rover-fw/rover.toml).
        #[arg(long)]
        config: PathBuf,
        /// Take relative device paths of the config relative to this directory;
        /// its `control.sock`, when present, gives the simulator's ground truth.
        #[arg(long)]
        device_dir: Option<PathBuf>,
        /// The goal "x,y" in metres, from a start at (0,0) facing +x.
        #[arg(long, allow_hyphen_values = true)]
        goal: String,
        /// The goal is the base: once there, find the orange beacon ball with the
        /// cameras and drive to it (the report's `beacon`).
        #[arg(long)]
        base: bool,
        /// Save the obstacle map made on the way here (ROS map_server YAML, with
        /// its PGM beside it).
        #[arg(long)]
        map_out: Option<PathBuf>,
    },
    /// Plan one path on a map file (ROS map_server YAML + PGM) and print it as one
    /// JSON object; the exit status is non-zero when there is no path.
    Path(super::path::PathArgs),
    /// Train the obstacle network on a directory of labelled frames (70/30 split
    /// by frame), print the validation accuracy, precision and recall, and write
    /// the model file.
    Train(super::train::TrainArgs),
    /// Score an obstacle model (default: the built-in one) on a directory of
    /// labelled frames: accuracy, precision and recall per cell.
    Evaluate(super::train::EvaluateArgs),
}

/// Parses the command line and runs the command; the exit status says whether it
/// succeeded.
pub fn main() -> anyhow::Result<ExitCode> {
    run_from(std::env::args_os())
}

/// Parses `args` (the first is the program name) as the `rover-fw` command line and
/// runs the command, so that another binary (the base station's demo) can run the
/// rover as a child process of its own. Help and usage errors print and exit, as
/// clap's do.
pub fn run_from<I, T>(args: I) -> anyhow::Result<ExitCode>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    match Cli::parse_from(args).command {
        Command::Check { config, device_dir } => run_check(&config, device_dir.as_deref()),
        Command::Drive {
            config,
            device_dir,
            waypoints,
        } => run_drive(&config, device_dir.as_deref(), &waypoints),
        Command::Navigate {
            config,
            device_dir,
            goal,
            base,
            map_out,
        } => run_navigate(
            &config,
            device_dir.as_deref(),
            &goal,
            map_out.as_deref(),
            base,
        ),
        Command::Path(args) => super::path::main(&args),
        Command::Train(args) => super::train::main_train(&args),
        Command::Evaluate(args) => super::train::main_evaluate(&args),
        Command::Run { config, device_dir } => run_agent(&config, device_dir.as_deref()),
    }
}

fn run_check(config: &Path, device_dir: Option<&Path>) -> anyhow::Result<ExitCode> {
    let config = Config::load(config, device_dir).context("cannot start the device check")?;
    let reports = check::check_all(&config);
    for report in &reports {
        print!("{report}");
    }
    let answered = reports.iter().filter(|r| r.answered).count();
    println!("{answered} of {} devices answered", reports.len());
    Ok(if answered == reports.len() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn run_agent(config: &Path, device_dir: Option<&Path>) -> anyhow::Result<ExitCode> {
    // Before any thread starts, so that every thread leaves the signals to one.
    let shutdown = super::run::Shutdown::on_signals()?;
    log_to_stderr("info");
    super::run::run(config, device_dir, &shutdown)?;
    Ok(ExitCode::SUCCESS)
}

fn run_drive(
    config: &Path,
    device_dir: Option<&Path>,
    waypoints: &str,
) -> anyhow::Result<ExitCode> {
    log_to_stderr("warn");
    let summary = match drive_summary(config, device_dir, waypoints) {
        Ok(summary) => summary,
        Err(err) => {
            // The last stdout line is the JSON result whatever happens; the error
            // itself still goes to stderr with a non-zero exit.
            println!("{}", failure_line(&format!("{err:#}")));
            return Err(err);
        }
    };
    eprintln!("{}", serde_json::to_string(&summary.outcome.status)?);
    println!("{}", serde_json::to_string(&summary.report)?);
    match summary.outcome.failure {
        None => Ok(ExitCode::SUCCESS),
        Some(reason) => {
            eprintln!("rover-fw drive: path not completed: {reason}");
            Ok(ExitCode::FAILURE)
        }
    }
}

fn run_navigate(
    config: &Path,
    device_dir: Option<&Path>,
    goal: &str,
    map_out: Option<&Path>,
    base: bool,
) -> anyhow::Result<ExitCode> {
    log_to_stderr("warn");
    let report = super::navigate::parse_goal(goal).and_then(|goal| {
        let config = Config::load(config, device_dir).context("cannot start navigate")?;
        super::navigate::run_navigate_to(&config, device_dir, goal, map_out, base)
    });
    let report = match report {
        Ok(report) => report,
        Err(err) => {
            println!("{}", super::navigate::failure_line(&format!("{err:#}")));
            return Err(err);
        }
    };
    println!("{}", serde_json::to_string(&report)?);
    match &report.reason {
        None => Ok(ExitCode::SUCCESS),
        Some(reason) => {
            eprintln!("rover-fw navigate: goal not reached: {reason}");
            Ok(ExitCode::FAILURE)
        }
    }
}

/// Everything of a drive up to its end: the arguments, the config, the devices
/// and the drive itself.
fn drive_summary(
    config: &Path,
    device_dir: Option<&Path>,
    waypoints: &str,
) -> anyhow::Result<DriveSummary> {
    let goals = parse_waypoints(waypoints).map_err(with_flag)?;
    let config = Config::load(config, device_dir).context("cannot start the drive")?;
    Ok(drive_command::run_drive(&config, device_dir, &goals)?)
}

/// A waypoint error with what to pass instead.
fn with_flag(err: WaypointError) -> anyhow::Error {
    match err {
        WaypointError::Empty => anyhow::anyhow!(r#"{err}: pass --waypoints "x1,y1 x2,y2 ...""#),
        WaypointError::Malformed { .. } => anyhow::anyhow!(r#"{err}, e.g. --waypoints "2,0 2,2""#),
        other => other.into(),
    }
}

/// Logs to stderr at `RUST_LOG`'s levels, or at `default` when it is unset or bad:
/// stdout is kept for the commands' results.
fn log_to_stderr(default: &str) {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default)),
        )
        .with_writer(std::io::stderr)
        .init();
}
