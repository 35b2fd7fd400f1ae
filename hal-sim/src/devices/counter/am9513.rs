//! One AM9513A system timing controller, at register level (devices.md §3).
//!
//! Modelled: the data pointer (element and group, byte pointer, automatic sequencing
//! when master-mode bit 14 is clear), counter mode / load / hold registers, master
//! mode, the two alarm registers, the status register, and the commands arm, load,
//! load-and-arm, disarm-and-save, save, disarm, step, set / clear toggle out and
//! master reset. Counters count edges on their SRC1-5 inputs, up or down, binary or
//! BCD, once or repetitively, reloading from the load register at terminal count.
//! Not modelled (assumed unused by the rover): gating, the internal frequency
//! sources F1-F5 and TCn-1 cascading (such counters do not count), 16-bit bus mode,
//! the alarm comparators and FOUT.

use serde::Serialize;

/// Counter mode after a master reset.
pub const MODE_AFTER_RESET: u16 = 0x0B00;
/// Master-mode bit that disables data-pointer sequencing.
const MM_NO_SEQUENCING: u16 = 1 << 14;
/// Element codes of the data pointer (bits 4-3).
const ELEMENT_MODE: u8 = 0;
const ELEMENT_LOAD: u8 = 1;
const ELEMENT_HOLD: u8 = 2;
const ELEMENT_HOLD_CYCLE: u8 = 3;
/// Group 7 selects the control registers.
const GROUP_CONTROL: u8 = 7;

/// The registers of one counter, for inspection by tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct CounterRegisters {
    /// Counter mode register.
    pub mode: u16,
    /// Load register.
    pub load: u16,
    /// Hold register.
    pub hold: u16,
    /// The counter itself.
    pub count: u16,
    /// Whether it is armed (counting).
    pub armed: bool,
    /// Toggle output flip-flop.
    pub toggle: bool,
}

impl CounterRegisters {
    /// Which SRC input (1-5) the mode selects, if any.
    fn source(&self) -> Option<u8> {
        let s = ((self.mode >> 8) & 0xF) as u8;
        (1..=5).contains(&s).then_some(s)
    }
    fn counts_up(&self) -> bool {
        self.mode & (1 << 3) != 0
    }
    fn bcd(&self) -> bool {
        self.mode & (1 << 4) != 0
    }
    fn repetitive(&self) -> bool {
        self.mode & (1 << 5) != 0
    }

    /// Advances by `n` edges, in closed form so any `n` is cheap.
    fn advance(&mut self, n: u64) {
        let modulus: u64 = if self.bcd() { 10_000 } else { 65_536 };
        let to_val = |raw: u16| {
            if self.bcd() {
                from_bcd(raw)
            } else {
                u64::from(raw)
            }
        };
        let mut c = to_val(self.count) % modulus;
        let load = to_val(self.load) % modulus;
        let mut n = n;
        // Edges until terminal count: up counting reaches TC at the top, down at zero;
        // the edge after TC reloads the load value (repetitive) or stops (once).
        let (to_tc, period) = if self.counts_up() {
            (modulus - 1 - c, modulus - load)
        } else {
            (c, load + 1)
        };
        if n <= to_tc {
            c = if self.counts_up() { c + n } else { c - n };
        } else {
            n -= to_tc + 1;
            self.toggle = !self.toggle;
            c = load;
            if self.repetitive() {
                let cycles_and_rest = n;
                let toggles = cycles_and_rest / period;
                if toggles % 2 == 1 {
                    self.toggle = !self.toggle;
                }
                let rest = cycles_and_rest % period;
                c = if self.counts_up() {
                    load + rest
                } else {
                    load - rest
                };
            } else {
                self.armed = false;
            }
        }
        self.count = if self.bcd() { to_bcd(c) } else { c as u16 };
    }
}

fn from_bcd(v: u16) -> u64 {
    (0..4).rev().fold(0, |acc, d| {
        acc * 10 + u64::from((v >> (4 * d)) & 0xF).min(9)
    })
}

fn to_bcd(v: u64) -> u16 {
    (0..4).fold(0u16, |acc, d| {
        acc | ((((v / 10u64.pow(d)) % 10) as u16) << (4 * d))
    })
}

/// One chip: five counters and its control registers.
#[derive(Debug, Clone)]
pub struct Am9513 {
    counters: [CounterRegisters; 5],
    master_mode: u16,
    alarm: [u16; 2],
    /// Element (bits 4-3) and group (bits 2-0) of the data pointer.
    pointer: u8,
    /// The next data-port access is the high byte.
    high_byte_next: bool,
    /// The low byte written before the high byte completes a 16-bit write.
    write_latch: u8,
    unknown_commands: u64,
}

impl Default for Am9513 {
    fn default() -> Self {
        Self::new()
    }
}

impl Am9513 {
    /// A chip after a master reset.
    pub fn new() -> Self {
        let mut chip = Self {
            counters: [CounterRegisters::default(); 5],
            master_mode: 0,
            alarm: [0; 2],
            pointer: 0x01,
            high_byte_next: false,
            write_latch: 0,
            unknown_commands: 0,
        };
        chip.master_reset();
        chip
    }

    fn master_reset(&mut self) {
        for c in &mut self.counters {
            *c = CounterRegisters {
                mode: MODE_AFTER_RESET,
                ..CounterRegisters::default()
            };
        }
        self.master_mode = 0;
        self.alarm = [0; 2];
        self.pointer = 0x01;
        self.high_byte_next = false;
    }

    /// Counter `n` (1-5) registers.
    pub fn counter(&self, n: u8) -> Option<CounterRegisters> {
        self.counters.get(usize::from(n).checked_sub(1)?).copied()
    }

    /// The master mode register.
    pub fn master_mode(&self) -> u16 {
        self.master_mode
    }

    /// Commands the chip did not recognise (ignored).
    pub fn unknown_commands(&self) -> u64 {
        self.unknown_commands
    }

    /// `n` rising edges on input SRC`src` (1-5): every armed counter counting that
    /// source advances.
    pub fn pulse_source(&mut self, src: u8, n: u64) {
        if n == 0 {
            return;
        }
        for c in self
            .counters
            .iter_mut()
            .filter(|c| c.armed && c.source() == Some(src))
        {
            c.advance(n);
        }
    }

    /// Reads the status register (the command port): bit 0 = the next data access is
    /// the high byte (assumed polarity), bits 1-5 = OUT1-OUT5 (toggle outputs).
    pub fn read_status(&self) -> u8 {
        let outs = self
            .counters
            .iter()
            .enumerate()
            .fold(0u8, |acc, (i, c)| acc | (u8::from(c.toggle) << (i + 1)));
        outs | u8::from(self.high_byte_next)
    }

    /// Writes the command port.
    pub fn write_command(&mut self, cmd: u8) {
        let mask = cmd & 0x1F;
        let each = |chip: &mut Self, f: &dyn Fn(&mut CounterRegisters)| {
            for (i, c) in chip.counters.iter_mut().enumerate() {
                if mask & (1 << i) != 0 {
                    f(c);
                }
            }
        };
        match cmd {
            0x00..=0x1F => {
                self.pointer = cmd;
                self.high_byte_next = false;
            }
            0x20..=0x3F => each(self, &|c| c.armed = true),
            0x40..=0x5F => each(self, &|c| c.count = c.load),
            0x60..=0x7F => each(self, &|c| {
                c.count = c.load;
                c.armed = true;
            }),
            0x80..=0x9F => each(self, &|c| {
                c.armed = false;
                c.hold = c.count;
            }),
            0xA0..=0xBF => each(self, &|c| c.hold = c.count),
            0xC0..=0xDF => each(self, &|c| c.armed = false),
            0xE1..=0xE5 => self.counters[usize::from(cmd - 0xE1)].toggle = false,
            0xE9..=0xED => self.counters[usize::from(cmd - 0xE9)].toggle = true,
            0xF1..=0xF5 => self.counters[usize::from(cmd - 0xF1)].advance(1),
            0xFF => self.master_reset(),
            _ => self.unknown_commands += 1,
        }
    }

    /// The register the data pointer selects, if it is a legal one.
    fn register(&mut self) -> Option<&mut u16> {
        let (element, group) = (self.pointer >> 3, self.pointer & 7);
        match (group, element) {
            (1..=5, e) => {
                let c = &mut self.counters[usize::from(group - 1)];
                Some(match e {
                    ELEMENT_MODE => &mut c.mode,
                    ELEMENT_LOAD => &mut c.load,
                    ELEMENT_HOLD | ELEMENT_HOLD_CYCLE => &mut c.hold,
                    _ => return None,
                })
            }
            (GROUP_CONTROL, 0) => Some(&mut self.alarm[0]),
            (GROUP_CONTROL, 1) => Some(&mut self.alarm[1]),
            (GROUP_CONTROL, 2) => Some(&mut self.master_mode),
            _ => None,
        }
    }

    /// After a complete 16-bit access the pointer moves on, unless sequencing is off:
    /// mode -> load -> hold -> next counter's mode; alarm 1 -> alarm 2 -> master mode.
    fn sequence(&mut self) {
        if self.master_mode & MM_NO_SEQUENCING != 0 {
            return;
        }
        let (element, group) = (self.pointer >> 3, self.pointer & 7);
        self.pointer = match (group, element) {
            (1..=5, ELEMENT_HOLD) => ((group % 5) + 1) | (ELEMENT_MODE << 3),
            (1..=5, ELEMENT_HOLD_CYCLE) => ((group % 5) + 1) | (ELEMENT_HOLD_CYCLE << 3),
            (1..=5, e) => group | ((e + 1) << 3),
            (GROUP_CONTROL, 0 | 1) => GROUP_CONTROL | ((element + 1) << 3),
            (GROUP_CONTROL, 2) => GROUP_CONTROL,
            _ => self.pointer,
        };
    }

    /// Reads the data port: low byte, then high byte, of the selected register.
    pub fn read_data(&mut self) -> u8 {
        let high = self.high_byte_next;
        let pointer = self.pointer;
        let status = self.read_status();
        let value = if pointer == 0x1F {
            u16::from(status)
        } else {
            self.register().map_or(0xFFFF, |r| *r)
        };
        self.high_byte_next = !high;
        if high {
            self.sequence();
            (value >> 8) as u8
        } else {
            value as u8
        }
    }

    /// Writes the data port: low byte, then high byte, of the selected register.
    pub fn write_data(&mut self, byte: u8) {
        if !self.high_byte_next {
            self.write_latch = byte;
            self.high_byte_next = true;
            return;
        }
        self.high_byte_next = false;
        let value = u16::from_le_bytes([self.write_latch, byte]);
        if let Some(r) = self.register() {
            *r = value;
        }
        self.sequence();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bcd_round_trips() {
        assert_eq!(to_bcd(1234), 0x1234);
        assert_eq!(from_bcd(0x9999), 9999);
    }

    #[test]
    fn up_counter_reloads_the_load_value_after_terminal_count() {
        let mut c = CounterRegisters {
            mode: 0x0128,
            load: 100,
            count: 65534,
            armed: true,
            ..Default::default()
        };
        c.advance(1);
        assert_eq!(c.count, 65535);
        c.advance(1);
        assert_eq!(c.count, 100);
        c.advance(65436 * 3 + 7);
        assert_eq!(c.count, 107);
    }

    #[test]
    fn a_once_counter_stops_at_terminal_count() {
        let mut c = CounterRegisters {
            mode: 0x0108,
            load: 0,
            count: 65530,
            armed: true,
            ..Default::default()
        };
        c.advance(10);
        assert_eq!((c.count, c.armed), (0, false));
    }

    #[test]
    fn down_counter_counts_down_and_reloads() {
        let mut c = CounterRegisters {
            mode: 0x0120,
            load: 9,
            count: 2,
            armed: true,
            ..Default::default()
        };
        c.advance(2);
        assert_eq!(c.count, 0);
        c.advance(1);
        assert_eq!(c.count, 9);
    }

    #[test]
    fn bcd_up_counter_wraps_at_9999() {
        let mut c = CounterRegisters {
            mode: 0x0138,
            load: 0,
            count: 0x9998,
            armed: true,
            ..Default::default()
        };
        c.advance(3);
        assert_eq!(c.count, 0x0001);
    }

    #[test]
    fn sequencing_walks_mode_load_hold_then_next_counter() {
        let mut chip = Am9513::new();
        chip.write_command(0x01);
        for v in [0x28u8, 0x01, 5, 0, 7, 0, 0x28, 0x02] {
            chip.write_data(v);
        }
        let c1 = chip.counter(1).expect("counter 1");
        assert_eq!((c1.mode, c1.load, c1.hold), (0x0128, 5, 7));
        assert_eq!(chip.counter(2).expect("counter 2").mode, 0x0228);
    }

    #[test]
    fn sequencing_off_keeps_the_pointer() {
        let mut chip = Am9513::new();
        chip.write_command(0x17);
        chip.write_data(0x00);
        chip.write_data(0x40);
        chip.write_command(0x09);
        for v in [1u8, 0, 2, 0] {
            chip.write_data(v);
        }
        assert_eq!(chip.counter(1).expect("counter 1").load, 2);
        assert_eq!(chip.counter(1).expect("counter 1").mode, MODE_AFTER_RESET);
    }

    #[test]
    fn unsupported_sources_do_not_count() {
        let mut chip = Am9513::new();
        chip.write_command(0x61);
        chip.pulse_source(1, 10);
        assert_eq!(chip.counter(1).expect("counter 1").count, 0);
    }

    #[test]
    fn status_shows_the_byte_pointer_and_toggle_outputs() {
        let mut chip = Am9513::new();
        chip.write_command(0xEA);
        chip.write_command(0x09);
        chip.write_data(1);
        assert_eq!(chip.read_status(), 0b101);
    }
}
