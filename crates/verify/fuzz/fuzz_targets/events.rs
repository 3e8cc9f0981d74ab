#![no_main]
//! Any bytes as an input-event file: every line is an event or a typed error, never a panic.

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    for item in netspec::parse_inputs(&text) {
        let _ = item.map(|e| e.at);
    }
});
