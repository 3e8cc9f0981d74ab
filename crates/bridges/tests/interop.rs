//! ASTERIX against an independent implementation: CroatiaControl's `asterix-decoder`
//! (installed by `scripts/setup-interop` into `.interop/venv`) decodes what we encode to the
//! same values, and we decode its shipped sample data to the values it reads there.

use bridges::asterix::{blocks, cat034, cat048, cat062, cat065, feed};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};

mod common;
use common::run_script;

fn tool(args: &[&str]) -> String {
    String::from_utf8_lossy(&run_script("asterix_tool.py", args))
        .trim()
        .to_string()
}

fn theirs(bytes: &[u8], name: &str) -> Vec<Value> {
    let p = std::env::temp_dir().join(format!("gs-asterix-{}-{name}.bin", std::process::id()));
    std::fs::write(&p, bytes).expect("write");
    let v: Value =
        serde_json::from_str(&tool(&["decode", &p.display().to_string()])).expect("json");
    v.as_array().cloned().unwrap_or_default()
}

fn val(r: &Value, path: &[&str]) -> Value {
    let mut v = r;
    for p in path {
        v = &v[*p];
    }
    v["val"].clone()
}

fn f(r: &Value, path: &[&str]) -> f64 {
    val(r, path).as_f64().unwrap_or(f64::NAN)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(1.0)
}

struct Xs(u64);
impl Xs {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

fn report(x: &mut Xs) -> cat048::TargetReport {
    cat048::TargetReport {
        sac: x.below(256) as u8,
        sic: x.below(256) as u8,
        tod_s: x.below(86400 * 128) as f64 / 128.0,
        typ: x.below(8) as u8,
        sim: x.below(2) == 1,
        rdp: x.below(2) == 1,
        spi: x.below(2) == 1,
        rab: x.below(2) == 1,
        polar: Some((
            x.below(65536) as f64 / 256.0,
            x.below(65536) as f64 * 360.0 / 65536.0,
        )),
        mode3a: Some(x.below(4096) as u16),
        mode3a_validity: cat048::Validity {
            not_validated: x.below(2) == 1,
            garbled: x.below(2) == 1,
            from_last_scan: x.below(2) == 1,
        },
        flight_level: Some((x.below(16384) as i64 - 8192) as f64 / 4.0),
        flight_level_validity: cat048::Validity {
            not_validated: x.below(2) == 1,
            garbled: x.below(2) == 1,
            from_last_scan: false,
        },
        plot: Some(cat048::Plot {
            srl_deg: Some(x.below(256) as f64 * 360.0 / 8192.0),
            srr: Some(x.below(256) as u8),
            sam_dbm: Some((x.below(256) as i64 - 128) as i8),
        }),
        aircraft_address: Some(x.below(1 << 24) as u32),
        callsign: Some(
            ["DLH65A  ", "UAV 17  ", "X1Y2Z3W4", "        "][x.below(4) as usize].into(),
        ),
        track_number: Some(x.below(4096) as u16),
        xy_nm: Some((
            (x.below(65536) as i64 - 32768) as f64 / 128.0,
            (x.below(65536) as i64 - 32768) as f64 / 128.0,
        )),
        velocity: Some((
            x.below(65536) as f64 * 3600.0 / 16384.0,
            x.below(65536) as f64 * 360.0 / 65536.0,
        )),
        track_status: Some(cat048::TrackStatus {
            tentative: x.below(2) == 1,
            rad: x.below(4) as u8,
            doubtful: x.below(2) == 1,
            manoeuvring: x.below(2) == 1,
            cdm: x.below(4) as u8,
        }),
        skipped: Default::default(),
    }
}

#[test]
fn asterix_decoder_reads_our_cat048_as_we_wrote_it() {
    let mut x = Xs(0x9E37_79B9_7F4A_7C15);
    let ours: Vec<cat048::TargetReport> = (0..40).map(|_| report(&mut x)).collect();
    let recs: Vec<Vec<u8>> = ours
        .iter()
        .map(|r| cat048::encode(r).expect("encodes"))
        .collect();
    let block = bridges::asterix::block(48, &recs).expect("block");
    let got = theirs(&block, "048");
    assert_eq!(got.len(), ours.len(), "one record each");
    for (t, r) in ours.iter().zip(&got) {
        same_048(r, t);
    }
}

/// The items asterix-decoder read in a record, by their numbers ("I048/070" → "070").
fn their_items(r: &Value) -> BTreeSet<String> {
    r.as_object()
        .map(|o| {
            o.keys()
                .filter_map(|k| k.strip_prefix('I'))
                .map(str::to_string)
                .collect()
        })
        .unwrap_or_default()
}

/// Every item asterix-decoder read is one we typed or skipped by name, and no other.
fn same_items(r: &Value, typed: &[&str], skipped: &[&'static str]) {
    let ours: BTreeSet<String> = typed
        .iter()
        .chain(skipped)
        .map(|s| s.split('/').next().unwrap_or(s).to_string())
        .collect();
    assert_eq!(ours, their_items(r), "{r}");
}

fn opt_u(r: &Value, path: &[&str]) -> Option<u64> {
    val(r, path).as_u64()
}

/// A CAT048 report as asterix-decoder reads the same octets, item for item and field for
/// field (an item we do not type must be one we list as skipped).
fn same_048(r: &Value, t: &cat048::TargetReport) {
    assert_eq!(r["category"], 48);
    assert_eq!(val(r, &["I010", "SAC"]), t.sac as u64);
    assert_eq!(val(r, &["I010", "SIC"]), t.sic as u64);
    assert!(close(f(r, &["I140", "ToD"]), t.tod_s));
    assert_eq!(val(r, &["I020", "TYP"]), t.typ as u64);
    assert_eq!(val(r, &["I020", "SIM"]), t.sim as u64);
    assert_eq!(val(r, &["I020", "RDP"]), t.rdp as u64);
    assert_eq!(val(r, &["I020", "SPI"]), t.spi as u64);
    assert_eq!(val(r, &["I020", "RAB"]), t.rab as u64);
    let mut typed = vec!["010", "140", "020"];
    if let Some((rho, theta)) = t.polar {
        typed.push("040");
        assert!(
            close(f(r, &["I040", "RHO"]), rho) && close(f(r, &["I040", "THETA"]), theta),
            "{r}"
        );
    }
    if let Some(code) = t.mode3a {
        typed.push("070");
        assert_eq!(val(r, &["I070", "Mode3A"]), format!("{code:04o}"));
        let v = t.mode3a_validity;
        assert_eq!(opt_u(r, &["I070", "V"]), Some(v.not_validated as u64));
        assert_eq!(opt_u(r, &["I070", "G"]), Some(v.garbled as u64));
        assert_eq!(opt_u(r, &["I070", "L"]), Some(v.from_last_scan as u64));
    }
    if let Some(fl) = t.flight_level {
        typed.push("090");
        assert!(close(f(r, &["I090", "FL"]), fl));
        let v = t.flight_level_validity;
        assert_eq!(opt_u(r, &["I090", "V"]), Some(v.not_validated as u64));
        assert_eq!(opt_u(r, &["I090", "G"]), Some(v.garbled as u64));
    }
    if let Some(p) = &t.plot {
        typed.push("130");
        if let Some(srl) = p.srl_deg {
            assert!(close(f(r, &["I130", "SRLP", "SRL"]), srl), "{}", r["I130"]);
        }
        if let Some(srr) = p.srr {
            assert_eq!(val(r, &["I130", "SRRP", "SRR"]), srr as u64);
        }
        if let Some(sam) = p.sam_dbm {
            assert_eq!(val(r, &["I130", "SAMP", "SAM"]).as_f64(), Some(sam as f64));
        }
    }
    if let Some(a) = t.aircraft_address {
        typed.push("220");
        assert_eq!(val(r, &["I220", "ACAddr"]), format!("{a:06X}"));
    }
    if let Some(cs) = &t.callsign {
        typed.push("240");
        assert_eq!(val(r, &["I240", "TId"]), cs.as_str());
    }
    if let Some(tn) = t.track_number {
        typed.push("161");
        assert_eq!(val(r, &["I161", "Tn"]), tn as u64);
    }
    if let Some((x, y)) = t.xy_nm {
        typed.push("042");
        assert!(
            close(f(r, &["I042", "X"]), x) && close(f(r, &["I042", "Y"]), y),
            "{}",
            r["I042"]
        );
    }
    if let Some((gs, hdg)) = t.velocity {
        typed.push("200");
        assert!(close(f(r, &["I200", "CGS"]), gs) && close(f(r, &["I200", "CHdg"]), hdg));
    }
    if let Some(s) = t.track_status {
        typed.push("170");
        assert_eq!(val(r, &["I170", "CNF"]), s.tentative as u64);
        assert_eq!(val(r, &["I170", "RAD"]), s.rad as u64);
        assert_eq!(val(r, &["I170", "DOU"]), s.doubtful as u64);
        assert_eq!(val(r, &["I170", "MAH"]), s.manoeuvring as u64);
        assert_eq!(val(r, &["I170", "CDM"]), s.cdm as u64);
    }
    same_items(r, &typed, &t.skipped.names());
}

/// A CAT034 service message as asterix-decoder reads it.
fn same_034(r: &Value, m: &cat034::ServiceMessage) {
    assert_eq!(r["category"], 34);
    assert_eq!(val(r, &["I010", "SAC"]), m.sac as u64);
    assert_eq!(val(r, &["I010", "SIC"]), m.sic as u64);
    assert_eq!(val(r, &["I000", "MsgTyp"]), m.kind.code() as u64);
    let mut typed = vec!["010", "000"];
    if let Some(t) = m.tod_s {
        typed.push("030");
        assert!(close(f(r, &["I030", "ToD"]), t));
    }
    if let Some(a) = m.sector_deg {
        typed.push("020");
        assert!(close(f(r, &["I020", "Azi"]), a), "{}", r["I020"]);
    }
    if let Some(p) = m.rotation_s {
        typed.push("041");
        assert!(close(f(r, &["I041", "RotS"]), p));
    }
    if let Some(c) = m.com {
        typed.push("050");
        let com = |k: &str| opt_u(r, &["I050", "COM", k]);
        assert_eq!(com("NOGO"), Some(c.nogo as u64), "{}", r["I050"]);
        assert_eq!(com("RDPC"), Some(c.rdpc2 as u64));
        assert_eq!(com("RDPR"), Some(c.rdp_reset as u64));
        assert_eq!(com("OVLRDP"), Some(c.rdp_overload as u64));
        assert_eq!(com("OVLXMT"), Some(c.transmission_overload as u64));
        assert_eq!(com("MSC"), Some(c.monitoring_disconnected as u64));
        assert_eq!(com("TSV"), Some(c.time_source_invalid as u64));
    }
    same_items(r, &typed, &m.skipped);
}

/// A CAT065 SDPS message as asterix-decoder reads it.
fn same_065(r: &Value, m: &cat065::SdpsMessage) {
    assert_eq!(r["category"], 65);
    assert_eq!(val(r, &["I010", "SAC"]), m.sac as u64);
    assert_eq!(val(r, &["I010", "SIC"]), m.sic as u64);
    assert_eq!(val(r, &["I000", "Typ"]), m.kind as u64);
    let mut typed = vec!["010", "000"];
    if let Some(s) = m.service {
        typed.push("015");
        assert_eq!(val(r, &["I015", "SID"]), s as u64);
    }
    if let Some(t) = m.tod_s {
        typed.push("030");
        assert!(close(f(r, &["I030", "ToD"]), t));
    }
    if let Some(b) = m.batch {
        typed.push("020");
        assert_eq!(val(r, &["I020", "BTN"]), b as u64);
    }
    if let Some(s) = m.status {
        typed.push("040");
        assert_eq!(val(r, &["I040", "NOGO"]), s.nogo as u64);
        assert_eq!(val(r, &["I040", "OVL"]), s.overload as u64);
        assert_eq!(val(r, &["I040", "TSV"]), s.time_source_invalid as u64);
        assert_eq!(val(r, &["I040", "PSS"]), s.pss as u64);
    }
    if let Some(c) = m.report {
        typed.push("050");
        assert_eq!(val(r, &["I050", "REPORT"]), c as u64);
    }
    same_items(r, &typed, &m.skipped);
}

/// A CAT062 track as asterix-decoder reads it (the items the samples carry).
fn same_062(r: &Value, t: &cat062::SystemTrack) {
    assert_eq!(r["category"], 62);
    assert_eq!(val(r, &["I040", "TrkN"]), t.track_number as u64);
    assert!(close(f(r, &["I070", "ToT"]), t.tod_s));
    if let Some((lat, lon)) = t.wgs84 {
        assert!(close(f(r, &["I105", "Lat"]), lat) && close(f(r, &["I105", "Lon"]), lon));
    }
    if let Some((x, y)) = t.xy_m {
        assert!(close(f(r, &["I100", "X"]), x) && close(f(r, &["I100", "Y"]), y));
    }
    if let Some((vx, vy)) = t.velocity_mps {
        assert!(close(f(r, &["I185", "Vx"]), vx) && close(f(r, &["I185", "Vy"]), vy));
    }
    if let Some(fl) = t.flight_level {
        assert!(close(f(r, &["I136", "MFL"]), fl * 100.0));
    }
    if let Some(m) = &t.measured {
        if let Some((rho, theta)) = m.polar {
            assert!(
                close(f(r, &["I340", "POS", "RHO"]), rho)
                    && close(f(r, &["I340", "POS", "THETA"]), theta)
            );
        }
    }
    for (name, age) in &t.ages_s {
        assert!(close(f(r, &["I290", name, name]), *age), "{name}");
    }
}

/// Every capture asterix-decoder ships (CAT034 with CAT048, CAT062 with CAT065; raw files
/// and pcap), each datagram through our radar feed: every record of every block read, in
/// order, and equal to asterix-decoder's reading; nothing refused.
#[test]
fn every_recorded_capture_reads_through_our_feed_as_asterix_decoder_reads_it() {
    let got: Value = serde_json::from_str(&tool(&["captures"])).expect("json");
    let captures = got.as_array().expect("a list");
    let mut per_cat: BTreeMap<u64, usize> = BTreeMap::new();
    let mut files = BTreeSet::new();
    let mut multi_block = 0;
    let mut multi_record = 0;
    for c in captures {
        let file = c["file"].as_str().unwrap_or_default();
        files.insert(file.to_string());
        let hex = c["hex"].as_str().expect("hex");
        let bytes: Vec<u8> = (0..hex.len() / 2)
            .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).expect("hex"))
            .collect();
        let reference = c["records"].as_array().expect("records");
        let ours = feed::datagram(&bytes);
        assert!(ours.refused.is_empty(), "{file}: {:?}", ours.refused);
        assert_eq!(
            ours.records.len(),
            reference.len(),
            "{file} datagram {}: every record read",
            c["index"]
        );
        let blocks_here = blocks(&bytes).len();
        multi_block += usize::from(blocks_here > 1);
        multi_record += usize::from(ours.records.len() > blocks_here);
        for (rec, r) in ours.records.iter().zip(reference) {
            match rec {
                feed::Record::Plot(t) => same_048(r, t),
                feed::Record::RadarService(m) => same_034(r, m),
                feed::Record::Track(t) => same_062(r, t),
                feed::Record::TrackerService(m) => same_065(r, m),
            }
            *per_cat
                .entry(r["category"].as_u64().unwrap_or(0))
                .or_default() += 1;
        }
    }
    for want in [
        "cat034.raw",
        "cat048.raw",
        "cat062cat065.raw",
        "cat_034_048.pcap",
        "cat_062_065.pcap",
    ] {
        assert!(files.contains(want), "{want} in {files:?}");
    }
    for cat in [34, 48, 62, 65] {
        assert!(per_cat.get(&cat).is_some_and(|n| *n > 0), "{per_cat:?}");
    }
    assert!(
        multi_block > 0 && multi_record > 0,
        "the captures hold multi-block datagrams and multi-record blocks"
    );
    eprintln!(
        "{} datagrams from {} captures, records per category {per_cat:?}; {multi_block} datagrams of several blocks, {multi_record} with several records in a block",
        captures.len(),
        files.len()
    );
}

#[test]
fn asterix_decoder_reads_our_cat062_as_we_wrote_it() {
    let mut x = Xs(0x1234_5678_9ABC_DEF1);
    let ours: Vec<cat062::SystemTrack> = (0..40)
        .map(|_| cat062::SystemTrack {
            sac: x.below(256) as u8,
            sic: x.below(256) as u8,
            service: Some(x.below(256) as u8),
            tod_s: x.below(86400 * 128) as f64 / 128.0,
            wgs84: Some((
                (x.below(1 << 25) as i64 - (1 << 24)) as f64 * 180.0 / 33_554_432.0,
                (x.below(1 << 26) as i64 - (1 << 25)) as f64 * 180.0 / 33_554_432.0,
            )),
            xy_m: Some((
                (x.below(1 << 24) as i64 - (1 << 23)) as f64 * 0.5,
                (x.below(1 << 24) as i64 - (1 << 23)) as f64 * 0.5,
            )),
            velocity_mps: Some((
                (x.below(65536) as i64 - 32768) as f64 * 0.25,
                (x.below(65536) as i64 - 32768) as f64 * 0.25,
            )),
            flight_level: Some((x.below(6000) as i64 - 60) as f64 / 4.0),
            track_number: x.below(65536) as u16,
            status: Some(cat062::TrackStatus {
                mon: x.below(2) == 1,
                spi: x.below(2) == 1,
                mrh: x.below(2) == 1,
                src: x.below(8) as u8,
                tentative: x.below(2) == 1,
            }),
            ages_s: vec![
                ("PSR", x.below(256) as f64 / 4.0),
                ("SSR", x.below(256) as f64 / 4.0),
                ("ES", x.below(256) as f64 / 4.0),
            ],
            measured: Some(cat062::Measured {
                sensor: Some((x.below(256) as u8, x.below(256) as u8)),
                polar: Some((
                    x.below(65536) as f64 / 256.0,
                    x.below(65536) as f64 * 360.0 / 65536.0,
                )),
                height_ft: None,
                typ: None,
            }),
            skipped: Default::default(),
        })
        .collect();
    let recs: Vec<Vec<u8>> = ours
        .iter()
        .map(|r| cat062::encode(r).expect("encodes"))
        .collect();
    let got = theirs(&bridges::asterix::block(62, &recs).expect("block"), "062");
    assert_eq!(got.len(), ours.len());
    for (t, r) in ours.iter().zip(&got) {
        assert_eq!(val(r, &["I010", "SAC"]), t.sac as u64);
        assert_eq!(val(r, &["I015", "SID"]), t.service.expect("sid") as u64);
        assert_eq!(val(r, &["I040", "TrkN"]), t.track_number as u64);
        assert!(close(f(r, &["I070", "ToT"]), t.tod_s));
        let (lat, lon) = t.wgs84.expect("wgs");
        assert!(
            close(f(r, &["I105", "Lat"]), lat) && close(f(r, &["I105", "Lon"]), lon),
            "{}",
            r["I105"]
        );
        let (x, y) = t.xy_m.expect("xy");
        assert!(close(f(r, &["I100", "X"]), x) && close(f(r, &["I100", "Y"]), y));
        let (vx, vy) = t.velocity_mps.expect("v");
        assert!(close(f(r, &["I185", "Vx"]), vx) && close(f(r, &["I185", "Vy"]), vy));
        assert!(close(
            f(r, &["I136", "MFL"]),
            t.flight_level.expect("fl") * 100.0
        ));
        let s = t.status.expect("status");
        assert_eq!(val(r, &["I080", "MON"]), s.mon as u64);
        assert_eq!(val(r, &["I080", "SRC"]), s.src as u64);
        assert_eq!(val(r, &["I080", "CNF"]), s.tentative as u64);
        for (name, age) in &t.ages_s {
            assert!(
                close(f(r, &["I290", name, name]), *age),
                "{name}: {}",
                r["I290"]
            );
        }
        let m = t.measured.expect("m");
        assert_eq!(
            val(r, &["I340", "SID", "SAC"]),
            m.sensor.expect("sid").0 as u64
        );
        let (rho, theta) = m.polar.expect("pos");
        assert!(
            close(f(r, &["I340", "POS", "RHO"]), rho)
                && close(f(r, &["I340", "POS", "THETA"]), theta)
        );
    }
}

/// Our service messages, several blocks in one datagram as a radar sends them, read by
/// asterix-decoder as we wrote them.
#[test]
fn asterix_decoder_reads_our_cat034_and_cat065_as_we_wrote_them() {
    let mut x = Xs(0x0DDB_1A5E_5BAD_5EED);
    let services: Vec<cat034::ServiceMessage> = (0..20)
        .map(|i| cat034::ServiceMessage {
            sac: x.below(256) as u8,
            sic: x.below(256) as u8,
            kind: if i % 2 == 0 {
                cat034::MessageType::NorthMarker
            } else {
                cat034::MessageType::SectorCrossing
            },
            tod_s: Some(x.below(86400 * 128) as f64 / 128.0),
            sector_deg: (i % 2 == 1).then(|| x.below(256) as f64 * 360.0 / 256.0),
            rotation_s: Some(x.below(65536) as f64 / 128.0),
            com: Some(cat034::ComStatus {
                nogo: x.below(2) == 1,
                rdpc2: x.below(2) == 1,
                rdp_reset: x.below(2) == 1,
                rdp_overload: x.below(2) == 1,
                transmission_overload: x.below(2) == 1,
                monitoring_disconnected: x.below(2) == 1,
                time_source_invalid: x.below(2) == 1,
            }),
            skipped: Default::default(),
        })
        .collect();
    let sdps: Vec<cat065::SdpsMessage> = (0..10)
        .map(|_| cat065::SdpsMessage {
            sac: x.below(256) as u8,
            sic: x.below(256) as u8,
            kind: 1 + x.below(3) as u8,
            service: Some(x.below(256) as u8),
            tod_s: Some(x.below(86400 * 128) as f64 / 128.0),
            batch: Some(x.below(256) as u8),
            status: Some(cat065::SdpsStatus {
                nogo: x.below(4) as u8,
                overload: x.below(2) == 1,
                time_source_invalid: x.below(2) == 1,
                pss: x.below(4) as u8,
            }),
            report: Some(1 + x.below(16) as u8),
            skipped: Default::default(),
        })
        .collect();
    let enc34: Vec<Vec<u8>> = services
        .iter()
        .map(|m| cat034::encode(m).expect("034"))
        .collect();
    let enc65: Vec<Vec<u8>> = sdps
        .iter()
        .map(|m| cat065::encode(m).expect("065"))
        .collect();
    let datagram = [
        bridges::asterix::block(34, &enc34[..10]).expect("block"),
        bridges::asterix::block(65, &enc65).expect("block"),
        bridges::asterix::block(34, &enc34[10..]).expect("block"),
    ]
    .concat();
    let got = theirs(&datagram, "034-065");
    assert_eq!(got.len(), 30, "every record of every block");
    let ours = feed::datagram(&datagram);
    assert!(ours.refused.is_empty(), "{:?}", ours.refused);
    let order = services[..10]
        .iter()
        .map(|m| feed::Record::RadarService(m.clone()))
        .chain(sdps.iter().map(|m| feed::Record::TrackerService(m.clone())))
        .chain(
            services[10..]
                .iter()
                .map(|m| feed::Record::RadarService(m.clone())),
        );
    for ((want, r), back) in order.zip(&got).zip(&ours.records) {
        assert_eq!(&want, back, "our own reading round-trips");
        match &want {
            feed::Record::RadarService(m) => same_034(r, m),
            feed::Record::TrackerService(m) => same_065(r, m),
            _ => unreachable!(),
        }
    }
}
