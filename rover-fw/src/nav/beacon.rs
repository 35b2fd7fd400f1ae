//! Return to base by the beacon (thesis 7.3): on the last traverse the rover
//! stops, pans its cameras from left to right to find the orange ball that marks
//! the base, then drives to it until it fills the image.
//!
//! [`BeaconSeeker`] is a pure state machine: each [`BeaconSeeker::step`] takes the
//! time, the pose, the pan the frame was taken at and the left camera's frame, and
//! gives one [`BeaconCommand`]. The phases:
//!
//! 1. **Hold** for [`BeaconConfig::settle_s`], so the rover has stopped.
//! 2. **Sweep**: pan to `+pan_limit_rad` (left), then step right by at most
//!    `pan_step_rad` down to `-pan_limit_rad`, looking at one frame at each stop
//!    once the pan has been there `pan_dwell_s`. Nothing seen at the last stop:
//!    [`BeaconCommand::Failed`].
//! 3. **Approach**: from each sighting, the ball's position in the start frame: its
//!    azimuth is the ray through the blob's centroid (camera model of thesis eqs.
//!    6.1-6.5, [`CameraView`]), its range the slant distance that makes a ball of
//!    [`BeaconConfig::ball_radius_m`] as wide as the blob
//!    (`r / sin(atan(d_px / 2f))`). The rover drives to a point `lookahead_m`
//!    along the line to the ball, never past the stop point, with the pan turned at
//!    the ball, so it comes back to the centre as the body turns toward it.
//! 4. **Done** once the ball fills `fill_done_share` of the image, or its range from
//!    the camera is at most `stop_distance_m`. The ball unseen for `lost_timeout_s`:
//!    [`BeaconCommand::Failed`]; while unseen for less, the rover goes on toward the
//!    last estimate (and holds if that is already at the stop point).
//!
//! Assumed: one ball of the configured radius resting on flat ground, orange as
//! [`crate::perception::beacon`] describes it, and a tilt fixed at
//! [`BeaconConfig::tilt_from_vertical_rad`] while seeking (the loop keeps it there;
//! the seeker only pans).

use std::f64::consts::PI;
use std::fmt;
use std::time::Duration;

use super::pose::{Point, Pose};
use crate::perception::beacon::{
    BeaconDetector, BeaconDetectorConfig, BeaconDetectorError, BeaconSighting, PixelBounds,
};
use crate::perception::camera::{CameraError, CameraMount, CameraView, PanTilt, StereoRig};
use crate::perception::features::RgbImage;

/// Settings of the beacon behaviour.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BeaconConfig {
    /// The camera whose frames are given (the left one of the pair).
    pub camera: CameraMount,
    /// Tilt from the vertical the frames are taken at, radians (pi/2 is level).
    pub tilt_from_vertical_rad: f64,
    /// Radius of the beacon ball, metres.
    pub ball_radius_m: f64,
    /// The colour test.
    pub detector: BeaconDetectorConfig,
    /// Hold this long before the sweep, seconds, so the rover has stopped.
    pub settle_s: f64,
    /// Widest pan either side of the heading, radians.
    pub pan_limit_rad: f64,
    /// Largest pan step between two looks of the sweep, radians (under the field
    /// of view, so neighbouring looks overlap).
    pub pan_step_rad: f64,
    /// The pan is at a sweep stop when within this of it, radians.
    pub pan_tolerance_rad: f64,
    /// Wait this long at a sweep stop before looking, seconds (the frame must be
    /// one taken after the pan stopped).
    pub pan_dwell_s: f64,
    /// A sweep stop not reached in this long fails the behaviour, seconds.
    pub pan_timeout_s: f64,
    /// Done when the ball covers this share of the image (0-1).
    pub fill_done_share: f64,
    /// Done when the ball's centre is this close to the camera, metres on the ground.
    pub stop_distance_m: f64,
    /// Speed toward the ball, m/s.
    pub approach_speed_mps: f64,
    /// How far ahead along the line to the ball each goal is, metres.
    pub lookahead_m: f64,
    /// Failed when the ball stays unseen this long during the approach, or no frame
    /// comes this long during the sweep, seconds.
    pub lost_timeout_s: f64,
}

impl Default for BeaconConfig {
    /// The default rig's left camera tilted 27 degrees down (the ball's centre is in
    /// the image from about 8 m out to 0.4 m), hal-sim's 10 cm ball, an 80 degree pan either
    /// side in 20 degree steps, and the thesis's crawl of 0.08 m/s.
    fn default() -> Self {
        Self {
            camera: StereoRig::default().left,
            tilt_from_vertical_rad: 63f64.to_radians(),
            ball_radius_m: 0.10,
            detector: BeaconDetectorConfig::default(),
            settle_s: 1.0,
            pan_limit_rad: 80f64.to_radians(),
            pan_step_rad: 20f64.to_radians(),
            pan_tolerance_rad: 2f64.to_radians(),
            pan_dwell_s: 0.3,
            pan_timeout_s: 5.0,
            fill_done_share: 0.2,
            stop_distance_m: 0.5,
            approach_speed_mps: 0.08,
            lookahead_m: 0.5,
            lost_timeout_s: 3.0,
        }
    }
}

/// Why beacon settings were refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum BeaconConfigError {
    /// A value is not finite or outside its range.
    Invalid {
        /// The setting.
        key: &'static str,
        /// Its range.
        range: &'static str,
    },
    /// The camera mount is refused.
    Camera(CameraError),
    /// The colour test is refused.
    Detector(BeaconDetectorError),
}

impl fmt::Display for BeaconConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Invalid { key, range } => write!(f, "beacon {key} must be {range}"),
            Self::Camera(e) => write!(f, "beacon {e}"),
            Self::Detector(e) => e.fmt(f),
        }
    }
}

impl core::error::Error for BeaconConfigError {}

impl BeaconConfig {
    /// Checks every value (one row per setting), the camera and the colour test.
    pub fn validate(&self) -> Result<(), BeaconConfigError> {
        self.camera.validate().map_err(BeaconConfigError::Camera)?;
        self.detector
            .validate()
            .map_err(BeaconConfigError::Detector)?;
        let within = |v: f64, lo: f64, hi: f64| v.is_finite() && v >= lo && v <= hi;
        let field_of_view =
            2.0 * (self.camera.image_width_px as f64 / (2.0 * self.camera.focal_px)).atan();
        let rows: [(&'static str, bool, &'static str); 15] = [
            (
                "tilt_from_vertical_rad",
                within(self.tilt_from_vertical_rad, 0.0, PI),
                "in 0..=pi",
            ),
            (
                "ball_radius_m",
                within(self.ball_radius_m, 0.01, 1.0),
                "in 0.01..=1 m",
            ),
            ("settle_s", within(self.settle_s, 0.0, 60.0), "in 0..=60 s"),
            (
                "pan_limit_rad",
                within(self.pan_limit_rad, 0.0, PI),
                "in 0..=pi",
            ),
            (
                "pan_step_rad",
                within(self.pan_step_rad, 0.01, PI),
                "in 0.01..=pi",
            ),
            (
                "pan_step_rad",
                self.pan_step_rad <= 0.9 * field_of_view,
                "under the camera's field of view, so neighbouring looks overlap",
            ),
            (
                "pan_tolerance_rad",
                within(self.pan_tolerance_rad, 1e-4, 0.5),
                "in 0.0001..=0.5",
            ),
            (
                "pan_dwell_s",
                within(self.pan_dwell_s, 0.0, 10.0),
                "in 0..=10 s",
            ),
            (
                "pan_timeout_s",
                within(self.pan_timeout_s, 0.1, 60.0),
                "in 0.1..=60 s",
            ),
            (
                "fill_done_share",
                within(self.fill_done_share, 0.001, 1.0),
                "in 0.001..=1",
            ),
            (
                "stop_distance_m",
                within(self.stop_distance_m, 0.0, 20.0),
                "in 0..=20 m",
            ),
            (
                "approach_speed_mps",
                within(self.approach_speed_mps, 0.001, 2.0),
                "in 0.001..=2 m/s",
            ),
            (
                "lookahead_m",
                within(self.lookahead_m, 0.05, 10.0),
                "in 0.05..=10 m",
            ),
            (
                "lost_timeout_s",
                within(self.lost_timeout_s, 0.1, 600.0),
                "in 0.1..=600 s",
            ),
            (
                "stop_distance_m",
                self.stop_distance_m < 0.9 * self.max_visible_range_m(),
                "well inside the range the ball can be seen at",
            ),
        ];
        match rows.into_iter().find(|(_, ok, _)| !ok) {
            Some((key, _, range)) => Err(BeaconConfigError::Invalid { key, range }),
            None => Ok(()),
        }
    }

    /// Range at which the ball is as wide as the smallest blob: further away it
    /// cannot be told from a speck.
    fn max_visible_range_m(&self) -> f64 {
        let diameter_px = 2.0 * (self.detector.min_area_px as f64 / PI).sqrt();
        self.ball_radius_m / (diameter_px / (2.0 * self.camera.focal_px)).atan().sin()
    }
}

/// What the seeker wants done this step.
#[derive(Debug, Clone, PartialEq)]
pub enum BeaconCommand {
    /// Stand still and turn the pan-tilt unit to `pan_rad` (relative to the
    /// heading, CCW positive; tilt unchanged).
    Pan {
        /// The pan, radians.
        pan_rad: f64,
    },
    /// Drive toward `goal` (start frame) at `speed_mps`, with the pan at `pan_rad`.
    DriveTo {
        /// Where to, in the start frame.
        goal: Point,
        /// How fast, m/s.
        speed_mps: f64,
        /// The pan to hold while driving (it follows the ball), radians.
        pan_rad: f64,
    },
    /// Stand still.
    Hold,
    /// The rover is at the beacon: stop.
    Done,
    /// The beacon was not found or was lost: stop, and say why.
    Failed {
        /// What went wrong, for the operator.
        reason: String,
    },
}

/// Where the seeker is.
#[derive(Debug, Clone, PartialEq)]
enum Phase {
    /// Holding since the first step.
    Settling,
    /// At sweep stop `stop`, heading there since `since`; at it since `reached`.
    Sweeping {
        stop: usize,
        since: Duration,
        reached: Option<Duration>,
    },
    /// Driving to the ball estimated at `ball`, last seen at `last_seen`.
    Approaching {
        ball: Point,
        last_seen: Duration,
    },
    Done,
    Failed(String),
}

/// The beacon behaviour (thesis 7.3) as a state machine; see the module docs.
#[derive(Debug, Clone)]
pub struct BeaconSeeker {
    config: BeaconConfig,
    detector: BeaconDetector,
    phase: Phase,
    started: Option<Duration>,
    /// The sweep's stops, `+pan_limit` first.
    stops: usize,
    last_frame: Option<Duration>,
    last_sighting: Option<BeaconSighting>,
}

impl BeaconSeeker {
    /// A seeker that has not started: its first step starts the hold.
    pub fn new(config: BeaconConfig) -> Result<Self, BeaconConfigError> {
        config.validate()?;
        let detector = BeaconDetector::new(config.detector, config.camera.focal_px)
            .map_err(BeaconConfigError::Detector)?;
        let span = 2.0 * config.pan_limit_rad;
        // Validation bounds span / step to 2 pi / 0.01: a few hundred stops at most.
        let stops = (span / config.pan_step_rad).ceil() as usize + 1;
        Ok(Self {
            config,
            detector,
            phase: Phase::Settling,
            started: None,
            stops,
            last_frame: None,
            last_sighting: None,
        })
    }

    /// The settings in use.
    pub fn config(&self) -> &BeaconConfig {
        &self.config
    }

    /// The ball in the last frame looked at, if it was seen there.
    pub fn last_sighting(&self) -> Option<&BeaconSighting> {
        self.last_sighting.as_ref()
    }

    /// The ball's estimated position (start frame) once it has been seen.
    pub fn ball_estimate(&self) -> Option<Point> {
        match self.phase {
            Phase::Approaching { ball, .. } => Some(ball),
            _ => None,
        }
    }

    /// The pan of sweep stop `stop`: `+pan_limit` to `-pan_limit` in equal steps.
    fn sweep_pan(&self, stop: usize) -> f64 {
        let limit = self.config.pan_limit_rad;
        if self.stops < 2 {
            return 0.0;
        }
        let pan = limit - 2.0 * limit * stop as f64 / (self.stops - 1) as f64;
        pan.clamp(-limit, limit)
    }

    /// One step at time `now` (any monotonic clock), with the rover at `pose`
    /// (start frame), the pan-tilt unit at `pan_rad`, and the left camera's frame
    /// taken there if a new one came (`None` otherwise).
    pub fn step(
        &mut self,
        now: Duration,
        pose: Pose,
        pan_rad: f64,
        left: Option<&RgbImage<'_>>,
    ) -> BeaconCommand {
        let finished = matches!(self.phase, Phase::Done | Phase::Failed(_));
        let numbers = [pose.x, pose.y, pose.heading, pan_rad];
        if !finished && numbers.iter().any(|v| !v.is_finite()) {
            self.phase = Phase::Failed(format!(
                "beacon search given a pose or pan that is not a number: {pose:?}, pan {pan_rad}"
            ));
        }
        if let Some(image) = left.filter(|_| !finished) {
            let (w, h) = (
                self.config.camera.image_width_px,
                self.config.camera.image_height_px,
            );
            if (image.width(), image.height()) != (w, h) {
                self.phase = Phase::Failed(format!(
                    "beacon camera frame is {}x{}, the camera is set to {w}x{h}",
                    image.width(),
                    image.height()
                ));
            } else {
                self.last_frame = Some(now);
            }
        }
        let started = *self.started.get_or_insert(now);
        let command = match self.phase.clone() {
            Phase::Settling => self.settle(now, started, pose, pan_rad, left),
            Phase::Sweeping {
                stop,
                since,
                reached,
            } => self.sweep(now, pose, pan_rad, left, stop, since, reached),
            Phase::Approaching { ball, last_seen } => {
                self.approach(now, pose, pan_rad, left, ball, last_seen)
            }
            Phase::Done => BeaconCommand::Done,
            Phase::Failed(reason) => BeaconCommand::Failed { reason },
        };
        if let BeaconCommand::Failed { reason } = &command {
            self.phase = Phase::Failed(reason.clone());
        }
        command
    }

    /// Holds until `settle_s` has passed, then starts the sweep with this step.
    fn settle(
        &mut self,
        now: Duration,
        started: Duration,
        pose: Pose,
        pan_rad: f64,
        left: Option<&RgbImage<'_>>,
    ) -> BeaconCommand {
        if seconds(now.saturating_sub(started)) < self.config.settle_s {
            return BeaconCommand::Hold;
        }
        self.sweep(now, pose, pan_rad, left, 0, now, None)
    }

    #[allow(clippy::too_many_arguments)]
    fn sweep(
        &mut self,
        now: Duration,
        pose: Pose,
        pan_rad: f64,
        left: Option<&RgbImage<'_>>,
        stop: usize,
        since: Duration,
        reached: Option<Duration>,
    ) -> BeaconCommand {
        let c = self.config;
        let target = self.sweep_pan(stop);
        let hold_here = BeaconCommand::Pan { pan_rad: target };
        if (pan_rad - target).abs() > c.pan_tolerance_rad {
            if seconds(now.saturating_sub(since)) > c.pan_timeout_s {
                return failed(format!(
                    "pan unit did not reach {:.0} degrees in {:.1} s (it is at {:.0})",
                    target.to_degrees(),
                    c.pan_timeout_s,
                    pan_rad.to_degrees()
                ));
            }
            self.phase = Phase::Sweeping {
                stop,
                since,
                reached: None,
            };
            return hold_here;
        }
        let reached = reached.unwrap_or(now);
        self.phase = Phase::Sweeping {
            stop,
            since,
            reached: Some(reached),
        };
        if seconds(now.saturating_sub(reached)) < c.pan_dwell_s {
            return hold_here;
        }
        let Some(image) = left else {
            let quiet = self.last_frame.map_or(since, |t| t.max(since));
            if seconds(now.saturating_sub(quiet)) > c.lost_timeout_s {
                return failed(format!(
                    "no camera frame for {:.1} s while sweeping for the beacon",
                    c.lost_timeout_s
                ));
            }
            return hold_here;
        };
        self.last_sighting = self.detector.find(image);
        if let Some(sighting) = self.last_sighting
            && let Some(ball) = self.locate(&sighting, pose, pan_rad)
        {
            return self.follow(now, pose, pan_rad, &sighting, ball);
        }
        if stop + 1 >= self.stops {
            return failed(format!(
                "no orange beacon in a full sweep of the cameras from {:.0} to {:.0} degrees ({} looks)",
                c.pan_limit_rad.to_degrees(),
                -c.pan_limit_rad.to_degrees(),
                self.stops
            ));
        }
        self.phase = Phase::Sweeping {
            stop: stop + 1,
            since: now,
            reached: None,
        };
        BeaconCommand::Pan {
            pan_rad: self.sweep_pan(stop + 1),
        }
    }

    fn approach(
        &mut self,
        now: Duration,
        pose: Pose,
        pan_rad: f64,
        left: Option<&RgbImage<'_>>,
        ball: Point,
        last_seen: Duration,
    ) -> BeaconCommand {
        let c = self.config;
        let mut seen = None;
        if let Some(image) = left {
            self.last_sighting = self.detector.find(image);
            seen = self
                .last_sighting
                .and_then(|s| Some((s, self.locate(&s, pose, pan_rad)?)));
        }
        if let Some((sighting, at)) = seen {
            return self.follow(now, pose, pan_rad, &sighting, at);
        }
        if seconds(now.saturating_sub(last_seen)) > c.lost_timeout_s {
            return failed(format!(
                "lost sight of the beacon for {:.1} s during the approach, {:.2} m from where it was last seen",
                c.lost_timeout_s,
                pose.position().distance_to(ball)
            ));
        }
        self.phase = Phase::Approaching { ball, last_seen };
        self.drive_toward(pose, ball, None)
    }

    /// The ball seen at `ball`: done if it is close enough, else on toward it.
    fn follow(
        &mut self,
        now: Duration,
        pose: Pose,
        pan_rad: f64,
        sighting: &BeaconSighting,
        ball: Point,
    ) -> BeaconCommand {
        let c = &self.config;
        if sighting.fill_share >= c.fill_done_share
            || self.camera_range_m(pose, pan_rad, ball) <= c.stop_distance_m
        {
            self.phase = Phase::Done;
            return BeaconCommand::Done;
        }
        self.phase = Phase::Approaching {
            ball,
            last_seen: now,
        };
        self.drive_toward(pose, ball, Some(sighting))
    }

    /// The goal `lookahead_m` along the line to the ball, short of the stop point,
    /// with the pan turned at the ball. Unseen and already at the stop point: hold.
    fn drive_toward(
        &self,
        pose: Pose,
        ball: Point,
        sighting: Option<&BeaconSighting>,
    ) -> BeaconCommand {
        let c = self.config;
        let axis = self.pan_axis(pose);
        let (ahead, left) = pose.to_local(ball);
        let azimuth = (ball.y - axis.y).atan2(ball.x - axis.x);
        let pan_rad = wrap_angle(azimuth - pose.heading).clamp(-c.pan_limit_rad, c.pan_limit_rad);
        // Facing the ball, the camera is about pan_axis_forward_m nearer it than the
        // reference point is.
        let to_ball = ahead.hypot(left);
        let remaining = to_ball - c.camera.pan_axis_forward_m - c.stop_distance_m;
        if sighting.is_none() && remaining <= 0.0 {
            return BeaconCommand::Hold;
        }
        let step = c.lookahead_m.min(remaining.max(0.05));
        let (dx, dy) = (ball.x - pose.x, ball.y - pose.y);
        let scale = if to_ball > 1e-9 { step / to_ball } else { 0.0 };
        BeaconCommand::DriveTo {
            goal: Point::new(pose.x + dx * scale, pose.y + dy * scale),
            speed_mps: c.approach_speed_mps,
            pan_rad,
        }
    }

    /// The pan-tilt axis on the ground (start frame).
    fn pan_axis(&self, pose: Pose) -> Point {
        let m = &self.config.camera;
        let (sin, cos) = pose.heading.sin_cos();
        Point::new(
            pose.x + cos * m.pan_axis_forward_m - sin * m.pan_axis_left_m,
            pose.y + sin * m.pan_axis_forward_m + cos * m.pan_axis_left_m,
        )
    }

    /// Ground distance from the camera's focal point to the ball's centre.
    fn camera_range_m(&self, pose: Pose, pan_rad: f64, ball: Point) -> f64 {
        self.view(pose, pan_rad).ground_origin().distance_to(ball)
    }

    fn view(&self, pose: Pose, pan_rad: f64) -> CameraView {
        let pan_tilt = PanTilt {
            pan_rad,
            tilt_from_vertical_rad: self.config.tilt_from_vertical_rad,
        };
        CameraView::new(&self.config.camera, pan_tilt, pose)
    }

    /// The ball's centre on the ground (start frame) from one sighting: azimuth of
    /// the centroid's ray, range from the ball's angular size.
    fn locate(&self, s: &BeaconSighting, pose: Pose, pan_rad: f64) -> Option<Point> {
        let c = &self.config;
        let view = self.view(pose, pan_rad);
        let (w, h) = view.image_size();
        let ray = view.ray(s.centre_px.0 - w / 2.0, h / 2.0 - s.centre_px.1);
        let half_angle = angular_diameter(&view, &s.bounds_px, &c.camera) / 2.0;
        let slant = c.ball_radius_m / half_angle.sin();
        let drop = c.camera.height_m - c.ball_radius_m;
        let ground = (slant * slant - drop * drop).max(0.0).sqrt();
        let horizontal = ray.x.hypot(ray.y);
        if !(ground.is_finite() && horizontal > 1e-9) {
            return None;
        }
        let origin = view.ground_origin();
        Some(Point::new(
            origin.x + ground * ray.x / horizontal,
            origin.y + ground * ray.y / horizontal,
        ))
    }
}

/// The angle the ball spans, radians, between the rays through opposite edges of
/// its box. Angles, not pixels: off the optical axis a sphere's image is an ellipse
/// stretched toward the image edge (counting pixels put the rover 6 cm short of the
/// stop distance), while the cone of rays touching the ball is round. An extent cut
/// by the image edge falls short, so an uncut one is used when there is one.
fn angular_diameter(view: &CameraView, b: &PixelBounds, mount: &CameraMount) -> f64 {
    let (w, h) = view.image_size();
    let (mid_col, mid_row) = (
        (b.left + b.right) as f64 / 2.0,
        (b.top + b.bottom) as f64 / 2.0,
    );
    let angle = |(c0, r0): (f64, f64), (c1, r1): (f64, f64)| {
        let u = view.ray(c0 - w / 2.0, h / 2.0 - r0);
        let v = view.ray(c1 - w / 2.0, h / 2.0 - r1);
        u.angle(&v)
    };
    let across = angle((b.left as f64, mid_row), (b.right as f64, mid_row));
    let down = angle((mid_col, b.top as f64), (mid_col, b.bottom as f64));
    match (
        b.cut_left_or_right(mount.image_width_px),
        b.cut_top_or_bottom(mount.image_height_px),
    ) {
        (false, false) => across.min(down),
        (false, true) => across,
        (true, false) => down,
        (true, true) => across.max(down),
    }
}

/// An angle wrapped to (-pi, pi].
fn wrap_angle(a: f64) -> f64 {
    let d = a.rem_euclid(2.0 * PI);
    if d > PI { d - 2.0 * PI } else { d }
}

fn seconds(d: Duration) -> f64 {
    d.as_secs_f64()
}

fn failed(reason: String) -> BeaconCommand {
    BeaconCommand::Failed { reason }
}

#[cfg(test)]
mod tests;
