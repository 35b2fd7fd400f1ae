//! The transport under a link, and an in-memory pair for tests.
//!
//! A transport moves bytes: it sends whole encoded frames and receives whatever bytes
//! have arrived, in any chunking, as TCP and serial radios do. [`crate::link::Link`]
//! puts a framing on top.

/// A byte transport: TCP socket, serial radio, or the in-memory pair.
pub trait Transport {
    /// The transport's own error (I/O, peer gone).
    type Error;

    /// Sends one encoded frame, all of it or an error.
    fn send_frame(&mut self, frame: &[u8]) -> Result<(), Self::Error>;

    /// Receives bytes that have arrived, up to `buf.len()`; `Ok(0)` when none has.
    fn recv(&mut self, buf: &mut [u8]) -> Result<usize, Self::Error>;
}

#[cfg(feature = "std")]
pub use memory::{MemoryTransport, PeerClosed, memory_pair};

#[cfg(feature = "std")]
mod memory {
    use std::collections::VecDeque;
    use std::sync::{Arc, Mutex, PoisonError};

    use super::Transport;

    #[derive(Debug, Default)]
    struct Pipe {
        bytes: VecDeque<u8>,
        closed: bool,
    }

    /// The other end of a [`memory_pair`] was dropped and nothing is left to read.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct PeerClosed;

    impl core::fmt::Display for PeerClosed {
        fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
            f.write_str("peer closed the in-memory link")
        }
    }

    impl std::error::Error for PeerClosed {}

    /// One end of an in-memory byte pipe pair.
    #[derive(Debug)]
    pub struct MemoryTransport {
        tx: Arc<Mutex<Pipe>>,
        rx: Arc<Mutex<Pipe>>,
        max_chunk: usize,
    }

    /// Two connected ends: what one sends, the other receives.
    pub fn memory_pair() -> (MemoryTransport, MemoryTransport) {
        let a = Arc::new(Mutex::new(Pipe::default()));
        let b = Arc::new(Mutex::new(Pipe::default()));
        (
            MemoryTransport {
                tx: a.clone(),
                rx: b.clone(),
                max_chunk: usize::MAX,
            },
            MemoryTransport {
                tx: b,
                rx: a,
                max_chunk: usize::MAX,
            },
        )
    }

    impl MemoryTransport {
        /// Hands out at most `n` bytes per `recv`, to exercise partial reads.
        pub fn with_max_chunk(mut self, n: usize) -> Self {
            self.max_chunk = n.max(1);
            self
        }
    }

    impl Transport for MemoryTransport {
        type Error = PeerClosed;

        fn send_frame(&mut self, frame: &[u8]) -> Result<(), PeerClosed> {
            let mut pipe = self.tx.lock().unwrap_or_else(PoisonError::into_inner);
            if pipe.closed {
                return Err(PeerClosed);
            }
            pipe.bytes.extend(frame);
            Ok(())
        }

        fn recv(&mut self, buf: &mut [u8]) -> Result<usize, PeerClosed> {
            let mut pipe = self.rx.lock().unwrap_or_else(PoisonError::into_inner);
            if pipe.bytes.is_empty() && pipe.closed {
                return Err(PeerClosed);
            }
            let n = buf.len().min(self.max_chunk).min(pipe.bytes.len());
            for (slot, byte) in buf.iter_mut().zip(pipe.bytes.drain(..n)) {
                *slot = byte;
            }
            Ok(n)
        }
    }

    impl Drop for MemoryTransport {
        fn drop(&mut self) {
            for pipe in [&self.tx, &self.rx] {
                pipe.lock().unwrap_or_else(PoisonError::into_inner).closed = true;
            }
        }
    }
}
