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

/// A log-log plot of one metric against vehicles, one line per routing, as SVG.
pub fn plot(points: &[ScalePoint], metric: &str, value: impl Fn(&ScalePoint) -> f64) -> String {
    let (w, h, m) = (640.0, 420.0, 60.0);
    let xs: Vec<f64> = points.iter().map(|p| (p.vehicles as f64).log10()).collect();
    let ys: Vec<f64> = points.iter().map(|p| value(p).max(1e-9).log10()).collect();
    let (x0, x1) = (
        xs.iter().cloned().fold(f64::MAX, f64::min),
        xs.iter().cloned().fold(f64::MIN, f64::max),
    );
    let (y0, y1) = (
        ys.iter().cloned().fold(f64::MAX, f64::min).floor(),
        ys.iter().cloned().fold(f64::MIN, f64::max).ceil(),
    );
    let px = |x: f64| m + (x - x0) / (x1 - x0).max(1e-9) * (w - 2.0 * m);
    let py = |y: f64| h - m - (y - y0) / (y1 - y0).max(1e-9) * (h - 2.0 * m);
    let mut s = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/><text x="{}" y="20" text-anchor="middle">{metric} per sensor event (log-log)</text>"#,
        w / 2.0
    );
    s.push_str(&format!(r##"<line x1="{m}" y1="{}" x2="{}" y2="{}" stroke="#333"/><line x1="{m}" y1="{m}" x2="{m}" y2="{}" stroke="#333"/>"##, h - m, w - m, h - m, h - m));
    for p in points.iter().filter(|p| p.routing == Routing::Hierarchical) {
        let x = px((p.vehicles as f64).log10());
        s.push_str(&format!(
            r#"<text x="{x}" y="{}" text-anchor="middle">{}</text>"#,
            h - m + 18.0,
            p.vehicles
        ));
    }
    let mut y = y0;
    while y <= y1 {
        s.push_str(&format!(
            r#"<text x="{}" y="{}" text-anchor="end">1e{y}</text>"#,
            m - 6.0,
            py(y) + 4.0
        ));
        y += 1.0;
    }
    s.push_str(&format!(
        r#"<text x="{}" y="{}" text-anchor="middle">vehicles</text>"#,
        w / 2.0,
        h - 12.0
    ));
    for (routing, colour) in [
        (Routing::Hierarchical, "#1971c2"),
        (Routing::Flat, "#d9480f"),
    ] {
        let pts: Vec<String> = points
            .iter()
            .zip(xs.iter().zip(&ys))
            .filter(|(p, _)| p.routing == routing)
            .map(|(_, (x, y))| format!("{:.1},{:.1}", px(*x), py(*y)))
            .collect();
        s.push_str(&format!(
            r#"<polyline fill="none" stroke="{colour}" stroke-width="2" points="{}"/>"#,
            pts.join(" ")
        ));
        let name = match routing {
            Routing::Hierarchical => "hierarchical",
            Routing::Flat => "flat",
        };
        let ly = if routing == Routing::Hierarchical {
            40.0
        } else {
            56.0
        };
        s.push_str(&format!(
            r#"<text x="{}" y="{ly}" fill="{colour}">{name}</text>"#,
            w - m - 80.0
        ));
    }
    s.push_str("</svg>\n");
    s
}
