#![no_main]
//! Any bytes, read as moves on a copy of a node's store of the case study: opening,
//! verifying, replaying and explaining it never panics, and a store that verifies holds
//! exactly the entries it held.

use libfuzzer_sys::fuzz_target;
use std::path::PathBuf;
use std::sync::OnceLock;

struct Seed {
    db: PathBuf,
    work: PathBuf,
    entries: Vec<store::Entry>,
}

fn seed() -> &'static Seed {
    static SEED: OnceLock<Seed> = OnceLock::new();
    SEED.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("gs-fuzz-store-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        let db = dir.join("seed.db");
        let deployment = scenario::deployment();
        let run = node::attack::SeedRun {
            net_file: "nets/coastal.toml",
            net: scenario::COASTAL_NET,
            registry: scenario::REGISTRY,
            deployment: &deployment,
            inputs: scenario::builtin("nominal").map_or("", |b| b.inputs),
        };
        let entries = node::attack::seed_store(&db, &run).expect("seed store");
        Seed {
            db,
            work: dir.join("work.db"),
            entries,
        }
    })
}

fuzz_target!(|data: &[u8]| {
    let s = seed();
    node::attack::copy_store(&s.db, &s.work).expect("copy");
    if let Err(f) = node::attack::attack(&s.work, &s.entries, data) {
        panic!("{}", f.0);
    }
});
