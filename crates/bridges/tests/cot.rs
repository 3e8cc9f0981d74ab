//! Cursor on Target: encode → decode is the identity on every event and on every entity of
//! the picture; the framer cuts a stream anywhere; bad input is refused typed; WGS84
//! positions are exact.

use bridges::cot::{self, Account, CotError, CotEvent, Entity, Frame, Framer, Link, Point, Site};
use bridges::geo::LocalFrame;
use netspec::Affiliation;
use proptest::prelude::*;
use tbcspn::Position;

/// Text an operator or a net could put in a field: markup, quotes, whitespace that XML
/// would normalise, and beyond ASCII.
fn text() -> impl Strategy<Value = String> {
    proptest::string::string_regex("[a-zA-Z0-9 <>&\"'\t\n\r/._:é漢-]{0,24}").expect("regex")
}

fn word() -> impl Strategy<Value = String> {
    proptest::string::string_regex("[a-z0-9/._-]{1,16}").expect("regex")
}

fn account() -> impl Strategy<Value = Account> {
    (
        text(),
        proptest::collection::vec(any::<u64>(), 0..6),
        proptest::collection::vec(word(), 0..4),
        proptest::option::of(text()),
        proptest::option::of(text()),
        proptest::option::of(text()),
        proptest::option::of(text()),
        proptest::option::of(text()),
    )
        .prop_map(
            |(label, tokens, evidence, authorised_by, remote_id, mode, battery, board)| Account {
                label,
                tokens,
                evidence,
                authorised_by,
                remote_id,
                mode,
                battery,
                board,
            },
        )
}

fn finite() -> impl Strategy<Value = f64> {
    -1.0e7..1.0e7f64
}

/// Any instant from 1970 to 9999.
fn instant() -> impl Strategy<Value = i64> {
    0..253_402_300_799_000_000i64
}

fn link() -> impl Strategy<Value = Link> {
    prop_oneof![
        (text(), text(), text()).prop_map(|(uid, kind, relation)| Link::Object {
            uid,
            kind,
            relation
        }),
        (-90.0..90.0f64, -180.0..180.0f64).prop_map(|(lat, lon)| Link::Point { lat, lon }),
    ]
}

fn event() -> impl Strategy<Value = CotEvent> {
    (
        (text(), text(), text(), instant(), instant(), instant()),
        (
            -90.0..=90.0f64,
            -180.0..=180.0f64,
            finite(),
            finite(),
            finite(),
        ),
        proptest::option::of(text()),
        proptest::option::of(text()),
        proptest::option::of((finite(), finite())),
        proptest::collection::vec(link(), 0..5),
        proptest::option::of(account()),
    )
        .prop_map(
            |(
                (uid, kind, how, t, s, st),
                (lat, lon, hae, ce, le),
                callsign,
                remarks,
                track,
                links,
                account,
            )| {
                CotEvent {
                    uid,
                    kind,
                    how,
                    time_us: t,
                    start_us: s,
                    stale_us: st,
                    point: Point {
                        lat,
                        lon,
                        hae,
                        ce,
                        le,
                    },
                    callsign,
                    remarks,
                    track,
                    links,
                    account,
                }
            },
        )
}

fn position() -> impl Strategy<Value = Position> {
    (
        -20_000.0..20_000.0f64,
        -20_000.0..20_000.0f64,
        -100.0..3_000.0f64,
    )
        .prop_map(|(e_m, n_m, u_m)| Position { e_m, n_m, u_m })
}

fn affiliation() -> impl Strategy<Value = Affiliation> {
    proptest::sample::select(Affiliation::ALL.to_vec())
}

fn entity() -> impl Strategy<Value = Entity> {
    let times = (0.0..1.0e6f64, 0.0..1.0e3f64);
    prop_oneof![
        (
            word(),
            affiliation(),
            position(),
            proptest::option::of((0.0..360.0f64, 0.0..80.0f64)),
            times.clone(),
            account()
        )
            .prop_map(|(track, affiliation, pos, motion, (t, ttl), account)| {
                Entity::Track {
                    track,
                    affiliation,
                    pos,
                    motion,
                    t_s: t,
                    expiry_s: t + ttl,
                    account,
                }
            }),
        (
            word(),
            any::<bool>(),
            position(),
            proptest::option::of((0.0..360.0f64, 0.0..30.0f64)),
            times.clone(),
            account()
        )
            .prop_map(
                |(id, ground, pos, motion, (t, ttl), account)| Entity::Vehicle {
                    id,
                    ground,
                    pos,
                    motion,
                    t_s: t,
                    stale_s: t + ttl,
                    account,
                }
            ),
        (
            word(),
            word(),
            position(),
            proptest::collection::vec(word(), 0..4),
            times.clone(),
            account()
        )
            .prop_map(|(mission_id, target, pos, vehicles, (t, ttl), account)| {
                Entity::Mission {
                    mission_id,
                    target,
                    pos,
                    vehicles,
                    t_s: t,
                    expiry_s: t + ttl,
                    account,
                }
            }),
        (
            word(),
            text(),
            proptest::collection::vec(
                (-9_000.0..9_000.0f64, -9_000.0..9_000.0f64).prop_map(|(e, n)| [e, n]),
                3..12
            ),
            times
        )
            .prop_map(|(name, kind, polygon, (t, ttl))| Entity::Zone {
                name,
                kind,
                polygon,
                t_s: t,
                stale_s: t + ttl,
            }),
    ]
}

fn site() -> Site {
    Site {
        frame: LocalFrame {
            lat0_deg: 43.7,
            lon0_deg: 7.4,
            alt0_m: 50.0,
        },
        epoch_us: 1_805_014_800_000_000,
        rate: 1.0,
    }
}

proptest! {
    #[test]
    fn encode_then_decode_is_the_identity_on_events(e in event()) {
        let xml = cot::encode(&e);
        prop_assert_eq!(cot::decode(xml.as_bytes()), Ok(e), "{}", xml);
    }

    #[test]
    fn encode_then_decode_is_the_identity_on_the_pictures_entities(x in entity()) {
        let e = cot::event_of(&x, &site());
        prop_assert_eq!(&e.uid, &cot::uid_of(&x));
        let xml = cot::encode(&e);
        prop_assert_eq!(cot::decode(xml.as_bytes()), Ok(e), "{}", xml);
    }

    #[test]
    fn a_stream_cut_anywhere_gives_the_same_events(
        es in proptest::collection::vec(event(), 1..5),
        cuts in proptest::collection::vec(1usize..400, 0..30),
    ) {
        let stream: Vec<u8> = es.iter().flat_map(|e| cot::encode(e).into_bytes()).collect();
        let mut framer = Framer::default();
        let mut got = Vec::new();
        let mut at = 0usize;
        for c in cuts.iter().chain(std::iter::once(&usize::MAX)) {
            let end = at.saturating_add(*c).min(stream.len());
            for f in framer.push(&stream[at..end]) {
                match f {
                    Frame::Event(b) => got.push(cot::decode(&b).expect("an event")),
                    Frame::TooLong { .. } => prop_assert!(false, "nothing here is too long"),
                }
            }
            at = end;
        }
        prop_assert_eq!(got, es);
    }
}

#[test]
fn an_entity_keeps_its_uid_and_says_what_the_net_decided() {
    let track = |affiliation| Entity::Track {
        track: "trk-17".into(),
        affiliation,
        pos: Position {
            e_m: 800.0,
            n_m: 2400.0,
            u_m: 120.0,
        },
        motion: Some((171.0, 18.0)),
        t_s: 31.0,
        expiry_s: 61.0,
        account: Account::default(),
    };
    let seen = cot::event_of(&track(Affiliation::Pending), &site());
    let hostile = cot::event_of(&track(Affiliation::Hostile), &site());
    assert_eq!(seen.uid, hostile.uid);
    assert_eq!(
        (seen.kind.as_str(), hostile.kind.as_str()),
        ("a-p-A", "a-h-A")
    );
    assert_eq!(hostile.stale_us - hostile.time_us, 30_000_000);
    assert_eq!(
        cot::utc_text(hostile.stale_us),
        "2027-03-14T09:01:01.000000Z"
    );
}

#[test]
fn wgs84_positions_are_exact_where_the_tangent_plane_is_not() {
    let f = site().frame;
    // At the origin, the origin.
    let (lat, lon, h) = bridges::geo::enu_to_geodetic(
        &f,
        &Position {
            e_m: 0.0,
            n_m: 0.0,
            u_m: 0.0,
        },
    );
    assert!((lat - 43.7).abs() < 1e-12 && (lon - 7.4).abs() < 1e-12 && (h - 50.0).abs() < 1e-6);
    // 1 km north, the tangent plane and the exact answer agree to centimetres; 20 km out, the
    // plane's point sits metres off the ellipsoid while the exact one is on it (the height
    // above the ellipsoid of a point on the tangent plane rises as d²/2R).
    let p = Position {
        e_m: 0.0,
        n_m: 20_000.0,
        u_m: 0.0,
    };
    let (_, _, h) = bridges::geo::enu_to_geodetic(&f, &p);
    assert!(
        (h - 50.0 - 20_000f64.powi(2) / (2.0 * 6_367_000.0)).abs() < 0.5,
        "{h}"
    );
}

#[test]
fn bad_documents_are_refused_typed() {
    let ok = cot::encode(&cot::event_of(
        &Entity::Zone {
            name: "harbour".into(),
            kind: "no-engagement".into(),
            polygon: vec![[0.0, 0.0], [100.0, 0.0], [0.0, 100.0]],
            t_s: 0.0,
            stale_s: 60.0,
        },
        &site(),
    ));
    type Want = fn(&CotError) -> bool;
    let cases: Vec<(String, Want)> = vec![
        ("<event".into(), |e| {
            matches!(e, CotError::Xml { .. } | CotError::Missing(_))
        }),
        ("<chat/>".into(), |e| *e == CotError::Missing("event")),
        (ok.replace("uid=", "xid="), |e| {
            *e == CotError::Missing("uid")
        }),
        (ok.replace("2027-03-14T", "2027-02-31T"), |e| {
            matches!(e, CotError::Value { field: "time", .. })
        }),
        (ok.replace("lat=\"", "lat=\"9"), |e| {
            matches!(e, CotError::Value { .. })
        }),
        (ok.replace("<point", "<nopoint"), |e| {
            *e == CotError::Missing("point")
        }),
        (ok.replace("lon=\"", "lon=\"NaN"), |e| {
            matches!(e, CotError::Value { .. })
        }),
        (format!("{ok}{}", " ".repeat(cot::EVENT_MAX)), |e| {
            matches!(e, CotError::TooLarge { .. })
        }),
    ];
    for (doc, want) in cases {
        let got = cot::decode(doc.as_bytes());
        assert!(
            matches!(&got, Err(e) if want(e)),
            "{got:?} for {}",
            &doc[..doc.len().min(200)]
        );
    }
    // A stream that never closes its event is cut at the bound, and the next event still reads.
    let mut framer = Framer::default();
    let mut frames = framer.push(&vec![b'x'; cot::EVENT_MAX + 10]);
    frames.extend(framer.push(ok.as_bytes()));
    assert!(matches!(frames[0], Frame::TooLong { .. }), "{frames:?}");
    assert!(matches!(&frames[1], Frame::Event(b) if cot::decode(b).is_ok()));
}

#[test]
fn every_finite_position_has_a_latitude_over_the_poles_and_at_the_earths_centre_too() {
    let equator = bridges::geo::LocalFrame {
        lat0_deg: 0.0,
        lon0_deg: 0.0,
        alt0_m: 0.0,
    };
    let at = |e_m: f64, n_m: f64, u_m: f64| {
        bridges::geo::enu_to_geodetic(&equator, &Position { e_m, n_m, u_m })
    };
    // The Earth's centre, under a site on the equator (an outsider's point: NaN before).
    let (lat, lon, h) = at(0.0, 0.0, -6_378_137.0);
    assert!(lat.abs() < 1e-9 && lon.abs() < 1e-9, "{lat} {lon}");
    assert!((h + 6_378_137.0).abs() < 1e-3, "{h}");
    // On the polar axis, 7,000 km north of the centre: over the north pole, 7,000 km less
    // the polar radius above it.
    let (lat, _, h) = at(0.0, 7_000_000.0, -6_378_137.0);
    assert!((lat - 90.0).abs() < 1e-9, "{lat}");
    assert!((h - (7_000_000.0 - 6_356_752.314_245)).abs() < 1e-3, "{h}");
    // And around them, nothing that is not a number.
    for e in [-1e7, -1.0, 0.0, 1e-9, 3.0e6] {
        for n in [-1e7, -6.0e6, 0.0, 1e-9, 6.0e6, 1e7] {
            for u in [-1e7, -6_378_137.0, -1.0, 0.0, 1e7] {
                let (lat, lon, h) = at(e, n, u);
                assert!(
                    lat.is_finite() && lon.is_finite() && h.is_finite() && lat.abs() <= 90.0,
                    "({e}, {n}, {u}) -> {lat} {lon} {h}"
                );
            }
        }
    }
}

/// A console at ten times, paused, or restarted after a while keeps its CoT times on the
/// wall clock: engine time now is the wall's now, and ten engine seconds pass a second; the
/// mapping moves only when the rate changes or it drifts more than a second.
#[test]
fn a_sites_mapping_kept_to_the_wall_clock_follows_the_engines_rate() {
    let mut s = site();
    let wall = 1_900_000_000_000_000;
    assert!(s.keep_to_wall(100.0, wall, 10.0), "the rate changed");
    assert_eq!(s.utc_us(100.0), wall);
    assert_eq!(
        s.utc_us(130.0),
        wall + 3_000_000,
        "30 engine s are 3 s of wall"
    );
    // Steady: no move; half a second of jitter is not a move either.
    assert!(!s.keep_to_wall(110.0, wall + 1_000_000, 10.0));
    assert!(!s.keep_to_wall(110.0, wall + 1_500_000, 10.0));
    // Paused for a minute: the engine stood still while the wall went on.
    assert!(s.keep_to_wall(110.0, wall + 61_000_000, 10.0));
    assert_eq!(s.utc_us(110.0), wall + 61_000_000);
    // Nonsense rates are taken as real time.
    assert!(s.keep_to_wall(110.0, wall + 61_000_000, f64::NAN));
    assert_eq!(s.rate, 1.0);
}
