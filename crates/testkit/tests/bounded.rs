//! A peer past its limit is killed with everything it started, and the report says what
//! each process was doing; a peer within its limit returns its output untouched.

use std::process::Command;
use std::time::{Duration, Instant};
use testkit::bounded;

fn alive(pid: u32) -> bool {
    // A zombie has no state worth waiting on: it is gone but for its parent's reaping.
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
        !s.rsplit_once(')')
            .is_some_and(|(_, r)| r.trim_start().starts_with('Z'))
    })
}

#[test]
fn a_peer_past_its_limit_is_killed_with_its_children_and_described() {
    // The peer starts a grandchild in a session of its own (as a browser does), stops
    // another (as a stray job-control signal would), prints their pids, and waits for ever.
    let mut cmd = Command::new("sh");
    cmd.args([
        "-c",
        "setsid sleep 1000 & a=$!; sleep 1000 & b=$!; kill -STOP $b; echo $a $b; echo waiting >&2; wait",
    ]);
    let began = Instant::now();
    let stuck = bounded::output(cmd, Duration::from_secs(2)).expect_err("it never ends");
    assert!(began.elapsed() < Duration::from_secs(30), "the limit holds");
    assert!(stuck.stderr.contains("waiting"), "{stuck}");
    let pids: Vec<u32> = stuck
        .stdout
        .split_whitespace()
        .map(|p| p.parse().expect("a pid"))
        .collect();
    assert_eq!(pids.len(), 2, "{stuck}");
    for pid in &pids {
        assert!(stuck.processes.contains(&format!("  {pid} ")), "{stuck}");
    }
    // T: stopped; t: stopped under a tracer (scripts/test runs every test under strace).
    let shown = |s: &str| {
        stuck
            .processes
            .contains(&format!("  {} state {s}", pids[1]))
    };
    assert!(
        shown("T") || shown("t"),
        "the stopped one is shown stopped: {stuck}"
    );
    let gone = Instant::now() + Duration::from_secs(10);
    while pids.iter().any(|p| alive(*p)) && Instant::now() < gone {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!pids.iter().any(|p| alive(*p)), "all killed: {stuck}");
}

#[test]
fn a_peer_within_its_limit_returns_its_output_and_status() {
    let mut cmd = Command::new("sh");
    cmd.args([
        "-c",
        "head -c 200000 /dev/zero | tr '\\0' x; echo err >&2; exit 3",
    ]);
    let out = bounded::output(cmd, Duration::from_secs(60)).expect("it ends");
    assert_eq!(out.status.code(), Some(3));
    assert_eq!(out.stdout.len(), 200_000, "a full pipe does not block it");
    assert_eq!(out.stderr, b"err\n");
}
