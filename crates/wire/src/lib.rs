//! The coastal case study on the wire: every sensor report goes through its encoder onto a
//! 127.0.0.1 UDP socket and back through its decoder before it becomes a token; every
//! command leaves as MAVLink (UAVs) or ROS 2 over DDS (the UGV) and is executed as the
//! vehicle received it. Nothing here interprets a format: this crate is the thin socket edge
//! around the `bridges` codecs and `ugvlink`.
//!
//! Formats: radar `RadarTrack` → ASTERIX CAT048; RF `RfDetection` → the documented RF
//! JSON-lines report; EO `EoDetection` → ONVIF analytics metadata (the gimbal centres its
//! target, so the camera pose's aim point is the detection's position); authorisations stay
//! on the supervisor's channel (signed tokens, checked by the gate). `UAVCommand` → MAVLink
//! SET_POSITION_TARGET_GLOBAL_INT, signed, to each UAV's autopilot endpoint, which answers
//! COMMAND_ACK; `UGVCommand` → a sealed navigate task on `/gswarm/<ugv>/command` with its
//! `geometry_msgs/PoseStamped` on `/gswarm/<ugv>/goal_pose`, accepted only if the two agree
//! (the simulator's UGV link, `vehicles::VehicleWire`). A command that does not arrive is
//! lost: counted, said in the record, not executed, and the run goes on.

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

use bridges::asterix::feed::{self, RadarEvent, RadarWatch, Record};
use bridges::asterix::{block, cat034, cat048};
use bridges::geo::LocalFrame;
use bridges::mavlink::{guided, Geo, Link};
use bridges::onvif::{self, CameraPose};
use mavlink::dialects::common::{MavCmd, MavMessage, MavResult, COMMAND_ACK_DATA};
use netspec::{parse_inputs, Call, NetFileError, NetSpec};
use scenario::{execute_dispatched, Dispatched, FaultPlan, RunOutput};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt;
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use tbcspn::{Config, Engine, Payload, Position, Time, TokenDraft, Value};

pub mod autopilot;
pub mod ground;
pub mod ingress;
pub mod vehicles;

use ingress::Ingress;

/// The case study's frame: the coordination site (radar, RF receiver) at the origin.
pub const FRAME: LocalFrame = bridges::geo::COASTAL;
/// ToD of the run's time zero (ASTERIX carries time of day).
const EPOCH_TOD_S: f64 = 36000.0;
/// Unix time of the run's time zero (ONVIF carries UTC).
const EPOCH_UNIX_S: f64 = 1_796_428_800.0; // 2026-12-04T00:00:00Z
/// The camera's configured detection confidence (ONVIF carries likelihood only).
const EO_CONFIDENCE: f64 = 0.9;
/// The shared MAVLink signing key of the case study's links (a demo key; deployments load
/// theirs).
const MAV_KEY: [u8; 32] = [0x5a; 32];

/// What crossed the wire.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Traffic {
    pub asterix_datagrams: u32,
    pub rf_report_datagrams: u32,
    pub onvif_datagrams: u32,
    pub bytes_in: usize,
    pub mavlink_frames_out: u32,
    pub mavlink_acks_in: u32,
    pub ros2_goals: u32,
    /// Datagrams refused for their sender (not the far end of the exchange).
    pub refused_datagrams: u32,
    /// Reports that did not come back from the wire (counted, recorded, dropped).
    pub lost: u32,
    /// What the vehicles received, as they received it.
    pub received: Vec<Dispatched>,
}

#[derive(Debug)]
pub enum WireError {
    Net(NetFileError),
    Io(std::io::Error),
    /// A datagram did not decode back into a report (it should always: we encoded it).
    Codec(String),
    /// A vehicle's link did not deliver within its timeout.
    Undelivered {
        vehicle: String,
        over: &'static str,
    },
    /// A peer address off the machine: every link here stays on loopback.
    NotLoopback(SocketAddr),
}

impl fmt::Display for WireError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WireError::Net(e) => write!(f, "{e}"),
            WireError::Io(e) => write!(f, "socket: {e}"),
            WireError::Codec(e) => write!(f, "codec: {e}"),
            WireError::Undelivered { vehicle, over } => {
                write!(f, "{vehicle}: nothing arrived over {over}")
            }
            WireError::NotLoopback(a) => {
                write!(
                    f,
                    "{a} is not an IPv4 loopback address with a port: links stay on this machine, on 127.0.0.1"
                )
            }
        }
    }
}

impl std::error::Error for WireError {}

/// A datagram that did not decode back into what was encoded (it always should: we encoded
/// it), as the error it is.
fn codec(e: &dyn fmt::Display) -> WireError {
    WireError::Codec(e.to_string())
}

impl From<std::io::Error> for WireError {
    fn from(e: std::io::Error) -> Self {
        WireError::Io(e)
    }
}

fn f(d: &TokenDraft, k: &str) -> Option<f64> {
    match d.payload.get(k) {
        Some(Value::Float(x)) => Some(*x),
        Some(Value::Int(x)) => Some(*x as f64),
        _ => None,
    }
}

fn s(d: &TokenDraft, k: &str) -> String {
    match d.payload.get(k) {
        Some(Value::Str(x)) => x.to_string(),
        _ => String::new(),
    }
}

fn p(d: &TokenDraft, k: &str) -> Option<Position> {
    match d.payload.get(k) {
        Some(Value::Pos(x)) => Some(*x),
        _ => None,
    }
}

/// Which sensor feed a datagram goes to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Feed {
    Radar,
    Rf,
    Eo,
}

/// Loopback sockets: one ingress per sensor feed, each accepting the sensors' side only.
struct Feeds {
    tx: UdpSocket,
    radar: Ingress,
    rf: Ingress,
    eo: Ingress,
}

impl Feeds {
    fn new() -> std::io::Result<Feeds> {
        let tx = ingress::bind()?;
        let ours = vec![tx.local_addr()?];
        Ok(Feeds {
            radar: Ingress::new(ours.clone())?,
            rf: Ingress::new(ours.clone())?,
            eo: Ingress::new(ours)?,
            tx,
        })
    }
    fn ingress(&mut self, feed: Feed) -> &mut Ingress {
        match feed {
            Feed::Radar => &mut self.radar,
            Feed::Rf => &mut self.rf,
            Feed::Eo => &mut self.eo,
        }
    }
    /// Sends one datagram to `feed` and reads it there: the report really crosses the
    /// socket, and only ours is read back (anyone else's is refused and counted).
    fn cross(
        &mut self,
        feed: Feed,
        bytes: &[u8],
        traffic: &mut Traffic,
    ) -> Result<Vec<u8>, WireError> {
        let from = self.tx.local_addr()?;
        self.ingress(feed).drain()?;
        let to = self.ingress(feed).local_addr()?;
        self.tx.send_to(bytes, to)?;
        let got = self.ingress(feed).next_from(from)?;
        traffic.bytes_in += got.len();
        Ok(got)
    }
    /// The ingress addresses, as a sender on this machine would aim at them.
    fn addrs(&self) -> std::io::Result<Vec<SocketAddr>> {
        Ok(vec![
            self.radar.local_addr()?,
            self.rf.local_addr()?,
            self.eo.local_addr()?,
        ])
    }
    fn refused(&self) -> u32 {
        [&self.radar, &self.rf, &self.eo]
            .iter()
            .map(|i| i.refused.datagrams)
            .sum()
    }
    fn take_refusals(&mut self) -> Vec<String> {
        let mut out = self.radar.refused.take_new("radar feed (ASTERIX)");
        out.extend(self.rf.refused.take_new("RF feed"));
        out.extend(self.eo.refused.take_new("EO feed (ONVIF)"));
        out
    }
}

/// A sensor token through its wire format and back.
fn over_the_wire(
    d: &TokenDraft,
    net: &tbcspn::Net,
    feeds: &mut Feeds,
    traffic: &mut Traffic,
) -> Result<Option<TokenDraft>, WireError> {
    // A report no sensor could send (one the engine refuses: a position inside the Earth, a
    // number that is not finite, a field missing or of another kind than its places take) is
    // not encoded: re-read from its wire format it came back as a plausible report (a radar
    // plot keeps only range, azimuth and altitude; a missing position became the site's
    // origin, a string `remote_id` a false one). It goes to the engine as it is and is
    // refused there, as without the wire.
    if d.check().is_err() || !net.takes(d.head.topics(), &d.payload) {
        return Ok(None);
    }
    match d.head.label() {
        "RadarTrack" => radar_over_the_wire(d, feeds, traffic),
        "RfDetection" => rf_over_the_wire(d, feeds, traffic),
        "EoDetection" => eo_over_the_wire(d, feeds, traffic),
        _ => Ok(None),
    }
}

/// A radar track as an ASTERIX CAT048 target report and back.
fn radar_over_the_wire(
    d: &TokenDraft,
    feeds: &mut Feeds,
    traffic: &mut Traffic,
) -> Result<Option<TokenDraft>, WireError> {
    let pos = p(d, "pos").unwrap_or(Position {
        e_m: 0.0,
        n_m: 0.0,
        u_m: 0.0,
    });
    let range_m = f(d, "range_m").unwrap_or(pos.e_m.hypot(pos.n_m));
    let azimuth = f(d, "azimuth_deg").unwrap_or(pos.bearing_deg());
    let track = s(d, "track_id").trim_start_matches("trk-").parse().ok();
    let r = cat048::TargetReport {
        sac: 25,
        sic: 201,
        tod_s: EPOCH_TOD_S + d.t.as_secs_f64(),
        typ: 1,
        polar: Some((range_m / 1852.0, azimuth)),
        flight_level: f(d, "altitude_m").map(|a| a / 0.3048 / 100.0),
        track_number: track,
        velocity: f(d, "speed_mps").map(|v| (v * 3600.0 / 1852.0, 0.0)),
        ..Default::default()
    };
    let datagram =
        block(48, &[cat048::encode(&r).map_err(|e| codec(&e))?]).map_err(|e| codec(&e))?;
    let got = feeds.cross(Feed::Radar, &datagram, traffic)?;
    traffic.asterix_datagrams += 1;
    let back = feed::datagram(&got)
        .plots()
        .next()
        .cloned()
        .ok_or_else(|| codec(&"no target report"))?;
    let mut tok = cat048::observation(
        &back,
        Position {
            e_m: 0.0,
            n_m: 0.0,
            u_m: 0.0,
        },
        EPOCH_TOD_S,
        &d.head,
    )
    .ok_or_else(|| codec(&"no position"))?;
    if track.is_none() {
        // Plot reports without a track number keep the sender's label for the track.
        tok.payload = Payload::new(
            tok.payload
                .iter()
                .map(|(k, v)| {
                    (
                        Arc::from(k),
                        if k == "track_id" {
                            Value::str(&s(d, "track_id"))
                        } else {
                            v.clone()
                        },
                    )
                })
                .collect(),
        );
    }
    tok.confidence = d.confidence;
    Ok(Some(tok))
}

/// An RF detection as the receiver's report line and back.
fn rf_over_the_wire(
    d: &TokenDraft,
    feeds: &mut Feeds,
    traffic: &mut Traffic,
) -> Result<Option<TokenDraft>, WireError> {
    let line = bridges::reports::rf_detection_line(d);
    let got = feeds.cross(Feed::Rf, line.as_bytes(), traffic)?;
    traffic.rf_report_datagrams += 1;
    let text = String::from_utf8(got).map_err(|e| codec(&e))?;
    let mut tok = bridges::reports::rf_detection(&text, 0.0).map_err(|e| codec(&e))?;
    tok.head = d.head.clone();
    Ok(Some(tok))
}

/// An EO detection as an ONVIF analytics frame and back, geolocated again from the pose.
fn eo_over_the_wire(
    d: &TokenDraft,
    feeds: &mut Feeds,
    traffic: &mut Traffic,
) -> Result<Option<TokenDraft>, WireError> {
    let at = p(d, "pos").unwrap_or(Position {
        e_m: 0.0,
        n_m: 0.0,
        u_m: 0.0,
    });
    let class = if s(d, "class") == "small_uav" {
        "UAV"
    } else {
        "Other"
    };
    let xml = onvif_frame(
        d.t.as_secs_f64(),
        d.head.source(),
        0.05,
        f(d, "class_likelihood").unwrap_or(0.0),
        class,
    );

    let got = feeds.cross(Feed::Eo, xml.as_bytes(), traffic)?;
    traffic.onvif_datagrams += 1;
    let frames =
        onvif::parse(&String::from_utf8(got).map_err(|e| codec(&e))?).map_err(|e| codec(&e))?;
    let frame = frames.first().ok_or_else(|| codec(&"no frame"))?;
    let det = frame.objects.first().ok_or_else(|| codec(&"no object"))?;
    let pose = CameraPose {
        platform: Position {
            u_m: at.u_m + 40.0,
            n_m: at.n_m - 800.0,
            ..at
        },
        aim: at,
        hfov_deg: 30.0,
        vfov_deg: 20.0,
    };
    let eo = onvif::observation(det, &pose, d.head.source());
    let fields: Vec<(Arc<str>, Value)> = vec![
        (
            Arc::from("class"),
            Value::str(if eo.class == agents::obs::EoClass::SmallUav {
                "small_uav"
            } else {
                "unknown"
            }),
        ),
        (Arc::from("class_likelihood"), Value::Float(eo.likelihood)),
        (Arc::from("pos"), Value::Pos(eo.geolocated)),
    ];
    Ok(Some(TokenDraft {
        head: d.head.clone(),
        confidence: EO_CONFIDENCE,
        t: Time::from_secs_f64(frame.camera_time_s - EPOCH_UNIX_S).ok_or_else(|| codec(&"time"))?,
        ttl: d.ttl,
        payload: Payload::new(fields),
    }))
}

/// One analysed frame with one centred object, as a camera's analytics would send it.
fn onvif_frame(t: f64, source: &str, half: f64, likelihood: f64, class: &str) -> String {
    onvif::to_xml(&[onvif::Frame {
        camera_time_s: EPOCH_UNIX_S + t,
        source: Some(source.to_string()),
        objects: vec![onvif::Detection {
            object_id: "1".into(),
            bbox: Some([-half, half, half, -half]),
            center: Some((0.0, 0.0)),
            classes: vec![(class.to_string(), likelihood)],
        }],
    }])
}

/// Runs the case study with every report and command on the wire. `domain` is the DDS
/// domain of the UGV link (tests use distinct ones so that runs do not meet).
pub fn run(
    spec: &NetSpec,
    inputs: &str,
    config: Config,
    faults: FaultPlan,
    gate: authority::Gate,
    domain: u16,
) -> Result<(RunOutput, Traffic), WireError> {
    let seed = config.seed;
    let mut engine =
        Engine::new(spec.build().map_err(WireError::Net)?, config).with_authority(Box::new(gate));
    let mut feeds = Feeds::new()?;
    let mut traffic = Traffic::default();
    let mut record = tbcspn::Record::new();
    let mut calls = Vec::new();
    let mut input_errors = Vec::new();
    for item in parse_inputs(inputs) {
        let line = match &item {
            Ok(ev) => ev.line,
            Err(e) => e.line,
        };
        let origin = format!("inputs:{line}");
        // Reports travel through their wire format and back; the engine then decides as it
        // does for any input (authorisations are checked by its authority, on every path).
        let item = match item {
            Ok(mut ev) => {
                if let Some(d) = &ev.token {
                    match over_the_wire(d, engine.net(), &mut feeds, &mut traffic) {
                        Ok(Some(w)) => ev.token = Some(w),
                        Ok(None) => {}
                        // A report that did not come back (a flood filled the socket, a
                        // timeout) is lost, as it would be on a real link: counted and
                        // recorded, and the run goes on without it.
                        Err(e) => {
                            traffic.lost += 1;
                            ev.token = None;
                            let c = Call::Reject {
                                at: engine.now(),
                                origin: "wire".into(),
                                reason: format!("report lost on the wire: {e}"),
                            };
                            let _ = c.apply(&mut engine);
                            calls.push(c);
                        }
                    }
                }
                // A datagram from a sender the feed does not know is refused, and the
                // refusal is an event in the record.
                for why in feeds.take_refusals() {
                    let c = Call::Reject {
                        at: engine.now(),
                        origin: "ingress".into(),
                        reason: why,
                    };
                    let _ = c.apply(&mut engine);
                    calls.push(c);
                }
                traffic.refused_datagrams = feeds.refused();
                Ok(ev)
            }
            Err(e) => {
                input_errors.push(e.clone());
                Err(e)
            }
        };
        let (made, result) =
            Call::for_input(&item, engine.now(), &origin).feed(&mut engine, &origin);
        calls.extend(made);
        if let (Ok(_), Err(e)) = (&item, result) {
            input_errors.push(netspec::InputLineError {
                line,
                message: e.to_string(),
            });
        }
        record.extend(engine.drain_events());
    }
    let marking = engine.marking();
    let waiting = scenario::waiting(&engine, spec, &marking);
    let commands = scenario::commands_in(spec, &marking);
    let sent = scenario::dispatched(&spec.roles, &commands);
    let (received, refused) = deliver(&sent, domain, &mut traffic)?;
    traffic.received = received;
    // A frame the node's link refused (bad signature, replay, unsigned, malformed) is an
    // event in the record, not a silent drop.
    for why in refused {
        let c = Call::Reject {
            at: engine.now(),
            origin: "mavlink".into(),
            reason: why,
        };
        let _ = c.apply(&mut engine);
        calls.push(c);
        record.extend(engine.drain_events());
    }
    let (vehicles, safety) = execute_dispatched(&traffic.received, faults, seed);
    Ok((
        RunOutput {
            record,
            end: engine.now(),
            marking,
            waiting,
            input_errors,
            vehicles,
            safety,
            agents: Vec::new(),
            calls,
            missions: scenario::mission_labels(spec),
            reports: Vec::new(),
        },
        traffic,
    ))
}

/// Sends each command over its vehicle's link and returns what each vehicle received, and
/// the lines the record should show: frames refused, strangers refused, and commands lost.
/// A command that does not arrive (a timeout, a frame that does not decode) is lost —
/// counted, said in the record, and not executed — and the run goes on: a vehicle link
/// failing is something the record must show, not a reason to lose the run. Only a socket
/// that cannot be opened at all ends it.
fn deliver(
    sent: &[Dispatched],
    domain: u16,
    traffic: &mut Traffic,
) -> Result<(Vec<Dispatched>, Vec<String>), WireError> {
    let mut received = Vec::new();
    let mut refused = Vec::new();
    let mut node = Link::new(255, 190, Some(MAV_KEY), 0);
    let mut gcs = Ingress::new(Vec::new())?;
    let mut autopilots: BTreeMap<String, (Ingress, Link)> = BTreeMap::new();
    // The UGVs' ROS 2 links, with their topics' seal: the navigate goal a UGV executes is
    // the one the node sealed (the same path as the simulator's vehicle links).
    let ugvs: Vec<(String, agents::workers::VehicleKind)> = sent
        .iter()
        .filter(|c| c.executor != "quadrotor")
        .map(|c| c.vehicle.clone())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .map(|v| (v, agents::workers::VehicleKind::Ugv))
        .collect();
    let mut ros = if ugvs.is_empty() {
        None
    } else {
        Some(vehicles::VehicleWire::new(&ugvs, domain, MAV_KEY)?)
    };
    for (i, c) in sent.iter().enumerate() {
        let got = if c.executor == "quadrotor" {
            let sys = 1 + i as u8;
            let (sock, link) = match autopilots.entry(c.vehicle.clone()) {
                std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
                std::collections::btree_map::Entry::Vacant(v) => {
                    let sock = Ingress::new(vec![gcs.local_addr()?])?;
                    gcs.accept(sock.local_addr()?);
                    v.insert((sock, Link::new(sys, 1, Some(MAV_KEY), 0)))
                }
            };
            guided_exchange(
                c,
                sys,
                &mut node,
                &mut gcs,
                sock,
                link,
                traffic,
                &mut refused,
            )
        } else {
            ros.as_mut()
                .ok_or_else(|| "no ROS 2 link".to_string())
                .and_then(|w| ugv_goal(w, i, c))
                .inspect(|_| traffic.ros2_goals += 1)
        };
        match got {
            Ok(d) => received.push(d),
            Err(why) => {
                traffic.lost += 1;
                refused.push(format!(
                    "{} {}: lost on the wire: {why}",
                    c.vehicle, c.label
                ));
            }
        }
    }
    refused.extend(gcs.refused.take_new("node's MAVLink link"));
    traffic.refused_datagrams += gcs.refused.datagrams;
    for (vehicle, (sock, _)) in autopilots.iter_mut() {
        refused.extend(sock.refused.take_new(&format!("{vehicle}'s MAVLink link")));
        traffic.refused_datagrams += sock.refused.datagrams;
    }
    if let Some(w) = ros.as_mut() {
        refused.extend(w.notices().into_iter().map(|(_, l)| l));
        traffic.refused_datagrams += w.traffic.refused_samples;
    }
    Ok((received, refused))
}

/// One guided target to a UAV's autopilot, signed, and its COMMAND_ACK back: the command as
/// the autopilot read it, or why it did not arrive.
#[allow(clippy::too_many_arguments)]
fn guided_exchange(
    c: &Dispatched,
    sys: u8,
    node: &mut Link,
    gcs: &mut Ingress,
    sock: &mut Ingress,
    link: &mut Link,
    traffic: &mut Traffic,
    refused: &mut Vec<String>,
) -> Result<Dispatched, String> {
    let io = |e: std::io::Error| e.to_string();
    let (lat, lon, alt) = FRAME.to_geo(&Position {
        e_m: c.goal.0,
        n_m: c.goal.1,
        u_m: c.goal.2,
    });
    let frame = node.encode(&guided(
        (sys, 1),
        Geo {
            lat_deg: lat,
            lon_deg: lon,
            alt_m: alt,
        },
    ));
    sock.drain().map_err(io)?;
    gcs.send_to(&frame, sock.local_addr().map_err(io)?)
        .map_err(io)?;
    traffic.mavlink_frames_out += 1;
    let got = sock.next_from(gcs.local_addr().map_err(io)?).map_err(io)?;
    let target = link
        .decode(&got)
        .into_iter()
        .flatten()
        .find_map(|(_, m)| match m {
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(t) => Some(t),
            _ => None,
        })
        .ok_or("no guided target in the autopilot's datagram")?;
    let local = FRAME.to_local(
        target.lat_int as f64 / 1e7,
        target.lon_int as f64 / 1e7,
        target.alt as f64,
    );
    let ack = link.encode(&MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command: MavCmd::MAV_CMD_DO_REPOSITION,
        result: MavResult::MAV_RESULT_ACCEPTED,
        ..Default::default()
    }));
    gcs.drain().map_err(io)?;
    sock.send_to(&ack, gcs.local_addr().map_err(io)?)
        .map_err(io)?;
    // A lost acknowledgement does not undo the command: the autopilot has it.
    if let Ok(got) = gcs.next_from(sock.local_addr().map_err(io)?) {
        for r in node.decode(&got) {
            match r {
                Ok((_, MavMessage::COMMAND_ACK(_))) => traffic.mavlink_acks_in += 1,
                Ok(_) => {}
                Err(why) => refused.push(format!("MAVLink frame refused: {why:?}")),
            }
        }
    }
    Ok(Dispatched {
        goal: (local.e_m, local.n_m, local.u_m),
        ..c.clone()
    })
}

/// A UGV's goal over its sealed ROS 2 link: the goal as the UGV accepted it.
fn ugv_goal(w: &mut vehicles::VehicleWire, i: usize, c: &Dispatched) -> Result<Dispatched, String> {
    let goal = Position {
        e_m: c.goal.0,
        n_m: c.goal.1,
        u_m: c.goal.2,
    };
    let msg = sim::fleet::Msg::Instruct {
        task_token: 1 + i as u64,
        mission_id: c.label.clone(),
        role: agents::workers::Role::ShorelineObserve,
        instruction: agents::workers::Instruction::Navigate { goal },
    };
    match w.command(&c.vehicle, c.at.as_secs_f64(), msg) {
        Some((
            _,
            sim::fleet::Msg::Instruct {
                instruction: agents::workers::Instruction::Navigate { goal: g },
                ..
            },
        )) => Ok(Dispatched {
            goal: (g.e_m, g.n_m, g.u_m),
            ..c.clone()
        }),
        _ => Err("no sealed goal arrived over ROS 2".into()),
    }
}

/// What the simulator's sensors put on the wire.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SensorTraffic {
    pub asterix: u32,
    pub rf_reports: u32,
    pub remote_id: u32,
    pub acoustic: u32,
    pub onvif: u32,
    pub bytes: usize,
    /// Reports that did not come back from their format (counted, then dropped).
    pub lost: u32,
    /// CAT034 north markers sent, one per antenna turn.
    pub north_markers: u32,
    /// Datagrams refused for their sender.
    pub refused: u32,
    /// Parts of radar datagrams the ASTERIX feed refused (a block or record it could not
    /// read).
    pub asterix_refused: u32,
}

/// Carries each of the simulator's sensor reports through its wire format over 127.0.0.1:
/// radar plots as ASTERIX CAT048, RF links and jamming as RF report lines, Remote ID as
/// ASTM F3411 packs inside the receiver's JSON envelope (bearing and SNR are the receiver's
/// own), acoustic detections as acoustic report lines, EO detections as ONVIF metadata.
pub struct SensorWire {
    feeds: Feeds,
    /// Plots received per radar track number: CAT048 carries no plot count.
    plots: BTreeMap<u16, u32>,
    /// The radar's north markers, followed: it is noticed when they stop.
    watch: RadarWatch,
    /// What the ingress noticed since the simulation last asked.
    notices: Vec<(&'static str, String)>,
    pub traffic: SensorTraffic,
    scratch: Traffic,
}

impl fmt::Debug for SensorWire {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SensorWire")
            .field("traffic", &self.traffic)
            .finish()
    }
}

impl SensorWire {
    pub fn new() -> Result<SensorWire, WireError> {
        Ok(SensorWire {
            feeds: Feeds::new()?,
            plots: BTreeMap::new(),
            watch: RadarWatch::default(),
            notices: Vec::new(),
            traffic: SensorTraffic::default(),
            scratch: Traffic::default(),
        })
    }

    fn carry_reading(
        &mut self,
        t: f64,
        reading: agents::obs::Reading,
    ) -> Result<agents::obs::Reading, WireError> {
        use agents::obs::{Reading, RfReport, RfSignal};
        let before = self.scratch.bytes_in;
        let out = match reading {
            Reading::Radar(p) => self.carry_radar(t, p)?,
            Reading::Rf(RfReport {
                sensor,
                site,
                band,
                bearing_deg,
                snr_db,
                signal:
                    RfSignal::RemoteId {
                        uas_id,
                        claimed,
                        claimed_speed_mps,
                    },
            }) => {
                let rx = bridges::remoteid::Reception {
                    receiver: sensor,
                    site,
                    bearing_deg,
                    snr_db,
                };
                self.carry_remote_id(t, rx, band, uas_id, claimed, claimed_speed_mps)?
            }
            Reading::Rf(r) => {
                let line = bridges::reports::rf_line(t, &r)
                    .ok_or_else(|| codec(&"not an RF link report"))?;
                let got = self
                    .feeds
                    .cross(Feed::Rf, line.as_bytes(), &mut self.scratch)?;
                self.traffic.rf_reports += 1;
                let text = String::from_utf8(got).map_err(|e| codec(&e))?;
                bridges::reports::rf_lines(&text)
                    .into_iter()
                    .next()
                    .ok_or_else(|| codec(&"no line"))?
                    .map_err(|e| codec(&e))?
                    .1
            }
            Reading::Acoustic(a) => {
                let line = bridges::reports::acoustic_line(t, &a);
                let got = self
                    .feeds
                    .cross(Feed::Rf, line.as_bytes(), &mut self.scratch)?;
                self.traffic.acoustic += 1;
                let text = String::from_utf8(got).map_err(|e| codec(&e))?;
                bridges::reports::acoustic_lines(&text)
                    .into_iter()
                    .next()
                    .ok_or_else(|| codec(&"no line"))?
                    .map_err(|e| codec(&e))?
                    .1
            }
            Reading::Eo(e) => self.carry_eo(t, e)?,
        };
        self.traffic.bytes += self.scratch.bytes_in - before;
        Ok(out)
    }

    /// A radar plot as CAT048 and back (the plot count per track is kept here: CAT048 does
    /// not carry it).
    fn carry_radar(
        &mut self,
        t: f64,
        p: agents::obs::RadarPlot,
    ) -> Result<agents::obs::Reading, WireError> {
        use agents::obs::{RadarPlot, Reading};
        let r = cat048::TargetReport {
            sac: 25,
            sic: 201,
            tod_s: EPOCH_TOD_S + t,
            typ: 1,
            polar: Some((p.range_m / 1852.0, p.azimuth_deg)),
            flight_level: Some((p.altitude_m / 0.3048 / 100.0).clamp(-2048.0, 2047.0)),
            track_number: Some((p.track % 4096) as u16),
            velocity: Some((p.speed_mps * 3600.0 / 1852.0, p.course_deg)),
            ..Default::default()
        };
        let datagram =
            block(48, &[cat048::encode(&r).map_err(|e| codec(&e))?]).map_err(|e| codec(&e))?;
        let got = self
            .feeds
            .cross(Feed::Radar, &datagram, &mut self.scratch)?;
        self.traffic.asterix += 1;
        let b = self
            .radar_datagram(&got)
            .into_iter()
            .next()
            .ok_or_else(|| codec(&"no target report"))?;
        let (rho, az) = b.polar.ok_or_else(|| codec(&"no position"))?;
        let (gs, hdg) = b.velocity.unwrap_or((0.0, 0.0));
        let tn = b.track_number.unwrap_or(0);
        let plots = self.plots.entry(tn).or_insert(0);
        *plots += 1;
        Ok(Reading::Radar(RadarPlot {
            sensor: p.sensor,
            site: p.site,
            track: tn as u32,
            range_m: rho * 1852.0,
            azimuth_deg: az,
            altitude_m: b.flight_level.unwrap_or(0.0) * 100.0 * 0.3048,
            speed_mps: gs * 1852.0 / 3600.0,
            course_deg: hdg,
            track_plots: *plots,
        }))
    }

    /// A Remote ID broadcast as F3411 packs inside the receiver's envelope, and back.
    fn carry_remote_id(
        &mut self,
        t: f64,
        rx: bridges::remoteid::Reception,
        band: agents::obs::Band,
        uas_id: String,
        claimed: Position,
        claimed_speed_mps: f64,
    ) -> Result<agents::obs::Reading, WireError> {
        use bridges::remoteid::{encode_pack, Location, Message};
        let (lat, lon, alt) = FRAME.to_geo(&claimed);
        let pack = encode_pack(&[
            Message::BasicId {
                id_type: 1,
                ua_type: 2,
                uas_id,
            },
            Message::Location(Location {
                status: 2,
                direction_deg: None,
                speed_h_mps: Some(claimed_speed_mps.clamp(0.0, 250.0)),
                speed_v_mps: None,
                lat_deg: lat,
                lon_deg: lon,
                alt_baro_m: None,
                alt_geo_m: Some(alt.clamp(-999.0, 31000.0)),
                height_m: None,
                height_agl: false,
                h_accuracy: 10,
                v_accuracy: 4,
                baro_accuracy: 0,
                speed_accuracy: 2,
                tenths_since_hour: None,
                ts_accuracy: 0,
            }),
        ])
        .map_err(|e| codec(&e))?;
        let line = bridges::reports::remote_id_line(t, &rx, band, &pack);
        let got = self
            .feeds
            .cross(Feed::Rf, line.as_bytes(), &mut self.scratch)?;
        self.traffic.remote_id += 1;
        let text = String::from_utf8(got).map_err(|e| codec(&e))?;
        Ok(bridges::reports::remote_id_lines(&text, &FRAME)
            .into_iter()
            .next()
            .ok_or_else(|| codec(&"no line"))?
            .map_err(|e| codec(&e))?
            .1)
    }

    /// An EO detection as ONVIF analytics metadata, and back.
    fn carry_eo(
        &mut self,
        t: f64,
        e: agents::obs::EoReport,
    ) -> Result<agents::obs::Reading, WireError> {
        use agents::obs::{EoClass, Reading};
        let class = match e.class {
            EoClass::SmallUav => "UAV",
            EoClass::Bird => "Animal",
            EoClass::Aircraft => "Aircraft",
            EoClass::Boat => "Boat",
            EoClass::Unknown => "Other",
        };
        let xml = onvif_frame(t, &e.sensor, 0.02, e.likelihood, class);

        let got = self
            .feeds
            .cross(Feed::Eo, xml.as_bytes(), &mut self.scratch)?;
        self.traffic.onvif += 1;
        let frames =
            onvif::parse(&String::from_utf8(got).map_err(|e| codec(&e))?).map_err(|e| codec(&e))?;
        let det = frames
            .first()
            .and_then(|f| f.objects.first())
            .ok_or_else(|| codec(&"no object"))?;
        let pose = CameraPose {
            platform: e.platform,
            aim: e.geolocated,
            hfov_deg: 30.0,
            vfov_deg: 20.0,
        };
        let mut eo = onvif::observation(det, &pose, &e.sensor);
        if det.classes.iter().all(|(c, _)| c == "Boat") {
            eo.class = EoClass::Boat;
        }
        Ok(Reading::Eo(eo))
    }

    /// Reads a radar datagram through the ASTERIX feed: its service messages go to the
    /// radar watch, what it refused becomes notices, and its target reports come back.
    fn radar_datagram(&mut self, got: &[u8]) -> Vec<cat048::TargetReport> {
        let d = feed::datagram(got);
        for r in &d.refused {
            self.traffic.asterix_refused += 1;
            self.notices.push((
                "ingress",
                format!(
                    "radar feed (ASTERIX): block {} refused: {}",
                    r.block, r.error
                ),
            ));
        }
        let mut plots = Vec::new();
        for r in d.records {
            match r {
                Record::Plot(p) => plots.push(p),
                Record::RadarService(m) => {
                    if let Some(e) = self.watch.service(&m) {
                        self.notices.push(("radar-status", radar_event(&e)));
                    }
                }
                Record::Track(_) | Record::TrackerService(_) => {}
            }
        }
        plots
    }

    /// The radar's antenna passed north at `t`: its CAT034 north marker crosses the feed.
    fn north_marker(&mut self, t: f64) -> Result<(), WireError> {
        let m = cat034::ServiceMessage::north_marker(
            25,
            201,
            EPOCH_TOD_S + t,
            sim::sensors::RADAR_REVISIT_S,
        );
        let datagram = block(cat034::CAT, &[cat034::encode(&m).map_err(|e| codec(&e))?])
            .map_err(|e| codec(&e))?;
        let got = self
            .feeds
            .cross(Feed::Radar, &datagram, &mut self.scratch)?;
        self.traffic.north_markers += 1;
        let plots = self.radar_datagram(&got);
        if !plots.is_empty() {
            return Err(codec(&"a north marker came back with target reports"));
        }
        Ok(())
    }

    /// What the ingress noticed up to `t`: refused senders and datagram parts, the radar
    /// falling silent or coming back.
    fn take_notices(&mut self, t: f64) -> Vec<(&'static str, String)> {
        if let Some(e) = self.watch.tick(EPOCH_TOD_S + t) {
            self.notices.push(("radar-status", radar_event(&e)));
        }
        for why in self.feeds.take_refusals() {
            self.notices.push(("ingress", why));
        }
        self.traffic.refused = self.feeds.refused();
        std::mem::take(&mut self.notices)
    }

    /// The sensor feeds' addresses (radar, RF, EO), as a process on this machine would aim
    /// at them.
    pub fn feed_addrs(&self) -> std::io::Result<Vec<SocketAddr>> {
        self.feeds.addrs()
    }
}

fn radar_event(e: &RadarEvent) -> String {
    let tod = |s: f64| s - EPOCH_TOD_S;
    match e {
        RadarEvent::Up { radar, tod_s } => format!(
            "radar {}/{}: north marker at {:.1} s, the radar is up",
            radar.0,
            radar.1,
            tod(*tod_s)
        ),
        RadarEvent::Silent {
            radar,
            last_north_s,
            noticed_s,
        } => format!(
            "radar {}/{}: silent, no north marker since {:.1} s (noticed at {:.1} s)",
            radar.0,
            radar.1,
            tod(*last_north_s),
            tod(*noticed_s)
        ),
        RadarEvent::NoGo { radar, tod_s } => format!(
            "radar {}/{}: NOGO at {:.1} s, its data are not for operational use",
            radar.0,
            radar.1,
            tod(*tod_s)
        ),
    }
}

impl sim::Transport for SensorWire {
    fn carry(&mut self, t: f64, reading: agents::obs::Reading) -> Option<agents::obs::Reading> {
        match self.carry_reading(t, reading) {
            Ok(r) => Some(r),
            Err(_) => {
                self.traffic.lost += 1;
                None
            }
        }
    }
    fn radar_turn(&mut self, t: f64) {
        if self.north_marker(t).is_err() {
            self.traffic.lost += 1;
        }
    }
    fn notices(&mut self, t: f64) -> Vec<(&'static str, String)> {
        self.take_notices(t)
    }
}

/// The whole simulation on the wire: sensor reports through their formats ([`SensorWire`]),
/// and every node ↔ vehicle message over MAVLink or ROS 2 ([`vehicles::VehicleWire`]).
/// `sensors: None` keeps the sensor reports in process (their formats quantise positions and
/// speeds, so a marginal run can turn out differently; the vehicle links alone lose only the
/// battery's fractions of a percent).
#[derive(Debug)]
pub struct SimWire {
    pub sensors: Option<SensorWire>,
    pub vehicles: vehicles::VehicleWire,
}

impl SimWire {
    /// Links for `fleet`; UGVs on DDS domain `domain`.
    pub fn new(fleet: &[sim::condition::VehicleSpec], domain: u16) -> Result<SimWire, WireError> {
        let mut w = SimWire::vehicles_only(fleet, domain)?;
        w.sensors = Some(SensorWire::new()?);
        Ok(w)
    }

    /// Only the node ↔ vehicle links on the wire.
    pub fn vehicles_only(
        fleet: &[sim::condition::VehicleSpec],
        domain: u16,
    ) -> Result<SimWire, WireError> {
        let fleet: Vec<(String, agents::workers::VehicleKind)> =
            fleet.iter().map(|v| (v.id.clone(), v.kind)).collect();
        Ok(SimWire {
            sensors: None,
            vehicles: vehicles::VehicleWire::new(&fleet, domain, MAV_KEY)?,
        })
    }
}

impl sim::Transport for SimWire {
    fn carry(&mut self, t: f64, reading: agents::obs::Reading) -> Option<agents::obs::Reading> {
        match self.sensors.as_mut() {
            Some(s) => s.carry(t, reading),
            None => Some(reading),
        }
    }
    fn command(
        &mut self,
        vehicle: &str,
        _kind: agents::workers::VehicleKind,
        issued: f64,
        msg: sim::fleet::Msg,
    ) -> Option<(f64, sim::fleet::Msg)> {
        self.vehicles.command(vehicle, issued, msg)
    }
    fn status(&mut self, _t: f64, report: sim::fleet::Report) -> Option<sim::fleet::Report> {
        self.vehicles.status(report)
    }
    fn radar_turn(&mut self, t: f64) {
        if let Some(s) = self.sensors.as_mut() {
            s.radar_turn(t);
        }
    }
    fn notices(&mut self, t: f64) -> Vec<(&'static str, String)> {
        let mut out = match self.sensors.as_mut() {
            Some(s) => s.notices(t),
            None => Vec::new(),
        };
        out.extend(self.vehicles.notices());
        out
    }
}
