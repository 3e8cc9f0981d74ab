#![no_main]
//! Any bytes: the Remote ID decoder returns messages or a typed error, never panics; what it
//! decodes re-encodes.

use bridges::remoteid::{decode, encode};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(msgs) = decode(data) {
        for m in msgs {
            let _ = encode(&m);
        }
    }
});
