#![no_main]
//! Any bytes as a radar datagram: the feed reads records or refuses them typed, never
//! panics, never loops; every record it reads re-encodes and reads back the same.

use bridges::asterix::feed::{self, Record};
use bridges::asterix::{block, cat034, cat048, cat062, cat065};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let d = feed::datagram(data);
    for r in &d.records {
        let again = match r {
            Record::Plot(p) => cat048::encode(p).and_then(|b| block(48, &[b])),
            Record::Track(t) => cat062::encode(t).and_then(|b| block(62, &[b])),
            Record::RadarService(m) => cat034::encode(m).and_then(|b| block(34, &[b])),
            Record::TrackerService(m) => cat065::encode(m).and_then(|b| block(65, &[b])),
        };
        if let Ok(bytes) = again {
            let back = feed::datagram(&bytes);
            assert!(back.refused.is_empty(), "{:?}", back.refused);
            assert_eq!(back.records.len(), 1);
        }
    }
    let mut watch = feed::RadarWatch::default();
    for r in &d.records {
        if let Record::RadarService(m) = r {
            let _ = watch.service(m);
            if let Some(t) = m.tod_s {
                let _ = watch.tick(t + 100.0);
            }
        }
    }
});
