//! The vehicle role: a worker of the net's fleet that acts on the tasks a command node
//! sealed for it, acknowledges each (acted on or not), and falls back when the command
//! node's heartbeats stop. With a store, every task it takes is committed before it acts on
//! it, and a restart holds those missions again: a copy of a task it already flew, replayed
//! by any process that can publish on the bus (seals carry no nonce), is not flown again.

use crate::{open_own_store, RoleError, Said, Start};
use mesh::bus::{Bus, NodeId};
use mesh::deploy::{Happening, Seals, VehicleNode};

/// The store entry naming whose store it is: `{"vehicle": ID, "config": TEXT}`.
pub const VEHICLE_CONFIG: &str = node::kind::VEHICLE;

/// The store entry of a task taken, committed before the vehicle acts on it: the mission,
/// the bus key and the sealed text it came in (the command node's seal, for an audit), and
/// the vehicle's clock.
pub const TASK_TAKEN: &str = node::kind::TASK_TAKEN;

#[derive(Debug)]
pub struct Vehicle {
    node: VehicleNode,
    seals: Seals,
    sector: String,
    clock_s: f64,
    id: NodeId,
    log: Option<store::Store>,
}

impl Vehicle {
    pub(crate) fn start<B: Bus>(
        s: &mut Start<'_>,
        spec: &netspec::NetSpec,
        bus: &mut B,
        said: &mut Vec<Said>,
    ) -> Result<Vehicle, RoleError> {
        let c = s.config;
        let fleet = &spec.roles.fleet;
        let name = fleet.get(c.slot).ok_or_else(|| {
            RoleError::Config(format!(
                "slot {} is not in the net's fleet ({}: slots 0 to {})",
                c.slot,
                fleet.join(", "),
                fleet.len().saturating_sub(1)
            ))
        })?;
        // Whose tasks and heartbeats it acts on: a command node's relay key in its
        // registry (in its deployment), or the simulated command node's. It seals its
        // acknowledgements with its own relay key (holder `vehicle/<id>`): its key file, or
        // the simulated one.
        let id = mesh::deploy::vehicle_id(&c.sector, name);
        let key = s
            .files
            .key
            .take()
            .unwrap_or_else(|| mesh::deploy::simulated_vehicle_key(&id));
        let seals = c.seals(Some(key), s.files.registry.as_ref().map(|(_, r)| r))?;
        let mut node = VehicleNode::new(&c.sector, name, &spec.roles, seals.clone());
        let log = match &c.db {
            Some(db) => {
                let (st, held) = open_log(c, db, &id, s.config_text)?;
                for m in &held {
                    node.remember(m);
                }
                said.push(Said::VehicleRecovered {
                    vehicle: id.clone(),
                    missions_held: held.len(),
                });
                Some(st)
            }
            None => None,
        };
        for e in node.subscriptions(c.routing.routing()) {
            bus.subscribe(s.id, &e);
        }
        Ok(Vehicle {
            node,
            seals,
            sector: c.sector.clone(),
            clock_s: c.clock_s,
            id: s.id,
            log,
        })
    }

    pub(crate) fn step<B: Bus>(
        &mut self,
        bus: &mut B,
        now_s: f64,
        said: &mut Vec<Said>,
    ) -> Result<(), RoleError> {
        let now = self.clock_s + now_s;
        if let Some(Happening::Fallback { vehicle, at }) = self.node.tick(now) {
            said.push(Said::Fallback {
                fallback: vehicle,
                at,
            });
        }
        for (key, p) in bus.take(self.id) {
            // Every task received is acknowledged, acted on or not (a duplicate, or one
            // issued before a fallback): the command node sends it until then.
            let (vehicle, mission_id) = match self.node.on(&key, &p) {
                Some(Happening::Task {
                    vehicle,
                    mission_id,
                }) => {
                    // Committed before it is acted on: a crash in between loses the task
                    // (it is held, so a resend is acknowledged unflown), never flies it twice.
                    if let Some(st) = self.log.as_mut() {
                        // Its own seal on what it took: a store made by anyone else, fed a
                        // genuine task off the bus, cannot carry it.
                        let took = mesh::keys::task_took(&self.sector, &vehicle);
                        let took = self.seals.seal(&took, &mission_id);
                        let body = taken_entry(&mission_id, &key, &p, &took, now);
                        st.append([(TASK_TAKEN, 0, body)])?;
                    }
                    said.push(Said::VehicleTask {
                        vehicle: vehicle.clone(),
                        task: mission_id.clone(),
                    });
                    (vehicle, mission_id)
                }
                Some(Happening::Ignored {
                    vehicle,
                    mission_id,
                }) => {
                    said.push(Said::VehicleIgnored {
                        vehicle: vehicle.clone(),
                        ignored: mission_id.clone(),
                    });
                    (vehicle, mission_id)
                }
                // Not acknowledged: nothing the command node sent.
                Some(Happening::Refused {
                    target,
                    kind,
                    detail,
                }) => {
                    said.push(Said::VehicleRefused {
                        vehicle: target,
                        refused: kind,
                        detail,
                    });
                    continue;
                }
                _ => continue,
            };
            let ack = mesh::keys::task_ack(&self.sector, &vehicle);
            bus.put_from(self.id, &ack, &self.seals.seal(&ack, &mission_id));
        }
        Ok(())
    }

    pub fn node(&self) -> &VehicleNode {
        &self.node
    }
}

/// The vehicle's store at `db`, opened and verified as every recording node's own is
/// ([`open_own_store`]), and the missions it took, read from the very entries verified. A new
/// store is marked with the vehicle's id and configuration; a store of another vehicle is
/// refused.
fn open_log(
    c: &crate::Config,
    db: &std::path::Path,
    id: &str,
    config_text: &str,
) -> Result<(store::Store, Vec<String>), RoleError> {
    let mark = serde_json::json!({"vehicle": id, "config": config_text}).to_string();
    // Another vehicle's store is refused before its head goes into this one's checkpoints.
    let theirs = |entries: &[store::Entry]| {
        let marked = entries
            .iter()
            .find(|e| e.kind == VEHICLE_CONFIG)
            .map(|e| serde_json::from_str::<serde_json::Value>(&e.body).unwrap_or_default())
            .unwrap_or_default();
        if marked["vehicle"].as_str() == Some(id) {
            return Ok(());
        }
        Err(RoleError::Config(format!(
            "{} is the store of vehicle {}, not of {id}",
            db.display(),
            marked["vehicle"]
        )))
    };
    let (st, entries) = open_own_store(c, db, (VEHICLE_CONFIG, mark), theirs)?;
    let held = entries
        .iter()
        .filter(|e| e.kind == TASK_TAKEN)
        .map(|e| {
            let v: serde_json::Value = serde_json::from_str(&e.body).unwrap_or_default();
            v["mission"].as_str().map(str::to_string).ok_or_else(|| {
                RoleError::Store(format!(
                    "{}: entry {} names no mission",
                    db.display(),
                    e.seq
                ))
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok((st, held))
}

/// A task taken, as its store entry keeps it: the sealed text is the one whose seal opened
/// (the bytes read as UTF-8, as the opening read them), `took` the vehicle's own seal over
/// the mission id, addressed to its `took` key.
fn taken_entry(mission: &str, key: &str, payload: &[u8], took: &[u8], clock_s: f64) -> String {
    serde_json::json!({
        "mission": mission,
        "key": key,
        "sealed": String::from_utf8_lossy(payload),
        "took": String::from_utf8_lossy(took),
        "clock_s": clock_s,
    })
    .to_string()
}
