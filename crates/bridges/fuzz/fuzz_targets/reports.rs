#![no_main]
//! Any text: the JSON-lines RF and acoustic report readers return readings or line errors.

use bridges::reports::{acoustic_lines, rf_detection, rf_lines};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(s) = std::str::from_utf8(data) {
        let _ = rf_lines(s);
        let _ = acoustic_lines(s);
        let _ = rf_detection(s, 0.0);
    }
});
