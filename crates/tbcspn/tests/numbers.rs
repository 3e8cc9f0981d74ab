//! Numbers nothing downstream can use are refused where tokens are made: an input's payload
//! (at any depth) and a firing's output alike. A float must be finite and a position within
//! `Position::LIMIT_M` of the frame's origin and no more than `Position::DEPTH_MAX_M` below it; an outsider's `pos` of 1e308 had reached the
//! TAK feed as `speed="inf"`.

mod common;

use common::span;
use std::collections::BTreeMap;
use std::sync::Arc;
use tbcspn::*;

fn secs(s: f64) -> Time {
    Time::from_secs_f64(s).expect("finite")
}

fn report(field: &str, v: Value) -> TokenDraft {
    TokenDraft {
        head: TokenHead::new("Report", vec![Topic::new("in")], "test"),
        confidence: 0.9,
        t: secs(1.0),
        ttl: span(30.0),
        payload: Payload::new(vec![(Arc::from(field), v)]),
    }
}

fn pos(e_m: f64, n_m: f64, u_m: f64) -> Value {
    Value::Pos(Position { e_m, n_m, u_m })
}

/// One place fed from outside; `derive` turns each report into a `Derived` token whose
/// `out` field is what `make` computes (an expression that may divide by zero).
fn net(make: fn() -> Value) -> Net {
    let head = TokenHead::new("Derived", Vec::new(), "t");
    NetBuilder::new("numbers")
        .place(PlaceDef::new("reports").subscribe("in"))
        .place(PlaceDef::new("derived"))
        .transition(
            TransitionDef::new("derive")
                .input("reports", "r", 1)
                .output("derived", move |_b: &Binding<'_>| {
                    Ok(Some(Produced {
                        head: head.clone(),
                        confidence: 1.0,
                        ttl: span(30.0),
                        payload: Payload::new(vec![(Arc::from("out"), make())]),
                    }))
                }),
        )
        .build()
        .expect("valid")
}

fn fine() -> Value {
    Value::Float(1.0)
}

#[test]
fn an_input_holding_a_number_nothing_can_use_is_refused_and_recorded() {
    let limit = Position::LIMIT_M;
    let mut map = BTreeMap::new();
    map.insert(Arc::<str>::from("deep"), Value::Float(f64::NEG_INFINITY));
    let bad = [
        ("speed_mps", Value::Float(f64::NAN)),
        ("speed_mps", Value::Float(f64::INFINITY)),
        ("pos", pos(1e308, 0.0, 0.0)),
        ("pos", pos(0.0, -1e15, 0.0)),
        ("pos", pos(0.0, 0.0, 1e300)),
        ("pos", pos(f64::NAN, 0.0, 0.0)),
        ("pos", pos(limit * 1.000001, 0.0, 0.0)),
        // The Earth's centre under a site at the origin: the picture has no latitude for it.
        ("pos", pos(0.0, 0.0, -6_378_137.0)),
        ("pos", pos(0.0, 0.0, -Position::DEPTH_MAX_M * 1.000001)),
        (
            "track",
            Value::List(Arc::from(vec![Value::Int(1), pos(0.0, 0.0, f64::INFINITY)])),
        ),
        ("extra", Value::Map(Arc::new(map))),
    ];
    let mut engine = Engine::new(net(fine), Config::default());
    for (i, (field, v)) in bad.into_iter().enumerate() {
        let refused = engine.inject(secs(1.0 + i as f64 * 0.01), report(field, v.clone()));
        assert!(
            matches!(
                &refused,
                Err(Error::Dropped {
                    reason: DropReason::Invalid {
                        problem: DraftProblem::NumberOutOfRange { field: f }
                    },
                    ..
                }) if f == field
            ),
            "{field} = {v:?}: {refused:?}"
        );
    }
    let dropped = engine
        .take_events()
        .iter()
        .filter(|e| matches!(e.body, EventBody::TokenDropped { .. }))
        .count();
    assert_eq!(dropped, 11, "each refusal is recorded");
    assert_eq!(engine.firings(), 0);
    // At the limit, and ordinary numbers, go in; the engine went on through it all.
    for v in [
        pos(limit, -limit, limit),
        pos(0.0, 0.0, -Position::DEPTH_MAX_M),
        pos(2500.0, -130.5, 120.0),
        Value::Float(-0.0),
    ] {
        assert!(engine.inject(secs(2.0), report("pos", v)).is_ok());
    }
    assert_eq!(engine.firings(), 4);
}

#[test]
fn a_firing_that_would_make_a_number_nothing_can_use_does_not_fire() {
    fn divided_by_zero() -> Value {
        let zero = std::hint::black_box(0.0);
        Value::Float(0.0 / zero)
    }
    fn beyond() -> Value {
        pos(0.0, 2.0 * Position::LIMIT_M, 0.0)
    }
    for make in [divided_by_zero as fn() -> Value, beyond] {
        let mut engine = Engine::new(net(make), Config::default());
        engine
            .inject(secs(1.0), report("x", Value::Int(1)))
            .expect("a fine input");
        assert_eq!(engine.firings(), 0);
        let events = engine.take_events();
        let reason = events.iter().find_map(|e| match &e.body {
            EventBody::NotFired { reason, .. } => Some(reason.clone()),
            _ => None,
        });
        assert!(
            matches!(
                &reason,
                Some(Blocked::EvalFailed { error, .. }) if error.kind == EvalErrorKind::OutOfRange
            ),
            "{reason:?}"
        );
        assert_eq!(engine.tokens_in("derived").len(), 0);
        assert_eq!(engine.tokens_in("reports").len(), 1, "the report stays");
    }
}

/// An input dated more than `AHEAD_MAX` after the clock is refused and recorded: one report
/// dated far ahead had pinned its track (every real report was older) and written its CoT
/// times out of range (an outsider's find). A minute ahead, a sensor's clock running fast,
/// goes in.
#[test]
fn an_input_dated_more_than_a_minute_ahead_is_refused() {
    let mut engine = Engine::new(net(fine), Config::default());
    engine.advance(secs(100.0)).expect("advances");
    let at = |t: f64| {
        let mut d = report("x", Value::Int(1));
        d.t = secs(t);
        d
    };
    let ahead = engine.inject(secs(100.0), at(100.0 + 60.0 + 1e-6));
    assert!(
        matches!(
            ahead,
            Err(Error::Dropped {
                reason: DropReason::DatedAhead { .. },
                ..
            })
        ),
        "{ahead:?}"
    );
    assert!(engine.inject(secs(100.0), at(1e9)).is_err());
    assert!(engine.inject(secs(100.0), at(160.0)).is_ok());
    assert!(engine.inject(secs(100.0), at(99.0)).is_ok());
    let dropped = engine
        .take_events()
        .iter()
        .filter(|e| matches!(e.body, EventBody::TokenDropped { .. }))
        .count();
    assert_eq!(dropped, 2);
    assert_eq!(AHEAD_MAX, Span::from_secs_f64(60.0).expect("finite"));
}
