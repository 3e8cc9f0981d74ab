//! The key expressions the in-process router and the fabric match by (`mesh::keys::KeyExpr`)
//! against Zenoh's own matcher, an independent implementation: for any expression over the
//! coordination space's vocabulary and any key, the set the expression denotes contains the
//! key exactly when Zenoh's `includes` says so.

use mesh::keys::KeyExpr;
use proptest::prelude::*;
use zenoh::key_expr::keyexpr;

const WORDS: [&str; 6] = ["gswarm", "s1", "s10", "vehicle", "task", "coord"];

fn expr() -> impl Strategy<Value = String> {
    let chunk = prop_oneof![
        4 => proptest::sample::select(&WORDS[..]).prop_map(str::to_string),
        1 => Just("*".to_string()),
        1 => Just("**".to_string()),
    ];
    proptest::collection::vec(chunk, 1..6).prop_map(|c| c.join("/"))
}

fn key() -> impl Strategy<Value = String> {
    proptest::collection::vec(proptest::sample::select(&WORDS[..]), 1..6).prop_map(|c| c.join("/"))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4000))]
    #[test]
    fn our_matching_is_zenohs(e in expr(), k in key()) {
        // Zenoh accepts only canonical expressions (`**/**` and `**/*` are written
        // otherwise); those it refuses say nothing about the set.
        let ours = KeyExpr::new(&e).matches(&k);
        if let (Ok(ze), Ok(zk)) = (keyexpr::new(e.as_str()), keyexpr::new(k.as_str())) {
            let ze: &keyexpr = ze;
            prop_assert_eq!(ours, ze.includes(zk), "expression {} key {}", e, k);
        }
    }
}

#[test]
fn the_coordination_spaces_own_subscriptions_agree_with_zenoh() {
    for (e, k, want) in [
        ("gswarm/s1/sensor/**", "gswarm/s1/sensor/radar", true),
        ("gswarm/s1/sensor/**", "gswarm/s10/sensor/radar", false),
        ("gswarm/*/coord/**", "gswarm/s7/coord/ConfirmedThreat", true),
        (
            "gswarm/s1/vehicle/uav-3/task",
            "gswarm/s1/vehicle/uav-30/task",
            false,
        ),
        ("gswarm/**", "gswarm", true),
    ] {
        let z: &keyexpr = keyexpr::new(e).expect("canonical");
        assert_eq!(KeyExpr::new(e).matches(k), want, "{e} {k}");
        assert_eq!(
            z.includes(keyexpr::new(k).expect("key")),
            want,
            "zenoh: {e} {k}"
        );
    }
}
