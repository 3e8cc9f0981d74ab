//! What the interop tests share: the workspace root and the interop Python, installed by
//! `scripts/setup-interop` on first use.

#![allow(dead_code)]

use std::path::PathBuf;

/// The peers the bridges' interop tests import.
const PEERS: &str = "import asterix, pymavlink, onvif_m";

pub fn root() -> PathBuf {
    testkit::root()
}

/// The venv's Python, with every interop peer importable.
pub fn python() -> PathBuf {
    testkit::python(PEERS)
}

/// Runs `scripts/interop/<script>` with `args` under the interop Python and returns its stdout;
/// a failing peer fails the test with the peer's own stderr.
pub fn run_script(script: &str, args: &[&str]) -> Vec<u8> {
    testkit::run_script(PEERS, script, args)
}
