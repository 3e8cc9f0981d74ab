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

use crate::bus::{Bus, Delivery, NodeId};
use crate::keys;
use netspec::{input_line, parse_inputs, NetSpec};
use std::collections::BTreeSet;
use std::sync::Arc;
use tbcspn::{Config, Engine, EventBody, Time, Token};

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Routing {
    Hierarchical,
    Flat,
}

/// A vehicle of a sector.
#[derive(Clone, Debug)]
pub struct Vehicle {
    pub id: String,
    pub sector: usize,
    pub node: NodeId,
    /// Its task key, the only one it acts on.
    pub key: Arc<str>,
    /// Tasks it received.
    pub tasks: Vec<String>,
}

struct Sector {
    name: String,
    node: NodeId,
    engine: Engine,
    vehicles: Vec<usize>,
}

struct Command {
    node: NodeId,
    engine: Engine,
    /// Targets already authorised (one mission per target).
    authorised: BTreeSet<String>,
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
}

pub struct Deployment<B: Bus> {
    pub bus: B,
    pub routing: Routing,
    sectors: Vec<Sector>,
    command: Command,
    pub vehicles: Vec<Vehicle>,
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

/// The command node's net: the coastal net with its ConfirmedThreat place fed by the
/// coordination topic its sectors forward on.
pub fn command_spec(sector: &NetSpec) -> NetSpec {
    let mut s = sector.clone();
    for p in &mut s.places {
        if p.name == "confirmed_threat" {
            p.topics.push(("coord/threat".into(), 0.0));
        }
    }
    s
}

fn payload_str(t: &Token, k: &str) -> String {
    match t.payload().get(k) {
        Some(tbcspn::Value::Str(s)) => s.to_string(),
        _ => String::new(),
    }
}

impl<B: Bus> Deployment<B> {
    /// `sectors` sectors of `per_sector` vehicles each (two UAVs, then UGVs, by sector).
    pub fn new(
        mut bus: B,
        routing: Routing,
        spec: &NetSpec,
        sectors: usize,
        per_sector: usize,
    ) -> Result<Deployment<B>, DeployError> {
        let cmd_spec = command_spec(spec);
        let mut s = Vec::new();
        let mut vehicles = Vec::new();
        for k in 0..sectors {
            let name = format!("s{k}");
            let mut vs = Vec::new();
            for j in 0..per_sector {
                vs.push(vehicles.len());
                let id = format!("{}-{name}-{j}", if j < 2 { "uav" } else { "ugv" });
                vehicles.push(Vehicle {
                    key: Arc::from(keys::task(&name, &id)),
                    id,
                    sector: k,
                    node: 0,
                    tasks: Vec::new(),
                });
            }
            s.push(Sector {
                name,
                node: k,
                engine: Engine::new(spec.build().map_err(DeployError::Net)?, config()),
                vehicles: vs,
            });
        }
        let command = Command {
            node: sectors,
            engine: Engine::new(cmd_spec.build().map_err(DeployError::Net)?, config()),
            authorised: BTreeSet::new(),
        };
        for (i, v) in vehicles.iter_mut().enumerate() {
            v.node = sectors + 1 + i;
        }
        match routing {
            Routing::Hierarchical => {
                for x in &s {
                    bus.subscribe(x.node, &format!("gswarm/{}/sensor/**", x.name));
                }
                bus.subscribe(command.node, "gswarm/*/coord/**");
                bus.subscribe(command.node, "gswarm/*/summary");
                for v in &vehicles {
                    bus.subscribe(v.node, &keys::task(&s[v.sector].name, &v.id));
                }
            }
            Routing::Flat => {
                for n in 0..sectors + 1 + vehicles.len() {
                    bus.subscribe(n, "gswarm/**");
                }
            }
        }
        Ok(Deployment {
            bus,
            routing,
            sectors: s,
            command,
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
        self.bus.put(&key, line.as_bytes());
    }

    /// Each sector's availability summary (once a simulated second, say).
    pub fn summaries(&mut self, at: Time) {
        for k in 0..self.sectors.len() {
            let s = &self.sectors[k];
            let free = s
                .vehicles
                .iter()
                .filter(|v| self.vehicles[**v].tasks.is_empty())
                .count();
            let body =
                serde_json::json!({"at": at.as_secs_f64(), "sector": s.name, "available": free})
                    .to_string();
            let key = keys::summary(&s.name);
            self.bus.put(&key, body.as_bytes());
        }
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
                let msgs = self.bus.take(n);
                if n < sectors {
                    for (key, p) in msgs {
                        self.sector_receives(n, &key, &p);
                    }
                } else if n == self.command.node {
                    for (key, p) in msgs {
                        self.command_receives(&key, &p);
                    }
                } else {
                    self.vehicle_receives(n - sectors - 1, msgs);
                }
            }
        }
    }

    fn vehicle_receives(&mut self, i: usize, msgs: Vec<Delivery>) {
        for (key, p) in msgs {
            if *key != *self.vehicles[i].key {
                continue;
            }
            let text = String::from_utf8_lossy(&p);
            let mission = parse_inputs(&text)
                .into_iter()
                .filter_map(Result::ok)
                .filter_map(|e| e.token)
                .map(|d| match d.payload.get("mission_id") {
                    Some(tbcspn::Value::Str(s)) => s.to_string(),
                    _ => String::new(),
                })
                .next()
                .unwrap_or_default();
            self.vehicles[i].tasks.push(mission.clone());
            self.happened.push(Happening::Task {
                vehicle: self.vehicles[i].id.clone(),
                mission_id: mission,
            });
        }
    }

    fn sector_receives(&mut self, k: usize, key: &str, payload: &[u8]) {
        // Under flat routing a sector sees every sensor report: it reads the key, and only
        // its own reports go into its net.
        let own = format!("gswarm/{}/sensor/", self.sectors[k].name);
        if !key.starts_with(&own) {
            return;
        }
        let text = String::from_utf8_lossy(payload);
        let mut up = Vec::new();
        for ev in parse_inputs(&text).into_iter().filter_map(Result::ok) {
            let Some(d) = ev.token else { continue };
            let e = &mut self.sectors[k].engine;
            let _ = e.inject(ev.at, d);
            for x in e.take_events() {
                if let EventBody::Fired(f) = &x.body {
                    for (_, t) in f.produced() {
                        if matches!(t.label(), "CandidateTarget" | "ConfirmedThreat") {
                            up.push((x.t, t.clone()));
                        }
                    }
                }
            }
        }
        for (at, t) in up {
            let key = keys::coord(&self.sectors[k].name, t.label());
            let line = input_line(at, &t);
            self.bus.put(&key, line.as_bytes());
        }
    }

    fn command_receives(&mut self, key: &str, payload: &[u8]) {
        let parts: Vec<&str> = key.split('/').collect();
        if parts.len() != 4 || parts[2] != "coord" || parts[3] != "ConfirmedThreat" {
            return; // summaries, candidates: situational awareness only here
        }
        let Some(k) = self.sectors.iter().position(|s| s.name == parts[1]) else {
            return;
        };
        let text = String::from_utf8_lossy(payload);
        for ev in parse_inputs(&text).into_iter().filter_map(Result::ok) {
            let Some(d) = ev.token else { continue };
            let target = match d.payload.get("target") {
                Some(tbcspn::Value::Str(s)) => s.to_string(),
                _ => continue,
            };
            let now = ev.at.max(self.command.engine.now());
            let _ = self.command.engine.inject(now, d);
            // The command's supervisor: interception over the sea approaches is delegated.
            if self.command.authorised.insert(target.clone()) {
                let auth = format!(
                    r#"{{"at": {s}, "token": {{"label": "Authorisation", "topics": ["supervisor/authorisation"], "source": "delegation:command", "confidence": 1.0, "ttl_s": 120, "payload": {{"decision": "approve", "mission_type": "intercept", "target": "{target}", "reason": "delegated"}}}}}}"#,
                    s = now.as_secs_f64()
                );
                if let Some(Ok(a)) = parse_inputs(&auth).pop() {
                    if let Some(t) = a.token {
                        let _ = self.command.engine.inject(now, t);
                    }
                }
            }
            let mut tasks = Vec::new();
            for x in self.command.engine.take_events() {
                if let EventBody::Fired(f) = &x.body {
                    for (_, t) in f.produced() {
                        match t.label() {
                            "InterceptMission" => self.happened.push(Happening::Mission {
                                mission_id: payload_str(t, "mission_id"),
                                target: payload_str(t, "target"),
                                at: x.t,
                            }),
                            "UAVTask" | "UGVTask" => tasks.push((x.t, t.clone())),
                            _ => {}
                        }
                    }
                }
            }
            self.dispatch(k, tasks);
        }
    }

    /// The command's worker assignment: the net names roles (uav-1 intercepts, uav-2
    /// shadows, ugv-1 observes); the sector's own vehicles take them.
    fn dispatch(&mut self, k: usize, tasks: Vec<(Time, Arc<Token>)>) {
        for (at, t) in tasks {
            let role_vehicle = payload_str(&t, "vehicle");
            let slot = match role_vehicle.as_str() {
                "uav-1" => 0,
                "uav-2" => 1,
                _ => 2,
            };
            let vs = &self.sectors[k].vehicles;
            let Some(v) = vs.get(slot.min(vs.len().saturating_sub(1))) else {
                continue;
            };
            let key = keys::task(&self.sectors[k].name, &self.vehicles[*v].id);
            let line = input_line(at, &t);
            self.bus.put(&key, line.as_bytes());
        }
    }
}
