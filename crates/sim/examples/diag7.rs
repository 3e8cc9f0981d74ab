use sim::condition::scenario;
use sim::*;
fn main() {
    let mut cond = scenario("swarm").unwrap();
    cond.clock_offsets = vec![
        ("radar".into(), -0.5),
        ("rf".into(), 0.5),
        ("acoustic".into(), 0.5),
        ("eo".into(), 0.5),
    ];
    for skew in [0.0, 0.5] {
        let opts = Options {
            strategy: Strategy::TbCspn,
            seed: 1,
            policy: coastal_policy().unwrap(),
            record_not_fired: false,
            skew_bound_s: skew,
        };
        let run = simulate(&cond, &opts, None).unwrap();
        let rec = &run.output.record;
        for l in [
            "CandidateTarget",
            "ConfirmedAerialObject",
            "PersistentAerialObject",
            "ConfirmedThreat",
            "InterceptMission",
        ] {
            print!("{l} {} ", rec.tokens_labelled(l).len());
        }
        println!(" skew {skew}");
    }
}
