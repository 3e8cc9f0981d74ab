#![no_main]
//! Any text: the ONVIF metadata parser returns frames or a typed error, never panics.

use bridges::onvif::parse;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(s) = std::str::from_utf8(data) {
        let _ = parse(s);
    }
});
