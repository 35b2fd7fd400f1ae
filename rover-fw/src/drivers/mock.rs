//! In-memory buses for host tests and dry runs: a serial line, a delay and a
//! port-I/O bus that record what the driver did and answer from a script.

use std::collections::VecDeque;

use embedded_hal::delay::DelayNs;
use embedded_hal_nb::serial::{ErrorKind, ErrorType, Read, Write};

use super::counter::PortIo;

/// What a mock bus fails with when told to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MockError;

impl embedded_hal_nb::serial::Error for MockError {
    fn kind(&self) -> ErrorKind {
        ErrorKind::Other
    }
}

impl core::fmt::Display for MockError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("mock bus failure")
    }
}

/// A function that answers the bytes written between two flushes.
pub type Responder = Box<dyn FnMut(&[u8]) -> Vec<u8> + Send>;

/// A serial line in memory: `input` is what the device has sent, `written` is
/// everything the driver wrote, and an optional responder answers each flush.
#[derive(Default)]
pub struct MockSerial {
    /// Bytes waiting to be read by the driver.
    pub input: VecDeque<u8>,
    /// Every byte the driver wrote, in order.
    pub written: Vec<u8>,
    /// Bytes written since the last flush.
    pending: Vec<u8>,
    responder: Option<Responder>,
    /// When set, the next read or write fails with [`MockError`].
    pub fail_next: bool,
    /// When set to n, n more bytes are written and then one write fails with
    /// [`MockError`]: a line cut part-way, as an unplugged cable cuts it.
    pub fail_write_after: Option<usize>,
    /// Every baud rate the driver switched the line to.
    pub bauds: Vec<u32>,
}

impl MockSerial {
    /// A line with `bytes` already waiting to be read.
    pub fn with_input(bytes: &[u8]) -> Self {
        Self {
            input: bytes.iter().copied().collect(),
            ..Self::default()
        }
    }

    /// A line whose device answers every flushed write with `responder(written)`.
    pub fn with_responder(responder: impl FnMut(&[u8]) -> Vec<u8> + Send + 'static) -> Self {
        Self {
            responder: Some(Box::new(responder)),
            ..Self::default()
        }
    }

    /// Queues bytes as if the device had sent them.
    pub fn push_input(&mut self, bytes: &[u8]) {
        self.input.extend(bytes.iter().copied());
    }
}

impl ErrorType for MockSerial {
    type Error = MockError;
}

impl Read<u8> for MockSerial {
    fn read(&mut self) -> nb::Result<u8, MockError> {
        if core::mem::take(&mut self.fail_next) {
            return Err(nb::Error::Other(MockError));
        }
        self.input.pop_front().ok_or(nb::Error::WouldBlock)
    }
}

impl Write<u8> for MockSerial {
    fn write(&mut self, word: u8) -> nb::Result<(), MockError> {
        if core::mem::take(&mut self.fail_next) {
            return Err(nb::Error::Other(MockError));
        }
        match self.fail_write_after {
            Some(0) => {
                self.fail_write_after = None;
                self.pending.clear();
                return Err(nb::Error::Other(MockError));
            }
            Some(n) => self.fail_write_after = Some(n - 1),
            None => {}
        }
        self.written.push(word);
        self.pending.push(word);
        Ok(())
    }

    fn flush(&mut self) -> nb::Result<(), MockError> {
        let pending = core::mem::take(&mut self.pending);
        if let Some(responder) = self.responder.as_mut() {
            let reply = responder(&pending);
            self.input.extend(reply);
        }
        Ok(())
    }
}

impl crate::drivers::serial::BaudRate for MockSerial {
    fn set_baud(&mut self, baud: u32) -> Result<(), MockError> {
        self.bauds.push(baud);
        Ok(())
    }
}

/// A delay that only adds up how long it was asked to wait.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct MockDelay {
    total_ns: u64,
}

impl MockDelay {
    /// Total time waited, microseconds.
    pub fn total_us(&self) -> u64 {
        self.total_ns / 1_000
    }
}

impl DelayNs for MockDelay {
    fn delay_ns(&mut self, ns: u32) {
        self.total_ns += u64::from(ns);
    }
}

/// One access a driver made to a [`MockPorts`] bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PortAccess {
    /// A byte written to a port.
    Write(u16, u8),
    /// A byte read from a port.
    Read(u16),
}

/// A port-I/O bus in memory: records every access and answers reads from a queue
/// (0xFF, what an undecoded ISA port reads as, once the queue is empty).
#[derive(Debug, Default, Clone)]
pub struct MockPorts {
    /// Every access, in order.
    pub log: Vec<PortAccess>,
    /// Values the next reads return.
    pub reads: VecDeque<u8>,
}

impl PortIo for MockPorts {
    type Error = MockError;

    fn read(&mut self, port: u16) -> Result<u8, MockError> {
        self.log.push(PortAccess::Read(port));
        Ok(self.reads.pop_front().unwrap_or(0xFF))
    }

    fn write(&mut self, port: u16, value: u8) -> Result<(), MockError> {
        self.log.push(PortAccess::Write(port, value));
        Ok(())
    }
}
