//! The verifier at scale: the coastal net with 1, 2 and 4 concurrent targets (a tight
//! formation: the copies are interchangeable), explored with every reduction and with none.
//! Prints the table of states explored, then times explorations with criterion (the
//! unreduced run is the baseline of the reduced one, in the same process).
//!
//!   cargo bench -p verify --bench explore

use criterion::{criterion_group, Criterion};
use std::time::Instant;
use verify::Reduction;

const STATES_MAX: u64 = 3_000_000;

fn space(k: u32) -> verify::Space {
    let text = format!(
        r#"
[space]
name = "coastal, {k} targets"
windows = {{ CandidateTarget = 5.0, ConfirmedThreat = 10.0 }}
conflicts = [{{ label = "CandidateTarget", with = "LikelyCivilianTraffic", ths_s = 5.0 }}]
[[input]]
name = "radar"
at = [10]
nominal = true
copies = {k}
token = {{ label = "RadarTrack", topics = ["sensor/radar"], source = "radar/1", confidence = 0.72, ttl_s = 30, payload = {{ track_id = "trk-#k", altitude_m = 120.0, speed_mps = 18.0, pos = {{ "$pos" = [800.0, 2400.0, 120.0] }} }} }}
[[input]]
name = "rf"
at = [12, 25]
optional = true
nominal = true
copies = {k}
token = {{ label = "RfDetection", topics = ["sensor/rf"], source = "rf/1", confidence = 0.65, ttl_s = 30, payload = {{ band = "2.4GHz", signature = "fhss", bearing_deg = 20.0, remote_id = false }} }}
[[input]]
name = "eo"
at = [16, 50]
optional = true
nominal = true
copies = {k}
token = {{ label = "EoDetection", topics = ["sensor/eo"], source = "eo/1", confidence = 0.9, ttl_s = 20, payload = {{ class = "small_uav", class_likelihood = 0.86, pos = {{ "$pos" = [820.0, 2380.0, 118.0] }} }} }}
[[input]]
name = "approve"
at = [22, 350]
optional = true
nominal = true
copies = {k}
token = {{ label = "Authorisation", topics = ["supervisor/authorisation"], source = "op/1", confidence = 1.0, ttl_s = 120, payload = {{ decision = "approve", mission_type = "intercept", target = "trk-#k", reason = "r" }} }}
"#
    );
    verify::parse_space("bench.toml", &text).unwrap_or_else(|e| panic!("{e}"))
}

fn net() -> netspec::NetSpec {
    let text = include_str!("../../../nets/coastal.toml");
    netspec::parse_net("nets/coastal.toml", text).unwrap_or_else(|e| panic!("{e}"))
}

fn explore(spec: &netspec::NetSpec, space: &verify::Space, r: Reduction) -> verify::Outcome {
    verify::verify(spec, space, &space.properties, r, STATES_MAX).unwrap_or_else(|e| panic!("{e}"))
}

fn table() {
    let spec = net();
    println!("targets  reduction  states      merged      transitions  seconds   states/s   violations  complete");
    for k in [1, 2, 4] {
        let s = space(k);
        for (name, r) in [
            ("all", Reduction::ALL),
            (
                "merge",
                Reduction {
                    symmetry: false,
                    ..Reduction::ALL
                },
            ),
            ("none", Reduction::NONE),
        ] {
            let t = Instant::now();
            let out = explore(&spec, &s, r);
            let secs = t.elapsed().as_secs_f64();
            println!(
                "{k:<8} {name:<10} {:<11} {:<11} {:<12} {:<9.2} {:<10.0} {:<11} {}",
                out.stats.states,
                out.stats.merged,
                out.stats.transitions,
                secs,
                out.stats.states as f64 / secs,
                out.violations.len(),
                if out.stats.truncated {
                    "no (states-max)"
                } else {
                    "yes"
                }
            );
        }
    }
}

fn bench(c: &mut Criterion) {
    let spec = net();
    let one = space(1);
    let two = space(2);
    let mut g = c.benchmark_group("explore");
    g.sample_size(10);
    g.bench_function("1 target, no reduction (baseline)", |b| {
        b.iter(|| explore(&spec, &one, Reduction::NONE))
    });
    g.bench_function("1 target, all reductions", |b| {
        b.iter(|| explore(&spec, &one, Reduction::ALL))
    });
    g.bench_function("2 targets, all reductions", |b| {
        b.iter(|| explore(&spec, &two, Reduction::ALL))
    });
    g.finish();
}

criterion_group!(benches, bench);

fn main() {
    table();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
