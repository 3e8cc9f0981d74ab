//! What the command-line tests share. Each test file uses part of it.
#![allow(dead_code)]

use std::process::Command;

/// Runs the binary with `args`: whether it succeeded, its stdout and its stderr.
pub fn gswarm(args: &[&str]) -> (bool, String, String) {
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

/// A key registry of one key: `id`, held by `holder`, public key `public` (hex), for
/// intercepts, valid through 2027.
pub fn one_key_registry(id: &str, holder: &str, public: &str) -> String {
    format!("[[key]]\nid = \"{id}\"\nholder = \"{holder}\"\npublic = \"{public}\"\nmission_types = [\"intercept\"]\nvalid_from = \"2027-01-01T00:00:00Z\"\nvalid_until = \"2028-01-01T00:00:00Z\"\n")
}
