#![no_main]
//! Any bytes: the MAVLink link returns messages or typed refusals, never panics.

use bridges::mavlink::Link;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut signed = Link::new(7, 1, Some([9; 32]), 0);
    let _ = signed.decode(data);
    let mut open = Link::new(7, 1, None, 0);
    let _ = open.decode(data);
});
