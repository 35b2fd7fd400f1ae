//! 3DM-GX1 reply framing and scales (devices.md §2).

/// Degrees per Euler count: int16 * 360 / 65536.
pub const EULER_DEG_PER_COUNT: f64 = 360.0 / 65536.0;
/// Quaternion and matrix elements: int16 / 8192.
pub const UNIT_COUNTS: f64 = 8192.0;
/// Vectors: int16 * GainScale / 32768000.
pub const VECTOR_DIVISOR: f64 = 32_768_000.0;
/// Timer tick period, seconds (6.5536 ms by default).
pub const TICK_S: f64 = 0.0065536;

/// The reply checksum: the header byte plus every big-endian 16-bit word after it,
/// truncated to 16 bits.
pub fn checksum(header: u8, words: &[u16]) -> u16 {
    words
        .iter()
        .fold(u16::from(header), |acc, w| acc.wrapping_add(*w))
}

/// A whole reply: header, the words big-endian, the checksum big-endian.
pub fn frame(header: u8, words: &[u16]) -> Vec<u8> {
    let mut out = Vec::with_capacity(3 + 2 * words.len());
    out.push(header);
    for w in words {
        out.extend_from_slice(&w.to_be_bytes());
    }
    out.extend_from_slice(&checksum(header, words).to_be_bytes());
    out
}

/// Rounds to the nearest count and saturates at the int16 range.
fn saturate(v: f64) -> u16 {
    (v.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16) as u16
}

/// An Euler angle in degrees as its int16 word; wraps like an angle (180 = -180).
pub fn euler_word(deg: f64) -> u16 {
    let counts = (deg / EULER_DEG_PER_COUNT).round() as i64;
    (counts.rem_euclid(65536)) as u16
}

/// A quaternion or matrix element as its int16 word.
pub fn unit_word(v: f64) -> u16 {
    saturate(v * UNIT_COUNTS)
}

/// A vector component (gauss, g or rad/s) as its int16 word for a gain scale.
pub fn vector_word(v: f64, gain: u16) -> u16 {
    saturate(v * VECTOR_DIVISOR / f64::from(gain.max(1)))
}

/// Temperature in degrees Celsius as the 0x07 word: degC = ((raw * 5 / 65536) - 0.5) * 100.
pub fn temperature_word(deg_c: f64) -> u16 {
    ((deg_c / 100.0 + 0.5) * 65536.0 / 5.0)
        .round()
        .clamp(0.0, 65535.0) as u16
}

/// The timer tick word at `t_s` seconds since power-up (wraps).
pub fn ticks_word(t_s: f64) -> u16 {
    ((t_s / TICK_S) as u64 % 65536) as u16
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_checksum_example_is_0x1242() {
        assert_eq!(checksum(0x0E, &[0x0100, 0, 0xFF00, 0x1234]), 0x1242);
    }

    #[test]
    fn euler_words_round_to_nearest_and_wrap_at_180() {
        assert_eq!(euler_word(170.0), 0x78E4);
        assert_eq!(euler_word(-179.5), 0x805B);
        assert_eq!(euler_word(180.0), 0x8000);
        assert_eq!(euler_word(-180.0), 0x8000);
    }

    #[test]
    fn vector_words_use_the_gain_scale_and_saturate() {
        assert_eq!(vector_word(0.5, 10000), 0x0666);
        assert_eq!(vector_word(1e6, 10000), 0x7FFF);
        assert_eq!(vector_word(-1e6, 10000), 0x8000);
    }

    #[test]
    fn temperature_word_inverts_the_spec_formula() {
        let raw = temperature_word(25.0);
        let back = ((f64::from(raw) * 5.0 / 65536.0) - 0.5) * 100.0;
        assert!((back - 25.0).abs() < 0.01, "{back}");
    }
}
