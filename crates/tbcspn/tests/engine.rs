//! Engine semantics at their edges, through the public API: windows, expiry, arcs, guards,
//! priorities, choice and determinism.

use std::sync::Arc;
mod common;

use common::{out, span};
use tbcspn::*;

fn secs(s: f64) -> Time {
    Time::from_secs_f64(s).expect("finite")
}

fn draft(topic: &str, label: &str, t: f64, ttl: f64) -> TokenDraft {
    TokenDraft {
        head: TokenHead::new(label, vec![Topic::new(topic)], "test"),
        confidence: 0.9,
        t: secs(t),
        ttl: span(ttl),
        payload: Payload::default(),
    }
}

fn with_payload(mut d: TokenDraft, k: &str, v: Value) -> TokenDraft {
    d.payload = Payload::new(vec![(Arc::from(k), v)]);
    d
}

/// a + b → ab, with a window on the transition.
fn join_net(window: Option<WindowRule>) -> Net {
    let mut t = TransitionDef::new("join")
        .input("a", "x", 1)
        .input("b", "y", 1)
        .output("ab", out("AB", 100.0));
    if let Some(w) = window {
        t = t.window(w);
    }
    NetBuilder::new("join")
        .place(PlaceDef::new("a").subscribe("a"))
        .place(PlaceDef::new("b").subscribe("b"))
        .place(PlaceDef::new("ab"))
        .transition(t)
        .build()
        .expect("valid net")
}

fn fired(e: &Engine) -> u64 {
    e.firings()
}

/// Feeds `a` at t=0 (ttl ta) and `b` at t=tb_t (ttl tb), both arriving at tb_t.
fn expiry_join(ths: f64, ta: f64, tb_t: f64, tb: f64) -> u64 {
    let mut e = Engine::new(
        join_net(Some(WindowRule::Expiry { ths: span(ths) })),
        Config::default(),
    );
    e.inject(secs(0.0), draft("a", "A", 0.0, ta))
        .expect("a placed");
    let _ = e.inject(secs(tb_t), draft("b", "B", tb_t, tb));
    fired(&e)
}

#[test]
fn expiry_window_fires_at_exactly_ths() {
    // expiries 10 and 12: |Δ| = 2 = ths.
    assert_eq!(expiry_join(2.0, 10.0, 1.0, 11.0), 1);
}

#[test]
fn expiry_window_refuses_just_past_ths() {
    // expiries 10 and 12.000001: one microsecond past ths.
    assert_eq!(expiry_join(2.0, 10.0, 1.0, 11.000_001), 0);
}

#[test]
fn expiry_window_is_symmetric() {
    // b expires before a: expiries 10 and 8.
    assert_eq!(expiry_join(2.0, 10.0, 1.0, 7.0), 1);
    assert_eq!(expiry_join(2.0, 10.0, 1.0, 6.999_999), 0);
}

fn creation_join(w: f64, tb_t: f64) -> u64 {
    let mut e = Engine::new(
        join_net(Some(WindowRule::Creation { w: span(w) })),
        Config::default(),
    );
    e.inject(secs(0.0), draft("a", "A", 0.0, 100.0))
        .expect("a placed");
    let _ = e.inject(secs(tb_t), draft("b", "B", tb_t, 1.0));
    fired(&e)
}

#[test]
fn creation_window_edges() {
    assert_eq!(creation_join(3.0, 3.0), 1, "max t − min t = w fires");
    assert_eq!(creation_join(3.0, 3.000_001), 0, "just past w does not");
}

#[test]
fn token_stops_counting_at_exactly_t_plus_ttl() {
    let mut e = Engine::new(join_net(None), Config::default());
    e.inject(secs(0.0), draft("a", "A", 0.0, 5.0))
        .expect("a placed");
    // Arriving at exactly 5.0, the a token is already gone: no firing.
    let _ = e.inject(secs(5.0), draft("b", "B", 5.0, 5.0));
    assert_eq!(fired(&e), 0);
    let evs = e.take_events();
    let expired: Vec<&Event> = evs
        .iter()
        .filter(|ev| matches!(ev.body, EventBody::Expired { .. }))
        .collect();
    assert_eq!(expired.len(), 1, "expiry is an event");
    assert_eq!(expired[0].t, secs(5.0), "recorded at the exact instant");

    // One microsecond earlier it still counts.
    let mut e = Engine::new(join_net(None), Config::default());
    e.inject(secs(0.0), draft("a", "A", 0.0, 5.0))
        .expect("a placed");
    let _ = e.inject(secs(4.999_999), draft("b", "B", 4.999_999, 5.0));
    assert_eq!(fired(&e), 1);
}

#[test]
fn stale_token_is_refused_and_recorded() {
    let mut e = Engine::new(join_net(None), Config::default());
    e.advance(secs(10.0)).expect("forward");
    let r = e.publish(secs(10.0), draft("a", "A", 2.0, 8.0));
    assert!(matches!(
        r,
        Err(Error::Dropped {
            reason: DropReason::ExpiredOnArrival { .. },
            ..
        })
    ));
    let evs = e.take_events();
    assert!(matches!(evs[0].body, EventBody::TokenDropped { .. }));
    assert!(e.tokens_in("a").is_empty());
}

#[test]
fn time_never_goes_backwards() {
    let mut e = Engine::new(join_net(None), Config::default());
    e.advance(secs(10.0)).expect("forward");
    let r = e.advance(secs(9.0));
    assert_eq!(r.map_err(|e| e.kind()), Err(ErrorKind::Time));
}

fn inhibited_net(scope: InhibitorScope) -> Net {
    NetBuilder::new("inh")
        .place(PlaceDef::new("a").subscribe("a"))
        .place(PlaceDef::new("b").subscribe("b"))
        .place(PlaceDef::new("no").subscribe("no"))
        .place(PlaceDef::new("ab"))
        .transition(
            TransitionDef::new("join")
                .input("a", "x", 1)
                .input("b", "y", 1)
                .inhibitor("no", scope)
                .window(WindowRule::Creation { w: span(2.0) })
                .output("ab", out("AB", 100.0)),
        )
        .build()
        .expect("valid net")
}

#[test]
fn inhibitor_blocks_and_releases_when_the_inhibiting_token_expires() {
    let mut e = Engine::new(inhibited_net(InhibitorScope::Any), Config::default());
    e.inject(secs(0.0), draft("no", "No", 0.0, 3.0))
        .expect("placed");
    e.inject(secs(1.0), draft("a", "A", 1.0, 10.0))
        .expect("placed");
    e.inject(secs(1.5), draft("b", "B", 1.5, 10.0))
        .expect("placed");
    assert_eq!(fired(&e), 0, "inhibited while `no` holds a token");
    let evs = e.take_events();
    assert!(evs.iter().any(|ev| matches!(
        &ev.body,
        EventBody::NotFired {
            reason: Blocked::Inhibited { .. },
            ..
        }
    )));
    // At 3.0 the inhibitor expires; the transition fires at that very instant.
    e.advance(secs(4.0)).expect("forward");
    assert_eq!(fired(&e), 1);
    let fire = e
        .take_events()
        .into_iter()
        .find(|ev| matches!(ev.body, EventBody::Fired(_)))
        .expect("fired");
    assert_eq!(fire.t, secs(3.0));
}

#[test]
fn windowed_inhibitor_only_counts_inside_the_window() {
    // The inhibiting token was created at 10, far outside the 2 s creation window of a/b.
    let mut e = Engine::new(inhibited_net(InhibitorScope::Window), Config::default());
    e.inject(secs(0.0), draft("no", "No", 0.0, 30.0))
        .expect("placed");
    e.inject(secs(10.0), draft("a", "A", 10.0, 10.0))
        .expect("placed");
    e.inject(secs(10.5), draft("b", "B", 10.5, 10.0))
        .expect("placed");
    assert_eq!(
        fired(&e),
        1,
        "an inhibitor outside the window does not block"
    );

    let mut e = Engine::new(inhibited_net(InhibitorScope::Window), Config::default());
    e.inject(secs(10.0), draft("no", "No", 10.0, 30.0))
        .expect("placed");
    e.inject(secs(10.2), draft("a", "A", 10.2, 10.0))
        .expect("placed");
    e.inject(secs(10.5), draft("b", "B", 10.5, 10.0))
        .expect("placed");
    assert_eq!(fired(&e), 0, "inside the window it does");
}

#[test]
fn read_arc_binds_without_consuming() {
    let net = NetBuilder::new("read")
        .place(PlaceDef::new("auth").subscribe("auth"))
        .place(PlaceDef::new("req").subscribe("req"))
        .place(PlaceDef::new("done"))
        .transition(
            TransitionDef::new("grant")
                .input("req", "r", 1)
                .read("auth", "a")
                .output("done", out("Done", 100.0)),
        )
        .build()
        .expect("valid");
    let mut e = Engine::new(net, Config::default());
    e.inject(secs(0.0), draft("auth", "Auth", 0.0, 100.0))
        .expect("placed");
    e.inject(secs(1.0), draft("req", "Req", 1.0, 100.0))
        .expect("placed");
    e.inject(secs(2.0), draft("req", "Req", 2.0, 100.0))
        .expect("placed");
    assert_eq!(fired(&e), 2, "one read token serves both requests");
    assert_eq!(e.tokens_in("auth").len(), 1);
    assert_eq!(e.tokens_in("req").len(), 0);
    let provenance = e.tokens_in("done")[0].provenance().to_vec();
    assert_eq!(provenance.len(), 2, "read tokens are provenance too");
}

#[test]
fn multiplicity_binds_distinct_tokens_once() {
    let net = NetBuilder::new("pair")
        .place(PlaceDef::new("a").subscribe("a"))
        .place(PlaceDef::new("pairs"))
        .transition(
            TransitionDef::new("pair")
                .input("a", "xs", 2)
                .output("pairs", out("Pair", 100.0)),
        )
        .build()
        .expect("valid");
    let mut e = Engine::new(net, Config::default());
    for i in 0..5 {
        e.inject(secs(i as f64), draft("a", "A", i as f64, 100.0))
            .expect("placed");
    }
    assert_eq!(fired(&e), 2, "five tokens make two pairs");
    assert_eq!(e.tokens_in("a").len(), 1);
}

fn guarded_net(g: impl Guard + 'static) -> Net {
    NetBuilder::new("g")
        .place(PlaceDef::new("a").subscribe("a"))
        .place(PlaceDef::new("out"))
        .transition(
            TransitionDef::new("t")
                .input("a", "x", 1)
                .guard(g)
                .output("out", out("O", 100.0)),
        )
        .build()
        .expect("valid")
}

#[test]
fn guard_false_and_guard_error_are_recorded_and_not_enabled() {
    let mut e = Engine::new(
        guarded_net(
            |b: &Binding<'_>| match b.one(0).and_then(|t| t.payload().get("v")) {
                Some(Value::Int(v)) => Ok(*v > 3),
                _ => Err(EvalError::new(EvalErrorKind::MissingField, "no v")),
            },
        ),
        Config::default(),
    );
    e.inject(
        secs(0.0),
        with_payload(draft("a", "A", 0.0, 10.0), "v", Value::Int(1)),
    )
    .expect("placed");
    e.inject(secs(1.0), draft("a", "A", 1.0, 10.0))
        .expect("placed");
    e.inject(
        secs(2.0),
        with_payload(draft("a", "A", 2.0, 10.0), "v", Value::Int(7)),
    )
    .expect("placed");
    assert_eq!(fired(&e), 1);
    let reasons: Vec<&'static str> = e
        .take_events()
        .iter()
        .filter_map(|ev| match &ev.body {
            EventBody::NotFired {
                reason: Blocked::GuardFalse { .. },
                ..
            } => Some("false"),
            EventBody::NotFired {
                reason: Blocked::EvalFailed { error, .. },
                ..
            } => {
                assert_eq!(error.kind, EvalErrorKind::MissingField);
                Some("error")
            }
            _ => None,
        })
        .collect();
    // The engine goes on after a guard error and fires the good token. Each token is
    // examined once, when it arrives: enabling is incremental, so the two rejected tokens
    // are not searched again when the third arrives.
    assert_eq!(reasons, vec!["false", "error"]);
}

#[test]
fn higher_priority_wins_and_the_alternative_is_named() {
    let net = NetBuilder::new("prio")
        .place(PlaceDef::new("a").subscribe("a"))
        .place(PlaceDef::new("low"))
        .place(PlaceDef::new("high"))
        .transition(
            TransitionDef::new("low")
                .input("a", "x", 1)
                .priority(1)
                .output("low", out("L", 100.0)),
        )
        .transition(
            TransitionDef::new("high")
                .input("a", "x", 1)
                .priority(5)
                .output("high", out("H", 100.0)),
        )
        .build()
        .expect("valid");
    let mut e = Engine::new(net, Config::default());
    e.inject(secs(0.0), draft("a", "A", 0.0, 10.0))
        .expect("placed");
    assert_eq!(e.tokens_in("high").len(), 1);
    assert_eq!(e.tokens_in("low").len(), 0);
    let fire = e
        .take_events()
        .into_iter()
        .find_map(|ev| match ev.body {
            EventBody::Fired(f) => Some(f.alternatives().cloned().collect::<Vec<_>>()),
            _ => None,
        })
        .expect("fired");
    assert_eq!(&*fire[0], "low");
}

#[test]
fn oldest_evidence_breaks_priority_ties() {
    let net = NetBuilder::new("age")
        .place(PlaceDef::new("a").subscribe("a"))
        .place(PlaceDef::new("b").subscribe("b"))
        .place(PlaceDef::new("go").subscribe("go"))
        .place(PlaceDef::new("out"))
        .transition(
            TransitionDef::new("ta")
                .input("a", "x", 1)
                .input("go", "g", 1)
                .output("out", out("FromA", 100.0)),
        )
        .transition(
            TransitionDef::new("tb")
                .input("b", "x", 1)
                .input("go", "g", 1)
                .output("out", out("FromB", 100.0)),
        )
        .build()
        .expect("valid");
    let mut e = Engine::new(net, Config::default());
    e.inject(secs(1.0), draft("b", "B", 1.0, 100.0))
        .expect("placed");
    e.inject(secs(2.0), draft("a", "A", 2.0, 100.0))
        .expect("placed");
    e.inject(secs(3.0), draft("go", "Go", 3.0, 100.0))
        .expect("placed");
    // tb comes later in the net but binds older evidence (t=1 < t=2).
    assert_eq!(e.tokens_in("out")[0].label(), "FromB");
}

fn random_run(seed: u64) -> String {
    let net = NetBuilder::new("rand")
        .policy(ChoicePolicy::Random)
        .place(PlaceDef::new("a").subscribe("a"))
        .place(PlaceDef::new("out"))
        .transition(
            TransitionDef::new("t1")
                .input("a", "x", 1)
                .output("out", out("1", 100.0)),
        )
        .transition(
            TransitionDef::new("t2")
                .input("a", "x", 1)
                .output("out", out("2", 100.0)),
        )
        .transition(
            TransitionDef::new("t3")
                .input("a", "x", 1)
                .output("out", out("3", 100.0)),
        )
        .build()
        .expect("valid");
    let mut e = Engine::new(
        net,
        Config {
            seed,
            ..Config::default()
        },
    );
    for i in 0..50 {
        e.inject(secs(i as f64), draft("a", "A", i as f64, 1000.0))
            .expect("placed");
    }
    e.take_events()
        .iter()
        .map(|ev| serde_json::to_string(ev).expect("serialisable"))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn same_seed_same_bytes_other_seed_other_choices() {
    let a = random_run(7);
    assert_eq!(
        a,
        random_run(7),
        "byte-identical event stream for the same seed"
    );
    assert_ne!(a, random_run(8), "the seed really drives the choice");
    for t in ["\"t1\"", "\"t2\"", "\"t3\""] {
        assert!(
            a.contains(&format!("\"transition\":{t}")),
            "{t} chosen at least once"
        );
    }
}

#[test]
fn place_capacity_is_a_reported_bound() {
    let net = NetBuilder::new("cap")
        .place(PlaceDef::new("a").subscribe("a").capacity(2))
        .build()
        .expect("valid");
    let mut e = Engine::new(net, Config::default());
    e.inject(secs(0.0), draft("a", "A", 0.0, 10.0))
        .expect("placed");
    e.inject(secs(0.0), draft("a", "A", 0.0, 10.0))
        .expect("placed");
    let r = e.inject(secs(0.0), draft("a", "A", 0.0, 10.0));
    assert!(matches!(
        r,
        Err(Error::Dropped {
            reason: DropReason::PlaceFull { .. },
            ..
        })
    ));
    assert_eq!(e.tokens_in("a").len(), 2);
}

/// An outsider's flood sent sensor reports that lived for thirty years, and each held its
/// track on the picture. A place's `ttl_max` refuses a longer-lived input at the door, with
/// the reason recorded; another place that takes the token without a bound still gets it,
/// and a token produced by a firing is never held to it (the net's own ttl is checked when
/// the net is loaded).
#[test]
fn a_place_refuses_an_outside_token_that_would_live_longer_than_it_allows() {
    let net = NetBuilder::new("ttl")
        .place(PlaceDef::new("a").subscribe("s").ttl_max(span(60.0)))
        .place(PlaceDef::new("b").subscribe("s"))
        .place(PlaceDef::new("c").ttl_max(span(1.0)))
        .transition(
            TransitionDef::new("t")
                .input("b", "x", 1)
                .output("c", out("C", 100.0)),
        )
        .build()
        .expect("valid");
    let mut e = Engine::new(net, Config::default());
    e.inject(secs(0.0), draft("s", "S", 0.0, 60.0))
        .expect("placed");
    assert_eq!(e.tokens_in("a").len(), 1, "60 s is allowed");
    let _ = e.take_events();
    let id = e
        .inject(secs(0.0), draft("s", "S", 0.0, 1e9))
        .expect("b takes it");
    assert_eq!(e.tokens_in("a").len(), 1, "a refused the second");
    assert_eq!(
        e.tokens_in("c").len(),
        2,
        "a firing's token is not held to c's bound"
    );
    let refused: Vec<DropReason> = e
        .take_events()
        .into_iter()
        .filter_map(|ev| match ev.body {
            EventBody::TokenDropped { token, reason } if token.id() == id => Some(reason),
            _ => None,
        })
        .collect();
    assert!(
        matches!(refused.as_slice(), [DropReason::TtlTooLong { place, max, .. }] if &**place == "a" && *max == span(60.0)),
        "{refused:?}"
    );
    // The only place it was for: refused, and said so to the caller.
    let net = NetBuilder::new("ttl")
        .place(PlaceDef::new("a").subscribe("s").ttl_max(span(60.0)))
        .build()
        .expect("valid");
    let mut e = Engine::new(net, Config::default());
    assert!(matches!(
        e.inject(secs(0.0), draft("s", "S", 0.0, 61.0)),
        Err(Error::Dropped {
            reason: DropReason::TtlTooLong { .. },
            ..
        })
    ));
    assert!(matches!(
        e.mark("a", draft("s", "S", 0.0, 61.0)),
        Err(Error::Dropped {
            reason: DropReason::TtlTooLong { .. },
            ..
        })
    ));
}

#[test]
fn steps_max_stops_a_net_that_never_quiesces() {
    // t moves a token from p back to p forever.
    let net = NetBuilder::new("loop")
        .place(PlaceDef::new("p").subscribe("p"))
        .transition(
            TransitionDef::new("spin")
                .input("p", "x", 1)
                .output("p", out("P", 100.0)),
        )
        .build()
        .expect("valid");
    let mut e = Engine::new(
        net,
        Config {
            steps_max: 50,
            ..Config::default()
        },
    );
    e.inject(secs(0.0), draft("p", "P", 0.0, 10.0))
        .expect("placed");
    assert_eq!(e.firings(), 50);
    assert!(e.take_events().iter().any(|ev| matches!(
        ev.body,
        EventBody::BoundReached {
            bound: "steps_max",
            ..
        }
    )));
}

#[test]
fn invalid_drafts_are_refused_with_a_reason() {
    let mut e = Engine::new(join_net(None), Config::default());
    let mut d = draft("a", "A", 0.0, 10.0);
    d.confidence = 1.5;
    let r = e.inject(secs(0.0), d);
    assert!(matches!(
        r,
        Err(Error::Dropped {
            reason: DropReason::Invalid {
                problem: DraftProblem::ConfidenceOutOfRange { .. }
            },
            ..
        })
    ));
    let r = e.inject(secs(0.0), draft("nobody-listens", "A", 0.0, 10.0));
    assert!(matches!(
        r,
        Err(Error::Dropped {
            reason: DropReason::NoSubscriber,
            ..
        })
    ));
}

#[test]
fn topic_relevance_floor_filters_delivery() {
    let mut p = PlaceDef::new("a");
    p.subscriptions.push(Subscription {
        topic: Arc::from("aerial"),
        relevance_min: 0.5,
    });
    let net = NetBuilder::new("rel").place(p).build().expect("valid");
    let mut e = Engine::new(net, Config::default());
    let mut weak = draft("aerial", "W", 0.0, 10.0);
    weak.head = TokenHead::new(
        "W",
        vec![Topic {
            name: Arc::from("aerial"),
            relevance: 0.4,
        }],
        "t",
    );
    let mut strong = draft("aerial", "S", 0.0, 10.0);
    strong.head = TokenHead::new(
        "S",
        vec![Topic {
            name: Arc::from("aerial"),
            relevance: 0.6,
        }],
        "t",
    );
    assert!(e.inject(secs(0.0), weak).is_err());
    assert!(e.inject(secs(0.0), strong).is_ok());
    assert_eq!(e.tokens_in("a").len(), 1);
}

#[test]
fn net_validation_returns_every_problem() {
    let errs = NetBuilder::new("bad")
        .place(PlaceDef::new("a"))
        .place(PlaceDef::new("a"))
        .transition(
            TransitionDef::new("t")
                .input("nowhere", "x", 1)
                .inhibitor("a", InhibitorScope::Window),
        )
        .transition(TransitionDef::new("u").input("a", "x", 0))
        .build()
        .expect_err("invalid");
    let kinds: Vec<String> = errs.iter().map(|e| e.to_string()).collect();
    assert_eq!(kinds.len(), 4, "{kinds:?}");
}

#[test]
fn explain_walks_provenance_to_the_inputs() {
    let mut e = Engine::new(join_net(None), Config::default());
    let a = e
        .inject(secs(0.0), draft("a", "A", 0.0, 10.0))
        .expect("placed");
    let b = e
        .inject(secs(1.0), draft("b", "B", 1.0, 10.0))
        .expect("placed");
    let mut rec = Record::new();
    rec.extend(e.take_events());
    let ab = rec.tokens_labelled("AB")[0].id();
    let tree = rec.explain(ab).expect("known");
    let inputs: Vec<TokenId> = tree.inputs().iter().map(|t| t.id()).collect();
    assert_eq!(inputs, vec![a, b]);
}

#[test]
fn a_binding_refused_for_a_full_output_place_fires_once_there_is_room() {
    let net = NetBuilder::new("room")
        .place(PlaceDef::new("a").subscribe("a"))
        .place(PlaceDef::new("box").capacity(1))
        .place(PlaceDef::new("drain").subscribe("drain"))
        .place(PlaceDef::new("gone"))
        .transition(
            TransitionDef::new("fill")
                .input("a", "x", 1)
                .output("box", out("Boxed", 100.0)),
        )
        .transition(
            TransitionDef::new("empty")
                .input("box", "b", 1)
                .input("drain", "d", 1)
                .output("gone", out("Gone", 100.0)),
        )
        .build()
        .expect("valid");
    let mut e = Engine::new(net, Config::default());
    e.inject(secs(0.0), draft("a", "A", 0.0, 100.0))
        .expect("placed");
    e.inject(secs(1.0), draft("a", "A", 1.0, 100.0))
        .expect("placed");
    assert_eq!(e.tokens_in("a").len(), 1, "second token waits: box is full");
    e.inject(secs(2.0), draft("drain", "D", 2.0, 100.0))
        .expect("placed");
    assert_eq!(e.tokens_in("a").len(), 0, "room in box wakes `fill`");
    assert_eq!(e.tokens_in("box").len(), 1);
    assert_eq!(e.tokens_in("gone").len(), 1);
}

#[test]
fn an_initial_marking_fires_only_on_advance() {
    let mut e = Engine::new(join_net(None), Config::default());
    e.mark("a", draft("a", "A", 0.0, 10.0)).expect("marked");
    e.mark("b", draft("b", "B", 0.0, 10.0)).expect("marked");
    assert_eq!(e.firings(), 0);
    assert!(matches!(
        e.mark("nowhere", draft("a", "A", 0.0, 10.0)),
        Err(Error::Dropped {
            reason: DropReason::NoSubscriber,
            ..
        })
    ));
    e.advance(Time::ZERO).expect("forward");
    assert_eq!(e.firings(), 1);
}
