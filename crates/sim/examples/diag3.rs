use sim::montecarlo::run_seed;
use sim::*;
use tbcspn::Value;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let cond = Condition::by_name(&args[1]).unwrap();
    let n: u64 = args[2].parse().unwrap();
    let policy = coastal_policy().unwrap();
    for strategy in [Strategy::TbCspn, Strategy::Opportunistic] {
        let mut sums = [0.0f64; 4];
        let mut cnt = 0;
        for i in 0..n {
            let opts = Options {
                strategy,
                seed: run_seed(1, i),
                policy: policy.clone(),
                record_not_fired: false,
                skew_bound_s: 0.0,
            };
            let run = simulate(&cond, &opts, None).unwrap();
            let rec = &run.output.record;
            let first = |label: &str, target: &str| {
                rec.tokens_labelled(label).into_iter().filter(|k| matches!(k.payload().get("target"), Some(Value::Str(s)) if &**s == target)).map(|k| k.t().as_secs_f64()).fold(f64::MAX, f64::min)
            };
            for m in &run.missions {
                let c = first("CandidateTarget", &m.target);
                let th = first("ConfirmedThreat", &m.target);
                let obs = rec.tokens_labelled("PossibleUAV").into_iter().filter(|k| matches!(k.payload().get("track_id"), Some(Value::Str(s)) if **s == *m.target)).map(|k| k.t().as_secs_f64()).fold(f64::MAX, f64::min);
                let d = run
                    .output
                    .agents
                    .iter()
                    .find(|a| a.what == "task" && a.mission.as_deref() == Some(&m.mission_id))
                    .map(|a| a.t.as_secs_f64())
                    .unwrap_or(m.formed);
                sums[0] += c - obs;
                sums[1] += th - c;
                sums[2] += m.formed - th;
                sums[3] += d - m.formed;
                cnt += 1;
            }
        }
        let c = cnt as f64;
        println!("{} {}: missions {cnt}: possibleuav->candidate {:.1} candidate->threat {:.1} threat->mission {:.1} mission->dispatch {:.1}", cond.name, strategy.name(), sums[0]/c, sums[1]/c, sums[2]/c, sums[3]/c);
    }
}
