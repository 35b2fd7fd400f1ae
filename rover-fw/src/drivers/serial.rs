//! Linux serial ports behind embedded-hal-nb's serial traits.
//!
//! A small adapter over `serialport` (default features off, so no libudev):
//! reads never block (no byte waiting is `WouldBlock`, and the driver above waits
//! through its own deadline), writes are buffered until `flush`, and a port that
//! vanished (unplugged USB adapter, simulator restarted) is reopened by path on the
//! next use, so a replugged device works again without restarting the process.

use std::io::{self, Read as _, Write as _};
use std::path::{Path, PathBuf};
use std::time::Duration;

use embedded_hal::delay::DelayNs;
use embedded_hal_nb::serial::{ErrorKind, ErrorType, Read, Write};
use serialport::{SerialPort as _, TTYPort};

/// Bytes fetched from the OS per read call.
const RX_CHUNK: usize = 256;
/// Pending output that triggers a write before `flush`.
const TX_HIGH_WATER: usize = 256;

/// What failed on a serial port.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SerialError {
    /// The port could not be opened.
    #[error("cannot open the serial port: {}", hint(*.0))]
    Open(io::ErrorKind),
    /// A read or write failed; the port is closed and reopened on next use.
    #[error(
        "serial port i/o failed ({0:?}) - the device may have been unplugged; it is reopened on next use"
    )]
    Io(io::ErrorKind),
    /// The port went away and could not be reopened yet.
    #[error("serial port is gone and could not be reopened - check that the device is plugged in")]
    Disconnected,
    /// The port refused a setting (baud rate).
    #[error("serial port refused its settings ({0:?}) - check the baud rate")]
    Settings(io::ErrorKind),
    /// Output did not drain within the write timeout.
    #[error("serial port write timed out - is the line flow-controlled or the device hung?")]
    WriteTimeout,
}

fn hint(kind: io::ErrorKind) -> &'static str {
    match kind {
        io::ErrorKind::NotFound => {
            "no such device - check the path in the config and that the device is plugged in"
        }
        io::ErrorKind::PermissionDenied => "permission denied - add the user to the dialout group",
        io::ErrorKind::ResourceBusy | io::ErrorKind::WouldBlock => {
            "port is busy - another program holds it open"
        }
        _ => "the path is not a usable serial port",
    }
}

impl embedded_hal_nb::serial::Error for SerialError {
    fn kind(&self) -> ErrorKind {
        ErrorKind::Other
    }
}

/// A Linux serial port opened by path.
pub struct SerialPort {
    path: PathBuf,
    baud: u32,
    write_timeout: Duration,
    port: Option<TTYPort>,
    rx: [u8; RX_CHUNK],
    rx_pos: usize,
    rx_len: usize,
    tx: Vec<u8>,
}

impl SerialPort {
    /// Opens `path` at `baud`, 8N1, no flow control.
    pub fn open(path: &Path, baud: u32) -> Result<Self, SerialError> {
        let mut port = Self {
            path: path.to_path_buf(),
            baud,
            write_timeout: Duration::from_millis(500),
            port: None,
            rx: [0; RX_CHUNK],
            rx_pos: 0,
            rx_len: 0,
            tx: Vec::with_capacity(TX_HIGH_WATER),
        };
        port.reopen()?;
        Ok(port)
    }

    /// The path the port was opened by.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The current baud rate.
    pub fn baud(&self) -> u32 {
        self.baud
    }

    /// Whether the port is open right now.
    pub fn is_open(&self) -> bool {
        self.port.is_some()
    }

    /// Closes and opens the port again by path, dropping buffered bytes.
    pub fn reopen(&mut self) -> Result<(), SerialError> {
        self.port = None;
        self.rx_pos = 0;
        self.rx_len = 0;
        self.tx.clear();
        let port = serialport::new(self.path.to_string_lossy(), self.baud)
            .timeout(Duration::ZERO)
            .open_native()
            .map_err(|e| SerialError::Open(open_kind(&e)))?;
        self.port = Some(port);
        Ok(())
    }

    /// Changes the baud rate of the open port (and of later reopens).
    pub fn set_baud_rate(&mut self, baud: u32) -> Result<(), SerialError> {
        self.baud = baud;
        if let Some(port) = self.port.as_mut() {
            port.set_baud_rate(baud)
                .map_err(|e| SerialError::Settings(open_kind(&e)))?;
        }
        Ok(())
    }

    fn port(&mut self) -> Result<&mut TTYPort, SerialError> {
        if self.port.is_none() {
            self.reopen().map_err(|_| SerialError::Disconnected)?;
        }
        self.port.as_mut().ok_or(SerialError::Disconnected)
    }

    fn fail(&mut self, e: &io::Error) -> SerialError {
        self.port = None;
        SerialError::Io(e.kind())
    }

    fn write_out(&mut self) -> Result<(), SerialError> {
        if self.tx.is_empty() {
            return Ok(());
        }
        let timeout = self.write_timeout;
        let pending = core::mem::take(&mut self.tx);
        let port = self.port()?;
        // The port's one timeout serves reads and writes: writes may wait, reads never.
        port.set_timeout(timeout)
            .map_err(|e| SerialError::Settings(open_kind(&e)))?;
        let result = port.write_all(&pending);
        let _ = port.set_timeout(Duration::ZERO);
        self.tx = pending;
        self.tx.clear();
        match result {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == io::ErrorKind::TimedOut => Err(SerialError::WriteTimeout),
            Err(e) => Err(self.fail(&e)),
        }
    }
}

fn open_kind(e: &serialport::Error) -> io::ErrorKind {
    match e.kind() {
        serialport::ErrorKind::Io(kind) => kind,
        serialport::ErrorKind::NoDevice => io::ErrorKind::NotFound,
        serialport::ErrorKind::InvalidInput => io::ErrorKind::InvalidInput,
        serialport::ErrorKind::Unknown => io::ErrorKind::Other,
    }
}

impl ErrorType for SerialPort {
    type Error = SerialError;
}

impl Read<u8> for SerialPort {
    fn read(&mut self) -> nb::Result<u8, SerialError> {
        if self.rx_pos < self.rx_len {
            let byte = self.rx[self.rx_pos];
            self.rx_pos += 1;
            return Ok(byte);
        }
        let mut chunk = [0u8; RX_CHUNK];
        let port = self.port().map_err(nb::Error::Other)?;
        match port.read(&mut chunk) {
            Ok(0) => Err(nb::Error::WouldBlock),
            Ok(n) => {
                self.rx[..n].copy_from_slice(&chunk[..n]);
                self.rx_pos = 1;
                self.rx_len = n;
                Ok(self.rx[0])
            }
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::TimedOut
                        | io::ErrorKind::Interrupted
                        | io::ErrorKind::WouldBlock
                ) =>
            {
                Err(nb::Error::WouldBlock)
            }
            Err(e) => Err(nb::Error::Other(self.fail(&e))),
        }
    }
}

impl Write<u8> for SerialPort {
    fn write(&mut self, word: u8) -> nb::Result<(), SerialError> {
        self.tx.push(word);
        if self.tx.len() >= TX_HIGH_WATER {
            self.write_out().map_err(nb::Error::Other)?;
        }
        Ok(())
    }

    fn flush(&mut self) -> nb::Result<(), SerialError> {
        // Hands the bytes to the kernel; the drivers pace the line from the baud
        // rate themselves, which also holds on ptys where tcdrain returns at once.
        self.write_out().map_err(nb::Error::Other)
    }
}

/// A bus whose baud rate can change under a driver (the GX1 switches to 115200).
pub trait BaudRate: ErrorType {
    /// Changes the bus to `baud`.
    fn set_baud(&mut self, baud: u32) -> Result<(), Self::Error>;
}

impl BaudRate for SerialPort {
    fn set_baud(&mut self, baud: u32) -> Result<(), SerialError> {
        self.set_baud_rate(baud)
    }
}

/// `DelayNs` through `std::thread::sleep`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StdDelay;

impl DelayNs for StdDelay {
    fn delay_ns(&mut self, ns: u32) {
        std::thread::sleep(Duration::from_nanos(u64::from(ns)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opening_a_missing_port_names_the_path_problem() {
        let err = SerialPort::open(Path::new("/nonexistent/ttyS9"), 9600).err();
        let err = err.expect("a missing port must not open");
        assert_eq!(err, SerialError::Open(io::ErrorKind::NotFound));
        assert!(err.to_string().contains("check the path"), "{err}");
    }
}
