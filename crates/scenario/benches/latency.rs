//! Observation → released mission, in process (issue 22): the latency an operator feels, on
//! the shipped coastal net (its consultants t1, t2, t4 and its workers t8, t9 are transitions
//! of the net), with the real gate and a standing authority that decides at once (an
//! automaton's key, registered for interception: no human wait).
//!
//! Each sample is one target: its radar and RF reports are fed beforehand (untimed), then the
//! timer runs from the EO report's arrival to the InterceptMission's release and its vehicle
//! commands, through: t4 and t5 firing, the record kept, the automaton finding the
//! ConfirmedThreat, digesting its evidence and signing its approval (ed25519), the gate
//! verifying it, and t6–t9 firing. The signer's parts are timed alone as well (the digest of
//! the threat's evidence, the ed25519 signature), and the rest is the engine's and the gate's
//! (its own digest and signature check), so the floor the cryptography sets is visible.
//!
//! Percentiles are written to `$CARGO_TARGET_DIR/criterion/latency.json` (p50, p99, p99.9 in
//! µs) for `scripts/bench-report`; criterion times the same step for its usual estimate.
//!
//!   cargo bench -p scenario --bench latency

use criterion::{criterion_group, Criterion};
use std::time::{Duration, Instant};
use tbcspn::{Config, Engine, Record, Time, TokenDraft};

const DEPLOYMENT: &str = "bench/latency";

struct Pipeline {
    engine: Engine,
    record: Record,
    key: authority::Key,
    deployment: authority::Deployment,
    next: u64,
    nonce: u64,
}

/// One target's reports as drafts: radar and RF (fed untimed), and the EO report that
/// completes the evidence, at `t0` seconds.
fn reports(i: u64, t0: f64) -> (Vec<(Time, TokenDraft)>, (Time, TokenDraft)) {
    let e = 600.0 + (i % 50) as f64 * 10.0;
    let n = 2400.0 + (i % 7) as f64 * 10.0;
    let bearing = e.atan2(n).to_degrees().rem_euclid(360.0);
    let lines = format!(
        r#"{{"at": {t0}, "token": {{"label": "RadarTrack", "topics": ["sensor/radar"], "source": "radar/coastal-1", "confidence": 0.72, "ttl_s": 30, "payload": {{"track_id": "trk-{i}", "altitude_m": 120.0, "speed_mps": 18.0, "pos": {{"$pos": [{e}, {n}, 120.0]}}}}}}}}
{{"at": {t1}, "token": {{"label": "RfDetection", "topics": ["sensor/rf"], "source": "rf/passive-1", "confidence": 0.65, "ttl_s": 30, "payload": {{"band": "2.4GHz", "signature": "ocusync-like-fhss", "bearing_deg": {bearing}, "remote_id": false}}}}}}
{{"at": {t2}, "token": {{"label": "EoDetection", "topics": ["sensor/eo"], "source": "eo/uav-2-gimbal", "confidence": 0.9, "ttl_s": 20, "payload": {{"class": "small_uav", "class_likelihood": 0.86, "pos": {{"$pos": [{e2}, {n}, 118.0]}}}}}}}}"#,
        t1 = t0 + 1.5,
        t2 = t0 + 8.0,
        e2 = e + 20.0,
    );
    let mut drafts: Vec<(Time, TokenDraft)> = netspec::parse_inputs(&lines)
        .into_iter()
        .filter_map(|l| l.ok())
        .filter_map(|ev| ev.token.map(|d| (ev.at, d)))
        .collect();
    assert_eq!(drafts.len(), 3, "three reports");
    let eo = drafts.pop().expect("eo");
    (drafts, eo)
}

impl Pipeline {
    fn new() -> Pipeline {
        let spec = scenario::coastal_net().expect("net");
        let key = authority::Key::from_seed("automaton-1", "automaton/command", [9; 32]);
        let deployment =
            authority::Deployment::new(DEPLOYMENT, authority::Utc(1_805_014_800_000_000));
        let registry = authority::Registry {
            keys: vec![key.registration(
                &["intercept"],
                None,
                authority::Utc(0),
                authority::Utc::END,
            )],
            ..authority::Registry::default()
        };
        let gate = authority::Gate::new(registry, deployment.clone());
        let engine = Engine::new(spec.build().expect("builds"), Config::default())
            .with_authority(Box::new(gate));
        Pipeline {
            engine,
            record: Record::new(),
            key,
            deployment,
            next: 0,
            nonce: 0,
        }
    }

    /// Feeds the next target's radar and RF reports; returns its EO report.
    fn prepare(&mut self) -> (Time, TokenDraft) {
        let i = self.next;
        self.next += 1;
        let (before, eo) = reports(i, 10.0 + i as f64 * 40.0);
        for (at, d) in before {
            self.engine.inject(at, d).expect("report");
        }
        self.record.extend(self.engine.drain_events());
        eo
    }

    /// From the EO report's arrival to the mission's release: returns the time the signer's
    /// digest of the threat's evidence took, and the signature's. (Never inlined:
    /// `scripts/profile latency` counts the instructions inside it.)
    #[inline(never)]
    fn release(&mut self, eo: (Time, TokenDraft)) -> (Duration, Duration) {
        let (at, draft) = eo;
        self.engine.inject(at, draft).expect("eo");
        self.record.extend(self.engine.drain_events());
        let threat = self
            .engine
            .tokens_in("confirmed_threat")
            .into_iter()
            .max_by_key(|t| t.id())
            .expect("a ConfirmedThreat");
        let signing = Instant::now();
        self.nonce += 1;
        let evidence = authority::evidence_digest_in(&self.record, &threat);
        let digested = signing.elapsed();
        let grant = authority::grant_for(
            &threat,
            evidence,
            &self.deployment,
            "approve",
            "intercept",
            "standing ROE",
            self.deployment.utc(at),
            self.deployment.utc(at.plus(tbcspn::Span(120_000_000))),
            &format!("automaton-1/{}", self.nonce),
        );
        let approval = authority::sign_as(
            &self.key,
            &grant,
            "Authorisation",
            "supervisor/authorisation",
            Vec::new(),
        );
        let signed = signing.elapsed() - digested;
        self.engine.inject(at, approval).expect("approval");
        let events = self.engine.take_events();
        let released = events.iter().any(|e| {
            matches!(&e.body, tbcspn::EventBody::Fired(f)
                if f.produced().any(|(_, t)| t.label() == "UGVCommand"))
        });
        assert!(released, "the mission and its commands were released");
        self.record.extend(events);
        (digested, signed)
    }
}

fn latency(c: &mut Criterion) {
    // The percentiles: 3,000 targets, each timed on its own.
    let mut p = Pipeline::new();
    for _ in 0..200 {
        let eo = p.prepare();
        p.release(eo);
    }
    let (mut total, mut digest, mut sign) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..3_000 {
        let eo = p.prepare();
        let t = Instant::now();
        let (d, s) = p.release(eo);
        total.push(t.elapsed().as_secs_f64() * 1e6);
        digest.push(d.as_secs_f64() * 1e6);
        sign.push(s.as_secs_f64() * 1e6);
    }
    let engine: Vec<f64> = total
        .iter()
        .zip(digest.iter().zip(&sign))
        .map(|(t, (d, s))| t - d - s)
        .collect();
    let summary = testkit::bench::summary;
    let mut engine = engine;
    let json = serde_json::json!({
        "observation_to_mission": summary(&mut total),
        "evidence_digest": summary(&mut digest),
        "signing": summary(&mut sign),
        "engine_and_gate": summary(&mut engine),
    });
    eprintln!("latency (µs): {json}");
    testkit::bench::write_json("latency.json", &json);
    // `summary` sorted each series: the distributions, for a look.
    match testkit::bench::latency_svg(
        "observation → released mission, in process",
        &[
            ("observation → mission", &total),
            ("engine and gate", &engine),
        ],
        Some(10.0),
    ) {
        Ok(svg) => testkit::bench::write_text("latency.svg", &svg),
        Err(e) => eprintln!("no plot: {e}"),
    }
    // Criterion's own estimate of the same step.
    let mut g = c.benchmark_group("latency");
    g.sample_size(50);
    g.bench_function("observation_to_mission", |b| {
        b.iter_custom(|n| {
            let mut took = Duration::ZERO;
            for _ in 0..n {
                let eo = p.prepare();
                let t = Instant::now();
                p.release(eo);
                took += t.elapsed();
            }
            took
        })
    });
    g.finish();
}

/// `scripts/profile latency`: this many targets and nothing else (no criterion), so that
/// callgrind counts the instructions of `Pipeline::release` per mission.
fn profile_targets() -> Option<u64> {
    std::env::var("GS_PROFILE_TARGETS").ok()?.parse().ok()
}

criterion_group!(benches, latency);

fn main() {
    if let Some(n) = profile_targets() {
        let mut p = Pipeline::new();
        for _ in 0..n {
            let eo = p.prepare();
            p.release(eo);
        }
        println!("missions {n}");
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
