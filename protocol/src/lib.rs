//! Messages and framings of the agent link between the base station's executive and
//! the mobile agents (rovers, astronauts), shared by both ends (`spec/protocol.md`).
//!
//! - [`message`]: every message, both directions, as plain serde types.
//! - [`frame`]: the framed binary codec (postcard + CRC-32 + COBS, 0x00-terminated).
//! - [`text`]: the thesis's legacy text framing.
//! - [`signing`]: HMAC-SHA256 frame authentication with replay protection.
//! - [`image`]: image transfer in chunks.
//! - [`transport`] and [`link`]: a byte transport trait and a link end on top of it.
//!
//! `no_std` without the default `std` feature; `std` adds the in-memory transport and
//! the image reassembler.
#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_code)]

pub mod drops;
pub mod frame;
pub mod image;
pub mod link;
pub mod message;
pub mod signing;
pub mod text;
pub mod transport;

pub use drops::{DropReason, DropStats};
pub use frame::{Envelope, FrameDecoder, PROTOCOL_VERSION};
pub use link::{Framing, Link, Received};
pub use message::{
    ActionKind, AgentKind, AstronautStatus, FiniteValues, Hello, HelpType, ImageChunk, Name,
    Outcome, ScheduledAction, ToAgent, ToExecutive, Update, name,
};
pub use signing::{Key, Signer, Verifier};
pub use text::TextDecoder;
