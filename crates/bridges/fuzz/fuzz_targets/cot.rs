#![no_main]
//! Any bytes as a TAK stream: the framer cuts it into events within its bound, the decoder
//! reads each or refuses it typed, never panics; what it reads encodes to a document that
//! reads back to the same event (after the first reading has normalised it).

use bridges::cot::{self, Frame, Framer};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut framer = Framer::default();
    let mut frames = Vec::new();
    for chunk in data.chunks(97) {
        frames.extend(framer.push(chunk));
    }
    frames.push(Frame::Event(data.to_vec()));
    for f in frames {
        let Frame::Event(bytes) = f else { continue };
        if let Ok(e) = cot::decode(&bytes) {
            let once = cot::encode(&e);
            let back = cot::decode(once.as_bytes()).expect("our own encoding reads back");
            assert_eq!(cot::encode(&back), once);
        }
    }
});
