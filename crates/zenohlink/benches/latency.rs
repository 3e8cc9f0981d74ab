//! Observation → released mission through the mesh on Zenoh (issue 22): the deployment of
//! `cargo bench -p mesh --bench latency` (one sector, the command node, the net's fleet), each
//! node its own Zenoh client session, all clients of one router on 127.0.0.1. Every message
//! leaves its node's session, is routed by the router and arrives through a subscriber
//! callback; the timer runs from the EO report's publication until every copy its passage
//! caused has arrived and been handled. Percentiles go to
//! `$CARGO_TARGET_DIR/criterion/mesh_latency_zenoh.json` for `scripts/bench-report`.
//!
//!   cargo bench -p zenohlink --bench latency

use criterion::{criterion_group, criterion_main, Criterion};
use mesh::deploy::Routing;
use std::time::Instant;
use zenohlink::fabric::Fabric;

fn fabric(spec: &netspec::NetSpec) -> Fabric {
    let ep = zenohlink::loopback_endpoint().expect("a free port");
    // One sector node, the command node, a vehicle node per vehicle of the fleet.
    Fabric::open(&ep, 2 + spec.roles.fleet.len()).expect("router and sessions")
}

fn latency(c: &mut Criterion) {
    let spec = scenario::coastal_net().expect("net");
    let t0 = Instant::now();
    let now = move || t0.elapsed().as_secs_f64();
    let passages =
        mesh::scale::passages(fabric(&spec), &spec, Routing::Hierarchical, 50, 1_000, &now)
            .expect("every target tasks its vehicles");
    let mut lat: Vec<f64> = passages.iter().map(|p| p.latency_s * 1e6).collect();
    let json = serde_json::json!({
        "observation_to_mission": testkit::bench::summary(&mut lat),
        "messages_per_passage": passages.iter().map(|p| p.messages).sum::<u64>() as f64 / passages.len() as f64,
    });
    eprintln!("mesh latency on Zenoh (µs): {json}");
    testkit::bench::write_json("mesh_latency_zenoh.json", &json);
    // `summary` sorted the samples: their distribution, for a look.
    match testkit::bench::latency_svg(
        "observation → released mission through the mesh, on Zenoh (127.0.0.1)",
        &[("observation → mission", &lat)],
        None,
    ) {
        Ok(svg) => testkit::bench::write_text("mesh_latency_zenoh.svg", &svg),
        Err(e) => eprintln!("no plot: {e}"),
    }

    let mut g = c.benchmark_group("mesh_latency_zenoh");
    g.sample_size(10);
    g.bench_function("observation_to_mission", |b| {
        b.iter_custom(|n| {
            mesh::scale::passages_time(fabric(&spec), &spec, n as usize, &now).expect("passages")
        })
    });
    g.finish();
}

criterion_group!(benches, latency);
criterion_main!(benches);
