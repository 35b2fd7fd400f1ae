//! Arbitrary bytes into the binary frame decoder, both directions: it must never
//! panic, and every delimited run must end as a frame or a counted drop. The input is
//! fed twice: as it is (exercising COBS, lengths and the CRC) and sealed with a valid
//! CRC (exercising the version check, postcard decoding and the signature block).
#![no_main]

use libfuzzer_sys::fuzz_target;
use protocol::frame::{self, MAX_BODY, MAX_FRAME};
use protocol::{FrameDecoder, ToAgent, ToExecutive};

fuzz_target!(|data: &[u8]| {
    let mut to_agent = FrameDecoder::<ToAgent>::default();
    let mut to_exec = FrameDecoder::<ToExecutive>::default();
    let mut frames = 0u64;
    to_agent.feed(data, |_| frames += 1);
    to_exec.feed(data, |_| {});
    let delimiters = data.iter().filter(|b| **b == 0).count() as u64;
    assert!(frames + to_agent.stats().total() <= delimiters);

    let len = data.len().min(MAX_BODY - frame::CRC_LEN);
    let mut body = [0u8; MAX_BODY];
    body[..len].copy_from_slice(&data[..len]);
    let mut sealed = [0u8; MAX_FRAME];
    if let Ok(n) = frame::seal(&mut body, len, &mut sealed) {
        let mut agent = FrameDecoder::<ToAgent>::default();
        let mut exec = FrameDecoder::<ToExecutive>::default();
        let mut out = 0u64;
        agent.feed(&sealed[..n], |_| out += 1);
        exec.feed(&sealed[..n], |_| {});
        assert!(out + agent.stats().total() <= 1);
    }
});
