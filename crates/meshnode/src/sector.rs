//! The sector role: its sensor places fused locally, threats forwarded upward and sent
//! again until the command node acknowledges them; with a store, every delivery committed
//! before the sector acts on it, and replayed after a restart.

use crate::{does_not_verify, open_own_store, Config, EverySecond, Files, RoleError, Said, Start};
use mesh::bus::{Bus, NodeId};
use mesh::deploy::SectorNode;
use std::path::Path;
use std::sync::Arc;

/// The store entry holding a sector node's configuration file.
pub const SECTOR_CONFIG: &str = "sector_config";

/// The store entry of one delivery, in the order they arrived.
const DELIVERY: &str = "delivery";

#[derive(Debug)]
pub struct Sector {
    node: SectorNode,
    log: Option<store::Store>,
    id: NodeId,
    resend: EverySecond,
}

impl Sector {
    pub(crate) fn start<B: Bus>(
        s: &mut Start<'_>,
        spec: &netspec::NetSpec,
        bus: &mut B,
        said: &mut Vec<Said>,
    ) -> Result<Sector, RoleError> {
        let c = s.config;
        let mut node = sector_node(c, spec, &mut s.files)?;
        // With a store, every delivery is committed before the sector acts on it; started
        // again on the same store, the sector replays them (the engine is deterministic, so
        // its places and its unacknowledged forwards come back as they were) and goes on.
        // The store opens with the node's configuration, so that its record can be rebuilt
        // elsewhere (`gswarm explain --sector`).
        let log = match &c.db {
            Some(db) => {
                // What it replays is evidence: a store whose chain, head or seals do not
                // hold (an entry edited, deleted or cut off) is refused, not replayed. The
                // store checked is the one open here, not whatever is at the path.
                // Replayed from the very entries verified; its own configuration first,
                // when the store is new.
                let mark = (SECTOR_CONFIG, s.config_text.to_string());
                let (st, entries) = open_own_store(c, db, mark, |_| Ok(()))?;
                let past = replay_deliveries(&entries, &mut node)?;
                said.push(Said::Recovered {
                    recovered_inputs: past,
                });
                Some(st)
            }
            None => None,
        };
        for e in node.subscriptions(c.routing.routing()) {
            bus.subscribe(s.id, &e);
        }
        Ok(Sector {
            node,
            log,
            id: s.id,
            resend: EverySecond::default(),
        })
    }

    pub(crate) fn step<B: Bus>(
        &mut self,
        bus: &mut B,
        now_s: f64,
        said: &mut Vec<Said>,
    ) -> Result<(), RoleError> {
        for (key, p) in bus.take(self.id) {
            if let Some(st) = self.log.as_mut() {
                st.append([(DELIVERY, 0, delivery_entry(&key, &p))])?;
            }
            for (k, body) in self.node.on(&key, &p) {
                said.push(Said::Forwarded {
                    forwarded: k.clone(),
                });
                bus.put_from(self.id, &k, &body);
            }
        }
        // What the command node has not acknowledged goes again, once a second.
        if self.resend.due(now_s) {
            for (k, body) in self.node.resend() {
                bus.put_from(self.id, &k, &body);
            }
        }
        Ok(())
    }

    pub fn node(&self) -> &SectorNode {
        &self.node
    }
}

fn sector_node(
    c: &Config,
    spec: &netspec::NetSpec,
    files: &mut Files,
) -> Result<SectorNode, RoleError> {
    // The relay key it seals its forwards with: its own key file, or the simulated one
    // (whose secret is public: only the simulated command node registers it).
    let key = files
        .key
        .take()
        .unwrap_or_else(|| mesh::deploy::simulated_sector_key(&c.sector));
    let registry = files.registry.as_ref().map(|(_, r)| r);
    let mut node = SectorNode::new(spec, &c.sector, c.seals(Some(key), registry)?)?;
    if !c.wedges.is_empty() {
        let map = mesh::sectors::SectorMap::new(c.wedges.clone(), c.border_margin_deg)
            .map_err(|e| RoleError::Config(e.to_string()))?;
        if !map.wedges().iter().any(|w| w.sector == c.sector) {
            return Err(RoleError::Config(format!(
                "no wedge for sector {}",
                c.sector
            )));
        }
        node = node.with_map(Arc::new(map));
    }
    Ok(node)
}

/// The store verified against its chain, its signed head and its own key (the key file
/// beside it), as `gswarm audit verify` checks it.
/// Its entries, read once as they were verified.
fn checked(db: &Path) -> Result<Vec<store::Entry>, RoleError> {
    store::read_verified_entries_patiently(db, &store::Anchors::default())
        .map(|(_, _, entries)| entries)
        .map_err(|b| does_not_verify(db, b))
}

/// A delivery as the store keeps it: its key and its payload exactly (as text when it is
/// UTF-8, else as hex), so that the replay feeds the sector the same bytes.
fn delivery_entry(key: &str, payload: &[u8]) -> String {
    match std::str::from_utf8(payload) {
        Ok(text) => serde_json::json!({"key": key, "payload": text}),
        Err(_) => serde_json::json!({"key": key, "payload_hex": hex::encode(payload)}),
    }
    .to_string()
}

fn delivery_of(seq: u64, body: &str) -> Result<(String, Vec<u8>), RoleError> {
    let broken = |why: &str| RoleError::Store(format!("delivery entry {seq}: {why}"));
    let v: serde_json::Value = serde_json::from_str(body).map_err(|e| broken(&e.to_string()))?;
    let key = v["key"]
        .as_str()
        .ok_or_else(|| broken("no key"))?
        .to_string();
    let payload = match (v["payload"].as_str(), v["payload_hex"].as_str()) {
        (Some(text), None) => text.as_bytes().to_vec(),
        (None, Some(h)) => hex::decode(h).map_err(|e| broken(&e.to_string()))?,
        _ => return Err(broken("no payload")),
    };
    Ok((key, payload))
}

/// Feeds a sector node every delivery its store holds, in order; returns how many. What it
/// forwarded then is in its outbox again, and goes at its next resend.
fn replay_deliveries(entries: &[store::Entry], node: &mut SectorNode) -> Result<usize, RoleError> {
    let mut past = 0;
    for e in entries.iter().filter(|e| e.kind == DELIVERY) {
        let (key, payload) = delivery_of(e.seq, &e.body)?;
        node.on(&key, &payload);
        past += 1;
    }
    Ok(past)
}

/// A sector node's record, rebuilt from its store: its configuration and deliveries replayed
/// through the deterministic engine. `files` reads what the stored configuration names; no
/// secret is needed (seals are not part of the record).
pub fn sector_record(
    db: &Path,
    net: &netspec::NetSpec,
    files: impl Fn(&Config) -> Result<Files, RoleError>,
) -> Result<(String, tbcspn::Record), RoleError> {
    let entries = checked(db)?;
    let conf = entries
        .iter()
        .find(|e| e.kind == SECTOR_CONFIG)
        .ok_or_else(|| RoleError::Store("not a sector node's store".into()))?;
    let mut c = Config::parse(&conf.body)
        .map_err(|e| RoleError::Store(format!("its configuration: {e}")))?;
    c.key = None;
    let mut files = files(&c)?;
    files.key = None;
    let mut node = sector_node(&c, &c.spec(net)?, &mut files)?.recording();
    replay_deliveries(&entries, &mut node)?;
    let record = node
        .into_record()
        .ok_or_else(|| RoleError::Store("the sector node kept no record".into()))?;
    Ok((c.sector, record))
}
