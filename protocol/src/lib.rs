//! Messages and framings of the agent link between the base station's executive and
//! the mobile agents (rovers, astronauts), shared by both ends (`spec/protocol.md`).
//!
//! - [`message`]: every message, both directions, as plain serde types.
//! - [`frame`]: the framed binary codec (postcard + CRC-32 + COBS, 0x00-terminated).
//! - [`text`]: the thesis's legacy text framing.
//! - [`signing`]: HMAC-SHA256 frame authentication.
//! - [`session`]: the Hello/Welcome nonces that bind signatures to one session.
//! - [`image`]: image transfer in chunks.
//! - [`link`]: one end of a link as a sans-io core (bytes in, messages out), used by
//!   both ends, with a blocking wrapper over a [`transport`].
//!
//! `no_std` without the default `std` feature; `std` adds the in-memory transport,
//! the image reassembler and nonces from the OS generator.
#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_code)]

pub mod drops;
pub mod frame;
pub mod image;
pub mod link;
pub mod message;
pub mod session;
pub mod signing;
pub mod text;
pub mod transport;

pub use drops::{DropReason, DropStats};
pub use frame::{Envelope, FrameDecoder, PROTOCOL_VERSION};
pub use link::{Framing, Link, LinkCore, LinkFault, Received};
pub use message::{
    ActionKind, AgentKind, AstronautStatus, FiniteValues, Hello, HelpType, ImageChunk, Name,
    Outcome, ScheduledAction, ToAgent, ToExecutive, Update, name,
};
pub use session::{NONCE_LEN, Nonce, SessionId};
pub use signing::{Key, Signer, Verifier};
pub use text::TextDecoder;
