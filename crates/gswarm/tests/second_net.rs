//! A net from another domain (issue 16): nets/wildfire.toml shares no label with the coastal
//! net, declares its own authority place, mission and commands, and every tool works on it
//! from those declarations alone: the gate, the executors, the record and `explain`.

use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn gswarm(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_gswarm"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("gswarm runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

const NET: &str = "nets/wildfire.toml";
const EVENTS: &str = "scenarios/wildfire/nominal.jsonl";
const REGISTRY: &str = "keys/wildfire-registry.toml";

#[test]
fn the_wildfire_net_runs_records_and_explains_its_sortie_down_to_the_sensors() {
    let dir = std::env::temp_dir().join(format!("gswarm-wildfire-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let db = dir.join("wildfire.db");
    let db = db.to_str().expect("utf8");
    let (ok, out, err) = gswarm(&[
        "run",
        "--net",
        NET,
        "--events",
        EVENTS,
        "--registry",
        REGISTRY,
        "--db",
        db,
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("w2_sortie_release fired"), "{out}");
    // The executors run what the net declares commands, on the executor it names.
    assert!(
        out.contains("tanker-1 WATER_DROP") && out.contains("engine-1 STAGE"),
        "{out}"
    );
    assert!(out.contains("Evidence for #5 SuppressionSortie"), "{out}");
    let (ok, out, err) = gswarm(&["explain", db, "S-G-14-3"]);
    assert!(ok, "{err}");
    for needle in [
        "Mission S-G-14-3 (#5)",
        "#3 FireFront formed 130.000s",
        "#1 SmokeSighting stamped at source 99.500s",
        "input from tower/ridge-3",
        "#2 HeatAnomaly stamped at source 128.000s",
        "input from satellite/pass-0412",
        "#4 DispatchOrder stamped at source 200.000s",
        "Decided by dispatcher/ops.lee (key ops.lee-2027-04): approve suppress for #3 FireFront (target G-14",
        "TankerWaypoint",
        "EngineGoal",
    ] {
        assert!(out.contains(needle), "{needle:?} missing:\n{out}");
    }
    let (ok, out, err) = gswarm(&["replay", db]);
    assert!(ok && out.contains("replay identical"), "{out}{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unsigned_order_under_the_wildfire_label_enters_nothing() {
    let text = std::fs::read_to_string(root().join(EVENTS)).expect("events");
    let unsigned = text.replace("\"signature\":\"", "\"unsigned\":\"");
    let dir = std::env::temp_dir().join(format!("gswarm-wildfire-u-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let events = dir.join("unsigned.jsonl");
    std::fs::write(&events, unsigned).expect("write");
    let (ok, out, err) = gswarm(&[
        "run",
        "--net",
        NET,
        "--events",
        events.to_str().expect("utf8"),
        "--registry",
        REGISTRY,
    ]);
    assert!(ok, "{err}");
    assert!(!out.contains("w2_sortie_release fired"), "{out}");
    assert!(
        out.contains(
            "#4 DispatchOrder from dispatcher/ops.lee refused: refused by the authority of orders"
        ),
        "{out}"
    );
    assert!(err.contains("\"kind\":\"malformed\""), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
