//! Strategies for random messages, shared by the property tests.
#![allow(dead_code)]

use heapless::{String, Vec};
use proptest::collection::vec;
use proptest::prelude::*;
use protocol::link::{MAX_ENCODED, Receivable, Sendable};
use protocol::message::{IMAGE_CHUNK_LEN, MAX_COMPETENCES, MAX_SCHEDULE, REASON_LEN};
use protocol::*;

/// What `end` writes for `m`.
pub fn encoded<O: Sendable, I: Receivable>(end: &mut LinkCore<O, I>, m: &O) -> std::vec::Vec<u8> {
    let mut out = [0u8; MAX_ENCODED];
    let n = end.encode(m, &mut out).unwrap();
    out[..n].to_vec()
}

/// The messages `end` takes from `bytes`.
pub fn decoded<O: Sendable, I: Receivable>(
    end: &mut LinkCore<O, I>,
    bytes: &[u8],
) -> std::vec::Vec<I> {
    let mut got = vec![];
    end.feed(bytes, |r| got.push(r.message)).unwrap();
    got
}

/// Names as missions write them: upper-case words, never the text framing's reserved
/// help words.
pub fn a_name() -> impl Strategy<Value = Name> {
    "[A-Za-z0-9_-]{1,24}"
        .prop_filter("reserved word", |s| s != "EMERGENCY" && s != "NONE")
        .prop_map(|s| name(&s).unwrap())
}

/// Reals in the range a mission uses, on the 1 mm grid the text framing keeps.
pub fn a_real() -> impl Strategy<Value = f32> {
    (-100_000_000i64..100_000_000).prop_map(|milli| milli as f32 / 1000.0)
}

fn a_reason() -> impl Strategy<Value = String<REASON_LEN>> {
    "[ -~]{0,64}".prop_map(|s| String::try_from(s.as_str()).unwrap())
}

fn a_help() -> impl Strategy<Value = HelpType> {
    prop_oneof![
        Just(HelpType::Emergency),
        a_name().prop_map(HelpType::Competence)
    ]
}

pub fn an_update() -> impl Strategy<Value = Update> {
    let astronaut = proptest::option::of(
        (any::<bool>(), any::<bool>(), proptest::option::of(a_help())).prop_map(
            |(disabled, require_help, help)| AstronautStatus {
                disabled,
                require_help,
                help,
            },
        ),
    );
    (a_real(), a_real(), a_real(), a_real(), a_real(), astronaut).prop_map(
        |(x, y, heading, speed, energy, astronaut)| Update {
            x,
            y,
            heading,
            speed,
            energy,
            astronaut,
        },
    )
}

fn an_action() -> impl Strategy<Value = ScheduledAction> {
    let kind = prop_oneof![
        Just(ActionKind::Goto),
        Just(ActionKind::Execute),
        Just(ActionKind::Cooperate),
        Just(ActionKind::Rescue)
    ];
    (
        kind,
        proptest::option::of(any::<u32>()),
        a_real(),
        a_real(),
        a_real(),
        a_real(),
    )
        .prop_map(|(kind, task, x, y, start_s, end_s)| ScheduledAction {
            kind,
            task,
            x,
            y,
            start_s,
            end_s,
        })
}

pub fn a_chunk() -> impl Strategy<Value = ImageChunk> {
    (
        any::<u32>(),
        any::<u16>(),
        any::<u16>(),
        any::<u32>(),
        vec(any::<u8>(), 0..=IMAGE_CHUNK_LEN),
    )
        .prop_map(|(image, index, count, total_len, data)| ImageChunk {
            image,
            index,
            count,
            total_len,
            data: Vec::from_slice(&data).unwrap(),
        })
}

pub fn to_agent() -> impl Strategy<Value = ToAgent> {
    prop_oneof![
        (a_real(), a_real()).prop_map(|(x, y)| ToAgent::Goto { x, y }),
        (a_name(), any::<u32>()).prop_map(|(task_type, task)| ToAgent::Execute { task_type, task }),
        Just(ToAgent::Stop),
        (any::<u32>(), any::<u32>())
            .prop_map(|(task, image)| ToAgent::ApprovalRequest { task, image }),
        vec(an_action(), 0..=MAX_SCHEDULE).prop_map(|a| ToAgent::Schedule {
            actions: Vec::from_slice(&a).unwrap()
        }),
        any::<u64>().prop_map(|time_ms| ToAgent::Heartbeat { time_ms }),
    ]
}

pub fn to_executive() -> impl Strategy<Value = ToExecutive> {
    let outcome = prop_oneof![
        Just(Outcome::Success),
        a_reason().prop_map(Outcome::Failure)
    ];
    prop_oneof![
        an_update().prop_map(ToExecutive::Update),
        (a_name(), any::<u32>(), outcome).prop_map(|(task_type, task, outcome)| {
            ToExecutive::TaskCompletion {
                task_type,
                task,
                outcome,
            }
        }),
        (a_real(), a_real()).prop_map(|(x, y)| ToExecutive::Arrived { x, y }),
        a_chunk().prop_map(ToExecutive::Image),
        (any::<u32>(), any::<bool>()).prop_map(|(task, yes)| ToExecutive::Answer { task, yes }),
        a_hello(Just(None)).prop_map(ToExecutive::Hello),
    ]
}

/// Every message to the executive the binary framing carries: the text framing's and
/// the Hello of a signed link, which carries a nonce.
pub fn to_executive_binary() -> impl Strategy<Value = ToExecutive> {
    prop_oneof![
        to_executive(),
        a_hello(any::<[u8; NONCE_LEN]>().prop_map(Some)).prop_map(ToExecutive::Hello),
    ]
}

fn a_hello(nonce: impl Strategy<Value = Option<Nonce>>) -> impl Strategy<Value = Hello> {
    let kind = prop_oneof![Just(AgentKind::Rover), Just(AgentKind::Astronaut)];
    (
        a_name(),
        kind,
        vec(a_name(), 0..=MAX_COMPETENCES),
        any::<u8>(),
        nonce,
    )
        .prop_map(|(name, kind, c, protocol_version, nonce)| Hello {
            name,
            kind,
            competences: Vec::from_slice(&c).unwrap(),
            protocol_version,
            nonce,
        })
}

/// Every message to an agent the binary framing carries: the text framing's and the
/// Welcome.
pub fn to_agent_binary() -> impl Strategy<Value = ToAgent> {
    prop_oneof![
        to_agent(),
        (any::<[u8; NONCE_LEN]>(), any::<[u8; NONCE_LEN]>()).prop_map(|(a, e)| {
            ToAgent::Welcome {
                agent_nonce: a,
                executive_nonce: e,
            }
        }),
    ]
}

/// Random garbage of any length, zeros included.
pub fn garbage() -> impl Strategy<Value = std::vec::Vec<u8>> {
    vec(any::<u8>(), 0..600)
}
