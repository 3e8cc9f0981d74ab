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
use tak::picture::{fix, speaks_of_track, track_names, Fixes, Reader, Shift, Stand};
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
    /// The label of its live token furthest in the net (`tak::picture::Standings`: once that
    /// token expires, the one before it).
    pub interpretation: String,
    /// The place that token is in: what its stage is read from (where the net put it, never
    /// the label a report claims: an outsider's report labelled as a threat showed as a
    /// subject awaiting decision).
    pub place: String,
    /// That place's rank along the net's flow (`netspec::NetSpec::flow_ranks`).
    #[serde(skip)]
    rank: usize,
    /// When the last of its tokens expires (s of engine time): after it, the track is stale.
    pub expiry: f64,
    /// Its fixes, reckoned as the TAK feed reckons them (`tak::picture::Fixes`).
    #[serde(skip)]
    fixes: Fixes,
}

/// A track's key: a name its tokens give (`track_id`, `target`), or a report that names
/// none, by its token. Kept apart, so that a report whose `track_id` spells another's shown
/// name ("EoDetection #6") never merges with it (an outsider's).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub enum TrackKey {
    Named(String),
    Report(u64),
}

#[derive(Debug, Default)]
pub struct Picture {
    pub tracks: BTreeMap<TrackKey, Track>,
    /// How the record's tokens read as tracks, by the net each ran under: the TAK picture's
    /// reading (`tak::picture::Reader`), made from the net first read with.
    reader: Option<Reader<TrackKey>>,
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
    /// The node's nets by version (`node::Node::net_versions`), told before each
    /// [`Picture::update`]: each part of the record is read by the net it ran under
    /// (`tak::picture::Reader::follow`).
    pub fn follow(
        &mut self,
        spec: &netspec::NetSpec,
        versions: &[String],
    ) -> Result<(), netspec::NetFileError> {
        self.reader
            .get_or_insert_with(|| Reader::new(spec))
            .follow(versions)
    }

    /// Reads the events the record gained since the last call, as the TAK feed reads them
    /// (`tak::picture`): which tokens speak of a track, which are its fixes, how far each
    /// lies in the net (its place's rank along the flow of the net it ran under). `spec` is
    /// the net read by until [`Picture::follow`] tells the node's versions.
    pub fn update(&mut self, record: &tbcspn::Record, spec: &netspec::NetSpec) {
        let events = record.events();
        let new = events.get(self.read..).unwrap_or(&[]);
        self.read = events.len();
        let reader = self.reader.get_or_insert_with(|| Reader::new(spec));
        for e in new {
            let tracks = &mut self.tracks;
            // Claims that lapsed, and at a change of net the tokens that left and those read
            // anew: a track falls back, or with nothing left is stale now.
            reader.before(e, |key, shift| {
                let Some(k) = tracks.get_mut(key) else {
                    return;
                };
                let stands = |k: &mut Track, rank: usize, s: &Stand| {
                    (k.rank, k.interpretation, k.place) = (rank, s.label.clone(), s.place.clone());
                };
                match shift {
                    Shift::Lapsed(rank, s) | Shift::Reread(rank, s) => stands(k, rank, s),
                    Shift::Withdrawn(rank, s, until) => {
                        stands(k, rank, s);
                        k.expiry = tbcspn::Time(until).as_secs_f64();
                    }
                    Shift::Gone => k.expiry = e.t.as_secs_f64(),
                }
            });
            match &e.body {
                EventBody::TokenEntered { token, places } => {
                    for p in places {
                        token_of(reader, tracks, record, p, token, true);
                    }
                }
                EventBody::Fired(f) => {
                    for (p, t) in f.produced() {
                        token_of(reader, tracks, record, p, t, false);
                    }
                }
                _ => {}
            }
        }
    }

    /// The track a token names `name`.
    pub fn track(&self, name: &str) -> Option<&Track> {
        self.tracks.get(&TrackKey::Named(name.to_string()))
    }

    /// The tracks as the table shows them, most pressing first (a mission, a subject of
    /// decision, fused evidence, a live observation, then stale ones by recency), at most
    /// `limit`, with the stage and age each has at `now` (`stage` reads the place of a
    /// track's furthest token).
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
            .map(|t| (t, stage(&t.place), now > t.expiry))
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

/// Token `t`, in `place`, read into the tracks it speaks of (`input`: it came from outside,
/// and a report that names no track is a track of its own).
fn token_of(
    reader: &mut Reader<TrackKey>,
    tracks: &mut BTreeMap<TrackKey, Track>,
    record: &tbcspn::Record,
    place: &str,
    t: &Arc<Token>,
    input: bool,
) {
    if !speaks_of_track(reader.roles(), t.label()) {
        return;
    }
    let mut keys: Vec<(TrackKey, String)> = track_names(t)
        .into_iter()
        .map(|n| (TrackKey::Named(n.clone()), n))
        .collect();
    if keys.is_empty() {
        if !input {
            return;
        }
        let shown = format!("{} #{}", t.label(), t.id().0);
        keys.push((TrackKey::Report(t.id().0), shown));
    }
    let at = t.t().as_secs_f64();
    let held = if input {
        fix(reader.roles(), t, None)
    } else {
        record
            .explain(t.id())
            .and_then(|ev| fix(reader.roles(), t, Some(&ev)))
    };
    let r = reader.place(place).map_or(0, |p| p.0);
    for (key, name) in keys {
        let standing = reader
            .claim(&key, t, place)
            .map(|(rank, s)| (rank, s.label.clone(), s.place.clone()));
        let k = tracks.entry(key).or_insert_with(|| Track {
            track: name,
            sensors: BTreeSet::new(),
            first_seen: at,
            last_seen: at,
            pos: None,
            speed_mps: None,
            heading_deg: None,
            bearing_deg: None,
            interpretation: t.label().to_string(),
            place: place.to_string(),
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
        if let Some(s) = standing {
            (k.rank, k.interpretation, k.place) = s;
        }
        if let Some(b) = num(t.payload().get("bearing_deg")) {
            k.bearing_deg = Some(b);
        }
        if let Some((held_at, p)) = held {
            k.fixes.add(held_at, p);
            k.pos = k.fixes.pos.map(|p| [p.e_m, p.n_m, p.u_m]);
            (k.heading_deg, k.speed_mps) = k.fixes.motion.unzip();
        }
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

    /// A radar report of `trk-1` under `label`, made at `t` at (e, n), arriving at `at`.
    fn labelled(label: &str, at: f64, t: f64, e: f64, n: f64) -> String {
        report(at, t, e, n).replace("\"RadarTrack\"", &format!("{label:?}"))
    }

    /// An outsider's break: a report sent under a decision's label (the engine takes it in
    /// as the sensor place's token) moved the console's track, and the TAK feed skipped it.
    /// Neither takes the report itself for a fix now; the token the net formed from it is
    /// the net's reading, and both views show it alike.
    #[test]
    fn a_report_under_a_decisions_label_reads_alike_in_both_views() {
        let spec = scenario::coastal_net().expect("the coastal net");
        let decision = spec.roles.authority[0].label.clone();
        let lines = [
            report(1.0, 1.0, 0.0, 0.0),
            report(2.0, 2.0, 10.0, 0.0),
            labelled(&decision, 3.0, 3.0, 1000.0, 1000.0),
        ]
        .join("\n");
        let (row, entity) = alike(&spec, &lines, "trk-1");
        let Entity::Track { pos, motion, .. } = entity else {
            unreachable!()
        };
        assert_eq!(row.pos, Some([pos.e_m, pos.n_m, pos.u_m]));
        assert_eq!((row.heading_deg, row.speed_mps), motion.unzip());
        // The net formed a token from the third report: the track is where the net reads it.
        assert_eq!(row.pos, Some([1000.0, 1000.0, 120.0]));
        let (heading, speed) = motion.expect("two fixes");
        assert!((heading - 44.712).abs() < 0.01 && (speed - 1407.16).abs() < 0.01);
    }

    /// An outsider's break: a report under the label of a subject of decision showed in the
    /// console as a subject awaiting decision, and in TAK as the pending report it is. Both
    /// read a track by the place its token is in.
    #[test]
    fn a_report_under_a_threats_label_is_read_by_its_place() {
        let spec = scenario::coastal_net().expect("the coastal net");
        let subjects = &spec.roles.authority[0].subjects;
        let threat = spec
            .transitions
            .iter()
            .flat_map(|t| &t.outputs)
            .find(|o| subjects.contains(&o.place))
            .map(|o| o.label.clone())
            .expect("a label produced into a subject place");
        let (row, entity) = alike(&spec, &labelled(&threat, 1.0, 1.0, 0.0, 0.0), "trk-1");
        assert!(!subjects.contains(&row.place), "{}", row.place);
        assert_ne!(crate::live::stage_of_place(&spec, &row.place), "subject");
        let Entity::Track { affiliation, .. } = entity else {
            unreachable!()
        };
        assert_ne!(affiliation, netspec::Affiliation::Hostile);
    }

    /// The console kept a track at the stage of the furthest token it ever had: a candidate
    /// long expired still showed its long-lived radar report as fused evidence. Both views
    /// now fall back alike once the token that placed the track lapses.
    #[test]
    fn a_track_whose_furthest_token_expired_falls_back_in_both_views() {
        let spec = scenario::coastal_net().expect("the coastal net");
        let nominal =
            std::fs::read_to_string(testkit::root().join("scenarios/coastal/nominal.jsonl"))
                .expect("inputs");
        let long = |l: &str| l.replace("\"ttl_s\": 30", "\"ttl_s\": 600");
        let radar = long(nominal.lines().nth(1).expect("radar"));
        let rf = long(nominal.lines().nth(3).expect("rf"));
        let (row, _) = alike(&spec, &[radar.as_str(), &rf].join("\n"), "trk-17");
        assert_eq!(crate::live::stage_of_place(&spec, &row.place), "evidence");
        // Later, past the candidate's 20 s and the PossibleUAV's 30 s: a report of another
        // track moves the clock.
        let later = report(100.0, 100.0, 0.0, 0.0).replace("trk-1", "trk-99");
        let (row, entity) = alike(&spec, &[radar.as_str(), &rf, &later].join("\n"), "trk-17");
        assert_eq!(row.interpretation, "RadarTrack");
        assert_eq!(
            crate::live::stage_of_place(&spec, &row.place),
            "observation"
        );
        let Entity::Track { affiliation, .. } = entity else {
            unreachable!()
        };
        assert_eq!(affiliation, netspec::Affiliation::Pending);
    }

    /// The track `name` as each view has it after `lines` (the console's row, the TAK feed's
    /// entity), with position and motion checked alike.
    fn alike(spec: &netspec::NetSpec, lines: &str, name: &str) -> (Track, Entity) {
        let out = scenario::run(spec, lines, tbcspn::Config::default()).expect("runs");
        let mut console = Picture::default();
        console.update(&out.record, spec);
        let mut tak = tak::Picture::new(spec);
        tak.update(&out.record);
        let entity = tak
            .entities()
            .into_iter()
            .find(|e| matches!(e, Entity::Track { track, .. } if track == name))
            .expect("the TAK picture has the track");
        let row = console
            .track(name)
            .expect("the console has the track")
            .clone();
        let Entity::Track { pos, motion, .. } = &entity else {
            unreachable!()
        };
        assert_eq!(row.pos, Some([pos.e_m, pos.n_m, pos.u_m]));
        assert_eq!((row.heading_deg, row.speed_mps), motion.unzip());
        (row, entity)
    }

    /// An outsider's break: the net fused a candidate from the first radar report and an RF
    /// bearing made after the second; the candidate holds the first report's position, and
    /// stamped with the bearing's time (the newest report beneath it) it moved the track
    /// back and reckoned 141 m/s. A formed token holds for the report its position came from.
    #[test]
    fn a_fused_token_holds_for_the_report_its_position_came_from() {
        let spec = scenario::coastal_net().expect("the coastal net");
        let rf = r#"{"at": 11.5, "token": {"label": "RfDetection", "topics": ["sensor/rf"], "source": "rf/passive-1", "confidence": 0.65, "ttl_s": 30, "payload": {"band": "2.4GHz", "signature": "ocusync-like-fhss", "bearing_deg": 20.0, "rssi_dbm": -71.0, "remote_id": false}}}"#;
        let lines = [
            report(10.0, 9.8, 800.0, 2400.0),
            report(11.0, 11.0, 850.0, 2450.0),
            rf.to_string(),
            r#"{"at": 13.0}"#.to_string(),
        ]
        .join("\n");
        let out = scenario::run(&spec, &lines, tbcspn::Config::default()).expect("runs");
        // The net fused a report with the bearing: a token formed from both.
        let fused = out.record.events().iter().any(|e| match &e.body {
            EventBody::Fired(f) => f.produced().any(|(_, t)| {
                out.record.explain(t.id()).is_some_and(|ev| {
                    let sources: BTreeSet<&str> = ev.inputs().iter().map(|i| i.source()).collect();
                    sources.len() == 2
                })
            }),
            _ => false,
        });
        assert!(fused, "a token fused from the radar report and the bearing");
        let (row, _) = alike(&spec, &lines, "trk-1");
        assert_eq!(row.pos, Some([850.0, 2450.0, 120.0]));
        let (heading, speed) = (row.heading_deg.expect("h"), row.speed_mps.expect("s"));
        assert!((heading - 45.0).abs() < 1e-9, "{heading}");
        assert!((speed - 50f64.hypot(50.0) / 1.2).abs() < 1e-9, "{speed}");
    }

    /// An outsider's break: after the operator approved, the console took the mission for a
    /// fix of its target (the threat's old position, at the approval's time) and showed the
    /// track stopped or moved back; TAK did not. A mission is never a fix, in either view.
    #[test]
    fn a_mission_is_never_a_fix_of_its_target() {
        let spec = scenario::coastal_net().expect("the coastal net");
        let nominal = scenario::builtin("nominal").expect("built-in").inputs;
        let out = scenario::run(&spec, nominal, tbcspn::Config::default()).expect("runs");
        let mission = out
            .record
            .events()
            .iter()
            .find_map(|e| match &e.body {
                EventBody::Fired(f) => f
                    .produced()
                    .find(|(_, t)| spec.roles.is_mission(t.label()))
                    .map(|(_, t)| t.clone()),
                _ => None,
            })
            .expect("the nominal run releases a mission");
        let target = tak::picture::track_names(&mission)
            .into_iter()
            .next()
            .expect("its target");
        let (row, _) = alike(&spec, nominal, &target);
        // The position is the newest report's, and the track is not stopped by the mission.
        assert!(row.speed_mps.is_some_and(|v| v > 1.0), "{row:?}");
        assert!(tak::picture::fix(&spec.roles, &mission, None).is_none());
    }

    /// A report that names no track is a row of its own, shown as "LABEL #id"; a report whose
    /// `track_id` spells that text is another track (an outsider's: the two merged).
    #[test]
    fn a_report_naming_no_track_is_its_own_and_no_name_can_join_it() {
        let spec = scenario::coastal_net().expect("the coastal net");
        let unnamed = r#"{"at": 1.0, "token": {"label": "EoDetection", "topics": ["sensor/eo"], "source": "eo/uav-2-gimbal", "confidence": 0.9, "ttl_s": 20, "payload": {"class": "small_uav", "class_likelihood": 0.86, "pos": {"$pos": [820.0, 2380.0, 118.0]}}}}"#.to_string();
        let out = scenario::run(&spec, &unnamed, tbcspn::Config::default()).expect("runs");
        let mut console = Picture::default();
        console.update(&out.record, &spec);
        let (key, row) = console.tracks.iter().next().expect("a row");
        assert!(matches!(key, TrackKey::Report(_)), "{key:?}");
        let shown = row.track.clone();
        let named = report(2.0, 2.0, 900.0, 900.0).replace("trk-1", &shown);
        let lines = [unnamed, named].join("\n");
        let out = scenario::run(&spec, &lines, tbcspn::Config::default()).expect("runs");
        let mut console = Picture::default();
        console.update(&out.record, &spec);
        let rows: Vec<&Track> = console
            .tracks
            .values()
            .filter(|t| t.track == shown)
            .collect();
        assert_eq!(rows.len(), 2, "two tracks under one shown name, apart");
        assert_eq!(
            console.track(&shown).and_then(|t| t.pos),
            Some([900.0, 900.0, 120.0])
        );
    }

    /// One radar report of track `trk-1`, made at `t` at (e, n), arriving at `at`: low and
    /// fast, so that the net forms a PossibleUAV from each (with the report's position and
    /// the time of its forming).
    /// The console read every event by the net in force and never read carried tokens
    /// anew, so after a change of net it showed a track by the old net's reading while the
    /// TAK feed showed the new one's. Both read through one `tak::picture::Reader` now: a
    /// change that makes the radar place the graver of two sensor places at one depth moves
    /// the track's standing to its radar report at the change, in both, and a store read
    /// whole afterwards (the console's replay) reads the same.
    #[test]
    fn after_a_change_of_net_the_console_reads_a_track_as_the_tak_feed_does() {
        let coastal = include_str!("../../../nets/coastal.toml");
        let declared = |radar: &str, eo: &str| {
            let text = coastal
                .replacen(
                    "name = \"radar_obs\"\n",
                    &format!("name = \"radar_obs\"\naffiliation = \"{radar}\"\n"),
                    1,
                )
                .replacen(
                    "name = \"eo_obs\"\n",
                    &format!("name = \"eo_obs\"\naffiliation = \"{eo}\"\n"),
                    1,
                );
            netspec::parse_net(&format!("{radar}.toml"), &text).expect("net")
        };
        let (old, new) = (
            declared("neutral", "hostile"),
            declared("hostile", "neutral"),
        );
        let versions = [old.source().to_string(), new.source().to_string()];
        let lines = [
            r#"{"at": 1.0, "token": {"label": "RadarTrack", "topics": ["sensor/radar"], "source": "radar/coastal-1", "confidence": 0.3, "ttl_s": 300, "payload": {"track_id": "boat-1", "altitude_m": 1.0, "speed_mps": 1.0, "pos": {"$pos": [1.0, 1.0, 1.0]}}}}"#,
            r#"{"at": 2.0, "token": {"label": "EoDetection", "topics": ["sensor/eo"], "source": "eo/uav-1", "confidence": 0.3, "ttl_s": 300, "payload": {"track_id": "boat-1", "class": "boat", "class_likelihood": 0.1, "pos": {"$pos": [2.0, 1.0, 1.0]}}}}"#,
        ];
        let feed = |e: &mut tbcspn::Engine, text: &str| {
            for item in netspec::parse_inputs(text) {
                let now = e.now();
                let _ = netspec::Call::for_input(&item, now, "test").feed(e, "test");
            }
        };
        let read = |console: &Picture, tak: &tak::Picture| {
            let row = console.track("boat-1").expect("the console has it");
            let (label, affiliation) = tak
                .entities()
                .into_iter()
                .find_map(|e| match e {
                    Entity::Track {
                        track,
                        affiliation,
                        account,
                        ..
                    } if track == "boat-1" => Some((account.label, affiliation)),
                    _ => None,
                })
                .expect("TAK has it");
            assert_eq!(row.interpretation, label, "both views read it alike");
            (row.place.clone(), affiliation)
        };
        let mut e = tbcspn::Engine::new(old.build().expect("net"), tbcspn::Config::default());
        feed(&mut e, &lines.join("\n"));
        let mut record = tbcspn::Record::new();
        record.extend(e.take_events());
        let (mut console, mut tak) = (Picture::default(), tak::Picture::new(&old));
        let follow = |console: &mut Picture, tak: &mut tak::Picture, n: usize| {
            console.follow(&new, &versions[..n]).expect("parses");
            tak.know(n as u32 - 1, if n == 1 { &old } else { &new });
        };
        follow(&mut console, &mut tak, 1);
        console.update(&record, &old);
        tak.update(&record);
        assert_eq!(
            read(&console, &tak),
            ("eo_obs".to_string(), bridges::cot::Affiliation::Hostile)
        );
        e.advance(tbcspn::Time::from_secs_f64(5.0).expect("time"))
            .expect("advance");
        e.change_net(new.build().expect("net"));
        record.extend(e.take_events());
        follow(&mut console, &mut tak, 2);
        console.update(&record, &new);
        tak.update(&record);
        assert_eq!(
            read(&console, &tak),
            ("radar_obs".to_string(), bridges::cot::Affiliation::Hostile),
            "read anew at the change"
        );
        // Read whole afterwards, given the net in force first (as the console's replay is).
        let mut replayed = Picture::default();
        replayed.follow(&new, &versions).expect("parses");
        replayed.update(&record, &new);
        assert_eq!(replayed.track("boat-1").expect("it").place, "radar_obs");
        let mut before = Picture::default();
        before.follow(&new, &versions[..1]).expect("parses");
        before.update(&record, &new);
        assert_eq!(
            before.track("boat-1").expect("it").place,
            "eo_obs",
            "a version not told is not read by"
        );
    }

    fn report(at: f64, t: f64, e: f64, n: f64) -> String {
        format!(
            r#"{{"at": {at}, "token": {{"label": "RadarTrack", "topics": ["sensor/radar"], "source": "radar/coastal-1", "confidence": 0.7, "t": {t}, "ttl_s": 30, "payload": {{"track_id": "trk-1", "altitude_m": 120.0, "speed_mps": 18.0, "pos": {{"$pos": [{e}, {n}, 120.0]}}}}}}}}"#
        )
    }

    /// The console's table and the TAK feed read one record into the same track: the same
    /// position, heading and speed, whatever order its reports arrive in, and both take a
    /// token the net formed from a report as a fix of that report's time, not of its own
    /// forming (an outsider's break: the PossibleUAV formed from a late report moved the
    /// track back to its old position, and one formed from a fresh report stopped it).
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
        let mut console = Picture::default();
        console.update(&out.record, &spec);
        let mut tak = tak::Picture::new(&spec);
        tak.update(&out.record);
        let row = console.track("trk-1").expect("the console has trk-1");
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

    /// With one fix, no motion is reckoned, in either view: a report's own `speed_mps` is
    /// not a reckoning (an outsider's 1.7e308 showed in the console, and TAK had none).
    #[test]
    fn one_fix_gives_no_motion_in_either_view() {
        let spec = scenario::coastal_net().expect("the coastal net");
        let out = scenario::run(
            &spec,
            &report(1.0, 1.0, 0.0, 0.0),
            tbcspn::Config::default(),
        )
        .expect("runs");
        let mut console = Picture::default();
        console.update(&out.record, &spec);
        let row = console.track("trk-1").expect("the console has trk-1");
        assert_eq!((row.heading_deg, row.speed_mps), (None, None));
        let mut tak = tak::Picture::new(&spec);
        tak.update(&out.record);
        assert!(tak
            .entities()
            .iter()
            .any(|e| matches!(e, Entity::Track { track, motion: None, .. } if track == "trk-1")));
    }
}
