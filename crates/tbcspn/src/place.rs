//! The marking of one place: live tokens indexed by expiry (and, where a creation-time
//! window needs it, by creation time).
//!
//! Both expiry processing and window look-ups are range queries on these ordered indices, so
//! neither ever scans the whole place: the cost of a window join grows with the number of
//! tokens *inside* the window, not with the size of the place.

use crate::net::WindowRule;
use crate::time::Time;
use crate::token::{Token, TokenId};
use std::collections::{btree_map, vec_deque, BTreeMap, VecDeque};
use std::ops::Bound;
use std::sync::Arc;

type Key = (Time, TokenId);

/// How far from either end of a sorted deque an insertion or removal may land before the
/// index switches to a B-tree: shifting up to this many entries is cheaper than a tree.
const SHIFT_MAX: usize = 64;
/// A B-tree index that shrinks below this many tokens becomes a deque again.
const TREE_MIN: usize = 16;

/// Tokens in key order. Most places see tokens arrive in expiry order and leave oldest
/// first (a sensor stream with one TTL), which a sorted deque serves in O(1) at both ends
/// without allocating once warm; a place whose traffic lands in the middle becomes a B-tree.
#[derive(Clone, Debug)]
enum Index {
    Deque(VecDeque<(Key, Arc<Token>)>),
    Tree(BTreeMap<Key, Arc<Token>>),
}

/// Tokens of an index in key order, from either representation, without boxing.
pub(crate) enum Iter<'a> {
    Deque(vec_deque::Iter<'a, (Key, Arc<Token>)>),
    Tree(btree_map::Range<'a, Key, Arc<Token>>),
    Empty,
}

impl<'a> Iterator for Iter<'a> {
    type Item = &'a Arc<Token>;
    fn next(&mut self) -> Option<&'a Arc<Token>> {
        match self {
            Iter::Deque(i) => i.next().map(|(_, t)| t),
            Iter::Tree(i) => i.next().map(|(_, t)| t),
            Iter::Empty => None,
        }
    }
}

impl Index {
    fn new() -> Index {
        Index::Deque(VecDeque::new())
    }

    fn len(&self) -> usize {
        match self {
            Index::Deque(v) => v.len(),
            Index::Tree(m) => m.len(),
        }
    }

    fn to_tree(v: &mut VecDeque<(Key, Arc<Token>)>) -> Index {
        Index::Tree(std::mem::take(v).into_iter().collect())
    }

    fn insert(&mut self, k: Key, t: Arc<Token>) {
        match self {
            Index::Deque(v) => {
                if v.back().is_none_or(|(last, _)| *last < k) {
                    v.push_back((k, t));
                } else if v.front().is_some_and(|(first, _)| k < *first) {
                    v.push_front((k, t));
                } else {
                    let at = v.partition_point(|(x, _)| *x < k);
                    if at.min(v.len() - at) <= SHIFT_MAX {
                        v.insert(at, (k, t));
                    } else {
                        let mut tree = Index::to_tree(v);
                        tree.insert(k, t);
                        *self = tree;
                    }
                }
            }
            Index::Tree(m) => {
                m.insert(k, t);
            }
        }
    }

    /// Removes the token with key `k`, handing it back.
    fn remove(&mut self, k: &Key) -> Option<Arc<Token>> {
        match self {
            Index::Deque(v) => {
                if v.front().is_some_and(|(x, _)| x == k) {
                    return v.pop_front().map(|(_, t)| t);
                }
                if v.back().is_some_and(|(x, _)| x == k) {
                    return v.pop_back().map(|(_, t)| t);
                }
                let at = v.binary_search_by(|(x, _)| x.cmp(k)).ok()?;
                if at.min(v.len() - at) <= SHIFT_MAX {
                    v.remove(at).map(|(_, t)| t)
                } else {
                    let mut tree = Index::to_tree(v);
                    let gone = tree.remove(k);
                    *self = tree;
                    gone
                }
            }
            Index::Tree(m) => {
                let gone = m.remove(k);
                if m.len() < TREE_MIN {
                    *self = Index::Deque(std::mem::take(m).into_iter().collect());
                }
                gone
            }
        }
    }

    /// The token with key `k`, if present.
    fn get(&self, k: &Key) -> Option<&Arc<Token>> {
        match self {
            // The ends first: an anchor is usually the newest token, a binding the oldest.
            Index::Deque(v) => match (v.front(), v.back()) {
                (Some((first, t)), _) if first == k => Some(t),
                (_, Some((last, t))) if last == k => Some(t),
                (Some((first, _)), Some((last, _))) if first < k && k < last => {
                    let at = v.binary_search_by(|(x, _)| x.cmp(k)).ok()?;
                    v.get(at).map(|(_, t)| t)
                }
                _ => None,
            },
            Index::Tree(m) => m.get(k),
        }
    }

    fn first_key(&self) -> Option<Key> {
        match self {
            Index::Deque(v) => v.front().map(|(k, _)| *k),
            Index::Tree(m) => m.keys().next().copied(),
        }
    }

    /// Removes the tokens with keys before `end`, in key order.
    fn take_before(&mut self, end: Key) -> Vec<Arc<Token>> {
        match self {
            Index::Deque(v) => {
                let n = v.partition_point(|(x, _)| *x < end);
                v.drain(..n).map(|(_, t)| t).collect()
            }
            Index::Tree(m) => {
                let rest = m.split_off(&end);
                let gone = std::mem::replace(m, rest);
                let out = gone.into_values().collect();
                if m.len() < TREE_MIN {
                    *self = Index::Deque(std::mem::take(m).into_iter().collect());
                }
                out
            }
        }
    }

    fn range(&self, lo: Key, hi: Key) -> Iter<'_> {
        if lo > hi {
            return Iter::Empty;
        }
        match self {
            Index::Deque(v) => {
                let a = match v.front() {
                    Some((first, _)) if lo <= *first => 0,
                    _ => v.partition_point(|(x, _)| *x < lo),
                };
                let b = match v.back() {
                    Some((last, _)) if *last <= hi => v.len(),
                    _ => v.partition_point(|(x, _)| *x <= hi),
                };
                Iter::Deque(v.range(a..b))
            }
            Index::Tree(m) => Iter::Tree(m.range((Bound::Included(lo), Bound::Included(hi)))),
        }
    }
}

#[derive(Clone, Debug)]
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

    /// Removes the token with this expiry and id, handing it back.
    pub fn take(&mut self, expiry: Time, id: TokenId) -> Option<Arc<Token>> {
        let tok = self.by_expiry.remove(&(expiry, id))?;
        if let Some(c) = &mut self.by_created {
            c.remove(&(tok.t(), id));
        }
        Some(tok)
    }

    /// The token with this expiry and id, if it is still here.
    pub fn get(&self, expiry: Time, id: TokenId) -> Option<&Arc<Token>> {
        self.by_expiry.get(&(expiry, id))
    }

    /// The token that expires first (of those expiring first, the lowest id).
    pub fn first(&self) -> Option<&Arc<Token>> {
        match &self.by_expiry {
            Index::Deque(v) => v.front().map(|(_, t)| t),
            Index::Tree(m) => m.values().next(),
        }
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

#[cfg(test)]
mod tests {
    //! The index against a plain ordered map, over seeded random traffic that exercises both
    //! representations and the switches between them.
    use super::*;
    use crate::time::Span;
    use crate::token::{Payload, Provenance, TokenDraft, TokenHead};

    fn tok(id: u64, expiry_us: i64) -> Arc<Token> {
        let d = TokenDraft {
            head: TokenHead::new("T", Vec::new(), "test"),
            confidence: 1.0,
            t: Time(0),
            ttl: Span(expiry_us),
            payload: Payload::default(),
        };
        Arc::new(d.into_token(TokenId(id), Provenance::new()))
    }

    #[test]
    fn index_matches_an_ordered_map_under_random_traffic() {
        let mut x: u64 = 0x2545_F491_4F6C_DD1D;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let mut index = Index::new();
        let mut model: BTreeMap<Key, Arc<Token>> = BTreeMap::new();
        let mut seen_tree = false;
        for id in 1..20_000u64 {
            let r = next() % 100;
            if r < 55 || model.is_empty() {
                // Mostly in order (a stream), sometimes anywhere.
                let base = model.keys().next_back().map_or(1, |k| k.0 .0);
                let e = if next() % 10 < 8 {
                    base + 1 + (next() % 5) as i64
                } else {
                    1 + (next() % 100_000) as i64
                };
                let t = tok(id, e);
                index.insert((t.expiry(), t.id()), t.clone());
                model.insert((t.expiry(), t.id()), t);
            } else if r < 90 {
                // Mostly the oldest, sometimes any.
                let k = if next() % 10 < 7 {
                    *model.keys().next().expect("non-empty")
                } else {
                    *model
                        .keys()
                        .nth((next() as usize) % model.len())
                        .expect("in range")
                };
                assert!(index.remove(&k).is_some());
                assert!(index.get(&k).is_none());
                model.remove(&k);
            } else if r < 95 {
                let lo = (next() % 100_000) as i64;
                let hi = lo + (next() % 1_000) as i64;
                let got: Vec<TokenId> = index
                    .range((Time(lo), TokenId(0)), (Time(hi), TokenId(u64::MAX)))
                    .map(|t| t.id())
                    .collect();
                let want: Vec<TokenId> = model
                    .range((Time(lo), TokenId(0))..=(Time(hi), TokenId(u64::MAX)))
                    .map(|(_, t)| t.id())
                    .collect();
                assert_eq!(got, want);
            } else {
                let end = (Time((next() % 50_000) as i64), TokenId(0));
                let got: Vec<TokenId> = index.take_before(end).iter().map(|t| t.id()).collect();
                let rest = model.split_off(&end);
                let want: Vec<TokenId> = std::mem::replace(&mut model, rest)
                    .values()
                    .map(|t| t.id())
                    .collect();
                assert_eq!(got, want);
            }
            seen_tree |= matches!(index, Index::Tree(_));
            assert_eq!(index.len(), model.len());
            assert_eq!(index.first_key(), model.keys().next().copied());
            if let Some(k) = model.keys().nth(model.len() / 2) {
                assert_eq!(index.get(k).map(|t| t.id()), Some(k.1));
            }
        }
        assert!(seen_tree, "the traffic reached the B-tree representation");
    }
}
