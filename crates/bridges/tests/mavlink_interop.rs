//! MAVLink 2 against pymavlink (installed by `scripts/setup-interop`): each side decodes what
//! the other signs, a wrong key is refused on both sides (and counted here), and a mission
//! upload runs the full handshake with a pymavlink vehicle over loopback UDP.

use bridges::mavlink::{
    command, guided, mission_items, Command, Geo, Link, MissionUpload, Rejection, UploadState,
    VehicleState,
};
use mavlink::dialects::common::{
    MavMessage, MavMissionResult, MavModeFlag, MavType, HEARTBEAT_DATA,
};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::process::{Command as Process, Stdio};
use std::time::Duration;

mod common;
use common::{python, root, run_script};

const KEY: [u8; 32] = [0x11; 32];
const WRONG: [u8; 32] = [0x22; 32];

fn hex(k: &[u8; 32]) -> String {
    k.iter().map(|b| format!("{b:02x}")).collect()
}

fn tool(args: &[&str]) -> Value {
    serde_json::from_slice(&run_script("mavlink_tool.py", args)).unwrap_or(Value::Null)
}

fn tmp(name: &str) -> String {
    std::env::temp_dir()
        .join(format!("gs-mav-{}-{name}", std::process::id()))
        .display()
        .to_string()
}

#[test]
fn we_read_what_pymavlink_signs_and_refuse_it_under_the_wrong_key() {
    let f = tmp("tele.bin");
    let _ = tool(&["encode", &hex(&KEY), &f]);
    let bytes = std::fs::read(&f).expect("frames");
    let mut link = Link::new(255, 190, Some(KEY), 0);
    let got: Vec<_> = link
        .decode(&bytes)
        .into_iter()
        .map(|r| r.expect("accepted"))
        .collect();
    assert_eq!(got.len(), 5);
    let mut state = VehicleState::default();
    for (h, m) in &got {
        assert_eq!(h.system_id, 7);
        assert!(state.apply(h, m));
    }
    let p = state.position.expect("position");
    assert_eq!(
        (p.lat_deg, p.lon_deg, p.alt_m),
        (43.7712345, 10.3456789, 120.5)
    );
    assert_eq!(state.velocity_ned, Some((-1.5, 3.2, -0.1)));
    assert_eq!(state.heading_deg, Some(273.5));
    assert_eq!(
        (state.battery_pct, state.voltage_v),
        (Some(64), Some(15.87))
    );
    assert_eq!(state.armed, Some(true));
    assert_eq!(state.last_ack, Some((400, 0)), "ARM_DISARM accepted");
    assert_eq!(state.mission_result, Some(0));
    let tok = state.token("uav-1", tbcspn::Time::ZERO);
    assert_eq!(
        tok.payload.get("battery_pct"),
        Some(&tbcspn::Value::Int(64))
    );
    assert_eq!(link.stats.accepted, 5);
    // The wrong key: every frame refused, and counted (the crate alone would drop them silently).
    let mut wrong = Link::new(255, 190, Some(WRONG), 0);
    let refused = wrong.decode(&bytes);
    assert_eq!(refused.len(), 5);
    assert!(refused
        .iter()
        .all(|r| matches!(r, Err(Rejection::BadSignature { system: 7, .. }))));
    assert_eq!((wrong.stats.bad_signature, wrong.stats.accepted), (5, 0));
    // Unsigned frames on a signed link are refused too.
    let u = tmp("unsigned.bin");
    let _ = tool(&["encode", "none", &u]);
    let mut signed = Link::new(255, 190, Some(KEY), 0);
    assert!(signed
        .decode(&std::fs::read(&u).expect("frames"))
        .iter()
        .all(|r| matches!(r, Err(Rejection::Unsigned { .. }))));
    assert_eq!(signed.stats.unsigned, 5);
}

fn ours(link: &mut Link) -> Vec<u8> {
    let target = (7, 1);
    let mut out = Vec::new();
    out.extend(link.encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        base_mode: MavModeFlag::empty(),
        ..Default::default()
    })));
    out.extend(link.encode(&command(target, Command::Arm)));
    out.extend(link.encode(&guided(
        target,
        Geo {
            lat_deg: 43.7712345,
            lon_deg: 10.3456789,
            alt_m: 60.0,
        },
    )));
    let items = mission_items(
        target,
        &[Geo {
            lat_deg: 43.77,
            lon_deg: 10.34,
            alt_m: 50.0,
        }],
    );
    out.extend(link.encode(&MavMessage::MISSION_ITEM_INT(items[0].clone())));
    out
}

#[test]
fn pymavlink_reads_what_we_sign_and_refuses_it_under_the_wrong_key() {
    let f = tmp("ours.bin");
    std::fs::write(&f, ours(&mut Link::new(255, 190, Some(KEY), 0))).expect("write");
    let v = tool(&["decode", &hex(&KEY), &f]);
    let m = v["messages"].as_array().expect("messages");
    assert_eq!(m.len(), 4, "{v}");
    assert!(m.iter().all(|x| x["signed"] == true));
    assert_eq!(m[0]["mavpackettype"], "HEARTBEAT");
    assert_eq!(
        (
            m[1]["mavpackettype"].as_str(),
            m[1]["command"].as_u64(),
            m[1]["param1"].as_f64()
        ),
        (Some("COMMAND_LONG"), Some(400), Some(1.0))
    );
    assert_eq!(
        (
            m[2]["lat_int"].as_i64(),
            m[2]["lon_int"].as_i64(),
            m[2]["alt"].as_f64()
        ),
        (Some(437712345), Some(103456789), Some(60.0))
    );
    assert_eq!(
        (
            m[3]["x"].as_i64(),
            m[3]["y"].as_i64(),
            m[3]["command"].as_u64()
        ),
        (Some(437700000), Some(103400000), Some(16))
    );
    let v = tool(&["decode", &hex(&WRONG), &f]);
    assert_eq!(v["messages"].as_array().map(Vec::len), Some(0));
    assert_eq!(v["bad_signature"], 4);
    // Unsigned, on an unsigned link: pymavlink reads it as plain MAVLink 2.
    let u = tmp("ours-unsigned.bin");
    std::fs::write(&u, ours(&mut Link::new(255, 190, None, 0))).expect("write");
    let v = tool(&["decode", "none", &u]);
    let m = v["messages"].as_array().expect("messages");
    assert_eq!(m.len(), 4, "{v}");
    assert!(m.iter().all(|x| x["signed"] == false));
    assert_eq!(m[2]["lat_int"].as_i64(), Some(437712345));
}

#[test]
fn a_mission_upload_completes_the_handshake_with_a_pymavlink_vehicle() {
    let port = {
        let s = UdpSocket::bind("127.0.0.1:0").expect("bind");
        s.local_addr().expect("addr").port()
    };
    let mut child = Process::new(python())
        .arg(root().join("scripts/interop/mavlink_tool.py"))
        .args(["vehicle", &hex(&KEY), &port.to_string()])
        .stdout(Stdio::piped())
        .spawn()
        .expect("vehicle starts");
    let mut lines = BufReader::new(child.stdout.take().expect("stdout")).lines();
    assert!(lines
        .next()
        .and_then(Result::ok)
        .is_some_and(|l| l.contains("ready")));
    let sock = UdpSocket::bind("127.0.0.1:0").expect("bind");
    sock.set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    let vehicle = format!("127.0.0.1:{port}");
    let mut link = Link::new(255, 190, Some(KEY), 0);
    let waypoints: Vec<Geo> = (0..5)
        .map(|i| Geo {
            lat_deg: 43.77 + i as f64 * 0.001,
            lon_deg: 10.34,
            alt_m: 40.0 + i as f64 * 5.0,
        })
        .collect();
    let mut upload = MissionUpload::new((7, 1), mission_items((7, 1), &waypoints));
    sock.send_to(&link.encode(&upload.start()), &vehicle)
        .expect("send");
    let mut buf = [0u8; 2048];
    while !matches!(upload.state, UploadState::Done { .. }) {
        let (n, _) = sock.recv_from(&mut buf).expect("the vehicle answers");
        for (_, m) in link.decode(&buf[..n]).into_iter().flatten() {
            if let Some(reply) = upload.on(&m) {
                sock.send_to(&link.encode(&reply), &vehicle).expect("send");
            }
        }
    }
    assert_eq!(
        upload.state,
        UploadState::Done {
            result: MavMissionResult::MAV_MISSION_ACCEPTED
        }
    );
    let report: Value =
        serde_json::from_str(&lines.next().and_then(Result::ok).expect("report")).expect("json");
    let _ = child.wait();
    let items = report["items"].as_array().expect("items");
    assert_eq!(items.len(), 5);
    for (i, (it, w)) in items.iter().zip(&waypoints).enumerate() {
        assert_eq!(it["seq"], i as u64);
        assert_eq!(it["x"].as_i64(), Some((w.lat_deg * 1e7).round() as i64));
        assert_eq!(it["z"].as_f64(), Some(w.alt_m));
        assert_eq!(it["signed"], true);
    }
    assert_eq!(report["bad_signature"], 0);
    assert_eq!(link.stats.bad_signature, 0);
}
