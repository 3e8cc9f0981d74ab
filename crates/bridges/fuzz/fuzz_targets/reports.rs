#![no_main]
//! Any text: the JSON-lines RF, Remote ID and acoustic report readers return readings or
//! line errors, never panic (non-ASCII and overlong values included).

use bridges::reports::{acoustic_lines, remote_id_lines, rf_detection, rf_lines};
use libfuzzer_sys::fuzz_target;

const FRAME: bridges::geo::LocalFrame = bridges::geo::LocalFrame {
    lat0_deg: 43.70,
    lon0_deg: 10.30,
    alt0_m: 0.0,
};

fuzz_target!(|data: &[u8]| {
    let s = String::from_utf8_lossy(data);
    let _ = rf_lines(&s);
    let _ = acoustic_lines(&s);
    let _ = remote_id_lines(&s, &FRAME);
    let _ = rf_detection(&s, 0.0);
});
