//! ROS 2 against Eclipse Cyclone DDS (Python, installed by `scripts/setup-interop`): a stock
//! DDS participant, pinned to 127.0.0.1, receives our goals and we receive its odometry.

use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use ugvlink::{Time, UgvLink};

use testkit::root;

fn python() -> PathBuf {
    testkit::python("import cyclonedds")
}

#[test]
fn cyclone_receives_our_goals_and_we_receive_its_odometry() {
    let domain = 37;
    // Goals out.
    let mut listener = Command::new(python())
        .arg(root().join("scripts/interop/ros2_tool.py"))
        .args(["listen", &domain.to_string(), "3"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("cyclone listener");
    let (tx, rx) = mpsc::channel();
    let stdout = listener.stdout.take().expect("stdout");
    std::thread::spawn(move || {
        for l in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(l);
        }
    });
    assert!(rx
        .recv_timeout(Duration::from_secs(20))
        .is_ok_and(|l| l.contains("ready")));
    let link = UgvLink::loopback(domain, "ugv_1").expect("link");
    let mut got: Vec<Value> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(25);
    let mut k = 0;
    while got.len() < 3 && Instant::now() < deadline {
        k += 1;
        link.send_goal("map", 416.0, -20.0 - k as f64, Time { sec: k, nanosec: 0 })
            .expect("publish");
        while let Ok(l) = rx.recv_timeout(Duration::from_millis(200)) {
            got.push(serde_json::from_str(&l).expect("json"));
        }
    }
    let _ = listener.wait();
    assert!(got.len() >= 3, "cyclone received {} goals", got.len());
    for g in &got {
        assert_eq!(g["frame_id"], "map");
        assert_eq!(g["x"], 416.0);
        assert_eq!(
            g["y"].as_f64(),
            Some(-20.0 - g["sec"].as_f64().unwrap_or_default())
        );
        assert_eq!(g["w"], 1.0);
    }
    // Odometry in.
    let mut talker = Command::new(python())
        .arg(root().join("scripts/interop/ros2_tool.py"))
        .args(["odom", &domain.to_string(), "15"])
        .spawn()
        .expect("cyclone talker");
    let mut odom = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(25);
    while odom.len() < 3 && Instant::now() < deadline {
        odom.extend(link.odometry());
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = talker.wait();
    assert!(
        odom.len() >= 3,
        "we received {} odometry messages",
        odom.len()
    );
    for o in &odom {
        assert_eq!(o.child_frame_id, "ugv_1/base_link");
        assert_eq!(o.header.frame_id, "map");
        assert_eq!(
            o.pose.pose.position.x,
            10.0 + (o.header.stamp.sec - 100) as f64
        );
        assert_eq!(o.pose.covariance.0[0], 0.25);
        assert_eq!(o.twist.twist.linear.x, 2.5);
        assert_eq!(o.header.stamp.nanosec, 500);
    }
}
