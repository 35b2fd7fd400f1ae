//! Tests of the beacon seeker: a sphere ray-cast through the camera model and a
//! car-like rover close the loop on simulated time.

use super::*;
use nalgebra::Vector3;

const DT: Duration = Duration::from_millis(100);
const BALL_ORANGE: [f64; 3] = [250.0, 120.0, 10.0];

/// A ball on flat sand, drawn through the rover's camera model.
struct Scene {
    /// Ball centre on the ground (start frame); `None` once it is taken away.
    ball: Option<Point>,
    radius_m: f64,
    /// Light level, 1 = full.
    brightness: f64,
}

impl Scene {
    /// Renders the frame `view` sees into `buf` (RGB8, row-major). The sand is a
    /// noisy pattern; only the ball's bounding box is ray-cast.
    fn render(&self, view: &CameraView, mount: &CameraMount, frame: u64, buf: &mut Vec<u8>) {
        let (w, h) = (mount.image_width_px, mount.image_height_px);
        buf.clear();
        for i in 0..w * h {
            let n = noise(frame, i as u64);
            let k = self.brightness * (0.9 + 0.2 * noise(7, (i / 37) as u64));
            buf.extend(
                [150.0, 135.0, 110.0].map(|c: f64| (c * k + 8.0 * n).clamp(0.0, 255.0) as u8),
            );
        }
        let Some(ball) = self.ball else { return };
        let f = mount.focal_px;
        let forward = view.ray(0.0, 0.0) / f;
        let right = view.ray(1.0, 0.0) - view.ray(0.0, 0.0);
        let up = view.ray(0.0, 1.0) - view.ray(0.0, 0.0);
        let centre = Vector3::new(ball.x, ball.y, self.radius_m);
        let v = centre - view.focal_point();
        let z = v.dot(&forward);
        if z <= self.radius_m {
            return;
        }
        let col = w as f64 / 2.0 + f * v.dot(&right) / z;
        let row = h as f64 / 2.0 - f * v.dot(&up) / z;
        let reach = 1.5 * f * self.radius_m / (z * z - self.radius_m * self.radius_m).sqrt() + 2.0;
        let cols = span(col - reach, col + reach, w);
        let rows = span(row - reach, row + reach, h);
        let sun = Vector3::new(0.5, 0.3, 0.8).normalize();
        for j in rows {
            for i in cols.clone() {
                let (x, y) = (
                    i as f64 + 0.5 - w as f64 / 2.0,
                    h as f64 / 2.0 - j as f64 - 0.5,
                );
                let d = (forward * f + right * x + up * y).normalize();
                // Ray-sphere: |o + t d - c|^2 = r^2 with o - c = -v.
                let b = d.dot(&v);
                let disc = b * b - (v.dot(&v) - self.radius_m * self.radius_m);
                if disc < 0.0 {
                    continue;
                }
                let t = b - disc.sqrt();
                let normal = (d * t - v) / self.radius_m;
                let light = self.brightness * (0.5 + 0.5 * normal.dot(&sun).max(0.0));
                let n = 8.0 * noise(frame, (j * w + i) as u64);
                let at = 3 * (j * w + i);
                for (c, level) in BALL_ORANGE.iter().enumerate() {
                    buf[at + c] = (level * light + n).clamp(0.0, 255.0) as u8;
                }
            }
        }
    }
}

fn span(lo: f64, hi: f64, len: usize) -> std::ops::Range<usize> {
    let lo = lo.floor().clamp(0.0, len as f64) as usize;
    let hi = hi.ceil().clamp(0.0, len as f64) as usize;
    lo..hi
}

/// Deterministic noise in -0.5..0.5.
fn noise(a: u64, b: u64) -> f64 {
    let mut h = a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    h ^= h >> 31;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 29;
    (h >> 11) as f64 / (1u64 << 53) as f64 - 0.5
}

/// A car-like rover (turns no tighter than 0.5 m) that steers to the goal by
/// pure pursuit, and a pan unit that turns at 1 rad/s.
struct Rover {
    pose: Pose,
    pan_rad: f64,
    target_pan: f64,
}

impl Rover {
    fn apply(&mut self, command: &BeaconCommand) {
        let mut speed = 0.0;
        let mut curvature = 0.0;
        match *command {
            BeaconCommand::Pan { pan_rad } => self.target_pan = pan_rad,
            BeaconCommand::DriveTo {
                goal,
                speed_mps,
                pan_rad,
            } => {
                self.target_pan = pan_rad;
                let (ahead, left) = self.pose.to_local(goal);
                let d2 = ahead * ahead + left * left;
                if d2 > 1e-6 {
                    speed = speed_mps;
                    curvature = if ahead > 0.0 {
                        2.0 * left / d2
                    } else {
                        2.0 * left.signum()
                    };
                }
            }
            BeaconCommand::Hold | BeaconCommand::Done | BeaconCommand::Failed { .. } => {}
        }
        let dt = DT.as_secs_f64();
        let curvature = curvature.clamp(-2.0, 2.0);
        self.pose.heading += speed * curvature * dt;
        self.pose.x += speed * self.pose.heading.cos() * dt;
        self.pose.y += speed * self.pose.heading.sin() * dt;
        let turn = (self.target_pan - self.pan_rad).clamp(-0.1, 0.1);
        self.pan_rad += turn;
    }
}

/// What a closed-loop run did.
struct Run {
    last: BeaconCommand,
    at: Duration,
    rover: Rover,
    /// Every pan commanded, in order.
    pans: Vec<f64>,
    /// Sweep targets, in order, without repeats.
    sweep: Vec<f64>,
}

/// Runs the seeker against `scene` from the start pose until it is done or
/// failed (or `limit` passes); `change` may alter the scene at each tick.
fn run(
    config: BeaconConfig,
    mut scene: Scene,
    limit: Duration,
    change: impl Fn(Duration, &mut Scene),
) -> Run {
    let mut seeker = BeaconSeeker::new(config).unwrap();
    let mut rover = Rover {
        pose: Pose::default(),
        pan_rad: 0.0,
        target_pan: 0.0,
    };
    let (mut pans, mut sweep) = (Vec::new(), Vec::new());
    let mut buf = Vec::new();
    let mut now = Duration::ZERO;
    loop {
        change(now, &mut scene);
        let pan_tilt = PanTilt {
            pan_rad: rover.pan_rad,
            tilt_from_vertical_rad: config.tilt_from_vertical_rad,
        };
        let view = CameraView::new(&config.camera, pan_tilt, rover.pose);
        let tick = now.as_millis() as u64;
        scene.render(&view, &config.camera, tick, &mut buf);
        let image = RgbImage::new(
            config.camera.image_width_px,
            config.camera.image_height_px,
            &buf,
        )
        .unwrap();
        let command = seeker.step(now, rover.pose, rover.pan_rad, Some(&image));
        match command {
            BeaconCommand::Pan { pan_rad } => {
                pans.push(pan_rad);
                if sweep.last() != Some(&pan_rad) {
                    sweep.push(pan_rad);
                }
            }
            BeaconCommand::DriveTo { pan_rad, .. } => pans.push(pan_rad),
            BeaconCommand::Done | BeaconCommand::Failed { .. } => {
                return Run {
                    last: command,
                    at: now,
                    rover,
                    pans,
                    sweep,
                };
            }
            BeaconCommand::Hold => {}
        }
        assert!(now < limit, "still {command:?} after {limit:?}");
        rover.apply(&command);
        now += DT;
    }
}

/// The ball `range_m` from the start at `bearing_deg` off the heading.
fn ball_at(range_m: f64, bearing_deg: f64) -> Point {
    let b = bearing_deg.to_radians();
    Point::new(range_m * b.cos(), range_m * b.sin())
}

#[test]
fn finds_a_ball_40_degrees_off_by_panning_and_stops_at_the_stop_distance() {
    let config = BeaconConfig::default();
    for (bearing_deg, brightness) in [(40.0, 1.0), (-40.0, 0.6)] {
        let ball = ball_at(3.0, bearing_deg);
        let scene = Scene {
            ball: Some(ball),
            radius_m: 0.1,
            brightness,
        };
        let r = run(config, scene, Duration::from_secs(120), |_, _| {});
        assert_eq!(r.last, BeaconCommand::Done, "ball at {bearing_deg} degrees");
        // The true ground distance from the camera to the ball's centre.
        let pan_tilt = PanTilt {
            pan_rad: r.rover.pan_rad,
            tilt_from_vertical_rad: config.tilt_from_vertical_rad,
        };
        let camera = CameraView::new(&config.camera, pan_tilt, r.rover.pose).ground_origin();
        let range = camera.distance_to(ball);
        assert!(
            (range - config.stop_distance_m).abs() < 0.03,
            "ball at {bearing_deg} degrees: stopped {range:.3} m from it after {:?}",
            r.at
        );
        // Facing it, and never past the pan limit.
        let (ahead, left) = r.rover.pose.to_local(ball);
        assert!(
            left.atan2(ahead).abs() < 10f64.to_radians(),
            "{ahead}, {left}"
        );
        assert!(
            r.pans
                .iter()
                .all(|p| p.abs() <= config.pan_limit_rad + 1e-12)
        );
        // It had to pan: the ball is outside the view at pan 0.
        assert!(
            r.sweep.len() >= 2 && r.sweep[0] == config.pan_limit_rad,
            "{:?}",
            r.sweep
        );
    }
}

#[test]
fn no_ball_fails_after_one_sweep_from_left_to_right() {
    let config = BeaconConfig::default();
    let scene = Scene {
        ball: None,
        radius_m: 0.1,
        brightness: 1.0,
    };
    let r = run(config, scene, Duration::from_secs(60), |_, _| {});
    let BeaconCommand::Failed { reason } = &r.last else {
        panic!("{:?}", r.last)
    };
    assert!(reason.contains("full sweep"), "{reason}");
    // 80 to -80 in steps of at most 20 degrees: 9 looks, left first, each once.
    assert_eq!(r.sweep.len(), 9, "{:?}", r.sweep);
    assert_eq!(r.sweep.first(), Some(&config.pan_limit_rad));
    assert_eq!(r.sweep.last(), Some(&-config.pan_limit_rad));
    assert!(
        r.sweep
            .windows(2)
            .all(|w| w[1] < w[0] && w[0] - w[1] <= config.pan_step_rad + 1e-12)
    );
    assert!(
        r.pans
            .iter()
            .all(|p| p.abs() <= config.pan_limit_rad + 1e-12)
    );
    assert_eq!(
        r.rover.pose,
        Pose::default(),
        "the rover must not move while sweeping"
    );
}

#[test]
fn a_ball_that_vanishes_mid_approach_fails_after_the_lost_timeout() {
    let config = BeaconConfig::default();
    let scene = Scene {
        ball: Some(ball_at(3.0, 40.0)),
        radius_m: 0.1,
        brightness: 1.0,
    };
    let gone_at = Duration::from_secs(20);
    let r = run(config, scene, Duration::from_secs(60), |now, s| {
        if now >= gone_at {
            s.ball = None;
        }
    });
    let BeaconCommand::Failed { reason } = &r.last else {
        panic!("{:?}", r.last)
    };
    assert!(reason.contains("lost sight of the beacon"), "{reason}");
    // Last seen in the frame before it went; failed on the first step past 3 s.
    let last_seen = gone_at - DT;
    let waited = (r.at - last_seen).as_secs_f64();
    assert!(
        waited > config.lost_timeout_s && waited <= config.lost_timeout_s + DT.as_secs_f64() + 1e-9,
        "{waited}"
    );
}

/// A seeker with no hold and no dwell, for stepping by hand.
fn quick() -> BeaconConfig {
    BeaconConfig {
        settle_s: 0.0,
        pan_dwell_s: 0.0,
        ..BeaconConfig::default()
    }
}

fn frame_of(config: &BeaconConfig, scene: &Scene, pose: Pose, pan_rad: f64) -> Vec<u8> {
    let pan_tilt = PanTilt {
        pan_rad,
        tilt_from_vertical_rad: config.tilt_from_vertical_rad,
    };
    let view = CameraView::new(&config.camera, pan_tilt, pose);
    let mut buf = Vec::new();
    scene.render(&view, &config.camera, 1, &mut buf);
    buf
}

#[test]
fn one_sighting_places_the_ball_within_a_few_per_cent_of_its_range() {
    let config = BeaconConfig::default();
    let seeker = BeaconSeeker::new(config).unwrap();
    let mut detector = BeaconDetector::new(config.detector, config.camera.focal_px).unwrap();
    let pose = Pose {
        x: 1.0,
        y: -0.5,
        heading: 0.3,
    };
    for (range_m, off_deg, pan_deg) in [
        (0.8, 0.0, 0.0),
        (1.5, 30.0, 20.0),
        (3.0, -50.0, -40.0),
        (5.0, 10.0, 0.0),
    ] {
        let bearing = pose.heading + f64::to_radians(off_deg);
        let ball = Point::new(
            pose.x + range_m * bearing.cos(),
            pose.y + range_m * bearing.sin(),
        );
        let scene = Scene {
            ball: Some(ball),
            radius_m: 0.1,
            brightness: 0.9,
        };
        let pan = f64::to_radians(pan_deg);
        let data = frame_of(&config, &scene, pose, pan);
        let image = RgbImage::new(640, 480, &data).unwrap();
        let sighting = detector.find(&image).expect("the ball is in view");
        let at = seeker.locate(&sighting, pose, pan).unwrap();
        let error = at.distance_to(ball);
        assert!(
            error < 0.04 * range_m,
            "ball {range_m} m at {off_deg} degrees: placed {error:.3} m off"
        );
    }
}

#[test]
fn the_first_step_holds_and_the_sweep_starts_at_the_left_limit() {
    let config = BeaconConfig::default();
    let mut seeker = BeaconSeeker::new(config).unwrap();
    let t0 = Duration::from_secs(100);
    assert_eq!(
        seeker.step(t0, Pose::default(), 0.0, None),
        BeaconCommand::Hold
    );
    assert_eq!(
        seeker.step(t0 + Duration::from_millis(900), Pose::default(), 0.0, None),
        BeaconCommand::Hold
    );
    assert_eq!(
        seeker.step(t0 + Duration::from_secs(1), Pose::default(), 0.0, None),
        BeaconCommand::Pan {
            pan_rad: config.pan_limit_rad
        }
    );
}

#[test]
fn a_pan_unit_that_never_moves_fails_the_search_by_name() {
    let mut seeker = BeaconSeeker::new(quick()).unwrap();
    let mut now = Duration::ZERO;
    let last = loop {
        let command = seeker.step(now, Pose::default(), 0.0, None);
        if !matches!(command, BeaconCommand::Pan { .. }) {
            break command;
        }
        now += DT;
        assert!(now < Duration::from_secs(30));
    };
    let BeaconCommand::Failed { reason } = last else {
        panic!("{last:?}")
    };
    assert_eq!(
        reason,
        "pan unit did not reach 80 degrees in 5.0 s (it is at 0)"
    );
    assert!(
        now > Duration::from_secs(5) && now <= Duration::from_millis(5100),
        "{now:?}"
    );
    // Failed is final.
    let again = seeker.step(now + DT, Pose::default(), 0.0, None);
    assert!(matches!(again, BeaconCommand::Failed { .. }));
}

#[test]
fn no_frames_while_sweeping_fail_after_the_lost_timeout() {
    let config = quick();
    let mut seeker = BeaconSeeker::new(config).unwrap();
    let mut now = Duration::ZERO;
    let at_limit = config.pan_limit_rad;
    let last = loop {
        let command = seeker.step(now, Pose::default(), at_limit, None);
        if command != (BeaconCommand::Pan { pan_rad: at_limit }) {
            break command;
        }
        now += DT;
        assert!(now < Duration::from_secs(30));
    };
    assert_eq!(
        last,
        BeaconCommand::Failed {
            reason: "no camera frame for 3.0 s while sweeping for the beacon".into()
        }
    );
    assert_eq!(now, Duration::from_millis(3100));
}

#[test]
fn a_frame_of_the_wrong_size_or_a_pose_that_is_not_a_number_fails() {
    let mut seeker = BeaconSeeker::new(quick()).unwrap();
    let data = vec![0u8; 320 * 240 * 3];
    let small = RgbImage::new(320, 240, &data).unwrap();
    let BeaconCommand::Failed { reason } =
        seeker.step(Duration::ZERO, Pose::default(), 0.0, Some(&small))
    else {
        panic!("a 320x240 frame for a 640x480 camera")
    };
    assert_eq!(
        reason,
        "beacon camera frame is 320x240, the camera is set to 640x480"
    );

    let mut seeker = BeaconSeeker::new(quick()).unwrap();
    let pose = Pose {
        heading: f64::NAN,
        ..Pose::default()
    };
    let command = seeker.step(Duration::ZERO, pose, 0.0, None);
    assert!(
        matches!(&command, BeaconCommand::Failed { reason } if reason.contains("not a number")),
        "{command:?}"
    );
}

#[test]
fn a_ball_already_at_the_stop_distance_is_done_at_the_first_look() {
    let config = BeaconConfig {
        pan_limit_rad: 0.0,
        ..quick()
    };
    let mut seeker = BeaconSeeker::new(config).unwrap();
    // The camera's ground point is 0.15 m ahead and 0.06 m left of the origin.
    let scene = Scene {
        ball: Some(Point::new(0.15 + 0.45, 0.06)),
        radius_m: 0.1,
        brightness: 1.0,
    };
    let data = frame_of(&config, &scene, Pose::default(), 0.0);
    let image = RgbImage::new(640, 480, &data).unwrap();
    assert_eq!(
        seeker.step(Duration::ZERO, Pose::default(), 0.0, Some(&image)),
        BeaconCommand::Done
    );
    assert_eq!(
        seeker.step(DT, Pose::default(), 0.0, None),
        BeaconCommand::Done
    );
    assert!(seeker.last_sighting().is_some());
}

#[test]
fn settings_are_checked_by_name() {
    BeaconConfig::default().validate().unwrap();
    let wide_step = BeaconConfig {
        pan_step_rad: 1.2,
        ..BeaconConfig::default()
    };
    assert_eq!(
        BeaconSeeker::new(wide_step).unwrap_err().to_string(),
        "beacon pan_step_rad must be under the camera's field of view, so neighbouring looks overlap"
    );
    let nan = BeaconConfig {
        lost_timeout_s: f64::NAN,
        ..BeaconConfig::default()
    };
    assert_eq!(
        nan.validate().unwrap_err().to_string(),
        "beacon lost_timeout_s must be in 0.1..=600 s"
    );
    // 400 pixels make a disc 22.6 px across: the ball at 4.9 m.
    let mut beyond_sight = BeaconConfig {
        stop_distance_m: 4.5,
        ..BeaconConfig::default()
    };
    beyond_sight.detector.min_area_px = 400;
    assert_eq!(
        beyond_sight.validate().unwrap_err().to_string(),
        "beacon stop_distance_m must be well inside the range the ball can be seen at"
    );
    beyond_sight.stop_distance_m = 4.0;
    beyond_sight.validate().unwrap();
    let mut bad_detector = BeaconConfig::default();
    bad_detector.detector.min_area_px = 0;
    assert_eq!(
        bad_detector.validate().unwrap_err().to_string(),
        "beacon detector min_area_px must be 1..=100000 pixels"
    );
}

#[test]
fn a_heading_past_whole_turns_still_pans_toward_the_ball() {
    // The heading is continuous: two turns and a bit. The sweep's first look, at
    // +80 degrees, sees a ball 75 degrees to the left.
    let config = quick();
    let mut seeker = BeaconSeeker::new(config).unwrap();
    let pose = Pose {
        x: 0.5,
        y: 0.2,
        heading: 4.0 * PI + 0.2,
    };
    let bearing = pose.heading + 75f64.to_radians();
    let ball = Point::new(pose.x + 2.0 * bearing.cos(), pose.y + 2.0 * bearing.sin());
    let scene = Scene {
        ball: Some(ball),
        radius_m: 0.1,
        brightness: 1.0,
    };
    let pan = config.pan_limit_rad;
    let data = frame_of(&config, &scene, pose, pan);
    let image = RgbImage::new(640, 480, &data).unwrap();
    let command = seeker.step(Duration::ZERO, pose, pan, Some(&image));
    let BeaconCommand::DriveTo { pan_rad, goal, .. } = command else {
        panic!("{command:?}")
    };
    // The pan axis is 0.15 m ahead of the reference point: from it the ball is at
    // atan2(2 sin 75, 2 cos 75 - 0.15) = 79.2 degrees.
    let (sin, cos) = 75f64.to_radians().sin_cos();
    let from_axis = (2.0 * sin).atan2(2.0 * cos - 0.15);
    assert!(
        (pan_rad - from_axis).abs() < 1f64.to_radians(),
        "{pan_rad} vs {from_axis}"
    );
    let (ahead, left) = pose.to_local(goal);
    assert!((left.atan2(ahead) - 75f64.to_radians()).abs() < 3f64.to_radians());
}
