//! The vehicle role: a worker of the net's fleet that acts on the tasks a command node
//! sealed for it, acknowledges each (acted on or not), and falls back when the command
//! node's heartbeats stop.

use crate::{RoleError, Said, Start};
use mesh::bus::{Bus, NodeId};
use mesh::deploy::{Happening, Seals, VehicleNode};

#[derive(Debug)]
pub struct Vehicle {
    node: VehicleNode,
    seals: Seals,
    sector: String,
    clock_s: f64,
    id: NodeId,
}

impl Vehicle {
    pub(crate) fn start<B: Bus>(
        s: &mut Start<'_>,
        spec: &netspec::NetSpec,
        bus: &mut B,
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
        let node = VehicleNode::new(&c.sector, name, &spec.roles, seals.clone());
        for e in node.subscriptions(c.routing.routing()) {
            bus.subscribe(s.id, &e);
        }
        Ok(Vehicle {
            node,
            seals,
            sector: c.sector.clone(),
            clock_s: c.clock_s,
            id: s.id,
        })
    }

    pub(crate) fn step<B: Bus>(&mut self, bus: &mut B, now_s: f64, said: &mut Vec<Said>) {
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
    }

    pub fn node(&self) -> &VehicleNode {
        &self.node
    }
}
