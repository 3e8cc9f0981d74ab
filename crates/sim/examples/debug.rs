use sim::*;
use tbcspn::Value;
fn main() {
    let cond = condition::scenario(&std::env::args().nth(1).unwrap_or("sim-nominal".into())).unwrap();
    let opts = Options { strategy: Strategy::TbCspn, seed: 1, policy: coastal_policy().unwrap(), record_not_fired: false };
    let run = simulate(&cond, &opts, None).unwrap();
    let hostile: Vec<u32> = run.objects.iter().filter(|o| o.kind == world::Kind::Hostile).map(|o| o.id).collect();
    let mut by_modality = std::collections::BTreeMap::new();
    for o in &run.observations { if o.truth.is_some_and(|t| hostile.contains(&t)) { *by_modality.entry(o.modality).or_insert(0) += 1; } }
    println!("hostile observations: {by_modality:?}");
    for t in run.output.record.tokens_labelled("PossibleUAV").iter().chain(run.output.record.tokens_labelled("LikelyDroneLink").iter()).chain(run.output.record.tokens_labelled("ConfirmedAerialObject").iter()) {
        let Some(Value::List(l)) = t.payload().get("obs") else { continue };
        let truths: Vec<Option<u32>> = l.iter().filter_map(|v| if let Value::Int(i) = v { run.observations.get(*i as usize - 1).map(|o| o.truth) } else { None }).collect();
        if truths.iter().any(|x| x.is_some_and(|x| hostile.contains(&x))) {
            println!("{:>6.1} {} {:?} conf {:.2}", t.t().as_secs_f64(), t.label(), t.payload().get("track_id").or(t.payload().get("bearing_deg")), t.confidence());
        }
    }
    for o in &run.objects { if o.kind == world::Kind::Hostile { println!("{:?}", o.behaviour); } }
}
