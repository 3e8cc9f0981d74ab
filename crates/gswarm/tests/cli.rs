//! The command line as users and scripts meet it.

use std::process::Command;

mod common;
use common::gswarm;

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

#[test]
fn simulator_scenarios_print_a_timeline_or_json() {
    let (ok, out, err) = gswarm(&["run", "--scenario", "swarm"]);
    assert!(ok, "{err}");
    assert!(out.contains("t6_mission_release on"), "{out}");
    assert!(out.contains("delegation:cdr.rossi: approved interception"));
    assert!(out.contains("Ground truth:") && out.contains("Score:"));
    let (ok, out, err) = gswarm(&["run", "--scenario", "spoofing", "--json"]);
    assert!(ok, "{err}");
    let mut agents = 0;
    for line in out.lines() {
        let v: serde_json::Value = serde_json::from_str(line).expect("JSON per line");
        assert!(v["t"].is_number() && v["kind"].is_string(), "{line}");
        agents += usize::from(v["kind"] == "agent");
    }
    assert!(agents > 0);
    let (ok, _, err) = gswarm(&["run", "--scenario", "swarm", "--strategy", "bogus"]);
    assert!(
        !ok && err.contains("possible values: tb-cspn, opportunistic, single-sensor"),
        "{err}"
    );
}

#[test]
fn a_human_supervisor_answers_on_standard_input() {
    use std::io::Write;
    use std::process::Stdio;
    let ask = |answer: &str| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_gswarm"))
            .args([
                "run",
                "--scenario",
                "sim-nominal",
                "--supervisor",
                "human",
                "--operator",
                "lt.bianchi",
            ])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawns");
        let mut stdin = child.stdin.take().expect("stdin");
        stdin.write_all(answer.as_bytes()).expect("writes");
        drop(stdin);
        let out = child.wait_with_output().expect("runs");
        assert!(out.status.success());
        (
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (out, prompt) = ask("a confirmed on camera\n");
    assert!(prompt.contains("Authorise interception?"), "{prompt}");
    assert!(
        out.contains("operator:lt.bianchi: approved interception"),
        "{out}"
    );
    assert!(out.contains("confirmed on camera"));
    assert!(out.contains("t6_mission_release on"));
    let (out, _) = ask("d not on my watch\n");
    assert!(
        out.contains("operator:lt.bianchi: denied interception"),
        "{out}"
    );
    assert!(!out.contains("t6_mission_release on"));
    // No answer at all (end of input) is a denial, never an approval.
    let (out, _) = ask("");
    assert!(out.contains("no answer from the operator"), "{out}");
    assert!(!out.contains("t6_mission_release on"));
}

#[test]
fn monte_carlo_writes_the_report() {
    let dir = std::env::temp_dir().join(format!("gswarm-sim-{}", std::process::id()));
    let d = dir.display().to_string();
    let (ok, out, err) = gswarm(&[
        "sim",
        "--runs",
        "2",
        "--seed",
        "5",
        "--conditions",
        "nominal,jamming",
        "--out",
        &d,
    ]);
    assert!(ok, "{err}");
    assert!(
        out.contains("tb-cspn") && out.contains("single-sensor") && out.contains("opportunistic")
    );
    for f in [
        "report.html",
        "summary.json",
        "interception.svg",
        "false-missions.svg",
        "latency.svg",
    ] {
        let text = std::fs::read_to_string(dir.join(f)).unwrap_or_default();
        assert!(text.len() > 200, "{f}: {} bytes", text.len());
        if f.ends_with(".svg") {
            assert!(text.contains("<svg"), "{f}");
        }
    }
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("summary.json")).unwrap_or_default(),
    )
    .expect("json");
    assert_eq!(summary["cells"].as_array().map(Vec::len), Some(6));
    assert_eq!(summary["runs_per_condition"], 2);
    let (ok, _, err) = gswarm(&["sim", "--runs", "1", "--conditions", "tsunami", "--out", &d]);
    assert!(!ok && err.contains("unknown condition"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_recorded_run_verifies_replays_explains_and_tampering_is_named() {
    let dir = std::env::temp_dir().join(format!("gswarm-db-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let db = dir.join("nominal.db");
    let d = db.display().to_string();
    let (ok, _, err) = gswarm(&["run", "--scenario", "compromised-worker", "--db", &d]);
    assert!(ok && err.contains("recorded into"), "{err}");
    let (ok, out, _) = gswarm(&["audit", "verify", &d]);
    assert!(ok && out.contains(": ok,"), "{out}");
    let (ok, head, _) = gswarm(&["audit", "head", &d]);
    assert!(ok);
    let head = head
        .split_whitespace()
        .next()
        .unwrap_or_default()
        .to_string();
    let (ok, out, err) = gswarm(&["replay", &d]);
    assert!(ok && out.contains("replay identical"), "{out}{err}");
    let (ok, out, err) = gswarm(&["explain", &d, "M-trk-17-9"]);
    assert!(ok, "{err}");
    for needle in [
        "RadarTrack",
        "RfDetection",
        "EoDetection",
        "Decided by operator/lt.rossi (key lt.rossi-2027-04): approve intercept for #9 ConfirmedThreat (target trk-17",
        "UAVCommand",
        "Safety interventions",
        "Cut",
        // What the decision did: the firing that took it.
        "taken by t6_mission_release into #11 InterceptMission",
    ] {
        assert!(out.contains(needle), "{needle} missing:\n{out}");
    }
    let (ok, out, _) = gswarm(&["explain", &d, "M-trk-17-9", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    assert!(ok && v["evidence"]["from"].is_array() && v["safety"].is_array());
    let (ok, _, err) = gswarm(&["explain", &d, "M-nope"]);
    assert!(!ok && err.contains("missions: "), "{err}");
    // The entries, as the file holds them (its blocks are compressed).
    let (ok, out, _) = gswarm(&["audit", "entries", &d, "--kind", "safety", "--json"]);
    let lines: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect();
    assert!(ok && !lines.is_empty(), "{out}");
    assert!(lines
        .iter()
        .all(|v| v["kind"] == "safety" && v["body"].is_object()));
    let (ok, all, _) = gswarm(&["audit", "entries", &d]);
    assert!(
        ok && all.lines().next().is_some_and(|l| l.starts_with("1 ")),
        "{all}"
    );
    // One byte of an entry changed (the file's blocks are compressed, so the byte is changed
    // as the file's format lays it out; crates/store/tests/tamper.rs flips bytes of the file
    // itself): named, with its entry.
    let radar = store::Store::read(&db)
        .expect("reads")
        .entries(None)
        .expect("entries")
        .into_iter()
        .find(|e| e.body.contains("radar/coastal-1"))
        .expect("a radar entry")
        .seq;
    store::forgery::set_body(&db, radar, &{
        let all = store::forgery::entries(&db).expect("entries");
        let e = all.iter().find(|e| e.seq == radar).expect("entry");
        e.body.replacen("radar/coastal-1", "radar/coastal-2", 1)
    })
    .expect("tampered");
    let (ok, _, err) = gswarm(&["audit", "verify", &d]);
    assert!(
        !ok && err.contains(&format!("entry {radar} does not match the chain")),
        "{err}"
    );
    let (ok, out, err) = gswarm(&["audit", "entries", &d]);
    assert!(
        !ok && out.contains("radar/coastal-2") && err.contains("does not match the chain"),
        "{err}"
    );
    let (ok, _, err) = gswarm(&["audit", "verify", &d, "--head", &head]);
    assert!(!ok && err.contains("entry"), "{err}");
    let (ok, _, err) = gswarm(&["replay", &d]);
    assert!(!ok && err.contains("does not match"), "{err}");
    // Issue 17: `audit head` verifies before it prints, so a broken store has no head to
    // publish.
    let (ok, out, err) = gswarm(&["audit", "head", &d]);
    assert!(
        !ok && out.is_empty() && err.contains("does not match the chain"),
        "{out}{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn keys_new_writes_an_owner_only_file_and_never_prints_the_secret() {
    let dir = std::env::temp_dir().join(format!("gswarm-keys-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let k = dir.join("me.key");
    let kp = k.display().to_string();
    let (ok, out, err) = gswarm(&[
        "keys",
        "new",
        "--id",
        "me-1",
        "--holder",
        "operator/me",
        "--out",
        &kp,
    ]);
    assert!(ok, "{err}");
    let text = std::fs::read_to_string(&k).expect("key file");
    let secret = text
        .lines()
        .find(|l| l.starts_with("secret"))
        .expect("secret line");
    let secret = secret.trim_start_matches("secret = ").trim_matches('"');
    assert_eq!(secret.len(), 64);
    assert!(!out.contains(secret) && !err.contains(secret));
    assert!(out.contains("public key") && out.contains("[[key]]"));
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&k).expect("meta").permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
    }
    let (ok, _, err) = gswarm(&["keys", "new", "--id", "x", "--holder", "y", "--out", &kp]);
    assert!(!ok && err.contains("must not exist"), "{err}");
    // What it signs, for the ConfirmedThreat #9 of the case study's evidence, releases the
    // mission in a run whose registry lists the key.
    let sensors: String = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/coastal/nominal.jsonl"
    ))
    .expect("nominal")
    .lines()
    .filter(|l| !l.contains("\"Authorisation\""))
    .map(|l| format!("{l}\n"))
    .collect();
    let events = dir.join("sensors.jsonl");
    std::fs::write(&events, &sensors).expect("events");
    let public = out
        .lines()
        .find_map(|l| l.strip_prefix("public key "))
        .expect("public key");
    let registry = dir.join("registry.toml");
    std::fs::write(
        &registry,
        common::one_key_registry("me-1", "operator/me", public),
    )
    .expect("registry");
    let (ev, reg) = (events.display().to_string(), registry.display().to_string());
    let sign = |subject: &str| {
        gswarm(&[
            "auth",
            "sign",
            "--key",
            &kp,
            "--at",
            "25",
            "--subject",
            subject,
            "--events",
            &ev,
            "--registry",
            &reg,
            "--reason",
            "test",
        ])
    };
    let (ok, line, err) = sign("9");
    assert!(ok, "{err}");
    assert!(line.contains("\"key_id\":\"me-1\"") && line.contains("\"subject\":9"));
    assert!(err.contains("signed for #9 ConfirmedThreat"), "{err}");
    let with = dir.join("with.jsonl");
    // The signed line goes where the operator's answer would come: before the last instant.
    let (head, last) = sensors.trim_end().rsplit_once('\n').expect("lines");
    std::fs::write(&with, format!("{head}\n{line}{last}\n")).expect("events");
    let (ok, run, err) = gswarm(&[
        "run",
        "--events",
        &with.display().to_string(),
        "--registry",
        &reg,
    ]);
    assert!(ok && run.contains("t6_mission_release fired"), "{run}{err}");
    // No token #99 is live at 25 s: nothing to sign for.
    let (ok, _, err) = sign("99");
    assert!(!ok && err.contains("no token #99 is live at 25 s"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_case_study_runs_on_the_wire_to_the_same_mission() {
    std::env::set_var("ROS_DOMAIN_ID", "43");
    let (ok, wired, err) = gswarm(&["run", "--scenario", "nominal", "--wire"]);
    assert!(ok, "{err}");
    assert!(
        err.contains("2 ASTERIX, 1 RF-report and 1 ONVIF datagrams")
            && err.contains("2 acknowledged; 1 ROS 2 goals out"),
        "{err}"
    );
    let (_, local, _) = gswarm(&["run", "--scenario", "nominal"]);
    let fired = |t: &str| {
        t.lines()
            .filter(|l| l.contains(" fired (#"))
            .map(|l| {
                l.split(" fired")
                    .next()
                    .unwrap_or_default()
                    .trim()
                    .to_string()
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(fired(&wired), fired(&local));
    assert!(wired.contains("t6_mission_release fired"));
}

#[test]
fn verify_holds_on_the_shipped_net_and_a_broken_nets_counterexample_replays_in_run() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let p = |rel: &str| root.join(rel).display().to_string();
    let (ok, out, err) = gswarm(&[
        "verify",
        &p("nets/coastal.toml"),
        "--inputs",
        &p("verify/coastal.toml"),
        "--json",
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).expect("one JSON object");
    assert_eq!(v["holds"], true, "{out}");
    assert!(v["stats"]["states"].as_u64().is_some_and(|s| s > 10_000));
    let dir = std::env::temp_dir().join(format!("gswarm-verify-{}", std::process::id()));
    // A broken net's counterexample replays in `gswarm run`: transition 3 without its window
    // fuses radar and RF reports too far apart (one with an authorisation replays too, signed
    // for the counterexample: the next test).
    let broken = p("verify/broken/no-candidate-window.toml");
    let (ok, out, err) = gswarm(&[
        "verify",
        &broken,
        "--inputs",
        &p("verify/coastal.toml"),
        "--counterexamples",
        &dir.display().to_string(),
    ]);
    assert!(!ok, "a violated property fails the command");
    assert!(
        out.contains("VIOLATED  windows") && err.contains("violated"),
        "{out}\n{err}"
    );
    let cx = dir.join("windows.jsonl").display().to_string();
    let fired = |net: &str| {
        let (ok, out, err) = gswarm(&["run", "--net", net, "--events", &cx, "--json"]);
        assert!(ok, "{err}");
        out.lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .filter(|e| e["transition"] == "t3_candidate_target" && e["kind"] == "fired")
            .count()
    };
    assert!(
        fired(&broken) >= 1,
        "the broken net fuses outside the window"
    );
    assert_eq!(
        fired(&p("nets/coastal.toml")),
        0,
        "the shipped net does not"
    );
    // A net that would release a mission on a denial is refused before it is explored.
    let broken = p("verify/broken/approval-unchecked.toml");
    let (ok, out, err) = gswarm(&["verify", &broken, "--inputs", &p("verify/coastal.toml")]);
    assert!(
        !ok && err.contains("approval-unchecked.toml:198:") && err.contains("to approve"),
        "{out}{err}"
    );
    // Under --json a refusal is an answer a program can read: no verdict, the stage that
    // refused, the problems one by one (it printed nothing on stdout before).
    let (ok, out, _) = gswarm(&[
        "verify",
        &broken,
        "--inputs",
        &p("verify/coastal.toml"),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(out.trim()).expect("one JSON object");
    let problems = v["refused"]["problems"].as_array().expect("problems");
    assert!(
        !ok && v["holds"] == false
            && v["refused"]["stage"] == "net"
            && problems.len() >= 2
            && problems.iter().any(|l| l
                .as_str()
                .is_some_and(|l| l.contains("approval-unchecked.toml:198:"))),
        "{out}"
    );
    let (ok, out, _) = gswarm(&[
        "verify",
        &p("nets/coastal.toml"),
        "--inputs",
        &p("nets/coastal.toml"),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(out.trim()).expect("one JSON object");
    assert!(!ok && v["refused"]["stage"] == "inputs", "{out}");
}

/// The nominal feed as bytes, with `extra` lines inserted before its authorisation.
fn nominal_with(extra: &[&[u8]]) -> Vec<u8> {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../scenarios/coastal/nominal.jsonl"),
    )
    .expect("nominal");
    let mut out = Vec::new();
    for l in text.lines() {
        if l.contains("\"Authorisation\"") {
            for x in extra {
                out.extend_from_slice(x);
                out.push(b'\n');
            }
        }
        out.extend_from_slice(l.as_bytes());
        out.push(b'\n');
    }
    out
}

#[test]
fn a_line_that_is_not_utf8_or_holds_a_control_character_costs_only_itself() {
    let dir = std::env::temp_dir().join(format!("gswarm-bytes-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let feed = dir.join("feed.jsonl");
    // A byte that is no UTF-8, and a source whose newline would print a forged timeline line.
    let forged = br#"{"at": 20.0, "token": {"label": "RadarTrack", "topics": ["sensor/radar"], "source": "radar/x\n  23.0  \u2713 t6_mission_release fired", "confidence": 0.5, "ttl_s": 30, "payload": {"track_id": "trk-9", "pos": {"$pos": [1.0, 2.0, 3.0]}}}}"#;
    // And a bidi override that would print the source reversed.
    let reversed = "{\"at\": 21.0, \"token\": {\"label\": \"RadarTrack\", \"topics\": [\"sensor/radar\"], \"source\": \"radar/\u{202e}1-latsaoc\", \"confidence\": 0.5, \"ttl_s\": 30, \"payload\": {\"track_id\": \"trk-1\u{200b}7\", \"pos\": {\"$pos\": [1.0, 2.0, 3.0]}}}}";
    std::fs::write(
        &feed,
        nominal_with(&[b"{\"at\": 19.0}\xff", forged, reversed.as_bytes()]),
    )
    .expect("feed");
    let feed = feed.to_str().expect("utf8");
    let (ok, out, err) = gswarm(&["run", "--events", feed]);
    assert!(ok, "{err}");
    assert!(
        out.contains("t6_mission_release fired"),
        "the rest still runs:\n{out}"
    );
    assert!(out.contains("not valid UTF-8"), "{out}");
    assert!(
        !out.lines().any(|l| l.trim_start().starts_with("23.0")),
        "no forged line:\n{out}"
    );
    assert!(
        out.contains("radar/x\\u{a}"),
        "the newline is shown escaped:\n{out}"
    );
    let (_, json, _) = gswarm(&["run", "--events", feed, "--json"]);
    assert!(
        json.matches("control_character").count() >= 2,
        "the forged source is refused:\n{json}"
    );
    // A recording node records the bad line and goes on.
    let db = dir.join("n.db");
    let db = db.to_str().expect("utf8");
    let (ok, _, err) = gswarm(&[
        "node",
        "--db",
        db,
        "--events",
        feed,
        "--deployment",
        "guarded-swarms/case-study",
    ]);
    assert!(ok, "{err}");
    assert!(
        err.contains("dispatched") || err.contains("node done"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_restarted_node_refuses_a_feed_that_is_not_the_one_it_recorded() {
    let dir = std::env::temp_dir().join(format!("gswarm-refeed-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let feed = dir.join("feed.jsonl");
    std::fs::write(&feed, nominal_with(&[])).expect("feed");
    let db = dir.join("n.db");
    let (db, feed_s) = (db.to_str().expect("utf8"), feed.to_str().expect("utf8"));
    let args = [
        "node",
        "--db",
        db,
        "--events",
        feed_s,
        "--deployment",
        "guarded-swarms/case-study",
    ];
    let (ok, _, err) = gswarm(&args);
    assert!(ok, "{err}");
    // The same feed again: nothing new, nothing refused.
    let (ok, _, err) = gswarm(&args);
    assert!(ok, "{err}");
    // One line prepended: every recorded line would be fed from the wrong place.
    let mut shifted = b"{\"at\": 1.0}\n".to_vec();
    shifted.extend(nominal_with(&[]));
    std::fs::write(&feed, shifted).expect("feed");
    let (ok, _, err) = gswarm(&args);
    assert!(!ok);
    assert!(
        err.contains("line 1 differs from the input 1 this store recorded"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 17: on a simulator store, explain stopped at consultant tokens citing observation
/// numbers the store did not hold, nested one level per CandidateTarget refresh (62
/// columns), and listed nothing downstream. Now the store keeps the sensor reports, the
/// refreshes are one line with their count, and the mission's tasks, vehicles, capture and
/// end are listed.
#[test]
fn a_simulator_mission_is_explained_down_to_the_sensor_reports() {
    let dir = std::env::temp_dir().join(format!("gs-cli-{}-simexplain", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let db = dir.join("sim.db").display().to_string();
    let (ok, _, err) = gswarm(&["run", "--scenario", "swarm", "--db", &db]);
    assert!(ok, "{err}");
    let (_, _, err) = gswarm(&["explain", &db, "none"]);
    let first = err
        .split("missions: ")
        .nth(1)
        .and_then(|m| m.split(", ").next())
        .map(|m| m.trim().to_string())
        .expect("a mission");
    let (ok, out, err) = gswarm(&["explain", &db, &first]);
    assert!(ok, "{err}");
    assert!(out.contains("↳ sensor report #"), "{out}");
    assert!(!out.contains("not in this store"), "{out}");
    assert!(out.contains("(radar-1, stamped "), "{out}");
    assert!(out.contains("refreshed "), "{out}");
    let deepest = out
        .lines()
        .map(|l| l.len() - l.trim_start().len())
        .max()
        .unwrap_or(0);
    assert!(deepest <= 14, "nested {deepest} columns deep");
    assert!(
        out.contains("Tasks and commands carrying its id (vehicles uav-"),
        "{out}"
    );
    assert!(
        out.contains("What the vehicles and the world did on it:"),
        "{out}"
    );
    assert!(out.contains("mission_end"), "{out}");
    assert!(out.contains("signature verifies"), "{out}");
    let (ok, json, _) = gswarm(&["explain", &db, &first, "--json"]);
    assert!(ok);
    let v: serde_json::Value = serde_json::from_str(&json).expect("json");
    assert!(v["sensor_reports"]
        .as_object()
        .is_some_and(|o| !o.is_empty()));
    assert!(v["authorisations"][0]["signature_verifies"].as_bool() == Some(true));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 18: a pumping net hung `gswarm verify` (`--states-max 10` never took effect), and a
/// partial run printed "holds" beside "PARTIAL". It stops at its bound, says UNKNOWN, and
/// fails; and `--time-limit` stops it too.
#[test]
fn a_partial_verification_says_unknown_and_fails() {
    let dir = std::env::temp_dir().join(format!("gswarm-pump-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let net = dir.join("pump.toml");
    std::fs::write(
        &net,
        "[net]\nname = \"pump\"\n[[place]]\nname = \"obs\"\ntopics = [\"sensor/x\"]\n[[transition]]\nname = \"pump\"\ninputs = [{ place = \"obs\", var = \"o\" }]\n[[transition.output]]\nplace = \"obs\"\nlabel = \"X\"\nconfidence = 1.0\nttl_s = 10\n",
    )
    .expect("net");
    let space = dir.join("space.toml");
    std::fs::write(
        &space,
        "[space]\nname = \"two reports\"\n[[input]]\nname = \"x\"\nat = [[1, 20]]\ntoken = { label = \"X\", topics = [\"sensor/x\"], source = \"s/1\", confidence = 1.0, ttl_s = 10 }\n[[input]]\nname = \"y\"\nat = [[1, 20]]\noptional = true\ntoken = { label = \"X\", topics = [\"sensor/x\"], source = \"s/2\", confidence = 1.0, ttl_s = 10 }\n",
    )
    .expect("space");
    let (n, s) = (net.display().to_string(), space.display().to_string());
    // (A label nothing carries would be refused: the property must name what the net has.)
    let never = "never count(obs) > 1000";
    let verify = |limit: &[&str]| {
        let mut args = vec!["verify", &n, "--inputs", &s, "--property", never];
        args.extend(limit);
        gswarm(&args)
    };
    let (ok, out, err) = verify(&["--states-max", "10"]);
    assert!(!ok, "{out}{err}");
    assert!(out.contains("PARTIAL: --states-max reached"), "{out}");
    assert!(
        out.contains(&format!("UNKNOWN   {never}")) && !out.contains("holds"),
        "{out}"
    );
    assert!(err.contains("nothing is proven"), "{err}");
    let (ok, out, _) = verify(&["--states-max", "10", "--json"]);
    let v: serde_json::Value = serde_json::from_str(out.trim()).expect("json");
    assert!(
        !ok && v["holds"] == false && v["verdicts"][never] == "unknown",
        "{out}"
    );
    assert!(
        v["stats"]["states"].as_u64().is_some_and(|s| s <= 10),
        "{out}"
    );
    let (ok, out, _) = verify(&["--time-limit", "0"]);
    assert!(
        !ok && out.contains("PARTIAL: --time-limit reached"),
        "{out}"
    );
    // A limit no duration holds, or none at all, is refused as a usage error, not a panic
    // (an outsider's `1e308`) nor a silent "no limit" (`inf`, `NaN`).
    for bad in ["1e308", "inf", "NaN", "1e10"] {
        let (ok, out, err) = verify(&["--time-limit", bad]);
        assert!(
            !ok && err.contains("a finite number from 0") && !err.contains("panicked"),
            "{bad}: {out}{err}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 18: a counterexample with an authorisation did not replay: the verifier explores
/// with a model of the gate, `gswarm run` wants a real signature, and the line was refused
/// (`input_rejected`, exit 0, no violation). Each authorisation in a counterexample is now
/// signed for its subject by a key made for it, with the registry written beside it, and the
/// run reaches the same violation at the same instant; without that registry it is refused.
#[test]
fn a_counterexample_with_an_authorisation_replays_in_run_to_the_same_violation() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let p = |rel: &str| root.join(rel).display().to_string();
    let dir = std::env::temp_dir().join(format!("gswarm-cx-auth-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let never = "never produced(InterceptMission)";
    let (ok, out, _) = gswarm(&[
        "verify",
        &p("nets/coastal.toml"),
        "--inputs",
        &p("verify/coastal.toml"),
        "--property",
        never,
        "--counterexamples",
        &dir.display().to_string(),
        "--json",
    ]);
    assert!(!ok);
    let v: serde_json::Value = serde_json::from_str(out.trim()).expect("json");
    let at = v["violations"][0]["at_s"].as_f64().expect("a violation");
    let cx = dir.join("never_produced_InterceptMission_.jsonl");
    let registry = cx.with_extension("registry.toml");
    assert!(std::fs::read_to_string(&cx)
        .expect("cx")
        .contains("\"signature\""));
    let net = p("nets/coastal.toml");
    let formed = |extra: &[&str]| {
        let mut args = vec!["run", "--net", &net];
        let c = cx.display().to_string();
        args.extend(["--events", &c, "--json"]);
        args.extend(extra);
        let (ok, out, err) = gswarm(&args);
        assert!(ok, "{err}");
        out.lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .filter(|e| e["kind"] == "fired" && e["transition"] == "t6_mission_release")
            .filter_map(|e| e["t"].as_f64())
            .collect::<Vec<f64>>()
    };
    let r = registry.display().to_string();
    let times = formed(&["--registry", &r]);
    assert_eq!(times.len(), 1, "one InterceptMission");
    assert!(
        (times[0] - at).abs() < 1e-9,
        "at {} as the verifier said ({at})",
        times[0]
    );
    assert!(
        formed(&[]).is_empty(),
        "the built-in registry does not know the counterexample's key"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 26: the conflicting scenario resolved, from the record. `explain` names who resolved
/// what (the decision on HeldConflict #8 and the CandidateTarget it became) beside the
/// interception; the unresolved scenario releases nothing.
#[test]
fn a_resolved_conflict_is_explained_with_who_resolved_it() {
    let dir = std::env::temp_dir().join(format!("gswarm-conflict-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let d = dir.join("resolved.db").display().to_string();
    let (ok, _, err) = gswarm(&["run", "--scenario", "conflict-resolved", "--db", &d]);
    assert!(ok, "{err}");
    let (ok, out, err) = gswarm(&["explain", &d, "M-trk-17-13"]);
    assert!(ok, "{err}");
    for needle in [
        "approve conflict_resolution for #8 HeldConflict (target trk-17",
        "Remote ID FIN87astrdge12k8 declared spoofed",
        "taken by t3s_resolved_spoofed into #10 CandidateTarget",
        "approve intercept for #13 ConfirmedThreat",
        "LikelyCivilianTraffic",
    ] {
        assert!(out.contains(needle), "{needle} missing:\n{out}");
    }
    let (ok, out, _) = gswarm(&["explain", &d, "M-trk-17-13", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    assert!(ok);
    assert_eq!(v["authorisations"][0]["subject_label"], "HeldConflict");
    assert_eq!(
        v["authorisations"][0]["taken_by"]["transition"],
        "t3s_resolved_spoofed"
    );
    let (ok, out, _) = gswarm(&["replay", &d]);
    assert!(ok && out.contains("replay identical"), "{out}");
    // Without the resolution: nothing is released.
    let (ok, out, err) = gswarm(&["run", "--scenario", "conflicting", "--json"]);
    assert!(ok, "{err}");
    assert!(!out.contains("InterceptMission") && out.contains("HeldConflict"));
}

/// `verify --json` answered with nothing on stdout when its counterexamples could not be
/// written, or when `--mutants` was asked of a net that does not verify; and two properties
/// that differ only in `&&` and `||` wrote one file, the second over the first (an
/// outsider's). The report is printed whole in each case, and each counterexample kept.
#[test]
fn verify_reports_whatever_its_counterexamples_and_keeps_each_of_them() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let p = |rel: &str| root.join(rel).display().to_string();
    let dir = std::env::temp_dir().join(format!("gswarm-cx-apart-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let file = dir.join("a-file");
    std::fs::write(&file, "").expect("file");
    let broken = p("verify/broken/no-candidate-window.toml");
    let space = p("verify/coastal.toml");
    let under_a_file = file.join("sub").display().to_string();
    for extra in [
        vec!["--counterexamples", under_a_file.as_str()],
        vec!["--mutants"],
    ] {
        let mut args = vec![
            "verify",
            broken.as_str(),
            "--inputs",
            space.as_str(),
            "--json",
        ];
        args.extend(&extra);
        let (ok, out, err) = gswarm(&args);
        let v: serde_json::Value = serde_json::from_str(out.trim())
            .unwrap_or_else(|e| panic!("{extra:?}: no JSON ({e}): {out}{err}"));
        assert!(
            !ok && v["verdicts"]["windows"] == "violated",
            "{extra:?}: {out}"
        );
    }
    let (_, out, _) = gswarm(&[
        "verify",
        &broken,
        "--inputs",
        &space,
        "--json",
        "--counterexamples",
        &under_a_file,
    ]);
    let v: serde_json::Value = serde_json::from_str(out.trim()).expect("json");
    assert!(
        v["counterexamples_unwritten"]
            .as_str()
            .is_some_and(|e| e.contains("a-file")),
        "{out}"
    );
    // Mutants whose counterexamples cannot be written: the mutation report still comes.
    let (ok, out, _) = gswarm(&[
        "verify",
        &p("nets/wildfire.toml"),
        "--inputs",
        &p("verify/wildfire.toml"),
        "--mutants",
        "--counterexamples",
        &under_a_file,
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(out.trim()).expect("json");
    assert!(
        !ok && v["killed"].as_u64().is_some_and(|k| k > 0)
            && v["counterexamples_unwritten"].is_string(),
        "{out}"
    );
    // A file without an end is refused at its size, not read until memory runs out (an
    // outsider's /dev/zero got the process killed by the kernel at 24 GB).
    let (ok, out, _) = gswarm(&["verify", "/dev/zero", "--inputs", &space, "--json"]);
    let v: serde_json::Value = serde_json::from_str(out.trim()).expect("json");
    assert!(
        !ok && v["refused"]["stage"] == "net"
            && v["refused"]["error"]
                .as_str()
                .is_some_and(|e| e.contains("larger than")),
        "{out}"
    );
    let cx = dir.join("cx");
    let (ok, _, _) = gswarm(&[
        "verify",
        &p("nets/coastal.toml"),
        "--inputs",
        &space,
        "--property",
        "never produced(PossibleUAV) && !produced(InterceptMission)",
        "--property",
        "never produced(PossibleUAV) || !produced(InterceptMission)",
        "--counterexamples",
        &cx.display().to_string(),
        "--threads",
        "1",
    ]);
    let files: Vec<_> = std::fs::read_dir(&cx)
        .expect("written")
        .flatten()
        .map(|e| std::fs::read_to_string(e.path()).expect("text"))
        .collect();
    assert!(!ok && files.len() == 2 && files[0] != files[1], "{files:?}");
}

/// A node tells its operator what it refused of its feed, on stderr, as it goes and counted
/// at the end; it goes on and exits 0, every refusal recorded (an outside review's bad lines
/// went unsaid: `gswarm run` shows them in its timeline, `gswarm node` printed nothing).
#[test]
fn a_node_says_what_it_refused_of_its_feed_and_goes_on() {
    let dir = testkit::scratch("gswarm-cli", "refused");
    let events = dir.join("feed.jsonl");
    std::fs::write(
        &events,
        "{\"at\": NaN}\n{\"at\": 1.0, \"token\": {\"label\": \"RadarTrack\", \"topics\": [\"sensor/radar\"], \"source\": \"radar/1\", \"confidence\": 0.5, \"ttl_s\": 1e9, \"payload\": {\"track_id\": \"t\", \"altitude_m\": 1.0, \"speed_mps\": 1.0, \"pos\": {\"$pos\": [1.0, 1.0, 1.0]}}}}\n{\"at\": 20.0}\n",
    )
    .expect("feed");
    let db = dir.join("n.db").display().to_string();
    let feed = events.display().to_string();
    let node = || gswarm(&["node", "--db", &db, "--events", &feed]);
    let (ok, _, err) = node();
    assert!(ok, "{err}");
    assert!(err.contains("⊘ input 1 rejected: expected value"), "{err}");
    assert!(err.contains("longer than radar_obs allows"), "{err}");
    assert!(err.contains("; 2 inputs or tokens refused"), "{err}");
    // Started again on its store and feed, it does not tell the first run's refusals again.
    let (ok, _, err) = node();
    assert!(ok, "{err}");
    assert!(!err.contains("⊘"), "{err}");
}

/// A mesh node takes everything from its configuration file: a flag of the single node
/// beside `--config` is refused, never dropped (an outsider's `--checkpoints` was dropped
/// without a word, and the node ran unanchored).
#[test]
fn a_flag_a_mesh_node_would_drop_is_refused_beside_its_configuration() {
    for flag in [
        &["--checkpoints", "heads"][..],
        &["--db", "x.db"],
        &["--registry", "registry.toml"],
        &["--deployment", "site"],
        &["--tak", "tcp://127.0.0.1:8087"],
        &["--clock", "node"],
    ] {
        let mut args = vec!["node", "--config", "node.toml"];
        args.extend_from_slice(flag);
        let (ok, _, err) = gswarm(&args);
        assert!(!ok, "{flag:?}");
        assert!(err.contains("cannot be used with"), "{flag:?}: {err}");
    }
}
