//! `gswarm node --config FILE`: one node of a distributed deployment on Zenoh.
//!
//! ```toml
//! role = "sector"              # router | sector | command | vehicle | gateway
//! sector = "s0"                # sector, vehicle and gateway
//! slot = 0                     # vehicle: which of the net's fleet (coastal: uav-1, uav-2, ugv-1)
//! routing = "hierarchical"     # or "flat"
//! endpoint = "tcp/127.0.0.1:7447"   # the router listens here, the others connect
//! skew_bound_s = 0.5           # sector: windows shrunk by twice this (crates/mesh/src/skew.rs)
//! run_s = 30                   # then exit
//! start_s = 2                  # gateway: first report this long after start
//! target = 0                   # gateway: which target of its sector (trk-<sector>-<target>)
//! router_connect = "tcp/127.0.0.1:7447"   # router: link to another router
//! sectors = ["s0", "s1"]       # command: whom to send heartbeats
//! clock_s = 8                  # scenario time at start (heartbeats, watchdogs)
//! border_margin_deg = 15       # sector, on a shared site: forward reports this near a neighbour
//! wedges = [{ sector = "s0", from_deg = 0, to_deg = 120 }, ...]   # sector: the site's split
//! bearing_deg = 117            # gateway: report a target at this bearing from the shared site
//! track = "trk-edge"           # gateway: its track id (with bearing_deg)
//! modalities = ["radar"]       # gateway: only these of its reports (radar, rf, eo)
//! key = "s0.key"               # sector, vehicle: the relay key it seals with (default: the
//!                              # simulated one, which only a simulated command node accepts);
//!                              # command with db: the automaton's key
//! relay_key = "cmd-relay.key"  # command with db: seals its tasks (default: the simulated one)
//! registry = "registry.toml"   # command with db: keys; sector, vehicle: whose seals count
//! deployment = "site-7"        # what seals are bound to (default: the simulated deployment's);
//! epoch = "2027-06-01T00:00:00Z"  # with `epoch`; a recording command node needs both
//! ```
//!
//! Each node prints what it does as JSON lines on standard output (`mission`, `task`,
//! `forwarded`, `report`).

use anyhow::{anyhow, bail, Result};
use mesh::bus::Bus;
use mesh::deploy::{CommandNode, Routing, SectorNode, VehicleNode};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};
use zenohlink::{Join, ZenohBus};

/// What a node of a deployment is (`role = "..."`): serde refuses anything else, naming
/// the choices.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
enum Role {
    Router,
    Sector,
    Command,
    Vehicle,
    Gateway,
}

/// `routing = "..."`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
enum RoutingName {
    Hierarchical,
    Flat,
}

impl RoutingName {
    fn routing(self) -> Routing {
        match self {
            RoutingName::Hierarchical => Routing::Hierarchical,
            RoutingName::Flat => Routing::Flat,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct NodeConfig {
    role: Role,
    #[serde(default)]
    sector: String,
    #[serde(default)]
    slot: usize,
    #[serde(default = "hierarchical")]
    routing: RoutingName,
    #[serde(default = "endpoint")]
    endpoint: String,
    #[serde(default)]
    skew_bound_s: f64,
    #[serde(default = "run_s")]
    run_s: f64,
    #[serde(default = "start_s")]
    start_s: f64,
    /// Command: the sectors it sends heartbeats to.
    #[serde(default)]
    sectors: Vec<String>,
    /// The scenario time at this process's start (command heartbeats and vehicle
    /// watchdogs count from it; the gateways' reports start at 10 s).
    #[serde(default = "clock_s")]
    clock_s: f64,
    /// Command: record into this store and resume from it after a restart (missions are
    /// dispatched exactly once across crashes); authorisations are then signed with `key`
    /// and admitted by the gate against `registry`.
    /// Router: another router to link to (a sector's router to the command's).
    #[serde(default)]
    router_connect: Option<String>,
    /// Gateway: which of its sector's targets it reports (track `trk-<sector>-<target>`).
    #[serde(default)]
    target: usize,
    #[serde(default)]
    db: Option<std::path::PathBuf>,
    /// Sector: the shared site's wedges (crates/mesh/src/sectors.rs) and the border margin.
    #[serde(default)]
    wedges: Vec<mesh::sectors::Wedge>,
    #[serde(default = "margin")]
    border_margin_deg: f64,
    /// Gateway: a target at this bearing from the shared site, with this track id, and
    /// only these modalities of its reports (all three if empty).
    #[serde(default)]
    bearing_deg: Option<f64>,
    #[serde(default)]
    track: Option<String>,
    #[serde(default)]
    modalities: Vec<String>,
    #[serde(default)]
    key: Option<std::path::PathBuf>,
    /// Command with a store: the relay key its tasks are sealed with.
    #[serde(default)]
    relay_key: Option<std::path::PathBuf>,
    /// Command with a store: who may decide, delegate and relay; vehicle: whose tasks it
    /// acts on (a command node's relay key).
    #[serde(default)]
    registry: Option<std::path::PathBuf>,
    /// Command: the standing delegation a person signed for `key` (`gswarm auth delegate`),
    /// carried in every decision it signs; without one, `key` must have authority of its own.
    #[serde(default)]
    delegation: Option<std::path::PathBuf>,
    /// Command: the deployment a new store is created as, and its epoch (UTC), so that a
    /// delegation can be signed for it before the node first starts (default: random, now).
    #[serde(default)]
    deployment: Option<String>,
    #[serde(default)]
    epoch: Option<String>,
}

fn clock_s() -> f64 {
    10.0 - start_s()
}

fn margin() -> f64 {
    15.0
}

fn hierarchical() -> RoutingName {
    RoutingName::Hierarchical
}
fn endpoint() -> String {
    "tcp/127.0.0.1:7447".into()
}
fn run_s() -> f64 {
    30.0
}
fn start_s() -> f64 {
    2.0
}

fn say(v: serde_json::Value) {
    let mut o = std::io::stdout();
    let _ = writeln!(o, "{v}");
    let _ = o.flush();
}

// The node roles' loops: they move into `mesh`, generic over its bus and a clock, and are
// cut into steps there (issue 23, item 2, open); until then, the one exception.
#[allow(clippy::too_many_lines)]
pub fn run(path: &Path) -> Result<()> {
    let text = crate::files::read(path, crate::files::FileKind::NodeConfig)?;
    let c: NodeConfig = toml::from_str(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    if !(c.endpoint.starts_with("tcp/127.") || c.endpoint.starts_with("tcp/localhost:")) {
        eprintln!(
            "gswarm node: endpoint {} is beyond this machine",
            c.endpoint
        );
    }
    let routing = c.routing.routing();
    let join = if c.role == Role::Router {
        Join::Router {
            listen: c.endpoint.clone(),
            connect: c.router_connect.clone(),
        }
    } else {
        Join::Client {
            connect: c.endpoint.clone(),
        }
    };
    let mut bus = ZenohBus::open(&join, 0).map_err(|e| anyhow!("{e}"))?;
    let deadline = Instant::now() + Duration::from_secs_f64(c.run_s);
    let spec = node_spec(&c)?;
    say(
        serde_json::json!({"node": c.role, "sector": c.sector, "slot": c.slot, "routing": c.routing, "up": true}),
    );
    match c.role {
        Role::Router => {
            while Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(100));
            }
        }
        Role::Sector => {
            let mut node = sector_node(&c, &spec, path)?;
            // With a store, every delivery is committed before the sector acts on it; started
            // again on the same store, the sector replays them (the engine is deterministic, so
            // its places and its unacknowledged forwards come back as they were) and goes on.
            // The store opens with the node's configuration, so that its record can be rebuilt
            // elsewhere (`gswarm explain --sector`).
            let mut log = match &c.db {
                Some(db) => {
                    let mut st = store::Store::open_or_create(db)
                        .map_err(|e| anyhow!("{}: {e:?}", db.display()))?;
                    if st
                        .entries(Some(SECTOR_CONFIG))
                        .map_err(|e| anyhow!("{e:?}"))?
                        .is_empty()
                    {
                        st.append([(SECTOR_CONFIG, 0, text.clone())])
                            .map_err(|e| anyhow!("{e:?}"))?;
                    }
                    let past = replay_deliveries(&st, &mut node)?;
                    say(serde_json::json!({"recovered_inputs": past}));
                    Some(st)
                }
                None => None,
            };
            for e in node.subscriptions(routing) {
                bus.subscribe(0, &e);
            }
            let mut second = Instant::now();
            while Instant::now() < deadline {
                bus.wait(Duration::from_millis(100));
                for (key, p) in bus.take(0) {
                    if let Some(st) = log.as_mut() {
                        let body = serde_json::json!({"key": &*key, "payload": String::from_utf8_lossy(&p)}).to_string();
                        st.append([("delivery", 0, body)])
                            .map_err(|e| anyhow!("{e:?}"))?;
                    }
                    for (k, body) in node.on(&key, &p) {
                        say(serde_json::json!({"forwarded": k}));
                        bus.put(&k, &body);
                    }
                }
                // What the command node has not acknowledged goes again, once a second.
                if second.elapsed() >= Duration::from_secs(1) {
                    second = Instant::now();
                    for (k, body) in node.resend() {
                        bus.put(&k, &body);
                    }
                }
            }
        }
        Role::Command if c.db.is_some() => return recording_command(&c, &spec, bus, deadline),
        Role::Command => {
            // Without a store it is the simulated command node (public keys); real keys
            // belong to a recording one.
            if c.key.is_some() || c.registry.is_some() || c.relay_key.is_some() {
                bail!(
                    "{}: a command node with `key`, `relay_key` or `registry` needs `db` (without one it is the simulated command node)",
                    path.display()
                );
            }
            let keys = mesh::deploy::simulated_command(&c.sectors);
            let mut node = CommandNode::new(&spec, keys).map_err(|e| anyhow!("{e}"))?;
            for e in CommandNode::subscriptions(routing) {
                bus.subscribe(0, &e);
            }
            let sectors: Vec<String> = c.sectors.clone();
            let started = Instant::now();
            let mut second = Instant::now();
            while Instant::now() < deadline {
                if second.elapsed() >= Duration::from_secs(1) {
                    second = Instant::now();
                    let at = c.clock_s + started.elapsed().as_secs_f64();
                    for (k, body) in node.heartbeats(&sectors, at) {
                        bus.put(&k, &body);
                    }
                }
                bus.wait(Duration::from_millis(100));
                for (key, p) in bus.take(0) {
                    let (out, happened) = node.on(&key, &p);
                    for h in happened {
                        if let mesh::deploy::Happening::Mission {
                            mission_id, target, ..
                        } = h
                        {
                            say(serde_json::json!({"mission": mission_id, "target": target}));
                        }
                    }
                    for (k, body) in out {
                        say(serde_json::json!({"task_sent": k}));
                        bus.put(&k, &body);
                    }
                }
            }
        }
        Role::Vehicle => {
            let fleet = &spec.roles.fleet;
            let name = fleet.get(c.slot).ok_or_else(|| {
                anyhow!(
                    "{}: slot {} is not in the net's fleet ({}: slots 0 to {})",
                    path.display(),
                    c.slot,
                    fleet.join(", "),
                    fleet.len().saturating_sub(1)
                )
            })?;
            // Whose tasks and heartbeats it acts on: a command node's relay key in its
            // registry file (in its deployment), or the simulated command node's.
            // It seals its acknowledgements with its own relay key (holder `vehicle/<id>`):
            // its key file, or the simulated one.
            let id = mesh::deploy::vehicle_id(&c.sector, name);
            let key = match &c.key {
                Some(p) => crate::files::key(p)?,
                None => mesh::deploy::simulated_vehicle_key(&id),
            };
            let vseals = seals(&c, Some(key))?;
            let mut node = VehicleNode::new(&c.sector, name, &spec.roles, vseals.clone());
            for e in node.subscriptions(routing) {
                bus.subscribe(0, &e);
            }
            let started = Instant::now();
            while Instant::now() < deadline {
                bus.wait(Duration::from_millis(100));
                let now = c.clock_s + started.elapsed().as_secs_f64();
                if let Some(mesh::deploy::Happening::Fallback { vehicle, at }) = node.tick(now) {
                    say(serde_json::json!({"fallback": vehicle, "at": at}));
                }
                for (key, p) in bus.take(0) {
                    // Every task received is acknowledged, acted on or not (a duplicate, or
                    // one issued before a fallback): the command node sends it until then.
                    let (what, vehicle, mission_id) = match node.on(&key, &p) {
                        Some(mesh::deploy::Happening::Task {
                            vehicle,
                            mission_id,
                        }) => ("task", vehicle, mission_id),
                        Some(mesh::deploy::Happening::Ignored {
                            vehicle,
                            mission_id,
                        }) => ("ignored", vehicle, mission_id),
                        Some(mesh::deploy::Happening::Refused {
                            target,
                            kind,
                            detail,
                        }) => {
                            // Not acknowledged: nothing the command node sent.
                            say(
                                serde_json::json!({"vehicle": target, "refused": kind, "detail": detail}),
                            );
                            continue;
                        }
                        _ => continue,
                    };
                    let mut line = serde_json::json!({"vehicle": vehicle});
                    line[what] = serde_json::Value::from(mission_id.as_str());
                    say(line);
                    let ack = mesh::keys::task_ack(&c.sector, &vehicle);
                    bus.put(&ack, &vseals.seal(&ack, &mission_id));
                }
            }
        }
        Role::Gateway => {
            // The sector's sensors: one target's radar, RF and EO reports, in real time
            // from `start_s` (the coastal nominal geometry, its times kept relative).
            let k: usize = c.sector.trim_start_matches('s').parse().unwrap_or(0);
            let started = Instant::now();
            let t0 = c.clock_s + c.start_s;
            let reports = match (c.bearing_deg, &c.track) {
                (Some(b), track) => {
                    let track = track
                        .clone()
                        .unwrap_or_else(|| format!("trk-{}-b{b}", c.sector));
                    mesh::scale::burst_at(&track, b, t0)
                }
                (None, _) => mesh::scale::burst(k, c.target, t0),
            };
            for (at, modality, line) in reports {
                if !c.modalities.is_empty() && !c.modalities.iter().any(|m| m == modality) {
                    continue;
                }
                let due = Duration::from_secs_f64(c.start_s + (at - t0));
                if let Some(wait) = due.checked_sub(started.elapsed()) {
                    std::thread::sleep(wait);
                }
                let key = mesh::keys::sensor(&c.sector, modality);
                bus.put(&key, line.as_bytes());
                say(serde_json::json!({"report": key}));
            }
            while Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
    Ok(())
}

/// The store entry holding a sector node's configuration file.
const SECTOR_CONFIG: &str = "sector_config";

/// The net a node runs: the coastal net, its windows narrowed under the skew bound.
fn node_spec(c: &NodeConfig) -> Result<netspec::NetSpec> {
    let spec = scenario::coastal_net().map_err(|e| anyhow!("{e}"))?;
    Ok(if c.skew_bound_s > 0.0 {
        mesh::skew::conservative(
            &spec,
            tbcspn::Span::from_secs_f64(c.skew_bound_s).ok_or_else(|| anyhow!("skew_bound_s"))?,
        )
    } else {
        spec
    })
}

/// What a node seals with and checks against: `key`, the configured `deployment` and
/// `epoch` (default: the simulated deployment's), and the `registry` file's relay keys (default:
/// the simulated deployment's, whose secrets are public).
fn seals(c: &NodeConfig, key: Option<authority::Key>) -> Result<mesh::deploy::Seals> {
    let mut s = mesh::deploy::Seals::simulated(
        key,
        std::sync::Arc::new(mesh::deploy::simulated_command(&c.sectors).registry),
    );
    if let Some(p) = &c.registry {
        s.registry = std::sync::Arc::new(crate::files::registry(p)?.1);
    }
    if let Some(d) = &c.deployment {
        s.deployment = d.clone();
    }
    if let Some(e) = &c.epoch {
        s.epoch = authority::Utc::parse(e).map_err(|e| anyhow!("epoch: {e}"))?;
    }
    Ok(s)
}

fn sector_node(c: &NodeConfig, spec: &netspec::NetSpec, path: &Path) -> Result<SectorNode> {
    // The relay key it seals its forwards with: its own key file, or the simulated one
    // (whose secret is public: only the simulated command node registers it).
    let key = match &c.key {
        Some(p) => crate::files::key(p)?,
        None => mesh::deploy::simulated_sector_key(&c.sector),
    };
    let mut node =
        SectorNode::new(spec, &c.sector, seals(c, Some(key))?).map_err(|e| anyhow!("{e}"))?;
    if !c.wedges.is_empty() {
        let map = mesh::sectors::SectorMap::new(c.wedges.clone(), c.border_margin_deg)
            .map_err(|e| anyhow!("{}: {e}", path.display()))?;
        if !map.wedges().iter().any(|w| w.sector == c.sector) {
            bail!("{}: no wedge for sector {}", path.display(), c.sector);
        }
        node = node.with_map(std::sync::Arc::new(map));
    }
    Ok(node)
}

/// Feeds a sector node every delivery its store holds, in order; returns how many.
fn replay_deliveries(st: &store::Store, node: &mut SectorNode) -> Result<usize> {
    let past = st.entries(Some("delivery")).map_err(|e| anyhow!("{e:?}"))?;
    for e in &past {
        let v: serde_json::Value = serde_json::from_str(&e.body).unwrap_or_default();
        let (k, p) = (
            v["key"].as_str().unwrap_or(""),
            v["payload"].as_str().unwrap_or(""),
        );
        let _ = node.on(k, p.as_bytes());
    }
    Ok(past.len())
}

/// A sector node's record, rebuilt from its store: its configuration and deliveries replayed
/// through the deterministic engine.
pub fn sector_record(db: &Path) -> Result<(String, tbcspn::Record)> {
    crate::files::existing(db, crate::files::FileKind::Store)?;
    let st = store::Store::read(db).map_err(|e| anyhow!("{}: {e:?}", db.display()))?;
    let conf = st
        .entries(Some(SECTOR_CONFIG))
        .map_err(|e| anyhow!("{e:?}"))?
        .into_iter()
        .next()
        .ok_or_else(|| anyhow!("{}: not a sector node's store", db.display()))?;
    let mut c: NodeConfig = toml::from_str(&conf.body)
        .map_err(|e| anyhow!("{}: its configuration: {e}", db.display()))?;
    // Rebuilding the record needs no secret: seals are not part of it.
    c.key = None;
    let mut node = sector_node(&c, &node_spec(&c)?, db)?.recording();
    replay_deliveries(&st, &mut node)?;
    let record = node
        .into_record()
        .ok_or_else(|| anyhow!("the sector node kept no record"))?;
    Ok((c.sector, record))
}

/// Targets and the sectors their ConfirmedThreats came from, from what the store holds.
fn sectors_in_store(db: &Path) -> std::collections::BTreeMap<String, String> {
    let mut out = std::collections::BTreeMap::new();
    let Ok(store) = store::Store::read(db) else {
        return out;
    };
    for e in store.entries(Some(node::kind::INPUT)).unwrap_or_default() {
        let v: serde_json::Value = serde_json::from_str(&e.body).unwrap_or_default();
        for ev in netspec::parse_inputs(v["text"].as_str().unwrap_or(""))
            .into_iter()
            .flatten()
        {
            if let Some(d) = ev.token {
                if let (Some(s), Some(tbcspn::Value::Str(t))) = (
                    d.head.source.strip_prefix("sector/"),
                    d.payload.get("target"),
                ) {
                    out.insert(t.to_string(), s.to_string());
                }
            }
        }
    }
    out
}

/// A mission's tasks (the net made them; the node's record holds them) for its sector's
/// vehicles, as input-event lines on each vehicle's task key.
fn task_lines(
    relay: &mesh::deploy::Seals,
    roles: &netspec::Roles,
    sector: &str,
    tasks: &[std::sync::Arc<tbcspn::Token>],
) -> Vec<(String, Vec<u8>)> {
    tasks
        .iter()
        .filter_map(|t| {
            let field = &roles.task(t.label())?.vehicle;
            let Some(tbcspn::Value::Str(name)) = t.payload().get(field.as_str()) else {
                return None;
            };
            let vehicle = mesh::deploy::vehicle_id(sector, name);
            let key = mesh::keys::task(sector, &vehicle);
            let body = relay.seal(&key, &netspec::input_line(t.t(), t));
            Some((key, body))
        })
        .collect()
}

/// Tasks sent and not yet acknowledged, by task key and mission id: the line to send again.
type Unacked = std::collections::BTreeMap<(String, String), Vec<u8>>;

/// The command node on a store: every threat, authorisation and event recorded; restarted
/// on the same store it replays it, finishes any dispatch a crash interrupted, and goes on.
// The node roles' loops: they move into `mesh`, generic over its bus and a clock, and are
// cut into steps there (issue 23, item 2, open); until then, the one exception.
#[allow(clippy::too_many_lines)]
fn recording_command(
    c: &NodeConfig,
    spec: &netspec::NetSpec,
    bus: ZenohBus,
    deadline: Instant,
) -> Result<()> {
    use std::cell::RefCell;
    use std::rc::Rc;
    let db = c.db.clone().ok_or_else(|| anyhow!("db"))?;
    let key_file = c
        .key
        .as_ref()
        .ok_or_else(|| anyhow!("a recording command node needs `key`"))?;
    let reg_file = c
        .registry
        .as_ref()
        .ok_or_else(|| anyhow!("a recording command node needs `registry`"))?;
    let key = crate::files::key(key_file)?;
    let (registry, reg) = crate::files::registry(reg_file)?;
    // What the automaton decides: the first mission type of its standing delegation, or of
    // its own key if it has authority of its own.
    let (delegation, terms) = match &c.delegation {
        Some(p) => {
            let text = crate::files::read(p, crate::files::FileKind::Delegation)?;
            let d = authority::Delegation::parse(text.trim())
                .map_err(|e| anyhow!("{}: {e}", p.display()))?;
            let terms = (
                d.mission_types.first().cloned().unwrap_or_default(),
                format!("standing delegation: {}", d.reason),
            );
            (Some(text.trim().to_string()), terms)
        }
        None => {
            let own = reg
                .keys
                .iter()
                .find(|k| k.id == key.id)
                .and_then(|k| k.mission_types.first().cloned())
                .unwrap_or_default();
            (None, (own, format!("decided by {}", key.id)))
        }
    };
    let deployment = match (&c.deployment, &c.epoch) {
        (Some(id), epoch) => Some(authority::Deployment::new(
            id,
            match epoch {
                Some(e) => authority::Utc::parse(e).map_err(|e| anyhow!("epoch: {e}"))?,
                None => scenario::EPOCH,
            },
        )),
        (None, None) => None,
        (None, Some(_)) => return Err(anyhow!("`epoch` needs `deployment`")),
    };
    let sectors = Rc::new(RefCell::new(sectors_in_store(&db)));
    // The delivery publishes the tasks itself before it reports success, and keeps each one
    // until its vehicle acknowledges it, sending it again every second: a put handed to the
    // middleware may still be in its queue when the process dies, so "published" is not
    // "delivered". After a restart every task of every mission in the store is sent again
    // until acknowledged (the vehicles act on a mission once).
    let bus = Rc::new(RefCell::new(bus));
    let unacked: Rc<RefCell<Unacked>> = Rc::default();
    let net = mesh::deploy::command_net_text(spec).map_err(|e| anyhow!("{e}"))?;
    let roles = mesh::deploy::command_spec(spec)
        .map_err(|e| anyhow!("{e}"))?
        .roles;
    // The relay key its tasks are sealed with: its own key file, or the simulated one
    // (which only vehicles without a registry of their own accept).
    let relay_key = match &c.relay_key {
        Some(p) => crate::files::key(p)?,
        None => mesh::deploy::simulated_command_relay_key(),
    };
    // Seals bound to the store's deployment (configure the same `deployment` and `epoch` on
    // its sectors and vehicles), checked against the node's registry.
    let Some(dep) = deployment.clone() else {
        bail!("a recording command node needs `deployment` (and `epoch`): its sectors and vehicles seal their messages for it");
    };
    let relay = std::rc::Rc::new(mesh::deploy::Seals {
        key: Some(std::sync::Arc::new(relay_key)),
        deployment: dep.id.clone(),
        epoch: dep.epoch,
        registry: std::sync::Arc::new(reg.clone()),
    });
    let deliver = {
        let (sectors, out, unacked) = (sectors.clone(), bus.clone(), unacked.clone());
        let roles = roles.clone();
        let relay = relay.clone();
        Box::new(
            move |mission_id: &str, m: &tbcspn::Token, tasks: &[std::sync::Arc<tbcspn::Token>]| {
                let target = match m.payload().get("target") {
                    Some(tbcspn::Value::Str(s)) => s.to_string(),
                    _ => return false,
                };
                let Some(s) = sectors.borrow().get(&target).cloned() else {
                    return false;
                };
                // At least once: a delivery a crash interrupted is made again on restart, and the
                // vehicles act on a mission's task once.
                let Ok(mut b) = out.try_borrow_mut() else {
                    return false;
                };
                for (k, body) in task_lines(&relay, &roles, &s, tasks) {
                    b.put(&k, &body);
                    unacked
                        .borrow_mut()
                        .insert((k, mission_id.to_string()), body);
                }
                say(serde_json::json!({"delivered": mission_id, "target": target}));
                true
            },
        )
    };
    let (mut node, rec) = node::Node::start_as(
        &db,
        "nets/command.toml",
        &net,
        &registry,
        deployment.as_ref(),
        deliver,
    )
    .map_err(|e| anyhow!("{}: {e}", db.display()))?;
    say(
        serde_json::json!({"recovered_inputs": rec.inputs, "dispatched_now": rec.dispatched_now, "redelivered": rec.redelivered}),
    );
    for e in CommandNode::subscriptions(Routing::Hierarchical) {
        bus.borrow_mut().subscribe(0, &e);
    }
    bus.borrow_mut().subscribe(0, "gswarm/*/vehicle/*/ack");
    // Restarted: the missions already in the store go again until acknowledged.
    let missions = roles
        .missions
        .iter()
        .flat_map(|(label, _)| node.record().tokens_labelled(label));
    for m in missions {
        let Some(tbcspn::Value::Str(target)) = m.payload().get("target") else {
            continue;
        };
        let id = node::mission_id(&roles, m);
        if let Some(s) = sectors.borrow().get(&**target) {
            for (k, body) in task_lines(&relay, &roles, s, &node.tasks_of(&id)) {
                unacked.borrow_mut().insert((k, id.clone()), body);
            }
        }
    }
    let started = Instant::now();
    let mut second = Instant::now();
    let mut nonce = 0u64;
    loop {
        if Instant::now() >= deadline {
            return Ok(());
        }
        if second.elapsed() >= Duration::from_secs(1) {
            second = Instant::now();
            let at = c.clock_s + started.elapsed().as_secs_f64();
            for (k, body) in mesh::deploy::heartbeats(&relay, &c.sectors, at) {
                bus.borrow_mut().put(&k, &body);
            }
            for ((k, _), body) in unacked.borrow().iter() {
                bus.borrow_mut().put(k, body);
            }
        }
        bus.borrow_mut().wait(Duration::from_millis(100));
        let arrived = bus.borrow_mut().take(0);
        for (k, p) in arrived {
            if let Some(task_key) = k.strip_suffix("/ack").filter(|t| t.contains("/vehicle/")) {
                // Only the vehicle's own sealed acknowledgement ends the resending (a forged
                // one would keep a vehicle that missed its task from ever getting it).
                let vehicle = task_key.rsplit('/').next().unwrap_or("");
                let at = node.engine().now().as_secs_f64();
                match relay.open(&k, &p, at, &mesh::deploy::vehicle_holder(vehicle)) {
                    Ok(mission) => {
                        unacked
                            .borrow_mut()
                            .remove(&(format!("{task_key}/task"), mission));
                    }
                    Err((kind, detail)) => {
                        say(serde_json::json!({"refused": kind, "key": &*k, "detail": detail}));
                    }
                }
                continue;
            }
            let parts: Vec<&str> = k.split('/').collect();
            if parts.len() != 4 || parts[2] != "coord" || !roles.is_subject_label(parts[3]) {
                continue;
            }
            // Only what a registered sector sealed, under its own name; anything else is
            // recorded as refused and goes no further.
            let at = node.engine().now().as_secs_f64();
            let text = match mesh::deploy::unseal_forward(&relay, &k, at, parts[1], &p) {
                Ok(line) => line,
                Err((kind, detail)) => {
                    let why = format!("forward on {k} refused ({kind}): {detail}");
                    node.refuse(&String::from_utf8_lossy(&p), &why)
                        .map_err(|e| anyhow!("{}: {e}", db.display()))?;
                    say(serde_json::json!({"refused": kind, "key": &*k, "detail": detail}));
                    continue;
                }
            };
            let Some(Ok(ev)) = netspec::parse_inputs(&text).pop() else {
                continue;
            };
            let Some(d) = ev.token else { continue };
            let Some(tbcspn::Value::Str(target)) = d.payload.get("target").cloned() else {
                continue;
            };
            let target = target.to_string();
            // The sector stops resending once acknowledged: only what is durable here is.
            let ack = mesh::keys::ack(parts[1]);
            let acknowledge = || bus.borrow_mut().put(&ack, &relay.seal(&ack, &target));
            // Already recorded (sent again after a partition or a restart): nothing twice.
            let has = |label: &str| {
                node.record().tokens_labelled(label).iter().any(
                    |t| matches!(t.payload().get("target"), Some(tbcspn::Value::Str(s)) if **s == *target),
                )
            };
            let decisions = roles.authority.iter().any(|a| has(&a.label));
            let (threat_known, authorised) = (has(parts[3]), decisions);
            if threat_known && authorised {
                acknowledge();
                continue;
            }
            sectors
                .borrow_mut()
                .insert(target.clone(), parts[1].to_string());
            let now = ev.at.max(node.engine().now());
            if !threat_known {
                let _ = node.feed(&netspec::draft_line(now, &d));
                node.flush().map_err(|e| anyhow!("{}: {e}", db.display()))?;
            }
            acknowledge();
            // The supervisor's standing delegation: a decision signed for the live threat
            // token, which the node's gate checks against that threat's own position.
            let Some((subject, a)) = roles.authority.iter().find_map(|a| {
                a.subjects
                    .iter()
                    .flat_map(|p| node.engine().tokens_in(p))
                    .find(|t| matches!(t.payload().get("target"), Some(tbcspn::Value::Str(s)) if **s == *target))
                    .map(|t| (t, a))
            }) else {
                continue;
            };
            nonce += 1;
            let mut grant = authority::grant_for(
                &subject,
                authority::evidence_digest_in(node.record(), &subject),
                node.deployment(),
                "approve",
                &terms.0,
                &terms.1,
                node.deployment().utc(now),
                node.deployment().utc(now.plus(tbcspn::Span(120_000_000))),
                &format!("{}/{}-{nonce}-{}", key.id, now.0, std::process::id()),
            );
            grant.delegation = delegation.clone();
            let auth = authority::sign_as(&key, &grant, &a.label, &a.topic, vec![]);
            if let Ok(released) = node.feed(&netspec::draft_line(now, &auth)) {
                for id in released {
                    say(serde_json::json!({"released": id, "target": target}));
                }
            }
        }
        // What arrived in this round is one group commit.
        node.flush().map_err(|e| anyhow!("{}: {e}", db.display()))?;
    }
}
