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
    let (mut agent_frames, mut exec_frames) = (0u64, 0u64);
    to_agent.feed(data, |_| agent_frames += 1);
    to_exec.feed(data, |_| exec_frames += 1);
    // Every run that a delimiter ends is one frame or one drop; empty runs (back-to-back
    // delimiters) are neither. The run after the last delimiter is still pending.
    let mut runs: Vec<&[u8]> = data.split(|b| *b == frame::DELIMITER).collect();
    let trailing = runs.pop().unwrap_or_default();
    let ended = runs.iter().filter(|run| !run.is_empty()).count() as u64;
    assert_eq!(agent_frames + to_agent.stats().total(), ended);
    assert_eq!(exec_frames + to_exec.stats().total(), ended);
    assert_eq!(to_agent.pending(), trailing.len().min(MAX_FRAME));
    assert_eq!(to_exec.pending(), trailing.len().min(MAX_FRAME));

    let len = data.len().min(MAX_BODY - frame::CRC_LEN);
    let mut body = [0u8; MAX_BODY];
    body[..len].copy_from_slice(&data[..len]);
    let mut sealed = [0u8; MAX_FRAME];
    if let Ok(n) = frame::seal(&mut body, len, &mut sealed) {
        let mut agent = FrameDecoder::<ToAgent>::default();
        let mut exec = FrameDecoder::<ToExecutive>::default();
        let (mut agent_out, mut exec_out) = (0u64, 0u64);
        agent.feed(&sealed[..n], |_| agent_out += 1);
        exec.feed(&sealed[..n], |_| exec_out += 1);
        // A sealed body is one non-empty run and one delimiter.
        assert_eq!(agent_out + agent.stats().total(), 1);
        assert_eq!(exec_out + exec.stats().total(), 1);
    }
});
