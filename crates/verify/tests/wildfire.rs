//! The verifier on a net that shares no label with the coastal one: `authorised` and the happy
//! path's goal come from the net's own [[mission]] and [[authority]] declarations.

use std::path::PathBuf;
use verify::Reduction;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).expect("readable")
}

fn space() -> verify::Space {
    verify::parse_space("verify/wildfire.toml", &read("verify/wildfire.toml"))
        .expect("space parses")
}

fn check(net_text: &str) -> verify::Outcome {
    let spec = netspec::parse_net("wildfire.toml", net_text).expect("net parses");
    let space = space();
    verify::verify(&spec, &space, &space.properties, Reduction::ALL, 1_000_000).expect("explores")
}

#[test]
fn the_wildfire_net_keeps_its_authorisation_and_reaches_its_declared_mission() {
    let out = check(&read("nets/wildfire.toml"));
    assert!(!out.stats.truncated, "explored to the end");
    assert!(out.violations.is_empty(), "{:#?}", out.violations);
    assert!(
        out.finals
            .iter()
            .any(|o| o.iter().any(|l| l == "SuppressionSortie")),
        "a sortie is reachable: {:?}",
        out.finals
    );
}

#[test]
fn a_sortie_released_by_a_denial_is_caught_as_unauthorised() {
    let net = read("nets/wildfire.toml");
    let approve = r#"o.payload.decision == \"approve\""#;
    assert!(net.contains(approve));
    let mutant = net.replace(approve, r#"o.payload.decision != \"\""#);
    let out = check(&mutant);
    let v = out
        .violations
        .iter()
        .find(|v| v.property == "authorised")
        .unwrap_or_else(|| panic!("not caught: {:#?}", out.violations));
    let space = space();
    let lines = verify::schedule_lines(&space, &v.schedule);
    assert!(
        lines.contains("\"deny\""),
        "the counterexample delivers the denial:\n{lines}"
    );
    assert!(!lines.contains("\"approve\""), "and no approval:\n{lines}");
}

#[test]
fn a_net_without_declared_missions_cannot_be_checked_for_authorisation() {
    let net = read("nets/wildfire.toml");
    let cut = net.split("[[mission]]").next().expect("head").to_string()
        + &net
            .split("[[command]]")
            .skip(1)
            .map(|c| format!("[[command]]{c}"))
            .collect::<String>();
    let spec = netspec::parse_net("wildfire.toml", &cut).expect("net parses");
    let err = verify::property("authorised", &space(), &spec).expect_err("refused");
    assert!(err.to_string().contains("[[mission]]"), "{err}");
}
