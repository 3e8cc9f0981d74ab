//! MAVLink 2 to and from the UAVs, with the `mavlink` crate's `common` dialect: worker
//! commands become mission uploads, guided targets and commands; telemetry becomes
//! vehicle-state tokens. Signing is on by default (a 32-byte key per link).
//!
//! The crate drops frames that fail signature verification without a word; this link
//! verifies every frame itself, so each rejection is counted and returned as a typed error.

use mavlink::dialects::common::{
    MavCmd, MavFrame, MavMessage, MavMissionResult, MavMissionType, MavModeFlag,
    PositionTargetTypemask, COMMAND_LONG_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA,
    SET_POSITION_TARGET_GLOBAL_INT_DATA,
};
use mavlink::{
    MAVLinkMessageRaw, MavHeader, MavlinkReader, MavlinkVersion, Message, SigningConfig,
    SigningData,
};
use serde::Serialize;

/// Why an incoming frame was refused.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "refused")]
pub enum Rejection {
    /// Signed, but not with this link's key (or replayed: an old timestamp).
    BadSignature { system: u8, msgid: u32 },
    /// Unsigned (or MAVLink 1) on a link that requires signatures.
    Unsigned { system: u8, msgid: u32 },
    /// Not a frame of the dialect (bad CRC, unknown message, short payload).
    Malformed { why: String },
}

/// What a link has seen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct LinkStats {
    pub accepted: u64,
    pub bad_signature: u64,
    pub unsigned: u64,
    pub malformed: u64,
}

/// One MAVLink link: our system and component ids, its sequence counter, its signing.
pub struct Link {
    system: u8,
    component: u8,
    sequence: u8,
    signing: Option<SigningData>,
    pub stats: LinkStats,
}

impl std::fmt::Debug for Link {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Link")
            .field("system", &self.system)
            .field("signed", &self.signing.is_some())
            .field("stats", &self.stats)
            .finish()
    }
}

impl Link {
    /// A signed link (`key`: the shared 32-byte secret), or an unsigned one with `None`.
    pub fn new(system: u8, component: u8, key: Option<[u8; 32]>, link_id: u8) -> Link {
        Link {
            system,
            component,
            sequence: 0,
            signing: key
                .map(|k| SigningData::from_config(SigningConfig::new(k, link_id, true, false))),
            stats: LinkStats::default(),
        }
    }

    /// One MAVLink 2 frame carrying `msg`, signed if the link is.
    pub fn encode(&mut self, msg: &MavMessage) -> Vec<u8> {
        let header = MavHeader {
            system_id: self.system as u32,
            component_id: self.component,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let mut out = Vec::with_capacity(64);
        // Writing into a Vec cannot fail.
        let _ = mavlink::write_v2_msg_signed(&mut out, header, msg, self.signing.as_ref());
        out
    }

    /// Every frame in a datagram: accepted messages, and typed refusals (counted). The
    /// framing is checked here first ([`frames`]): `mavlink`'s reader skips a frame with a
    /// bad CRC or length without a word, so such a frame would be neither counted nor
    /// returned.
    pub fn decode(&mut self, datagram: &[u8]) -> Vec<Result<(MavHeader, MavMessage), Rejection>> {
        let mut out = Vec::new();
        for frame in frames(datagram) {
            let frame = match frame {
                Ok(f) => f,
                Err(e) => {
                    self.stats.malformed += 1;
                    out.push(Err(e));
                    continue;
                }
            };
            let mut reader = MavlinkReader::new(frame);
            match reader.read_any_raw_message_signed::<MavMessage>(None) {
                Ok(raw) => out.push(self.accept(&raw)),
                Err(e) => {
                    self.stats.malformed += 1;
                    out.push(Err(Rejection::Malformed { why: e.to_string() }));
                }
            }
        }
        out
    }

    fn accept(&mut self, raw: &MAVLinkMessageRaw) -> Result<(MavHeader, MavMessage), Rejection> {
        let (system, msgid) = (raw.system_id(), raw.message_id());
        let system = system as u8;
        match (raw, &self.signing) {
            (MAVLinkMessageRaw::V2(v2), Some(s)) if !s.verify_signature(v2) => {
                let signed = v2.incompatibility_flags() & mavlink::consts::v2::IFLAG_SIGNED != 0;
                return Err(if signed {
                    self.stats.bad_signature += 1;
                    Rejection::BadSignature { system, msgid }
                } else {
                    self.stats.unsigned += 1;
                    Rejection::Unsigned { system, msgid }
                });
            }
            (MAVLinkMessageRaw::V1(_), Some(_)) => {
                self.stats.unsigned += 1;
                return Err(Rejection::Unsigned { system, msgid });
            }
            _ => {}
        }
        let version = match raw {
            MAVLinkMessageRaw::V1(_) => MavlinkVersion::V1,
            MAVLinkMessageRaw::V2(_) => MavlinkVersion::V2,
        };
        match MavMessage::parse(version, msgid, raw.payload()) {
            Ok(m) => {
                self.stats.accepted += 1;
                Ok((
                    MavHeader {
                        system_id: system as u32,
                        component_id: raw.component_id(),
                        sequence: raw.sequence(),
                    },
                    m,
                ))
            }
            Err(e) => {
                self.stats.malformed += 1;
                Err(Rejection::Malformed { why: e.to_string() })
            }
        }
    }
}

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;

/// Splits a datagram into MAVLink frames by their own framing: each whole frame whose CRC
/// (with its message's CRC_EXTRA) matches, or a refusal — bytes outside any frame, a frame
/// cut short by the end of the datagram, a message id the dialect does not define, a CRC
/// that does not match. After a refusal the split resumes at the next start byte, as a
/// MAVLink parser does, so one bad frame does not hide the good ones after it.
pub fn frames(datagram: &[u8]) -> Vec<Result<&[u8], Rejection>> {
    let bad = |why: String| Err(Rejection::Malformed { why });
    let mut out = Vec::new();
    let mut p = 0;
    while p < datagram.len() {
        let stx = datagram[p];
        if stx != STX_V1 && stx != STX_V2 {
            let skip = datagram[p..]
                .iter()
                .position(|b| *b == STX_V1 || *b == STX_V2)
                .unwrap_or(datagram.len() - p);
            out.push(bad(format!("{skip} bytes outside any frame at byte {p}")));
            p += skip;
            continue;
        }
        let (header, msgid, signed) = if stx == STX_V2 {
            let Some(h) = datagram.get(p..p + 10) else {
                out.push(bad(format!("a MAVLink 2 header cut short at byte {p}")));
                break;
            };
            (
                10,
                u32::from_le_bytes([h[7], h[8], h[9], 0]),
                h[2] & 0x01 != 0,
            )
        } else {
            let Some(h) = datagram.get(p..p + 6) else {
                out.push(bad(format!("a MAVLink 1 header cut short at byte {p}")));
                break;
            };
            (6, u32::from(h[5]), false)
        };
        let len = datagram[p + 1] as usize;
        let total = header + len + 2 + if signed { 13 } else { 0 };
        let Some(frame) = datagram.get(p..p + total) else {
            out.push(bad(format!(
                "a frame of {total} bytes cut short at byte {p} ({} left)",
                datagram.len() - p
            )));
            break;
        };
        if MavMessage::default_message_from_id(msgid).is_none() {
            out.push(bad(format!(
                "message id {msgid} is not in the dialect (byte {p})"
            )));
            p += total;
            continue;
        }
        let crc = mavlink::calculate_crc(&frame[1..header + len], MavMessage::extra_crc(msgid));
        let sent = u16::from_le_bytes([frame[header + len], frame[header + len + 1]]);
        if crc != sent {
            out.push(bad(format!(
                "bad CRC on message id {msgid} at byte {p}: {sent:#06x}, not {crc:#06x}"
            )));
            // The length may be the corrupted part: resume at the next start byte, the
            // bytes before it belonging to this refused frame.
            p += 1 + datagram[p + 1..]
                .iter()
                .position(|b| *b == STX_V1 || *b == STX_V2)
                .unwrap_or(datagram.len() - p - 1);
            continue;
        }
        out.push(Ok(frame));
        p += total;
    }
    out
}

/// A point in WGS-84: degrees, metres above home.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Geo {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

fn e7(x: f64) -> i32 {
    (x * 1e7).round().clamp(i32::MIN as f64, i32::MAX as f64) as i32
}

/// A worker's waypoints as mission items (relative-altitude frame, NAV_WAYPOINT).
pub fn mission_items(target: (u8, u8), waypoints: &[Geo]) -> Vec<MISSION_ITEM_INT_DATA> {
    waypoints
        .iter()
        .enumerate()
        .map(|(i, w)| MISSION_ITEM_INT_DATA {
            seq: i as u16,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            x: e7(w.lat_deg),
            y: e7(w.lon_deg),
            z: w.alt_m as f32,
            target_system: target.0,
            target_component: target.1,
            current: u8::from(i == 0),
            autocontinue: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            ..Default::default()
        })
        .collect()
}

/// A guided target: fly to this position now (position only; velocity, acceleration and
/// yaw ignored).
pub fn guided(target: (u8, u8), at: Geo) -> MavMessage {
    let ignore = PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VX_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VY_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VZ_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AX_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AY_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AZ_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;
    MavMessage::SET_POSITION_TARGET_GLOBAL_INT(SET_POSITION_TARGET_GLOBAL_INT_DATA {
        lat_int: e7(at.lat_deg),
        lon_int: e7(at.lon_deg),
        alt: at.alt_m as f32,
        type_mask: ignore,
        target_system: target.0,
        target_component: target.1,
        coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        ..Default::default()
    })
}

/// Vehicle commands a worker sends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command {
    Arm,
    Disarm,
    Land,
    ReturnToLaunch,
    /// Set a custom flight mode (autopilot-specific number).
    Mode(u32),
}

/// The same commands as COMMAND_INT (frame global, relative altitude; no position given).
pub fn command_int(target: (u8, u8), c: Command) -> MavMessage {
    let MavMessage::COMMAND_LONG(l) = command(target, c) else {
        return command(target, c);
    };
    MavMessage::COMMAND_INT(mavlink::dialects::common::COMMAND_INT_DATA {
        command: l.command,
        param1: l.param1,
        param2: l.param2,
        target_system: l.target_system,
        target_component: l.target_component,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        ..Default::default()
    })
}

pub fn command(target: (u8, u8), c: Command) -> MavMessage {
    let (command, p1, p2) = match c {
        Command::Arm => (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
        Command::Disarm => (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 0.0),
        Command::Land => (MavCmd::MAV_CMD_NAV_LAND, 0.0, 0.0),
        Command::ReturnToLaunch => (MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0, 0.0),
        Command::Mode(m) => (
            MavCmd::MAV_CMD_DO_SET_MODE,
            MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32,
            m as f32,
        ),
    };
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command,
        param1: p1,
        param2: p2,
        target_system: target.0,
        target_component: target.1,
        ..Default::default()
    })
}

/// The MISSION_COUNT / MISSION_REQUEST_INT / MISSION_ITEM_INT / MISSION_ACK handshake, as a
/// sans-IO state machine: feed it what the vehicle says, send what it answers.
#[derive(Clone, Debug, PartialEq)]
pub struct MissionUpload {
    target: (u8, u8),
    items: Vec<MISSION_ITEM_INT_DATA>,
    pub state: UploadState,
}

#[derive(Clone, Debug, PartialEq)]
pub enum UploadState {
    Idle,
    /// MISSION_COUNT sent; `sent` items requested and answered so far.
    Uploading {
        sent: u16,
    },
    /// The vehicle acknowledged: accepted, or refused with its reason.
    Done {
        result: MavMissionResult,
    },
}

impl MissionUpload {
    pub fn new(target: (u8, u8), items: Vec<MISSION_ITEM_INT_DATA>) -> MissionUpload {
        MissionUpload {
            target,
            items,
            state: UploadState::Idle,
        }
    }

    pub fn start(&mut self) -> MavMessage {
        self.state = UploadState::Uploading { sent: 0 };
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: self.items.len() as u16,
            target_system: self.target.0,
            target_component: self.target.1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            ..Default::default()
        })
    }

    /// The answer to a vehicle's message, if it is part of this upload.
    pub fn on(&mut self, msg: &MavMessage) -> Option<MavMessage> {
        let UploadState::Uploading { sent } = self.state else {
            return None;
        };
        match msg {
            MavMessage::MISSION_REQUEST_INT(r) => {
                let item = self.items.get(r.seq as usize)?.clone();
                self.state = UploadState::Uploading {
                    sent: sent.max(r.seq + 1),
                };
                Some(MavMessage::MISSION_ITEM_INT(item))
            }
            // Old autopilots ask with the deprecated float request; the answer is still the
            // int item, as the standard says.
            #[allow(deprecated)]
            MavMessage::MISSION_REQUEST(r) => {
                let item = self.items.get(r.seq as usize)?.clone();
                self.state = UploadState::Uploading {
                    sent: sent.max(r.seq + 1),
                };
                Some(MavMessage::MISSION_ITEM_INT(item))
            }
            MavMessage::MISSION_ACK(a) => {
                self.state = UploadState::Done { result: a.mavtype };
                None
            }
            _ => None,
        }
    }
}

/// What the node knows of a vehicle from its telemetry.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct VehicleState {
    pub system: u8,
    pub position: Option<Geo>,
    /// North, east, down velocity (m/s).
    pub velocity_ned: Option<(f64, f64, f64)>,
    pub heading_deg: Option<f64>,
    pub battery_pct: Option<i8>,
    pub voltage_v: Option<f64>,
    pub armed: Option<bool>,
    /// The last COMMAND_ACK: command id and result code.
    pub last_ack: Option<(u32, u32)>,
    pub mission_result: Option<u32>,
}

impl VehicleState {
    /// Folds one telemetry message into the state; returns whether it changed anything.
    pub fn apply(&mut self, h: &MavHeader, m: &MavMessage) -> bool {
        self.system = h.system_id as u8;
        match m {
            MavMessage::GLOBAL_POSITION_INT(p) => {
                self.position = Some(Geo {
                    lat_deg: p.lat as f64 / 1e7,
                    lon_deg: p.lon as f64 / 1e7,
                    alt_m: p.relative_alt as f64 / 1000.0,
                });
                self.velocity_ned = Some((
                    p.vx as f64 / 100.0,
                    p.vy as f64 / 100.0,
                    p.vz as f64 / 100.0,
                ));
                self.heading_deg = (p.hdg != u16::MAX).then(|| p.hdg as f64 / 100.0);
            }
            MavMessage::SYS_STATUS(s) => {
                self.battery_pct = (s.battery_remaining >= 0).then_some(s.battery_remaining);
                self.voltage_v =
                    (s.voltage_battery != u16::MAX).then(|| s.voltage_battery as f64 / 1000.0);
            }
            // Autopilots that keep SYS_STATUS for sensors report the battery here (MAVSDK's
            // telemetry server does): remaining −1 and a first cell of UINT16_MAX are
            // "unknown", as in SYS_STATUS.
            MavMessage::BATTERY_STATUS(b) => {
                self.battery_pct = (b.battery_remaining >= 0).then_some(b.battery_remaining);
                self.voltage_v = (b.voltages[0] != u16::MAX).then(|| b.voltages[0] as f64 / 1000.0);
            }
            MavMessage::HEARTBEAT(hb) => {
                self.armed = Some(
                    hb.base_mode
                        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
                )
            }
            MavMessage::COMMAND_ACK(a) => self.last_ack = Some((a.command as u32, a.result as u32)),
            MavMessage::MISSION_ACK(a) => self.mission_result = Some(a.mavtype as u32),
            _ => return false,
        }
        true
    }

    /// The state as a `VehicleState` token on `vehicle/state` (for the record and the net).
    pub fn token(&self, vehicle: &str, t: tbcspn::Time) -> tbcspn::TokenDraft {
        use std::sync::Arc;
        use tbcspn::Value;
        let mut fields: Vec<(Arc<str>, Value)> = vec![(Arc::from("vehicle"), Value::str(vehicle))];
        if let Some(p) = self.position {
            fields.push((Arc::from("lat_deg"), Value::Float(p.lat_deg)));
            fields.push((Arc::from("lon_deg"), Value::Float(p.lon_deg)));
            fields.push((Arc::from("alt_m"), Value::Float(p.alt_m)));
        }
        if let Some(b) = self.battery_pct {
            fields.push((Arc::from("battery_pct"), Value::Int(b as i64)));
        }
        if let Some(a) = self.armed {
            fields.push((Arc::from("armed"), Value::Bool(a)));
        }
        tbcspn::TokenDraft {
            head: tbcspn::TokenHead::new(
                "VehicleState",
                vec![tbcspn::Topic::new("vehicle/state")],
                &format!("mavlink/{}", self.system),
            ),
            confidence: 1.0,
            t,
            ttl: tbcspn::Span::from_secs_f64(5.0).unwrap_or(tbcspn::Span(5_000_000)),
            payload: tbcspn::Payload::new(fields),
        }
    }
}
