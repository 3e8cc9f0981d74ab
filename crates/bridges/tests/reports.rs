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
    let labels: Vec<&str> = out.iter().map(|d| &*d.head.label).collect();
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
