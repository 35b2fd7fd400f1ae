//! Arbitrary bodies, sealed with a valid CRC so they reach the signature check, into a
//! decoder that requires signatures: nothing unsigned or forged may come out, and
//! nothing may panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use protocol::frame::{self, MAX_BODY, MAX_FRAME};
use protocol::{FrameDecoder, Key, ToExecutive, Verifier};

fuzz_target!(|data: &[u8]| {
    let mut decoder =
        FrameDecoder::<ToExecutive>::new(Some(Verifier::new(Key::new([0x11; 32]), true)));
    let mut accepted = 0u32;
    decoder.feed(data, |_| accepted += 1);
    decoder.feed(&[0], |_| accepted += 1);

    let len = data.len().min(MAX_BODY - frame::CRC_LEN);
    let mut body = [0u8; MAX_BODY];
    body[..len].copy_from_slice(&data[..len]);
    let mut sealed = [0u8; MAX_FRAME];
    if let Ok(n) = frame::seal(&mut body, len, &mut sealed) {
        decoder.feed(&sealed[..n], |_| accepted += 1);
    }
    // Forging a 128-bit tag by chance is out of reach of any fuzzer run.
    assert_eq!(accepted, 0);
});
