//! Consultants cannot read ground truth: the crate that holds them does not depend on the
//! simulator (nor on anything that does), so no simulator type can even be named here. The
//! only way in is the `obs` readings.

use std::process::Command;

#[test]
fn agents_reach_no_crate_of_ours_but_the_engine_and_authority() {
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
    assert!(ours.contains(&"sim"), "the workspace was read: {ours:?}");
    let deps_of = |name: &str| -> Vec<String> {
        let p = packages
            .iter()
            .find(|p| p["name"] == name)
            .expect("package");
        p["dependencies"]
            .as_array()
            .expect("deps")
            .iter()
            .filter(|d| d["kind"].is_null())
            .filter_map(|d| d["name"].as_str())
            .filter(|n| ours.contains(n))
            .map(str::to_string)
            .collect()
    };
    // Followed to the end: agents -> authority -> tbcspn -> nothing of ours.
    assert_eq!(
        deps_of("agents"),
        vec!["authority".to_string(), "tbcspn".to_string()]
    );
    assert_eq!(deps_of("authority"), vec!["tbcspn".to_string()]);
    assert!(deps_of("tbcspn").is_empty(), "{:?}", deps_of("tbcspn"));
}
