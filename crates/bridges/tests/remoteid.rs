//! Remote ID messages: byte layout at fixed vectors, round trips, packs, refusals, and the
//! way from a received pack to the RF consultant's verdict.

use agents::consultants::Panel;
use agents::obs::{ObsId, Observation, Reading};
use bridges::geo::LocalFrame;
use bridges::remoteid::{
    decode, encode, encode_pack, observation, Location, Message, Reception, RidError, System,
};
use proptest::prelude::*;
use tbcspn::{Position, Time};

fn location(lat: f64, lon: f64) -> Location {
    Location {
        status: 2,
        direction_deg: Some(195),
        speed_h_mps: Some(9.5),
        speed_v_mps: Some(-1.5),
        lat_deg: lat,
        lon_deg: lon,
        alt_baro_m: Some(120.5),
        alt_geo_m: Some(118.0),
        height_m: Some(100.0),
        height_agl: false,
        h_accuracy: 10,
        v_accuracy: 4,
        baro_accuracy: 3,
        speed_accuracy: 2,
        tenths_since_hour: Some(12345),
        ts_accuracy: 1,
    }
}

#[test]
fn messages_have_the_standard_layout() {
    let b = encode(&Message::BasicId {
        id_type: 1,
        ua_type: 2,
        uas_id: "1596F3EE0A1D".into(),
    })
    .expect("encodes");
    assert_eq!(b[0], 0x02, "type 0, protocol version 2");
    assert_eq!(b[1], 0x12, "serial number id type 1, rotorcraft 2");
    assert_eq!(&b[2..14], b"1596F3EE0A1D");
    assert!(b[14..].iter().all(|x| *x == 0));
    let l = encode(&Message::Location(location(43.7712345, 10.3456789))).expect("encodes");
    assert_eq!(l[0], 0x12);
    assert_eq!(l[1], 0x22, "airborne, EW bit (195 = 15 + 180)");
    assert_eq!(
        (l[2], l[3], l[4] as i8),
        (15, 38, -3),
        "direction 15, 9.5 m/s = 38 × 0.25, −1.5 m/s = −3 × 0.5"
    );
    assert_eq!(i32::from_le_bytes([l[5], l[6], l[7], l[8]]), 437712345);
    assert_eq!(
        u16::from_le_bytes([l[13], l[14]]),
        2241,
        "(120.5 + 1000) / 0.5"
    );
    assert_eq!(u16::from_le_bytes([l[21], l[22]]), 12345);
}

#[test]
fn a_pack_round_trips_and_bad_frames_are_refused() {
    let msgs = vec![
        Message::BasicId {
            id_type: 1,
            ua_type: 2,
            uas_id: "RID-IT-12345".into(),
        },
        Message::Location(location(43.77, 10.34)),
        Message::SelfId {
            description_type: 0,
            text: "coastal survey".into(),
        },
        Message::System(System {
            operator_location_type: 1,
            classification_type: 1,
            operator_lat_deg: 43.76,
            operator_lon_deg: 10.33,
            area_count: 1,
            area_radius_m: 150,
            area_ceiling_m: Some(120.0),
            area_floor_m: Some(0.0),
            category: 1,
            class: 2,
            operator_alt_geo_m: Some(5.0),
            timestamp_s: 250_000_000,
        }),
        Message::OperatorId {
            id_type: 0,
            operator_id: "ITA-OP-0042".into(),
        },
        Message::Authentication { page: [7; 24] },
    ];
    let pack = encode_pack(&msgs).expect("encodes");
    assert_eq!(pack.len(), 3 + 6 * 25);
    assert_eq!(decode(&pack).expect("decodes"), msgs);
    assert_eq!(
        decode(&pack[..40]),
        Err(RidError::BadPack {
            why: "count does not fit the octets"
        })
    );
    let mut big = pack.clone();
    big[1] = 24;
    assert_eq!(
        decode(&big),
        Err(RidError::BadPack {
            why: "message size is not 25"
        })
    );
    assert_eq!(
        decode(&[0x62; 25]),
        Err(RidError::UnknownType { message_type: 6 })
    );
    assert_eq!(decode(&[0x02; 10]), Err(RidError::Length { got: 10 }));
    let mut nested = vec![0xf2, 25, 1];
    nested.extend_from_slice(&[0xf2; 25]);
    assert_eq!(decode(&nested), Err(RidError::NestedPack));
    assert!(matches!(
        encode(&Message::BasicId {
            id_type: 1,
            ua_type: 2,
            uas_id: "X".repeat(21)
        }),
        Err(RidError::Range { .. })
    ));
}

proptest! {
    #[test]
    fn locations_round_trip(lat in -90_0000000i32..90_0000000, lon in -180_0000000i32..180_0000000, dir in 0u16..360, spd in 0u16..255, mult in any::<bool>(), vs in -62i8..=62, alt in 1u16..u16::MAX, ts in 0u16..36000) {
        let l = Location {
            status: 2,
            direction_deg: Some(dir),
            speed_h_mps: Some(if mult && spd < 255 { spd as f64 * 0.75 + 63.75 } else { (spd.min(254)) as f64 * 0.25 }),
            speed_v_mps: Some(vs as f64 * 0.5),
            lat_deg: lat as f64 / 1e7,
            lon_deg: lon as f64 / 1e7,
            alt_baro_m: Some(alt as f64 * 0.5 - 1000.0),
            alt_geo_m: None,
            height_m: Some(alt as f64 * 0.5 - 1000.0),
            height_agl: mult,
            h_accuracy: 3,
            v_accuracy: 2,
            baro_accuracy: 1,
            speed_accuracy: 0,
            tenths_since_hour: Some(ts),
            ts_accuracy: 5,
        };
        let m = Message::Location(l);
        let back = decode(&encode(&m).expect("encodes")).expect("decodes");
        prop_assert_eq!(back, vec![m]);
    }

    #[test]
    fn no_frame_panics_the_decoder(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        let _ = decode(&bytes);
    }
}

#[test]
fn a_received_pack_reaches_the_rf_consultant() {
    let frame = LocalFrame {
        lat0_deg: 43.70,
        lon0_deg: 10.30,
        alt0_m: 0.0,
    };
    let site = Position {
        e_m: 0.0,
        n_m: -200.0,
        u_m: 30.0,
    };
    // A drone 2 km north-east of the site, broadcasting where it is.
    let at = Position {
        e_m: 1414.0,
        n_m: 1214.0,
        u_m: 100.0,
    };
    let (lat, lon, _) = frame.to_geo(&at);
    let pack = encode_pack(&[
        Message::BasicId {
            id_type: 1,
            ua_type: 2,
            uas_id: "RID-IT-77777".into(),
        },
        Message::Location(location(lat, lon)),
    ])
    .expect("encodes");
    let msgs = decode(&pack).expect("decodes");
    let truthful = Reception {
        receiver: "rf-1".into(),
        site,
        bearing_deg: 45.0,
        snr_db: 20.0,
    };
    let r = observation(&msgs, &truthful, &frame).expect("id and location");
    let mut panel = Panel::default();
    let mut out = Vec::new();
    panel.consult(
        &Observation {
            id: ObsId(1),
            t: Time::ZERO,
            reading: Reading::Rf(r),
        },
        &mut out,
    );
    assert_eq!(out[0].head.label(), "LikelyCivilianTraffic");
    // The same broadcast heard from the south-west: it does not come from where it claims.
    let liar = Reception {
        bearing_deg: 225.0,
        ..truthful
    };
    let r = observation(&msgs, &liar, &frame).expect("id and location");
    let mut out = Vec::new();
    let mut panel = Panel::default();
    panel.consult(
        &Observation {
            id: ObsId(2),
            t: Time::ZERO,
            reading: Reading::Rf(r),
        },
        &mut out,
    );
    assert_eq!(out[0].head.label(), "PossibleSpoofing");
    // The local frame round-trips to well under a metre.
    let back = frame.to_local(lat, lon, 100.0);
    assert!((back.e_m - at.e_m).abs() < 1e-6 && (back.n_m - at.n_m).abs() < 1e-6);
}

/// The unknown values and the ranges as the OpenDroneID reference (opendroneid-core-c)
/// encodes them, at the bytes of the documented Location layout (byte 1 status and flags:
/// bit 1 E/W direction segment, bit 0 speed multiplier; byte 2 direction; byte 3 speed;
/// byte 4 vertical speed, int8 × 0.5 m/s): unknown direction is 361° (181 with E/W set),
/// unknown horizontal speed 255 m/s (raw 255 with the multiplier), unknown vertical speed
/// 63 m/s (raw 126); vertical speeds run to ±62 m/s.
#[test]
fn unknown_values_and_ranges_are_the_reference_encodings() {
    let unknown = Location {
        direction_deg: None,
        speed_h_mps: None,
        speed_v_mps: None,
        ..location(43.77, 10.34)
    };
    let l = encode(&Message::Location(unknown.clone())).expect("encodes");
    assert_eq!(l[1] & 0x03, 0x03, "E/W set, multiplier set");
    assert_eq!((l[2], l[3], l[4]), (181, 255, 126));
    // The reference's bytes read back as unknown.
    let Message::Location(back) = decode(&l).expect("decodes")[0].clone() else {
        panic!("a location")
    };
    assert_eq!(
        (back.direction_deg, back.speed_h_mps, back.speed_v_mps),
        (None, None, None)
    );
    // Raw values that are not the unknowns read as the speeds they are.
    let mut m = l;
    m[1] &= !0x03;
    m[3] = 255;
    m[4] = 63;
    m[2] = 181;
    let Message::Location(v) = decode(&m).expect("decodes")[0].clone() else {
        panic!("a location")
    };
    assert_eq!(v.speed_h_mps, Some(63.75), "raw 255 without the multiplier");
    assert_eq!(v.speed_v_mps, Some(31.5), "raw 63 is 31.5 m/s, not unknown");
    assert_eq!(v.direction_deg, Some(181));
    // The standard's vertical range, ±62 m/s, encodes; beyond it is refused.
    for (vs, raw) in [(62.0, 124i8), (-62.0, -124), (40.0, 80), (-31.5, -63)] {
        let e = encode(&Message::Location(Location {
            speed_v_mps: Some(vs),
            ..unknown.clone()
        }))
        .expect("in range");
        assert_eq!(e[4] as i8, raw, "{vs} m/s");
    }
    assert_eq!(
        encode(&Message::Location(Location {
            speed_v_mps: Some(62.5),
            ..unknown.clone()
        })),
        Err(RidError::Range {
            field: "speed_v_mps"
        })
    );
    // Directions at the segment edges.
    for (d, raw, ew) in [
        (0u16, 0u8, false),
        (179, 179, false),
        (180, 0, true),
        (359, 179, true),
    ] {
        let e = encode(&Message::Location(Location {
            direction_deg: Some(d),
            ..unknown.clone()
        }))
        .expect("in range");
        assert_eq!((e[2], e[1] & 0x02 != 0), (raw, ew), "{d}°");
    }
}
