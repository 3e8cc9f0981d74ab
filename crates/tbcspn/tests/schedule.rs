//! The marking alone does not say what the engine does next: a search an inhibiting token
//! blocked is parked, and when the inhibitor leaves the parked searches are taken up in the
//! order they were parked. Two engines that reached one marking in different orders can then
//! fire different bindings. `Engine::hash_schedule` tells them apart, so that an explorer
//! merging states by key (the verifier) never merges two such states into one.

mod common;

use common::{out, span};
use std::collections::hash_map::DefaultHasher;
use std::hash::Hasher;
use tbcspn::*;

fn secs(s: f64) -> Time {
    Time::from_secs_f64(s).expect("finite")
}

fn draft(topic: &str, t: f64, ttl: f64) -> TokenDraft {
    TokenDraft {
        head: TokenHead::new(topic, vec![Topic::new(topic)], "test"),
        confidence: 0.9,
        t: secs(t),
        ttl: span(ttl),
        payload: Payload::default(),
    }
}

/// a + b → ab, inhibited while `h` holds a token.
fn net() -> Net {
    NetBuilder::new("parked")
        .place(PlaceDef::new("a").subscribe("a"))
        .place(PlaceDef::new("b").subscribe("b"))
        .place(PlaceDef::new("h").subscribe("h"))
        .place(PlaceDef::new("ab"))
        .transition(
            TransitionDef::new("join")
                .input("a", "x", 1)
                .input("b", "y", 1)
                .inhibitor("h", InhibitorScope::Any)
                .output("ab", out("AB", 100.0)),
        )
        .build()
        .expect("valid")
}

/// The engine after `order` arrived at 1 s (each name one of `h`, `a1`, `a2`, `b`): `h`
/// expires at 5 s; `a2` expires before `a1`, so it comes first in its place.
fn engine(order: &[&str]) -> (Engine, Vec<(String, TokenId)>) {
    let mut e = Engine::new(net(), Config::default());
    let mut ids = Vec::new();
    for name in order {
        let d = match *name {
            "h" => draft("h", 1.0, 4.0),
            "a1" => draft("a", 1.0, 100.0),
            "a2" => draft("a", 1.0, 50.0),
            _ => draft("b", 1.0, 100.0),
        };
        ids.push((name.to_string(), e.inject(secs(1.0), d).expect("enters")));
    }
    (e, ids)
}

fn schedule_hash(e: &Engine) -> u64 {
    let mut live: Vec<TokenId> = e.live().map(|(_, t)| t.id()).collect();
    live.sort();
    let name = |id: TokenId| live.iter().position(|x| *x == id).map(|i| i as u64);
    let mut h = DefaultHasher::new();
    e.hash_schedule(&name, &mut h);
    h.finish()
}

/// The `a` token the join consumed once the inhibitor expired.
fn joined_a(e: &mut Engine, ids: &[(String, TokenId)]) -> String {
    e.take_events();
    e.advance(secs(6.0)).expect("advances");
    let bound: Vec<TokenId> = e
        .take_events()
        .iter()
        .find_map(|ev| match &ev.body {
            EventBody::Fired(f) => Some(f.bound().map(|b| b.token.id()).collect()),
            _ => None,
        })
        .expect("the join fires once `h` has gone");
    ids.iter()
        .find(|(n, id)| n.starts_with('a') && bound.contains(id))
        .map(|(n, _)| n.clone())
        .expect("an `a` token")
}

#[test]
fn one_marking_reached_in_two_orders_fires_differently_and_hashes_differently() {
    // `b` last: its search is the one parked, and it finds the first `a` in the place, a2.
    let (mut x, x_ids) = engine(&["h", "a1", "a2", "b"]);
    // `b` first: the searches of a1 and then a2 are parked, and a1's is taken up first.
    let (mut y, y_ids) = engine(&["h", "b", "a1", "a2"]);
    let marking = |e: &Engine| -> Vec<(String, usize)> {
        ["a", "b", "h", "ab"]
            .iter()
            .map(|p| (p.to_string(), e.tokens_in(p).len()))
            .collect()
    };
    assert_eq!(marking(&x), marking(&y), "one marking");
    assert_eq!(
        x.firings() + y.firings(),
        0,
        "nothing fired while inhibited"
    );
    assert_ne!(schedule_hash(&x), schedule_hash(&y));
    assert_eq!(joined_a(&mut x, &x_ids), "a2");
    assert_eq!(joined_a(&mut y, &y_ids), "a1");
}

#[test]
fn the_same_history_hashes_the_same() {
    let (x, _) = engine(&["h", "b", "a1", "a2"]);
    let (y, _) = engine(&["h", "b", "a1", "a2"]);
    assert_eq!(schedule_hash(&x), schedule_hash(&y));
}
