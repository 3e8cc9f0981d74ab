//! PNML against an independent reader: pm4py (installed by `scripts/setup-interop`) opens
//! the coastal net we export and sees the same places, transitions and weighted arcs.

use std::collections::BTreeSet;

use testkit::root;

#[test]
fn pm4py_reads_our_pnml_as_the_same_net() {
    let text = std::fs::read_to_string(root().join("nets/coastal.toml")).expect("net");
    let spec = netspec::parse_net("nets/coastal.toml", &text).expect("net");
    let dir = std::env::temp_dir().join(format!("gswarm-pnml-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let file = dir.join("coastal.pnml");
    std::fs::write(&file, verify::structure::to_pnml(&spec)).expect("write");
    let out = testkit::run_script(
        "import pm4py",
        "pnml_tool.py",
        &[&file.display().to_string()],
    );
    let stdout = String::from_utf8_lossy(&out);
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix("PNML-JSON "))
        .expect("pm4py printed the net");
    let got: serde_json::Value = serde_json::from_str(line).expect("json");
    let names = |k: &str, prefix: &str| -> BTreeSet<String> {
        got[k]
            .as_array()
            .expect("list")
            .iter()
            .filter_map(|v| v.as_str())
            .map(|s| s.trim_start_matches(prefix).to_string())
            .collect()
    };
    let places: BTreeSet<String> = spec.places.iter().map(|p| p.name.clone()).collect();
    let transitions: BTreeSet<String> = spec.transitions.iter().map(|t| t.name.clone()).collect();
    assert_eq!(names("places", "p."), places);
    assert_eq!(names("transitions", "t."), transitions);
    // Arcs as pm4py read them, back to an incidence matrix: the same as ours.
    let c = verify::structure::incidence(&spec);
    let mut back = vec![vec![0i64; transitions.len()]; places.len()];
    let pi = |n: &str| {
        spec.places
            .iter()
            .position(|p| p.name == n.trim_start_matches("p."))
    };
    let ti = |n: &str| {
        spec.transitions
            .iter()
            .position(|t| t.name == n.trim_start_matches("t."))
    };
    for a in got["arcs"].as_array().expect("arcs") {
        let (s, t, w) = (
            a[0].as_str().expect("source"),
            a[1].as_str().expect("target"),
            a[2].as_i64().expect("weight"),
        );
        match (pi(s), ti(t), ti(s), pi(t)) {
            (Some(p), Some(t), _, _) => back[p][t] -= w,
            (_, _, Some(t), Some(p)) => back[p][t] += w,
            _ => panic!("arc {a} joins unknown nodes"),
        }
    }
    assert_eq!(back, c);
    // t7 puts two tasks into uav_task: one arc of weight 2.
    assert!(got["arcs"]
        .as_array()
        .expect("arcs")
        .iter()
        .any(|a| a[0] == "t7_dispatch" && a[1] == "p.uav_task" && a[2] == 2));
}
