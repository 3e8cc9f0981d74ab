//! The simulator's vehicle links on the wire: every message between the coordination node
//! and a vehicle (heartbeats, task instructions, track updates, recalls; status reports
//! back) is encoded, crosses 127.0.0.1, and is decoded at the far end before the far end acts
//! on it. UAVs speak signed MAVLink 2 over UDP; UGVs speak ROS 2 over DDS.
//!
//! **What a vehicle knows.** An autopilot knows mission plans, not mission names, so on the
//! wire a task is identified by its task token alone (MISSION_COUNT's `opaque_id`, echoed in
//! MISSION_CURRENT's `mission_id`). The vehicle's end names its task `task-<token>`; the
//! node's end, which sent the task, maps that back to the mission and target. Track updates
//! carry no target name either: they refer to the vehicle's current task, and one for any
//! other target (which the vehicle would ignore) goes out as a heartbeat, which is what it
//! amounts to.
//!
//! **MAVLink mapping** (`bridges::vehicle` holds it, with its property tests; this module
//! only moves the messages. Node: system 255, component 190; UAV *i*: system *i*+1,
//! component 1).
//! Each node message leads with SYSTEM_TIME (`time_boot_ms` = issue time), so the vehicle
//! reads the issue time it uses to ignore pre-fallback instructions off the wire.
//! - heartbeat → HEARTBEAT (MAV_TYPE_GCS);
//! - instruction → the MISSION_COUNT / MISSION_REQUEST_INT / MISSION_ITEM_INT / MISSION_ACK
//!   handshake, items by instruction: intercept = DO_CHANGE_SPEED + NAV_WAYPOINT; shadow =
//!   DO_SET_ROI_LOCATION + NAV_WAYPOINT (param2 standoff, param3 height offset); observe =
//!   DO_SET_ROI_LOCATION + NAV_LOITER_UNLIM (param3 radius = standoff); navigate =
//!   NAV_WAYPOINT; return = NAV_RETURN_TO_LAUNCH. A UAV's role follows from its instruction
//!   (the worker's translation is one-to-one);
//! - track update → SET_POSITION_TARGET_GLOBAL_INT (`time_boot_ms` = measurement time);
//! - recall → COMMAND_LONG NAV_RETURN_TO_LAUNCH (param1/param2: the recalled task's token in
//!   two 24-bit halves), answered by COMMAND_ACK.
//!
//! Status, once a second, in one datagram: HEARTBEAT whose `custom_mode` (autopilot-specific
//! by the standard) holds our mode in bits 0–7 (0 idle, 1 tasked, 2 fallback loiter,
//! 3 return, 4 cut and 5 landed by its safety board), availability in bit 8, the fallback count in
//! bits 9–15, and the mode in PX4's layout in bits 16–31 (what ground software reads);
//! GLOBAL_POSITION_INT; SYS_STATUS (`battery_remaining`, whole percent: the node sees the
//! battery to 1 %); MISSION_CURRENT (`mission_id` = task token, 0 for none); STATUSTEXT
//! `captured task-<token> <object>` after a capture, and `aborted task-<token> gate|rid` after
//! the terminal-phase governance gave one up (two drones in the lock gate, or a Remote ID
//! broadcaster by the locked object), in every status until the next task, as the vehicle's
//! report repeats them (one lost report does not lose them).
//!
//! **ROS 2 mapping** (`/gswarm/<ugv>/...`, loopback DDS): the goal of a navigate
//! instruction as `geometry_msgs/PoseStamped` on `goal_pose` (stamp = issue time); position
//! as `nav_msgs/Odometry` on `odom`; everything else as JSON in `std_msgs/String` on
//! `command` (`{"msg":"heartbeat"|"recall"|"track"|"task", "issued":s, ...}`) and `status`
//! (`{"mode", "available", "battery", "fallbacks", "task", "captured", "aborted"}`).

use crate::ground::{GroundTraffic, GroundView};
use crate::ingress::Ingress;
use crate::FRAME;
use agents::workers::{Instruction, Role, VehicleKind, VehicleStatus};
use bridges::mavlink::{Link, MissionUpload, UploadState};
use bridges::vehicle::{
    abort_code, abort_reason, gcs_heartbeat, geo, instruction, items, local, ms, pack_custom_mode,
    task_name, token_of, unpack_custom_mode, LinkSeal, UgvCommand, UgvStatus, AUTOPILOT_COMPONENT,
};
use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavMessage, MavMissionResult, MavMissionType, MavModeFlag, MavResult,
    MavSeverity, MavState, MavSysStatusSensor, MavSysStatusSensorExtended, MavType,
    COMMAND_ACK_DATA, COMMAND_LONG_DATA, GLOBAL_POSITION_INT_DATA, HEARTBEAT_DATA,
    MISSION_ACK_DATA, MISSION_CURRENT_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA,
    STATUSTEXT_DATA, SYSTEM_TIME_DATA, SYS_STATUS_DATA,
};
use serde::Serialize;
use sim::fleet::{Msg, Report};
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::time::{Duration, Instant};
use tbcspn::Position;

const NODE: (u8, u8) = (255, 190);
/// How long a DDS sample may take to arrive before the message counts as lost.
const DDS_TIMEOUT: Duration = Duration::from_secs(10);

/// What crossed the vehicle links.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct VehicleTraffic {
    /// MAVLink frames the node sent and the UAVs accepted.
    pub mavlink_out: u32,
    /// MAVLink frames the UAVs sent and the node accepted.
    pub mavlink_in: u32,
    pub mission_uploads: u32,
    pub mission_items: u32,
    pub position_targets: u32,
    pub recalls: u32,
    /// ROS 2 samples each way.
    pub ros2_out: u32,
    pub ros2_in: u32,
    pub bytes: usize,
    /// Frames refused by a signature check or malformed (counted: the crate drops them).
    pub refused: u32,
    /// Datagrams refused for their sender (not the link's far end).
    pub refused_senders: u32,
    /// DDS samples refused on the UGVs' topics: unsealed, wrongly sealed, replayed, or not
    /// the goal or odometry a sealed line names.
    pub refused_samples: u32,
    /// Messages that did not arrive or did not decode into what was sent.
    pub lost: u32,
}

/// What the node sent a vehicle for a task token.
#[derive(Clone, Debug)]
struct Sent {
    mission_id: String,
    target: String,
    role: Role,
}

/// A UAV's autopilot end: its socket, its signed MAVLink endpoint, and what it has read.
struct Autopilot {
    sys: u8,
    sock: Ingress,
    link: Link,
    /// The issue time of the node's latest message (its SYSTEM_TIME).
    issued_ms: u32,
    /// The mission being uploaded: its task token and the items received so far.
    upload: Option<(u32, u16, Vec<MISSION_ITEM_INT_DATA>)>,
}

struct Ugv {
    id: String,
    bridge: ugvlink::UgvLink,
    end: ugvlink::UgvEndpoint,
    /// The node's end of the JSON topics' seal (seals commands, opens statuses) and the
    /// UGV's (seals statuses, opens commands).
    node_seal: LinkSeal,
    ugv_seal: LinkSeal,
}

/// The node's ends of all vehicle links and the vehicles' ends, on loopback.
pub struct VehicleWire {
    domain: u16,
    gcs: Ingress,
    node: Link,
    uavs: BTreeMap<String, Autopilot>,
    ugvs: BTreeMap<String, Ugv>,
    sent: BTreeMap<u64, Sent>,
    /// The latest task token the node sent each vehicle.
    current: BTreeMap<String, u64>,
    /// The links' shared key: MAVLink signing, and the UGV topics' seal.
    key: [u8; 32],
    /// DDS refusals not yet reported.
    dds_notices: Vec<String>,
    /// The UAVs' read-only channels to a ground station, once [`VehicleWire::show_to`].
    ground: Option<GroundView>,
    pub traffic: VehicleTraffic,
}

impl std::fmt::Debug for VehicleWire {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VehicleWire")
            .field("traffic", &self.traffic)
            .finish()
    }
}

/// A UAV's once-a-second telemetry: HEARTBEAT, GLOBAL_POSITION_INT, SYS_STATUS and
/// MISSION_CURRENT. What the simulated vehicle does not know is sent as the common dialect's
/// "unknown": heading UINT16_MAX, battery voltage UINT16_MAX and current −1, no onboard
/// sensors claimed (the `mavlink` crate's default for a bitmask is its first flag, not
/// none, so every mask is set here).
fn telemetry(r: &Report) -> Option<Vec<MavMessage>> {
    let token = r.mission_id.as_deref().and_then(token_of).unwrap_or(0);
    let custom_mode = pack_custom_mode(r.mode, r.status.available, r.fallbacks);
    let (lat, lon, alt) = geo(&FRAME, &r.status.pos);
    Some(vec![
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
            // A vehicle its board cut or landed is disarmed; a cut is a flight termination.
            base_mode: if matches!(r.mode, "cut" | "landed") {
                MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            } else {
                MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                    | MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
            },
            system_status: if r.mode == "cut" {
                MavState::MAV_STATE_FLIGHT_TERMINATION
            } else {
                MavState::MAV_STATE_ACTIVE
            },
            mavlink_version: 3,
        }),
        MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            lat,
            lon,
            alt: (alt * 1000.0) as i32,
            relative_alt: (alt * 1000.0) as i32,
            hdg: u16::MAX,
            ..Default::default()
        }),
        MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            battery_remaining: (r.status.battery * 100.0).round().clamp(0.0, 100.0) as i8,
            voltage_battery: u16::MAX,
            current_battery: -1,
            onboard_control_sensors_present: MavSysStatusSensor::empty(),
            onboard_control_sensors_enabled: MavSysStatusSensor::empty(),
            onboard_control_sensors_health: MavSysStatusSensor::empty(),
            onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
            onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
            onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
            ..Default::default()
        }),
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            mission_id: u32::try_from(token).ok()?,
            ..Default::default()
        }),
    ])
}

impl VehicleWire {
    /// Links for a fleet: UAVs on MAVLink signed with `key`, UGVs on ROS 2 in DDS domain
    /// `domain` (tests use distinct domains so that runs do not meet).
    pub fn new(
        fleet: &[(String, VehicleKind)],
        domain: u16,
        key: [u8; 32],
    ) -> Result<VehicleWire, crate::WireError> {
        let mut w = VehicleWire {
            domain,
            gcs: Ingress::new(Vec::new())?,
            node: Link::new(NODE.0, NODE.1, Some(key), 0),
            uavs: BTreeMap::new(),
            ugvs: BTreeMap::new(),
            sent: BTreeMap::new(),
            current: BTreeMap::new(),
            key,
            dds_notices: Vec::new(),
            ground: None,
            traffic: VehicleTraffic::default(),
        };
        for (id, kind) in fleet {
            match kind {
                VehicleKind::Uav => {
                    let sys = u8::try_from(w.uavs.len() + 1)
                        .ok()
                        .filter(|s| *s < NODE.0)
                        .ok_or_else(|| crate::WireError::Codec("more than 254 UAVs".into()))?;
                    let sock = Ingress::new(vec![w.gcs.local_addr()?])?;
                    w.gcs.accept(sock.local_addr()?);
                    w.uavs.insert(
                        id.clone(),
                        Autopilot {
                            sys,
                            sock,
                            link: Link::new(sys, AUTOPILOT_COMPONENT, Some(key), 0),
                            issued_ms: 0,
                            upload: None,
                        },
                    );
                }
                VehicleKind::Ugv => {
                    let ugv = w.open_ugv(id)?;
                    w.ugvs.insert(id.clone(), ugv);
                }
            }
        }
        Ok(w)
    }

    /// Shows every UAV to the ground station at `gcs` (loopback) on a second, read-only
    /// MAVLink channel per autopilot ([`GroundView`]): telemetry, and the accepted plan for
    /// download. Returns each UAV's channel address.
    pub fn show_to(
        &mut self,
        gcs: SocketAddr,
    ) -> Result<BTreeMap<String, SocketAddr>, crate::WireError> {
        let uavs: Vec<(String, u8)> = self
            .uavs
            .iter()
            .map(|(id, ap)| (id.clone(), ap.sys))
            .collect();
        let view = GroundView::open(&uavs, gcs)?;
        let addrs = view.addrs().clone();
        self.ground = Some(view);
        Ok(addrs)
    }

    /// What the ground channels carried, if they are open.
    pub fn ground_traffic(&self) -> Option<GroundTraffic> {
        self.ground.as_ref().map(GroundView::traffic)
    }

    /// Opens a UGV's two ends and waits until DDS has matched every topic both ways, so
    /// that no real message is published into an unmatched writer and lost.
    fn open_ugv(&self, id: &str) -> Result<Ugv, crate::WireError> {
        let name = id.replace('-', "_");
        let session = session_id(id);
        let dds = |e: ugvlink::LinkError| crate::WireError::Codec(e.to_string());
        let ugv = Ugv {
            id: id.to_string(),
            bridge: ugvlink::UgvLink::loopback(self.domain, &name).map_err(dds)?,
            end: ugvlink::UgvEndpoint::loopback(self.domain, &name).map_err(dds)?,
            node_seal: LinkSeal::new(self.key, session, "node"),
            ugv_seal: LinkSeal::new(self.key, session, "ugv"),
        };
        let deadline = Instant::now() + DDS_TIMEOUT * 3;
        let (mut command, mut goal, mut status, mut odom) = (false, false, false, false);
        while !(command && goal && status && odom) {
            if Instant::now() > deadline {
                return Err(crate::WireError::Undelivered {
                    vehicle: id.to_string(),
                    over: "ROS 2 (discovery)",
                });
            }
            let probe = r#"{"msg":"probe"}"#;
            if !command {
                ugv.bridge.send_command(probe).map_err(dds)?;
            }
            if !goal {
                ugv.bridge
                    .send_goal("probe", 0.0, 0.0, ugvlink::Time::default())
                    .map_err(dds)?;
            }
            if !status {
                ugv.end.report_status(probe).map_err(dds)?;
            }
            if !odom {
                ugv.end
                    .report(ugvlink::Odometry {
                        child_frame_id: "probe".into(),
                        ..Default::default()
                    })
                    .map_err(dds)?;
            }
            std::thread::sleep(Duration::from_millis(50));
            command |= !ugv.end.commands().is_empty();
            goal |= !ugv.end.goals().is_empty();
            status |= !ugv.bridge.statuses().is_empty();
            odom |= !ugv.bridge.odometry().is_empty();
        }
        // Late probes still in flight are drained here, not read as messages.
        std::thread::sleep(Duration::from_millis(100));
        let _ = (
            ugv.end.commands(),
            ugv.end.goals(),
            ugv.bridge.statuses(),
            ugv.bridge.odometry(),
        );
        Ok(ugv)
    }

    /// A node → vehicle message across its link: the issue time and message as the
    /// vehicle's end read them.
    pub fn command(&mut self, vehicle: &str, issued: f64, msg: Msg) -> Option<(f64, Msg)> {
        // A track update for anything but the vehicle's current task is ignored by the
        // vehicle; on the wire it is what it amounts to, a sign of life.
        let msg = match msg {
            Msg::Track { ref target, .. }
                if self
                    .current
                    .get(vehicle)
                    .and_then(|k| self.sent.get(k))
                    .is_none_or(|s| s.target != *target) =>
            {
                Msg::Heartbeat
            }
            m => m,
        };
        if let Msg::Instruct {
            task_token,
            mission_id,
            role,
            instruction,
        } = &msg
        {
            let target = match instruction {
                Instruction::Intercept { target, .. }
                | Instruction::Shadow { target, .. }
                | Instruction::Observe { target, .. } => target.clone(),
                _ => String::new(),
            };
            self.sent.insert(
                *task_token,
                Sent {
                    mission_id: mission_id.clone(),
                    target,
                    role: *role,
                },
            );
            self.current.insert(vehicle.to_string(), *task_token);
        }
        let got = if self.uavs.contains_key(vehicle) {
            self.uav_command(vehicle, issued, &msg)
        } else if self.ugvs.contains_key(vehicle) {
            self.ugv_command(vehicle, issued, &msg)
        } else {
            None
        };
        if got.is_none() {
            self.traffic.lost += 1;
        }
        got
    }

    /// A vehicle → node status report across its link, as the node's end read it.
    pub fn status(&mut self, report: Report) -> Option<Report> {
        let id = report.status.id.clone();
        let got = if self.uavs.contains_key(&id) {
            self.uav_status(&id, &report)
        } else if self.ugvs.contains_key(&id) {
            self.ugv_status(&id, &report)
        } else {
            None
        };
        if got.is_none() {
            self.traffic.lost += 1;
        }
        got
    }

    /// Datagrams refused for their sender since the last call, one line each.
    pub fn notices(&mut self) -> Vec<(&'static str, String)> {
        let mut out: Vec<(&'static str, String)> = std::mem::take(&mut self.dds_notices)
            .into_iter()
            .map(|l| ("ingress", l))
            .collect();
        out.extend(
            self.gcs
                .refused
                .take_new("node's MAVLink link")
                .into_iter()
                .map(|l| ("ingress", l)),
        );
        let mut refused = self.gcs.refused.datagrams;
        for (id, ap) in self.uavs.iter_mut() {
            out.extend(
                ap.sock
                    .refused
                    .take_new(&format!("{id}'s MAVLink link"))
                    .into_iter()
                    .map(|l| ("ingress", l)),
            );
            refused += ap.sock.refused.datagrams;
        }
        self.traffic.refused_senders = refused;
        out
    }

    /// The MAVLink ends' addresses: the node's, then each UAV's autopilot's.
    pub fn link_addrs(&self) -> std::io::Result<Vec<SocketAddr>> {
        let mut out = vec![self.gcs.local_addr()?];
        for ap in self.uavs.values() {
            out.push(ap.sock.local_addr()?);
        }
        Ok(out)
    }

    /// Node → autopilot: one datagram, read and decoded on the autopilot's socket.
    fn uplink(&mut self, vehicle: &str, msgs: &[MavMessage]) -> Option<Vec<MavMessage>> {
        let ap = self.uavs.get_mut(vehicle)?;
        let bytes: Vec<u8> = msgs.iter().flat_map(|m| self.node.encode(m)).collect();
        ap.sock.drain().ok()?;
        self.gcs.send_to(&bytes, ap.sock.local_addr().ok()?).ok()?;
        let got = ap.sock.next_from(self.gcs.local_addr().ok()?).ok()?;
        self.traffic.bytes += got.len();
        let mut out = Vec::new();
        for r in ap.link.decode(&got) {
            match r {
                Ok((h, m)) if h.system_id == NODE.0 as u32 => {
                    self.traffic.mavlink_out += 1;
                    out.push(m);
                }
                Ok(_) => {}
                Err(_) => self.traffic.refused += 1,
            }
        }
        Some(out)
    }

    /// Autopilot → node: one datagram, read and decoded on the node's socket.
    fn downlink(&mut self, vehicle: &str, msgs: &[MavMessage]) -> Option<Vec<MavMessage>> {
        let ap = self.uavs.get_mut(vehicle)?;
        let bytes: Vec<u8> = msgs.iter().flat_map(|m| ap.link.encode(m)).collect();
        self.gcs.drain().ok()?;
        ap.sock.send_to(&bytes, self.gcs.local_addr().ok()?).ok()?;
        let got = self.gcs.next_from(ap.sock.local_addr().ok()?).ok()?;
        self.traffic.bytes += got.len();
        let mut out = Vec::new();
        for r in self.node.decode(&got) {
            match r {
                Ok((h, m)) if h.system_id == ap.sys as u32 => {
                    self.traffic.mavlink_in += 1;
                    out.push(m);
                }
                Ok(_) => {}
                Err(_) => self.traffic.refused += 1,
            }
        }
        Some(out)
    }

    fn uav_command(&mut self, vehicle: &str, issued: f64, msg: &Msg) -> Option<(f64, Msg)> {
        let sys = self.uavs.get(vehicle)?.sys;
        let time = MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
            time_unix_usec: 0,
            time_boot_ms: ms(issued),
        });
        let body = match msg {
            Msg::Heartbeat => gcs_heartbeat(),
            Msg::Recall { task_token } => MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                command: MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
                target_system: sys,
                target_component: AUTOPILOT_COMPONENT,
                // The standard's parameters are empty for RTL; ours name the task recalled,
                // in two 24-bit halves (an f32 holds 24 bits exactly).
                param1: (*task_token & 0xff_ffff) as f32,
                param2: ((*task_token >> 24) & 0xff_ffff) as f32,
                ..Default::default()
            }),
            Msg::Track { at, measured_s, .. } => {
                // The worker's guided target, stamped with the measurement time.
                let (lat_deg, lon_deg, alt_m) = FRAME.to_geo(at);
                let mut m = bridges::mavlink::guided(
                    (sys, AUTOPILOT_COMPONENT),
                    bridges::mavlink::Geo {
                        lat_deg,
                        lon_deg,
                        alt_m,
                    },
                );
                if let MavMessage::SET_POSITION_TARGET_GLOBAL_INT(d) = &mut m {
                    d.time_boot_ms = ms(*measured_s);
                }
                m
            }
            Msg::Instruct {
                task_token,
                instruction,
                ..
            } => {
                let upload =
                    MissionUpload::new((sys, AUTOPILOT_COMPONENT), items(&FRAME, sys, instruction));
                return self.upload(vehicle, *task_token, upload, time);
            }
        };
        let got = self.uplink(vehicle, &[time, body])?;
        self.autopilot_reads(vehicle, got)
    }

    /// What the autopilot makes of the frames it read (outside a mission upload).
    fn autopilot_reads(&mut self, vehicle: &str, got: Vec<MavMessage>) -> Option<(f64, Msg)> {
        let mut out = None;
        for m in got {
            let ap = self.uavs.get_mut(vehicle)?;
            match m {
                MavMessage::SYSTEM_TIME(t) => ap.issued_ms = t.time_boot_ms,
                MavMessage::HEARTBEAT(_) => out = Some(Msg::Heartbeat),
                MavMessage::COMMAND_LONG(c)
                    if c.command == MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH =>
                {
                    let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                        command: c.command,
                        result: MavResult::MAV_RESULT_ACCEPTED,
                        target_system: NODE.0,
                        target_component: NODE.1,
                        ..Default::default()
                    });
                    let acked = self.downlink(vehicle, &[ack])?;
                    if !acked
                        .iter()
                        .any(|m| matches!(m, MavMessage::COMMAND_ACK(_)))
                    {
                        return None;
                    }
                    self.traffic.recalls += 1;
                    out = Some(Msg::Recall {
                        task_token: (c.param1 as u64) | ((c.param2 as u64) << 24),
                    });
                }
                MavMessage::SET_POSITION_TARGET_GLOBAL_INT(p) => {
                    let token = *self.current.get(vehicle)?;
                    self.traffic.position_targets += 1;
                    out = Some(Msg::Track {
                        target: task_name(token),
                        at: local(&FRAME, p.lat_int, p.lon_int, p.alt),
                        measured_s: p.time_boot_ms as f64 / 1000.0,
                    });
                }
                _ => {}
            }
        }
        let issued = self.uavs.get(vehicle)?.issued_ms as f64 / 1000.0;
        out.map(|m| (issued, m))
    }

    /// The mission handshake, driven to its end: the node's upload state machine on one
    /// side, the autopilot's requests and acknowledgement on the other.
    fn upload(
        &mut self,
        vehicle: &str,
        token: u64,
        mut upload: MissionUpload,
        time: MavMessage,
    ) -> Option<(f64, Msg)> {
        let mut count = upload.start();
        if let MavMessage::MISSION_COUNT(c) = &mut count {
            c.opaque_id = u32::try_from(token).ok()?;
        }
        let mut to_vehicle = vec![time, count];
        self.traffic.mission_uploads += 1;
        // Bounded: one round per item plus the count and the acknowledgement.
        for _ in 0..64 {
            let got = self.uplink(vehicle, &to_vehicle)?;
            let answer = self.autopilot_mission(vehicle, got)?;
            let back = self.downlink(vehicle, &[answer])?;
            to_vehicle.clear();
            for m in &back {
                if let Some(reply) = upload.on(m) {
                    self.traffic.mission_items += 1;
                    to_vehicle.push(reply);
                }
            }
            if let UploadState::Done { result } = upload.state {
                if result != MavMissionResult::MAV_MISSION_ACCEPTED {
                    return None;
                }
                let ap = self.uavs.get_mut(vehicle)?;
                let (opaque, _, items) = ap.upload.take()?;
                if let Some(g) = &self.ground {
                    g.mission(vehicle, opaque, items.clone());
                }
                let name = task_name(opaque as u64);
                let (role, instruction) = instruction(&FRAME, &name, &items)?;
                return Some((
                    ap.issued_ms as f64 / 1000.0,
                    Msg::Instruct {
                        task_token: opaque as u64,
                        mission_id: name,
                        role,
                        instruction,
                    },
                ));
            }
            if to_vehicle.is_empty() {
                return None;
            }
        }
        None
    }

    /// The autopilot's side of an upload: request the next item, or acknowledge the plan.
    fn autopilot_mission(&mut self, vehicle: &str, got: Vec<MavMessage>) -> Option<MavMessage> {
        let ap = self.uavs.get_mut(vehicle)?;
        for m in got {
            match m {
                MavMessage::SYSTEM_TIME(t) => ap.issued_ms = t.time_boot_ms,
                MavMessage::MISSION_COUNT(c) => ap.upload = Some((c.opaque_id, c.count, vec![])),
                MavMessage::MISSION_ITEM_INT(i) => {
                    if let Some((_, _, items)) = ap.upload.as_mut() {
                        if i.seq as usize == items.len() {
                            items.push(i);
                        }
                    }
                }
                _ => {}
            }
        }
        let (_, count, items) = ap.upload.as_ref()?;
        Some(if items.len() < *count as usize {
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq: items.len() as u16,
                target_system: NODE.0,
                target_component: NODE.1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            })
        } else {
            MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                target_system: NODE.0,
                target_component: NODE.1,
                mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                ..Default::default()
            })
        })
    }

    fn uav_status(&mut self, vehicle: &str, r: &Report) -> Option<Report> {
        let mut frames = telemetry(r)?;
        let streamed = frames.len();
        if let Some((task, object)) = &r.captured {
            frames.push(MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity: MavSeverity::MAV_SEVERITY_NOTICE,
                text: format!("captured {task} {object}").as_str().into(),
                ..Default::default()
            }));
        }
        if let Some((task, why)) = &r.aborted {
            frames.push(MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity: MavSeverity::MAV_SEVERITY_WARNING,
                text: format!("aborted {task} {}", abort_code(why))
                    .as_str()
                    .into(),
                ..Default::default()
            }));
        }
        if let Some(g) = &self.ground {
            g.telemetry(vehicle, frames[..streamed].to_vec());
            for e in &frames[streamed..] {
                g.event(vehicle, e.clone());
            }
        }
        let got = self.downlink(vehicle, &frames)?;
        let (mut mode, mut pos, mut battery, mut task, mut captured) = (None, None, None, 0, None);
        let mut aborted = None;
        for m in got {
            match m {
                MavMessage::HEARTBEAT(h) => mode = Some(h.custom_mode),
                MavMessage::GLOBAL_POSITION_INT(p) => {
                    pos = Some(local(&FRAME, p.lat, p.lon, p.relative_alt as f32 / 1000.0))
                }
                MavMessage::SYS_STATUS(s) => battery = Some(s.battery_remaining as f64 / 100.0),
                MavMessage::MISSION_CURRENT(c) => task = c.mission_id as u64,
                MavMessage::STATUSTEXT(s) => {
                    let text = s.text.to_str().unwrap_or_default().to_string();
                    let mut words = text.split_whitespace();
                    match words.next() {
                        Some("captured") => {
                            captured = words.next().zip(words.next()).and_then(|(t, o)| {
                                Some((self.sent.get(&token_of(t)?)?.target.clone(), o.to_string()))
                            });
                        }
                        Some("aborted") => {
                            aborted = words.next().zip(words.next()).and_then(|(t, c)| {
                                Some((
                                    self.sent.get(&token_of(t)?)?.target.clone(),
                                    abort_reason(c),
                                ))
                            });
                        }
                        _ => {}
                    }
                }
                _ => {}
            }
        }
        self.node_reads(
            vehicle,
            VehicleKind::Uav,
            mode?,
            pos?,
            battery?,
            task,
            captured,
            aborted,
        )
    }

    /// The node's reading of a status: task token → its mission and role.
    #[allow(clippy::too_many_arguments)]
    fn node_reads(
        &self,
        vehicle: &str,
        kind: VehicleKind,
        mode: u32,
        pos: Position,
        battery: f64,
        task: u64,
        captured: Option<(String, String)>,
        aborted: Option<(String, String)>,
    ) -> Option<Report> {
        let sent = self.sent.get(&task);
        let (mode, available, fallbacks) = unpack_custom_mode(mode);
        Some(Report {
            status: VehicleStatus {
                id: vehicle.to_string(),
                kind,
                pos,
                battery,
                available,
            },
            mode,
            role: sent.map(|s| s.role),
            mission_id: sent.map(|s| s.mission_id.clone()),
            fallbacks,
            captured,
            aborted,
            task_token: (task != 0).then_some(task),
        })
    }

    /// A node → UGV message as the JSON command it travels as (sealed by the caller).
    fn ugv_line(&self, vehicle: &str, issued: f64, msg: &Msg) -> UgvCommand {
        match msg {
            Msg::Heartbeat => UgvCommand::Heartbeat { issued },
            Msg::Recall { task_token } => UgvCommand::Recall {
                issued,
                task: *task_token,
            },
            Msg::Track { at, measured_s, .. } => UgvCommand::Track {
                issued,
                task: self.current.get(vehicle).copied(),
                at: [at.e_m, at.n_m, at.u_m],
                measured: *measured_s,
            },
            Msg::Instruct {
                task_token,
                role,
                instruction,
                ..
            } => UgvCommand::Task {
                issued,
                task: *task_token,
                role: role.name().to_string(),
                instruction: match instruction {
                    Instruction::Navigate { .. } => "navigate",
                    _ => "return",
                }
                .to_string(),
                goal: match instruction {
                    Instruction::Navigate { goal } => Some([goal.e_m, goal.n_m, goal.u_m]),
                    _ => None,
                },
            },
        }
    }

    fn ugv_command(&mut self, vehicle: &str, issued: f64, msg: &Msg) -> Option<(f64, Msg)> {
        let line = self.ugv_line(vehicle, issued, msg).line();
        let ugv = self.ugvs.get_mut(vehicle)?;
        ugv.bridge.send_command(&ugv.node_seal.seal(&line)).ok()?;
        if let Msg::Instruct {
            instruction: Instruction::Navigate { goal },
            ..
        } = msg
        {
            let stamp = ugvlink::Time {
                sec: issued.floor() as i32,
                nanosec: ((issued - issued.floor()) * 1e9) as u32,
            };
            ugv.bridge
                .send_goal("site", goal.e_m, goal.n_m, stamp)
                .ok()?;
        }
        self.traffic.ros2_out += 1;
        // The vehicle's end: only a line the node sealed, in sequence, is read.
        let mut refused = Vec::new();
        let (end, seal) = (&ugv.end, &mut ugv.ugv_seal);
        let body = await_accepted(
            || end.commands(),
            |text| seal.open_as(text, UgvCommand::read),
            &mut refused,
        );
        let out = match body? {
            UgvCommand::Heartbeat { issued } => (issued, Msg::Heartbeat),
            UgvCommand::Recall { issued, task } => (issued, Msg::Recall { task_token: task }),
            UgvCommand::Track {
                issued,
                task,
                at,
                measured,
            } => (
                issued,
                Msg::Track {
                    target: task_name(task?),
                    at: Position {
                        e_m: at[0],
                        n_m: at[1],
                        u_m: at[2],
                    },
                    measured_s: measured,
                },
            ),
            UgvCommand::Task {
                issued,
                task,
                role,
                instruction,
                goal,
            } => {
                let instruction = if instruction == "navigate" {
                    // Only the goal_pose the sealed task names: any other sample on the
                    // topic is someone else's.
                    let [e, n, u] = goal?;
                    let _pose = await_accepted(
                        || end.goals(),
                        |g| {
                            let p = &g.pose.position;
                            if (p.x - e).abs() < 1e-6 && (p.y - n).abs() < 1e-6 {
                                Ok(g.clone())
                            } else {
                                Err("a goal_pose the sealed task does not name".to_string())
                            }
                        },
                        &mut refused,
                    )?;
                    self.traffic.ros2_out += 1;
                    // The goal is the sealed one; the goal_pose (which carries no height) only
                    // had to agree with it.
                    Instruction::Navigate {
                        goal: Position {
                            e_m: e,
                            n_m: n,
                            u_m: u,
                        },
                    }
                } else {
                    Instruction::ReturnToBase
                };
                (
                    issued,
                    Msg::Instruct {
                        task_token: task,
                        mission_id: task_name(task),
                        role: Role::by_name(&role)?,
                        instruction,
                    },
                )
            }
        };
        self.refuse_samples(vehicle, "command", refused);
        Some(out)
    }

    /// DDS samples refused on a UGV's topics (unsealed, wrongly sealed, replayed, or not the
    /// one a sealed line names): counted, and reported as notices, one per topic and batch.
    fn refuse_samples(&mut self, vehicle: &str, topic: &str, why: Vec<String>) {
        if let Some(last) = why.last() {
            self.traffic.refused_samples = self
                .traffic
                .refused_samples
                .saturating_add(why.len() as u32);
            self.dds_notices.push(format!(
                "{vehicle}'s ROS 2 {topic} topic: {} sample(s) refused: {last}",
                why.len()
            ));
        }
    }

    fn ugv_status(&mut self, vehicle: &str, r: &Report) -> Option<Report> {
        let ugv = self.ugvs.get_mut(vehicle)?;
        let line = UgvStatus {
            pos: [r.status.pos.e_m, r.status.pos.n_m, r.status.pos.u_m],
            mode: r.mode.to_string(),
            available: r.status.available,
            battery: r.status.battery,
            fallbacks: r.fallbacks,
            task: r.mission_id.as_deref().and_then(token_of),
            captured: r.captured.clone(),
            aborted: r
                .aborted
                .as_ref()
                .map(|(t, why)| (t.clone(), abort_code(why).to_string())),
        }
        .line();
        ugv.end.report_status(&ugv.ugv_seal.seal(&line)).ok()?;
        ugv.end
            .report(ugvlink::Odometry {
                header: ugvlink::Header {
                    stamp: ugvlink::Time::default(),
                    frame_id: "site".into(),
                },
                child_frame_id: ugv.id.clone(),
                pose: ugvlink::PoseWithCovariance {
                    pose: ugvlink::Pose {
                        position: ugvlink::Point {
                            x: r.status.pos.e_m,
                            y: r.status.pos.n_m,
                            z: r.status.pos.u_m,
                        },
                        ..Default::default()
                    },
                    ..Default::default()
                },
                ..Default::default()
            })
            .ok()?;
        // The node's end: only a status the UGV sealed, in sequence, and the odometry
        // sample it names.
        let mut refused = Vec::new();
        let (bridge, seal) = (&ugv.bridge, &mut ugv.node_seal);
        let v = await_accepted(
            || bridge.statuses(),
            |text| seal.open_as(text, UgvStatus::read),
            &mut refused,
        );
        let odom = v.as_ref().and_then(|v| {
            let [e, n, u] = v.pos;
            await_accepted(
                || bridge.odometry(),
                |o| {
                    let p = &o.pose.pose.position;
                    if (p.x - e).abs() < 1e-6 && (p.y - n).abs() < 1e-6 && (p.z - u).abs() < 1e-6 {
                        Ok(o.clone())
                    } else {
                        Err("an odometry sample the sealed status does not name".to_string())
                    }
                },
                &mut refused,
            )
        });
        self.refuse_samples(vehicle, "status", refused);
        let (v, odom) = (v?, odom?);
        self.traffic.ros2_in += 2;
        let mode = pack_custom_mode(&v.mode, v.available, v.fallbacks);
        let target = |t: &str| Some(self.sent.get(&token_of(t)?)?.target.clone());
        let captured = v
            .captured
            .as_ref()
            .and_then(|(t, o)| Some((target(t)?, o.clone())));
        let aborted = v
            .aborted
            .as_ref()
            .and_then(|(t, c)| Some((target(t)?, abort_reason(c))));
        let p = odom.pose.pose.position;
        self.node_reads(
            vehicle,
            VehicleKind::Ugv,
            mode,
            Position {
                e_m: p.x,
                n_m: p.y,
                u_m: p.z,
            },
            v.battery,
            v.task.unwrap_or(0),
            captured,
            aborted,
        )
    }
}

/// A session id for a link being opened: unique to this process, this link and this moment,
/// so that no other link under the same key (another run, a recording) reads as this one.
/// It decides nothing, so runs stay a function of their seed.
fn session_id(link: &str) -> [u8; 16] {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let mut h = blake3::Hasher::new();
    h.update(&now.to_be_bytes());
    h.update(&std::process::id().to_be_bytes());
    h.update(link.as_bytes());
    let mut out = [0u8; 16];
    out.copy_from_slice(&h.finalize().as_bytes()[..16]);
    out
}

/// Waits for the first sample `accept` takes; every sample it refuses before that is noted
/// in `refused` with why. Gives up after [`DDS_TIMEOUT`], however many samples arrive.
fn await_accepted<T, R>(
    mut poll: impl FnMut() -> Vec<T>,
    mut accept: impl FnMut(&T) -> Result<R, String>,
    refused: &mut Vec<String>,
) -> Option<R> {
    let deadline = Instant::now() + DDS_TIMEOUT;
    loop {
        let mut taken = None;
        for x in poll() {
            if taken.is_some() {
                // Taken off the reader with the accepted one: not read, but counted.
                refused.push("a sample after the one accepted in its batch".to_string());
                continue;
            }
            match accept(&x) {
                Ok(r) => taken = Some(r),
                Err(why) => refused.push(why),
            }
        }
        if taken.is_some() {
            return taken;
        }
        if Instant::now() > deadline {
            return None;
        }
        std::thread::sleep(Duration::from_micros(200));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The common dialect's "unknown" where the node cannot know, and a GCS heartbeat that
    /// claims no mode: what a MAVLink peer reads off our frames is true.
    #[test]
    fn telemetry_says_unknown_where_it_does_not_know_and_the_gcs_claims_no_mode() {
        let MavMessage::HEARTBEAT(h) = gcs_heartbeat() else {
            panic!("a heartbeat")
        };
        assert!(h.base_mode.is_empty(), "{:?}", h.base_mode);
        assert_eq!((h.custom_mode, h.mavtype), (0, MavType::MAV_TYPE_GCS));
        let r = Report {
            status: VehicleStatus {
                id: "uav-1".into(),
                kind: VehicleKind::Uav,
                pos: Position {
                    e_m: 10.0,
                    n_m: 20.0,
                    u_m: 60.0,
                },
                battery: 0.8,
                available: true,
            },
            mode: "idle",
            role: None,
            mission_id: None,
            fallbacks: 0,
            captured: None,
            aborted: None,
            task_token: None,
        };
        let frames = telemetry(&r).expect("frames");
        let mut seen = 0;
        for f in &frames {
            match f {
                MavMessage::SYS_STATUS(s) => {
                    seen += 1;
                    assert_eq!((s.voltage_battery, s.current_battery), (u16::MAX, -1));
                    assert_eq!(s.battery_remaining, 80);
                    assert!(s.onboard_control_sensors_present.is_empty());
                    assert!(s.onboard_control_sensors_enabled.is_empty());
                    assert!(s.onboard_control_sensors_health.is_empty());
                    assert!(s.onboard_control_sensors_present_extended.is_empty());
                }
                MavMessage::GLOBAL_POSITION_INT(g) => {
                    seen += 1;
                    assert_eq!(g.hdg, u16::MAX);
                }
                _ => {}
            }
        }
        assert_eq!(seen, 2);
    }
}
