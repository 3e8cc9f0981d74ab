use sim::montecarlo::run_seed;
use sim::score::score;
use sim::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let cond = Condition::by_name(&args[1]).unwrap();
    let n: u64 = args[2].parse().unwrap();
    let policy = coastal_policy().unwrap();
    for strategy in [Strategy::TbCspn, Strategy::Opportunistic] {
        let mut whats: std::collections::BTreeMap<String, u32> = Default::default();
        let (mut inter, mut host, mut civ) = (0, 0, 0);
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
            civ += s.civilians_engaged;
            for a in &run.output.agents {
                *whats.entry(a.what.to_string()).or_default() += 1;
                if args.len() > 3 && (a.what.starts_with("board") || a.what == "reassign") {
                    println!("#{i} {:.1} {} {}", a.t.as_secs_f64(), a.actor, a.text);
                }
            }
        }
        println!(
            "{} {}: {inter}/{host} civ engaged {civ} {:?}",
            cond.name,
            strategy.name(),
            whats
        );
    }
}
