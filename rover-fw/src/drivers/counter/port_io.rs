//! Port I/O for the ISA counter board: the [`PortIo`] trait (embedded-hal has no
//! port bus) and two backends, Linux `/dev/port` and hal-sim's port-bus socket.

use std::fs::{File, OpenOptions};
use std::io::{self, Read as _, Write as _};
use std::os::unix::fs::FileExt;
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Byte-wide access to I/O ports by absolute port number.
pub trait PortIo {
    /// What a failed access reports.
    type Error: core::fmt::Debug;
    /// Reads one byte from `port`.
    fn read(&mut self, port: u16) -> Result<u8, Self::Error>;
    /// Writes one byte to `port`.
    fn write(&mut self, port: u16, value: u8) -> Result<(), Self::Error>;
}

impl<T: PortIo + ?Sized> PortIo for &mut T {
    type Error = T::Error;
    fn read(&mut self, port: u16) -> Result<u8, Self::Error> {
        (**self).read(port)
    }
    fn write(&mut self, port: u16, value: u8) -> Result<(), Self::Error> {
        (**self).write(port, value)
    }
}

/// What failed on a port bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum PortError {
    /// `/dev/port` refused to open for lack of privilege.
    #[error(
        "cannot open /dev/port: permission denied - run as root or grant CAP_SYS_RAWIO (setcap cap_sys_rawio+ep on the binary)"
    )]
    NoPermission,
    /// The port bus could not be opened or connected.
    #[error("cannot open the port bus: {0:?} - check counter.path in the config")]
    Open(io::ErrorKind),
    /// An access failed.
    #[error("port access failed ({0:?}) - the bus connection is reopened on next use")]
    Io(io::ErrorKind),
    /// The port bus answered that nothing decodes this port.
    #[error(
        "port 0x{port:03x} is not decoded by any board - check counter.base against the board's jumpers"
    )]
    NotDecoded {
        /// Absolute port number.
        port: u16,
    },
    /// The port bus did not understand the request.
    #[error(
        "port bus rejected the request (status {status}) - simulator and driver disagree on the protocol"
    )]
    Rejected {
        /// Status byte of the answer.
        status: u8,
    },
}

/// Linux `/dev/port`: pread/pwrite at offset = port number. Needs root or CAP_SYS_RAWIO.
#[derive(Debug)]
pub struct DevPort {
    file: File,
}

/// Where Linux exposes the I/O port space.
pub const DEV_PORT: &str = "/dev/port";

impl DevPort {
    /// Opens `/dev/port` (or another file laid out the same way, for tests).
    pub fn open(path: &Path) -> Result<Self, PortError> {
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .map_err(|e| match e.kind() {
                io::ErrorKind::PermissionDenied => PortError::NoPermission,
                kind => PortError::Open(kind),
            })?;
        Ok(Self { file })
    }
}

impl PortIo for DevPort {
    type Error = PortError;

    fn read(&mut self, port: u16) -> Result<u8, PortError> {
        let mut byte = [0u8; 1];
        // /dev/port turns a one-byte pread at offset p into `inb(p)`.
        match self.file.read_at(&mut byte, u64::from(port)) {
            Ok(1) => Ok(byte[0]),
            Ok(_) => Err(PortError::Io(io::ErrorKind::UnexpectedEof)),
            Err(e) if e.kind() == io::ErrorKind::PermissionDenied => Err(PortError::NoPermission),
            Err(e) => Err(PortError::Io(e.kind())),
        }
    }

    fn write(&mut self, port: u16, value: u8) -> Result<(), PortError> {
        match self.file.write_at(&[value], u64::from(port)) {
            Ok(1) => Ok(()),
            Ok(_) => Err(PortError::Io(io::ErrorKind::WriteZero)),
            Err(e) if e.kind() == io::ErrorKind::PermissionDenied => Err(PortError::NoPermission),
            Err(e) => Err(PortError::Io(e.kind())),
        }
    }
}

/// Request opcode: read a port.
pub const SOCKET_OP_READ: u8 = b'R';
/// Request opcode: write a port.
pub const SOCKET_OP_WRITE: u8 = b'W';
/// Answer status: done.
pub const SOCKET_STATUS_OK: u8 = 0;
/// Answer status: unknown opcode.
pub const SOCKET_STATUS_UNKNOWN_OP: u8 = 1;
/// Answer status: no board decodes the port.
pub const SOCKET_STATUS_NOT_DECODED: u8 = 2;

/// hal-sim's port bus over a Unix stream socket: request `[op, port_hi, port_lo,
/// value]`, answer `[status, value]`. Reconnects by path after a failure.
#[derive(Debug)]
pub struct PortBusSocket {
    path: PathBuf,
    timeout: Duration,
    stream: Option<UnixStream>,
}

impl PortBusSocket {
    /// Connects to the socket at `path`; every access must finish within `timeout`.
    pub fn connect(path: &Path, timeout: Duration) -> Result<Self, PortError> {
        let mut bus = Self {
            path: path.to_path_buf(),
            timeout,
            stream: None,
        };
        bus.stream()?;
        Ok(bus)
    }

    fn stream(&mut self) -> Result<&mut UnixStream, PortError> {
        if self.stream.is_none() {
            let stream = UnixStream::connect(&self.path).map_err(|e| PortError::Open(e.kind()))?;
            let timeout = Some(self.timeout.max(Duration::from_millis(1)));
            stream
                .set_read_timeout(timeout)
                .map_err(|e| PortError::Open(e.kind()))?;
            stream
                .set_write_timeout(timeout)
                .map_err(|e| PortError::Open(e.kind()))?;
            self.stream = Some(stream);
        }
        self.stream
            .as_mut()
            .ok_or(PortError::Open(io::ErrorKind::NotConnected))
    }

    fn exchange(&mut self, op: u8, port: u16, value: u8) -> Result<u8, PortError> {
        let [hi, lo] = port.to_be_bytes();
        let stream = self.stream()?;
        let mut answer = [0u8; 2];
        let result = stream
            .write_all(&[op, hi, lo, value])
            .and_then(|()| stream.read_exact(&mut answer));
        if let Err(e) = result {
            // A half-done exchange leaves the stream out of step: start afresh.
            self.stream = None;
            return Err(PortError::Io(e.kind()));
        }
        match answer[0] {
            SOCKET_STATUS_OK => Ok(answer[1]),
            SOCKET_STATUS_NOT_DECODED => Err(PortError::NotDecoded { port }),
            status => Err(PortError::Rejected { status }),
        }
    }
}

impl PortIo for PortBusSocket {
    type Error = PortError;

    fn read(&mut self, port: u16) -> Result<u8, PortError> {
        self.exchange(SOCKET_OP_READ, port, 0)
    }

    fn write(&mut self, port: u16, value: u8) -> Result<(), PortError> {
        self.exchange(SOCKET_OP_WRITE, port, value).map(drop)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::net::UnixListener;

    #[test]
    fn the_socket_backend_speaks_the_four_byte_request_two_byte_answer_protocol() {
        let dir = std::env::temp_dir().join(format!("portbus-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("counter.sock");
        let _ = std::fs::remove_file(&path);
        let listener = UnixListener::bind(&path).unwrap();
        let server = std::thread::spawn(move || {
            let (mut conn, _) = listener.accept().unwrap();
            let mut seen = Vec::new();
            let mut request = [0u8; 4];
            for answer in [[0u8, 0], [0, 0x2C], [2, 0xFF]] {
                conn.read_exact(&mut request).unwrap();
                seen.push(request);
                conn.write_all(&answer).unwrap();
            }
            seen
        });
        let mut bus = PortBusSocket::connect(&path, Duration::from_secs(2)).unwrap();
        bus.write(0x301, 0xA1).unwrap();
        assert_eq!(bus.read(0x300), Ok(0x2C));
        assert_eq!(bus.read(0x310), Err(PortError::NotDecoded { port: 0x310 }));
        let seen = server.join().unwrap();
        assert_eq!(
            seen,
            [
                [b'W', 0x03, 0x01, 0xA1],
                [b'R', 0x03, 0x00, 0],
                [b'R', 0x03, 0x10, 0]
            ]
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_dev_port_backend_reads_and_writes_at_the_offset_of_the_port_number() {
        // A plain file laid out like /dev/port: byte n is port n.
        let path = std::env::temp_dir().join(format!("devport-test-{}", std::process::id()));
        std::fs::write(&path, vec![0xFFu8; 0x400]).unwrap();
        let mut bus = DevPort::open(&path).unwrap();
        bus.write(0x301, 0xA1).unwrap();
        bus.write(0x300, 0x2C).unwrap();
        assert_eq!(bus.read(0x301), Ok(0xA1));
        assert_eq!(bus.read(0x302), Ok(0xFF));
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[0x300..0x303], &[0x2C, 0xA1, 0xFF]);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn a_refused_dev_port_names_the_missing_privilege() {
        assert!(
            PortError::NoPermission
                .to_string()
                .contains("CAP_SYS_RAWIO")
        );
        assert!(PortError::NoPermission.to_string().contains("root"));
    }

    #[test]
    fn a_silent_port_bus_gives_a_timeout_error_not_a_hang() {
        let dir = std::env::temp_dir().join(format!("portbus-silent-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("counter.sock");
        let _ = std::fs::remove_file(&path);
        let listener = UnixListener::bind(&path).unwrap();
        let mut bus = PortBusSocket::connect(&path, Duration::from_millis(50)).unwrap();
        let (_conn, _) = listener.accept().unwrap();
        let err = bus.read(0x300).unwrap_err();
        assert!(
            matches!(
                err,
                PortError::Io(io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut)
            ),
            "{err:?}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
