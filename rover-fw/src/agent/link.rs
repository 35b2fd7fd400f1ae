//! The rover's end of the agent link: protocol's link core through its blocking
//! wrapper ([`protocol::Link`]), with the connection kept up.
//!
//! - It dials the base station (a [`Connector`]: TCP, a serial radio, or an
//!   in-memory pair in tests), says Hello with a fresh nonce and, on a signed link,
//!   waits for the Welcome that opens the session (spec/protocol.md, "Sessions");
//!   nothing else is sent before it.
//! - A signed link that gets no Welcome says Hello again every `retry`. A serial
//!   radio, where nothing is accepted or closed, says Hello again whenever it has
//!   heard nothing valid for the link timeout, or frames of a session it does not
//!   know keep arriving. A TCP link silent for `silent_reconnect` is closed and
//!   dialled again: a half-open connection never recovers by itself.
//! - A transport that fails closes the link; it is dialled again after `retry`.

use std::time::Duration;

use protocol::session::fresh_nonce;
use protocol::{DropReason, Framing, Hello, Link, LinkCore, Name, ToAgent, ToExecutive};
use protocol::{Key, Signer, Verifier};

/// What a connector hands the link: a byte transport whose errors can be shown.
pub trait AgentTransport: protocol::transport::Transport<Error = Self::Failure> + Send {
    /// The transport's error.
    type Failure: std::fmt::Display;
}

impl<T> AgentTransport for T
where
    T: protocol::transport::Transport + Send,
    T::Error: std::fmt::Display,
{
    type Failure = T::Error;
}

/// Opens the transport to the base station.
pub trait Connector: Send {
    /// The transport it opens.
    type Transport: AgentTransport;

    /// Opens it; a failure is retried later.
    fn connect(&mut self) -> Result<Self::Transport, String>;

    /// Whether the transport is a connection the peer accepts and closes (TCP), as
    /// opposed to a line that is always there (a serial radio).
    fn is_connection(&self) -> bool;

    /// Where it connects, for the log.
    fn describe(&self) -> String;
}

/// The link's timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkTiming {
    /// The executive's silence that counts as a lost link.
    pub link_timeout: Duration,
    /// Wait between connection attempts and between unanswered Hellos.
    pub retry: Duration,
    /// A connection silent this long is closed and dialled again.
    pub silent_reconnect: Duration,
}

/// Something the log and the mission should know about the link.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkEvent {
    /// Connected, and the Hello sent.
    Connected,
    /// On a signed link: the Welcome opened the session.
    SessionOpen,
    /// The link closed.
    Closed(String),
}

struct Up<T: AgentTransport> {
    link: Link<T, ToExecutive, ToAgent>,
    hello_at: Duration,
    last_rx: Duration,
    bad_signatures: u64,
}

/// The rover's link client.
pub struct LinkClient<C: Connector> {
    connector: C,
    hello: Hello,
    framing: Framing,
    key: Option<Key>,
    timing: LinkTiming,
    up: Option<Up<C::Transport>>,
    retry_at: Duration,
    events: Vec<LinkEvent>,
}

/// Why a message was not sent.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SendError {
    /// No link is up.
    #[error("no link to the base station")]
    Down,
    /// A signed link has no session yet (no Welcome came).
    #[error("no session yet: the executive has not answered the Hello")]
    NoSession,
    /// The transport failed; the link is closed.
    #[error("{0}")]
    Failed(String),
}

impl<C: Connector> LinkClient<C> {
    /// A client that connects through `connector` as `hello.name`, signing and
    /// checking every frame with `key` when one is given (binary framing only).
    pub fn new(
        connector: C,
        hello: Hello,
        framing: Framing,
        key: Option<Key>,
        timing: LinkTiming,
    ) -> Self {
        Self {
            connector,
            hello,
            framing,
            key,
            timing,
            up: None,
            retry_at: Duration::ZERO,
            events: Vec::new(),
        }
    }

    /// Whether messages can be sent now (connected and, when signed, in a session).
    pub fn is_ready(&self) -> bool {
        self.up.as_ref().is_some_and(|up| session_ready(&up.link))
    }

    /// Whether a transport is open.
    pub fn is_connected(&self) -> bool {
        self.up.is_some()
    }

    /// What happened to the link since the last call.
    pub fn take_events(&mut self) -> Vec<LinkEvent> {
        std::mem::take(&mut self.events)
    }

    /// Keeps the link up and returns every message that has arrived whole.
    pub fn poll(&mut self, now: Duration) -> Vec<ToAgent> {
        let mut messages = Vec::new();
        if self.up.is_none() {
            self.try_connect(now);
        }
        let Some(up) = self.up.as_mut() else {
            return messages;
        };
        // A bounded number of polls: a peer that streams cannot keep the agent here.
        for _ in 0..64 {
            match up.link.poll() {
                Ok(Some(received)) => {
                    up.last_rx = now;
                    let opened = matches!(received.message, ToAgent::Welcome { .. })
                        && session_ready(&up.link);
                    if opened {
                        tracing::info!("link: session open");
                        self.events.push(LinkEvent::SessionOpen);
                    }
                    messages.push(received.message);
                }
                Ok(None) => break,
                Err(err) => {
                    let reason = format!("{err}");
                    self.close(now, reason);
                    return messages;
                }
            }
        }
        self.keep_alive(now);
        messages
    }

    /// Sends `message`: only on a link that is up and, when signed, in its session.
    pub fn send(&mut self, now: Duration, message: &ToExecutive) -> Result<(), SendError> {
        let up = self.up.as_mut().ok_or(SendError::Down)?;
        if !session_ready(&up.link) {
            return Err(SendError::NoSession);
        }
        match up.link.send(message) {
            Ok(()) => Ok(()),
            Err(err) => {
                let reason = format!("{err}");
                self.close(now, reason.clone());
                Err(SendError::Failed(reason))
            }
        }
    }

    /// Drop counters of the receiving side, while a link is up.
    pub fn stats(&self) -> Option<protocol::DropStats> {
        self.up.as_ref().map(|up| up.link.stats())
    }

    fn try_connect(&mut self, now: Duration) {
        if now < self.retry_at {
            return;
        }
        self.retry_at = now + self.timing.retry;
        let transport = match self.connector.connect() {
            Ok(transport) => transport,
            Err(reason) => {
                tracing::debug!(to = %self.connector.describe(), %reason, "link: cannot connect yet");
                return;
            }
        };
        let core = match (&self.key, self.framing) {
            (Some(key), Framing::Binary) => LinkCore::binary(
                self.hello.name.clone(),
                Some(Signer::new(key.clone())),
                Some(Verifier::new(key.clone(), true)),
            ),
            (_, framing) => LinkCore::new(self.hello.name.clone(), framing, None, None),
        };
        let mut up = Up {
            link: Link::new(transport, core),
            hello_at: now,
            last_rx: now,
            bad_signatures: 0,
        };
        match say_hello(&mut up.link, &self.hello) {
            Ok(()) => {
                tracing::info!(to = %self.connector.describe(), "link: connected, Hello sent");
                self.events.push(LinkEvent::Connected);
                self.up = Some(up);
            }
            Err(reason) => {
                tracing::warn!(to = %self.connector.describe(), %reason, "link: Hello failed");
            }
        }
    }

    /// Hellos again and reconnects as the module doc says.
    fn keep_alive(&mut self, now: Duration) {
        let is_connection = self.connector.is_connection();
        let Some(up) = self.up.as_mut() else {
            return;
        };
        let silent = now.saturating_sub(up.last_rx);
        if is_connection && silent > self.timing.silent_reconnect {
            let reason = format!("silent for {:.1} s", silent.as_secs_f64());
            self.close(now, reason);
            return;
        }
        let since_hello = now.saturating_sub(up.hello_at);
        let bad = up
            .link
            .stats()
            .count(DropReason::BadSignature)
            .saturating_add(up.link.stats().count(DropReason::Replay));
        let foreign_frames = bad > up.bad_signatures;
        up.bad_signatures = bad;
        let unanswered = up.link.core().is_signed() && !session_ready(&up.link);
        let radio_silent = !is_connection && silent > self.timing.link_timeout;
        let again = since_hello >= self.timing.retry
            && (unanswered || radio_silent || (!is_connection && foreign_frames));
        if again {
            up.hello_at = now;
            tracing::info!(
                unanswered,
                radio_silent,
                foreign_frames,
                "link: saying Hello again"
            );
            if let Err(reason) = say_hello(&mut up.link, &self.hello) {
                self.close(now, reason);
            }
        }
    }

    fn close(&mut self, now: Duration, reason: String) {
        if self.up.take().is_some() {
            tracing::warn!(%reason, "link: closed");
            self.events.push(LinkEvent::Closed(reason));
        }
        self.retry_at = now + self.timing.retry;
    }
}

fn session_ready<T: AgentTransport>(link: &Link<T, ToExecutive, ToAgent>) -> bool {
    !link.core().is_signed() || link.core().session().is_some()
}

/// Sends the Hello with a fresh nonce from the OS generator.
fn say_hello<T: AgentTransport>(
    link: &mut Link<T, ToExecutive, ToAgent>,
    hello: &Hello,
) -> Result<(), String> {
    let nonce = fresh_nonce().map_err(|e| e.to_string())?;
    link.hello(hello, nonce).map_err(|e| format!("{e}"))
}

/// The Hello of this rover.
pub fn rover_hello(name: Name, competences: &[Name]) -> Hello {
    Hello {
        name,
        kind: protocol::AgentKind::Rover,
        competences: competences.iter().take(8).cloned().collect(),
        protocol_version: protocol::PROTOCOL_VERSION,
        nonce: None,
    }
}
