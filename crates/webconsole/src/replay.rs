//! `gswarm serve --replay DB`: the console on a recorded store, read-only, with a time
//! scrubber. The store is verified (chain, signed head) and its run re-derived by the node's
//! own replay before anything is shown; the marking at any time is then read from the
//! recorded events (a token is in a place from the event that put it there until the one that
//! took it away), never re-simulated.
//!
//! It owns the reading of a record at a time; it must not write to the store (it is opened
//! read-only) and never accepts a decision or a control.

use crate::live::{self, Cmd, Shared, Snapshot};
use crate::picture::Picture;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{mpsc, Arc, RwLock};
use tbcspn::{ArcKind, EventBody, TokenId};

/// What a replay holds: the recorded net and its whole record.
#[derive(Debug)]
pub struct Replay {
    pub spec: netspec::NetSpec,
    pub record: tbcspn::Record,
    /// The time of the last recorded event, s.
    pub end: f64,
    /// The change requests of the net the store holds, applied or refused, as the live
    /// console lists them (a replay listed none: an outside review's).
    pub changes: Vec<Value>,
}

/// A place's tokens shown per place at a time, at most.
const AT_MAX: usize = 50;

impl Replay {
    /// The marking at engine time `t`: per place, the tokens there (the first [`AT_MAX`]),
    /// with the count of each, the last firing at or before `t`, and how many events had
    /// happened.
    pub fn at(&self, t: f64) -> Value {
        let mut places: BTreeMap<&str, BTreeMap<u64, Value>> = self
            .spec
            .places
            .iter()
            .map(|p| (p.name.as_str(), BTreeMap::new()))
            .collect();
        let brief = |tok: &tbcspn::Token| live::token_json(tok);
        let (mut last, mut n) = (Value::Null, 0usize);
        for e in self.record.events() {
            if e.t.as_secs_f64() > t {
                break;
            }
            n += 1;
            match &e.body {
                EventBody::TokenEntered { token, places: to } => {
                    for p in to {
                        if let Some(m) = places.get_mut(&**p) {
                            m.insert(token.id().0, brief(token));
                        }
                    }
                }
                EventBody::Fired(f) => {
                    for b in f.bound().filter(|b| b.arc == ArcKind::Input) {
                        if let Some(m) = places.get_mut(b.place) {
                            m.remove(&b.token.id().0);
                        }
                    }
                    for (p, tok) in f.produced() {
                        if let Some(m) = places.get_mut(p) {
                            m.insert(tok.id().0, brief(tok));
                        }
                    }
                    last = json!({"transition": &**f.transition(), "seq": e.seq, "t": e.t.as_secs_f64()});
                }
                EventBody::Expired { token, place, .. } => {
                    if let Some(m) = places.get_mut(&**place) {
                        m.remove(&token.0);
                    }
                }
                _ => {}
            }
        }
        let counts: serde_json::Map<String, Value> = places
            .iter()
            .map(|(p, m)| (p.to_string(), json!(m.len())))
            .collect();
        let tokens: serde_json::Map<String, Value> = places
            .into_iter()
            .map(|(p, m)| {
                (
                    p.to_string(),
                    Value::Array(m.into_values().take(AT_MAX).collect()),
                )
            })
            .collect();
        json!({"t": t, "end": self.end, "events": n, "counts": counts, "places": tokens,
            "last_firing": last})
    }
}

/// Opens `db` read-only, verifies it and replays it; the console then serves it.
pub fn start(db: &Path) -> Result<Arc<Shared>, String> {
    // Served from the very entries verified, read once.
    let (s, _, entries) = store::Store::read_verified_entries(db, &store::Anchors::default())
        .map_err(|b| format!("{}: the store does not verify: {b}", db.display()))?;
    let r = node::replay_entries(&entries).map_err(|e| format!("{}: {e}", db.display()))?;
    let end = r.record.events().last().map_or(0.0, |e| e.t.as_secs_f64());
    let created_with = r.net_versions.first().unwrap_or(&r.net_text);
    let changes = node::explain::net_history(created_with, &entries)
        .iter()
        .map(live::change_json)
        .collect();
    let replay = Arc::new(Replay {
        spec: r.spec,
        record: r.record,
        end,
        changes,
    });
    let spec = &replay.spec;
    let record = &replay.record;
    let mut picture = Picture::default();
    // Each part of the record read by the net it ran under (every version was checked when
    // it was applied; one that no longer parses leaves its part read by the net before).
    if let Err(e) = picture.follow(spec, &r.net_versions) {
        eprintln!("gswarm console: the picture reads by the net before the change: {e}");
    }
    picture.update(record, spec);
    let stage = |place: &str| live::stage_of_place(spec, place);
    let (tracks_total, tracks) = picture.table(end, live::TRACKS_MAX, &stage);
    let missions = live::missions_json(spec, record, live::MISSIONS_MAX);
    let at_end = replay.at(end);
    let state = json!({
        "replay": true, "end": end, "now": end, "clock": end, "speed": 1.0, "paused": true,
        "utc": r.deployment.utc(tbcspn::Time::from_secs_f64(end).unwrap_or(tbcspn::Time::ZERO)).to_string(),
        "version": 1, "head": s.head().0, "counts": at_end["counts"], "enabled": [],
        "last_firing": at_end["last_firing"], "events": record.events().len(),
        "awaiting": 0, "missions": missions.len(), "alerts": 0, "tracks": tracks_total,
        "next_report": null,
    });
    let snapshot = Snapshot {
        version: 1,
        state,
        net: live::net_json(spec),
        queue: json!([]),
        missions: Value::Array(missions),
        map: live::map_json(&live::policy_zones()?, Vec::new(), tracks_total),
        tracks: Value::Array(tracks),
        alerts: Vec::new(),
        decisions: Vec::new(),
    };
    let (tx, rx) = mpsc::sync_channel::<Cmd>(live::CMDS_MAX);
    let (changed, _) = tokio::sync::broadcast::channel(4);
    let shared = Arc::new(Shared {
        snapshot: RwLock::new(snapshot),
        events: RwLock::new(record.events().iter().map(live::row).collect()),
        changed,
        cmds: std::sync::Mutex::new(tx),
        replay: Some(replay.clone()),
    });
    std::thread::Builder::new()
        .name("replay".into())
        .spawn(move || {
            for cmd in rx {
                answer(&replay, cmd);
            }
        })
        .map_err(|e| e.to_string())?;
    Ok(shared)
}

fn answer(r: &Replay, cmd: Cmd) {
    let read_only = || Err((403, "a replay is read-only".to_string()));
    match cmd {
        Cmd::Evidence { token, reply } => {
            let _ = reply.send(
                r.record
                    .explain(TokenId(token))
                    .map(|e| serde_json::to_value(e).unwrap_or(Value::Null))
                    .ok_or((404, format!("no token #{token}"))),
            );
        }
        Cmd::Place { name, reply, .. } => {
            let at = r.at(r.end);
            let _ = reply.send(match at["places"].get(&name) {
                Some(tokens) => Ok(json!({"place": name, "total": at["counts"][&name],
                    "offset": 0, "tokens": tokens, "history": []})),
                None => Err((404, format!("no place `{name}`"))),
            });
        }
        Cmd::Transition { reply, .. } => {
            let _ = reply.send(Err((
                404,
                "a replay shows the marking, not the transitions' state".into(),
            )));
        }
        Cmd::NetChanges { reply } => {
            let _ = reply.send(Ok(json!(r.changes)));
        }
        Cmd::Decide { reply, .. }
        | Cmd::Control { reply, .. }
        | Cmd::NetCheck { reply, .. }
        | Cmd::NetChange { reply, .. } => {
            let _ = reply.send(read_only());
        }
    }
}
