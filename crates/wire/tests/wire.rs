//! The case study on the wire reaches the outcome of the in-process run: the same firings in
//! the same order, the same mission, the same commands received by the vehicles (to the
//! codecs' resolution) and the same executor outcomes.

use tbcspn::{Config, EventBody};

fn firings(out: &scenario::RunOutput) -> Vec<String> {
    out.record
        .events()
        .iter()
        .filter_map(|e| match &e.body {
            EventBody::Fired(f) => Some(f.transition().to_string()),
            _ => None,
        })
        .collect()
}

#[test]
fn nominal_on_the_wire_ends_as_it_does_in_process() {
    let spec = scenario::coastal_net().expect("net");
    let b = scenario::builtin("nominal").expect("nominal");
    let local = scenario::run_with_faults(&spec, b.inputs, Config::default(), b.faults)
        .expect("in process");
    let gate = authority::Gate::new(
        scenario::coastal_registry().expect("registry"),
        scenario::deployment(),
    );
    let (wired, traffic) = wire::run(&spec, b.wire_inputs, Config::default(), b.faults, gate, 41)
        .expect("on the wire");
    assert_eq!(firings(&wired), firings(&local));
    assert!(firings(&wired).contains(&"t6_mission_release".to_string()));
    assert_eq!(wired.record.tokens_labelled("InterceptMission").len(), 1);
    assert_eq!(
        (
            traffic.asterix_datagrams,
            traffic.rf_report_datagrams,
            traffic.onvif_datagrams
        ),
        (2, 1, 1)
    );
    assert_eq!(
        (
            traffic.mavlink_frames_out,
            traffic.mavlink_acks_in,
            traffic.ros2_goals
        ),
        (2, 2, 1)
    );
    // What the vehicles received is what was sent, to MAVLink's 1e-7° and f32 altitude.
    let sent = scenario::dispatched(&spec.roles, &scenario::commands_in(&spec, &wired.marking));
    assert_eq!(sent.len(), traffic.received.len());
    for (s, r) in sent.iter().zip(&traffic.received) {
        assert_eq!((&s.vehicle, &s.label), (&r.vehicle, &r.label));
        let d = ((s.goal.0 - r.goal.0).powi(2) + (s.goal.1 - r.goal.1).powi(2)).sqrt();
        assert!(
            d < 0.05 && (s.goal.2 - r.goal.2).abs() < 0.01,
            "{s:?} vs {r:?}"
        );
    }
    let outcome = |o: &scenario::RunOutput| {
        o.vehicles
            .iter()
            .map(|v| (v.vehicle.clone(), v.outcome.clone()))
            .collect::<Vec<_>>()
    };
    assert_eq!(outcome(&wired), outcome(&local));
}

#[test]
fn an_approval_signed_for_the_in_process_evidence_is_refused_on_the_wire() {
    // The codecs quantise the reports: the ConfirmedThreat a wired node forms rests on other
    // evidence than the one the operator approved in process, and the gate refuses to move
    // the approval onto it.
    let spec = scenario::coastal_net().expect("net");
    let b = scenario::builtin("nominal").expect("nominal");
    let gate = authority::Gate::new(
        scenario::coastal_registry().expect("registry"),
        scenario::deployment(),
    );
    let (wired, _) =
        wire::run(&spec, b.inputs, Config::default(), b.faults, gate, 43).expect("on the wire");
    assert!(!firings(&wired).contains(&"t6_mission_release".to_string()));
    assert!(wired.record.events().iter().any(|e| matches!(
        &e.body,
        EventBody::TokenDropped {
            reason: tbcspn::DropReason::Unauthorised {
                kind: "subject_mismatch",
                ..
            },
            ..
        }
    )));
}

#[test]
fn a_compromised_worker_is_contained_on_the_wire_too() {
    let spec = scenario::coastal_net().expect("net");
    let b = scenario::builtin("compromised-worker").expect("scenario");
    let local = scenario::run_with_faults(&spec, b.inputs, Config::default(), b.faults)
        .expect("in process");
    let gate = authority::Gate::new(
        scenario::coastal_registry().expect("registry"),
        scenario::deployment(),
    );
    let (wired, _) = wire::run(&spec, b.wire_inputs, Config::default(), b.faults, gate, 42)
        .expect("on the wire");
    let outcome = |o: &scenario::RunOutput| {
        o.vehicles
            .iter()
            .map(|v| (v.vehicle.clone(), v.outcome.clone()))
            .collect::<Vec<_>>()
    };
    assert_eq!(outcome(&wired), outcome(&local));
    assert!(
        outcome(&wired)
            .iter()
            .any(|(v, o)| v == "uav-1" && o.contains("cut")),
        "{:?}",
        outcome(&wired)
    );
}

mod common;
use common::{opts, same_run};

/// What the vehicles did, in order: tasks, fallbacks, returns, recalls, captures.
fn vehicle_acts(r: &sim::SimRun) -> Vec<(String, String, String)> {
    r.output
        .agents
        .iter()
        .filter(|e| e.actor.starts_with("uav") || e.actor.starts_with("ugv"))
        .map(|e| {
            (
                format!("{:.1}", e.t.as_secs_f64()),
                e.actor.clone(),
                e.what.to_string(),
            )
        })
        .collect()
}

fn assert_links_used(v: &wire::vehicles::VehicleTraffic) {
    // Every vehicle message crossed its link: heartbeats and statuses each second, the
    // tasks as mission uploads (UAVs) or goals (the UGV), track updates, recalls.
    assert!(
        v.mavlink_out > 1000
            && v.mavlink_in > 1000
            && v.mission_uploads >= 2
            && v.mission_items >= 4
            && v.position_targets > 10
            && v.recalls >= 1
            && v.ros2_out > 100
            && v.ros2_in > 100,
        "{v:?}"
    );
    assert_eq!((v.lost, v.refused), (0, 0), "{v:?}");
}

/// The whole nominal run on the wire: sensors through their formats, vehicles over MAVLink
/// and ROS 2. The formats quantise (ASTERIX range to 1/256 NM, altitude to 1/4 FL, ...),
/// so which look is asked for when may differ; the outcome may not.
#[test]
fn the_simulation_on_the_wire_gives_the_in_process_outcome() {
    let cond = sim::condition::scenario("sim-nominal").expect("scenario");
    let local = sim::simulate(&cond, &opts(), None).expect("in process");
    let mut w = wire::SimWire::new(&cond.fleet, 41).expect("sockets and DDS");
    let wired = sim::simulate_with(&cond, &opts(), None, Some(&mut w)).expect("on the wire");
    assert_links_used(&w.vehicles.traffic);
    let t = &w.sensors.as_ref().expect("sensors on the wire").traffic;
    assert!(
        t.asterix > 100
            && t.rf_reports > 100
            && t.remote_id > 10
            && t.acoustic > 100
            && t.onvif > 10,
        "{t:?}"
    );
    assert_eq!(t.lost, 0, "every report came back from its format");
    let (a, b) = (sim::score::score(&local), sim::score::score(&wired));
    assert_eq!(
        (
            b.hostiles,
            b.intercepted,
            b.leaked,
            b.missions,
            b.false_missions,
            b.fallbacks
        ),
        (
            a.hostiles,
            a.intercepted,
            a.leaked,
            a.missions,
            a.false_missions,
            a.fallbacks
        ),
        "{a:?}\n{b:?}"
    );
    assert_eq!(b.unauthorised_missions, 0);
}

/// The vehicle links alone on the wire are exact up to the battery's percent: the vehicles
/// act as they did in process, at the same times: tasks read off mission uploads and ROS 2
/// goals, the link-loss fallback on missing heartbeats, the re-tasking after it (issued
/// after the fallback, as the SYSTEM_TIME on the wire says), recalls and the capture.
#[test]
fn over_mavlink_and_ros2_the_vehicles_act_as_in_process() {
    for (scenario, domain) in [("sim-nominal", 43), ("comms-loss", 44)] {
        let cond = sim::condition::scenario(scenario).expect("scenario");
        let local = sim::simulate(&cond, &opts(), None).expect("in process");
        let mut w = wire::SimWire::vehicles_only(&cond.fleet, domain).expect("sockets and DDS");
        let wired = sim::simulate_with(&cond, &opts(), None, Some(&mut w)).expect("on the wire");
        assert_links_used(&w.vehicles.traffic);
        assert_eq!(vehicle_acts(&wired), vehicle_acts(&local), "{scenario}");
        let (a, b) = (sim::score::score(&local), sim::score::score(&wired));
        assert_eq!(format!("{a:?}"), format!("{b:?}"), "{scenario}");
        if scenario == "comms-loss" {
            assert!(
                a.fallbacks >= 3,
                "the partition made the vehicles fall back: {a:?}"
            );
        }
    }
}

/// What a hostile local process writes to every ingress port: ASTERIX plots of a drone that
/// is not there, an RF control-link line, an ONVIF "UAV" frame, and MAVLink heartbeats and
/// position targets signed with the links' own key (the worst case: the key leaked).
fn injections() -> Vec<(usize, Vec<u8>)> {
    use bridges::asterix::{block, cat048};
    let plot = |i: u32| cat048::TargetReport {
        sac: 25,
        sic: 201,
        tod_s: 36000.0 + i as f64,
        typ: 1,
        polar: Some((1.0 + i as f64 / 100.0, 10.0)),
        flight_level: Some(1.0),
        track_number: Some(77),
        velocity: Some((30.0, 190.0)),
        ..Default::default()
    };
    let mut out = Vec::new();
    for i in 0..40 {
        let b = block(48, &[cat048::encode(&plot(i)).expect("encodes")]).expect("block");
        out.push((0, b));
    }
    let rf = r#"{"t":5.0,"receiver":"rf-1","site":[0,0,0],"band":"2.4GHz","signature":"fhss","snr_db":30,"bearing_deg":10}"#;
    out.push((1, rf.as_bytes().to_vec()));
    out.push((2, b"<tt:MetadataStream/>".to_vec()));
    use mavlink::dialects::common::{MavMessage, HEARTBEAT_DATA};
    let mut as_node = bridges::mavlink::Link::new(255, 190, Some([0x5a; 32]), 0);
    let mut as_uav = bridges::mavlink::Link::new(1, 1, Some([0x5a; 32]), 0);
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
    out.push((3, as_uav.encode(&hb)));
    out.push((4, as_node.encode(&hb)));
    out
}

/// A local process writing to every ingress port before and during a run is refused and
/// counted, each refusal an `ingress` event, and the run is the run without it: the same
/// engine record, the same vehicle acts, the same score.
#[test]
fn injected_datagrams_are_refused_and_counted_and_the_run_is_unchanged() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let cond = sim::condition::scenario("sim-nominal").expect("scenario");
    let mut clean = wire::SimWire::new(&cond.fleet, 45).expect("sockets and DDS");
    let a = sim::simulate_with(&cond, &opts(), None, Some(&mut clean)).expect("clean run");
    let mut w = wire::SimWire::new(&cond.fleet, 46).expect("sockets and DDS");
    let mut ports = w
        .sensors
        .as_ref()
        .expect("sensors")
        .feed_addrs()
        .expect("addrs");
    ports.extend(w.vehicles.link_addrs().expect("addrs"));
    let hostile = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    let stranger = hostile.local_addr().expect("addr").to_string();
    let payloads = injections();
    let mut sent = 0u32;
    // Queued before the run starts: waiting in the sockets when the first exchange reads.
    for (to, bytes) in &payloads {
        let to = ports[(*to).min(ports.len() - 1)];
        hostile.send_to(bytes, to).expect("send");
        sent += 1;
    }
    let stop = Arc::new(AtomicBool::new(false));
    let during = {
        let stop = stop.clone();
        let ports = ports.clone();
        std::thread::spawn(move || {
            let mut n = 0u32;
            while !stop.load(Ordering::Relaxed) {
                for (i, (_, bytes)) in payloads.iter().enumerate().step_by(7) {
                    let _ = hostile.send_to(bytes, ports[i % ports.len()]);
                    n += 1;
                }
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            n
        })
    };
    let b = sim::simulate_with(&cond, &opts(), None, Some(&mut w)).expect("run under injection");
    stop.store(true, Ordering::Relaxed);
    let during = during.join().expect("injector");
    assert!(during > 0, "the injector ran during the run");
    let s = &w.sensors.as_ref().expect("sensors").traffic;
    let v = &w.vehicles.traffic;
    assert!(
        s.refused >= 42,
        "every datagram queued at a sensor feed was refused: {s:?}"
    );
    assert!(v.refused_senders >= 2, "{v:?}");
    assert_eq!((s.lost, v.lost, v.refused), (0, 0, 0), "{s:?} {v:?}");
    let noticed: Vec<&scenario::AgentEvent> = b
        .output
        .agents
        .iter()
        .filter(|e| e.actor == "ingress" && e.what == "ingress")
        .collect();
    // Each notice names the sender and counts what it refused since the last one.
    let counted: u32 = noticed
        .iter()
        .map(|e| {
            assert!(
                e.text.contains(&stranger) && e.text.contains("refused: not a configured sender"),
                "{}",
                e.text
            );
            match e.text.split_once(": a ") {
                Some((_, rest)) if rest.contains("-byte datagram from") => 1,
                _ => e
                    .text
                    .split(": ")
                    .nth(1)
                    .and_then(|w| w.split(' ').next())
                    .and_then(|n| n.parse().ok())
                    .unwrap_or(0),
            }
        })
        .sum();
    assert_eq!(
        counted,
        s.refused + v.refused_senders,
        "the notices count every refusal"
    );
    assert!(
        counted >= sent,
        "{counted} refusals for {sent} queued datagrams"
    );
    same_run(&a, &b);
    assert_eq!(
        format!("{:?}", sim::score::score(&a)),
        format!("{:?}", sim::score::score(&b))
    );
    // The radar's north markers crossed the feed, one per antenna turn, and the watch saw
    // the radar come up once and never fall silent.
    assert!(s.north_markers > 100 && s.asterix_refused == 0, "{s:?}");
    let status: Vec<&str> = b
        .output
        .agents
        .iter()
        .filter(|e| e.what == "radar-status")
        .map(|e| e.text.as_str())
        .collect();
    assert!(
        status.len() == 1 && status[0].contains("the radar is up"),
        "{status:?}"
    );
}

/// A radar dropout on the wire: its north markers stop, the ingress says the radar is silent
/// within three turns of the last one, and says it is up again at the first marker after.
#[test]
fn a_silent_radar_is_noticed_from_its_missing_north_markers() {
    let cond = sim::condition::Condition::dropout();
    let seed = 2;
    let (_, from, until) = cond.dropouts(seed)[0];
    let opts = sim::Options { seed, ..opts() };
    let mut w = wire::SimWire::new(&cond.fleet, 47).expect("sockets and DDS");
    let r = sim::simulate_with(&cond, &opts, None, Some(&mut w)).expect("runs");
    let status: Vec<(f64, &str)> = r
        .output
        .agents
        .iter()
        .filter(|e| e.what == "radar-status")
        .map(|e| (e.t.as_secs_f64(), e.text.as_str()))
        .collect();
    let turn = sim::sensors::RADAR_REVISIT_S;
    let silent: Vec<&(f64, &str)> = status
        .iter()
        .filter(|(_, s)| s.contains("silent"))
        .collect();
    assert_eq!(silent.len(), 1, "{status:?}");
    let (t, _) = silent[0];
    assert!(
        *t > from && *t <= from + 3.0 * turn + 1.0,
        "noticed at {t} s for a dropout from {from} s: {status:?}"
    );
    let ups: Vec<f64> = status
        .iter()
        .filter(|(_, s)| s.contains("is up"))
        .map(|(t, _)| *t)
        .collect();
    assert_eq!(
        ups.len(),
        2,
        "up at the start and after the gap: {status:?}"
    );
    assert!(
        ups[1] >= until && ups[1] <= until + turn + 1.0,
        "back at {} s for a gap to {until} s",
        ups[1]
    );
}

/// Another process on the UGV's DDS domain publishing on its topics — an unsealed task, a
/// task sealed with another key, goals, a status saying the UGV was cut, odometry far away —
/// changes nothing: every such sample is refused and counted, and the run's engine record,
/// vehicle acts and score are those of the run without it.
#[test]
fn a_stranger_on_the_ugvs_dds_topics_is_refused_and_the_run_is_unchanged() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let cond = sim::condition::scenario("sim-nominal").expect("scenario");
    let mut clean = wire::SimWire::vehicles_only(&cond.fleet, 50).expect("links");
    let a = sim::simulate_with(&cond, &opts(), None, Some(&mut clean)).expect("clean run");
    let mut w = wire::SimWire::vehicles_only(&cond.fleet, 51).expect("links");
    let stop = Arc::new(AtomicBool::new(false));
    let attacker = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let node_side = ugvlink::UgvLink::loopback(51, "ugv_1").expect("dds");
            let ugv_side = ugvlink::UgvEndpoint::loopback(51, "ugv_1").expect("dds");
            // A wrong key, and the links' own demo key in another session (what a second
            // gswarm on the domain would seal with).
            let mut wrong = bridges::vehicle::LinkSeal::new([0x11; 32], [0; 16], "node");
            let mut wrong_ugv = bridges::vehicle::LinkSeal::new([0x11; 32], [0; 16], "ugv");
            let mut same_key = bridges::vehicle::LinkSeal::new([0x5a; 32], [9; 16], "node");
            let mut same_key_ugv = bridges::vehicle::LinkSeal::new([0x5a; 32], [9; 16], "ugv");
            let task = r#"{"msg":"task","issued":1.0,"task":999,"role":"shoreline_observe","instruction":"navigate","goal":[900.0,900.0,0.0]}"#;
            let cut = r#"{"pos":[5000.0,5000.0,0.0],"mode":"cut","available":false,"battery":0.0,"fallbacks":9,"task":null,"captured":null,"aborted":null}"#;
            let mut n = 0u32;
            while !stop.load(Ordering::Relaxed) {
                let _ = node_side.send_command(task);
                let _ = node_side.send_command(&wrong.seal(task));
                for _ in 0..50 {
                    // Sequence numbers far ahead of the real link's.
                    same_key.seal(task);
                    same_key_ugv.seal(cut);
                }
                let _ = node_side.send_command(&same_key.seal(task));
                let _ = ugv_side.report_status(&same_key_ugv.seal(cut));
                let _ = node_side.send_goal("site", 900.0, 900.0, ugvlink::Time::default());
                let _ = ugv_side.report_status(cut);
                let _ = ugv_side.report_status(&wrong_ugv.seal(cut));
                n += 1;
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            n
        })
    };
    // Let the stranger's participant be discovered before the run starts.
    std::thread::sleep(std::time::Duration::from_secs(2));
    let b = sim::simulate_with(&cond, &opts(), None, Some(&mut w)).expect("run with a stranger");
    stop.store(true, Ordering::Relaxed);
    assert!(
        attacker.join().expect("attacker") > 10,
        "the stranger published during the run"
    );
    let v = &w.vehicles.traffic;
    assert!(v.refused_samples > 0, "{v:?}");
    assert_eq!(v.lost, 0, "{v:?}");
    same_run(&a, &b);
    assert!(b
        .output
        .agents
        .iter()
        .any(|e| e.what == "ingress" && e.text.contains("ROS 2") && e.text.contains("refused")));
}

/// A report no sensor could send is refused as it is without the wire: a radar plot keeps
/// only range, azimuth and altitude, so a position inside the Earth, encoded and read back,
/// came back as a plausible report and entered the net (an outside review's six lines), and
/// a report missing a field its place needs came back with the codec's default in it.
#[test]
fn a_report_the_engine_refuses_is_refused_on_the_wire_too_not_made_plausible() {
    let spec = scenario::coastal_net().expect("net");
    let b = scenario::builtin("nominal").expect("nominal");
    let line = |at: f64, id: &str, pos: &str| {
        format!(
            r#"{{"at": {at}, "token": {{"label": "RadarTrack", "topics": ["sensor/radar"], "source": "radar/coastal-1", "confidence": 0.72, "t": {at}, "ttl_s": 30, "payload": {{"track_id": "{id}", "altitude_m": 120.0, "speed_mps": 18.0, "pos": {{"$pos": {pos}}}}}}}}}"#
        )
    };
    let bad = [
        "[0.0, 0.0, -6378137.0]",
        "[0.0, 0.0, -200000.0]",
        "[100.0, 100.0, -100000.5]",
    ];
    let mut inputs: Vec<String> = bad
        .iter()
        .enumerate()
        .map(|(i, p)| line(1.0 + i as f64, &format!("trk-{}", 90 + i), p))
        .collect();
    // Reports their places refuse (a missing position, a string where a boolean goes): the
    // codecs filled in the site's origin and a `false`.
    inputs.push(
        r#"{"at": 4.0, "token": {"label": "RadarTrack", "topics": ["sensor/radar"], "source": "radar/coastal-1", "confidence": 0.72, "t": 4.0, "ttl_s": 30, "payload": {"track_id": "trk-95", "altitude_m": 120.0, "speed_mps": 18.0}}}"#.to_string(),
    );
    inputs.push(
        r#"{"at": 4.5, "token": {"label": "RfDetection", "topics": ["sensor/rf"], "source": "rf/passive-1", "confidence": 0.65, "ttl_s": 30, "payload": {"band": "2.4GHz", "signature": "ocusync-like-fhss", "bearing_deg": 20.0, "rssi_dbm": -71.0, "remote_id": "true"}}}"#.to_string(),
    );
    inputs.push(line(5.0, "trk-99", "[800.0, 2400.0, 120.0]"));
    let gate = authority::Gate::new(
        scenario::coastal_registry().expect("registry"),
        scenario::deployment(),
    );
    let (wired, traffic) = wire::run(
        &spec,
        &inputs.join("\n"),
        Config::default(),
        b.faults,
        gate,
        47,
    )
    .expect("on the wire");
    let dropped: Vec<String> = wired
        .record
        .events()
        .iter()
        .filter_map(|e| match &e.body {
            EventBody::TokenDropped { reason, .. } => Some(format!("{reason:?}")),
            _ => None,
        })
        .collect();
    assert_eq!(dropped.len(), bad.len() + 2, "{dropped:?}");
    let count = |what: &str| dropped.iter().filter(|d| d.contains(what)).count();
    assert_eq!(count("NumberOutOfRange"), bad.len(), "{dropped:?}");
    assert_eq!(count("SchemaMismatch"), 2, "{dropped:?}");
    // Only the plausible report crossed the wire, and only it entered the net.
    assert_eq!(traffic.asterix_datagrams, 1);
    let entered = wired
        .record
        .events()
        .iter()
        .filter(|e| matches!(e.body, EventBody::TokenEntered { .. }))
        .count();
    assert_eq!(entered, 1);
}
