//! What the gate costs a node: the coastal case study's sensor reports run through the coastal
//! net with the gate installed (it digests every token that enters, for the evidence binding)
//! and without any authority (the same firings; authority places would admit nothing), in the
//! same process. The ratio is the figure; absolute times depend on the machine.
//!
//!   cargo bench -p authority --bench gate

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use tbcspn::{Config, Engine};

const NET: &str = include_str!("../../../nets/coastal.toml");
const NOMINAL: &str = include_str!("../../../scenarios/coastal/nominal.jsonl");
const REGISTRY: &str = include_str!("../../../keys/registry.toml");

/// The nominal reports, repeated `copies` times 60 s apart (one target each time).
fn feed(copies: usize) -> Vec<netspec::Call> {
    let lines: Vec<&str> = NOMINAL
        .lines()
        .filter(|l| l.contains("\"token\"") && !l.contains("\"key_id\""))
        .collect();
    let mut text = String::new();
    for k in 0..copies {
        let dt = 60.0 * k as f64;
        for l in &lines {
            let mut v: serde_json::Value = serde_json::from_str(l).expect("line");
            v["at"] = serde_json::json!(v["at"].as_f64().unwrap_or(0.0) + dt);
            if let Some(t) = v["token"]["t"].as_f64() {
                v["token"]["t"] = serde_json::json!(t + dt);
            }
            text.push_str(&v.to_string());
            text.push('\n');
        }
    }
    let mut now = tbcspn::Time::ZERO;
    netspec::parse_inputs(&text)
        .iter()
        .map(|item| {
            let c = netspec::Call::for_input(item, now, "bench");
            now = c.at();
            c
        })
        .collect()
}

/// Runs `calls` on a copy of `template` (engines clone, with their authority's memory).
fn run(template: &Engine, calls: &[netspec::Call]) -> usize {
    let mut e = template.clone();
    let mut events = 0;
    for c in calls {
        let _ = c.apply(&mut e);
        events += e.take_events().len();
    }
    events
}

fn bench(c: &mut Criterion) {
    let spec = netspec::parse_net("nets/coastal.toml", NET).expect("net");
    let calls = feed(50);
    let bare = Engine::new(spec.build().expect("builds"), Config::default());
    let gated = Engine::new(spec.build().expect("builds"), Config::default()).with_authority(
        Box::new(authority::Gate::new(
            authority::Registry::parse("keys/registry.toml", REGISTRY).expect("registry"),
            authority::Deployment::new("bench", authority::Utc(0)),
        )),
    );
    assert_eq!(run(&bare, &calls), run(&gated, &calls), "the same events");
    let mut g = c.benchmark_group("coastal_50_targets");
    g.bench_function("no_authority", |b| b.iter(|| black_box(run(&bare, &calls))));
    g.bench_function("gate", |b| b.iter(|| black_box(run(&gated, &calls))));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
