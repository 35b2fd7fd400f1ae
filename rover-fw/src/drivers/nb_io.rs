//! Blocking helpers over the non-blocking (`nb`) serial traits, with deadlines.
//!
//! embedded-hal-nb reads return `WouldBlock` while no byte is waiting. The drivers
//! never spin on that: they wait one poll interval through the injected `DelayNs`
//! and count the waiting against a budget, so every read has a deadline and a
//! silent device becomes a timeout error instead of a hang. Time spent inside the
//! bus itself is not counted, so a real timeout is never shorter than configured.
//! Nor is time spent while bytes keep arriving: a line that never falls quiet
//! (noise, another device) never spends the budget, so every loop that reads
//! until it finds something also caps the bytes it takes.

use embedded_hal::delay::DelayNs;
use embedded_hal_nb::serial::{Read, Write};

/// A waiting budget counted in poll intervals of an injected delay.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Deadline {
    remaining_us: u32,
    spent_us: u32,
    poll_us: u32,
}

impl Deadline {
    /// A budget of `timeout_us`, spent `poll_us` at a time (at least 1 µs).
    pub fn new(timeout_us: u32, poll_us: u32) -> Self {
        Self {
            remaining_us: timeout_us,
            spent_us: 0,
            poll_us: poll_us.max(1),
        }
    }

    /// Waits one poll interval; returns `false` once the budget is spent.
    pub fn wait<D: DelayNs>(&mut self, delay: &mut D) -> bool {
        if self.remaining_us == 0 {
            return false;
        }
        let step = self.poll_us.min(self.remaining_us);
        delay.delay_us(step);
        self.remaining_us -= step;
        self.spent_us += step;
        true
    }

    /// The whole budget this deadline started with, µs.
    pub fn budget_us(&self) -> u32 {
        self.remaining_us + self.spent_us
    }

    /// Whether the whole budget has been spent.
    pub fn expired(&self) -> bool {
        self.remaining_us == 0
    }
}

/// Why a blocking read gave up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReadFailure<E> {
    /// Nothing arrived before the deadline.
    Timeout,
    /// The bus itself failed.
    Bus(E),
}

/// Reads one byte, waiting through `delay` until `deadline` runs out.
pub fn read_byte<S, D>(
    serial: &mut S,
    delay: &mut D,
    deadline: &mut Deadline,
) -> Result<u8, ReadFailure<S::Error>>
where
    S: Read<u8>,
    D: DelayNs,
{
    loop {
        match serial.read() {
            Ok(byte) => return Ok(byte),
            Err(nb::Error::Other(e)) => return Err(ReadFailure::Bus(e)),
            Err(nb::Error::WouldBlock) => {
                if !deadline.wait(delay) {
                    return Err(ReadFailure::Timeout);
                }
            }
        }
    }
}

/// Reads exactly `buf.len()` bytes before the deadline.
pub fn read_exact<S, D>(
    serial: &mut S,
    delay: &mut D,
    deadline: &mut Deadline,
    buf: &mut [u8],
) -> Result<(), ReadFailure<S::Error>>
where
    S: Read<u8>,
    D: DelayNs,
{
    for slot in buf.iter_mut() {
        *slot = read_byte(serial, delay, deadline)?;
    }
    Ok(())
}

/// Discards every byte already waiting (at most `limit`), returning how many.
///
/// Bounded so that a device streaming faster than we drain cannot hold us here.
pub fn drain_input<S: Read<u8>>(serial: &mut S, limit: usize) -> Result<usize, S::Error> {
    let mut dropped = 0;
    while dropped < limit {
        match serial.read() {
            Ok(_) => dropped += 1,
            Err(nb::Error::WouldBlock) => break,
            Err(nb::Error::Other(e)) => return Err(e),
        }
    }
    Ok(dropped)
}

/// Writes every byte and flushes, waiting through `delay` while the bus is busy.
pub fn write_all<S, D>(
    serial: &mut S,
    delay: &mut D,
    deadline: &mut Deadline,
    bytes: &[u8],
) -> Result<(), ReadFailure<S::Error>>
where
    S: Write<u8>,
    D: DelayNs,
{
    for &byte in bytes {
        nb_retry(delay, deadline, || serial.write(byte))?;
    }
    nb_retry(delay, deadline, || serial.flush())
}

fn nb_retry<E, D: DelayNs>(
    delay: &mut D,
    deadline: &mut Deadline,
    mut op: impl FnMut() -> nb::Result<(), E>,
) -> Result<(), ReadFailure<E>> {
    loop {
        match op() {
            Ok(()) => return Ok(()),
            Err(nb::Error::Other(e)) => return Err(ReadFailure::Bus(e)),
            Err(nb::Error::WouldBlock) => {
                if !deadline.wait(delay) {
                    return Err(ReadFailure::Timeout);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drivers::mock::{MockDelay, MockSerial};

    #[test]
    fn a_silent_line_times_out_after_the_budget_is_spent() {
        let mut serial = MockSerial::default();
        let mut delay = MockDelay::default();
        let mut deadline = Deadline::new(5_000, 1_000);
        let got = read_byte(&mut serial, &mut delay, &mut deadline);
        assert_eq!(got, Err(ReadFailure::Timeout));
        assert_eq!(delay.total_us(), 5_000);
    }

    #[test]
    fn waiting_bytes_are_read_without_any_delay() {
        let mut serial = MockSerial::with_input(&[1, 2, 3]);
        let mut delay = MockDelay::default();
        let mut buf = [0u8; 3];
        let mut deadline = Deadline::new(1_000, 100);
        read_exact(&mut serial, &mut delay, &mut deadline, &mut buf).unwrap();
        assert_eq!(buf, [1, 2, 3]);
        assert_eq!(delay.total_us(), 0);
    }

    #[test]
    fn draining_stops_at_its_limit_when_the_input_keeps_coming() {
        let mut serial = MockSerial::with_input(&[0; 100]);
        assert_eq!(drain_input(&mut serial, 40).unwrap(), 40);
        assert_eq!(drain_input(&mut serial, 400).unwrap(), 60);
    }
}
