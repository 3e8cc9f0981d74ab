#![no_main]
//! Any bytes as a property: it parses or is a typed error, never a panic or a stack overflow
//! (issue 18: 10,000 nested parentheses aborted `gswarm verify`).

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(p) = verify::parse(&text) {
        let _ = p.constants();
    }
});
