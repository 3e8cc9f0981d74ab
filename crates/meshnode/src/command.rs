//! The command role: threats forwarded by the sectors decided under a standing delegation,
//! missions released, tasks sent to the vehicles until each acknowledges. Without a store it
//! is the simulated command node (`mesh::deploy::CommandNode`, public keys); with one it is a
//! `node::Node`: every threat, authorisation and event recorded, and, started again on the
//! same store, it replays it, finishes any dispatch a crash interrupted, and sends every task
//! of every stored mission again until acknowledged (the vehicles act on a mission once).

use crate::{EverySecond, Files, RoleError, Said, Start};
use mesh::bus::{Bus, NodeId};
use mesh::deploy::{CommandNode, Happening, Routing, Seals};
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::rc::Rc;
use std::sync::Arc;
use tbcspn::{Token, Value};

/// The simulated command node: its keys are the simulated deployment's.
#[derive(Debug)]
pub struct SimulatedCommand {
    node: CommandNode,
    sectors: Vec<String>,
    clock_s: f64,
    id: NodeId,
    heartbeat: EverySecond,
}

impl SimulatedCommand {
    pub(crate) fn start<B: Bus>(
        s: &Start<'_>,
        spec: &netspec::NetSpec,
        bus: &mut B,
    ) -> Result<SimulatedCommand, RoleError> {
        let c = s.config;
        // Real keys belong to a recording command node.
        if c.key.is_some() || c.registry.is_some() || c.relay_key.is_some() {
            return Err(RoleError::Config(
                "a command node with `key`, `relay_key` or `registry` needs `db` (without one it is the simulated command node)".into(),
            ));
        }
        let node = CommandNode::new(spec, mesh::deploy::simulated_command(&c.sectors))?;
        for e in CommandNode::subscriptions(c.routing.routing()) {
            bus.subscribe(s.id, &e);
        }
        Ok(SimulatedCommand {
            node,
            sectors: c.sectors.clone(),
            clock_s: c.clock_s,
            id: s.id,
            heartbeat: EverySecond::default(),
        })
    }

    pub(crate) fn step<B: Bus>(&mut self, bus: &mut B, now_s: f64, said: &mut Vec<Said>) {
        if self.heartbeat.due(now_s) {
            for (k, body) in self.node.heartbeats(&self.sectors, self.clock_s + now_s) {
                bus.put_from(self.id, &k, &body);
            }
        }
        for (key, p) in bus.take(self.id) {
            let (out, happened) = self.node.on(&key, &p);
            for h in happened {
                if let Happening::Mission {
                    mission_id, target, ..
                } = h
                {
                    said.push(Said::Mission {
                        mission: mission_id,
                        target,
                    });
                }
            }
            for (k, body) in out {
                said.push(Said::TaskSent {
                    task_sent: k.clone(),
                });
                bus.put_from(self.id, &k, &body);
            }
        }
    }
}

/// Tasks sent and not yet acknowledged, by task key and mission id: the line to send again.
type Unacked = BTreeMap<(String, String), Vec<u8>>;

/// What the node's delivery (called inside the engine's dispatch) shares with the loop.
#[derive(Debug, Default)]
struct Shared {
    /// Targets and the sector whose ConfirmedThreat named them.
    sectors: BTreeMap<String, String>,
    unacked: Unacked,
    /// Tasks a delivery made, put on the bus as soon as the call that made them returns.
    outbox: Vec<(String, Vec<u8>)>,
    said: Vec<Said>,
}

/// Who signs the automaton's decisions, and on what terms.
struct Signer {
    key: authority::Key,
    /// The standing delegation a person signed for `key`, carried in every decision.
    delegation: Option<String>,
    mission_type: String,
    reason: String,
    /// Makes every decision's nonce unique across restarts: it starts above the inputs
    /// already stored, and each decision is stored as an input.
    nonce: u64,
}

/// The command node on a store.
pub struct RecordingCommand {
    node: node::Node,
    shared: Rc<RefCell<Shared>>,
    relay: Seals,
    roles: netspec::Roles,
    signer: Signer,
    heartbeat_to: Vec<String>,
    clock_s: f64,
    id: NodeId,
    every_second: EverySecond,
}

impl std::fmt::Debug for RecordingCommand {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordingCommand")
            .field("id", &self.id)
            .field("unacked", &self.shared.borrow().unacked.len())
            .finish_non_exhaustive()
    }
}

/// What a recording command node's configuration must name, read.
fn signer(s: &mut Start<'_>) -> Result<(Signer, String, authority::Registry), RoleError> {
    let need = |what: &str| RoleError::Config(format!("a recording command node needs `{what}`"));
    let Files {
        key,
        registry,
        delegation,
        ..
    } = &mut s.files;
    let key = key.take().ok_or_else(|| need("key"))?;
    let (registry_text, registry) = registry.take().ok_or_else(|| need("registry"))?;
    // What the automaton decides: the first mission type of its standing delegation, or of
    // its own key if it has authority of its own.
    let (delegation, mission_type, reason) = match delegation {
        Some(text) => {
            let d = authority::Delegation::parse(text.trim())
                .map_err(|e| RoleError::Config(format!("delegation: {e}")))?;
            (
                Some(text.trim().to_string()),
                d.mission_types.first().cloned().unwrap_or_default(),
                format!("standing delegation: {}", d.reason),
            )
        }
        None => {
            let own = registry
                .keys
                .iter()
                .find(|k| k.id == key.id)
                .and_then(|k| k.mission_types.first().cloned())
                .unwrap_or_default();
            (None, own, format!("decided by {}", key.id))
        }
    };
    let signer = Signer {
        key,
        delegation,
        mission_type,
        reason,
        nonce: 0,
    };
    Ok((signer, registry_text, registry))
}

/// The deployment a new store is created as: seals are bound to it (configure the same
/// `deployment` and `epoch` on its sectors and vehicles).
fn deployment(s: &Start<'_>) -> Result<authority::Deployment, RoleError> {
    let c = s.config;
    match (&c.deployment, c.epoch()?) {
        (Some(id), epoch) => Ok(authority::Deployment::new(
            id,
            epoch.unwrap_or(s.default_epoch),
        )),
        (None, None) => Err(RoleError::Config(
            "a recording command node needs `deployment` (and `epoch`): its sectors and vehicles seal their messages for it".into(),
        )),
        (None, Some(_)) => Err(RoleError::Config("`epoch` needs `deployment`".into())),
    }
}

/// The delivery the node calls between the two phases of a mission's dispatch: the
/// mission's tasks sealed for its sector's vehicles, queued for the bus and kept until
/// acknowledged. A put handed to the middleware may still be in its queue when the process
/// dies, so "published" is not "delivered": after a restart every task of every stored
/// mission goes again.
fn deliver(shared: Rc<RefCell<Shared>>, relay: Seals, roles: netspec::Roles) -> node::Deliver {
    Box::new(move |mission_id: &str, m: &Token, tasks: &[Arc<Token>]| {
        let Some(Value::Str(target)) = m.payload().get("target") else {
            return false;
        };
        let Ok(mut sh) = shared.try_borrow_mut() else {
            return false;
        };
        let Some(s) = sh.sectors.get(&**target).cloned() else {
            return false;
        };
        for (k, body) in task_lines(&relay, &roles, &s, tasks) {
            sh.outbox.push((k.clone(), body.clone()));
            sh.unacked.insert((k, mission_id.to_string()), body);
        }
        sh.said.push(Said::Delivered {
            delivered: mission_id.to_string(),
            target: target.to_string(),
        });
        true
    })
}

impl RecordingCommand {
    pub(crate) fn start<B: Bus>(
        s: &mut Start<'_>,
        spec: &netspec::NetSpec,
        bus: &mut B,
        said: &mut Vec<Said>,
    ) -> Result<RecordingCommand, RoleError> {
        let c = s.config;
        let db =
            c.db.clone()
                .ok_or_else(|| RoleError::Config("a recording command node needs `db`".into()))?;
        let (mut signer, registry_text, registry) = signer(s)?;
        let dep = deployment(s)?;
        let resume = crate::resume_anchors(c, &db)?;
        let anchors = resume.anchors;
        let shared = Rc::new(RefCell::new(Shared {
            sectors: sectors_in_store(&db, &anchors)?,
            ..Shared::default()
        }));
        let net = mesh::deploy::command_net_text(spec)?;
        let roles = mesh::deploy::command_spec(spec)?.roles;
        // The relay key its tasks are sealed with: its own key file, or the simulated one
        // (which only vehicles without a registry of their own accept); seals bound to the
        // store's deployment, checked against the node's registry.
        let relay = Seals {
            key: Some(Arc::new(
                s.files
                    .relay_key
                    .take()
                    .unwrap_or_else(mesh::deploy::simulated_command_relay_key),
            )),
            deployment: dep.id.clone(),
            epoch: dep.epoch,
            registry: Arc::new(registry),
        };
        let (mut node, rec) = node::Node::start_with(
            &db,
            "nets/command.toml",
            &net,
            &registry_text,
            Some(&dep),
            node::OnRegistry::Keep,
            &anchors,
            node::ClockAsked {
                clock: node::InputClock::Feed,
                insisted: false,
            },
            deliver(shared.clone(), relay.clone(), roles.clone()),
        )
        .map_err(|e| RoleError::Store(format!("{}: {e}", db.display())))?;
        if let Some((p, heads)) = resume.heads {
            node.keep_heads(&p, heads)
                .map_err(|e| RoleError::Store(format!("{}: {e}", p.display())))?;
        }
        signer.nonce = rec.inputs;
        said.push(Said::Resumed {
            recovered_inputs: rec.inputs,
            dispatched_now: rec.dispatched_now,
            redelivered: rec.redelivered,
        });
        for e in CommandNode::subscriptions(Routing::Hierarchical) {
            bus.subscribe(s.id, &e);
        }
        bus.subscribe(s.id, "gswarm/*/vehicle/*/ack");
        let mut me = RecordingCommand {
            node,
            shared,
            relay,
            roles,
            signer,
            heartbeat_to: c.sectors.clone(),
            clock_s: c.clock_s,
            id: s.id,
            every_second: EverySecond::default(),
        };
        me.resend_stored_missions();
        // What the recovery's own dispatches made goes now.
        me.drain(bus, said);
        Ok(me)
    }

    /// Restarted: the missions already in the store go again until acknowledged.
    fn resend_stored_missions(&mut self) {
        let mut sh = self.shared.borrow_mut();
        let missions = self
            .roles
            .missions
            .iter()
            .flat_map(|(label, _)| self.node.record().tokens_labelled(label));
        for m in missions {
            let Some(Value::Str(target)) = m.payload().get("target") else {
                continue;
            };
            let id = node::mission_id(&self.roles, m);
            let Some(s) = sh.sectors.get(&**target).cloned() else {
                continue;
            };
            for (k, body) in task_lines(&self.relay, &self.roles, &s, &self.node.tasks_of(&id)) {
                sh.unacked.insert((k, id.clone()), body);
            }
        }
    }

    /// Puts what the deliveries queued, and hands on what they said.
    fn drain<B: Bus>(&mut self, bus: &mut B, said: &mut Vec<Said>) {
        let mut sh = self.shared.borrow_mut();
        for (k, body) in sh.outbox.drain(..) {
            bus.put_from(self.id, &k, &body);
        }
        said.append(&mut sh.said);
    }

    pub(crate) fn step<B: Bus>(
        &mut self,
        bus: &mut B,
        now_s: f64,
        said: &mut Vec<Said>,
    ) -> Result<(), RoleError> {
        if self.every_second.due(now_s) {
            let at = self.clock_s + now_s;
            for (k, body) in mesh::deploy::heartbeats(&self.relay, &self.heartbeat_to, at) {
                bus.put_from(self.id, &k, &body);
            }
            for ((k, _), body) in &self.shared.borrow().unacked {
                bus.put_from(self.id, k, body);
            }
        }
        // Seals are opened at this node's own clock: a key's period is never checked
        // against a time another node sent (the engine's now follows the forwards' times).
        let at = self.clock_s + now_s;
        for (k, p) in bus.take(self.id) {
            if let Some(task_key) = k.strip_suffix("/ack").filter(|t| t.contains("/vehicle/")) {
                self.on_task_ack(task_key, &k, &p, at, said);
            } else {
                self.on_forward(bus, &k, &p, at, said)?;
            }
            self.drain(bus, said);
        }
        // What arrived in this round is one group commit.
        self.node.flush()?;
        Ok(())
    }

    /// Only the vehicle's own sealed acknowledgement ends the resending (a forged one would
    /// keep a vehicle that missed its task from ever getting it).
    fn on_task_ack(&mut self, task_key: &str, k: &str, p: &[u8], at: f64, said: &mut Vec<Said>) {
        let vehicle = task_key.rsplit('/').next().unwrap_or("");
        match self
            .relay
            .open(k, p, at, &mesh::deploy::vehicle_holder(vehicle))
        {
            Ok(mission) => {
                self.shared
                    .borrow_mut()
                    .unacked
                    .remove(&(format!("{task_key}/task"), mission));
            }
            Err((kind, detail)) => said.push(Said::Refused {
                refused: kind,
                key: k.to_string(),
                detail,
            }),
        }
    }

    /// A message refused: recorded in the store with why, and said; nothing follows.
    fn refuse(
        &mut self,
        k: &str,
        p: &[u8],
        kind: &'static str,
        detail: String,
        said: &mut Vec<Said>,
    ) -> Result<(), RoleError> {
        let why = format!("forward on {k} refused ({kind}): {detail}");
        self.node.refuse(&String::from_utf8_lossy(p), &why)?;
        said.push(Said::Refused {
            refused: kind,
            key: k.to_string(),
            detail,
        });
        Ok(())
    }

    /// A sector's forward: only what a registered sector sealed, under its own name, about a
    /// label the net decides on; recorded once, acknowledged once durable, then decided.
    fn on_forward<B: Bus>(
        &mut self,
        bus: &mut B,
        k: &str,
        p: &[u8],
        at: f64,
        said: &mut Vec<Said>,
    ) -> Result<(), RoleError> {
        let parts: Vec<&str> = k.split('/').collect();
        // The subscriptions also carry the sectors' summaries and the net's other
        // coordination labels, which are not the command node's to decide.
        if parts.len() != 4 || parts[2] != "coord" || !self.roles.is_subject_label(parts[3]) {
            return Ok(());
        }
        let (sector, label) = (parts[1], parts[3]);
        let text = match mesh::deploy::unseal_forward(&self.relay, k, at, sector, p) {
            Ok(line) => line,
            Err((kind, detail)) => return self.refuse(k, p, kind, detail, said),
        };
        let draft = match netspec::parse_inputs(&text).pop() {
            Some(Ok(netspec::InputEvent {
                token: Some(d), at, ..
            })) => (at, d),
            _ => {
                let detail = "not one token line".to_string();
                return self.refuse(k, p, "malformed", detail, said);
            }
        };
        let Some(Value::Str(target)) = draft.1.payload.get("target").cloned() else {
            return self.refuse(k, p, "malformed", "no target".into(), said);
        };
        let target = target.to_string();
        let threat_known = self.has(label, &target);
        let authorised = self
            .roles
            .authority
            .iter()
            .any(|a| self.has(&a.label, &target));
        // The sector stops resending once acknowledged: only what is durable here is.
        let ack = mesh::keys::ack(sector);
        let ack_body = self.relay.seal(&ack, &target);
        // Already recorded (sent again after a partition or a restart): nothing twice.
        if threat_known && authorised {
            bus.put_from(self.id, &ack, &ack_body);
            return Ok(());
        }
        self.shared
            .borrow_mut()
            .sectors
            .insert(target.clone(), sector.to_string());
        let now = draft.0.max(self.node.engine().now());
        if !threat_known {
            // The sector's seal goes into the record beside the line it vouches for: the
            // store alone then shows who sent what the command node decided on.
            let sealed = serde_json::json!({
                "from": format!("sector/{sector}"),
                "key": k,
                "sealed": String::from_utf8_lossy(p),
                "opened_at_s": at,
            });
            self.node.record_world(node::World::Sealed, &sealed)?;
            let released = self.node.feed(&netspec::draft_line(now, &draft.1))?;
            self.node.flush()?;
            say_released(released, &target, said);
        }
        bus.put_from(self.id, &ack, &ack_body);
        self.decide(&target, now, said)
    }

    /// Whether the record holds a `label` token about `target`.
    fn has(&self, label: &str, target: &str) -> bool {
        self.node
            .record()
            .tokens_labelled(label)
            .iter()
            .any(|t| matches!(t.payload().get("target"), Some(Value::Str(s)) if **s == *target))
    }

    /// The supervisor's standing delegation: a decision signed for the live threat token,
    /// which the node's gate checks against that threat's own position.
    fn decide(
        &mut self,
        target: &str,
        now: tbcspn::Time,
        said: &mut Vec<Said>,
    ) -> Result<(), RoleError> {
        let kind = &self.signer.mission_type;
        let Some((subject, a)) = self.roles.authority.iter().find_map(|a| {
            // Only what the net decides under the delegation's kind: a held conflict waits
            // for a person (the engine would refuse an interception approval of it).
            a.subjects
                .iter()
                .filter(|p| {
                    let kinds = a.mission_types_for(p);
                    kinds.is_empty() || kinds.contains(kind)
                })
                .flat_map(|p| self.node.engine().tokens_in(p))
                .find(
                    |t| matches!(t.payload().get("target"), Some(Value::Str(s)) if **s == *target),
                )
                .map(|t| (t, a.clone()))
        }) else {
            return Ok(());
        };
        let sg = &mut self.signer;
        sg.nonce += 1;
        let dep = self.node.deployment();
        let mut grant = authority::grant_for(
            &subject,
            authority::evidence_digest_in(self.node.record(), &subject),
            dep,
            "approve",
            &sg.mission_type,
            &sg.reason,
            dep.utc(now),
            dep.utc(now.plus(tbcspn::Span(120_000_000))),
            &format!("{}/{}-{}", sg.key.id, now.0, sg.nonce),
        );
        grant.delegation = sg.delegation.clone();
        let auth = authority::sign_as(&sg.key, &grant, &a.label, &a.topic, vec![]);
        let released = self.node.feed(&netspec::draft_line(now, &auth))?;
        say_released(released, target, said);
        Ok(())
    }

    pub fn node(&self) -> &node::Node {
        &self.node
    }

    /// Tasks sent and not yet acknowledged.
    pub fn unacked(&self) -> usize {
        self.shared.borrow().unacked.len()
    }
}

fn say_released(released: Vec<String>, target: &str, said: &mut Vec<Said>) {
    said.extend(released.into_iter().map(|id| Said::Released {
        released: id,
        target: target.to_string(),
    }));
}

/// Targets and the sectors their ConfirmedThreats came from, from what the store holds.
fn sectors_in_store(
    db: &std::path::Path,
    anchors: &store::Anchors,
) -> Result<BTreeMap<String, String>, RoleError> {
    let mut out = BTreeMap::new();
    if !db.exists() {
        return Ok(out);
    }
    // Read once as verified: a file put at the path, or written into, is not read instead.
    let (_, _, entries) = store::read_verified_entries_patiently(db, anchors)
        .map_err(|b| RoleError::Store(format!("{}: does not verify: {b}", db.display())))?;
    for e in entries.iter().filter(|e| e.kind == node::kind::INPUT) {
        let v: serde_json::Value = serde_json::from_str(&e.body)
            .map_err(|err| RoleError::Store(format!("input entry {}: {err}", e.seq)))?;
        // An input line the engine refused is in the store too: it names no sector.
        for ev in netspec::parse_inputs(v["text"].as_str().unwrap_or(""))
            .into_iter()
            .flatten()
        {
            if let Some(d) = ev.token {
                if let (Some(s), Some(Value::Str(t))) = (
                    d.head.source().strip_prefix("sector/"),
                    d.payload.get("target"),
                ) {
                    out.insert(t.to_string(), s.to_string());
                }
            }
        }
    }
    Ok(out)
}

/// A mission's tasks (the net made them; the node's record holds them) for its sector's
/// vehicles, as input-event lines on each vehicle's task key.
fn task_lines(
    relay: &Seals,
    roles: &netspec::Roles,
    sector: &str,
    tasks: &[Arc<Token>],
) -> Vec<(String, Vec<u8>)> {
    tasks
        .iter()
        .filter_map(|t| {
            let field = &roles.task(t.label())?.vehicle;
            let Some(Value::Str(name)) = t.payload().get(field.as_str()) else {
                return None;
            };
            let vehicle = mesh::deploy::vehicle_id(sector, name);
            let key = mesh::keys::task(sector, &vehicle);
            let body = relay.seal(&key, &netspec::input_line(t.t(), t));
            Some((key, body))
        })
        .collect()
}
