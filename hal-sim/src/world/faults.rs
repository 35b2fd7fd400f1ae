//! Fault injection: corrupted and dropped bytes, silent devices.

use rand::Rng;
use serde::{Deserialize, Serialize};

/// A device whose faults and plug state can be set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Device {
    /// The SV203 pair's serial line.
    Sv203,
    /// The 3DM-GX1's serial line.
    Gx1,
    /// The counter board's port bus.
    Counter,
}

impl Device {
    /// Every device.
    pub const ALL: [Device; 3] = [Device::Sv203, Device::Gx1, Device::Counter];

    /// The device's name in the control protocol and the world file.
    pub fn name(self) -> &'static str {
        match self {
            Device::Sv203 => "sv203",
            Device::Gx1 => "gx1",
            Device::Counter => "counter",
        }
    }

    /// Parses a name given by [`Device::name`].
    pub fn from_name(name: &str) -> Option<Device> {
        Device::ALL.into_iter().find(|d| d.name() == name)
    }
}

/// Faults applied to one device. On a serial line they act on every byte in both
/// directions; on the counter bus on every read.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Faults {
    /// Probability that a byte has one random bit flipped.
    pub corrupt_rate: f64,
    /// Probability that a byte is lost.
    pub drop_rate: f64,
    /// The device stops answering (receives nothing, sends nothing).
    pub silent: bool,
}

/// What fault injection did to one byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ByteFate {
    /// Passed unchanged.
    Kept(u8),
    /// Passed with a flipped bit.
    Corrupted(u8),
    /// Lost.
    Dropped,
}

impl Faults {
    /// Checks the rates are probabilities.
    pub fn validate(&self) -> Result<(), String> {
        for (name, r) in [
            ("corrupt_rate", self.corrupt_rate),
            ("drop_rate", self.drop_rate),
        ] {
            if !(0.0..=1.0).contains(&r) {
                return Err(format!("{name} = {r} is not a probability in 0-1"));
            }
        }
        Ok(())
    }

    /// Whether any fault is active.
    pub fn any(&self) -> bool {
        self.silent || self.corrupt_rate > 0.0 || self.drop_rate > 0.0
    }

    /// Decides the fate of one byte.
    pub(crate) fn apply(&self, byte: u8, rng: &mut impl Rng) -> ByteFate {
        if self.silent || (self.drop_rate > 0.0 && rng.random_bool(self.drop_rate)) {
            return ByteFate::Dropped;
        }
        if self.corrupt_rate > 0.0 && rng.random_bool(self.corrupt_rate) {
            let bit = rng.random_range(0..8u32);
            return ByteFate::Corrupted(byte ^ (1 << bit));
        }
        ByteFate::Kept(byte)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn corrupt_rate_one_flips_exactly_one_bit_of_every_byte() {
        let f = Faults {
            corrupt_rate: 1.0,
            ..Faults::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for b in 0..=255u8 {
            match f.apply(b, &mut rng) {
                ByteFate::Corrupted(c) => assert_eq!((c ^ b).count_ones(), 1),
                other => panic!("byte {b} was {other:?}"),
            }
        }
    }

    #[test]
    fn drop_rate_is_met_within_statistical_error() {
        let f = Faults {
            drop_rate: 0.25,
            ..Faults::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let dropped = (0..10_000)
            .filter(|_| f.apply(0x55, &mut rng) == ByteFate::Dropped)
            .count();
        assert!(
            (2300..2700).contains(&dropped),
            "dropped {dropped} of 10000"
        );
    }

    #[test]
    fn rates_outside_zero_to_one_are_rejected() {
        assert!(
            Faults {
                drop_rate: 1.5,
                ..Faults::default()
            }
            .validate()
            .is_err()
        );
        assert!(
            Faults {
                corrupt_rate: -0.1,
                ..Faults::default()
            }
            .validate()
            .is_err()
        );
    }
}
