//! Architecture invariant: the safety envelope depends on no crate of this workspace.

use std::process::Command;

#[test]
fn safety_depends_on_no_crate_of_ours() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let packages = meta["packages"].as_array().expect("packages");
    let ours: Vec<&str> = packages.iter().filter_map(|p| p["name"].as_str()).collect();
    assert!(ours.contains(&"tbcspn"), "the workspace was read: {ours:?}");
    let safety = packages
        .iter()
        .find(|p| p["name"] == "safety")
        .expect("safety package");
    for d in safety["dependencies"].as_array().expect("deps") {
        let name = d["name"].as_str().unwrap_or_default();
        assert!(
            !ours.contains(&name),
            "safety depends on workspace crate `{name}`"
        );
        assert!(
            d["path"].is_null(),
            "safety has a path dependency on `{name}`"
        );
    }
}
