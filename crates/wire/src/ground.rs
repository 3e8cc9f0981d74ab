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
    /// Every event queued so far (a run has a handful).
    told: Vec<MavMessage>,
    opaque: u32,
    mission: Vec<MISSION_ITEM_INT_DATA>,
}

#[derive(Debug, Default)]
struct Shared {
    uavs: BTreeMap<String, Mirror>,
    traffic: GroundTraffic,
    /// Datagrams refused for their sender, per UAV's socket.
    refused: BTreeMap<String, u32>,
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
        // The channel's sockets are IPv4 loopback: an IPv6 station could not be reached, and
        // port 0 is no station at all.
        if !gcs.is_ipv4() || !gcs.ip().is_loopback() || gcs.port() == 0 {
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
            ends.push(End {
                id: id.clone(),
                sock,
                link: Link::new(*sys, 1, None, 0),
                downloads: BTreeMap::new(),
            });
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

    /// Frames sent once (a capture's or an abort's STATUSTEXT): the vehicle repeats them in
    /// every status until its next task, so that a lost report does not lose them; a ground
    /// station is told each once.
    pub fn event(&self, vehicle: &str, frame: MavMessage) {
        if let Some(m) = lock(&self.shared).uavs.get_mut(vehicle) {
            if !m.told.contains(&frame) {
                m.told.push(frame.clone());
                m.events.push(frame);
            }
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
        let s = lock(&self.shared);
        GroundTraffic {
            refused_senders: s.refused.values().sum(),
            ..s.traffic.clone()
        }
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

/// One UAV's end of the channel, with the plan each ground station is downloading.
struct End {
    id: String,
    sock: Ingress,
    link: Link,
    /// Per requester (system, component): the plan as it was when the download began, so a
    /// download is one plan even if the autopilot accepts another meanwhile.
    downloads: BTreeMap<(u8, u8), (u32, Vec<MISSION_ITEM_INT_DATA>)>,
}

/// Datagrams read from one UAV's socket per pass: a station (or a process sharing its port)
/// that sends without pause cannot hold the thread on one socket, starve the others or keep
/// it from stopping.
const PER_PASS: usize = 32;
/// The largest datagram the channel sends: answers to a datagram of many requests go out in
/// several.
const DATAGRAM_MAX: usize = 1400;

fn serve(mut ends: Vec<End>, gcs: SocketAddr, shared: &Mutex<Shared>, stop: &AtomicBool) {
    let mut streamed: Option<Instant> = None;
    while !stop.load(Ordering::Relaxed) {
        if streamed.is_none_or(|t| t.elapsed() >= STREAM) {
            streamed = Some(Instant::now());
            for e in ends.iter_mut() {
                let frames: Vec<(MavMessage, bool)> = {
                    let mut s = lock(shared);
                    let Some(m) = s.uavs.get_mut(e.id.as_str()) else {
                        continue;
                    };
                    let mut f = m.telemetry.clone();
                    f.append(&mut m.events);
                    f.into_iter().map(|m| (m, false)).collect()
                };
                send(&e.sock, &mut e.link, &frames, gcs, shared);
            }
        }
        for e in ends.iter_mut() {
            // A socket error ends nothing: the channel is best-effort and the next pass
            // tries again (the node's links do not depend on it).
            for _ in 0..PER_PASS {
                if stop.load(Ordering::Relaxed) {
                    return;
                }
                let Ok(Some((datagram, from))) = e.sock.poll(POLL) else {
                    break;
                };
                let mut answers = Vec::new();
                {
                    // One lock per datagram, and the mirror read in place (a flood of
                    // many-frame datagrams must not copy the plan for every frame).
                    let mut guard = lock(shared);
                    let Shared { uavs, traffic, .. } = &mut *guard;
                    let Some(mirror) = uavs.get(e.id.as_str()) else {
                        continue;
                    };
                    for r in e.link.decode(&datagram) {
                        match r {
                            Ok((h, m)) => {
                                answers.extend(answer(mirror, &mut e.downloads, &h, &m, traffic))
                            }
                            Err(_) => traffic.malformed += 1,
                        }
                    }
                }
                send(&e.sock, &mut e.link, &answers, from, shared);
            }
            // Counted as each socket is read, so a count is current however long a pass takes.
            let refused = e.sock.refused.datagrams;
            lock(shared).refused.insert(e.id.clone(), refused);
        }
    }
}
/// Sends `frames` to `to` in datagrams of at most [`DATAGRAM_MAX`] octets, counting what was
/// sent: frames, and among them answers to download requests (flagged `true`).
fn send(
    sock: &Ingress,
    link: &mut Link,
    frames: &[(MavMessage, bool)],
    to: SocketAddr,
    s: &Mutex<Shared>,
) {
    let mut bytes = Vec::new();
    let (mut n, mut answered) = (0u64, 0u64);
    let flush = |bytes: &mut Vec<u8>, n: &mut u64, answered: &mut u64| {
        if !bytes.is_empty() && sock.send_to(bytes, to).is_ok() {
            let mut s = lock(s);
            s.traffic.frames_out += *n;
            s.traffic.downloads += *answered;
        }
        bytes.clear();
        (*n, *answered) = (0, 0);
    };
    for (m, download) in frames {
        let frame = link.encode(m);
        if bytes.len() + frame.len() > DATAGRAM_MAX {
            flush(&mut bytes, &mut n, &mut answered);
        }
        bytes.extend_from_slice(&frame);
        n += 1;
        answered += u64::from(*download);
    }
    flush(&mut bytes, &mut n, &mut answered);
}

/// The channel's answer to one message from the ground station, each frame flagged when it
/// answers a download request. The channel is closed-world: what it serves is the mission
/// download; heartbeats and other courtesies of a station are ignored; everything else is a
/// write (an upload, a clear, a command, a mode change, a setpoint, manual control, a
/// parameter, a home position, signing set-up, a file or log operation, or anything this
/// list does not know) and is refused and counted.
fn answer(
    m: &Mirror,
    downloads: &mut BTreeMap<(u8, u8), (u32, Vec<MISSION_ITEM_INT_DATA>)>,
    h: &MavHeader,
    msg: &MavMessage,
    t: &mut GroundTraffic,
) -> Vec<(MavMessage, bool)> {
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
    let mut item = |seq: u16, mission_type| {
        if mission_type != MavMissionType::MAV_MISSION_TYPE_MISSION {
            return ack(mission_type, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE);
        }
        // Items asked for without a list request are served from the plan as it is now,
        // which then stands for the rest of that download.
        let (_, plan) = downloads
            .entry(to)
            .or_insert_with(|| (m.opaque, m.mission.clone()));
        match plan.get(seq as usize) {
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
            // A fence or rally plan: this vehicle has none.
            let mission = r.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION;
            let (opaque, count) = if mission {
                downloads.insert(to, (m.opaque, m.mission.clone()));
                (m.opaque, m.mission.len() as u16)
            } else {
                (0, 0)
            };
            vec![(
                MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                    target_system: to.0,
                    target_component: to.1,
                    count,
                    mission_type: r.mission_type,
                    opaque_id: opaque,
                }),
                true,
            )]
        }
        MavMessage::MISSION_REQUEST_INT(r) => vec![(item(r.seq, r.mission_type), true)],
        // Old ground stations ask with the deprecated request; the standard answers with the
        // int item.
        MavMessage::MISSION_REQUEST(r) => vec![(item(r.seq, r.mission_type), true)],
        // The station's end of a download.
        MavMessage::MISSION_ACK(_) => {
            downloads.remove(&to);
            Vec::new()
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
            vec![(
                ack(*mission_type, MavMissionResult::MAV_MISSION_DENIED),
                false,
            )]
        }
        MavMessage::MISSION_SET_CURRENT(_) | MavMessage::MISSION_ITEM(_) => {
            t.refused_writes += 1;
            vec![(
                ack(
                    MavMissionType::MAV_MISSION_TYPE_MISSION,
                    MavMissionResult::MAV_MISSION_DENIED,
                ),
                false,
            )]
        }
        MavMessage::COMMAND_LONG(c) => vec![(command_ack(c.command, to, t), false)],
        MavMessage::COMMAND_INT(c) => vec![(command_ack(c.command, to, t), false)],
        // A station's courtesies and reads this channel does not offer: nothing to refuse.
        MavMessage::HEARTBEAT(_)
        | MavMessage::TIMESYNC(_)
        | MavMessage::PING(_)
        | MavMessage::SYSTEM_TIME(_)
        | MavMessage::PARAM_REQUEST_LIST(_)
        | MavMessage::PARAM_REQUEST_READ(_)
        | MavMessage::PARAM_EXT_REQUEST_LIST(_)
        | MavMessage::PARAM_EXT_REQUEST_READ(_)
        | MavMessage::REQUEST_DATA_STREAM(_)
        | MavMessage::LOG_REQUEST_LIST(_)
        | MavMessage::LOG_REQUEST_DATA(_)
        | MavMessage::LOG_REQUEST_END(_) => Vec::new(),
        _ => {
            t.refused_writes += 1;
            Vec::new()
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{
        MavCmd, MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA, RC_CHANNELS_OVERRIDE_DATA,
        SET_ATTITUDE_TARGET_DATA,
    };
    use std::net::UdpSocket;

    fn plan(cmd: MavCmd, n: usize) -> Vec<MISSION_ITEM_INT_DATA> {
        (0..n)
            .map(|i| MISSION_ITEM_INT_DATA {
                seq: i as u16,
                command: cmd,
                x: i as i32,
                ..Default::default()
            })
            .collect()
    }

    const STATION: MavHeader = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };

    /// A download is the plan as it was when the station asked for the list, even if the
    /// autopilot accepts another one halfway (found by an outside review: 2 of 62 downloads
    /// mixed two plans).
    #[test]
    fn a_download_is_one_plan_even_if_another_is_accepted_meanwhile() {
        let mut downloads = BTreeMap::new();
        let mut t = GroundTraffic::default();
        let mut m = Mirror {
            opaque: 7,
            mission: plan(MavCmd::MAV_CMD_NAV_WAYPOINT, 2),
            ..Mirror::default()
        };
        let list = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA::default());
        let a = answer(&m, &mut downloads, &STATION, &list, &mut t);
        assert!(
            matches!(&a[0].0, MavMessage::MISSION_COUNT(c) if c.count == 2 && c.opaque_id == 7)
        );
        m.opaque = 8;
        m.mission = plan(MavCmd::MAV_CMD_NAV_LOITER_UNLIM, 2);
        let second = MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq: 1,
            ..Default::default()
        });
        let a = answer(&m, &mut downloads, &STATION, &second, &mut t);
        assert!(
            matches!(&a[0].0, MavMessage::MISSION_ITEM_INT(i) if i.command == MavCmd::MAV_CMD_NAV_WAYPOINT && i.seq == 1),
            "{a:?}"
        );
        // The station's acknowledgement ends the download; the next one is of the new plan.
        let ack = MavMessage::MISSION_ACK(MISSION_ACK_DATA::default());
        answer(&m, &mut downloads, &STATION, &ack, &mut t);
        let a = answer(&m, &mut downloads, &STATION, &list, &mut t);
        assert!(matches!(&a[0].0, MavMessage::MISSION_COUNT(c) if c.opaque_id == 8));
    }

    /// Writes the channel has no name for are refused and counted too: it is closed-world
    /// (an outside review found RC_CHANNELS_OVERRIDE and SET_ATTITUDE_TARGET, among others,
    /// dropped without a count).
    #[test]
    fn every_write_is_counted_named_or_not() {
        let mut t = GroundTraffic::default();
        let mut downloads = BTreeMap::new();
        let m = Mirror::default();
        for msg in [
            MavMessage::RC_CHANNELS_OVERRIDE(RC_CHANNELS_OVERRIDE_DATA::default()),
            MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA::default()),
            MavMessage::HEARTBEAT(Default::default()),
        ] {
            assert!(answer(&m, &mut downloads, &STATION, &msg, &mut t).is_empty());
        }
        assert_eq!(
            t.refused_writes, 2,
            "the heartbeat is a courtesy, not a write"
        );
    }

    /// A station (or a process sharing its port) that never pauses neither holds the
    /// channel's thread on one UAV nor keeps the view from closing: the other UAV's telemetry
    /// still arrives, and dropping the view returns while the flood goes on (an outside
    /// review held a run 19 s past its end this way).
    #[test]
    fn a_flood_from_the_station_blinds_nothing_and_closes_nothing() {
        let station = UdpSocket::bind("127.0.0.1:0").expect("bind");
        let gcs = station.local_addr().expect("addr");
        let view =
            GroundView::open(&[("uav-1".into(), 1), ("uav-2".into(), 2)], gcs).expect("view");
        view.telemetry("uav-2", vec![MavMessage::HEARTBEAT(Default::default())]);
        let target = view.addrs()["uav-1"];
        let flooding = Arc::new(AtomicBool::new(true));
        let ended = Arc::new(AtomicBool::new(false));
        let flooder = {
            let (sock, flooding, ended) = (
                station.try_clone().expect("clone"),
                flooding.clone(),
                ended.clone(),
            );
            std::thread::spawn(move || {
                let mut link = Link::new(255, 190, None, 0);
                let hb = link.encode(&MavMessage::HEARTBEAT(Default::default()));
                let mut sent = 0u64;
                // Bounded, so that a failing test ends.
                let end = Instant::now() + Duration::from_secs(20);
                while flooding.load(Ordering::Relaxed) && Instant::now() < end {
                    let _ = sock.send_to(&hb, target);
                    sent += 1;
                }
                ended.store(true, Ordering::Relaxed);
                sent
            })
        };
        station
            .set_read_timeout(Some(Duration::from_secs(5)))
            .expect("timeout");
        let uav2 = view.addrs()["uav-2"];
        let mut buf = [0u8; 2048];
        let heard = (0..1000).any(|_| {
            station
                .recv_from(&mut buf)
                .is_ok_and(|(_, from)| from == uav2)
        });
        assert!(
            heard,
            "uav-2's telemetry reached the station during the flood"
        );
        drop(view);
        let still = !ended.load(Ordering::Relaxed);
        flooding.store(false, Ordering::Relaxed);
        let sent = flooder.join().expect("flooder");
        assert!(
            still,
            "the view closed while the flood went on ({sent} datagrams)"
        );
    }
}
