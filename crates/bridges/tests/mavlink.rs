//! The MAVLink link on its own: what it signs it reads back, under any key and sequence;
//! tampering is refused; no input panics it.

use bridges::mavlink::{
    command, command_int, guided, mission_items, Command, Geo, Link, Rejection,
};
use mavlink::dialects::common::MavMessage;
use proptest::prelude::*;

fn messages(lat: f64, lon: f64, alt: f64) -> Vec<MavMessage> {
    let t = (7, 1);
    let mut v = vec![
        command(t, Command::Arm),
        command(t, Command::Land),
        command(t, Command::ReturnToLaunch),
        command(t, Command::Mode(4)),
        command_int(t, Command::Land),
        guided(
            t,
            Geo {
                lat_deg: lat,
                lon_deg: lon,
                alt_m: alt,
            },
        ),
    ];
    v.extend(
        mission_items(
            t,
            &[Geo {
                lat_deg: lat,
                lon_deg: lon,
                alt_m: alt,
            }],
        )
        .into_iter()
        .map(MavMessage::MISSION_ITEM_INT),
    );
    v
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn what_we_sign_we_read_back(key in any::<[u8; 32]>(), lat in -90.0f64..90.0, lon in -180.0f64..180.0, alt in 0.0f64..500.0, signed in any::<bool>()) {
        let key = signed.then_some(key);
        let mut tx = Link::new(255, 190, key, 1);
        let mut rx = Link::new(7, 1, key, 1);
        let sent = messages(lat, lon, alt);
        let bytes: Vec<u8> = sent.iter().flat_map(|m| tx.encode(m)).collect();
        let got: Vec<MavMessage> = rx.decode(&bytes).into_iter().map(|r| r.map(|(_, m)| m)).collect::<Result<_, _>>().expect("all accepted");
        let n = sent.len();
        prop_assert_eq!(got, sent);
        prop_assert_eq!(rx.stats.accepted as usize, n);
    }

    #[test]
    fn any_flipped_byte_is_refused_or_harmless_and_nothing_panics(bytes in prop::collection::vec(any::<u8>(), 0..400), at in any::<prop::sample::Index>(), bit in 0u8..8) {
        let mut rx = Link::new(7, 1, Some([9; 32]), 0);
        let _ = rx.decode(&bytes);
        let mut tx = Link::new(255, 190, Some([9; 32]), 0);
        let mut frame = tx.encode(&command((7, 1), Command::Arm));
        let k = at.index(frame.len());
        frame[k] ^= 1 << bit;
        let mut rx = Link::new(7, 1, Some([9; 32]), 0);
        // A flipped bit never yields the original command accepted under a valid signature.
        for (_, m) in rx.decode(&frame).into_iter().flatten() {
            prop_assert!(m != command((7, 1), Command::Arm), "tampered frame accepted as the original");
        }
    }
}

#[test]
fn a_replayed_signed_frame_is_refused() {
    let mut tx = Link::new(255, 190, Some([5; 32]), 0);
    let frame = tx.encode(&command((7, 1), Command::Arm));
    let mut rx = Link::new(7, 1, Some([5; 32]), 0);
    assert!(rx.decode(&frame)[0].is_ok());
    assert!(
        matches!(rx.decode(&frame)[0], Err(Rejection::BadSignature { .. })),
        "same timestamp again: a replay"
    );
    assert_eq!(rx.stats.bad_signature, 1);
}

#[test]
fn the_fuzz_seed_is_a_signed_command() {
    // crates/bridges/fuzz/corpus/mavlink/arm.bin: a COMMAND_LONG (arm) signed with [9; 32].
    // Its signature timestamp is from when it was made, so a signing link would now refuse
    // it as a stale stream; its structure is read without verification.
    let seed = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fuzz/corpus/mavlink/arm.bin"
    ))
    .expect("seed");
    let mut rx = Link::new(7, 1, None, 0);
    let got = rx.decode(&seed);
    assert_eq!(got.len(), 1);
    assert!(matches!(&got[0], Ok((_, m)) if *m == command((7, 1), Command::Arm)));
}

/// Every frame a datagram holds is accepted or refused, counted either way: a bad CRC, a
/// length that runs past the datagram, bytes between frames and an unknown message id are
/// each a `Malformed` refusal, and the good frames around them are still read.
#[test]
fn bad_crc_bad_length_and_stray_bytes_are_counted_and_the_good_frames_kept() {
    let mut tx = Link::new(255, 190, Some([5; 32]), 0);
    let good = |tx: &mut Link| tx.encode(&command((7, 1), Command::Arm));
    let first = good(&mut tx);
    // After a bad CRC the split resumes at the next start byte (the length may be what was
    // corrupted), so a start byte inside the refused frame would begin a false frame there.
    // The signature's timestamp comes from the clock, so its bytes differ from run to run
    // (about one run in eleven held one): the frame is taken among those with none.
    let bad_crc = (0..1000)
        .map(|_| {
            let mut f = good(&mut tx);
            let n = f.len();
            // The CRC sits just before the 13-byte signature.
            f[n - 14] ^= 0xff;
            f
        })
        .find(|f| !f[1..].iter().any(|b| *b == 0xfd || *b == 0xfe))
        .expect("a frame with no start byte after its first");
    let third = good(&mut tx);
    let mut unknown = good(&mut tx);
    // Message id 0xfffffe is not in the common dialect.
    unknown[7..10].copy_from_slice(&[0xfe, 0xff, 0xff]);
    let fifth = good(&mut tx);
    let mut cut = good(&mut tx);
    cut.truncate(cut.len() - 5);
    let datagram = [
        first,
        bad_crc,
        third,
        vec![0x00, 0x11, 0x22],
        unknown,
        fifth,
        cut,
    ]
    .concat();
    let mut rx = Link::new(7, 1, Some([5; 32]), 0);
    let got = rx.decode(&datagram);
    let why: Vec<String> = got
        .iter()
        .map(|r| match r {
            Ok(_) => "ok".to_string(),
            Err(Rejection::Malformed { why }) => why.clone(),
            Err(other) => format!("{other:?}"),
        })
        .collect();
    assert_eq!(why.len(), 7, "{why:?}");
    assert_eq!(why[0], "ok");
    assert!(why[1].contains("bad CRC"), "{why:?}");
    assert_eq!(why[2], "ok");
    assert!(why[3].contains("3 bytes outside any frame"), "{why:?}");
    assert!(why[4].contains("not in the dialect"), "{why:?}");
    assert_eq!(why[5], "ok");
    assert!(why[6].contains("cut short"), "{why:?}");
    assert_eq!((rx.stats.accepted, rx.stats.malformed), (3, 4));
}
