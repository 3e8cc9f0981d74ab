//! The scale study: a deployment of `vehicles` vehicles (10 per sector, each sector with its
//! own radar, RF receiver and the EO of its UAVs: sensors scale with the swarm), driven by the
//! same number of sensor events per sector, under hierarchical and flat routing. Per sensor
//! event it measures the messages delivered, their bytes, the processing time of the whole
//! deployment (single-threaded, so wall time is CPU time), and the time from the report that
//! completes a target's evidence to its mission being released and tasked.

use crate::bus::{Bus, LocalBus};
use crate::deploy::{Deployment, Happening, Routing};
use netspec::{draft_line, NetSpec};
use serde::Serialize;
use tbcspn::{Payload, Position, Span, Time, TokenDraft, TokenHead, Topic, Value};

pub const PER_SECTOR: usize = 10;

#[derive(Clone, Debug, Serialize)]
pub struct ScalePoint {
    pub vehicles: usize,
    pub sectors: usize,
    pub nodes: usize,
    pub routing: Routing,
    pub sensor_events: u64,
    pub messages_per_event: f64,
    pub bytes_per_event: f64,
    pub cpu_us_per_event: f64,
    /// Mean time from the completing report to the tasks being delivered.
    pub latency_us: f64,
    pub missions: usize,
    pub tasks: usize,
}

fn draft(
    label: &str,
    topic: &str,
    source: &str,
    t: f64,
    ttl: f64,
    conf: f64,
    fields: Vec<(&str, Value)>,
) -> TokenDraft {
    TokenDraft {
        head: TokenHead::new(label, vec![Topic::new(topic)], source),
        confidence: conf,
        t: Time::from_secs_f64(t).unwrap_or(Time::ZERO),
        ttl: Span::from_secs_f64(ttl).unwrap_or(Span::ZERO),
        payload: Payload::new(
            fields
                .into_iter()
                .map(|(k, v)| (std::sync::Arc::from(k), v))
                .collect(),
        ),
    }
}

/// One target's three reports in sector `k` at `t0`: radar, RF on the same bearing, EO in the
/// window (the coastal nominal geometry).
pub fn burst(k: usize, j: usize, t0: f64) -> [(f64, &'static str, String); 3] {
    let p = Position {
        e_m: 800.0,
        n_m: 2400.0,
        u_m: 120.0,
    };
    let eo = Position {
        e_m: 820.0,
        n_m: 2380.0,
        u_m: 118.0,
    };
    reports(&format!("trk-s{k}-{j}"), p, 20.0, eo, t0)
}

/// The same target's reports at bearing `bearing_deg` from a shared site, at the nominal
/// range: the radar on the bearing, the RF line of bearing 1.5° off it, the EO fix 20 m
/// from the radar's.
pub fn burst_at(track: &str, bearing_deg: f64, t0: f64) -> [(f64, &'static str, String); 3] {
    let at = |b: f64, r: f64, u: f64| {
        let b = b.to_radians();
        Position {
            e_m: r * b.sin(),
            n_m: r * b.cos(),
            u_m: u,
        }
    };
    let radar = at(bearing_deg, 2530.0, 120.0);
    let eo = at(bearing_deg + 0.3, 2515.0, 118.0);
    reports(track, radar, bearing_deg + 1.5, eo, t0)
}

fn reports(
    track: &str,
    radar_pos: Position,
    rf_bearing_deg: f64,
    eo_pos: Position,
    t0: f64,
) -> [(f64, &'static str, String); 3] {
    let p = Value::Pos(radar_pos);
    let radar = draft(
        "RadarTrack",
        "sensor/radar",
        "radar/1",
        t0,
        30.0,
        0.72,
        vec![
            ("track_id", Value::str(track)),
            ("altitude_m", Value::Float(120.0)),
            ("speed_mps", Value::Float(18.0)),
            ("pos", p.clone()),
        ],
    );
    let rf = draft(
        "RfDetection",
        "sensor/rf",
        "rf/1",
        t0 + 1.5,
        30.0,
        0.65,
        vec![
            ("band", Value::str("2.4GHz")),
            ("signature", Value::str("ocusync-like-fhss")),
            ("bearing_deg", Value::Float(rf_bearing_deg)),
            ("remote_id", Value::Bool(false)),
        ],
    );
    let eo = draft(
        "EoDetection",
        "sensor/eo",
        "eo/1",
        t0 + 8.0,
        20.0,
        0.9,
        vec![
            ("class", Value::str("small_uav")),
            ("class_likelihood", Value::Float(0.86)),
            ("pos", Value::Pos(eo_pos)),
        ],
    );
    let line = |d: &TokenDraft| draft_line(d.t, d);
    [
        (t0, "radar", line(&radar)),
        (t0 + 1.5, "rf", line(&rf)),
        (t0 + 8.0, "eo", line(&eo)),
    ]
}

/// Runs `bursts_per_sector` targets in every sector, one after another in time, on the
/// in-process bus. `clock` reads seconds from any fixed origin; the bus is single-threaded,
/// so its wall time is its CPU time and one clock serves both. The crate reads no clock of
/// its own: the caller passes one.
pub fn run(
    spec: &NetSpec,
    vehicles: usize,
    routing: Routing,
    bursts_per_sector: usize,
    clock: &dyn Fn() -> f64,
) -> Result<ScalePoint, crate::deploy::DeployError> {
    run_on(
        LocalBus::new(),
        spec,
        vehicles,
        routing,
        bursts_per_sector,
        clock,
        clock,
    )
}

/// The nodes a deployment of `vehicles` vehicles has: sectors, the command node, vehicles.
pub fn nodes_for(vehicles: usize) -> usize {
    let sectors = vehicles.div_ceil(PER_SECTOR).max(1);
    sectors + 1 + sectors * PER_SECTOR.min(vehicles)
}

/// [`run`] on any bus; `cpu_s` reads the CPU seconds the whole deployment has used (on a
/// middleware with threads of its own, the process's CPU time, not the wall clock), and
/// `wall_s` the wall clock the latencies are measured on.
pub fn run_on<B: Bus>(
    bus: B,
    spec: &NetSpec,
    vehicles: usize,
    routing: Routing,
    bursts_per_sector: usize,
    cpu_s: &dyn Fn() -> f64,
    wall_s: &dyn Fn() -> f64,
) -> Result<ScalePoint, crate::deploy::DeployError> {
    let sectors = vehicles.div_ceil(PER_SECTOR).max(1);
    let mut d = Deployment::new(bus, routing, spec, sectors, PER_SECTOR.min(vehicles))?;
    let mut events = 0u64;
    let mut latency = 0.0;
    let mut completions = 0u64;
    let cpu0 = cpu_s();
    for j in 0..bursts_per_sector {
        // Targets 60 s apart, so each sector's tokens expire between them.
        let t0 = 10.0 + 60.0 * j as f64;
        d.summaries(Time::from_secs_f64(t0).unwrap_or(Time::ZERO));
        d.pump();
        for step in 0..3 {
            for k in 0..sectors {
                let b = burst(k, j, t0);
                let (_, modality, line) = &b[step];
                let before = d.happened.len();
                let t = wall_s();
                d.sense(k, modality, line);
                d.pump();
                events += 1;
                if step == 2
                    && d.happened[before..]
                        .iter()
                        .any(|h| matches!(h, Happening::Task { .. }))
                {
                    latency += wall_s() - t;
                    completions += 1;
                }
            }
        }
    }
    let secs = cpu_s() - cpu0;
    let st = d.bus.stats();
    let missions = d
        .happened
        .iter()
        .filter(|h| matches!(h, Happening::Mission { .. }))
        .count();
    let tasks = d
        .happened
        .iter()
        .filter(|h| matches!(h, Happening::Task { .. }))
        .count();
    Ok(ScalePoint {
        vehicles: sectors * PER_SECTOR.min(vehicles),
        sectors,
        nodes: sectors + 1 + d.vehicles.len(),
        routing,
        sensor_events: events,
        messages_per_event: st.messages as f64 / events as f64,
        bytes_per_event: st.bytes as f64 / events as f64,
        cpu_us_per_event: secs * 1e6 / events as f64,
        latency_us: if completions > 0 {
            latency * 1e6 / completions as f64
        } else {
            f64::NAN
        },
        missions,
        tasks,
    })
}

/// One target's passage through the mesh: what the report completing its evidence cost, from
/// its publication until nothing it caused is in flight (its ConfirmedThreat forwarded and
/// acknowledged, the mission released, every task delivered).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Passage {
    pub latency_s: f64,
    /// Publications on the way, the report's own included; each but the report is sealed
    /// by its sender.
    pub puts: u64,
    /// Copies delivered; each is opened (its seal checked) by its receiver.
    pub messages: u64,
    /// Their bytes, keys included.
    pub bytes: u64,
}

#[derive(Debug)]
pub enum PassageError {
    Deploy(crate::deploy::DeployError),
    /// The report that should have completed target `target`'s evidence tasked no vehicle:
    /// the latency of nothing is not a latency.
    NoTask {
        target: usize,
    },
}

impl std::fmt::Display for PassageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PassageError::Deploy(e) => write!(f, "{e}"),
            PassageError::NoTask { target } => {
                write!(f, "target {target}: its EO report tasked no vehicle")
            }
        }
    }
}

impl std::error::Error for PassageError {}

/// Observation → released mission through one sector, its command node and the net's fleet on
/// `bus`, target after target (60 s apart in the nodes' time, so each target's tokens have
/// expired before the next): each target's radar and RF reports go first, untimed, then its
/// EO report is timed on `clock` (seconds from any origin) from its publication until the
/// deployment is quiet again. `warmup` targets run first and are not returned. The mission
/// is released by the command node's standing authority, as in every simulated deployment:
/// no human wait.
pub fn passages<B: Bus>(
    bus: B,
    spec: &NetSpec,
    routing: Routing,
    warmup: usize,
    targets: usize,
    clock: &dyn Fn() -> f64,
) -> Result<Vec<Passage>, PassageError> {
    let fleet = spec.roles.fleet.len().max(1);
    let mut d = Deployment::new(bus, routing, spec, 1, fleet).map_err(PassageError::Deploy)?;
    let mut out = Vec::with_capacity(targets);
    for j in 0..warmup + targets {
        let t0 = 10.0 + 60.0 * j as f64;
        d.summaries(Time::from_secs_f64(t0).unwrap_or(Time::ZERO));
        d.pump();
        let [radar, rf, (_, eo_modality, eo_line)] = burst(0, j, t0);
        for (_, modality, line) in [radar, rf] {
            d.sense(0, modality, &line);
            d.pump();
        }
        let before = d.happened.len();
        let st = d.bus.stats();
        let t = clock();
        complete_evidence(&mut d, eo_modality, &eo_line);
        let latency_s = clock() - t;
        let after = d.bus.stats();
        if !d.happened[before..]
            .iter()
            .any(|h| matches!(h, Happening::Task { .. }))
        {
            return Err(PassageError::NoTask { target: j });
        }
        if j >= warmup {
            out.push(Passage {
                latency_s,
                puts: after.puts - st.puts,
                messages: after.messages - st.messages,
                bytes: after.bytes - st.bytes,
            });
        }
    }
    Ok(out)
}

/// The summed latency of `targets` [`passages`] (no warm-up): what a benchmark's timer
/// reads for that many iterations.
pub fn passages_time<B: Bus>(
    bus: B,
    spec: &NetSpec,
    targets: usize,
    clock: &dyn Fn() -> f64,
) -> Result<std::time::Duration, PassageError> {
    let ps = passages(bus, spec, Routing::Hierarchical, 0, targets, clock)?;
    Ok(ps
        .iter()
        .map(|p| std::time::Duration::from_secs_f64(p.latency_s.max(0.0)))
        .sum())
}

/// The report that completes a target's evidence, published by sector 0's gateway and
/// carried until nothing it caused is in flight. (Never inlined: `scripts/profile mesh`
/// counts the instructions inside it.)
#[inline(never)]
fn complete_evidence<B: Bus>(d: &mut Deployment<B>, modality: &str, line: &str) {
    d.sense(0, modality, line);
    d.pump();
}

/// The least-squares slope of log10(y) against log10(x).
pub fn loglog_slope(points: &[(f64, f64)]) -> f64 {
    let v: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.log10(), y.log10()))
        .collect();
    let n = v.len() as f64;
    if n < 2.0 {
        return f64::NAN;
    }
    let (mx, my) = (
        v.iter().map(|p| p.0).sum::<f64>() / n,
        v.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxy: f64 = v.iter().map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = v.iter().map(|(x, _)| (x - mx) * (x - mx)).sum();
    sxy / sxx
}

/// A log-log plot of one metric against vehicles, one line per routing, as SVG (drawn by
/// plotters, as the simulator's report is).
pub fn plot(
    points: &[ScalePoint],
    metric: &str,
    value: impl Fn(&ScalePoint) -> f64,
) -> Result<String, String> {
    use plotters::prelude::*;
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let xs = points.iter().map(|p| p.vehicles.max(1) as f64);
    let ys = points.iter().map(|p| value(p).max(1e-9));
    let (x0, x1) = xs.fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
    let (y0, y1) = ys.fold((f64::MAX, f64::MIN), |(a, b), y| (a.min(y), b.max(y)));
    if points.is_empty() {
        return Err("no points to plot".into());
    }
    // Whole decades on the value axis, so the grid reads as powers of ten.
    let (y0, y1) = (
        10f64.powf(y0.log10().floor()),
        10f64
            .powf(y1.log10().ceil())
            .max(10f64.powf(y0.log10().floor() + 1.0)),
    );
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (640, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("{metric} per sensor event (log-log)"),
                ("sans-serif", 16),
            )
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d((x0..x1.max(x0 * 1.01)).log_scale(), (y0..y1).log_scale())
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc("vehicles")
            .y_desc(metric)
            .draw()
            .map_err(|e| err(&e))?;
        for (routing, name, colour) in [
            (
                Routing::Hierarchical,
                "hierarchical",
                RGBColor(0x19, 0x71, 0xc2),
            ),
            (Routing::Flat, "flat", RGBColor(0xd9, 0x48, 0x0f)),
        ] {
            let line: Vec<(f64, f64)> = points
                .iter()
                .filter(|p| p.routing == routing)
                .map(|p| (p.vehicles.max(1) as f64, value(p).max(1e-9)))
                .collect();
            chart
                .draw_series(LineSeries::new(line, colour.stroke_width(2)))
                .map_err(|e| err(&e))?
                .label(name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 14, y)], colour.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(|e| err(&e))?;
        root.present().map_err(|e| err(&e))?;
    }
    Ok(svg)
}
