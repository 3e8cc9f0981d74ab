//! `gswarm node --config FILE`: one node of a distributed deployment on Zenoh.
//!
//! ```toml
//! role = "sector"              # router | sector | command | vehicle | gateway
//! sector = "s0"                # sector, vehicle and gateway
//! slot = 0                     # vehicle: 0, 1 UAVs; 2.. UGVs
//! routing = "hierarchical"     # or "flat"
//! endpoint = "tcp/127.0.0.1:7447"   # the router listens here, the others connect
//! skew_bound_s = 0.5           # sector: windows shrunk by twice this (crates/mesh/src/skew.rs)
//! run_s = 30                   # then exit
//! start_s = 2                  # gateway: first report this long after start
//! sectors = ["s0", "s1"]       # command: whom to send heartbeats
//! clock_s = 8                  # scenario time at start (heartbeats, watchdogs)
//! ```
//!
//! Each node prints what it does as JSON lines on standard output (`mission`, `task`,
//! `forwarded`, `report`).

use anyhow::{anyhow, bail, Context, Result};
use mesh::bus::Bus;
use mesh::deploy::{CommandNode, Routing, SectorNode, VehicleNode};
use serde::Deserialize;
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};
use zenohlink::{Join, ZenohBus};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct NodeConfig {
    role: String,
    #[serde(default)]
    sector: String,
    #[serde(default)]
    slot: usize,
    #[serde(default = "hierarchical")]
    routing: String,
    #[serde(default = "endpoint")]
    endpoint: String,
    #[serde(default)]
    skew_bound_s: f64,
    #[serde(default = "run_s")]
    run_s: f64,
    #[serde(default = "start_s")]
    start_s: f64,
    /// Command: the sectors it sends heartbeats to.
    #[serde(default)]
    sectors: Vec<String>,
    /// The scenario time at this process's start (command heartbeats and vehicle
    /// watchdogs count from it; the gateways' reports start at 10 s).
    #[serde(default = "clock_s")]
    clock_s: f64,
}

fn clock_s() -> f64 {
    10.0 - start_s()
}

fn hierarchical() -> String {
    "hierarchical".into()
}
fn endpoint() -> String {
    "tcp/127.0.0.1:7447".into()
}
fn run_s() -> f64 {
    30.0
}
fn start_s() -> f64 {
    2.0
}

fn say(v: serde_json::Value) {
    let mut o = std::io::stdout();
    let _ = writeln!(o, "{v}");
    let _ = o.flush();
}

pub fn run(path: &Path) -> Result<()> {
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    let c: NodeConfig = toml::from_str(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    if !(c.endpoint.starts_with("tcp/127.") || c.endpoint.starts_with("tcp/localhost:")) {
        eprintln!(
            "gswarm node: endpoint {} is beyond this machine",
            c.endpoint
        );
    }
    let routing = match c.routing.as_str() {
        "hierarchical" => Routing::Hierarchical,
        "flat" => Routing::Flat,
        r => bail!("{}: routing `{r}`: hierarchical or flat", path.display()),
    };
    let join = if c.role == "router" {
        Join::Router {
            listen: c.endpoint.clone(),
        }
    } else {
        Join::Client {
            connect: c.endpoint.clone(),
        }
    };
    let mut bus = ZenohBus::open(&join, 0).map_err(|e| anyhow!("{e}"))?;
    let deadline = Instant::now() + Duration::from_secs_f64(c.run_s);
    let spec = scenario::coastal_net().map_err(|e| anyhow!("{e}"))?;
    let spec = if c.skew_bound_s > 0.0 {
        mesh::skew::conservative(
            &spec,
            tbcspn::Span::from_secs_f64(c.skew_bound_s).ok_or_else(|| anyhow!("skew_bound_s"))?,
        )
    } else {
        spec
    };
    say(
        serde_json::json!({"node": c.role, "sector": c.sector, "slot": c.slot, "routing": c.routing, "up": true}),
    );
    match c.role.as_str() {
        "router" => {
            while Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(100));
            }
        }
        "sector" => {
            let mut node = SectorNode::new(&spec, &c.sector).map_err(|e| anyhow!("{e}"))?;
            for e in node.subscriptions(routing) {
                bus.subscribe(0, &e);
            }
            let mut second = Instant::now();
            while Instant::now() < deadline {
                bus.wait(Duration::from_millis(100));
                for (key, p) in bus.take(0) {
                    for (k, body) in node.on(&key, &p) {
                        say(serde_json::json!({"forwarded": k}));
                        bus.put(&k, &body);
                    }
                }
                // What the command node has not acknowledged goes again, once a second.
                if second.elapsed() >= Duration::from_secs(1) {
                    second = Instant::now();
                    for (k, body) in node.resend() {
                        bus.put(&k, &body);
                    }
                }
            }
        }
        "command" => {
            let mut node = CommandNode::new(&spec).map_err(|e| anyhow!("{e}"))?;
            for e in CommandNode::subscriptions(routing) {
                bus.subscribe(0, &e);
            }
            let sectors: Vec<String> = c.sectors.clone();
            let started = Instant::now();
            let mut second = Instant::now();
            while Instant::now() < deadline {
                if second.elapsed() >= Duration::from_secs(1) {
                    second = Instant::now();
                    let at = c.clock_s + started.elapsed().as_secs_f64();
                    for (k, body) in CommandNode::heartbeats(&sectors, at) {
                        bus.put(&k, &body);
                    }
                }
                bus.wait(Duration::from_millis(100));
                for (key, p) in bus.take(0) {
                    let (out, happened) = node.on(&key, &p);
                    for h in happened {
                        if let mesh::deploy::Happening::Mission {
                            mission_id, target, ..
                        } = h
                        {
                            say(serde_json::json!({"mission": mission_id, "target": target}));
                        }
                    }
                    for (k, body) in out {
                        say(serde_json::json!({"task_sent": k}));
                        bus.put(&k, &body);
                    }
                }
            }
        }
        "vehicle" => {
            let mut node = VehicleNode::new(&c.sector, c.slot);
            for e in node.subscriptions(routing) {
                bus.subscribe(0, &e);
            }
            let started = Instant::now();
            while Instant::now() < deadline {
                bus.wait(Duration::from_millis(100));
                let now = c.clock_s + started.elapsed().as_secs_f64();
                if let Some(mesh::deploy::Happening::Fallback { vehicle, at }) = node.tick(now) {
                    say(serde_json::json!({"fallback": vehicle, "at": at}));
                }
                for (key, p) in bus.take(0) {
                    if let Some(mesh::deploy::Happening::Task {
                        vehicle,
                        mission_id,
                    }) = node.on(&key, &p)
                    {
                        say(serde_json::json!({"task": mission_id, "vehicle": vehicle}));
                    }
                }
            }
        }
        "gateway" => {
            // The sector's sensors: one target's radar, RF and EO reports, in real time
            // from `start_s` (the coastal nominal geometry, its times kept relative).
            let k: usize = c.sector.trim_start_matches('s').parse().unwrap_or(0);
            let started = Instant::now();
            for (at, modality, line) in mesh::scale::burst(k, 0, 10.0) {
                let due = Duration::from_secs_f64(c.start_s + (at - 10.0));
                if let Some(wait) = due.checked_sub(started.elapsed()) {
                    std::thread::sleep(wait);
                }
                let key = mesh::keys::sensor(&c.sector, modality);
                bus.put(&key, line.as_bytes());
                say(serde_json::json!({"report": key}));
            }
            while Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(100));
            }
        }
        r => bail!(
            "{}: role `{r}`: router, sector, command, vehicle or gateway",
            path.display()
        ),
    }
    Ok(())
}
