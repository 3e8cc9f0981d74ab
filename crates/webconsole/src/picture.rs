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
use tak::picture::{fix, track_names, Fixes};
use tbcspn::{EventBody, Token};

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
    /// Its fixes, reckoned as the TAK feed reckons them (`tak::picture::Fixes`).
    #[serde(skip)]
    fixes: Fixes,
}

#[derive(Debug, Default)]
pub struct Picture {
    pub tracks: BTreeMap<String, Track>,
    /// Events of the record already read.
    read: usize,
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
        let mut names = track_names(t);
        if names.is_empty() {
            if !input {
                return;
            }
            // A report that names no track is a track of its own.
            names.push(format!("{} #{}", t.label(), t.id().0));
        }
        let (at, fix) = (t.t().as_secs_f64(), fix(t));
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
                fixes: Fixes::default(),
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
            // Only a token that entered is a fix (`tak::picture::fix`).
            if let Some(p) = fix.filter(|_| input) {
                k.fixes.add(at, p);
                k.pos = k.fixes.pos.map(|p| [p.e_m, p.n_m, p.u_m]);
                match k.fixes.motion {
                    Some((heading, speed)) => {
                        (k.heading_deg, k.speed_mps) = (Some(heading), Some(speed));
                    }
                    // Until two fixes give a motion, the speed a report states.
                    None if k.speed_mps.is_none() => {
                        k.speed_mps = num(t.payload().get("speed_mps"));
                    }
                    None => {}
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

#[cfg(test)]
mod tests {
    use super::*;
    use bridges::cot::Entity;

    /// One radar report of track `trk-1`, made at `t` at (e, n), arriving at `at`: low and
    /// fast, so that the net forms a PossibleUAV from each (with the report's position and
    /// the time of its forming).
    fn report(at: f64, t: f64, e: f64, n: f64) -> String {
        format!(
            r#"{{"at": {at}, "token": {{"label": "RadarTrack", "topics": ["sensor/radar"], "source": "radar/coastal-1", "confidence": 0.7, "t": {t}, "ttl_s": 30, "payload": {{"track_id": "trk-1", "altitude_m": 120.0, "speed_mps": 18.0, "pos": {{"$pos": [{e}, {n}, 120.0]}}}}}}}}"#
        )
    }

    /// The console's table and the TAK feed read one record into the same track: the same
    /// position, heading and speed, whatever order its reports arrive in, and neither takes
    /// the tokens the net formed from them for fixes of their own (an outsider's break: the
    /// PossibleUAV formed from a late report moved the track back to its old position, and
    /// one formed from a fresh report stopped it).
    #[test]
    fn the_console_and_the_tak_feed_reckon_a_track_alike() {
        let spec = scenario::coastal_net().expect("the coastal net");
        // East at 10 m/s, then north at 20 m/s; a late report of an older fix, and a second
        // report of the latest fix's time, change neither position nor motion.
        let lines = [
            report(1.0, 1.0, 0.0, 0.0),
            report(2.0, 2.0, 10.0, 0.0),
            report(3.0, 3.0, 10.0, 20.0),
            report(3.5, 1.5, 500.0, 500.0),
            report(4.0, 3.0, 10.0, 20.0),
        ]
        .join("\n");
        let out = scenario::run(&spec, &lines, tbcspn::Config::default()).expect("runs");
        let formed = out
            .record
            .events()
            .iter()
            .filter(|e| matches!(&e.body, EventBody::Fired(f) if f.produced().count() == 1))
            .count();
        assert_eq!(formed, 5, "a token formed from every report");
        let rank = |label: &str| crate::live::place_rank(&spec, label);
        let mut console = Picture::default();
        console.update(out.record.events(), &rank);
        let mut tak = tak::Picture::new(&spec);
        tak.update(&out.record);
        let row = &console.tracks["trk-1"];
        let Some(Entity::Track { pos, motion, .. }) = tak
            .entities()
            .into_iter()
            .find(|e| matches!(e, Entity::Track { track, .. } if track == "trk-1"))
        else {
            panic!("the TAK picture has no trk-1");
        };
        assert_eq!(row.pos, Some([10.0, 20.0, 120.0]));
        assert_eq!(row.pos, Some([pos.e_m, pos.n_m, pos.u_m]));
        let (heading, speed) = motion.expect("two fixes give a motion");
        assert!((heading - 0.0).abs() < 1e-9 && (speed - 20.0).abs() < 1e-9);
        assert_eq!(
            (row.heading_deg, row.speed_mps),
            (Some(heading), Some(speed))
        );
    }

    /// With one fix, no motion is reckoned: the console shows the speed the report states,
    /// and the TAK feed sends none.
    #[test]
    fn one_fix_gives_the_reported_speed_and_no_heading() {
        let spec = scenario::coastal_net().expect("the coastal net");
        let out = scenario::run(
            &spec,
            &report(1.0, 1.0, 0.0, 0.0),
            tbcspn::Config::default(),
        )
        .expect("runs");
        let rank = |label: &str| crate::live::place_rank(&spec, label);
        let mut console = Picture::default();
        console.update(out.record.events(), &rank);
        let row = &console.tracks["trk-1"];
        assert_eq!((row.heading_deg, row.speed_mps), (None, Some(18.0)));
        let mut tak = tak::Picture::new(&spec);
        tak.update(&out.record);
        assert!(tak
            .entities()
            .iter()
            .any(|e| matches!(e, Entity::Track { track, motion: None, .. } if track == "trk-1")));
    }
}
