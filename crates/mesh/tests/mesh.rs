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
        let a = mesh::scale::run(&spec, n, Routing::Hierarchical, 1).expect("runs");
        let b = mesh::scale::run(&spec, n, Routing::Flat, 1).expect("runs");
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
