use sim::montecarlo::run_seed;
use sim::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let cond = Condition::by_name(&args[1]).unwrap();
    let n: u64 = args[2].parse().unwrap();
    let policy = coastal_policy().unwrap();
    for strategy in [Strategy::TbCspn, Strategy::Opportunistic] {
        let mut whys: std::collections::BTreeMap<String, u32> = Default::default();
        for i in 0..n {
            let opts = Options {
                strategy,
                seed: run_seed(1, i),
                policy: policy.clone(),
                record_not_fired: false,
                skew_bound_s: 0.0,
            };
            let run = simulate(&cond, &opts, None).unwrap();
            for a in &run.output.agents {
                if a.what == "authorisation" || a.what == "mission_end" || a.what == "capture_abort"
                {
                    let key: String = a
                        .text
                        .split(['[', '('])
                        .next()
                        .unwrap_or("")
                        .split(':')
                        .skip(1)
                        .collect::<Vec<_>>()
                        .join(":")
                        .chars()
                        .filter(|c| !c.is_ascii_digit())
                        .collect();
                    let head: String = a.text.split_whitespace().next().unwrap_or("").into();
                    *whys.entry(format!("{} {head} {key}", a.what)).or_default() += 1;
                }
            }
        }
        println!("{} {}:", cond.name, strategy.name());
        for (k, v) in whys {
            println!("  {v:5} {k}");
        }
    }
}
