//! Issue 16: no code names a label of a particular net. Everything that must know what a
//! mission, a decision, a task or a vehicle command is reads the net's declarations
//! (`Roles`); only the coastal case study itself — its net and data files, and the crates
//! that *are* the case study (`agents`: the coastal consultants and workers; `sim`: the
//! coastal world and its scoring) — may spell the coastal net's labels.
//!
//! This test reads the coastal net's every produced and declared label and fails on any
//! string literal of one in the library sources and page assets of every other crate.

use std::path::{Path, PathBuf};

/// The crates that are the coastal case study (see ARCHITECTURE.md, "Vocabulary invariant").
const CASE_STUDY: [&str; 2] = ["agents", "sim"];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn coastal_labels() -> Vec<String> {
    let text = std::fs::read_to_string(root().join("nets/coastal.toml")).expect("coastal net");
    let spec = netspec::parse_net("nets/coastal.toml", &text).expect("parses");
    let mut labels: Vec<String> = spec
        .transitions
        .iter()
        .flat_map(|t| t.outputs.iter().map(|o| o.label.clone()))
        .collect();
    let r = &spec.roles;
    labels.extend(r.authority.iter().map(|a| a.label.clone()));
    labels.extend(r.missions.iter().map(|(l, _)| l.clone()));
    labels.extend(r.commands.iter().map(|c| c.label.clone()));
    labels.extend(r.tasks.iter().map(|k| k.label.clone()));
    labels.sort();
    labels.dedup();
    labels
}

fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            files(&p, out);
        } else if matches!(
            p.extension().and_then(|x| x.to_str()),
            Some("rs" | "js" | "html")
        ) {
            out.push(p);
        }
    }
}

#[test]
fn no_crate_outside_the_case_study_names_a_coastal_label() {
    let labels = coastal_labels();
    assert!(
        labels.len() >= 10 && labels.iter().any(|l| l == "InterceptMission"),
        "read the coastal net's labels: {labels:?}"
    );
    let mut found = Vec::new();
    let mut scanned = 0;
    let crates = std::fs::read_dir(root().join("crates")).expect("crates");
    for c in crates.flatten() {
        let name = c.file_name().to_string_lossy().to_string();
        if CASE_STUDY.contains(&name.as_str()) {
            continue;
        }
        let mut sources = Vec::new();
        files(&c.path().join("src"), &mut sources);
        files(&c.path().join("assets"), &mut sources);
        for f in sources {
            scanned += 1;
            let text = std::fs::read_to_string(&f).unwrap_or_default();
            for (n, line) in text.lines().enumerate() {
                let code = line.trim_start();
                if code.starts_with("//") {
                    continue; // documentation may give an example
                }
                for l in &labels {
                    if code.contains(&format!("\"{l}\"")) || code.contains(&format!("'{l}'")) {
                        found.push(format!("{}:{}: {l}", f.display(), n + 1));
                    }
                }
            }
        }
    }
    assert!(scanned > 50, "scanned {scanned} files");
    assert!(
        found.is_empty(),
        "coastal labels named outside the case study (read them from the net's roles):\n{}",
        found.join("\n")
    );
}
