//! The world file's fixed-length arrays, read so that a wrong length is refused
//! with the key named. `toml` fills a `[T; N]` from the first `N` values of a
//! longer array and drops the rest without a word, so `color = [200, 20, 25, 9]`
//! would load as `[200, 20, 25]`; these read the whole array and refuse it unless
//! it has exactly `N` values. (A TOML error carries the line and column but not the
//! key, so each key's reader names its own.)

use serde::de::{Deserialize, Deserializer, Error};

/// `imu.gyro_bias_rad_s`: one bias per IMU axis.
pub(crate) fn gyro_bias<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    exact(d, "imu.gyro_bias_rad_s", "x, y and z")
}

/// `sv203.board_ids`: the two boards on the line.
pub(crate) fn board_ids<'de, D: Deserializer<'de>>(d: D) -> Result<[u8; 2], D::Error> {
    exact(d, "sv203.board_ids", "one id per board")
}

/// `sv203.adc`: one row per board of what its A/D channels 1-5 read.
pub(crate) fn adc<'de, D: Deserializer<'de>>(d: D) -> Result<[[u8; 5]; 2], D::Error> {
    const KEY: &str = "sv203.adc";
    let rows = Vec::<Vec<u8>>::deserialize(d)?
        .into_iter()
        .enumerate()
        .map(|(i, row)| exactly(row, &format!("{KEY}[{i}]"), "AD1-AD5"))
        .collect::<Result<Vec<_>, _>>()?;
    exactly(rows, KEY, "one row per board")
}

/// `objects[].color`: an object's 8-bit RGB colour.
pub(crate) fn object_color<'de, D: Deserializer<'de>>(d: D) -> Result<[u8; 3], D::Error> {
    exact(d, "objects.color", "red, green, blue")
}

/// `ground.color`: the ground's 8-bit RGB colour.
pub(crate) fn ground_color<'de, D: Deserializer<'de>>(d: D) -> Result<[u8; 3], D::Error> {
    exact(d, "ground.color", "red, green, blue")
}

/// Reads an array of any length and refuses it unless it has exactly `N` values.
fn exact<'de, D, T, const N: usize>(d: D, key: &str, what: &str) -> Result<[T; N], D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    exactly(Vec::<T>::deserialize(d)?, key, what)
}

fn exactly<E: Error, T, const N: usize>(
    values: Vec<T>,
    key: &str,
    what: &str,
) -> Result<[T; N], E> {
    let len = values.len();
    values.try_into().map_err(|_| {
        E::custom(format!(
            "`{key}` must have exactly {N} values ({what}), got {len}"
        ))
    })
}

#[cfg(test)]
mod tests {
    use crate::world::config::World;

    fn error_of(toml: &str) -> String {
        World::from_toml_str(toml)
            .expect_err("the world should be refused")
            .to_string()
    }

    const OBJECT: &str = "[[objects]]\nkind = \"ball\"\nx = 1.0\ny = 0.0\nradius_m = 0.1\n";

    #[test]
    fn every_fixed_length_array_refuses_one_value_too_many_or_too_few_by_key() {
        let cases = [
            (
                "[imu]\ngyro_bias_rad_s = ",
                "[0.1, 0.2, 0.3, 0.4]",
                "imu.gyro_bias_rad_s",
            ),
            (
                "[imu]\ngyro_bias_rad_s = ",
                "[0.1, 0.2]",
                "imu.gyro_bias_rad_s",
            ),
            ("[sv203]\nboard_ids = ", "[1, 2, 3]", "sv203.board_ids"),
            ("[sv203]\nboard_ids = ", "[1]", "sv203.board_ids"),
            (
                "[sv203]\nadc = ",
                "[[1, 2, 3, 4, 5], [1, 2, 3, 4, 5], [0, 0, 0, 0, 0]]",
                "sv203.adc",
            ),
            ("[sv203]\nadc = ", "[[1, 2, 3, 4, 5]]", "sv203.adc"),
            (
                "[sv203]\nadc = ",
                "[[1, 2, 3, 4, 5], [1, 2, 3, 4, 5, 6]]",
                "sv203.adc[1]",
            ),
            (
                "[sv203]\nadc = ",
                "[[1, 2, 3, 4], [1, 2, 3, 4, 5]]",
                "sv203.adc[0]",
            ),
            (
                &format!("{OBJECT}color = "),
                "[1, 2, 3, 4]",
                "objects.color",
            ),
            (&format!("{OBJECT}color = "), "[1, 2]", "objects.color"),
            ("[ground]\ncolor = ", "[1, 2, 3, 4]", "ground.color"),
        ];
        for (before, array, key) in cases {
            let err = error_of(&format!("{before}{array}\n"));
            assert!(
                err.contains(&format!("`{key}` must have exactly")),
                "{array}: {err}"
            );
            let line = before.matches('\n').count() + 1;
            assert!(err.contains(&format!("line {line}")), "{array}: {err}");
            assert!(!err.contains('\n'), "{err}");
        }
    }

    #[test]
    fn arrays_of_the_right_length_load_as_written() {
        let w = World::from_toml_str(&format!(
            "[imu]\ngyro_bias_rad_s = [0.1, 0.2, 0.3]\n[sv203]\nboard_ids = [3, 4]\n\
             adc = [[1, 2, 3, 4, 5], [6, 7, 8, 9, 10]]\n{OBJECT}color = [7, 8, 9]\n"
        ))
        .expect("valid");
        assert_eq!(w.imu.gyro_bias_rad_s, [0.1, 0.2, 0.3]);
        assert_eq!(w.sv203.board_ids, [3, 4]);
        assert_eq!(w.sv203.adc, [[1, 2, 3, 4, 5], [6, 7, 8, 9, 10]]);
        assert_eq!(w.objects[0].color, [7, 8, 9]);
    }
}
