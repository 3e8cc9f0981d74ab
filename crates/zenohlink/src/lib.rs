//! The mesh on Zenoh: [`ZenohBus`] is a `mesh::bus::Bus` over one Zenoh session, so a node
//! process runs its role (sector, command, vehicle, gateway) on the real middleware; and
//! [`fabric::Fabric`] is one over many sessions in one process (one per node, all clients of
//! one router), which runs the scale study on the real middleware.
//!
//! This crate owns the Zenoh configuration and nothing else. **Network rule:** the default is
//! loopback only: multicast scouting off, gossip off, TCP on 127.0.0.1 (a router listens, every
//! other node is a client connecting to it), so no packet leaves the machine; a wider
//! deployment passes its own endpoints explicitly.

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

pub mod fabric;

use mesh::bus::{Bus, BusStats, Delivery, NodeId};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::Arc;

/// Deliveries a bus holds for its node at most before it drops (and counts) them: far above
/// what a node's loop leaves unread between two waits.
pub const DELIVERIES_MAX: usize = 65_536;
use zenoh::Wait;

#[derive(Debug)]
pub enum LinkError {
    Config(String),
    Open(String),
}

impl std::fmt::Display for LinkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LinkError::Config(e) => write!(f, "zenoh configuration: {e}"),
            LinkError::Open(e) => write!(f, "zenoh: {e}"),
        }
    }
}

impl std::error::Error for LinkError {}

/// A TCP endpoint on 127.0.0.1 whose port was free a moment ago (the kernel picked it): for
/// a router that tests, benchmarks and one-machine deployments start.
pub fn loopback_endpoint() -> std::io::Result<String> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    Ok(format!("tcp/127.0.0.1:{port}"))
}

/// How a node joins: as the router (listening) or as a client of it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Join {
    /// A router listening on `listen`, linked to another router at `connect` if given (a
    /// sector's router linked to the command's; restarted without the link, it is an island).
    Router {
        listen: String,
        connect: Option<String>,
    },
    Client {
        connect: String,
    },
}

/// A loopback-only Zenoh configuration.
pub fn config(join: &Join) -> Result<zenoh::Config, LinkError> {
    let mut c = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, k: &str, v: &str| {
        c.insert_json5(k, v)
            .map_err(|e| LinkError::Config(format!("{k} = {v}: {e}")))
    };
    set(&mut c, "scouting/multicast/enabled", "false")?;
    set(&mut c, "scouting/gossip/enabled", "false")?;
    match join {
        Join::Router { listen, connect } => {
            set(&mut c, "mode", r#""router""#)?;
            set(&mut c, "listen/endpoints", &format!(r#"["{listen}"]"#))?;
            match connect {
                Some(to) => set(&mut c, "connect/endpoints", &format!(r#"["{to}"]"#))?,
                None => set(&mut c, "connect/endpoints", "[]")?,
            }
        }
        Join::Client { connect } => {
            set(&mut c, "mode", r#""client""#)?;
            set(&mut c, "connect/endpoints", &format!(r#"["{connect}"]"#))?;
            set(&mut c, "listen/endpoints", "[]")?;
        }
    }
    Ok(c)
}

/// One node's bus: puts go out on the session, subscriptions' samples come back in order.
pub struct ZenohBus {
    session: zenoh::Session,
    node: NodeId,
    rx: mpsc::Receiver<Delivery>,
    tx: mpsc::SyncSender<Delivery>,
    /// Deliveries the full queue refused, counted by the middleware's callback threads.
    dropped: Arc<AtomicU64>,
    pending: Vec<Delivery>,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    stats: BusStats,
}

impl std::fmt::Debug for ZenohBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ZenohBus")
            .field("stats", &self.stats)
            .finish()
    }
}

impl ZenohBus {
    pub fn open(join: &Join, node: NodeId) -> Result<ZenohBus, LinkError> {
        let session = zenoh::open(config(join)?)
            .wait()
            .map_err(|e| LinkError::Open(e.to_string()))?;
        let (tx, rx) = mpsc::sync_channel(DELIVERIES_MAX);
        Ok(ZenohBus {
            session,
            node,
            rx,
            tx,
            dropped: Arc::new(AtomicU64::new(0)),
            pending: Vec::new(),
            subscribers: Vec::new(),
            stats: BusStats::default(),
        })
    }
}

impl Bus for ZenohBus {
    /// Waits up to `timeout` for a delivery (a node's event loop blocks here).
    fn wait(&mut self, timeout: std::time::Duration) -> bool {
        if !self.pending.is_empty() {
            return true;
        }
        match self.rx.recv_timeout(timeout) {
            Ok(d) => {
                self.pending.push(d);
                true
            }
            Err(_) => false,
        }
    }

    fn subscribe(&mut self, _node: NodeId, expr: &str) {
        let (tx, dropped) = (self.tx.clone(), self.dropped.clone());
        let sub = self
            .session
            .declare_subscriber(expr.to_string())
            .callback(move |sample| {
                let key: Arc<str> = Arc::from(sample.key_expr().as_str());
                let bytes: Arc<[u8]> = Arc::from(sample.payload().to_bytes().as_ref());
                // Never block the middleware's thread: a full queue drops, and says so.
                if tx.try_send((key, bytes)).is_err() {
                    dropped.fetch_add(1, Ordering::Relaxed);
                }
            })
            .wait();
        if let Ok(s) = sub {
            self.subscribers.push(s);
        }
    }

    fn put(&mut self, key: &str, payload: &[u8]) {
        self.stats.puts += 1;
        if self
            .session
            .put(key.to_string(), payload.to_vec())
            .wait()
            .is_ok()
        {
            self.stats.bytes += (key.len() + payload.len()) as u64;
        }
    }

    fn take(&mut self, node: NodeId) -> Vec<Delivery> {
        if node != self.node {
            return Vec::new();
        }
        let mut out = std::mem::take(&mut self.pending);
        out.extend(self.rx.try_iter());
        self.stats.messages += out.len() as u64;
        self.stats.dropped = self.dropped.load(Ordering::Relaxed);
        out
    }

    fn ready(&mut self) -> Vec<NodeId> {
        if !self.pending.is_empty() {
            return vec![self.node];
        }
        match self.rx.try_recv() {
            Ok(d) => {
                self.pending.push(d);
                vec![self.node]
            }
            Err(_) => Vec::new(),
        }
    }

    fn stats(&self) -> BusStats {
        self.stats
    }
}
