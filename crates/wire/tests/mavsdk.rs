//! MAVSDK (the C++ library, through its native Python binding, installed by
//! `scripts/setup-interop`) on both ends of our MAVLink, on 127.0.0.1:
//! (a) a MAVSDK ground station watches a simulated UAV on its ground channel: it sees an
//!     autopilot, reads its telemetry and downloads the plan the node uploaded, item for item,
//!     and cannot upload one of its own;
//! (b) a MAVSDK vehicle (its mission and telemetry server plugins) takes the node's upload by
//!     the standard protocol, and its telemetry comes back into a node's record.

use agents::workers::{Instruction, Role, VehicleKind, VehicleStatus};
use serde_json::Value;
use sim::fleet::{Msg, Report};
use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::process::{Child, ChildStdout, Command, Stdio};
use tbcspn::Position;

use testkit::root;

/// The interop venv's Python, with MAVSDK installed.
fn python() -> PathBuf {
    testkit::python("import mavsdk")
}

fn free_port() -> u16 {
    let s = UdpSocket::bind("127.0.0.1:0").expect("bind");
    s.local_addr().expect("addr").port()
}

fn spawn(mode: &str, port: u16, rest: &[&str]) -> (Child, BufReader<ChildStdout>) {
    let mut child = Command::new(python())
        .arg(root().join("scripts/interop/mavsdk_tool.py"))
        .args([mode, &port.to_string()])
        .args(rest)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("MAVSDK tool starts");
    let out = BufReader::new(child.stdout.take().expect("stdout"));
    (child, out)
}

fn line(out: &mut BufReader<ChildStdout>) -> Value {
    let mut l = String::new();
    out.read_line(&mut l).expect("a line from MAVSDK");
    serde_json::from_str(&l).unwrap_or_else(|e| panic!("{e}: {l:?}"))
}

fn intercept() -> Instruction {
    Instruction::Intercept {
        target: "trk-17".into(),
        at: Position {
            e_m: 1450.0,
            n_m: 2210.0,
            u_m: 85.0,
        },
        speed_mps: 18.0,
    }
}

fn report(mode: &'static str, mission: Option<&str>, token: Option<u64>) -> Report {
    Report {
        status: VehicleStatus {
            id: "uav-1".into(),
            kind: VehicleKind::Uav,
            pos: Position {
                e_m: 320.0,
                n_m: -140.0,
                u_m: 62.0,
            },
            battery: 0.64,
            available: false,
        },
        mode,
        role: Some(Role::Intercept),
        mission_id: mission.map(str::to_string),
        fallbacks: 0,
        captured: None,
        aborted: None,
        task_token: token,
    }
}

/// The fields MISSION_ITEM_INT carries, as MAVSDK reports them.
fn same_item(got: &Value, want: &mavlink::dialects::common::MISSION_ITEM_INT_DATA) {
    assert_eq!(got["seq"], want.seq, "{got}");
    assert_eq!(got["frame"], want.frame as u32, "{got}");
    assert_eq!(got["command"], want.command as u32, "{got}");
    assert_eq!(got["autocontinue"], want.autocontinue, "{got}");
    assert_eq!(got["x"], want.x, "{got}");
    assert_eq!(got["y"], want.y, "{got}");
    for (k, v) in [
        ("param1", want.param1),
        ("param2", want.param2),
        ("param3", want.param3),
        ("param4", want.param4),
        ("z", want.z),
    ] {
        let g = got[k].as_f64().unwrap_or(f64::NAN);
        assert!(
            g == v as f64 || (g.is_nan() && v.is_nan()),
            "{k}: {g} ≠ {v} in {got}"
        );
    }
}

#[test]
fn a_mavsdk_ground_station_sees_a_simulated_uav_its_telemetry_and_the_uploaded_plan() {
    let port = free_port();
    let gcs: SocketAddr = ([127, 0, 0, 1], port).into();
    let mut wire =
        wire::vehicles::VehicleWire::new(&[("uav-1".into(), VehicleKind::Uav)], 211, [0x5a; 32])
            .expect("links");
    let channels = wire.show_to(gcs).expect("ground channel");
    // A local stranger writing to the UAV's ground channel: refused for its sender, counted.
    let stranger = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let mut as_gcs = bridges::mavlink::Link::new(255, 190, None, 0);
    let count = as_gcs.encode(&mavlink::dialects::common::MavMessage::MISSION_CLEAR_ALL(
        Default::default(),
    ));
    stranger.send_to(&count, channels["uav-1"]).expect("sent");
    let token = 4711;
    let got = wire.command(
        "uav-1",
        12.5,
        Msg::Instruct {
            task_token: token,
            mission_id: "M-trk-17-1".into(),
            role: Role::Intercept,
            instruction: intercept(),
        },
    );
    assert!(
        matches!(got, Some((_, Msg::Instruct { .. }))),
        "uploaded: {got:?}"
    );
    let r = report("tasked", Some("M-trk-17-1"), Some(token));
    assert!(wire.status(r.clone()).is_some(), "the node read the status");

    let (mut child, mut out) = spawn("client", port, &["20"]);
    let v = line(&mut out);
    let _ = child.wait();
    assert_eq!(v["system_id"], 1, "{v}");
    assert_eq!(v["has_autopilot"], true, "{v}");
    assert_eq!(
        (&v["autopilot_type"], &v["vehicle_type"]),
        (&"GENERIC".into(), &"MULTICOPTER".into()),
        "{v}"
    );
    // Telemetry as the node's own link carries it, read by MAVSDK.
    let (lat, lon, alt) = bridges::vehicle::geo(&wire::FRAME, &r.status.pos);
    let p = &v["position"];
    assert!(
        (p["latitude_deg"].as_f64().unwrap_or(0.0) - lat as f64 / 1e7).abs() < 1e-9,
        "{v}"
    );
    assert!(
        (p["longitude_deg"].as_f64().unwrap_or(0.0) - lon as f64 / 1e7).abs() < 1e-9,
        "{v}"
    );
    assert!(
        (p["relative_altitude_m"].as_f64().unwrap_or(0.0) - alt as f64).abs() < 1e-3,
        "{v}"
    );
    assert_eq!(
        v["flight_mode"], "MISSION",
        "tasked reads as PX4's AUTO.MISSION: {v}"
    );
    assert_eq!(v["armed"], true, "{v}");
    let pct = v["battery"]["remaining_percent"].as_f64().unwrap_or(-1.0);
    assert!((pct - 64.0).abs() < 1e-6, "battery {pct} in {v}");
    // The plan, item for item, as the autopilot accepted it from the node.
    let want = bridges::vehicle::items(&wire::FRAME, 1, &intercept());
    let items = v["mission"].as_array().unwrap_or_else(|| panic!("{v}"));
    assert_eq!(items.len(), want.len(), "{v}");
    for (g, w) in items.iter().zip(&want) {
        same_item(g, w);
    }
    // The ground channel shows; it does not task.
    assert!(
        v["upload"]
            .as_str()
            .is_some_and(|u| u.starts_with("DENIED")),
        "{v}"
    );
    let t = wire.ground_traffic().expect("ground traffic");
    assert!(t.refused_writes >= 1, "{t:?} {v}");
    assert!(t.refused_senders >= 1, "the stranger: {t:?}");
    // The list, then each item.
    assert!(t.downloads > want.len() as u64, "{t:?}");
}

/// The test's store directory.
fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gs-mavsdk-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("dir");
    d
}

#[test]
fn mavsdk_vehicles_take_the_nodes_mission_by_the_standard_protocol_and_their_telemetry_is_recorded()
{
    use std::cell::RefCell;
    use std::rc::Rc;
    use wire::autopilot::{AutopilotLink, Autopilots};
    // The coastal net's mission tasks uav-1 (intercept) and uav-2 (EO shadow): two MAVSDK
    // vehicles, systems 1 and 2.
    let mut vehicles = Vec::new();
    let links = Rc::new(RefCell::new(Autopilots::default()));
    for (id, sys) in [("uav-1", 1u8), ("uav-2", 2)] {
        let port = free_port();
        let (child, mut out) = spawn("vehicle", port, &["30", &sys.to_string()]);
        assert_eq!(line(&mut out)["ready"], true);
        let addr: SocketAddr = ([127, 0, 0, 1], port).into();
        let link = AutopilotLink::open(addr, sys, None).expect("link");
        links.borrow_mut().add(id, link);
        vehicles.push((id, sys, child, out));
    }
    // A local stranger forges uav-2's acceptance (MISSION_ACK, accepted, from system 2) onto
    // the node's end before the mission forms: refused for its sender, so the node's ack can
    // only come from the vehicle itself.
    {
        let stranger = UdpSocket::bind("127.0.0.1:0").expect("bind");
        let mut as_uav2 = bridges::mavlink::Link::new(2, 1, None, 0);
        let forged = as_uav2.encode(&mavlink::dialects::common::MavMessage::MISSION_ACK(
            Default::default(),
        ));
        let to = links.borrow().links["uav-2"].local_addr().expect("addr");
        for _ in 0..20 {
            stranger.send_to(&forged, to).expect("sent");
        }
    }
    let d = dir("node");
    let db = d.join("run.db");
    let deliver = {
        let links = links.clone();
        Box::new(
            move |id: &str, _m: &tbcspn::Token, tasks: &[std::sync::Arc<tbcspn::Token>]| {
                links.borrow_mut().deliver(id, tasks)
            },
        )
    };
    let (mut n, _) = node::Node::start_as(
        &db,
        "nets/coastal.toml",
        scenario::COASTAL_NET,
        scenario::REGISTRY,
        Some(&scenario::deployment()),
        deliver,
    )
    .expect("node");
    let nominal = scenario::builtin("nominal").expect("nominal").inputs;
    for l in nominal.lines().filter(|l| !l.trim().is_empty()) {
        n.feed(l).expect("fed");
    }
    let outcomes = links.borrow().outcomes.clone();
    assert_eq!(outcomes.len(), 2, "{outcomes:?}");
    assert!(
        outcomes.iter().all(|o| o.3.is_ok()),
        "{outcomes:?} {:?}",
        links.borrow().links
    );
    assert_eq!(links.borrow().links["uav-2"].traffic.refused_senders, 20);
    // The node's record: the mission dispatched, and acknowledged because both accepted.
    let tasks = n.tasks_of(&outcomes[0].0);
    // Each vehicle's telemetry, as its MAVSDK server publishes it, into the record.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    loop {
        links
            .borrow_mut()
            .poll(std::time::Duration::from_millis(200));
        let ready = links.borrow().links.values().all(|l| {
            l.state.position.is_some() && l.state.battery_pct.is_some() && l.state.armed.is_some()
        });
        if ready || std::time::Instant::now() > deadline {
            break;
        }
    }
    for (id, l) in links.borrow().links.iter() {
        let body = serde_json::json!({
            "actor": id,
            "what": "telemetry",
            "over": "mavlink",
            "state": l.state,
        });
        n.record_world(node::World::Agent, &body).expect("recorded");
    }
    n.flush().expect("flushed");
    drop(n);
    let store = store::Store::open(&db).expect("store");
    assert_eq!(
        store
            .entries(Some(node::kind::DISPATCH))
            .expect("entries")
            .len(),
        1
    );
    assert_eq!(
        store.entries(Some(node::kind::ACK)).expect("entries").len(),
        1
    );
    let agent: Vec<Value> = store
        .entries(Some(node::kind::AGENT))
        .expect("entries")
        .iter()
        .filter_map(|e| serde_json::from_str(&e.body).ok())
        .filter(|v: &Value| v["what"] == "telemetry")
        .collect();
    assert_eq!(agent.len(), 2, "{agent:?}");
    for v in &agent {
        let s = &v["state"];
        assert!(
            (s["position"]["lat_deg"].as_f64().unwrap_or(0.0) - 43.7012345).abs() < 1e-7,
            "{v}"
        );
        assert!(
            (s["position"]["lon_deg"].as_f64().unwrap_or(0.0) - 10.3054321).abs() < 1e-7,
            "{v}"
        );
        assert!(
            (s["position"]["alt_m"].as_f64().unwrap_or(0.0) - 61.5).abs() < 1e-3,
            "{v}"
        );
        assert_eq!(s["battery_pct"], 73, "{v}");
        assert!(
            (s["voltage_v"].as_f64().unwrap_or(0.0) - 15.2).abs() < 1e-3,
            "{v}"
        );
        assert!(
            (s["heading_deg"].as_f64().unwrap_or(0.0) - 87.5).abs() < 1e-6,
            "{v}"
        );
    }
    assert!(store::verify(&db, &store::Anchors::default()).is_ok());
    assert!(
        node::replay(&store).is_ok(),
        "the record replays with its telemetry"
    );
    // What each MAVSDK vehicle received, item for item: the worker's translation of its task.
    for (id, sys, mut child, mut out) in vehicles {
        let got = line(&mut out);
        assert_eq!(got["result"], "SUCCESS", "{id}: {got}");
        let task = tasks
            .iter()
            .filter_map(|t| agents::workers::Task::from_token(t))
            .find(|t| t.vehicle == id)
            .expect("its task");
        let want = bridges::vehicle::items(&wire::FRAME, sys, &agents::workers::instruct(&task));
        let items = got["items"].as_array().expect("items");
        assert_eq!(items.len(), want.len(), "{id}: {got}");
        for (g, w) in items.iter().zip(&want) {
            same_item(g, w);
        }
        if let Some(mut stdin) = child.stdin.take() {
            let _ = stdin.write_all(b"");
        }
        let _ = child.kill();
        let _ = child.wait();
    }
}
