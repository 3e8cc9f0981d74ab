//! The JSON-lines RF and acoustic reports: read as documented, bad lines named, and read by
//! the consultants as the simulator's sensors are.

use agents::consultants::Panel;
use agents::obs::{ObsId, Observation};
use bridges::reports::{acoustic_lines, rf_lines};
use tbcspn::Time;

const RF: &str = r#"# passive RF, rf-1
{"t": 11.5, "receiver": "rf-1", "site": [0, -200, 30], "band": "2.4GHz", "signature": "fhss", "rssi_dbm": -71.0, "snr_db": 20.0, "bearing_deg": 20.0}
{"t": 12.5, "receiver": "rf-1", "site": [0, -200, 30], "band": "9GHz", "signature": "fhss", "snr_db": 20.0, "bearing_deg": 20.0}
{"t": 13.5, "receiver": "rf-1", "site": [0, -200, 30], "band": "2.4GHz", "signature": "fhss", "snr_db": 20.0}

{"t": 14.5, "receiver": "rf-1", "site": [0, -200, 30], "band": "868MHz", "signature": "dsss", "snr_db": 15.0, "bearing_deg": -30.0}
"#;

const ACOUSTIC: &str = r#"{"t": 12.0, "array": "buoy-3", "site": [0, 1500, 0], "bearing_deg": 31.0, "snr_db": 9.0, "signature_class": "propeller", "fundamental_hz": 180.0, "harmonics": 5}
{"t": 13.0, "array": "buoy-3", "site": [0, 1500, 0], "bearing_deg": 200.0, "snr_db": 30.0, "signature_class": "engine", "fundamental_hz": 25.0, "harmonics": 6, "extra": 1}
"#;

#[test]
fn reports_are_read_bad_lines_named_and_consultants_judge_them() {
    let rf = rf_lines(RF);
    assert_eq!(rf.len(), 4);
    let errs: Vec<String> = rf
        .iter()
        .filter_map(|r| r.as_ref().err().map(|e| e.to_string()))
        .collect();
    assert_eq!(errs.len(), 2);
    assert!(
        errs[0].starts_with("line 3: unknown band \"9GHz\""),
        "{errs:?}"
    );
    assert!(
        errs[1].starts_with("line 4:") && errs[1].contains("bearing_deg"),
        "{errs:?}"
    );
    let ac = acoustic_lines(ACOUSTIC);
    assert!(ac[1]
        .as_ref()
        .err()
        .is_some_and(|e| e.message.contains("unknown field `extra`")));
    let mut panel = Panel::default();
    let mut out = Vec::new();
    for (i, (t, reading)) in rf.into_iter().chain(ac).flatten().enumerate() {
        panel.consult(
            &Observation {
                id: ObsId(i as u64 + 1),
                t: Time::from_secs_f64(t).expect("t"),
                reading,
            },
            &mut out,
        );
    }
    let labels: Vec<&str> = out.iter().map(|d| d.head.label()).collect();
    assert_eq!(
        labels,
        ["LikelyDroneLink", "LikelyDroneLink", "PropellerSignature"]
    );
    assert_eq!(
        out[1].payload.get("bearing_deg"),
        Some(&tbcspn::Value::Float(330.0))
    );
}

mod round_trip {
    use agents::obs::{AcousticReport, Band, LinkSignature, Reading, RfReport, RfSignal};
    use bridges::reports::{acoustic_line, acoustic_lines, rf_line, rf_lines};
    use proptest::prelude::*;
    use tbcspn::Position;

    fn band() -> impl Strategy<Value = Band> {
        prop_oneof![
            Just(Band::M433),
            Just(Band::M868),
            Just(Band::G2_4),
            Just(Band::G5_8)
        ]
    }

    proptest! {
        #[test]
        fn rf_reports_round_trip(t in 0.0f64..1e6, b in band(), sig in 0u8..3, jammed in any::<bool>(), bearing in 0.0f64..360.0, snr in -20.0f64..80.0, e in -1e4f64..1e4, noise in 0.0f64..60.0) {
            let signal = if jammed {
                RfSignal::Jammed { noise_rise_db: noise }
            } else {
                RfSignal::ControlLink { signature: [LinkSignature::Fhss, LinkSignature::Dsss, LinkSignature::Ofdm][sig as usize] }
            };
            let r = RfReport { sensor: "rf-1".into(), site: Position { e_m: e, n_m: -200.0, u_m: 30.0 }, band: b, bearing_deg: bearing, snr_db: snr, signal };
            let line = rf_line(t, &r).expect("not Remote ID");
            let back = rf_lines(&line).pop().expect("a line").expect("reads");
            prop_assert_eq!(back, (t, Reading::Rf(r)));
        }

        #[test]
        fn acoustic_reports_round_trip(t in 0.0f64..1e6, bearing in 0.0f64..360.0, snr in -20.0f64..80.0, f0 in 1.0f64..2000.0, h in 0u32..20) {
            let a = AcousticReport { sensor: "buoy-2".into(), site: Position { e_m: 1500.0, n_m: 1500.0, u_m: 0.0 }, bearing_deg: bearing, snr_db: snr, fundamental_hz: f0, harmonics: h };
            let back = acoustic_lines(&acoustic_line(t, &a)).pop().expect("a line").expect("reads");
            prop_assert_eq!(back, (t, Reading::Acoustic(a)));
        }
    }
}

const SITE_FRAME: bridges::geo::LocalFrame = bridges::geo::LocalFrame {
    lat0_deg: 43.70,
    lon0_deg: 10.30,
    alt0_m: 0.0,
};

/// A Remote ID receiver's report reads back what was sent; a `frame` that is not hex (a
/// non-ASCII character where a digit should be, an odd length), not F3411, or says nothing
/// the consultants use is a line error naming it, never a panic.
#[test]
fn remote_id_reports_read_back_and_bad_frames_are_line_errors() {
    use agents::obs::{Band, Reading, RfSignal};
    use bridges::remoteid::{encode_pack, Location, Message, Reception};
    let claimed = (43.71, 10.31);
    let pack = encode_pack(&[
        Message::BasicId {
            id_type: 1,
            ua_type: 2,
            uas_id: "CIV-0042".into(),
        },
        Message::Location(Location {
            status: 2,
            direction_deg: None,
            speed_h_mps: Some(12.0),
            speed_v_mps: None,
            lat_deg: claimed.0,
            lon_deg: claimed.1,
            alt_baro_m: None,
            alt_geo_m: Some(80.0),
            height_m: None,
            height_agl: false,
            h_accuracy: 10,
            v_accuracy: 4,
            baro_accuracy: 0,
            speed_accuracy: 2,
            tenths_since_hour: None,
            ts_accuracy: 0,
        }),
    ])
    .expect("pack");
    let rx = Reception {
        receiver: "rf-1".into(),
        site: tbcspn::Position {
            e_m: 0.0,
            n_m: -200.0,
            u_m: 30.0,
        },
        bearing_deg: 41.5,
        snr_db: 22.0,
    };
    let line = bridges::reports::remote_id_line(12.0, &rx, Band::G2_4, &pack);
    let got = bridges::reports::remote_id_lines(&line, &SITE_FRAME);
    let (t, reading) = got[0].clone().expect("reads");
    assert_eq!(t, 12.0);
    let Reading::Rf(r) = reading else {
        panic!("an RF reading")
    };
    assert_eq!(
        (r.sensor.as_str(), r.bearing_deg, r.snr_db),
        ("rf-1", 41.5, 22.0)
    );
    let RfSignal::RemoteId {
        uas_id,
        claimed_speed_mps,
        ..
    } = r.signal
    else {
        panic!("a Remote ID signal")
    };
    assert_eq!((uas_id.as_str(), claimed_speed_mps), ("CIV-0042", 12.0));
    let v: serde_json::Value = serde_json::from_str(&line).expect("json");
    let frame = v["frame"].as_str().expect("hex").to_string();
    let with = |f: &str| line.replace(&frame, f);
    let cases = [
        with(&format!("é{}", &frame[2..])),
        with(&format!("{}€", &frame[..frame.len() - 3])),
        with(&frame[..frame.len() - 1]),
        with("zz"),
        with(&"00".repeat(25)),
        with(&"ab".repeat(100_000)),
        with(""),
    ];
    let text = cases.join("\n");
    let out = bridges::reports::remote_id_lines(&text, &SITE_FRAME);
    assert_eq!(out.len(), cases.len());
    for (i, r) in out.iter().enumerate() {
        let e = r.as_ref().expect_err("refused");
        assert_eq!(e.line, i + 1);
        assert!(e.message.contains("frame"), "{e}");
    }
}
