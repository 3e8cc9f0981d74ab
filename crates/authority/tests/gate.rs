//! The gate admits exactly the authorisations its registry allows, once, and refuses every
//! other with a reason.

use authority::{sign, Gate, Grant, Key, Polygon, Registry, Rejection};
use tbcspn::{Position, Time, Value};

fn t(s: f64) -> Time {
    Time::from_secs_f64(s).expect("t")
}

fn grant(nonce: &str, e: f64, n: f64) -> Grant {
    Grant {
        decision: "approve".into(),
        mission_type: "intercept".into(),
        target: "R7".into(),
        target_pos: Position {
            e_m: e,
            n_m: n,
            u_m: 100.0,
        },
        reason: "hostile sUAS inbound".into(),
        issued: t(10.0),
        expires: t(130.0),
        nonce: nonce.into(),
    }
}

fn setup() -> (Key, Key, Gate) {
    let op = Key::from_seed("op-1", "operator/lt.bianchi", [7; 32]);
    let old = Key::from_seed("op-0", "operator/old", [9; 32]);
    let sea = Polygon(vec![
        [-5000.0, 200.0],
        [5000.0, 200.0],
        [5000.0, 8000.0],
        [-5000.0, 8000.0],
    ]);
    let mut revoked = old.registration(&["intercept"], None, 0.0, 1000.0);
    revoked.revoked = true;
    let registry = Registry {
        keys: vec![
            op.registration(&["intercept"], Some(sea), 0.0, 1000.0),
            revoked,
        ],
    };
    (op, old, Gate::new(registry))
}

#[test]
fn a_valid_authorisation_is_admitted_once() {
    let (op, _, mut gate) = setup();
    let d = sign(&op, &grant("n1", 1000.0, 3000.0), Vec::new());
    assert_eq!(&*d.head.source, "operator/lt.bianchi");
    assert_eq!(gate.admit(t(11.0), &d), Ok(()));
    assert_eq!(
        gate.admit(t(12.0), &d),
        Err(Rejection::Replayed { nonce: "n1".into() })
    );
}

#[test]
fn forged_altered_expired_out_of_scope_unknown_and_revoked_are_refused() {
    let (op, old, mut gate) = setup();
    // Altered after signing: a field changed.
    let mut d = sign(&op, &grant("n2", 1000.0, 3000.0), Vec::new());
    let fields: Vec<(std::sync::Arc<str>, Value)> = d
        .payload
        .iter()
        .map(|(k, v)| {
            (
                std::sync::Arc::from(k),
                if k == "target" {
                    Value::str("R8")
                } else {
                    v.clone()
                },
            )
        })
        .collect();
    d.payload = tbcspn::Payload::new(fields);
    assert_eq!(gate.admit(t(11.0), &d), Err(Rejection::BadSignature));
    // Forged: signed by someone else's key under op-1's id.
    let mallory = Key::from_seed("op-1", "operator/lt.bianchi", [1; 32]);
    assert_eq!(
        gate.admit(
            t(11.0),
            &sign(&mallory, &grant("n3", 1000.0, 3000.0), Vec::new())
        ),
        Err(Rejection::BadSignature)
    );
    // Expired, and not yet issued.
    let d = sign(&op, &grant("n4", 1000.0, 3000.0), Vec::new());
    assert!(matches!(
        gate.admit(t(130.0), &d),
        Err(Rejection::Expired { .. })
    ));
    assert!(matches!(
        gate.admit(t(5.0), &d),
        Err(Rejection::NotYetIssued { .. })
    ));
    // Out of scope: over the harbour, or a mission type the key may not authorise.
    let d = sign(&op, &grant("n5", 0.0, 0.0), Vec::new());
    assert!(matches!(
        gate.admit(t(11.0), &d),
        Err(Rejection::OutOfScope { .. })
    ));
    let mut g = grant("n6", 1000.0, 3000.0);
    g.mission_type = "strike".into();
    assert!(matches!(
        gate.admit(t(11.0), &sign(&op, &g, Vec::new())),
        Err(Rejection::OutOfScope { .. })
    ));
    // A denial needs no scope.
    g.decision = "deny".into();
    assert_eq!(gate.admit(t(11.0), &sign(&op, &g, Vec::new())), Ok(()));
    // Unknown and revoked keys.
    let stranger = Key::from_seed("op-9", "operator/x", [3; 32]);
    assert_eq!(
        gate.admit(
            t(11.0),
            &sign(&stranger, &grant("n7", 1000.0, 3000.0), Vec::new())
        ),
        Err(Rejection::UnknownKey {
            key_id: "op-9".into()
        })
    );
    assert_eq!(
        gate.admit(
            t(11.0),
            &sign(&old, &grant("n8", 1000.0, 3000.0), Vec::new())
        ),
        Err(Rejection::Revoked {
            key_id: "op-0".into()
        })
    );
    // Unsigned.
    let mut d = sign(&op, &grant("n9", 1000.0, 3000.0), Vec::new());
    d.payload = tbcspn::Payload::new(
        d.payload
            .iter()
            .filter(|(k, _)| *k != "signature")
            .map(|(k, v)| (std::sync::Arc::from(k), v.clone()))
            .collect(),
    );
    assert_eq!(
        gate.admit(t(11.0), &d),
        Err(Rejection::Malformed {
            field: "signature".into()
        })
    );
    // A refused token leaves no trace: the valid original is still admitted.
    let d = sign(&op, &grant("n2", 1000.0, 3000.0), Vec::new());
    assert_eq!(gate.admit(t(11.0), &d), Ok(()));
}

#[test]
fn key_files_round_trip_and_never_show_the_secret() {
    let k = Key::generate("k", "operator/me").expect("randomness");
    let again = Key::from_file(&k.to_file()).expect("parses");
    assert_eq!(again.public_hex(), k.public_hex());
    let shown = format!("{k:?}");
    let secret_line = k
        .to_file()
        .lines()
        .find(|l| l.starts_with("secret"))
        .map(str::to_string)
        .unwrap_or_default();
    let secret = secret_line
        .trim_start_matches("secret = ")
        .trim_matches('"')
        .to_string();
    assert_eq!(secret.len(), 64);
    assert!(!shown.contains(&secret), "{shown}");
    assert!(Key::from_file("id = 1").is_err());
}

#[test]
fn the_registry_is_validated() {
    let bad = "[[key]]\nid = \"a\"\nholder = \"h\"\npublic = \"zz\"\nmission_types = []\nvalid_from_s = 5\nvalid_until_s = 1\n[[key]]\nid = \"a\"\nholder = \"h\"\npublic = \"zz\"\nmission_types = []\nvalid_from_s = 0\nvalid_until_s = 1\n";
    let problems = Registry::parse("r.toml", bad).expect_err("invalid");
    let all = problems.join("\n");
    assert!(
        all.contains("r.toml: key[0] (a).public: not an ed25519 public key"),
        "{all}"
    );
    assert!(
        all.contains("key[0] (a).valid_until_s: the period is empty"),
        "{all}"
    );
    assert!(all.contains("key[1] (a).id: registered twice"), "{all}");
    assert!(Registry::parse("r.toml", include_str!("../../../keys/registry.toml")).is_ok());
}
