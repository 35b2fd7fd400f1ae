//! Arbitrary bodies, sealed with a valid CRC so they reach the signature check, into
//! both ends of a link that requires signatures: nothing unsigned or forged may come
//! out, no session may open, and nothing may panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use protocol::frame::{self, MAX_BODY, MAX_FRAME};
use protocol::{Key, LinkCore, ToAgent, ToExecutive, Verifier, name};

/// Feeds `data` as it is and sealed to one end; expands per direction, as the two
/// ends are different types.
macro_rules! check {
    ($end:expr, $data:expr) => {{
        let mut end = $end;
        let data: &[u8] = $data;
        let mut accepted = 0u32;
        let _ = end.feed(data, |_| accepted += 1);
        let _ = end.feed(&[0], |_| accepted += 1);

        let len = data.len().min(MAX_BODY - frame::CRC_LEN);
        let mut body = [0u8; MAX_BODY];
        body[..len].copy_from_slice(&data[..len]);
        let mut sealed = [0u8; MAX_FRAME];
        if let Ok(n) = frame::seal(&mut body, len, &mut sealed) {
            let _ = end.feed(&sealed[..n], |_| accepted += 1);
        }
        // Forging a 128-bit tag by chance is out of reach of any fuzzer run.
        assert_eq!(accepted, 0);
        assert_eq!(end.sessions_opened(), 0);
    }};
}

fuzz_target!(|data: &[u8]| {
    let verifier = || Some(Verifier::new(Key::new([0x11; 32]), true));
    let Some(id) = name("fuzz") else { return };
    check!(LinkCore::<ToAgent, ToExecutive>::binary(id.clone(), None, verifier()), data);
    check!(LinkCore::<ToExecutive, ToAgent>::binary(id, None, verifier()), data);
});
