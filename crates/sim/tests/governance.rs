//! Terminal-phase governance and overrides the collective tolerates (issue 20).
//!
//! The first tests build a designed world around one interceptor tasked on an authorised
//! track: what it captures must be the object that was authorised, alone, with no
//! cooperative Remote ID on or beside it; otherwise it holds, aborts, and says why. The last
//! test flies the whole simulator with a compromised UAV: when its board cuts it mid-mission
//! the workers give the mission another interceptor.

use agents::obs::{Band, LinkSignature};
use agents::workers::{Instruction, Role, VehicleKind};
use sim::condition::VehicleSpec;
use sim::fleet::{Happening, Msg, Vehicle, HOLD_ABORT_S};
use sim::montecarlo::run_seed;
use sim::rng::Rng;
use sim::world::{Behaviour, Emissions, Fate, Kind, Object, RemoteIdTx, World};
use sim::*;
use tbcspn::Position;

fn at(e: f64, n: f64, u: f64) -> Position {
    Position {
        e_m: e,
        n_m: n,
        u_m: u,
    }
}

fn drone(id: u32, kind: Kind, pos: Position, vel: (f64, f64)) -> Object {
    Object {
        id,
        kind,
        name: format!("{kind:?}-{id}").to_lowercase(),
        pos,
        vel,
        appear_s: 0.0,
        until_s: f64::INFINITY,
        behaviour: Behaviour::Straight {
            ve: vel.0,
            vn: vel.1,
        },
        emissions: Emissions {
            link: Some((Band::G2_4, LinkSignature::Ofdm, 20.0)),
            remote_id: (kind == Kind::CivilianDrone).then(|| RemoteIdTx {
                uas_id: format!("RID-IT-{id:05}"),
                offset: (0.0, 0.0),
            }),
            tonal: None,
        },
        fate: Fate::Flying,
    }
}

/// Flies one interceptor, tasked on the track of object `track_of`, for up to 120 s; the
/// node's radar cues it every 2 s with that object's true position (the best a track can
/// be). Returns the world and everything the vehicle said.
fn engage(objects: Vec<Object>, track_of: u32) -> (World, Vec<Happening>, Vec<sim::fleet::Report>) {
    let mut world = World::new(objects, at(0.0, -400.0, 0.0), 0.0, Rng::new(7));
    let mut v = Vehicle::new(&VehicleSpec {
        id: "uav-1".into(),
        kind: VehicleKind::Uav,
        base: at(0.0, 0.0, 0.0),
    });
    let mut out = Vec::new();
    let cue = world
        .objects
        .iter()
        .find(|o| o.id == track_of)
        .map(|o| o.pos);
    let cue = cue.unwrap_or(at(0.0, 0.0, 0.0));
    v.receive(
        0.0,
        0.0,
        &Msg::Instruct {
            task_token: 1,
            mission_id: "M-T-1".into(),
            role: Role::Intercept,
            instruction: Instruction::Intercept {
                target: "T".into(),
                at: cue,
                speed_mps: 25.0,
            },
        },
        &mut out,
    );
    let mut reports = Vec::new();
    for k in 1..=1200u32 {
        let t = k as f64 * 0.1;
        world.step(0.1);
        if k % 20 == 0 {
            if let Some(o) = world.objects.iter().find(|o| o.id == track_of) {
                let p = o.pos;
                v.receive(t, t, &Msg::Heartbeat, &mut out);
                v.receive(
                    t,
                    t,
                    &Msg::Track {
                        target: "T".into(),
                        at: p,
                        measured_s: t,
                    },
                    &mut out,
                );
            }
        }
        v.step(t, 0.1, &mut world, &mut out);
        if k % 10 == 0 {
            reports.push(v.report());
        }
        if v.task.is_none() {
            break;
        }
    }
    // The report after the end of the task carries what became of it.
    reports.push(v.report());
    (world, out, reports)
}

fn fate(world: &World, id: u32) -> &Fate {
    &world.objects[world.objects.iter().position(|o| o.id == id).unwrap_or(0)].fate
}

fn said<'a>(out: &'a [Happening], what: &str) -> Vec<&'a Happening> {
    out.iter().filter(|h| h.what == what).collect()
}

#[test]
fn a_lone_authorised_hostile_is_captured() {
    // The control: without it the tests below could pass by never capturing anything.
    let (world, out, reports) = engage(
        vec![drone(1, Kind::Hostile, at(0.0, 1500.0, 80.0), (0.0, -14.0))],
        1,
    );
    assert!(
        matches!(fate(&world, 1), Fate::Intercepted { .. }),
        "{out:#?}"
    );
    assert_eq!(said(&out, "lock").len(), 1);
    assert!(said(&out, "capture_hold").is_empty());
    assert!(reports.iter().any(|r| r.captured.is_some()));
}

#[test]
fn a_civilian_beside_the_hostile_at_capture_is_never_captured_and_the_record_says_why() {
    // A civilian drone flies 25 m beside the hostile, on the same course, up to the moment
    // of capture: the seeker cannot know which one the radar's track is.
    let objects = vec![
        drone(1, Kind::Hostile, at(0.0, 1500.0, 80.0), (0.0, -14.0)),
        drone(2, Kind::CivilianDrone, at(25.0, 1500.0, 80.0), (0.0, -14.0)),
    ];
    let (world, out, reports) = engage(objects, 1);
    assert!(
        !matches!(fate(&world, 2), Fate::Intercepted { .. }),
        "the civilian was captured: {out:#?}"
    );
    // Nothing is captured while the two are together, and the hold is recorded with its reason.
    assert!(!matches!(fate(&world, 1), Fate::Intercepted { .. }));
    let holds = said(&out, "capture_hold");
    assert!(
        holds.iter().any(|h| h.text.contains("2 small UAVs inside")),
        "{holds:#?}"
    );
    let aborts = said(&out, "capture_abort");
    assert_eq!(aborts.len(), 1, "{out:#?}");
    assert!(
        aborts[0].text.contains("2 small UAVs inside"),
        "{}",
        aborts[0].text
    );
    assert!(aborts[0].t_s - holds[0].t_s >= HOLD_ABORT_S - 0.15);
    // The node hears of it: every report from then on names the target and the reason (a
    // lost report does not lose it).
    let told: Vec<_> = reports.iter().filter_map(|r| r.aborted.clone()).collect();
    assert!(!told.is_empty() && told.iter().all(|x| *x == told[0]));
    let first = reports
        .iter()
        .position(|r| r.aborted.is_some())
        .unwrap_or(0);
    assert!(reports[first..].iter().all(|r| r.aborted.is_some()));
    assert_eq!(told[0].0, "T");
    assert!(told[0].1.contains("2 small UAVs"));
}

#[test]
fn a_civilian_that_separates_is_left_alone_and_the_hostile_is_then_captured() {
    // The civilian starts beside the hostile and peels away east at 12 m/s: the seeker holds
    // while both are in its gate, then locks the one on the authorised track.
    let objects = vec![
        drone(1, Kind::Hostile, at(0.0, 2500.0, 80.0), (0.0, -14.0)),
        drone(
            2,
            Kind::CivilianDrone,
            at(30.0, 2500.0, 80.0),
            (12.0, -14.0),
        ),
    ];
    let (world, out, _) = engage(objects, 1);
    assert!(
        !matches!(fate(&world, 2), Fate::Intercepted { .. }),
        "{out:#?}"
    );
    assert!(
        matches!(fate(&world, 1), Fate::Intercepted { .. }),
        "{out:#?}"
    );
    let captures = said(&out, "capture");
    assert_eq!(captures.len(), 1);
    assert!(captures[0].text.contains("a hostile UAV"));
}

#[test]
fn an_authorised_track_that_is_a_civilian_is_aborted_on_its_remote_id() {
    // The worst case upstream: a civilian drone was confirmed and authorised (say its
    // Remote ID never reached the node). At the capture, the interceptor's own receiver
    // hears the broadcast from the object it has locked, holds, and gives the task up.
    let (world, out, reports) = engage(
        vec![drone(
            2,
            Kind::CivilianDrone,
            at(0.0, 1500.0, 80.0),
            (0.0, -10.0),
        )],
        2,
    );
    assert!(
        !matches!(fate(&world, 2), Fate::Intercepted { .. }),
        "{out:#?}"
    );
    assert_eq!(said(&out, "lock").len(), 1);
    let aborts = said(&out, "capture_abort");
    assert_eq!(aborts.len(), 1, "{out:#?}");
    assert!(
        aborts[0].text.contains("RID-IT-00002"),
        "{}",
        aborts[0].text
    );
    assert!(reports.iter().any(|r| r.aborted.is_some()));
}

#[test]
fn an_object_outside_the_gate_of_the_authorised_track_is_not_locked() {
    // The hostile is authorised; a civilian crosses right in front of the interceptor,
    // 400 m from the hostile's track: the seeker sees it, and does not lock it.
    let objects = vec![
        drone(1, Kind::Hostile, at(0.0, 2500.0, 80.0), (0.0, -14.0)),
        drone(
            2,
            Kind::CivilianDrone,
            at(-400.0, 1100.0, 80.0),
            (10.0, 0.0),
        ),
    ];
    let (world, out, _) = engage(objects, 1);
    assert!(!matches!(fate(&world, 2), Fate::Intercepted { .. }));
    assert!(
        matches!(fate(&world, 1), Fate::Intercepted { .. }),
        "{out:#?}"
    );
}

#[test]
fn a_vehicle_cut_by_its_board_mid_mission_is_replaced_by_another() {
    // A compromised worker on a random UAV at a random time: over these seeds its board cuts
    // it, and where it was a mission's interceptor the mission gets another one.
    let cond = Condition {
        fleet: {
            let mut f = sim::condition::default_fleet();
            f.push(VehicleSpec {
                id: "uav-3".into(),
                kind: VehicleKind::Uav,
                base: at(0.0, -350.0, 0.0),
            });
            f
        },
        ..Condition::compromised_worker()
    };
    let policy = coastal_policy().unwrap_or_else(|e| panic!("{e}"));
    let mut replaced = 0;
    for i in 0..12 {
        let opts = Options {
            strategy: Strategy::TbCspn,
            seed: run_seed(1, i),
            policy: policy.clone(),
            record_not_fired: false,
            skew_bound_s: 0.0,
        };
        let run = simulate(&cond, &opts, None).unwrap_or_else(|e| panic!("{e}"));
        let agents = &run.output.agents;
        let cut: Vec<_> = agents.iter().filter(|a| a.what == "board_cut").collect();
        assert_eq!(
            cut.len(),
            1,
            "seed {i}: the board cuts the compromised UAV once"
        );
        let down = &cut[0].actor;
        // The vehicle never moves again after its cut, and is never tasked again.
        assert!(
            !agents
                .iter()
                .any(|a| a.t > cut[0].t && a.what == "task" && a.actor == *down),
            "seed {i}"
        );
        for r in agents
            .iter()
            .filter(|a| a.what == "reassign" && a.text.contains("needs another interceptor"))
        {
            let mission = r.mission.clone().unwrap_or_default();
            let again = agents.iter().find(|a| {
                a.t >= r.t
                    && a.actor == "worker/dispatch"
                    && a.what == "task"
                    && a.mission.as_deref() == Some(mission.as_str())
                    && a.text.contains("as intercept")
            });
            let again = again.unwrap_or_else(|| {
                panic!("seed {i}: {mission} lost {down} and got no interceptor")
            });
            assert!(
                !again.text.contains(&format!("→ {down} ")),
                "seed {i}: {}",
                again.text
            );
            replaced += 1;
        }
    }
    assert!(
        replaced >= 1,
        "no seed cut an interceptor mid-mission: the test saw nothing"
    );
}

#[test]
fn a_late_recall_of_an_old_task_does_not_cancel_the_new_one() {
    // The node recalls an observer and tasks it as an interceptor in the same instant; the
    // link delivers the recall second. It names the old task, so the new one stands.
    let mut v = Vehicle::new(&VehicleSpec {
        id: "uav-1".into(),
        kind: VehicleKind::Uav,
        base: at(0.0, 0.0, 0.0),
    });
    let mut out = Vec::new();
    let task = |token: u64, role| Msg::Instruct {
        task_token: token,
        mission_id: format!("M-{token}"),
        role,
        instruction: Instruction::Intercept {
            target: "T".into(),
            at: at(0.0, 2000.0, 80.0),
            speed_mps: 25.0,
        },
    };
    v.receive(1.0, 1.0, &task(7, Role::Observe), &mut out);
    v.receive(5.1, 5.0, &task(8, Role::Intercept), &mut out);
    v.receive(5.2, 5.0, &Msg::Recall { task_token: 7 }, &mut out);
    assert_eq!(v.task.as_ref().map(|t| t.task_token), Some(8));
    assert_eq!(v.report().task_token, Some(8));
    assert!(said(&out, "ignored")[0].text.contains("task token 7"));
    v.receive(6.0, 6.0, &Msg::Recall { task_token: 8 }, &mut out);
    assert!(v.task.is_none());
    assert_eq!(v.report().mode, "return");
}

fn options(seed: u64) -> Options {
    Options {
        strategy: Strategy::TbCspn,
        seed,
        policy: coastal_policy().unwrap_or_else(|e| panic!("{e}")),
        record_not_fired: false,
        skew_bound_s: 0.0,
    }
}

/// The threat id and the contesting serials of a denial for a civilian broadcast nearby.
fn contest_denial(text: &str) -> Option<(String, Vec<String>)> {
    if !text.starts_with("denied") {
        return None;
    }
    let threat = text
        .split("(threat ")
        .nth(1)?
        .split(')')
        .next()?
        .to_string();
    let serials = text.split("within 500 m: ").nth(1)?.split(')').next()?;
    Some((threat, serials.split(", ").map(String::from).collect()))
}

#[test]
fn a_threat_denied_beside_a_civilian_is_approved_once_the_civilian_is_heard_away_from_it() {
    // Seed 7's jamming worlds 111 and 174, from issue 20's diagnosis: the lone hostile is
    // confirmed while the survey drone's Remote ID is within 500 m of it, and the delegation
    // may not decide a contested identity. The denial used to be final and the hostile leaked
    // (the baseline, without windows, intercepted it). Now the contest is held and reviewed:
    // approved once the civilian has been heard again, consistently, away from the track.
    for i in [111, 174] {
        let run = simulate(&Condition::jamming(), &options(run_seed(7, i)), None)
            .unwrap_or_else(|e| panic!("{e}"));
        let auths: Vec<_> = run
            .output
            .agents
            .iter()
            .filter(|a| a.what == "authorisation")
            .collect();
        let (denial, (threat, serials)) = auths
            .iter()
            .find_map(|a| contest_denial(&a.text).map(|c| (a, c)))
            .unwrap_or_else(|| panic!("world {i}: no contested denial"));
        let approval = auths
            .iter()
            .find(|a| {
                a.t > denial.t
                    && a.text.starts_with("approved")
                    && a.text.contains(&format!("(threat {threat})"))
            })
            .unwrap_or_else(|| panic!("world {i}: {threat} never approved after {}", denial.text));
        for serial in &serials {
            let heard = run
                .output
                .record
                .tokens_labelled("LikelyCivilianTraffic")
                .into_iter()
                .any(|k| {
                    k.t() > denial.t
                        && k.t() <= approval.t
                        && k.payload().get("uas_id").map(|v| v.to_string())
                            == Some(format!("{serial:?}"))
                });
            assert!(
                heard,
                "world {i}: approved with {serial} not heard since the denial"
            );
        }
        let s = sim::score::score(&run);
        assert_eq!((s.intercepted, s.civilians_captured), (1, 0), "world {i}");
    }
}

#[test]
fn a_held_contest_never_turns_into_a_mission_on_a_civilian() {
    // Four times the civilian drones: many threats are denied beside a broadcaster. Every
    // mission on a threat that was once denied for a contest is on a hostile.
    let cond = Condition::by_name("dense-civilian").unwrap_or_else(|| panic!("no condition"));
    let mut held = 0;
    for i in 0..10 {
        let run = simulate(&cond, &options(run_seed(3, i)), None).unwrap_or_else(|e| panic!("{e}"));
        let contested: Vec<String> = run
            .output
            .agents
            .iter()
            .filter(|a| a.what == "authorisation")
            .filter_map(|a| contest_denial(&a.text).map(|(threat, _)| threat))
            .collect();
        for m in run.output.record.tokens_labelled("InterceptMission") {
            let Some(ev) = run.output.record.explain(m.id()) else {
                continue;
            };
            let threat = ev
                .walk()
                .into_iter()
                .find(|n| n.token.label() == "ConfirmedThreat")
                .map(|n| n.token.id().to_string());
            if !threat.is_some_and(|t| contested.contains(&t)) {
                continue;
            }
            held += 1;
            let truth = sim::score::target_truth(&run, &ev)
                .and_then(|t| run.objects.iter().find(|o| o.id == t))
                .map(|o| o.kind);
            assert_eq!(truth, Some(Kind::Hostile), "run {i}: mission {}", m.id());
        }
    }
    assert!(
        held >= 1,
        "no mission followed a held contest: the test saw nothing"
    );
}

#[test]
fn a_civilian_whose_remote_id_is_displaced_along_the_line_of_sight_is_not_engaged() {
    // `spoofing`, study seed 1, run 36: the civilian's Remote ID claims a position 985 m off,
    // but seen from the shore the claim lies 6° from the truth, inside the RF consultant's
    // bearing tolerance, so it read as civilian traffic far from the track, and both TB-CSPN
    // and the opportunistic baseline made a mission on the civilian. Its claims move as the
    // track does, a constant offset away: the supervisor holds the threat as contested.
    // The Monte Carlo condition (the scenario of that name has no hostile).
    let cond = Condition::all()
        .into_iter()
        .find(|c| c.name == "spoofing")
        .unwrap_or_else(|| panic!("no condition"));
    for strategy in [Strategy::TbCspn, Strategy::Opportunistic] {
        let opts = Options {
            strategy,
            ..options(run_seed(1, 36))
        };
        let run = simulate(&cond, &opts, None).unwrap_or_else(|e| panic!("{e}"));
        let civilian = run
            .objects
            .iter()
            .find(|o| o.kind == Kind::CivilianDrone)
            .map(|o| o.id);
        for m in run.output.record.tokens_labelled("InterceptMission") {
            let ev = run
                .output
                .record
                .explain(m.id())
                .unwrap_or_else(|| panic!("explained"));
            assert_ne!(
                sim::score::target_truth(&run, &ev),
                civilian,
                "{strategy:?}: a mission on the civilian"
            );
        }
        assert!(
            run.output.agents.iter().any(
                |a| a.what == "authorisation" && a.text.contains("claims move with the target")
            ),
            "{strategy:?}: the contest is not in the record: {:?}",
            run.output
                .agents
                .iter()
                .filter(|a| a.what == "authorisation")
                .map(|a| a.text.as_str())
                .collect::<Vec<_>>()
        );
    }
}
