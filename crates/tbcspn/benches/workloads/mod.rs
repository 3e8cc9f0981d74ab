//! Workloads shared by the criterion benchmarks and the instruction-count profile.

#![allow(dead_code)]

use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::Arc;
use tbcspn::*;

/// The benchmarks allocate as the gswarm binary does, through mimalloc, unless built with
/// `--features system-alloc`, the baseline that choice is measured against. Both engines of
/// a paired benchmark run in the same process, so they share whichever it is.
#[cfg(not(feature = "system-alloc"))]
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

pub fn secs(s: f64) -> Time {
    Time::from_secs_f64(s).expect("finite")
}

thread_local! {
    // What a bridge keeps per message type: one head per (label, topic), one name per field.
    static HEADS: RefCell<HashMap<(String, String), Arc<TokenHead>>> = RefCell::new(HashMap::new());
    static KEYS: RefCell<HashMap<String, Arc<str>>> = RefCell::new(HashMap::new());
}

fn head(label: &str, topic: &str) -> Arc<TokenHead> {
    HEADS.with(|h| {
        h.borrow_mut()
            .entry((label.to_string(), topic.to_string()))
            .or_insert_with(|| TokenHead::new(label, vec![Topic::new(topic)], "bench"))
            .clone()
    })
}

fn key(k: &str) -> Arc<str> {
    KEYS.with(|m| {
        m.borrow_mut()
            .entry(k.to_string())
            .or_insert_with(|| Arc::from(k))
            .clone()
    })
}

pub fn obs(topic: &str, label: &str, t: f64, conf: f64, fields: Vec<(&str, Value)>) -> TokenDraft {
    TokenDraft {
        head: head(label, topic),
        confidence: conf,
        t: secs(t),
        ttl: Span::from_secs_f64(30.0).expect("finite"),
        payload: Payload::new(fields.into_iter().map(|(k, v)| (key(k), v)).collect()),
    }
}

pub fn pos(e: f64, n: f64, u: f64) -> Value {
    Value::Pos(Position {
        e_m: e,
        n_m: n,
        u_m: u,
    })
}

/// Five observations per target: a drone radar track, its RF link, its EO confirmation, and
/// a boat and a bird that the radar consultant must reject. 1 ms apart.
pub fn coastal_stream(targets: usize) -> Vec<(Time, TokenDraft)> {
    let mut v = Vec::with_capacity(targets * 5);
    for i in 0..targets {
        let t0 = i as f64 * 0.005;
        let id = Value::str(&format!("trk-{i}"));
        let bearing = (i * 37 % 360) as f64;
        let (e, n) = (
            2500.0 * bearing.to_radians().sin(),
            2500.0 * bearing.to_radians().cos(),
        );
        let radar = |alt: f64, speed: f64, id: Value| {
            vec![
                ("track_id", id),
                ("altitude_m", Value::Float(alt)),
                ("speed_mps", Value::Float(speed)),
                ("pos", pos(e, n, alt)),
            ]
        };
        v.push((
            secs(t0),
            obs(
                "sensor/radar",
                "RadarTrack",
                t0,
                0.8,
                radar(120.0, 18.0, id.clone()),
            ),
        ));
        v.push((
            secs(t0 + 0.001),
            obs(
                "sensor/rf",
                "RfDetection",
                t0 + 0.001,
                0.7,
                vec![
                    ("band", Value::str("2.4GHz")),
                    ("signature", Value::str("fhss")),
                    ("bearing_deg", Value::Float(bearing + 2.0)),
                    ("remote_id", Value::Bool(false)),
                ],
            ),
        ));
        v.push((
            secs(t0 + 0.002),
            obs(
                "sensor/radar",
                "RadarTrack",
                t0 + 0.002,
                0.8,
                radar(2.0, 8.0, Value::str("boat")),
            ),
        ));
        v.push((
            secs(t0 + 0.003),
            obs(
                "sensor/radar",
                "RadarTrack",
                t0 + 0.003,
                0.6,
                radar(40.0, 7.0, Value::str("bird")),
            ),
        ));
        v.push((
            secs(t0 + 0.004),
            obs(
                "sensor/eo",
                "EoDetection",
                t0 + 0.004,
                0.9,
                vec![
                    ("class", Value::str("small_uav")),
                    ("class_likelihood", Value::Float(0.85)),
                    ("pos", pos(e + 10.0, n, 118.0)),
                ],
            ),
        ));
    }
    v
}

/// Place `a` holds `n` live tokens whose expiries are spread 0.1 s apart; the window is
/// ±0.5 s, so about ten tokens fall inside it whatever `n` is. A `b` token reads one `a` with
/// the same key parity (the guard) and is consumed.
pub fn join_net() -> Net {
    let guard = |b: &Binding<'_>| {
        let (Some(x), Some(y)) = (b.one(0), b.one(1)) else {
            return Ok(false);
        };
        Ok(x.payload().get("k") == y.payload().get("k"))
    };
    NetBuilder::new("join")
        .place(PlaceDef::new("a").subscribe("a").capacity(1_000_000))
        .place(PlaceDef::new("b").subscribe("b"))
        .transition(
            TransitionDef::new("join")
                .input("b", "y", 1)
                .read("a", "x")
                .window(WindowRule::Expiry {
                    ths: Span::from_secs_f64(0.5).expect("finite"),
                })
                .guard(guard),
        )
        .build()
        .expect("valid")
}

pub fn keyed(topic: &str, t: f64, ttl: f64, k: i64) -> TokenDraft {
    let mut d = obs(topic, "K", t, 0.9, vec![("k", Value::Int(k))]);
    d.ttl = Span::from_secs_f64(ttl).expect("finite");
    d
}

/// The plain baseline: a multiset in a vector, scanned whole for tokens inside the window,
/// the first (oldest-expiring) one that passes the guard chosen.
pub fn scan_join<'a>(place: &'a [Arc<Token>], probe: &Token, ths: Span) -> Option<&'a Arc<Token>> {
    let mut best: Option<&Arc<Token>> = None;
    for t in place {
        if t.expiry().distance(probe.expiry()) <= ths
            && t.payload().get("k") == probe.payload().get("k")
            && best.is_none_or(|b| (t.expiry(), t.id()) < (b.expiry(), b.id()))
        {
            best = Some(t);
        }
    }
    best
}

pub const FORK_JOIN_TOKENS: usize = 10_000;

pub fn fork_join_ours() -> Net {
    let unit = |label: &'static str| {
        let head = TokenHead::new(label, Vec::new(), "fj");
        move |_b: &Binding<'_>| {
            Ok(Some(Produced {
                head: head.clone(),
                confidence: 1.0,
                ttl: Span(i64::MAX / 4),
                payload: Payload::default(),
            }))
        }
    };
    NetBuilder::new("fork-join")
        .place(
            PlaceDef::new("start")
                .subscribe("start")
                .capacity(1_000_000),
        )
        .place(PlaceDef::new("left").capacity(1_000_000))
        .place(PlaceDef::new("right").capacity(1_000_000))
        .place(PlaceDef::new("done").capacity(1_000_000))
        .transition(
            TransitionDef::new("fork")
                .input("start", "s", 1)
                .output("left", unit("L"))
                .output("right", unit("R")),
        )
        .transition(
            TransitionDef::new("join")
                .input("left", "l", 1)
                .input("right", "r", 1)
                .output("done", unit("D")),
        )
        .build()
        .expect("valid")
}

pub fn coastal_spec() -> netspec::NetSpec {
    let text = include_str!("../../../../nets/coastal.toml");
    netspec::parse_net("coastal.toml", text).expect("coastal net")
}

/// Runs the coastal stream through a fresh engine, draining the record after every input;
/// returns the engine so that its teardown is not timed. (Never inlined: the profile
/// counts instructions inside it.)
#[inline(never)]
pub fn run_coastal(spec: &netspec::NetSpec, stream: Vec<(Time, TokenDraft)>) -> Engine {
    let mut engine = Engine::new(spec.build().expect("builds"), Config::default());
    for (at, d) in stream {
        let _ = engine.inject(at, d);
        engine.clear_events();
    }
    engine
}

pub fn fork_join_drafts() -> Vec<TokenDraft> {
    (0..FORK_JOIN_TOKENS)
        .map(|_| {
            let mut d = obs("start", "S", 0.0, 1.0, vec![]);
            d.ttl = Span(i64::MAX / 4);
            d
        })
        .collect()
}

/// The fork/join net on this engine with its initial marking (the setup, like libpetri's
/// `Marking`; recorded as `token_entered` events).
pub fn fork_join_engine(drafts: Vec<TokenDraft>) -> Engine {
    let mut engine = Engine::new(
        fork_join_ours(),
        Config {
            steps_max: u64::MAX,
            ..Config::default()
        },
    );
    for d in drafts {
        let _ = engine.mark("start", d);
    }
    // Its record sized ahead for the run's firings, as a caller that knows its step does
    // (`Engine::reserve_record`).
    engine.reserve_record(2 * FORK_JOIN_TOKENS);
    engine
}

/// Runs it to quiescence, recording every firing; the engine and its record are returned,
/// so their teardown is not timed (as the libpetri executor's is not).
#[inline(never)]
pub fn run_fork_join_ours(mut engine: Engine) -> Engine {
    let _ = engine.advance(Time::ZERO);
    assert_eq!(engine.firings(), 2 * FORK_JOIN_TOKENS as u64);
    engine
}

/// The same net on libpetri's precompiled executor.
pub struct LibpetriForkJoin {
    pub program: libpetri::PrecompiledNet,
    pub start: libpetri::Place<u64>,
}

impl LibpetriForkJoin {
    pub fn new() -> LibpetriForkJoin {
        use libpetri::{
            and, fork, one, out_place, transform, CompiledNet, PetriNet, Place, PrecompiledNet,
            Transition,
        };
        let start = Place::<u64>::new("start");
        let left = Place::<u64>::new("left");
        let right = Place::<u64>::new("right");
        let done = Place::<u64>::new("done");
        let fork_t = Transition::builder("fork")
            .input(one(&start))
            .output(and(vec![out_place(&left), out_place(&right)]))
            .action(fork())
            .build();
        let join_t = Transition::builder("join")
            .input(one(&left))
            .input(one(&right))
            .output(out_place(&done))
            .action(transform(|_ctx| Arc::new(1u64)))
            .build();
        let net = PetriNet::builder("fork-join")
            .transition(fork_t)
            .transition(join_t)
            .build();
        LibpetriForkJoin {
            program: PrecompiledNet::from_compiled(CompiledNet::compile(&net)),
            start,
        }
    }

    pub fn marking(&self) -> libpetri::Marking {
        let mut m = libpetri::Marking::new();
        for i in 0..FORK_JOIN_TOKENS as u64 {
            m.add(&self.start, libpetri::Token::at(i, 0));
        }
        m
    }

    /// Runs to quiescence recording libpetri's own events in memory (the closest match to
    /// this engine, which always records); returns the executor, teardown untimed.
    #[inline(never)]
    pub fn run_recording(
        &self,
        m: libpetri::Marking,
    ) -> libpetri::PrecompiledNetExecutor<'_, libpetri::InMemoryEventStore> {
        let mut ex =
            libpetri::PrecompiledNetExecutor::<libpetri::InMemoryEventStore>::new(&self.program, m);
        ex.run_sync();
        assert_eq!(ex.marking().count("done"), FORK_JOIN_TOKENS);
        ex
    }

    /// Runs to quiescence; returns the executor so that its teardown is not timed.
    #[inline(never)]
    pub fn run(
        &self,
        m: libpetri::Marking,
    ) -> libpetri::PrecompiledNetExecutor<'_, libpetri::NoopEventStore> {
        let mut ex =
            libpetri::PrecompiledNetExecutor::<libpetri::NoopEventStore>::new(&self.program, m);
        ex.run_sync();
        assert_eq!(ex.marking().count("done"), FORK_JOIN_TOKENS);
        ex
    }
}
