use sim::montecarlo::run_seed;
use sim::score::{score, target_truth};
use sim::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let cond = Condition::by_name(&args[1]).unwrap();
    let n: u64 = args[2].parse().unwrap();
    let policy = coastal_policy().unwrap();
    for strategy in [Strategy::TbCspn, Strategy::Opportunistic] {
        let (mut inter, mut host, mut civcap, mut falsecap, mut mislock, mut missions) =
            (0, 0, 0, 0, 0, 0);
        for i in 0..n {
            let opts = Options {
                strategy,
                seed: run_seed(1, i),
                policy: policy.clone(),
                record_not_fired: false,
                skew_bound_s: 0.0,
            };
            let run = simulate(&cond, &opts, None).unwrap();
            let s = score(&run);
            inter += s.intercepted;
            host += s.hostiles;
            civcap += s.civilians_captured;
            missions += s.missions;
            for a in &run.output.agents {
                if a.what == "capture" && a.text.contains("CIVILIAN") {
                    // which mission, and what was its truth
                    let mid = a.mission.clone().unwrap_or_default();
                    let m = run.output.record.tokens_labelled("InterceptMission").into_iter().find(|m| matches!(m.payload().get("mission_id"), Some(tbcspn::Value::Str(s)) if **s == *mid));
                    let truth = m
                        .and_then(|m| run.output.record.explain(m.id()))
                        .and_then(|e| target_truth(&run, &e))
                        .and_then(|t| run.objects.iter().find(|o| o.id == t))
                        .map(|o| format!("{:?}", o.kind))
                        .unwrap_or("?".into());
                    if truth == "Hostile" {
                        mislock += 1
                    } else {
                        falsecap += 1
                    }
                    if args.len() > 3 {
                        println!("seed#{i} {} truth {truth}: {}", a.t.as_secs_f64(), a.text);
                    }
                }
            }
            if args.len() > 4 && s.intercepted < s.hostiles {
                println!(
                    "seed#{i} {}: {}/{} missions {}",
                    strategy.name(),
                    s.intercepted,
                    s.hostiles,
                    s.missions
                );
            }
        }
        println!("{} {}: intercepted {inter}/{host} missions {missions} civ captured {civcap} (false-mission {falsecap}, mislock {mislock})", cond.name, strategy.name());
    }
}
