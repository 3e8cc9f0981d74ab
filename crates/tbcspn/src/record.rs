//! The record as a queryable history: every token ever seen, where it came from, and the
//! evidence tree behind any of them.
//!
//! A [`Record`] is built by feeding it the engine's events; it is what `explain` reads. It
//! holds the whole history in memory, so long-running nodes keep theirs in the store instead.

use crate::event::{Event, EventBody};
use crate::token::{Token, TokenId};
use serde::Serialize;
use std::collections::HashMap;
use std::sync::Arc;

/// Where a token came from.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "origin")]
pub enum Origin {
    /// Published from outside (a sensor bridge, a consultant, a supervisor).
    Input { places: Vec<Arc<str>> },
    /// Produced by the `firing`-th firing, of `transition`.
    Fired { transition: Arc<str>, firing: u64 },
}

/// A token and the evidence it was produced from, down to the inputs.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Evidence {
    pub token: Arc<Token>,
    #[serde(flatten)]
    pub origin: Origin,
    pub from: Vec<Evidence>,
}

impl Evidence {
    /// Every token in the tree, depth first, this one first.
    pub fn walk(&self) -> Vec<&Evidence> {
        let mut out = vec![self];
        for c in &self.from {
            out.extend(c.walk());
        }
        out
    }
    /// The input tokens at the leaves.
    pub fn inputs(&self) -> Vec<&Arc<Token>> {
        self.walk()
            .into_iter()
            .filter(|e| matches!(e.origin, Origin::Input { .. }))
            .map(|e| &e.token)
            .collect()
    }
}

#[derive(Debug, Default)]
pub struct Record {
    events: Vec<Event>,
    tokens: HashMap<TokenId, (Arc<Token>, Origin)>,
    /// Each produced token's firing event, by index into `events`.
    produced_by: HashMap<TokenId, usize>,
}

/// Deepest evidence tree `explain` builds; provenance is acyclic, so this only guards
/// against pathological nets that chain thousands of firings.
const EXPLAIN_DEPTH_MAX: usize = 256;

impl Record {
    pub fn new() -> Record {
        Record::default()
    }

    pub fn extend(&mut self, events: impl IntoIterator<Item = Event>) {
        for e in events {
            self.push(e);
        }
    }

    pub fn push(&mut self, e: Event) {
        match &e.body {
            EventBody::TokenEntered { token, places } => {
                let origin = Origin::Input {
                    places: places.to_vec(),
                };
                self.tokens.insert(token.id(), (token.clone(), origin));
            }
            EventBody::Fired(f) => {
                for (_, token) in f.produced() {
                    self.produced_by.insert(token.id(), self.events.len());
                    let origin = Origin::Fired {
                        transition: f.transition().clone(),
                        firing: f.firing,
                    };
                    self.tokens.insert(token.id(), (token.clone(), origin));
                }
            }
            _ => {}
        }
        self.events.push(e);
    }

    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// The firing that produced token `id` (what it bound, read and took), if one did.
    pub fn firing_of(&self, id: TokenId) -> Option<&crate::Firing> {
        let i = *self.produced_by.get(&id)?;
        match &self.events.get(i)?.body {
            EventBody::Fired(f) => Some(f),
            _ => None,
        }
    }

    pub fn token(&self, id: TokenId) -> Option<&Arc<Token>> {
        self.tokens.get(&id).map(|(t, _)| t)
    }

    /// Every token the record saw, in no particular order.
    pub fn tokens(&self) -> impl Iterator<Item = &Arc<Token>> {
        self.tokens.values().map(|(t, _)| t)
    }

    /// Tokens with this label, in id order.
    pub fn tokens_labelled(&self, label: &str) -> Vec<&Arc<Token>> {
        let mut v: Vec<_> = self
            .tokens
            .values()
            .filter(|(t, _)| t.label() == label)
            .map(|(t, _)| t)
            .collect();
        v.sort_by_key(|t| t.id());
        v
    }

    /// The evidence tree behind a token, or `None` if the record never saw it.
    pub fn explain(&self, id: TokenId) -> Option<Evidence> {
        self.explain_at(id, 0)
    }

    fn explain_at(&self, id: TokenId, depth: usize) -> Option<Evidence> {
        let (token, origin) = self.tokens.get(&id)?;
        let from = if depth < EXPLAIN_DEPTH_MAX {
            token
                .provenance()
                .iter()
                .filter_map(|p| self.explain_at(*p, depth + 1))
                .collect()
        } else {
            Vec::new()
        };
        Some(Evidence {
            token: token.clone(),
            origin: origin.clone(),
            from,
        })
    }
}
