//! The console in a real browser: `scripts/browser/console_test.cjs` drives headless Chromium
//! (installed with playwright-core by `scripts/setup-browser`) through log-in, a
//! ConfirmedThreat and its evidence, an approval, the mission and its tasks, and the two
//! refusals; its screenshots land in this test's output folder.

mod common;
use common::*;
use std::process::Command;

#[test]
fn an_operator_approves_a_threat_in_the_browser_and_a_viewer_cannot() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let ready = Command::new("sh")
        .args(["-c", "command -v chromium"])
        .status()
        .is_ok_and(|s| s.success())
        && root
            .join(".browser/node_modules/playwright-core/package.json")
            .exists();
    if !ready {
        let ok = Command::new("bash")
            .arg(root.join("scripts/setup-browser"))
            .status()
            .expect("setup runs");
        assert!(ok.success(), "scripts/setup-browser failed");
    }
    let (addr, _) = start("browser", 10.0);
    let out = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("console-screenshots");
    let _ = std::fs::remove_dir_all(&out);
    let run = Command::new("node")
        .arg(root.join("scripts/browser/console_test.cjs"))
        .arg(format!("http://{addr}/"))
        .arg(&out)
        .arg(format!("{}:{}", OPERATOR.0, OPERATOR.1))
        .arg(format!("{}:{}", VIEWER.0, VIEWER.1))
        .output()
        .expect("node runs");
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        run.status.success() && stdout.contains("PASS"),
        "{stdout}\n{stderr}"
    );
    for shot in [
        "01-login",
        "02-net",
        "03-queue-evidence",
        "04-approved",
        "05-place-inspector",
        "06-transition-inspector",
        "07-map",
        "08-record",
        "09-viewer",
    ] {
        let f = out.join(format!("{shot}.png"));
        let len = std::fs::metadata(&f).map(|m| m.len()).unwrap_or(0);
        assert!(len > 5_000, "{} is missing or empty", f.display());
    }
    eprintln!("screenshots in {}", out.display());
}
