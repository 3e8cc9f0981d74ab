//! The marking of one place: live tokens indexed by expiry (and, where a creation-time
//! window needs it, by creation time).
//!
//! Both expiry processing and window look-ups are range queries on these ordered indices, so
//! neither ever scans the whole place: the cost of a window join grows with the number of
//! tokens *inside* the window, not with the size of the place. A place that holds few tokens
//! (the common case: most places are passed through) keeps them in a sorted vector, which
//! never allocates once warm; past `SMALL_MAX` it switches to a B-tree.

use crate::net::WindowRule;
use crate::time::Time;
use crate::token::{Token, TokenId};
use std::collections::{btree_map, BTreeMap};
use std::ops::Bound;
use std::sync::Arc;

type Key = (Time, TokenId);

/// Above this many tokens a place index becomes a B-tree; below a quarter of it, a vector
/// again (the gap keeps a place that hovers at the limit from switching on every token).
const SMALL_MAX: usize = 32;

#[derive(Debug)]
enum Index {
    Small(Vec<(Key, Arc<Token>)>),
    Large(BTreeMap<Key, Arc<Token>>),
}

/// Tokens of an index in key order, from either representation, without boxing.
pub(crate) enum Iter<'a> {
    Small(std::slice::Iter<'a, (Key, Arc<Token>)>),
    Large(btree_map::Range<'a, Key, Arc<Token>>),
    Empty,
}

impl<'a> Iterator for Iter<'a> {
    type Item = &'a Arc<Token>;
    fn next(&mut self) -> Option<&'a Arc<Token>> {
        match self {
            Iter::Small(i) => i.next().map(|(_, t)| t),
            Iter::Large(i) => i.next().map(|(_, t)| t),
            Iter::Empty => None,
        }
    }
}

impl Index {
    fn new() -> Index {
        Index::Small(Vec::new())
    }

    fn len(&self) -> usize {
        match self {
            Index::Small(v) => v.len(),
            Index::Large(m) => m.len(),
        }
    }

    fn insert(&mut self, k: Key, t: Arc<Token>) {
        match self {
            Index::Small(v) => {
                let at = v.partition_point(|(x, _)| *x < k);
                v.insert(at, (k, t));
                if v.len() > SMALL_MAX {
                    *self = Index::Large(std::mem::take(v).into_iter().collect());
                }
            }
            Index::Large(m) => {
                m.insert(k, t);
            }
        }
    }

    fn remove(&mut self, k: &Key) -> bool {
        match self {
            Index::Small(v) => match v.binary_search_by(|(x, _)| x.cmp(k)) {
                Ok(i) => {
                    v.remove(i);
                    true
                }
                Err(_) => false,
            },
            Index::Large(m) => {
                let gone = m.remove(k).is_some();
                if m.len() < SMALL_MAX / 4 {
                    let v: Vec<(Key, Arc<Token>)> = std::mem::take(m).into_iter().collect();
                    *self = Index::Small(v);
                }
                gone
            }
        }
    }

    fn contains(&self, k: &Key) -> bool {
        match self {
            Index::Small(v) => v.binary_search_by(|(x, _)| x.cmp(k)).is_ok(),
            Index::Large(m) => m.contains_key(k),
        }
    }

    fn first_key(&self) -> Option<Key> {
        match self {
            Index::Small(v) => v.first().map(|(k, _)| *k),
            Index::Large(m) => m.keys().next().copied(),
        }
    }

    /// Removes the tokens with keys before `end`, in key order.
    fn take_before(&mut self, end: Key) -> Vec<Arc<Token>> {
        match self {
            Index::Small(v) => {
                let n = v.partition_point(|(x, _)| *x < end);
                v.drain(..n).map(|(_, t)| t).collect()
            }
            Index::Large(m) => {
                let rest = m.split_off(&end);
                let gone = std::mem::replace(m, rest);
                gone.into_values().collect()
            }
        }
    }

    fn range(&self, lo: Key, hi: Key) -> Iter<'_> {
        if lo > hi {
            return Iter::Empty;
        }
        match self {
            Index::Small(v) => {
                let a = v.partition_point(|(x, _)| *x < lo);
                let b = v.partition_point(|(x, _)| *x <= hi);
                Iter::Small(v[a..b].iter())
            }
            Index::Large(m) => Iter::Large(m.range((Bound::Included(lo), Bound::Included(hi)))),
        }
    }
}

#[derive(Debug)]
pub(crate) struct PlaceStore {
    by_expiry: Index,
    by_created: Option<Index>,
}

/// The key a window rule orders tokens by; without a window, tokens are visited by expiry
/// (the evidence closest to being lost first).
pub(crate) fn window_key(rule: Option<&WindowRule>, t: &Token) -> Time {
    match rule {
        Some(WindowRule::Creation { .. }) => t.t(),
        _ => t.expiry(),
    }
}

impl PlaceStore {
    pub fn new(created_index: bool) -> PlaceStore {
        PlaceStore {
            by_expiry: Index::new(),
            by_created: created_index.then(Index::new),
        }
    }

    pub fn len(&self) -> usize {
        self.by_expiry.len()
    }

    pub fn insert(&mut self, tok: Arc<Token>) {
        if let Some(c) = &mut self.by_created {
            c.insert((tok.t(), tok.id()), tok.clone());
        }
        self.by_expiry.insert((tok.expiry(), tok.id()), tok);
    }

    pub fn remove(&mut self, tok: &Token) -> bool {
        if let Some(c) = &mut self.by_created {
            c.remove(&(tok.t(), tok.id()));
        }
        self.by_expiry.remove(&(tok.expiry(), tok.id()))
    }

    pub fn contains(&self, tok: &Token) -> bool {
        self.by_expiry.contains(&(tok.expiry(), tok.id()))
    }

    pub fn first_expiry(&self) -> Option<Time> {
        self.by_expiry.first_key().map(|k| k.0)
    }

    /// Removes and returns every token whose expiry is at or before `now`, soonest first.
    pub fn expire_until(&mut self, now: Time) -> Vec<Arc<Token>> {
        let gone = self
            .by_expiry
            .take_before((Time(now.0.saturating_add(1)), TokenId(0)));
        if let Some(c) = &mut self.by_created {
            for t in &gone {
                c.remove(&(t.t(), t.id()));
            }
        }
        gone
    }

    /// Tokens whose window key lies in `[lo, hi]`, in key order.
    pub fn range(&self, rule: Option<&WindowRule>, lo: Time, hi: Time) -> Iter<'_> {
        let index = match (rule, &self.by_created) {
            (Some(WindowRule::Creation { .. }), Some(c)) => c,
            _ => &self.by_expiry,
        };
        index.range((lo, TokenId(0)), (hi, TokenId(u64::MAX)))
    }

    /// All tokens, by expiry.
    pub fn iter(&self) -> Iter<'_> {
        self.by_expiry
            .range((Time(i64::MIN), TokenId(0)), (Time::MAX, TokenId(u64::MAX)))
    }
}
