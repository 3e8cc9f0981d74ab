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
    let smax = s
        .cells
        .iter()
        .map(|c| c.stale_missions as f64 / c.runs.max(1) as f64)
        .fold(0.1, f64::max)
        * 1.15;
    put(
        "stale.svg",
        &bars(
            s,
            "Stale missions per run (a fusion in the evidence combined tokens > 15 s apart)",
            smax,
            |c| c.stale_missions as f64 / c.runs.max(1) as f64,
        )?,
    )?;
    let mut h = page_head(s);
    at_a_glance(s, &mut h);
    paired_table(s, &mut h);
    per_strategy_table(s, &mut h);
    definitions(s, footer, &mut h);
    put("report.html", &h)?;
    Ok(written)
}

/// The page's head, style and opening paragraph.
fn page_head(s: &Summary) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!doctype html><meta charset=utf-8><title>Guarded Swarms — Monte Carlo report</title>\
<style>body{{font:15px system-ui,sans-serif;max-width:1100px;margin:2em auto;color:#222}}\
table{{border-collapse:collapse;font-variant-numeric:tabular-nums}}td,th{{padding:3px 8px;border-bottom:1px solid #ddd;text-align:right}}\
td:first-child,td:nth-child(2),th:first-child,th:nth-child(2){{text-align:left}}img{{max-width:100%}}\
.met{{color:#176b2c}}.missed{{color:#a83232;font-weight:600}}li{{margin:.4em 0}}</style>\
<h1>Monte Carlo evaluation</h1><p>{} runs per condition, {} s of simulated time each, seed {}; every strategy sees the same worlds, so differences are paired.</p>",
        s.runs_per_condition, s.duration_s, s.seed
    );
    h
}

/// The generated takeaway per condition, with its goal check.
fn at_a_glance(s: &Summary, h: &mut String) {
    h.push_str("<h2>At a glance</h2><p>Generated from the runs. Intervals are 95%: Wilson for a rate, a paired bootstrap over runs (2,000 resamples) for a difference. Goal per condition: interception not below the best baseline's (the paired interval reaches 0), non-hostile engagement at most half the best baseline's, at most 1 civilian captured per 1,000 runs, no unauthorised and no stale mission.</p><ul>");
    for t in &s.takeaways {
        let class = if t.goal_missed.is_empty() {
            "met"
        } else {
            "missed"
        };
        let goal = format!("<span class={class}>{}</span>", esc(&t.goal()));
        let _ = write!(h, "<li>{} {goal}</li>", esc(&t.text));
    }
    h.push_str("</ul>");
}

fn paired_table(s: &Summary, h: &mut String) {
    h.push_str("<h2>Paired differences (TB-CSPN − baseline)</h2><table><tr><th>condition</th><th>baseline</th><th>interception (pt)</th><th>non-hostile engagement (pt)</th><th>median latency (s)</th></tr>");
    for p in &s.paired {
        let iv = |i: &crate::compare::Interval, k: f64, d: usize| {
            format!(
                "{:+.d$} [{:+.d$}, {:+.d$}]",
                k * i.estimate,
                k * i.lo,
                k * i.hi,
                d = d
            )
        };
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&p.condition),
            p.baseline.name(),
            iv(&p.interception, 100.0, 1),
            iv(&p.engagement, 100.0, 2),
            p.latency_median_s
                .as_ref()
                .map_or("–".into(), |l| iv(l, 1.0, 0)),
        );
    }
    h.push_str("</table>");
}

fn per_strategy_table(s: &Summary, h: &mut String) {
    h.push_str("<h2>Per strategy</h2><table><tr><th>condition</th><th>strategy</th><th>hostiles</th><th>intercepted</th><th>rate [95%]</th><th>leaked</th><th>non-hostile objects engaged [95%]</th><th>false missions / run</th><th>latency median (p10–p90)</th><th>stale</th><th>unauthorised</th><th>capture aborts</th><th>board cut/land</th><th>fallbacks</th><th>civilians captured</th></tr>");
    for c in &s.cells {
        let f = |x: Option<f64>| x.map_or("–".into(), |v| format!("{v:.0}"));
        let ci = |i: &Option<crate::compare::Interval>, d: usize| {
            i.as_ref().map_or("–".into(), |i| {
                format!(
                    "{:.d$}% [{:.d$}, {:.d$}]",
                    100.0 * i.estimate,
                    100.0 * i.lo,
                    100.0 * i.hi,
                    d = d
                )
            })
        };
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{} of {}: {}</td><td>{:.2}</td><td>{} s ({}–{})</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&c.condition),
            c.strategy.name(),
            c.hostiles,
            c.intercepted,
            ci(&c.interception_ci, 1),
            c.leaked,
            c.civilians_engaged,
            c.civilians,
            ci(&c.civilian_false_mission_ci, 2),
            c.false_missions_per_run,
            f(c.latency_s.median),
            f(c.latency_s.p10),
            f(c.latency_s.p90),
            c.stale_missions,
            c.unauthorised_missions,
            c.capture_aborts,
            c.board_downs,
            c.fallbacks,
            c.civilians_captured
        );
    }
    h.push_str("</table>");
}

/// The plots, the strategies, conditions and metrics defined, the bench's changes, the table.
fn definitions(s: &Summary, footer: &str, h: &mut String) {
    h.push_str("<h2>Interception</h2><img src=interception.svg alt='interception rate'>");
    h.push_str("<h2>False missions</h2><img src=false-missions.svg alt='false missions per run'>");
    h.push_str("<h2>Stale fusions</h2><img src=stale.svg alt='stale missions per run'>");
    h.push_str("<h2>Latency</h2><img src=latency.svg alt='latency CDF'>");
    h.push_str("<h2>Strategies and conditions</h2><dl>");
    for (name, about) in &s.definitions {
        let _ = write!(h, "<dt><b>{}</b></dt><dd>{}</dd>", esc(name), esc(about));
    }
    h.push_str("</dl>");
    let _ = write!(
        h,
        "<h2>Definitions</h2><ul>\
<li><b>intercepted</b>: an interceptor captured the hostile (its locked object, within the capture radius) before it reached the asset or the run ended.</li>\
<li><b>leaked</b>: the hostile reached the protected asset.</li>\
<li><b>non-hostile objects engaged</b>: non-hostile objects (civilian drones, birds, boats, aircraft) that drew at least one InterceptMission, by the majority truth of the radar observations in the mission's evidence tree.</li>\
<li><b>false missions</b>: missions whose target truth is not a hostile, or nothing (clutter, spoofing).</li>\
<li><b>latency</b>: first observation of a hostile by any sensor to its first InterceptMission.</li>\
<li><b>stale</b>: a fusion in the evidence tree combined tokens created more than {} s apart.</li>\
<li><b>unauthorised</b>: no approving authorisation token in the mission's evidence tree.</li>\
<li><b>capture aborts</b>: an interceptor held its capture (two drones in its lock gate, or a cooperative Remote ID broadcaster within 150 m of the locked object) for 20 s and gave the task up.</li>\
<li><b>board cut/land</b>: vehicles their safety board took out of the fight; the workers re-assign what they were doing.</li>\
<li><b>fallbacks</b>: vehicles that lost their coordination link and fell back to loiter-then-return.</li></ul>\
<h2>Changes to the bench</h2><p>The world, sensor, link and executor models of docs/simulator.md apply to every strategy. Added with issue 20: each vehicle's safety board in the loop (vehicles/classes.toml, as in <code>gswarm run</code>), and a broadcast Remote ID receiver on every UAV (ASTM F3411-22a broadcast over Bluetooth/Wi-Fi): its reports reach the node through the shore receiver's model and consultant; the interceptor's capture guard reads it as hearing every broadcaster within 1 km and placing it within 150 m — the best case, since a broadcaster that stops broadcasting, or one further than that from its airframe, is not modelled.</p>\
<pre>{}</pre><p><small>{}</small></p>",
        crate::score::STALE_S,
        esc(&table(s)),
        esc(footer)
    );
}
