//! The live coordination node behind the console: a `node::Node` recording into the store,
//! fed the coastal case study's sensor reports in real time (or `speed` times faster), and
//! the operators' signed decisions. It runs on its own thread; the web side reads the
//! snapshot it publishes after every change and sends it commands.

use crate::users::Role;
use authority::Key;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{mpsc, Arc, RwLock};
use std::time::{Duration, Instant};
use tbcspn::{EventBody, Position, Span, Time, TokenId};

/// What the web side asks the node.
#[derive(Debug)]
pub enum Cmd {
    Decide {
        threat: u64,
        approve: bool,
        reason: String,
        user: String,
        reply: tokio::sync::oneshot::Sender<Result<Value, (u16, String)>>,
    },
    Evidence {
        token: u64,
        reply: tokio::sync::oneshot::Sender<Result<Value, (u16, String)>>,
    },
}

/// Everything the console shows, rebuilt after every change.
#[derive(Clone, Debug, Default)]
pub struct Snapshot {
    pub version: u64,
    pub state: Value,
    pub net: Value,
    pub places: BTreeMap<String, Value>,
    pub transitions: BTreeMap<String, Value>,
    pub queue: Value,
    pub missions: Value,
    pub map: Value,
    pub events: Vec<Value>,
    pub decisions: Vec<Value>,
    pub safety: Vec<Value>,
}

pub struct Shared {
    pub snapshot: RwLock<Snapshot>,
    pub changed: tokio::sync::broadcast::Sender<u64>,
    pub cmds: std::sync::Mutex<mpsc::Sender<Cmd>>,
}

impl std::fmt::Debug for Shared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Shared")
    }
}

#[derive(Debug)]
pub struct LiveConfig {
    pub db: PathBuf,
    pub keys_dir: PathBuf,
    pub speed: f64,
    pub operators: Vec<(String, Role)>,
    /// Faults injected into the simulated executors (`scenario::COMPROMISED_UAV1`), or none.
    pub faults: scenario::FaultPlan,
    /// The operators' keys' period of validity (s of engine time: from, until).
    pub key_valid: (authority::Utc, authority::Utc),
}

const POLICY: &str = include_str!("../../../policies/coastal.toml");
const FLEET: &str = include_str!("../../../vehicles/fleet.toml");
const REGISTRY: &str = include_str!("../../../keys/registry.toml");
const SEA: &str = "[[-8000, 150], [8000, 150], [8000, 9000], [-8000, 9000]]";

fn load_key(dir: &std::path::Path, name: &str) -> Result<Key, String> {
    let path = dir.join(format!("{name}.key"));
    if path.exists() {
        let text = std::fs::read_to_string(&path).map_err(|e| e.to_string())?;
        return Key::from_file(&text).map_err(|e| format!("{}: {e:?}", path.display()));
    }
    std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
    let key = Key::generate(&format!("{name}-console"), &format!("operator/{name}"))
        .map_err(|e| format!("{e:?}"))?;
    std::fs::write(&path, key.to_file()).map_err(|e| e.to_string())?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600));
    }
    Ok(key)
}

/// The sensor reports of the case study, without the decisions bound for the net's authority
/// places: the operator decides here.
fn scenario_lines(spec: &netspec::NetSpec) -> Vec<(f64, String)> {
    let text = scenario::builtin("nominal").map_or("", |b| b.inputs);
    netspec::parse_inputs(text)
        .into_iter()
        .filter_map(Result::ok)
        .filter_map(|ev| {
            let d = ev.token?;
            spec.authority_for(&d.head.topics)
                .is_none()
                .then(|| (ev.at.as_secs_f64(), netspec::draft_line(ev.at, &d)))
        })
        .collect()
}

fn pos(v: Option<&tbcspn::Value>) -> Option<Position> {
    match v {
        Some(tbcspn::Value::Pos(p)) => Some(*p),
        _ => None,
    }
}

/// The mission class the policy delegates (`[delegation] mission_class`): what the
/// console's operators are registered for and decide on.
fn policy_mission_class() -> Result<String, String> {
    let policy: toml::Value = toml::from_str(POLICY).map_err(|e| format!("policy: {e}"))?;
    policy
        .get("delegation")
        .and_then(|d| d.get("mission_class"))
        .and_then(toml::Value::as_str)
        .map(str::to_string)
        .ok_or_else(|| "policy: no [delegation] mission_class".to_string())
}

fn str_of(v: Option<&tbcspn::Value>) -> String {
    match v {
        Some(tbcspn::Value::Str(s)) => s.to_string(),
        _ => String::new(),
    }
}

struct Live {
    node: node::Node,
    spec: netspec::NetSpec,
    keys: BTreeMap<String, Key>,
    started: Instant,
    offset: f64,
    speed: f64,
    script: Vec<(f64, String)>,
    next: usize,
    last_advance: f64,
    nonce: u64,
    decisions: Vec<Value>,
    version: u64,
    faults: scenario::FaultPlan,
    /// Commands already handed to the simulated executors, and what their boards did.
    executed: std::collections::BTreeSet<u64>,
    safety: Vec<Value>,
    /// The mission type operators decide on: the policy's delegated mission class.
    mission_type: String,
}

/// Starts the node thread. Errors (a store that cannot be opened, a key that cannot be read)
/// are returned before anything is served.
pub fn start(cfg: LiveConfig) -> Result<Arc<Shared>, String> {
    let (tx, rx) = mpsc::channel();
    let (changed, _) = tokio::sync::broadcast::channel(64);
    let shared = Arc::new(Shared {
        snapshot: RwLock::new(Snapshot::default()),
        changed,
        cmds: std::sync::Mutex::new(tx),
    });
    let (up_tx, up_rx) = mpsc::channel();
    let s = shared.clone();
    // The node (its store, its delivery callback) lives and dies on this thread.
    std::thread::Builder::new()
        .name("node".into())
        .spawn(move || match Live::open(cfg) {
            Ok(mut live) => {
                live.publish(&s);
                let _ = up_tx.send(Ok(()));
                live.run(rx, &s);
            }
            Err(e) => {
                let _ = up_tx.send(Err(e));
            }
        })
        .map_err(|e| e.to_string())?;
    up_rx
        .recv()
        .map_err(|_| "the node thread ended before starting".to_string())??;
    Ok(shared)
}

impl Live {
    fn open(cfg: LiveConfig) -> Result<Live, String> {
        let mut keys = BTreeMap::new();
        let mut registry = REGISTRY.to_string();
        let mission_type = policy_mission_class()?;
        for (name, role) in &cfg.operators {
            if *role != Role::Operator {
                continue;
            }
            let key = load_key(&cfg.keys_dir, name)?;
            registry.push_str(&format!(
                "\n# Console operator {name}.\n[[key]]\nid = \"{}\"\nholder = \"{}\"\npublic = \"{}\"\nmission_types = [{mission_type:?}]\narea = {SEA}\nvalid_from = \"{}\"\nvalid_until = \"{}\"\n",
                key.id,
                key.holder,
                key.public_hex(),
                cfg.key_valid.0,
                cfg.key_valid.1,
            ));
            keys.insert(name.clone(), key);
        }
        let (node, _) = node::Node::start(
            &cfg.db,
            "nets/coastal.toml",
            scenario::COASTAL_NET,
            &registry,
            Box::new(|_, _, _| true),
        )
        .map_err(|e| format!("{}: {e}", cfg.db.display()))?;
        let spec = scenario::coastal_net().map_err(|e| e.to_string())?;
        let offset = node.engine().now().as_secs_f64();
        let script = scenario_lines(&spec);
        // On a store that already holds a run, the script is not fed again.
        let next = if offset > 0.0 { script.len() } else { 0 };
        Ok(Live {
            node,
            spec,
            keys,
            started: Instant::now(),
            offset,
            speed: cfg.speed.max(0.01),
            script,
            next,
            last_advance: offset,
            nonce: 0,
            decisions: Vec::new(),
            version: 0,
            faults: cfg.faults,
            executed: std::collections::BTreeSet::new(),
            safety: Vec::new(),
            mission_type,
        })
    }

    /// Hands new executor commands to the simulated vehicles (controller → safety board →
    /// motors) and keeps the boards' interventions for the record view.
    fn execute_new(&mut self) {
        let marking = self.node.engine().marking();
        let commands: Vec<Arc<tbcspn::Token>> = scenario::commands_in(&self.spec, &marking)
            .into_iter()
            .filter(|t| !self.executed.contains(&t.id().0))
            .cloned()
            .collect();
        if commands.is_empty() {
            return;
        }
        self.executed.extend(commands.iter().map(|t| t.id().0));
        let refs: Vec<&Arc<tbcspn::Token>> = commands.iter().collect();
        let (_, safety) = scenario::execute(&self.spec, &refs, self.faults, 1);
        self.safety.extend(
            safety
                .iter()
                .map(|e| serde_json::to_value(e).unwrap_or(Value::Null)),
        );
    }

    fn now(&self) -> f64 {
        self.offset + self.started.elapsed().as_secs_f64() * self.speed
    }

    fn run(&mut self, rx: mpsc::Receiver<Cmd>, shared: &Shared) {
        loop {
            let mut changed = false;
            match rx.recv_timeout(Duration::from_millis(50)) {
                Ok(cmd) => self.handle(cmd, shared),
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => return,
            }
            let now = self.now();
            while self.next < self.script.len() && self.script[self.next].0 <= now {
                let line = self.script[self.next].1.clone();
                self.next += 1;
                let _ = self.node.feed(&line);
                changed = true;
            }
            if now - self.last_advance >= 1.0 {
                let at = Time::from_secs_f64(now.floor()).unwrap_or(Time::ZERO);
                if at > self.node.engine().now() {
                    let _ = self.node.feed(&netspec::advance_line(at));
                    changed = true;
                }
                self.last_advance = now.floor();
            }
            if changed {
                // A console's feed is slow: each round is one commit, before it is shown.
                let _ = self.node.flush();
                self.publish(shared);
            }
        }
    }

    fn handle(&mut self, cmd: Cmd, shared: &Shared) {
        match cmd {
            Cmd::Decide {
                threat,
                approve,
                reason,
                user,
                reply,
            } => {
                let r = self.decide(threat, approve, &reason, &user);
                // What the answer reports is already in the snapshot when it arrives.
                self.publish(shared);
                let _ = reply.send(r);
            }
            Cmd::Evidence { token, reply } => {
                let r = self
                    .node
                    .record()
                    .explain(TokenId(token))
                    .map(|e| serde_json::to_value(e).unwrap_or(Value::Null))
                    .ok_or((404, format!("no token #{token}")));
                let _ = reply.send(r);
            }
        }
    }

    fn decide(
        &mut self,
        threat: u64,
        approve: bool,
        reason: &str,
        user: &str,
    ) -> Result<Value, (u16, String)> {
        let key = self
            .keys
            .get(user)
            .ok_or((403, format!("{user} has no signing key")))?;
        // The decision is for the authority place whose declared subjects hold the token.
        let (place, tok) = self
            .spec
            .roles
            .authority
            .iter()
            .find_map(|a| {
                a.subjects
                    .iter()
                    .flat_map(|p| self.node.engine().tokens_in(p))
                    .find(|t| t.id().0 == threat)
                    .map(|t| (a.clone(), t))
            })
            .ok_or((
                409,
                format!("#{threat} is not a live token awaiting a decision"),
            ))?;
        if place.topic.is_empty() {
            return Err((500, format!("authority place {} has no topic", place.place)));
        }
        let now = Time::from_secs_f64(self.now())
            .unwrap_or(Time::ZERO)
            .max(self.node.engine().now());
        self.nonce += 1;
        let target = str_of(tok.payload().get("target"));
        // Signed for this very threat token in this node's deployment: the gate checks the
        // scope against the threat's own position.
        let grant = authority::grant_for(
            &tok,
            authority::evidence_digest_in(self.node.record(), &tok),
            self.node.deployment(),
            if approve { "approve" } else { "deny" },
            &self.mission_type,
            reason,
            self.node.deployment().utc(now),
            self.node.deployment().utc(now.plus(Span(120_000_000))),
            &format!("{}/{}-{}", key.id, now.0, self.nonce),
        );
        let draft = authority::sign_as(key, &grant, &place.label, &place.topic, vec![]);
        let line = netspec::draft_line(now, &draft);
        let before = self.node.record().events().len();
        let missions = self
            .node
            .feed(&line)
            .map_err(|e| (500, format!("the node refused the line: {e}")))?;
        // A decision is recorded durably before the operator is told it was taken.
        self.node
            .flush()
            .map_err(|e| (500, format!("the node could not record the decision: {e}")))?;
        let refused = self.node.record().events()[before..]
            .iter()
            .find_map(|e| match &e.body {
                EventBody::InputRejected { reason, .. } => Some(reason.clone()),
                EventBody::TokenDropped {
                    reason: tbcspn::DropReason::Unauthorised { detail, .. },
                    ..
                } => Some(format!("authorisation refused: {detail}")),
                _ => None,
            });
        let entry = json!({
            "t": now.as_secs_f64(), "user": user, "threat": threat, "target": target,
            "decision": grant.decision, "reason": reason, "key": key.id,
            "missions": missions, "refused": refused,
        });
        self.decisions.push(entry.clone());
        match refused {
            Some(why) => Err((422, why)),
            None => Ok(entry),
        }
    }

    fn publish(&mut self, shared: &Shared) {
        self.execute_new();
        self.version += 1;
        let snap = self.snapshot();
        if let Ok(mut s) = shared.snapshot.write() {
            *s = snap;
        }
        let _ = shared.changed.send(self.version);
    }

    fn snapshot(&self) -> Snapshot {
        let engine = self.node.engine();
        let record = self.node.record();
        let events: Vec<Value> = record
            .events()
            .iter()
            .map(|e| serde_json::to_value(e).unwrap_or(Value::Null))
            .collect();
        let last_firing = record.events().iter().rev().find_map(|e| match &e.body {
            EventBody::Fired(f) => {
                Some(json!({"transition": &**f.transition(), "seq": e.seq, "t": e.t.as_secs_f64()}))
            }
            _ => None,
        });
        let mut places = BTreeMap::new();
        let mut counts = serde_json::Map::new();
        for (name, tokens) in engine.marking() {
            counts.insert(name.to_string(), json!(tokens.len()));
            let ts: Vec<Value> = tokens
                .iter()
                .map(|t| {
                    json!({
                        "id": t.id().0, "label": t.label(), "source": t.source(),
                        "confidence": t.confidence(), "t": t.t().as_secs_f64(),
                        "ttl": t.ttl().as_secs_f64(), "expiry": t.expiry().as_secs_f64(),
                        "payload": serde_json::to_value(t.payload()).unwrap_or(Value::Null),
                        "provenance": t.provenance().iter().map(|p| p.0).collect::<Vec<_>>(),
                    })
                })
                .collect();
            // Tokens that were here and left (consumed or expired), newest last: the place
            // over time.
            let history: Vec<Value> = record
                .events()
                .iter()
                .filter_map(|e| match &e.body {
                    EventBody::TokenEntered { token, places } if places.iter().any(|p| **p == *name) => {
                        Some(json!({"id": token.id().0, "label": token.label(), "t": token.t().as_secs_f64(), "expiry": token.expiry().as_secs_f64()}))
                    }
                    EventBody::Fired(f) => f
                        .produced()
                        .find(|(p, _)| **p == *name)
                        .map(|(_, t)| json!({"id": t.id().0, "label": t.label(), "t": t.t().as_secs_f64(), "expiry": t.expiry().as_secs_f64()})),
                    _ => None,
                })
                .collect();
            places.insert(
                name.to_string(),
                json!({"place": &*name, "tokens": ts, "history": history}),
            );
        }
        let mut transitions = BTreeMap::new();
        for t in &self.spec.transitions {
            let why = match engine.why_not(&t.name) {
                Some(Ok(ids)) => {
                    json!({"enabled": true, "tokens": ids.iter().map(|i| i.0).collect::<Vec<_>>()})
                }
                Some(Err(b)) => json!({"enabled": false, "blocked": b}),
                None => Value::Null,
            };
            let recent: Vec<Value> = events
                .iter()
                .filter(|e| e["kind"] == "fired" && e["transition"] == t.name.as_str())
                .rev()
                .take(10)
                .cloned()
                .collect();
            transitions.insert(
                t.name.clone(),
                json!({
                    "name": t.name, "doc": t.doc, "priority": t.priority, "guard": t.guard,
                    "window": t.window.map(|w| json!({"rule": w.name(), "bound_s": w.bound().as_secs_f64()})),
                    "inputs": t.inputs.iter().map(|a| &a.place).collect::<Vec<_>>(),
                    "reads": t.reads.iter().map(|a| &a.place).collect::<Vec<_>>(),
                    "inhibitors": t.inhibitors.iter().map(|i| &i.place).collect::<Vec<_>>(),
                    "outputs": t.outputs.iter().map(|o| &o.place).collect::<Vec<_>>(),
                    "why_not": why, "recent": recent,
                }),
            );
        }
        let decided = |id: u64| -> Vec<Value> {
            self.decisions
                .iter()
                .filter(|d| d["threat"] == id)
                .cloned()
                .collect()
        };
        // What awaits a decision: the live subjects of the net's authority places.
        let subjects: Vec<&str> = self
            .spec
            .roles
            .authority
            .iter()
            .flat_map(|a| a.subjects.iter().map(String::as_str))
            .collect();
        let queue: Vec<Value> = subjects
            .iter()
            .flat_map(|p| engine.tokens_in(p))
            .map(|t| {
                json!({
                    "id": t.id().0, "label": t.label(), "target": str_of(t.payload().get("target")),
                    "confidence": t.confidence(), "t": t.t().as_secs_f64(), "expiry": t.expiry().as_secs_f64(),
                    "evidence": record.explain(t.id()).map(|e| serde_json::to_value(e).unwrap_or(Value::Null)),
                    "decisions": decided(t.id().0),
                })
            })
            .collect();
        let missions: Vec<Value> = self
            .spec
            .roles
            .missions
            .iter()
            .flat_map(|(label, id_field)| {
                record
                    .tokens_labelled(label)
                    .into_iter()
                    .map(move |m| (m, id_field))
            })
            .map(|(m, id_field)| {
                json!({
                    "id": m.id().0, "mission_id": str_of(m.payload().get(id_field.as_str())),
                    "target": str_of(m.payload().get("target")),
                    "authorised_by": str_of(m.payload().get("authorised_by")),
                    "t": m.t().as_secs_f64(),
                    "evidence": record.explain(m.id()).map(|e| serde_json::to_value(e).unwrap_or(Value::Null)),
                })
            })
            .collect();
        let state = json!({
            "now": engine.now().as_secs_f64(), "clock": self.now(), "speed": self.speed,
            "version": self.version, "head": self.node.head().0, "head_hash": self.node.head().1,
            "counts": counts, "last_firing": last_firing, "events": events.len(),
            "awaiting": queue.len(), "missions": missions.len(),
        });
        Snapshot {
            version: self.version,
            state,
            net: self.net(),
            places,
            transitions,
            queue: Value::Array(queue),
            missions: Value::Array(missions),
            map: self.map(),
            events,
            decisions: self.decisions.clone(),
            safety: self.safety.clone(),
        }
    }

    fn net(&self) -> Value {
        json!({
            "name": self.spec.name,
            "places": self.spec.places.iter().map(|p| json!({"name": p.name, "doc": p.doc, "topics": p.topics.iter().map(|t| &t.0).collect::<Vec<_>>()})).collect::<Vec<_>>(),
            "transitions": self.spec.transitions.iter().map(|t| json!({
                "name": t.name,
                "inputs": t.inputs.iter().map(|a| &a.place).collect::<Vec<_>>(),
                "reads": t.reads.iter().map(|a| &a.place).collect::<Vec<_>>(),
                "inhibitors": t.inhibitors.iter().map(|i| &i.place).collect::<Vec<_>>(),
                "outputs": t.outputs.iter().map(|o| &o.place).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
        })
    }

    fn map(&self) -> Value {
        let engine = self.node.engine();
        let record = self.node.record();
        let policy: toml::Value = toml::from_str(POLICY).unwrap_or(toml::Value::Integer(0));
        let zones = policy
            .get("zone")
            .cloned()
            .unwrap_or(toml::Value::Array(vec![]));
        let fleet: toml::Value = toml::from_str(FLEET).unwrap_or(toml::Value::Integer(0));
        // A track is every token naming it (`track_id` or `target`); its interpretation is
        // the furthest label any of them reached, "furthest" read from the net: the later
        // its place in the net file, the further (a mission beyond its subject beyond the
        // evidence), the track's own observations last.
        let place_rank = |label: &str| -> usize {
            self.spec
                .transitions
                .iter()
                .flat_map(|t| &t.outputs)
                .filter(|o| o.label == label)
                .filter_map(|o| self.spec.places.iter().position(|p| p.name == o.place))
                .max()
                .unwrap_or(0)
        };
        let names = |t: &tbcspn::Token| -> Vec<String> {
            ["track_id", "target"]
                .iter()
                .map(|f| str_of(t.payload().get(f)))
                .filter(|s| !s.is_empty())
                .collect()
        };
        let live_ids: std::collections::BTreeSet<u64> = self
            .spec
            .places
            .iter()
            .flat_map(|p| engine.tokens_in(&p.name))
            .map(|t| t.id().0)
            .collect();
        // Per track: latest fix (time, position, live), and the furthest label (rank, label).
        let mut tracks: BTreeMap<String, (f64, Position, bool, usize, String)> = BTreeMap::new();
        let mut seen: Vec<&Arc<tbcspn::Token>> = record.tokens().collect();
        seen.sort_by_key(|t| t.id());
        for t in seen {
            let Some(p) = pos(t.payload().get("pos")) else {
                continue;
            };
            for id in names(t) {
                let rank = place_rank(t.label());
                let e = tracks
                    .entry(id)
                    .or_insert((f64::MIN, p, false, 0, String::new()));
                if t.t().as_secs_f64() >= e.0 {
                    (e.0, e.1) = (t.t().as_secs_f64(), p);
                }
                e.2 |= live_ids.contains(&t.id().0);
                if rank >= e.3 {
                    (e.3, e.4) = (rank, t.label().to_string());
                }
            }
        }
        let roles = &self.spec.roles;
        let produced = |label: &str| {
            self.spec
                .transitions
                .iter()
                .flat_map(|t| &t.outputs)
                .any(|o| o.label == label)
        };
        let tracks: Vec<Value> = tracks
            .into_iter()
            .map(|(id, (t, p, live, _, label))| {
                // What the net has made of it, by its declarations: a mission, a subject of
                // decision, fused evidence, or only observations; lost once nothing of it is
                // live and it never became a mission.
                let stage = if roles.is_mission(&label) {
                    "mission"
                } else if !live {
                    "lost"
                } else if roles.is_subject_label(&label) {
                    "subject"
                } else if produced(&label) {
                    "evidence"
                } else {
                    "observation"
                };
                json!({"track": id, "t": t, "pos": [p.e_m, p.n_m, p.u_m], "interpretation": label, "stage": stage, "live": live})
            })
            .collect();
        // What the vehicles are doing: live tokens of the net's declared tasks and commands,
        // drawn to the task's first position field or the command's declared goal.
        let vehicle_field = roles
            .tasks
            .first()
            .map_or("vehicle", |k| k.vehicle.as_str());
        let mission_of = |t: &tbcspn::Token| {
            roles
                .tasks
                .iter()
                .map(|k| str_of(t.payload().get(k.mission.as_str())))
                .find(|m| !m.is_empty())
                .unwrap_or_default()
        };
        let tasks: Vec<Value> = self
            .spec
            .places
            .iter()
            .flat_map(|p| engine.tokens_in(&p.name))
            .filter_map(|t| {
                let (vehicle, to) = if let Some(k) = roles.task(t.label()) {
                    let to = t.payload().iter().find_map(|(_, v)| pos(Some(v)));
                    (k.vehicle.as_str(), to)
                } else if let Some(c) = roles.command(t.label()) {
                    (vehicle_field, pos(t.payload().get(c.goal.as_str())))
                } else {
                    return None;
                };
                Some(json!({
                    "vehicle": str_of(t.payload().get(vehicle)), "label": t.label(),
                    "role": str_of(t.payload().get("role")), "command": str_of(t.payload().get("command")),
                    "mission_id": mission_of(&t),
                    "to": to.map(|p| vec![p.e_m, p.n_m, p.u_m]),
                }))
            })
            .collect();
        json!({
            "frame": "metres east / north of the coordination site; shoreline at n = 0, sea to the north",
            "coastline": [[-8000, 0], [8000, 0]],
            "sensors": [
                {"name": "radar/coastal-1", "kind": "radar", "pos": [0, 0]},
                {"name": "rf/passive-1", "kind": "rf", "pos": [0, 0]},
            ],
            "zones": serde_json::to_value(zones).unwrap_or(Value::Null),
            "vehicles": serde_json::to_value(fleet.get("vehicle").cloned().unwrap_or(toml::Value::Array(vec![]))).unwrap_or(Value::Null),
            "tracks": tracks,
            "tasks": tasks,
        })
    }
}
