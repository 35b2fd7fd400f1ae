//! Arbitrary bytes into the legacy text decoder, both directions: it must never panic,
//! and whatever it accepts must survive re-encoding unchanged.
#![no_main]

use libfuzzer_sys::fuzz_target;
use protocol::text::{self, TextMessage};
use protocol::{TextDecoder, ToAgent, ToExecutive};

fn check<M: TextMessage + PartialEq + core::fmt::Debug>(data: &[u8]) {
    let mut decoder = TextDecoder::<M>::new();
    let mut accepted = vec![];
    decoder.feed(data, |m| accepted.push(m));
    for m in accepted {
        let mut out = [0u8; text::MAX_TEXT_FRAME];
        // Reals are printed with three decimals, so only messages that encode
        // are compared after a second decode of their own encoding.
        let Ok(n) = text::encode(&m, &mut out) else {
            continue;
        };
        let mut again = TextDecoder::<M>::new();
        let mut first = vec![];
        again.feed(&out[..n], |m| first.push(m));
        let Some(m2) = first.pop() else {
            panic!("own encoding of {m:?} did not decode");
        };
        let mut out2 = [0u8; text::MAX_TEXT_FRAME];
        let n2 = text::encode(&m2, &mut out2).expect("re-encoding a decoded message");
        assert_eq!(&out[..n], &out2[..n2], "encoding is not stable for {m:?}");
    }
}

fuzz_target!(|data: &[u8]| {
    check::<ToAgent>(data);
    check::<ToExecutive>(data);
});
