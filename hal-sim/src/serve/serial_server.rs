//! Serves one serial device on a pty, paced at its baud rate.
//!
//! A pty carries bytes as fast as they are written, so the server models the wire:
//! a byte written by the host "arrives" one byte time (10 bits at 8N1) after the
//! previous one finished, and only then is it given to the device; the device's
//! replies are written to the master no earlier than their last bit would have left
//! the board. The serial speed the host sets on the pty changes nothing.

use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};
use std::os::fd::AsFd;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use nix::poll::{PollFd, PollFlags, PollTimeout, poll};

use crate::serve::pty::{Pty, remove_if_present, replace_symlink};
use crate::serve::simulator::Shared;
use crate::world::faults::Faults;

/// Bytes the emulator buffers from the host before it stops reading, like a UART
/// driver's transmit buffer filling up.
const RX_BUFFER_LIMIT: usize = 4096;
/// Reply bytes kept while the host does not read before they are thrown away.
const TX_BACKLOG_LIMIT: usize = 4096;
/// Longest sleep of the serving loop when nothing is due.
const IDLE_WAKE: Duration = Duration::from_millis(20);

/// Bytes a device starts sending at `at`, and the baud rate to use after them.
#[derive(Debug, Clone, Default)]
pub(crate) struct TxChunk {
    pub bytes: Vec<u8>,
    pub at: Duration,
    pub baud_after: Option<u32>,
}

/// A device behind a serial line.
pub(crate) trait LineDevice: Send + 'static {
    /// Device name for messages.
    fn name(&self) -> &'static str;
    /// Line rate now.
    fn baud(&self) -> u32;
    /// A byte arrived at `at`.
    fn receive(&mut self, byte: u8, at: Duration, out: &mut Vec<TxChunk>);
    /// Whatever is due at `now` without input.
    fn poll(&mut self, now: Duration, out: &mut Vec<TxChunk>);
    /// When `poll` next has something to do.
    fn next_deadline(&self) -> Option<Duration>;
    /// Faults in force.
    fn faults(&self) -> Faults;
    /// Passes bytes through fault injection, counting what it did.
    fn inject(&mut self, byte: u8) -> Option<u8>;
    /// Counts bytes garbled because the host's line rate differs from the device's.
    fn count_baud_mismatch(&mut self, n: u64);
}

/// What a UART sampling at the wrong rate makes of a byte: bits in the wrong places.
fn garble(b: u8) -> u8 {
    b.rotate_left(3) ^ 0x5A
}

/// The line rate the host set on the slave, read through the master (Linux applies
/// termios requests on a pty master to its slave). `None` if it cannot be read.
fn host_baud(master: &std::fs::File) -> Option<u32> {
    use std::os::fd::AsRawFd;
    let mut t = std::mem::MaybeUninit::<nix::libc::termios2>::zeroed();
    // SAFETY: TCGETS2 writes one `termios2` through the pointer, which points at
    // zeroed storage of exactly that type; the descriptor is the open pty master.
    let r = unsafe { nix::libc::ioctl(master.as_raw_fd(), nix::libc::TCGETS2, t.as_mut_ptr()) };
    // SAFETY: the storage was zero-initialised, and filled by the kernel on success.
    (r == 0).then(|| unsafe { t.assume_init() }.c_ospeed)
}

fn byte_time(baud: u32) -> Duration {
    Duration::from_nanos(10_000_000_000 / u64::from(baud.max(1)))
}

/// The serving loop of one device; runs until the simulator stops.
pub(crate) struct SerialServer<D: LineDevice> {
    pub dev: D,
    pub link: PathBuf,
    pub pty: Option<Pty>,
    pub shared: Arc<Shared>,
    pub plug: usize,
    rx: VecDeque<(u8, Duration)>,
    rx_last: Duration,
    /// Byte, when its stop bit leaves the device, the baud it is sent at.
    tx: VecDeque<(u8, Duration, u32)>,
    enforce_host_baud: bool,
    tx_free: Duration,
    tx_baud: u32,
    chunks: Vec<TxChunk>,
}

impl<D: LineDevice> SerialServer<D> {
    pub fn new(
        dev: D,
        link: PathBuf,
        pty: Pty,
        shared: Arc<Shared>,
        plug: usize,
        enforce_host_baud: bool,
    ) -> Self {
        let tx_baud = dev.baud();
        Self {
            dev,
            link,
            pty: Some(pty),
            shared,
            plug,
            rx: VecDeque::new(),
            rx_last: Duration::ZERO,
            tx: VecDeque::new(),
            enforce_host_baud,
            tx_free: Duration::ZERO,
            tx_baud,
            chunks: Vec::new(),
        }
    }

    pub fn run(mut self) {
        let mut buf = [0u8; 512];
        while !self.shared.stop.load(Ordering::Relaxed) {
            self.follow_plug_state();
            let now = self.shared.now();
            let wake = [
                self.rx.front().map(|r| r.1),
                self.tx.front().map(|t| t.1),
                self.dev.next_deadline(),
            ]
            .into_iter()
            .flatten()
            .fold(now + IDLE_WAKE, Duration::min);
            let readable = self.wait_for_host(wake.saturating_sub(now));
            // Readable but nothing read (a hangup or error condition): do not spin.
            if readable && self.read_host(&mut buf) == 0 {
                std::thread::sleep(Duration::from_millis(1));
            }
            if let Some(pty) = &mut self.pty {
                pty.follow_hosts();
            }
            let now = self.shared.now();
            self.deliver(now);
            self.write_due(now);
        }
        remove_if_present(&self.link);
    }

    /// Sleeps up to `wait`, waking early when the host writes (unless the receive
    /// buffer is full) or opens or closes the port; returns whether the master is
    /// readable.
    fn wait_for_host(&self, wait: Duration) -> bool {
        let Some(pty) = &self.pty else {
            std::thread::sleep(wait);
            return false;
        };
        let listen = self.rx.len() < RX_BUFFER_LIMIT;
        let master_events = if listen {
            PollFlags::POLLIN
        } else {
            PollFlags::empty()
        };
        let mut fds = vec![PollFd::new(pty.master.as_fd(), master_events)];
        fds.extend(
            pty.host_watch_fd()
                .map(|fd| PollFd::new(fd, PollFlags::POLLIN)),
        );
        let ms = wait.as_micros().div_ceil(1000).min(u128::from(u16::MAX)) as u16;
        if poll(&mut fds, PollTimeout::from(ms)).is_err() {
            return false;
        }
        listen && fds[0].revents().is_some_and(|r| !r.is_empty())
    }

    fn follow_plug_state(&mut self) {
        let plugged = self.shared.plugged[self.plug].load(Ordering::Relaxed);
        if !plugged && self.pty.is_some() {
            // Unplugged: the link disappears and the host's open port sees a hangup.
            self.pty = None;
            remove_if_present(&self.link);
            self.rx.clear();
            self.tx.clear();
        } else if plugged && self.pty.is_none() {
            match Pty::open_raw(self.dev.name()) {
                Ok(pty) => match replace_symlink(&pty.slave_path, &self.link) {
                    Ok(()) => self.pty = Some(pty),
                    Err(e) => eprintln!("hal-sim: cannot relink {}: {e}", self.link.display()),
                },
                Err(e) => eprintln!("hal-sim: {e}"),
            }
        }
    }

    /// Reads what the host wrote; returns how many bytes.
    fn read_host(&mut self, buf: &mut [u8]) -> usize {
        let Some(pty) = &mut self.pty else { return 0 };
        let n = match pty.master.read(buf) {
            Ok(n) => n,
            Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::Interrupted => 0,
            Err(_) => 0,
        };
        let now = self.shared.now();
        let silent = self.dev.faults().silent;
        let baud = self.dev.baud();
        let mismatch =
            n > 0 && self.enforce_host_baud && host_baud(&pty.master).is_some_and(|h| h != baud);
        if mismatch {
            self.dev.count_baud_mismatch(n as u64);
        }
        for &b in &buf[..n] {
            // The byte's bits take one byte time on the wire after the previous one.
            // Timed from this read, so a late wake-up delays it (the SV203's gap
            // slack, `sv203.gap_slack_ms`, allows for that).
            let arrival = now.max(self.rx_last) + byte_time(baud);
            self.rx_last = arrival;
            if silent {
                continue;
            }
            let b = if mismatch { garble(b) } else { b };
            if let Some(b) = self.dev.inject(b) {
                self.rx.push_back((b, arrival));
            }
        }
        n
    }

    fn deliver(&mut self, now: Duration) {
        let mut chunks = std::mem::take(&mut self.chunks);
        while let Some(&(b, at)) = self.rx.front().filter(|r| r.1 <= now) {
            self.rx.pop_front();
            self.dev.receive(b, at, &mut chunks);
        }
        self.dev.poll(now, &mut chunks);
        let silent = self.dev.faults().silent;
        for chunk in chunks.drain(..) {
            for &b in &chunk.bytes {
                let done = chunk
                    .at
                    .max(self.tx_free)
                    .max(now.saturating_sub(byte_time(self.tx_baud)))
                    + byte_time(self.tx_baud);
                self.tx_free = done;
                if silent {
                    continue;
                }
                if let Some(b) = self.dev.inject(b) {
                    self.tx.push_back((b, done, self.tx_baud));
                }
            }
            if let Some(baud) = chunk.baud_after {
                self.tx_baud = baud;
            }
        }
        self.chunks = chunks;
    }

    fn write_due(&mut self, now: Duration) {
        let Some(pty) = &mut self.pty else {
            self.tx.clear();
            return;
        };
        let due = self.tx.iter().take_while(|t| t.1 <= now).count();
        if due == 0 {
            return;
        }
        if !pty.host_open() {
            // Nobody has the port open: the bytes leave the device and are lost.
            self.tx.drain(..due);
            return;
        }
        let host = if self.enforce_host_baud {
            host_baud(&pty.master)
        } else {
            None
        };
        let mut garbled = 0;
        let bytes: Vec<u8> = self
            .tx
            .iter()
            .take(due)
            .map(|&(b, _, baud)| {
                if host.is_some_and(|h| h != baud) {
                    garbled += 1;
                    garble(b)
                } else {
                    b
                }
            })
            .collect();
        if garbled > 0 {
            self.dev.count_baud_mismatch(garbled);
        }
        match pty.master.write(&bytes) {
            Ok(n) => {
                self.tx.drain(..n);
            }
            // Nobody reads and the pty buffer is full: keep a little, as a UART would
            // lose what overflows.
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                if due > TX_BACKLOG_LIMIT {
                    self.tx.drain(..due);
                }
            }
            Err(e) => eprintln!("hal-sim: {} write failed: {e}", self.dev.name()),
        }
    }
}
