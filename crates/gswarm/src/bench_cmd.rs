//! `gswarm bench scale`: the coordination overhead from 10 to 10,000 vehicles, hierarchical
//! against flat routing; a table, JSON, log-log plots and the fitted slopes.

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use mesh::deploy::Routing;
use mesh::scale::{loglog_slope, plot, run, ScalePoint};
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Per sensor event: messages, bytes, processing time and report-to-task latency for
    /// swarms of 10, 100, 1,000 and 10,000 vehicles.
    Scale(ScaleArgs),
}

#[derive(Args, Debug)]
pub struct ScaleArgs {
    /// Where to write scale.json and the plots.
    #[arg(long, default_value = "scale-report")]
    pub out: PathBuf,
    /// The largest swarm: 10, 100, 1000, 10000 or 100000 vehicles.
    #[arg(long, default_value_t = 10_000, value_parser = power_of_ten)]
    pub max: usize,
    /// Targets per sector, each three sensor reports (1 to 1000).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u16).range(1..=1000))]
    pub targets: u16,
    /// Print scale.json to standard output instead of the table.
    #[arg(long)]
    pub json: bool,
    /// `local`: the in-process router (to 10,000 vehicles); `zenoh`: every node its own
    /// Zenoh session, all clients of one Zenoh router on 127.0.0.1 (to 1,000 vehicles here).
    #[arg(long, value_enum, default_value_t = crate::choices::BusArg::Local)]
    pub bus: crate::choices::BusArg,
}

/// A swarm size the study has a point for.
fn power_of_ten(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if [10, 100, 1_000, 10_000, 100_000].contains(&n) => Ok(n),
        _ => Err("a power of ten: 10, 100, 1000, 10000 or 100000".into()),
    }
}

/// The CPU seconds this process has used, all threads (the middleware's too): the sum of
/// every thread's time on CPU from /proc/self/task/*/schedstat (nanoseconds; Zenoh's runtime
/// threads live as long as the process, so none of their time is lost to an exit), or utime
/// and stime from /proc/self/stat (ticks of 1/100 s) where schedstat is missing.
fn process_cpu_s() -> f64 {
    let threads: f64 = std::fs::read_dir("/proc/self/task")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|t| std::fs::read_to_string(t.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .sum();
    if threads > 0.0 {
        return threads / 1e9;
    }
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = after.split_whitespace().collect();
    // After the command name: state is field 3, utime 14 and stime 15 (1-based).
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

fn zenoh_point(
    spec: &netspec::NetSpec,
    n: usize,
    routing: Routing,
    targets: usize,
) -> Result<ScalePoint> {
    let fabric = zenohlink::fabric::Fabric::open(
        &zenohlink::loopback_endpoint()?,
        mesh::scale::nodes_for(n),
    )
    .map_err(|e| anyhow::anyhow!("{e}"))?;
    let started = std::time::Instant::now();
    let wall = move || started.elapsed().as_secs_f64();
    mesh::scale::run_on(fabric, spec, n, routing, targets, &process_cpu_s, &wall)
        .map_err(|e| anyhow::anyhow!("{e}"))
}

/// A per-event figure of one scale point.
type Metric = dyn Fn(&ScalePoint) -> f64;

pub fn bench(c: BenchCommand) -> Result<()> {
    let BenchCommand::Scale(a) = c;
    let spec = scenario::coastal_net().map_err(|e| anyhow::anyhow!("{e}"))?;
    let sizes: Vec<usize> = [10, 100, 1_000, 10_000, 100_000]
        .into_iter()
        .filter(|n| *n <= a.max)
        .collect();
    let bar = indicatif::ProgressBar::new((sizes.len() * 2) as u64);
    if a.json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let mut points: Vec<ScalePoint> = Vec::new();
    let started = std::time::Instant::now();
    let clock = move || started.elapsed().as_secs_f64();
    for n in &sizes {
        for routing in [Routing::Hierarchical, Routing::Flat] {
            bar.set_message(format!("{n} vehicles, {routing:?}"));
            points.push(match a.bus {
                crate::choices::BusArg::Local => {
                    run(&spec, *n, routing, usize::from(a.targets), &clock)
                        .map_err(|e| anyhow::anyhow!("{e}"))?
                }
                crate::choices::BusArg::Zenoh => {
                    zenoh_point(&spec, *n, routing, usize::from(a.targets))?
                }
            });
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    let slope = |r: Routing, f: &dyn Fn(&ScalePoint) -> f64| {
        loglog_slope(
            &points
                .iter()
                .filter(|p| p.routing == r)
                .map(|p| (p.vehicles as f64, f(p)))
                .collect::<Vec<_>>(),
        )
    };
    let metrics: [(&str, &Metric); 4] = [
        ("messages", &|p| p.messages_per_event),
        ("bytes", &|p| p.bytes_per_event),
        ("cpu_us", &|p| p.cpu_us_per_event),
        ("latency_us", &|p| p.latency_us),
    ];
    let slopes: serde_json::Value = metrics
        .iter()
        .map(|(name, f)| {
            (name.to_string(), serde_json::json!({"hierarchical": slope(Routing::Hierarchical, *f), "flat": slope(Routing::Flat, *f)}))
        })
        .collect::<serde_json::Map<_, _>>()
        .into();
    std::fs::create_dir_all(&a.out).with_context(|| a.out.display().to_string())?;
    let report = serde_json::json!({"points": points, "slopes": slopes});
    std::fs::write(
        a.out.join("scale.json"),
        serde_json::to_string_pretty(&report)?,
    )?;
    for (name, f) in metrics {
        std::fs::write(
            a.out.join(format!("scale-{name}.svg")),
            plot(&points, name, f).map_err(|e| anyhow::anyhow!("plotting {name}: {e}"))?,
        )?;
    }
    if a.json {
        outln!("{report}")?;
        return Ok(());
    }
    outln!("vehicles  sectors  nodes   routing       events  msgs/event  bytes/event  cpu µs/event  latency µs  missions  tasks")?;
    for p in &points {
        outln!(
            "{:<9} {:<8} {:<7} {:<13} {:<7} {:<11.2} {:<12.0} {:<13.1} {:<11.1} {:<9} {}",
            p.vehicles,
            p.sectors,
            p.nodes,
            format!("{:?}", p.routing).to_lowercase(),
            p.sensor_events,
            p.messages_per_event,
            p.bytes_per_event,
            p.cpu_us_per_event,
            p.latency_us,
            p.missions,
            p.tasks
        )?;
    }
    outln!("log-log slopes of the per-event cost against vehicles:")?;
    for (name, _) in metrics {
        outln!(
            "  {name:<11} hierarchical {:>6.3}   flat {:>6.3}",
            slopes[name]["hierarchical"].as_f64().unwrap_or(f64::NAN),
            slopes[name]["flat"].as_f64().unwrap_or(f64::NAN)
        )?;
    }
    outln!(
        "written: {}/scale.json and scale-{{messages,bytes,cpu_us,latency_us}}.svg",
        a.out.display()
    )?;
    Ok(())
}
