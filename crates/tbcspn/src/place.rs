//! The marking of one place: live tokens indexed by expiry (and, where a creation-time
//! window needs it, by creation time).
//!
//! Both expiry processing and window look-ups are range queries on these ordered indices, so
//! neither ever scans the whole place: the cost of a window join grows with the number of
//! tokens *inside* the window, not with the size of the place.

use crate::net::WindowRule;
use crate::time::Time;
use crate::token::{Token, TokenId};
use std::collections::BTreeMap;
use std::ops::Bound;
use std::sync::Arc;

type Index = BTreeMap<(Time, TokenId), Arc<Token>>;

#[derive(Debug, Default)]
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
            by_expiry: BTreeMap::new(),
            by_created: created_index.then(BTreeMap::new),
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
        self.by_expiry.remove(&(tok.expiry(), tok.id())).is_some()
    }

    pub fn contains(&self, tok: &Token) -> bool {
        self.by_expiry.contains_key(&(tok.expiry(), tok.id()))
    }

    pub fn first_expiry(&self) -> Option<Time> {
        self.by_expiry.keys().next().map(|k| k.0)
    }

    /// Removes and returns every token whose expiry is at or before `now`, soonest first.
    pub fn expire_until(&mut self, now: Time) -> Vec<Arc<Token>> {
        let rest = self
            .by_expiry
            .split_off(&(Time(now.0.saturating_add(1)), TokenId(0)));
        let gone = std::mem::replace(&mut self.by_expiry, rest);
        let gone: Vec<Arc<Token>> = gone.into_values().collect();
        if let Some(c) = &mut self.by_created {
            for t in &gone {
                c.remove(&(t.t(), t.id()));
            }
        }
        gone
    }

    /// Tokens whose window key lies in `[lo, hi]`, in key order.
    pub fn range(
        &self,
        rule: Option<&WindowRule>,
        lo: Time,
        hi: Time,
    ) -> impl Iterator<Item = &Arc<Token>> {
        let index = match (rule, &self.by_created) {
            (Some(WindowRule::Creation { .. }), Some(c)) => c,
            _ => &self.by_expiry,
        };
        let range = if lo <= hi {
            Some(index.range((
                Bound::Included((lo, TokenId(0))),
                Bound::Included((hi, TokenId(u64::MAX))),
            )))
        } else {
            None
        };
        range.into_iter().flatten().map(|(_, t)| t)
    }

    /// All tokens, by expiry.
    pub fn iter(&self) -> impl Iterator<Item = &Arc<Token>> {
        self.by_expiry.values()
    }
}
