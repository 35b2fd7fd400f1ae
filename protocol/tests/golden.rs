//! Golden bytes: the wire format of every message kind in both framings is frozen
//! here. A change that alters any of these bytes is a protocol version change (version
//! 2 added the Hello nonce, the Welcome and session-bound signatures).

use std::path::Path;

use heapless::Vec;
use protocol::frame::{self, Envelope};
use protocol::text::{self, TextDecoder, TextMessage};
use protocol::*;
use serde::Serialize;

fn n(s: &str) -> Name {
    name(s).unwrap()
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn binary<M: Serialize>(sender: &str, seq: u32, m: M) -> String {
    let mut out = [0u8; frame::MAX_FRAME];
    let len = frame::encode(&Envelope::new(n(sender), seq, m), None, &mut out).unwrap();
    hex(&out[..len])
}

fn textual<M: TextMessage>(m: &M) -> String {
    let mut out = [0u8; text::MAX_TEXT_FRAME];
    let len = text::encode(m, &mut out).unwrap();
    String::from_utf8(out[..len].to_vec()).unwrap()
}

fn to_agent_samples() -> std::vec::Vec<ToAgent> {
    vec![
        ToAgent::Goto { x: 1.5, y: -2.25 },
        ToAgent::Execute {
            task_type: n("TAKE_PICTURE"),
            task: 3,
        },
        ToAgent::Stop,
        ToAgent::ApprovalRequest { task: 3, image: 17 },
        ToAgent::Schedule {
            actions: Vec::from_slice(&[
                ScheduledAction {
                    kind: ActionKind::Goto,
                    task: None,
                    x: 1.0,
                    y: 2.0,
                    start_s: 0.0,
                    end_s: 0.75,
                },
                ScheduledAction {
                    kind: ActionKind::Execute,
                    task: Some(3),
                    x: 1.0,
                    y: 2.0,
                    start_s: 0.75,
                    end_s: 3.75,
                },
            ])
            .unwrap(),
        },
        ToAgent::Heartbeat { time_ms: 123_456 },
    ]
}

fn to_executive_samples() -> std::vec::Vec<ToExecutive> {
    vec![
        ToExecutive::Update(Update {
            x: 12.0,
            y: 3.25,
            heading: 1.571,
            speed: 0.08,
            energy: 950.5,
            astronaut: None,
        }),
        ToExecutive::Update(Update {
            x: 0.0,
            y: 0.0,
            heading: 0.0,
            speed: 0.0,
            energy: 400.0,
            astronaut: Some(AstronautStatus {
                disabled: false,
                require_help: true,
                help: Some(HelpType::Emergency),
            }),
        }),
        ToExecutive::TaskCompletion {
            task_type: n("DRILL_ROCK"),
            task: 7,
            outcome: Outcome::Success,
        },
        ToExecutive::TaskCompletion {
            task_type: n("DRILL_ROCK"),
            task: 7,
            outcome: Outcome::Failure(heapless::String::try_from("drill stalled").unwrap()),
        },
        ToExecutive::Arrived { x: 4.0, y: -1.5 },
        ToExecutive::Image(ImageChunk {
            image: 2,
            index: 0,
            count: 1,
            total_len: 3,
            data: Vec::from_slice(&[0xde, 0xad, 0x00]).unwrap(),
        }),
        ToExecutive::Answer {
            task: 3,
            yes: false,
        },
        ToExecutive::Hello(Hello {
            name: n("rover1"),
            kind: AgentKind::Rover,
            competences: Vec::from_slice(&[n("DRILLING"), n("CAMERA")]).unwrap(),
            protocol_version: 1,
            nonce: None,
        }),
    ]
}

const BINARY_TO_AGENT: [&str; 6] = [
    "0f020b6261736573746174696f6e07010103c03f010710c07cfcb4ee00",
    "22020b6261736573746174696f6e07010c54414b455f50494354555245030c31f6bc00",
    "14020b6261736573746174696f6e07027bb61cf500",
    "16020b6261736573746174696f6e0703031161484fef00",
    "11020b6261736573746174696f6e07040201010103803f01010240010101010106403f0101030103803f010102400103403f01077040368bf96500",
    "17020b6261736573746174696f6e0705c0c4073722f13c00",
];

const BINARY_TO_EXECUTIVE: [&str; 8] = [
    "0a0206726f766572312a0101034041010b50408716c93f0ad7a33d04a06d44056aef427d00",
    "0a0206726f766572312a01010101010101010101010101010101010104c8430103010105183c9e4700",
    "170206726f766572312a010a4452494c4c5f524f434b07059b04cff000",
    "2a0206726f766572312a010a4452494c4c5f524f434b07010d6472696c6c207374616c6c65644a18583000",
    "0b0206726f766572312a02010380400107c0bf9697810b00",
    "0c0206726f766572312a030206010303dead056f6d4f8a00",
    "0c0206726f766572312a0403058ffb8c8400",
    "120206726f766572312a0506726f766572311302084452494c4c494e470643414d4552410105e0d3777b00",
];

const TEXT_TO_AGENT: [&str; 6] = [
    "000012 00\n1.500 -2.250",
    "000014 01\nTAKE_PICTURE 3",
    "000000 03\n",
    "000004 04\n3 17",
    "000064 05\nGOTO - 1.000 2.000 0.000 0.750 EXECUTE 3 1.000 2.000 0.750 3.750",
    "000006 06\n123456",
];

const TEXT_TO_EXECUTIVE: [&str; 8] = [
    "000032 00\n12.000 3.250 1.571 0.080 950.500",
    "000045 00\n0.000 0.000 0.000 0.000 400.000 0 1 EMERGENCY",
    "000014 01\nDRILL_ROCK 7 1",
    "000028 01\nDRILL_ROCK 7 0 drill stalled",
    "000012 02\n4.000 -1.500",
    "000014 04\n2 0 1 3 dead00",
    "000003 05\n3 0",
    "000030 06\nrover1 ROVER 1 DRILLING CAMERA",
];

#[test]
fn binary_frames_to_agents_keep_their_bytes() {
    let got: std::vec::Vec<_> = to_agent_samples()
        .into_iter()
        .map(|m| binary("basestation", 7, m))
        .collect();
    assert_eq!(got, BINARY_TO_AGENT);
}

#[test]
fn binary_frames_to_the_executive_keep_their_bytes() {
    let got: std::vec::Vec<_> = to_executive_samples()
        .into_iter()
        .map(|m| binary("rover1", 42, m))
        .collect();
    assert_eq!(got, BINARY_TO_EXECUTIVE);
}

#[test]
fn text_frames_to_agents_keep_their_bytes() {
    let got: std::vec::Vec<_> = to_agent_samples().iter().map(textual).collect();
    assert_eq!(got, TEXT_TO_AGENT);
}

#[test]
fn text_frames_to_the_executive_keep_their_bytes() {
    let got: std::vec::Vec<_> = to_executive_samples().iter().map(textual).collect();
    assert_eq!(got, TEXT_TO_EXECUTIVE);
}

const KEY: Key = Key::new([0x5a; 32]);
/// A Hello of protocol version 2 with its nonce, signed as frame 0 of its opening
/// session.
const SIGNED_HELLO: &str = "090206726f76657231090506726f766572311b010643414d4552410201a1a1a1a1a1a1a1a1a1a1a1a1a1a1a1a10101010101010115db5b23cf340d2c54d10b5d3250b7f4c62e5fbf5100";
/// Its Welcome, signed as the executive's frame 1 of the session it opens.
const SIGNED_WELCOME: &str = "0e020b6261736573746174696f6e2306a1a1a1a1a1a1a1a1a1a1a1a1a1a1a1a1b2b2b2b2b2b2b2b2b2b2b2b2b2b2b2b201010101010101158f1324f4b24b0c24abaef5b8e12f6839c915b6d100";
const AGENT_NONCE: Nonce = [0xa1; NONCE_LEN];
const EXECUTIVE_NONCE: Nonce = [0xb2; NONCE_LEN];

fn signed<M: Serialize>(sender: &str, seq: u32, m: M, session: SessionId, counter: u64) -> String {
    let signer = Signer::new(KEY);
    let mut out = [0u8; frame::MAX_FRAME];
    let signing = frame::Signing {
        signer: &signer,
        session,
        counter,
    };
    let len = frame::encode(&Envelope::new(n(sender), seq, m), Some(signing), &mut out).unwrap();
    hex(&out[..len])
}

fn session() -> SessionId {
    SessionId {
        agent: AGENT_NONCE,
        executive: EXECUTIVE_NONCE,
    }
}

#[test]
fn a_signed_frame_keeps_its_bytes() {
    let answer = ToExecutive::Answer {
        task: 3,
        yes: false,
    };
    assert_eq!(
        signed("rover1", 42, answer, session(), 5),
        "0c0206726f766572312a040302050101010101011589b5e54314fe031a38f466f5b77b7a73be4a3af500"
    );
}

#[test]
fn a_hello_with_its_nonce_signed_in_its_opening_session_keeps_its_bytes() {
    let hello = ToExecutive::Hello(Hello {
        name: n("rover1"),
        kind: AgentKind::Rover,
        competences: Vec::from_slice(&[n("CAMERA")]).unwrap(),
        protocol_version: PROTOCOL_VERSION,
        nonce: Some(AGENT_NONCE),
    });
    assert_eq!(
        signed("rover1", 0, hello, SessionId::opening(AGENT_NONCE), 0),
        SIGNED_HELLO
    );
}

#[test]
fn a_welcome_signed_in_the_session_it_opens_keeps_its_bytes() {
    let welcome = ToAgent::Welcome {
        agent_nonce: AGENT_NONCE,
        executive_nonce: EXECUTIVE_NONCE,
    };
    assert_eq!(
        binary("basestation", 0, welcome.clone()),
        "0e020b6261736573746174696f6e2206a1a1a1a1a1a1a1a1a1a1a1a1a1a1a1a1b2b2b2b2b2b2b2b2b2b2b2b2b2b2b2b204282da800"
    );
    assert_eq!(
        signed("basestation", 0, welcome, session(), 1),
        SIGNED_WELCOME
    );
}

#[test]
fn the_link_ends_produce_the_golden_hello_and_welcome() {
    // What the two ends of a link write is exactly the frozen frames above.
    let mut agent: LinkCore<ToExecutive, ToAgent> = LinkCore::binary(
        n("rover1"),
        Some(Signer::new(KEY)),
        Some(Verifier::new(KEY, true)),
    );
    let mut exec: LinkCore<ToAgent, ToExecutive> = LinkCore::binary(
        n("basestation"),
        Some(Signer::new(KEY)),
        Some(Verifier::new(KEY, true)),
    );
    let hello = Hello {
        name: n("rover1"),
        kind: AgentKind::Rover,
        competences: Vec::from_slice(&[n("CAMERA")]).unwrap(),
        protocol_version: PROTOCOL_VERSION,
        nonce: None,
    };
    let mut out = [0u8; frame::MAX_FRAME];
    let len = agent.hello(&hello, AGENT_NONCE, &mut out).unwrap();
    assert_eq!(hex(&out[..len]), SIGNED_HELLO);
    exec.feed(&out[..len], |_| {}).unwrap();
    let len = exec.welcome(EXECUTIVE_NONCE, &mut out).unwrap();
    assert_eq!(hex(&out[..len]), SIGNED_WELCOME);
}

// The shared vectors were computed from the spec independently of this crate.

fn legacy_vectors() -> serde_json::Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../spec/vectors/legacy_framing.json");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

fn vector_bytes(v: &serde_json::Value, message: &str) -> String {
    v.as_array()
        .unwrap()
        .iter()
        .find(|c| c["message"] == message)
        .unwrap_or_else(|| panic!("no vector for {message}"))["bytes"]
        .as_str()
        .unwrap()
        .to_string()
}

#[test]
fn text_encoding_matches_the_shared_legacy_vectors() {
    let v = legacy_vectors();
    let agent = to_agent_samples();
    let exec = to_executive_samples();
    let a = &v["to_agent"];
    let e = &v["to_executive"];
    assert_eq!(textual(&agent[0]), vector_bytes(a, "Goto"));
    assert_eq!(textual(&agent[1]), vector_bytes(a, "Execute"));
    assert_eq!(textual(&agent[2]), vector_bytes(a, "Stop"));
    assert_eq!(textual(&exec[0]), vector_bytes(e, "Update (rover)"));
    assert_eq!(textual(&exec[1]), vector_bytes(e, "Update (astronaut)"));
    assert_eq!(textual(&exec[2]), vector_bytes(e, "Task completion"));
    assert_eq!(textual(&exec[6]), vector_bytes(e, "Answer"));
}

#[test]
fn text_decoding_of_the_shared_legacy_vectors_gives_the_messages_back() {
    let v = legacy_vectors();
    let mut decoder = TextDecoder::<ToAgent>::new();
    let mut got = vec![];
    for c in v["to_agent"].as_array().unwrap() {
        decoder.feed(c["bytes"].as_str().unwrap().as_bytes(), |m| got.push(m));
    }
    assert_eq!(got, to_agent_samples()[..3]);
    let mut decoder = TextDecoder::<ToExecutive>::new();
    let mut got = vec![];
    for c in v["to_executive"].as_array().unwrap() {
        decoder.feed(c["bytes"].as_str().unwrap().as_bytes(), |m| got.push(m));
    }
    let exec = to_executive_samples();
    assert_eq!(
        got,
        [
            exec[0].clone(),
            exec[1].clone(),
            exec[2].clone(),
            exec[6].clone()
        ]
    );
    assert_eq!(decoder.stats().total(), 0);
}

#[test]
fn the_shared_rejected_headers_are_dropped_and_the_next_frame_still_decodes() {
    let v = legacy_vectors();
    for bad in v["rejected"].as_array().unwrap() {
        let bad = bad.as_str().unwrap();
        let header = &bad.as_bytes()[..bad.len().min(text::HEADER_LEN)];
        assert!(
            text::parse_header(header).is_err(),
            "accepted header {bad:?}"
        );
        let mut decoder = TextDecoder::<ToAgent>::new();
        let mut got = vec![];
        decoder.feed(bad.as_bytes(), |m| got.push(m));
        decoder.feed(b"000000 03\n", |m| got.push(m));
        assert_eq!(got, [ToAgent::Stop], "after {bad:?}");
        assert_eq!(
            decoder.stats().count(DropReason::BadHeader),
            1,
            "after {bad:?}"
        );
    }
}
