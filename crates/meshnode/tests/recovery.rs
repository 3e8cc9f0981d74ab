//! A whole deployment on the in-process router, stepped on a simulated clock: a gateway, a
//! recording sector, a recording command node and the sector's three vehicles, each the
//! role `gswarm node` runs. Nodes are killed and started again on their stores; the tests
//! check what the operator relies on: no evidence lost, no mission lost or repeated, every
//! task acted on exactly once.

use mesh::bus::{Bus, LocalBus, NodeId};
use mesh::deploy::{simulated_command, simulated_vehicle_key, vehicle_id, COMMAND_DEPLOYMENT};
use meshnode::{Config, Files, Running, Said, Start};
use std::path::PathBuf;

const GATEWAY: NodeId = 0;
const SECTOR: NodeId = 1;
const COMMAND: NodeId = 2;
/// The coastal net's fleet, in slot order, on node ids 3, 4, 5.
const FLEET: [&str; 3] = ["uav-1", "uav-2", "ugv-1"];

struct Site {
    dir: PathBuf,
    bus: LocalBus,
    net: netspec::NetSpec,
    registry: (String, authority::Registry),
    nodes: Vec<Option<Running>>,
    /// Whether the sector records its deliveries.
    sector_db: bool,
    /// Whether the vehicles record the tasks they take.
    vehicle_db: bool,
    /// Whether the vehicles keep checkpoints of their stores.
    vehicle_checkpoints: bool,
    said: Vec<(NodeId, f64, Said)>,
    now_s: f64,
}

impl Site {
    fn new(name: &str) -> Site {
        // The simulated command node's keys, with the vehicles' relay keys registered too:
        // the recording command node accepts only their sealed acknowledgements.
        let mut registry = simulated_command(&["s0".to_string()]).registry;
        let until = mesh::deploy::COMMAND_EPOCH.plus_secs(1.0e9);
        for v in FLEET {
            let id = vehicle_id("s0", v);
            let mut r = simulated_vehicle_key(&id).registration(
                &[],
                None,
                mesh::deploy::COMMAND_EPOCH,
                until,
            );
            r.relay = true;
            registry.keys.push(r);
        }
        let text = registry.to_toml();
        let registry = authority::Registry::parse("registry.toml", &text).expect("the registry");
        Site {
            dir: testkit::scratch("meshnode", name),
            bus: LocalBus::new(),
            net: scenario::coastal_net().expect("the coastal net"),
            registry: (text, registry),
            nodes: (0..6).map(|_| None).collect(),
            sector_db: true,
            vehicle_db: false,
            vehicle_checkpoints: false,
            said: Vec::new(),
            now_s: 0.0,
        }
    }

    fn config(&self, id: NodeId) -> String {
        // The seals are bound to the simulated command deployment (its delegation is signed
        // for it), counted from its epoch.
        let sealing = format!(
            "deployment = \"{COMMAND_DEPLOYMENT}\"\nepoch = \"{}\"\n",
            mesh::deploy::COMMAND_EPOCH
        );
        match id {
            GATEWAY => "role = \"gateway\"\nsector = \"s0\"\nstart_s = 3\n".into(),
            SECTOR if self.sector_db => format!(
                "role = \"sector\"\nsector = \"s0\"\ndb = \"{}\"\n{sealing}",
                self.dir.join("sector.db").display()
            ),
            SECTOR => format!("role = \"sector\"\nsector = \"s0\"\n{sealing}"),
            COMMAND => format!(
                "role = \"command\"\nsectors = [\"s0\"]\ndb = \"{}\"\n{sealing}",
                self.dir.join("command.db").display()
            ),
            v if self.vehicle_db => format!(
                "role = \"vehicle\"\nsector = \"s0\"\nslot = {}\ndb = \"{}\"\n{}{sealing}",
                v - 3,
                self.dir.join(format!("vehicle-{v}.db")).display(),
                if self.vehicle_checkpoints {
                    format!(
                        "checkpoints = \"{}\"\n",
                        self.dir.join(format!("vehicle-{v}.heads")).display()
                    )
                } else {
                    String::new()
                }
            ),
            v => format!(
                "role = \"vehicle\"\nsector = \"s0\"\nslot = {}\n{sealing}",
                v - 3
            ),
        }
    }

    /// Starts node `id` (again, on its store if it has one). What was published to it while
    /// it was down is gone, as it is for a process the middleware saw disconnect.
    fn start(&mut self, id: NodeId) {
        self.try_start(id).expect("the node starts");
    }

    fn try_start(&mut self, id: NodeId) -> Result<(), meshnode::RoleError> {
        self.bus.take(id);
        let text = self.config(id);
        let config = Config::parse(&text).expect("a configuration");
        let keys = simulated_command(&["s0".to_string()]);
        let files = Files {
            key: (id == COMMAND).then_some(keys.automaton),
            relay_key: (id == COMMAND).then_some(keys.relay),
            registry: (id != GATEWAY).then(|| self.registry.clone()),
            delegation: (id == COMMAND).then_some(keys.delegation),
        };
        let start = Start {
            config: &config,
            config_text: &text,
            files,
            net: &self.net,
            default_epoch: mesh::deploy::COMMAND_EPOCH,
            id,
        };
        let (role, said) = Running::start(start, &mut self.bus)?;
        let now = self.now_s;
        self.said.extend(said.into_iter().map(|s| (id, now, s)));
        self.nodes[id] = Some(role);
        Ok(())
    }

    /// The process dies: whatever it had not committed is gone, and so is what its
    /// deliveries had not yet handed on.
    fn kill(&mut self, id: NodeId) {
        self.nodes[id] = None;
    }

    fn start_all(&mut self) {
        for id in 0..self.nodes.len() {
            self.start(id);
        }
    }

    /// Every live node stepped once a round (0.1 s) until `until_s`, in id order.
    fn run_until(&mut self, until_s: f64) {
        self.run_nodes_until(until_s, 0..self.nodes.len(), |_| false);
    }

    /// Only `ids` stepped, until `until_s` or until `stop` holds of what was said.
    fn run_nodes_until(
        &mut self,
        until_s: f64,
        ids: std::ops::Range<NodeId>,
        stop: impl Fn(&Site) -> bool,
    ) {
        while self.now_s < until_s && !stop(self) {
            self.now_s += 0.1;
            for id in ids.clone() {
                if let Some(role) = self.nodes[id].as_mut() {
                    let said = role.step(&mut self.bus, self.now_s).expect("a step");
                    self.said
                        .extend(said.into_iter().map(|s| (id, self.now_s, s)));
                }
            }
        }
    }

    fn released(&self) -> Vec<String> {
        self.said
            .iter()
            .filter_map(|(_, _, s)| match s {
                Said::Released { released, .. } => Some(released.clone()),
                _ => None,
            })
            .collect()
    }

    /// The tasks the vehicles acted on: vehicle and mission.
    fn acted(&self) -> Vec<(String, String)> {
        self.said
            .iter()
            .filter_map(|(_, _, s)| match s {
                Said::VehicleTask { vehicle, task } => Some((vehicle.clone(), task.clone())),
                _ => None,
            })
            .collect()
    }

    fn recording(&self) -> &meshnode::RecordingCommand {
        match &self.nodes[COMMAND] {
            Some(Running::Recording(c)) => c,
            other => panic!("the command node is not recording: {other:?}"),
        }
    }
}

#[test]
fn a_command_node_killed_before_its_tasks_arrive_sends_them_again_from_its_store() {
    let mut site = Site::new("command");
    site.start_all();
    site.run_until(10.5);
    assert!(
        site.released().is_empty(),
        "no mission before the EO report"
    );
    // The EO report at 11 s completes the threat: the gateway, the sector and the command
    // node run until the command node releases the mission and hands its tasks to the bus.
    site.run_nodes_until(20.0, GATEWAY..COMMAND + 1, |s| !s.released().is_empty());
    let released = site.released();
    assert_eq!(released.len(), 1, "one mission: {:?}", site.said);
    // Then the process dies with the tasks still in its middleware's queue: none reaches
    // a vehicle.
    for v in 0..FLEET.len() {
        site.bus.take(COMMAND + 1 + v);
    }
    assert!(site.acted().is_empty(), "no task reached a vehicle");
    site.kill(COMMAND);
    site.start(COMMAND);
    let resumed = site.said.iter().rev().find_map(|(id, _, s)| match (id, s) {
        (
            &COMMAND,
            Said::Resumed {
                recovered_inputs, ..
            },
        ) => Some(*recovered_inputs),
        _ => None,
    });
    assert!(
        resumed.is_some_and(|n| n >= 2),
        "the restarted node read the threat and its authorisation back: {resumed:?}"
    );
    site.run_until(20.0);
    // Exactly once across both lives: the mission is not released again, and every one of
    // its tasks is acted on by its vehicle once.
    assert_eq!(site.released(), released);
    let tasks = site.recording().node().tasks_of(&released[0]);
    let acted = site.acted();
    assert!(!tasks.is_empty());
    assert_eq!(acted.len(), tasks.len(), "{acted:?}");
    assert!(acted.iter().all(|(_, m)| *m == released[0]), "{acted:?}");
    let vehicles: std::collections::BTreeSet<_> = acted.iter().map(|(v, _)| v).collect();
    assert_eq!(
        vehicles.len(),
        acted.len(),
        "one task per vehicle: {acted:?}"
    );
    assert_eq!(site.recording().unacked(), 0, "every task acknowledged");
}

#[test]
fn a_sector_node_killed_between_reports_keeps_its_evidence_only_with_its_store() {
    for with_store in [true, false] {
        let mut site = Site::new(if with_store { "sector" } else { "sector-nodb" });
        site.sector_db = with_store;
        site.start_all();
        // The radar (3 s) and RF (4.5 s) reports have reached the sector; it dies, and
        // comes back before the EO report (11 s).
        site.run_until(5.0);
        site.kill(SECTOR);
        site.run_until(6.0);
        site.start(SECTOR);
        let recovered = site.said.iter().rev().find_map(|(id, _, s)| match (id, s) {
            (&SECTOR, Said::Recovered { recovered_inputs }) => Some(*recovered_inputs),
            _ => None,
        });
        site.run_until(20.0);
        if with_store {
            assert!(recovered.is_some_and(|n| n >= 2), "{recovered:?}");
            assert_eq!(site.released().len(), 1, "{:?}", site.said);
            assert!(!site.acted().is_empty());
        } else {
            // The control: without its store the sector forgot the radar and RF reports,
            // and the EO report alone is not a threat.
            assert_eq!(recovered, None);
            assert!(site.released().is_empty(), "{:?}", site.released());
        }
    }
}

/// What a hostile process on the bus does with a vehicle's task: it listens on the task's
/// key, keeps the genuine sealed copy, and publishes it again once the vehicle has restarted.
/// With its store the vehicle holds the mission it flew and does not fly it again; without
/// one (the control) it flies it twice.
#[test]
fn a_vehicle_restarted_on_its_store_does_not_fly_a_replayed_task_again() {
    const SPY: NodeId = 6;
    let uav = vehicle_id("s0", FLEET[0]);
    let task_key = mesh::keys::task("s0", &uav);
    for with_store in [true, false] {
        let mut site = Site::new(if with_store {
            "vehicle"
        } else {
            "vehicle-nodb"
        });
        site.vehicle_db = with_store;
        site.bus.subscribe(SPY, &task_key);
        site.start_all();
        site.run_until(20.0);
        let flown = |site: &Site| site.acted().iter().filter(|(v, _)| *v == uav).count();
        assert_eq!(flown(&site), 1, "{:?}", site.said);
        let captured = site.bus.take(SPY);
        assert!(!captured.is_empty(), "the spy heard the task");
        // The vehicle's process dies and starts again; the spy replays what it kept.
        site.kill(3);
        site.run_until(21.0);
        site.start(3);
        let recovered = site.said.iter().rev().find_map(|(id, _, s)| match (id, s) {
            (&3, Said::VehicleRecovered { missions_held, .. }) => Some(*missions_held),
            _ => None,
        });
        for (key, payload) in &captured {
            site.bus.put(key, payload);
        }
        site.run_until(25.0);
        if with_store {
            assert_eq!(recovered, Some(1));
            assert_eq!(
                flown(&site),
                1,
                "flown once across both lives: {:?}",
                site.acted()
            );
            let ignored = site.said.iter().any(|(id, _, s)| {
                *id == 3 && matches!(s, Said::VehicleIgnored { ignored, .. } if *ignored == site.released()[0])
            });
            assert!(ignored, "the replay is acknowledged as a duplicate");
            // The store holds the task with the command node's seal on it.
            let db = site.dir.join("vehicle-3.db");
            let (_, _, entries) =
                store::read_verified_entries_patiently(&db, &store::Anchors::default())
                    .expect("the vehicle's store verifies");
            let taken: Vec<_> = entries
                .iter()
                .filter(|e| e.kind == meshnode::TASK_TAKEN)
                .collect();
            assert_eq!(taken.len(), 1, "{entries:?}");
            assert!(
                taken[0].body.contains("gswarm-seal/v2"),
                "{}",
                taken[0].body
            );
        } else {
            assert_eq!(recovered, None);
            assert_eq!(flown(&site), 2, "the control flies the replay again");
        }
    }
}

/// The command node's store keeps each forward it decided on as the sector sealed it, so an
/// auditor with the registry checks who sent it from the store alone.
#[test]
fn a_command_store_keeps_the_sectors_seal_on_what_it_decided_on() {
    let mut site = Site::new("sealed");
    site.start_all();
    site.run_until(20.0);
    assert_eq!(site.released().len(), 1, "{:?}", site.said);
    site.kill(COMMAND);
    let db = site.dir.join("command.db");
    let (_, _, entries) = store::read_verified_entries_patiently(&db, &store::Anchors::default())
        .expect("the command store verifies");
    let sealed: Vec<serde_json::Value> = entries
        .iter()
        .filter(|e| e.kind == node::kind::SEALED)
        .map(|e| serde_json::from_str(&e.body).expect("json"))
        .collect();
    // Sent every second until acknowledged, recorded once.
    assert_eq!(sealed.len(), 1, "{sealed:?}");
    let s = &sealed[0];
    let at = mesh::deploy::COMMAND_EPOCH.plus_secs(20.0);
    let key = s["key"].as_str().expect("its key");
    let opened = site
        .registry
        .1
        .unseal(
            s["sealed"].as_str().expect("its text"),
            at,
            COMMAND_DEPLOYMENT,
            key,
        )
        .expect("the stored seal verifies against the registry");
    assert_eq!(opened.holder, "sector/s0");
    assert_eq!(s["from"], "sector/s0");
    assert!(opened.line.contains("ConfirmedThreat"), "{}", opened.line);
    // Altered in the record, it no longer opens (and the chain would refuse it first).
    let forged = s["sealed"]
        .as_str()
        .unwrap_or_default()
        .replace("trk-s0-0", "trk-evil");
    assert!(site
        .registry
        .1
        .unseal(&forged, at, COMMAND_DEPLOYMENT, key)
        .is_err());
    // `explain` shows it under the mission, opened again against the recorded registry; an
    // auditor whose registry does not hold the sector's key sees that it does not open, and
    // the explanation counts it as unverified.
    let replayed = node::replay_entries(&entries).expect("the store replays");
    let mission = &site.released()[0];
    let x = node::explain::explain(&replayed, &entries, mission, None).expect("explained");
    assert_eq!(x.seals.len(), 1);
    assert_eq!(x.seals[0].opened.as_deref(), Ok("sector/s0"));
    assert!(
        x.render().contains("opens as sector/s0's"),
        "{}",
        x.render()
    );
    // Opened at the command node's own clock when it arrived, not at its engine's 0.
    assert!(x.seals[0].opened_at_s > 0.0, "{:?}", x.seals[0]);
    assert_eq!(x.unverified(), 0);
    let mut stranger = site.registry.1.clone();
    stranger.keys.retain(|k| k.holder != "sector/s0");
    let y =
        node::explain::explain(&replayed, &entries, mission, Some(&stranger)).expect("explained");
    assert!(y.seals[0].opened.is_err(), "{:?}", y.seals);
    assert!(y.render().contains("DOES NOT OPEN"), "{}", y.render());
    assert!(y.unverified() >= 1);
}

/// A forger with write access rolls a vehicle's store back to a copy made before its task
/// (a deleted WAL does the same after a kill), then replays the task. With checkpoints kept
/// elsewhere the rolled-back store is refused at the start; without them (the control) the
/// vehicle starts holding nothing and flies the replay again.
#[test]
fn a_vehicle_store_rolled_back_is_refused_against_its_checkpoints() {
    const SPY: NodeId = 6;
    let uav = vehicle_id("s0", FLEET[0]);
    for with_checkpoints in [true, false] {
        let mut site = Site::new(if with_checkpoints {
            "vehicle-heads"
        } else {
            "vehicle-noheads"
        });
        site.vehicle_db = true;
        site.vehicle_checkpoints = with_checkpoints;
        site.bus.subscribe(SPY, &mesh::keys::task("s0", &uav));
        site.start_all();
        site.run_until(2.0);
        let early = site.dir.join("early.db");
        store::copy(&site.dir.join("vehicle-3.db"), &early).expect("a copy");
        std::fs::copy(
            site.dir.join("vehicle-3.db.key"),
            site.dir.join("early.db.key"),
        )
        .expect("its key");
        site.run_until(20.0);
        let captured = site.bus.take(SPY);
        assert!(!captured.is_empty());
        site.kill(3);
        for end in ["", "-wal", "-shm"] {
            let _ = std::fs::remove_file(site.dir.join(format!("vehicle-3.db{end}")));
        }
        copy_store(&site.dir, "early.db", "vehicle-3.db");
        let started = site.try_start(3);
        for (key, payload) in &captured {
            site.bus.put(key, payload);
        }
        site.run_until(25.0);
        let flown = site.acted().iter().filter(|(v, _)| *v == uav).count();
        if with_checkpoints {
            match started {
                Err(meshnode::RoleError::Store(why)) => {
                    assert!(why.contains("rolled back"), "{why}")
                }
                other => panic!("a rolled-back store was resumed: {other:?}"),
            }
            assert_eq!(flown, 1);
        } else {
            assert!(started.is_ok());
            assert_eq!(flown, 2, "the control flies the replay again");
        }
    }
}

/// `explain` follows a mission into its vehicles' own stores: each task they took, with the
/// command node's seal on it opened again; against a registry without the command node's
/// relay key the seal does not open, and the explanation counts it.
#[test]
fn a_mission_is_explained_into_the_stores_of_the_vehicles_that_took_it() {
    let mut site = Site::new("vehicle-explain");
    site.vehicle_db = true;
    site.start_all();
    site.run_until(20.0);
    let mission = site.released()[0].clone();
    for id in [COMMAND, 3, 4, 5] {
        site.kill(id);
    }
    let read = |name: &str| {
        store::read_verified_entries_patiently(&site.dir.join(name), &store::Anchors::default())
            .expect("verifies")
            .2
    };
    let command = read("command.db");
    let replayed = node::replay_entries(&command).expect("the store replays");
    let explain = |trusted: Option<&authority::Registry>| {
        let mut x =
            node::explain::explain(&replayed, &command, &mission, trusted).expect("explained");
        for v in 3..6 {
            assert_eq!(
                x.follow_vehicle(&replayed, trusted, &read(&format!("vehicle-{v}.db"))),
                Ok(1)
            );
        }
        x
    };
    let x = explain(None);
    let vehicles: Vec<_> = x.taken.iter().map(|t| t.vehicle.clone()).collect();
    let fleet: Vec<_> = FLEET.iter().map(|v| vehicle_id("s0", v)).collect();
    assert_eq!(vehicles, fleet);
    assert!(
        x.taken
            .iter()
            .all(|t| t.opened.as_deref() == Ok("node/command")),
        "{:?}",
        x.taken
    );
    assert!(
        x.render()
            .contains("took its task on gswarm/s0/vehicle/s0-uav-1/task: sealed by node/command, taken under its own seal"),
        "{}",
        x.render()
    );
    assert_eq!(x.unverified(), 0);
    let mut stranger = site.registry.1.clone();
    stranger.keys.retain(|k| k.holder != "node/command");
    let y = explain(Some(&stranger));
    assert!(y.taken.iter().all(|t| t.opened.is_err()));
    assert!(y.render().contains("DOES NOT HOLD"), "{}", y.render());
    assert!(y.unverified() >= 3);
    // A store someone else made for s0-uav-2 and fed its genuine sealed task off the bus:
    // the command node's seal opens, but the vehicle's own seal on taking it is not there, or
    // is another vehicle's (found by outside testing: the forged store read as uav-2's take).
    let genuine = read("vehicle-4.db");
    let other = read("vehicle-3.db");
    let taken = |es: &[store::Entry]| -> serde_json::Value {
        let e = es
            .iter()
            .find(|e| e.kind == node::kind::TASK_TAKEN)
            .expect("a take");
        serde_json::from_str(&e.body).expect("json")
    };
    let mut without = taken(&genuine);
    without.as_object_mut().expect("an object").remove("took");
    let mut borrowed = taken(&genuine);
    borrowed["took"] = taken(&other)["took"].clone();
    let config = genuine
        .iter()
        .find(|e| e.kind == node::kind::VEHICLE)
        .expect("its id");
    for (what, body) in [("without", without), ("borrowed", borrowed)] {
        let forged = site.dir.join(format!("forged-{what}.db"));
        let mut st = store::Store::create(&forged).expect("a store of the forger's own");
        st.append([
            (node::kind::VEHICLE, 0, config.body.clone()),
            (node::kind::TASK_TAKEN, 0, body.to_string()),
        ])
        .expect("written");
        drop(st);
        let mut z = node::explain::explain(&replayed, &command, &mission, None).expect("explained");
        assert_eq!(
            z.follow_vehicle(&replayed, None, &read(&format!("forged-{what}.db"))),
            Ok(1)
        );
        assert!(z.taken[0].opened.is_err(), "{what}: {:?}", z.taken);
        assert!(z.unverified() >= 1, "{what}");
    }
    // Not a vehicle's store, or one vehicle's store twice: refused, not passed over.
    let mut w = node::explain::explain(&replayed, &command, &mission, None).expect("explained");
    assert!(w.follow_vehicle(&replayed, None, &command).is_err());
    assert_eq!(w.follow_vehicle(&replayed, None, &genuine), Ok(1));
    assert!(w.follow_vehicle(&replayed, None, &genuine).is_err());
}

/// A second writer of a vehicle's record: its store, WAL and key moved aside while it runs
/// (it keeps its open files and their locks) and copies put at their paths, then the vehicle
/// started again beside the first. The copies are the genuine current state, so every
/// anchor agrees; only the checkpoint file, out of the forger's reach, names the record. It
/// is held locked by the running vehicle, and the twin is refused before it subscribes to
/// anything; without checkpoints (the control) the twin starts.
#[test]
fn a_second_writer_of_a_vehicles_record_is_refused_by_its_checkpoint_file() {
    for with_checkpoints in [true, false] {
        let mut site = Site::new(if with_checkpoints {
            "vehicle-twin"
        } else {
            "vehicle-twin-noheads"
        });
        site.vehicle_db = true;
        site.vehicle_checkpoints = with_checkpoints;
        site.start_all();
        site.run_until(2.0);
        let aside = site.dir.join("aside");
        std::fs::create_dir_all(&aside).expect("a directory");
        for end in [".db", ".db-wal", ".db-shm", ".db.key"] {
            let name = format!("vehicle-3{end}");
            if site.dir.join(&name).exists() {
                std::fs::rename(site.dir.join(&name), aside.join(&name)).expect("moved aside");
                std::fs::copy(aside.join(&name), site.dir.join(&name)).expect("copied back");
            }
        }
        let text = site.config(3);
        let config = Config::parse(&text).expect("a configuration");
        let start = Start {
            config: &config,
            config_text: &text,
            files: Files {
                registry: Some(site.registry.clone()),
                ..Files::default()
            },
            net: &site.net,
            default_epoch: mesh::deploy::COMMAND_EPOCH,
            id: 7,
        };
        let twin = Running::start(start, &mut site.bus);
        if with_checkpoints {
            match twin {
                Err(meshnode::RoleError::Store(why)) => {
                    assert!(why.contains("kept by another process"), "{why}")
                }
                other => panic!("a second writer of the record started: {other:?}"),
            }
        } else {
            assert!(twin.is_ok(), "the control's twin starts: {twin:?}");
        }
    }
}

/// A vehicle's store is its own: another vehicle's is refused at the start.
#[test]
fn a_vehicle_refuses_another_vehicles_store() {
    let mut site = Site::new("vehicle-swap");
    site.vehicle_db = true;
    site.start_all();
    site.run_until(2.0);
    site.kill(3);
    site.kill(4);
    copy_store(&site.dir, "vehicle-4.db", "vehicle-3.db");
    match site.try_start(3) {
        Err(meshnode::RoleError::Config(why)) => {
            assert!(
                why.contains("s0-uav-2") && why.contains("s0-uav-1"),
                "{why}"
            )
        }
        other => panic!("another vehicle's store was taken: {other:?}"),
    }
}

/// The sector's store files, copied aside or back.
fn copy_store(from_dir: &std::path::Path, from: &str, to: &str) {
    for e in std::fs::read_dir(from_dir).expect("dir").flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if let Some(rest) = name.strip_prefix(from) {
            std::fs::copy(e.path(), from_dir.join(format!("{to}{rest}"))).expect("copy");
        }
    }
}

#[test]
fn a_sector_store_edited_deleted_or_rechained_is_refused_not_replayed() {
    let mut site = Site::new("tampered");
    site.start_all();
    site.run_until(5.0);
    site.kill(SECTOR);
    let dir = site.dir.clone();
    let db = dir.join("sector.db");
    copy_store(&dir, "sector.db", "pristine.db");
    // The radar report, entry 2 (entry 1 is the configuration): a hostile process with write
    // access to the file renames its track, deletes it, or renames it and recomputes the chain
    // (it has no key to sign the head with).
    let radar = store::forgery::entries(&db)
        .expect("entries")
        .into_iter()
        .find(|e| e.body.contains("RadarTrack"))
        .expect("the radar report is stored");
    type Tamper = Box<dyn Fn(&std::path::Path, u64)>;
    let tampers: Vec<(&str, Tamper)> = vec![
        (
            "edited",
            Box::new(|db, seq| {
                let body = store::forgery::entries(db)
                    .expect("entries")
                    .into_iter()
                    .find(|e| e.seq == seq)
                    .expect("entry")
                    .body;
                store::forgery::set_body(db, seq, &body.replace("trk-s0-0", "trk-evil"))
                    .expect("set");
            }),
        ),
        (
            "deleted",
            Box::new(|db, seq| store::forgery::delete(db, seq).expect("delete")),
        ),
        (
            "rechained",
            Box::new(|db, seq| {
                store::forgery::edit_and_rechain(db, seq, |b| b.replace("trk-s0-0", "trk-evil"))
                    .expect("rechain")
            }),
        ),
    ];
    for (what, tamper) in &tampers {
        copy_store(&dir, "pristine.db", "sector.db");
        tamper(&db, radar.seq);
        match site.try_start(SECTOR) {
            Err(meshnode::RoleError::Store(why)) => {
                assert!(why.contains("does not verify"), "{what}: {why}")
            }
            other => panic!("a store {what} was accepted: {other:?}"),
        }
        // Nor does the record rebuilt from it for `explain --sector`.
        let rebuilt = meshnode::sector_record(&db, &site.net, |_| Ok(Files::default()));
        assert!(
            matches!(rebuilt, Err(meshnode::RoleError::Store(_))),
            "{what}: {rebuilt:?}"
        );
    }
    // The control: the untouched store starts, and replays what it holds.
    copy_store(&dir, "pristine.db", "sector.db");
    site.start(SECTOR);
    assert!(matches!(
        site.said.last(),
        Some((SECTOR, _, Said::Recovered { recovered_inputs })) if *recovered_inputs >= 2
    ));
}

#[test]
fn a_configuration_a_node_cannot_run_is_refused_naming_the_field() {
    let cases = [
        (
            "role = \"gateway\"\nsector = \"s0\"\nstart_s = nan",
            "start_s",
        ),
        (
            "role = \"gateway\"\nsector = \"s0\"\nclock_s = inf",
            "clock_s",
        ),
        // Finite, but past the calendar: a vehicle so configured panicked printing the time
        // it refused a seal at (found by outside testing).
        (
            "role = \"vehicle\"\nsector = \"s0\"\nclock_s = 1.7e308",
            "clock_s",
        ),
        (
            "role = \"vehicle\"\nsector = \"s0\"\nclock_s = -3e9",
            "clock_s",
        ),
        ("role = \"sector\"\nsector = \"s0\"\nrun_s = nan", "run_s"),
        ("role = \"sector\"\nsector = \"s0\"\nrun_s = -5", "run_s"),
        (
            "role = \"sector\"\nsector = \"s0\"\nskew_bound_s = -1.0",
            "skew_bound_s",
        ),
        (
            "role = \"sector\"\nsector = \"s0\"\nskew_bound_s = 100000",
            "skew_bound_s",
        ),
        ("role = \"sector\"\nsector = \"**\"", "sector"),
        ("role = \"vehicle\"\nsector = \"a/b\"", "sector"),
        ("role = \"vehicle\"", "sector"),
        (
            "role = \"gateway\"\nsector = \"s0\"\nmodalities = [\"sonar\"]",
            "modalities",
        ),
        (
            "role = \"gateway\"\nsector = \"s0\"\nbearing_deg = nan",
            "bearing_deg",
        ),
        ("role = \"router\"\nendpoint = \"udp/[::]:1\"", "endpoint"),
        (
            "role = \"router\"\nendpoint = \"tcp/127.0.0.1:99999\"",
            "endpoint",
        ),
        ("role = \"pilot\"", "role"),
        ("role = \"sector\"\nsector = \"s0\"\nspeed = 3", "speed"),
    ];
    for (text, field) in cases {
        match Config::parse(text) {
            Err(meshnode::RoleError::Config(why)) => assert!(why.contains(field), "{text}: {why}"),
            other => panic!("{text} was accepted: {other:?}"),
        }
    }
}
