//! Faults injected by hal-sim: corrupted and dropped bytes, unplugged and silent devices.

use std::fs::OpenOptions;
use std::io::Write as _;
use std::time::{Duration, Instant};

use hal_sim::{Device, Faults};
use rover_fw::drivers::counter::{CounterError, PortError};
use rover_fw::drivers::gx1::{Gx1Error, cmd};
use rover_fw::drivers::serial::SerialError;
use rover_fw::drivers::sv203::{
    BoardId, DriveCalibration, OutputScheduler, SchedulerConfig, ServoPosition, SpeedLevel,
    SteeringAngle, SteeringCalibration, Sv203Error,
};
use rover_fw::runtime::adapters::ServoActuator;
use rover_fw::runtime::hardware::{DriveActuator, DriveCommand};

use super::drivers_harness::{Rig, eventually, quiet_world, servo, start};

#[test]
fn with_one_percent_corrupted_bytes_the_imu_stream_keeps_delivering_and_counts_bad_frames() {
    let rig = start("fault-corrupt", quiet_world());
    let mut imu = rig.fast_imu();
    imu.start_continuous(cmd::EULER_ACCEL_RATE)
        .expect("stream starts");
    let sent_before = rig.sim.gx1_stats().continuous_frames;
    rig.sim.set_fault(
        Device::Gx1,
        Faults {
            corrupt_rate: 0.01,
            ..Faults::default()
        },
    );
    let mut good = 0;
    let started = Instant::now();
    while started.elapsed() < Duration::from_secs(3) {
        match imu.next_euler_accel_rate() {
            Ok(r) => {
                good += 1;
                assert!(
                    r.accel_mps2[2] > 9.0 && r.accel_mps2[2] < 10.6,
                    "bad frame got through: {r:?}"
                );
            }
            Err(e) => panic!("stream stopped delivering: {e}"),
        }
    }
    rig.sim.set_fault(Device::Gx1, Faults::default());
    let sent = rig.sim.gx1_stats().continuous_frames - sent_before;
    let stats = imu.stream_stats();
    assert!(
        stats.bad_checksums > 0,
        "1% of 23-byte frames must hit some: {stats:?}"
    );
    // About a fifth of frames carry a flipped bit; the rest must come through.
    assert!(
        good as f64 > 0.6 * sent as f64,
        "{good} good of {sent} sent: {stats:?}"
    );
}

#[test]
fn a_dropped_byte_costs_the_imu_stream_at_most_one_frame() {
    let rig = start("fault-drop", quiet_world());
    let mut imu = rig.fast_imu();
    imu.start_continuous(cmd::EULER_ACCEL_RATE)
        .expect("stream starts");
    imu.next_frame().expect("stream running");
    let before = rig.sim.gx1_stats();
    let frames_before = imu.stream_stats().frames;
    rig.sim.set_fault(
        Device::Gx1,
        Faults {
            drop_rate: 0.002,
            ..Faults::default()
        },
    );
    let started = Instant::now();
    while started.elapsed() < Duration::from_secs(3) {
        imu.next_frame().expect("stream keeps delivering");
    }
    rig.sim.set_fault(Device::Gx1, Faults::default());
    // Let the frames in flight arrive, then account for everything sent.
    let sent_until = rig.sim.gx1_stats();
    let mut delivered = imu.stream_stats().frames - frames_before;
    let wanted = sent_until.continuous_frames - before.continuous_frames;
    while delivered < wanted {
        match imu.next_frame() {
            Ok(_) => delivered += 1,
            Err(_) => break,
        }
    }
    let dropped = sent_until.bytes_dropped - before.bytes_dropped;
    assert!(dropped > 0, "no byte was dropped");
    let lost = wanted.saturating_sub(delivered);
    assert!(
        lost <= dropped,
        "{lost} frames lost to {dropped} dropped bytes"
    );
}

#[test]
fn an_unplugged_servo_line_gives_a_clear_error_then_works_again_after_replug() {
    let rig = start("fault-unplug-sv203", quiet_world());
    let mut boards = rig.servos();
    boards
        .move_servo(servo(1, 2), ServoPosition(90))
        .expect("plugged in");
    rig.sim.unplug(Device::Sv203);
    let err = eventually(Duration::from_secs(2), || {
        match boards.read_ram(BoardId(1), 52) {
            Ok(v) => Err(v),
            Err(e) => Ok(e),
        }
    })
    .expect("an unplugged line must fail");
    let text = err.to_string();
    assert!(text.contains("sv203"), "{text}");
    rig.sim.replug(Device::Sv203);
    // Boards that lost power with the cable come back with no board selected.
    deselect_every_board(&rig);
    // No forget_selection() here: the failure must have made the driver forget
    // its selection, so the next read restates BD1 by itself.
    let value = eventually(Duration::from_secs(3), || boards.read_ram(BoardId(1), 52))
        .expect("replugged line answers again without restarting the driver");
    assert_eq!(value, 90);
}

/// Drive levels and steering angles of the `n`-th command, all different.
fn nth_command(n: u8) -> DriveCommand {
    let level = SpeedLevel::new(1 + (n % 5) as i8).expect("levels 1-5 exist");
    DriveCommand {
        wheel_levels: [level; 6],
        steering_rad: [0.05 * f64::from(n % 7); 4],
    }
}

#[test]
fn targets_lost_to_a_failed_servo_write_go_out_again_on_the_next_cycle() {
    let rig = start("fault-unplug-resend", quiet_world());
    let boards = rig.servos();
    let drive: Vec<_> = (1..=6).map(|n| servo(1, n)).collect();
    let steering: Vec<_> = (1..=4).map(|n| servo(2, n)).collect();
    let config = SchedulerConfig {
        line: *boards.config(),
        // No idle-time refresh: only an explicit resend can repair lost targets.
        refresh_s: 0.0,
        ..SchedulerConfig::default()
    };
    let all: Vec<_> = drive.iter().chain(&steering).copied().collect();
    let scheduler = OutputScheduler::new::<()>(config, &all).expect("servo map fits");
    let mut actuator = ServoActuator::new(
        boards,
        scheduler,
        drive.clone(),
        steering.clone(),
        DriveCalibration::default(),
        vec![SteeringCalibration::default(); 4],
    )
    .expect("servo map is complete");
    actuator.apply(&nth_command(0)).expect("plugged in");
    rig.sim.unplug(Device::Sv203);
    // New targets every cycle until one cycle's lines fail on the wire.
    let mut n = 0;
    let failed = eventually(Duration::from_secs(2), || {
        n += 1;
        match actuator.apply(&nth_command(n)) {
            Ok(()) => Err(()),
            Err(e) => Ok(e),
        }
    });
    failed.expect("writes to an unplugged line fail");
    let lost = nth_command(n);
    rig.sim.replug(Device::Sv203);
    // The loop goes on asking for the same, unchanged command.
    let started = Instant::now();
    while started.elapsed() < Duration::from_millis(800) {
        let _ = actuator.apply(&lost);
        std::thread::sleep(Duration::from_millis(100));
    }
    let drive_at = DriveCalibration::default().position(lost.wheel_levels[0]);
    for address in &drive {
        assert_eq!(
            rig.sim.servo_position(1, address.servo.get()),
            Some(drive_at.0),
            "{address}"
        );
    }
    let steer_at = SteeringCalibration::default().position(SteeringAngle(lost.steering_rad[0]));
    for address in &steering {
        assert_eq!(
            rig.sim.servo_position(2, address.servo.get()),
            Some(steer_at.0),
            "{address}"
        );
    }
}

/// Selects a board id that is not fitted, from a second handle on the line, so
/// that no board is selected (the state of boards that were re-powered) without
/// the driver knowing.
fn deselect_every_board(rig: &Rig) {
    let path = &rig.sim.paths().sv203;
    let opened = eventually(Duration::from_secs(2), || {
        OpenOptions::new().write(true).open(path)
    });
    let mut line = opened.expect("a second handle on the servo line opens");
    line.write_all(b"BD9\r")
        .expect("the deselecting line is written");
    // Let it reach the boards, with the gap they need after a line.
    std::thread::sleep(Duration::from_millis(50));
}

#[test]
fn a_servo_read_that_times_out_makes_the_driver_restate_the_board() {
    let rig = start("fault-silent-reselect", quiet_world());
    let mut boards = rig.servos();
    boards
        .move_servo(servo(1, 2), ServoPosition(90))
        .expect("boards answer");
    rig.sim.set_fault(
        Device::Sv203,
        Faults {
            silent: true,
            ..Faults::default()
        },
    );
    let err = boards.read_ram(BoardId(1), 52).unwrap_err();
    assert!(matches!(err, Sv203Error::Timeout { board: 1, .. }), "{err}");
    rig.sim.set_fault(Device::Sv203, Faults::default());
    // While the boards were silent they may have restarted: none is selected now.
    deselect_every_board(&rig);
    assert_eq!(boards.read_ram(BoardId(1), 52), Ok(90));
}

#[test]
fn an_unplugged_imu_gives_a_clear_error_then_works_again_after_replug() {
    let rig = start("fault-unplug-gx1", quiet_world());
    let mut imu = rig.imu();
    imu.firmware_version().expect("plugged in");
    rig.sim.unplug(Device::Gx1);
    let err = eventually(Duration::from_secs(2), || match imu.firmware_version() {
        Ok(v) => Err(v),
        Err(e) => Ok(e),
    })
    .expect("an unplugged imu must fail");
    assert!(
        matches!(
            err,
            Gx1Error::Serial(SerialError::Io(_) | SerialError::Disconnected)
                | Gx1Error::Timeout { .. }
        ),
        "{err}"
    );
    rig.sim.replug(Device::Gx1);
    eventually(Duration::from_secs(3), || imu.firmware_version())
        .expect("replugged imu answers again");
}

#[test]
fn an_unplugged_counter_board_gives_a_clear_error_then_works_again_after_replug() {
    let rig = start("fault-unplug-counter", quiet_world());
    let mut board = rig.counter_board();
    board.probe().expect("plugged in");
    rig.sim.unplug(Device::Counter);
    let err = eventually(Duration::from_secs(2), || match board.probe() {
        Ok(v) => Err(v),
        Err(e) => Ok(e),
    })
    .expect("an unplugged board must fail");
    assert!(
        matches!(
            err,
            CounterError::Port(PortError::Io(_) | PortError::Open(_))
        ),
        "{err}"
    );
    assert!(err.to_string().contains("counter"), "{err}");
    rig.sim.replug(Device::Counter);
    eventually(Duration::from_secs(3), || board.probe()).expect("replugged board answers again");
}

#[test]
fn silent_devices_give_timeout_errors_not_hangs() {
    let rig = start("fault-silent", quiet_world());
    let mut boards = rig.servos();
    let mut imu = rig.imu();
    boards.read_ram(BoardId(1), 51).expect("answers before");
    imu.firmware_version().expect("answers before");
    rig.sim.set_fault(
        Device::Sv203,
        Faults {
            silent: true,
            ..Faults::default()
        },
    );
    rig.sim.set_fault(
        Device::Gx1,
        Faults {
            silent: true,
            ..Faults::default()
        },
    );
    let started = Instant::now();
    let err = boards.read_ram(BoardId(1), 51).unwrap_err();
    assert!(matches!(err, Sv203Error::Timeout { board: 1, .. }), "{err}");
    let err = imu.firmware_version().unwrap_err();
    assert!(
        matches!(err, Gx1Error::Timeout { command: 0xF0, .. }),
        "{err}"
    );
    assert!(
        started.elapsed() < Duration::from_secs(2),
        "took {:?}",
        started.elapsed()
    );
}
