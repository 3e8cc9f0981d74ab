//! Observation → released mission through the mesh on the in-process bus (issue 22): one
//! sector node, the command node and the net's fleet as vehicle nodes, on `LocalBus`, each
//! node the same code the Zenoh processes run. Each sample is one target: its radar and RF
//! reports go first, untimed; the timer runs from the EO report's publication until nothing
//! it caused is in flight (the sector fuses it into a ConfirmedThreat and forwards it sealed,
//! the command node's standing authority decides, the gate admits the decision, the mission
//! is released and its tasks go out sealed to the vehicles, which open them; every
//! acknowledgement is sealed and opened too).
//!
//! Beside the percentiles, the same process measures what the passage is made of: every
//! message one passage put on the bus is captured, and its seal (an ed25519 signature), its
//! opening by each receiver (a signature check), its line's JSON decoding and encoding, and
//! its key's routing (parsed per message, the way the bus routed before, and precompiled, the
//! way it routes now) are each timed alone on that very message. Written to
//! `$CARGO_TARGET_DIR/criterion/mesh_latency.json` for `scripts/bench-report`.
//!
//!   cargo bench -p mesh --bench latency

use criterion::{criterion_group, Criterion};
use mesh::bus::{Bus, BusStats, Delivery, LocalBus, NodeId};
use mesh::deploy::{simulated_command, simulated_sector_key, Routing, COMMAND_DEPLOYMENT};
use mesh::keys::{chunks, matches, KeyExpr};
use std::cell::RefCell;
use std::rc::Rc;
use std::time::Instant;

/// What one passage put on the bus: key, payload, copies delivered.
type Captured = Rc<RefCell<Vec<(String, Vec<u8>, u64)>>>;

/// The in-process bus, with every publication and its subscriptions captured.
struct Tap {
    bus: LocalBus,
    log: Captured,
    subscriptions: Rc<RefCell<Vec<String>>>,
}

impl Bus for Tap {
    fn subscribe(&mut self, node: NodeId, expr: &str) {
        self.subscriptions.borrow_mut().push(expr.to_string());
        self.bus.subscribe(node, expr);
    }
    fn put(&mut self, key: &str, payload: &[u8]) {
        let before = self.bus.stats().messages;
        self.bus.put(key, payload);
        let copies = self.bus.stats().messages - before;
        self.log
            .borrow_mut()
            .push((key.to_string(), payload.to_vec(), copies));
    }
    fn put_from(&mut self, from: NodeId, key: &str, payload: &[u8]) {
        let before = self.bus.stats().messages;
        self.bus.put_from(from, key, payload);
        let copies = self.bus.stats().messages - before;
        self.log
            .borrow_mut()
            .push((key.to_string(), payload.to_vec(), copies));
    }
    fn take(&mut self, node: NodeId) -> Vec<Delivery> {
        self.bus.take(node)
    }
    fn ready(&mut self) -> Vec<NodeId> {
        self.bus.ready()
    }
    fn stats(&self) -> BusStats {
        self.bus.stats()
    }
}

fn clock() -> impl Fn() -> f64 {
    let t0 = Instant::now();
    move || t0.elapsed().as_secs_f64()
}

/// The median of `n` timings of `f`, in µs.
fn median_us(n: usize, mut f: impl FnMut()) -> f64 {
    let mut v: Vec<f64> = (0..n)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    v.sort_by(f64::total_cmp);
    testkit::bench::percentile(&v, 0.5)
}

/// Each captured message's parts, timed alone on that message, summed over the passage.
fn breakdown(captured: &[(String, Vec<u8>, u64)], subscriptions: &[String]) -> serde_json::Value {
    let keys = simulated_command(&["s0".to_string()]);
    let sealer = simulated_sector_key("s0");
    let now = mesh::deploy::COMMAND_EPOCH.plus_secs(1.0);
    let compiled: Vec<KeyExpr> = subscriptions.iter().map(|e| KeyExpr::new(e)).collect();
    let (mut seals, mut opens, mut json, mut parsed, mut precompiled) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut sealed = 0;
    for (key, payload, copies) in captured {
        let text = String::from_utf8_lossy(payload);
        let line = match keys.registry.unseal(&text, now, COMMAND_DEPLOYMENT, key) {
            Ok(u) => {
                sealed += 1;
                let open = median_us(200, || {
                    let _ = keys.registry.unseal(&text, now, COMMAND_DEPLOYMENT, key);
                });
                opens += open * *copies as f64;
                seals += median_us(200, || {
                    let _ = authority::seal(&sealer, COMMAND_DEPLOYMENT, key, &u.line);
                });
                u.line
            }
            // The gateway's report is not sealed.
            Err(_) => text.to_string(),
        };
        // Decoded by each receiver, encoded once by its sender (an input line; a summary or
        // heartbeat is plain JSON, decoded as a value).
        let decode = median_us(200, || {
            let evs = netspec::parse_inputs(&line);
            if evs.iter().all(|e| e.is_err()) {
                let _ = serde_json::from_str::<serde_json::Value>(&line);
            }
        });
        let evs: Vec<_> = netspec::parse_inputs(&line)
            .into_iter()
            .filter_map(Result::ok)
            .collect();
        let encode = median_us(200, || {
            for e in &evs {
                if let Some(d) = &e.token {
                    let _ = netspec::draft_line(e.at, d);
                }
            }
        });
        json += decode * *copies as f64 + encode;
        parsed += median_us(200, || {
            let _ = subscriptions.iter().filter(|e| matches(e, key)).count();
        });
        precompiled += median_us(200, || {
            let k = chunks(key);
            let _ = compiled.iter().filter(|e| e.matches_chunks(&k)).count();
        });
    }
    serde_json::json!({
        "messages_put": captured.len(), "sealed": sealed,
        "seals_us": seals, "opens_us": opens, "json_us": json,
        "key_matching_parsed_per_message_us": parsed,
        "key_matching_precompiled_us": precompiled,
    })
}

fn latency(c: &mut Criterion) {
    let spec = scenario::coastal_net().expect("net");
    let now = clock();
    let passages = mesh::scale::passages(
        LocalBus::new(),
        &spec,
        Routing::Hierarchical,
        100,
        1_500,
        &now,
    )
    .expect("every target tasks its vehicles");
    let mut lat: Vec<f64> = passages.iter().map(|p| p.latency_s * 1e6).collect();
    let per = |f: &dyn Fn(&mesh::scale::Passage) -> u64| {
        passages.iter().map(f).sum::<u64>() as f64 / passages.len() as f64
    };
    // One passage again, captured, for its parts.
    let log: Captured = Rc::default();
    let subs = Rc::new(RefCell::new(Vec::new()));
    let tap = Tap {
        bus: LocalBus::new(),
        log: log.clone(),
        subscriptions: subs.clone(),
    };
    mesh::scale::passages(tap, &spec, Routing::Hierarchical, 0, 1, &now).expect("one passage");
    // Only the EO report's passage: what follows its publication (the last three puts of
    // the radar and RF reports' handling are before it).
    let all = log.borrow();
    let eo_at = all
        .iter()
        .rposition(|(k, _, _)| k.ends_with("/sensor/eo"))
        .expect("the EO report was published");
    let parts = breakdown(&all[eo_at..], &subs.borrow());
    let json = serde_json::json!({
        "observation_to_mission": testkit::bench::summary(&mut lat),
        "puts_per_passage": per(&|p| p.puts),
        "messages_per_passage": per(&|p| p.messages),
        "bytes_per_passage": per(&|p| p.bytes),
        "one_passage_parts": parts,
    });
    eprintln!("mesh latency (µs): {json}");
    testkit::bench::write_json("mesh_latency.json", &json);
    // `summary` sorted the samples: their distribution, for a look.
    match testkit::bench::latency_svg(
        "observation → released mission through the mesh, in-process bus",
        &[("observation → mission", &lat)],
        Some(25.0),
    ) {
        Ok(svg) => testkit::bench::write_text("mesh_latency.svg", &svg),
        Err(e) => eprintln!("no plot: {e}"),
    }

    let mut g = c.benchmark_group("mesh_latency");
    g.sample_size(20);
    g.bench_function("observation_to_mission", |b| {
        b.iter_custom(|n| {
            mesh::scale::passages_time(LocalBus::new(), &spec, n as usize, &now).expect("passages")
        })
    });
    g.finish();
}

criterion_group!(benches, latency);

fn main() {
    // `scripts/profile mesh`: this many targets and nothing else (no criterion), so that
    // callgrind counts the instructions of each EO report's passage
    // (`mesh::scale::complete_evidence`).
    if let Some(n) = std::env::var("GS_PROFILE_TARGETS")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        let spec = scenario::coastal_net().expect("net");
        let ps =
            mesh::scale::passages(LocalBus::new(), &spec, Routing::Hierarchical, 0, n, &|| 0.0)
                .expect("passages");
        println!("passages {}", ps.len());
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
