//! The floor the signatures set (issue 22): a bare ed25519 signature and its strict check,
//! decoding a registered public key, and a node's seal and its opening on a forward the size
//! a sector sends, each in the same process, so the seal's own overhead over the bare
//! signature is read as a difference.
//!
//!   cargo bench -p authority --bench crypto

use criterion::{criterion_group, criterion_main, Criterion};
use ed25519_dalek::{Signer, SigningKey, Verifier, VerifyingKey};
use std::hint::black_box;

const DEPLOYMENT: &str = "bench/crypto";
const ADDRESS: &str = "gswarm/s0/coord/ConfirmedThreat";

fn crypto(c: &mut Criterion) {
    // A forwarded ConfirmedThreat is about 700 bytes of input line.
    let line = format!(
        r#"{{"at": 18.0, "token": {{"label": "ConfirmedThreat", "topics": ["coord/ConfirmedThreat"], "source": "sector/s0", "confidence": 0.86, "ttl_s": 120, "payload": {{"target": "trk-s0-1", "pos": {{"$pos": [810.0, 2390.0, 119.0]}}, "evidence": "{}"}}}}}}"#,
        "e".repeat(480)
    );
    let key = authority::Key::from_seed("s0/relay", "sector/s0", [7; 32]);
    let start = authority::Utc(0);
    let mut reg = key.registration(&[], None, start, authority::Utc(i64::MAX / 2));
    reg.relay = true;
    let registry = authority::Registry {
        keys: vec![reg],
        ..Default::default()
    };
    let now = authority::Utc(1);
    let sealed = authority::seal(&key, DEPLOYMENT, ADDRESS, &line);
    assert!(registry.unseal(&sealed, now, DEPLOYMENT, ADDRESS).is_ok());

    let sk = SigningKey::from_bytes(&[7; 32]);
    let vk = sk.verifying_key();
    let pk = vk.to_bytes();
    let sig = sk.sign(line.as_bytes());
    let mut g = c.benchmark_group("crypto");
    g.bench_function("ed25519_sign", |b| {
        b.iter(|| sk.sign(black_box(line.as_bytes())))
    });
    g.bench_function("ed25519_verify_strict", |b| {
        b.iter(|| vk.verify_strict(black_box(line.as_bytes()), &sig))
    });
    g.bench_function("ed25519_verify", |b| {
        b.iter(|| vk.verify(black_box(line.as_bytes()), &sig))
    });
    g.bench_function("public_key_decode", |b| {
        b.iter(|| VerifyingKey::from_bytes(black_box(&pk)))
    });
    g.bench_function("seal", |b| {
        b.iter(|| authority::seal(&key, DEPLOYMENT, ADDRESS, black_box(&line)))
    });
    g.bench_function("unseal", |b| {
        b.iter(|| registry.unseal(black_box(&sealed), now, DEPLOYMENT, ADDRESS))
    });
    g.finish();
}

criterion_group!(benches, crypto);
criterion_main!(benches);
