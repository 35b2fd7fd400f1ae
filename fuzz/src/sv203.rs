//! The SV203 reply parser (`rover_fw::drivers::sv203`), through the driver's reads.
//!
//! The input is a run of queries, each `[kind, length, reply...]`: the board answers
//! the query's line with `reply`. Every result must be what the reply says by the
//! rules of devices.md §1 (decimal digits, then CR; LFs before the digits skipped),
//! worked out here independently of the driver.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use rover_fw::drivers::mock::{MockDelay, MockSerial};
use rover_fw::drivers::sv203::{BoardId, LINE_END, Sv203, Sv203Config, Sv203Error};

/// Digits of the longest answer the driver takes (the boards send at most five).
const MAX_DIGITS: usize = 5;
/// Bytes the driver reads for one answer before it gives up: digits, leading LFs
/// and the CR.
const MAX_REPLY_BYTES: usize = MAX_DIGITS + 4;
/// Longest help text the driver keeps.
const MAX_HELP_BYTES: usize = 2048;

/// What one query should give.
#[derive(Debug, PartialEq, Eq)]
enum Want {
    Value(u16),
    BadReply,
    Timeout,
}

/// Arbitrary bytes as a run of queries and the boards' replies.
pub fn sv203_reply(data: &[u8]) {
    let replies: Arc<Mutex<VecDeque<Vec<u8>>>> = Arc::default();
    let queue = Arc::clone(&replies);
    // The board answers a whole line (one ending in CR), once per query.
    let serial = MockSerial::with_responder(move |written| match written.last() {
        Some(&LINE_END) => queue
            .lock()
            .map_or(vec![], |mut q| q.pop_front().unwrap_or_default()),
        _ => vec![],
    });
    let mut board = Sv203::new(serial, MockDelay::default(), Sv203Config::default());
    let mut rest = data;
    while let [kind, len, tail @ ..] = rest {
        let n = usize::from(*len).min(tail.len());
        let (reply, after) = tail.split_at(n);
        rest = after;
        if let Ok(mut q) = replies.lock() {
            q.clear();
            q.push_back(reply.to_vec());
        }
        query(&mut board, *kind, reply);
    }
}

fn query(board: &mut Sv203<MockSerial, MockDelay>, kind: u8, reply: &[u8]) {
    let id = BoardId(1 + kind % 2);
    let want = parse(reply);
    match (kind >> 1) % 4 {
        0 => {
            let got = board.read_adc(id, 1 + (kind >> 3) % 5);
            check(kind, reply, want, got.map(u32::from));
        }
        1 => {
            let got = board.read_ram(id, kind);
            check(kind, reply, narrow(want), got.map(u32::from));
        }
        2 => {
            let got = board.spi_in(id);
            check(kind, reply, narrow(want), got.map(u32::from));
        }
        _ => {
            let got = board.help(id);
            let kept = &reply[..reply.len().min(MAX_HELP_BYTES)];
            match got {
                Ok(text) => assert_eq!(text, String::from_utf8_lossy(kept), "help {reply:02x?}"),
                Err(Sv203Error::Timeout { .. }) => assert!(kept.is_empty(), "help timed out"),
                Err(e) => panic!("help failed with {e:?} on {reply:02x?}"),
            }
        }
    }
}

/// The answer `reply` gives by the rules of devices.md §1.
fn parse(reply: &[u8]) -> Want {
    let mut value = 0u32;
    let mut digits = 0;
    for i in 0..MAX_REPLY_BYTES {
        let Some(&byte) = reply.get(i) else {
            return Want::Timeout;
        };
        match byte {
            b'0'..=b'9' if digits < MAX_DIGITS => {
                value = value * 10 + u32::from(byte - b'0');
                digits += 1;
            }
            LINE_END if digits > 0 => {
                return u16::try_from(value).map_or(Want::BadReply, Want::Value);
            }
            b'\n' if digits == 0 => {}
            _ => return Want::BadReply,
        }
    }
    Want::BadReply
}

/// A byte-sized read: a value above 255 is a bad reply.
fn narrow(want: Want) -> Want {
    match want {
        Want::Value(v) if v > 255 => Want::BadReply,
        other => other,
    }
}

fn check<E: core::fmt::Debug>(kind: u8, reply: &[u8], want: Want, got: Result<u32, Sv203Error<E>>) {
    let got = match got {
        Ok(v) => Want::Value(u16::try_from(v).expect("reads give at most 16 bits")),
        Err(Sv203Error::BadReply { .. }) => Want::BadReply,
        Err(Sv203Error::Timeout { .. }) => Want::Timeout,
        Err(e) => panic!("query {kind:#04x} failed with {e:?}"),
    };
    assert_eq!(got, want, "query {kind:#04x}, reply {reply:02x?}");
}
