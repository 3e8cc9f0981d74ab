//! ONVIF analytics metadata: an independent producer's (`onvif-m-producer`) output parses to
//! the objects it was given; prefixes do not matter, namespaces do; bad documents are typed
//! errors; a detection becomes an EO observation the consultant confirms.

use agents::consultants::Panel;
use agents::obs::{EoClass, ObsId, Observation, Reading};
use bridges::onvif::{observation, parse, utc_seconds, CameraPose, OnvifError};
use serde_json::Value;
use std::process::Command;
use tbcspn::{Position, Time};

mod common;
use common::{python, root};

fn producer() -> Value {
    let py = python();
    let out = Command::new(py)
        .arg(root().join("scripts/interop/onvif_tool.py"))
        .output()
        .expect("python");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("json")
}

#[test]
fn an_independent_producers_metadata_parses_to_its_objects() {
    let v = producer();
    let frames = parse(v["xml"].as_str().expect("xml")).expect("parses");
    let expected = v["frames"].as_array().expect("frames");
    assert_eq!(frames.len(), expected.len());
    for (f, e) in frames.iter().zip(expected) {
        assert!(
            (f.camera_time_s - e["utc"].as_f64().expect("utc")).abs() < 1e-6,
            "{} vs {}",
            f.camera_time_s,
            e["utc"]
        );
        assert_eq!(f.source.as_deref(), Some("eo/uav-2"));
        let eo = e["objects"].as_array().expect("objects");
        assert_eq!(f.objects.len(), eo.len());
        for (o, x) in f.objects.iter().zip(eo) {
            assert_eq!(o.object_id, x["id"].as_str().expect("id"));
            let bbox: Vec<f64> = x["bbox"]
                .as_array()
                .expect("bbox")
                .iter()
                .filter_map(Value::as_f64)
                .collect();
            assert_eq!(o.bbox.map(|b| b.to_vec()), Some(bbox));
            let classes: Vec<(String, f64)> = x["classes"]
                .as_array()
                .expect("classes")
                .iter()
                .map(|c| {
                    (
                        c[0].as_str().unwrap_or_default().to_string(),
                        c[1].as_f64().unwrap_or_default(),
                    )
                })
                .collect();
            assert_eq!(o.classes, classes);
            assert!(o.center.is_some());
        }
    }
}

#[test]
fn prefixes_do_not_matter_namespaces_do_and_bad_documents_are_typed() {
    let doc = r#"<?xml version="1.0"?><m:MetadataStream xmlns:m="http://www.onvif.org/ver10/schema"><m:VideoAnalytics><m:Frame UtcTime="2026-12-13T02:30:00Z"><m:Object ObjectId="7"><m:Appearance><m:Shape><m:BoundingBox left="-0.1" top="0.1" right="0.1" bottom="-0.1"/><m:CenterOfGravity x="0" y="0"/></m:Shape><m:Class><m:Type Likelihood="0.9">Drone</m:Type></m:Class></m:Appearance></m:Object><x:Object xmlns:x="urn:other" ObjectId="8"/></m:Frame></m:VideoAnalytics></m:MetadataStream>"#;
    let f = parse(doc).expect("parses");
    assert_eq!(
        f[0].objects.len(),
        1,
        "an element in another namespace is not an ONVIF object"
    );
    assert_eq!(f[0].objects[0].classes, vec![("Drone".to_string(), 0.9)]);
    assert_eq!(
        f[0].camera_time_s,
        utc_seconds("2026-12-13T02:30:00Z").expect("t")
    );
    assert_eq!(utc_seconds("1970-01-02T00:00:01.5Z"), Some(86401.5));
    // Found by the fuzzer: an absurd year overflowed the day count. It is refused now.
    assert_eq!(utc_seconds("20244444444444446-12-13T02:30:00.250Z"), None);
    assert_eq!(utc_seconds("2026-12-13T-1:30:00Z"), None);
    // The calendar is the `time` crate's: a date that does not exist is refused (the
    // hand-rolled reader before it read 2024-02-31 as March 2).
    assert_eq!(utc_seconds("2024-02-31T00:00:00Z"), None);
    assert_eq!(utc_seconds("2023-02-29T00:00:00Z"), None);
    assert_eq!(
        utc_seconds("2024-02-29T00:00:00+00:00"),
        Some(1_709_164_800.0)
    );
    assert_eq!(utc_seconds("2024-02-29T00:00:00+01:00"), None, "UTC only");
    assert_eq!(
        bridges::onvif::utc_string(1_709_164_800.25),
        "2024-02-29T00:00:00.250Z"
    );
    assert!(matches!(
        parse("<tt:MetadataStream xmlns:tt=\"http://www.onvif.org/ver10/schema\"><tt:Frame"),
        Err(OnvifError::Xml { .. })
    ));
    assert_eq!(
        parse("<a:MetadataStream xmlns:a=\"urn:not-onvif\"/>"),
        Err(OnvifError::NotMetadata)
    );
    assert!(matches!(
        parse(&doc.replace("2026-12-13T02:30:00Z", "yesterday")),
        Err(OnvifError::Time { .. })
    ));
}

#[test]
fn a_detection_becomes_an_eo_observation_the_consultant_confirms() {
    let v = producer();
    let frames = parse(v["xml"].as_str().expect("xml")).expect("parses");
    let pose = CameraPose {
        platform: Position {
            e_m: 0.0,
            n_m: 1000.0,
            u_m: 120.0,
        },
        aim: Position {
            e_m: 0.0,
            n_m: 2000.0,
            u_m: 120.0,
        },
        hfov_deg: 60.0,
        vfov_deg: 40.0,
    };
    let eo = observation(&frames[0].objects[0], &pose, "eo/uav-2");
    assert_eq!((eo.class, eo.likelihood), (EoClass::SmallUav, 0.86));
    // Left of centre (x = −0.05): west of the aim point, by 5 % of the half-width at 1 km.
    let half_w = 1000.0 * (30f64.to_radians()).tan();
    assert!(
        (eo.geolocated.e_m + 0.05 * half_w).abs() < 1e-6,
        "{:?}",
        eo.geolocated
    );
    let bird = observation(&frames[0].objects[1], &pose, "eo/uav-2");
    assert_eq!(bird.class, EoClass::Bird);
    let mut panel = Panel::default();
    let mut out = Vec::new();
    for (i, r) in [eo, bird].into_iter().enumerate() {
        panel.consult(
            &Observation {
                id: ObsId(i as u64),
                t: Time::ZERO,
                reading: Reading::Eo(r),
            },
            &mut out,
        );
    }
    let labels: Vec<&str> = out.iter().map(|d| d.head.label()).collect();
    assert_eq!(labels, ["ConfirmedAerialObject"]);
}

proptest::proptest! {
    #[test]
    fn no_text_panics_the_parser(s in "\\PC{0,300}", cut in 0usize..600) {
        let _ = parse(&s);
        let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/fuzz/corpus/onvif/frame.bin")).unwrap_or_default();
        let n = doc.char_indices().map(|(i, _)| i).take_while(|i| *i <= cut).last().unwrap_or(0);
        let _ = parse(&doc[..n]);
    }
}

proptest::proptest! {
    #[test]
    fn frames_round_trip_through_the_writer(
        ms in 0i64..4_000_000_000_000,
        objects in proptest::collection::vec((0u32..1000, -1.0f64..1.0, -1.0f64..1.0, proptest::collection::vec(("[A-Za-z&<]{1,8}", 0.0f64..1.0), 0..3)), 0..4),
    ) {
        use bridges::onvif::{to_xml, Detection, Frame};
        let frame = Frame {
            camera_time_s: ms as f64 / 1000.0,
            source: Some("eo/uav-1 & co".into()),
            objects: objects
                .into_iter()
                .map(|(id, x, y, classes)| Detection { object_id: id.to_string(), bbox: Some([x - 0.1, y + 0.1, x + 0.1, y - 0.1]), center: Some((x, y)), classes })
                .collect(),
        };
        let back = parse(&to_xml(std::slice::from_ref(&frame))).expect("parses");
        proptest::prop_assert_eq!(back.len(), 1);
        proptest::prop_assert!((back[0].camera_time_s - frame.camera_time_s).abs() < 1e-6);
        proptest::prop_assert_eq!(&back[0].source, &frame.source);
        proptest::prop_assert_eq!(&back[0].objects, &frame.objects);
    }
}
