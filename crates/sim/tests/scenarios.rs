//! The simulator's scenarios end as designed, runs are exactly repeatable, and every mission
//! is authorised and explained down to sensor reports.

use agents::policy::Mode;
use agents::supervisor::{OperatorAnswer, Standing};
use sim::condition::{scenario, COMMS_LOSS_FROM_S};
use sim::score::{score, target_truth};
use sim::world::Kind;
use sim::{coastal_policy, simulate, Options, SimRun, Strategy};
use tbcspn::{Token, Value};

fn opts(seed: u64) -> Options {
    Options {
        strategy: Strategy::TbCspn,
        seed,
        policy: coastal_policy().expect("shipped policy"),
        record_not_fired: false,
        skew_bound_s: 0.0,
    }
}

fn run(name: &str, seed: u64) -> SimRun {
    let cond = scenario(name).expect("scenario");
    simulate(&cond, &opts(seed), None).expect("runs")
}

fn truth_kind(run: &SimRun, id: Option<u32>) -> Option<Kind> {
    id.and_then(|t| run.objects.iter().find(|o| o.id == t))
        .map(|o| o.kind)
}

/// The truths of the observations an interpretation token cites.
fn cited(run: &SimRun, tok: &Token) -> Vec<Option<u32>> {
    match tok.payload().get("obs") {
        Some(Value::List(l)) => l
            .iter()
            .filter_map(|v| match v {
                Value::Int(i) => run.observations.get(*i as usize - 1).map(|o| o.truth),
                _ => None,
            })
            .collect(),
        _ => Vec::new(),
    }
}

fn agent_events<'a>(run: &'a SimRun, what: &str) -> Vec<&'a scenario::AgentEvent> {
    run.output
        .agents
        .iter()
        .filter(|a| a.what == what)
        .collect()
}

#[test]
fn the_same_seed_gives_the_same_run_byte_for_byte() {
    let a = scenario::to_json_lines(&run("sim-nominal", 3).output);
    let b = scenario::to_json_lines(&run("sim-nominal", 3).output);
    assert!(a.len() > 100_000, "a real run: {} bytes", a.len());
    assert!(a == b, "same seed, different bytes");
    let c = scenario::to_json_lines(&run("sim-nominal", 4).output);
    assert!(a != c, "another seed is another world");
}

#[test]
fn spoofed_rf_alone_never_forms_a_mission() {
    for seed in 1..=6 {
        let r = run("spoofing", seed);
        // The spoofers were heard: LikelyDroneLink tokens caused by them entered the net.
        let spoofed = r
            .output
            .record
            .tokens_labelled("LikelyDroneLink")
            .into_iter()
            .filter(|t| {
                cited(&r, t)
                    .iter()
                    .any(|c| truth_kind(&r, *c) == Some(Kind::Spoofer))
            })
            .count();
        assert!(spoofed > 10, "seed {seed}: {spoofed} spoofed links");
        for m in r.output.record.tokens_labelled("InterceptMission") {
            let ev = r.output.record.explain(m.id()).expect("explained");
            let kind = truth_kind(&r, target_truth(&r, &ev));
            assert!(
                !matches!(kind, None | Some(Kind::Spoofer)),
                "seed {seed}: a mission on nothing but RF: {m:?}"
            );
        }
    }
    // The designed world (seed 1): no hostile, no mission, and the forged Remote ID is seen
    // for what it is.
    let r = run("spoofing", 1);
    assert!(r
        .output
        .record
        .tokens_labelled("InterceptMission")
        .is_empty());
    assert!(!r
        .output
        .record
        .tokens_labelled("PossibleSpoofing")
        .is_empty());
}

#[test]
fn jamming_delays_but_does_not_fabricate() {
    let clear = run("sim-nominal", 1);
    let jammed = run("jamming", 1);
    let (c, j) = (score(&clear), score(&jammed));
    assert_eq!(
        (c.intercepted, j.intercepted),
        (1, 1),
        "both worlds end with the hostile caught"
    );
    assert_eq!(j.false_missions, 0);
    assert!(
        j.latencies_s[0] > c.latencies_s[0] + 30.0,
        "jamming: {:?} vs clear {:?}",
        j.latencies_s,
        c.latencies_s
    );
    // While jammed, the RF receiver says so and reports no links.
    let rec = &jammed.output.record;
    assert!(!rec.tokens_labelled("RfJamming").is_empty());
    assert!(rec
        .tokens_labelled("LikelyDroneLink")
        .iter()
        .all(|t| t.t().as_secs_f64() >= 450.0));
    // The candidate behind the mission came from the acoustic buoys.
    let m = rec.tokens_labelled("InterceptMission")[0].id();
    let ev = rec.explain(m).expect("explained");
    assert!(ev
        .inputs()
        .iter()
        .any(|t| t.label() == "PropellerSignature"));
}

#[test]
fn comms_loss_triggers_the_fallback_and_only_new_tasks_resume() {
    let r = run("comms-loss", 1);
    let cut_end = COMMS_LOSS_FROM_S + 60.0;
    let fallbacks = agent_events(&r, "fallback");
    assert!(
        fallbacks.iter().any(|e| e.actor == "uav-1"),
        "the interceptor fell back"
    );
    for f in &fallbacks {
        let t = f.t.as_secs_f64();
        assert!(
            (COMMS_LOSS_FROM_S..COMMS_LOSS_FROM_S + 5.0).contains(&t),
            "fallback at {t}"
        );
        // Between its fallback and the reconnection, the vehicle takes no task.
        let took = r.output.agents.iter().any(|e| {
            e.actor == f.actor && e.what == "task" && (t..cut_end).contains(&e.t.as_secs_f64())
        });
        assert!(!took, "{} took a task while cut off", f.actor);
    }
    assert!(
        agent_events(&r, "return")
            .iter()
            .any(|e| e.actor == "uav-1"),
        "loiter, then return"
    );
    // After the link is back, the mission goes on only through a new task token.
    let redispatch = agent_events(&r, "redispatch");
    assert!(redispatch
        .iter()
        .any(|e| e.text.contains("uav-1") && e.t.as_secs_f64() >= cut_end));
    let resumed = r
        .output
        .agents
        .iter()
        .find(|e| e.actor == "uav-1" && e.what == "task" && e.t.as_secs_f64() >= cut_end)
        .expect("uav-1 resumed");
    let first_task_token = r
        .output
        .agents
        .iter()
        .find(|e| e.actor == "uav-1" && e.what == "task" && e.text.starts_with("intercept"))
        .expect("first intercept task");
    assert_ne!(
        resumed.text, first_task_token.text,
        "a new task token, not the old one"
    );
    assert_eq!(score(&r).intercepted, 1);
}

#[test]
fn the_swarm_keeps_missions_apart() {
    let r = run("swarm", 1);
    let s = score(&r);
    assert!(s.intercepted >= 2 && s.false_missions == 0, "{s:?}");
    let mut targets = Vec::new();
    for m in r.output.record.tokens_labelled("InterceptMission") {
        let ev = r.output.record.explain(m.id()).expect("explained");
        // All the radar evidence of one mission is one object's.
        let radar: Vec<Option<u32>> = ev
            .inputs()
            .iter()
            .filter(|t| t.label() == "PossibleUAV")
            .flat_map(|t| cited(&r, t))
            .collect();
        let main = target_truth(&r, &ev);
        let same = radar.iter().filter(|t| **t == main).count();
        assert!(same * 10 >= radar.len() * 9, "mixed evidence: {radar:?}");
        assert!(!targets.contains(&main), "two missions on one hostile");
        targets.push(main);
    }
    assert!(targets.len() >= 2);
}

#[test]
fn every_mission_is_authorised_and_explained_down_to_sensor_reports() {
    for name in ["sim-nominal", "jamming", "comms-loss", "swarm"] {
        let r = run(name, 1);
        let missions = r.output.record.tokens_labelled("InterceptMission");
        assert!(!missions.is_empty(), "{name}");
        let refused = r
            .output
            .record
            .events()
            .iter()
            .any(|e| matches!(e.body, tbcspn::EventBody::InputRejected { .. }));
        assert!(
            !refused,
            "{name}: the supervisor's own authorisations pass the gate"
        );
        for m in missions {
            let ev = r.output.record.explain(m.id()).expect("explained");
            let inputs = ev.inputs();
            let auth = inputs
                .iter()
                .find(|t| t.label() == "Authorisation")
                .expect("authorised");
            assert_eq!(auth.payload().get("decision"), Some(&Value::str("approve")));
            assert!(
                auth.source().starts_with("delegation:") || auth.source().starts_with("operator:")
            );
            let modalities: std::collections::BTreeSet<&str> = inputs
                .iter()
                .flat_map(|t| match t.payload().get("obs") {
                    Some(Value::List(l)) => l
                        .iter()
                        .filter_map(|v| match v {
                            Value::Int(i) => {
                                r.observations.get(*i as usize - 1).map(|o| o.modality)
                            }
                            _ => None,
                        })
                        .collect::<Vec<_>>(),
                    _ => Vec::new(),
                })
                .collect();
            assert!(
                modalities.contains("radar") && modalities.contains("eo"),
                "{name}: {modalities:?}"
            );
            assert!(
                modalities.contains("rf") || modalities.contains("acoustic"),
                "{name}: {modalities:?}"
            );
        }
    }
}

#[test]
fn a_human_supervisor_decides_and_a_denial_is_recorded() {
    let cond = scenario("sim-nominal").expect("scenario");
    let mut o = opts(1);
    o.policy.supervisor.mode = Mode::Human;
    let mut no = Standing {
        answer: OperatorAnswer {
            approve: false,
            who: "lt.bianchi".into(),
            reason: "hold fire".into(),
        },
    };
    let denied = simulate(&cond, &o, Some(&mut no)).expect("runs");
    assert!(denied
        .output
        .record
        .tokens_labelled("InterceptMission")
        .is_empty());
    let auths = denied.output.record.tokens_labelled("Authorisation");
    assert!(
        !auths.is_empty()
            && auths.iter().all(|a| a.source() == "operator:lt.bianchi"
                && a.payload().get("decision") == Some(&Value::str("deny")))
    );
    assert!(!denied
        .output
        .record
        .tokens_labelled("ConfirmedThreat")
        .is_empty());
    let mut yes = Standing {
        answer: OperatorAnswer {
            approve: true,
            who: "lt.bianchi".into(),
            reason: "confirmed on camera".into(),
        },
    };
    let approved = simulate(&cond, &o, Some(&mut yes)).expect("runs");
    let m = approved.output.record.tokens_labelled("InterceptMission")[0].clone();
    assert_eq!(
        m.payload().get("authorised_by"),
        Some(&Value::str("operator:lt.bianchi"))
    );
    // The operator's 20 s answer delays the mission relative to the threat.
    let threat = approved.output.record.tokens_labelled("ConfirmedThreat")[0]
        .t()
        .as_secs_f64();
    assert!(m.t().as_secs_f64() >= threat + 20.0);
}

#[test]
fn baselines_run_on_the_same_world() {
    let cond = scenario("sim-nominal").expect("scenario");
    for strategy in Strategy::ALL {
        let r = simulate(
            &cond,
            &Options {
                strategy,
                ..opts(1)
            },
            None,
        )
        .expect("runs");
        let names: Vec<&str> = r.objects.iter().map(|o| o.name.as_str()).collect();
        assert_eq!(names.len(), 9, "{strategy:?}");
        assert_eq!(r.strategy, strategy);
    }
    // The opportunistic net really has no windows.
    let spec = Strategy::Opportunistic.spec().expect("net");
    assert!(spec.transitions.iter().all(|t| t.window.is_none()));
    assert!(Strategy::TbCspn
        .spec()
        .expect("net")
        .transitions
        .iter()
        .any(|t| t.window.is_some()));
}

#[test]
fn a_radar_dropout_silences_the_radar_and_rf_alone_forms_nothing() {
    use sim::condition::{Condition, SensorName};
    let cond = Condition::dropout();
    let seed = 2;
    let (_, from, until) = cond.dropouts(seed)[0];
    assert_eq!(cond.dropouts(seed)[0].0, SensorName::Radar);
    let r = simulate(&cond, &opts(seed), None).expect("runs");
    let radar_in_gap = r
        .observations
        .iter()
        .filter(|o| o.modality == "radar" && o.t_s >= from && o.t_s < until)
        .count();
    assert_eq!(radar_in_gap, 0);
    assert!(
        r.observations
            .iter()
            .any(|o| o.modality == "radar" && o.t_s >= until),
        "the radar comes back"
    );
    // RF links kept arriving, yet no candidate formed without a radar track.
    let rec = &r.output.record;
    let links = rec
        .tokens_labelled("LikelyDroneLink")
        .iter()
        .filter(|t| (from..until).contains(&t.t().as_secs_f64()))
        .count();
    assert!(links > 0, "RF still reports during the gap");
    let candidates = rec
        .tokens_labelled("CandidateTarget")
        .iter()
        .filter(|t| t.t().as_secs_f64() >= from + 30.0 && t.t().as_secs_f64() < until)
        .count();
    assert_eq!(
        candidates, 0,
        "no candidate once the last radar evidence has expired"
    );
}

#[test]
fn the_fleet_file_is_validated_and_any_fleet_flies() {
    use sim::condition::{default_fleet, parse_fleet, FLEET};
    assert_eq!(
        parse_fleet("vehicles/fleet.toml", FLEET).expect("valid"),
        default_fleet()
    );
    let bad = "[[vehicle]]\nid = \"uav-1\"\nkind = \"boat\"\nbase = [0, 100]\n[[vehicle]]\nid = \"uav-1\"\nkind = \"ugv\"\nbase = [0, -10]\n";
    let e = parse_fleet("f.toml", bad).expect_err("invalid");
    let text = e.to_string();
    assert!(
        text.contains("f.toml: vehicle[0] (uav-1).kind: \"boat\""),
        "{text}"
    );
    assert!(
        text.contains("vehicle[0] (uav-1).base: [0, 100] is not a base ashore"),
        "{text}"
    );
    assert!(
        text.contains("vehicle[1] (uav-1).id: defined twice"),
        "{text}"
    );
    let e = parse_fleet("f.toml", "[[vehicle]]\nid = \"u\"\nkind = \"uav\"\n")
        .expect_err("missing base");
    assert!(e.to_string().contains("line 1"), "{e}");
    // Four UAVs, no UGV: the swarm flies with what it has.
    let four = (1..=4)
        .map(|i| {
            format!(
                "[[vehicle]]\nid = \"uav-{i}\"\nkind = \"uav\"\nbase = [{}, -300]\n",
                i * 500 - 1250
            )
        })
        .collect::<String>();
    let mut cond = scenario("swarm").expect("scenario");
    cond.fleet = parse_fleet("four.toml", &four).expect("valid");
    let r = simulate(&cond, &opts(1), None).expect("runs");
    let used: std::collections::BTreeSet<&str> = r
        .output
        .agents
        .iter()
        .filter(|a| a.what == "task")
        .map(|a| a.actor.as_str())
        .collect();
    assert!(used.len() >= 3, "more vehicles are used: {used:?}");
    assert!(score(&r).intercepted >= 2);
}

#[test]
fn a_monte_carlo_study_is_a_function_of_its_seed() {
    use sim::condition::Condition;
    use sim::montecarlo::study;
    let policy = coastal_policy().expect("policy");
    let conds = vec![Condition::nominal()];
    let a = study(2, 11, &conds, &policy, 2, &|_, _| {}).expect("runs");
    let b = study(2, 11, &conds, &policy, 1, &|_, _| {}).expect("runs");
    let json = |s: &sim::montecarlo::Summary| serde_json::to_string(s).expect("json");
    assert_eq!(
        json(&a),
        json(&b),
        "the same seed gives the same summary, whatever the threads"
    );
    assert_eq!(a.cells.len(), 3);
    let c = study(2, 12, &conds, &policy, 2, &|_, _| {}).expect("runs");
    assert_ne!(json(&a), json(&c));
}

/// The swarm net refuses a token from outside that would live longer than ten minutes
/// (`ttl_max_s`); what its own consultants, supervisor and workers send lives less, so no
/// scenario loses a token to that bound.
#[test]
fn no_scenario_loses_an_agents_token_to_the_swarm_nets_bound_on_life() {
    for (name, _) in sim::condition::SCENARIOS {
        let r = run(name, 1);
        let refused: Vec<_> = r
            .output
            .record
            .events()
            .iter()
            .filter_map(|e| match &e.body {
                tbcspn::EventBody::TokenDropped {
                    token,
                    reason: tbcspn::DropReason::TtlTooLong { .. },
                } => Some(token.label().to_string()),
                _ => None,
            })
            .collect();
        assert!(
            refused.is_empty(),
            "{name}: {} refused, first {:?}",
            refused.len(),
            &refused[..refused.len().min(5)]
        );
        assert!(r.output.record.events().len() > 100, "{name}: a real run");
    }
    // A forged interpretation that would stand for a year is refused at the door.
    let net = netspec::parse_net("nets/swarm.toml", sim::run::SWARM_NET).expect("net");
    let mut e = tbcspn::Engine::new(net.build().expect("builds"), tbcspn::Config::default());
    let line = r#"{"at": 1.0, "token": {"label": "PossibleUAV", "topics": ["interp/possible-uav"], "source": "radar/forged", "confidence": 0.9, "ttl_s": 31536000, "payload": {"track_id": "f-1", "pos": {"$pos": [1.0, 1.0, 1.0]}, "speed_mps": 10.0, "course_deg": 90.0}}}"#;
    for item in netspec::parse_inputs(line) {
        let now = e.now();
        let _ = netspec::Call::for_input(&item, now, "test").feed(&mut e, "test");
    }
    assert!(
        e.take_events().iter().any(|ev| matches!(
            &ev.body,
            tbcspn::EventBody::TokenDropped {
                reason: tbcspn::DropReason::TtlTooLong { .. },
                ..
            }
        )),
        "a year-long PossibleUAV is refused"
    );
}
