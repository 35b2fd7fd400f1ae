//! The first frame on a new link: which framing it speaks and which agent says Hello.
//!
//! The framing is told by the first two bytes: a text header starts with two ASCII
//! digits, while a binary frame's second byte is always the protocol version (0x01,
//! the first envelope byte, after the COBS code byte), never a digit. Anything that
//! is neither is refused (`spec/protocol.md`, "Framing").

use std::time::Duration;

use protocol::frame::{self, Envelope};
use protocol::text::{HEADER_LEN, TextDecoder};
use protocol::{DropReason, Framing, Hello, ToExecutive};
use tokio::io::{AsyncRead, AsyncReadExt};

use super::connection::SharedVerifier;

/// Longest handshake accepted before the link is refused.
pub const MAX_HANDSHAKE_BYTES: usize = 4096;

/// A Hello as it arrived, with what came after it on the stream.
#[derive(Debug)]
pub struct Greeting {
    /// The framing the agent speaks.
    pub framing: Framing,
    /// The Hello.
    pub hello: Hello,
    /// The binary frame of the Hello (delimiter excluded), to verify once the agent's
    /// key is known.
    pub frame: Option<Vec<u8>>,
    /// Bytes after the Hello frame, to feed to the connection.
    pub rest: Vec<u8>,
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
) -> Result<Greeting, String> {
    read_greeting_or_resume(stream, timeout, None).await
}

/// As [`read_greeting`]; with `resume`, a link that starts mid-stream (a radio
/// re-opened under a talking agent) is taken up at the first good frame from that
/// agent, skipping the partial frame before it. A Hello still wins when one comes.
pub async fn read_greeting_or_resume<S: AsyncRead + Unpin>(
    stream: &mut S,
    timeout: Duration,
    resume: Option<&Resume>,
) -> Result<Greeting, String> {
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
                return Err(format!("no Hello in the first {MAX_HANDSHAKE_BYTES} bytes"));
            }
            let n = stream
                .read(&mut chunk)
                .await
                .map_err(|e| format!("read failed before Hello: {e}"))?;
            if n == 0 {
                return Err("closed before saying Hello".into());
            }
            bytes.extend_from_slice(&chunk[..n]);
        }
    };
    match tokio::time::timeout(timeout, work).await {
        Ok(r) => r,
        Err(_) => Err(format!("no Hello within {:.1} s", timeout.as_secs_f64())),
    }
}

/// A greeting when `bytes` holds a whole first frame; `Ok(None)` while more is needed.
pub fn parse_greeting(bytes: &[u8]) -> Result<Option<Greeting>, String> {
    if bytes.len() < 2 {
        return Ok(None);
    }
    if bytes[0].is_ascii_digit() && bytes[1].is_ascii_digit() {
        return parse_text(bytes);
    }
    if bytes[1] != protocol::PROTOCOL_VERSION && bytes[0] != frame::DELIMITER {
        return Err(
            "starts with neither a binary frame of this protocol version nor a text header".into(),
        );
    }
    let Some(end) = bytes.iter().position(|&b| b == frame::DELIMITER) else {
        return Ok(None);
    };
    let mut frame_bytes = bytes[..end].to_vec();
    let raw = frame_bytes.clone();
    let envelope: Envelope<ToExecutive> =
        frame::decode(&mut frame_bytes, None).map_err(|r| format!("first frame dropped ({r})"))?;
    let ToExecutive::Hello(hello) = envelope.message else {
        return Err("the first message is not a Hello".into());
    };
    if hello.name != envelope.sender {
        return Err(format!(
            "Hello names \"{}\" but the frame is from \"{}\"",
            hello.name, envelope.sender
        ));
    }
    Ok(Some(Greeting {
        framing: Framing::Binary,
        hello,
        frame: Some(raw),
        rest: bytes[end + 1..].to_vec(),
    }))
}

/// The first good frame from `r`'s agent in `bytes`, whatever came before it.
fn parse_resume(bytes: &[u8], r: &Resume) -> Option<Greeting> {
    match r.framing {
        Framing::Binary => {
            let mut start = 0;
            for (end, _) in bytes
                .iter()
                .enumerate()
                .filter(|&(_, &b)| b == frame::DELIMITER)
            {
                let raw = bytes[start..end].to_vec();
                start = end + 1;
                let mut frame_bytes = raw.clone();
                let Ok(envelope) = frame::decode::<ToExecutive>(&mut frame_bytes, None) else {
                    continue;
                };
                if envelope.sender != r.hello.name {
                    continue;
                }
                let hello = match envelope.message {
                    ToExecutive::Hello(h) => h,
                    _ => r.hello.clone(),
                };
                return Some(Greeting {
                    framing: Framing::Binary,
                    hello,
                    frame: Some(raw),
                    rest: bytes[end + 1..].to_vec(),
                });
            }
            None
        }
        Framing::Text => {
            let mut decoder: TextDecoder<ToExecutive> = TextDecoder::new();
            for (i, &b) in bytes.iter().enumerate() {
                if let Some(m) = decoder.push(b) {
                    let hello = match m {
                        ToExecutive::Hello(h) => h,
                        _ => r.hello.clone(),
                    };
                    return Some(Greeting {
                        framing: Framing::Text,
                        hello,
                        frame: None,
                        rest: bytes[i + 1..].to_vec(),
                    });
                }
            }
            None
        }
    }
}

fn parse_text(bytes: &[u8]) -> Result<Option<Greeting>, String> {
    let mut decoder: TextDecoder<ToExecutive> = TextDecoder::new();
    for (i, &b) in bytes.iter().enumerate() {
        let got = decoder.push(b);
        if decoder.is_hunting() || (i + 1 >= HEADER_LEN && decoder.stats().total() > 0) {
            return Err("bad text-framing header or undecodable first message".into());
        }
        if let Some(m) = got {
            let ToExecutive::Hello(hello) = m else {
                return Err("the first message is not a Hello".into());
            };
            return Ok(Some(Greeting {
                framing: Framing::Text,
                hello,
                frame: None,
                rest: bytes[i + 1..].to_vec(),
            }));
        }
    }
    Ok(None)
}

/// Checks the Hello's binary frame with the agent's verifier.
pub fn verify_hello(frame: &[u8], verifier: &SharedVerifier) -> Result<(), DropReason> {
    let mut bytes = frame.to_vec();
    let mut guard = verifier
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    frame::decode::<ToExecutive>(&mut bytes, Some(&mut guard)).map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{AgentKind, name};

    fn hello() -> ToExecutive {
        ToExecutive::Hello(Hello {
            name: name("rover1").unwrap(),
            kind: AgentKind::Rover,
            competences: Default::default(),
            protocol_version: protocol::PROTOCOL_VERSION,
        })
    }

    #[test]
    fn a_binary_hello_is_recognised_and_the_rest_kept() {
        let mut out = [0u8; 600];
        let env = Envelope::new(name("rover1").unwrap(), 0, hello());
        let n = frame::encode(&env, None, &mut out).unwrap();
        let mut bytes = out[..n].to_vec();
        bytes.extend_from_slice(b"xyz");
        let g = parse_greeting(&bytes).unwrap().unwrap();
        assert_eq!(g.framing, Framing::Binary);
        assert_eq!(g.hello.name.as_str(), "rover1");
        assert_eq!(g.rest, b"xyz");
        assert!(parse_greeting(&out[..n - 1]).unwrap().is_none());
    }

    #[test]
    fn a_text_hello_is_recognised() {
        let mut out = [0u8; 600];
        let n = protocol::text::encode(&hello(), &mut out).unwrap();
        let g = parse_greeting(&out[..n]).unwrap().unwrap();
        assert_eq!(g.framing, Framing::Text);
        assert!(g.rest.is_empty());
    }

    #[test]
    fn http_or_garbage_is_refused_with_a_reason() {
        assert!(parse_greeting(b"GET / HTTP/1.1\r\n").is_err());
        assert!(parse_greeting(b"12x").is_err());
    }

    fn update_frame(from: &str, x: f32) -> Vec<u8> {
        let mut out = [0u8; 600];
        let update = ToExecutive::Arrived { x, y: 0.0 };
        let env = Envelope::new(name(from).unwrap(), 3, update);
        let n = frame::encode(&env, None, &mut out).unwrap();
        out[..n].to_vec()
    }

    fn resume() -> Resume {
        let ToExecutive::Hello(hello) = hello() else {
            unreachable!()
        };
        Resume {
            hello,
            framing: Framing::Binary,
        }
    }

    #[tokio::test]
    async fn a_radio_opened_mid_stream_is_taken_up_at_its_agents_first_whole_frame() {
        // The tail of a frame cut by the re-open, a frame from another agent, then
        // the radio's own agent.
        let mut bytes = update_frame("rover1", 1.0)[5..].to_vec();
        bytes.extend(update_frame("rover2", 2.0));
        bytes.extend(update_frame("rover1", 3.0));
        bytes.extend_from_slice(b"next");
        assert!(
            parse_greeting(&bytes).is_err(),
            "no Hello: refused without resume"
        );
        let mut stream: &[u8] = &bytes;
        let r = resume();
        let g = read_greeting_or_resume(&mut stream, Duration::from_secs(1), Some(&r))
            .await
            .expect("taken up");
        assert_eq!(g.hello.name.as_str(), "rover1");
        assert_eq!(g.framing, Framing::Binary);
        assert_eq!(g.rest, b"next");
        let mut first = g.frame.expect("the frame, to verify when signed");
        let env: Envelope<ToExecutive> = frame::decode(&mut first, None).unwrap();
        assert_eq!(env.message, ToExecutive::Arrived { x: 3.0, y: 0.0 });
    }

    #[tokio::test]
    async fn a_radio_carrying_only_another_agent_is_not_taken_up() {
        let bytes = update_frame("rover2", 2.0);
        let mut stream: &[u8] = &bytes;
        let r = resume();
        let got = read_greeting_or_resume(&mut stream, Duration::from_secs(1), Some(&r)).await;
        assert!(got.is_err(), "{got:?}");
    }
}
