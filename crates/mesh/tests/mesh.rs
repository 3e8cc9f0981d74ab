//! The case study across nodes, routing, and windows under clock skew.

use mesh::bus::{Bus, LocalBus};
use mesh::deploy::{Deployment, Happening, Routing};
use tbcspn::{Config, Engine, EventBody, Span, Time};

fn spec() -> netspec::NetSpec {
    scenario::coastal_net().expect("coastal net")
}

fn run(routing: Routing, sectors: usize) -> Deployment<LocalBus> {
    let mut d = Deployment::new(LocalBus::new(), routing, &spec(), sectors, 3).expect("deploys");
    for k in 0..sectors {
        for (_, modality, line) in mesh::scale::burst(k, 0, 10.0) {
            d.sense(k, modality, &line);
            d.pump();
        }
    }
    d
}

#[test]
fn across_sector_and_command_nodes_the_case_study_reaches_its_mission() {
    for routing in [Routing::Hierarchical, Routing::Flat] {
        let d = run(routing, 3);
        let missions: Vec<&Happening> = d
            .happened
            .iter()
            .filter(|h| matches!(h, Happening::Mission { .. }))
            .collect();
        assert_eq!(
            missions.len(),
            3,
            "{routing:?}: one mission per sector's target: {:?}",
            d.happened
        );
        // Each sector's own vehicles got that sector's tasks, and nobody else's.
        for v in &d.vehicles {
            assert_eq!(v.tasks.len(), 1, "{routing:?} {v:?}");
            assert!(v.tasks[0].contains(&format!("trk-{}-0", v.sector)), "{v:?}");
        }
    }
    // The single-process run of the same reports forms the same mission.
    let mut e = Engine::new(spec().build().expect("net"), Config::default());
    let mut produced = Vec::new();
    for (at, _, line) in mesh::scale::burst(0, 0, 10.0) {
        for ev in netspec::parse_inputs(&line).into_iter().flatten() {
            let _ = e.inject(
                Time::from_secs_f64(at).expect("t"),
                ev.token.expect("token"),
            );
        }
    }
    for x in e.take_events() {
        if let EventBody::Fired(f) = x.body {
            produced.extend(f.produced().map(|(_, t)| t.label().to_string()));
        }
    }
    assert!(produced.contains(&"ConfirmedThreat".to_string()));
}

#[test]
fn hierarchical_routing_keeps_sensor_reports_in_their_sector() {
    let h = run(Routing::Hierarchical, 4);
    let f = run(Routing::Flat, 4);
    let (hs, fs) = (h.bus.stats(), f.bus.stats());
    assert_eq!(hs.puts, fs.puts, "the same publications");
    // Hierarchical: each report to its sector, coordination tokens to the command node,
    // each task to its vehicle. Flat: every publication to every node.
    let nodes = 4 + 1 + 4 * 3;
    assert_eq!(fs.messages, fs.puts * nodes as u64);
    assert_eq!(
        hs.messages, hs.puts,
        "exactly one receiver per publication: {hs:?}"
    );
}

/// Sensor times from two gateways whose clocks are each off by up to `skew`: the conservative
/// window never fuses evidence that was in truth out of window; the unmodified one does.
#[test]
fn under_clock_skew_the_conservative_window_never_fuses_out_of_window_evidence() {
    let skew = 0.5;
    let plain = spec();
    let safe = mesh::skew::conservative(&plain, Span::from_secs_f64(skew).expect("span"));
    let (mut plain_bad, mut safe_bad, mut safe_fused) = (0, 0, 0);
    // True offsets of the RF report after the radar's, and each clock's error.
    for true_offset_ds in 0..=70 {
        let true_offset = true_offset_ds as f64 / 10.0;
        for (radar_err, rf_err) in [
            (-skew, skew),
            (skew, -skew),
            (0.0, skew),
            (-skew, 0.0),
            (0.0, 0.0),
        ] {
            for (net, bad) in [(&plain, &mut plain_bad), (&safe, &mut safe_bad)] {
                let mut e = Engine::new(net.build().expect("net"), Config::default());
                let radar_t = 10.0 + radar_err;
                let rf_t = 10.0 + true_offset + rf_err;
                let b = mesh::scale::burst(0, 0, 0.0);
                let mut lines = Vec::new();
                for (stamp, (_, _, line)) in [(radar_t, &b[0]), (rf_t, &b[1])] {
                    let mut d = netspec::parse_inputs(line)
                        .pop()
                        .expect("line")
                        .expect("ok")
                        .token
                        .expect("token");
                    d.t = Time::from_secs_f64(stamp).expect("t");
                    lines.push((stamp, d));
                }
                lines.sort_by(|a, b| a.0.total_cmp(&b.0));
                for (stamp, d) in lines {
                    let _ = e.inject(Time::from_secs_f64(stamp).expect("t"), d);
                }
                let fused = e.take_events().iter().any(|x| matches!(&x.body, EventBody::Fired(f) if &**f.transition() == "t3_candidate_target"));
                // Both tokens live 30 s: the expiry window compares true offsets with 5 s.
                if fused && true_offset > 5.0 {
                    *bad += 1;
                }
                if fused && std::ptr::eq(net, &safe) {
                    safe_fused += 1;
                }
            }
        }
    }
    assert!(
        plain_bad > 0,
        "skew makes the plain window fuse out-of-window evidence"
    );
    assert_eq!(safe_bad, 0, "the conservative window never does");
    assert!(
        safe_fused > 0,
        "and it still fuses what is surely in window"
    );
}

#[test]
fn the_scale_study_measures_a_flat_per_event_cost_for_hierarchical_routing() {
    let spec = spec();
    let mut h = Vec::new();
    let mut f = Vec::new();
    for n in [10, 100, 300] {
        let started = std::time::Instant::now();
        let clock = move || started.elapsed().as_secs_f64();
        let a = mesh::scale::run(&spec, n, Routing::Hierarchical, 1, &clock).expect("runs");
        let b = mesh::scale::run(&spec, n, Routing::Flat, 1, &clock).expect("runs");
        assert_eq!(a.missions, a.sectors, "{a:?}");
        assert_eq!(b.missions, b.sectors, "{b:?}");
        h.push((n as f64, a.messages_per_event));
        f.push((n as f64, b.messages_per_event));
    }
    let (sh, sf) = (mesh::scale::loglog_slope(&h), mesh::scale::loglog_slope(&f));
    assert!(
        sh.abs() < 0.1,
        "hierarchical messages per event do not grow: slope {sh}, {h:?}"
    );
    assert!(
        sf > 0.9,
        "flat messages per event grow with the swarm: slope {sf}, {f:?}"
    );
}

/// A sector cut off from the command node keeps fusing its own sensors; its tasked vehicles
/// fall back when the heartbeats stop; on reconnection its ConfirmedThreat reaches the command
/// node, whose mission reaches the vehicles (issued after their fallback), and nothing is
/// dispatched twice. The other sector is not affected.
#[test]
fn a_cut_off_sector_fuses_alone_its_vehicles_fall_back_and_nothing_is_dispatched_twice() {
    let mut d =
        Deployment::new(LocalBus::new(), Routing::Hierarchical, &spec(), 2, 3).expect("deploys");
    let mut reports: Vec<(f64, usize, &'static str, String)> = Vec::new();
    for (at, m, l) in mesh::scale::burst(1, 0, 10.0) {
        reports.push((at, 1, m, l)); // target A in s1, before the cut
    }
    for (at, m, l) in mesh::scale::burst(1, 1, 30.0) {
        reports.push((at, 1, m, l)); // target B in s1, during the cut
    }
    for (at, m, l) in mesh::scale::burst(0, 0, 30.0) {
        reports.push((at, 0, m, l)); // a target in s0, during the cut
    }
    reports.sort_by(|a, b| a.0.total_cmp(&b.0));
    let missions = |d: &Deployment<LocalBus>| -> Vec<String> {
        d.happened
            .iter()
            .filter_map(|h| match h {
                Happening::Mission { target, .. } => Some(target.clone()),
                _ => None,
            })
            .collect()
    };
    let mut next = 0;
    let mut during_cut = Vec::new();
    for s in 1..=80 {
        let now = s as f64;
        while next < reports.len() && reports[next].0 <= now {
            let (_, k, m, l) = &reports[next];
            d.sense(*k, m, l);
            d.pump();
            next += 1;
        }
        if s == 20 {
            let side = d.side_of(1);
            d.bus.cut(side);
        }
        if s == 60 {
            during_cut = missions(&d);
            d.bus.heal();
        }
        d.tick(now);
    }
    assert!(d.bus.dropped > 0, "the partition dropped traffic");
    // While cut off, only A (before the cut) and s0's target were released.
    assert_eq!(
        during_cut,
        vec!["trk-s1-0".to_string(), "trk-s0-0".to_string()],
        "{:?}",
        d.happened
    );
    // After it, B too, once; every target exactly once.
    let all = missions(&d);
    assert_eq!(all.len(), 3, "{all:?} {:?}", d.happened);
    assert!(all.contains(&"trk-s1-1".to_string()));
    for v in d.vehicles.iter().filter(|v| v.sector == "s1") {
        assert_eq!(
            v.fallbacks, 1,
            "{v:?} fell back once, when the heartbeats stopped"
        );
        assert_eq!(v.tasks.len(), 2, "{v:?}: A, then B after the fallback");
        assert!(
            v.tasks[0].contains("trk-s1-0") && v.tasks[1].contains("trk-s1-1"),
            "{v:?}"
        );
        assert!(v.tasked, "{v:?} is on B");
    }
    for v in d.vehicles.iter().filter(|v| v.sector == "s0") {
        assert_eq!(
            (v.fallbacks, v.tasks.len()),
            (0, 1),
            "{v:?} was never cut off"
        );
    }
    let falls: Vec<f64> = d
        .happened
        .iter()
        .filter_map(|h| match h {
            Happening::Fallback { at, .. } => Some(*at),
            _ => None,
        })
        .collect();
    assert!(
        falls.iter().all(|t| *t > 20.0 && *t <= 25.0),
        "fell back within the link timeout of the cut: {falls:?}"
    );
}

/// Missions released, by target, and which sector's vehicles took each one's tasks.
fn released(d: &Deployment<LocalBus>) -> (Vec<String>, Vec<(String, String)>) {
    let mut missions = Vec::new();
    let mut tasks = Vec::new();
    for h in &d.happened {
        match h {
            Happening::Mission { target, .. } => missions.push(target.clone()),
            Happening::Task {
                vehicle,
                mission_id,
            } => tasks.push((vehicle.clone(), mission_id.clone())),
            _ => {}
        }
    }
    (missions, tasks)
}

/// One site split into three 120° wedges, with a target whose evidence falls on both sides
/// of the s0/s1 boundary: s0's radar tracks it at 117°, s1's RF receiver and EO camera see it.
/// Without forwarding neither sector holds a whole window; with it the target is fused, and
/// released once, by the sector whose wedge holds it (s0), whose vehicles take the tasks. A
/// second target at 125° (inside s1, near the boundary) is seen by s1's sensors alone: s0 is
/// sent its reports and fuses them too, but only s1 forwards it upward.
#[test]
fn a_window_spanning_a_sector_boundary_is_fused_and_released_once_by_its_owner() {
    let map = || mesh::sectors::SectorMap::equal(3, 15.0).expect("map");
    let spanning = mesh::scale::burst_at("trk-edge", 117.0, 10.0);
    let inside_s1 = mesh::scale::burst_at("trk-near", 125.0, 70.0);
    // Who senses what: the radar report of the first by s0; the rest by s1.
    let who = [0usize, 1, 1];
    let feed = |d: &mut Deployment<LocalBus>| {
        for (i, (_, m, l)) in spanning.iter().enumerate() {
            d.sense(who[i], m, l);
            d.pump();
        }
        for (_, m, l) in &inside_s1 {
            d.sense(1, m, l);
            d.pump();
        }
    };
    // Separate sites: nothing crosses, and the spanning target is fused by nobody.
    let mut apart =
        Deployment::new(LocalBus::new(), Routing::Hierarchical, &spec(), 3, 3).expect("deploys");
    feed(&mut apart);
    assert_eq!(released(&apart).0, vec!["trk-near".to_string()]);

    let mut site = Deployment::on_site(LocalBus::new(), Routing::Hierarchical, &spec(), map(), 3)
        .expect("deploys");
    feed(&mut site);
    let (missions, tasks) = released(&site);
    assert_eq!(
        missions,
        vec!["trk-edge".to_string(), "trk-near".to_string()],
        "each target released once: {:?}",
        site.happened
    );
    for (vehicle, mission) in &tasks {
        let owner = if mission.contains("trk-edge") {
            "s0"
        } else {
            "s1"
        };
        assert!(
            vehicle.starts_with(&format!("{owner}-")),
            "{mission} tasked to {vehicle}, not to its owner {owner}"
        );
    }
    assert_eq!(tasks.len(), 6, "three tasks per mission: {tasks:?}");
    // The non-owner fused each target too, and kept it.
    let held = |k: usize| site.sector(k).held.clone();
    assert!(
        held(1).contains(&("ConfirmedThreat".into(), "trk-edge".into())),
        "s1 holds the edge target: {:?}",
        held(1)
    );
    assert!(
        held(0).contains(&("ConfirmedThreat".into(), "trk-near".into())),
        "s0 holds the near one: {:?}",
        held(0)
    );
    // Crossing reports: the edge radar to s1; the edge RF and EO and all three near-s1
    // reports to s0. Nothing went to s2.
    assert_eq!(site.sector(0).borders_sent, 1);
    assert_eq!(site.sector(1).borders_sent, 5);
    assert_eq!(site.sector(2).borders_received, 0);
}

/// On a shared site, a report far from every boundary never leaves its sector: exactly one
/// receiver per sensor report, as without a map.
#[test]
fn reports_far_from_a_boundary_never_cross_sectors() {
    let map = mesh::sectors::SectorMap::equal(3, 15.0).expect("map");
    let mut d = Deployment::on_site(LocalBus::new(), Routing::Hierarchical, &spec(), map, 3)
        .expect("deploys");
    for (k, bearing) in [(0usize, 60.0), (1, 180.0), (2, 300.0)] {
        for (_, m, l) in mesh::scale::burst_at(&format!("trk-mid-{k}"), bearing, 10.0) {
            d.sense(k, m, &l);
            d.pump();
        }
    }
    assert_eq!(released(&d).0.len(), 3, "{:?}", d.happened);
    for k in 0..3 {
        assert_eq!(d.sector(k).borders_sent, 0);
        assert!(d.sector(k).held.is_empty());
    }
    let st = d.bus.stats();
    assert_eq!(st.messages, st.puts, "one receiver per publication: {st:?}");
}

/// Issue 16: the command node used to inject an unsigned Authorisation past any gate for
/// whatever ConfirmedThreat came over the bus. Now a forward is acted on only if its sector's
/// registered relay key sealed that exact line, for that address in this deployment, under
/// the sector's own name, and the standing delegation's decision is checked by the gate
/// against the threat token's own position: an unsealed threat, one sealed by another
/// sector, one altered after sealing, a genuine one copied to another sector's address or
/// from another deployment, and one a (compromised) sector sealed with a position over the
/// harbour are each refused with their reason and release nothing; the genuine one over the
/// sea is released exactly once. The vehicles likewise (outsider findings: a genuine task
/// copied to another sector's vehicle was acted on; one forged heartbeat stopped a vehicle
/// from ever taking a task again).
#[test]
fn a_forged_or_unsealed_confirmed_threat_from_the_bus_is_refused_and_the_genuine_one_released_once()
{
    use mesh::deploy::{Seals, COMMAND_DEPLOYMENT};
    let sectors = vec!["s0".to_string(), "s1".to_string()];
    let keys = mesh::deploy::simulated_command(&sectors);
    let registry = std::sync::Arc::new(keys.registry.clone());
    let mut node = mesh::deploy::CommandNode::new(&spec(), keys).expect("node");
    let threat = |target: &str, e: f64, n: f64| {
        format!(
            "{{\"at\": 20.0, \"token\": {{\"label\": \"ConfirmedThreat\", \"topics\": [\"coord/threat\"], \"source\": \"sector/s0\", \"confidence\": 0.97, \"ttl_s\": 300, \"payload\": {{\"target\": \"{target}\", \"pos\": {{\"$pos\": [{e}, {n}, 120.0]}}}}}}}}"
        )
    };
    let s0 = mesh::deploy::simulated_sector_key("s0");
    let s1 = mesh::deploy::simulated_sector_key("s1");
    let key = "gswarm/s0/coord/ConfirmedThreat";
    let key1 = "gswarm/s1/coord/ConfirmedThreat";
    let seal =
        |k: &authority::Key, at: &str, line: &str| authority::seal(k, COMMAND_DEPLOYMENT, at, line);
    let refused = |h: &[Happening]| -> Vec<&'static str> {
        h.iter()
            .filter_map(|x| match x {
                Happening::Refused { kind, .. } => Some(*kind),
                _ => None,
            })
            .collect()
    };
    let missions = |h: &[Happening]| {
        h.iter()
            .filter(|x| matches!(x, Happening::Mission { .. }))
            .count()
    };
    let sea = threat("trk-sea", 800.0, 2400.0);
    // Unsealed: what any process on the bus could publish.
    let (out, h) = node.on(key, sea.as_bytes());
    assert_eq!(refused(&h), vec!["unsealed"], "{h:?}");
    assert_eq!((missions(&h), out.len()), (0, 0), "{h:?}");
    // s1's key sealing a forward for s0's address, and for its own of a token under s0's name.
    let (_, h) = node.on(key, seal(&s1, key, &sea).as_bytes());
    assert_eq!(refused(&h), vec!["wrong_sender"], "{h:?}");
    let (_, h) = node.on(key1, seal(&s1, key1, &sea).as_bytes());
    assert_eq!(refused(&h), vec!["wrong_sender"], "{h:?}");
    // Sealed by s0, then its position moved after sealing.
    let moved = seal(&s0, key, &sea).replace("2400", "2500");
    let (_, h) = node.on(key, moved.as_bytes());
    assert_eq!(refused(&h), vec!["bad_signature"], "{h:?}");
    // s0's genuine forward copied to s1's address, and one sealed in another deployment.
    let (_, h) = node.on(key1, seal(&s0, key, &sea).as_bytes());
    assert_eq!(refused(&h), vec!["misaddressed"], "{h:?}");
    let elsewhere = authority::seal(&s0, "another/deployment", key, &sea);
    let (_, h) = node.on(key, elsewhere.as_bytes());
    assert_eq!(refused(&h), vec!["misaddressed"], "{h:?}");
    // Sealed by s0 but not an input line: refused and recorded as malformed, not dropped.
    let (out, h) = node.on(key, seal(&s0, key, "{\"at\": 20.0, \"token\": ").as_bytes());
    assert_eq!(refused(&h), vec!["malformed"], "{h:?}");
    assert_eq!((missions(&h), out.len()), (0, 0), "{h:?}");
    // Sealed by s0 with a position over the harbour: the gate refuses the decision.
    let harbour = seal(&s0, key, &threat("trk-forged", 0.0, -300.0));
    let (_, h) = node.on(key, harbour.as_bytes());
    assert!(refused(&h).contains(&"out_of_scope"), "{h:?}");
    assert_eq!(missions(&h), 0, "{h:?}");
    // The genuine forward over the sea: one mission, its three tasks; again: nothing more.
    let genuine = seal(&s0, key, &sea);
    let (out, h) = node.on(key, genuine.as_bytes());
    assert_eq!((missions(&h), refused(&h).len()), (1, 0), "{h:?}");
    let tasks: Vec<&String> = out
        .iter()
        .map(|(k, _)| k)
        .filter(|k| k.ends_with("/task"))
        .collect();
    assert_eq!(tasks.len(), 3, "{out:?}");
    assert!(
        tasks.iter().all(|k| k.starts_with("gswarm/s0/vehicle/s0-")),
        "{tasks:?}"
    );
    let (_, h) = node.on(key, genuine.as_bytes());
    assert_eq!(missions(&h), 0, "{h:?}");

    // The vehicles act only on tasks the command node sealed for them.
    let roles = spec().roles;
    let seals = Seals::simulated(None, registry);
    let vehicle = |sector: &str, name: &str| {
        let mut v = mesh::deploy::VehicleNode::new(sector, name, &roles, seals.clone());
        v.advance_clock(20.0);
        v
    };
    let mut uav1 = vehicle("s0", "uav-1");
    let (task_key, sealed) = out
        .iter()
        .find(|(k, _)| k.as_str() == "gswarm/s0/vehicle/s0-uav-1/task")
        .expect("uav-1's task");
    let line = String::from_utf8_lossy(sealed).to_string();
    let bare: serde_json::Value = serde_json::from_str(&line).expect("sealed json");
    let bare = bare["line"].as_str().expect("line").to_string();
    let relay = mesh::deploy::simulated_command_relay_key();
    let uav2_key = mesh::keys::task("s0", "s0-uav-2");
    let refusal = |v: &mut mesh::deploy::VehicleNode, at: &str, body: &[u8]| match v.on(at, body) {
        Some(Happening::Refused { kind, .. }) => kind,
        other => panic!("not refused: {other:?}"),
    };
    // A forged heartbeat from the far future: refused, and the vehicle still takes tasks.
    let hb = mesh::keys::heartbeat("s0");
    assert_eq!(refusal(&mut uav1, &hb, br#"{"at": 1e10}"#), "unsealed");
    // The task's line unsealed, sealed by a sector's key, or altered: refused, not acted on.
    assert_eq!(refusal(&mut uav1, task_key, bare.as_bytes()), "unsealed");
    assert_eq!(
        refusal(&mut uav1, task_key, seal(&s0, task_key, &bare).as_bytes()),
        "wrong_sender"
    );
    assert_eq!(
        refusal(
            &mut uav1,
            task_key,
            line.replace("intercept", "eo_shadow").as_bytes()
        ),
        "bad_signature"
    );
    assert!(uav1.tasks.is_empty() && !uav1.tasked, "{uav1:?}");
    // uav-1's genuine task copied to uav-2's address, or to s1's uav-1: not theirs.
    let mut uav2 = vehicle("s0", "uav-2");
    assert_eq!(refusal(&mut uav2, &uav2_key, sealed), "misaddressed");
    let mut other = vehicle("s1", "uav-1");
    let other_key = mesh::keys::task("s1", "s1-uav-1");
    assert_eq!(refusal(&mut other, &other_key, sealed), "misaddressed");
    // Sealed by a command node for uav-2's address but naming uav-1: not uav-2's.
    let misnamed = seal(&relay, &uav2_key, &bare);
    assert_eq!(
        refusal(&mut uav2, &uav2_key, misnamed.as_bytes()),
        "wrong_vehicle"
    );
    // And the genuine one: acted on.
    assert!(matches!(
        uav1.on(task_key, sealed),
        Some(Happening::Task { .. })
    ));
}

/// The latency benchmark's passages (issue 22): every target's EO report, and only it, is
/// timed, and each passage carries the same messages: the report, the sealed forward of its
/// ConfirmedThreat, the command node's acknowledgement, a sealed task per vehicle.
#[test]
fn each_passage_of_the_latency_benchmark_releases_its_mission_with_the_same_messages() {
    let ticks = std::cell::Cell::new(0.0);
    let clock = || {
        ticks.set(ticks.get() + 1.0);
        ticks.get()
    };
    let ps = mesh::scale::passages(
        LocalBus::new(),
        &spec(),
        Routing::Hierarchical,
        2,
        5,
        &clock,
    )
    .expect("every target tasks its vehicles");
    assert_eq!(ps.len(), 5, "warm-up targets are not returned");
    // Two clock readings per target, one before and one after its EO report.
    assert!(ps.iter().all(|p| p.latency_s == 1.0), "{ps:?}");
    assert_eq!(ticks.get(), 14.0);
    let first = ps[0];
    assert!(
        first.puts >= 4 && first.messages >= first.puts - 1,
        "{first:?}"
    );
    assert!(
        ps.iter()
            .all(|p| (p.puts, p.messages) == (first.puts, first.messages)),
        "{ps:?}"
    );
}
