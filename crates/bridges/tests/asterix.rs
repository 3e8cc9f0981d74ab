//! The ASTERIX codecs: round trips, vectors, every refusal typed, and no panic on any input.

use bridges::asterix::feed::{self, RadarEvent, RadarWatch, Record};
use bridges::asterix::{block, blocks, cat034, cat048, cat062, cat065, AsterixError};
use expect_test::expect_file;
use proptest::prelude::*;

fn report() -> impl Strategy<Value = cat048::TargetReport> {
    (
        (
            any::<u8>(),
            any::<u8>(),
            0u32..(86400 * 128),
            0u8..8,
            any::<[bool; 4]>(),
        ),
        (
            any::<u16>(),
            any::<u16>(),
            0u16..4096,
            -8192i32..8192,
            any::<(u8, u8, i8)>(),
        ),
        (
            0u32..(1 << 24),
            "[A-Z0-9 ]{8}",
            0u16..4096,
            any::<(i16, i16)>(),
            any::<(u16, u16)>(),
        ),
        (
            any::<[bool; 3]>(),
            0u8..4,
            0u8..4,
            any::<[bool; 6]>(),
            any::<[bool; 5]>(),
        ),
    )
        .prop_map(
            |(
                (sac, sic, tod, typ, b),
                (rho, theta, code, fl, (srl, srr, sam)),
                (addr, cs, tn, (x, y), (gs, hdg)),
                (s, rad, cdm, present, v),
            )| {
                cat048::TargetReport {
                    sac,
                    sic,
                    tod_s: tod as f64 / 128.0,
                    typ,
                    sim: b[0],
                    rdp: b[1],
                    spi: b[2],
                    rab: b[3],
                    polar: present[0].then(|| (rho as f64 / 256.0, theta as f64 * 360.0 / 65536.0)),
                    mode3a: present[1].then_some(code),
                    mode3a_validity: if present[1] {
                        cat048::Validity {
                            not_validated: v[0],
                            garbled: v[1],
                            from_last_scan: v[2],
                        }
                    } else {
                        cat048::Validity::default()
                    },
                    flight_level: present[2].then(|| fl as f64 / 4.0),
                    flight_level_validity: if present[2] {
                        cat048::Validity {
                            not_validated: v[3],
                            garbled: v[4],
                            from_last_scan: false,
                        }
                    } else {
                        cat048::Validity::default()
                    },
                    plot: present[3].then(|| cat048::Plot {
                        srl_deg: Some(srl as f64 * 360.0 / 8192.0),
                        srr: Some(srr),
                        sam_dbm: Some(sam),
                    }),
                    aircraft_address: present[4].then_some(addr),
                    callsign: present[4].then(|| cs.as_str().into()),
                    track_number: present[5].then_some(tn),
                    xy_nm: present[5].then(|| (x as f64 / 128.0, y as f64 / 128.0)),
                    velocity: present[5]
                        .then(|| (gs as f64 * 3600.0 / 16384.0, hdg as f64 * 360.0 / 65536.0)),
                    track_status: present[5].then_some(cat048::TrackStatus {
                        tentative: s[0],
                        rad,
                        doubtful: s[1],
                        manoeuvring: s[2],
                        cdm,
                    }),
                    skipped: Default::default(),
                }
            },
        )
}

fn track() -> impl Strategy<Value = cat062::SystemTrack> {
    (
        (
            any::<(u8, u8, u8)>(),
            0u32..(86400 * 128),
            any::<(i32, i32)>(),
            (-(1i32 << 23)..(1 << 23), -(1i32 << 23)..(1 << 23)),
        ),
        (
            any::<(i16, i16)>(),
            any::<i16>(),
            any::<u16>(),
            any::<[bool; 4]>(),
            0u8..8,
        ),
        (
            any::<[u8; 3]>(),
            any::<(u8, u8, u16, u16)>(),
            any::<[bool; 4]>(),
        ),
    )
        .prop_map(
            |(
                ((sac, sic, sid), tod, (lat, lon), (x, y)),
                ((vx, vy), fl, tn, st, src),
                (ages, (msac, msic, rho, theta), present),
            )| {
                let ll = 180.0 / 33_554_432.0;
                cat062::SystemTrack {
                    sac,
                    sic,
                    service: present[0].then_some(sid),
                    tod_s: tod as f64 / 128.0,
                    wgs84: present[1].then_some((lat as f64 * ll, lon as f64 * ll)),
                    xy_m: present[2].then_some((x as f64 * 0.5, y as f64 * 0.5)),
                    velocity_mps: present[2].then_some((vx as f64 * 0.25, vy as f64 * 0.25)),
                    flight_level: present[3].then(|| fl as f64 / 4.0),
                    track_number: tn,
                    status: present[0].then_some(cat062::TrackStatus {
                        mon: st[0],
                        spi: st[1],
                        mrh: st[2],
                        src,
                        tentative: st[3],
                    }),
                    ages_s: if present[1] {
                        vec![
                            ("PSR", ages[0] as f64 / 4.0),
                            ("SSR", ages[1] as f64 / 4.0),
                            ("MLT", ages[2] as f64 / 4.0),
                        ]
                    } else {
                        Vec::new()
                    },
                    measured: present[3].then_some(cat062::Measured {
                        sensor: Some((msac, msic)),
                        polar: Some((rho as f64 / 256.0, theta as f64 * 360.0 / 65536.0)),
                        height_ft: None,
                        typ: Some(msac),
                    }),
                    skipped: Default::default(),
                }
            },
        )
}

fn service() -> impl Strategy<Value = cat034::ServiceMessage> {
    (
        any::<(u8, u8)>(),
        prop_oneof![Just(1u8), Just(2), Just(3), Just(4), 5u8..=255],
        prop::option::of(0u32..(86400 * 128)),
        prop::option::of(any::<u8>()),
        prop::option::of(any::<u16>()),
        prop::option::of(any::<[bool; 7]>()),
    )
        .prop_map(|((sac, sic), kind, tod, sector, rot, com)| {
            let kind = match kind {
                1 => cat034::MessageType::NorthMarker,
                2 => cat034::MessageType::SectorCrossing,
                3 => cat034::MessageType::GeographicalFiltering,
                4 => cat034::MessageType::JammingStrobe,
                other => cat034::MessageType::Other(other),
            };
            cat034::ServiceMessage {
                sac,
                sic,
                kind,
                tod_s: tod.map(|t| t as f64 / 128.0),
                sector_deg: sector.map(|s| s as f64 * 360.0 / 256.0),
                rotation_s: rot.map(|r| r as f64 / 128.0),
                com: com.map(|c| cat034::ComStatus {
                    nogo: c[0],
                    rdpc2: c[1],
                    rdp_reset: c[2],
                    rdp_overload: c[3],
                    transmission_overload: c[4],
                    monitoring_disconnected: c[5],
                    time_source_invalid: c[6],
                }),
                skipped: Vec::new(),
            }
        })
}

fn sdps() -> impl Strategy<Value = cat065::SdpsMessage> {
    (
        any::<(u8, u8, u8)>(),
        prop::option::of(any::<u8>()),
        prop::option::of(0u32..(86400 * 128)),
        prop::option::of(any::<u8>()),
        prop::option::of((0u8..4, any::<[bool; 2]>(), 0u8..4)),
        prop::option::of(any::<u8>()),
    )
        .prop_map(|((sac, sic, kind), service, tod, batch, status, report)| {
            cat065::SdpsMessage {
                sac,
                sic,
                kind,
                service,
                tod_s: tod.map(|t| t as f64 / 128.0),
                batch,
                status: status.map(|(nogo, b, pss)| cat065::SdpsStatus {
                    nogo,
                    overload: b[0],
                    time_source_invalid: b[1],
                    pss,
                }),
                report,
                skipped: Vec::new(),
            }
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn cat048_round_trips(rs in prop::collection::vec(report(), 1..8)) {
        let recs: Vec<Vec<u8>> = rs.iter().map(|r| cat048::encode(r).expect("encodes")).collect();
        let b = block(48, &recs).expect("block");
        let back: Vec<cat048::TargetReport> = cat048::decode_block(&b).expect("block").into_iter().map(|r| r.expect("record")).collect();
        prop_assert_eq!(back, rs);
    }

    #[test]
    fn cat062_round_trips(ts in prop::collection::vec(track(), 1..8)) {
        let recs: Vec<Vec<u8>> = ts.iter().map(|r| cat062::encode(r).expect("encodes")).collect();
        let b = block(62, &recs).expect("block");
        let back: Vec<cat062::SystemTrack> = cat062::decode_block(&b).expect("block").into_iter().map(|r| r.expect("record")).collect();
        prop_assert_eq!(back, ts);
    }

    /// A datagram of several blocks of every category, several records each, reads back
    /// whole and in order.
    #[test]
    fn a_datagram_of_many_blocks_reads_back_whole(rs in prop::collection::vec(report(), 1..5), ts in prop::collection::vec(track(), 1..4), ms in prop::collection::vec(service(), 1..4), ss in prop::collection::vec(sdps(), 1..3)) {
        let enc = |v: Vec<Vec<u8>>, cat: u8| block(cat, &v).expect("block");
        let datagram = [
            enc(ms.iter().map(|m| cat034::encode(m).expect("034")).collect(), 34),
            enc(rs.iter().map(|r| cat048::encode(r).expect("048")).collect(), 48),
            enc(ss.iter().map(|m| cat065::encode(m).expect("065")).collect(), 65),
            enc(ts.iter().map(|t| cat062::encode(t).expect("062")).collect(), 62),
        ].concat();
        let d = feed::datagram(&datagram);
        prop_assert!(d.refused.is_empty());
        let want: Vec<Record> = ms.into_iter().map(Record::RadarService)
            .chain(rs.into_iter().map(Record::Plot))
            .chain(ss.into_iter().map(Record::TrackerService))
            .chain(ts.into_iter().map(Record::Track))
            .collect();
        prop_assert_eq!(d.records, want);
    }

    /// Arbitrary bytes, and valid blocks with bytes flipped, truncated or extended: a typed
    /// result every time, never a panic.
    #[test]
    fn no_input_panics_a_decoder(bytes in prop::collection::vec(any::<u8>(), 0..300), r in report(), flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..6), cut in any::<prop::sample::Index>()) {
        let _ = cat048::decode_block(&bytes);
        let _ = cat062::decode_block(&bytes);
        let _ = cat034::decode_block(&bytes);
        let _ = cat065::decode_block(&bytes);
        let _ = feed::datagram(&bytes);
        let _ = blocks(&bytes);
        let mut b = block(48, &[cat048::encode(&r).expect("encodes")]).expect("block");
        for (i, v) in &flips {
            let k = i.index(b.len());
            b[k] ^= *v;
        }
        let _ = cat048::decode_block(&b);
        let _ = cat062::decode_block(&b);
        let n = cut.index(b.len() + 1);
        let _ = cat048::decode_block(&b[..n]);
    }
}

fn coastal() -> Vec<cat048::TargetReport> {
    vec![
        cat048::TargetReport {
            sac: 25,
            sic: 201,
            tod_s: 27354.6015625,
            typ: 1,
            polar: Some((1.3671875, 18.4130859375)),
            flight_level: Some(3.25),
            track_number: Some(17),
            velocity: Some((34.98046875, 195.0)),
            track_status: Some(cat048::TrackStatus {
                tentative: true,
                rad: 1,
                ..Default::default()
            }),
            ..Default::default()
        },
        cat048::TargetReport {
            sac: 25,
            sic: 201,
            tod_s: 27356.6015625,
            typ: 5,
            polar: Some((12.5, 340.13671875)),
            mode3a: Some(0o1000),
            flight_level: Some(33.0),
            aircraft_address: Some(0x3C660C),
            callsign: Some("DLH65A  ".into()),
            track_number: Some(3563),
            ..Default::default()
        },
    ]
}

#[test]
fn the_committed_vectors_decode_to_the_committed_values() {
    let recs: Vec<Vec<u8>> = coastal()
        .iter()
        .map(|r| cat048::encode(r).expect("encodes"))
        .collect();
    let b = block(48, &recs).expect("block");
    let hex: String = b.iter().map(|x| format!("{x:02x}")).collect();
    expect_file!["../test_data/asterix/cat048-coastal.hex"].assert_eq(&format!("{hex}\n"));
    let decoded: Vec<cat048::TargetReport> = cat048::decode_block(&b)
        .expect("decodes")
        .into_iter()
        .map(|r| r.expect("record"))
        .collect();
    expect_file!["../test_data/asterix/cat048-coastal.json"].assert_eq(&format!(
        "{}\n",
        serde_json::to_string_pretty(&decoded).expect("json")
    ));
    // The seed corpus of the fuzz target is these vectors.
    let corpus = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fuzz/corpus/asterix/cat048-coastal.bin"
    );
    assert_eq!(std::fs::read(corpus).ok(), Some(b));
}

#[test]
fn every_refusal_is_typed_and_the_rest_of_the_block_survives() {
    let good = cat048::encode(&coastal()[0]).expect("encodes");
    // Bad LEN and the wrong category.
    let mut b = block(48, std::slice::from_ref(&good)).expect("block");
    b[2] += 1;
    assert!(matches!(
        cat048::decode_block(&b),
        Err(AsterixError::BadLength { .. })
    ));
    let b = block(48, std::slice::from_ref(&good)).expect("block");
    assert!(matches!(
        cat062::decode_block(&b),
        Err(AsterixError::Category { cat: 48 })
    ));
    // A truncated second record: the first still decodes.
    let mut two = good.clone();
    two.extend_from_slice(&good[..good.len() - 2]);
    let b = block(48, &[two]).expect("block");
    let recs = cat048::decode_block(&b).expect("block");
    assert_eq!(recs.len(), 2);
    assert!(recs[0].is_ok());
    assert!(matches!(recs[1], Err(AsterixError::Truncated { .. })));
    // CAT062 FRN 2 is undefined: a record that sets it cannot be skipped, and says so.
    let b = block(62, &[vec![0b0100_0000]]).expect("block");
    assert_eq!(
        cat062::decode_block(&b).expect("block")[0],
        Err(AsterixError::UndefinedFrn { frn: 2, at: 4 })
    );
    // A mandatory item missing.
    let b = block(48, &[vec![0b1000_0000, 1, 2]]).expect("block");
    assert_eq!(
        cat048::decode_block(&b).expect("block")[0],
        Err(AsterixError::Missing { item: "140" })
    );
    // Items we do not interpret are skipped by format and listed: 048/030 (variable),
    // 048/250 (repetitive), 048/SP (explicit).
    let mut r = vec![0b1110_0001, 0b0000_0101, 0b0000_0101, 0, 0b0000_0010];
    r.truncate(0);
    // FSPEC: FRN 1, 2, 3 (010, 140, 020); FRN 10 (250); FRN 16 (030); FRN 27 (SP).
    let fspec = [0b1110_0001u8, 0b0010_0001, 0b0100_0001, 0b0000_0100];
    r.extend_from_slice(&fspec);
    r.extend_from_slice(&[25, 201, 0, 0, 128, 0x20]);
    r.extend_from_slice(&[2, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 1]);
    r.extend_from_slice(&[0x03, 0x02]);
    r.extend_from_slice(&[3, 0xAA, 0xBB]);
    let b = block(48, &[r]).expect("block");
    let t = cat048::decode_block(&b)
        .expect("block")
        .remove(0)
        .expect("record");
    assert_eq!(t.skipped.names(), vec!["250", "030", "SP"]);
    assert_eq!(t.tod_s, 1.0);
    // Out of range values are refused, not wrapped.
    let bad = cat048::TargetReport {
        flight_level: Some(5000.0),
        ..coastal()[0].clone()
    };
    assert_eq!(
        cat048::encode(&bad),
        Err(AsterixError::Range { item: "090" })
    );
}

#[test]
fn a_cat048_report_becomes_a_radar_track_the_coastal_net_reads() {
    let drone = cat048::TargetReport {
        sac: 25,
        sic: 201,
        tod_s: 36010.0,
        typ: 1,
        polar: Some((2530.0 / 1852.0, 18.4)),
        flight_level: Some(4.0),
        track_number: Some(17),
        velocity: Some((35.0, 200.0)),
        ..Default::default()
    };
    let b = block(48, &[cat048::encode(&drone).expect("encodes")]).expect("block");
    let r = cat048::decode_block(&b)
        .expect("block")
        .remove(0)
        .expect("record");
    let head = tbcspn::TokenHead::new(
        "RadarTrack",
        vec![tbcspn::Topic::new("sensor/radar")],
        "radar/coastal-1",
    );
    let site = tbcspn::Position {
        e_m: 0.0,
        n_m: 0.0,
        u_m: 0.0,
    };
    let d = cat048::observation(&r, site, 36000.0, &head).expect("positioned");
    assert_eq!(
        d.t.as_secs_f64(),
        10.0,
        "sensor time, relative to the run's epoch"
    );
    let spec = scenario::coastal_net().expect("net");
    let mut e = tbcspn::Engine::new(spec.build().expect("net"), tbcspn::Config::default());
    e.inject(tbcspn::Time::from_secs_f64(10.3).expect("t"), d)
        .expect("accepted by radar_obs's schema");
    let possible = e.tokens_in("possible_uav");
    assert_eq!(
        possible.len(),
        1,
        "t1 judged it drone-like: 122 m up, 18 m/s"
    );
    assert_eq!(
        possible[0].payload().get("track_id"),
        Some(&tbcspn::Value::str("trk-17"))
    );
}

/// A datagram as a radar sends it, with what a feed must refuse in it: an unknown category
/// (skipped whole, by its LEN), a record that does not decode (refused alone), and a block
/// whose LEN runs past the datagram (the end of what can be found).
#[test]
fn a_datagram_refuses_what_it_cannot_read_and_keeps_the_rest() {
    let plots: Vec<cat048::TargetReport> = coastal().iter().map(on_the_wire).collect();
    let recs: Vec<Vec<u8>> = plots
        .iter()
        .map(|r| cat048::encode(r).expect("encodes"))
        .collect();
    let marker = cat034::ServiceMessage::north_marker(25, 201, 36000.0, 4.0);
    let missing_140 = vec![0b1000_0000, 1, 2];
    let mut datagram = [
        block(34, &[cat034::encode(&marker).expect("034")]).expect("block"),
        block(21, &[vec![0x80, 1, 2]]).expect("block"),
        block(48, &[recs[0].clone(), missing_140, recs[1].clone()]).expect("block"),
    ]
    .concat();
    let good = feed::datagram(&datagram);
    assert_eq!(
        good.records,
        vec![
            Record::RadarService(marker),
            Record::Plot(plots[0].clone()),
            Record::Plot(plots[1].clone())
        ]
    );
    assert_eq!(good.refused.len(), 2, "{:?}", good.refused);
    assert_eq!((good.refused[0].block, good.refused[0].cat), (1, Some(21)));
    assert!(
        good.refused[0].error.contains("021"),
        "{:?}",
        good.refused[0]
    );
    assert_eq!((good.refused[1].block, good.refused[1].cat), (2, Some(48)));
    assert!(
        good.refused[1].error.contains("140"),
        "{:?}",
        good.refused[1]
    );
    // A last block that claims more octets than the datagram holds.
    datagram.extend_from_slice(&[48, 0x01, 0x00, 0x80]);
    let cut = feed::datagram(&datagram);
    assert_eq!(cut.records, good.records);
    assert_eq!(cut.refused.len(), 3);
    assert_eq!(cut.refused[2].cat, None);
    assert!(cut.refused[2].error.contains("LEN"), "{:?}", cut.refused[2]);
}

/// The validity bits are decoded, and a garbled or unvalidated code lowers the plot's
/// confidence rather than being used like a sound one.
#[test]
fn a_garbled_or_unvalidated_code_lowers_confidence() {
    let sound = on_the_wire(&cat048::TargetReport {
        mode3a: Some(0o7000),
        flight_level: Some(5.0),
        ..coastal()[0].clone()
    });
    let garbled_fl = cat048::TargetReport {
        flight_level_validity: cat048::Validity {
            garbled: true,
            ..Default::default()
        },
        ..sound.clone()
    };
    let unvalidated_code = cat048::TargetReport {
        mode3a_validity: cat048::Validity {
            not_validated: true,
            ..Default::default()
        },
        ..sound.clone()
    };
    for r in [&sound, &garbled_fl, &unvalidated_code] {
        let b = block(48, &[cat048::encode(r).expect("encodes")]).expect("block");
        let back = feed::datagram(&b);
        assert_eq!(back.plots().next(), Some(r), "the bits survive the wire");
    }
    let c = |r: &cat048::TargetReport| cat048::confidence(r);
    assert!(c(&garbled_fl) < c(&sound) && c(&unvalidated_code) < c(&sound));
    assert_eq!(c(&garbled_fl), c(&sound) * 0.5);
    assert_eq!(c(&unvalidated_code), c(&sound) * 0.75);
    // I048/090 has no L bit: it is not sent, whatever the report says.
    let l = cat048::TargetReport {
        flight_level_validity: cat048::Validity {
            from_last_scan: true,
            ..Default::default()
        },
        ..sound.clone()
    };
    let b = block(48, &[cat048::encode(&l).expect("encodes")]).expect("block");
    assert_eq!(back_fl(&b), cat048::Validity::default());
}

/// A report as it comes off the wire (its values quantised to the items' LSBs).
fn on_the_wire(r: &cat048::TargetReport) -> cat048::TargetReport {
    let b = block(48, &[cat048::encode(r).expect("encodes")]).expect("block");
    feed::datagram(&b).plots().next().expect("plot").clone()
}

fn back_fl(b: &[u8]) -> cat048::Validity {
    feed::datagram(b)
        .plots()
        .next()
        .expect("plot")
        .flight_level_validity
}

/// The radar's north markers are its heartbeat: up on the first, silent once two and a half
/// turns pass without one (said once), up again on the next, NOGO said when the radar says
/// its data are not for operational use.
#[test]
fn the_radar_watch_notices_a_silent_radar_and_its_return() {
    let mut w = RadarWatch::default();
    assert!(!w.healthy());
    let nm = |t: f64| cat034::ServiceMessage::north_marker(25, 201, t, 4.0);
    assert_eq!(
        w.service(&nm(100.0)),
        Some(RadarEvent::Up {
            radar: (25, 201),
            tod_s: 100.0
        })
    );
    assert!(w.healthy());
    assert_eq!(w.service(&nm(104.0)), None, "a turn later: nothing new");
    assert_eq!(
        w.tick(113.9),
        None,
        "2.5 turns after the last marker: not yet"
    );
    assert_eq!(
        w.tick(114.1),
        Some(RadarEvent::Silent {
            radar: (25, 201),
            last_north_s: 104.0,
            noticed_s: 114.1
        })
    );
    assert!(!w.healthy());
    assert_eq!(w.tick(200.0), None, "a silence is said once");
    assert!(matches!(w.service(&nm(300.0)), Some(RadarEvent::Up { .. })));
    let mut nogo = nm(304.0);
    nogo.com = Some(cat034::ComStatus {
        nogo: true,
        ..Default::default()
    });
    assert!(matches!(w.service(&nogo), Some(RadarEvent::NoGo { .. })));
    assert!(!w.healthy());
    assert_eq!(w.service(&nogo), None, "said once");
    // A sector crossing is not a north marker, and a marker without a time says nothing.
    let mut sector = nm(308.0);
    sector.kind = cat034::MessageType::SectorCrossing;
    assert_eq!(w.service(&sector), None);
    assert!(
        w.healthy(),
        "a later message without NOGO releases the radar again"
    );
    let mut untimed = nm(312.0);
    untimed.tod_s = None;
    assert_eq!(w.service(&untimed), None);
}
