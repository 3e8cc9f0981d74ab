//! The record read as the picture: the coastal case study's track goes unknown → suspect →
//! hostile under one name, its mission carries who authorised it and its vehicles, decisions
//! and commands are not drawn; a net that declares a place neutral draws civilian traffic with
//! its Remote ID serial.

use bridges::cot::{Affiliation, Entity};
use tak::Picture;

fn tracks(p: &Picture) -> Vec<(String, Affiliation)> {
    affiliations(p.entities())
}

/// Each track's name and affiliation, of the entities given.
fn affiliations(entities: Vec<Entity>) -> Vec<(String, Affiliation)> {
    entities
        .into_iter()
        .filter_map(|e| match e {
            Entity::Track {
                track, affiliation, ..
            } => Some((track, affiliation)),
            _ => None,
        })
        .collect()
}

/// The case study's inputs (`scenarios/coastal/nominal.jsonl`).
fn nominal() -> String {
    std::fs::read_to_string(testkit::root().join("scenarios/coastal/nominal.jsonl"))
        .expect("inputs")
}

/// Feeds input lines to `e` as a node does, each at the engine's own time.
fn feed(e: &mut tbcspn::Engine, text: &str) {
    for item in netspec::parse_inputs(text) {
        let now = e.now();
        let _ = netspec::Call::for_input(&item, now, "test").feed(e, "test");
    }
}

#[test]
fn the_case_study_reads_as_a_track_promoted_to_hostile_and_its_mission() {
    let spec = scenario::coastal_net().expect("net");
    let inputs = nominal();
    let text: Vec<&str> = inputs.lines().collect();
    let mut picture = Picture::new(&spec);
    let mut seen: Vec<Affiliation> = Vec::new();
    // Line by line, as a live node reads its record.
    for n in 1..=text.len() {
        let run =
            scenario::run(&spec, &text[..n].join("\n"), tbcspn::Config::default()).expect("run");
        let mut p = Picture::new(&spec);
        p.update(&run.record);
        if let Some((_, a)) = tracks(&p).into_iter().find(|(t, _)| t == "trk-17") {
            if seen.last() != Some(&a) {
                seen.push(a);
            }
        }
        picture = p;
    }
    // The radar report is a PossibleUAV at once (unknown), then a CandidateTarget with the RF
    // link (suspect), then a ConfirmedThreat with the EO confirmation (hostile).
    assert_eq!(
        seen,
        [
            Affiliation::Unknown,
            Affiliation::Suspect,
            Affiliation::Hostile
        ]
    );
    let all = picture.entities();
    let mission = all
        .iter()
        .find_map(|e| match e {
            Entity::Mission {
                mission_id,
                target,
                vehicles,
                account,
                ..
            } => Some((mission_id, target, vehicles, account)),
            _ => None,
        })
        .expect("a mission");
    assert_eq!(
        (mission.0.as_str(), mission.1.as_str()),
        ("M-trk-17-9", "trk-17")
    );
    assert_eq!(
        mission.2,
        &["ugv-1".to_string(), "uav-1".into(), "uav-2".into()]
            .into_iter()
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect::<Vec<_>>()
    );
    assert_eq!(
        mission.3.authorised_by.as_deref(),
        Some("operator/lt.rossi")
    );
    for s in ["radar/coastal-1", "rf/passive-1"] {
        assert!(
            mission.3.evidence.iter().any(|e| e == s),
            "{:?}",
            mission.3.evidence
        );
    }
    // trk-18 (a boat the radar saw) is drawn pending; nothing is drawn for the decision or
    // the commands, though they name the target.
    let drawn = tracks(&picture);
    assert_eq!(
        drawn,
        [
            ("trk-17".to_string(), Affiliation::Hostile),
            ("trk-18".to_string(), Affiliation::Pending)
        ]
    );
}

#[test]
fn civilian_traffic_is_neutral_with_its_remote_id_serial() {
    let net = r#"
[net]
name = "remote-id"

[[place]]
name = "rid_obs"
topics = ["sensor/remote-id"]
schema = { serial = "string", pos = "position", track_id = "string" }

[[place]]
name = "civilian"
affiliation = "neutral"
schema = { serial = "string", pos = "position", track_id = "string" }

[[transition]]
name = "t_civilian"
inputs = [{ place = "rid_obs", var = "r" }]
[[transition.output]]
place = "civilian"
label = "LikelyCivilianTraffic"
source = "consultant/rf"
confidence = "r.confidence"
ttl_s = 30.0
payload = { serial = "r.payload.serial", pos = "r.payload.pos", track_id = "r.payload.track_id" }
"#;
    let spec = netspec::parse_net("remote-id.toml", net).expect("net");
    let line = r#"{"at": 1.0, "token": {"label": "RemoteId", "topics": ["sensor/remote-id"], "source": "rid/1", "confidence": 0.9, "t": 1.0, "ttl_s": 10, "payload": {"serial": "1596F3B2C0A8", "track_id": "rid-1", "pos": {"$pos": [100.0, 200.0, 60.0]}}}}"#;
    let run = scenario::run(&spec, line, tbcspn::Config::default()).expect("run");
    let mut p = Picture::new(&spec);
    p.update(&run.record);
    match p.entities().as_slice() {
        [Entity::Track {
            track,
            affiliation,
            account,
            expiry_s,
            ..
        }] => {
            assert_eq!(
                (track.as_str(), *affiliation),
                ("rid-1", Affiliation::Neutral)
            );
            assert_eq!(account.remote_id.as_deref(), Some("1596F3B2C0A8"));
            assert_eq!(*expiry_s, 31.0);
        }
        other => panic!("{other:#?}"),
    }
}

/// A track's fixes in report-time order: an older report changes nothing; a second report
/// of the latest moment replaces it, and the motion is reckoned again from the fix before,
/// so that position and motion never disagree (an outsider's two reports of one moment left
/// the second's position beside the first's motion).
#[test]
fn fixes_keep_position_and_motion_together() {
    use tak::picture::Fixes;
    use tbcspn::Position;
    let at = |e_m: f64, n_m: f64| Position { e_m, n_m, u_m: 0.0 };
    let mut f = Fixes::default();
    f.add(1.0, at(0.0, 0.0));
    assert!(f.motion.is_none(), "one fix, no motion");
    f.add(2.0, at(10.0, 0.0));
    assert_eq!(f.motion, Some((90.0, 10.0)));
    f.add(1.5, at(900.0, 900.0));
    assert_eq!((f.pos, f.motion), (Some(at(10.0, 0.0)), Some((90.0, 10.0))));
    f.add(2.0, at(0.0, 20.0));
    assert_eq!(f.pos, Some(at(0.0, 20.0)));
    let (heading, speed) = f.motion.expect("motion");
    assert!((heading - 0.0).abs() < 1e-9 && (speed - 20.0).abs() < 1e-9);
}

/// Two fixes too far apart for the time between them (an outsider's: 20,000 km in 1 µs) are
/// not a motion: the track keeps its newest position and has no course or speed (the
/// console's track table and the CoT event both read them from here); a fast but possible
/// motion is kept.
#[test]
fn a_motion_no_aerial_object_has_is_not_shown() {
    use tak::picture::Fixes;
    use tbcspn::Position;
    let at = |e_m: f64| Position {
        e_m,
        n_m: 0.0,
        u_m: 0.0,
    };
    let mut f = Fixes::default();
    f.add(1.0, at(-1e7));
    f.add(1.000_001, at(1e7));
    assert_eq!((f.pos, f.motion), (Some(at(1e7)), None));
    // The next fix is reckoned from the one before it, as ever.
    f.add(2.0, at(1e7 + 2_999.0));
    let (heading, speed) = f.motion.expect("a possible motion");
    assert!((heading - 90.0).abs() < 1e-9 && (speed - 2_999.0 / 0.999_999).abs() < 1e-6);
    // Just past the limit, none again; the position still moves.
    f.add(3.0, at(1e7 + 2_999.0 + Fixes::SPEED_MAX_MPS + 1.0));
    assert_eq!(
        (f.pos, f.motion),
        (Some(at(1e7 + 2_999.0 + Fixes::SPEED_MAX_MPS + 1.0)), None)
    );
}

/// The limit is on the motion in space: a climb of 5,000 km in a second (an outsider's) was
/// shown as a stop, its course and ground speed 0.
#[test]
fn a_climb_no_aerial_object_makes_is_not_a_motion() {
    use tak::picture::Fixes;
    use tbcspn::Position;
    let mut f = Fixes::default();
    f.add(
        10.0,
        Position {
            e_m: 0.0,
            n_m: 0.0,
            u_m: 120.0,
        },
    );
    f.add(
        11.0,
        Position {
            e_m: 0.0,
            n_m: 0.0,
            u_m: 5e6,
        },
    );
    assert_eq!(f.motion, None);
    // A steep but possible climb keeps its ground motion.
    f.add(
        12.0,
        Position {
            e_m: 30.0,
            n_m: 40.0,
            u_m: 5e6 + 1_000.0,
        },
    );
    assert_eq!(f.motion, Some((36.86989764584402, 50.0)));
}

/// A publish offers what changed, not the whole picture (an outsider's 8,000 one-report
/// tracks made every input rebuild every track's event: 92 s to feed what took 0.2 s): the
/// changes since the last read, each once, and nothing when nothing changed.
#[test]
fn the_picture_offers_what_changed_since_it_was_last_read() {
    let spec = scenario::coastal_net().expect("net");
    let line = |at: f64, track: &str, e: f64| {
        format!(
            r#"{{"at": {at}, "token": {{"label": "RadarTrack", "topics": ["sensor/radar"], "source": "radar/coastal-1", "confidence": 0.7, "ttl_s": 30, "payload": {{"track_id": "{track}", "altitude_m": 100.0, "speed_mps": 10.0, "pos": {{"$pos": [{e}, 0.0, 100.0]}}}}}}}}"#
        )
    };
    let names = |es: Vec<Entity>| -> Vec<String> {
        es.into_iter()
            .filter_map(|e| match e {
                Entity::Track { track, .. } => Some(track),
                _ => None,
            })
            .collect()
    };
    let mut lines: Vec<String> = (0..50)
        .map(|i| line(1.0, &format!("trk-{i:02}"), 10.0))
        .collect();
    let run = |lines: &[String]| {
        scenario::run(&spec, &lines.join("\n"), tbcspn::Config::default())
            .expect("runs")
            .record
    };
    let mut picture = Picture::new(&spec);
    let record = run(&lines);
    picture.update(&record);
    assert_eq!(names(picture.changed()).len(), 50, "all are new");
    assert!(picture.changed().is_empty(), "nothing changed since");
    // One more report, of one track: the same run with it, read from where it stopped.
    lines.push(line(2.0, "trk-07", 20.0));
    let record = run(&lines);
    picture.update(&record);
    assert_eq!(names(picture.changed()), vec!["trk-07".to_string()]);
    assert_eq!(
        names(picture.entities()).len(),
        50,
        "the whole picture is still there"
    );
}

/// A track kept the highest affiliation any of its tokens ever earned: once the candidate
/// token that made it suspect expired, a long-lived radar report still showed it suspect
/// (a second outside review). Now the track falls back to where a token of it still lives,
/// and is offered again so that the server hears it.
#[test]
fn a_track_whose_evidence_lapsed_falls_back_and_is_offered_again() {
    let spec = scenario::coastal_net().expect("net");
    let nominal = nominal();
    // trk-17's radar report and its RF link, both living ten minutes; the candidate they
    // form lives 20 s (the net's ttl).
    let long = |l: &str| l.replace("\"ttl_s\": 30", "\"ttl_s\": 600");
    let radar = long(nominal.lines().nth(1).expect("radar line"));
    let rf = long(nominal.lines().nth(3).expect("rf line"));
    // A report of another track much later, which moves the engine's clock past the
    // candidate's expiry.
    let later = r#"{"at": 100.0, "token": {"label": "RadarTrack", "topics": ["sensor/radar"], "source": "radar/coastal-1", "confidence": 0.7, "ttl_s": 30, "payload": {"track_id": "trk-99", "altitude_m": 100.0, "speed_mps": 10.0, "pos": {"$pos": [10.0, 0.0, 100.0]}}}}"#;
    let run = |lines: &[&str]| {
        scenario::run(&spec, &lines.join("\n"), tbcspn::Config::default())
            .expect("runs")
            .record
    };
    let trk17 = |es: Vec<Entity>| {
        es.into_iter().find_map(|e| match e {
            Entity::Track {
                track,
                affiliation,
                expiry_s,
                ..
            } if track == "trk-17" => Some((affiliation, expiry_s)),
            _ => None,
        })
    };
    let mut picture = Picture::new(&spec);
    picture.update(&run(&[&radar, &rf]));
    let (before, stale) = trk17(picture.changed()).expect("trk-17 drawn");
    assert_eq!(before, Affiliation::Suspect);
    picture.update(&run(&[&radar, &rf, later]));
    let (after, stale_after) = trk17(picture.changed()).expect("trk-17 offered again");
    // The candidate expired at 31.5 s, the PossibleUAV at 40 s: what is left is a sensor
    // report, pending.
    assert_eq!(after, Affiliation::Pending);
    // Its radar report still lives: it is drawn until that report's expiry.
    assert_eq!(stale_after, stale);
    assert!(stale > 600.0, "{stale}");
}

/// Two outside findings on how far along the net a track's token lies. Read from the file's
/// order, a net that wrote its radar place last showed the threat as a pending report; and a
/// held conflict (unknown), written after the candidate, hid a live candidate (suspect) of
/// the same track. Ranked along the net's flow, the reordered net reads as the shipped one,
/// and the graver of two readings at one depth is shown while both live.
#[test]
fn a_tracks_standing_follows_the_nets_flow_not_the_files_order() {
    let coastal = include_str!("../../../nets/coastal.toml");
    let reordered = testkit::place_moved_last(coastal, "radar_obs").expect("radar place");
    let nominal = nominal();
    let final_affiliation = |net: &str, inputs: &str| {
        let spec = netspec::parse_net("n.toml", net).expect("valid");
        let out = scenario::run(&spec, inputs, tbcspn::Config::default()).expect("runs");
        let mut p = Picture::new(&spec);
        p.update(&out.record);
        tracks(&p)
            .into_iter()
            .find(|(t, _)| t == "trk-17")
            .map(|(_, a)| a)
    };
    assert_eq!(
        final_affiliation(&reordered, &nominal),
        Some(Affiliation::Hostile)
    );
    // A candidate formed at 11.5 s (it lives to 31.5 s), then a held conflict of the same
    // track at 13.5 s: suspect while the candidate lives.
    let held = include_str!("held-conflict.jsonl");
    let upto = |n: usize| held.lines().take(n).collect::<Vec<_>>().join("\n");
    let spec = scenario::coastal_net().expect("net");
    let out = scenario::run(&spec, &upto(7), tbcspn::Config::default()).expect("runs");
    assert_eq!(
        out.record.tokens_labelled("HeldConflict").len(),
        1,
        "the conflict is held"
    );
    assert_eq!(
        final_affiliation(coastal, &upto(2)),
        Some(Affiliation::Suspect)
    );
    assert_eq!(
        final_affiliation(coastal, &upto(7)),
        Some(Affiliation::Suspect)
    );
}

/// A third outside review: a radar token of 10^9 s that a change of net refused (the new
/// radar place lives 600 s at most) left the engine, named in the change, but the picture
/// never read that and kept the track on TAK until 2058. A token that leaves at a change
/// withdraws its claim: with nothing else holding it, the track goes stale at the change.
#[test]
fn a_track_held_only_by_a_token_that_left_at_a_change_of_net_goes_stale_then() {
    let coastal = include_str!("../../../nets/coastal.toml");
    let uncapped = coastal.replace("ttl_max_s = 600.0\n", "");
    let old = netspec::parse_net("old.toml", &uncapped).expect("uncapped");
    let new = netspec::parse_net("coastal.toml", coastal).expect("capped");
    let mut e = tbcspn::Engine::new(old.build().expect("net"), tbcspn::Config::default());
    let line = r#"{"at": 1.0, "token": {"label": "RadarTrack", "topics": ["sensor/radar"], "source": "radar/coastal-1", "confidence": 0.3, "ttl_s": 1e9, "payload": {"track_id": "flood-1", "altitude_m": 1.0, "speed_mps": 1.0, "pos": {"$pos": [1.0, 1.0, 1.0]}}}}"#;
    feed(&mut e, line);
    let mut record = tbcspn::Record::new();
    record.extend(e.take_events());
    let mut picture = Picture::new(&new);
    picture.update(&record);
    let stale = |es: Vec<Entity>| {
        es.into_iter().find_map(|e| match e {
            Entity::Track {
                track, expiry_s, ..
            } if track == "flood-1" => Some(expiry_s),
            _ => None,
        })
    };
    assert!(stale(picture.changed()).expect("drawn") > 1e8);
    e.advance(tbcspn::Time::from_secs_f64(5.0).expect("time"))
        .expect("advance");
    e.change_net(new.build().expect("net"));
    record.extend(e.take_events());
    picture.update(&record);
    assert_eq!(stale(picture.changed()), Some(5.0), "stale at the change");
    // Read again later (a node restarted after the change was applied to its store): the
    // track is sent once more, going stale just after the node's now, so that a server that
    // still has it from before drops it (a fourth outside review: it stayed hostile there).
    picture.at(100.0);
    assert_eq!(
        stale(picture.entities()),
        Some(100.0 + tak::picture::RETRACT_S)
    );
}

/// A change of net that reads a place anew (here, the radar place, declared neutral, made
/// hostile: its rank along the flow stays) reads the tokens it carries over anew at once: the
/// track was drawn by the old reading until its reports expired, and a reading kept per rank
/// from the first claim held a track of two tokens to the old net's (outside reviews). A
/// record read after the change reads each part by its own version.
#[test]
fn a_change_of_net_reads_the_tokens_it_carries_by_the_new_nets_reading_of_their_place() {
    let coastal = include_str!("../../../nets/coastal.toml");
    let declared = |affiliation: &str| {
        let text = coastal.replacen(
            "name = \"radar_obs\"\n",
            &format!("name = \"radar_obs\"\naffiliation = \"{affiliation}\"\n"),
            1,
        );
        netspec::parse_net(&format!("{affiliation}.toml"), &text).expect("net")
    };
    let (old, new) = (declared("neutral"), declared("hostile"));
    let radar = old
        .places
        .iter()
        .position(|p| p.name == "radar_obs")
        .expect("radar");
    assert_eq!(
        old.flow_ranks()[radar],
        new.flow_ranks()[radar],
        "the same rank"
    );
    let report = |at: f64| {
        format!(
            r#"{{"at": {at}, "token": {{"label": "RadarTrack", "topics": ["sensor/radar"], "source": "radar/coastal-1", "confidence": 0.3, "ttl_s": 300, "payload": {{"track_id": "boat-1", "altitude_m": 1.0, "speed_mps": 1.0, "pos": {{"$pos": [{at}, 1.0, 1.0]}}}}}}}}"#
        )
    };
    let mut e = tbcspn::Engine::new(old.build().expect("net"), tbcspn::Config::default());
    feed(&mut e, &format!("{}\n{}\n", report(1.0), report(2.0)));
    let mut record = tbcspn::Record::new();
    record.extend(e.take_events());
    let mut live = Picture::new(&old);
    live.update(&record);
    assert_eq!(
        tracks(&live),
        [("boat-1".to_string(), Affiliation::Neutral)]
    );
    let _ = live.changed();
    e.advance(tbcspn::Time::from_secs_f64(5.0).expect("time"))
        .expect("advance");
    e.change_net(new.build().expect("net"));
    record.extend(e.take_events());
    live.know(1, &new);
    live.update(&record);
    let again = affiliations(live.changed());
    assert_eq!(
        again,
        [("boat-1".to_string(), Affiliation::Hostile)],
        "offered again, hostile"
    );
    // A report under the new net reads hostile too.
    feed(&mut e, &report(6.0));
    record.extend(e.take_events());
    live.update(&record);
    assert_eq!(
        tracks(&live),
        [("boat-1".to_string(), Affiliation::Hostile)]
    );
    // Read whole afterwards (a restarted node), with both versions told first: the same.
    let mut restarted = Picture::new(&old);
    restarted.know(1, &new);
    restarted.update(&record);
    assert_eq!(
        tracks(&restarted),
        [("boat-1".to_string(), Affiliation::Hostile)]
    );
}

/// The coastal net with a second radar place, `name`, written before `radar_obs` and fed by
/// the same topic (every radar report is a token of both).
fn with_second_radar_place(name: &str, extra: &str) -> String {
    let coastal = include_str!("../../../nets/coastal.toml");
    let place = format!(
        "[[place]]\nname = \"{name}\"\n{extra}topics = [\"sensor/radar\"]\ncapacity = 100000\nttl_max_s = 600.0\nschema = {{ track_id = \"string\", altitude_m = \"double\", speed_mps = \"double\", pos = \"position\" }}\n\n[[place]]\nname = \"radar_obs\"\n"
    );
    coastal.replacen("[[place]]\nname = \"radar_obs\"\n", &place, 1)
}

/// What a picture makes of `boat-1` (one radar report at 1 s, living 600 s) when its node
/// changes from `old` to `new` at 5 s: the tracks that stand and those retracted, and the
/// track's affiliation and stale time afterwards.
fn across_a_change(old: &str, new: &str) -> (Vec<(String, Affiliation)>, usize, f64) {
    let (old, new) = (
        netspec::parse_net("old.toml", old).expect("old net"),
        netspec::parse_net("new.toml", new).expect("new net"),
    );
    let line = r#"{"at": 1.0, "token": {"label": "RadarTrack", "topics": ["sensor/radar"], "source": "radar/coastal-1", "confidence": 0.8, "ttl_s": 600, "payload": {"track_id": "boat-1", "altitude_m": 2.0, "speed_mps": 8.0, "pos": {"$pos": [-1330.0, 3660.0, 2.0]}}}}"#;
    let mut e = tbcspn::Engine::new(old.build().expect("net"), tbcspn::Config::default());
    feed(&mut e, line);
    e.advance(tbcspn::Time::from_secs_f64(5.0).expect("time"))
        .expect("advance");
    e.change_net(new.build().expect("net"));
    let mut record = tbcspn::Record::new();
    record.extend(e.take_events());
    let mut p = Picture::new(&old);
    p.know(1, &new);
    p.update(&record);
    let (standing, retracted) = p.changes();
    let stale = standing
        .iter()
        .find_map(|(e, _)| match e {
            Entity::Track { expiry_s, .. } => Some(*expiry_s),
            _ => None,
        })
        .unwrap_or(f64::NAN);
    (
        affiliations(standing.into_iter().map(|(e, _)| e).collect()),
        retracted.len(),
        stale,
    )
}

/// An outside review's two breaks of a token that one topic put in two places. A change
/// that removed one of the places withdrew the token's claim from both: its track was
/// retracted on TAK while the token still lived in `radar_obs`. And a change that only
/// reworded a doc read the carried token by the last place it was seen in: a track held
/// suspect by a watch place fell to pending. Each place's claim is its own now.
#[test]
fn a_token_in_two_places_claims_its_track_in_each_across_a_change_of_net() {
    let coastal = include_str!("../../../nets/coastal.toml");
    let copy = with_second_radar_place("radar_copy", "");
    assert_eq!(
        across_a_change(&copy, coastal),
        (vec![("boat-1".to_string(), Affiliation::Pending)], 0, 601.0),
        "still held by its report in radar_obs, not retracted"
    );
    let watch = |doc: &str| {
        with_second_radar_place(
            "radar_watch",
            &format!("doc = \"{doc}\"\naffiliation = \"suspect\"\n"),
        )
    };
    assert_eq!(
        across_a_change(&watch("every report suspect"), &watch("reworded")),
        (vec![("boat-1".to_string(), Affiliation::Suspect)], 0, 601.0),
        "a doc-only change changes nothing"
    );
}

/// When the feed's mapping of engine time to UTC moves (a console paused, or restarted on
/// its store a while later: `Site::keep_to_wall`), every object is offered again, by the
/// new mapping: one the server held by the old would go stale there while it still lives.
#[test]
fn every_object_is_offered_again_when_the_mapping_to_the_wall_clock_moves() {
    let spec = scenario::coastal_net().expect("net");
    let nominal = nominal();
    let out = scenario::run(&spec, &nominal, tbcspn::Config::default()).expect("runs");
    let mut p = Picture::new(&spec);
    p.update(&out.record);
    let all = p.entities().len();
    assert!(all >= 2, "a track and its mission");
    assert_eq!(p.changed().len(), all);
    assert!(p.changed().is_empty(), "nothing changed since");
    p.touch_all();
    assert_eq!(p.changed().len(), all, "all of it again");
}

/// An outside review's threat that neither picture drew: built on radar reports whose
/// `track_id` was blank, which the net joined by that blank name and the pictures took for
/// no name. The shipped nets type every name `id`: a blank one is refused at the door and
/// recorded, and nothing forms on it.
#[test]
fn a_report_with_a_blank_track_name_is_refused_at_the_door() {
    let spec = scenario::coastal_net().expect("net");
    let report = |id: &str| {
        format!(
            r#"{{"at": 1.0, "token": {{"label": "RadarTrack", "topics": ["sensor/radar"], "source": "radar/coastal-1", "confidence": 0.8, "ttl_s": 30, "payload": {{"track_id": {}, "altitude_m": 120.0, "speed_mps": 18.0, "pos": {{"$pos": [100.0, 2000.0, 120.0]}}}}}}}}"#,
            serde_json::Value::from(id)
        )
    };
    // Blank, or only what prints as nothing: a braille blank, lone combining marks, a
    // replacement and a private-use character (a second outside review's).
    for blank in [
        "",
        " ",
        "\t",
        "\u{2800}",
        "\u{301}",
        " \u{301}\u{308}",
        "\u{FFFD}",
        "\u{E000}",
    ] {
        let out = scenario::run(&spec, &report(blank), tbcspn::Config::default()).expect("runs");
        let refused = out.record.events().iter().any(|e| {
            matches!(&e.body, tbcspn::EventBody::TokenDropped { reason, .. }
                if format!("{reason:?}").contains("track_id"))
        });
        assert!(refused, "{blank:?} refused, naming the field");
        assert!(
            out.record.tokens_labelled("PossibleUAV").is_empty(),
            "{blank:?}"
        );
    }
    let out = scenario::run(&spec, &report("trk-1"), tbcspn::Config::default()).expect("runs");
    assert_eq!(
        out.record.tokens_labelled("PossibleUAV").len(),
        1,
        "a name is taken"
    );
}
