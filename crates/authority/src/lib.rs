//! Signed authorisation: the only way authority enters the coordination layer.
//!
//! This crate owns signing keys and their files, the key registry (who may authorise which
//! mission types, where, and when; which keys are revoked), the canonical form of an
//! authorisation that is signed, and the [`Gate`] that checks every authorisation token before
//! it may enter a net. It must not know nets, places or transports: it sees token drafts and
//! returns a verdict with a reason.
//!
//! An authorisation's payload carries `decision`, `mission_type`, `target`, `target_pos`,
//! `reason`, `authorised_by`, `issued_s`, `expires_s`, `nonce`, `key_id` and `signature`
//! (ed25519 over the canonical JSON array of the other fields, in that order).

use ed25519_dalek::{Signature, Signer, SigningKey, VerifyingKey};
use serde::Deserialize;
use std::collections::BTreeSet;
use std::fmt;
use std::sync::Arc;
use tbcspn::{Payload, Position, Span, Time, TokenDraft, TokenHead, Topic, Value};

/// A polygon in the local frame: vertices `[east_m, north_m]`, implicitly closed.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(transparent)]
pub struct Polygon(pub Vec<[f64; 2]>);

impl Polygon {
    /// Even-odd rule: a point is inside when a ray from it crosses the boundary an odd
    /// number of times.
    pub fn contains(&self, e: f64, n: f64) -> bool {
        let v = &self.0;
        let mut inside = false;
        let mut j = v.len().wrapping_sub(1);
        for i in 0..v.len() {
            let ([xi, yi], [xj, yj]) = (v[i], v[j]);
            if (yi > n) != (yj > n) && e < (xj - xi) * (n - yi) / (yj - yi) + xi {
                inside = !inside;
            }
            j = i;
        }
        inside
    }
    /// Twice the signed area (shoelace); zero for a degenerate polygon.
    pub fn area2(&self) -> f64 {
        let v = &self.0;
        (0..v.len())
            .map(|i| {
                let ([x0, y0], [x1, y1]) = (v[i], v[(i + 1) % v.len()]);
                x0 * y1 - x1 * y0
            })
            .sum()
    }
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn unhex<const N: usize>(s: &str) -> Option<[u8; N]> {
    if s.len() != 2 * N {
        return None;
    }
    let mut out = [0u8; N];
    for (i, b) in out.iter_mut().enumerate() {
        *b = u8::from_str_radix(s.get(2 * i..2 * i + 2)?, 16).ok()?;
    }
    Some(out)
}

/// A signing key and whose it is.
pub struct Key {
    pub id: String,
    pub holder: String,
    signing: SigningKey,
}

impl fmt::Debug for Key {
    // Never print the secret.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Key")
            .field("id", &self.id)
            .field("holder", &self.holder)
            .field("public", &self.public_hex())
            .finish_non_exhaustive()
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct KeyFile {
    id: String,
    holder: String,
    secret: String,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum KeyError {
    Random(String),
    Malformed(String),
}

impl fmt::Display for KeyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            KeyError::Random(e) => write!(f, "no randomness for a new key: {e}"),
            KeyError::Malformed(e) => write!(f, "not a key file: {e}"),
        }
    }
}

impl std::error::Error for KeyError {}

impl Key {
    /// A new key from the operating system's random source.
    pub fn generate(id: &str, holder: &str) -> Result<Key, KeyError> {
        let mut seed = [0u8; 32];
        getrandom::getrandom(&mut seed).map_err(|e| KeyError::Random(e.to_string()))?;
        Ok(Key::from_seed(id, holder, seed))
    }
    /// A key from 32 seed bytes (deterministic keys for simulation and tests).
    pub fn from_seed(id: &str, holder: &str, seed: [u8; 32]) -> Key {
        Key {
            id: id.into(),
            holder: holder.into(),
            signing: SigningKey::from_bytes(&seed),
        }
    }
    pub fn public_hex(&self) -> String {
        hex(self.signing.verifying_key().as_bytes())
    }
    /// The key file's text (holds the secret: write it with owner-only permissions).
    pub fn to_file(&self) -> String {
        format!(
            "# Guarded Swarms signing key. Secret: keep it owner-readable only, never share it.\nid = {:?}\nholder = {:?}\nsecret = {:?}\n",
            self.id,
            self.holder,
            hex(self.signing.as_bytes())
        )
    }
    pub fn from_file(text: &str) -> Result<Key, KeyError> {
        let f: KeyFile =
            toml::from_str(text).map_err(|e| KeyError::Malformed(e.message().to_string()))?;
        let seed = unhex::<32>(&f.secret)
            .ok_or_else(|| KeyError::Malformed("secret is not 64 hex digits".into()))?;
        Ok(Key::from_seed(&f.id, &f.holder, seed))
    }
    /// The registry entry for this key, granting `mission_types` in `area` over the period.
    pub fn registration(
        &self,
        mission_types: &[&str],
        area: Option<Polygon>,
        from_s: f64,
        until_s: f64,
    ) -> Registered {
        Registered {
            id: self.id.clone(),
            holder: self.holder.clone(),
            public: self.public_hex(),
            mission_types: mission_types.iter().map(|s| s.to_string()).collect(),
            area,
            valid_from_s: from_s,
            valid_until_s: until_s,
            revoked: false,
        }
    }
}

/// What an authorisation says, before it is signed.
#[derive(Clone, Debug, PartialEq)]
pub struct Grant {
    pub decision: String,
    pub mission_type: String,
    pub target: String,
    pub target_pos: Position,
    pub reason: String,
    pub issued: Time,
    pub expires: Time,
    pub nonce: String,
}

fn canonical(g: &Grant, authorised_by: &str, key_id: &str) -> Vec<u8> {
    serde_json::json!([
        "guarded-swarms/authorisation/v1",
        g.decision,
        g.mission_type,
        g.target,
        [g.target_pos.e_m, g.target_pos.n_m, g.target_pos.u_m],
        g.reason,
        authorised_by,
        g.issued.as_secs_f64(),
        g.expires.as_secs_f64(),
        g.nonce,
        key_id
    ])
    .to_string()
    .into_bytes()
}

pub const AUTHORISATION_TOPIC: &str = "supervisor/authorisation";

/// Signs a grant: the Authorisation token draft, its source the key's holder.
pub fn sign(key: &Key, g: &Grant, extra: Vec<(&str, Value)>) -> TokenDraft {
    let who = key.holder.clone();
    let sig = key.signing.sign(&canonical(g, &who, &key.id));
    let mut fields: Vec<(Arc<str>, Value)> = vec![
        ("decision", Value::str(&g.decision)),
        ("mission_type", Value::str(&g.mission_type)),
        ("target", Value::str(&g.target)),
        ("target_pos", Value::Pos(g.target_pos)),
        ("reason", Value::str(&g.reason)),
        ("authorised_by", Value::str(&who)),
        ("issued_s", Value::Float(g.issued.as_secs_f64())),
        ("expires_s", Value::Float(g.expires.as_secs_f64())),
        ("nonce", Value::str(&g.nonce)),
        ("key_id", Value::str(&key.id)),
        ("signature", Value::str(&hex(&sig.to_bytes()))),
    ]
    .into_iter()
    .map(|(k, v)| (Arc::from(k), v))
    .collect();
    fields.extend(extra.into_iter().map(|(k, v)| (Arc::from(k), v)));
    TokenDraft {
        head: TokenHead::new("Authorisation", vec![Topic::new(AUTHORISATION_TOPIC)], &who),
        confidence: 1.0,
        t: g.issued,
        ttl: Span(g.expires.0.saturating_sub(g.issued.0).max(1)),
        payload: Payload::new(fields),
    }
}

/// A key as the registry knows it.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Registered {
    pub id: String,
    pub holder: String,
    pub public: String,
    pub mission_types: Vec<String>,
    /// Where this key may authorise; everywhere if absent.
    #[serde(default)]
    pub area: Option<Polygon>,
    pub valid_from_s: f64,
    pub valid_until_s: f64,
    #[serde(default)]
    pub revoked: bool,
}

#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Registry {
    #[serde(default, rename = "key")]
    pub keys: Vec<Registered>,
}

impl Registry {
    /// Parses and checks a registry file; every problem is named by key and field.
    pub fn parse(file: &str, text: &str) -> Result<Registry, Vec<String>> {
        let r: Registry = toml::from_str(text).map_err(|e| {
            let line = e.span().map_or(1, |s| {
                text[..s.start.min(text.len())].lines().count().max(1)
            });
            vec![format!("{file}: line {line}: {}", e.message())]
        })?;
        let mut problems = Vec::new();
        for (i, k) in r.keys.iter().enumerate() {
            let at = format!("{file}: key[{i}] ({})", k.id);
            if unhex::<32>(&k.public)
                .and_then(|b| VerifyingKey::from_bytes(&b).ok())
                .is_none()
            {
                problems.push(format!(
                    "{at}.public: not an ed25519 public key (64 hex digits)"
                ));
            }
            if r.keys[..i].iter().any(|o| o.id == k.id) {
                problems.push(format!("{at}.id: registered twice"));
            }
            if k.valid_until_s.partial_cmp(&k.valid_from_s) != Some(std::cmp::Ordering::Greater) {
                problems.push(format!("{at}.valid_until_s: the period is empty"));
            }
            if let Some(a) = &k.area {
                if a.0.len() < 3 || a.area2().abs() < 1e-6 {
                    problems.push(format!("{at}.area: not a polygon with an area"));
                }
            }
        }
        if problems.is_empty() {
            Ok(r)
        } else {
            Err(problems)
        }
    }
}

/// Why an authorisation was refused.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "refused")]
pub enum Rejection {
    /// A field is missing or of the wrong type (`signature`, `key_id`, …).
    Malformed {
        field: String,
    },
    UnknownKey {
        key_id: String,
    },
    Revoked {
        key_id: String,
    },
    /// The signature does not verify: the token was forged or altered after signing.
    BadSignature,
    /// `authorised_by` or the token's source is not the key's holder.
    NotTheHolder {
        holder: String,
        claimed: String,
    },
    /// The key is not valid at this time.
    KeyNotValid {
        at_s: f64,
    },
    Expired {
        expires_s: f64,
        now_s: f64,
    },
    NotYetIssued {
        issued_s: f64,
        now_s: f64,
    },
    /// The mission type or the target position is outside what the key may authorise.
    OutOfScope {
        why: String,
    },
    /// This very authorisation (its nonce) was presented before.
    Replayed {
        nonce: String,
    },
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Rejection::Malformed { field } => {
                write!(f, "malformed authorisation: `{field}` missing or wrong")
            }
            Rejection::UnknownKey { key_id } => write!(f, "signed by unknown key {key_id:?}"),
            Rejection::Revoked { key_id } => write!(f, "signed by revoked key {key_id:?}"),
            Rejection::BadSignature => write!(f, "signature does not verify: forged or altered"),
            Rejection::NotTheHolder { holder, claimed } => write!(
                f,
                "claims to be from {claimed:?} but the key is {holder:?}'s"
            ),
            Rejection::KeyNotValid { at_s } => write!(f, "the key is not valid at {at_s} s"),
            Rejection::Expired { expires_s, now_s } => {
                write!(f, "expired at {expires_s} s (now {now_s} s)")
            }
            Rejection::NotYetIssued { issued_s, now_s } => {
                write!(f, "issued in the future ({issued_s} s, now {now_s} s)")
            }
            Rejection::OutOfScope { why } => write!(f, "out of scope: {why}"),
            Rejection::Replayed { nonce } => write!(f, "replayed: nonce {nonce:?} was used before"),
        }
    }
}

/// Checks authorisations against the registry, and remembers the nonces it has admitted.
#[derive(Clone, Debug, Default)]
pub struct Gate {
    pub registry: Registry,
    seen: BTreeSet<String>,
}

impl Gate {
    pub fn new(registry: Registry) -> Gate {
        Gate {
            registry,
            seen: BTreeSet::new(),
        }
    }

    /// Admits or refuses an authorisation draft arriving at `now`. Admitting records its
    /// nonce: the same authorisation is refused the second time.
    pub fn admit(&mut self, now: Time, d: &TokenDraft) -> Result<(), Rejection> {
        let p = &d.payload;
        let s = |k: &str| match p.get(k) {
            Some(Value::Str(v)) => Ok(v.to_string()),
            _ => Err(Rejection::Malformed { field: k.into() }),
        };
        let num = |k: &str| match p.get(k) {
            Some(Value::Float(v)) => Ok(*v),
            Some(Value::Int(v)) => Ok(*v as f64),
            _ => Err(Rejection::Malformed { field: k.into() }),
        };
        let pos = match p.get("target_pos") {
            Some(Value::Pos(p)) => *p,
            _ => {
                return Err(Rejection::Malformed {
                    field: "target_pos".into(),
                })
            }
        };
        let key_id = s("key_id")?;
        let sig = unhex::<64>(&s("signature")?).ok_or(Rejection::Malformed {
            field: "signature".into(),
        })?;
        let time = |x: f64, field: &str| {
            Time::from_secs_f64(x).ok_or(Rejection::Malformed {
                field: field.into(),
            })
        };
        let g = Grant {
            decision: s("decision")?,
            mission_type: s("mission_type")?,
            target: s("target")?,
            target_pos: pos,
            reason: s("reason")?,
            issued: time(num("issued_s")?, "issued_s")?,
            expires: time(num("expires_s")?, "expires_s")?,
            nonce: s("nonce")?,
        };
        let claimed = s("authorised_by")?;
        let k = self
            .registry
            .keys
            .iter()
            .find(|k| k.id == key_id)
            .ok_or_else(|| Rejection::UnknownKey {
                key_id: key_id.clone(),
            })?;
        if k.revoked {
            return Err(Rejection::Revoked { key_id });
        }
        let vk = unhex::<32>(&k.public)
            .and_then(|b| VerifyingKey::from_bytes(&b).ok())
            .ok_or_else(|| Rejection::UnknownKey {
                key_id: key_id.clone(),
            })?;
        vk.verify_strict(
            &canonical(&g, &claimed, &key_id),
            &Signature::from_bytes(&sig),
        )
        .map_err(|_| Rejection::BadSignature)?;
        if claimed != k.holder || &*d.head.source != k.holder.as_str() {
            return Err(Rejection::NotTheHolder {
                holder: k.holder.clone(),
                claimed,
            });
        }
        let now_s = now.as_secs_f64();
        if !(k.valid_from_s..k.valid_until_s).contains(&now_s) {
            return Err(Rejection::KeyNotValid { at_s: now_s });
        }
        if now >= g.expires {
            return Err(Rejection::Expired {
                expires_s: g.expires.as_secs_f64(),
                now_s,
            });
        }
        if g.issued > now {
            return Err(Rejection::NotYetIssued {
                issued_s: g.issued.as_secs_f64(),
                now_s,
            });
        }
        // A denial needs no scope: anyone registered may say no.
        if g.decision == "approve" {
            if !k.mission_types.contains(&g.mission_type) {
                return Err(Rejection::OutOfScope {
                    why: format!("{} may not authorise {:?}", k.holder, g.mission_type),
                });
            }
            if let Some(a) = &k.area {
                if !a.contains(pos.e_m, pos.n_m) {
                    return Err(Rejection::OutOfScope {
                        why: format!(
                            "target at ({:.0}, {:.0}) is outside {}'s area",
                            pos.e_m, pos.n_m, k.holder
                        ),
                    });
                }
            }
        }
        // The token must say what was signed: its own time and lifetime too.
        if d.t != g.issued || d.t.plus(d.ttl) != g.expires {
            return Err(Rejection::Malformed {
                field: "t/ttl (not as signed)".into(),
            });
        }
        if !self.seen.insert(g.nonce.clone()) {
            return Err(Rejection::Replayed { nonce: g.nonce });
        }
        Ok(())
    }
}
