//! The counter board's port bus on a Unix socket (protocol in `PORTBUS.md`).
//!
//! Each request is 4 bytes `[op, port_hi, port_lo, value]`, op `R` or `W`; each
//! response 2 bytes `[status, value]`: 0 ok, 1 unknown op, 2 port not decoded
//! (value 0xFF, like a floating ISA bus). Requests may be pipelined; several clients
//! may connect; each request is applied atomically against the shared board.

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use rand::Rng;
use serde::Serialize;

use crate::devices::counter::{PortBus, PortError};
use crate::serve::simulator::{Core, Shared, is_retry, remove_stale_socket, spawn_guarded};
use crate::world::faults::Device;

/// Read request.
pub const OP_READ: u8 = b'R';
/// Write request.
pub const OP_WRITE: u8 = b'W';
/// Response status: done.
pub const STATUS_OK: u8 = 0;
/// Response status: the op byte is neither `R` nor `W`.
pub const STATUS_UNKNOWN_OP: u8 = 1;
/// Response status: no register of the board answers at that port.
pub const STATUS_NOT_DECODED: u8 = 2;
/// What a floating ISA data bus reads.
const FLOATING_BUS: u8 = 0xFF;
/// How often blocked threads look at the stop and plug flags.
const CHECK_EVERY: Duration = Duration::from_millis(50);

/// Counters of the port bus.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct CounterStats {
    /// Read requests served.
    pub reads: u64,
    /// Write requests served.
    pub writes: u64,
    /// Requests with an unknown op.
    pub unknown_ops: u64,
    /// Requests to ports the board does not decode.
    pub not_decoded: u64,
    /// Reads corrupted by fault injection.
    pub reads_corrupted: u64,
    /// Reads lost by fault injection (answered 0xFF).
    pub reads_dropped: u64,
    /// Clients that connected.
    pub connections: u64,
}

/// Applies one request to the board and returns the response.
pub(crate) fn handle_request(core: &mut Core, req: [u8; 4]) -> [u8; 2] {
    let port = u16::from_be_bytes([req[1], req[2]]);
    let faults = core.faults[Device::Counter as usize];
    let rng = &mut core.fault_rngs[Device::Counter as usize];
    match req[0] {
        OP_READ => {
            core.counter_stats.reads += 1;
            if faults.silent {
                return [STATUS_OK, FLOATING_BUS];
            }
            match core.counter.read_port(port) {
                Ok(v) => {
                    if faults.drop_rate > 0.0 && rng.random_bool(faults.drop_rate) {
                        core.counter_stats.reads_dropped += 1;
                        return [STATUS_OK, FLOATING_BUS];
                    }
                    if faults.corrupt_rate > 0.0 && rng.random_bool(faults.corrupt_rate) {
                        core.counter_stats.reads_corrupted += 1;
                        return [STATUS_OK, v ^ (1 << rng.random_range(0..8u32))];
                    }
                    [STATUS_OK, v]
                }
                Err(PortError::NotDecoded(_)) => {
                    core.counter_stats.not_decoded += 1;
                    [STATUS_NOT_DECODED, FLOATING_BUS]
                }
            }
        }
        OP_WRITE => {
            core.counter_stats.writes += 1;
            if faults.silent {
                return [STATUS_OK, 0];
            }
            match core.counter.write_port(port, req[3]) {
                Ok(()) => [STATUS_OK, 0],
                Err(PortError::NotDecoded(_)) => {
                    core.counter_stats.not_decoded += 1;
                    [STATUS_NOT_DECODED, FLOATING_BUS]
                }
            }
        }
        _ => {
            core.counter_stats.unknown_ops += 1;
            [STATUS_UNKNOWN_OP, 0]
        }
    }
}

fn plugged(shared: &Shared) -> bool {
    shared.plugged[Device::Counter as usize].load(Ordering::Relaxed)
}

fn serve_client(shared: Arc<Shared>, mut stream: UnixStream) {
    if stream.set_read_timeout(Some(CHECK_EVERY)).is_err()
        || stream.set_write_timeout(Some(CHECK_EVERY)).is_err()
    {
        return;
    }
    let mut buf = [0u8; 4096];
    let mut have = 0usize;
    let mut out = Vec::with_capacity(2048);
    while !shared.stop.load(Ordering::Relaxed) && plugged(&shared) {
        let n = match stream.read(&mut buf[have..]) {
            Ok(0) => return,
            Ok(n) => n,
            Err(e) if is_retry(&e) => {
                continue;
            }
            Err(_) => return,
        };
        have += n;
        let whole = have / 4 * 4;
        {
            let mut core = shared.lock();
            for req in buf[..whole].chunks_exact(4) {
                out.extend_from_slice(&handle_request(&mut core, [req[0], req[1], req[2], req[3]]));
            }
        }
        buf.copy_within(whole..have, 0);
        have -= whole;
        if !send(&shared, &mut stream, &out) {
            return;
        }
        out.clear();
    }
}

/// Writes every byte of `bytes`, giving up when the simulator stops, the board is
/// unplugged or the client is gone: a client that never reads must not hold the
/// thread (and so the simulator's shutdown) forever. Returns whether all was sent.
fn send(shared: &Shared, stream: &mut UnixStream, mut bytes: &[u8]) -> bool {
    while !bytes.is_empty() {
        if shared.stop.load(Ordering::Relaxed) || !plugged(shared) {
            return false;
        }
        match stream.write(bytes) {
            Ok(0) => return false,
            Ok(n) => bytes = &bytes[n..],
            Err(e) if is_retry(&e) => {}
            Err(_) => return false,
        }
    }
    true
}

/// Accepts port-bus clients until the simulator stops; follows unplug / replug by
/// removing and re-creating the socket.
pub(crate) fn serve_port_bus(shared: Arc<Shared>, listener: UnixListener, path: PathBuf) {
    let mut listener = Some(listener);
    let mut clients = Vec::new();
    while !shared.stop.load(Ordering::Relaxed) {
        match (&listener, plugged(&shared)) {
            (Some(_), false) => {
                listener = None;
                crate::serve::pty::remove_if_present(&path);
            }
            (None, true) => {
                remove_stale_socket(&path);
                match UnixListener::bind(&path).and_then(|l| l.set_nonblocking(true).map(|()| l)) {
                    Ok(l) => listener = Some(l),
                    Err(e) => eprintln!("hal-sim: cannot re-create {}: {e}", path.display()),
                }
            }
            _ => {}
        }
        let accepted = listener.as_ref().map(|l| l.accept());
        match accepted {
            Some(Ok((stream, _))) => {
                shared.lock().counter_stats.connections += 1;
                let _ = stream.set_nonblocking(false);
                let s = shared.clone();
                if let Ok(h) = spawn_guarded(&shared, "bus-cli", move || serve_client(s, stream)) {
                    clients.push(h);
                }
            }
            _ => std::thread::sleep(Duration::from_millis(5)),
        }
        clients.retain(|h: &std::thread::JoinHandle<()>| !h.is_finished());
    }
    for h in clients {
        let _ = h.join();
    }
}
