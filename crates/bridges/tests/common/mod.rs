//! What the interop tests share: the workspace root and the interop Python, installed by
//! `scripts/setup-interop` on first use.

#![allow(dead_code)]

use std::path::PathBuf;
use std::process::Command;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The venv's Python, with every interop peer importable.
pub fn python() -> PathBuf {
    let py = root().join(".interop/venv/bin/python");
    let ready = py.exists()
        && Command::new(&py)
            .args(["-c", "import asterix, pymavlink, onvif_m"])
            .status()
            .is_ok_and(|s| s.success());
    if !ready {
        let ok = Command::new("bash")
            .arg(root().join("scripts/setup-interop"))
            .status()
            .expect("setup runs");
        assert!(
            ok.success(),
            "scripts/setup-interop failed: the interop peers are not installed"
        );
    }
    py
}

/// Runs `scripts/interop/<script>` with `args` under the interop Python and returns its stdout;
/// a failing peer fails the test with the peer's own stderr.
pub fn run_script(script: &str, args: &[&str]) -> Vec<u8> {
    let out = Command::new(python())
        .arg(root().join("scripts/interop").join(script))
        .args(args)
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}
