//! Encode + decode throughput of the Update message in both framings.
//!
//! `cargo bench -p protocol --bench codec`

// criterion's macros generate the bench's public entry points without docs.
#![allow(missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use protocol::frame::{self, Envelope, FrameDecoder};
use protocol::text::{self, TextDecoder};
use protocol::*;

fn update() -> ToExecutive {
    ToExecutive::Update(Update {
        x: 12.0,
        y: 3.25,
        heading: 1.571,
        speed: 0.08,
        energy: 950.5,
        astronaut: None,
    })
}

fn binary_round_trip(c: &mut Criterion) {
    let envelope = Envelope::new(name("rover1").unwrap(), 1, update());
    let mut group = c.benchmark_group("update");
    group.throughput(Throughput::Elements(1));
    group.bench_function("binary encode+decode", |b| {
        let mut decoder = FrameDecoder::<ToExecutive>::default();
        let mut out = [0u8; frame::MAX_FRAME];
        b.iter(|| {
            let n = frame::encode(black_box(&envelope), None, &mut out).unwrap();
            let mut got = 0;
            decoder.feed(&out[..n], |e| got += e.seq);
            black_box(got)
        })
    });
    group.bench_function("binary signed encode+verify", |b| {
        let key = Key::new([3; 32]);
        let signer = Signer::new(key.clone());
        let verifier = Verifier::new(key, true);
        let session = SessionId {
            agent: [1; NONCE_LEN],
            executive: [2; NONCE_LEN],
        };
        let mut decoder = FrameDecoder::<ToExecutive>::new();
        let mut out = [0u8; frame::MAX_FRAME];
        let mut counter = 0u64;
        b.iter(|| {
            counter += 1;
            let signing = frame::Signing {
                signer: &signer,
                session,
                counter,
            };
            let n = frame::encode(black_box(&envelope), Some(signing), &mut out).unwrap();
            let mut got = 0;
            for &byte in &out[..n] {
                let checked = decoder.push_with(byte, |d| {
                    let sig = d.signature.ok_or(DropReason::Unsigned)?;
                    verifier
                        .check(&session, d.signed, &sig)
                        .map(|()| d.envelope)
                });
                if let Some(e) = checked {
                    got += e.seq;
                }
            }
            black_box(got)
        })
    });
    group.bench_function("text encode+decode", |b| {
        let message = update();
        let mut decoder = TextDecoder::<ToExecutive>::new();
        let mut out = [0u8; text::MAX_TEXT_FRAME];
        b.iter(|| {
            let n = text::encode(black_box(&message), &mut out).unwrap();
            let mut got = 0;
            decoder.feed(&out[..n], |_| got += 1);
            black_box(got)
        })
    });
    group.finish();
}

criterion_group!(benches, binary_round_trip);
criterion_main!(benches);
