//! The drive and steering calibration against `spec/vectors/drive_mapping.json`:
//! every drive position's level, direction and rim speed, and the steering
//! angles with their positions (devices.md §1, the assumed mappings).

use super::*;
use crate::drivers::vectors;

/// One drive row: position, level (0-10), direction (+1, -1 or 0), rim speed, m/s.
struct DriveRow {
    p: u8,
    level: i8,
    direction: i8,
    rim_speed_mps: f64,
}

fn drive_rows() -> Vec<DriveRow> {
    let json = vectors::load("drive_mapping.json");
    let rows = json["drive"]
        .as_array()
        .expect("drive_mapping.json has a drive array");
    let int = |row: &serde_json::Value, key: &str| {
        row[key]
            .as_i64()
            .unwrap_or_else(|| panic!("drive row {row} has no integer {key}"))
    };
    let rows: Vec<DriveRow> = rows
        .iter()
        .map(|row| DriveRow {
            p: u8::try_from(int(row, "p")).expect("p is 0-255"),
            level: i8::try_from(int(row, "level")).expect("level is 0-10"),
            direction: i8::try_from(int(row, "direction")).expect("direction is -1, 0 or 1"),
            rim_speed_mps: row["rim_speed_mps"].as_f64().expect("rim_speed_mps"),
        })
        .collect();
    // One row per position, in order, so `rows[p]` is position p's row.
    assert_eq!(rows.len(), 256);
    assert!(rows.iter().enumerate().all(|(i, r)| usize::from(r.p) == i));
    rows
}

#[test]
fn every_speed_level_is_sent_as_a_position_whose_vector_row_has_that_level_and_speed() {
    let cal = DriveCalibration::default();
    let rows = drive_rows();
    for n in -SpeedLevel::MAX..=SpeedLevel::MAX {
        let level = SpeedLevel::new(n).expect("level in range");
        let row = &rows[usize::from(cal.position(level).0)];
        assert_eq!(
            (row.level, row.direction),
            (n.abs(), n.signum()),
            "level {n} sent as p = {}",
            row.p
        );
        assert!(
            (cal.speed_mps(level) - row.rim_speed_mps).abs() < 1e-12,
            "level {n}: {} m/s, the vectors say {}",
            cal.speed_mps(level),
            row.rim_speed_mps
        );
    }
}

#[test]
fn every_drive_position_reads_back_as_the_level_and_direction_of_its_vector_row() {
    let cal = DriveCalibration::default();
    for row in drive_rows() {
        let level = cal.level(ServoPosition(row.p));
        if row.p == 0 {
            // `M0` switches the pulses off and the servo stops (devices.md §1);
            // the vectors' p = 0 row extends the speed formula to it instead.
            assert_eq!(level, SpeedLevel::STOP);
            continue;
        }
        assert_eq!(level.get(), row.level * row.direction, "p = {}", row.p);
        assert!(
            (cal.speed_mps(level) - row.rim_speed_mps).abs() < 1e-12,
            "p = {}",
            row.p
        );
    }
}

#[test]
fn steering_angles_go_to_the_vector_positions_and_positions_read_back_as_their_angles() {
    let cal = SteeringCalibration::default();
    let json = vectors::load("drive_mapping.json");
    let rows = json["steering"]
        .as_array()
        .expect("drive_mapping.json has a steering array");
    assert!(rows.len() >= 10, "{} steering rows", rows.len());
    for row in rows {
        let angle_deg = row["angle_deg"].as_f64().expect("angle_deg");
        let p = row["p"].as_u64().expect("p");
        let angle_of_p_deg = row["angle_of_p_deg"].as_f64().expect("angle_of_p_deg");
        let sent = cal.position(SteeringAngle(angle_deg.to_radians()));
        assert_eq!(u64::from(sent.0), p, "{angle_deg} degrees");
        let back = cal.angle(sent).0.to_degrees();
        // The vectors give six decimals.
        assert!(
            (back - angle_of_p_deg).abs() < 1e-6,
            "p = {p}: {back} degrees, the vectors say {angle_of_p_deg}"
        );
    }
}
