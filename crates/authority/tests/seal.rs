//! Seals (issue 16, the mesh): what a node forwards is acted on only if a registered relay
//! key of the deployment sealed exactly that line.

use authority::{seal, Key, Registry, SealError, Utc};

const NOW: Utc = Utc(1_800_000_000_000_000);
const D: &str = "deployment/test";
const A: &str = "gswarm/s0/coord/ConfirmedThreat";

fn setup() -> (Key, Key, Registry) {
    let sector = Key::from_seed("sector-s0", "sector/s0", [7; 32]);
    let person = Key::from_seed("op", "operator/op", [8; 32]);
    let mut relay = sector.registration(&[], None, Utc(0), Utc::END);
    relay.relay = true;
    let registry = Registry {
        keys: vec![
            relay,
            person.registration(&["intercept"], None, Utc(0), Utc::END),
        ],
        ..Registry::default()
    };
    (sector, person, registry)
}

#[test]
fn a_relay_keys_seal_vouches_for_its_exact_line_and_nothing_else() {
    let (sector, person, registry) = setup();
    let line = r#"{"at": 20.0, "token": {"label": "X"}}"#;
    let sealed = seal(&sector, D, A, line);
    let u = registry.unseal(&sealed, NOW, D, A).expect("valid seal");
    assert_eq!((u.line.as_str(), u.holder.as_str()), (line, "sector/s0"));

    // The line altered after sealing (a position moved, say).
    let altered = sealed.replace("20.0", "21.0");
    assert!(matches!(
        registry.unseal(&altered, NOW, D, A),
        Err(SealError::BadSignature(_))
    ));
    // No seal at all: the bare line.
    assert!(matches!(
        registry.unseal(line, NOW, D, A),
        Err(SealError::Malformed(_))
    ));
    // Sealed by a key the registry does not know.
    let stranger = Key::from_seed("sector-s0", "sector/s0", [9; 32]);
    assert!(matches!(
        registry.unseal(&seal(&stranger, D, A, line), NOW, D, A),
        Err(SealError::BadSignature(_))
    ));
    let unknown = Key::from_seed("sector-s9", "sector/s9", [9; 32]);
    assert!(matches!(
        registry.unseal(&seal(&unknown, D, A, line), NOW, D, A),
        Err(SealError::UnknownKey(_))
    ));
    // A person's key is not a node's: it may decide, but it does not relay.
    assert!(matches!(
        registry.unseal(&seal(&person, D, A, line), NOW, D, A),
        Err(SealError::NotARelay(_))
    ));
    // Genuine, but copied to another address, or into another deployment.
    assert!(matches!(
        registry.unseal(&sealed, NOW, D, "gswarm/s1/coord/ConfirmedThreat"),
        Err(SealError::Misaddressed { .. })
    ));
    assert!(matches!(
        registry.unseal(&sealed, NOW, "deployment/other", A),
        Err(SealError::Misaddressed { .. })
    ));
    // Revoked, and out of its period.
    let mut r = registry.clone();
    r.keys[0].revoked = true;
    assert!(matches!(
        r.unseal(&sealed, NOW, D, A),
        Err(SealError::Revoked(_))
    ));
    let mut r = registry.clone();
    r.keys[0].valid_until = Utc(NOW.0 - 1);
    assert!(matches!(
        r.unseal(&sealed, NOW, D, A),
        Err(SealError::OutOfPeriod { .. })
    ));
}

#[test]
fn a_relay_key_with_any_authority_is_refused_by_the_registry_check() {
    let (sector, _, _) = setup();
    let mut k = sector.registration(&["intercept"], None, Utc(0), Utc::END);
    k.relay = true;
    let text = Registry {
        keys: vec![k],
        ..Registry::default()
    }
    .to_toml();
    let problems = Registry::parse("r.toml", &text).expect_err("refused");
    assert!(problems[0].contains("relay"), "{problems:?}");
}

/// The registry keeps each public key decoded after its first check (issue 22); a
/// registration whose public key is replaced afterwards is checked against the new key, never
/// the point kept from the old one.
#[test]
fn a_public_key_replaced_after_a_check_is_the_one_checked_next() {
    let (sector, _, mut registry) = setup();
    let line = r#"{"at": 20.0, "token": {"label": "X"}}"#;
    let sealed = seal(&sector, D, A, line);
    assert!(registry.unseal(&sealed, NOW, D, A).is_ok());
    let other = Key::from_seed("other", "sector/s0", [9; 32]);
    registry.keys[0].public = other.public_hex();
    assert!(matches!(
        registry.unseal(&sealed, NOW, D, A),
        Err(SealError::BadSignature(_))
    ));
    // And the clone of a registry that has decoded keys checks as the original does.
    registry.keys[0].public = sector.public_hex();
    let copy = registry.clone();
    assert!(copy.unseal(&sealed, NOW, D, A).is_ok());
    assert_eq!(copy, registry);
    // Copies share what was decoded, never what a copy's key was replaced by: the copy
    // checks its own key, the original its own, in either order.
    let mut copy = registry.clone();
    copy.keys[0].public = other.public_hex();
    assert!(matches!(
        copy.unseal(&sealed, NOW, D, A),
        Err(SealError::BadSignature(_))
    ));
    assert!(registry.unseal(&sealed, NOW, D, A).is_ok());
    // The same from a registry nothing has decoded yet, the replaced copy decoding first.
    let (_, _, untouched) = setup();
    let mut copy = untouched.clone();
    copy.keys[0].public = other.public_hex();
    assert!(copy.unseal(&sealed, NOW, D, A).is_err());
    assert!(untouched.unseal(&sealed, NOW, D, A).is_ok());
    assert!(copy.unseal(&sealed, NOW, D, A).is_err());
    let parsed = Registry::parse("r.toml", &untouched.to_toml()).expect("parses");
    assert!(parsed.unseal(&sealed, NOW, D, A).is_ok());
}
