//! Replay: a store's run re-run on a fresh engine of the recorded net, every entry checked
//! against what the engine does with it. Owns the walk over the entries; how an input line
//! becomes calls, and how an event is written, are the node's (one path, live and here).

use super::{
    authority_of, body_json, event_json, input_calls, kind, mission_id, Divergence, NodeError,
    RecordedAuthorisation, Replayed,
};
use crate::InputClock;
use authority::{Deployment, Gate, Registry, Utc};
use netspec::{parse_net, Call};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use store::Store;
use tbcspn::{Config, Engine, EventBody, Record};

/// Re-runs a store's run on a fresh engine of the recorded net and checks every entry
/// against it: each input line yields exactly the calls recorded after it, each call exactly
/// the events recorded (byte for byte), each registry change is applied where it was
/// recorded, each dispatch names a mission the net formed (once), each acknowledgement a
/// dispatched one (once); and each admitted authorisation's signature is re-checked.
pub fn replay(store: &Store) -> Result<Replayed, NodeError> {
    replay_entries(&store.entries(None)?)
}

/// [`replay`] of entries already read (and verified: `Store::verified_entries`).
pub fn replay_entries(entries: &[store::Entry]) -> Result<Replayed, NodeError> {
    let mut walk = Replay::start(entries)?;
    for (i, e) in entries.iter().enumerate() {
        if let Some(made) = walk.entry(i, e)? {
            walk.out.calls += made.len() as u64;
            walk.compare_events(e)?;
        }
    }
    walk.finish()
}

fn bad(seq: u64, why: &dyn fmt::Display) -> NodeError {
    NodeError::BadEntry {
        seq,
        why: why.to_string(),
    }
}

fn registry_text(e: &store::Entry) -> Result<String, NodeError> {
    body_json(e)?["text"]
        .as_str()
        .map(str::to_string)
        .ok_or_else(|| bad(e.seq, &"a registry entry without its text"))
}

/// The walk's state: what the replay has re-derived so far, and what the entries ahead must
/// agree with.
struct Replay<'a> {
    entries: &'a [store::Entry],
    out: Replayed,
    /// The recorded `engine` entries, and the next one due.
    recorded: Vec<&'a store::Entry>,
    next_recorded: usize,
    authority_places: BTreeSet<String>,
    in_force: Registry,
    /// The `call` entries after an input line, already checked against the calls it makes.
    checked: usize,
    formed: BTreeMap<String, u64>,
    dispatched: BTreeSet<String>,
    acked: BTreeSet<String>,
    first_registry: bool,
}

impl<'a> Replay<'a> {
    /// The recorded net, seed, registry and deployment, on a fresh engine behind the gate.
    fn start(entries: &'a [store::Entry]) -> Result<Replay<'a>, NodeError> {
        let net = entries
            .iter()
            .find(|e| e.kind == kind::NET)
            .ok_or(NodeError::NoNet)?;
        let v = body_json(net)?;
        let file = v["file"].as_str().unwrap_or("net").to_string();
        let text = v["text"]
            .as_str()
            .ok_or_else(|| bad(net.seq, &"no net text"))?
            .to_string();
        let config = Config {
            seed: v["seed"].as_u64().unwrap_or(0),
            record_not_fired: v["record_not_fired"].as_bool().unwrap_or(true),
            ..Config::default()
        };
        let mut spec = parse_net(&file, &text).map_err(NodeError::Net)?;
        if v["without_windows"].as_bool() == Some(true) {
            spec = spec.without_windows();
        }
        let first_registry = entries.iter().find(|e| e.kind == kind::REGISTRY);
        let registry = first_registry.map(registry_text).transpose()?;
        let (deployment, clock) = match entries.iter().find(|e| e.kind == kind::DEPLOYMENT) {
            Some(e) => {
                let v = body_json(e)?;
                let d = Deployment::new(
                    v["id"].as_str().unwrap_or_default(),
                    Utc(v["epoch_utc_us"].as_i64().unwrap_or(0)),
                );
                (d, InputClock::of(&v))
            }
            None => (Deployment::default(), InputClock::Feed),
        };
        let gate = authority_of(registry.as_deref(), &deployment).map_err(|e| match e {
            NodeError::BadEntry { why, .. } => NodeError::BadEntry {
                seq: first_registry.map_or(0, |r| r.seq),
                why,
            },
            other => other,
        })?;
        let in_force = gate.registry.clone();
        let engine = Engine::new(spec.build().map_err(NodeError::Net)?, config)
            .with_authority(Box::new(gate));
        let authority_places = spec
            .roles
            .authority
            .iter()
            .map(|a| a.place.clone())
            .collect();
        Ok(Replay {
            entries,
            out: Replayed {
                spec,
                engine,
                record: Record::new(),
                calls: 0,
                events: 0,
                registry,
                registry_changes: 0,
                deployment,
                clock,
                net_in_force: text.clone(),
                net_versions: vec![text.clone()],
                net_text: text,
                net_changes: 0,
                change_nonces: BTreeSet::new(),
                change_space: None,
                inputs: 0,
                dispatches: 0,
                acks: 0,
                world: 0,
                authorisations: Vec::new(),
            },
            recorded: entries.iter().filter(|e| e.kind == kind::ENGINE).collect(),
            next_recorded: 0,
            authority_places,
            in_force,
            checked: 0,
            formed: BTreeMap::new(),
            dispatched: BTreeSet::new(),
            acked: BTreeSet::new(),
            first_registry: true,
        })
    }

    /// Entry `i`: the calls it made the engine take, or `None` for an entry that makes none
    /// (checked here all the same).
    fn entry(&mut self, i: usize, e: &store::Entry) -> Result<Option<Vec<Call>>, NodeError> {
        match e.kind.as_str() {
            kind::CALL => {
                if self.checked > 0 {
                    self.checked -= 1;
                    return Ok(None);
                }
                let c = Call::from_json(&e.body).map_err(|why| bad(e.seq, &why))?;
                // A call that failed when recorded fails the same way now; only its events
                // count.
                let _ = c.apply(&mut self.out.engine);
                Ok(Some(vec![c]))
            }
            kind::INPUT => self.input(i, e).map(Some),
            kind::REGISTRY => self.registry(e).map(|()| None),
            kind::DISPATCH | kind::ACK => self.dispatch_or_ack(e).map(|()| None),
            kind::AGENT | kind::SAFETY | kind::OBSERVATION | kind::SEALED => {
                body_json(e)?;
                self.out.world += 1;
                Ok(None)
            }
            kind::START => {
                let v = body_json(e)?;
                if v["nonce"].as_str().is_none() {
                    return Err(bad(e.seq, &"a start entry without its nonce"));
                }
                if v["after_input"].as_u64() != Some(self.out.inputs) {
                    let why = format!(
                        "a start entry that does not follow input {}",
                        self.out.inputs
                    );
                    return Err(bad(e.seq, &why));
                }
                Ok(None)
            }
            // No call, but events: compared right after it.
            kind::NET_CHANGE => self.net_change(e).map(|()| Some(Vec::new())),
            kind::NET_CHANGE_REFUSED => body_json(e).map(|_| None),
            kind::ENGINE | kind::NET | kind::DEPLOYMENT => Ok(None),
            other => Err(bad(e.seq, &format!("an entry of unknown kind {other:?}"))),
        }
    }

    /// An input line, numbered and timed where it was due, re-derived into its calls; the
    /// entries that follow must be exactly those calls, before any event is compared: an
    /// edited line is named where its calls differ.
    fn input(&mut self, i: usize, e: &store::Entry) -> Result<Vec<Call>, NodeError> {
        let v = body_json(e)?;
        let n = self.out.inputs + 1;
        if v["n"].as_u64() != Some(n) {
            let why = format!("input numbered {} where {n} was due", v["n"]);
            return Err(bad(e.seq, &why));
        }
        let now = self.out.engine.now();
        if e.t_us != now.0 {
            let why = format!("input at {} µs, but the engine was at {} µs", e.t_us, now.0);
            return Err(bad(e.seq, &why));
        }
        let line = v["text"]
            .as_str()
            .ok_or_else(|| bad(e.seq, &"an input entry without its text"))?;
        self.out.inputs = n;
        let received = v["received_utc_us"].as_i64();
        let floor = self.out.clock.floor(self.out.deployment.epoch, received);
        let made = input_calls(&mut self.out.engine, n, line, v["refused"].as_str(), floor);
        for (k, c) in made.iter().enumerate() {
            let want = c.to_json();
            match self.entries.get(i + 1 + k) {
                Some(x) if x.kind == kind::CALL && x.body == want => {}
                x => {
                    return Err(NodeError::Diverged(Divergence {
                        seq: x.map_or(e.seq, |x| x.seq),
                        of: None,
                        recorded: x.map(|x| format!("{} {}", x.kind, x.body)),
                        replayed: Some(format!("call {want}")),
                    }))
                }
            }
        }
        self.checked = made.len();
        Ok(made)
    }

    /// A change of the net, re-checked against the registry in force and the net it names,
    /// and applied where it was recorded: the engine's events after it must match.
    fn net_change(&mut self, e: &store::Entry) -> Result<(), NodeError> {
        let v = body_json(e)?;
        let request = v["request"]
            .as_str()
            .ok_or_else(|| bad(e.seq, &"a net change without its request"))?;
        let c = authority::NetChange::parse(request).map_err(|why| bad(e.seq, &why))?;
        let at = self.out.deployment.utc(self.out.engine.now());
        self.in_force
            .admit_change(&c, &self.out.deployment, &self.out.net_in_force, at)
            .map_err(|why| bad(e.seq, &format!("a net change the registry refuses: {why}")))?;
        if !self.out.change_nonces.insert(c.nonce.clone()) {
            return Err(bad(e.seq, &format!("nonce {:?} applied twice", c.nonce)));
        }
        if v["version"].as_u64() != Some(u64::from(self.out.net_changes) + 1) {
            let why = format!(
                "a net change numbered {} where {} was due",
                v["version"],
                self.out.net_changes + 1
            );
            return Err(bad(e.seq, &why));
        }
        // Verified again over the space it was signed for, which is the deployment's.
        let space_text = v["space"].as_str().unwrap_or("");
        if authority::net_digest(space_text) != c.space
            || self
                .out
                .change_space
                .as_ref()
                .is_some_and(|f| *f != c.space)
        {
            let why = "a net change verified over another input space than it was signed for";
            return Err(bad(e.seq, &why));
        }
        // The very check the node made before it applied the change.
        let spec =
            crate::check_change(&self.out.spec.roles, &c.net_after, space_text).map_err(|r| {
                bad(
                    e.seq,
                    &format!("a net change the node should have refused: {}", r.why),
                )
            })?;
        self.out.change_space = Some(c.space.clone());
        self.out
            .engine
            .change_net(spec.build().map_err(NodeError::Net)?);
        self.authority_places = spec
            .roles
            .authority
            .iter()
            .map(|a| a.place.clone())
            .collect();
        self.out.spec = spec;
        self.out.net_versions.push(c.net_after.clone());
        self.out.net_in_force = c.net_after;
        self.out.net_changes += 1;
        Ok(())
    }

    /// A registry change after the first, put in force where it was recorded.
    fn registry(&mut self, e: &store::Entry) -> Result<(), NodeError> {
        if self.first_registry {
            self.first_registry = false;
            return Ok(());
        }
        let t = registry_text(e)?;
        let r = Registry::parse("registry", &t).map_err(|p| bad(e.seq, &p.join("; ")))?;
        if let Some(g) = self
            .out
            .engine
            .authority_mut()
            .and_then(|a| a.as_any_mut().downcast_mut::<Gate>())
        {
            g.registry = r.clone();
        }
        self.in_force = r;
        self.out.registry = Some(t);
        self.out.registry_changes += 1;
        Ok(())
    }

    /// A dispatch names a mission the net formed, as that token, once; an acknowledgement a
    /// dispatched mission, once.
    fn dispatch_or_ack(&mut self, e: &store::Entry) -> Result<(), NodeError> {
        let v = body_json(e)?;
        let id = v["mission_id"]
            .as_str()
            .ok_or_else(|| bad(e.seq, &"no mission_id"))?
            .to_string();
        if e.kind == kind::DISPATCH {
            if self.formed.get(&id) != v["token"].as_u64().as_ref() {
                let why = format!(
                    "a dispatch of mission {id:?}, which the net had not formed (as that token)"
                );
                return Err(bad(e.seq, &why));
            }
            if !self.dispatched.insert(id.clone()) {
                return Err(bad(e.seq, &format!("mission {id:?} dispatched twice")));
            }
            self.out.dispatches += 1;
        } else {
            if !self.dispatched.contains(&id) || !self.acked.insert(id.clone()) {
                let why = format!(
                    "an acknowledgement of mission {id:?}, not dispatched or acknowledged already"
                );
                return Err(bad(e.seq, &why));
            }
            self.out.acks += 1;
        }
        Ok(())
    }

    /// The events the engine made of entry `e`'s calls, each byte for byte the next recorded
    /// one; authorisations admitted and missions formed are noted on the way.
    fn compare_events(&mut self, e: &store::Entry) -> Result<(), NodeError> {
        for ev in self.out.engine.take_events() {
            let mine = event_json(&ev);
            let r = self.recorded.get(self.next_recorded).copied();
            self.next_recorded += 1;
            match r {
                Some(r) if r.body == mine => {}
                r => {
                    return Err(NodeError::Diverged(Divergence {
                        seq: r.map_or(e.seq, |r| r.seq),
                        of: Some(e.seq),
                        recorded: r.map(|r| r.body.clone()),
                        replayed: Some(mine),
                    }))
                }
            }
            match &ev.body {
                EventBody::TokenEntered { token, places }
                    if places.iter().any(|p| self.authority_places.contains(&**p)) =>
                {
                    self.out.authorisations.push(RecordedAuthorisation {
                        seq: e.seq,
                        token: token.clone(),
                        signature: authority::check_signature(&self.in_force, token),
                    });
                }
                EventBody::Fired(f) => {
                    let roles = &self.out.spec.roles;
                    for (_, t) in f.produced().filter(|(_, t)| roles.is_mission(t.label())) {
                        self.formed.insert(mission_id(roles, t), t.id().0);
                    }
                }
                _ => {}
            }
            self.out.events += 1;
            self.out.record.extend([ev]);
        }
        Ok(())
    }

    /// No recorded event may be left over.
    fn finish(self) -> Result<Replayed, NodeError> {
        if let Some(r) = self.recorded.get(self.next_recorded) {
            return Err(NodeError::Diverged(Divergence {
                seq: r.seq,
                of: None,
                recorded: Some(r.body.clone()),
                replayed: None,
            }));
        }
        Ok(self.out)
    }
}
