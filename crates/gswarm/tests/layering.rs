//! The crate map in ARCHITECTURE.md is the layering, as data: each row's "may depend on"
//! column names the workspace crates that crate may use, and `cargo metadata` says what each
//! `Cargo.toml` actually uses. Any edge between our crates that the table does not allow
//! fails here, as does a crate the table does not list (or a row for a crate that is gone).
//! The envelope's independence (`safety`: nothing of ours) and the consultants' blindness to
//! ground truth (`agents` reaches neither `sim` nor anything that does) are two rows of it.

use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The table: crate → the workspace crates its row allows (a row's "everything above"
/// allows every crate of the rows before it).
fn allowed(architecture: &str) -> BTreeMap<String, BTreeSet<String>> {
    let rows: Vec<(String, String)> = architecture
        .lines()
        .filter_map(|l| {
            let l = l.strip_prefix("| `crates/")?;
            let (name, rest) = l.split_once('`')?;
            let deps = rest.rsplit('|').nth(1)?;
            Some((name.to_string(), deps.to_string()))
        })
        .collect();
    let names: BTreeSet<String> = rows.iter().map(|(n, _)| n.clone()).collect();
    let mut out = BTreeMap::new();
    let mut above = BTreeSet::new();
    for (name, deps) in &rows {
        // "— **not** `x`" names what the row forbids, not what it allows.
        let deps = deps.split("**not**").next().unwrap_or_default();
        let mut may: BTreeSet<String> = deps
            .split('`')
            .skip(1)
            .step_by(2)
            .filter(|t| names.contains(*t))
            .map(str::to_string)
            .collect();
        if deps.contains("everything above") {
            may.extend(above.iter().cloned());
        }
        out.insert(name.clone(), may);
        above.insert(name.clone());
    }
    out
}

/// Every workspace crate's normal (not dev, not build) dependencies on workspace crates.
fn edges(metadata: &Value) -> BTreeMap<String, BTreeSet<String>> {
    let packages = metadata["packages"].as_array().cloned().unwrap_or_default();
    let ours: BTreeSet<String> = packages
        .iter()
        .filter_map(|p| p["name"].as_str().map(str::to_string))
        .collect();
    packages
        .iter()
        .filter_map(|p| {
            let deps = p["dependencies"]
                .as_array()?
                .iter()
                .filter(|d| d["kind"].is_null())
                .filter_map(|d| d["name"].as_str())
                .filter(|n| ours.contains(*n))
                .map(str::to_string)
                .collect();
            Some((p["name"].as_str()?.to_string(), deps))
        })
        .collect()
}

/// What disagrees between the table and the manifests, one line each.
fn violations(
    table: &BTreeMap<String, BTreeSet<String>>,
    edges: &BTreeMap<String, BTreeSet<String>>,
) -> Vec<String> {
    let mut out = Vec::new();
    for (krate, deps) in edges {
        let Some(may) = table.get(krate) else {
            out.push(format!(
                "`{krate}` has no row in ARCHITECTURE.md's crate map"
            ));
            continue;
        };
        for d in deps.difference(may) {
            out.push(format!(
                "`{krate}` depends on `{d}`, which its row in ARCHITECTURE.md does not allow"
            ));
        }
    }
    for krate in table.keys().filter(|k| !edges.contains_key(*k)) {
        out.push(format!(
            "ARCHITECTURE.md has a row for `{krate}`, which is not a crate"
        ));
    }
    out
}

fn metadata() -> Value {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(root())
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("json")
}

fn table() -> BTreeMap<String, BTreeSet<String>> {
    let text = std::fs::read_to_string(root().join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    allowed(&text)
}

#[test]
fn every_edge_between_our_crates_is_one_the_crate_map_allows() {
    let meta = metadata();
    let (table, edges) = (table(), edges(&meta));
    // Nor may the envelope reach around the workspace by path: every dependency it has comes
    // from the registry.
    let safety = meta["packages"]
        .as_array()
        .and_then(|p| p.iter().find(|p| p["name"] == "safety"))
        .expect("the safety package");
    for d in safety["dependencies"].as_array().expect("its dependencies") {
        assert!(
            d["path"].is_null(),
            "safety has a path dependency: {}",
            d["name"]
        );
    }
    assert!(
        edges.len() >= 18,
        "the workspace was read: {:?}",
        edges.keys()
    );
    assert!(
        table["safety"].is_empty(),
        "the envelope's row allows nothing of ours"
    );
    assert!(!table["agents"].contains("sim"));
    let v = violations(&table, &edges);
    assert!(v.is_empty(), "{}", v.join("\n"));
}

/// The check bites: a manifest that gains an edge its row does not allow is named.
#[test]
fn an_edge_the_table_does_not_allow_is_named() {
    let table = table();
    let mut edges = edges(&metadata());
    let add = |edges: &mut BTreeMap<String, BTreeSet<String>>, from: &str, to: &str| {
        edges.entry(from.into()).or_default().insert(to.into());
    };
    add(&mut edges, "safety", "tbcspn");
    add(&mut edges, "agents", "sim");
    add(&mut edges, "tbcspn", "store");
    edges.insert("newcrate".into(), BTreeSet::new());
    let v = violations(&table, &edges);
    for want in [
        "`safety` depends on `tbcspn`",
        "`agents` depends on `sim`",
        "`tbcspn` depends on `store`",
        "`newcrate` has no row",
    ] {
        assert!(v.iter().any(|l| l.starts_with(want)), "{want}: {v:?}");
    }
    assert_eq!(v.len(), 4, "{v:?}");
}

/// No library function over 100 lines: each library crate's root warns on
/// `clippy::too_many_lines` (the threshold is `clippy.toml`'s), and CI's clippy denies
/// warnings. A crate added without the line, or the threshold raised, fails here.
#[test]
fn every_library_crate_root_holds_its_functions_to_a_hundred_lines() {
    let config = std::fs::read_to_string(root().join("clippy.toml")).expect("clippy.toml");
    assert!(
        config
            .lines()
            .any(|l| l.replace(' ', "") == "too-many-lines-threshold=100"),
        "clippy.toml must set too-many-lines-threshold = 100"
    );
    let mut missing = Vec::new();
    let mut libs = 0;
    for dir in std::fs::read_dir(root().join("crates")).expect("crates/") {
        let lib = dir.expect("entry").path().join("src/lib.rs");
        let Ok(text) = std::fs::read_to_string(&lib) else {
            continue;
        };
        libs += 1;
        if !text
            .lines()
            .any(|l| l.trim() == "#![warn(clippy::too_many_lines)]")
        {
            missing.push(lib.display().to_string());
        }
    }
    assert!(libs >= 17, "found only {libs} library crates");
    assert!(missing.is_empty(), "without the line: {missing:?}");
}
