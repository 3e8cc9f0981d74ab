//! The verifier's reachable outcomes against brute force: every schedule of a small input
//! space run on a fresh engine from scratch, one by one.

use std::collections::BTreeSet;
use std::path::PathBuf;
use tbcspn::{Config, Engine, EventBody, Time};
use verify::Reduction;

const SPACE: &str = r#"
[space]
name = "small"
[[input]]
name = "radar"
at = [10]
token = { label = "RadarTrack", topics = ["sensor/radar"], source = "radar/1", confidence = 0.72, ttl_s = 30, payload = { track_id = "trk-17", altitude_m = 120.0, speed_mps = 18.0, pos = { "$pos" = [800.0, 2400.0, 120.0] } } }
[[input]]
name = "rf"
at = [[10, 15], 25]
optional = true
token = { label = "RfDetection", topics = ["sensor/rf"], source = "rf/1", confidence = 0.65, ttl_s = 30, payload = { band = "2.4GHz", signature = "fhss", bearing_deg = 20.0, remote_id = false } }
[[input]]
name = "civilian"
at = [[10, 15]]
optional = true
token = { label = "RfDetection", topics = ["sensor/rf"], source = "rf/1", confidence = 0.9, ttl_s = 30, payload = { band = "2.4GHz", signature = "rid", bearing_deg = 19.0, remote_id = true } }
[[input]]
name = "eo"
at = [[15, 20]]
optional = true
token = { label = "EoDetection", topics = ["sensor/eo"], source = "eo/1", confidence = 0.9, ttl_s = 20, payload = { class = "small_uav", class_likelihood = 0.86, pos = { "$pos" = [820.0, 2380.0, 118.0] } } }
[[input]]
name = "approve"
at = [[20, 25]]
optional = true
token = { label = "Authorisation", topics = ["supervisor/authorisation"], source = "op/1", confidence = 1.0, ttl_s = 120, payload = { decision = "approve", mission_type = "intercept", target = "trk-17", reason = "r" } }
"#;

fn permutations(v: &[usize]) -> Vec<Vec<usize>> {
    if v.len() <= 1 {
        return vec![v.to_vec()];
    }
    let mut out = Vec::new();
    for i in 0..v.len() {
        let mut rest = v.to_vec();
        let x = rest.remove(i);
        for mut p in permutations(&rest) {
            p.insert(0, x);
            out.push(p);
        }
    }
    out
}

#[test]
fn the_verifier_reaches_exactly_the_outcomes_of_every_engine_run() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let text = std::fs::read_to_string(root.join("nets/coastal.toml")).expect("net");
    let spec = netspec::parse_net("nets/coastal.toml", &text).expect("net");
    let space = verify::parse_space("small.toml", SPACE).expect("space");
    let grid = verify::timing::grid(&spec, &space, &[]).expect("grid");
    let end = Time(grid.instants.last().expect("instants").0 + grid.quantum);
    // Every input's choices: each grid instant it may arrive at, or never if optional.
    let choices: Vec<Vec<Option<Time>>> = space
        .inputs
        .iter()
        .map(|i| {
            let mut c: Vec<Option<Time>> = grid
                .instants
                .iter()
                .filter(|t| i.may_arrive(**t))
                .map(|t| Some(*t))
                .collect();
            if i.optional {
                c.push(None);
            }
            c
        })
        .collect();
    let mut brute: BTreeSet<Vec<String>> = BTreeSet::new();
    let mut runs = 0u64;
    let mut pick = vec![0usize; choices.len()];
    loop {
        let mut at: Vec<(Time, usize)> = pick
            .iter()
            .enumerate()
            .filter_map(|(i, k)| choices[i][*k].map(|t| (t, i)))
            .collect();
        at.sort();
        // Inputs at the same instant, in every order.
        let mut groups: Vec<Vec<usize>> = Vec::new();
        let mut last = None;
        for (t, i) in &at {
            if last == Some(*t) {
                if let Some(g) = groups.last_mut() {
                    g.push(*i);
                }
            } else {
                groups.push(vec![*i]);
            }
            last = Some(*t);
        }
        let mut orders: Vec<Vec<usize>> = vec![vec![]];
        for g in &groups {
            let mut next = Vec::new();
            for o in &orders {
                for p in permutations(g) {
                    let mut q = o.clone();
                    q.extend(p);
                    next.push(q);
                }
            }
            orders = next;
        }
        for order in orders {
            // The verifier's model of the gate: an authorisation is signed for the live
            // threat it answers (none before it exists).
            let mut e = Engine::new(
                spec.build().expect("builds"),
                Config {
                    record_not_fired: false,
                    ..Config::default()
                },
            )
            .with_authority(Box::new(verify::model_authority::ModelAuthority));
            for i in order {
                let t = choices[i][pick[i]].expect("chosen");
                let d = verify::model_authority::bind(&spec, &e, space.inputs[i].at(t));
                let _ = e.inject(t, d);
            }
            e.advance(end).expect("advances");
            let produced: BTreeSet<String> = e
                .take_events()
                .iter()
                .filter_map(|ev| match &ev.body {
                    EventBody::Fired(f) => Some(
                        f.produced()
                            .map(|(_, t)| t.label().to_string())
                            .collect::<Vec<_>>(),
                    ),
                    _ => None,
                })
                .flatten()
                .collect();
            brute.insert(produced.into_iter().collect());
            runs += 1;
        }
        // Next combination.
        let mut k = 0;
        loop {
            if k == pick.len() {
                break;
            }
            pick[k] += 1;
            if pick[k] < choices[k].len() {
                break;
            }
            pick[k] = 0;
            k += 1;
        }
        if k == pick.len() {
            break;
        }
    }
    assert!(runs > 1000, "{runs} engine runs");
    assert!(brute.len() >= 4, "{brute:?}");
    for reduction in [Reduction::ALL, Reduction::NONE] {
        let out = verify::verify(&spec, &space, &[], reduction, 10_000_000).expect("explores");
        let found: BTreeSet<Vec<String>> = out.finals.into_iter().collect();
        assert_eq!(found, brute, "{reduction:?} after {runs} engine runs");
    }
}
