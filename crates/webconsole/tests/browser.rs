//! The console in a real browser: `scripts/browser/console_test.cjs` drives headless Chromium
//! (installed with playwright-core by `scripts/setup-browser`) through log-in, the track
//! table, a ConfirmedThreat with its countdown, evidence age, zone check and preview, an
//! approval that needs its confirmation, a board's CUT on the map and in the alerts, the
//! record's search and filters, and the two refusals; its screenshots land in this test's
//! output folder.

mod common;
use common::*;
use std::process::Command;
use std::time::Duration;

/// How long one browser script may take: about fifteen seconds is the norm, under the
/// loopback check's tracer too.
const SCRIPT_LIMIT: Duration = Duration::from_secs(150);

/// Installs the browser and playwright-core when they are missing.
fn ready() {
    let root = testkit::root();
    let installed = Command::new("sh")
        .args(["-c", "command -v chromium"])
        .status()
        .is_ok_and(|s| s.success())
        && root
            .join(".browser/node_modules/playwright-core/package.json")
            .exists();
    if !installed {
        let ok = Command::new("bash")
            .arg(root.join("scripts/setup-browser"))
            .status()
            .expect("setup runs");
        assert!(ok.success(), "scripts/setup-browser failed");
    }
}

/// Runs `scripts/browser/<name>` with `args`; it must end with PASS. A script still running
/// past [`SCRIPT_LIMIT`] is killed with its browser and returned as stuck, saying what each
/// of its processes was doing.
fn script(name: &str, args: &[String]) -> Result<(), testkit::bounded::Stuck> {
    let mut cmd = Command::new("node");
    cmd.arg(testkit::root().join("scripts/browser").join(name))
        .args(args);
    let run = testkit::bounded::output(cmd, SCRIPT_LIMIT)?;
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        run.status.success() && stdout.contains("PASS"),
        "{name}: {stdout}\n{stderr}"
    );
    Ok(())
}

/// Runs `attempt` (numbered from 1), once more on a fresh console if its browser got stuck:
/// a stuck browser is a fault of the machine's (the hang seen in CI had a process left
/// stopped under the loopback check's tracer), not a verdict on the console, and is printed
/// in full. A script that ends and fails, or a second stuck run, fails the test.
fn with_one_retry(attempt: impl Fn(u32) -> Result<(), testkit::bounded::Stuck>) {
    if let Err(stuck) = attempt(1) {
        eprintln!("the browser got stuck; once more on a fresh console. {stuck}");
        attempt(2).unwrap_or_else(|stuck| panic!("stuck twice: {stuck}"));
    }
}

#[test]
fn an_operator_approves_a_threat_in_the_browser_and_a_viewer_cannot() {
    ready();
    with_one_retry(approve_and_replay);
}

/// One run of the approval test: a console, the browser's approval, then the same run
/// replayed read-only from a copy of its store.
fn approve_and_replay(n: u32) -> Result<(), testkit::bounded::Stuck> {
    let (addr, dir) = start_with(&format!("browser{n}"), 10.0, scenario::COMPROMISED_UAV1);
    let out = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("console-screenshots");
    let _ = std::fs::remove_dir_all(&out);
    let operator = format!("{}:{}", OPERATOR.0, OPERATOR.1);
    let shots = out.display().to_string();
    script(
        "console_test.cjs",
        &[
            format!("http://{addr}/"),
            shots.clone(),
            operator.clone(),
            format!("{}:{}", VIEWER.0, VIEWER.1),
        ],
    )?;
    // The same run, replayed: a consistent copy of the live store, served read-only.
    let copy = dir.join("replay.db");
    store::copy(&dir.join("console.db"), &copy).expect("copied");
    let (replay, _) = start_custom(&format!("browser-replay{n}"), 1.0, &[], |c| {
        c.db = copy.clone();
        c.replay = true;
    });
    script(
        "replay_test.cjs",
        &[format!("http://{replay}/"), shots, operator],
    )?;
    for shot in [
        "01-login",
        "02-picture",
        "03-net",
        "04-queue-evidence",
        "05-confirm",
        "06-approved",
        "07-place-inspector",
        "08-transition-inspector",
        "09-map-cut",
        "10-record",
        "11-viewer",
        "12-replay-end",
        "13-replay-early",
    ] {
        let f = out.join(format!("{shot}.png"));
        let len = std::fs::metadata(&f).map(|m| m.len()).unwrap_or(0);
        assert!(len > 5_000, "{} is missing or empty", f.display());
    }
    eprintln!("screenshots in {}", out.display());
    Ok(())
}

/// Issue 26 in the browser: the held conflict resolved from its card, and the edit → verify
/// → apply flow of the transition inspector (`scripts/browser/governance_test.cjs`).
#[test]
fn an_operator_resolves_a_conflict_and_an_engineer_edits_the_net_in_the_browser() {
    ready();
    with_one_retry(resolve_and_edit);
}

/// One run of the governance test, on a console of its own.
fn resolve_and_edit(n: u32) -> Result<(), testkit::bounded::Stuck> {
    let conflicting: String = scenario::builtin("conflicting")
        .expect("built-in")
        .inputs
        .lines()
        .filter(|l| l.contains("\"token\""))
        .collect::<Vec<_>>()
        .join("\n");
    let (addr, _) = start_custom(&format!("governance{n}"), 4.0, &[], |c| {
        c.inputs = Some(conflicting)
    });
    let out = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("governance-screenshots");
    let _ = std::fs::remove_dir_all(&out);
    script(
        "governance_test.cjs",
        &[
            format!("http://{addr}/"),
            out.display().to_string(),
            format!("{}:{}", OPERATOR.0, OPERATOR.1),
            format!("{}:{}", ENGINEER.0, ENGINEER.1),
        ],
    )?;
    for shot in [
        "g1-conflict-confirm",
        "g2-conflict-resolved",
        "g3-edit-checked",
        "g4-edit-applied",
        "g5-edit-refused",
    ] {
        let len = std::fs::metadata(out.join(format!("{shot}.png")))
            .map(|m| m.len())
            .unwrap_or(0);
        assert!(len > 5_000, "{shot}.png is missing or empty");
    }
    Ok(())
}
