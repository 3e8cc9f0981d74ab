//! The node's end of MAVLink links to autopilots it does not simulate (a MAVSDK vehicle, PX4
//! SITL, a real autopilot behind a loopback radio bridge): a mission's UAV tasks uploaded by
//! the standard mission protocol, and the vehicles' telemetry read back for the record.
//!
//! **One path from a mission to an upload.** [`Autopilots::deliver`] is a node's delivery
//! (`node::Deliver`): it reads each UAVTask of the mission with the worker's own reading
//! (`agents::workers::Task::from_token`) and translation (`instruct`), turns the instruction
//! into mission items with the same mapping as the simulated links (`bridges::vehicle::items`),
//! and drives `bridges::mavlink::MissionUpload` over the socket with the protocol's timeouts.
//! It says "delivered" only when every UAV task's autopilot answered MAV_MISSION_ACCEPTED, so
//! the node's `ack` entry means the vehicles have the plan; otherwise the node delivers again
//! under the same mission id on restart (the MISSION_COUNT's `opaque_id` is the task token's,
//! so an autopilot can tell a repeat).
//!
//! **Signing.** A link is signed when the autopilot can sign; MAVSDK cannot, so its links
//! are unsigned and say so (`signed: false` in what they report). Datagrams from anyone but
//! the configured autopilot are refused by the link's [`Ingress`], and its address must be
//! loopback.

use crate::ingress::Ingress;
use crate::{WireError, FRAME};
use agents::workers::{instruct, Task, VehicleKind};
use bridges::mavlink::{Link, MissionUpload, UploadState, VehicleState};
use bridges::vehicle::{gcs_heartbeat, items, AUTOPILOT_COMPONENT};
use mavlink::dialects::common::{MavMessage, MavMissionResult, MISSION_ITEM_INT_DATA};
use serde::Serialize;
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The mission protocol's default timeout for each answer, and its retries (MAVLink
/// mission microservice: 1500 ms, 5 retries).
const ANSWER_TIMEOUT: Duration = Duration::from_millis(1500);
const RETRIES: u32 = 5;
/// The node's system and component on these links (a GCS).
const NODE: (u8, u8) = (255, 190);

/// Why an upload did not complete.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "failed")]
pub enum UploadError {
    /// No answer within the protocol's timeout, after every retry.
    NoAnswer { after_retries: u32 },
    /// The autopilot answered with a refusal.
    Refused { result: String },
    /// The socket failed.
    Socket { error: String },
    /// The task's vehicle has no autopilot link configured.
    NoLink,
}

/// What one link has done.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct AutopilotTraffic {
    pub signed: bool,
    pub uploads: u32,
    pub accepted: u32,
    pub items_sent: u32,
    pub resends: u32,
    pub telemetry_in: u64,
    /// Frames refused by the link (bad signature, unsigned on a signed link, malformed,
    /// or from another system id).
    pub refused_frames: u64,
    pub refused_senders: u32,
}

/// One autopilot the node talks to.
pub struct AutopilotLink {
    sock: Ingress,
    peer: SocketAddr,
    link: Link,
    /// The autopilot's system and component.
    target: (u8, u8),
    pub state: VehicleState,
    pub traffic: AutopilotTraffic,
}

impl std::fmt::Debug for AutopilotLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AutopilotLink")
            .field("peer", &self.peer)
            .field("target", &self.target)
            .field("traffic", &self.traffic)
            .finish()
    }
}

impl AutopilotLink {
    /// A link to the autopilot `system` at `peer` (loopback), signed with `key` if given, and
    /// the node's first heartbeat, by which the autopilot learns where the node is.
    pub fn open(peer: SocketAddr, system: u8, key: Option<[u8; 32]>) -> Result<Self, WireError> {
        if !peer.ip().is_loopback() {
            return Err(WireError::NotLoopback(peer));
        }
        let mut l = AutopilotLink {
            sock: Ingress::new(vec![peer])?,
            peer,
            link: Link::new(NODE.0, NODE.1, key, 0),
            target: (system, AUTOPILOT_COMPONENT),
            state: VehicleState::default(),
            traffic: AutopilotTraffic {
                signed: key.is_some(),
                ..Default::default()
            },
        };
        l.heartbeat()?;
        Ok(l)
    }

    /// The node's end of the link (where the autopilot's frames are expected).
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.sock.local_addr()
    }

    /// The node's heartbeat (a GCS's, claiming no mode).
    pub fn heartbeat(&mut self) -> Result<(), WireError> {
        self.send(&[gcs_heartbeat()])
    }

    fn send(&mut self, msgs: &[MavMessage]) -> Result<(), WireError> {
        let bytes: Vec<u8> = msgs.iter().flat_map(|m| self.link.encode(m)).collect();
        self.sock.send_to(&bytes, self.peer)?;
        Ok(())
    }

    /// The autopilot's messages that arrived within `wait`; telemetry among them is folded
    /// into [`AutopilotLink::state`] as it passes.
    fn read(&mut self, wait: Duration) -> Result<Vec<MavMessage>, WireError> {
        let mut out = Vec::new();
        if let Some((datagram, _)) = self.sock.poll(wait)? {
            for r in self.link.decode(&datagram) {
                match r {
                    Ok((h, m)) if h.system_id == self.target.0 as u32 => {
                        if self.state.apply(&h, &m) {
                            self.traffic.telemetry_in += 1;
                        }
                        out.push(m);
                    }
                    _ => self.traffic.refused_frames += 1,
                }
            }
        }
        self.traffic.refused_senders = self.sock.refused.datagrams;
        Ok(out)
    }

    /// Reads telemetry for `wait` (keeping the node's heartbeat going); returns whether the
    /// state changed.
    pub fn poll(&mut self, wait: Duration) -> Result<bool, WireError> {
        let before = self.traffic.telemetry_in;
        let end = Instant::now() + wait;
        self.heartbeat()?;
        while Instant::now() < end {
            self.read(end.saturating_duration_since(Instant::now()))?;
        }
        Ok(self.traffic.telemetry_in > before)
    }

    /// Uploads `items` as the plan of task `token` by the standard handshake: MISSION_COUNT,
    /// then an item per request, until MISSION_ACK. A missing answer is resent after the
    /// protocol's timeout, up to its retries.
    pub fn upload(
        &mut self,
        token: u64,
        items: Vec<MISSION_ITEM_INT_DATA>,
    ) -> Result<(), UploadError> {
        let socket = |e: WireError| UploadError::Socket {
            error: e.to_string(),
        };
        let mut upload = MissionUpload::new(self.target, items);
        let mut last = upload.start();
        if let MavMessage::MISSION_COUNT(c) = &mut last {
            // The task token names the plan; a 64-bit token keeps its low 32 bits.
            c.opaque_id = token as u32;
        }
        self.traffic.uploads += 1;
        // A heartbeat first: an autopilot that has not heard the node for a while may have
        // timed it out.
        self.send(&[gcs_heartbeat(), last.clone()])
            .map_err(socket)?;
        let mut misses = 0;
        let mut waited_since = Instant::now();
        loop {
            let left = ANSWER_TIMEOUT.saturating_sub(waited_since.elapsed());
            if left.is_zero() {
                misses += 1;
                if misses > RETRIES {
                    return Err(UploadError::NoAnswer {
                        after_retries: RETRIES,
                    });
                }
                self.traffic.resends += 1;
                self.send(std::slice::from_ref(&last)).map_err(socket)?;
                waited_since = Instant::now();
                continue;
            }
            for m in self.read(left).map_err(socket)? {
                if let Some(reply) = upload.on(&m) {
                    self.traffic.items_sent += 1;
                    self.send(std::slice::from_ref(&reply)).map_err(socket)?;
                    last = reply;
                    misses = 0;
                    waited_since = Instant::now();
                }
                if let UploadState::Done { result } = upload.state {
                    if result == MavMissionResult::MAV_MISSION_ACCEPTED {
                        self.traffic.accepted += 1;
                        return Ok(());
                    }
                    return Err(UploadError::Refused {
                        result: format!("{result:?}"),
                    });
                }
            }
        }
    }
}

/// The node's links to the autopilots of a fleet, by vehicle id.
#[derive(Debug, Default)]
pub struct Autopilots {
    pub links: BTreeMap<String, AutopilotLink>,
    /// Every upload's outcome, in order: (mission, vehicle, task token, result).
    pub outcomes: Vec<(String, String, u64, Result<(), UploadError>)>,
}

impl Autopilots {
    pub fn add(&mut self, vehicle: &str, link: AutopilotLink) {
        self.links.insert(vehicle.to_string(), link);
    }

    /// Hands mission `id`'s UAV tasks to their autopilots; true when every one accepted its
    /// plan. UGV tasks are not this link's to deliver and are passed over; a UAV task for a
    /// vehicle with no link is undelivered.
    pub fn deliver(&mut self, id: &str, tasks: &[Arc<tbcspn::Token>]) -> bool {
        let mut all = true;
        for t in tasks {
            let Some(task) = Task::from_token(t) else {
                continue;
            };
            if task.kind != VehicleKind::Uav {
                continue;
            }
            let token = t.id().0;
            let result = match self.links.get_mut(&task.vehicle) {
                Some(l) => {
                    let plan = items(&FRAME, l.target.0, &instruct(&task));
                    l.upload(token, plan)
                }
                None => Err(UploadError::NoLink),
            };
            all &= result.is_ok();
            self.outcomes
                .push((id.to_string(), task.vehicle.clone(), token, result));
        }
        all
    }

    /// Reads every link's telemetry for up to `wait` each; the vehicles whose state changed.
    pub fn poll(&mut self, wait: Duration) -> Vec<String> {
        let mut changed = Vec::new();
        for (id, l) in self.links.iter_mut() {
            if l.poll(wait).unwrap_or(false) {
                changed.push(id.clone());
            }
        }
        changed
    }
}
