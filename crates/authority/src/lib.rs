//! Signed authorisation: the only way authority enters the coordination layer.
//!
//! This crate owns signing keys and their files, the key registry (who may authorise which
//! mission types, where, and when; which keys are revoked), the canonical form of an
//! authorisation that is signed, and the [`Gate`] that checks every authorisation token before
//! it may enter a net. It must not know nets, places or transports: it sees token drafts and
//! returns a verdict with a reason.
//!
//! An authorisation's payload carries `decision`, `mission_type`, `subject`, `subject_digest`,
//! `deployment`, `target`, `reason`, `authorised_by`, `issued_us`, `expires_us`, `nonce`,
//! `key_id` and `signature` (ed25519 over the canonical JSON array of the other fields, in
//! that order). The gate is the engine's [`tbcspn::Authority`]: the engine asks it about every
//! token bound for an authority place, with the live subject the token names, and nothing
//! else can put a token there (see `tbcspn`'s authority module).

use ed25519_dalek::{Signature, Signer, SigningKey, VerifyingKey};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt;
use std::sync::Arc;
use tbcspn::{
    Payload, Petition, Refusal, Span, Time, Token, TokenDraft, TokenHead, Topic, Value,
    SUBJECT_FIELD,
};

/// A polygon in the local frame: vertices `[east_m, north_m]`, implicitly closed.
#[derive(Clone, Debug, PartialEq, Deserialize, serde::Serialize)]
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
///
/// It is bound to what it decides about: the `subject` (the token id of, say, a
/// ConfirmedThreat, in the deployment named by `deployment`) and that token's digest
/// ([`subject_digest`]), so it cannot be moved to another threat, another evidence set, another
/// node or another run. There is no position in it: scope is checked against the subject's
/// own evidence, never against a claim by the signer.
#[derive(Clone, Debug, PartialEq)]
pub struct Grant {
    /// `approve` or `deny`.
    pub decision: String,
    pub mission_type: String,
    /// The subject's id in its deployment's engine.
    pub subject: u64,
    /// [`subject_digest`] of the subject token, hex.
    pub subject_digest: String,
    /// The deployment the authorisation is valid in (fixed when its store is created).
    pub deployment: String,
    /// The target as people name it (a track id); must agree with the subject's `target`.
    pub target: String,
    pub reason: String,
    pub issued: Time,
    pub expires: Time,
    pub nonce: String,
}

const FORMAT: &str = "guarded-swarms/authorisation/v2";

/// What is signed: the format, the token's label and topics (so a decision cannot be routed to
/// another place than the one it was signed for), then the grant, the signer and the key.
fn canonical(head: &TokenHead, g: &Grant, authorised_by: &str, key_id: &str) -> Vec<u8> {
    let topics: Vec<&str> = head.topics.iter().map(|t| &*t.name).collect();
    serde_json::json!([
        FORMAT,
        &*head.label,
        topics,
        g.decision,
        g.mission_type,
        g.subject,
        g.subject_digest,
        g.deployment,
        g.target,
        g.reason,
        authorised_by,
        g.issued.0,
        g.expires.0,
        g.nonce,
        key_id
    ])
    .to_string()
    .into_bytes()
}

/// The digest an authorisation binds its subject by: BLAKE3 over the subject token as it is
/// recorded (id, label, source, time, lifetime, confidence, payload and the ids of the evidence
/// it was formed from), hex. Any other token, or the same id formed from other evidence, has
/// another digest.
pub fn subject_digest(subject: &Token) -> String {
    let mut h = blake3::Hasher::new();
    h.update(b"guarded-swarms/subject/v1\0");
    h.update(
        serde_json::to_string(subject)
            .unwrap_or_default()
            .as_bytes(),
    );
    hex(h.finalize().as_bytes())
}

pub const AUTHORISATION_TOPIC: &str = "supervisor/authorisation";

/// Signs a grant: the Authorisation token draft on the supervisor's topic, its source the
/// key's holder.
pub fn sign(key: &Key, g: &Grant, extra: Vec<(&str, Value)>) -> TokenDraft {
    sign_as(key, g, "Authorisation", AUTHORISATION_TOPIC, extra)
}

/// Signs a grant as a token labelled `label` on `topic` (a net's authority place names its
/// own: a warrant, a dispatch order); label and topic are signed too.
pub fn sign_as(
    key: &Key,
    g: &Grant,
    label: &str,
    topic: &str,
    extra: Vec<(&str, Value)>,
) -> TokenDraft {
    let who = key.holder.clone();
    let head = TokenHead::new(label, vec![Topic::new(topic)], &who);
    let sig = key.signing.sign(&canonical(&head, g, &who, &key.id));
    let mut fields: Vec<(Arc<str>, Value)> = vec![
        ("decision", Value::str(&g.decision)),
        ("mission_type", Value::str(&g.mission_type)),
        (SUBJECT_FIELD, Value::Int(g.subject as i64)),
        ("subject_digest", Value::str(&g.subject_digest)),
        ("deployment", Value::str(&g.deployment)),
        ("target", Value::str(&g.target)),
        ("reason", Value::str(&g.reason)),
        ("authorised_by", Value::str(&who)),
        ("issued_us", Value::Int(g.issued.0)),
        ("expires_us", Value::Int(g.expires.0)),
        ("nonce", Value::str(&g.nonce)),
        ("key_id", Value::str(&key.id)),
        ("signature", Value::str(&hex(&sig.to_bytes()))),
    ]
    .into_iter()
    .map(|(k, v)| (Arc::from(k), v))
    .collect();
    fields.extend(extra.into_iter().map(|(k, v)| (Arc::from(k), v)));
    TokenDraft {
        head,
        confidence: 1.0,
        t: g.issued,
        ttl: Span(g.expires.0.saturating_sub(g.issued.0).max(1)),
        payload: Payload::new(fields),
    }
}

/// A grant for `subject` as it is now: its id and digest filled in, the rest as given.
#[allow(clippy::too_many_arguments)]
pub fn grant_for(
    subject: &Token,
    deployment: &str,
    decision: &str,
    mission_type: &str,
    reason: &str,
    issued: Time,
    expires: Time,
    nonce: &str,
) -> Grant {
    Grant {
        decision: decision.into(),
        mission_type: mission_type.into(),
        subject: subject.id().0,
        subject_digest: subject_digest(subject),
        deployment: deployment.into(),
        target: match subject.payload().get("target") {
            Some(Value::Str(s)) => s.to_string(),
            _ => String::new(),
        },
        reason: reason.into(),
        issued,
        expires,
        nonce: nonce.into(),
    }
}

/// A key as the registry knows it.
#[derive(Clone, Debug, PartialEq, Deserialize, serde::Serialize)]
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

#[derive(Clone, Debug, Default, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Registry {
    #[serde(default, rename = "key")]
    pub keys: Vec<Registered>,
}

impl Registry {
    /// The registry as a registry file (what [`Registry::parse`] reads back).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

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
#[non_exhaustive]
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
    /// Signed for another deployment (another node's store, another run).
    OtherDeployment {
        signed_for: String,
        here: String,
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
    /// The subject the engine found is not the one that was signed for (another token under
    /// the same id, or the same id formed from other evidence).
    SubjectMismatch {
        why: String,
    },
    /// The mission type or the subject's position is outside what the key may authorise.
    OutOfScope {
        why: String,
    },
    /// This very authorisation (its nonce) was presented before.
    Replayed {
        nonce: String,
    },
    /// A bound was reached (nonces remembered, denials per key, a denial's lifetime).
    Bound {
        bound: &'static str,
        limit: u64,
    },
}

impl Rejection {
    /// A stable name for the refusal, as the engine records it.
    pub fn kind(&self) -> &'static str {
        match self {
            Rejection::Malformed { .. } => "malformed",
            Rejection::UnknownKey { .. } => "unknown_key",
            Rejection::Revoked { .. } => "revoked",
            Rejection::BadSignature => "bad_signature",
            Rejection::NotTheHolder { .. } => "not_the_holder",
            Rejection::OtherDeployment { .. } => "other_deployment",
            Rejection::KeyNotValid { .. } => "key_not_valid",
            Rejection::Expired { .. } => "expired",
            Rejection::NotYetIssued { .. } => "not_yet_issued",
            Rejection::SubjectMismatch { .. } => "subject_mismatch",
            Rejection::OutOfScope { .. } => "out_of_scope",
            Rejection::Replayed { .. } => "replayed",
            Rejection::Bound { .. } => "bound_reached",
        }
    }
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
            Rejection::OtherDeployment { signed_for, here } => {
                write!(f, "signed for deployment {signed_for:?}, this is {here:?}")
            }
            Rejection::KeyNotValid { at_s } => write!(f, "the key is not valid at {at_s} s"),
            Rejection::Expired { expires_s, now_s } => {
                write!(f, "expired at {expires_s} s (now {now_s} s)")
            }
            Rejection::NotYetIssued { issued_s, now_s } => {
                write!(f, "issued in the future ({issued_s} s, now {now_s} s)")
            }
            Rejection::SubjectMismatch { why } => write!(f, "not the signed subject: {why}"),
            Rejection::OutOfScope { why } => write!(f, "out of scope: {why}"),
            Rejection::Replayed { nonce } => write!(f, "replayed: nonce {nonce:?} was used before"),
            Rejection::Bound { bound, limit } => write!(f, "bound {bound} = {limit} reached"),
        }
    }
}

/// How many nonces a gate remembers at once. A nonce is forgotten once its token has expired
/// (an expired token is refused anyway); when this many are live, further authorisations are
/// refused (fail closed) until some expire.
pub const NONCES_MAX: usize = 100_000;
/// Live denials per key: a key's denials beyond this are refused, so no key can fill an
/// authority place with denials and crowd out approvals.
pub const DENIALS_PER_KEY_MAX: usize = 8;
/// The longest a denial may be valid.
pub const DENIAL_TTL_MAX_S: f64 = 600.0;

/// Checks authorisations against the registry for one deployment, and remembers the nonces of
/// every authorisation whose signature verified, admitted or not.
#[derive(Clone, Debug, Default)]
pub struct Gate {
    pub registry: Registry,
    deployment: String,
    /// Nonce → when its token expires.
    seen: BTreeMap<String, Time>,
    /// Key id → expiries of its live admitted denials.
    denials: BTreeMap<String, Vec<Time>>,
}

/// The fields of an authorisation token, read but not yet trusted.
struct Claim {
    grant: Grant,
    authorised_by: String,
    key_id: String,
    signature: [u8; 64],
}

fn claim(p: &Payload) -> Result<Claim, Rejection> {
    let malformed = |k: &str| Rejection::Malformed { field: k.into() };
    let s = |k: &str| match p.get(k) {
        Some(Value::Str(v)) => Ok(v.to_string()),
        _ => Err(malformed(k)),
    };
    let int = |k: &str| match p.get(k) {
        Some(Value::Int(v)) => Ok(*v),
        _ => Err(malformed(k)),
    };
    let subject = u64::try_from(int(SUBJECT_FIELD)?).map_err(|_| malformed(SUBJECT_FIELD))?;
    Ok(Claim {
        grant: Grant {
            decision: s("decision")?,
            mission_type: s("mission_type")?,
            subject,
            subject_digest: s("subject_digest")?,
            deployment: s("deployment")?,
            target: s("target")?,
            reason: s("reason")?,
            issued: Time(int("issued_us")?),
            expires: Time(int("expires_us")?),
            nonce: s("nonce")?,
        },
        authorised_by: s("authorised_by")?,
        key_id: s("key_id")?,
        signature: unhex::<64>(&s("signature")?).ok_or_else(|| malformed("signature"))?,
    })
}

impl Gate {
    /// A gate for the deployment named `deployment`: only authorisations signed for it pass.
    pub fn new(registry: Registry, deployment: &str) -> Gate {
        Gate {
            registry,
            deployment: deployment.into(),
            seen: BTreeMap::new(),
            denials: BTreeMap::new(),
        }
    }

    pub fn deployment(&self) -> &str {
        &self.deployment
    }

    /// Nonces remembered now (bounded by [`NONCES_MAX`]).
    pub fn nonces_remembered(&self) -> usize {
        self.seen.len()
    }

    /// Admits or refuses the authorisation `token` about `subject`, arriving at `now`; the
    /// subject's position is its payload field `position_field`. Once the signature verifies,
    /// the nonce is remembered whatever the verdict: the same token is refused ever after.
    pub fn check(
        &mut self,
        now: Time,
        token: &Token,
        subject: &Token,
        position_field: &str,
    ) -> Result<(), Rejection> {
        let c = claim(token.payload())?;
        let g = &c.grant;
        let k = self
            .registry
            .keys
            .iter()
            .find(|k| k.id == c.key_id)
            .cloned()
            .ok_or_else(|| Rejection::UnknownKey {
                key_id: c.key_id.clone(),
            })?;
        if k.revoked {
            return Err(Rejection::Revoked { key_id: c.key_id });
        }
        let vk = unhex::<32>(&k.public)
            .and_then(|b| VerifyingKey::from_bytes(&b).ok())
            .ok_or_else(|| Rejection::UnknownKey {
                key_id: c.key_id.clone(),
            })?;
        vk.verify_strict(
            &canonical(token.head(), g, &c.authorised_by, &c.key_id),
            &Signature::from_bytes(&c.signature),
        )
        .map_err(|_| Rejection::BadSignature)?;
        self.remember(now, &g.nonce, g.expires)?;
        if c.authorised_by != k.holder || token.source() != k.holder.as_str() {
            return Err(Rejection::NotTheHolder {
                holder: k.holder.clone(),
                claimed: c.authorised_by,
            });
        }
        if g.deployment != self.deployment {
            return Err(Rejection::OtherDeployment {
                signed_for: g.deployment.clone(),
                here: self.deployment.clone(),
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
        // The token must say what was signed: its own time and lifetime too.
        if token.t() != g.issued || token.expiry() != g.expires {
            return Err(Rejection::Malformed {
                field: "t/ttl (not as signed)".into(),
            });
        }
        bound_to(g, subject)?;
        in_scope(&k, g, subject, position_field)?;
        match g.decision.as_str() {
            "approve" => Ok(()),
            "deny" => self.deny(now, &c.key_id, g),
            _ => Err(Rejection::Malformed {
                field: "decision (approve or deny)".into(),
            }),
        }
    }

    /// Remembers a nonce until its token expires; refuses one seen before, and any when the
    /// memory is full.
    fn remember(&mut self, now: Time, nonce: &str, expires: Time) -> Result<(), Rejection> {
        self.seen.retain(|_, e| *e > now);
        if self.seen.contains_key(nonce) {
            return Err(Rejection::Replayed {
                nonce: nonce.into(),
            });
        }
        if self.seen.len() >= NONCES_MAX {
            return Err(Rejection::Bound {
                bound: "nonces_max",
                limit: NONCES_MAX as u64,
            });
        }
        self.seen.insert(nonce.into(), expires);
        Ok(())
    }

    /// A denial: its lifetime is capped, and a key has at most [`DENIALS_PER_KEY_MAX`] live.
    fn deny(&mut self, now: Time, key_id: &str, g: &Grant) -> Result<(), Rejection> {
        if (g.expires.0 - g.issued.0) as f64 / 1e6 > DENIAL_TTL_MAX_S {
            return Err(Rejection::Bound {
                bound: "denial_ttl_max_s",
                limit: DENIAL_TTL_MAX_S as u64,
            });
        }
        let live = self.denials.entry(key_id.into()).or_default();
        live.retain(|e| *e > now);
        if live.len() >= DENIALS_PER_KEY_MAX {
            return Err(Rejection::Bound {
                bound: "denials_per_key_max",
                limit: DENIALS_PER_KEY_MAX as u64,
            });
        }
        live.push(g.expires);
        Ok(())
    }
}

/// The subject the engine found must be the one signed for: same id, same digest, and the
/// same target as people name it.
fn bound_to(g: &Grant, subject: &Token) -> Result<(), Rejection> {
    if subject.id().0 != g.subject {
        return Err(Rejection::SubjectMismatch {
            why: format!("signed for #{}, found {}", g.subject, subject.id()),
        });
    }
    if subject_digest(subject) != g.subject_digest {
        return Err(Rejection::SubjectMismatch {
            why: format!(
                "{} {} is not the token that was signed for (its evidence differs)",
                subject.id(),
                subject.label()
            ),
        });
    }
    let target = match subject.payload().get("target") {
        Some(Value::Str(s)) => s.to_string(),
        _ => String::new(),
    };
    if target != g.target {
        return Err(Rejection::SubjectMismatch {
            why: format!(
                "signed for target {:?}, the subject is {target:?}",
                g.target
            ),
        });
    }
    Ok(())
}

/// Scope, checked against the subject's own position, never a claim by the signer.
fn in_scope(
    k: &Registered,
    g: &Grant,
    subject: &Token,
    position_field: &str,
) -> Result<(), Rejection> {
    if !k.mission_types.contains(&g.mission_type) {
        return Err(Rejection::OutOfScope {
            why: format!("{} may not decide on {:?}", k.holder, g.mission_type),
        });
    }
    let Some(area) = &k.area else {
        return Ok(());
    };
    let Some(Value::Pos(pos)) = subject.payload().get(position_field) else {
        return Err(Rejection::OutOfScope {
            why: format!(
                "{}'s area cannot be checked: the subject has no position `{position_field}`",
                k.holder
            ),
        });
    };
    if !area.contains(pos.e_m, pos.n_m) {
        return Err(Rejection::OutOfScope {
            why: format!(
                "the subject's evidence puts it at ({:.0}, {:.0}), outside {}'s area",
                pos.e_m, pos.n_m, k.holder
            ),
        });
    }
    Ok(())
}

impl tbcspn::Authority for Gate {
    fn admit(&mut self, p: &Petition<'_>) -> Result<(), Refusal> {
        self.check(p.now, p.token, p.subject, p.position_field)
            .map_err(|r| Refusal {
                kind: r.kind(),
                detail: r.to_string(),
            })
    }
    fn clone_box(&self) -> Box<dyn tbcspn::Authority> {
        Box::new(self.clone())
    }
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }
}
