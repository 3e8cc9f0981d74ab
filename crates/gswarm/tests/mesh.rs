//! The case study across processes on Zenoh (loopback): a router, three sector nodes, a
//! command node, three sensor gateways and three vehicle workers, each a `gswarm node
//! --config` process. Every target's mission is released once and its tasks reach the
//! sector's vehicles, as in the single-process deployment; and no process has a socket on
//! anything but 127.0.0.1.

use std::collections::BTreeSet;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The deployments here are eleven processes each on two cores: one at a time, so that
/// their timing is the middleware's and not the scheduler's.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn endpoint() -> String {
    zenohlink::loopback_endpoint().expect("a free port")
}

/// Spawns a router on `ep` and waits until it listens: readiness by probing its TCP port,
/// not by a guessed sleep.
fn router(
    dir: &Path,
    name: &str,
    config: &str,
    ep: &str,
    tx: &mpsc::Sender<(String, String)>,
) -> Proc {
    let p = spawn(dir, name, config, tx);
    let addr: std::net::SocketAddr = ep
        .strip_prefix("tcp/")
        .and_then(|a| a.parse().ok())
        .expect("a tcp/127.0.0.1:PORT endpoint");
    let deadline = Instant::now() + Duration::from_secs(20);
    while std::net::TcpStream::connect_timeout(&addr, Duration::from_millis(100)).is_err() {
        assert!(Instant::now() < deadline, "{name} never listened on {ep}");
        std::thread::sleep(Duration::from_millis(20));
    }
    p
}

struct Proc {
    name: String,
    child: Child,
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn spawn(dir: &Path, name: &str, config: &str, tx: &mpsc::Sender<(String, String)>) -> Proc {
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(&file, config).expect("config");
    let mut child = Command::new(env!("CARGO_BIN_EXE_gswarm"))
        .args(["node", "--config"])
        .arg(&file)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("gswarm node");
    let out = child.stdout.take().expect("stdout");
    let (tx, n) = (tx.clone(), name.to_string());
    std::thread::spawn(move || {
        for l in BufReader::new(out).lines().map_while(Result::ok) {
            let _ = tx.send((n.clone(), l));
        }
    });
    Proc {
        name: name.to_string(),
        child,
    }
}

/// One test's deployment: its scratch directory, every line its nodes print (by name), and
/// its nodes, each killed when the fixture goes. Tests hold it one at a time.
struct Mesh {
    _one_at_a_time: std::sync::MutexGuard<'static, ()>,
    dir: std::path::PathBuf,
    tx: mpsc::Sender<(String, String)>,
    rx: mpsc::Receiver<(String, String)>,
    procs: Vec<Proc>,
}

impl Mesh {
    fn new(tag: &str) -> Mesh {
        let one_at_a_time = serial();
        let (tx, rx) = mpsc::channel();
        Mesh {
            _one_at_a_time: one_at_a_time,
            dir: testkit::scratch("gswarm-mesh", tag),
            tx,
            rx,
            procs: Vec::new(),
        }
    }

    /// A node of the deployment, run until the fixture goes.
    fn node(&mut self, name: &str, config: &str) {
        let p = self.kept(name, config);
        self.procs.push(p);
    }

    /// A router of the deployment on `ep`, listening before this returns.
    fn router(&mut self, name: &str, config: &str, ep: &str) {
        let p = self.kept_router(name, config, ep);
        self.procs.push(p);
    }

    /// A node the test keeps, to kill or restart it.
    fn kept(&self, name: &str, config: &str) -> Proc {
        spawn(&self.dir, name, config, &self.tx)
    }

    /// A router the test keeps, listening before this returns.
    fn kept_router(&self, name: &str, config: &str, ep: &str) -> Proc {
        router(&self.dir, name, config, ep, &self.tx)
    }
}

/// Socket inodes of a process.
fn sockets(pid: u32) -> BTreeSet<String> {
    std::fs::read_dir(format!("/proc/{pid}/fd"))
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .filter_map(|e| std::fs::read_link(e.path()).ok())
        .filter_map(|l| {
            let s = l.to_string_lossy().to_string();
            s.strip_prefix("socket:[")
                .and_then(|x| x.strip_suffix(']'))
                .map(str::to_string)
        })
        .collect()
}

/// Every IP socket of the system's tables with its local and remote address (hex, as the
/// kernel prints them), by inode.
fn ip_sockets() -> Vec<(String, String, String, String)> {
    let mut out = Vec::new();
    for t in ["tcp", "udp", "tcp6", "udp6"] {
        let Ok(text) = std::fs::read_to_string(format!("/proc/net/{t}")) else {
            continue;
        };
        for l in text.lines().skip(1) {
            let f: Vec<&str> = l.split_whitespace().collect();
            if f.len() > 9 {
                out.push((
                    t.to_string(),
                    f[1].to_string(),
                    f[2].to_string(),
                    f[9].to_string(),
                ));
            }
        }
    }
    out
}

fn loopback(hex_addr: &str) -> bool {
    let ip = hex_addr.split(':').next().unwrap_or("");
    match ip.len() {
        // 127.x.x.x little-endian: the last byte printed first is 7F... no: the first octet is
        // the lowest byte, printed last.
        8 => ip.ends_with("7F"),
        // ::1, or ::ffff:127.x.x.x
        32 => {
            ip == "00000000000000000000000001000000"
                || (ip.starts_with("0000000000000000FFFF0000") && ip.ends_with("7F"))
        }
        _ => false,
    }
}

fn zero(hex_addr: &str) -> bool {
    hex_addr
        .split(':')
        .next()
        .is_some_and(|ip| ip.chars().all(|c| c == '0'))
}

#[test]
fn the_distributed_case_study_releases_each_mission_once_and_stays_on_loopback() {
    let mut m = Mesh::new("case");
    let ep = endpoint();
    let base = |role: &str, extra: &str| {
        format!("role = \"{role}\"\nendpoint = \"{ep}\"\nrun_s = 40\nskew_bound_s = 0.5\n{extra}")
    };
    m.router("router", &base("router", ""), &ep);
    for s in ["s0", "s1", "s2"] {
        m.node(
            &format!("sector-{s}"),
            &base("sector", &format!("sector = \"{s}\"")),
        );
    }
    m.node(
        "command",
        &base("command", "sectors = [\"s0\", \"s1\", \"s2\"]\nclock_s = 7"),
    );
    for slot in 0..3 {
        m.node(
            &format!("vehicle-{slot}"),
            &base("vehicle", &format!("sector = \"s0\"\nslot = {slot}")),
        );
    }
    // Gateways last, with a head start for the subscriptions to reach the router.
    for s in ["s0", "s1", "s2"] {
        m.node(
            &format!("gateway-{s}"),
            &base("gateway", &format!("sector = \"{s}\"\nstart_s = 3")),
        );
    }
    let mut missions = Vec::new();
    let mut tasks = Vec::new();
    let mut checked_sockets = 0;
    let mut seen_sockets = 0;
    let deadline = Instant::now() + Duration::from_secs(35);
    while Instant::now() < deadline && !(missions.len() >= 3 && tasks.len() >= 3) {
        if let Ok((who, line)) = m.rx.recv_timeout(Duration::from_millis(200)) {
            let v: serde_json::Value = serde_json::from_str(&line).unwrap_or_default();
            if let Some(m) = v["target"].as_str() {
                missions.push((who.clone(), m.to_string()));
            }
            if let Some(t) = v["task"].as_str() {
                tasks.push((
                    v["vehicle"].as_str().unwrap_or_default().to_string(),
                    t.to_string(),
                ));
            }
        }
        // While they talk: every socket of every node is on loopback.
        if checked_sockets < 3 && missions.len() > checked_sockets {
            let table = ip_sockets();
            for p in &m.procs {
                for inode in sockets(p.child.id()) {
                    for (kind, local, remote, _) in table.iter().filter(|s| s.3 == inode) {
                        seen_sockets += 1;
                        assert!(
                            loopback(local) && (loopback(remote) || zero(remote)),
                            "{}: {kind} socket {local} -> {remote} is not on loopback",
                            p.name
                        );
                    }
                }
            }
            checked_sockets += 1;
        }
    }
    let targets: BTreeSet<&str> = missions.iter().map(|(_, t)| t.as_str()).collect();
    assert_eq!(
        missions.len(),
        3,
        "each target's mission exactly once: {missions:?}"
    );
    assert_eq!(
        targets,
        BTreeSet::from(["trk-s0-0", "trk-s1-0", "trk-s2-0"])
    );
    let vehicles: BTreeSet<&str> = tasks.iter().map(|(v, _)| v.as_str()).collect();
    assert_eq!(
        vehicles,
        BTreeSet::from(["s0-uav-1", "s0-uav-2", "s0-ugv-1"]),
        "{tasks:?}"
    );
    assert!(
        tasks.iter().all(|(_, m)| m.starts_with("M-trk-s0-0-")),
        "{tasks:?}"
    );
    assert!(checked_sockets >= 1);
    // Every node has its TCP connection to the router (and the router its listener).
    assert!(
        seen_sockets >= m.procs.len(),
        "{seen_sockets} sockets seen for {} processes",
        m.procs.len()
    );
    // The same reports in one process give the same missions.
    let spec = scenario::coastal_net().expect("net");
    let mut d = mesh::deploy::Deployment::new(
        mesh::bus::LocalBus::new(),
        mesh::deploy::Routing::Hierarchical,
        &spec,
        3,
        3,
    )
    .expect("deploys");
    for k in 0..3 {
        for (_, m, line) in mesh::scale::burst(k, 0, 10.0) {
            d.sense(k, m, &line);
            d.pump();
        }
    }
    let local: BTreeSet<String> = d
        .happened
        .iter()
        .filter_map(|h| match h {
            mesh::deploy::Happening::Mission { target, .. } => Some(target.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(
        local.iter().map(String::as_str).collect::<BTreeSet<_>>(),
        targets
    );
}

/// The command node records into a store; killed (SIGKILL) after its first mission and
/// started again on the same store, it resumes: the second sector's threat, sent again until
/// acknowledged, gets its mission, and no mission is released or acted on twice.
/// Authorisations are signed with the supervisor's key and admitted by the node's gate.
#[test]
fn a_killed_command_node_resumes_from_its_store_without_losing_or_repeating_a_mission() {
    // The coastal net's fleet, in slot order.
    const FLEET: [&str; 3] = ["uav-1", "uav-2", "ugv-1"];
    let mut m = Mesh::new("kill");
    let dir = m.dir.clone();
    // A commander may delegate interception; the command automaton's key has no authority
    // of its own, only the standing delegation the commander signs for it with `gswarm`.
    let commander = authority::Key::generate("cdr-2026", "commander/cdr.neri").expect("key");
    let key = authority::Key::generate("command-auto-2026", "automaton/command").expect("key");
    std::fs::write(dir.join("commander.key"), commander.to_file()).expect("key file");
    std::fs::write(dir.join("command.key"), key.to_file()).expect("key file");
    // Each sector seals what it forwards with its own relay key, and the command node the
    // tasks it sends with its own, registered as such (the vehicles read the registry too).
    let mut relays = String::new();
    let mut nodes: Vec<(String, String)> = vec![
        ("s0".into(), "sector/s0".into()),
        ("s1".into(), "sector/s1".into()),
        ("cmd-relay".into(), "node/command".into()),
    ];
    // And each vehicle its acknowledgements with its own (holder `vehicle/<id>`).
    for s in ["s0", "s1"] {
        for v in FLEET {
            nodes.push((format!("{s}-{v}"), format!("vehicle/{s}-{v}")));
        }
    }
    for (s, holder) in &nodes {
        let k = authority::Key::generate(&format!("{s}-2026"), holder).expect("key");
        std::fs::write(dir.join(format!("{s}.key")), k.to_file()).expect("key file");
        relays.push_str(&format!(
            "\n[[key]]\nid = \"{}\"\nholder = \"{}\"\npublic = \"{}\"\nmission_types = []\nvalid_from = \"2020-01-01T00:00:00Z\"\nvalid_until = \"2100-01-01T00:00:00Z\"\nrelay = true\n",
            k.id,
            k.holder,
            k.public_hex()
        ));
    }
    std::fs::write(
        dir.join("registry.toml"),
        format!(
            "[[key]]\nid = \"cdr-2026\"\nholder = \"commander/cdr.neri\"\npublic = \"{}\"\nmission_types = [\"intercept\"]\nvalid_from = \"2020-01-01T00:00:00Z\"\nvalid_until = \"2100-01-01T00:00:00Z\"\nmay_delegate = true\n\n[[key]]\nid = \"command-auto-2026\"\nholder = \"automaton/command\"\npublic = \"{}\"\nmission_types = []\nvalid_from = \"2020-01-01T00:00:00Z\"\nvalid_until = \"2100-01-01T00:00:00Z\"\ndelegated = true\n{relays}",
            commander.public_hex(),
            key.public_hex()
        ),
    )
    .expect("registry");
    let delegated = Command::new(env!("CARGO_BIN_EXE_gswarm"))
        .args(["auth", "delegate", "--key"])
        .arg(dir.join("commander.key"))
        .args([
            "--to",
            "command-auto-2026",
            "--mission-type",
            "intercept",
            "--valid-from",
            "2020-01-01T00:00:00Z",
            "--valid-until",
            "2100-01-01T00:00:00Z",
            "--deployment",
            "mesh-test/command",
            "--epoch",
            "2026-01-01T00:00:00Z",
            "--reason",
            "standing ROE: hostile sUAS over the sectors",
            "--nonce",
            "standing-1",
            "--out",
        ])
        .arg(dir.join("delegation.json"))
        .output()
        .expect("gswarm auth delegate");
    assert!(
        delegated.status.success(),
        "{}",
        String::from_utf8_lossy(&delegated.stderr)
    );
    // The command node streams its picture to a TAK server too: a client there sees each
    // mission once, under one uid across the restart.
    let tak_server = testkit::taky::Server::start(&dir.join("taky"), None);
    let tak_url = format!("tcp://127.0.0.1:{}", tak_server.port);
    let tak_client = testkit::taky::Client::start(&tak_url, None);
    let first = tak_client
        .lines
        .recv_timeout(Duration::from_secs(30))
        .expect("a line");
    assert!(first.contains("connected"), "{first}");
    let ep = endpoint();
    let base = |role: &str, extra: &str| {
        format!("role = \"{role}\"\nendpoint = \"{ep}\"\nrun_s = 45\n{extra}")
    };
    let command = base(
        "command",
        &format!(
            "sectors = [\"s0\", \"s1\"]\nclock_s = 7\ndb = \"{}\"\nkey = \"{}\"\nrelay_key = \"{}\"\nregistry = \"{}\"\ndelegation = \"{}\"\ndeployment = \"mesh-test/command\"\nepoch = \"2026-01-01T00:00:00Z\"\ntak = \"{tak_url}\"",
            dir.join("command.db").display(),
            dir.join("command.key").display(),
            dir.join("cmd-relay.key").display(),
            dir.join("registry.toml").display(),
            dir.join("delegation.json").display()
        ),
    );
    // The sectors and vehicles check seals against the same registry, in the command node's
    // deployment.
    let sealing = format!(
        "registry = \"{}\"\ndeployment = \"mesh-test/command\"\nepoch = \"2026-01-01T00:00:00Z\"",
        dir.join("registry.toml").display()
    );
    m.router("router", &base("router", ""), &ep);
    for s in ["s0", "s1"] {
        // The sectors record too: the mission is then explained across nodes.
        let db = dir.join(format!("sector-{s}.db"));
        m.node(
            &format!("sector-{s}"),
            &base(
                "sector",
                &format!(
                    "sector = \"{s}\"\ndb = \"{}\"\nkey = \"{}\"\n{sealing}",
                    db.display(),
                    dir.join(format!("{s}.key")).display()
                ),
            ),
        );
        for (slot, name) in FLEET.iter().enumerate() {
            m.node(
                &format!("vehicle-{s}-{slot}"),
                &base(
                    "vehicle",
                    &format!(
                        "sector = \"{s}\"\nslot = {slot}\nkey = \"{}\"\ndb = \"{}\"\n{sealing}",
                        dir.join(format!("{s}-{name}.key")).display(),
                        dir.join(format!("vehicle-{s}-{slot}.db")).display()
                    ),
                ),
            );
        }
    }
    let mut cmd = m.kept("command", &command);
    m.node(
        "gateway-s0",
        &base("gateway", "sector = \"s0\"\nstart_s = 3"),
    );
    m.node(
        "gateway-s1",
        &base("gateway", "sector = \"s1\"\nstart_s = 16"),
    );
    let mut missions: Vec<String> = Vec::new();
    let mut tasks: Vec<(String, String)> = Vec::new();
    let mut ignored = 0;
    let mut restarted = false;
    let mut recovered = None;
    let mut delivered = 0;
    let mut refused: Vec<String> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(42);
    while Instant::now() < deadline && tasks.len() < 6 {
        let Ok((who, line)) = m.rx.recv_timeout(Duration::from_millis(200)) else {
            continue;
        };
        let v: serde_json::Value = serde_json::from_str(&line).unwrap_or_default();
        if v.get("refused").is_some() {
            refused.push(format!("{who}: {line}"));
        }
        if who == "command" {
            if let (Some(t), true) = (v["target"].as_str(), v["released"].is_string()) {
                missions.push(t.to_string());
            }
            if v["delivered"].is_string() {
                delivered += 1;
            }
            if let Some(n) = v["recovered_inputs"].as_u64() {
                if restarted {
                    recovered = Some(n);
                }
            }
        }
        if let Some(m) = v["task"].as_str() {
            tasks.push((who.clone(), m.to_string()));
        }
        if v["ignored"].is_string() {
            ignored += 1;
        }
        // The first mission is out: kill the command node, and start it again on its store.
        if !restarted && delivered == 1 {
            let _ = cmd.child.kill();
            let _ = cmd.child.wait();
            cmd = m.kept("command", &command);
            restarted = true;
        }
    }
    // The vehicles may have their tasks before the command's TAK feed has published the
    // second mission (the feed runs after the node's step, rate-limited per entity): read the
    // TAK client until both missions and both threats are there, or for at most 20 s, before
    // the command node is stopped.
    let mut cot: Vec<serde_json::Value> = Vec::new();
    let wanted = |cot: &[serde_json::Value]| {
        let seen: BTreeSet<&str> = cot.iter().filter_map(|e| e["uid"].as_str()).collect();
        ["gswarm.track.trk-s0-0", "gswarm.track.trk-s1-0"]
            .iter()
            .all(|u| seen.contains(u))
            && seen
                .iter()
                .filter(|u| u.starts_with("gswarm.mission."))
                .count()
                >= 2
    };
    let tak_deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < tak_deadline && !wanted(&cot) {
        if let Ok(l) = tak_client.lines.recv_timeout(Duration::from_millis(200)) {
            cot.extend(serde_json::from_str::<serde_json::Value>(&l));
        }
    }
    drop(cmd);
    assert!(restarted, "the command node was never killed: {missions:?}");
    assert!(
        recovered.is_some_and(|n| n >= 2),
        "the restarted node resumed from its store: {recovered:?}"
    );
    // The store is the authority: its chain verifies, and replayed it holds exactly one
    // mission per target, each behind a signed authorisation the gate admitted. (Dropping
    // the command's process waited for it to exit: its store is closed.)
    let db = dir.join("command.db");
    assert!(
        store::verify(&db, &store::Anchors::default()).is_ok(),
        "the command's store verifies"
    );
    let r = node::replay(&store::Store::read(&db).expect("store")).expect("replays");
    let mut formed: Vec<String> = r
        .record
        .tokens_labelled("InterceptMission")
        .iter()
        .map(|m| match m.payload().get("target") {
            Some(tbcspn::Value::Str(s)) => s.to_string(),
            _ => String::new(),
        })
        .collect();
    formed.sort();
    assert_eq!(
        formed,
        ["trk-s0-0", "trk-s1-0"],
        "each mission once across the restart ({missions:?} released after it)"
    );
    let admitted = r
        .record
        .events()
        .iter()
        .filter(|e| {
            matches!(&e.body, tbcspn::EventBody::TokenEntered { places, .. }
            if places.iter().any(|p| r.spec.roles.is_authority_place(p)))
        })
        .count();
    assert_eq!(admitted, 2, "two authorisations, both admitted by the gate");
    let per_vehicle: BTreeSet<&str> = tasks.iter().map(|(w, _)| w.as_str()).collect();
    assert_eq!(
        per_vehicle.len(),
        6,
        "every vehicle of both sectors tasked: {tasks:?}"
    );
    assert_eq!(tasks.len(), 6, "and each once: {tasks:?}");
    // With every node's real key registered, no node refused any message of another.
    assert!(refused.is_empty(), "{refused:#?}");
    assert!(
        tasks
            .iter()
            .all(|(w, m)| m.contains(&format!("trk-{}-0", &w[8..10]))),
        "{tasks:?}"
    );
    // Each mission delivered at least once across the two processes (when the first process
    // formed both before it was killed, the restarted one sends their tasks again without a
    // new delivery); the vehicles ignore what they have. The exactly-once checks above are
    // the guarantee; crates/meshnode/tests/recovery.rs kills a node mid-delivery on purpose.
    assert!(delivered >= 1, "{delivered}");
    let _ = ignored;
    m.procs.clear();
    // On the TAK client: both missions, each under one uid whatever process sent it, and
    // both threats as hostile tracks.
    while let Ok(l) = tak_client.lines.recv_timeout(Duration::from_millis(300)) {
        cot.extend(serde_json::from_str::<serde_json::Value>(&l));
    }
    let uids = |prefix: &str, kind: &str| -> BTreeSet<String> {
        cot.iter()
            .filter(|e| e["type"] == kind)
            .filter_map(|e| e["uid"].as_str())
            .filter(|u| u.starts_with(prefix))
            .map(str::to_string)
            .collect()
    };
    assert_eq!(uids("gswarm.mission.", "b-m-p-w-GOTO").len(), 2, "{cot:#?}");
    assert_eq!(
        uids("gswarm.track.", "a-h-A"),
        BTreeSet::from([
            "gswarm.track.trk-s0-0".to_string(),
            "gswarm.track.trk-s1-0".to_string()
        ])
    );
    drop(tak_server);
    // Explained across nodes: the command's store holds the mission down to the forwarded
    // ConfirmedThreat and the signed authorisation; the sector's store, replayed, holds the
    // rest, down to the radar, RF and EO reports.
    let mission = r
        .record
        .tokens_labelled("InterceptMission")
        .iter()
        .find(|m| matches!(m.payload().get("target"), Some(tbcspn::Value::Str(s)) if &**s == "trk-s0-0"))
        .and_then(|m| match m.payload().get("mission_id") {
            Some(tbcspn::Value::Str(s)) => Some(s.to_string()),
            _ => None,
        })
        .expect("s0's mission");
    // `gswarm explain --json` on the command store, with `more` arguments; it must succeed.
    let explained = |more: &[&std::ffi::OsStr]| -> serde_json::Value {
        let out = Command::new(env!("CARGO_BIN_EXE_gswarm"))
            .args(["explain", "--json"])
            .arg(&db)
            .arg(&mission)
            .args(more)
            .output()
            .expect("gswarm explain");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).expect("json")
    };
    let labels = |sector_db: Option<&Path>| -> Vec<String> {
        let v = match sector_db {
            Some(s) => explained(&["--sector".as_ref(), s.as_os_str()]),
            None => explained(&[]),
        };
        let mut labels = Vec::new();
        let mut stack = vec![&v["evidence"]];
        while let Some(n) = stack.pop() {
            labels.extend(n["token"]["label"].as_str().map(str::to_string));
            stack.extend(n["from"].as_array().into_iter().flatten());
        }
        labels
    };
    let alone = labels(None);
    assert!(
        alone.contains(&"ConfirmedThreat".to_string())
            && alone.contains(&"Authorisation".to_string()),
        "{alone:?}"
    );
    assert!(!alone.contains(&"RadarTrack".to_string()), "{alone:?}");
    let across = labels(Some(&dir.join("sector-s0.db")));
    for l in [
        "Authorisation",
        "CandidateTarget",
        "RadarTrack",
        "RfDetection",
        "EoDetection",
    ] {
        assert!(
            across.contains(&l.to_string()),
            "{l} missing from {across:?}"
        );
    }
    // And into the stores of the vehicles that took it: each of s0's three tasks, sealed by
    // the command node's relay key and taken under the vehicle's own.
    let stores: Vec<std::path::PathBuf> = (0..3)
        .map(|slot| dir.join(format!("vehicle-s0-{slot}.db")))
        .collect();
    let mut more: Vec<&std::ffi::OsStr> = Vec::new();
    for p in &stores {
        more.extend(["--vehicle".as_ref(), p.as_os_str()]);
    }
    let v = explained(&more);
    let taken = v["taken_by_vehicles"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    assert_eq!(taken.len(), 3, "{taken:?}");
    assert!(
        taken.iter().all(|t| t["sealed_by"] == "node/command"),
        "{taken:?}"
    );
}

/// A sector cut off on the real middleware: sector s1 and its vehicles hang off their own
/// Zenoh router, linked to the command's. Restarting that router without its link makes s1 an
/// island: its vehicles, tasked with target A, hear no heartbeat and fall back; a second
/// target B is fused inside the island. Restarting the router with its link heals it: s1's
/// unacknowledged ConfirmedThreat reaches the command node, B's mission is released once, and
/// the vehicles take it (issued after their fallback).
#[test]
fn a_sector_cut_off_on_zenoh_falls_back_and_recovers_without_repeating_a_mission() {
    let mut m = Mesh::new("cut");
    let (main, island) = (endpoint(), endpoint());
    let t0 = Instant::now();
    // Scenario time = 8 s at the test's start, for every process.
    let clock = || 8.0 + t0.elapsed().as_secs_f64();
    let conf = |role: &str, ep: &str, extra: &str| {
        format!(
            "role = \"{role}\"\nendpoint = \"{ep}\"\nrun_s = 100\nclock_s = {:.3}\n{extra}",
            clock()
        )
    };
    m.router("router-main", &conf("router", &main, ""), &main);
    let linked = |c: f64| {
        format!("role = \"router\"\nendpoint = \"{island}\"\nrouter_connect = \"{main}\"\nrun_s = 100\nclock_s = {c:.3}\n")
    };
    let mut r1 = m.kept_router("router-s1", &linked(clock()), &island);
    // Listening is not linked: nothing reports when the island's router has reached the main
    // one, so this one readiness is still a wait.
    std::thread::sleep(Duration::from_millis(500));
    m.node("command", &conf("command", &main, "sectors = [\"s1\"]"));
    m.node("sector-s1", &conf("sector", &island, "sector = \"s1\""));
    for slot in 0..3 {
        m.node(
            &format!("vehicle-{slot}"),
            &conf(
                "vehicle",
                &island,
                &format!("sector = \"s1\"\nslot = {slot}"),
            ),
        );
    }
    m.node(
        "gateway-a",
        &conf(
            "gateway",
            &island,
            "sector = \"s1\"\ntarget = 0\nstart_s = 3",
        ),
    );
    let mut released: Vec<String> = Vec::new();
    let mut tasks: Vec<(String, String)> = Vec::new();
    let mut fallbacks: Vec<String> = Vec::new();
    let mut phase = 0; // 0: before the cut, 1: cut, 2: B reported inside the island, 3: healed
    let mut threats_fused = 0;
    // Generous: the loop ends as soon as every task has come. Under CI's load (every process
    // traced, two cores) the healed island's second round once took longer than 55 s.
    let deadline = Instant::now() + Duration::from_secs(95);
    while Instant::now() < deadline && !(phase == 3 && tasks.len() >= 6) {
        if let Ok((who, line)) = m.rx.recv_timeout(Duration::from_millis(200)) {
            let v: serde_json::Value = serde_json::from_str(&line).unwrap_or_default();
            if let Some(t) = v["target"].as_str() {
                released.push(t.to_string());
            }
            if let Some(m) = v["task"].as_str() {
                tasks.push((who.clone(), m.to_string()));
            }
            if v["fallback"].is_string() {
                fallbacks.push(who.clone());
            }
            if v["forwarded"]
                .as_str()
                .is_some_and(|k| k.ends_with("/ConfirmedThreat"))
                && who == "sector-s1"
            {
                threats_fused += 1;
            }
        }
        if phase == 0 && tasks.len() >= 3 {
            // Cut: s1's router again, without its link.
            let _ = r1.child.kill();
            let _ = r1.child.wait();
            r1 = m.kept("router-s1", &conf("router", &island, ""));
            phase = 1;
        }
        if phase == 1 && fallbacks.len() >= 3 {
            // The island is up again (its vehicles' watchdogs fired): target B appears in it.
            m.node(
                "gateway-b",
                &conf(
                    "gateway",
                    &island,
                    "sector = \"s1\"\ntarget = 1\nstart_s = 2",
                ),
            );
            phase = 2;
        }
        if phase == 2 && threats_fused >= 2 {
            // B was fused inside the island and its forward went nowhere. Heal: the router
            // with its link.
            assert_eq!(released.len(), 1, "nothing crossed the cut: {released:?}");
            let _ = r1.child.kill();
            let _ = r1.child.wait();
            r1 = m.kept("router-s1", &linked(clock()));
            phase = 3;
        }
    }
    drop(r1);
    assert_eq!(
        phase, 3,
        "never healed: tasks {tasks:?}, fallbacks {fallbacks:?}, threats fused {threats_fused}"
    );
    let mut f = fallbacks.clone();
    f.sort();
    assert_eq!(
        f,
        ["vehicle-0", "vehicle-1", "vehicle-2"],
        "each vehicle fell back once when cut off"
    );
    released.sort();
    assert_eq!(
        released,
        ["trk-s1-0", "trk-s1-1"],
        "each mission once: {released:?}"
    );
    assert_eq!(tasks.len(), 6, "A then B for each vehicle: {tasks:?}");
    for slot in 0..3 {
        let mine: Vec<&str> = tasks
            .iter()
            .filter(|(w, _)| *w == format!("vehicle-{slot}"))
            .map(|(_, m)| m.as_str())
            .collect();
        assert!(
            mine.len() == 2 && mine[0].contains("trk-s1-0") && mine[1].contains("trk-s1-1"),
            "{mine:?}"
        );
    }
    m.procs.clear();
}

/// A sector node records every delivery into its store; killed (SIGKILL) between target B's
/// radar and RF reports and its EO report, and started again on the same store, it replays
/// them: B's CandidateTarget is back, the EO report completes it, and B's mission is released.
/// A's ConfirmedThreat, formed before the kill, is not released twice.
#[test]
fn a_killed_sector_node_resumes_from_its_store_without_losing_evidence() {
    let mut m = Mesh::new("sector");
    let dir = m.dir.clone();
    let ep = endpoint();
    let t0 = Instant::now();
    let clock = || 8.0 + t0.elapsed().as_secs_f64();
    let conf = |role: &str, extra: &str| {
        format!(
            "role = \"{role}\"\nendpoint = \"{ep}\"\nrun_s = 40\nclock_s = {:.3}\n{extra}",
            clock()
        )
    };
    let sector = format!(
        "sector = \"s0\"\ndb = \"{}\"",
        dir.join("sector-s0.db").display()
    );
    m.router("router", &conf("router", ""), &ep);
    m.node("command", &conf("command", "sectors = [\"s0\"]"));
    let mut s0 = m.kept("sector-s0", &conf("sector", &sector));
    for slot in 0..3 {
        m.node(
            &format!("vehicle-{slot}"),
            &conf("vehicle", &format!("sector = \"s0\"\nslot = {slot}")),
        );
    }
    // A: radar at 3 s, RF at 4.5 s, EO at 11 s. B: radar at 8 s, RF at 9.5 s, EO at 16 s.
    m.node(
        "gateway-a",
        &conf("gateway", "sector = \"s0\"\ntarget = 0\nstart_s = 3"),
    );
    m.node(
        "gateway-b",
        &conf("gateway", "sector = \"s0\"\ntarget = 1\nstart_s = 8"),
    );
    let mut released: Vec<String> = Vec::new();
    let mut tasks = 0;
    let mut forwarded_threats = 0;
    let mut recovered: Option<u64> = None;
    let mut killed = false;
    let deadline = Instant::now() + Duration::from_secs(35);
    while Instant::now() < deadline && !(released.len() >= 2 && tasks >= 6) {
        if let Ok((who, line)) = m.rx.recv_timeout(Duration::from_millis(100)) {
            let v: serde_json::Value = serde_json::from_str(&line).unwrap_or_default();
            if who == "command" {
                if let Some(t) = v["target"].as_str() {
                    released.push(t.to_string());
                }
            }
            if v["task"].is_string() {
                tasks += 1;
            }
            if who == "sector-s0" {
                if v["forwarded"]
                    .as_str()
                    .is_some_and(|k| k.ends_with("/ConfirmedThreat"))
                {
                    forwarded_threats += 1;
                }
                if let (true, Some(n)) = (killed, v["recovered_inputs"].as_u64()) {
                    recovered = Some(n);
                }
            }
        }
        // A is confirmed and B's radar and RF are in (t > 10.5 s): kill the sector mid-B.
        if !killed && forwarded_threats >= 1 && t0.elapsed() > Duration::from_millis(11_500) {
            assert!(
                t0.elapsed() < Duration::from_secs(15),
                "too late to split B across the kill"
            );
            let _ = s0.child.kill();
            let _ = s0.child.wait();
            s0 = m.kept("sector-s0", &conf("sector", &sector));
            killed = true;
        }
    }
    drop(s0);
    assert!(killed, "the sector was never killed");
    assert!(
        recovered.is_some_and(|n| n >= 5),
        "it replayed A's and B's reports from its store: {recovered:?}"
    );
    released.sort();
    assert_eq!(
        released,
        ["trk-s0-0", "trk-s0-1"],
        "each mission once, B's evidence not lost"
    );
    assert_eq!(tasks, 6, "two tasks per vehicle");
    m.procs.clear();
}

/// One site split into three wedges, across processes: a target at 117° is tracked by s0's
/// radar and heard and seen by s1's RF receiver and EO camera (two gateway processes). Each
/// sector forwards its reports near the s0/s1 boundary to the other, over Zenoh; the target
/// is fused in both, released once, from its owner s0, and s0's vehicles take its tasks.
#[test]
fn a_window_spanning_a_sector_boundary_is_fused_across_processes_and_released_once() {
    let mut m = Mesh::new("edge");
    let ep = endpoint();
    let base = |role: &str, extra: &str| {
        format!("role = \"{role}\"\nendpoint = \"{ep}\"\nrun_s = 30\nskew_bound_s = 0.5\n{extra}")
    };
    let wedges = "border_margin_deg = 15\nwedges = [{ sector = \"s0\", from_deg = 0.0, to_deg = 120.0 }, { sector = \"s1\", from_deg = 120.0, to_deg = 240.0 }, { sector = \"s2\", from_deg = 240.0, to_deg = 360.0 }]";
    m.router("router", &base("router", ""), &ep);
    for s in ["s0", "s1", "s2"] {
        m.node(
            &format!("sector-{s}"),
            &base("sector", &format!("sector = \"{s}\"\n{wedges}")),
        );
    }
    m.node(
        "command",
        &base("command", "sectors = [\"s0\", \"s1\", \"s2\"]\nclock_s = 7"),
    );
    for s in ["s0", "s1"] {
        for slot in 0..3 {
            m.node(
                &format!("vehicle-{s}-{slot}"),
                &base("vehicle", &format!("sector = \"{s}\"\nslot = {slot}")),
            );
        }
    }
    let edge = "bearing_deg = 117.0\ntrack = \"trk-edge\"\nstart_s = 3";
    m.node(
        "gateway-s0",
        &base(
            "gateway",
            &format!("sector = \"s0\"\n{edge}\nmodalities = [\"radar\"]"),
        ),
    );
    m.node(
        "gateway-s1",
        &base(
            "gateway",
            &format!("sector = \"s1\"\n{edge}\nmodalities = [\"rf\", \"eo\"]"),
        ),
    );
    let mut missions = Vec::new();
    let mut tasks = Vec::new();
    let mut borders = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(28);
    while Instant::now() < deadline && tasks.len() < 3 {
        if let Ok((who, line)) = m.rx.recv_timeout(Duration::from_millis(200)) {
            let v: serde_json::Value = serde_json::from_str(&line).unwrap_or_default();
            if let Some(m) = v["mission"].as_str() {
                missions.push(m.to_string());
            }
            if let Some(t) = v["task"].as_str() {
                tasks.push((
                    v["vehicle"].as_str().unwrap_or_default().to_string(),
                    t.to_string(),
                ));
            }
            if let Some(k) = v["forwarded"].as_str().filter(|k| k.contains("/border/")) {
                borders.push((who, k.to_string()));
            }
        }
    }
    // Let any second release (there must be none) arrive.
    let settle = Instant::now() + Duration::from_secs(2);
    while Instant::now() < settle {
        if let Ok((_, line)) = m.rx.recv_timeout(Duration::from_millis(200)) {
            let v: serde_json::Value = serde_json::from_str(&line).unwrap_or_default();
            if let Some(m) = v["mission"].as_str() {
                missions.push(m.to_string());
            }
        }
    }
    assert_eq!(missions.len(), 1, "released once: {missions:?}");
    assert!(missions[0].starts_with("M-trk-edge-"), "{missions:?}");
    let vehicles: BTreeSet<&str> = tasks.iter().map(|(v, _)| v.as_str()).collect();
    assert_eq!(
        vehicles,
        BTreeSet::from(["s0-uav-1", "s0-uav-2", "s0-ugv-1"]),
        "the owner's vehicles: {tasks:?}"
    );
    let sent: BTreeSet<(&str, &str)> = borders
        .iter()
        .map(|(w, k)| (w.as_str(), k.as_str()))
        .collect();
    assert_eq!(
        sent,
        BTreeSet::from([
            ("sector-s0", "gswarm/s1/border/s0/radar"),
            ("sector-s1", "gswarm/s0/border/s1/rf"),
            ("sector-s1", "gswarm/s0/border/s1/eo"),
        ]),
        "only the boundary reports crossed, each to its neighbour"
    );
}
