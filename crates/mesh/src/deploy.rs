//! A deployment of the coastal case study across nodes: one node per sector fusing its own
//! sensors (the coastal net, transitions 1–5), one command node releasing missions
//! (transitions 6–9, with the supervisor's authorisation) and dispatching tasks, and one
//! worker per vehicle. Every place is owned by exactly one node; tokens cross nodes only on
//! the bus, as input-event lines (`netspec::inputs`).
//!
//! **Hierarchical routing** (`Routing::Hierarchical`): a sector subscribes to its own sensor
//! keys only; it forwards upward only coordination-level tokens (CandidateTarget,
//! ConfirmedThreat) and its availability summary; the command node subscribes to those; a
//! vehicle subscribes to its own task key only. **Flat routing** (`Routing::Flat`, the
//! baseline): every node subscribes to `gswarm/**` and sees every token, keeping what is
//! its own.

use crate::bus::{Bus, NodeId};
use crate::keys;
use crate::sectors::{self, SectorMap};
use netspec::{draft_line, input_line, parse_inputs, NetSpec};
use std::collections::BTreeSet;
use std::sync::Arc;
use tbcspn::{Config, Engine, EventBody, Time, Token, TokenDraft};

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Routing {
    Hierarchical,
    Flat,
}

/// What happened, for the caller.
#[derive(Clone, Debug, PartialEq)]
pub enum Happening {
    Mission {
        mission_id: String,
        target: String,
        at: Time,
    },
    Task {
        vehicle: String,
        mission_id: String,
    },
    /// A vehicle heard nothing from the command node for `LINK_TIMEOUT_S`: it dropped its
    /// task and holds (then returns), as its local safe behaviour.
    Fallback {
        vehicle: String,
        at: f64,
    },
    /// A task issued before the vehicle fell back, or one it already has: not acted on.
    Ignored {
        vehicle: String,
        mission_id: String,
    },
    /// The command node's engine refused an authorisation (its gate's reason): no mission.
    Refused {
        target: String,
        kind: &'static str,
        detail: String,
    },
}

/// A vehicle's id from its sector and slot: slots 0 and 1 are UAVs, the others UGVs.
pub fn vehicle_id(sector: &str, slot: usize) -> String {
    format!("{}-{sector}-{slot}", if slot < 2 { "uav" } else { "ugv" })
}

/// The payload fields a forwarded token carries besides its own: the sector it was fused in
/// and its token id there (its evidence is in that sector's record).
pub const SECTOR_FIELD: &str = "sector";
pub const SECTOR_TOKEN_FIELD: &str = "sector_token";

/// What a node publishes: key and payload.
pub type Out = Vec<(String, Vec<u8>)>;

/// A sector node: owns its sensor places and fuses locally (transitions 1–5); forwards
/// coordination-level tokens upward.
#[derive(Debug)]
pub struct SectorNode {
    pub name: String,
    engine: Engine,
    /// ConfirmedThreats forwarded upward: key, line, target, acknowledged.
    outbox: Vec<(String, Vec<u8>, String, bool)>,
    /// The boundaries of a shared site, if the sectors share one.
    map: Option<Arc<SectorMap>>,
    /// Fused tokens kept here because a neighbour's wedge holds their position (that
    /// neighbour, seeing the same boundary evidence, forwards them): label and target.
    pub held: Vec<(String, String)>,
    /// Reports this sector forwarded to a neighbour, and received from one.
    pub borders_sent: u64,
    pub borders_received: u64,
    /// Every event of the sector's engine, when asked for (`recording`): what explains a
    /// forwarded token down to the sector's sensor reports.
    record: Option<tbcspn::Record>,
}

impl SectorNode {
    pub fn new(spec: &NetSpec, name: &str) -> Result<SectorNode, DeployError> {
        Ok(SectorNode {
            name: name.to_string(),
            engine: Engine::new(spec.build().map_err(DeployError::Net)?, config()),
            outbox: Vec::new(),
            map: None,
            held: Vec::new(),
            borders_sent: 0,
            borders_received: 0,
            record: None,
        })
    }

    /// Keeps the engine's events (a node rebuilding its record from its store does).
    pub fn recording(mut self) -> SectorNode {
        self.record = Some(tbcspn::Record::new());
        self
    }

    pub fn into_record(self) -> Option<tbcspn::Record> {
        self.record
    }

    /// This sector's wedge of a shared site: reports near a boundary are forwarded to the
    /// neighbour, and only what lies in this wedge is forwarded upward.
    pub fn with_map(mut self, map: Arc<SectorMap>) -> SectorNode {
        self.map = Some(map);
        self
    }

    pub fn subscriptions(&self, routing: Routing) -> Vec<String> {
        match routing {
            Routing::Hierarchical => {
                let mut v = vec![
                    format!("gswarm/{}/sensor/**", self.name),
                    keys::ack(&self.name),
                ];
                if self.map.is_some() {
                    v.push(format!("gswarm/{}/border/**", self.name));
                }
                v
            }
            Routing::Flat => vec!["gswarm/**".into()],
        }
    }

    /// The ConfirmedThreats the command node has not acknowledged, sent again (after a
    /// partition heals, they reach it; it releases one mission per target whatever the
    /// number of copies).
    pub fn resend(&self) -> Out {
        self.outbox
            .iter()
            .filter(|o| !o.3)
            .map(|o| (o.0.clone(), o.1.clone()))
            .collect()
    }

    pub fn on(&mut self, key: &str, payload: &[u8]) -> Out {
        if key == keys::ack(&self.name) {
            let target = String::from_utf8_lossy(payload).to_string();
            for o in self.outbox.iter_mut().filter(|o| o.2 == target) {
                o.3 = true;
            }
            return Vec::new();
        }
        // Under flat routing a sector sees every report: it reads the key, and only its own
        // reports (and, on a shared site, those its neighbours forward to it) go into its net.
        let own = format!("gswarm/{}/sensor/", self.name);
        let border = format!("gswarm/{}/border/", self.name);
        let modality = if let Some(m) = key.strip_prefix(&own) {
            Some(m)
        } else if key.starts_with(&border) && self.map.is_some() {
            self.borders_received += 1;
            None
        } else {
            return Vec::new();
        };
        let text = String::from_utf8_lossy(payload);
        let mut up = Vec::new();
        for ev in parse_inputs(&text).into_iter().filter_map(Result::ok) {
            let Some(d) = ev.token else { continue };
            // A report of its own near a boundary goes to the neighbour too (one hop: a
            // forwarded report is never forwarded again).
            if let (Some(map), Some(m), Some(b)) =
                (&self.map, modality, sectors::bearing_of(&d.payload))
            {
                for n in map.borders(&self.name, b) {
                    up.push((
                        keys::border(n, &self.name, m),
                        draft_line(ev.at, &d).into_bytes(),
                    ));
                    self.borders_sent += 1;
                }
            }
            let at = ev.at.max(self.engine.now());
            let _ = netspec::Call::Inject { at, draft: d }.feed(&mut self.engine, "bus");
            let events = self.engine.take_events();
            for x in &events {
                if let EventBody::Fired(f) = &x.body {
                    for (_, t) in f.produced() {
                        if matches!(t.label(), "CandidateTarget" | "ConfirmedThreat") {
                            let outside = self.map.as_ref().is_some_and(|m| {
                                sectors::bearing_of(t.payload())
                                    .is_some_and(|b| !m.owns(&self.name, b))
                            });
                            if outside {
                                self.held
                                    .push((t.label().to_string(), payload_str(t, "target")));
                                continue;
                            }
                            let key = keys::coord(&self.name, t.label());
                            // Forwarded under the sector's name and with the token's id
                            // there, so that the command node (and its store) knows where
                            // the rest of the evidence is.
                            let mut payload: Vec<(Arc<str>, tbcspn::Value)> = t
                                .payload()
                                .iter()
                                .map(|(k, v)| (Arc::from(k), v.clone()))
                                .collect();
                            payload.push((Arc::from(SECTOR_FIELD), tbcspn::Value::str(&self.name)));
                            payload.push((
                                Arc::from(SECTOR_TOKEN_FIELD),
                                tbcspn::Value::Int(t.id().0 as i64),
                            ));
                            let d = TokenDraft {
                                head: tbcspn::TokenHead::new(
                                    t.label(),
                                    t.head().topics.clone(),
                                    &format!("sector/{}", self.name),
                                ),
                                confidence: t.confidence(),
                                t: t.t(),
                                ttl: t.ttl(),
                                payload: tbcspn::Payload::new(payload),
                            };
                            let line = draft_line(x.t, &d).into_bytes();
                            if t.label() == "ConfirmedThreat" {
                                let target = payload_str(t, "target");
                                self.outbox.push((key.clone(), line.clone(), target, false));
                            }
                            up.push((key, line));
                        }
                    }
                }
            }
            if let Some(r) = self.record.as_mut() {
                r.extend(events);
            }
        }
        up
    }

    pub fn summary(&self, at: Time, available: usize) -> (String, Vec<u8>) {
        let body = serde_json::json!({"at": at.as_secs_f64(), "sector": self.name, "available": available});
        (keys::summary(&self.name), body.to_string().into_bytes())
    }
}

/// The command node: releases missions for the ConfirmedThreats its sectors forward (the
/// supervisor's delegated authorisation, transitions 6–9) and sends each task to the
/// threat's sector's vehicle for that role.
#[derive(Debug)]
pub struct CommandNode {
    engine: Engine,
    authorised: BTreeSet<String>,
    /// The automaton's delegated key: it signs a decision for each threat, carrying the
    /// standing delegation a person signed for it, which the engine's gate checks like any
    /// other decision (the person's scope and the delegation's against the threat's own
    /// position).
    key: authority::Key,
    /// That delegation, as its JSON text ([`authority::Delegation`]).
    delegation: String,
    /// The label and topic the command net's authority place takes decisions as.
    decisions: (String, String),
    signed: u64,
}

/// The deployment an in-process command node runs as.
pub const COMMAND_DEPLOYMENT: &str = "guarded-swarms/mesh-command";

/// The UTC instant an in-process command node's time 0 stands for (2027-06-01T00:00:00Z).
pub const COMMAND_EPOCH: authority::Utc = authority::Utc(1_811_808_000_000_000);

/// [`COMMAND_DEPLOYMENT`] with its [`COMMAND_EPOCH`].
pub fn command_deployment() -> authority::Deployment {
    authority::Deployment::new(COMMAND_DEPLOYMENT, COMMAND_EPOCH)
}

/// The harbour's no-engagement zone of the coastal case study (`policies/coastal.toml`).
pub const HARBOUR: [[f64; 2]; 4] = [
    [-700.0, -900.0],
    [700.0, -900.0],
    [700.0, 150.0],
    [-700.0, 150.0],
];

/// The in-process deployment's standing delegation: a simulated commander's key (may
/// delegate interception anywhere within 20 km of the site except over the harbour), the
/// command automaton's delegated key, the registry of both, and the delegation the commander
/// signed for the automaton (the sectors of an in-process site surround it).
pub fn simulated_delegation() -> (authority::Key, authority::Registry, String) {
    let commander = authority::Key::from_seed("commander/sim", "commander/sim", [41; 32]);
    let key = authority::Key::from_seed("command-auto/sim", "automaton/command", [42; 32]);
    // One even-odd polygon with a hole: the square, then the harbour, joined by an edge that
    // is walked both ways (so a ray crosses it twice, or not at all).
    let r = 20_000.0;
    let mut ring = vec![[-r, -r], [r, -r], [r, r], [-r, r], [-r, -r]];
    ring.extend(HARBOUR);
    ring.push(HARBOUR[0]);
    let sea = authority::Polygon(ring);
    let until = COMMAND_EPOCH.plus_secs(1.0e9);
    let mut person = commander.registration(&["intercept"], Some(sea), COMMAND_EPOCH, until);
    person.may_delegate = true;
    let mut auto = key.registration(&[], None, COMMAND_EPOCH, until);
    auto.delegated = true;
    let registry = authority::Registry {
        keys: vec![person, auto],
        ..authority::Registry::default()
    };
    let d = authority::Delegation::sign(
        &commander,
        authority::Delegation {
            format: String::new(),
            delegate: key.id.clone(),
            deployment: COMMAND_DEPLOYMENT.into(),
            epoch: COMMAND_EPOCH,
            mission_types: vec!["intercept".into()],
            area: None,
            valid_from: COMMAND_EPOCH,
            valid_until: until,
            reason: "hostile sUAS over the sea approaches".into(),
            nonce: "sim-standing-1".into(),
            signed_by: String::new(),
            key_id: String::new(),
            signature: String::new(),
        },
    );
    (key, registry, d.to_json())
}

/// Seconds without a heartbeat before a tasked vehicle falls back.
pub const LINK_TIMEOUT_S: f64 = 3.0;

impl CommandNode {
    /// A command node whose automaton signs with its delegated `key` under `delegation`
    /// (JSON text), checked against `registry` for [`COMMAND_DEPLOYMENT`].
    pub fn new(
        key: authority::Key,
        registry: authority::Registry,
        delegation: String,
    ) -> Result<CommandNode, DeployError> {
        let gate = authority::Gate::new(registry, command_deployment());
        let spec = command_spec()?;
        let decisions = spec
            .roles
            .authority
            .first()
            .map(|a| (a.label.clone(), a.topic.clone()))
            .unwrap_or_default();
        Ok(CommandNode {
            engine: Engine::new(spec.build().map_err(DeployError::Net)?, config())
                .with_authority(Box::new(gate)),
            decisions,
            authorised: BTreeSet::new(),
            key,
            delegation,
            signed: 0,
        })
    }

    pub fn subscriptions(routing: Routing) -> Vec<String> {
        match routing {
            Routing::Hierarchical => vec!["gswarm/*/coord/**".into(), "gswarm/*/summary".into()],
            Routing::Flat => vec!["gswarm/**".into()],
        }
    }

    pub fn on(&mut self, key: &str, payload: &[u8]) -> (Out, Vec<Happening>) {
        let mut out = Vec::new();
        let mut happened = Vec::new();
        let parts: Vec<&str> = key.split('/').collect();
        if parts.len() != 4 || parts[2] != "coord" || parts[3] != "ConfirmedThreat" {
            return (out, happened); // summaries, candidates: situational awareness only
        }
        let sector = parts[1].to_string();
        let text = String::from_utf8_lossy(payload);
        for ev in parse_inputs(&text).into_iter().filter_map(Result::ok) {
            let Some(d) = ev.token else { continue };
            let target = match d.payload.get("target") {
                Some(tbcspn::Value::Str(s)) => s.to_string(),
                _ => continue,
            };
            out.push((keys::ack(&sector), target.clone().into_bytes()));
            // A copy of a threat already handled (sent again after a partition): only the
            // acknowledgement; nothing is released twice.
            if self.authorised.contains(&target) {
                continue;
            }
            let now = ev.at.max(self.engine.now());
            // A threat the net refuses (malformed, stale) is in the record; nothing follows.
            let Ok(Some(id)) = netspec::Call::Inject { at: now, draft: d }
                .feed(&mut self.engine, "bus")
                .1
            else {
                continue;
            };
            // The command's supervisor: interception over the sea approaches is delegated. The
            // decision is signed for this threat token and goes in as any input does; the
            // gate checks it against the threat's own position.
            if self.authorised.insert(target.clone()) {
                if let Some(subject) = self
                    .engine
                    .tokens_in("confirmed_threat")
                    .into_iter()
                    .find(|t| t.id() == id)
                {
                    self.signed += 1;
                    // A forwarded threat is an input here: its evidence is in its sector's
                    // record, and its digest here is of the token alone.
                    let mut grant = authority::grant_for(
                        &subject,
                        authority::evidence_digest(&subject, &|_| None),
                        &command_deployment(),
                        "approve",
                        "intercept",
                        "standing delegation: hostile sUAS over the sea approaches",
                        command_deployment().utc(now),
                        command_deployment().utc(now).plus_secs(120.0),
                        &format!("{}/{}", self.key.id, self.signed),
                    );
                    grant.delegation = Some(self.delegation.clone());
                    let (label, topic) = &self.decisions;
                    let draft = authority::sign_as(&self.key, &grant, label, topic, vec![]);
                    // A refusal is a `token_dropped` event in the record.
                    let _ = netspec::Call::Inject { at: now, draft }
                        .feed(&mut self.engine, "delegation");
                }
            }
            for x in self.engine.take_events() {
                if let EventBody::TokenDropped {
                    reason: tbcspn::DropReason::Unauthorised { kind, detail, .. },
                    ..
                } = &x.body
                {
                    happened.push(Happening::Refused {
                        target: target.clone(),
                        kind,
                        detail: detail.to_string(),
                    });
                }
                let EventBody::Fired(f) = &x.body else {
                    continue;
                };
                for (_, t) in f.produced() {
                    match t.label() {
                        "InterceptMission" => happened.push(Happening::Mission {
                            mission_id: payload_str(t, "mission_id"),
                            target: payload_str(t, "target"),
                            at: x.t,
                        }),
                        "UAVTask" | "UGVTask" => {
                            // The net names roles (uav-1 intercepts, uav-2 shadows, ugv-1
                            // observes); the sector's own vehicles take them.
                            let slot = match payload_str(t, "vehicle").as_str() {
                                "uav-1" => 0,
                                "uav-2" => 1,
                                _ => 2,
                            };
                            let key = keys::task(&sector, &vehicle_id(&sector, slot));
                            out.push((key, input_line(x.t, t).into_bytes()));
                        }
                        _ => {}
                    }
                }
            }
        }
        (out, happened)
    }

    /// One heartbeat per sector.
    pub fn heartbeats(sectors: &[String], at: f64) -> Out {
        sectors
            .iter()
            .map(|s| {
                (
                    keys::heartbeat(s),
                    serde_json::json!({"at": at}).to_string().into_bytes(),
                )
            })
            .collect()
    }
}

/// A vehicle's worker: acts on its own task key only.
#[derive(Clone, Debug)]
pub struct VehicleNode {
    pub id: String,
    pub sector: String,
    pub key: Arc<str>,
    pub tasks: Vec<String>,
    /// Tasked and not fallen back.
    pub tasked: bool,
    pub fallbacks: u32,
    last_heard: f64,
    fell_back_at: Option<f64>,
}

impl VehicleNode {
    pub fn new(sector: &str, slot: usize) -> VehicleNode {
        let id = vehicle_id(sector, slot);
        VehicleNode {
            key: Arc::from(keys::task(sector, &id)),
            id,
            sector: sector.to_string(),
            tasks: Vec::new(),
            tasked: false,
            fallbacks: 0,
            last_heard: 0.0,
            fell_back_at: None,
        }
    }

    pub fn subscriptions(&self, routing: Routing) -> Vec<String> {
        match routing {
            Routing::Hierarchical => vec![self.key.to_string(), keys::heartbeat(&self.sector)],
            Routing::Flat => vec!["gswarm/**".into()],
        }
    }

    /// The link watchdog, once a second: a tasked vehicle that has not heard the command
    /// node for `LINK_TIMEOUT_S` falls back.
    pub fn tick(&mut self, now: f64) -> Option<Happening> {
        if self.tasked && now - self.last_heard > LINK_TIMEOUT_S {
            self.tasked = false;
            self.fallbacks += 1;
            self.fell_back_at = Some(now);
            return Some(Happening::Fallback {
                vehicle: self.id.clone(),
                at: now,
            });
        }
        None
    }

    pub fn on(&mut self, key: &str, payload: &[u8]) -> Option<Happening> {
        if key == keys::heartbeat(&self.sector) {
            let v: serde_json::Value = serde_json::from_slice(payload).unwrap_or_default();
            if let Some(at) = v["at"].as_f64() {
                self.last_heard = self.last_heard.max(at);
            }
            return None;
        }
        if *key != *self.key {
            return None;
        }
        let text = String::from_utf8_lossy(payload);
        let d = parse_inputs(&text)
            .into_iter()
            .filter_map(Result::ok)
            .find_map(|e| e.token)?;
        let mission = match d.payload.get("mission_id") {
            Some(tbcspn::Value::Str(s)) => s.to_string(),
            _ => String::new(),
        };
        let issued = d.t.as_secs_f64();
        // A task issued before the fallback is stale; one already held is a duplicate.
        if self.fell_back_at.is_some_and(|f| issued < f) || self.tasks.contains(&mission) {
            return Some(Happening::Ignored {
                vehicle: self.id.clone(),
                mission_id: mission,
            });
        }
        self.tasks.push(mission.clone());
        self.tasked = true;
        self.fell_back_at = None;
        self.last_heard = self.last_heard.max(issued);
        Some(Happening::Task {
            vehicle: self.id.clone(),
            mission_id: mission,
        })
    }
}

/// All the nodes of a deployment in one process, on one bus.
pub struct Deployment<B: Bus> {
    pub bus: B,
    pub routing: Routing,
    sectors: Vec<SectorNode>,
    command: CommandNode,
    pub vehicles: Vec<VehicleNode>,
    pub happened: Vec<Happening>,
}

impl<B: Bus> std::fmt::Debug for Deployment<B> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Deployment")
            .field("sectors", &self.sectors.len())
            .field("vehicles", &self.vehicles.len())
            .field("routing", &self.routing)
            .finish()
    }
}

#[derive(Debug)]
pub enum DeployError {
    Net(netspec::NetFileError),
}

impl std::fmt::Display for DeployError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DeployError::Net(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for DeployError {}

fn config() -> Config {
    Config {
        record_not_fired: false,
        ..Config::default()
    }
}

/// The command node's net file: the coastal net with its ConfirmedThreat place also fed by
/// the coordination topic its sectors forward on. One text for every command node: the
/// recording one stores it (and replays it after a restart); the others parse it.
pub fn command_net_text() -> String {
    scenario::COASTAL_NET.replacen(
        "name = \"confirmed_threat\"\n",
        "name = \"confirmed_threat\"\ntopics = [\"coord/threat\"]\n",
        1,
    )
}

/// [`command_net_text`], parsed.
pub fn command_spec() -> Result<NetSpec, DeployError> {
    netspec::parse_net("nets/command.toml", &command_net_text()).map_err(DeployError::Net)
}

fn payload_str(t: &Token, k: &str) -> String {
    match t.payload().get(k) {
        Some(tbcspn::Value::Str(s)) => s.to_string(),
        _ => String::new(),
    }
}

impl<B: Bus> Deployment<B> {
    /// `sectors` sectors of `per_sector` vehicles each (two UAVs, then UGVs).
    pub fn new(
        bus: B,
        routing: Routing,
        spec: &NetSpec,
        sectors: usize,
        per_sector: usize,
    ) -> Result<Deployment<B>, DeployError> {
        let s: Vec<SectorNode> = (0..sectors)
            .map(|k| SectorNode::new(spec, &format!("s{k}")))
            .collect::<Result<_, _>>()?;
        Deployment::assemble(bus, routing, s, per_sector)
    }

    /// One site shared by the map's sectors (in its order): reports near a boundary are
    /// forwarded to the neighbour, and each fused target goes upward from its owner only.
    pub fn on_site(
        bus: B,
        routing: Routing,
        spec: &NetSpec,
        map: SectorMap,
        per_sector: usize,
    ) -> Result<Deployment<B>, DeployError> {
        let map = Arc::new(map);
        let s: Vec<SectorNode> = map
            .wedges()
            .iter()
            .map(|w| SectorNode::new(spec, &w.sector).map(|n| n.with_map(map.clone())))
            .collect::<Result<_, _>>()?;
        Deployment::assemble(bus, routing, s, per_sector)
    }

    pub fn sector(&self, k: usize) -> &SectorNode {
        &self.sectors[k]
    }

    fn assemble(
        mut bus: B,
        routing: Routing,
        s: Vec<SectorNode>,
        per_sector: usize,
    ) -> Result<Deployment<B>, DeployError> {
        let sectors = s.len();
        let vehicles: Vec<VehicleNode> = s
            .iter()
            .flat_map(|x| (0..per_sector).map(move |j| VehicleNode::new(&x.name, j)))
            .collect();
        for (k, x) in s.iter().enumerate() {
            for e in x.subscriptions(routing) {
                bus.subscribe(k, &e);
            }
        }
        for e in CommandNode::subscriptions(routing) {
            bus.subscribe(sectors, &e);
        }
        for (i, v) in vehicles.iter().enumerate() {
            for e in v.subscriptions(routing) {
                bus.subscribe(sectors + 1 + i, &e);
            }
        }
        Ok(Deployment {
            bus,
            routing,
            sectors: s,
            command: {
                let (key, registry, delegation) = simulated_delegation();
                CommandNode::new(key, registry, delegation)?
            },
            vehicles,
            happened: Vec::new(),
        })
    }

    pub fn sector_name(&self, k: usize) -> &str {
        &self.sectors[k].name
    }

    /// A sensor gateway of sector `k` publishes one observation line.
    pub fn sense(&mut self, k: usize, modality: &str, line: &str) {
        let key = keys::sensor(&self.sectors[k].name, modality);
        // The gateway is on its sector's side of any partition.
        self.bus.put_from(k, &key, line.as_bytes());
    }

    /// Each sector's availability summary (once a simulated second, say).
    pub fn summaries(&mut self, at: Time) {
        for (k, x) in self.sectors.iter().enumerate() {
            let free = self
                .vehicles
                .iter()
                .filter(|v| v.sector == x.name && v.tasks.is_empty())
                .count();
            let (key, body) = x.summary(at, free);
            // Sector `k` is node `k`.
            self.bus.put_from(k, &key, &body);
        }
    }

    /// Once a simulated second: the command node's heartbeats, the sectors' unacknowledged
    /// forwards, the vehicles' link watchdogs.
    pub fn tick(&mut self, now: f64) {
        let names: Vec<String> = self.sectors.iter().map(|s| s.name.clone()).collect();
        let command = self.sectors.len();
        for (k, body) in CommandNode::heartbeats(&names, now) {
            self.bus.put_from(command, &k, &body);
        }
        for i in 0..self.sectors.len() {
            let r = self.sectors[i].resend();
            for (k, body) in r {
                self.bus.put_from(i, &k, &body);
            }
        }
        self.pump();
        for v in &mut self.vehicles {
            self.happened.extend(v.tick(now));
        }
    }

    /// The nodes of sector `k`'s side: the sector node (and its gateways) and its vehicles.
    pub fn side_of(&self, k: usize) -> Vec<NodeId> {
        let s = self.sectors.len();
        let name = &self.sectors[k].name;
        std::iter::once(k)
            .chain(
                self.vehicles
                    .iter()
                    .enumerate()
                    .filter(|(_, v)| &v.sector == name)
                    .map(|(i, _)| s + 1 + i),
            )
            .collect()
    }

    /// Delivers until nothing is in flight; every node woken by a delivery handles it.
    pub fn pump(&mut self) {
        loop {
            let ready = self.bus.ready();
            if ready.is_empty() {
                return;
            }
            let sectors = self.sectors.len();
            for n in ready {
                for (key, p) in self.bus.take(n) {
                    let out = if n < sectors {
                        self.sectors[n].on(&key, &p)
                    } else if n == sectors {
                        let (out, h) = self.command.on(&key, &p);
                        self.happened.extend(h);
                        out
                    } else {
                        self.happened
                            .extend(self.vehicles[n - sectors - 1].on(&key, &p));
                        Vec::new()
                    };
                    for (k, body) in out {
                        self.bus.put_from(n, &k, &body);
                    }
                }
            }
        }
    }
}
