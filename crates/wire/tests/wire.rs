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
    let mut gate = authority::Gate::new(scenario::coastal_registry().expect("registry"));
    let (wired, traffic) = wire::run(&spec, b.inputs, Config::default(), b.faults, &mut gate, 41)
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
    let sent = scenario::dispatched(
        &wired
            .marking
            .iter()
            .flat_map(|(_, ts)| ts.iter())
            .filter(|t| matches!(t.label(), "UAVCommand" | "UGVCommand"))
            .collect::<Vec<_>>(),
    );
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
fn a_compromised_worker_is_contained_on_the_wire_too() {
    let spec = scenario::coastal_net().expect("net");
    let b = scenario::builtin("compromised-worker").expect("scenario");
    let local = scenario::run_with_faults(&spec, b.inputs, Config::default(), b.faults)
        .expect("in process");
    let mut gate = authority::Gate::new(scenario::coastal_registry().expect("registry"));
    let (wired, _) = wire::run(&spec, b.inputs, Config::default(), b.faults, &mut gate, 42)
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

#[test]
fn the_simulators_sensors_on_the_wire_give_the_in_process_outcome() {
    let cond = sim::condition::scenario("sim-nominal").expect("scenario");
    let opts = sim::Options {
        strategy: sim::Strategy::TbCspn,
        seed: 1,
        policy: sim::coastal_policy().expect("policy"),
        record_not_fired: false,
    };
    let local = sim::simulate(&cond, &opts, None).expect("in process");
    let mut w = wire::SensorWire::new().expect("sockets");
    let wired = sim::simulate_with(&cond, &opts, None, Some(&mut w)).expect("on the wire");
    let t = &w.traffic;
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
        (b.hostiles, b.intercepted, b.false_missions),
        (a.hostiles, a.intercepted, a.false_missions),
        "{a:?}\n{b:?}"
    );
    assert_eq!(b.unauthorised_missions, 0);
}
