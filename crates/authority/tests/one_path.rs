//! Architecture invariant: one way for an authority token into a net.
//!
//! The engine places an outside token only with the `Admitted` witness its authority check
//! returns, and the witness cannot be made outside `tbcspn` (its `compile_fail` doctests show
//! each bypass failing to compile). What remains is who may *be* the authority: this test reads
//! the workspace's sources and fails if anything but the gate (`authority`) implements
//! `tbcspn::Authority`, or if the verifier's model authority (which admits any live subject,
//! for exploring input spaces) is named outside the verifier.

use std::path::{Path, PathBuf};

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            if p.file_name().is_some_and(|n| n == "target") {
                continue;
            }
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

fn workspace_sources() -> Vec<(String, String)> {
    let crates = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut files = Vec::new();
    sources(&crates, &mut files);
    let mut out: Vec<(String, String)> = files
        .into_iter()
        .filter_map(|p| {
            let text = std::fs::read_to_string(&p).ok()?;
            let rel = p
                .strip_prefix(&crates)
                .ok()?
                .to_string_lossy()
                .replace('\\', "/");
            Some((rel, text))
        })
        .collect();
    out.sort();
    out
}

/// `impl<...> path::Authority for X` on one line, comments aside.
fn implements_authority(line: &str) -> bool {
    let code = line.split("//").next().unwrap_or_default();
    let Some(rest) = code.trim_start().strip_prefix("impl") else {
        return false;
    };
    let Some((head, _)) = rest.split_once(" for ") else {
        return false;
    };
    let trait_name = head.trim().rsplit("::").next().unwrap_or_default();
    let trait_name = trait_name.rsplit(['>', ' ']).next().unwrap_or_default();
    trait_name == "Authority"
}

#[test]
fn the_scan_sees_the_workspace_and_recognises_an_implementation() {
    let files = workspace_sources();
    assert!(files.len() > 100, "read {} source files", files.len());
    assert!(files.iter().any(|(p, _)| p == "tbcspn/src/engine.rs"));
    assert!(implements_authority("impl tbcspn::Authority for Gate {"));
    assert!(implements_authority("    impl Authority for AllowAll {"));
    assert!(implements_authority(
        "impl<T: Clone> crate::Authority for Wrapper<T> {"
    ));
    assert!(!implements_authority("impl Display for Authority {"));
    assert!(!implements_authority("// impl Authority for X"));
    assert!(!implements_authority("impl AuthorityRole {"));
}

#[test]
fn only_the_gate_and_the_verifiers_model_implement_authority() {
    const ALLOWED: [&str; 2] = ["authority/src/lib.rs", "verify/src/model_authority.rs"];
    let mut found = Vec::new();
    for (path, text) in workspace_sources() {
        for (n, line) in text.lines().enumerate() {
            if implements_authority(line) {
                found.push(format!("{path}:{}", n + 1));
                assert!(
                    ALLOWED.contains(&path.as_str()),
                    "{path}:{}: `{}` implements tbcspn::Authority: only the gate in \
                     crates/authority may decide what enters an authority place",
                    n + 1,
                    line.trim()
                );
            }
        }
    }
    assert_eq!(
        found.len(),
        2,
        "the gate and the model were found: {found:?}"
    );
}

#[test]
fn the_model_authority_is_used_only_inside_the_verifier() {
    for (path, text) in workspace_sources() {
        if path.starts_with("verify/") || path == "authority/tests/one_path.rs" {
            continue;
        }
        assert!(
            !text.contains("ModelAuthority"),
            "{path} names the verifier's model authority, which admits any live subject; \
             anything that runs missions installs authority::Gate"
        );
    }
}

#[test]
fn the_engine_places_tokens_in_two_places_only() {
    // Firing (the net's own tokens) and `place_input`, which takes the witness.
    let (_, engine) = workspace_sources()
        .into_iter()
        .find(|(p, _)| p == "tbcspn/src/engine.rs")
        .expect("engine source");
    let calls: Vec<&str> = engine
        .lines()
        .filter(|l| l.contains("place_token(") && !l.trim_start().starts_with("fn "))
        .collect();
    assert_eq!(calls.len(), 2, "place_token callers: {calls:?}");
    assert!(
        engine.contains("fn place_input(&mut self, p: PlaceIdx, token: &Arc<Token>, _: &Admitted)")
    );
}
