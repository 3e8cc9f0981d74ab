//! Many nodes of one deployment in one process, each with its own Zenoh client session, all
//! connected to one router session: the scale study's deployment on the real middleware.
//! Every publication leaves its node's session, is routed by the Zenoh router on key
//! expressions, and arrives through the subscriber callbacks of the sessions that declared a
//! matching subscription; the fabric counts what arrives.
//!
//! Delivery is asynchronous, and a deployment's event loop (`Deployment::pump`) runs until
//! nothing is in flight. So the fabric knows how many copies each publication should make
//! (it declared every subscription, and matches keys as Zenoh does, `mesh::keys::KeyExpr`)
//! and `ready` waits until that many have arrived, or until `settle` passes without one
//! (then the missing copies are counted as lost).

use crate::{config, Join, LinkError};
use mesh::bus::{Bus, BusStats, Delivery, NodeId};
use std::collections::VecDeque;
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Probe arrivals queued at most while the fabric settles.
const PROBES_MAX: usize = 4096;
use zenoh::Wait;

pub struct Fabric {
    _router: zenoh::Session,
    sessions: Vec<zenoh::Session>,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    subscriptions: Vec<(NodeId, mesh::keys::KeyExpr)>,
    tx: mpsc::SyncSender<(NodeId, Delivery)>,
    rx: mpsc::Receiver<(NodeId, Delivery)>,
    inbox: Vec<VecDeque<Delivery>>,
    woken: Vec<NodeId>,
    expected: u64,
    arrived: u64,
    /// Copies that never arrived within `settle`.
    pub lost: u64,
    settle: Duration,
    /// Whether the router knows every subscription declared so far.
    settled: bool,
    /// Why settling failed, if it did.
    pub error: Option<String>,
    stats: BusStats,
}

impl std::fmt::Debug for Fabric {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fabric")
            .field("nodes", &self.sessions.len())
            .field("stats", &self.stats)
            .field("lost", &self.lost)
            .finish()
    }
}

impl Fabric {
    /// A router listening on `listen` (a `tcp/127.0.0.1:<port>` endpoint) and `nodes` client
    /// sessions connected to it.
    pub fn open(listen: &str, nodes: usize) -> Result<Fabric, LinkError> {
        let mut rc = config(&Join::Router {
            listen: listen.to_string(),
            connect: None,
        })?;
        // A router accepts 1,000 sessions by default; the study's largest deployment here has
        // 1,101 nodes.
        rc.insert_json5("transport/unicast/max_sessions", &(nodes + 16).to_string())
            .map_err(|e| LinkError::Config(e.to_string()))?;
        let router = zenoh::open(rc)
            .wait()
            .map_err(|e| LinkError::Open(e.to_string()))?;
        let client = config(&Join::Client {
            connect: listen.to_string(),
        })?;
        let sessions = (0..nodes)
            .map(|i| {
                zenoh::open(client.clone())
                    .wait()
                    .map_err(|e| LinkError::Open(format!("node {i} of {nodes}: {e}")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        // Bounded: a copy the full queue refuses never arrives, and the fabric counts it lost.
        let (tx, rx) = mpsc::sync_channel(crate::DELIVERIES_MAX);
        Ok(Fabric {
            _router: router,
            sessions,
            subscribers: Vec::new(),
            subscriptions: Vec::new(),
            tx,
            rx,
            inbox: vec![VecDeque::new(); nodes],
            woken: Vec::new(),
            expected: 0,
            arrived: 0,
            lost: 0,
            settle: Duration::from_secs(2),
            settled: false,
            error: None,
            stats: BusStats::default(),
        })
    }

    /// Waits until every node's subscriptions are known to the router: each node declares a
    /// probe subscription last and the fabric publishes to it until it arrives (a session's
    /// declarations reach the router in order).
    pub fn settle_subscriptions(&mut self, timeout: Duration) -> Result<(), LinkError> {
        // Probes repeat until heard: one that a full queue refuses is sent again.
        let (ptx, prx) = mpsc::sync_channel::<NodeId>(PROBES_MAX);
        let mut probes = Vec::new();
        for (n, s) in self.sessions.iter().enumerate() {
            let ptx = ptx.clone();
            let sub = s
                .declare_subscriber(format!("gswarm-probe/{n}"))
                .callback(move |_| {
                    let _ = ptx.try_send(n);
                })
                .wait()
                .map_err(|e| LinkError::Open(e.to_string()))?;
            probes.push(sub);
        }
        let deadline = Instant::now() + timeout;
        let mut heard = vec![false; self.sessions.len()];
        while heard.iter().any(|h| !h) {
            if Instant::now() > deadline {
                return Err(LinkError::Open(format!(
                    "{} of {} nodes' subscriptions never reached the router",
                    heard.iter().filter(|h| !**h).count(),
                    heard.len()
                )));
            }
            for (n, _) in heard.iter().enumerate().filter(|(_, h)| !**h) {
                let _ = self.sessions[0]
                    .put(format!("gswarm-probe/{n}"), vec![0u8])
                    .wait();
            }
            let until = Instant::now() + Duration::from_millis(50);
            while let Ok(n) = prx.recv_timeout(until.saturating_duration_since(Instant::now())) {
                heard[n] = true;
            }
        }
        drop(probes);
        Ok(())
    }

    fn drain(&mut self, block: Option<Duration>) -> bool {
        let first = match block {
            Some(t) => self.rx.recv_timeout(t).ok(),
            None => self.rx.try_recv().ok(),
        };
        let Some(first) = first else {
            return false;
        };
        for (n, d) in std::iter::once(first).chain(self.rx.try_iter().collect::<Vec<_>>()) {
            self.arrived += 1;
            self.stats.messages += 1;
            self.stats.bytes += (d.0.len() + d.1.len()) as u64;
            if self.inbox[n].is_empty() && !self.woken.contains(&n) {
                self.woken.push(n);
            }
            self.inbox[n].push_back(d);
        }
        true
    }
}

impl Bus for Fabric {
    fn subscribe(&mut self, node: NodeId, expr: &str) {
        let Some(s) = self.sessions.get(node) else {
            return;
        };
        let tx = self.tx.clone();
        let sub = s
            .declare_subscriber(expr.to_string())
            .callback(move |sample| {
                let key: Arc<str> = Arc::from(sample.key_expr().as_str());
                let bytes: Arc<[u8]> = Arc::from(sample.payload().to_bytes().as_ref());
                let _ = tx.try_send((node, (key, bytes)));
            })
            .wait();
        if let Ok(sub) = sub {
            self.subscribers.push(sub);
            self.subscriptions
                .push((node, mesh::keys::KeyExpr::new(expr)));
            self.settled = false;
        }
    }

    /// A publication with no node of its own (a gateway's): from the first session.
    fn put(&mut self, key: &str, payload: &[u8]) {
        self.put_from(0, key, payload);
    }

    fn put_from(&mut self, from: NodeId, key: &str, payload: &[u8]) {
        // The first publication after subscribing waits for the router to know them all, so
        // that no copy is lost to a declaration still on its way.
        if !self.settled {
            if let Err(e) = self.settle_subscriptions(Duration::from_secs(120)) {
                self.error = Some(e.to_string());
            }
            self.settled = true;
        }
        self.stats.puts += 1;
        let split = mesh::keys::chunks(key);
        let copies = self
            .subscriptions
            .iter()
            .filter(|(_, e)| e.matches_chunks(&split))
            .count() as u64;
        let s = &self.sessions[from.min(self.sessions.len().saturating_sub(1))];
        if s.put(key.to_string(), payload.to_vec()).wait().is_ok() {
            self.expected += copies;
        }
    }

    fn take(&mut self, node: NodeId) -> Vec<Delivery> {
        self.drain(None);
        self.woken.retain(|n| *n != node);
        self.inbox
            .get_mut(node)
            .map(|q| q.drain(..).collect())
            .unwrap_or_default()
    }

    fn ready(&mut self) -> Vec<NodeId> {
        self.drain(None);
        while self.arrived < self.expected && self.woken.is_empty() {
            if !self.drain(Some(self.settle)) {
                self.lost += self.expected - self.arrived;
                self.arrived = self.expected;
            }
        }
        self.woken.clone()
    }

    fn stats(&self) -> BusStats {
        self.stats
    }
}
