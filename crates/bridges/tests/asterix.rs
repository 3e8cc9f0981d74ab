//! The ASTERIX codecs: round trips, vectors, every refusal typed, and no panic on any input.

use bridges::asterix::{block, blocks, cat048, cat062, AsterixError};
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
        (any::<[bool; 3]>(), 0u8..4, 0u8..4, any::<[bool; 6]>()),
    )
        .prop_map(
            |(
                (sac, sic, tod, typ, b),
                (rho, theta, code, fl, (srl, srr, sam)),
                (addr, cs, tn, (x, y), (gs, hdg)),
                (s, rad, cdm, present),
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
                    flight_level: present[2].then(|| fl as f64 / 4.0),
                    plot: present[3].then(|| cat048::Plot {
                        srl_deg: Some(srl as f64 * 360.0 / 8192.0),
                        srr: Some(srr),
                        sam_dbm: Some(sam),
                    }),
                    aircraft_address: present[4].then_some(addr),
                    callsign: present[4].then_some(cs),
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
                    skipped: Vec::new(),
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
                    skipped: Vec::new(),
                }
            },
        )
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

    /// Arbitrary bytes, and valid blocks with bytes flipped, truncated or extended: a typed
    /// result every time, never a panic.
    #[test]
    fn no_input_panics_a_decoder(bytes in prop::collection::vec(any::<u8>(), 0..300), r in report(), flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..6), cut in any::<prop::sample::Index>()) {
        let _ = cat048::decode_block(&bytes);
        let _ = cat062::decode_block(&bytes);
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
    assert_eq!(t.skipped, vec!["250", "030", "SP"]);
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
