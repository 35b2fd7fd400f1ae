//! The Quartz-MM counter board: two AM9513A chips and a digital I/O port on the ISA
//! bus (devices.md §3), fed by the wheel encoders.

pub(crate) mod am9513;

use serde::Serialize;

use crate::world::config::CounterConfig;
use am9513::Am9513;

/// Chip 1 data port, offset from the base.
pub const CHIP1_DATA: u16 = 0;
/// Chip 1 command / status port.
pub const CHIP1_COMMAND: u16 = 1;
/// Digital outputs (write) and inputs (read).
pub const DIO: u16 = 2;
/// Chip 2 data port (10-counter model).
pub const CHIP2_DATA: u16 = 4;
/// Chip 2 command / status port.
pub const CHIP2_COMMAND: u16 = 5;

/// A port access the board does not answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum PortError {
    /// No register of the board decodes this port: the ISA bus floats (reads 0xFF).
    #[error(
        "port {0:#06x} is not decoded by the counter board - check the board base in the world file"
    )]
    NotDecoded(u16),
}

/// Byte-wide port I/O, as `inb` / `outb` see it.
pub trait PortBus {
    /// Reads one byte from an absolute port.
    fn read_port(&mut self, port: u16) -> Result<u8, PortError>;
    /// Writes one byte to an absolute port.
    fn write_port(&mut self, port: u16, value: u8) -> Result<(), PortError>;
}

/// The emulated board.
#[derive(Debug, Clone)]
pub struct CounterBoard {
    cfg: CounterConfig,
    chips: [Am9513; 2],
    dio_out: u8,
    pulses: [u64; 10],
}

/// What the board holds, for the ground truth and the control socket.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct CounterBoardState {
    /// Byte last written to the digital outputs.
    pub dio_out: u8,
    /// Edges fed to each counter's source since start (counters 1-10).
    pub pulses: [u64; 10],
}

impl CounterBoard {
    /// A board after power-up (both chips reset).
    pub fn new(cfg: CounterConfig) -> Self {
        Self {
            cfg,
            chips: [Am9513::new(), Am9513::new()],
            dio_out: 0,
            pulses: [0; 10],
        }
    }

    /// The board's base port.
    pub fn base(&self) -> u16 {
        self.cfg.base
    }

    /// One of the chips (1 or 2).
    pub fn chip(&self, n: u8) -> Option<&Am9513> {
        match n {
            1 => Some(&self.chips[0]),
            2 if self.cfg.counters == 10 => Some(&self.chips[1]),
            _ => None,
        }
    }

    /// `n` edges on the source of counter `counter` (1-10): counters 1-5 are SRC1-5 of
    /// chip 1, 6-10 SRC1-5 of chip 2. Counters the board does not have are ignored.
    pub fn feed_pulses(&mut self, counter: u8, n: u64) {
        if !(1..=self.cfg.counters).contains(&counter) {
            return;
        }
        let i = usize::from(counter - 1);
        self.pulses[i] += n;
        self.chips[i / 5].pulse_source((i % 5) as u8 + 1, n);
    }

    /// Sets what the digital inputs read.
    pub fn set_dio_inputs(&mut self, value: u8) {
        self.cfg.dio_inputs = value;
    }

    /// A snapshot for the ground truth.
    pub fn state(&self) -> CounterBoardState {
        CounterBoardState {
            dio_out: self.dio_out,
            pulses: self.pulses,
        }
    }

    /// The offset of `port` from the base, if it falls on a decoded register.
    fn offset(&self, port: u16) -> Result<u16, PortError> {
        let off = port
            .checked_sub(self.cfg.base)
            .ok_or(PortError::NotDecoded(port))?;
        let decoded = match off {
            CHIP1_DATA | CHIP1_COMMAND | DIO => true,
            CHIP2_DATA | CHIP2_COMMAND => self.cfg.counters == 10,
            _ => false,
        };
        decoded.then_some(off).ok_or(PortError::NotDecoded(port))
    }
}

impl PortBus for CounterBoard {
    fn read_port(&mut self, port: u16) -> Result<u8, PortError> {
        Ok(match self.offset(port)? {
            CHIP1_DATA => self.chips[0].read_data(),
            CHIP1_COMMAND => self.chips[0].read_status(),
            DIO => self.cfg.dio_inputs,
            CHIP2_DATA => self.chips[1].read_data(),
            _ => self.chips[1].read_status(),
        })
    }

    fn write_port(&mut self, port: u16, value: u8) -> Result<(), PortError> {
        match self.offset(port)? {
            CHIP1_DATA => self.chips[0].write_data(value),
            CHIP1_COMMAND => self.chips[0].write_command(value),
            DIO => self.dio_out = value,
            CHIP2_DATA => self.chips[1].write_data(value),
            _ => self.chips[1].write_command(value),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const VECTORS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../spec/vectors/am9513.json");

    #[test]
    fn every_vector_port_sequence_reads_the_expected_bytes() {
        let text = std::fs::read_to_string(VECTORS)
            .unwrap_or_else(|e| panic!("cannot read {VECTORS}: {e}"));
        let json: serde_json::Value =
            serde_json::from_str(&text).expect("am9513.json is valid JSON");
        let cases = json["cases"].as_array().expect("cases");
        assert_eq!(cases.len(), 3);
        for case in cases {
            let mut board = CounterBoard::new(CounterConfig::default());
            let base = board.base();
            let mut reads = 0;
            for step in case["steps"].as_array().expect("steps") {
                let s = step.as_array().expect("step");
                let (op, a, v) = (
                    s[0].as_str().expect("op"),
                    s[1].as_u64().expect("arg") as u16,
                    s[2].as_u64().expect("value"),
                );
                match op {
                    "w" => board.write_port(base + a, v as u8).expect("decoded port"),
                    "r" => {
                        assert_eq!(
                            u64::from(board.read_port(base + a).expect("decoded port")),
                            v,
                            "read {reads} of {}",
                            case["name"]
                        );
                        reads += 1;
                    }
                    "pulses" => board.feed_pulses(a as u8, v),
                    other => panic!("unknown step {other}"),
                }
            }
            assert!(reads >= 2);
        }
    }

    #[test]
    fn wheel_six_counts_on_chip_two_counter_one() {
        let mut board = CounterBoard::new(CounterConfig::default());
        for (port, v) in [(5, 0xFF), (5, 0x01), (4, 0x28), (4, 0x01), (5, 0x61)] {
            board.write_port(0x300 + port, v).expect("decoded");
        }
        board.feed_pulses(6, 42);
        board.write_port(0x305, 0xA1).expect("decoded");
        board.write_port(0x305, 0x11).expect("decoded");
        let lo = board.read_port(0x304).expect("decoded");
        let hi = board.read_port(0x304).expect("decoded");
        assert_eq!(u16::from_le_bytes([lo, hi]), 42);
    }

    #[test]
    fn ports_outside_the_board_are_not_decoded() {
        let mut board = CounterBoard::new(CounterConfig::default());
        assert_eq!(board.read_port(0x303), Err(PortError::NotDecoded(0x303)));
        assert_eq!(board.read_port(0x2FF), Err(PortError::NotDecoded(0x2FF)));
        let mut five = CounterBoard::new(CounterConfig {
            counters: 5,
            ..CounterConfig::default()
        });
        assert_eq!(five.write_port(0x304, 0), Err(PortError::NotDecoded(0x304)));
    }

    #[test]
    fn digital_port_writes_outputs_and_reads_inputs() {
        let mut board = CounterBoard::new(CounterConfig {
            dio_inputs: 0x5A,
            ..CounterConfig::default()
        });
        board.write_port(0x302, 0x81).expect("decoded");
        assert_eq!(board.state().dio_out, 0x81);
        assert_eq!(board.read_port(0x302), Ok(0x5A));
    }
}
