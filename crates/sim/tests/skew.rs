//! Clock skew in the simulated world: every sensor's clock is off by up to the node's stated
//! bound δ (the radar's behind, the others ahead: the worst case for a radar/other join), so
//! the reports' stamps disagree with ground truth. The node that states δ narrows its windows
//! by 2δ (`NetSpec::with_windows_shrunk`, the rule of `crates/mesh/src/skew.rs`): no fusion it
//! makes combines evidence that was in truth further apart than the net's window, and it
//! still forms its missions.

use sim::condition::scenario;
use sim::score::score;
use sim::{coastal_policy, simulate, Options, SimRun, Strategy};
use tbcspn::{EventBody, Token, Value};

const SKEW_S: f64 = 0.5;

fn opts(seed: u64, skew_bound_s: f64) -> Options {
    Options {
        strategy: Strategy::TbCspn,
        seed,
        policy: coastal_policy().expect("shipped policy"),
        record_not_fired: false,
        skew_bound_s,
    }
}

/// When a bound token's evidence was in truth: an interpretation is stamped with its latest
/// observation's sensor clock, which the simulator's side table corrects; anything else was
/// stamped by the node, whose clock is the simulation's.
fn true_t(run: &SimRun, tok: &Token) -> f64 {
    let offset = match tok.payload().get("obs") {
        Some(Value::List(l)) => l
            .iter()
            .filter_map(|v| match v {
                Value::Int(i) => run.observations.get((*i as usize).wrapping_sub(1)),
                _ => None,
            })
            .map(|o| o.stamped_s - o.t_s)
            .next()
            .unwrap_or(0.0),
        _ => 0.0,
    };
    tok.t().as_secs_f64() - offset
}

/// Per windowed firing: the true creation-time spread of its bound tokens and the net's
/// (unshrunk) window bound, by transition.
fn fusions(run: &SimRun) -> Vec<(String, f64, f64)> {
    let plain = Strategy::TbCspn.spec().expect("net");
    let mut out = Vec::new();
    for e in run.output.record.events() {
        let EventBody::Fired(f) = &e.body else {
            continue;
        };
        let Some(w) = f.window() else { continue };
        assert_eq!(
            w.rule, "creation",
            "the swarm net's windows are creation windows"
        );
        let bound = plain
            .transitions
            .iter()
            .find(|t| t.name == **f.transition())
            .and_then(|t| t.window)
            .map(|w| w.bound().as_secs_f64())
            .expect("the plain net's window");
        let ts: Vec<f64> = f.bound().map(|b| true_t(run, b.token)).collect();
        let spread = ts.iter().cloned().fold(f64::MIN, f64::max)
            - ts.iter().cloned().fold(f64::MAX, f64::min);
        out.push((f.transition().to_string(), spread, bound));
    }
    out
}

#[test]
fn with_skewed_sensor_clocks_the_conservative_windows_never_fuse_out_of_window_evidence() {
    let mut cond = scenario("swarm").expect("scenario");
    cond.clock_offsets = vec![
        ("radar".into(), -SKEW_S),
        ("rf".into(), SKEW_S),
        ("acoustic".into(), SKEW_S),
        ("eo".into(), SKEW_S),
    ];
    let (mut plain_fusions, mut safe_fusions, mut safe_bad) = (0, 0, 0);
    let (mut plain_worst, mut safe_worst) = (f64::MIN, f64::MIN);
    let (mut plain_missions, mut safe_missions) = (0, 0);
    let (mut plain_caught, mut safe_caught) = (0, 0);
    for seed in 1..=4 {
        let plain = simulate(&cond, &opts(seed, 0.0), None).expect("runs");
        let safe = simulate(&cond, &opts(seed, SKEW_S), None).expect("runs");
        // The skew is in the stamps: every report's stamp is off by its clock's error.
        assert!(safe
            .observations
            .iter()
            .all(|o| (o.stamped_s - o.t_s).abs() <= SKEW_S + 1e-9));
        assert!(safe
            .observations
            .iter()
            .any(|o| o.modality == "radar" && o.stamped_s < o.t_s));
        for (_, spread, bound) in fusions(&plain) {
            plain_fusions += 1;
            plain_worst = plain_worst.max(spread - bound);
        }
        for (tr, spread, bound) in fusions(&safe) {
            safe_fusions += 1;
            safe_worst = safe_worst.max(spread - bound);
            if spread > bound + 1e-6 {
                safe_bad += 1;
                eprintln!("seed {seed}: {tr} fused evidence {spread:.3} s apart in truth (window {bound} s)");
            }
        }
        plain_missions += plain.missions.len();
        safe_missions += safe.missions.len();
        let s = score(&safe);
        let p = score(&plain);
        plain_caught += p.intercepted;
        safe_caught += s.intercepted;
        eprintln!(
            "seed {seed}: plain {}/{} intercepted, {} missions; conservative {}/{}, {} missions",
            p.intercepted,
            p.hostiles,
            plain.missions.len(),
            s.intercepted,
            s.hostiles,
            safe.missions.len()
        );
        assert_eq!(s.civilians_captured, 0, "seed {seed}: {s:?}");
    }
    eprintln!(
        "plain: {plain_fusions} windowed fusions, worst true spread beyond the window {plain_worst:+.3} s, {plain_missions} missions; \
         conservative: {safe_fusions} fusions, worst {safe_worst:+.3} s, {safe_missions} missions"
    );
    assert!(
        plain_worst > 0.0,
        "the skew makes the unmodified windows fuse evidence that was out of window in truth"
    );
    assert!(safe_fusions > 0, "the conservative node still fuses");
    assert_eq!(safe_bad, 0, "never beyond the true window");
    // The price is evidence truly just inside a window and measured outside the narrowed
    // one; the hostiles are still caught about as often.
    assert!(
        safe_caught * 10 >= plain_caught * 8 && safe_missions > 0,
        "interceptions: {safe_caught} conservative against {plain_caught}"
    );
}
