//! The Monte Carlo report: `summary.json`, SVG plots drawn with `plotters`, and a
//! `report.html` that shows them with the table.

use crate::montecarlo::{table, Cell, Summary};
use crate::run::Strategy;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Debug)]
pub enum ReportError {
    Io(PathBuf, std::io::Error),
    Plot(String),
}

impl std::fmt::Display for ReportError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ReportError::Io(p, e) => write!(f, "{}: {e}", p.display()),
            ReportError::Plot(e) => write!(f, "plot: {e}"),
        }
    }
}

impl std::error::Error for ReportError {}

fn colour(s: Strategy) -> RGBColor {
    match s {
        Strategy::TbCspn => RGBColor(0x1f, 0x5f, 0xa8),
        Strategy::Opportunistic => RGBColor(0xe0, 0x8a, 0x1e),
        Strategy::SingleSensor => RGBColor(0xa8, 0x32, 0x32),
    }
}

fn plot_err<E: std::fmt::Debug>(e: E) -> ReportError {
    ReportError::Plot(format!("{e:?}"))
}

/// Grouped bars: one group per condition, one bar per strategy.
fn bars(
    s: &Summary,
    title: &str,
    y_max: f64,
    value: fn(&Cell) -> f64,
) -> Result<String, ReportError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (820, 360)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let n = s.conditions.len() as f64;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(52)
            .build_cartesian_2d(0.0..n, 0.0..y_max)
            .map_err(plot_err)?;
        let names = s.conditions.clone();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(names.len() * 2 + 1)
            .x_label_formatter(&|x| {
                let i = x.floor() as usize;
                if (x - x.floor() - 0.5).abs() < 0.01 {
                    names.get(i).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .draw()
            .map_err(plot_err)?;
        for (k, strategy) in s.strategies.iter().enumerate() {
            let c = colour(*strategy);
            let w = 0.8 / s.strategies.len() as f64;
            let rects = s.conditions.iter().enumerate().filter_map(|(i, cond)| {
                let cell = s
                    .cells
                    .iter()
                    .find(|x| &x.condition == cond && x.strategy == *strategy)?;
                let x0 = i as f64 + 0.1 + k as f64 * w;
                Some(Rectangle::new(
                    [(x0, 0.0), (x0 + w * 0.9, value(cell))],
                    c.filled(),
                ))
            });
            chart
                .draw_series(rects)
                .map_err(plot_err)?
                .label(strategy.name())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 10, y + 5)], c.filled()));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(plot_err)?;
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

/// Empirical CDF of first-detection-to-mission latency per strategy, all conditions pooled.
fn latency_cdf(s: &Summary) -> Result<String, ReportError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (820, 360)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let x_max = s
            .cells
            .iter()
            .flat_map(|c| c.latencies.iter().copied())
            .fold(60.0, f64::max)
            .ceil();
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "First detection to InterceptMission: empirical CDF (all conditions)",
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(52)
            .build_cartesian_2d(0.0..x_max, 0.0..1.0)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("seconds")
            .y_desc("fraction of missions")
            .draw()
            .map_err(plot_err)?;
        for strategy in &s.strategies {
            let mut v: Vec<f64> = s
                .cells
                .iter()
                .filter(|c| c.strategy == *strategy)
                .flat_map(|c| c.latencies.iter().copied())
                .collect();
            v.sort_by(f64::total_cmp);
            let n = v.len().max(1) as f64;
            let pts: Vec<(f64, f64)> = v
                .iter()
                .enumerate()
                .map(|(i, x)| (*x, (i + 1) as f64 / n))
                .collect();
            let c = colour(*strategy);
            chart
                .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                .map_err(plot_err)?
                .label(format!("{} (n = {})", strategy.name(), v.len()))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 14, y)], c.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(plot_err)?;
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

fn write(path: &Path, text: &str) -> Result<(), ReportError> {
    std::fs::write(path, text).map_err(|e| ReportError::Io(path.to_path_buf(), e))
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Writes `summary.json`, the plots and `report.html` into `dir` (created if needed).
/// `footer` is a line about how the study ran (command, elapsed time).
pub fn write_report(dir: &Path, s: &Summary, footer: &str) -> Result<Vec<PathBuf>, ReportError> {
    std::fs::create_dir_all(dir).map_err(|e| ReportError::Io(dir.to_path_buf(), e))?;
    let json = serde_json::to_string_pretty(s).map_err(|e| ReportError::Plot(e.to_string()))?;
    let mut written = Vec::new();
    let mut put = |name: &str, text: &str| -> Result<(), ReportError> {
        let p = dir.join(name);
        write(&p, text)?;
        written.push(p);
        Ok(())
    };
    put("summary.json", &json)?;
    put(
        "interception.svg",
        &bars(s, "Hostile interception rate", 1.0, |c| c.interception_rate)?,
    )?;
    let fmax = s
        .cells
        .iter()
        .map(|c| c.false_missions_per_run)
        .fold(0.5, f64::max)
        * 1.15;
    put(
        "false-missions.svg",
        &bars(
            s,
            "False missions per run (target not hostile)",
            fmax,
            |c| c.false_missions_per_run,
        )?,
    )?;
    put("latency.svg", &latency_cdf(s)?)?;
    let mut h = String::new();
    let _ = write!(
        h,
        "<!doctype html><meta charset=utf-8><title>Guarded Swarms — Monte Carlo report</title>\
<style>body{{font:15px system-ui,sans-serif;max-width:1000px;margin:2em auto;color:#222}}\
table{{border-collapse:collapse;font-variant-numeric:tabular-nums}}td,th{{padding:3px 8px;border-bottom:1px solid #ddd;text-align:right}}\
td:first-child,td:nth-child(2),th:first-child,th:nth-child(2){{text-align:left}}img{{max-width:100%}}</style>\
<h1>Monte Carlo evaluation</h1><p>{} runs per condition, {} s of simulated time each, seed {}; every strategy sees the same worlds.</p>",
        s.runs_per_condition, s.duration_s, s.seed
    );
    h.push_str("<table><tr><th>condition</th><th>strategy</th><th>hostiles</th><th>intercepted</th><th>rate</th><th>civilian objects engaged</th><th>false missions / run</th><th>latency median (p10–p90)</th><th>stale</th><th>unauthorised</th><th>fallbacks</th><th>civilians captured</th></tr>");
    for c in &s.cells {
        let f = |x: Option<f64>| x.map_or("–".into(), |v| format!("{v:.0}"));
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.1}%</td><td>{} of {} ({:.2}%)</td><td>{:.2}</td><td>{} s ({}–{})</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&c.condition),
            c.strategy.name(),
            c.hostiles,
            c.intercepted,
            100.0 * c.interception_rate,
            c.civilians_engaged,
            c.civilians,
            100.0 * c.civilian_false_mission_rate,
            c.false_missions_per_run,
            f(c.latency_s.median),
            f(c.latency_s.p10),
            f(c.latency_s.p90),
            c.stale_missions,
            c.unauthorised_missions,
            c.fallbacks,
            c.civilians_captured
        );
    }
    h.push_str("</table>");
    h.push_str("<h2>Interception</h2><img src=interception.svg alt='interception rate'>");
    h.push_str("<h2>False missions</h2><img src=false-missions.svg alt='false missions per run'>");
    h.push_str("<h2>Latency</h2><img src=latency.svg alt='latency CDF'>");
    let _ = write!(
        h,
        "<h2>Definitions</h2><ul>\
<li><b>intercepted</b>: a vehicle came within the capture radius of the hostile before it reached the asset or the run ended.</li>\
<li><b>civilian objects engaged</b>: non-hostile objects (civilian drones, birds, boats, aircraft) that drew at least one InterceptMission, by the majority truth of the radar observations in the mission's evidence tree.</li>\
<li><b>false missions</b>: missions whose target truth is not a hostile, or nothing (clutter, spoofing).</li>\
<li><b>latency</b>: first observation of a hostile by any sensor to its first InterceptMission.</li>\
<li><b>stale</b>: a fusion in the evidence tree combined tokens created more than {} s apart.</li>\
<li><b>unauthorised</b>: no approving authorisation token in the mission's evidence tree.</li>\
<li><b>fallbacks</b>: vehicles that lost their coordination link and fell back to loiter-then-return.</li></ul>\
<pre>{}</pre><p><small>{}</small></p>",
        crate::score::STALE_S,
        esc(&table(s)),
        esc(footer)
    );
    put("report.html", &h)?;
    Ok(written)
}
