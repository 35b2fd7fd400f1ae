//! The 3DM-GX1 driver against hal-sim's IMU on a pty.

use std::f64::consts::TAU;

use hal_sim::{StartPose, World};
use rover_fw::drivers::gx1::{Euler, GainScales, STANDARD_GRAVITY, cmd};

use super::drivers_harness::{quiet_world, start};

fn angle_error(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    d.min(TAU - d)
}

#[test]
fn the_unit_identifies_itself_and_serves_its_gain_scales_at_both_rates() {
    let rig = start("gx1-identity", quiet_world());
    let mut imu = rig.imu();
    let expected = World::default().gx1;
    assert_eq!(
        imu.firmware_version().expect("firmware at 38400").0,
        expected.firmware
    );
    assert_eq!(
        imu.serial_number().expect("serial number"),
        expected.serial_number
    );
    let gains = imu.read_gains().expect("gains at 38400");
    assert_eq!(
        gains,
        GainScales {
            gyro: 10_000,
            accel: 8_500,
            mag: 2_000
        }
    );
    let version = imu.switch_to_115200().expect("switch to 115200");
    assert_eq!(version.0, expected.firmware);
    assert_eq!(
        imu.serial_number().expect("serial number at 115200"),
        expected.serial_number
    );
}

/// Quaternion and matrix elements are int16 / 8192 (devices.md §2): each is off
/// by at most half a count, which moves a yaw derived from two of them by at
/// most this much.
const UNIT_YAW_RESOLUTION_RAD: f64 = 2.0 / 8192.0;

/// Yaw of a pure-yaw quaternion (q0 scalar first).
fn quaternion_yaw(q: &[f64; 4]) -> f64 {
    2.0 * q[3].atan2(q[0])
}

#[test]
fn imu_readings_match_the_simulated_truth_within_the_scale_resolution() {
    // Turned away from +x, so a yaw with the wrong sign or from the wrong matrix
    // element shows (at heading 0 every yaw is 0 and the identity matrix is its
    // own transpose).
    let mut world = quiet_world();
    world.start = StartPose {
        heading: 0.6,
        ..StartPose::default()
    };
    let rig = start("gx1-truth", world);
    let mut imu = rig.fast_imu();
    let truth = rig.sim.truth();
    assert!((truth.heading - 0.6).abs() < 1e-9, "{truth:?}");
    // The unit is mounted with its yaw axis reversed (devices.md §2: yaw_sign = -1).
    let unit_yaw = -truth.heading;
    let sample = imu.euler_accel_rate().expect("0x31 answers");
    let gains = imu.gains();
    let yaw_err = angle_error(sample.euler.yaw, unit_yaw);
    assert!(
        yaw_err <= Euler::resolution(),
        "yaw {} vs heading {}",
        sample.euler.yaw,
        truth.heading
    );
    assert!(sample.euler.roll.abs() <= Euler::resolution());
    assert!(
        (sample.accel_mps2[2] - STANDARD_GRAVITY).abs() <= gains.accel_resolution(),
        "{sample:?}"
    );
    for rate in sample.rate_rad_s {
        assert!(rate.abs() <= gains.rate_resolution(), "{sample:?}");
    }
    let (euler, _) = imu.euler(true).expect("0x0E answers");
    assert!(angle_error(euler.yaw, unit_yaw) <= Euler::resolution());
    let (vectors, _) = imu.vectors(true).expect("0x02 answers");
    assert!((vectors.accel_mps2[2] - STANDARD_GRAVITY).abs() <= gains.accel_resolution());
    let (q, _) = imu.quaternion(true).expect("0x05 answers");
    let norm: f64 = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    assert!((norm - 1.0).abs() < 3.0 / 8192.0, "{q:?}");
    assert!(
        angle_error(quaternion_yaw(&q), unit_yaw) <= UNIT_YAW_RESOLUTION_RAD,
        "quaternion {q:?} vs heading {}",
        truth.heading
    );
    let (m, _) = imu.orientation_matrix(true).expect("0x0B answers");
    assert!((m[2][2].abs() - 1.0).abs() < 3.0 / 8192.0, "{m:?}");
    // Body to earth, Z-Y-X: the first column is the body x axis in the earth frame.
    let matrix_yaw = m[1][0].atan2(m[0][0]);
    assert!(
        angle_error(matrix_yaw, unit_yaw) <= UNIT_YAW_RESOLUTION_RAD,
        "matrix {m:?} vs heading {}",
        truth.heading
    );
    let (celsius, _) = imu.temperature().expect("0x07 answers");
    assert!(
        (celsius - World::default().imu.temperature_c).abs() < 0.01,
        "{celsius}"
    );
    let both = imu.quaternion_vectors(true).expect("0x0C answers");
    assert!((both.vectors.accel_mps2[2] - STANDARD_GRAVITY).abs() <= gains.accel_resolution());
    assert!(
        angle_error(quaternion_yaw(&both.quaternion), unit_yaw) <= UNIT_YAW_RESOLUTION_RAD,
        "0x0C quaternion {:?} vs heading {}",
        both.quaternion,
        truth.heading
    );
}

#[test]
fn the_continuous_0x31_stream_delivers_clean_frames_with_monotonic_time() {
    let rig = start("gx1-stream", quiet_world());
    let mut imu = rig.fast_imu();
    imu.start_continuous(cmd::EULER_ACCEL_RATE)
        .expect("stream starts");
    let mut previous = f64::NEG_INFINITY;
    let mut first = None;
    for _ in 0..100 {
        let r = imu.next_euler_accel_rate().expect("frame");
        assert!(
            r.stamp.time_s >= previous,
            "time went back: {} after {previous}",
            r.stamp.time_s
        );
        previous = r.stamp.time_s;
        first.get_or_insert(previous);
    }
    // 99 intervals of 10 ms at 100 Hz, measured in 6.5536 ms ticks.
    let span = previous - first.unwrap_or(previous);
    assert!(
        (0.9..1.1).contains(&span),
        "100 frames spanned {span} s of unit time"
    );
    let stats = imu.stream_stats();
    assert_eq!(
        (stats.frames, stats.bad_checksums, stats.lost_bytes),
        (100, 0, 0),
        "{stats:?}"
    );
    imu.stop_continuous().expect("stream stops");
    // Stopped for real: a polled command gets its own reply again.
    assert!(imu.firmware_version().is_ok());
}

#[test]
fn tare_bias_capture_and_eeprom_round_trips_are_answered() {
    let rig = start("gx1-commands", quiet_world());
    let mut imu = rig.fast_imu();
    imu.tare().expect("tare answers");
    imu.remove_tare().expect("remove tare answers");
    imu.capture_gyro_bias()
        .expect("bias capture answers within its timeout");
    assert_eq!(imu.write_eeprom(300, 0xBEEF).expect("EEPROM write"), 0xBEEF);
    assert_eq!(imu.read_eeprom(300).expect("EEPROM read"), 0xBEEF);
}
