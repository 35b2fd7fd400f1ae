//! Property tests: every message survives both framings and signing; no decoder
//! panics or loses the next good frame whatever garbage comes first.

mod common;

use common::*;
use proptest::prelude::*;
use protocol::frame::{self, Envelope, FrameDecoder};
use protocol::link::MAX_ENCODED;
use protocol::text::{self, TextDecoder};
use protocol::*;

fn key() -> Key {
    Key::new([0x42; 32])
}

fn binary_frame<M: serde::Serialize>(m: M) -> Vec<u8> {
    let mut out = [0u8; frame::MAX_FRAME];
    let envelope = Envelope::new(name("rover1").unwrap(), 9, m);
    let n = frame::encode(&envelope, None, &mut out).unwrap();
    out[..n].to_vec()
}

type AgentEnd = LinkCore<ToExecutive, ToAgent>;
type ExecutiveEnd = LinkCore<ToAgent, ToExecutive>;

/// Both ends of a signed link after Hello and Welcome; the executive's session opens
/// with the agent's first frame.
fn signed_ends() -> (AgentEnd, ExecutiveEnd) {
    let end = |id: &str| {
        (
            name(id).unwrap(),
            Some(Signer::new(key())),
            Some(Verifier::new(key(), true)),
        )
    };
    let (id, s, v) = end("rover1");
    let mut agent = AgentEnd::binary(id, s, v);
    let (id, s, v) = end("basestation");
    let mut exec = ExecutiveEnd::binary(id, s, v);
    let hello = Hello {
        name: name("rover1").unwrap(),
        kind: AgentKind::Rover,
        competences: Default::default(),
        protocol_version: PROTOCOL_VERSION,
        nonce: None,
    };
    let mut out = [0u8; MAX_ENCODED];
    let n = agent.hello(&hello, [1; NONCE_LEN], &mut out).unwrap();
    exec.feed(&out[..n], |_| {}).unwrap();
    let n = exec.welcome([2; NONCE_LEN], &mut out).unwrap();
    agent.feed(&out[..n], |_| {}).unwrap();
    assert!(
        agent.session().is_some(),
        "the Welcome opened the agent's session"
    );
    (agent, exec)
}

fn is_handshake<M: session::SessionMessage>(m: &M) -> bool {
    m.handshake() != session::Handshake::None
}

fn text_frame<M: text::TextMessage>(m: &M) -> Vec<u8> {
    let mut out = [0u8; text::MAX_TEXT_FRAME];
    let n = text::encode(m, &mut out).unwrap();
    out[..n].to_vec()
}

/// Garbage that looks like text framing: random bytes, digit runs, newlines and
/// headers (some overlong) followed by a little data.
fn text_garbage() -> impl Strategy<Value = Vec<u8>> {
    let piece = prop_oneof![
        proptest::collection::vec(any::<u8>(), 0..40),
        "[0-9 \\n]{0,12}".prop_map(String::into_bytes),
        (
            0usize..1500,
            0u8..8,
            proptest::collection::vec(any::<u8>(), 0..24)
        )
            .prop_map(|(len, type_id, data)| {
                let mut bytes = format!("{len:06} {type_id:02}\n").into_bytes();
                bytes.extend(data);
                bytes
            }),
    ];
    proptest::collection::vec(piece, 0..6).prop_map(|pieces| pieces.concat())
}

/// Feeds `bytes` in pieces of the given sizes (cycled).
fn feed_chunked<F: FnMut(&[u8])>(bytes: &[u8], sizes: &[usize], mut feed: F) {
    let mut at = 0;
    for size in sizes.iter().cycle() {
        if at >= bytes.len() {
            break;
        }
        let end = (at + size.max(&1)).min(bytes.len());
        feed(&bytes[at..end]);
        at = end;
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn every_message_to_agents_survives_the_binary_framing(m in to_agent_binary()) {
        let bytes = binary_frame(m.clone());
        let mut d = FrameDecoder::<ToAgent>::default();
        let mut got = vec![];
        d.feed(&bytes, |e| got.push(e));
        prop_assert_eq!(got.len(), 1);
        prop_assert_eq!(&got[0].message, &m);
        prop_assert_eq!(got[0].seq, 9);
        prop_assert_eq!(got[0].version, PROTOCOL_VERSION);
    }

    #[test]
    fn every_message_to_the_executive_survives_the_binary_framing(m in to_executive_binary()) {
        let bytes = binary_frame(m.clone());
        let mut d = FrameDecoder::<ToExecutive>::default();
        let mut got = vec![];
        d.feed(&bytes, |e| got.push(e.message));
        prop_assert_eq!(got, vec![m]);
    }

    #[test]
    fn every_message_to_agents_survives_the_text_framing(m in to_agent()) {
        let bytes = text_frame(&m);
        let mut d = TextDecoder::<ToAgent>::new();
        let mut got = vec![];
        d.feed(&bytes, |m| got.push(m));
        prop_assert_eq!(got, vec![m]);
        prop_assert_eq!(d.stats().total(), 0);
    }

    #[test]
    fn every_message_to_the_executive_survives_the_text_framing(m in to_executive()) {
        let bytes = text_frame(&m);
        let mut d = TextDecoder::<ToExecutive>::new();
        let mut got = vec![];
        d.feed(&bytes, |m| got.push(m));
        prop_assert_eq!(got, vec![m]);
        prop_assert_eq!(d.stats().total(), 0);
    }

    #[test]
    fn every_message_survives_signing_and_verification(a in to_agent(), e in to_executive()) {
        prop_assume!(!is_handshake(&e));
        let (mut agent, mut exec) = signed_ends();
        let frames = [encoded(&mut agent, &e), encoded(&mut agent, &e)];
        let got: Vec<_> = frames.iter().flat_map(|f| decoded(&mut exec, f)).collect();
        prop_assert_eq!(got, vec![e.clone(), e]);
        // The same frame again is a replay.
        prop_assert!(decoded(&mut exec, &frames[1]).is_empty());
        prop_assert_eq!(exec.stats().count(DropReason::Replay), 1);

        let bytes = encoded(&mut exec, &a);
        prop_assert_eq!(decoded(&mut agent, &bytes), vec![a]);
        prop_assert_eq!(agent.stats().total(), 0);
    }

    #[test]
    fn any_chunking_of_a_stream_yields_every_frame(
        ms in proptest::collection::vec(to_executive(), 1..8),
        sizes in proptest::collection::vec(1usize..40, 1..10),
    ) {
        let stream: Vec<u8> = ms.iter().flat_map(|m| binary_frame(m.clone())).collect();
        let mut d = FrameDecoder::<ToExecutive>::default();
        let mut got = vec![];
        feed_chunked(&stream, &sizes, |c| d.feed(c, |e| got.push(e.message)));
        prop_assert_eq!(&got, &ms);

        let stream: Vec<u8> = ms.iter().flat_map(text_frame).collect();
        let mut d = TextDecoder::<ToExecutive>::new();
        let mut got = vec![];
        feed_chunked(&stream, &sizes, |c| d.feed(c, |m| got.push(m)));
        prop_assert_eq!(got, ms);
    }

    #[test]
    fn binary_decoder_drops_garbage_and_decodes_the_next_frame(junk in garbage(), m in to_agent()) {
        let mut d = FrameDecoder::<ToAgent>::new();
        let mut got = vec![];
        d.feed(&junk, |e| got.push(e.message));
        // A frame does not start with a delimiter, so garbage not ended by one joins the
        // good frame into one bad run: the stream resynchronises at the next 0x00 (spec,
        // "Framing"). This delimiter stands for the end of the frame the garbage broke.
        d.feed(&[frame::DELIMITER], |e| got.push(e.message));
        // Every run a delimiter ends is a frame or one counted drop; back-to-back
        // delimiters end no run.
        let runs = junk.split(|b| *b == frame::DELIMITER).filter(|r| !r.is_empty()).count();
        let garbage_frames = got.len();
        let drops = d.stats().total();
        prop_assert_eq!(garbage_frames as u64 + drops, runs as u64);
        d.feed(&binary_frame(m.clone()), |e| got.push(e.message));
        prop_assert_eq!(got.last(), Some(&m));
        prop_assert_eq!(got.len(), garbage_frames + 1);
        prop_assert_eq!(d.stats().total(), drops);
    }

    #[test]
    fn text_decoder_drops_garbage_and_decodes_the_next_frame(junk in text_garbage(), m in to_executive()) {
        let mut d = TextDecoder::<ToExecutive>::new();
        let mut got = vec![];
        d.feed(&junk, |m| got.push(m));
        let garbage_messages = got.len();
        // Garbage that ends inside a frame's data (its header promised more bytes than
        // came) takes the good frame's first bytes as the rest of that data, and with
        // no checksum they can parse as a message of their own. The decoder still
        // resynchronises at the good header's newline, but it cannot know those bytes
        // were not data, so only there does this test end the garbage with a newline.
        if d.is_reading_data() {
            d.feed(b"\n", |m| got.push(m));
        }
        d.feed(&text_frame(&m), |m| got.push(m));
        prop_assert_eq!(got.last(), Some(&m));
        prop_assert_eq!(got.len(), garbage_messages + 1);
        // Garbage that held no frame of its own is counted, by the time the good
        // frame has pushed it out if not before.
        if garbage_messages == 0 && !junk.is_empty() {
            prop_assert!(d.stats().total() > 0, "garbage {:?} left no drop", junk);
        }
    }

    #[test]
    fn a_truncated_frame_is_dropped_and_counted_and_the_next_one_decodes(m in to_executive(), cut in 1usize..200) {
        let good = binary_frame(m.clone());
        // At least one content byte is missing (the last byte is the delimiter).
        let cut = cut.min(good.len() - 2);
        let mut d = FrameDecoder::<ToExecutive>::default();
        let mut got = vec![];
        d.feed(&good[..cut], |e| got.push(e.message));
        d.feed(&[frame::DELIMITER], |e| got.push(e.message));
        d.feed(&good, |e| got.push(e.message));
        prop_assert_eq!(got, vec![m.clone()]);
        prop_assert_eq!(d.stats().total(), 1);

        let good = text_frame(&m);
        let cut = cut.min(good.len() - 1);
        let mut d = TextDecoder::<ToExecutive>::new();
        let mut got = vec![];
        d.feed(&good[..cut], |m| got.push(m));
        d.feed(&good, |m| got.push(m));
        d.feed(&good, |m| got.push(m));
        prop_assert!(!got.is_empty(), "no frame decoded after truncation");
        prop_assert_eq!(got.last(), Some(&m));
        prop_assert!(d.stats().total() >= 1);
    }

    #[test]
    fn a_flipped_bit_is_caught_and_the_next_frame_decodes(m in to_executive(), bit in 0usize..4096) {
        let good = binary_frame(m.clone());
        let mut bad = good.clone();
        let bit = bit % ((bad.len() - 1) * 8);
        bad[bit / 8] ^= 1 << (bit % 8);
        let mut d = FrameDecoder::<ToExecutive>::default();
        let mut got = vec![];
        d.feed(&bad, |e| got.push(e.message));
        d.feed(&[frame::DELIMITER], |e| got.push(e.message));
        d.feed(&good, |e| got.push(e.message));
        prop_assert_eq!(got, vec![m.clone()]);
        prop_assert!(d.stats().total() >= 1);

        let good = text_frame(&m);
        let mut bad = good.clone();
        let bit = bit % (bad.len() * 8);
        bad[bit / 8] ^= 1 << (bit % 8);
        let mut d = TextDecoder::<ToExecutive>::new();
        let mut got = vec![];
        d.feed(&bad, |m| got.push(m));
        d.feed(&good, |m| got.push(m));
        // A flip inside a number can still decode to a (different) valid message: the
        // text framing has no checksum. What must hold is that the good frame after it
        // decodes.
        prop_assert_eq!(got.last(), Some(&m));
    }

    #[test]
    fn a_tampered_signed_frame_is_refused(m in to_executive(), byte in 0usize..600) {
        prop_assume!(!is_handshake(&m));
        let (mut agent, mut exec) = signed_ends();
        let good = encoded(&mut agent, &m);
        // Re-encode the body with a valid CRC but one byte changed, as an attacker would.
        let mut raw = good[..good.len() - 1].to_vec();
        let n = cobs_decode(&mut raw);
        let body_len = n - frame::CRC_LEN;
        let i = byte % body_len;
        let mut body = raw[..body_len].to_vec();
        body[i] ^= 0x01;
        let forged = reframe(&body);
        prop_assert!(decoded(&mut exec, &forged).is_empty());
        prop_assert_eq!(exec.stats().total(), 1);
        prop_assert_eq!(decoded(&mut exec, &good), vec![m]);
    }
}

fn cobs_decode(buf: &mut [u8]) -> usize {
    // A tiny reference COBS decoder, independent of the crate's.
    let mut out = Vec::new();
    let mut i = 0;
    while i < buf.len() {
        let code = buf[i] as usize;
        out.extend_from_slice(&buf[i + 1..i + code]);
        i += code;
        if code < 0xFF && i < buf.len() {
            out.push(0);
        }
    }
    buf[..out.len()].copy_from_slice(&out);
    out.len()
}

fn reframe(body: &[u8]) -> Vec<u8> {
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(body);
    let mut raw = body.to_vec();
    raw.extend_from_slice(&crc.to_le_bytes());
    // Reference COBS encoder.
    let mut out = vec![0u8];
    let mut code_at = 0;
    for &b in &raw {
        if b == 0 || out.len() - code_at == 0xFF {
            out[code_at] = (out.len() - code_at) as u8;
            code_at = out.len();
            out.push(0);
            if b == 0 {
                continue;
            }
        }
        out.push(b);
    }
    out[code_at] = (out.len() - code_at) as u8;
    out.push(0);
    out
}

#[test]
fn an_unsigned_frame_is_refused_on_a_link_that_requires_signing() {
    let bytes = binary_frame(ToAgent::Stop);
    let mut agent = AgentEnd::binary(
        name("rover1").unwrap(),
        None,
        Some(Verifier::new(key(), true)),
    );
    assert!(decoded(&mut agent, &bytes).is_empty());
    assert_eq!(agent.stats().count(DropReason::Unsigned), 1);
}

proptest! {
    /// Whatever IEEE value a sender puts in a position, the decoder hands on only
    /// finite ones; the others are dropped and counted, and the next frame decodes.
    #[test]
    fn non_finite_reals_are_dropped_as_undecodable(
        x in prop_oneof![
            Just(f32::NAN),
            Just(f32::INFINITY),
            Just(f32::NEG_INFINITY),
            any::<f32>(),
        ],
    ) {
        let mut bytes = binary_frame(ToExecutive::Arrived { x, y: 1.0 });
        bytes.extend(binary_frame(ToExecutive::Arrived { x: 2.0, y: 1.0 }));
        let mut d = FrameDecoder::<ToExecutive>::default();
        let mut got = Vec::new();
        d.feed(&bytes, |e| got.push(e.message));
        let want_first = x.is_finite();
        prop_assert_eq!(got.len(), if want_first { 2 } else { 1 });
        prop_assert_eq!(d.stats().count(DropReason::Undecodable), u64::from(!want_first));
        prop_assert_eq!(got.last(), Some(&ToExecutive::Arrived { x: 2.0, y: 1.0 }));
    }
}

#[test]
fn a_frame_of_another_protocol_version_is_counted_as_such() {
    let mut e = Envelope::new(name("x").unwrap(), 0, ToAgent::Stop);
    e.version = PROTOCOL_VERSION + 1;
    let mut out = [0u8; frame::MAX_FRAME];
    let n = frame::encode(&e, None, &mut out).unwrap();
    let mut d = FrameDecoder::<ToAgent>::default();
    d.feed(&out[..n], |_| {
        panic!("decoded a frame of an unknown version")
    });
    assert_eq!(d.stats().count(DropReason::UnknownVersion), 1);
}

#[test]
fn an_overlong_frame_is_counted_as_too_long_and_the_next_one_decodes() {
    let mut d = FrameDecoder::<ToAgent>::default();
    let long = vec![0x55u8; frame::MAX_FRAME * 2];
    d.feed(&long, |_| {});
    d.feed(&[frame::DELIMITER], |_| {});
    let mut got = vec![];
    d.feed(&binary_frame(ToAgent::Stop), |e| got.push(e.message));
    assert_eq!(got, [ToAgent::Stop]);
    assert_eq!(d.stats().count(DropReason::TooLong), 1);

    let mut d = TextDecoder::<ToAgent>::new();
    let mut got = vec![];
    d.feed(b"005000 06\n", |m| got.push(m));
    d.feed(&vec![b'7'; 5000], |m| got.push(m));
    d.feed(&text_frame(&ToAgent::Stop), |m| got.push(m));
    assert_eq!(got, [ToAgent::Stop]);
    assert_eq!(d.stats().count(DropReason::TooLong), 1);
}

#[test]
fn a_corrupted_text_length_costs_only_that_frame() {
    let goto = ToAgent::Goto { x: 1.5, y: -2.25 };
    let mut stream = b"000099 00\n1.500 -2.250".to_vec();
    stream.extend(text_frame(&goto));
    let mut d = TextDecoder::<ToAgent>::new();
    let mut got = vec![];
    d.feed(&stream, |m| got.push(m));
    assert_eq!(got, [goto]);
    assert_eq!(d.stats().count(DropReason::Undecodable), 1);
}

#[test]
fn text_encoding_refuses_values_the_framing_cannot_carry() {
    let mut out = [0u8; text::MAX_TEXT_FRAME];
    let nan = ToAgent::Goto {
        x: f32::NAN,
        y: 0.0,
    };
    assert_eq!(
        text::encode(&nan, &mut out),
        Err(frame::EncodeError::NonFinite)
    );
    let spaced = ToAgent::Execute {
        task_type: name("TAKE PICTURE").unwrap(),
        task: 1,
    };
    assert_eq!(
        text::encode(&spaced, &mut out),
        Err(frame::EncodeError::BadField)
    );
}

proptest! {
    /// `seal` is how fuzzers and encoders frame a body they built themselves: a length
    /// that overruns the buffer is the caller's mistake, answered with an error.
    #[test]
    fn sealing_a_body_longer_than_its_buffer_is_refused_not_a_panic(
        room in 0usize..64,
        over in prop_oneof![1usize..64, Just(usize::MAX - 64)],
    ) {
        let mut buf = vec![0x11u8; room];
        let mut out = [0u8; frame::MAX_FRAME];
        // Fits the buffer, but leaves no room for the CRC.
        let len = room.saturating_sub(frame::CRC_LEN) + 1;
        prop_assert_eq!(frame::seal(&mut buf, len, &mut out), Err(frame::EncodeError::TooLong));
        prop_assert_eq!(
            frame::seal(&mut buf, room + over, &mut out),
            Err(frame::EncodeError::TooLong)
        );
    }
}

#[test]
fn sealing_a_body_that_fits_frames_it_for_the_decoder() {
    let envelope = Envelope::new(name("rover1").unwrap(), 3, ToAgent::Stop);
    let mut buf = [0u8; frame::MAX_BODY];
    let len = postcard::to_slice(&envelope, &mut buf).unwrap().len();
    let mut out = [0u8; frame::MAX_FRAME];
    let n = frame::seal(&mut buf[..len + frame::CRC_LEN], len, &mut out).unwrap();
    let mut want = [0u8; frame::MAX_FRAME];
    let m = frame::encode(&envelope, None, &mut want).unwrap();
    assert_eq!(out[..n], want[..m]);
}
