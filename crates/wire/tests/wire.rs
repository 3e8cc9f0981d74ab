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

fn opts() -> sim::Options {
    sim::Options {
        strategy: sim::Strategy::TbCspn,
        seed: 1,
        policy: sim::coastal_policy().expect("policy"),
        record_not_fired: false,
        skew_bound_s: 0.0,
    }
}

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
