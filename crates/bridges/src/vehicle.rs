//! The vehicle links' application layer: how a worker's instructions, recalls and track
//! updates ride on MAVLink mission items and commands, and how a vehicle's mode, availability
//! and fallbacks share HEARTBEAT's `custom_mode`; the names a task and an aborted capture
//! carry on the wire. Sans-IO like every bridge: messages in, typed values out, and back;
//! the sockets are `crates/wire`'s.
//!
//! An autopilot knows mission plans, not mission names, so on the wire a task is identified
//! by its task token alone; the vehicle's end names its task `task-<token>`.

use crate::geo::LocalFrame;
use agents::workers::{Instruction, Role};
use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavMissionType, MavModeFlag, MavState, MavType,
    HEARTBEAT_DATA, MISSION_ITEM_INT_DATA,
};
use tbcspn::Position;

/// The autopilot's component id on every UAV.
pub const AUTOPILOT_COMPONENT: u8 = 1;

/// Degrees as MAVLink's 1e-7 degree integers, saturating.
pub fn e7(x: f64) -> i32 {
    (x * 1e7).round().clamp(i32::MIN as f64, i32::MAX as f64) as i32
}

/// Seconds as whole milliseconds (`time_boot_ms`), saturating.
pub fn ms(t: f64) -> u32 {
    (t * 1000.0).round().clamp(0.0, u32::MAX as f64) as u32
}

/// A local position as MAVLink's integer latitude and longitude and float altitude.
pub fn geo(frame: &LocalFrame, p: &Position) -> (i32, i32, f32) {
    let (lat, lon, alt) = frame.to_geo(p);
    (e7(lat), e7(lon), alt as f32)
}

/// MAVLink's integer latitude and longitude and float altitude in the local frame.
pub fn local(frame: &LocalFrame, lat: i32, lon: i32, alt: f32) -> Position {
    frame.to_local(lat as f64 / 1e7, lon as f64 / 1e7, alt as f64)
}

/// The name a vehicle gives the task of a token.
pub fn task_name(token: u64) -> String {
    format!("task-{token}")
}

/// The token of a task name, if it is one.
pub fn token_of(name: &str) -> Option<u64> {
    name.strip_prefix("task-")?.parse().ok()
}

/// A vehicle mode's code in `custom_mode` bits 0–7.
pub fn mode_code(mode: &str) -> u32 {
    match mode {
        "tasked" => 1,
        "fallback_loiter" => 2,
        "return" => 3,
        "cut" => 4,
        "landed" => 5,
        _ => 0,
    }
}

/// An aborted capture's reason as one word on the wire (a STATUSTEXT holds 50 characters),
/// and back.
pub fn abort_code(reason: &str) -> &'static str {
    if reason.contains("Remote ID") {
        "rid"
    } else {
        "gate"
    }
}

/// The reason an abort code stands for.
pub fn abort_reason(code: &str) -> String {
    match code {
        "rid" => "held: a cooperative Remote ID broadcaster by the locked object".into(),
        _ => "held: more than one small UAV inside the lock gate".into(),
    }
}

/// The mode in `custom_mode` bits 0–7 (unknown codes read as idle).
pub fn mode_name(code: u32) -> &'static str {
    match code & 0xff {
        1 => "tasked",
        2 => "fallback_loiter",
        3 => "return",
        4 => "cut",
        5 => "landed",
        _ => "idle",
    }
}

/// An instruction as mission items for system `sys`: intercept = DO_CHANGE_SPEED +
/// NAV_WAYPOINT; shadow = DO_SET_ROI_LOCATION + NAV_WAYPOINT (param2 standoff, param3 height
/// offset); observe = DO_SET_ROI_LOCATION + NAV_LOITER_UNLIM (param3 radius = standoff);
/// navigate and track update = NAV_WAYPOINT; return = NAV_RETURN_TO_LAUNCH.
pub fn items(frame: &LocalFrame, sys: u8, i: &Instruction) -> Vec<MISSION_ITEM_INT_DATA> {
    let item = |command, p: Option<&Position>, params: [f32; 4]| {
        let (x, y, z) = p.map_or((0, 0, 0.0), |p| geo(frame, p));
        MISSION_ITEM_INT_DATA {
            command,
            frame: MavFrame::MAV_FRAME_GLOBAL,
            x,
            y,
            z,
            param1: params[0],
            param2: params[1],
            param3: params[2],
            param4: params[3],
            target_system: sys,
            target_component: AUTOPILOT_COMPONENT,
            autocontinue: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            ..Default::default()
        }
    };
    let mut v = match i {
        Instruction::Intercept { at, speed_mps, .. } => vec![
            item(
                MavCmd::MAV_CMD_DO_CHANGE_SPEED,
                None,
                [1.0, *speed_mps as f32, -1.0, 0.0],
            ),
            item(MavCmd::MAV_CMD_NAV_WAYPOINT, Some(at), [0.0; 4]),
        ],
        Instruction::Shadow {
            at,
            standoff_m,
            offset_m,
            ..
        } => vec![
            item(MavCmd::MAV_CMD_DO_SET_ROI_LOCATION, Some(at), [0.0; 4]),
            item(
                MavCmd::MAV_CMD_NAV_WAYPOINT,
                Some(at),
                [0.0, *standoff_m as f32, *offset_m as f32, 0.0],
            ),
        ],
        Instruction::Observe { at, standoff_m, .. } => vec![
            item(MavCmd::MAV_CMD_DO_SET_ROI_LOCATION, Some(at), [0.0; 4]),
            item(
                MavCmd::MAV_CMD_NAV_LOITER_UNLIM,
                Some(at),
                [0.0, 0.0, *standoff_m as f32, 0.0],
            ),
        ],
        Instruction::Navigate { goal } => {
            vec![item(MavCmd::MAV_CMD_NAV_WAYPOINT, Some(goal), [0.0; 4])]
        }
        Instruction::TrackUpdate { at, .. } => {
            vec![item(MavCmd::MAV_CMD_NAV_WAYPOINT, Some(at), [0.0; 4])]
        }
        Instruction::ReturnToBase => {
            vec![item(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, None, [0.0; 4])]
        }
    };
    for (k, it) in v.iter_mut().enumerate() {
        it.seq = k as u16;
        it.current = u8::from(k == 0);
    }
    v
}

/// The vehicle's reading of a received mission: its role and instruction (the worker's
/// translation is one-to-one, so the items say which). `None` for a plan that is not one of
/// [`items`]'s.
pub fn instruction(
    frame: &LocalFrame,
    target: &str,
    items: &[MISSION_ITEM_INT_DATA],
) -> Option<(Role, Instruction)> {
    let at = |i: &MISSION_ITEM_INT_DATA| local(frame, i.x, i.y, i.z);
    let target = target.to_string();
    let cmds: Vec<MavCmd> = items.iter().map(|i| i.command).collect();
    use MavCmd::*;
    match cmds.as_slice() {
        [MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_NAV_WAYPOINT] => Some((
            Role::Intercept,
            Instruction::Intercept {
                target,
                at: at(&items[1]),
                speed_mps: items[0].param2 as f64,
            },
        )),
        [MAV_CMD_DO_SET_ROI_LOCATION, MAV_CMD_NAV_WAYPOINT] => Some((
            Role::EoShadow,
            Instruction::Shadow {
                target,
                at: at(&items[1]),
                standoff_m: items[1].param2 as f64,
                offset_m: items[1].param3 as f64,
            },
        )),
        [MAV_CMD_DO_SET_ROI_LOCATION, MAV_CMD_NAV_LOITER_UNLIM] => Some((
            Role::Observe,
            Instruction::Observe {
                target,
                at: at(&items[1]),
                standoff_m: items[1].param3 as f64,
            },
        )),
        [MAV_CMD_NAV_WAYPOINT] => Some((
            Role::ShorelineObserve,
            Instruction::Navigate {
                goal: at(&items[0]),
            },
        )),
        [MAV_CMD_NAV_RETURN_TO_LAUNCH] => Some((Role::Intercept, Instruction::ReturnToBase)),
        _ => None,
    }
}

/// HEARTBEAT's `custom_mode` (autopilot-specific by the standard): the mode in bits 0–7,
/// availability in bit 8, the fallback count in bits 9–15 (saturating at 127), and in bits
/// 16–31 the mode again in PX4's layout (main mode, sub mode), because ground software reads
/// it there: MAVSDK decodes `custom_mode` as PX4's for every autopilot but ArduPilot, so a
/// stock ground station shows our UAVs' flight modes only if the upper half is PX4's. Our own
/// fields sit in the half PX4 leaves reserved.
pub fn pack_custom_mode(mode: &str, available: bool, fallbacks: u32) -> u32 {
    let (main, sub) = px4_mode(mode);
    mode_code(mode)
        | (u32::from(available) << 8)
        | (fallbacks.min(0x7f) << 9)
        | (main << 16)
        | (sub << 24)
}

/// A mode as PX4's (main, sub) mode: idle = AUTO.READY, tasked = AUTO.MISSION, fallback
/// loiter = AUTO.LOITER, return = AUTO.RTL, landed by the board = AUTO.LAND. A cut has no
/// flight mode (0, 0: ground software shows "unknown"); the heartbeat's `system_status`
/// says FLIGHT_TERMINATION instead.
pub fn px4_mode(mode: &str) -> (u32, u32) {
    const AUTO: u32 = 4;
    match mode {
        "tasked" => (AUTO, 4),
        "fallback_loiter" => (AUTO, 3),
        "return" => (AUTO, 5),
        "landed" => (AUTO, 6),
        "cut" => (0, 0),
        _ => (AUTO, 1),
    }
}

/// [`pack_custom_mode`] read back: mode, availability, fallbacks (our half only).
pub fn unpack_custom_mode(c: u32) -> (&'static str, bool, u32) {
    (mode_name(c), c & 0x100 != 0, (c >> 9) & 0x7f)
}

/// The node's heartbeat as a ground control station sends it: MAV_TYPE_GCS, no autopilot,
/// and no mode flags (a GCS is not armed and has no custom mode; the `mavlink` crate's
/// default for `base_mode` is SAFETY_ARMED, so it is set here).
pub fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// What the node says to a UGV on its ROS 2 `command` topic (`std_msgs/String`, one JSON
/// object): `{"msg": "heartbeat" | "recall" | "track" | "task", "issued": s, ...}`. A
/// navigate task's goal goes separately as `geometry_msgs/PoseStamped` on `goal_pose`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "msg", rename_all = "snake_case", deny_unknown_fields)]
pub enum UgvCommand {
    Heartbeat {
        issued: f64,
    },
    Recall {
        issued: f64,
        task: u64,
    },
    /// A track update for the UGV's current task (`task`, when it has one).
    Track {
        issued: f64,
        task: Option<u64>,
        at: [f64; 3],
        measured: f64,
    },
    /// A task: its token, the role's name, and `navigate` (the goal follows on `goal_pose`)
    /// or `return`.
    Task {
        issued: f64,
        task: u64,
        role: String,
        instruction: String,
        /// A navigate task's goal, the same as the `goal_pose` sent with it (which a stock
        /// ROS 2 navigation stack reads; the UGV takes only a goal_pose equal to this one).
        goal: Option<[f64; 3]>,
    },
}

/// What a UGV reports on its ROS 2 `status` topic, once a second (its position goes as
/// `nav_msgs/Odometry` on `odom`): mode, availability, battery (0–1), fallbacks, the task it
/// holds, and `[task, object]` once it captured, `[task, reason code]` once it aborted.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UgvStatus {
    /// Its position, the same as the `odom` sample sent with it (the node takes only an
    /// odometry sample equal to this one).
    pub pos: [f64; 3],
    pub mode: String,
    pub available: bool,
    pub battery: f64,
    pub fallbacks: u32,
    pub task: Option<u64>,
    pub captured: Option<(String, String)>,
    pub aborted: Option<(String, String)>,
}

impl UgvCommand {
    pub fn line(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
    /// A command line read back; a line that is not one is an error naming why.
    pub fn read(text: &str) -> Result<UgvCommand, String> {
        serde_json::from_str(text).map_err(|e| e.to_string())
    }
}

impl UgvStatus {
    pub fn line(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
    /// A status line read back; a line that is not one is an error naming why.
    pub fn read(text: &str) -> Result<UgvStatus, String> {
        serde_json::from_str(text).map_err(|e| e.to_string())
    }
}

/// Why a sealed line was refused.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SealError {
    /// Not a sealed line at all (any other text on the topic).
    NotSealed(String),
    /// Sealed, but not with this link's key, or not in this direction.
    BadMac,
    /// A sequence number at or below one already accepted: a replay.
    Replayed { seq: u64, last: u64 },
}

impl std::fmt::Display for SealError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SealError::NotSealed(why) => write!(f, "not a sealed line: {why}"),
            SealError::BadMac => write!(f, "its MAC does not verify under the link's key"),
            SealError::Replayed { seq, last } => {
                write!(f, "sequence {seq} replayed (already at {last})")
            }
        }
    }
}

#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Sealed {
    seq: u64,
    body: String,
    mac: String,
}

/// One end of a UGV link's JSON topics, sealed as MAVLink signing seals the UAVs' frames:
/// every line goes out as `{"seq", "body", "mac"}` with a keyed BLAKE3 MAC (the link's
/// 32-byte key) over the link's session, its direction, sequence number and body, and a line
/// is read only when its MAC verifies and its sequence number is above the last one
/// accepted. DDS lets any process on the domain publish on the topic; this is what tells the
/// link's far end from such a process. The session (agreed by both ends when the link is
/// opened) keeps another link under the same key — another run, a recording of an earlier
/// one — from being read here: its sequence numbers start again at 1.
#[derive(Clone, Debug)]
pub struct LinkSeal {
    key: [u8; 32],
    session: [u8; 16],
    /// What this end sends as (`"node"` or `"ugv"`); it reads the other direction.
    side: &'static str,
    sent: u64,
    seen: u64,
}

impl LinkSeal {
    pub fn new(key: [u8; 32], session: [u8; 16], side: &'static str) -> LinkSeal {
        LinkSeal {
            key,
            session,
            side,
            sent: 0,
            seen: 0,
        }
    }

    fn mac(&self, from: &str, seq: u64, body: &str) -> String {
        let mut h = blake3::Hasher::new_keyed(&self.key);
        h.update(&self.session);
        h.update(from.as_bytes());
        h.update(&[0]);
        h.update(&seq.to_be_bytes());
        h.update(body.as_bytes());
        hex::encode(h.finalize().as_bytes())
    }

    /// `line` sealed for the far end.
    pub fn seal(&mut self, line: &str) -> String {
        self.sent += 1;
        let s = Sealed {
            seq: self.sent,
            body: line.to_string(),
            mac: self.mac(self.side, self.sent, line),
        };
        serde_json::to_string(&s).unwrap_or_default()
    }

    /// A sealed line opened and read as `T` by `read` (a command or a status line), the
    /// refusal said in words either way.
    pub fn open_as<T>(
        &mut self,
        text: &str,
        read: fn(&str) -> Result<T, String>,
    ) -> Result<T, String> {
        let body = self.open(text).map_err(|e| e.to_string())?;
        read(&body).map_err(|e| format!("sealed, but {e}"))
    }

    /// The body of a line the far end sealed; anything else refused, typed.
    pub fn open(&mut self, text: &str) -> Result<String, SealError> {
        let s: Sealed =
            serde_json::from_str(text).map_err(|e| SealError::NotSealed(e.to_string()))?;
        let from = if self.side == "node" { "ugv" } else { "node" };
        let want = self.mac(from, s.seq, &s.body);
        // Both are lowercase hex of the same length when genuine; compare every byte.
        let same = want.len() == s.mac.len()
            && want
                .bytes()
                .zip(s.mac.bytes())
                .fold(0u8, |acc, (a, b)| acc | (a ^ b))
                == 0;
        if !same {
            return Err(SealError::BadMac);
        }
        if s.seq <= self.seen {
            return Err(SealError::Replayed {
                seq: s.seq,
                last: self.seen,
            });
        }
        self.seen = s.seq;
        Ok(s.body)
    }
}
