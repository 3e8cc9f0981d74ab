//! Scoring a run against ground truth — the only place besides the sensors that reads it.
//!
//! A mission's *target truth* is the object most of the radar observations behind it came
//! from (through the evidence tree: mission → threat → candidate → PossibleUAV tokens → the
//! observation numbers they cite → the simulator's side table). A mission is *stale* when a
//! fusion in its evidence tree combined tokens created more than [`STALE_S`] apart (refreshes
//! of a candidate by its own track excepted); *unauthorised* when no approving authorisation
//! token is among its evidence.

use crate::run::SimRun;
use crate::world::{Fate, Kind};
use serde::Serialize;
use std::collections::BTreeMap;
use tbcspn::{Evidence, Origin, Value};

pub const STALE_S: f64 = 15.0;

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RunScore {
    pub hostiles: u32,
    pub intercepted: u32,
    pub leaked: u32,
    /// Objects that are not hostile (civilian drones, birds, boats, aircraft).
    pub civilians: u32,
    /// Of those, how many drew at least one mission.
    pub civilians_engaged: u32,
    /// Non-hostile objects a vehicle actually captured.
    pub civilians_captured: u32,
    pub missions: u32,
    /// Missions whose target truth is not a hostile (or nothing at all).
    pub false_missions: u32,
    pub stale_missions: u32,
    pub unauthorised_missions: u32,
    /// First observation of a hostile (any sensor) to its first mission, per hostile that got one.
    pub latencies_s: Vec<f64>,
    pub fallbacks: u32,
    /// Captures an interceptor held past its limit and aborted (terminal-phase governance).
    pub capture_aborts: u32,
    /// Vehicles their safety board cut or landed.
    pub board_downs: u32,
}

fn obs_ids(e: &Evidence) -> Vec<u64> {
    e.walk()
        .into_iter()
        .filter(|n| n.token.label() == "PossibleUAV")
        .flat_map(|n| match n.token.payload().get("obs") {
            Some(Value::List(l)) => l
                .iter()
                .filter_map(|v| match v {
                    Value::Int(i) => Some(*i as u64),
                    _ => None,
                })
                .collect(),
            _ => Vec::new(),
        })
        .collect()
}

fn stale(e: &Evidence) -> bool {
    e.walk().into_iter().any(|n| {
        let Origin::Fired { transition, .. } = &n.origin else {
            return false;
        };
        if transition.contains("refresh") {
            return false;
        }
        let ts: Vec<f64> = n
            .from
            .iter()
            .filter(|c| c.token.label() != "Authorisation")
            .map(|c| c.token.t().as_secs_f64())
            .collect();
        ts.len() >= 2 && {
            let (lo, hi) = ts
                .iter()
                .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
            hi - lo > STALE_S
        }
    })
}

fn authorised(e: &Evidence) -> bool {
    e.inputs().iter().any(|t| {
        t.label() == "Authorisation"
            && matches!(t.payload().get("decision"), Some(Value::Str(s)) if &**s == "approve")
    })
}

/// The object most observations behind this evidence came from.
pub fn target_truth(run: &SimRun, e: &Evidence) -> Option<u32> {
    let mut votes: BTreeMap<u32, u32> = BTreeMap::new();
    for id in obs_ids(e) {
        let truth = run
            .observations
            .get((id as usize).wrapping_sub(1))
            .filter(|o| o.id.0 == id)
            .and_then(|o| o.truth);
        if let Some(t) = truth {
            *votes.entry(t).or_default() += 1;
        }
    }
    votes
        .into_iter()
        .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))
        .map(|(t, _)| t)
}

pub fn score(run: &SimRun) -> RunScore {
    let happened = |what: &str| run.output.agents.iter().filter(|a| a.what == what).count() as u32;
    let mut s = RunScore {
        fallbacks: run.fallbacks,
        capture_aborts: happened("capture_abort"),
        board_downs: happened("board_cut") + happened("board_land"),
        ..RunScore::default()
    };
    let kind = |id: u32| run.objects.iter().find(|o| o.id == id).map(|o| o.kind);
    for o in &run.objects {
        match o.kind {
            Kind::Spoofer => {}
            Kind::Hostile => {
                s.hostiles += 1;
                match o.fate {
                    Fate::Intercepted { .. } => s.intercepted += 1,
                    Fate::Leaked { .. } => s.leaked += 1,
                    _ => {}
                }
            }
            _ => {
                s.civilians += 1;
                if matches!(o.fate, Fate::Intercepted { .. }) {
                    s.civilians_captured += 1;
                }
            }
        }
    }
    let mut first_mission: BTreeMap<u32, f64> = BTreeMap::new();
    let mut engaged: Vec<u32> = Vec::new();
    for m in run.output.record.tokens_labelled("InterceptMission") {
        s.missions += 1;
        let Some(ev) = run.output.record.explain(m.id()) else {
            continue;
        };
        if stale(&ev) {
            s.stale_missions += 1;
        }
        if !authorised(&ev) {
            s.unauthorised_missions += 1;
        }
        let formed = m.t().as_secs_f64();
        match target_truth(run, &ev) {
            Some(t) if kind(t) == Some(Kind::Hostile) => {
                let e = first_mission.entry(t).or_insert(formed);
                *e = e.min(formed);
            }
            Some(t) => {
                s.false_missions += 1;
                if !engaged.contains(&t) {
                    engaged.push(t);
                }
            }
            None => s.false_missions += 1,
        }
    }
    s.civilians_engaged = engaged.len() as u32;
    for (h, formed) in first_mission {
        let first = run
            .observations
            .iter()
            .filter(|o| o.truth == Some(h))
            .map(|o| o.t_s)
            .fold(f64::MAX, f64::min);
        if first < f64::MAX {
            s.latencies_s.push(formed - first);
        }
    }
    s
}

/// A readable account of one simulated run: what the net fused and why, what the agents and
/// vehicles did, the evidence behind every mission, and how the run scores against truth.
/// Token arrivals are summarised by label (a run has thousands); firings, decisions and
/// vehicle events are listed in time order.
pub fn render(run: &SimRun) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let out = &run.output;
    let _ = writeln!(
        s,
        "Simulated run: condition {}, strategy {}, seed {}, {:.0} s.\n",
        run.condition,
        run.strategy.name(),
        run.seed,
        out.end.as_secs_f64()
    );
    let tally = events_in_order(run, &mut s);
    tally.write(&mut s);
    coordination_marking(run, &mut s);
    truth_and_score(run, &mut s);
    s
}

/// What the timeline summarises by label instead of listing.
#[derive(Default)]
struct Tally {
    entered: BTreeMap<String, u32>,
    expired: BTreeMap<String, u32>,
    dropped: BTreeMap<(String, String), u32>,
}

/// The run in time order: agents' acts, authorisations, firings (refreshes aside), bounds;
/// every other event tallied.
fn events_in_order(run: &SimRun, s: &mut String) -> Tally {
    use std::fmt::Write;
    use tbcspn::EventBody;
    let out = &run.output;
    let mut tally = Tally::default();
    let Tally {
        entered,
        expired,
        dropped,
    } = &mut tally;
    let mut agents = out.agents.iter().peekable();
    for e in out.record.events() {
        while let Some(a) = agents.next_if(|a| a.t <= e.t) {
            let _ = writeln!(s, "{:>8.1}  ◆ {}: {}", a.t.as_secs_f64(), a.actor, a.text);
        }
        let t = e.t.as_secs_f64();
        match &e.body {
            EventBody::TokenEntered { token, .. } => {
                *entered.entry(token.label().to_string()).or_default() += 1;
                if token.label() == "Authorisation" {
                    let _ = writeln!(
                        s,
                        "{t:>8.1}  ▶ {} from {}",
                        scenario::tok(token),
                        token.source()
                    );
                }
            }
            EventBody::Expired { label, .. } => {
                *expired.entry(label.to_string()).or_default() += 1;
            }
            EventBody::Fired(f) => {
                if f.transition().contains("refresh") {
                    continue;
                }
                let bound: Vec<String> = f.bound().map(|b| scenario::tok(b.token)).collect();
                let _ = write!(
                    s,
                    "{t:>8.1}  ✓ {} on [{}]",
                    f.transition(),
                    bound.join(", ")
                );
                if let Some(w) = f.window() {
                    let _ = write!(s, " (window {} spread {} ≤ {})", w.rule, w.spread, w.bound);
                }
                let _ = writeln!(s);
                for (place, tok) in f.produced() {
                    let _ = writeln!(s, "{:>8}    → {} in {place}", "", scenario::tok(tok));
                }
            }
            EventBody::TokenDropped { token, reason } => {
                *dropped
                    .entry((token.label().to_string(), dropped_reason(reason)))
                    .or_default() += 1;
            }
            EventBody::BoundReached { bound, limit } => {
                let _ = writeln!(s, "{t:>8.1}  ! bound {bound} = {limit} reached");
            }
            _ => {}
        }
    }
    for a in agents {
        let _ = writeln!(s, "{:>8.1}  ◆ {}: {}", a.t.as_secs_f64(), a.actor, a.text);
    }
    tally
}

impl Tally {
    fn write(&self, s: &mut String) {
        use std::fmt::Write;
        let Tally {
            entered,
            expired,
            dropped,
        } = self;
        let _ = writeln!(
            s,
            "\nTokens published, by label (and how many expired unused):"
        );
        for (label, n) in entered {
            let _ = writeln!(
                s,
                "  {label:<24} {n:>6}   expired {:>6}",
                expired.get(label).copied().unwrap_or(0)
            );
        }
        if !dropped.is_empty() {
            let _ = writeln!(
                s,
                "\nTokens refused by the engine (each a token_dropped event in the record):"
            );
            for ((label, why), n) in dropped {
                let _ = writeln!(s, "  {label:<24} {n:>6}   {why}");
            }
        }
    }
}

fn coordination_marking(run: &SimRun, s: &mut String) {
    use std::fmt::Write;
    let out = &run.output;
    let _ = writeln!(s, "\nFinal marking (coordination places):");
    for (place, tokens) in &out.marking {
        if tokens.is_empty()
            || ![
                "candidate_target",
                "observe_task",
                "confirmed_threat",
                "intercept_mission",
                "authorisation",
            ]
            .contains(&&**place)
        {
            continue;
        }
        let ts: Vec<String> = tokens.iter().map(|t| scenario::tok(t)).collect();
        let _ = writeln!(s, "  {place}: {}", ts.join(", "));
    }
    for m in out.record.tokens_labelled("InterceptMission") {
        if let Some(ev) = out.record.explain(m.id()) {
            let truth = target_truth(run, &ev)
                .and_then(|t| run.objects.iter().find(|o| o.id == t))
                .map_or("no object".to_string(), |o| {
                    format!("{} ({:?})", o.name, o.kind)
                });
            let _ = writeln!(
                s,
                "\nEvidence for {} — ground truth: {truth}:",
                scenario::tok(m)
            );
            s.push_str(&evidence_summary(run, &ev));
        }
    }
}

fn truth_and_score(run: &SimRun, s: &mut String) {
    use std::fmt::Write;
    let _ = writeln!(s, "\nGround truth:");
    for o in &run.objects {
        let first = run.observations.iter().find(|x| x.truth == Some(o.id));
        let seen = first.map_or("never observed".to_string(), |x| {
            format!("first observed at {:.1}s by {}", x.t_s, x.modality)
        });
        let _ = writeln!(
            s,
            "  {:<12} {:<14} {:?}; {seen}",
            o.name,
            format!("{:?}", o.kind),
            o.fate
        );
    }
    let sc = score(run);
    let _ = writeln!(
        s,
        "\nScore: {} of {} hostiles intercepted, {} leaked; {} missions, {} false; {} civilian objects engaged, {} captured; {} stale, {} unauthorised; {} fallbacks; latency {:?} s.",
        sc.intercepted,
        sc.hostiles,
        sc.leaked,
        sc.missions,
        sc.false_missions,
        sc.civilians_engaged,
        sc.civilians_captured,
        sc.stale_missions,
        sc.unauthorised_missions,
        sc.fallbacks,
        sc.latencies_s.iter().map(|l| (l * 10.0).round() / 10.0).collect::<Vec<_>>()
    );
}

fn dropped_reason(r: &tbcspn::DropReason) -> String {
    let j = serde_json::to_value(r).unwrap_or_default();
    j.get("why")
        .and_then(|w| w.as_str())
        .unwrap_or("refused")
        .replace('_', " ")
}

/// An evidence tree in a few lines: the firings that built it, and its inputs grouped by
/// label with their sources, times and the sensor reports they cite.
pub fn evidence_summary(run: &SimRun, ev: &Evidence) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let mut firings: Vec<(f64, String)> = ev
        .walk()
        .into_iter()
        .filter_map(|n| match &n.origin {
            Origin::Fired { transition, .. } if !transition.contains("refresh") => Some((
                n.token.t().as_secs_f64(),
                format!("{} → {}", transition, n.token.label()),
            )),
            _ => None,
        })
        .collect();
    firings.sort_by(|a, b| a.0.total_cmp(&b.0));
    let refreshes = ev
        .walk()
        .into_iter()
        .filter(|n| matches!(&n.origin, Origin::Fired { transition, .. } if transition.contains("refresh")))
        .count();
    for (t, f) in firings {
        let _ = writeln!(s, "    {t:>7.1}s  {f}");
    }
    if refreshes > 0 {
        let _ = writeln!(
            s,
            "    (the candidate was refreshed {refreshes} times by new reports of its track)"
        );
    }
    // (label, source) -> (count, first t, last t, observation numbers cited)
    type Group = (u32, f64, f64, Vec<u64>);
    let mut groups: BTreeMap<(String, String), Group> = BTreeMap::new();
    for tok in ev.inputs() {
        let g = groups
            .entry((tok.label().to_string(), tok.source().to_string()))
            .or_insert((0, f64::MAX, f64::MIN, Vec::new()));
        let t = tok.t().as_secs_f64();
        g.0 += 1;
        g.1 = g.1.min(t);
        g.2 = g.2.max(t);
        if let Some(Value::List(l)) = tok.payload().get("obs") {
            for v in l.iter() {
                if let Value::Int(i) = v {
                    if !g.3.contains(&(*i as u64)) {
                        g.3.push(*i as u64);
                    }
                }
            }
        }
    }
    for ((label, source), (n, lo, hi, obs)) in groups {
        let when = if (hi - lo).abs() < 1e-9 {
            format!("{lo:.1}s")
        } else {
            format!("{lo:.1}–{hi:.1}s")
        };
        let mut line = format!("    {n:>3} × {label} from {source}, {when}");
        if !obs.is_empty() {
            let modalities: BTreeMap<&str, u32> = obs
                .iter()
                .filter_map(|i| run.observations.get((*i as usize).wrapping_sub(1)))
                .fold(BTreeMap::new(), |mut m, o| {
                    *m.entry(o.modality).or_default() += 1;
                    m
                });
            let m: Vec<String> = modalities.iter().map(|(k, v)| format!("{v} {k}")).collect();
            let _ = write!(line, "; sensor reports: {}", m.join(", "));
        }
        if label == "Authorisation" {
            let auth = ev
                .inputs()
                .into_iter()
                .find(|t| t.label() == "Authorisation");
            if let Some(a) = auth {
                if let Some(Value::Str(r)) = a.payload().get("reason") {
                    let _ = write!(line, " — \"{r}\"");
                }
            }
        }
        let _ = writeln!(s, "{line}");
    }
    s
}
