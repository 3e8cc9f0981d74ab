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

/// An approval, signed with `key`, of the ConfirmedThreat the coastal net has formed from
/// `feed` by engine time `from` (it must have formed one), valid from `from` to `until`:
/// the token, as the net's authority place takes it.
pub fn approval_of_threat(
    key: &authority::Key,
    registry: &authority::Registry,
    dep: &authority::Deployment,
    feed: &str,
    (from, until): (tbcspn::Time, tbcspn::Time),
    nonce: &str,
) -> tbcspn::TokenDraft {
    let spec = scenario::coastal_net().expect("net");
    let gate = authority::Gate::new(registry.clone(), dep.clone());
    let (marking, record) = scenario::state_at(&spec, feed, gate, from).expect("runs");
    let threat = marking
        .into_iter()
        .find(|t| t.label() == "ConfirmedThreat")
        .expect("a ConfirmedThreat to authorise");
    let g = authority::grant_for(
        &threat,
        authority::evidence_digest_in(&record, &threat),
        dep,
        "approve",
        "intercept",
        "test",
        dep.utc(from),
        dep.utc(until),
        nonce,
    );
    authority::sign_as(
        key,
        &g,
        "Authorisation",
        "supervisor/authorisation",
        Vec::new(),
    )
}
