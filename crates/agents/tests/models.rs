//! The consultants' and workers' models at their edges: what each accepts, what it rejects,
//! and that the same inputs always give the same outputs.

use agents::consultants::Panel;
use agents::obs::*;
use agents::workers::{
    assign_mission, assign_observe, instruct, Instruction, Role, VehicleKind, VehicleStatus,
};
use tbcspn::{Position, Time, TokenDraft, Value};

const SITE: Position = Position {
    e_m: 0.0,
    n_m: -200.0,
    u_m: 30.0,
};

fn at(t: f64) -> Time {
    Time::from_secs_f64(t).expect("t")
}

fn plot(track: u32, plots: u32, alt: f64, speed: f64, course: f64) -> Reading {
    Reading::Radar(RadarPlot {
        sensor: "radar-1".into(),
        site: SITE,
        track,
        range_m: 3000.0,
        azimuth_deg: 10.0,
        altitude_m: alt,
        speed_mps: speed,
        course_deg: course,
        track_plots: plots,
    })
}

fn feed(p: &mut Panel, readings: Vec<(f64, Reading)>) -> Vec<TokenDraft> {
    let mut out = Vec::new();
    for (i, (t, r)) in readings.into_iter().enumerate() {
        p.consult(
            &Observation {
                id: ObsId(i as u64 + 1),
                t: at(t),
                reading: r,
            },
            &mut out,
        );
    }
    out
}

fn labels(v: &[TokenDraft]) -> Vec<String> {
    v.iter().map(|d| d.head.label().to_string()).collect()
}

#[test]
fn radar_consultant_wants_a_mature_straight_drone_like_track() {
    let mut p = Panel::default();
    // Three plots of a straight track at drone altitude and speed: one PossibleUAV, on the
    // third plot, citing the three plots.
    let out = feed(
        &mut p,
        (1..=3)
            .map(|k| (k as f64 * 2.0, plot(7, k, 100.0, 15.0, 180.0)))
            .collect(),
    );
    assert_eq!(labels(&out), ["PossibleUAV"]);
    assert_eq!(out[0].payload.get("track_id"), Some(&Value::str("R7")));
    assert_eq!(
        out[0].payload.get("obs").map(|v| format!("{v}")),
        Some("[1, 2, 3]".into())
    );
    // A meandering track of the same speed and height (a bird) is not.
    let mut p = Panel::default();
    let courses = [0.0, 60.0, 10.0, 80.0, 20.0];
    let out = feed(
        &mut p,
        courses
            .iter()
            .enumerate()
            .map(|(k, c)| (k as f64 * 2.0, plot(8, k as u32 + 1, 60.0, 12.0, *c)))
            .collect(),
    );
    assert!(out.is_empty(), "{:?}", labels(&out));
    // Near the sea surface and slow: a SurfaceSource. Fast and high: nothing.
    let mut p = Panel::default();
    let out = feed(
        &mut p,
        (1..=3)
            .map(|k| (k as f64 * 2.0, plot(9, k, 2.0, 8.0, 90.0)))
            .collect(),
    );
    assert_eq!(labels(&out), ["SurfaceSource"]);
    let mut p = Panel::default();
    let out = feed(
        &mut p,
        (1..=3)
            .map(|k| (k as f64 * 2.0, plot(10, k, 400.0, 55.0, 180.0)))
            .collect(),
    );
    assert!(out.is_empty());
}

#[test]
fn radar_consultant_refreshes_a_track_every_four_seconds() {
    let mut p = Panel::default();
    let out = feed(
        &mut p,
        (1..=10)
            .map(|k| (k as f64, plot(7, k, 100.0, 15.0, 180.0)))
            .collect(),
    );
    let times: Vec<f64> = out.iter().map(|d| d.t.as_secs_f64()).collect();
    assert_eq!(times, [3.0, 7.0]);
}

fn rf(bearing: f64, snr: f64, signal: RfSignal) -> Reading {
    Reading::Rf(RfReport {
        sensor: "rf-1".into(),
        site: SITE,
        band: Band::G2_4,
        bearing_deg: bearing,
        snr_db: snr,
        signal,
    })
}

#[test]
fn rf_consultant_separates_links_civilians_spoofers_and_jamming() {
    let mut p = Panel::default();
    let claimed = |e: f64, n: f64| RfSignal::RemoteId {
        uas_id: "RID-1".into(),
        claimed: Position {
            e_m: e,
            n_m: n,
            u_m: 80.0,
        },
        claimed_speed_mps: 9.0,
    };
    let out = feed(
        &mut p,
        vec![
            (
                1.0,
                rf(
                    45.0,
                    20.0,
                    RfSignal::ControlLink {
                        signature: LinkSignature::Fhss,
                    },
                ),
            ),
            (
                1.0,
                rf(
                    90.0,
                    8.0,
                    RfSignal::ControlLink {
                        signature: LinkSignature::Fhss,
                    },
                ),
            ),
            // Claims to be due north of the site, and the signal comes from the north.
            (1.0, rf(0.0, 20.0, claimed(0.0, 1800.0))),
            // Claims the north, but the signal comes from the east.
            (1.0, rf(120.0, 20.0, claimed(10.0, 1800.0))),
            (
                1.0,
                rf(
                    0.0,
                    0.0,
                    RfSignal::Jammed {
                        noise_rise_db: 40.0,
                    },
                ),
            ),
        ],
    );
    assert_eq!(
        labels(&out),
        [
            "LikelyDroneLink",
            "LikelyCivilianTraffic",
            "PossibleSpoofing",
            "RfJamming"
        ]
    );
    let link = &out[0];
    // The documented model: prior 0.85 × (0.5 + 0.5·logistic((20 − 12)/4)).
    let expect = 0.85 * (0.5 + 0.5 / (1.0 + (-2.0f64).exp()));
    assert!(
        (link.confidence - expect).abs() < 1e-12,
        "FHSS at +8 dB: {}",
        link.confidence
    );
    assert!(matches!(out[2].payload.get("mismatch_deg"), Some(Value::Float(m)) if *m > 100.0));
}

#[test]
fn acoustic_and_eo_consultants_apply_their_thresholds() {
    let tonal = |f0: f64, snr: f64, harmonics: u32| {
        Reading::Acoustic(AcousticReport {
            sensor: "buoy-1".into(),
            site: Position {
                e_m: 0.0,
                n_m: 1500.0,
                u_m: 0.0,
            },
            bearing_deg: 30.0,
            snr_db: snr,
            fundamental_hz: f0,
            harmonics,
        })
    };
    let mut p = Panel::default();
    let out = feed(
        &mut p,
        vec![
            (1.0, tonal(180.0, 10.0, 5)),
            (2.0, tonal(180.0, 4.0, 5)),
            (3.0, tonal(180.0, 10.0, 2)),
            (
                1.0,
                Reading::Acoustic(AcousticReport {
                    sensor: "buoy-2".into(),
                    site: SITE,
                    bearing_deg: 200.0,
                    snr_db: 30.0,
                    fundamental_hz: 25.0,
                    harmonics: 6,
                }),
            ),
        ],
    );
    assert_eq!(labels(&out), ["PropellerSignature", "SurfaceSource"]);
    let eo = |class: EoClass, likelihood: f64| {
        Reading::Eo(EoReport {
            sensor: "eo/uav-1".into(),
            platform: SITE,
            class,
            likelihood,
            geolocated: Position {
                e_m: 1.0,
                n_m: 2.0,
                u_m: 3.0,
            },
        })
    };
    let mut p = Panel::default();
    let out = feed(
        &mut p,
        vec![
            (1.0, eo(EoClass::SmallUav, 0.69)),
            (2.0, eo(EoClass::Bird, 0.95)),
            (3.0, eo(EoClass::SmallUav, 0.9)),
            (4.0, eo(EoClass::SmallUav, 0.9)),
        ],
    );
    assert_eq!(
        labels(&out),
        ["ConfirmedAerialObject"],
        "one per camera every 2 s"
    );
    assert_eq!(out[0].confidence, 0.9);
}

#[test]
fn a_small_uav_between_birds_at_the_same_spot_is_not_confirmed() {
    let look = |camera: &str, class: EoClass, e_m: f64| {
        Reading::Eo(EoReport {
            sensor: camera.into(),
            platform: SITE,
            class,
            likelihood: 0.8,
            geolocated: Position {
                e_m,
                n_m: 500.0,
                u_m: 40.0,
            },
        })
    };
    let mut p = Panel::default();
    let out = feed(
        &mut p,
        vec![
            // A bird, then the same spot (30 m off: geolocation noise) read once as a drone,
            // by the same camera and by another: both withheld.
            (10.0, look("eo/uav-1", EoClass::Bird, 0.0)),
            (10.5, look("eo/uav-1", EoClass::SmallUav, 30.0)),
            (11.0, look("eo/uav-2", EoClass::SmallUav, 30.0)),
            // 300 m away, the bird says nothing about it: confirmed.
            (11.0, look("eo/uav-3", EoClass::SmallUav, 300.0)),
            // An `unknown` look contradicts nothing; the bird is 2 s old by now: confirmed.
            (12.0, look("eo/uav-4", EoClass::Unknown, 0.0)),
            (12.5, look("eo/uav-4", EoClass::SmallUav, 0.0)),
        ],
    );
    let cameras: Vec<String> = out
        .iter()
        .map(|d| match d.payload.get("camera") {
            Some(Value::Str(s)) => s.to_string(),
            _ => String::new(),
        })
        .collect();
    assert_eq!(
        labels(&out),
        ["ConfirmedAerialObject", "ConfirmedAerialObject"]
    );
    assert_eq!(cameras, ["eo/uav-3", "eo/uav-4"]);
}

fn vehicle(id: &str, kind: VehicleKind, e: f64, battery: f64, available: bool) -> VehicleStatus {
    VehicleStatus {
        id: id.into(),
        kind,
        pos: Position {
            e_m: e,
            n_m: -300.0,
            u_m: 0.0,
        },
        battery,
        available,
    }
}

#[test]
fn workers_assign_by_availability_distance_and_battery_deterministically() {
    let target = Position {
        e_m: 1000.0,
        n_m: 3000.0,
        u_m: 100.0,
    };
    let fleet = vec![
        vehicle("uav-1", VehicleKind::Uav, -800.0, 1.0, true),
        vehicle("uav-2", VehicleKind::Uav, 800.0, 1.0, true),
        vehicle("uav-3", VehicleKind::Uav, 900.0, 0.2, true),
        vehicle("uav-4", VehicleKind::Uav, 1000.0, 1.0, false),
        vehicle("ugv-1", VehicleKind::Ugv, 0.0, 1.0, true),
    ];
    let tasks = assign_mission("M-1", "R1", target, &fleet, 0.3);
    let got: Vec<(&str, Role)> = tasks.iter().map(|t| (t.vehicle.as_str(), t.role)).collect();
    // uav-4 is busy, uav-3 is under the battery floor: the nearest free one intercepts.
    assert_eq!(
        got,
        [
            ("uav-2", Role::Intercept),
            ("uav-1", Role::EoShadow),
            ("ugv-1", Role::ShorelineObserve)
        ]
    );
    assert_eq!(tasks, assign_mission("M-1", "R1", target, &fleet, 0.3));
    // With a low floor, the fuller of two equidistant vehicles goes.
    let twins = vec![
        vehicle("uav-a", VehicleKind::Uav, 0.0, 0.4, true),
        vehicle("uav-b", VehicleKind::Uav, 0.0, 0.9, true),
    ];
    assert_eq!(
        assign_observe("O", "R1", target, &twins, 0.1).map(|t| t.vehicle),
        Some("uav-b".into())
    );
    assert!(assign_mission("M-2", "R1", target, &[], 0.3).is_empty());
    match instruct(&tasks[2]) {
        Instruction::Navigate { goal } => assert_eq!((goal.e_m, goal.n_m), (1000.0, -20.0)),
        other => panic!("{other:?}"),
    }
}
