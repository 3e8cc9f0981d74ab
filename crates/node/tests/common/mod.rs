//! What the node's test files share.

/// The case study's run (its net, registry, deployment and nominal inputs), recorded by a
/// node at `path`: the seed of the store attacks. (The store fuzzer, a crate of its own that
/// cargo-fuzz builds, makes the same seed in its own target.)
pub fn case_study_seed(path: &std::path::Path) -> Vec<store::Entry> {
    let deployment = scenario::deployment();
    let run = node::attack::SeedRun {
        net_file: "nets/coastal.toml",
        net: scenario::COASTAL_NET,
        registry: scenario::REGISTRY,
        deployment: &deployment,
        inputs: scenario::builtin("nominal").map_or("", |b| b.inputs),
    };
    node::attack::seed_store(path, &run).expect("a node's store of the case study")
}
