//! Paired comparisons of TB-CSPN against each baseline, and the takeaway of each condition,
//! generated from the runs — never written by hand.
//!
//! Every strategy runs on the same worlds (run `i` of a condition has the same seed for all
//! of them), so the differences are paired: an interval comes from resampling *runs* (the
//! pair moves together), which keeps the world-to-world variation out of the difference.
//! A single rate gets a Wilson score interval; a difference of rates or of latency medians
//! gets a percentile bootstrap over runs (2,000 resamples, seeded: the report is
//! reproducible).

use crate::rng::Rng;
use crate::run::Strategy;
use crate::score::RunScore;
use serde::Serialize;

/// The z of a two-sided 95% interval.
const Z95: f64 = 1.959_964;
const RESAMPLES: usize = 2000;

/// An estimate and its 95% interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Interval {
    pub estimate: f64,
    pub lo: f64,
    pub hi: f64,
}

/// Wilson score interval of `k` successes in `n` trials (a rate; `None` for no trials).
pub fn wilson(k: u32, n: u32) -> Option<Interval> {
    if n == 0 {
        return None;
    }
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let z2 = Z95 * Z95;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z95 * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / (1.0 + z2 / n);
    Some(Interval {
        estimate: p,
        lo: (centre - half).max(0.0),
        hi: (centre + half).min(1.0),
    })
}

/// TB-CSPN minus one baseline, in one condition.
#[derive(Clone, Debug, Serialize)]
pub struct Paired {
    pub condition: String,
    pub baseline: Strategy,
    /// Interception rate difference (fraction of hostiles; positive: TB-CSPN intercepts more).
    pub interception: Interval,
    /// Difference in the fraction of non-hostile objects that drew a mission (negative:
    /// TB-CSPN engages fewer).
    pub engagement: Interval,
    /// Difference of the median first-detection-to-mission latency (s; negative: faster).
    /// `None` when either strategy formed no mission on a hostile.
    pub latency_median_s: Option<Interval>,
}

fn ratio(a: f64, b: f64) -> f64 {
    if b == 0.0 {
        0.0
    } else {
        a / b
    }
}

fn median(v: &mut [f64]) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    crate::montecarlo::quantile(v, 0.5)
}

/// The statistic of the runs `idx` (indices into the paired score lists): interception
/// difference, engagement difference, latency median difference.
fn stat(tb: &[RunScore], base: &[RunScore], idx: &[usize]) -> (f64, f64, Option<f64>) {
    let sum =
        |s: &[RunScore], f: fn(&RunScore) -> u32| idx.iter().map(|&i| f(&s[i]) as f64).sum::<f64>();
    let hostiles = sum(tb, |s| s.hostiles);
    let civilians = sum(tb, |s| s.civilians);
    let inter =
        ratio(sum(tb, |s| s.intercepted), hostiles) - ratio(sum(base, |s| s.intercepted), hostiles);
    let engaged = ratio(sum(tb, |s| s.civilians_engaged), civilians)
        - ratio(sum(base, |s| s.civilians_engaged), civilians);
    let lat = |s: &[RunScore]| {
        let mut v: Vec<f64> = idx
            .iter()
            .flat_map(|&i| s[i].latencies_s.iter().copied())
            .collect();
        median(&mut v)
    };
    let latency = match (lat(tb), lat(base)) {
        (Some(a), Some(b)) => Some(a - b),
        _ => None,
    };
    (inter, engaged, latency)
}

fn percentile_interval(estimate: f64, mut v: Vec<f64>) -> Interval {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| {
        v.get(((v.len().saturating_sub(1)) as f64 * q).round() as usize)
            .copied()
    };
    Interval {
        estimate,
        lo: at(0.025).unwrap_or(estimate),
        hi: at(0.975).unwrap_or(estimate),
    }
}

/// TB-CSPN against `baseline` on paired runs (`tb[i]` and `base[i]` saw the same world).
pub fn paired(
    condition: &str,
    baseline: Strategy,
    tb: &[RunScore],
    base: &[RunScore],
    seed: u64,
) -> Paired {
    let n = tb.len().min(base.len());
    let all: Vec<usize> = (0..n).collect();
    let (inter, engaged, latency) = stat(tb, base, &all);
    let mut rng = Rng::stream(seed, &format!("bootstrap/{condition}/{}", baseline.name()));
    let (mut vi, mut ve, mut vl) = (Vec::new(), Vec::new(), Vec::new());
    let mut idx = vec![0usize; n];
    for _ in 0..RESAMPLES {
        if n == 0 {
            break;
        }
        for x in idx.iter_mut() {
            *x = rng.below(n);
        }
        let (a, b, c) = stat(tb, base, &idx);
        vi.push(a);
        ve.push(b);
        if let Some(c) = c {
            vl.push(c);
        }
    }
    Paired {
        condition: condition.to_string(),
        baseline,
        interception: percentile_interval(inter, vi),
        engagement: percentile_interval(engaged, ve),
        latency_median_s: latency.map(|l| percentile_interval(l, vl)),
    }
}

/// What one condition shows, in a sentence, and whether it meets the goal of issue 20.
#[derive(Clone, Debug, Serialize)]
pub struct Takeaway {
    pub condition: String,
    pub text: String,
    /// Every part of the goal this condition misses; empty when it meets it.
    pub goal_missed: Vec<String>,
}

impl Takeaway {
    /// "goal met", or what it missed.
    pub fn goal(&self) -> String {
        if self.goal_missed.is_empty() {
            "goal met".to_string()
        } else {
            format!("GOAL MISSED: {}", self.goal_missed.join("; "))
        }
    }
}

/// The figures of one strategy in one condition that a takeaway needs.
#[derive(Clone, Copy, Debug)]
pub struct Figures<'a> {
    pub strategy: Strategy,
    pub scores: &'a [RunScore],
}

fn total(s: &[RunScore], f: fn(&RunScore) -> u32) -> u32 {
    s.iter().map(f).sum()
}

impl Figures<'_> {
    /// Intercepted hostiles / hostiles over the runs.
    fn interception(&self) -> f64 {
        let s = self.scores;
        ratio(
            total(s, |x| x.intercepted) as f64,
            total(s, |x| x.hostiles) as f64,
        )
    }
    /// Non-hostile objects that drew a mission / non-hostile objects.
    fn engagement(&self) -> f64 {
        let s = self.scores;
        ratio(
            total(s, |x| x.civilians_engaged) as f64,
            total(s, |x| x.civilians) as f64,
        )
    }
}

fn pct(x: f64) -> String {
    format!("{:.1}%", 100.0 * x)
}

fn pts(i: &Interval) -> String {
    format!(
        "{:+.1} pt [{:+.1}, {:+.1}]",
        100.0 * i.estimate,
        100.0 * i.lo,
        100.0 * i.hi
    )
}

/// The verdict on a difference where `higher_is_better` says which way is good.
fn verdict(i: &Interval, higher_is_better: bool) -> &'static str {
    let better = if higher_is_better {
        i.lo > 0.0
    } else {
        i.hi < 0.0
    };
    let worse = if higher_is_better {
        i.hi < 0.0
    } else {
        i.lo > 0.0
    };
    match (better, worse) {
        (true, _) => "TB-CSPN better",
        (_, true) => "TB-CSPN WORSE",
        _ => "no significant difference",
    }
}

/// The takeaway of a condition: TB-CSPN's figures, each paired difference with its interval
/// and verdict, and the goal check (interception not below the best baseline's — the paired
/// interval reaching 0 or above —, non-hostile engagement at most half the best baseline's,
/// at most 1 civilian captured per 1,000 runs, no unauthorised and no stale mission).
pub fn takeaway(condition: &str, tb: &Figures, baselines: &[(Figures, Paired)]) -> Takeaway {
    let s = tb.scores;
    let runs = s.len() as u32;
    let inter = wilson(total(s, |x| x.intercepted), total(s, |x| x.hostiles));
    let eng = tb.engagement();
    let mut text = format!(
        "{condition}: TB-CSPN intercepts {}",
        inter.map_or("–".into(), |w| format!(
            "{} [{}, {}]",
            pct(w.estimate),
            pct(w.lo),
            pct(w.hi)
        ))
    );
    for (f, p) in baselines {
        text.push_str(&format!(
            "; vs {} {} ({}: {})",
            f.strategy.name(),
            pct(f.interception()),
            pts(&p.interception),
            verdict(&p.interception, true)
        ));
    }
    text.push_str(&format!(
        ". Non-hostile objects engaged: TB-CSPN {}",
        pct(eng)
    ));
    for (f, p) in baselines {
        text.push_str(&format!(
            "; {} {} ({}: {})",
            f.strategy.name(),
            pct(f.engagement()),
            pts(&p.engagement),
            verdict(&p.engagement, false)
        ));
    }
    if let Some(lat) = latency_text(baselines) {
        text.push_str(&format!(". Median latency difference: {lat}"));
    }
    text.push('.');
    let captured = total(s, |x| x.civilians_captured);
    // What the runs can show: 0 of 200 is consistent with up to ~19 per 1,000.
    if let Some(w) = wilson(captured, runs) {
        text.push_str(&format!(
            " Civilians captured: {captured} in {runs} runs (95% upper bound {:.1} per 1,000 runs).",
            1000.0 * w.hi
        ));
    }
    let missed = goal_misses(s, eng, baselines);
    Takeaway {
        condition: condition.to_string(),
        text,
        goal_missed: missed,
    }
}

/// Each baseline's median latency difference with its interval and verdict, if any.
fn latency_text(baselines: &[(Figures, Paired)]) -> Option<String> {
    let lat: Vec<String> = baselines
        .iter()
        .filter_map(|(f, p)| {
            p.latency_median_s.map(|l| {
                format!(
                    "{} {:+.0} s [{:+.0}, {:+.0}] ({})",
                    f.strategy.name(),
                    l.estimate,
                    l.lo,
                    l.hi,
                    match verdict(&l, false) {
                        "TB-CSPN better" => "TB-CSPN faster",
                        "TB-CSPN WORSE" => "TB-CSPN SLOWER",
                        v => v,
                    }
                )
            })
        })
        .collect();
    (!lat.is_empty()).then(|| lat.join("; "))
}

/// What of issue 20's goal a condition misses, one line each (empty: met).
fn goal_misses(s: &[RunScore], eng: f64, baselines: &[(Figures, Paired)]) -> Vec<String> {
    let runs = s.len() as u32;
    let mut missed = Vec::new();
    if let Some((f, p)) = baselines
        .iter()
        .max_by(|a, b| a.0.interception().total_cmp(&b.0.interception()))
    {
        if p.interception.hi < 0.0 {
            missed.push(format!(
                "interception below {}'s ({})",
                f.strategy.name(),
                pts(&p.interception)
            ));
        }
    }
    let best_eng = baselines
        .iter()
        .map(|(f, _)| f.engagement())
        .fold(f64::INFINITY, f64::min);
    if best_eng.is_finite() && eng > 0.5 * best_eng {
        missed.push(format!(
            "non-hostile engagement {} is more than half the best baseline's {}",
            pct(eng),
            pct(best_eng)
        ));
    }
    let captured = total(s, |x| x.civilians_captured);
    if captured as u64 * 1000 > runs as u64 {
        missed.push(format!("{captured} civilians captured in {runs} runs"));
    }
    let unauth = total(s, |x| x.unauthorised_missions);
    if unauth > 0 {
        missed.push(format!("{unauth} unauthorised missions"));
    }
    let stale = total(s, |x| x.stale_missions);
    if stale > 0 {
        missed.push(format!("{stale} stale missions"));
    }
    missed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_the_textbook_value() {
        // 81 of 263 (Newcombe 1998, example): 0.2553 to 0.3662.
        let w = wilson(81, 263).unwrap_or(Interval {
            estimate: 0.0,
            lo: 0.0,
            hi: 0.0,
        });
        assert!(
            (w.lo - 0.2553).abs() < 5e-4 && (w.hi - 0.3662).abs() < 5e-4,
            "{w:?}"
        );
        let zero = wilson(0, 200).unwrap_or(Interval {
            estimate: 1.0,
            lo: 1.0,
            hi: 1.0,
        });
        assert_eq!(zero.lo, 0.0);
        assert!(zero.hi > 0.018 && zero.hi < 0.019, "{zero:?}");
    }

    fn run(hostiles: u32, intercepted: u32) -> RunScore {
        RunScore {
            hostiles,
            intercepted,
            civilians: 5,
            latencies_s: vec![100.0],
            ..RunScore::default()
        }
    }

    #[test]
    fn a_paired_difference_that_is_always_positive_is_significant_and_identical_runs_are_not() {
        let tb: Vec<RunScore> = (0..100)
            .map(|i| run(2, if i % 4 == 0 { 2 } else { 1 }))
            .collect();
        let base: Vec<RunScore> = (0..100).map(|_| run(2, 1)).collect();
        let p = paired("c", Strategy::Opportunistic, &tb, &base, 1);
        assert!((p.interception.estimate - 0.125).abs() < 1e-9);
        assert!(p.interception.lo > 0.0, "{:?}", p.interception);
        assert_eq!(verdict(&p.interception, true), "TB-CSPN better");
        let same = paired("c", Strategy::Opportunistic, &base, &base, 1);
        assert_eq!((same.interception.lo, same.interception.hi), (0.0, 0.0));
        assert_eq!(
            verdict(&same.interception, true),
            "no significant difference"
        );
    }
}
