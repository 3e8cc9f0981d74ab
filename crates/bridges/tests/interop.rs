//! ASTERIX against an independent implementation: CroatiaControl's `asterix-decoder`
//! (installed by `scripts/setup-interop` into `.interop/venv`) decodes what we encode to the
//! same values, and we decode its shipped sample data to the values it reads there.

use bridges::asterix::{blocks, cat048, cat062};
use serde_json::Value;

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
        flight_level: Some((x.below(16384) as i64 - 8192) as f64 / 4.0),
        plot: Some(cat048::Plot {
            srl_deg: Some(x.below(256) as f64 * 360.0 / 8192.0),
            srr: Some(x.below(256) as u8),
            sam_dbm: Some((x.below(256) as i64 - 128) as i8),
        }),
        aircraft_address: Some(x.below(1 << 24) as u32),
        callsign: Some(
            ["DLH65A  ", "UAV 17  ", "X1Y2Z3W4", "        "][x.below(4) as usize].to_string(),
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
        skipped: Vec::new(),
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
        assert_eq!(r["category"], 48);
        assert_eq!(val(r, &["I010", "SAC"]), t.sac as u64);
        assert_eq!(val(r, &["I010", "SIC"]), t.sic as u64);
        assert!(close(f(r, &["I140", "ToD"]), t.tod_s));
        assert_eq!(val(r, &["I020", "TYP"]), t.typ as u64);
        assert_eq!(val(r, &["I020", "SIM"]), t.sim as u64);
        assert_eq!(val(r, &["I020", "RDP"]), t.rdp as u64);
        assert_eq!(val(r, &["I020", "SPI"]), t.spi as u64);
        assert_eq!(val(r, &["I020", "RAB"]), t.rab as u64);
        let (rho, theta) = t.polar.expect("polar");
        assert!(
            close(f(r, &["I040", "RHO"]), rho) && close(f(r, &["I040", "THETA"]), theta),
            "{r}"
        );
        assert_eq!(
            val(r, &["I070", "Mode3A"]),
            format!("{:04o}", t.mode3a.expect("code"))
        );
        assert!(close(f(r, &["I090", "FL"]), t.flight_level.expect("fl")));
        let p = t.plot.as_ref().expect("plot");
        assert!(
            close(f(r, &["I130", "SRLP", "SRL"]), p.srl_deg.expect("srl")),
            "{}",
            r["I130"]
        );
        assert_eq!(val(r, &["I130", "SRRP", "SRR"]), p.srr.expect("srr") as u64);
        assert_eq!(
            val(r, &["I130", "SAMP", "SAM"]).as_f64(),
            Some(p.sam_dbm.expect("sam") as f64)
        );
        assert_eq!(
            val(r, &["I220", "ACAddr"]),
            format!("{:06X}", t.aircraft_address.expect("addr"))
        );
        assert_eq!(
            val(r, &["I240", "TId"]),
            t.callsign.clone().expect("callsign")
        );
        assert_eq!(val(r, &["I161", "Tn"]), t.track_number.expect("tn") as u64);
        let (x, y) = t.xy_nm.expect("xy");
        assert!(
            close(f(r, &["I042", "X"]), x) && close(f(r, &["I042", "Y"]), y),
            "{}",
            r["I042"]
        );
        let (gs, hdg) = t.velocity.expect("velocity");
        assert!(close(f(r, &["I200", "CGS"]), gs) && close(f(r, &["I200", "CHdg"]), hdg));
        let s = t.track_status.expect("status");
        assert_eq!(val(r, &["I170", "CNF"]), s.tentative as u64);
        assert_eq!(val(r, &["I170", "RAD"]), s.rad as u64);
        assert_eq!(val(r, &["I170", "DOU"]), s.doubtful as u64);
        assert_eq!(val(r, &["I170", "MAH"]), s.manoeuvring as u64);
        assert_eq!(val(r, &["I170", "CDM"]), s.cdm as u64);
    }
}

#[test]
fn we_read_asterix_decoders_sample_data_as_it_does() {
    for (file, cat) in [("cat048.raw", 48u8), ("cat062cat065.raw", 62u8)] {
        let path = tool(&["sample", file]);
        let bytes = std::fs::read(&path).expect("sample");
        let reference: Vec<Value> = theirs(&bytes, file)
            .into_iter()
            .filter(|r| r["category"] == cat as u64)
            .collect();
        let mut n = 0;
        for b in blocks(&bytes) {
            let (c, block) = b.expect("block");
            if c != cat {
                continue;
            }
            if cat == 48 {
                for rec in cat048::decode_block(block).expect("decodes") {
                    let t = rec.expect("record");
                    let r = &reference[n];
                    assert!(close(f(r, &["I140", "ToD"]), t.tod_s));
                    let (rho, theta) = t.polar.expect("polar");
                    assert!(
                        close(f(r, &["I040", "RHO"]), rho)
                            && close(f(r, &["I040", "THETA"]), theta)
                    );
                    assert!(close(f(r, &["I090", "FL"]), t.flight_level.expect("fl")));
                    assert_eq!(val(r, &["I240", "TId"]), t.callsign.clone().expect("id"));
                    assert_eq!(
                        val(r, &["I220", "ACAddr"]),
                        format!("{:06X}", t.aircraft_address.expect("addr"))
                    );
                    assert_eq!(val(r, &["I161", "Tn"]), t.track_number.expect("tn") as u64);
                    let (gs, hdg) = t.velocity.expect("v");
                    assert!(
                        close(f(r, &["I200", "CGS"]), gs) && close(f(r, &["I200", "CHdg"]), hdg)
                    );
                    assert!(
                        t.skipped.contains(&"250"),
                        "the Mode S MB data is skipped by format: {:?}",
                        t.skipped
                    );
                    n += 1;
                }
            } else {
                for rec in cat062::decode_block(block).expect("decodes") {
                    let t = rec.expect("record");
                    let r = &reference[n];
                    assert_eq!(val(r, &["I040", "TrkN"]), t.track_number as u64);
                    assert!(close(f(r, &["I070", "ToT"]), t.tod_s));
                    let (lat, lon) = t.wgs84.expect("wgs84");
                    assert!(
                        close(f(r, &["I105", "Lat"]), lat) && close(f(r, &["I105", "Lon"]), lon)
                    );
                    let (x, y) = t.xy_m.expect("xy");
                    assert!(close(f(r, &["I100", "X"]), x) && close(f(r, &["I100", "Y"]), y));
                    let (vx, vy) = t.velocity_mps.expect("v");
                    assert!(close(f(r, &["I185", "Vx"]), vx) && close(f(r, &["I185", "Vy"]), vy));
                    assert!(close(
                        f(r, &["I136", "MFL"]),
                        t.flight_level.expect("fl") * 100.0
                    ));
                    let m = t.measured.expect("340");
                    let (rho, theta) = m.polar.expect("pos");
                    assert!(
                        close(f(r, &["I340", "POS", "RHO"]), rho)
                            && close(f(r, &["I340", "POS", "THETA"]), theta)
                    );
                    for (name, age) in &t.ages_s {
                        assert!(close(f(r, &["I290", name, name]), *age), "{name}");
                    }
                    n += 1;
                }
            }
        }
        assert_eq!(n, reference.len(), "{file}: every record read");
        assert!(n > 0);
    }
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
            skipped: Vec::new(),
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
