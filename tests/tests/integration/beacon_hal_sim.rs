//! The beacon search (thesis 7.3) on frames from hal-sim's renderer: the orange
//! ball of the built-in world found among its red cups on textured sand under
//! changing light, and the seeker closing the loop on rendered frames with a
//! kinematic rover standing in for the drive.

use std::time::Duration;

use hal_sim::{CameraSide, GroundTruth, ObjectKind, RoverWorld, World, render_camera_with_mask};
use rover_fw::nav::Pose;
use rover_fw::nav::beacon::{BeaconCommand, BeaconConfig, BeaconSeeker};
use rover_fw::perception::CameraMount;
use rover_fw::perception::beacon::{BeaconDetector, BeaconDetectorConfig};
use rover_fw::perception::features::RgbImage;

/// hal-sim's left camera as the rover's camera model describes it.
fn left_camera(world: &World) -> (CameraMount, f64) {
    let cam = &world.camera;
    let mount = CameraMount {
        pan_axis_forward_m: cam.forward_m,
        pan_axis_left_m: 0.0,
        height_m: cam.height_m,
        lateral_offset_m: cam.baseline_m / 2.0,
        focal_px: cam.focal_px,
        image_width_px: cam.width as usize,
        image_height_px: cam.height as usize,
    };
    // hal-sim's tilt is from the horizon, up positive; the model's from the vertical.
    (mount, (90.0 + cam.tilt_neutral_deg).to_radians())
}

/// The truth with the rover at `pose` and the pan at `pan_rad`, at time `t_s`.
fn placed(world: &World, pose: Pose, pan_rad: f64, t_s: f64) -> GroundTruth {
    let mut truth = RoverWorld::new(world, 1).truth();
    truth.x = pose.x;
    truth.y = pose.y;
    truth.heading = pose.heading;
    truth.t_s = t_s;
    truth.pan_position = 128.0 + pan_rad.to_degrees() * world.rover.steer_counts_per_degree;
    truth.tilt_position = 128.0;
    truth
}

#[test]
fn the_built_in_worlds_ball_is_found_and_its_red_cups_and_the_sand_are_not() {
    let world = World::default();
    let ball = world
        .objects
        .iter()
        .position(|o| o.kind == ObjectKind::Ball)
        .expect("the built-in world has the ball");
    let (mount, _) = left_camera(&world);
    let mut detector =
        BeaconDetector::new(BeaconDetectorConfig::default(), mount.focal_px).unwrap();
    // The light goes through its bright and its dark peak (60 s period, 30 % swing).
    let mut mean_level = Vec::new();
    for t_s in [0.0, 15.0, 45.0] {
        let truth = placed(&world, Pose::default(), 0.0, t_s);
        let (image, mask) = render_camera_with_mask(&world, &truth, CameraSide::Left, 3);
        mean_level
            .push(image.rgb.iter().map(|&v| f64::from(v)).sum::<f64>() / image.rgb.len() as f64);
        let (mut ball_px, mut found_on_ball, mut found_elsewhere) = (0usize, 0usize, 0usize);
        for y in 0..image.height {
            for x in 0..image.width {
                let on_ball = mask.object_at(x, y) == Some(ball);
                let orange = detector.is_beacon_colour(image.pixel(x, y));
                ball_px += usize::from(on_ball);
                found_on_ball += usize::from(on_ball && orange);
                found_elsewhere += usize::from(!on_ball && orange);
            }
        }
        assert_eq!(
            found_elsewhere, 0,
            "t = {t_s} s: cup, sand or sky pixels taken for the ball"
        );
        assert!(
            found_on_ball * 100 >= ball_px * 95,
            "t = {t_s} s: {found_on_ball} of {ball_px} ball pixels"
        );

        let frame = RgbImage::new(image.width as usize, image.height as usize, &image.rgb).unwrap();
        let s = detector.find(&frame).expect("the ball 3 m ahead");
        let (col, row) = (s.centre_px.0 as u32, s.centre_px.1 as u32);
        assert_eq!(mask.object_at(col, row), Some(ball), "t = {t_s} s: {s:?}");
        // The left camera is 6 cm left of the ball's line: it sees it a little right.
        let expected = -(0.06f64 / (3.0 - 0.10)).atan();
        assert!(
            (s.bearing_rad - expected).abs() < 0.003,
            "t = {t_s} s: {s:?}"
        );
    }
}

/// A car-like rover (turns no tighter than 0.5 m) steering to the goal by pure
/// pursuit, and a pan unit turning at 1 rad/s.
struct Rover {
    pose: Pose,
    pan_rad: f64,
    target_pan: f64,
}

impl Rover {
    fn apply(&mut self, command: &BeaconCommand, dt: f64) {
        let (mut speed, mut curvature) = (0.0, 0.0);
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
            _ => {}
        }
        self.pose.heading += speed * curvature.clamp(-2.0, 2.0) * dt;
        self.pose.x += speed * self.pose.heading.cos() * dt;
        self.pose.y += speed * self.pose.heading.sin() * dt;
        self.pan_rad += (self.target_pan - self.pan_rad).clamp(-dt, dt);
    }
}

#[test]
fn the_seeker_pans_to_hal_sims_ball_40_degrees_off_and_stops_at_the_stop_distance() {
    let mut world = World::default();
    let bearing = 40f64.to_radians();
    let (bx, by) = (3.0 * bearing.cos(), 3.0 * bearing.sin());
    for o in world
        .objects
        .iter_mut()
        .filter(|o| o.kind == ObjectKind::Ball)
    {
        (o.x, o.y) = (bx, by);
    }
    let (camera, tilt_from_vertical_rad) = left_camera(&world);
    let config = BeaconConfig {
        camera,
        tilt_from_vertical_rad,
        ..BeaconConfig::default()
    };
    let mut seeker = BeaconSeeker::new(config).unwrap();
    let mut rover = Rover {
        pose: Pose::default(),
        pan_rad: 0.0,
        target_pan: 0.0,
    };
    let dt = Duration::from_millis(200);
    let mut now = Duration::ZERO;
    let mut panned = false;
    let last = loop {
        let truth = placed(&world, rover.pose, rover.pan_rad, now.as_secs_f64());
        let (image, _) = render_camera_with_mask(&world, &truth, CameraSide::Left, 5);
        let frame = RgbImage::new(image.width as usize, image.height as usize, &image.rgb).unwrap();
        let command = seeker.step(now, rover.pose, rover.pan_rad, Some(&frame));
        match command {
            BeaconCommand::Pan { pan_rad } | BeaconCommand::DriveTo { pan_rad, .. } => {
                assert!(pan_rad.abs() <= config.pan_limit_rad + 1e-12, "{command:?}");
                panned |= pan_rad > 0.5;
            }
            BeaconCommand::Done | BeaconCommand::Failed { .. } => break command,
            BeaconCommand::Hold => {}
        }
        assert!(
            now < Duration::from_secs(90),
            "still {command:?} at {now:?}"
        );
        rover.apply(&command, dt.as_secs_f64());
        now += dt;
    };
    assert_eq!(last, BeaconCommand::Done);
    assert!(
        panned,
        "the ball is outside the view at pan 0, so the sweep must find it"
    );
    // The true ground distance from the left camera to the ball.
    let (sin_p, cos_p) = (rover.pose.heading + rover.pan_rad).sin_cos();
    let (sin_h, cos_h) = rover.pose.heading.sin_cos();
    let axis = (
        rover.pose.x + camera.pan_axis_forward_m * cos_h,
        rover.pose.y + camera.pan_axis_forward_m * sin_h,
    );
    let lens = (
        axis.0 - sin_p * camera.lateral_offset_m,
        axis.1 + cos_p * camera.lateral_offset_m,
    );
    let range = (bx - lens.0).hypot(by - lens.1);
    assert!(
        (range - config.stop_distance_m).abs() < 0.05,
        "stopped {range:.3} m from the ball after {now:?}"
    );
}
