//! Sessions (`spec/protocol.md`, "Sessions") at the link core: Hello and Welcome
//! open a session, frames of any other session are dropped and counted, and a
//! replayed Hello never takes an open session over.

mod common;

use common::{decoded as receive, encoded as send};
use protocol::frame::EncodeError;
use protocol::link::MAX_ENCODED;
use protocol::*;

type AgentEnd = LinkCore<ToExecutive, ToAgent>;
type ExecutiveEnd = LinkCore<ToAgent, ToExecutive>;

const KEY: Key = Key::new([0x33; 32]);

fn n(s: &str) -> Name {
    name(s).unwrap()
}

fn agent() -> AgentEnd {
    LinkCore::binary(
        n("rover1"),
        Some(Signer::new(KEY)),
        Some(Verifier::new(KEY, true)),
    )
}

fn executive() -> ExecutiveEnd {
    LinkCore::binary(
        n("basestation"),
        Some(Signer::new(KEY)),
        Some(Verifier::new(KEY, true)),
    )
}

fn hello() -> Hello {
    Hello {
        name: n("rover1"),
        kind: AgentKind::Rover,
        competences: Default::default(),
        protocol_version: PROTOCOL_VERSION,
        nonce: None,
    }
}

fn say_hello(agent: &mut AgentEnd, nonce: u8) -> Vec<u8> {
    let mut out = [0u8; MAX_ENCODED];
    let len = agent.hello(&hello(), [nonce; NONCE_LEN], &mut out).unwrap();
    out[..len].to_vec()
}

fn say_welcome(exec: &mut ExecutiveEnd, nonce: u8) -> Vec<u8> {
    let mut out = [0u8; MAX_ENCODED];
    let len = exec.welcome([nonce; NONCE_LEN], &mut out).unwrap();
    out[..len].to_vec()
}

fn arrived(x: f32) -> ToExecutive {
    ToExecutive::Arrived { x, y: 0.0 }
}

/// Hello, Welcome and the agent's first frame: both ends' session is open.
fn open(agent: &mut AgentEnd, exec: &mut ExecutiveEnd, na: u8, nb: u8) {
    let got = receive(exec, &say_hello(agent, na));
    assert!(matches!(got[..], [ToExecutive::Hello(_)]), "{got:?}");
    let got = receive(agent, &say_welcome(exec, nb));
    assert!(matches!(got[..], [ToAgent::Welcome { .. }]), "{got:?}");
    assert_eq!(receive(exec, &send(agent, &arrived(0.0))), [arrived(0.0)]);
    assert!(exec.session().is_some() && !exec.awaits_first_frame());
}

#[test]
fn hello_and_welcome_open_the_same_session_at_both_ends() {
    let (mut a, mut e) = (agent(), executive());
    open(&mut a, &mut e, 1, 2);
    let want = SessionId {
        agent: [1; NONCE_LEN],
        executive: [2; NONCE_LEN],
    };
    assert_eq!(a.session(), Some(want));
    assert_eq!(e.session(), Some(want));
    assert_eq!((a.sessions_opened(), e.sessions_opened()), (1, 1));
    let stop = send(&mut e, &ToAgent::Stop);
    assert_eq!(receive(&mut a, &stop), [ToAgent::Stop]);
    assert_eq!((a.stats().total(), e.stats().total()), (0, 0));
}

#[test]
fn nothing_is_signed_before_the_welcome_and_the_handshake_has_its_own_methods() {
    let mut a = agent();
    let mut out = [0u8; MAX_ENCODED];
    assert_eq!(
        a.encode(&arrived(1.0), &mut out),
        Err(EncodeError::NoSession)
    );
    let said = ToExecutive::Hello(hello());
    assert_eq!(a.encode(&said, &mut out), Err(EncodeError::Handshake));
    let mut e = executive();
    assert_eq!(
        e.welcome([9; NONCE_LEN], &mut out),
        Err(EncodeError::NoSession)
    );
}

#[test]
fn a_frame_of_an_earlier_session_is_refused_and_counted() {
    let (mut a, mut e) = (agent(), executive());
    open(&mut a, &mut e, 1, 2);
    let recorded = send(&mut e, &ToAgent::Goto { x: 5.0, y: 5.0 });
    // The agent restarts and opens a second session with the same executive end.
    open(&mut a, &mut e, 3, 4);
    assert!(
        receive(&mut a, &recorded).is_empty(),
        "a session 1 frame in session 2"
    );
    assert_eq!(a.stats().count(DropReason::BadSignature), 1);
    let fresh = send(&mut e, &ToAgent::Stop);
    assert_eq!(receive(&mut a, &fresh), [ToAgent::Stop]);
}

#[test]
fn a_frame_replayed_inside_its_session_is_refused_as_a_replay() {
    let (mut a, mut e) = (agent(), executive());
    open(&mut a, &mut e, 1, 2);
    let frame = send(&mut a, &arrived(1.0));
    assert_eq!(receive(&mut e, &frame), [arrived(1.0)]);
    assert!(receive(&mut e, &frame).is_empty());
    assert_eq!(e.stats().count(DropReason::Replay), 1);
}

#[test]
fn an_agent_accepts_only_the_welcome_that_answers_its_current_hello() {
    let (mut a, mut e) = (agent(), executive());
    receive(&mut e, &say_hello(&mut a, 1));
    let old = say_welcome(&mut e, 2);
    // The agent said Hello again (its link timed out) before the answer came.
    receive(&mut e, &say_hello(&mut a, 5));
    assert!(receive(&mut a, &old).is_empty());
    assert_eq!(a.stats().count(DropReason::BadSignature), 1);
    assert_eq!(a.session(), None);
    let current = say_welcome(&mut e, 6);
    assert_eq!(receive(&mut a, &current).len(), 1);
    assert_eq!(a.session().map(|s| s.agent), Some([5; NONCE_LEN]));
}

#[test]
fn a_restarted_agent_counting_from_one_again_opens_a_session_at_once() {
    let (mut a, mut e) = (agent(), executive());
    open(&mut a, &mut e, 1, 2);
    for i in 0..50 {
        receive(&mut e, &send(&mut a, &arrived(i as f32)));
    }
    // A reboot: no memory of the 51 frames sent, nor of any clock.
    let mut rebooted = agent();
    let mut fresh_exec = executive();
    open(&mut rebooted, &mut fresh_exec, 7, 8);
    assert_eq!(fresh_exec.stats().total(), 0);
    // Even the executive end that saw the 51 frames takes the new session's frame 1.
    open(&mut rebooted, &mut e, 9, 10);
    assert_eq!(e.stats().total(), 0);
}

#[test]
fn a_replayed_hello_gets_a_welcome_but_the_open_session_goes_on_until_the_new_one_speaks() {
    let (mut a, mut e) = (agent(), executive());
    let recorded_hello = say_hello(&mut a, 1);
    receive(&mut e, &recorded_hello);
    receive(&mut a, &say_welcome(&mut e, 2));
    receive(&mut e, &send(&mut a, &arrived(0.0)));
    let session = e.session();

    // Someone replays the recorded Hello (on a radio, the same link): it is signed
    // with the key, so it is answered.
    assert_eq!(receive(&mut e, &recorded_hello).len(), 1);
    let welcome = say_welcome(&mut e, 3);
    assert!(e.awaits_first_frame());
    assert_eq!(e.session(), session, "the open session is not taken over");
    assert_eq!(e.sessions_opened(), 1);
    // The real agent ignores a Welcome to a Hello it did not just say...
    assert!(receive(&mut a, &welcome).is_empty());
    // ...and goes on in its session, in both directions.
    assert_eq!(
        receive(&mut e, &send(&mut a, &arrived(1.0))),
        [arrived(1.0)]
    );
    assert_eq!(
        receive(&mut a, &send(&mut e, &ToAgent::Stop)),
        [ToAgent::Stop]
    );
    assert_eq!(e.session(), session);

    // Only a frame signed in the answered session (which needs the key) moves it.
    let mut other = agent();
    receive(&mut e, &say_hello(&mut other, 4));
    receive(&mut other, &say_welcome(&mut e, 5));
    assert_eq!(
        receive(&mut e, &send(&mut other, &arrived(2.0))),
        [arrived(2.0)]
    );
    assert_eq!(e.sessions_opened(), 2);
    assert_ne!(e.session(), session);
}

#[test]
fn an_unsigned_hello_is_refused_on_a_link_that_requires_signing() {
    let mut unsigned: AgentEnd = LinkCore::binary(n("rover1"), None, None);
    let bytes = say_hello(&mut unsigned, 1);
    let mut e = executive();
    assert!(receive(&mut e, &bytes).is_empty());
    assert_eq!(e.stats().count(DropReason::Unsigned), 1);
}

#[test]
fn an_unsigned_link_has_no_nonce_and_no_welcome() {
    let mut a: AgentEnd = LinkCore::binary(n("rover1"), None, None);
    let mut e: ExecutiveEnd = LinkCore::binary(n("basestation"), None, None);
    let got = receive(&mut e, &say_hello(&mut a, 1));
    assert_eq!(
        got,
        [ToExecutive::Hello(hello())],
        "no nonce on an unsigned link"
    );
    let mut out = [0u8; MAX_ENCODED];
    assert_eq!(
        e.welcome([2; NONCE_LEN], &mut out),
        Err(EncodeError::NoSession)
    );
    assert_eq!(
        receive(&mut a, &send(&mut e, &ToAgent::Stop)),
        [ToAgent::Stop]
    );
    assert_eq!(
        receive(&mut e, &send(&mut a, &arrived(1.0))),
        [arrived(1.0)]
    );
}

#[test]
fn a_bad_text_header_ends_the_link_for_good() {
    let mut e: ExecutiveEnd = LinkCore::text(n("basestation"));
    assert_eq!(
        e.feed(b"hello there\n", |_| {}),
        Err(LinkFault::BadTextHeader)
    );
    let mut good = [0u8; text::MAX_TEXT_FRAME];
    let len = text::encode(&arrived(1.0), &mut good).unwrap();
    assert_eq!(e.feed(&good[..len], |_| {}), Err(LinkFault::BadTextHeader));
}

#[test]
fn a_well_framed_text_message_that_does_not_parse_is_dropped_not_fatal() {
    let mut e: ExecutiveEnd = LinkCore::text(n("basestation"));
    assert!(receive(&mut e, b"000003 07\nabc").is_empty());
    let mut good = [0u8; text::MAX_TEXT_FRAME];
    let len = text::encode(&arrived(1.0), &mut good).unwrap();
    assert_eq!(receive(&mut e, &good[..len]), [arrived(1.0)]);
    assert_eq!(e.stats().count(DropReason::Undecodable), 1);
}

#[test]
fn the_text_framing_cannot_carry_a_session() {
    let mut out = [0u8; text::MAX_TEXT_FRAME];
    let mut with_nonce = hello();
    with_nonce.nonce = Some([1; NONCE_LEN]);
    let welcome = ToAgent::Welcome {
        agent_nonce: [1; NONCE_LEN],
        executive_nonce: [2; NONCE_LEN],
    };
    assert_eq!(
        text::encode(&ToExecutive::Hello(with_nonce), &mut out),
        Err(EncodeError::BinaryOnly)
    );
    assert_eq!(
        text::encode(&welcome, &mut out),
        Err(EncodeError::BinaryOnly)
    );
    // A text agent with a key says an ordinary Hello.
    let mut a: AgentEnd = LinkCore::text(n("rover1"));
    let mut e: ExecutiveEnd = LinkCore::text(n("basestation"));
    assert_eq!(
        receive(&mut e, &say_hello(&mut a, 1)),
        [ToExecutive::Hello(hello())]
    );
}
