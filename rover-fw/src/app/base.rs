//! Return to base (thesis 7.3): once the navigation loop has brought the rover to
//! the goal marked as base, the beacon phase stands still, pans the cameras to
//! find the orange ball and drives to it until it is close.
//!
//! The phase runs on the caller's thread after the navigation loop has ended (so
//! the loop's cameras are closed and the left one can be opened again, and no
//! plan of the loop can follow one of the phase's). Each cycle: the left camera is
//! captured, the believed pose read, [`BeaconSeeker::step`] called, and its
//! command carried out: a pan goes to the pan servo (the tilt held at the
//! seeker's), a drive is published to goal management as a short plan, anything
//! else publishes the empty plan, which holds the wheels. The failsafe is checked
//! every cycle; it stops the wheels itself, whatever was published.

use std::time::Duration;

use anyhow::Context as _;
use serde::Serialize;

use super::nav_setup::stereo_cameras;
use crate::config::Config;
use crate::drivers::serial::{SerialError, SerialPort, StdDelay};
use crate::drivers::sv203::{ServoAddress, ServoPosition};
use crate::nav::Point;
use crate::nav::beacon::{BeaconCommand, BeaconConfig, BeaconSeeker};
use crate::nav::goal::Plan;
use crate::navigation::{pan_tilt_of, rig_of};
use crate::perception::RgbImage;
use crate::runtime::clock::Clock;
use crate::runtime::servo_writer::ServoHandle;
use crate::runtime::shared::Shared;

/// Cycle period of the beacon phase.
const PERIOD: Duration = Duration::from_millis(200);
/// The longest the beacon phase may take.
const TIME_LIMIT: Duration = Duration::from_secs(120);
/// Pan rate assumed for the servo when telling the seeker where the pan is,
/// rad/s: slower than the SV203's (hal-sim's turns about 280 degrees a second),
/// so the pan the seeker is told is never ahead of the true one.
const PAN_RATE_RPS: f64 = 1.5;

/// How the beacon phase ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BeaconReport {
    /// The rover stopped at the ball.
    pub done: bool,
    /// Why not, when not.
    pub reason: Option<String>,
    /// True ground distance from the left camera to the ball's centre at the end,
    /// metres (`null` without the simulator's truth).
    pub ball_distance_m: Option<f64>,
    /// Frames the ball was seen in.
    pub sightings: u32,
}

/// The seeker's settings for `config`'s rig: its left camera, the tilt and pan
/// ranges of the defaults.
pub fn beacon_config(config: &Config) -> anyhow::Result<BeaconConfig> {
    let beacon = BeaconConfig {
        camera: rig_of(config).left,
        ..BeaconConfig::default()
    };
    beacon.validate().context("the beacon settings")?;
    Ok(beacon)
}

/// Servo position of a pan or tilt angle of `deg` degrees from the servo's
/// neutral under `config`'s calibration (the inverse of [`pan_tilt_of`]).
fn servo_position(config: &Config, key: &str, deg: f64) -> anyhow::Result<ServoPosition> {
    let position = 128.0 + deg * config.navigation.cameras.counts_per_degree;
    if !(position.is_finite() && (0.0..=255.0).contains(&position.round())) {
        anyhow::bail!("the {key} servo cannot turn {deg:.1} degrees from its neutral");
    }
    Ok(ServoPosition(position.round() as u8))
}

/// The pan and tilt servos with the tilt held at the seeker's.
struct PanServo {
    line: ServoHandle<SerialPort, StdDelay>,
    pan: ServoAddress,
    tilt: (ServoAddress, ServoPosition),
}

impl PanServo {
    fn point(&self, config: &Config, pan_rad: f64) -> anyhow::Result<()> {
        let pan = (
            self.pan,
            servo_position(config, "camera pan", pan_rad.to_degrees())?,
        );
        let tilt = self.tilt;
        self.line
            .set_targets(|s| {
                s.set_target::<SerialError>(pan.0, pan.1)?;
                s.set_target::<SerialError>(tilt.0, tilt.1)
            })
            .map_err(|e| anyhow::anyhow!("cannot point the cameras: {e}"))
    }
}

/// How far past goal management's reach radius a drive's goal is put.
const BEYOND_REACH_M: f64 = 0.15;

/// `goal` moved along the line from `from` to at least `reach_m +`
/// [`BEYOND_REACH_M`] from it.
fn beyond_reach(from: Point, goal: Point, reach_m: f64) -> Point {
    let d = from.distance_to(goal);
    let least = reach_m + BEYOND_REACH_M;
    if d >= least || d < 1e-9 {
        return goal;
    }
    let scale = least / d;
    Point::new(
        from.x + (goal.x - from.x) * scale,
        from.y + (goal.y - from.y) * scale,
    )
}

/// Ground distance from the true left camera (the rover at `truth`, the pan at
/// `pan_rad`) to the ball's centre, metres; `None` without a ball in the truth.
pub fn camera_to_ball_m(
    config: &Config,
    truth: &super::truth::WorldTruth,
    pan_rad: f64,
) -> Option<f64> {
    let ball = truth.ball?;
    let mount = rig_of(config).left;
    let pose = truth.pose;
    let (sin_h, cos_h) = pose.heading.sin_cos();
    let (sin_p, cos_p) = (pose.heading + pan_rad).sin_cos();
    let axis = Point::new(
        pose.x + mount.pan_axis_forward_m * cos_h,
        pose.y + mount.pan_axis_forward_m * sin_h,
    );
    let lens = Point::new(
        axis.x - sin_p * mount.lateral_offset_m,
        axis.y + cos_p * mount.lateral_offset_m,
    );
    Some(lens.distance_to(ball))
}

/// Runs the beacon phase on `shared` until the seeker is done or fails, the
/// failsafe fires, the stack shuts down or the time limit passes. Returns the report and the pan the cameras were left at.
pub fn run_beacon_phase(
    config: &Config,
    shared: &Shared,
    line: ServoHandle<SerialPort, StdDelay>,
    clock: &dyn Clock,
) -> anyhow::Result<(BeaconReport, f64)> {
    let beacon = beacon_config(config)?;
    let mut seeker = BeaconSeeker::new(beacon).context("the beacon settings")?;
    let Some([mut left, _]) = stereo_cameras(config)? else {
        anyhow::bail!("the beacon phase needs the cameras");
    };
    let servo = |key: &str, at: [u8; 2]| {
        crate::config::devices::servo_address(at)
            .with_context(|| format!("sv203.servos.{key} is not a servo"))
    };
    let neutral_tilt = pan_tilt_of(config, 128, 128).tilt_from_vertical_rad;
    let tilt_deg = (beacon.tilt_from_vertical_rad - neutral_tilt).to_degrees();
    let servos = PanServo {
        line,
        pan: servo("camera_pan", config.sv203.servos.camera_pan)?,
        tilt: (
            servo("camera_tilt", config.sv203.servos.camera_tilt)?,
            servo_position(config, "camera tilt", tilt_deg)?,
        ),
    };
    let n = &config.navigation;
    let mut pan_rad = pan_tilt_of(config, n.pan_position, n.tilt_position).pan_rad;
    let mut target_pan = pan_rad;
    servos.point(config, target_pan)?;
    let start = clock.now();
    let mut sightings = 0u32;
    let mut last_drive: Option<(Point, f64)> = None;
    let mut last = start;
    let reason = loop {
        let now = clock.now();
        let turn = PAN_RATE_RPS * now.saturating_sub(last).as_secs_f64();
        pan_rad += (target_pan - pan_rad).clamp(-turn, turn);
        last = now;
        if let Some(reason) = shared.failsafe().reason() {
            break Some(format!("stopped by the failsafe: {reason}"));
        }
        if !shared.running() {
            break Some("the rover was shut down".to_owned());
        }
        if now.saturating_sub(start) > TIME_LIMIT {
            break Some(format!(
                "the beacon was not reached in {} s",
                TIME_LIMIT.as_secs()
            ));
        }
        let frame = match left.capture() {
            Ok(frame) => Some(frame),
            Err(err) => {
                tracing::warn!(%err, "beacon: no frame from the left camera");
                None
            }
        };
        let image = match &frame {
            Some(f) => Some(
                RgbImage::new(f.width as usize, f.height as usize, &f.rgb)
                    .map_err(|e| anyhow::anyhow!("left camera frame: {e}"))?,
            ),
            None => None,
        };
        let pose = shared.state().pose;
        let command = seeker.step(clock.now(), pose, pan_rad, image.as_ref());
        if image.is_some() && seeker.last_sighting().is_some() {
            sightings += 1;
        }
        tracing::debug!(?command, "beacon: step");
        match command {
            BeaconCommand::Pan { pan_rad: to } => {
                shared.publish_plan(Plan::default());
                last_drive = None;
                target_pan = to;
            }
            BeaconCommand::DriveTo {
                goal,
                speed_mps,
                pan_rad: to,
            } => {
                target_pan = to;
                // Goal management takes a waypoint within its reach radius as
                // reached, so a goal nearer than that is put beyond it on the same
                // line: the seeker says when to stop, every cycle.
                let goal = beyond_reach(pose.position(), goal, config.nav.goal.reach_radius_m);
                // A new plan only when the goal moved: each one restarts the path.
                if last_drive.is_none_or(|(g, s)| g.distance_to(goal) > 0.05 || s != speed_mps) {
                    let spacing = config.nav.goal.waypoint_spacing_m;
                    shared.publish_plan(Plan::through(
                        pose.position(),
                        &[goal],
                        spacing,
                        speed_mps,
                    ));
                    last_drive = Some((goal, speed_mps));
                }
            }
            BeaconCommand::Hold => {
                shared.publish_plan(Plan::default());
                last_drive = None;
            }
            BeaconCommand::Done => break None,
            BeaconCommand::Failed { reason } => break Some(reason),
        }
        servos.point(config, target_pan)?;
        clock.sleep_until(now + PERIOD);
    };
    shared.publish_plan(Plan::default());
    Ok((
        BeaconReport {
            done: reason.is_none(),
            reason,
            ball_distance_m: None,
            sightings,
        },
        pan_rad,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn servo_positions_invert_the_navigation_calibration_and_refuse_what_a_servo_cannot_do() {
        let config = Config::parse(include_str!("../../examples/sim.toml")).expect("valid");
        for deg in [-80.0, -7.0, 0.0, 20.0, 80.0] {
            let ServoPosition(p) = servo_position(&config, "camera pan", deg).unwrap();
            let back = pan_tilt_of(&config, p, 128).pan_rad.to_degrees();
            assert!((back - deg).abs() < 0.5, "{deg} -> {p} -> {back}");
        }
        let err = servo_position(&config, "camera pan", 120.0).unwrap_err();
        assert!(err.to_string().contains("camera pan"), "{err}");
        assert!(servo_position(&config, "camera pan", f64::NAN).is_err());
    }

    #[test]
    fn a_drive_goal_inside_the_reach_radius_is_put_beyond_it_on_the_same_line() {
        let from = Point::new(1.0, 1.0);
        let near = beyond_reach(from, Point::new(1.03, 1.04), 0.10);
        assert!((from.distance_to(near) - 0.25).abs() < 1e-9, "{near:?}");
        assert!(((near.y - 1.0) / (near.x - 1.0) - 4.0 / 3.0).abs() < 1e-9);
        let far = Point::new(2.0, 1.0);
        assert_eq!(beyond_reach(from, far, 0.10), far);
    }
}
