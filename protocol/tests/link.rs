//! Whole exchanges between an executive and an agent over the in-memory transport.

use protocol::image::{Reassembler, split};
use protocol::link::{LinkError, POLL_BUDGET};
use protocol::transport::{Transport, memory_pair};
use protocol::*;

type ExecutiveLink<T> = Link<T, ToAgent, ToExecutive>;
type AgentLink<T> = Link<T, ToExecutive, ToAgent>;

fn n(s: &str) -> Name {
    name(s).unwrap()
}

fn hello() -> ToExecutive {
    ToExecutive::Hello(Hello {
        name: n("rover1"),
        kind: AgentKind::Rover,
        competences: heapless::Vec::from_slice(&[n("CAMERA")]).unwrap(),
        protocol_version: PROTOCOL_VERSION,
        nonce: None,
    })
}

fn hello_of(m: ToExecutive) -> Hello {
    match m {
        ToExecutive::Hello(h) => h,
        other => panic!("not a Hello: {other:?}"),
    }
}

fn drain<T: Transport, O, I>(link: &mut Link<T, O, I>) -> Vec<Received<I>>
where
    T::Error: core::fmt::Debug,
    O: serde::Serialize + text::TextMessage + session::SessionMessage,
    I: serde::de::DeserializeOwned
        + text::TextMessage
        + protocol::FiniteValues
        + session::SessionMessage,
{
    let mut out = vec![];
    while let Some(r) = link.poll().unwrap() {
        out.push(r);
    }
    out
}

#[test]
fn a_goto_and_its_completion_travel_over_a_signed_binary_link() {
    let key = Key::new([7; 32]);
    let (a, b) = memory_pair();
    let mut exec: ExecutiveLink<_> = Link::binary(
        a.with_max_chunk(5),
        n("basestation"),
        Some(Signer::new(key.clone())),
        Some(Verifier::new(key.clone(), true)),
    );
    let mut rover: AgentLink<_> = Link::binary(
        b.with_max_chunk(3),
        n("rover1"),
        Some(Signer::new(key.clone())),
        Some(Verifier::new(key, true)),
    );

    rover.hello(&hello_of(hello()), [1; NONCE_LEN]).unwrap();
    let got = drain(&mut exec);
    assert_eq!(got.len(), 1);
    let ToExecutive::Hello(said) = &got[0].message else {
        panic!("not a Hello: {got:?}")
    };
    assert_eq!(
        said.nonce,
        Some([1; NONCE_LEN]),
        "a signed Hello carries its nonce"
    );
    assert_eq!(got[0].origin, Some((n("rover1"), 0)));
    exec.welcome([2; NONCE_LEN]).unwrap();
    assert!(matches!(
        drain(&mut rover)[..],
        [Received {
            message: ToAgent::Welcome { .. },
            ..
        }]
    ));

    // The agent's first frame in the session opens it at the executive too.
    rover
        .send(&ToExecutive::Arrived { x: 0.0, y: 0.0 })
        .unwrap();
    assert_eq!(drain(&mut exec).len(), 1);
    exec.send(&ToAgent::Goto { x: 3.0, y: -1.0 }).unwrap();
    let got = drain(&mut rover);
    assert_eq!(got[0].message, ToAgent::Goto { x: 3.0, y: -1.0 });

    rover
        .send(&ToExecutive::Arrived { x: 3.0, y: -1.0 })
        .unwrap();
    rover
        .send(&ToExecutive::TaskCompletion {
            task_type: n("TAKE_PICTURE"),
            task: 4,
            outcome: Outcome::Success,
        })
        .unwrap();
    let got: Vec<_> = drain(&mut exec)
        .into_iter()
        .map(|r| r.origin.unwrap().1)
        .collect();
    assert_eq!(got, [2, 3], "sequence numbers count each frame");
    assert_eq!(exec.stats().total(), 0);
    assert_eq!(rover.stats().total(), 0);
}

#[test]
fn frames_signed_with_another_key_are_dropped_and_the_link_goes_on() {
    let (a, b) = memory_pair();
    let mut exec: ExecutiveLink<_> = Link::binary(
        a,
        n("basestation"),
        None,
        Some(Verifier::new(Key::new([1; 32]), true)),
    );
    let mut intruder: AgentLink<_> =
        Link::binary(b, n("rover1"), Some(Signer::new(Key::new([2; 32]))), None);
    intruder.hello(&hello_of(hello()), [3; NONCE_LEN]).unwrap();
    assert!(drain(&mut exec).is_empty());
    assert_eq!(exec.stats().count(DropReason::BadSignature), 1);
}

#[test]
fn a_legacy_text_agent_talks_to_the_executive() {
    let (a, b) = memory_pair();
    let mut exec: ExecutiveLink<_> = Link::text(a, n("basestation"));
    let mut astronaut: AgentLink<_> = Link::text(b.with_max_chunk(4), n("astronaut0"));
    let help = ToExecutive::Update(Update {
        x: 1.0,
        y: 2.0,
        heading: 0.5,
        speed: 0.0,
        energy: 300.0,
        astronaut: Some(AstronautStatus {
            disabled: false,
            require_help: true,
            help: Some(HelpType::Emergency),
        }),
    });
    astronaut.send(&help).unwrap();
    let got = drain(&mut exec);
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].message, help);
    assert_eq!(got[0].origin, None);
    exec.send(&ToAgent::Stop).unwrap();
    assert_eq!(drain(&mut astronaut)[0].message, ToAgent::Stop);
}

#[test]
fn an_image_crosses_the_link_in_chunks_and_is_reassembled() {
    let (a, b) = memory_pair();
    let mut exec: ExecutiveLink<_> = Link::binary(a, n("basestation"), None, None);
    let mut rover: AgentLink<_> = Link::binary(b, n("rover1"), None, None);
    let image: Vec<u8> = (0..5000u32).map(|i| (i % 253) as u8).collect();
    for chunk in split(1, &image).unwrap() {
        rover.send(&ToExecutive::Image(chunk)).unwrap();
    }
    let mut r = Reassembler::new(1 << 20, 2000, 2);
    let mut whole = None;
    for got in drain(&mut exec) {
        if let ToExecutive::Image(chunk) = got.message {
            whole = r.accept(&chunk, 0).unwrap().or(whole);
        }
    }
    assert_eq!(whole, Some(image));
}

#[test]
fn a_dropped_peer_is_reported_not_hung_on() {
    let (a, b) = memory_pair();
    let mut exec: ExecutiveLink<_> = Link::binary(a, n("basestation"), None, None);
    drop(b);
    assert!(matches!(exec.poll(), Err(LinkError::Transport(_))));
    assert!(matches!(
        exec.send(&ToAgent::Stop),
        Err(LinkError::Transport(_))
    ));
}

/// A broken transport: fills the buffer and claims one byte more.
struct Overreporting;

impl Transport for Overreporting {
    type Error = core::convert::Infallible;

    fn send_frame(&mut self, _: &[u8]) -> Result<(), Self::Error> {
        Ok(())
    }

    fn recv(&mut self, buf: &mut [u8]) -> Result<usize, Self::Error> {
        buf.fill(0x55);
        Ok(buf.len() + 1)
    }
}

#[test]
fn a_transport_that_reports_more_bytes_than_its_buffer_is_an_error_not_a_panic() {
    let mut exec: ExecutiveLink<_> = Link::binary(Overreporting, n("basestation"), None, None);
    let err = exec.poll().unwrap_err();
    assert!(
        matches!(err, LinkError::RecvOverrun { reported, capacity } if reported == capacity + 1),
        "{err:?}"
    );
    // The bytes it claimed were never decoded, and the link can be polled again.
    assert!(matches!(exec.poll(), Err(LinkError::RecvOverrun { .. })));
    assert_eq!(exec.stats().total(), 0);
}

/// A peer that never pauses: `garbage` bytes without a delimiter, then whatever was
/// queued behind them; counts what it handed out.
struct Firehose {
    garbage: usize,
    then: Vec<u8>,
    handed_out: usize,
}

impl Transport for Firehose {
    type Error = core::convert::Infallible;

    fn send_frame(&mut self, _: &[u8]) -> Result<(), Self::Error> {
        Ok(())
    }

    fn recv(&mut self, buf: &mut [u8]) -> Result<usize, Self::Error> {
        let mut n = 0;
        for slot in buf.iter_mut() {
            let at = self.handed_out + n;
            let Some(byte) = (if at < self.garbage {
                Some(0x55)
            } else {
                self.then.get(at - self.garbage).copied()
            }) else {
                break;
            };
            *slot = byte;
            n += 1;
        }
        self.handed_out += n;
        Ok(n)
    }
}

impl Firehose {
    /// `garbage` bytes, a delimiter that ends them, then a Hello from rover1.
    fn before_a_hello(garbage: usize) -> Self {
        let mut then = vec![protocol::frame::DELIMITER];
        let mut out = [0u8; protocol::frame::MAX_FRAME];
        let envelope = Envelope::new(n("rover1"), 0, hello());
        let len = protocol::frame::encode(&envelope, None, &mut out).unwrap();
        then.extend_from_slice(&out[..len]);
        Self {
            garbage,
            then,
            handed_out: 0,
        }
    }
}

#[test]
fn one_poll_decodes_a_bounded_number_of_bytes_from_a_peer_that_never_pauses() {
    let garbage = 100 * POLL_BUDGET;
    let firehose = Firehose::before_a_hello(garbage);
    let mut exec: ExecutiveLink<_> = Link::binary(firehose, n("basestation"), None, None);
    assert_eq!(exec.poll().unwrap(), None);
    // The link may hold bytes read but not yet decoded: less than one read's worth.
    let read = exec.release().handed_out;
    assert!(
        (POLL_BUDGET..POLL_BUDGET + 64).contains(&read),
        "read {read} bytes"
    );

    // Nothing is lost to the budget: polling on reaches the frame behind the garbage.
    let firehose = Firehose::before_a_hello(garbage);
    let mut exec: ExecutiveLink<_> = Link::binary(firehose, n("basestation"), None, None);
    let mut polls = 0;
    let got = loop {
        polls += 1;
        if let Some(r) = exec.poll().unwrap() {
            break r;
        }
        assert!(polls < 1000, "the frame never came out");
    };
    assert_eq!(got.message, hello());
    assert_eq!(polls, 101);
    assert_eq!(exec.stats().count(DropReason::TooLong), 1);
}
