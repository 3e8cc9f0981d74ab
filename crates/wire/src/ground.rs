//! The simulated UAVs as stock ground software sees them: each UAV's autopilot has, beside its
//! signed link to the node, a second MAVLink channel to a ground station (as a real autopilot
//! has several MAVLink instances), so MAVSDK, QGroundControl or pymavlink can watch the run.
//!
//! **It shows; it never commands.** The channel is unsigned (MAVSDK and QGroundControl do not
//! sign), so nothing on it is authority: a mission download and telemetry are served, every
//! write (a mission upload, a clear, a set-current, a command, a mode change or a setpoint) is
//! refused — MISSION_ACK `MAV_MISSION_DENIED`, COMMAND_ACK `MAV_RESULT_DENIED` — and counted.
//! The ground station's address must be loopback, and datagrams from anyone else are refused
//! by the channel's [`Ingress`].
//!
//! Unlike the node's links, which run in lockstep with the simulator, this channel is served
//! continuously by its own thread from a mirror the links update: the latest telemetry of each
//! UAV (resent twice a second, heartbeat included, as autopilots stream it) and the mission
//! plan its autopilot accepted (served item for item by the standard download protocol).

use crate::ingress::Ingress;
use crate::WireError;
use bridges::mavlink::Link;
use mavlink::dialects::common::{
    MavCmd, MavMessage, MavMissionResult, MavMissionType, MavResult, COMMAND_ACK_DATA,
    MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA,
};
use mavlink::MavHeader;
use serde::Serialize;
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Telemetry is resent this often.
const STREAM: Duration = Duration::from_millis(500);
/// How long the thread waits on one UAV's socket per pass.
const POLL: Duration = Duration::from_millis(10);

/// What the ground channel carried.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct GroundTraffic {
    /// Frames sent to the ground station (telemetry, events, answers).
    pub frames_out: u64,
    /// Mission download requests answered (the list, and each item).
    pub downloads: u64,
    /// Writes refused: uploads, clears, commands, mode changes, setpoints.
    pub refused_writes: u64,
    /// Frames that did not decode.
    pub malformed: u64,
    /// Datagrams refused for their sender.
    pub refused_senders: u32,
}

/// One UAV as the ground channel knows it.
#[derive(Clone, Debug, Default)]
struct Mirror {
    telemetry: Vec<MavMessage>,
    /// Sent once (STATUSTEXT of a capture or abort).
    events: Vec<MavMessage>,
    opaque: u32,
    mission: Vec<MISSION_ITEM_INT_DATA>,
}

#[derive(Debug, Default)]
struct Shared {
    uavs: BTreeMap<String, Mirror>,
    traffic: GroundTraffic,
}

/// The ground channel of every UAV in a fleet, and the thread that serves them.
#[derive(Debug)]
pub struct GroundView {
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    addrs: BTreeMap<String, SocketAddr>,
}

fn lock(m: &Mutex<Shared>) -> std::sync::MutexGuard<'_, Shared> {
    // A panic in the serving thread cannot leave the mirror half-written in a way that
    // matters (each field is replaced whole), so a poisoned lock is still read.
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl GroundView {
    /// Opens a ground channel for each `(vehicle, system id)` to the station at `gcs`,
    /// which must be a loopback address.
    pub fn open(uavs: &[(String, u8)], gcs: SocketAddr) -> Result<GroundView, WireError> {
        if !gcs.ip().is_loopback() {
            return Err(WireError::NotLoopback(gcs));
        }
        let shared = Arc::new(Mutex::new(Shared::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let mut ends = Vec::new();
        let mut addrs = BTreeMap::new();
        for (id, sys) in uavs {
            let sock = Ingress::new(vec![gcs])?;
            addrs.insert(id.clone(), sock.local_addr()?);
            lock(&shared).uavs.insert(id.clone(), Mirror::default());
            ends.push((id.clone(), *sys, sock, Link::new(*sys, 1, None, 0)));
        }
        let thread = {
            let (shared, stop) = (shared.clone(), stop.clone());
            std::thread::Builder::new()
                .name("ground-view".into())
                .spawn(move || serve(ends, gcs, &shared, &stop))?
        };
        Ok(GroundView {
            shared,
            stop,
            thread: Some(thread),
            addrs,
        })
    }

    /// Each UAV's ground channel address (where its frames come from).
    pub fn addrs(&self) -> &BTreeMap<String, SocketAddr> {
        &self.addrs
    }

    /// The UAV's latest telemetry, streamed until the next.
    pub fn telemetry(&self, vehicle: &str, frames: Vec<MavMessage>) {
        if let Some(m) = lock(&self.shared).uavs.get_mut(vehicle) {
            m.telemetry = frames;
        }
    }

    /// Frames sent once (a capture's or an abort's STATUSTEXT).
    pub fn event(&self, vehicle: &str, frame: MavMessage) {
        if let Some(m) = lock(&self.shared).uavs.get_mut(vehicle) {
            m.events.push(frame);
        }
    }

    /// The plan the UAV's autopilot accepted (`opaque`: its MISSION_COUNT `opaque_id`).
    pub fn mission(&self, vehicle: &str, opaque: u32, items: Vec<MISSION_ITEM_INT_DATA>) {
        if let Some(m) = lock(&self.shared).uavs.get_mut(vehicle) {
            m.opaque = opaque;
            m.mission = items;
        }
    }

    pub fn traffic(&self) -> GroundTraffic {
        lock(&self.shared).traffic.clone()
    }
}

impl Drop for GroundView {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

type End = (String, u8, Ingress, Link);

fn serve(mut ends: Vec<End>, gcs: SocketAddr, shared: &Mutex<Shared>, stop: &AtomicBool) {
    let mut streamed: Option<Instant> = None;
    while !stop.load(Ordering::Relaxed) {
        if streamed.is_none_or(|t| t.elapsed() >= STREAM) {
            streamed = Some(Instant::now());
            for (id, _, sock, link) in ends.iter_mut() {
                let frames = {
                    let mut s = lock(shared);
                    let Some(m) = s.uavs.get_mut(id.as_str()) else {
                        continue;
                    };
                    let mut f = m.telemetry.clone();
                    f.append(&mut m.events);
                    f
                };
                send(sock, link, &frames, gcs, shared);
            }
        }
        for (id, _, sock, link) in ends.iter_mut() {
            // A socket error ends nothing: the channel is best-effort and the next pass
            // tries again (the node's links do not depend on it).
            while let Ok(Some((datagram, from))) = sock.poll(POLL) {
                let mut answers = Vec::new();
                for r in link.decode(&datagram) {
                    let mut s = lock(shared);
                    match r {
                        Ok((h, m)) => {
                            let mirror = s.uavs.get(id.as_str()).cloned().unwrap_or_default();
                            answers.extend(answer(&mirror, &h, &m, &mut s.traffic));
                        }
                        Err(_) => s.traffic.malformed += 1,
                    }
                }
                send(sock, link, &answers, from, shared);
            }
        }
        let refused = ends.iter().map(|e| e.2.refused.datagrams).sum();
        lock(shared).traffic.refused_senders = refused;
    }
}

fn send(sock: &Ingress, link: &mut Link, frames: &[MavMessage], to: SocketAddr, s: &Mutex<Shared>) {
    if frames.is_empty() {
        return;
    }
    let bytes: Vec<u8> = frames.iter().flat_map(|m| link.encode(m)).collect();
    if sock.send_to(&bytes, to).is_ok() {
        lock(s).traffic.frames_out += frames.len() as u64;
    }
}

/// The channel's answer to one message from the ground station.
fn answer(m: &Mirror, h: &MavHeader, msg: &MavMessage, t: &mut GroundTraffic) -> Vec<MavMessage> {
    let to = (h.system_id as u8, h.component_id);
    let ack = |mission_type, result| {
        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: to.0,
            target_component: to.1,
            mavtype: result,
            mission_type,
            ..Default::default()
        })
    };
    let item = |seq: u16, mission_type| {
        if mission_type != MavMissionType::MAV_MISSION_TYPE_MISSION {
            return ack(mission_type, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE);
        }
        match m.mission.get(seq as usize) {
            Some(i) => MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                target_system: to.0,
                target_component: to.1,
                // The first item is the current one until the vehicle reports otherwise.
                current: u8::from(seq == 0),
                ..i.clone()
            }),
            None => ack(mission_type, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE),
        }
    };
    #[allow(deprecated)]
    match msg {
        MavMessage::MISSION_REQUEST_LIST(r) => {
            t.downloads += 1;
            // A fence or rally plan: this vehicle has none.
            let mission = r.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION;
            vec![MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                target_system: to.0,
                target_component: to.1,
                count: if mission { m.mission.len() as u16 } else { 0 },
                mission_type: r.mission_type,
                opaque_id: if mission { m.opaque } else { 0 },
            })]
        }
        MavMessage::MISSION_REQUEST_INT(r) => {
            t.downloads += 1;
            vec![item(r.seq, r.mission_type)]
        }
        // Old ground stations ask with the deprecated request; the standard answers with the
        // int item.
        MavMessage::MISSION_REQUEST(r) => {
            t.downloads += 1;
            vec![item(r.seq, r.mission_type)]
        }
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA { mission_type, .. })
        | MavMessage::MISSION_CLEAR_ALL(mavlink::dialects::common::MISSION_CLEAR_ALL_DATA {
            mission_type,
            ..
        })
        | MavMessage::MISSION_WRITE_PARTIAL_LIST(
            mavlink::dialects::common::MISSION_WRITE_PARTIAL_LIST_DATA { mission_type, .. },
        )
        | MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA { mission_type, .. }) => {
            t.refused_writes += 1;
            vec![ack(*mission_type, MavMissionResult::MAV_MISSION_DENIED)]
        }
        MavMessage::MISSION_SET_CURRENT(_) | MavMessage::MISSION_ITEM(_) => {
            t.refused_writes += 1;
            vec![ack(
                MavMissionType::MAV_MISSION_TYPE_MISSION,
                MavMissionResult::MAV_MISSION_DENIED,
            )]
        }
        MavMessage::COMMAND_LONG(c) => vec![command_ack(c.command, to, t)],
        MavMessage::COMMAND_INT(c) => vec![command_ack(c.command, to, t)],
        MavMessage::SET_MODE(_)
        | MavMessage::SET_POSITION_TARGET_GLOBAL_INT(_)
        | MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)
        | MavMessage::MANUAL_CONTROL(_)
        | MavMessage::PARAM_SET(_) => {
            t.refused_writes += 1;
            Vec::new()
        }
        _ => Vec::new(),
    }
}

/// A request for a message or a stream rate is a read this channel does not offer
/// (unsupported); any other command would act on the vehicle (denied, and counted).
// Old ground stations still send the deprecated requests; they are reads, not writes.
#[allow(deprecated)]
fn command_ack(command: MavCmd, to: (u8, u8), t: &mut GroundTraffic) -> MavMessage {
    let result = match command {
        MavCmd::MAV_CMD_REQUEST_MESSAGE
        | MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
        | MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
        | MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION => MavResult::MAV_RESULT_UNSUPPORTED,
        _ => {
            t.refused_writes += 1;
            MavResult::MAV_RESULT_DENIED
        }
    };
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command,
        result,
        target_system: to.0,
        target_component: to.1,
        ..Default::default()
    })
}
