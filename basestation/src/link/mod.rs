//! The agent link on the base station (`spec/protocol.md`): an async connection type
//! over TCP sockets and serial radios around protocol's link core, the first-frame
//! handshake, and the server that registers agents and moves their messages to and
//! from the executive.

mod connection;
mod handshake;
mod server;

pub use connection::{Connection, LinkError, link_core};
pub use handshake::{
    Greeting, HandshakeError, MAX_HANDSHAKE_BYTES, Resume, parse_greeting, read_greeting,
    read_greeting_or_resume,
};
pub use server::{EXECUTIVE_ID, LinkEvent, LinkServer, OUTBOX_LEN, Refused};
