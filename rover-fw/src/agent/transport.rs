//! The byte transports to the base station: TCP (Wi-Fi) and a serial radio modem,
//! both behind protocol's [`Transport`] (whole frames out, whatever has arrived in,
//! never blocking on a read).

use std::io::{self, Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use protocol::transport::Transport;
use serialport::SerialPort as _;

use super::link::Connector;

/// How long one frame may take to go out before the link counts as failed.
const SEND_TIMEOUT: Duration = Duration::from_secs(1);
/// How long one connection attempt to one address may take.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(2);

/// A TCP connection to the base station.
pub struct TcpTransport {
    stream: TcpStream,
}

impl Transport for TcpTransport {
    type Error = io::Error;

    fn send_frame(&mut self, frame: &[u8]) -> Result<(), io::Error> {
        write_within(&mut self.stream, frame, SEND_TIMEOUT)
    }

    fn recv(&mut self, buf: &mut [u8]) -> Result<usize, io::Error> {
        match self.stream.read(buf) {
            Ok(0) => Err(io::Error::new(
                io::ErrorKind::ConnectionAborted,
                "the base station closed the connection",
            )),
            Ok(n) => Ok(n),
            Err(e) if retryable(&e) => Ok(0),
            Err(e) => Err(e),
        }
    }
}

/// Writes all of `bytes` to a non-blocking writer within `limit`.
fn write_within(out: &mut impl Write, mut bytes: &[u8], limit: Duration) -> io::Result<()> {
    let deadline = Instant::now() + limit;
    while !bytes.is_empty() {
        match out.write(bytes) {
            Ok(0) => {
                return Err(io::Error::new(
                    io::ErrorKind::WriteZero,
                    "link write took nothing",
                ));
            }
            Ok(n) => bytes = &bytes[n..],
            Err(e) if retryable(&e) => {
                if Instant::now() >= deadline {
                    return Err(io::Error::new(
                        io::ErrorKind::TimedOut,
                        format!("a frame did not go out within {} ms", limit.as_millis()),
                    ));
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

fn retryable(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
    )
}

/// Dials the base station over TCP.
#[derive(Debug, Clone)]
pub struct TcpConnector {
    host: String,
    port: u16,
}

impl TcpConnector {
    /// Dials `host:port`.
    pub fn new(host: String, port: u16) -> Self {
        Self { host, port }
    }
}

impl Connector for TcpConnector {
    type Transport = TcpTransport;

    fn connect(&mut self) -> Result<TcpTransport, String> {
        let addresses = (self.host.as_str(), self.port)
            .to_socket_addrs()
            .map_err(|e| format!("cannot resolve {}: {e}", self.host))?;
        let mut last = format!("{} resolves to no address", self.host);
        for address in addresses {
            match TcpStream::connect_timeout(&address, CONNECT_TIMEOUT) {
                Ok(stream) => {
                    stream
                        .set_nodelay(true)
                        .and_then(|()| stream.set_nonblocking(true))
                        .map_err(|e| format!("cannot set up the connection to {address}: {e}"))?;
                    return Ok(TcpTransport { stream });
                }
                Err(e) => last = format!("cannot connect to {address}: {e}"),
            }
        }
        Err(last)
    }

    fn is_connection(&self) -> bool {
        true
    }

    fn describe(&self) -> String {
        format!("tcp {}:{}", self.host, self.port)
    }
}

/// A serial radio modem.
pub struct RadioTransport {
    port: serialport::TTYPort,
}

impl Transport for RadioTransport {
    type Error = io::Error;

    fn send_frame(&mut self, frame: &[u8]) -> Result<(), io::Error> {
        // The port's one timeout serves reads and writes: writes may wait, reads never.
        self.port
            .set_timeout(SEND_TIMEOUT)
            .map_err(io::Error::from)?;
        let result = self.port.write_all(frame);
        let _ = self.port.set_timeout(Duration::ZERO);
        result
    }

    fn recv(&mut self, buf: &mut [u8]) -> Result<usize, io::Error> {
        match self.port.read(buf) {
            Ok(n) => Ok(n),
            Err(e) if retryable(&e) => Ok(0),
            Err(e) => Err(e),
        }
    }
}

/// Opens the serial radio (again after it failed: a USB radio replugged).
#[derive(Debug, Clone)]
pub struct RadioConnector {
    path: PathBuf,
    baud: u32,
}

impl RadioConnector {
    /// The radio at `path`, `baud` 8N1.
    pub fn new(path: PathBuf, baud: u32) -> Self {
        Self { path, baud }
    }
}

impl Connector for RadioConnector {
    type Transport = RadioTransport;

    fn connect(&mut self) -> Result<RadioTransport, String> {
        let port = serialport::new(self.path.to_string_lossy(), self.baud)
            .timeout(Duration::ZERO)
            .open_native()
            .map_err(|e| format!("cannot open the radio {}: {e}", self.path.display()))?;
        Ok(RadioTransport { port })
    }

    fn is_connection(&self) -> bool {
        false
    }

    fn describe(&self) -> String {
        format!("serial {} at {} baud", self.path.display(), self.baud)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::TcpListener;

    #[test]
    fn a_tcp_transport_sends_whole_frames_and_reads_without_blocking() {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
        let port = listener.local_addr().expect("addr").port();
        let mut connector = TcpConnector::new("127.0.0.1".into(), port);
        let mut transport = connector.connect().expect("connects");
        let (mut peer, _) = listener.accept().expect("accept");
        let mut buf = [0u8; 16];
        assert_eq!(transport.recv(&mut buf).expect("nothing yet"), 0);
        transport.send_frame(b"frame\0").expect("sent");
        let mut got = [0u8; 6];
        peer.read_exact(&mut got).expect("read");
        assert_eq!(&got, b"frame\0");
        peer.write_all(b"abc").expect("write");
        drop(peer);
        let mut seen = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(2);
        let closed = loop {
            match transport.recv(&mut buf) {
                Ok(n) => seen.extend_from_slice(&buf[..n]),
                Err(e) => break e,
            }
            assert!(Instant::now() < deadline, "no end of stream");
        };
        assert_eq!(seen, b"abc");
        assert!(closed.to_string().contains("closed"), "{closed}");
    }

    #[test]
    fn a_refused_connection_is_an_error_naming_the_address() {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
        let port = listener.local_addr().expect("addr").port();
        drop(listener);
        let err = TcpConnector::new("127.0.0.1".into(), port)
            .connect()
            .err()
            .expect("refused");
        assert!(err.contains(&format!("127.0.0.1:{port}")), "{err}");
    }
}
