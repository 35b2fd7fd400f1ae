//! Link sessions: replay protection that survives a reboot (`spec/protocol.md`,
//! "Sessions").
//!
//! A signed link opens with the agent's `Hello`, which carries its fresh nonce `na`,
//! and the executive's `Welcome`, which carries `na` back with its own fresh nonce
//! `nb`. The pair `(na, nb)` names the session: every later frame is signed over
//! `na || nb || counter || envelope`, each sender counting from 1 in each session. A
//! frame recorded in one session therefore fails verification in any other, and a
//! rover that reboots with no clock needs no stored counter: its next Hello starts a
//! session of its own.
//!
//! The nonces come from the caller, so this module and the link core stay `no_std`;
//! with the `std` feature [`fresh_nonce`] draws one from the operating system.

use crate::drops::DropReason;

/// Bytes of one nonce.
pub const NONCE_LEN: usize = 16;

/// A 16-byte random number, fresh for each Hello and each Welcome.
pub type Nonce = [u8; NONCE_LEN];

/// The two nonces that name a session.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SessionId {
    /// The agent's nonce, from its Hello.
    pub agent: Nonce,
    /// The executive's nonce, from its Welcome.
    pub executive: Nonce,
}

impl SessionId {
    /// The half-open session a Hello is signed in: the executive's nonce is not known
    /// yet, so it is all zeros there.
    pub const fn opening(agent: Nonce) -> Self {
        Self {
            agent,
            executive: [0; NONCE_LEN],
        }
    }
}

/// One end's state of one session: its id and both directions' counters.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Session {
    id: SessionId,
    sent: u64,
    accepted: u64,
}

impl Session {
    /// A session in which nothing has been sent or accepted yet.
    pub const fn new(id: SessionId) -> Self {
        Self {
            id,
            sent: 0,
            accepted: 0,
        }
    }

    /// The session's nonces.
    pub const fn id(&self) -> SessionId {
        self.id
    }

    /// The counter of the next frame this end sends: 1 for the first, then +1.
    pub fn next_counter(&mut self) -> u64 {
        self.sent = self.sent.saturating_add(1);
        self.sent
    }

    /// Takes the counter of a frame whose tag verified in this session: it must be
    /// newer than the last one accepted.
    pub fn accept(&mut self, counter: u64) -> Result<(), DropReason> {
        if counter <= self.accepted {
            return Err(DropReason::Replay);
        }
        self.accepted = counter;
        Ok(())
    }
}

/// What a message does to the session of its link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Handshake {
    /// An ordinary message, sent inside a session.
    None,
    /// The agent's `Hello`; it carries a nonce on a signed link.
    Hello(Option<Nonce>),
    /// The executive's `Welcome`: the session it opens.
    Welcome(SessionId),
}

/// A message type whose messages may open a session.
pub trait SessionMessage {
    /// What this message does to the session.
    fn handshake(&self) -> Handshake;
}

/// The operating system's random generator could not give a nonce.
#[cfg(feature = "std")]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NonceError(getrandom::Error);

#[cfg(feature = "std")]
impl core::fmt::Display for NonceError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "cannot draw a session nonce from the operating system's random generator: {}",
            self.0
        )
    }
}

#[cfg(feature = "std")]
impl std::error::Error for NonceError {}

/// A fresh nonce from the operating system's random generator.
#[cfg(feature = "std")]
pub fn fresh_nonce() -> Result<Nonce, NonceError> {
    let mut nonce = [0u8; NONCE_LEN];
    getrandom::fill(&mut nonce).map_err(NonceError)?;
    Ok(nonce)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_start_at_one_and_only_newer_ones_are_accepted() {
        let mut s = Session::new(SessionId::opening([1; NONCE_LEN]));
        assert_eq!((s.next_counter(), s.next_counter()), (1, 2));
        assert_eq!(s.accept(1), Ok(()));
        assert_eq!(s.accept(5), Ok(()));
        assert_eq!(s.accept(5), Err(DropReason::Replay));
        assert_eq!(s.accept(3), Err(DropReason::Replay));
        assert_eq!(s.accept(0), Err(DropReason::Replay));
    }

    #[cfg(feature = "std")]
    #[test]
    fn fresh_nonces_differ() {
        let a = fresh_nonce().unwrap();
        let b = fresh_nonce().unwrap();
        assert_ne!(a, b);
    }
}
