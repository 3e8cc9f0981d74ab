//! The publish/subscribe fabric between nodes, as a trait, so the same nodes run over the
//! in-process bus (the scale study, tests) or a middleware. The in-process bus routes like
//! a Zenoh router: subscriptions are indexed by their literal prefix (`gswarm/<sector>`),
//! wildcard subscriptions are kept apart, and a publication is copied to every matching
//! subscriber, each copy counted with its bytes. Subscriptions are parsed once, when they are
//! declared ([`KeyExpr`]); a publication's key is split once and matched against each.

use crate::keys::{chunks, KeyExpr};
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
    /// Deliveries a full queue refused (a middleware's bounded queue): counted, never silent.
    pub dropped: u64,
}

pub trait Bus {
    fn subscribe(&mut self, node: NodeId, expr: &str);
    fn put(&mut self, key: &str, payload: &[u8]);
    /// A publication by `from`: a fabric that models partitions delivers it only to nodes
    /// on `from`'s side.
    fn put_from(&mut self, from: NodeId, key: &str, payload: &[u8]) {
        let _ = from;
        self.put(key, payload);
    }
    /// What arrived for `node` since the last call, in order.
    fn take(&mut self, node: NodeId) -> Vec<Delivery>;
    /// Blocks up to `timeout` for a delivery and says whether one waits (a node's event loop
    /// rests here). A fabric whose nodes are stepped by their caller (the in-process bus)
    /// does not block: it returns at once.
    fn wait(&mut self, timeout: std::time::Duration) -> bool {
        let _ = timeout;
        false
    }
    /// The nodes with something waiting, in the order they first received it (nodes are
    /// woken by their deliveries, not polled).
    fn ready(&mut self) -> Vec<NodeId>;
    fn stats(&self) -> BusStats;
}

#[derive(Debug, Default)]
pub struct LocalBus {
    /// Subscriptions whose first two chunks are literal, by those chunks (`a/b`).
    by_prefix: BTreeMap<String, Vec<(NodeId, KeyExpr)>>,
    /// The others.
    wild: Vec<(NodeId, KeyExpr)>,
    inbox: Vec<VecDeque<Delivery>>,
    woken: Vec<NodeId>,
    /// Nodes cut off from the rest: nothing crosses between them and the others.
    island: Option<std::collections::BTreeSet<NodeId>>,
    pub dropped: u64,
    stats: BusStats,
}

/// A key's first two chunks (`a/b` of `a/b/c`), as a slice of it: what subscriptions are
/// indexed by.
fn key_prefix(key: &str) -> &str {
    match key.match_indices('/').nth(1) {
        Some((i, _)) => &key[..i],
        None => key,
    }
}

impl LocalBus {
    pub fn new() -> LocalBus {
        LocalBus::default()
    }

    /// Cuts `nodes` off from the others (a partition) until [`LocalBus::heal`].
    pub fn cut(&mut self, nodes: impl IntoIterator<Item = NodeId>) {
        self.island = Some(nodes.into_iter().collect());
    }

    pub fn heal(&mut self) {
        self.island = None;
    }

    fn deliver(&mut self, from: Option<NodeId>, key: &str, payload: &[u8]) {
        self.stats.puts += 1;
        let k: Arc<str> = Arc::from(key);
        let p: Arc<[u8]> = Arc::from(payload);
        let split = chunks(key);
        let exact = self.by_prefix.get(key_prefix(key));
        let mut to: Vec<NodeId> = exact
            .into_iter()
            .flatten()
            .chain(self.wild.iter())
            .filter(|(_, e)| e.matches_chunks(&split))
            .map(|(n, _)| *n)
            .collect();
        // One copy per node, however many of its subscriptions match.
        to.sort_unstable();
        to.dedup();
        for n in to {
            if let (Some(island), Some(f)) = (&self.island, from) {
                if island.contains(&f) != island.contains(&n) {
                    self.dropped += 1;
                    continue;
                }
            }
            self.stats.messages += 1;
            self.stats.bytes += (key.len() + payload.len()) as u64;
            if self.inbox[n].is_empty() {
                self.woken.push(n);
            }
            self.inbox[n].push_back((k.clone(), p.clone()));
        }
    }
}

impl Bus for LocalBus {
    fn subscribe(&mut self, node: NodeId, expr: &str) {
        if self.inbox.len() <= node {
            self.inbox.resize_with(node + 1, VecDeque::new);
        }
        let e = KeyExpr::new(expr);
        match e.literal_prefix(2).map(|p| p.join("/")) {
            Some(p) => self.by_prefix.entry(p).or_default().push((node, e)),
            None => self.wild.push((node, e)),
        }
    }

    fn put(&mut self, key: &str, payload: &[u8]) {
        self.deliver(None, key, payload);
    }

    fn put_from(&mut self, from: NodeId, key: &str, payload: &[u8]) {
        self.deliver(Some(from), key, payload);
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
