//! Issue 17: no corrupted store makes a tool panic, and a store that verifies holds exactly
//! what it held. A seeded run of the store fuzzer's moves (`node::attack`; the coverage-guided
//! target is `crates/node/fuzz`, run by `scripts/fuzz`): each case copies a node's store of
//! the case study, applies up to twelve moves a hostile local process could make, then opens,
//! verifies, replays and explains it.

mod common;
use common::case_study_seed;

#[test]
fn seeded_attacks_on_a_store_never_panic_and_never_pass_altered() {
    let dir = std::env::temp_dir().join(format!("gs-attack-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let seed = dir.join("seed.db");
    let entries = case_study_seed(&seed);
    let work = dir.join("work.db");
    let mut rng = testkit::XorShift::new(0x9e37_79b9_7f4a_7c15);
    let (mut verified, mut replayed, mut explained, mut moves) = (0, 0, 0, 0);
    let cases = 400;
    for case in 0..cases {
        node::attack::copy_store(&seed, &work).expect("copy");
        let len = 4 + (case % 40);
        let data: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
        let out = node::attack::attack(&work, &entries, &data)
            .unwrap_or_else(|f| panic!("case {case} ({data:?}): {}", f.0));
        verified += usize::from(out.verified);
        replayed += usize::from(out.replayed);
        explained += out.explained;
        moves += out.moves;
    }
    eprintln!(
        "{cases} attacks, {moves} moves applied: {verified} stores still verified (untouched content), {replayed} replayed, {explained} explanations"
    );
    // The cases must do something: most moves apply, most stores stop verifying.
    assert!(moves > cases, "{moves} moves");
    assert!(verified < cases / 2, "{verified} of {cases} verified");
    let _ = std::fs::remove_dir_all(&dir);
}
