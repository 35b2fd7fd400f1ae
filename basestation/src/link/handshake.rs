//! The first frame on a new link: which framing it speaks and which agent it is from.
//!
//! The framing is told by the first two bytes: a text header starts with two ASCII
//! digits, while a binary frame's second byte is always the protocol version (0x02,
//! the first envelope byte, after the COBS code byte), never a digit. Anything that
//! is neither is refused (`spec/protocol.md`, "Framing"). This only peeks: the frame
//! is decoded again, and its signature checked, by the connection's link core once
//! the agent's key is known.

use std::time::Duration;

use protocol::frame;
use protocol::text::{HEADER_LEN, TextDecoder, parse_header};
use protocol::{DropReason, Framing, Hello, PROTOCOL_VERSION, ToExecutive};
use tokio::io::{AsyncRead, AsyncReadExt};

/// Longest handshake accepted before the link is refused.
pub const MAX_HANDSHAKE_BYTES: usize = 4096;

/// Why a link was refused before its first frame named an agent.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum HandshakeError {
    /// Nothing whole arrived in time.
    #[error("no Hello within {:.1} s", .0.as_secs_f64())]
    Timeout(Duration),
    /// The peer sent this much without a first frame.
    #[error("no Hello in the first {MAX_HANDSHAKE_BYTES} bytes")]
    TooLong,
    /// The peer closed the link first.
    #[error("closed before saying Hello")]
    Closed,
    /// The stream failed.
    #[error("read failed before Hello: {0}")]
    Io(#[from] std::io::Error),
    /// The first bytes are of no framing this base station speaks.
    #[error(
        "starts with neither a binary frame of protocol version {PROTOCOL_VERSION} nor a text header"
    )]
    UnknownStart,
    /// The first binary frame does not decode.
    #[error("first frame dropped ({0})")]
    FirstFrameDropped(DropReason),
    /// The first text frame has a bad header or does not parse.
    #[error("bad text-framing header or undecodable first message")]
    BadText,
    /// The first message is something else.
    #[error("the first message is not a Hello")]
    NotHello,
    /// The Hello speaks for another sender than the frame's.
    #[error("Hello names \"{hello}\" but the frame is from \"{sender}\"")]
    NameMismatch {
        /// The name in the Hello.
        hello: String,
        /// The envelope's sender.
        sender: String,
    },
}

/// A link's first frame as it arrived.
#[derive(Debug)]
pub struct Greeting {
    /// The framing the agent speaks.
    pub framing: Framing,
    /// The Hello, or the one the mission implies for a radio taken up mid-stream.
    pub hello: Hello,
    /// Whether the first frame is that Hello (false for a radio taken up at another
    /// message).
    pub said_hello: bool,
    /// The bytes from the start of the first frame on, to feed to the connection.
    pub bytes: Vec<u8>,
}

/// The agent a serial radio belongs to, for a link re-opened while the agent goes on
/// talking: it said Hello when the link first came up and will not say it again.
#[derive(Debug, Clone)]
pub struct Resume {
    /// The Hello the mission configuration implies for the radio's agent.
    pub hello: Hello,
    /// Its framing.
    pub framing: Framing,
}

/// Reads from `stream` until a whole first frame is in, within `timeout`.
pub async fn read_greeting<S: AsyncRead + Unpin>(
    stream: &mut S,
    timeout: Duration,
) -> Result<Greeting, HandshakeError> {
    read_greeting_or_resume(stream, timeout, None).await
}

/// As [`read_greeting`]; with `resume`, a link that starts mid-stream (a radio
/// re-opened under a talking agent) is taken up at the first good frame from that
/// agent, skipping the partial frame before it. A Hello still wins when one comes.
pub async fn read_greeting_or_resume<S: AsyncRead + Unpin>(
    stream: &mut S,
    timeout: Duration,
    resume: Option<&Resume>,
) -> Result<Greeting, HandshakeError> {
    let mut bytes = Vec::new();
    let work = async {
        let mut chunk = [0u8; 512];
        loop {
            let parsed = match (parse_greeting(&bytes), resume) {
                (Ok(Some(g)), _) => Some(g),
                (Ok(None), None) => None,
                (Err(e), None) => return Err(e),
                (_, Some(r)) => parse_resume(&bytes, r),
            };
            if let Some(g) = parsed {
                return Ok(g);
            }
            if bytes.len() > MAX_HANDSHAKE_BYTES {
                return Err(HandshakeError::TooLong);
            }
            let n = stream.read(&mut chunk).await?;
            if n == 0 {
                return Err(HandshakeError::Closed);
            }
            bytes.extend_from_slice(&chunk[..n]);
        }
    };
    match tokio::time::timeout(timeout, work).await {
        Ok(r) => r,
        Err(_) => Err(HandshakeError::Timeout(timeout)),
    }
}

/// A greeting when `bytes` holds a whole first frame; `Ok(None)` while more is needed.
pub fn parse_greeting(bytes: &[u8]) -> Result<Option<Greeting>, HandshakeError> {
    if bytes.len() < 2 {
        return Ok(None);
    }
    if bytes[0].is_ascii_digit() && bytes[1].is_ascii_digit() {
        return parse_text(bytes);
    }
    if bytes[1] != PROTOCOL_VERSION && bytes[0] != frame::DELIMITER {
        return Err(HandshakeError::UnknownStart);
    }
    let Some(end) = bytes.iter().position(|&b| b == frame::DELIMITER) else {
        return Ok(None);
    };
    let mut frame_bytes = bytes[..end].to_vec();
    let decoded = frame::decode::<ToExecutive>(&mut frame_bytes)
        .map_err(HandshakeError::FirstFrameDropped)?;
    let ToExecutive::Hello(hello) = decoded.envelope.message else {
        return Err(HandshakeError::NotHello);
    };
    if hello.name != decoded.envelope.sender {
        return Err(HandshakeError::NameMismatch {
            hello: hello.name.to_string(),
            sender: decoded.envelope.sender.to_string(),
        });
    }
    Ok(Some(Greeting {
        framing: Framing::Binary,
        hello,
        said_hello: true,
        bytes: bytes.to_vec(),
    }))
}

/// The first good frame from `r`'s agent in `bytes`, whatever came before it.
fn parse_resume(bytes: &[u8], r: &Resume) -> Option<Greeting> {
    let (start, message) = match r.framing {
        Framing::Binary => first_binary_from(bytes, r)?,
        Framing::Text => first_text(bytes)?,
    };
    let (hello, said_hello) = match message {
        ToExecutive::Hello(h) => (h, true),
        _ => (r.hello.clone(), false),
    };
    Some(Greeting {
        framing: r.framing,
        hello,
        said_hello,
        bytes: bytes[start..].to_vec(),
    })
}

/// Where the first binary frame from `r`'s agent starts, and its message.
fn first_binary_from(bytes: &[u8], r: &Resume) -> Option<(usize, ToExecutive)> {
    let mut start = 0;
    for (end, _) in bytes
        .iter()
        .enumerate()
        .filter(|&(_, &b)| b == frame::DELIMITER)
    {
        let mut frame_bytes = bytes[start..end].to_vec();
        let from = start;
        start = end + 1;
        match frame::decode::<ToExecutive>(&mut frame_bytes) {
            Ok(d) if d.envelope.sender == r.hello.name => return Some((from, d.envelope.message)),
            _ => continue,
        }
    }
    None
}

/// Where the first whole text frame in `bytes` starts, and its message.
fn first_text(bytes: &[u8]) -> Option<(usize, ToExecutive)> {
    let mut decoder: TextDecoder<ToExecutive> = TextDecoder::new();
    let (last, message) = bytes
        .iter()
        .enumerate()
        .find_map(|(i, &b)| decoder.push(b).map(|m| (i, m)))?;
    // The frame is the header whose stated length ends exactly at `last`.
    let end = last + 1;
    let start = (0..=end.checked_sub(HEADER_LEN)?).rev().find(|&p| {
        parse_header(&bytes[p..p + HEADER_LEN]).is_ok_and(|(len, _)| p + HEADER_LEN + len == end)
    })?;
    Some((start, message))
}

fn parse_text(bytes: &[u8]) -> Result<Option<Greeting>, HandshakeError> {
    let mut decoder: TextDecoder<ToExecutive> = TextDecoder::new();
    for (i, &b) in bytes.iter().enumerate() {
        let got = decoder.push(b);
        if decoder.is_hunting() || (i + 1 >= HEADER_LEN && decoder.stats().total() > 0) {
            return Err(HandshakeError::BadText);
        }
        if let Some(m) = got {
            let ToExecutive::Hello(hello) = m else {
                return Err(HandshakeError::NotHello);
            };
            return Ok(Some(Greeting {
                framing: Framing::Text,
                hello,
                said_hello: true,
                bytes: bytes.to_vec(),
            }));
        }
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::frame::Envelope;
    use protocol::{AgentKind, name};

    fn hello() -> ToExecutive {
        ToExecutive::Hello(Hello {
            name: name("rover1").unwrap(),
            kind: AgentKind::Rover,
            competences: Default::default(),
            protocol_version: protocol::PROTOCOL_VERSION,
            nonce: None,
        })
    }

    #[test]
    fn a_binary_hello_is_recognised_and_every_byte_kept() {
        let mut out = [0u8; 600];
        let env = Envelope::new(name("rover1").unwrap(), 0, hello());
        let n = frame::encode(&env, None, &mut out).unwrap();
        let mut bytes = out[..n].to_vec();
        bytes.extend_from_slice(b"xyz");
        let g = parse_greeting(&bytes).unwrap().unwrap();
        assert_eq!(g.framing, Framing::Binary);
        assert_eq!(g.hello.name.as_str(), "rover1");
        assert!(g.said_hello);
        assert_eq!(g.bytes, bytes);
        assert!(parse_greeting(&out[..n - 1]).unwrap().is_none());
    }

    #[test]
    fn a_text_hello_is_recognised() {
        let mut out = [0u8; 600];
        let n = protocol::text::encode(&hello(), &mut out).unwrap();
        let g = parse_greeting(&out[..n]).unwrap().unwrap();
        assert_eq!(g.framing, Framing::Text);
        assert_eq!(g.bytes, &out[..n]);
    }

    #[test]
    fn http_garbage_and_other_versions_are_refused_with_a_reason() {
        assert!(matches!(
            parse_greeting(b"GET / HTTP/1.1\r\n"),
            Err(HandshakeError::UnknownStart)
        ));
        assert!(matches!(
            parse_greeting(b"12x"),
            Err(HandshakeError::BadText)
        ));
        let mut old = Envelope::new(name("rover1").unwrap(), 0, hello());
        old.version = 1;
        let mut out = [0u8; 600];
        let n = frame::encode(&old, None, &mut out).unwrap();
        assert!(matches!(
            parse_greeting(&out[..n]),
            Err(HandshakeError::UnknownStart)
        ));
    }

    fn update_frame(from: &str, x: f32) -> Vec<u8> {
        let mut out = [0u8; 600];
        let update = ToExecutive::Arrived { x, y: 0.0 };
        let env = Envelope::new(name(from).unwrap(), 3, update);
        let n = frame::encode(&env, None, &mut out).unwrap();
        out[..n].to_vec()
    }

    fn resume(framing: Framing) -> Resume {
        let ToExecutive::Hello(hello) = hello() else {
            unreachable!()
        };
        Resume { hello, framing }
    }

    #[tokio::test]
    async fn a_radio_opened_mid_stream_is_taken_up_at_its_agents_first_whole_frame() {
        // The tail of a frame cut by the re-open, a frame from another agent, then
        // the radio's own agent.
        let mut bytes = update_frame("rover1", 1.0)[5..].to_vec();
        bytes.extend(update_frame("rover2", 2.0));
        let own = update_frame("rover1", 3.0);
        bytes.extend(&own);
        bytes.extend_from_slice(b"next");
        assert!(
            parse_greeting(&bytes).is_err(),
            "no Hello: refused without resume"
        );
        let mut stream: &[u8] = &bytes;
        let r = resume(Framing::Binary);
        let g = read_greeting_or_resume(&mut stream, Duration::from_secs(1), Some(&r))
            .await
            .expect("taken up");
        assert_eq!(g.hello.name.as_str(), "rover1");
        assert_eq!(g.framing, Framing::Binary);
        assert!(!g.said_hello);
        assert_eq!(g.bytes, [own, b"next".to_vec()].concat());
    }

    #[tokio::test]
    async fn a_text_radio_is_taken_up_from_the_header_of_its_first_whole_frame() {
        let mut out = [0u8; 600];
        let n = protocol::text::encode(&ToExecutive::Arrived { x: 1.0, y: 2.0 }, &mut out).unwrap();
        let mut bytes = b"2.000 -1.5".to_vec();
        bytes.extend_from_slice(&out[..n]);
        let g = parse_resume(&bytes, &resume(Framing::Text)).expect("taken up");
        assert_eq!(g.bytes, &out[..n]);
    }

    #[tokio::test]
    async fn a_radio_carrying_only_another_agent_is_not_taken_up() {
        let bytes = update_frame("rover2", 2.0);
        let mut stream: &[u8] = &bytes;
        let r = resume(Framing::Binary);
        let got = read_greeting_or_resume(&mut stream, Duration::from_secs(1), Some(&r)).await;
        assert!(got.is_err(), "{got:?}");
    }
}
