use sim::montecarlo::run_seed;
use sim::score::target_truth;
use sim::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let cond = Condition::by_name(&args[1]).unwrap();
    let n: u64 = args[2].parse().unwrap();
    let policy = coastal_policy().unwrap();
    for strategy in [Strategy::TbCspn, Strategy::Opportunistic] {
        let mut kinds: std::collections::BTreeMap<String, u32> = Default::default();
        for i in 0..n {
            let opts = Options {
                strategy,
                seed: run_seed(1, i),
                policy: policy.clone(),
                record_not_fired: false,
                skew_bound_s: 0.0,
            };
            let run = simulate(&cond, &opts, None).unwrap();
            for m in run.output.record.tokens_labelled("InterceptMission") {
                let Some(ev) = run.output.record.explain(m.id()) else {
                    continue;
                };
                let k = target_truth(&run, &ev)
                    .and_then(|t| run.objects.iter().find(|o| o.id == t))
                    .map(|o| format!("{:?}", o.kind))
                    .unwrap_or("none".into());
                if k != "Hostile" {
                    let corr = ev
                        .walk()
                        .into_iter()
                        .find(|n| n.token.label() == "CandidateTarget")
                        .and_then(|n| match n.token.payload().get("corroboration") {
                            Some(tbcspn::Value::Str(s)) => Some(s.to_string()),
                            _ => None,
                        })
                        .unwrap_or_default();
                    *kinds.entry(format!("{k}/{corr}")).or_default() += 1;
                    if args.len() > 3 {
                        println!(
                            "#{i} {} {k}/{corr} at {:.0}",
                            strategy.name(),
                            m.t().as_secs_f64()
                        );
                    }
                }
            }
        }
        println!("{} {}: {:?}", cond.name, strategy.name(), kinds);
    }
}
