//! What this crate binds: 127.0.0.1 only. In a test binary of its own, so that no other
//! test's sockets (the UGV's DDS participant among them) are in the process while it looks.

mod common;
use common::opts;

/// The local addresses of this process's UDP sockets, from /proc (Linux): every socket our
/// file descriptors hold, matched by inode against /proc/net/udp and udp6.
fn udp_binds() -> Vec<String> {
    let inodes: std::collections::BTreeSet<String> = std::fs::read_dir("/proc/self/fd")
        .expect("fds")
        .filter_map(|e| std::fs::read_link(e.ok()?.path()).ok())
        .filter_map(|l| {
            let s = l.to_string_lossy().to_string();
            s.strip_prefix("socket:[")?
                .strip_suffix(']')
                .map(str::to_string)
        })
        .collect();
    let mut out = Vec::new();
    for table in ["/proc/net/udp", "/proc/net/udp6"] {
        let text = std::fs::read_to_string(table).unwrap_or_default();
        for line in text.lines().skip(1) {
            let cols: Vec<&str> = line.split_whitespace().collect();
            if cols.len() > 9 && inodes.contains(cols[9]) {
                out.push(cols[1].to_string());
            }
        }
    }
    out
}

/// Our own ingress and vehicle sockets bind 127.0.0.1 and nothing else: during a run of the
/// sensor feeds and the MAVLink links on the wire, every UDP socket this process holds has
/// the loopback address (0100007F in /proc/net/udp), none 0.0.0.0. (The UGV's DDS
/// participant is left out: RustDDS 0.15.1 binds its listeners to 0.0.0.0 whatever it is
/// told; see docs/bridges.md.)
#[test]
fn every_socket_of_the_sensor_feeds_and_mavlink_links_binds_loopback_only() {
    let cond = sim::condition::scenario("sim-nominal").expect("scenario");
    let uavs: Vec<sim::condition::VehicleSpec> = cond
        .fleet
        .iter()
        .filter(|v| v.kind == agents::workers::VehicleKind::Uav)
        .cloned()
        .collect();
    let before = udp_binds();
    let mut w = wire::SimWire::vehicles_only(&uavs, 48).expect("sockets");
    w.sensors = Some(wire::SensorWire::new().expect("sockets"));
    // The UAVs' ground channels and a node's link to an autopilot it does not simulate.
    let station = std::net::UdpSocket::bind("127.0.0.1:0").expect("station");
    let gcs = station.local_addr().expect("addr");
    w.vehicles.show_to(gcs).expect("ground channels");
    let _autopilot = wire::autopilot::AutopilotLink::open(gcs, 9, None).expect("autopilot link");
    let during = udp_binds();
    let ours: Vec<&String> = during.iter().filter(|a| !before.contains(a)).collect();
    assert!(
        ours.len() >= 5 + 2 * uavs.len(),
        "the feeds, the sensors' side, the node's link, each UAV's, their ground channels and the autopilot link: {ours:?}"
    );
    for a in &ours {
        assert!(
            a.starts_with("0100007F:"),
            "a socket bound beyond loopback: {a} (all: {ours:?})"
        );
    }
    let r = sim::simulate_with(&cond, &opts(), None, Some(&mut w));
    assert!(r.is_ok());
    let after = udp_binds();
    for a in after.iter().filter(|a| !before.contains(a)) {
        assert!(a.starts_with("0100007F:"), "{a}");
    }
}
