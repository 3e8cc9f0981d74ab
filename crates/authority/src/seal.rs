//! Seals: a node's signature over a line it sends to another node, so that the receiver acts
//! only on what a registered node of the deployment sent it, under that node's own name.
//!
//! A sector forwards the tokens its net fused (what the command node decides on); without a
//! seal, any process that can publish on the bus could hand the command node a "fused" token
//! that no sensor ever reported. A seal is made with a key registered `relay = true` (a
//! node's key: no authority of its own, it can decide nothing) over the line *and where it was
//! sent*: the deployment and the bus address. It is checked against the registry: known,
//! unrevoked, in its period, a relay, its signature over this line, and sent in this
//! deployment to the address it arrived on (so a genuine message copied to another address,
//! or into another deployment, is refused). Which holder may send what is the receiver's rule
//! (a sector's key for tokens under that sector's name): [`Registry::unseal`] returns the
//! holder for it to compare.

use crate::{hex, unhex, Key, Registry, Utc};
use ed25519_dalek::{Signature, Signer};
use std::fmt;

/// The seal's format tag, part of what is signed.
pub const SEAL_FORMAT: &str = "gswarm-seal/v2";

#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Sealed {
    format: String,
    key_id: String,
    deployment: String,
    address: String,
    line: String,
    signature: String,
}

/// What is signed: the five strings as a JSON array. Written straight from the strings
/// (building a `serde_json::Value` first copied the line twice), byte for byte what the
/// value would print.
fn canonical(key_id: &str, deployment: &str, address: &str, line: &str) -> Vec<u8> {
    // Serialising strings cannot fail.
    serde_json::to_vec(&[SEAL_FORMAT, key_id, deployment, address, line]).unwrap_or_default()
}

/// The sealed message as it is written: the fields in byte order of their names, as a
/// `serde_json::Value` object prints them, so the text is what it was when it was built from
/// one (stores and peers compare it byte for byte).
#[derive(serde::Serialize)]
struct SealedOut<'a> {
    address: &'a str,
    deployment: &'a str,
    format: &'a str,
    key_id: &'a str,
    line: &'a str,
    signature: &'a str,
}

/// `line` sealed with `key` for sending to `address` in `deployment`: the JSON text a node
/// publishes there.
pub fn seal(key: &Key, deployment: &str, address: &str, line: &str) -> String {
    let sig = key
        .signing
        .sign(&canonical(&key.id, deployment, address, line));
    let signature = hex(&sig.to_bytes());
    serde_json::to_string(&SealedOut {
        address,
        deployment,
        format: SEAL_FORMAT,
        key_id: &key.id,
        line,
        signature: &signature,
    })
    .unwrap_or_default()
}

/// Why a sealed message was refused.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SealError {
    /// Not a seal at all (an unsealed line, or broken JSON), or not this format.
    Malformed(String),
    UnknownKey(String),
    /// The key is registered, but not as a node's relay key.
    NotARelay(String),
    Revoked(String),
    OutOfPeriod {
        key_id: String,
        now: Utc,
    },
    /// The signature does not verify: forged, or altered after sealing.
    BadSignature(String),
    /// Genuine, but sealed for another address or deployment: a copy, not sent here.
    Misaddressed {
        sealed_for: String,
        here: String,
    },
}

impl SealError {
    /// A short name for records and counters.
    pub fn kind(&self) -> &'static str {
        match self {
            SealError::Malformed(_) => "unsealed",
            SealError::UnknownKey(_) => "unknown_key",
            SealError::NotARelay(_) => "not_a_relay",
            SealError::Revoked(_) => "revoked",
            SealError::OutOfPeriod { .. } => "out_of_period",
            SealError::BadSignature(_) => "bad_signature",
            SealError::Misaddressed { .. } => "misaddressed",
        }
    }
}

impl fmt::Display for SealError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SealError::Malformed(why) => write!(f, "not a sealed message: {why}"),
            SealError::UnknownKey(k) => write!(f, "sealed by {k:?}, which is not registered"),
            SealError::NotARelay(k) => write!(f, "sealed by {k:?}, which is not a relay key"),
            SealError::Revoked(k) => write!(f, "sealed by {k:?}, which is revoked"),
            SealError::OutOfPeriod { key_id, now } => {
                write!(f, "sealed by {key_id:?}, which is not valid at {now}")
            }
            SealError::BadSignature(k) => {
                write!(f, "the seal of {k:?} does not verify: forged or altered")
            }
            SealError::Misaddressed { sealed_for, here } => {
                write!(f, "sealed for {sealed_for}, received at {here}: a copy")
            }
        }
    }
}

impl std::error::Error for SealError {}

/// What a valid seal vouches for: the line, and who sealed it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Unsealed {
    pub line: String,
    pub key_id: String,
    pub holder: String,
}

impl Registry {
    /// Checks a sealed message that arrived at `address` in `deployment` at `now`, and
    /// returns its line and sealer.
    pub fn unseal(
        &self,
        text: &str,
        now: Utc,
        deployment: &str,
        address: &str,
    ) -> Result<Unsealed, SealError> {
        let s: Sealed = crate::json_object(text.trim()).map_err(SealError::Malformed)?;
        if s.format != SEAL_FORMAT {
            return Err(SealError::Malformed(format!(
                "format {:?}, not {SEAL_FORMAT:?}",
                s.format
            )));
        }
        let k = self
            .keys
            .iter()
            .find(|k| k.id == s.key_id)
            .ok_or_else(|| SealError::UnknownKey(s.key_id.clone()))?;
        if !k.relay {
            return Err(SealError::NotARelay(s.key_id));
        }
        if k.revoked {
            return Err(SealError::Revoked(s.key_id));
        }
        if !(k.valid_from..k.valid_until).contains(&now) {
            return Err(SealError::OutOfPeriod {
                key_id: s.key_id,
                now,
            });
        }
        let form = canonical(&s.key_id, &s.deployment, &s.address, &s.line);
        let sig = unhex::<64>(&s.signature).map(|b| Signature::from_bytes(&b));
        let ok = match (k.verifying_key(), sig) {
            (Some(vk), Some(sig)) => vk.verify_strict(&form, &sig).is_ok(),
            _ => false,
        };
        if !ok {
            return Err(SealError::BadSignature(s.key_id));
        }
        if s.deployment != deployment || s.address != address {
            return Err(SealError::Misaddressed {
                sealed_for: format!("{} in {}", s.address, s.deployment),
                here: format!("{address} in {deployment}"),
            });
        }
        Ok(Unsealed {
            line: s.line,
            key_id: s.key_id,
            holder: k.holder.clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The forms written straight from the strings are byte for byte those a
    /// `serde_json::Value` printed (what stores and peers hold), quotes, escapes and
    /// non-ASCII text included.
    #[test]
    fn the_signed_form_and_the_envelope_are_what_a_json_value_printed() {
        let key = Key::from_seed("s0/relay", "sector/s0", [7; 32]);
        for line in [
            r#"{"at": 18.0, "token": {"label": "Forwarded", "payload": {"q": "a\"b\\c"}}}"#,
            "Zürich ✈ \u{1f} tab\t end",
            "",
        ] {
            let form = canonical(&key.id, "dep/ü", "gswarm/s0/coord/X", line);
            let old = serde_json::json!([SEAL_FORMAT, key.id, "dep/ü", "gswarm/s0/coord/X", line]);
            assert_eq!(form, old.to_string().into_bytes());
            let sealed = seal(&key, "dep/ü", "gswarm/s0/coord/X", line);
            let v: serde_json::Value = serde_json::from_str(&sealed).expect("json");
            let old = serde_json::json!({
                "format": SEAL_FORMAT,
                "key_id": key.id,
                "deployment": "dep/ü",
                "address": "gswarm/s0/coord/X",
                "line": line,
                "signature": v["signature"],
            });
            assert_eq!(sealed, old.to_string());
        }
    }
}
