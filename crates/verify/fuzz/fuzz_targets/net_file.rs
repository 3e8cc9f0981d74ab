#![no_main]
//! Any bytes as a net file: loading it gives a net or located errors, never a panic, a stack
//! overflow or an exhausted heap; a net that loads builds, and its mutants are made without
//! panicking. Seeded from the shipped coastal net, so most inputs are near-valid nets.

use libfuzzer_sys::fuzz_target;

const COASTAL: &str = include_str!("../../../../nets/coastal.toml");

fuzz_target!(|data: &[u8]| {
    // Half the inputs splice the bytes into the coastal net, so the fuzzer works on nets,
    // not on TOML syntax errors.
    let text = if data.first().is_some_and(|b| b % 2 == 0) && data.len() > 3 {
        let at = usize::from(u16::from_le_bytes([data[1], data[2]])) % COASTAL.len();
        let at = (0..=at).rev().find(|i| COASTAL.is_char_boundary(*i)).unwrap_or(0);
        format!("{}{}{}", &COASTAL[..at], String::from_utf8_lossy(&data[3..]), &COASTAL[at..])
    } else {
        String::from_utf8_lossy(data).into_owned()
    };
    if let Ok(spec) = netspec::parse_net("fuzz.toml", &text) {
        let _ = spec.build();
        for e in spec.transitions.iter().filter_map(|t| t.guard.as_deref()) {
            let _ = netspec::reads_time(e);
        }
    }
    // Making the mutants serialises the net dozens of times: one input in eight, so the
    // fuzzer's time goes mostly to the loader.
    if text.len() < 64 * 1024 && data.first().is_some_and(|b| b % 8 == 1) {
        let _ = verify::mutants::mutants(&text);
    }
});
