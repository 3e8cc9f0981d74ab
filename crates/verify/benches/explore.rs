//! The verifier at scale: the coastal net on the shipped space (verify/coastal.toml) and with
//! 1, 2 and 4 concurrent targets (a tight formation: the copies are interchangeable),
//! explored with every reduction and with none, on one thread and on two. Prints the table of
//! states explored, then times explorations with criterion (the unreduced run is the
//! baseline of the reduced one, one thread the baseline of two, in the same process), and the
//! unreduced shipped space as states per second.
//!
//!   cargo bench -p verify --bench explore

use criterion::{criterion_group, Criterion};
use std::time::Instant;
use verify::Reduction;

/// The allocator `gswarm` runs with (see crates/gswarm/src/main.rs), so that the figures are
/// the binary's.
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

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

fn shipped() -> verify::Space {
    let text = include_str!("../../../verify/coastal.toml");
    verify::parse_space("verify/coastal.toml", text).unwrap_or_else(|e| panic!("{e}"))
}

fn explore(spec: &netspec::NetSpec, space: &verify::Space, r: Reduction) -> verify::Outcome {
    explore_on(spec, space, r, 1)
}

fn explore_on(
    spec: &netspec::NetSpec,
    space: &verify::Space,
    r: Reduction,
    threads: usize,
) -> verify::Outcome {
    verify::verify_on(spec, space, &space.properties, r, STATES_MAX, threads)
        .unwrap_or_else(|e| panic!("{e}"))
}

fn table() {
    let spec = net();
    println!("space        threads  reduction  states      merged      transitions  seconds   states/s   violations  complete");
    let spaces = [
        ("shipped", shipped()),
        ("1 target", space(1)),
        ("2 targets", space(2)),
        ("4 targets", space(4)),
    ];
    for (label, s) in &spaces {
        for (threads, name, r) in [
            (1, "all", Reduction::ALL),
            (2, "all", Reduction::ALL),
            (
                2,
                "merge",
                Reduction {
                    symmetry: false,
                    ..Reduction::ALL
                },
            ),
            (1, "none", Reduction::NONE),
            (2, "none", Reduction::NONE),
        ] {
            let t = Instant::now();
            let out = explore_on(&spec, s, r, threads);
            let secs = t.elapsed().as_secs_f64();
            println!(
                "{label:<12} {threads:<8} {name:<10} {:<11} {:<11} {:<12} {:<9.2} {:<10.0} {:<11} {}",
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
    let coastal = shipped();
    g.bench_function("shipped space, all reductions, 1 thread (baseline)", |b| {
        b.iter(|| explore_on(&spec, &coastal, Reduction::ALL, 1))
    });
    g.bench_function("shipped space, all reductions, 2 threads", |b| {
        b.iter(|| explore_on(&spec, &coastal, Reduction::ALL, 2))
    });
    g.finish();
    // States per second on the coastal space as criterion counts them (issue 18's goal): the
    // unreduced exploration, whose every state is explored, on one thread and on two.
    let states = explore_on(&spec, &coastal, Reduction::NONE, 1).stats.states;
    let mut g = c.benchmark_group("states_per_s");
    g.sample_size(10);
    g.throughput(criterion::Throughput::Elements(states));
    for threads in [1, 2] {
        g.bench_function(
            format!("shipped space, no reduction, {threads} thread(s)"),
            |b| b.iter(|| explore_on(&spec, &coastal, Reduction::NONE, threads)),
        );
    }
    g.finish();
}

criterion_group!(benches, bench);

fn main() {
    table();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
