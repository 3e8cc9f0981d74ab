//! Why a mission happened, from a replayed store: its evidence down to the sensor reports,
//! every authorisation in it with its signature re-checked, and what it became (tasks,
//! vehicles, commands, dispatch, what the vehicles and the world did, safety interventions).
//!
//! This module owns the explanation's content and its text and JSON forms. It reads only a
//! [`Replayed`] record and the store's entries; it never writes, and it does not verify the
//! chain (callers do that first).

use crate::{kind, mission_id, tasks_of, RecordedAuthorisation, Replayed};
use account::{shown, tok, CITES_FIELD};
use authority::{Registry, SignatureCheck};
use serde_json::{json, Value as Json};
use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Arc;
use tbcspn::{EventBody, Evidence, Token, Value};

/// Why `explain` could not.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ExplainError {
    /// No mission with that id or token id; the missions there are.
    NoMission {
        asked: String,
        missions: Vec<String>,
    },
    /// The record holds the mission but not its evidence.
    NoEvidence,
}

impl std::fmt::Display for ExplainError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ExplainError::NoMission { asked, missions } => write!(
                f,
                "no mission {asked:?}; missions: {}",
                if missions.is_empty() {
                    "none".to_string()
                } else {
                    missions.join(", ")
                }
            ),
            ExplainError::NoEvidence => write!(f, "the mission has no evidence in the record"),
        }
    }
}

impl std::error::Error for ExplainError {}

/// An authorisation in the mission's evidence and its signature, against the store's
/// registry and the trusted one (if given).
#[derive(Clone, Debug)]
pub struct Decision {
    pub recorded: RecordedAuthorisation,
    pub against_trusted: Option<SignatureCheck>,
    /// The label of the token it was signed for (a ConfirmedThreat to intercept, a
    /// HeldConflict to resolve), as the record has it.
    pub subject_label: Option<String>,
    /// The transition that took it, and what that firing produced: what the decision did.
    pub taken_by: Option<(String, Vec<String>)>,
}

/// One recorded entry about the mission, by kind.
#[derive(Clone, Debug)]
pub struct Step {
    pub seq: u64,
    pub t_us: i64,
    pub body: Json,
}

/// Another node's seal on a forward the mission rests on (a mesh command node's `sealed`
/// entry about the mission's target), checked again here.
#[derive(Clone, Debug)]
pub struct SealRecord {
    pub step: Step,
    /// The node it came from, as recorded (`sector/s0`).
    pub from: String,
    /// The bus key it arrived on.
    pub key: String,
    /// When the node opened it, by its own clock (seconds from the deployment's epoch).
    pub opened_at_s: f64,
    /// Who the registry says sealed it, or why the seal does not open.
    pub opened: Result<String, String>,
}

/// A task of the mission its vehicle took, read from the vehicle's own store (a mesh vehicle
/// with `db`), with the command node's seal on it opened again.
#[derive(Clone, Debug)]
pub struct VehicleTake {
    pub vehicle: String,
    /// The entry in the vehicle's store.
    pub seq: u64,
    /// The vehicle's clock when it took it (seconds from the deployment's epoch).
    pub clock_s: f64,
    /// The bus key it came on.
    pub key: String,
    /// Who the registry says sealed it, or why the seal does not open.
    pub opened: Result<String, String>,
}

/// Everything the store says about one mission.
#[derive(Clone, Debug)]
pub struct Explanation {
    pub id: String,
    pub mission: Arc<Token>,
    pub evidence: Evidence,
    /// The sensor reports its consultants' tokens cite, by number.
    pub reports: BTreeMap<u64, Json>,
    pub decisions: Vec<Decision>,
    /// Its tasks and commands: its `[[task]]` tokens and every token carrying its id in the
    /// mission's id field, in order.
    pub tasks: Vec<Arc<Token>>,
    /// The vehicles its tasks name.
    pub vehicles: Vec<String>,
    /// Tokens the net formed from it (commands, tasks it produced), in order.
    pub formed: Vec<Arc<Token>>,
    /// Its `dispatch` and `ack` entries.
    pub dispatch: Vec<(String, Step)>,
    /// What agents, vehicles and the world did on it (`agent` entries naming it: tasks
    /// sent, re-dispatches, captures, its end).
    pub world: Vec<Step>,
    /// Safety board interventions on its vehicles.
    pub safety: Vec<Step>,
    /// The seals of the nodes that forwarded what it was decided on, each opened again
    /// against the registry the auditor trusts, else the one the store recorded.
    pub seals: Vec<SealRecord>,
    /// Its tasks as the vehicles that took them recorded them ([`Explanation::follow_vehicle`]).
    pub taken: Vec<VehicleTake>,
    /// The vehicles whose stores were followed, in order.
    pub followed: Vec<String>,
    /// Every change of the net the record holds, in order (empty: it ran one net).
    pub net_changes: Vec<NetVersion>,
    /// Each token of its evidence a firing made: the transition and the net version it
    /// fired under (0: the net the store was created with).
    pub fired_under: Vec<(u64, String, u32)>,
}

/// A change of the net, as the record has it.
#[derive(Clone, Debug, PartialEq)]
pub struct NetVersion {
    pub version: u32,
    pub seq: u64,
    pub t_us: i64,
    pub signed_by: String,
    pub reason: String,
}

/// The net changes of `entries`, and which version each produced token was made under.
fn versions(
    r: &Replayed,
    entries: &[store::Entry],
) -> (Vec<NetVersion>, BTreeMap<u64, (String, u32)>) {
    let changes = entries
        .iter()
        .filter(|e| e.kind == kind::NET_CHANGE)
        .filter_map(|e| {
            let v = json_of(e);
            let c = authority::NetChange::parse(v["request"].as_str()?).ok()?;
            Some(NetVersion {
                version: u32::try_from(v["version"].as_u64()?).ok()?,
                seq: e.seq,
                t_us: e.t_us,
                signed_by: c.signed_by,
                reason: c.reason,
            })
        })
        .collect();
    let mut made = BTreeMap::new();
    let mut version = 0u32;
    for e in r.record.events() {
        match &e.body {
            EventBody::NetChanged { version: v, .. } => version = *v,
            EventBody::Fired(f) => {
                for (_, t) in f.produced() {
                    made.insert(t.id().0, (f.transition().to_string(), version));
                }
            }
            _ => {}
        }
    }
    (changes, made)
}

/// The mission ids a replayed record holds.
pub fn missions(r: &Replayed) -> Vec<(String, Arc<Token>)> {
    r.spec
        .roles
        .missions
        .iter()
        .flat_map(|(label, _)| r.record.tokens_labelled(label))
        .map(|t| (mission_id(&r.spec.roles, t), t.clone()))
        .collect()
}

/// Explains mission `asked` (its id, or its token id) from a replayed store and its entries;
/// each authorisation is also checked against `trusted`, if given.
pub fn explain(
    r: &Replayed,
    entries: &[store::Entry],
    asked: &str,
    trusted: Option<&Registry>,
) -> Result<Explanation, ExplainError> {
    let (id, m) = find_mission(r, asked)?;
    let evidence = r.record.explain(m.id()).ok_or(ExplainError::NoEvidence)?;
    let reports = cited_reports(entries, &evidence);
    let decisions = evidence
        .walk()
        .iter()
        .filter_map(|n| {
            r.authorisations
                .iter()
                .find(|a| a.token.id() == n.token.id())
        })
        .map(|a| Decision {
            recorded: a.clone(),
            against_trusted: trusted.map(|reg| authority::check_signature(reg, &a.token)),
            subject_label: match a.token.payload().get(tbcspn::SUBJECT_FIELD) {
                Some(Value::Int(id)) => u64::try_from(*id)
                    .ok()
                    .and_then(|id| r.record.token(tbcspn::TokenId(id)))
                    .map(|t| t.label().to_string()),
                _ => None,
            },
            taken_by: taken_by(r, a.token.id()),
        })
        .collect();
    let tasks = mission_tasks(r, &id, &m);
    let mut vehicles = task_vehicles(r, &tasks);
    let formed = formed_from(r, &m);
    let dispatch = entries
        .iter()
        .filter(|e| e.kind == kind::DISPATCH || e.kind == kind::ACK)
        .map(|e| (e.kind.clone(), step(e)))
        .filter(|(_, s)| s.body["mission_id"].as_str() == Some(id.as_str()))
        .collect();
    let world: Vec<Step> = entries
        .iter()
        .filter(|e| e.kind == kind::AGENT)
        .map(step)
        .filter(|s| s.body["mission"].as_str() == Some(id.as_str()))
        .collect();
    // A vehicle acting on it is one of its vehicles too (an agent entry's actor is a
    // vehicle's id, or `worker/…`, `supervisor:…`, `world`).
    for s in &world {
        if let Some(a) = s.body["actor"].as_str() {
            let vehicle = !a.contains(['/', ':']) && a != "world";
            if vehicle && !vehicles.iter().any(|v| v == a) {
                vehicles.push(a.to_string());
            }
        }
    }
    // Interventions on its vehicles from the moment it formed (a board's trip before the
    // mission is not the mission's).
    let safety = entries
        .iter()
        .filter(|e| e.kind == kind::SAFETY && e.t_us >= m.t().0)
        .map(step)
        .filter(|s| {
            s.body["vehicle"]
                .as_str()
                .is_some_and(|x| vehicles.iter().any(|y| y == x))
        })
        .collect();
    let seals = seals_about(r, entries, &m, trusted);
    let (net_changes, made) = versions(r, entries);
    let fired_under = if net_changes.is_empty() {
        Vec::new()
    } else {
        evidence
            .walk()
            .iter()
            .filter_map(|n| {
                let (tr, v) = made.get(&n.token.id().0)?;
                Some((n.token.id().0, tr.clone(), *v))
            })
            .collect()
    };
    Ok(Explanation {
        id,
        mission: m,
        evidence,
        reports,
        decisions,
        tasks,
        vehicles,
        formed,
        dispatch,
        world,
        safety,
        seals,
        taken: Vec::new(),
        followed: Vec::new(),
        net_changes,
        fired_under,
    })
}

/// The registry a seal in this store is opened against: the one the auditor trusts, else
/// the last one the store recorded.
fn seal_registry(r: &Replayed, trusted: Option<&Registry>) -> Option<Registry> {
    match trusted {
        Some(reg) => Some(reg.clone()),
        None => r
            .registry
            .as_deref()
            .and_then(|t| Registry::parse("registry", t).ok()),
    }
}

/// `sealed` opened again with [`Registry::unseal`] at `at_s` (seconds from the store's
/// epoch), in the store's deployment, at the bus key it arrived on: who sealed it, or why not.
fn open_again(
    r: &Replayed,
    registry: Option<&Registry>,
    sealed: &str,
    key: &str,
    at_s: f64,
) -> Result<String, String> {
    let at = r.deployment.epoch.plus_secs(at_s.clamp(0.0, 1.0e10));
    match registry {
        Some(reg) => reg
            .unseal(sealed, at, &r.deployment.id, key)
            .map(|u| u.holder)
            .map_err(|err| err.to_string()),
        None => Err("no registry to check it against".into()),
    }
}

impl Explanation {
    /// Adds the tasks of this mission that a vehicle's store (`entries`, verified by the
    /// caller) says it took, each opened again against `trusted`, else the registry of the
    /// replayed command store `r`: the command node's seal on the task, and the vehicle's own
    /// seal on having taken it (its relay key, at its `took` address; a store that anyone
    /// else made and fed a genuine task off the bus has none). Returns how many; refuses a
    /// store that is not a vehicle's, or a vehicle already followed.
    pub fn follow_vehicle(
        &mut self,
        r: &Replayed,
        trusted: Option<&Registry>,
        entries: &[store::Entry],
    ) -> Result<usize, String> {
        let registry = seal_registry(r, trusted);
        let Some(vehicle) = entries
            .iter()
            .find(|e| e.kind == kind::VEHICLE)
            .map(|e| text_of(&json_of(e), "vehicle"))
        else {
            return Err("not a vehicle's store (no vehicle_config entry)".into());
        };
        if self.followed.contains(&vehicle) {
            return Err(format!("vehicle {vehicle}'s store was given twice"));
        }
        self.followed.push(vehicle.clone());
        let before = self.taken.len();
        for e in entries.iter().filter(|e| e.kind == kind::TASK_TAKEN) {
            let v = json_of(e);
            if v["mission"].as_str() != Some(self.id.as_str()) {
                continue;
            }
            let key = text_of(&v, "key");
            let clock_s = v["clock_s"].as_f64().unwrap_or(0.0);
            let opened = took_task(r, registry.as_ref(), &self.id, &vehicle, &v, &key, clock_s);
            self.taken.push(VehicleTake {
                vehicle: vehicle.clone(),
                seq: e.seq,
                clock_s,
                key,
                opened,
            });
        }
        Ok(self.taken.len() - before)
    }
}

/// Whether a `task_taken` entry `v` of vehicle `vehicle` holds: the task arrived on that
/// vehicle's own task key, sealed by a command node's relay key (`node/…`), and the vehicle's
/// own seal says it took this mission. Who sealed the task, or the first thing that fails.
fn took_task(
    r: &Replayed,
    registry: Option<&Registry>,
    mission: &str,
    vehicle: &str,
    v: &Json,
    key: &str,
    clock_s: f64,
) -> Result<String, String> {
    let mut chunks = key.split('/');
    let (sector, on) = match (
        chunks.next(),
        chunks.next(),
        chunks.next(),
        chunks.next(),
        chunks.next(),
    ) {
        (Some("gswarm"), Some(s), Some("vehicle"), Some(id), Some("task")) => (s, id),
        _ => return Err(format!("{key} is not a vehicle's task key")),
    };
    if on != vehicle {
        return Err(format!("the task came on {on}'s key, not {vehicle}'s"));
    }
    let task = text_of(v, "sealed");
    let holder = open_again(r, registry, &task, key, clock_s)?;
    // The task itself names this mission (its line carries the id in a payload field).
    let names_it = sealed_tokens(&task).into_iter().any(|d| {
        d.payload
            .iter()
            .any(|(_, x)| matches!(x, Value::Str(m) if **m == *mission))
    });
    if !names_it {
        return Err("the sealed task is not one of this mission".into());
    }
    if !holder.starts_with("node/") {
        return Err(format!(
            "the task was sealed by {holder}, not by a command node"
        ));
    }
    let took_key = format!("gswarm/{sector}/vehicle/{vehicle}/took");
    let took = v["took"]
        .as_str()
        .ok_or("no seal of the vehicle's own on it")?;
    let by = open_again(r, registry, took, &took_key, clock_s)
        .map_err(|why| format!("the vehicle's own seal: {why}"))?;
    if by != format!("vehicle/{vehicle}") {
        return Err(format!("taken under {by}'s seal, not vehicle/{vehicle}'s"));
    }
    let line: Json = serde_json::from_str(took).unwrap_or_default();
    if line["line"].as_str() != Some(mission) {
        return Err("the vehicle's own seal is on another mission".into());
    }
    Ok(holder)
}

/// The `sealed` entries whose forwarded token is about the mission's target, each opened
/// with [`Registry::unseal`] at the time the node opened it (its own clock, recorded with
/// it), in the store's deployment, at the key it arrived on: against `trusted` if given, else the last registry the store recorded.
fn seals_about(
    r: &Replayed,
    entries: &[store::Entry],
    m: &Token,
    trusted: Option<&Registry>,
) -> Vec<SealRecord> {
    let Some(Value::Str(target)) = m.payload().get("target") else {
        return Vec::new();
    };
    let registry = seal_registry(r, trusted);
    entries
        .iter()
        .filter(|e| e.kind == kind::SEALED)
        .filter_map(|e| {
            let v = json_of(e);
            let text = v["sealed"].as_str()?.to_string();
            let about = sealed_tokens(&text)
                .into_iter()
                .any(|d| matches!(d.payload.get("target"), Some(Value::Str(t)) if **t == **target));
            if !about {
                return None;
            }
            let key = text_of(&v, "key");
            // At the time the node opened it by its own clock, as it recorded it.
            let opened_at = v["opened_at_s"].as_f64().unwrap_or(secs(e.t_us));
            let opened = open_again(r, registry.as_ref(), &text, &key, opened_at);
            Some(SealRecord {
                step: step(e),
                from: text_of(&v, "from"),
                key,
                opened_at_s: opened_at,
                opened,
            })
        })
        .collect()
}

/// The tokens of the line a sealed message carries, as read (whether its seal holds is
/// checked apart, by [`open_again`]).
fn sealed_tokens(sealed: &str) -> Vec<tbcspn::TokenDraft> {
    let inner: Json = serde_json::from_str(sealed).unwrap_or_default();
    netspec::parse_inputs(inner["line"].as_str().unwrap_or(""))
        .into_iter()
        .filter_map(Result::ok)
        .filter_map(|ev| ev.token)
        .collect()
}

fn text_of(v: &Json, k: &str) -> String {
    v[k].as_str().unwrap_or_default().to_string()
}

/// The mission asked for, by its mission id or its token id (whole ids only: `M-trk-17-9`
/// is not `M-trk-17-90`).
fn find_mission(r: &Replayed, asked: &str) -> Result<(String, Arc<Token>), ExplainError> {
    let all = missions(r);
    all.iter()
        .find(|(id, t)| id == asked || t.id().0.to_string() == asked || t.id().to_string() == asked)
        .cloned()
        .ok_or_else(|| ExplainError::NoMission {
            asked: asked.to_string(),
            missions: all.into_iter().map(|(id, _)| id).collect(),
        })
}

fn json_of(e: &store::Entry) -> Json {
    serde_json::from_str::<Json>(&e.body).unwrap_or_default()
}

fn step(e: &store::Entry) -> Step {
    Step {
        seq: e.seq,
        t_us: e.t_us,
        body: json_of(e),
    }
}

/// The sensor reports the evidence tree's tokens cite, by number, as the store recorded them.
fn cited_reports(entries: &[store::Entry], evidence: &Evidence) -> BTreeMap<u64, Json> {
    let cited: Vec<u64> = evidence
        .walk()
        .iter()
        .flat_map(|n| cited(&n.token))
        .collect();
    entries
        .iter()
        .filter(|e| e.kind == kind::OBSERVATION)
        .map(json_of)
        .filter_map(|v| {
            let n = v["id"].as_u64()?;
            cited.contains(&n).then(|| (n, v["report"].clone()))
        })
        .collect()
}

/// Its tasks: what the net declares tasks of it, and any token that entered or formed
/// carrying its id in the mission's id field (a simulator's workers publish their tasks from
/// outside).
fn mission_tasks(r: &Replayed, id: &str, m: &Arc<Token>) -> Vec<Arc<Token>> {
    let mut tasks = tasks_of(&r.spec.roles, &r.record, id);
    if let Some(field) = r.spec.roles.mission_id_field(m.label()) {
        for e in r.record.events() {
            let tokens: Vec<&Arc<Token>> = match &e.body {
                EventBody::TokenEntered { token, .. } => vec![token],
                EventBody::Fired(f) => f.produced().map(|(_, t)| t).collect(),
                _ => Vec::new(),
            };
            for t in tokens {
                let carries = matches!(t.payload().get(field), Some(Value::Str(s)) if **s == *id);
                if carries && t.id() != m.id() && !tasks.iter().any(|k| k.id() == t.id()) {
                    tasks.push(t.clone());
                }
            }
        }
    }
    tasks.sort_by_key(|t| t.id());
    tasks
}

/// Its vehicles: what its tasks' declared vehicle field names.
fn task_vehicles(r: &Replayed, tasks: &[Arc<Token>]) -> Vec<String> {
    let vehicle_field = |label: &str| {
        r.spec
            .roles
            .tasks
            .iter()
            .find(|k| k.label == label)
            .map(|k| k.vehicle.clone())
    };
    let mut vehicles: Vec<String> = Vec::new();
    for t in tasks {
        if let Some(Value::Str(v)) =
            vehicle_field(t.label()).and_then(|f| t.payload().get(f.as_str()).cloned())
        {
            if !vehicles.iter().any(|x| **x == *v) {
                vehicles.push(v.to_string());
            }
        }
    }
    vehicles
}

/// Every token a firing produced whose evidence tree holds the mission.
fn formed_from(r: &Replayed, m: &Arc<Token>) -> Vec<Arc<Token>> {
    r.record
        .events()
        .iter()
        .filter_map(|e| match &e.body {
            EventBody::Fired(f) => Some(f.produced().map(|(_, t)| t.clone()).collect::<Vec<_>>()),
            _ => None,
        })
        .flatten()
        .filter(|t| {
            t.id() != m.id()
                && r.record
                    .explain(t.id())
                    .is_some_and(|e| e.walk().iter().any(|n| n.token.id() == m.id()))
        })
        .collect()
}

/// The sensor reports `t` cites, by number (its [`CITES_FIELD`] list).
fn cited(t: &Token) -> Vec<u64> {
    match t.payload().get(CITES_FIELD) {
        Some(Value::List(l)) => l
            .iter()
            .filter_map(|v| match v {
                Value::Int(i) => u64::try_from(*i).ok(),
                _ => None,
            })
            .collect(),
        _ => Vec::new(),
    }
}

fn secs(t_us: i64) -> f64 {
    crate::secs(t_us)
}

fn text(v: &Json, k: &str) -> String {
    match &v[k] {
        Json::String(s) => shown(s).into_owned(),
        Json::Null => "-".into(),
        other => shown(&other.to_string()).into_owned(),
    }
}

/// One sensor report as a line: its number, sensor, stamp, and what it said.
fn report_line(n: u64, r: &Json) -> String {
    let reading = &r["reading"];
    let sensor = ["sensor", "modality"]
        .iter()
        .find_map(|k| reading[*k].as_str())
        .unwrap_or("?");
    let said = match reading.as_object() {
        Some(o) => o
            .iter()
            .filter(|(k, _)| !matches!(k.as_str(), "sensor" | "modality" | "site"))
            .map(|(k, v)| match v.as_f64() {
                Some(x) if v.is_f64() => format!("{k}={x:.1}"),
                _ => format!("{k}={}", shown(&v.to_string())),
            })
            .collect::<Vec<_>>()
            .join(", "),
        None => shown(&reading.to_string()).into_owned(),
    };
    format!(
        "↳ sensor report #{n} ({}, stamped {:.3}s): {said}",
        shown(sensor),
        r["t"].as_f64().unwrap_or(f64::NAN)
    )
}

impl Explanation {
    /// The explanation as text: evidence (refreshes collapsed, sensor reports at the
    /// leaves), decisions with their signatures, then what the mission became.
    pub fn render(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "\nEvidence, down to the sensor reports and the authorisation:"
        );
        let cites = |t: &Token| -> Vec<String> {
            cited(t)
                .into_iter()
                .map(|n| match self.reports.get(&n) {
                    Some(r) => report_line(n, r),
                    None => format!("↳ sensor report #{n}: not in this store"),
                })
                .collect()
        };
        s.push_str(&account::render_evidence_with(&self.evidence, &cites));
        for d in &self.decisions {
            render_decision(&mut s, d);
        }
        if !self.tasks.is_empty() {
            let _ = writeln!(
                s,
                "\nTasks and commands carrying its id{}:",
                if self.vehicles.is_empty() {
                    String::new()
                } else {
                    format!(" (vehicles {})", self.vehicles.join(", "))
                }
            );
            for t in &self.tasks {
                let _ = writeln!(s, "  {:>9.3}s  {}", t.t().as_secs_f64(), describe(t));
            }
        }
        let formed: Vec<&Arc<Token>> = self
            .formed
            .iter()
            .filter(|t| !self.tasks.iter().any(|k| k.id() == t.id()))
            .collect();
        if !formed.is_empty() {
            let _ = writeln!(s, "\nWhat the net formed from it:");
            for t in formed {
                let _ = writeln!(s, "  {:>9.3}s  {}", t.t().as_secs_f64(), describe(t));
            }
        }
        if !self.dispatch.is_empty() {
            let _ = writeln!(s, "\nDispatch:");
            for (k, e) in &self.dispatch {
                let _ = writeln!(s, "  {:>9.3}s  {k} (store entry {})", secs(e.t_us), e.seq);
            }
        }
        self.render_world(&mut s);
        self.render_seals(&mut s);
        self.render_taken(&mut s);
        if !self.net_changes.is_empty() {
            let _ = writeln!(s, "\nThe net changed while the record ran:");
            for c in &self.net_changes {
                let _ = writeln!(
                    s,
                    "  {:>9.3}s  version {} signed by {}: {} (store entry {})",
                    secs(c.t_us),
                    c.version,
                    shown(&c.signed_by),
                    shown(&c.reason),
                    c.seq
                );
            }
            let _ = writeln!(
                s,
                "Its evidence, firing by firing, with the net version each fired under:"
            );
            for (id, tr, v) in &self.fired_under {
                let _ = writeln!(s, "  #{id} by {tr} under version {v}");
            }
        }
        if !self.safety.is_empty() {
            let _ = writeln!(s, "\nSafety interventions on its vehicles:");
            for e in &self.safety {
                let v = &e.body;
                let _ = writeln!(
                    s,
                    "  {:>9.3}s  {} {}: {} ({})",
                    secs(e.t_us),
                    text(v, "vehicle"),
                    text(v, "channel"),
                    text(v, "action"),
                    text(v, "cause")
                );
            }
        }
        s
    }

    /// What agents, vehicles and the world did on it.
    fn render_world(&self, s: &mut String) {
        if !self.world.is_empty() {
            let _ = writeln!(s, "\nWhat the vehicles and the world did on it:");
            for e in &self.world {
                let _ = writeln!(
                    s,
                    "  {:>9.3}s  {} {}: {}",
                    secs(e.t_us),
                    text(&e.body, "actor"),
                    text(&e.body, "what"),
                    text(&e.body, "text")
                );
            }
        }
    }

    /// The forwarding seals, each with whether it opens.
    fn render_seals(&self, s: &mut String) {
        if !self.seals.is_empty() {
            let _ = writeln!(s, "\nSealed by the node that forwarded it:");
            for c in &self.seals {
                let verdict = match &c.opened {
                    Ok(holder) => format!("opens as {}'s", shown(holder)),
                    Err(why) => format!("DOES NOT OPEN: {}", shown(why)),
                };
                let _ = writeln!(
                    s,
                    "  {:>9.3}s  from {} on {}: {verdict} (store entry {})",
                    c.opened_at_s,
                    shown(&c.from),
                    shown(&c.key),
                    c.step.seq
                );
            }
        }
    }

    /// Its tasks as the vehicles recorded taking them.
    fn render_taken(&self, s: &mut String) {
        if self.followed.is_empty() {
            return;
        }
        let _ = writeln!(s, "\nTaken by its vehicles (from their own stores):");
        for t in &self.taken {
            let verdict = match &t.opened {
                Ok(holder) => format!("sealed by {}, taken under its own seal", shown(holder)),
                Err(why) => format!("DOES NOT HOLD: {}", shown(why)),
            };
            let _ = writeln!(
                s,
                "  {:>9.3}s  {} took its task on {}: {verdict} (its store entry {})",
                t.clock_s,
                shown(&t.vehicle),
                shown(&t.key),
                t.seq
            );
        }
        for v in &self.followed {
            if !self.taken.iter().any(|t| t.vehicle == *v) {
                let _ = writeln!(
                    s,
                    "             {} : its store holds no task of this mission",
                    shown(v)
                );
            }
        }
    }

    /// The authorisations of the mission whose signature does not verify, against the
    /// recorded registry or against the one the auditor trusts, and the forwarding seals
    /// that do not open.
    pub fn unverified(&self) -> usize {
        self.decisions
            .iter()
            .filter(|d| {
                !d.recorded.signature.verifies()
                    || d.against_trusted.as_ref().is_some_and(|c| !c.verifies())
            })
            .count()
            + self.seals.iter().filter(|c| c.opened.is_err()).count()
            + self.taken.iter().filter(|t| t.opened.is_err()).count()
    }

    /// The explanation as one JSON object.
    pub fn to_json(&self) -> Json {
        let steps = |v: &[Step]| -> Vec<Json> {
            v.iter()
                .map(|e| json!({"seq": e.seq, "t": secs(e.t_us), "entry": e.body}))
                .collect()
        };
        json!({
            "mission_id": self.id,
            "mission": &*self.mission,
            "evidence": self.evidence,
            "sensor_reports": self.reports,
            "authorisations": self.decisions.iter().map(|d| json!({
                "token": d.recorded.token.id().0,
                "entry": d.recorded.seq,
                "decision": d.recorded.token.payload().get("decision").map(|v| v.to_string()),
                "mission_type": d.recorded.token.payload().get("mission_type").map(|v| v.to_string()),
                "decided_by": d.recorded.token.source(),
                "subject_label": d.subject_label,
                "taken_by": d.taken_by.as_ref().map(|(t, p)| json!({"transition": t, "produced": p})),
                "signature_verifies": d.recorded.signature.verifies(),
                "signature": d.recorded.signature.to_string(),
                "verifies_against_trusted": d.against_trusted.as_ref().map(|c| c.verifies()),
                "against_trusted": d.against_trusted.as_ref().map(|c| c.to_string()),
            })).collect::<Vec<_>>(),
            "tasks": self.tasks.iter().map(|t| &**t).collect::<Vec<_>>(),
            "vehicles": self.vehicles,
            "formed": self.formed.iter().map(|t| &**t).collect::<Vec<_>>(),
            "dispatch": self.dispatch.iter().map(|(k, e)| json!({"kind": k, "seq": e.seq, "t": secs(e.t_us)})).collect::<Vec<_>>(),
            "world": steps(&self.world),
            "safety": steps(&self.safety),
            "taken_by_vehicles": self.taken.iter().map(|t| json!({
                "vehicle": t.vehicle, "seq": t.seq, "clock_s": t.clock_s, "key": t.key,
                "sealed_by": t.opened.as_ref().ok(), "refused": t.opened.as_ref().err(),
            })).collect::<Vec<_>>(),
            "seals": self.seals.iter().map(|c| json!({
                "seq": c.step.seq, "t": secs(c.step.t_us), "opened_at_s": c.opened_at_s,
                "from": c.from, "key": c.key,
                "opens_as": c.opened.as_ref().ok(), "refused": c.opened.as_ref().err(),
            })).collect::<Vec<_>>(),
            "net_changes": self.net_changes.iter().map(|c| json!({
                "version": c.version, "seq": c.seq, "t": secs(c.t_us),
                "signed_by": c.signed_by, "reason": c.reason,
            })).collect::<Vec<_>>(),
            "fired_under": self.fired_under.iter().map(|(id, tr, v)| json!({
                "token": id, "transition": tr, "net_version": v,
            })).collect::<Vec<_>>(),
        })
    }
}

/// A token with its payload, as one line.
fn describe(t: &Token) -> String {
    let fields: Vec<String> = t
        .payload()
        .iter()
        .map(|(k, v)| format!("{k}={}", shown(&v.to_string())))
        .collect();
    format!("{} ({})", tok(t), fields.join(", "))
}

/// The firing that consumed `decision`: its transition and the labels it produced.
fn taken_by(r: &Replayed, decision: tbcspn::TokenId) -> Option<(String, Vec<String>)> {
    r.record.events().iter().find_map(|e| match &e.body {
        tbcspn::EventBody::Fired(f)
            if f.bound()
                .any(|b| b.arc == tbcspn::ArcKind::Input && b.token.id() == decision) =>
        {
            Some((
                f.transition().to_string(),
                f.produced()
                    .map(|(_, t)| format!("{} {}", t.id(), t.label()))
                    .collect(),
            ))
        }
        _ => None,
    })
}

fn render_decision(s: &mut String, d: &Decision) {
    let t = &d.recorded.token;
    let f = |k: &str| match t.payload().get(k) {
        Some(Value::Str(v)) => shown(v).into_owned(),
        Some(v) => shown(&v.to_string()).into_owned(),
        None => "-".into(),
    };
    let utc = |k: &str| match t.payload().get(k) {
        Some(Value::Int(v)) => authority::Utc(*v).to_string(),
        _ => "-".into(),
    };
    let _ = writeln!(
        s,
        "\nDecided by {} (key {}): {} {} for #{}{} (target {}, digest {}) in deployment {}, reason {}, valid {} to {}.",
        shown(t.source()),
        f("key_id"),
        f("decision"),
        f("mission_type"),
        f("subject"),
        d.subject_label
            .as_deref()
            .map(|l| format!(" {}", shown(l)))
            .unwrap_or_default(),
        f("target"),
        f("subject_digest"),
        f("deployment"),
        f("reason"),
        utc("issued_utc_us"),
        utc("expires_utc_us")
    );
    if let Some((transition, produced)) = &d.taken_by {
        let _ = writeln!(
            s,
            "  taken by {} into {}",
            shown(transition),
            if produced.is_empty() {
                "nothing".to_string()
            } else {
                produced.join(", ")
            }
        );
    }
    let _ = writeln!(
        s,
        "  store entry {}; against the recorded registry, {}",
        d.recorded.seq, d.recorded.signature
    );
    if let Some(c) = &d.against_trusted {
        let _ = writeln!(s, "  against the trusted registry, {c}");
    }
    // A delegated key's decision: whose authority it was.
    if let Some(Value::Str(text)) = t.payload().get("delegation") {
        let _ = match authority::Delegation::parse(text) {
            Ok(d) => writeln!(
                s,
                "  under the standing delegation of {} (key {}, {}): {:?} for {}, valid {} to {}, {}.",
                shown(&d.signed_by),
                shown(&d.key_id),
                shown(&d.nonce),
                d.mission_types,
                shown(&d.delegate),
                d.valid_from,
                d.valid_until,
                shown(&d.reason)
            ),
            Err(e) => writeln!(s, "  under a delegation that does not read: {e}"),
        };
    }
}

/// One change request the record holds, applied or refused, with the diff it proposed
/// against the net then in force.
#[derive(Clone, Debug, PartialEq)]
pub struct NetHistoryEntry {
    pub seq: u64,
    pub t_us: i64,
    /// The version it made, if it was applied.
    pub applied: Option<u32>,
    /// Why it was refused, if it was.
    pub refused: Option<String>,
    /// The request as signed, when it parses.
    pub change: Option<authority::NetChange>,
    /// Its unified diff against the net in force when it arrived (empty if it did not parse).
    pub diff: String,
}

/// Every change request of `entries` in order, from the net the store was created with,
/// `created_with`: what `gswarm net diff` prints and the console lists.
pub fn net_history(created_with: &str, entries: &[store::Entry]) -> Vec<NetHistoryEntry> {
    let mut in_force = created_with.to_string();
    let mut out = Vec::new();
    for e in entries {
        let applied = e.kind == kind::NET_CHANGE;
        if !applied && e.kind != kind::NET_CHANGE_REFUSED {
            continue;
        }
        let v = json_of(e);
        let change = authority::NetChange::parse(v["request"].as_str().unwrap_or("")).ok();
        let version = if applied {
            v["version"].as_u64().and_then(|n| u32::try_from(n).ok())
        } else {
            None
        };
        let diff = change.as_ref().map_or_else(String::new, |c| {
            netspec::edit::unified(
                &in_force,
                &c.net_after,
                "in force",
                &match version {
                    Some(n) => format!("version {n}"),
                    None => "proposed (refused)".to_string(),
                },
            )
        });
        if let (true, Some(c)) = (applied, &change) {
            in_force = c.net_after.clone();
        }
        out.push(NetHistoryEntry {
            seq: e.seq,
            t_us: e.t_us,
            applied: version,
            refused: (!applied).then(|| v["why"].as_str().unwrap_or("").to_string()),
            change,
            diff,
        });
    }
    out
}
