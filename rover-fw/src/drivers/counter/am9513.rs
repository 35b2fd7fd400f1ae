//! AM9513A counter/timer chips of the Quartz-MM board (devices.md §3).
//!
//! Chip 1 holds counters 1-5 (data at base+0, command/status at base+1), chip 2
//! counters 6-10 (data +4, command +5). 16-bit registers go through the data port
//! low byte first.

use super::port_io::PortIo;

/// Default ISA base address of the board.
pub const DEFAULT_BASE: u16 = 0x300;
/// Data port offsets of chip 1 and chip 2.
const DATA_OFFSET: [u16; 2] = [0, 4];
/// Command/status port offsets of chip 1 and chip 2.
const COMMAND_OFFSET: [u16; 2] = [1, 5];
/// Digital I/O port offset (8 outputs written, 8 inputs read).
pub const DIGITAL_IO_OFFSET: u16 = 2;
/// Counters per chip.
pub const COUNTERS_PER_CHIP: u8 = 5;

/// Data-pointer loads and commands of the chip.
pub mod op {
    /// Point at counter n's mode register: `MODE_REGISTER + n` (n = 1..=5).
    pub const MODE_REGISTER: u8 = 0x00;
    /// Point at counter n's load register: `LOAD_REGISTER + n`.
    pub const LOAD_REGISTER: u8 = 0x08;
    /// Point at counter n's hold register: `HOLD_REGISTER + n`.
    pub const HOLD_REGISTER: u8 = 0x10;
    /// Point at the master mode register.
    pub const MASTER_MODE: u8 = 0x17;
    /// Point at the status register.
    pub const STATUS: u8 = 0x1F;
    /// Arm the counters of mask S: `ARM | S`.
    pub const ARM: u8 = 0x20;
    /// Load the counters of mask S from their load registers.
    pub const LOAD: u8 = 0x40;
    /// Load and arm.
    pub const LOAD_AND_ARM: u8 = 0x60;
    /// Disarm and save into the hold registers.
    pub const DISARM_AND_SAVE: u8 = 0x80;
    /// Save into the hold registers while counting goes on; all of S latch at once.
    pub const SAVE: u8 = 0xA0;
    /// Disarm.
    pub const DISARM: u8 = 0xC0;
    /// Step counter n: `STEP + n`.
    pub const STEP: u8 = 0xF0;
    /// Master reset.
    pub const MASTER_RESET: u8 = 0xFF;
    /// Sent after the master reset (devices.md §3 init sequence).
    pub const AFTER_RESET: u8 = 0x5F;
}

/// Counter mode for a single-channel wheel encoder on the counter's own source
/// pin: no gating, rising edge, repetitive, binary, count up (`(n << 8) | 0x28`).
pub const fn encoder_mode(counter_in_chip: u8) -> u16 {
    ((counter_in_chip as u16) << 8) | 0x28
}

/// A counter of the board, 1..=10.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct CounterId(u8);

impl CounterId {
    /// Counter 1.
    pub const FIRST: CounterId = CounterId(1);

    /// Counter `n`, or `None` outside 1..=10.
    pub const fn new(n: u8) -> Option<Self> {
        if n >= 1 && n <= 2 * COUNTERS_PER_CHIP {
            Some(Self(n))
        } else {
            None
        }
    }

    /// The board's number for it.
    pub const fn get(self) -> u8 {
        self.0
    }

    /// Which chip holds it, 0 or 1.
    pub const fn chip(self) -> usize {
        ((self.0 - 1) / COUNTERS_PER_CHIP) as usize
    }

    /// Its number within its chip, 1..=5.
    pub const fn local(self) -> u8 {
        (self.0 - 1) % COUNTERS_PER_CHIP + 1
    }

    /// Its bit in a chip command's counter mask.
    pub const fn mask(self) -> u8 {
        1 << (self.local() - 1)
    }
}

/// Board settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Am9513Config {
    /// ISA base address (0x300).
    pub base: u16,
    /// Chips fitted: 1 (5 counters) or 2 (10-counter model).
    pub chips: u8,
    /// Master mode register value written at init.
    pub master_mode: u16,
}

impl Default for Am9513Config {
    fn default() -> Self {
        Self {
            base: DEFAULT_BASE,
            chips: 2,
            master_mode: 0,
        }
    }
}

/// What went wrong on the counter board; `E` is the port bus's error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CounterError<E> {
    /// A port access failed.
    #[error("counter board: {0}")]
    Port(E),
    /// The counter is not on a fitted chip.
    #[error("counter board: counter {0} is not fitted - counter.chips = 1 has counters 1-5 only")]
    NotFitted(u8),
    /// Every register reads 0xFF: nothing answers at the base address.
    #[error(
        "counter board: nothing answers at base 0x{base:03x} (status reads 0xff) - check counter.base and the board's jumpers"
    )]
    NoBoard {
        /// Base tried.
        base: u16,
    },
}

/// The AM9513A chips of one board.
pub struct Am9513<P> {
    pub(super) io: P,
    config: Am9513Config,
}

impl<P> Am9513<P> {
    /// Takes the port bus. Nothing is written until [`Am9513::init`].
    pub fn new(io: P, config: Am9513Config) -> Self {
        Self { io, config }
    }

    /// Gives the port bus back.
    pub fn release(self) -> P {
        self.io
    }

    /// The board settings.
    pub fn config(&self) -> &Am9513Config {
        &self.config
    }
}

impl<P: PortIo> Am9513<P> {
    /// Resets every fitted chip and writes its master mode (devices.md §3):
    /// `0xFF`, `0x5F`, then master mode low and high byte.
    pub fn init(&mut self) -> Result<(), CounterError<P::Error>> {
        for chip in 0..self.chips() {
            self.command(chip, op::MASTER_RESET)?;
            self.command(chip, op::AFTER_RESET)?;
            self.command(chip, op::MASTER_MODE)?;
            self.write_word(chip, self.config.master_mode)?;
        }
        Ok(())
    }

    /// Writes a counter's mode register.
    pub fn set_mode(
        &mut self,
        counter: CounterId,
        mode: u16,
    ) -> Result<(), CounterError<P::Error>> {
        let chip = self.fitted(counter)?;
        self.command(chip, op::MODE_REGISTER + counter.local())?;
        self.write_word(chip, mode)
    }

    /// Writes a counter's load register.
    pub fn set_load(
        &mut self,
        counter: CounterId,
        value: u16,
    ) -> Result<(), CounterError<P::Error>> {
        let chip = self.fitted(counter)?;
        self.command(chip, op::LOAD_REGISTER + counter.local())?;
        self.write_word(chip, value)
    }

    /// Sends a counter command (`ARM`, `LOAD`, `SAVE`...) to every chip that holds
    /// one of `counters`, with that chip's mask; counters of one chip act together.
    pub fn command_counters(
        &mut self,
        command: u8,
        counters: &[CounterId],
    ) -> Result<(), CounterError<P::Error>> {
        let mut masks = [0u8; 2];
        for &counter in counters {
            masks[self.fitted(counter)?] |= counter.mask();
        }
        for (chip, &mask) in masks.iter().enumerate() {
            if mask != 0 {
                self.command(chip, command | mask)?;
            }
        }
        Ok(())
    }

    /// Steps one counter by one count.
    pub fn step(&mut self, counter: CounterId) -> Result<(), CounterError<P::Error>> {
        let chip = self.fitted(counter)?;
        self.command(chip, op::STEP + counter.local())
    }

    /// Reads a counter's hold register (after a save), low byte first.
    pub fn read_hold(&mut self, counter: CounterId) -> Result<u16, CounterError<P::Error>> {
        let chip = self.fitted(counter)?;
        self.command(chip, op::HOLD_REGISTER + counter.local())?;
        let data = self.config.base + DATA_OFFSET[chip];
        let low = self.io.read(data).map_err(CounterError::Port)?;
        let high = self.io.read(data).map_err(CounterError::Port)?;
        Ok(u16::from_le_bytes([low, high]))
    }

    /// Reads a chip's status register (a read of its command port).
    pub fn status(&mut self, chip: usize) -> Result<u8, CounterError<P::Error>> {
        let port = self.config.base + COMMAND_OFFSET[chip.min(1)];
        self.io.read(port).map_err(CounterError::Port)
    }

    /// Checks something answers at the base: an empty ISA slot reads 0xFF.
    pub fn probe(&mut self) -> Result<u8, CounterError<P::Error>> {
        let status = self.status(0)?;
        if status == 0xFF {
            return Err(CounterError::NoBoard {
                base: self.config.base,
            });
        }
        Ok(status)
    }

    /// Writes the 8 digital outputs.
    pub fn write_digital(&mut self, value: u8) -> Result<(), CounterError<P::Error>> {
        self.io
            .write(self.config.base + DIGITAL_IO_OFFSET, value)
            .map_err(CounterError::Port)
    }

    /// Reads the 8 digital inputs.
    pub fn read_digital(&mut self) -> Result<u8, CounterError<P::Error>> {
        self.io
            .read(self.config.base + DIGITAL_IO_OFFSET)
            .map_err(CounterError::Port)
    }

    /// Resets the board and sets `counters` up as wheel-encoder up-counters from
    /// zero, armed (devices.md §3).
    pub fn setup_encoders(&mut self, counters: &[CounterId]) -> Result<(), CounterError<P::Error>> {
        self.init()?;
        for &counter in counters {
            self.set_mode(counter, encoder_mode(counter.local()))?;
            self.set_load(counter, 0)?;
        }
        self.command_counters(op::LOAD_AND_ARM, counters)
    }

    /// Latches `counters` into their hold registers (one command per chip) and
    /// reads them; the counters of one chip are sampled at the same instant.
    pub fn sample(
        &mut self,
        counters: &[CounterId],
        out: &mut [u16],
    ) -> Result<(), CounterError<P::Error>> {
        self.command_counters(op::SAVE, counters)?;
        for (&counter, slot) in counters.iter().zip(out.iter_mut()) {
            *slot = self.read_hold(counter)?;
        }
        Ok(())
    }

    fn chips(&self) -> usize {
        usize::from(self.config.chips.clamp(1, 2))
    }

    fn fitted(&self, counter: CounterId) -> Result<usize, CounterError<P::Error>> {
        let chip = counter.chip();
        if chip >= self.chips() {
            return Err(CounterError::NotFitted(counter.get()));
        }
        Ok(chip)
    }

    fn command(&mut self, chip: usize, value: u8) -> Result<(), CounterError<P::Error>> {
        let port = self.config.base + COMMAND_OFFSET[chip];
        self.io.write(port, value).map_err(CounterError::Port)
    }

    fn write_word(&mut self, chip: usize, value: u16) -> Result<(), CounterError<P::Error>> {
        let data = self.config.base + DATA_OFFSET[chip];
        let [low, high] = value.to_le_bytes();
        self.io.write(data, low).map_err(CounterError::Port)?;
        self.io.write(data, high).map_err(CounterError::Port)
    }
}

#[cfg(test)]
mod tests;
