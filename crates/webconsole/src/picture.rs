//! The tactical picture: every sensor track the node has seen, what the net has made of
//! each, and the vehicles with their boards' alerts, kept up to date from the record's new
//! events only (never by reading the whole history again: a console with 50,000 live tokens
//! must cost nothing while nothing happens).
//!
//! It owns the reading of tokens as tracks (a `track_id` or `target` field names one; a
//! sensor report without either is its own track, e.g. an RF bearing) and of safety events as
//! alerts. It must not decide anything: stages come from the net's declared roles.

use serde::Serialize;
use serde_json::{json, Value};
use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use tbcspn::{EventBody, Position, Token};

/// A track as the table and the map show it.
#[derive(Clone, Debug, Serialize)]
pub struct Track {
    pub track: String,
    /// Sensors that reported it (token sources of its input tokens).
    pub sensors: BTreeSet<String>,
    pub first_seen: f64,
    pub last_seen: f64,
    /// Its latest fix, if any of its tokens had a position.
    pub pos: Option<[f64; 3]>,
    /// Speed (m/s) and heading (degrees from north, clockwise), from its last two fixes.
    pub speed_mps: Option<f64>,
    pub heading_deg: Option<f64>,
    /// A bearing-only report (passive RF): degrees from north, from the sensor.
    pub bearing_deg: Option<f64>,
    /// The furthest label any of its tokens reached.
    pub interpretation: String,
    #[serde(skip)]
    rank: usize,
    /// When the last of its tokens expires (s of engine time): after it, the track is stale.
    pub expiry: f64,
    #[serde(skip)]
    prev_fix: Option<(f64, [f64; 3])>,
}

#[derive(Debug, Default)]
pub struct Picture {
    pub tracks: BTreeMap<String, Track>,
    /// Events of the record already read.
    read: usize,
}

fn pos(v: Option<&tbcspn::Value>) -> Option<Position> {
    match v {
        Some(tbcspn::Value::Pos(p)) => Some(*p),
        _ => None,
    }
}

fn num(v: Option<&tbcspn::Value>) -> Option<f64> {
    match v {
        Some(tbcspn::Value::Float(f)) => Some(*f),
        Some(tbcspn::Value::Int(i)) => Some(*i as f64),
        _ => None,
    }
}

pub fn str_of(v: Option<&tbcspn::Value>) -> String {
    match v {
        Some(tbcspn::Value::Str(s)) => s.to_string(),
        _ => String::new(),
    }
}

impl Picture {
    /// Reads the events the record gained since the last call. `rank` says how far a label
    /// lies in the net (a mission beyond its subject beyond the evidence).
    pub fn update(&mut self, events: &[tbcspn::Event], rank: &dyn Fn(&str) -> usize) {
        let new = events.get(self.read..).unwrap_or(&[]);
        self.read = events.len();
        for e in new {
            match &e.body {
                EventBody::TokenEntered { token, .. } => self.token(token, true, rank),
                EventBody::Fired(f) => {
                    for (_, t) in f.produced() {
                        self.token(t, false, rank);
                    }
                }
                _ => {}
            }
        }
    }

    fn token(&mut self, t: &Arc<Token>, input: bool, rank: &dyn Fn(&str) -> usize) {
        let mut names: Vec<String> = ["track_id", "target"]
            .iter()
            .map(|f| str_of(t.payload().get(f)))
            .filter(|s| !s.is_empty())
            .collect();
        if names.is_empty() {
            if !input {
                return;
            }
            // A report that names no track is a track of its own.
            names.push(format!("{} #{}", t.label(), t.id().0));
        }
        names.dedup();
        let at = t.t().as_secs_f64();
        let fix = pos(t.payload().get("pos")).map(|p| [p.e_m, p.n_m, p.u_m]);
        let r = rank(t.label());
        for name in names {
            let k = self.tracks.entry(name.clone()).or_insert_with(|| Track {
                track: name,
                sensors: BTreeSet::new(),
                first_seen: at,
                last_seen: at,
                pos: None,
                speed_mps: None,
                heading_deg: None,
                bearing_deg: None,
                interpretation: t.label().to_string(),
                rank: r,
                expiry: 0.0,
                prev_fix: None,
            });
            if input {
                k.sensors.insert(t.source().to_string());
            }
            k.first_seen = k.first_seen.min(at);
            k.last_seen = k.last_seen.max(at);
            k.expiry = k.expiry.max(t.expiry().as_secs_f64());
            if r >= k.rank {
                k.rank = r;
                k.interpretation = t.label().to_string();
            }
            if let Some(b) = num(t.payload().get("bearing_deg")) {
                k.bearing_deg = Some(b);
            }
            if let Some(p) = fix {
                if let Some((t0, p0)) = k.prev_fix.filter(|(t0, _)| at > *t0) {
                    let (de, dn) = (p[0] - p0[0], p[1] - p0[1]);
                    k.speed_mps = Some((de * de + dn * dn).sqrt() / (at - t0));
                    k.heading_deg = Some(de.atan2(dn).to_degrees().rem_euclid(360.0));
                } else if k.speed_mps.is_none() {
                    k.speed_mps = num(t.payload().get("speed_mps"));
                }
                if k.prev_fix.is_none_or(|(t0, _)| at >= t0) {
                    k.prev_fix = Some((at, p));
                    k.pos = Some(p);
                }
            }
        }
    }

    /// The tracks as the table shows them, most pressing first (a mission, a subject of
    /// decision, fused evidence, a live observation, then stale ones by recency), at most
    /// `limit`, with the stage and age each has at `now`.
    pub fn table(
        &self,
        now: f64,
        limit: usize,
        stage: &dyn Fn(&str) -> &'static str,
    ) -> (usize, Vec<Value>) {
        let order = |s: &str| match s {
            "mission" => 0,
            "subject" => 1,
            "evidence" => 2,
            "observation" => 3,
            _ => 4,
        };
        let mut rows: Vec<(&Track, &'static str, bool)> = self
            .tracks
            .values()
            .map(|t| (t, stage(&t.interpretation), now > t.expiry))
            .collect();
        rows.sort_by(|a, b| {
            (a.2, order(a.1))
                .cmp(&(b.2, order(b.1)))
                .then(b.0.last_seen.total_cmp(&a.0.last_seen))
        });
        let total = rows.len();
        let out = rows
            .into_iter()
            .take(limit)
            .map(|(t, stage, stale)| {
                let mut v = serde_json::to_value(t).unwrap_or(Value::Null);
                v["stage"] = json!(stage);
                v["stale"] = json!(stale);
                v["age_s"] = json!(round1(now - t.last_seen));
                v
            })
            .collect();
        (total, out)
    }
}

pub fn round1(x: f64) -> f64 {
    (x * 10.0).round() / 10.0
}

/// A board's intervention as an operator reads it: CUT, LAND, FREEZE or CLAMP on a
/// vehicle; the first three take the vehicle out of its task.
pub fn alert(e: &scenario::SafetyEvent) -> Value {
    let action = e.action.to_ascii_uppercase();
    json!({
        "t": round1(e.t.as_secs_f64()), "vehicle": e.vehicle, "action": action,
        "channel": e.channel, "cause": e.cause, "released": e.released,
        "level": if overrides(&action) { "alarm" } else { "warning" },
    })
}

/// Whether a board action takes the vehicle out of what it was commanded to do.
pub fn overrides(action: &str) -> bool {
    matches!(action, "CUT" | "LAND" | "FREEZE")
}
