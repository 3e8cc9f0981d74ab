//! Seeded random input streams through a windowed, inhibited, multi-arc net, with every
//! firing in the record checked against the engine's invariants:
//! - every bound token was alive at the firing instant (`t + ttl` strictly later);
//! - the bound tokens satisfy the transition's window, recomputed from the tokens themselves;
//! - no token is consumed twice, and a consumed token never appears in a later binding;
//! - produced tokens carry exactly the bound tokens as provenance;
//! - no binding fires while a token of its windowed inhibitor place lies in the window;
//! - the same stream gives the same record, byte for byte;
//! - the engine is complete: after every input, no transition has an enabled binding left
//!   (checked against a fresh full search, `why_not`), whatever inhibitors came and went.

use proptest::prelude::*;
use std::collections::{HashMap, HashSet};
use std::sync::Arc;
mod common;

use common::{out, span};
use tbcspn::*;

const THS_S: f64 = 2.0;

fn net() -> Net {
    NetBuilder::new("inv")
        .place(PlaceDef::new("a").subscribe("a"))
        .place(PlaceDef::new("b").subscribe("b"))
        .place(PlaceDef::new("no").subscribe("no"))
        .place(PlaceDef::new("veto").subscribe("veto"))
        .place(PlaceDef::new("ab"))
        .place(PlaceDef::new("pairs"))
        .transition(
            TransitionDef::new("join")
                .input("a", "x", 1)
                .input("b", "y", 1)
                .inhibitor("no", InhibitorScope::Window)
                // A conditional inhibitor: a veto counts only against an `a` it outranks.
                .inhibitor_when("veto", InhibitorScope::Any, "v", |b: &Binding<'_>| {
                    match (b.one(0), b.one(2)) {
                        (Some(x), Some(v)) => Ok(v.confidence() >= x.confidence()),
                        _ => Ok(false),
                    }
                })
                .window(WindowRule::Expiry { ths: span(THS_S) })
                .output("ab", out("AB", 5.0)),
        )
        .transition(
            TransitionDef::new("pair")
                .input("ab", "p", 2)
                .priority(1)
                .window(WindowRule::Creation { w: span(1.0) })
                .output("pairs", out("Pair", 5.0)),
        )
        .build()
        .expect("valid")
}

#[derive(Clone, Debug)]
struct Input {
    dt_ms: u32,
    topic: u8,
    ttl_ms: u32,
    age_ms: u32,
}

fn inputs() -> impl Strategy<Value = Vec<Input>> {
    prop::collection::vec(
        (0u32..800, 0u8..6, 1u32..6000, 0u32..1500).prop_map(|(dt_ms, topic, ttl_ms, age_ms)| {
            Input {
                dt_ms,
                topic,
                ttl_ms,
                age_ms,
            }
        }),
        1..120,
    )
}

/// The record, and every moment the engine left an enabled binding unfired.
fn run(seq: &[Input]) -> (Vec<Event>, Vec<String>) {
    let mut e = Engine::new(net(), Config::default());
    let mut now = Time::ZERO;
    let heads = [
        TokenHead::new("A", vec![Topic::new("a")], "s"),
        TokenHead::new("B", vec![Topic::new("b")], "s"),
        TokenHead::new("No", vec![Topic::new("no")], "s"),
        TokenHead::new("Veto", vec![Topic::new("veto")], "s"),
    ];
    let mut all = Vec::new();
    let mut incomplete = Vec::new();
    for i in seq {
        now = now.plus(Span(i.dt_ms as i64 * 1000));
        // Topics 3 and 4 are more a/b tokens, so joins are frequent.
        let head = heads[match i.topic {
            0 | 3 => 0,
            1 | 4 => 1,
            2 => 2,
            _ => 3,
        }]
        .clone();
        let d = TokenDraft {
            head,
            confidence: (i.age_ms % 10) as f64 / 10.0,
            t: now.minus(Span(i.age_ms as i64 * 1000)),
            ttl: Span(i.ttl_ms as i64 * 1000),
            payload: Payload::default(),
        };
        let _ = e.inject(now, d);
        all.extend(e.take_events());
        for t in ["join", "pair"] {
            if let Some(Ok(ids)) = e.why_not(t) {
                incomplete.push(format!("{t} left enabled on {ids:?} at {now}"));
            }
        }
    }
    let _ = e.advance(now.plus(span(10.0)));
    all.extend(e.take_events());
    (all, incomplete)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn every_firing_respects_the_invariants(seq in inputs()) {
        let (events, incomplete) = run(&seq);
        prop_assert!(incomplete.is_empty(), "not quiescent: {:?}", incomplete);
        let mut consumed: HashSet<TokenId> = HashSet::new();
        let mut tokens: HashMap<TokenId, Arc<Token>> = HashMap::new();
        let mut inhibitors: Vec<Arc<Token>> = Vec::new();
        let mut gone: HashSet<TokenId> = HashSet::new();
        for ev in &events {
            match &ev.body {
                EventBody::TokenEntered { token, places } => {
                    tokens.insert(token.id(), token.clone());
                    if places.iter().any(|p| &**p == "no") {
                        inhibitors.push(token.clone());
                    }
                }
                EventBody::Expired { token, .. } => {
                    gone.insert(*token);
                }
                EventBody::Fired(f) => {
                    let bound: Vec<&Arc<Token>> = f.bound().map(|b| b.token).collect();
                    for b in f.bound() {
                        prop_assert!(b.token.expiry() > ev.t, "{} bound dead at {}", b.token.id(), ev.t);
                        prop_assert!(!gone.contains(&b.token.id()), "bound after expiry");
                        prop_assert!(!consumed.contains(&b.token.id()), "{} bound after being consumed", b.token.id());
                        if b.arc == ArcKind::Input {
                            consumed.insert(b.token.id());
                        }
                    }
                    let w = f.window().expect("both transitions have windows");
                    let keys: Vec<Time> = bound
                        .iter()
                        .map(|t| if w.rule == "expiry" { t.expiry() } else { t.t() })
                        .collect();
                    let spread = keys.iter().max().expect("bound").distance(*keys.iter().min().expect("bound"));
                    prop_assert_eq!(spread, w.spread);
                    prop_assert!(spread <= w.bound, "window violated: {} > {}", spread, w.bound);
                    // The engine's own release-mode check agrees at the firing instant, and
                    // names the expired token once a bound token is past its expiry.
                    prop_assert_eq!(f.invariant_broken(ev.t), None);
                    let first_expiry = bound.iter().map(|t| t.expiry()).min().expect("bound");
                    let late = f.invariant_broken(first_expiry).unwrap_or_default();
                    prop_assert!(late.contains("expired"), "at {}: {:?}", first_expiry, late);
                    if &**f.transition() == "join" {
                        // No live inhibitor inside the window at the firing instant.
                        let (lo, hi) = (keys.iter().max().expect("k").minus(w.bound), keys.iter().min().expect("k").plus(w.bound));
                        for n in &inhibitors {
                            let live = n.expiry() > ev.t && !gone.contains(&n.id());
                            prop_assert!(!(live && n.expiry() >= lo && n.expiry() <= hi), "fired under inhibitor {}", n.id());
                        }
                    }
                    let ids: Vec<TokenId> = bound.iter().map(|t| t.id()).collect();
                    for (_, p) in f.produced() {
                        prop_assert_eq!(p.provenance(), &ids[..]);
                        prop_assert_eq!(p.t(), ev.t);
                        tokens.insert(p.id(), p.clone());
                    }
                }
                _ => {}
            }
        }
        let (again, _) = run(&seq);
        let bytes = |v: &[Event]| v.iter().map(|e| serde_json::to_string(e).unwrap_or_default()).collect::<Vec<_>>();
        prop_assert_eq!(bytes(&events), bytes(&again));
    }
}

#[test]
fn the_random_net_really_fires_both_transitions_and_meets_its_inhibitor() {
    // A guard for the property above: its net and inputs do exercise joins, pairs and the
    // windowed inhibitor, so the checks are not vacuous.
    let mut rng = testkit::XorShift::new(0x9E37_79B9_7F4A_7C15);
    let mut next = move || rng.next_u64();
    let seq: Vec<Input> = (0..2000)
        .map(|_| Input {
            dt_ms: (next() % 400) as u32,
            topic: (next() % 6) as u8,
            ttl_ms: 1 + (next() % 6000) as u32,
            age_ms: (next() % 1500) as u32,
        })
        .collect();
    let (events, incomplete) = run(&seq);
    assert!(incomplete.is_empty(), "{incomplete:?}");
    let fired = |name: &str| {
        events
            .iter()
            .filter(|e| matches!(&e.body, EventBody::Fired(f) if &**f.transition() == name))
            .count()
    };
    assert!(fired("join") > 50, "joins: {}", fired("join"));
    assert!(fired("pair") > 5, "pairs: {}", fired("pair"));
    let inhibited = events.iter().any(|e| {
        matches!(
            &e.body,
            EventBody::NotFired {
                reason: Blocked::Inhibited { .. },
                ..
            }
        )
    });
    assert!(inhibited);
    // Both inhibitors block something: the windowed one and the conditional veto.
    let by = |label: &str| {
        events.iter().any(|e| {
            matches!(&e.body, EventBody::NotFired { reason: Blocked::Inhibited { label: l, .. }, .. } if &**l == label)
        })
    };
    assert!(
        by("No") && by("Veto"),
        "No: {}, Veto: {}",
        by("No"),
        by("Veto")
    );
}
