//! The command line as users and scripts meet it.

use std::process::Command;

fn gswarm(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_gswarm"))
        .args(args)
        .output()
        .expect("gswarm runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn run_without_arguments_runs_nominal() {
    let (ok, plain, _) = gswarm(&[]);
    let (_, nominal, _) = gswarm(&["run", "--scenario", "nominal"]);
    assert!(ok);
    assert_eq!(plain, nominal);
    assert!(plain.contains("t6_mission_release fired"));
    assert!(plain.contains("Evidence for"));
}

#[test]
fn json_is_one_object_per_event_with_t_and_kind() {
    for s in [
        "nominal",
        "stale-eo",
        "authorisation-withheld",
        "conflicting",
    ] {
        let (ok, out, err) = gswarm(&["run", "--scenario", s, "--json"]);
        assert!(ok, "{err}");
        let mut n = 0;
        for line in out.lines() {
            let v: serde_json::Value = serde_json::from_str(line).expect("a JSON object per line");
            assert!(v["t"].is_number(), "{line}");
            assert!(v["kind"].is_string(), "{line}");
            n += 1;
        }
        assert!(n > 10, "{s}: {n} events");
    }
}

#[test]
fn run_takes_any_net_and_event_file() {
    let dir = std::env::temp_dir().join(format!("gswarm-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let net = dir.join("echo.toml");
    std::fs::write(
        &net,
        "[net]\nname = \"echo\"\n[[place]]\nname = \"in\"\ntopics = [\"ping\"]\n[[place]]\nname = \"out\"\n\
         [[transition]]\nname = \"echo\"\ninputs = [{ place = \"in\", var = \"p\" }]\n\
         [[transition.output]]\nplace = \"out\"\nlabel = \"Pong\"\nconfidence = \"p.confidence\"\nttl_s = 5\n",
    )
    .expect("write net");
    let events = dir.join("echo.jsonl");
    std::fs::write(
        &events,
        "{\"at\": 1.0, \"token\": {\"label\": \"Ping\", \"topics\": [\"ping\"], \"source\": \"me\", \"confidence\": 0.5, \"ttl_s\": 3}}\n",
    )
    .expect("write events");
    let (ok, out, err) = gswarm(&[
        "run",
        "--net",
        net.to_str().expect("utf8"),
        "--events",
        events.to_str().expect("utf8"),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("echo fired"), "{out}");
    assert!(out.contains("Pong"), "{out}");
}

#[test]
fn net_check_reports_problems_with_positions_and_fails() {
    let dir = std::env::temp_dir().join(format!("gswarm-check-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "[net]\nname = \"bad\"\n[[place]]\nname = \"a\"\n[[transition]]\nname = \"t\"\ninputs = [{ place = \"b\", var = \"x\" }]\nguard = \"x.confidence > \\\"high\\\"\"\n",
    )
    .expect("write");
    let (ok, _, err) = gswarm(&["net", "check", bad.to_str().expect("utf8")]);
    assert!(!ok);
    assert!(err.contains("bad.toml:7:22: UnknownPlace"), "{err}");
    assert!(err.contains("bad.toml:8:"), "{err}");
    let (ok, out, _) = gswarm(&[
        "net",
        "check",
        concat!(env!("CARGO_MANIFEST_DIR"), "/../../nets/coastal.toml"),
    ]);
    assert!(ok);
    assert!(out.contains("is valid"));
}

#[test]
fn net_dot_renders_graphviz() {
    let (ok, out, _) = gswarm(&[
        "net",
        "dot",
        concat!(env!("CARGO_MANIFEST_DIR"), "/../../nets/coastal.toml"),
    ]);
    assert!(ok);
    assert!(out.starts_with("digraph \"coastal\""));
    assert!(out.contains("\"p:civilian_traffic\" -> \"t:t3_candidate_target\" [arrowhead=odot"));
}

#[test]
fn unknown_scenario_is_a_clear_error() {
    let (ok, _, err) = gswarm(&["run", "--scenario", "nope"]);
    assert!(!ok);
    assert!(err.contains("unknown scenario \"nope\""), "{err}");
}
