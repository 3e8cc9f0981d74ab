//! Monte Carlo evaluation: many seeded worlds per condition, every strategy on the same worlds.

use crate::compare::{paired, takeaway, wilson, Figures, Interval, Paired, Takeaway};
use crate::condition::Condition;
use crate::run::{simulate, Options, SimError, Strategy};
use crate::score::{score, RunScore};
use agents::policy::Policy;
use serde::Serialize;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// The seed of run `i` of a study seeded with `seed` (SplitMix64 of the pair).
pub fn run_seed(seed: u64, i: u64) -> u64 {
    let mut z = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(i.wrapping_add(1).wrapping_mul(0xD1B5_4A32_D192_ED03));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Distribution {
    pub n: usize,
    pub mean: Option<f64>,
    pub p10: Option<f64>,
    pub median: Option<f64>,
    pub p90: Option<f64>,
}

/// The `q` quantile of sorted values (the nearest rank): the report's medians and the paired
/// comparison's use this one rule.
pub fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    Some(sorted[i])
}

impl Distribution {
    pub fn of(xs: &[f64]) -> Distribution {
        let mut v = xs.to_vec();
        v.sort_by(f64::total_cmp);
        Distribution {
            n: v.len(),
            mean: (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64),
            p10: quantile(&v, 0.1),
            median: quantile(&v, 0.5),
            p90: quantile(&v, 0.9),
        }
    }
}

/// One condition × strategy: totals over its runs.
#[derive(Clone, Debug, Serialize)]
pub struct Cell {
    pub condition: String,
    pub strategy: Strategy,
    pub runs: u32,
    pub hostiles: u32,
    pub intercepted: u32,
    pub leaked: u32,
    /// Intercepted hostiles / hostiles.
    pub interception_rate: f64,
    /// Its Wilson 95% interval.
    pub interception_ci: Option<Interval>,
    pub civilians: u32,
    pub civilians_engaged: u32,
    /// Non-hostile objects that drew a mission / non-hostile objects.
    pub civilian_false_mission_rate: f64,
    pub civilian_false_mission_ci: Option<Interval>,
    pub civilians_captured: u32,
    /// Captures the interceptors' terminal-phase governance held past its limit and aborted.
    pub capture_aborts: u32,
    /// Vehicles their safety board cut or landed.
    pub board_downs: u32,
    pub missions: u32,
    pub false_missions: u32,
    pub false_missions_per_run: f64,
    pub stale_missions: u32,
    pub unauthorised_missions: u32,
    pub fallbacks: u32,
    /// First detection to mission (s), per hostile that got a mission.
    pub latency_s: Distribution,
    #[serde(skip)]
    pub latencies: Vec<f64>,
    /// Every run's score, in run order (run `i` saw the same world for every strategy): what
    /// the paired intervals were computed from.
    pub scores: Vec<RunScore>,
}

fn cell(condition: &str, strategy: Strategy, scores: &[RunScore]) -> Cell {
    let sum = |f: fn(&RunScore) -> u32| scores.iter().map(f).sum::<u32>();
    let (hostiles, intercepted, civilians, engaged) = (
        sum(|s| s.hostiles),
        sum(|s| s.intercepted),
        sum(|s| s.civilians),
        sum(|s| s.civilians_engaged),
    );
    let latencies: Vec<f64> = scores.iter().flat_map(|s| s.latencies_s.clone()).collect();
    let ratio = |a: u32, b: u32| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    Cell {
        condition: condition.to_string(),
        strategy,
        runs: scores.len() as u32,
        hostiles,
        intercepted,
        leaked: sum(|s| s.leaked),
        interception_rate: ratio(intercepted, hostiles),
        interception_ci: wilson(intercepted, hostiles),
        civilians,
        civilians_engaged: engaged,
        civilian_false_mission_rate: ratio(engaged, civilians),
        civilian_false_mission_ci: wilson(engaged, civilians),
        civilians_captured: sum(|s| s.civilians_captured),
        capture_aborts: sum(|s| s.capture_aborts),
        board_downs: sum(|s| s.board_downs),
        missions: sum(|s| s.missions),
        false_missions: sum(|s| s.false_missions),
        false_missions_per_run: ratio(sum(|s| s.false_missions), scores.len() as u32),
        stale_missions: sum(|s| s.stale_missions),
        unauthorised_missions: sum(|s| s.unauthorised_missions),
        fallbacks: sum(|s| s.fallbacks),
        latency_s: Distribution::of(&latencies),
        latencies,
        scores: scores.to_vec(),
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub seed: u64,
    pub runs_per_condition: u64,
    pub duration_s: f64,
    pub conditions: Vec<String>,
    pub strategies: Vec<Strategy>,
    /// What each strategy and condition is.
    pub definitions: Vec<(String, String)>,
    pub cells: Vec<Cell>,
    /// TB-CSPN against each baseline, per condition, on paired runs.
    pub paired: Vec<Paired>,
    /// One generated sentence per condition, with the goal check.
    pub takeaways: Vec<Takeaway>,
}

impl Summary {
    pub fn cell(&self, condition: &str, strategy: Strategy) -> Option<&Cell> {
        self.cells
            .iter()
            .find(|c| c.condition == condition && c.strategy == strategy)
    }
}

/// Runs `runs` worlds of every condition with every strategy. `progress(done, total)` is
/// called after each simulated run, from worker threads.
pub fn study(
    runs: u64,
    seed: u64,
    conditions: &[Condition],
    policy: &Policy,
    threads: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Summary, SimError> {
    let jobs: Vec<(usize, u64, Strategy)> = (0..conditions.len())
        .flat_map(|c| (0..runs).flat_map(move |i| Strategy::ALL.map(|s| (c, i, s))))
        .collect();
    let total = jobs.len();
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<RunScore>>> = Mutex::new(vec![None; total]);
    let failure: Mutex<Option<SimError>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| loop {
                let j = next.fetch_add(1, Ordering::Relaxed);
                let Some(&(c, i, strategy)) = jobs.get(j) else {
                    break;
                };
                let opts = Options {
                    strategy,
                    seed: run_seed(seed, i),
                    policy: policy.clone(),
                    record_not_fired: false,
                    skew_bound_s: 0.0,
                };
                match simulate(&conditions[c], &opts, None) {
                    Ok(run) => {
                        let sc = score(&run);
                        if let Ok(mut r) = results.lock() {
                            r[j] = Some(sc);
                        }
                    }
                    Err(e) => {
                        if let Ok(mut f) = failure.lock() {
                            f.get_or_insert(e);
                        }
                    }
                }
                progress(j + 1, total);
            });
        }
    });
    if let Some(e) = failure.into_inner().ok().flatten() {
        return Err(e);
    }
    let results = results.into_inner().unwrap_or_default();
    let mut cells = Vec::new();
    for (c, cond) in conditions.iter().enumerate() {
        for strategy in Strategy::ALL {
            let scores: Vec<RunScore> = jobs
                .iter()
                .zip(&results)
                .filter(|((jc, _, js), _)| *jc == c && *js == strategy)
                .filter_map(|(_, r)| r.clone())
                .collect();
            cells.push(cell(&cond.name, strategy, &scores));
        }
    }
    let mut summary = Summary {
        seed,
        runs_per_condition: runs,
        duration_s: conditions.first().map_or(0.0, |c| c.duration_s),
        conditions: conditions.iter().map(|c| c.name.clone()).collect(),
        strategies: Strategy::ALL.to_vec(),
        definitions: Strategy::ALL
            .iter()
            .map(|s| (s.name().to_string(), s.about().to_string()))
            .chain(conditions.iter().map(|c| (c.name.clone(), c.about.clone())))
            .collect(),
        cells,
        paired: Vec::new(),
        takeaways: Vec::new(),
    };
    for cond in conditions {
        let Some(tb) = summary.cell(&cond.name, Strategy::TbCspn) else {
            continue;
        };
        let baselines: Vec<(Figures, Paired)> = Strategy::ALL
            .iter()
            .filter(|s| **s != Strategy::TbCspn)
            .filter_map(|s| summary.cell(&cond.name, *s))
            .map(|b| {
                let p = paired(&cond.name, b.strategy, &tb.scores, &b.scores, seed);
                (
                    Figures {
                        strategy: b.strategy,
                        scores: &b.scores,
                    },
                    p,
                )
            })
            .collect();
        let tbf = Figures {
            strategy: Strategy::TbCspn,
            scores: &tb.scores,
        };
        let t = takeaway(&cond.name, &tbf, &baselines);
        let ps: Vec<Paired> = baselines.into_iter().map(|(_, p)| p).collect();
        summary.paired.extend(ps);
        summary.takeaways.push(t);
    }
    Ok(summary)
}

/// The summary as a fixed-width table, for terminals and notes, followed by the takeaways.
pub fn table(s: &Summary) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<22} {:<14} {:>9} {:>15} {:>6} {:>9} {:>9} {:>8} {:>6} {:>7} {:>6} {:>5} {:>8}",
        "condition",
        "strategy",
        "intercept",
        "95%",
        "leaked",
        "civ-engd",
        "false/run",
        "latency",
        "stale",
        "unauth",
        "aborts",
        "down",
        "civ-capt"
    );
    for c in &s.cells {
        let lat = c
            .latency_s
            .median
            .map_or("-".to_string(), |m| format!("{m:.0}s"));
        let ci = c.interception_ci.map_or("-".to_string(), |i| {
            format!("[{:.1}, {:.1}]", 100.0 * i.lo, 100.0 * i.hi)
        });
        let _ = writeln!(
            out,
            "{:<22} {:<14} {:>8.1}% {:>15} {:>6} {:>8.2}% {:>9.2} {:>8} {:>6} {:>7} {:>6} {:>5} {:>8}",
            c.condition,
            c.strategy.name(),
            100.0 * c.interception_rate,
            ci,
            c.leaked,
            100.0 * c.civilian_false_mission_rate,
            c.false_missions_per_run,
            lat,
            c.stale_missions,
            c.unauthorised_missions,
            c.capture_aborts,
            c.board_downs,
            c.civilians_captured
        );
    }
    for t in &s.takeaways {
        let _ = writeln!(out, "\n{} [{}]", t.text, t.goal());
    }
    out
}
