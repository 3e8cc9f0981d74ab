//! What durability costs, measured in one process against the in-memory record:
//!
//! - `live_path`: the coastal case study's sensor reports, repeated (one target a minute),
//!   fed line by line through the live node's path (`Node::feed`: parse, engine, encode,
//!   chain, seal, sign, SQLite with `synchronous = FULL`) with group commit (the default, ≤500
//!   entries or ≤3 ms), with one commit per input line (the node before group commit), and through the
//!   same engine with its in-memory record only (the baseline). Throughput in store entries
//!   (inputs, calls and engine events).
//! - `store_append`: `Store::append` at batch sizes 1, 100, 1,000 and 10,000, against
//!   pushing the same entries into a vector in memory.
//!
//! Before the timed runs, ten passes of each live variant print their pooled throughput and
//! the latency durability adds to an event (from staged to durable: p50, p99, max), which
//! criterion does not report.
//!
//!   cargo bench -p node --bench durable

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use node::{GroupCommit, Node};
use std::hint::black_box;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Passes pooled for the latency figures.
const PASSES: usize = 10;

const NOMINAL: &str = include_str!("../../../scenarios/coastal/nominal.jsonl");

/// The nominal sensor reports, `copies` times, 60 s apart, as input lines.
fn feed(copies: usize) -> Vec<String> {
    let lines: Vec<&str> = NOMINAL
        .lines()
        .filter(|l| l.contains("\"token\"") && !l.contains("\"key_id\""))
        .collect();
    let mut out = Vec::new();
    for k in 0..copies {
        let dt = 60.0 * k as f64;
        for l in &lines {
            let mut v: serde_json::Value = serde_json::from_str(l).expect("line");
            v["at"] = serde_json::json!(v["at"].as_f64().unwrap_or(0.0) + dt);
            if let Some(t) = v["token"]["t"].as_f64() {
                v["token"]["t"] = serde_json::json!(t + dt);
            }
            if let Some(p) = v["token"]["payload"]["track_id"].as_str() {
                v["token"]["payload"]["track_id"] = serde_json::json!(format!("{p}-{k}"));
            }
            out.push(v.to_string());
        }
    }
    out
}

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("gs-bench-durable-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("dir");
    d
}

static RUN: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// A fresh node on a fresh store (its creation not timed).
fn node(d: &std::path::Path, commit: GroupCommit) -> Node {
    let n = RUN.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let (mut node, _) = Node::start_as(
        &d.join(format!("live-{n}.db")),
        "nets/coastal.toml",
        scenario::COASTAL_NET,
        scenario::REGISTRY,
        Some(&scenario::deployment()),
        Box::new(|_, _, _| true),
    )
    .expect("node");
    node.group_commit(commit).expect("set");
    node
}

/// Feeds every line, commits what is staged; returns the entries written.
fn live(node: &mut Node, lines: &[String]) -> u64 {
    let before = node.head().0;
    for l in lines {
        node.feed(l).expect("fed");
    }
    node.flush().expect("flushed");
    node.head().0 - before
}

/// The same lines through the engine alone, recording in memory: the baseline.
fn in_memory(lines: &[String]) -> usize {
    let spec = scenario::coastal_net().expect("net");
    let mut e = tbcspn::Engine::new(spec.build().expect("builds"), tbcspn::Config::default());
    let mut record = tbcspn::Record::new();
    let mut now = tbcspn::Time::ZERO;
    let mut n = 0;
    for (i, item) in netspec::parse_inputs(&lines.join("\n")).iter().enumerate() {
        let origin = format!("input {}", i + 1);
        let c = netspec::Call::for_input(item, now, &origin);
        now = c.at();
        let (made, _) = c.feed(&mut e, &origin);
        n += 1 + made.len();
        let ev = e.take_events();
        n += ev.len();
        record.extend(ev);
    }
    black_box(record.events().len());
    n
}

fn percentile(waits: &mut [(Duration, usize)], q: f64) -> Duration {
    waits.sort();
    let total: usize = waits.iter().map(|w| w.1).sum();
    let want = (total as f64 * q).ceil() as usize;
    let mut seen = 0;
    for (d, n) in waits.iter() {
        seen += n;
        if seen >= want {
            return *d;
        }
    }
    waits.last().map_or(Duration::ZERO, |w| w.0)
}

fn bench(c: &mut Criterion) {
    let d = dir();
    let lines = feed(200);
    // Latency each variant adds to an event, over one whole pass.
    for (name, commit) in [
        (
            "group commit (1,000 entries / 5 ms)",
            GroupCommit {
                max_entries: 1_000,
                max_wait: Duration::from_millis(5),
            },
        ),
        (
            "group commit (500 entries / 3 ms, the default)",
            GroupCommit::default(),
        ),
        ("one commit per input line", GroupCommit::EACH_INPUT),
    ] {
        // Ten passes, each on a fresh node, pooled: one pass is ~20 ms, too short to judge.
        let (mut entries, mut took, mut w) = (0, Duration::ZERO, Vec::new());
        for _ in 0..PASSES {
            let mut n = node(&d, commit);
            n.measure_commit_waits();
            let t = Instant::now();
            entries += live(&mut n, &lines);
            took += t.elapsed();
            w.extend(n.take_commit_waits());
        }
        eprintln!(
            "live path, {name}: {entries} entries in {took:?} over {PASSES} passes ({:.0} entries/s); added latency p50 {:?}, p99 {:?}, max {:?}",
            entries as f64 / took.as_secs_f64(),
            percentile(&mut w, 0.5),
            percentile(&mut w, 0.99),
            percentile(&mut w, 1.0)
        );
    }
    // The same at a steady rate (an input line every `gap`, spun, not slept): the latency
    // at a load below saturation, where an operator's node runs.
    // Ten times the feed, so that each rate runs for a quarter of a second or more.
    let long = feed(2_000);
    for per_s in [50_000.0, 100_000.0, 150_000.0, 200_000.0, 250_000.0] {
        let mut n = node(&d, GroupCommit::default());
        n.measure_commit_waits();
        let per_line = in_memory(&long) as f64 / long.len() as f64;
        let gap = Duration::from_secs_f64(per_line / per_s);
        let t = Instant::now();
        for (i, l) in long.iter().enumerate() {
            while t.elapsed() < gap.mul_f64(i as f64) {
                std::hint::spin_loop();
            }
            n.feed(l).expect("fed");
            if n.flush_due() {
                // A quiet feed commits at its time bound, as `gswarm node` does.
                n.flush().expect("flushed");
            }
        }
        n.flush().expect("flushed");
        let took = t.elapsed();
        let mut w = n.take_commit_waits();
        let entries: usize = w.iter().map(|x| x.1).sum();
        eprintln!(
            "live path at {per_s:.0} entries/s offered (default group commit): {:.0} entries/s durable; added latency p50 {:?}, p99 {:?}, max {:?}",
            entries as f64 / took.as_secs_f64(),
            percentile(&mut w, 0.5),
            percentile(&mut w, 0.99),
            percentile(&mut w, 1.0)
        );
    }
    let entries = in_memory(&lines) as u64;
    let mut g = c.benchmark_group("live_path");
    g.throughput(Throughput::Elements(entries));
    g.sample_size(10);
    g.bench_function("in_memory_record", |b| {
        b.iter(|| black_box(in_memory(&lines)))
    });
    for (name, commit) in [
        ("group_commit", GroupCommit::default()),
        ("commit_per_input", GroupCommit::EACH_INPUT),
    ] {
        // One input line per fsync is slow: that variant is timed on a tenth of the feed.
        let part = if name == "commit_per_input" {
            &lines[..lines.len() / 10]
        } else {
            &lines[..]
        };
        let part_entries = if name == "commit_per_input" {
            in_memory(part) as u64
        } else {
            entries
        };
        g.throughput(Throughput::Elements(part_entries));
        g.bench_function(name, |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    let mut n = node(&d, commit);
                    let t = Instant::now();
                    black_box(live(&mut n, part));
                    total += t.elapsed();
                }
                total
            })
        });
    }
    g.finish();

    // Store::append against memory, on the entry bodies the live path writes.
    let bodies: Vec<(String, String)> = {
        let mut n = node(&d, GroupCommit::default());
        live(&mut n, &lines[..200]);
        drop(n);
        let path = d.join(format!(
            "live-{}.db",
            RUN.load(std::sync::atomic::Ordering::Relaxed) - 1
        ));
        store::Store::read(&path)
            .expect("store")
            .entries(None)
            .expect("entries")
            .into_iter()
            .map(|e| (e.kind, e.body))
            .collect()
    };
    let mut g = c.benchmark_group("store_append");
    g.sample_size(10);
    for batch in [1usize, 100, 1_000, 10_000] {
        let entries: Vec<(&str, i64, String)> = (0..batch)
            .map(|i| {
                let (k, b) = &bodies[i % bodies.len()];
                (k.as_str(), i as i64, b.clone())
            })
            .collect();
        g.throughput(Throughput::Elements(batch as u64));
        g.bench_with_input(BenchmarkId::new("in_memory", batch), &entries, |b, e| {
            b.iter(|| black_box(e.to_vec()))
        });
        let path = d.join(format!("append-{batch}.db"));
        let mut s = store::Store::create(&path).expect("store");
        // The store takes borrowed bodies: nothing is cloned for it.
        g.bench_with_input(BenchmarkId::new("store", batch), &entries, |b, e| {
            b.iter(|| {
                black_box(
                    s.append(e.iter().map(|(k, t, body)| (*k, *t, body.as_str())))
                        .expect("appended"),
                )
            })
        });
        // What the file costs: closing the store folds its WAL into the file.
        let appended = s.head().0;
        drop(s);
        if appended > 0 {
            let bytes = std::fs::metadata(&path).map_or(0, |m| m.len());
            let body: usize = entries.iter().map(|e| e.2.len()).sum();
            eprintln!(
                "store file at batch {batch}: {:.0} bytes an entry ({:.0} bytes of body)",
                bytes as f64 / appended as f64,
                body as f64 / batch as f64
            );
        }
    }
    g.finish();
    let _ = std::fs::remove_dir_all(&d);
}

criterion_group!(benches, bench);
criterion_main!(benches);
