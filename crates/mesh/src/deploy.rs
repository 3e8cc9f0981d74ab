//! A net deployed across nodes: one node per sector fusing its own sensors, one command node
//! releasing missions (with a delegated authorisation the gate admits) and dispatching
//! tasks, and one worker per vehicle of the net's fleet. Every place is owned by exactly one
//! node; tokens cross nodes only on the bus, as input-event lines (`netspec::inputs`). What
//! crosses is read from the net's declarations (`[[authority]]` subjects go up, `[[mission]]`
//! and `[[task]]` labels come down), never from one net's labels; the coastal case study is
//! what the tests and `gswarm node` deploy.
//!
//! **Hierarchical routing** (`Routing::Hierarchical`): a sector subscribes to its own sensor
//! keys only; it forwards upward only what the command node decides on (the tokens its
//! transitions produce into an authority place's subject places) and its availability
//! summary; the command node subscribes to those; a vehicle subscribes to its own task key
//! only. **Flat routing** (`Routing::Flat`, the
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
    /// Something was refused with its reason, and nothing followed: the command node's gate
    /// refused a decision, or a node refused an unsealed or forged message (`target` is
    /// then the subject's target, or the refusing vehicle).
    Refused {
        target: String,
        kind: &'static str,
        detail: String,
    },
}

/// A message's input lines: the events that parse, and a line for each that does not (the
/// node records it; a malformed line on the bus is never dropped in silence).
fn bus_lines(text: &str) -> (Vec<netspec::InputEvent>, Vec<String>) {
    let (mut ok, mut bad) = (Vec::new(), Vec::new());
    for r in parse_inputs(text) {
        match r {
            Ok(ev) => ok.push(ev),
            Err(e) => bad.push(format!("malformed line {}: {}", e.line, e.message)),
        }
    }
    (ok, bad)
}

/// A vehicle's id from its sector and its name in the net's fleet (`s0-uav-1`).
pub fn vehicle_id(sector: &str, name: &str) -> String {
    format!("{sector}-{name}")
}

/// The payload fields a forwarded token carries besides its own: the sector it was fused in
/// and its token id there (its evidence is in that sector's record).
pub const SECTOR_FIELD: &str = "sector";
pub const SECTOR_TOKEN_FIELD: &str = "sector_token";

/// Follows forwarded tokens into their sectors' records: each node of `ev` that a sector
/// forwarded (source `sector/<name>`, with its token id there in [`SECTOR_TOKEN_FIELD`]) gets
/// that token's evidence in the sector as its own. Returns how many were followed. (`gswarm
/// explain --sector` prints the result; the reading of a forward is this crate's.)
pub fn graft_sectors(ev: &mut tbcspn::Evidence, sectors: &[(String, tbcspn::Record)]) -> usize {
    let mut n = 0;
    for child in &mut ev.from {
        n += graft_sectors(child, sectors);
    }
    let from = ev
        .token
        .source()
        .strip_prefix("sector/")
        .map(str::to_string);
    let id = match ev.token.payload().get(SECTOR_TOKEN_FIELD) {
        Some(tbcspn::Value::Int(i)) => u64::try_from(*i).ok().map(tbcspn::TokenId),
        _ => None,
    };
    if let (Some(name), Some(id)) = (from, id) {
        if let Some((_, rec)) = sectors.iter().find(|(s, _)| *s == name) {
            if let Some(there) = rec.explain(id) {
                ev.from.push(there);
                n += 1;
            }
        }
    }
    n
}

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
    /// The labels forwarded upward: what the net's authority places decide on.
    forward: Vec<String>,
    /// Its relay key seals every forward; acknowledgements count only if a command node's
    /// relay key sealed them.
    seals: Seals,
    /// Acknowledgements refused (unsealed, forged, copied), with why.
    pub refused: Vec<String>,
}

impl SectorNode {
    /// The sector `name` running `spec`, sealing its forwards with `seals`' key (a relay key
    /// whose holder is `sector/<name>`).
    pub fn new(spec: &NetSpec, name: &str, seals: Seals) -> Result<SectorNode, DeployError> {
        Ok(SectorNode {
            name: name.to_string(),
            engine: Engine::new(spec.build().map_err(DeployError::Net)?, config()),
            outbox: Vec::new(),
            map: None,
            held: Vec::new(),
            borders_sent: 0,
            borders_received: 0,
            record: None,
            forward: subject_labels(&spec.roles),
            seals,
            refused: Vec::new(),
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

    /// The forwarded tokens the command node has not acknowledged, sent again (after a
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
            // A forged acknowledgement would stop the resending of a threat the command
            // node never heard of: only a command node's sealed one counts.
            let at = self.engine.now().as_secs_f64();
            match self.seals.open(key, payload, at, COMMAND_RELAY_HOLDER) {
                Ok(target) => {
                    for o in self.outbox.iter_mut().filter(|o| o.2 == target) {
                        o.3 = true;
                    }
                }
                Err((kind, why)) => self.refused.push(format!("{kind}: {why}")),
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
        let (events, malformed) = bus_lines(&text);
        self.refused.extend(
            malformed
                .into_iter()
                .map(|m| format!("malformed: {m} on {key}")),
        );
        for ev in events {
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
                        if self.forward.iter().any(|l| l == t.label()) {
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
                                    t.head().topics().to_vec(),
                                    &format!("sector/{}", self.name),
                                ),
                                confidence: t.confidence(),
                                t: t.t(),
                                ttl: t.ttl(),
                                payload: tbcspn::Payload::new(payload),
                            };
                            let line = self.seals.seal(&key, &draft_line(x.t, &d));
                            let target = payload_str(t, "target");
                            self.outbox.push((key.clone(), line.clone(), target, false));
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

/// The command node: releases missions for the subjects its sectors forward (under the
/// supervisor's delegated authorisation) and sends each task to the subject's sector's
/// vehicle of that name.
#[derive(Debug)]
pub struct CommandNode {
    engine: Engine,
    roles: netspec::Roles,
    /// The mission type and reason the standing delegation covers (its first mission type).
    mission_type: String,
    reason: String,
    authorised: BTreeSet<String>,
    /// The automaton's delegated key: it signs a decision for each threat, carrying the
    /// standing delegation a person signed for it, which the engine's gate checks like any
    /// other decision (the person's scope and the delegation's against the threat's own
    /// position).
    key: authority::Key,
    /// That delegation, as its JSON text ([`authority::Delegation`]).
    delegation: String,
    /// Its relay key seals the tasks, acknowledgements and heartbeats it sends; sectors'
    /// forwards count only if their relay keys sealed them.
    seals: Seals,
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

/// A simulated sector's relay key (holder `sector/<name>`), from a seed derived from its
/// name: the in-process deployment's and the default of a `gswarm node` sector without a
/// `key` (its secret is public, so only a command node that registers it, as the simulated
/// one does, accepts its forwards).
pub fn simulated_sector_key(name: &str) -> authority::Key {
    simulated_key(
        43,
        &format!("sector-{name}/sim"),
        &format!("sector/{name}"),
        name,
    )
}

/// A simulated node key whose seed is `base` mixed with `name`'s bytes (public, by design).
fn simulated_key(base: u8, id: &str, holder: &str, name: &str) -> authority::Key {
    let mut seed = [base; 32];
    for (i, b) in name.bytes().enumerate() {
        seed[i % 32] ^= b.rotate_left((i / 32) as u32);
    }
    authority::Key::from_seed(id, holder, seed)
}

/// The in-process deployment's standing delegation: a simulated commander's key (may
/// delegate interception anywhere within 20 km of the site except over the harbour), the
/// command automaton's delegated key, the registry of both and of the `sectors`' relay keys
/// ([`simulated_sector_key`]), and the delegation the commander signed for the automaton
/// (the sectors of an in-process site surround it).
pub fn simulated_command(sectors: &[String]) -> CommandKeys {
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
    let relay_key = simulated_command_relay_key();
    let mut relay = relay_key.registration(&[], None, COMMAND_EPOCH, until);
    relay.relay = true;
    let mut keys = vec![person, auto, relay];
    for s in sectors {
        let mut relay = simulated_sector_key(s).registration(&[], None, COMMAND_EPOCH, until);
        relay.relay = true;
        keys.push(relay);
    }
    let registry = authority::Registry {
        keys,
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
    CommandKeys {
        automaton: key,
        relay: relay_key,
        registry,
        delegation: d.to_json(),
    }
}

/// What a command node signs and checks with.
#[derive(Debug)]
pub struct CommandKeys {
    /// The automaton's delegated key: it signs a decision for each subject under `delegation`.
    pub automaton: authority::Key,
    /// Its relay key (holder [`COMMAND_RELAY_HOLDER`]): it seals every task it sends.
    pub relay: authority::Key,
    /// Who may decide, delegate and relay: the gate's registry, and the seals'.
    pub registry: authority::Registry,
    /// The standing delegation a person signed for `automaton`, as its JSON text.
    pub delegation: String,
}

/// A simulated vehicle's relay key (holder `vehicle/<id>`), from a seed derived from its id:
/// what a `gswarm node` vehicle without a `key` seals its acknowledgements with (its secret
/// is public, so a recording command node with a real registry does not accept them).
pub fn simulated_vehicle_key(id: &str) -> authority::Key {
    simulated_key(45, &format!("vehicle-{id}/sim"), &vehicle_holder(id), id)
}

/// The holder a vehicle's relay key is registered under: `vehicle/<id>`.
pub fn vehicle_holder(id: &str) -> String {
    format!("vehicle/{id}")
}

/// The holder of a command node's relay key: a vehicle acts only on tasks it sealed.
pub const COMMAND_RELAY_HOLDER: &str = "node/command";

/// The simulated command node's relay key (its secret is public, like the other simulated
/// keys: only vehicles that register it, as the simulated ones do, act on its tasks).
pub fn simulated_command_relay_key() -> authority::Key {
    authority::Key::from_seed("command-relay/sim", COMMAND_RELAY_HOLDER, [44; 32])
}

/// What a node seals what it sends with and checks what it receives against: its relay key
/// (none for a node that only receives), the deployment seals are bound to, the epoch its
/// times are counted from (a key's period is checked at `epoch` + the node's time), and the
/// registry of the relay keys it accepts.
#[derive(Clone, Debug)]
pub struct Seals {
    pub key: Option<Arc<authority::Key>>,
    pub deployment: String,
    pub epoch: authority::Utc,
    pub registry: Arc<authority::Registry>,
}

impl Seals {
    /// The simulated deployment's: [`COMMAND_DEPLOYMENT`] from [`COMMAND_EPOCH`], checked
    /// against `registry`, sealing with `key`.
    pub fn simulated(key: Option<authority::Key>, registry: Arc<authority::Registry>) -> Seals {
        Seals {
            key: key.map(Arc::new),
            deployment: COMMAND_DEPLOYMENT.into(),
            epoch: COMMAND_EPOCH,
            registry,
        }
    }

    /// `line` sealed for `address`, as the bytes to publish there (the bare line for a node
    /// without a key, which every receiver refuses).
    pub fn seal(&self, address: &str, line: &str) -> Vec<u8> {
        match &self.key {
            Some(k) => authority::seal(k, &self.deployment, address, line).into_bytes(),
            None => line.as_bytes().to_vec(),
        }
    }

    /// The line `payload` carries, if it was sealed for `address` in this deployment by a
    /// registered relay key of `holder`, valid at the node's time `at_s`.
    pub fn open(
        &self,
        address: &str,
        payload: &[u8],
        at_s: f64,
        holder: &str,
    ) -> Result<String, (&'static str, String)> {
        let now = self.epoch.plus_secs(at_s.max(0.0));
        let u = self
            .registry
            .unseal(
                &String::from_utf8_lossy(payload),
                now,
                &self.deployment,
                address,
            )
            .map_err(|e| (e.kind(), e.to_string()))?;
        if u.holder != holder {
            return Err((
                "wrong_sender",
                format!("sealed by {:?} ({}), not by {holder}", u.key_id, u.holder),
            ));
        }
        Ok(u.line)
    }
}

/// The line sector `sector` forwarded in `payload` (the bus key names the sector), if its
/// seal is valid at `now` against `registry` (a registered relay key, unrevoked, in its
/// period) and the key's holder is that sector and the source of every token in the line.
/// Every command node takes its sectors' forwards through this one check; a refusal is
/// `(kind, detail)` for the record.
pub fn unseal_forward(
    seals: &Seals,
    address: &str,
    at_s: f64,
    sector: &str,
    payload: &[u8],
) -> Result<String, (&'static str, String)> {
    let name = format!("sector/{sector}");
    let line = seals.open(address, payload, at_s, &name)?;
    let foreign = parse_inputs(&line)
        .into_iter()
        .filter_map(Result::ok)
        .filter_map(|e| e.token)
        .find(|d| *d.head.source() != *name);
    if let Some(d) = foreign {
        return Err((
            "wrong_sender",
            format!("{name} sealed a token of {:?}", d.head.source()),
        ));
    }
    Ok(line)
}

/// Seconds without a heartbeat before a tasked vehicle falls back.
pub const LINK_TIMEOUT_S: f64 = 3.0;

impl CommandNode {
    /// A command node for the sectors' net `spec` whose automaton signs with its delegated
    /// `key` under `delegation` (JSON text), checked against `registry` for
    /// [`COMMAND_DEPLOYMENT`].
    pub fn new(spec: &NetSpec, keys: CommandKeys) -> Result<CommandNode, DeployError> {
        let CommandKeys {
            automaton: key,
            relay,
            registry,
            delegation,
        } = keys;
        let seals = Seals::simulated(Some(relay), Arc::new(registry.clone()));
        let gate = authority::Gate::new(registry, command_deployment());
        let spec = command_spec(spec)?;
        let standing =
            authority::Delegation::parse(&delegation).map_err(DeployError::Delegation)?;
        Ok(CommandNode {
            engine: Engine::new(spec.build().map_err(DeployError::Net)?, config())
                .with_authority(Box::new(gate)),
            roles: spec.roles.clone(),
            mission_type: standing.mission_types.first().cloned().unwrap_or_default(),
            reason: format!("standing delegation: {}", standing.reason),
            authorised: BTreeSet::new(),
            key,
            delegation,
            seals,
            signed: 0,
        })
    }

    pub fn subscriptions(routing: Routing) -> Vec<String> {
        match routing {
            Routing::Hierarchical => vec!["gswarm/*/coord/**".into(), "gswarm/*/summary".into()],
            Routing::Flat => vec!["gswarm/**".into()],
        }
    }

    /// A forward refused: recorded in the engine's record, and told to the caller; nothing
    /// else follows.
    fn refuse_forward(&mut self, key: &str, kind: &'static str, detail: String) -> Happening {
        let _ = netspec::Call::Reject {
            at: self.engine.now(),
            origin: "bus".into(),
            reason: format!("forward on {key} refused ({kind}): {detail}"),
        }
        .feed(&mut self.engine, "bus");
        self.engine.take_events();
        Happening::Refused {
            target: String::new(),
            kind,
            detail,
        }
    }

    pub fn on(&mut self, key: &str, payload: &[u8]) -> (Out, Vec<Happening>) {
        let mut out = Vec::new();
        let mut happened = Vec::new();
        let parts: Vec<&str> = key.split('/').collect();
        if parts.len() != 4 || parts[2] != "coord" || !self.roles.is_subject_label(parts[3]) {
            return (out, happened); // summaries: situational awareness only
        }
        let sector = parts[1].to_string();
        let text = match self.unseal(key, &sector, payload) {
            Ok(line) => line,
            Err((kind, detail)) => {
                happened.push(self.refuse_forward(key, kind, detail));
                return (out, happened);
            }
        };
        let (events, malformed) = bus_lines(&text);
        for detail in malformed {
            // A sealed forward that does not parse: its sector sent it, so it is recorded.
            happened.push(self.refuse_forward(key, "malformed", detail));
        }
        for ev in events {
            let Some(d) = ev.token else { continue };
            let target = match d.payload.get("target") {
                Some(tbcspn::Value::Str(s)) => s.to_string(),
                _ => continue,
            };
            let ack = keys::ack(&sector);
            out.push((ack.clone(), self.seals.seal(&ack, &target)));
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
                // The decision goes to the authority place whose subject the token is.
                let found = self.roles.authority.iter().find_map(|a| {
                    a.subjects
                        .iter()
                        .flat_map(|p| self.engine.tokens_in(p))
                        .find(|t| t.id() == id)
                        .map(|t| (t, a.label.clone(), a.topic.clone()))
                });
                if let Some((subject, label, topic)) = found {
                    self.signed += 1;
                    // A forwarded threat is an input here: its evidence is in its sector's
                    // record, and its digest here is of the token alone.
                    let mut grant = authority::grant_for(
                        &subject,
                        authority::evidence_digest(&subject, &|_| None),
                        &command_deployment(),
                        "approve",
                        &self.mission_type,
                        &self.reason,
                        command_deployment().utc(now),
                        command_deployment().utc(now).plus_secs(120.0),
                        &format!("{}/{}", self.key.id, self.signed),
                    );
                    grant.delegation = Some(self.delegation.clone());
                    let draft = authority::sign_as(&self.key, &grant, &label, &topic, vec![]);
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
                    if let Some(field) = self.roles.mission_id_field(t.label()) {
                        happened.push(Happening::Mission {
                            mission_id: payload_str(t, field),
                            target: payload_str(t, "target"),
                            at: x.t,
                        });
                    } else if let Some(task) = self.roles.task(t.label()) {
                        // The net names the vehicle of its fleet; the sector's own vehicle of
                        // that name takes it.
                        let name = payload_str(t, &task.vehicle);
                        let key = keys::task(&sector, &vehicle_id(&sector, &name));
                        let sealed = self.seals.seal(&key, &input_line(x.t, t));
                        out.push((key, sealed));
                    }
                }
            }
        }
        (out, happened)
    }

    fn unseal(
        &self,
        address: &str,
        sector: &str,
        payload: &[u8],
    ) -> Result<String, (&'static str, String)> {
        let at = self.engine.now().as_secs_f64();
        unseal_forward(&self.seals, address, at, sector, payload)
    }

    /// One sealed heartbeat per sector, at the command node's time `at`.
    pub fn heartbeats(&self, sectors: &[String], at: f64) -> Out {
        heartbeats(&self.seals, sectors, at)
    }
}

/// One heartbeat per sector at `at` (the command node's time), sealed with `seals`' key:
/// every command node sends its heartbeats through this.
pub fn heartbeats(seals: &Seals, sectors: &[String], at: f64) -> Out {
    sectors
        .iter()
        .map(|s| {
            let k = keys::heartbeat(s);
            let body = seals.seal(&k, &serde_json::json!({"at": at}).to_string());
            (k, body)
        })
        .collect()
}

/// A vehicle's worker: acts on its own task key only.
#[derive(Clone, Debug)]
pub struct VehicleNode {
    pub id: String,
    /// The net's task labels and their fields (its `[[task]]`s).
    declared: Vec<netspec::TaskInfo>,
    /// Its name in the net's fleet: a task for another vehicle is not its.
    name: String,
    /// Whose seals it accepts: a relay key of [`COMMAND_RELAY_HOLDER`] in their registry,
    /// in their deployment.
    seals: Seals,
    /// Its own clock (seconds), from its watchdog: a key's period is checked against it,
    /// never against a time another node sent.
    clock: f64,
    /// Tasks refused (unsealed, forged, another vehicle's), with why.
    pub refused: Vec<String>,
    pub sector: String,
    pub key: Arc<str>,
    /// Every mission it was tasked with, in order.
    pub tasks: Vec<String>,
    /// The same, for the duplicate check (a vehicle that runs for long holds many).
    held: std::collections::HashSet<String>,
    /// Tasked and not fallen back.
    pub tasked: bool,
    pub fallbacks: u32,
    last_heard: f64,
    fell_back_at: Option<f64>,
}

impl VehicleNode {
    /// The vehicle `name` of the net's fleet (whose tasks `roles` declares) in `sector`.
    /// It acts only on tasks and heartbeats sealed by a command node's relay key that
    /// `seals` accepts.
    pub fn new(sector: &str, name: &str, roles: &netspec::Roles, seals: Seals) -> VehicleNode {
        let id = vehicle_id(sector, name);
        VehicleNode {
            declared: roles.tasks.clone(),
            name: name.to_string(),
            seals,
            clock: 0.0,
            refused: Vec::new(),
            key: Arc::from(keys::task(sector, &id)),
            id,
            sector: sector.to_string(),
            tasks: Vec::new(),
            held: std::collections::HashSet::new(),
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

    fn refuse(&mut self, kind: &'static str, detail: String) -> Happening {
        self.refused.push(format!("{kind}: {detail}"));
        Happening::Refused {
            target: self.id.clone(),
            kind,
            detail,
        }
    }

    /// The link watchdog, once a second: a tasked vehicle that has not heard the command
    /// node for `LINK_TIMEOUT_S` falls back.
    /// Its own clock moves on to `now` (seconds; it never goes back).
    pub fn advance_clock(&mut self, now: f64) {
        self.clock = self.clock.max(now);
    }

    pub fn tick(&mut self, now: f64) -> Option<Happening> {
        self.advance_clock(now);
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

    /// A mission it took before a restart (its store's), held again: a copy of its task,
    /// genuine or replayed by anyone who can publish on the bus, is a duplicate, acknowledged
    /// and not acted on.
    pub fn remember(&mut self, mission: &str) {
        if self.held.insert(mission.to_string()) {
            self.tasks.push(mission.to_string());
        }
    }

    pub fn on(&mut self, key: &str, payload: &[u8]) -> Option<Happening> {
        if key == keys::heartbeat(&self.sector) {
            // A forged heartbeat would keep a cut-off vehicle on its task: only a command
            // node's sealed one counts, and never one from beyond the link timeout ahead of
            // the vehicle's own clock.
            let line = match self
                .seals
                .open(key, payload, self.clock, COMMAND_RELAY_HOLDER)
            {
                Ok(l) => l,
                Err((kind, why)) => return Some(self.refuse(kind, why)),
            };
            let v: serde_json::Value = serde_json::from_str(&line).unwrap_or_default();
            if let Some(at) = v["at"]
                .as_f64()
                .filter(|a| *a <= self.clock + LINK_TIMEOUT_S)
            {
                self.last_heard = self.last_heard.max(at);
            }
            return None;
        }
        if *key != *self.key {
            return None;
        }
        let text = match self
            .seals
            .open(key, payload, self.clock, COMMAND_RELAY_HOLDER)
        {
            Ok(l) => l,
            Err((kind, why)) => return Some(self.refuse(kind, why)),
        };
        let (events, malformed) = bus_lines(&text);
        if let Some(m) = malformed.into_iter().next() {
            return Some(self.refuse("malformed", m));
        }
        let d = events.into_iter().find_map(|e| e.token)?;
        let Some(task) = self.declared.iter().find(|t| *t.label == *d.head.label()) else {
            return None; // not a task of this net
        };
        match d.payload.get(task.vehicle.as_str()) {
            Some(tbcspn::Value::Str(v)) if **v == *self.name => {}
            other => {
                let why = format!("a task for {other:?}, not for {}", self.name);
                return Some(self.refuse("wrong_vehicle", why));
            }
        }
        let mission = match d.payload.get(task.mission.as_str()) {
            Some(tbcspn::Value::Str(s)) => s.to_string(),
            _ => String::new(),
        };
        let issued = d.t.as_secs_f64();
        // A task issued before the fallback is stale; one already held is a duplicate.
        if self.fell_back_at.is_some_and(|f| issued < f) || self.held.contains(&mission) {
            return Some(Happening::Ignored {
                vehicle: self.id.clone(),
                mission_id: mission,
            });
        }
        self.held.insert(mission.clone());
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
    /// The net's text could not be turned into the command node's.
    Text(String),
    /// The standing delegation is not one.
    Delegation(String),
}

impl std::fmt::Display for DeployError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DeployError::Net(e) => write!(f, "{e}"),
            DeployError::Text(e) => write!(f, "the command net: {e}"),
            DeployError::Delegation(e) => write!(f, "the standing delegation: {e}"),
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

/// The command node's net file: the sectors' net with each subject place of its authority
/// places also fed from outside by the topics its own outputs there carry, which is how the
/// sectors' forwarded tokens arrive. One text for every command node: the recording one
/// stores it (and replays it after a restart); the others parse it.
pub fn command_net_text(spec: &NetSpec) -> Result<String, DeployError> {
    let mut net: toml::Table = spec
        .source()
        .parse()
        .map_err(|e: toml::de::Error| DeployError::Text(e.message().to_string()))?;
    let feeds: Vec<(&str, &[String])> = spec
        .roles
        .authority
        .iter()
        .flat_map(|a| a.subjects.iter().map(move |p| (p.as_str(), a)))
        .flat_map(|(p, a)| a.subject_labels.iter().map(move |(_, t)| (p, t.as_slice())))
        .collect();
    let places = net
        .get_mut("place")
        .and_then(toml::Value::as_array_mut)
        .ok_or_else(|| DeployError::Text("the net has no places".into()))?;
    for place in places.iter_mut().filter_map(toml::Value::as_table_mut) {
        let name = place
            .get("name")
            .and_then(toml::Value::as_str)
            .unwrap_or("")
            .to_string();
        let wanted: Vec<String> = feeds
            .iter()
            .filter(|(p, _)| *p == name.as_str())
            .flat_map(|(_, t)| t.iter().cloned())
            .collect();
        if wanted.is_empty() {
            continue;
        }
        let topics = place
            .entry("topics")
            .or_insert_with(|| toml::Value::Array(Vec::new()));
        let Some(list) = topics.as_array_mut() else {
            return Err(DeployError::Text(format!(
                "place `{name}`: topics is not a list"
            )));
        };
        for t in wanted {
            if !list.iter().any(|x| x.as_str() == Some(&t)) {
                list.push(toml::Value::String(t));
            }
        }
    }
    toml::to_string(&net).map_err(|e| DeployError::Text(e.to_string()))
}

/// [`command_net_text`], parsed.
pub fn command_spec(spec: &NetSpec) -> Result<NetSpec, DeployError> {
    netspec::parse_net("nets/command.toml", &command_net_text(spec)?).map_err(DeployError::Net)
}

/// The labels a sector forwards upward: what `roles`' authority places decide on.
fn subject_labels(roles: &netspec::Roles) -> Vec<String> {
    roles
        .authority
        .iter()
        .flat_map(|a| a.subject_labels.iter().map(|(l, _)| l.clone()))
        .collect()
}

fn payload_str(t: &Token, k: &str) -> String {
    match t.payload().get(k) {
        Some(tbcspn::Value::Str(s)) => s.to_string(),
        _ => String::new(),
    }
}

impl<B: Bus> Deployment<B> {
    /// `sectors` sectors of `per_sector` vehicles each (the net's fleet, then spares).
    pub fn new(
        bus: B,
        routing: Routing,
        spec: &NetSpec,
        sectors: usize,
        per_sector: usize,
    ) -> Result<Deployment<B>, DeployError> {
        let names: Vec<String> = (0..sectors).map(|k| format!("s{k}")).collect();
        Deployment::assemble(bus, routing, spec, &names, None, per_sector)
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
        let names: Vec<String> = map.wedges().iter().map(|w| w.sector.clone()).collect();
        Deployment::assemble(bus, routing, spec, &names, Some(Arc::new(map)), per_sector)
    }

    pub fn sector(&self, k: usize) -> &SectorNode {
        &self.sectors[k]
    }

    /// The simulated deployment: every node's relay key registered in one registry, which
    /// every node checks seals against.
    fn assemble(
        mut bus: B,
        routing: Routing,
        spec: &NetSpec,
        names: &[String],
        map: Option<Arc<SectorMap>>,
        per_sector: usize,
    ) -> Result<Deployment<B>, DeployError> {
        let sectors = names.len();
        let keys = simulated_command(names);
        let registry = Arc::new(keys.registry.clone());
        let s: Vec<SectorNode> = names
            .iter()
            .map(|name| {
                let seals = Seals::simulated(Some(simulated_sector_key(name)), registry.clone());
                let node = SectorNode::new(spec, name, seals)?;
                Ok(match &map {
                    Some(m) => node.with_map(m.clone()),
                    None => node,
                })
            })
            .collect::<Result<_, DeployError>>()?;
        let command = CommandNode::new(spec, keys)?;
        // The net's fleet first; a sector with more vehicles than the net names has spares
        // (`spare-3`, …), which no task names (the scale study's larger sectors).
        let fleet = &spec.roles.fleet;
        let vehicle_names: Vec<String> = (0..per_sector)
            .map(|k| {
                fleet
                    .get(k)
                    .cloned()
                    .unwrap_or_else(|| format!("spare-{k}"))
            })
            .collect();
        let seals = Seals::simulated(None, registry);
        let vehicles: Vec<VehicleNode> = s
            .iter()
            .flat_map(|x| {
                vehicle_names
                    .iter()
                    .map(|name| VehicleNode::new(&x.name, name, &spec.roles, seals.clone()))
                    .collect::<Vec<_>>()
            })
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
        for v in &mut self.vehicles {
            v.advance_clock(now);
        }
        for (k, body) in self.command.heartbeats(&names, now) {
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
