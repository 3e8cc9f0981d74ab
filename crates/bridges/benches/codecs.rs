//! Codec throughput, against a baseline in the same process, and the latency from an ASTERIX
//! datagram arriving on loopback to its observation token entering the coastal net.
//!
//!   cargo bench -p bridges --bench codecs
//!
//! Baseline: the same reports as JSON objects through serde_json — what a bridge that
//! received JSON would pay — so the ratio says what the binary codec costs against it.

use bridges::asterix::{block, cat048};
use criterion::{criterion_group, Criterion, Throughput};
use std::hint::black_box;
use std::net::UdpSocket;
use std::time::{Duration, Instant};

fn reports(n: usize) -> Vec<cat048::TargetReport> {
    (0..n)
        .map(|i| cat048::TargetReport {
            sac: 25,
            sic: 201,
            tod_s: 36000.0 + i as f64 / 128.0,
            typ: 1,
            polar: Some((
                (i % 2000) as f64 / 256.0 + 1.0,
                (i * 37 % 65536) as f64 * 360.0 / 65536.0,
            )),
            flight_level: Some((i % 40) as f64 / 4.0),
            track_number: Some((i % 4096) as u16),
            velocity: Some((
                (i % 200) as f64 * 3600.0 / 16384.0,
                (i * 91 % 65536) as f64 * 360.0 / 65536.0,
            )),
            track_status: Some(cat048::TrackStatus {
                rad: 1,
                ..Default::default()
            }),
            ..Default::default()
        })
        .collect()
}

fn codecs(c: &mut Criterion) {
    let rs = reports(100);
    let recs: Vec<Vec<u8>> = rs
        .iter()
        .map(|r| cat048::encode(r).expect("encodes"))
        .collect();
    let b = block(48, &recs).expect("block");
    let json: Vec<String> = rs
        .iter()
        .map(|r| serde_json::to_string(r).expect("json"))
        .collect();
    let mut g = c.benchmark_group("cat048_100_records");
    g.throughput(Throughput::Elements(100));
    g.bench_function("decode", |bench| {
        bench.iter(|| black_box(cat048::decode_block(black_box(&b))))
    });
    // Mode S plots: Mode-3/A, aircraft address and callsign too (the callsign is held inline,
    // so these decode without an allocation as well).
    let mode_s: Vec<Vec<u8>> = rs
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let r = cat048::TargetReport {
                typ: 5,
                mode3a: Some((i % 4096) as u16),
                aircraft_address: Some(0x3c_0000 + i as u32),
                callsign: Some(["DLH65A", "UAV17", "X1Y2Z3W4"][i % 3].into()),
                ..r.clone()
            };
            cat048::encode(&r).expect("encodes")
        })
        .collect();
    let bs = block(48, &mode_s).expect("block");
    g.bench_function("decode_mode_s", |bench| {
        bench.iter(|| black_box(cat048::decode_block(black_box(&bs))))
    });
    g.bench_function("encode", |bench| {
        bench.iter(|| {
            let recs: Vec<Vec<u8>> = rs
                .iter()
                .map(|r| cat048::encode(black_box(r)).expect("encodes"))
                .collect();
            black_box(block(48, &recs))
        })
    });
    g.bench_function("baseline_json_parse", |bench| {
        bench.iter(|| {
            for j in &json {
                black_box(serde_json::from_str::<serde_json::Value>(black_box(j)).expect("json"));
            }
        })
    });
    g.finish();
}

fn mavlink(c: &mut Criterion) {
    use bridges::mavlink::{command, guided, Command, Geo, Link};
    let mut tx = Link::new(255, 190, Some([7; 32]), 0);
    let msgs: Vec<_> = (0..100)
        .map(|i| {
            if i % 2 == 0 {
                command((7, 1), Command::Arm)
            } else {
                guided(
                    (7, 1),
                    Geo {
                        lat_deg: 43.0 + i as f64 * 1e-4,
                        lon_deg: 10.0,
                        alt_m: 50.0,
                    },
                )
            }
        })
        .collect();
    let signed: Vec<u8> = msgs.iter().flat_map(|m| tx.encode(m)).collect();
    let mut plain_tx = Link::new(255, 190, None, 0);
    let unsigned: Vec<u8> = msgs.iter().flat_map(|m| plain_tx.encode(m)).collect();
    let mut g = c.benchmark_group("mavlink_100_frames");
    g.throughput(Throughput::Elements(100));
    g.bench_function("decode_unsigned", |b| {
        b.iter(|| black_box(Link::new(7, 1, None, 0).decode(black_box(&unsigned))))
    });
    // Signature checking is per stream and refuses repeated timestamps, so each iteration
    // verifies the same batch on a fresh link.
    g.bench_function("decode_signed_verified", |b| {
        b.iter(|| black_box(Link::new(7, 1, Some([7; 32]), 0).decode(black_box(&signed))))
    });
    g.finish();
}

criterion_group!(benches, codecs, mavlink);

/// One report per datagram over 127.0.0.1; the receiver decodes, maps to a RadarTrack and
/// publishes it into the coastal net. Prints p50/p99/max of send → token entered.
fn loopback_latency() {
    let n = 10_000;
    let rx = UdpSocket::bind("127.0.0.1:0").expect("bind");
    rx.set_read_timeout(Some(Duration::from_secs(2)))
        .expect("timeout");
    let addr = rx.local_addr().expect("addr");
    let spec = scenario::coastal_net().expect("net");
    let mut engine = tbcspn::Engine::new(
        spec.build().expect("net"),
        tbcspn::Config {
            record_not_fired: false,
            ..Default::default()
        },
    );
    let head = tbcspn::TokenHead::new(
        "RadarTrack",
        vec![tbcspn::Topic::new("sensor/radar")],
        "radar/coastal-1",
    );
    let site = tbcspn::Position {
        e_m: 0.0,
        n_m: -200.0,
        u_m: 30.0,
    };
    let datagrams: Vec<Vec<u8>> = reports(n)
        .iter()
        .map(|r| block(48, &[cat048::encode(r).expect("encodes")]).expect("block"))
        .collect();
    let start = Instant::now();
    let sender = std::thread::spawn(move || {
        let tx = UdpSocket::bind("127.0.0.1:0").expect("bind");
        let mut sent = Vec::with_capacity(datagrams.len());
        for d in &datagrams {
            sent.push(start.elapsed());
            tx.send_to(d, addr).expect("send");
            // A steady feed, not a burst: a radar's reports arrive spread over its scan.
            std::thread::sleep(Duration::from_micros(100));
        }
        sent
    });
    let mut buf = [0u8; 2048];
    let mut arrived = Vec::with_capacity(n);
    for i in 0..n {
        let Ok(len) = rx.recv(&mut buf) else { break };
        for r in cat048::decode_block(&buf[..len])
            .into_iter()
            .flatten()
            .flatten()
        {
            if let Some(d) = cat048::observation(&r, site, 36000.0, &head) {
                let now = tbcspn::Time::from_secs_f64(i as f64 / 128.0 + 1.0).expect("t");
                let _ = engine.publish(now.max(engine.now()), d);
            }
        }
        engine.clear_events();
        arrived.push(start.elapsed());
    }
    let sent = sender.join().expect("sender");
    let mut lat: Vec<f64> = sent
        .iter()
        .zip(&arrived)
        .map(|(s, a)| (a.as_secs_f64() - s.as_secs_f64()) * 1e6)
        .collect();
    lat.sort_by(f64::total_cmp);
    let q = |p: f64| lat[((lat.len() - 1) as f64 * p) as usize];
    println!(
        "asterix loopback → token entered: {} datagrams, p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        lat.len(),
        q(0.5),
        q(0.99),
        lat.last().copied().unwrap_or_default()
    );
}

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    loopback_latency();
}
