//! `rover-fw drive` on real devices (or hal-sim's ptys): opens the boards the config
//! names, prepares them, drives the path and reports believed and true poses.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use super::devices::{OpenError, open_imu, open_odometry, open_servos};
use super::drive::DriveReport;
use super::truth::query_truth;
use crate::config::Config;
use crate::nav::pose::Point;
use crate::runtime::clock::SystemClock;
use crate::runtime::drive_path::{DriveError, DriveOutcome, RunMode, drive_path};

/// Why `drive` could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DriveCommandError {
    /// A device could not be opened or prepared.
    #[error(transparent)]
    Device(#[from] OpenError),
    /// The drive itself could not start.
    #[error(transparent)]
    Drive(#[from] DriveError),
}

/// What `drive` prints last, and why the path was not completed if it was not.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveSummary {
    /// The JSON report.
    pub report: DriveReport,
    /// The full outcome, with the loops' statistics.
    pub outcome: DriveOutcome,
}

/// Opens the devices of `config`, drives through `goals` and reads the truth from
/// `device_dir/control.sock` when a simulator serves one, at the start and the
/// end, reporting the end relative to the start (the believed pose's frame).
pub fn run_drive(
    config: &Config,
    device_dir: Option<&Path>,
    goals: &[Point],
) -> Result<DriveSummary, DriveCommandError> {
    let nav = config.nav_settings();
    let actuator = open_servos(config)?;
    let imu = open_imu(config)?;
    let control = device_dir
        .map(|dir| dir.join("control.sock"))
        .filter(|path| path.exists());
    let read_truth = |path: &Path| {
        query_truth(path, Duration::from_secs(2))
            .map_err(|err| tracing::warn!(%err, "no ground truth"))
            .ok()
    };
    // The simulator's truth is in its world frame; the believed pose is in the
    // frame the rover starts in. Where it started converts one into the other.
    let start_truth = control.as_deref().and_then(read_truth);
    let clock = Arc::new(SystemClock::new());
    let odometry = open_odometry(config)?;
    let outcome = drive_path(
        &nav,
        imu,
        odometry,
        actuator,
        goals,
        clock,
        RunMode::Threads,
    )?;
    let truth = start_truth.and_then(|start| {
        let now = read_truth(control.as_deref()?)?;
        Some(now.relative_to(start))
    });
    let report = DriveReport::new(&outcome, truth);
    Ok(DriveSummary { report, outcome })
}
