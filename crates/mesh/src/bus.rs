//! The publish/subscribe fabric between nodes, as a trait, so the same nodes run over the
//! in-process bus (the scale study, tests) or a middleware. The in-process bus routes like
//! a Zenoh router: subscriptions are indexed by their literal prefix (`gswarm/<sector>`),
//! wildcard subscriptions are kept apart, and a publication is copied to every matching
//! subscriber, each copy counted with its bytes.

use crate::keys::matches;
use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

/// A node on the fabric.
pub type NodeId = usize;

/// One delivery: the key it was published on and its payload.
pub type Delivery = (Arc<str>, Arc<[u8]>);

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct BusStats {
    /// Publications made.
    pub puts: u64,
    /// Copies delivered to subscribers.
    pub messages: u64,
    /// Bytes delivered (payload and key).
    pub bytes: u64,
}

pub trait Bus {
    fn subscribe(&mut self, node: NodeId, expr: &str);
    fn put(&mut self, key: &str, payload: &[u8]);
    /// What arrived for `node` since the last call, in order.
    fn take(&mut self, node: NodeId) -> Vec<Delivery>;
    /// The nodes with something waiting, in the order they first received it (nodes are
    /// woken by their deliveries, not polled).
    fn ready(&mut self) -> Vec<NodeId>;
    fn stats(&self) -> BusStats;
}

#[derive(Debug, Default)]
pub struct LocalBus {
    /// Subscriptions whose first two chunks are literal, by those chunks.
    by_prefix: BTreeMap<String, Vec<(NodeId, String)>>,
    /// The others.
    wild: Vec<(NodeId, String)>,
    inbox: Vec<VecDeque<Delivery>>,
    woken: Vec<NodeId>,
    stats: BusStats,
}

fn prefix(s: &str) -> Option<String> {
    let mut it = s.split('/');
    let (a, b) = (it.next()?, it.next()?);
    (!a.contains('*') && !b.contains('*')).then(|| format!("{a}/{b}"))
}

impl LocalBus {
    pub fn new() -> LocalBus {
        LocalBus::default()
    }
}

impl Bus for LocalBus {
    fn subscribe(&mut self, node: NodeId, expr: &str) {
        if self.inbox.len() <= node {
            self.inbox.resize_with(node + 1, VecDeque::new);
        }
        match prefix(expr) {
            Some(p) => self
                .by_prefix
                .entry(p)
                .or_default()
                .push((node, expr.to_string())),
            None => self.wild.push((node, expr.to_string())),
        }
    }

    fn put(&mut self, key: &str, payload: &[u8]) {
        self.stats.puts += 1;
        let k: Arc<str> = Arc::from(key);
        let p: Arc<[u8]> = Arc::from(payload);
        let exact = prefix(key).and_then(|x| self.by_prefix.get(&x));
        let mut to: Vec<NodeId> = exact
            .into_iter()
            .flatten()
            .chain(self.wild.iter())
            .filter(|(_, e)| matches(e, key))
            .map(|(n, _)| *n)
            .collect();
        // One copy per node, however many of its subscriptions match.
        to.sort_unstable();
        to.dedup();
        for n in to {
            self.stats.messages += 1;
            self.stats.bytes += (key.len() + payload.len()) as u64;
            if self.inbox[n].is_empty() {
                self.woken.push(n);
            }
            self.inbox[n].push_back((k.clone(), p.clone()));
        }
    }

    fn take(&mut self, node: NodeId) -> Vec<Delivery> {
        self.inbox
            .get_mut(node)
            .map(|q| q.drain(..).collect())
            .unwrap_or_default()
    }

    fn ready(&mut self) -> Vec<NodeId> {
        std::mem::take(&mut self.woken)
    }

    fn stats(&self) -> BusStats {
        self.stats
    }
}
