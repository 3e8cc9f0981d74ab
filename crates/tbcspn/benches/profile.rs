//! One workload, once, for instruction counting (`scripts/profile`, under callgrind): wall
//! time on a shared two-core VM is too noisy to compare small changes, instructions are not.
//!
//! `cargo bench -p tbcspn --bench profile -- coastal|fork_join_ours|fork_join_libpetri|fork_join_libpetri_recording`

mod workloads;

use workloads::*;

fn main() {
    let which = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with('-'))
        .unwrap_or_default();
    match which.as_str() {
        "coastal" => {
            let spec = coastal_spec();
            println!(
                "firings {}",
                run_coastal(&spec, coastal_stream(2_000)).firings()
            );
        }
        "fork_join_ours" => {
            let engine = fork_join_engine(fork_join_drafts());
            println!("firings {}", run_fork_join_ours(engine).firings());
        }
        "fork_join_libpetri" => {
            let lp = LibpetriForkJoin::new();
            println!("done {}", lp.run(lp.marking()).marking().count("done"));
        }
        "fork_join_libpetri_recording" => {
            let lp = LibpetriForkJoin::new();
            let done = lp.run_recording(lp.marking()).marking().count("done");
            println!("done {done}");
        }
        _ => eprintln!(
            "usage: profile coastal|fork_join_ours|fork_join_libpetri|fork_join_libpetri_recording"
        ),
    }
}
