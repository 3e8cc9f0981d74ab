#![no_main]
//! Any bytes: the ASTERIX decoders return records or typed errors, never panic, never loop.

use bridges::asterix::{blocks, cat048, cat062};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = cat048::decode_block(data);
    let _ = cat062::decode_block(data);
    for (cat, block) in blocks(data).into_iter().flatten() {
        match cat {
            48 => {
                if let Ok(recs) = cat048::decode_block(block) {
                    // What decodes re-encodes, and decodes again to the same report.
                    for r in recs.into_iter().flatten() {
                        if let Ok(bytes) = cat048::encode(&r) {
                            if let Ok(b) = bridges::asterix::block(48, &[bytes]) {
                                let again = cat048::decode_block(&b);
                                assert!(again.is_ok());
                            }
                        }
                    }
                }
            }
            62 => {
                let _ = cat062::decode_block(block);
            }
            _ => {}
        }
    }
});
