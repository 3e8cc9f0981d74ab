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

/// The release guard weakened so that any decision releases a sortie: refused by the net
/// format with the guard's location, as is one that compares the decision's subject with
/// itself instead of with the fire front (outsider findings, issue 16).
#[test]
fn a_sortie_released_by_any_decision_or_an_unbound_one_is_refused() {
    let net = read("nets/wildfire.toml");
    let approve = r#"o.payload.decision == \"approve\""#;
    assert!(net.contains(approve));
    let any = net.replace(approve, r#"o.payload.decision != \"\""#);
    let err = netspec::parse_net("wildfire.toml", &any).expect_err("refused");
    assert!(err.to_string().contains("to approve"), "{err}");
    let bind = "o.payload.subject == f.id";
    assert!(net.contains(bind), "the shipped guard binds the order");
    for weak in [
        "o.payload.subject == o.payload.subject",
        r#"\"o.payload.subject\" != \"\""#,
        "o.payload.subject != f.id",
        "(o.payload.subject == f.id || true)",
    ] {
        let mutant = net.replace(bind, weak);
        let err = netspec::parse_net("wildfire.toml", &mutant).expect_err(weak);
        assert!(err.to_string().contains("to its subject"), "{weak}: {err}");
    }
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
