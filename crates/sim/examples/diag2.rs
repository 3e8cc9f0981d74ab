use sim::montecarlo::run_seed;
use sim::score::score;
use sim::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let cond = Condition::by_name(&args[1]).unwrap();
    let n: u64 = args[2].parse().unwrap();
    let policy = coastal_policy().unwrap();
    for strategy in [Strategy::TbCspn, Strategy::Opportunistic] {
        let (mut withm, mut lat, mut inter, mut leakedwithm, mut host, mut waits) =
            (0usize, 0.0, 0, 0, 0, 0.0);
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
            let s = score(&run);
            withm += s.latencies_s.len();
            lat += s.latencies_s.iter().sum::<f64>();
            inter += s.intercepted;
            host += s.hostiles;
            leakedwithm +=
                s.latencies_s.len() as u32 - s.intercepted.min(s.latencies_s.len() as u32);
            for m in &run.missions {
                let first = run
                    .output
                    .agents
                    .iter()
                    .find(|a| {
                        a.what == "task"
                            && a.mission.as_deref() == Some(&m.mission_id)
                            && a.actor == "worker/dispatch"
                    })
                    .map(|a| a.t.as_secs_f64());
                if let Some(f) = first {
                    waits += f - m.formed;
                }
                if let Some((_, why)) = &m.ended {
                    *whys
                        .entry(
                            why.split(':')
                                .next()
                                .unwrap_or("")
                                .chars()
                                .filter(|c| !c.is_ascii_digit())
                                .collect(),
                        )
                        .or_default() += 1;
                }
            }
        }
        println!("{} {}: hostiles {host} with mission {withm} mean latency {:.1} intercepted {inter} dispatch-wait total {:.0}s ends {:?}", cond.name, strategy.name(), lat / withm as f64, waits, whys);
    }
}
