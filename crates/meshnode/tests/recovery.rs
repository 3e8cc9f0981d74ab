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
            v => format!(
                "role = \"vehicle\"\nsector = \"s0\"\nslot = {}\n{sealing}",
                v - 3
            ),
        }
    }

    /// Starts node `id` (again, on its store if it has one). What was published to it while
    /// it was down is gone, as it is for a process the middleware saw disconnect.
    fn start(&mut self, id: NodeId) {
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
        let (role, said) = Running::start(start, &mut self.bus).expect("the node starts");
        let now = self.now_s;
        self.said.extend(said.into_iter().map(|s| (id, now, s)));
        self.nodes[id] = Some(role);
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
        let text = site.config(SECTOR);
        let config = Config::parse(&text).expect("config");
        let start = Start {
            config: &config,
            config_text: &text,
            files: Files {
                registry: Some(site.registry.clone()),
                ..Files::default()
            },
            net: &site.net,
            default_epoch: mesh::deploy::COMMAND_EPOCH,
            id: SECTOR,
        };
        match Running::start(start, &mut site.bus) {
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
