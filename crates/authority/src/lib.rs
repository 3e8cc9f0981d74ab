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

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

mod change;
mod seal;
pub use change::{net_digest, NetChange};
mod utc;

pub use seal::{seal, SealError, Unsealed, SEAL_FORMAT};
pub use utc::{Deployment, Utc};

use ed25519_dalek::{Signature, Signer, SigningKey, VerifyingKey};
use serde::Deserialize;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fmt;
use std::sync::Arc;
use tbcspn::{
    Payload, Petition, Refusal, Span, Time, Token, TokenDraft, TokenHead, TokenId, Topic, Value,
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
    hex::encode(b)
}

/// Exactly `2 N` hex digits (the `hex` crate: `u8::from_str_radix`, used here before,
/// also took a sign, so "+f" read as 0x0f and one key had several spellings).
fn unhex<const N: usize>(s: &str) -> Option<[u8; N]> {
    let mut out = [0u8; N];
    hex::decode_to_slice(s, &mut out).ok()?;
    Some(out)
}

/// A signed document read from its text: a JSON object only. Serde also reads a struct
/// from an array of its fields in order, which gave one signed decision a second spelling
/// (found by outside testing, for a delegation inside a decision).
pub(crate) fn json_object<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, String> {
    if !text.trim_start().starts_with('{') {
        return Err("not a JSON object".into());
    }
    serde_json::from_str(text).map_err(|e| e.to_string())
}

/// A signature as signers write it: 128 lower-case hex digits. A signed decision has one
/// spelling (an upper-case copy read as the same signature: found by outside testing; the
/// nonce kept it from being used twice, but the record held two spellings of one decision).
fn signature_hex(s: &str) -> Option<[u8; 64]> {
    if s.bytes().any(|b| b.is_ascii_uppercase()) {
        return None;
    }
    unhex::<64>(s)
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
    /// The registry entry for this key, granting `mission_types` in `area` from `from` until
    /// `until` (UTC).
    pub fn registration(
        &self,
        mission_types: &[&str],
        area: Option<Polygon>,
        from: Utc,
        until: Utc,
    ) -> Registered {
        Registered {
            id: self.id.clone(),
            holder: self.holder.clone(),
            public: self.public_hex(),
            mission_types: mission_types.iter().map(|s| s.to_string()).collect(),
            area,
            valid_from: from,
            valid_until: until,
            revoked: false,
            may_delegate: false,
            delegated: false,
            relay: false,
            net_changes: false,
            decoded: Decoded::default(),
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
    /// That deployment's epoch: the UTC instant its engine time 0 stands for.
    pub epoch: Utc,
    /// The target as people name it (a track id); must agree with the subject's `target`.
    pub target: String,
    pub reason: String,
    /// When it was signed and until when it holds, UTC.
    pub issued: Utc,
    pub expires: Utc,
    pub nonce: String,
    /// For a decision by a delegated key (one with no authority of its own): the standing
    /// delegation a person signed for it, as its JSON text ([`Delegation`]).
    pub delegation: Option<String>,
}

const FORMAT: &str = "guarded-swarms/authorisation/v3";

/// What is signed: the format, the token's label and topics (so a decision cannot be routed to
/// another place than the one it was signed for), then the grant, the signer and the key.
/// The payload fields of the signed form; any other field of a decision is an *annotation*,
/// signed too (in [`canonical`]'s last element, present only when there is one).
const SIGNED_FIELDS: [&str; 15] = [
    "decision",
    "mission_type",
    SUBJECT_FIELD,
    "subject_digest",
    "deployment",
    "epoch_utc_us",
    "target",
    "reason",
    "authorised_by",
    "issued_utc_us",
    "expires_utc_us",
    "nonce",
    "key_id",
    "signature",
    "delegation",
];

/// A decision's annotations: its payload fields outside the signed form, by name.
type Annotations = serde_json::Map<String, serde_json::Value>;

fn annotations(fields: &[(Arc<str>, Value)]) -> Annotations {
    fields
        .iter()
        .filter(|(k, _)| !SIGNED_FIELDS.contains(&&**k))
        .map(|(k, v)| {
            let j = serde_json::to_value(v).unwrap_or(serde_json::Value::Null);
            (k.to_string(), j)
        })
        .collect()
}

fn canonical(
    head: &TokenHead,
    g: &Grant,
    authorised_by: &str,
    key_id: &str,
    notes: &Annotations,
) -> Vec<u8> {
    let topics: Vec<&str> = head.topics().iter().map(|t| &*t.name).collect();
    let mut form = serde_json::json!([
        FORMAT,
        head.label(),
        topics,
        g.decision,
        g.mission_type,
        g.subject,
        g.subject_digest,
        g.deployment,
        g.epoch.0,
        g.target,
        g.reason,
        authorised_by,
        g.issued.0,
        g.expires.0,
        g.nonce,
        key_id,
        g.delegation
    ]);
    // Annotations (the supervisor's `scope`, say) are signed with the rest, so that a net
    // whose guard reads one reads what the signer wrote; a decision without any signs the
    // form it always did.
    if let (false, Some(a)) = (notes.is_empty(), form.as_array_mut()) {
        a.push(serde_json::Value::Object(notes.clone()));
    }
    form.to_string().into_bytes()
}

/// The digest of one token given the digests of the tokens it was formed from (in its
/// provenance order; `None` for one not known): BLAKE3 over the token as recorded (id, label,
/// topics with their relevance, source, time, lifetime, confidence, payload, provenance ids),
/// each field length-prefixed in a fixed binary form, then each of those digests. The signer's
/// side ([`evidence_digest`]) and the gate's ([`Gate`]'s memory of what entered its net)
/// compute it with this one function.
fn link_digest(token: &Token, parents: impl Iterator<Item = Option<[u8; 32]>>) -> [u8; 32] {
    // Encoded into one buffer and hashed once: a token is a few hundred bytes, and one call
    // costs less than thirty small updates (this runs for every token that enters a net).
    thread_local! {
        static BUF: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    BUF.with(|b| {
        let mut b = b.borrow_mut();
        b.clear();
        encode(&mut b, token, parents);
        *blake3::hash(&b).as_bytes()
    })
}

fn encode(b: &mut Vec<u8>, token: &Token, parents: impl Iterator<Item = Option<[u8; 32]>>) {
    b.extend_from_slice(b"guarded-swarms/evidence/v2\0");
    b.extend_from_slice(&token.id().0.to_le_bytes());
    text(b, token.label());
    b.extend_from_slice(&(token.topics().len() as u64).to_le_bytes());
    for t in token.topics() {
        text(b, &t.name);
        b.extend_from_slice(&t.relevance.to_bits().to_le_bytes());
    }
    text(b, token.source());
    b.extend_from_slice(&token.t().0.to_le_bytes());
    b.extend_from_slice(&token.ttl().0.to_le_bytes());
    b.extend_from_slice(&token.confidence().to_bits().to_le_bytes());
    let n = token.payload().iter().count();
    b.extend_from_slice(&(n as u64).to_le_bytes());
    for (name, v) in token.payload().iter() {
        text(b, name);
        value(b, v);
    }
    b.extend_from_slice(&(token.provenance().len() as u64).to_le_bytes());
    for p in token.provenance() {
        b.extend_from_slice(&p.0.to_le_bytes());
    }
    for p in parents {
        match p {
            Some(d) => {
                b.push(1);
                b.extend_from_slice(&d);
            }
            None => b.push(0),
        }
    }
}

fn text(b: &mut Vec<u8>, s: &str) {
    b.extend_from_slice(&(s.len() as u64).to_le_bytes());
    b.extend_from_slice(s.as_bytes());
}

/// A value in the digest's binary form: a tag, then its content (a payload nests at most as
/// deep as its JSON line could, which the input parser bounds).
fn value(b: &mut Vec<u8>, v: &Value) {
    match v {
        Value::Null => b.push(0),
        Value::Bool(x) => b.extend_from_slice(&[1, u8::from(*x)]),
        Value::Int(i) => {
            b.push(2);
            b.extend_from_slice(&i.to_le_bytes());
        }
        Value::Float(f) => {
            b.push(3);
            b.extend_from_slice(&f.to_bits().to_le_bytes());
        }
        Value::Str(s) => {
            b.push(4);
            text(b, s);
        }
        Value::Pos(p) => {
            b.push(5);
            for x in [p.e_m, p.n_m, p.u_m] {
                b.extend_from_slice(&x.to_bits().to_le_bytes());
            }
        }
        Value::List(l) => {
            b.push(6);
            b.extend_from_slice(&(l.len() as u64).to_le_bytes());
            for x in l.iter() {
                value(b, x);
            }
        }
        Value::Map(m) => {
            b.push(7);
            b.extend_from_slice(&(m.len() as u64).to_le_bytes());
            for (k, x) in m.iter() {
                text(b, k);
                value(b, x);
            }
        }
    }
}

/// The digest an authorisation binds its subject by: over the subject token and, recursively,
/// the whole evidence tree it was formed from, down to the sensor reports (each as recorded,
/// found by `lookup`, e.g. in a [`tbcspn::Record`]), hex. Any other token, or the same token
/// formed from other evidence (other sensors, positions, times), has another digest.
pub fn evidence_digest(subject: &Token, lookup: &dyn Fn(TokenId) -> Option<Arc<Token>>) -> String {
    // Post-order over the evidence DAG with an explicit stack: a long derivation chain must
    // not overflow the call stack.
    let mut done: BTreeMap<TokenId, [u8; 32]> = BTreeMap::new();
    let root = subject.id();
    let mut stack: Vec<(Arc<Token>, bool)> = Vec::new();
    let start = lookup(root)
        .filter(|t| t.as_ref() == subject)
        .unwrap_or_else(|| Arc::new(subject.clone()));
    stack.push((start, false));
    while let Some((t, expanded)) = stack.pop() {
        if done.contains_key(&t.id()) {
            continue;
        }
        if expanded {
            let d = link_digest(&t, t.provenance().iter().map(|p| done.get(p).copied()));
            done.insert(t.id(), d);
            continue;
        }
        stack.push((t.clone(), true));
        for p in t.provenance() {
            if !done.contains_key(p) {
                if let Some(pt) = lookup(*p) {
                    stack.push((pt, false));
                }
            }
        }
    }
    done.get(&root).map(|d| hex(d)).unwrap_or_default()
}

/// [`evidence_digest`] over the tokens of a record.
pub fn evidence_digest_in(record: &tbcspn::Record, subject: &Token) -> String {
    evidence_digest(subject, &|id| record.token(id).cloned())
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
    let extra: Vec<(Arc<str>, Value)> = extra
        .into_iter()
        .filter(|(k, _)| !SIGNED_FIELDS.contains(k))
        .map(|(k, v)| (Arc::from(k), v))
        .collect();
    let sig = key
        .signing
        .sign(&canonical(&head, g, &who, &key.id, &annotations(&extra)));
    let mut fields: Vec<(Arc<str>, Value)> = vec![
        ("decision", Value::str(&g.decision)),
        ("mission_type", Value::str(&g.mission_type)),
        (SUBJECT_FIELD, Value::Int(g.subject as i64)),
        ("subject_digest", Value::str(&g.subject_digest)),
        ("deployment", Value::str(&g.deployment)),
        ("epoch_utc_us", Value::Int(g.epoch.0)),
        ("target", Value::str(&g.target)),
        ("reason", Value::str(&g.reason)),
        ("authorised_by", Value::str(&who)),
        ("issued_utc_us", Value::Int(g.issued.0)),
        ("expires_utc_us", Value::Int(g.expires.0)),
        ("nonce", Value::str(&g.nonce)),
        ("key_id", Value::str(&key.id)),
        ("signature", Value::str(&hex(&sig.to_bytes()))),
    ]
    .into_iter()
    .map(|(k, v)| (Arc::from(k), v))
    .collect();
    if let Some(d) = &g.delegation {
        fields.push((Arc::from("delegation"), Value::str(d)));
    }
    fields.extend(extra);
    // Its engine time is its deployment's: the issue instant, mapped from UTC by the epoch.
    TokenDraft {
        head,
        confidence: 1.0,
        t: Time(g.issued.0.saturating_sub(g.epoch.0)),
        ttl: Span(g.expires.0.saturating_sub(g.issued.0).max(1)),
        payload: Payload::new(fields),
    }
}

/// A grant for `subject` as it is now: its id and `evidence` (the [`evidence_digest`] of its
/// evidence tree, as the signer sees it) filled in, the rest as given.
#[allow(clippy::too_many_arguments)]
pub fn grant_for(
    subject: &Token,
    evidence: String,
    deployment: &Deployment,
    decision: &str,
    mission_type: &str,
    reason: &str,
    issued: Utc,
    expires: Utc,
    nonce: &str,
) -> Grant {
    Grant {
        decision: decision.into(),
        mission_type: mission_type.into(),
        subject: subject.id().0,
        subject_digest: evidence,
        deployment: deployment.id.clone(),
        epoch: deployment.epoch,
        target: match subject.payload().get("target") {
            Some(Value::Str(s)) => s.to_string(),
            _ => String::new(),
        },
        reason: reason.into(),
        issued,
        expires,
        nonce: nonce.into(),
        delegation: None,
    }
}

/// A standing delegation: a person (a key that `may_delegate`) lets a delegated key (an
/// automaton's, with no authority of its own) decide on their behalf, within a scope and a
/// period, in one deployment. Made with `gswarm auth delegate`; carried, as its JSON text, in
/// every decision the delegated key signs; the gate checks the person's signature and scope
/// (and the person's own) against the decision's subject, as it would the person's own decision.
#[derive(Clone, Debug, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Delegation {
    pub format: String,
    /// The key id of the delegated key.
    pub delegate: String,
    pub deployment: String,
    pub epoch: Utc,
    pub mission_types: Vec<String>,
    /// Where the delegate may decide (the subject's own position must be inside, and inside
    /// the person's own area); everywhere the person may, if absent.
    pub area: Option<Polygon>,
    pub valid_from: Utc,
    pub valid_until: Utc,
    pub reason: String,
    pub nonce: String,
    /// The person who signed it (their key's holder) and their key.
    pub signed_by: String,
    pub key_id: String,
    pub signature: String,
}

const DELEGATION_FORMAT: &str = "guarded-swarms/delegation/v1";

impl Delegation {
    fn canonical(&self) -> Vec<u8> {
        serde_json::json!([
            DELEGATION_FORMAT,
            self.delegate,
            self.deployment,
            self.epoch.0,
            self.mission_types,
            self.area,
            self.valid_from.0,
            self.valid_until.0,
            self.reason,
            self.nonce,
            self.signed_by,
            self.key_id
        ])
        .to_string()
        .into_bytes()
    }

    /// Signs a delegation to `delegate` with a person's `key`; every other field as given
    /// (`format`, `signed_by`, `key_id` and `signature` are filled in).
    pub fn sign(key: &Key, mut terms: Delegation) -> Delegation {
        terms.format = DELEGATION_FORMAT.into();
        terms.signed_by = key.holder.clone();
        terms.key_id = key.id.clone();
        terms.signature = hex(&key.signing.sign(&terms.canonical()).to_bytes());
        terms
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    pub fn parse(text: &str) -> Result<Delegation, String> {
        let d: Delegation = json_object(text)?;
        if d.format != DELEGATION_FORMAT {
            return Err(format!("format {:?}, not {DELEGATION_FORMAT:?}", d.format));
        }
        Ok(d)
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
    /// The key's period, UTC (`valid_from = "2027-01-01T00:00:00Z"`).
    pub valid_from: Utc,
    pub valid_until: Utc,
    #[serde(default)]
    pub revoked: bool,
    /// A person's key that may sign standing delegations (within its own scope).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub may_delegate: bool,
    /// An automaton's key with no authority of its own: it decides only under a standing
    /// delegation a person signed for it, carried in each decision ([`Delegation`]).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub delegated: bool,
    /// A node's key: it seals what the node forwards to another node ([`seal`]) and has no
    /// authority at all.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub relay: bool,
    /// An engineer's key: it may sign changes of a live net ([`NetChange`]), and nothing
    /// else (no mission types, area or delegation: a role apart from operators').
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub net_changes: bool,
    /// `public`, decoded at its first use and kept: decoding a point costs a tenth of a
    /// signature check, paid by every check (`cargo bench -p authority --bench crypto`).
    #[serde(skip)]
    decoded: Decoded,
}

/// A public key's text and the point it decodes to, if it does. Not part of what a
/// registration is: two registrations are equal whatever either has decoded so far. Copies
/// of a registration share it (the gate works on copies of the registry's entries, and a
/// decoding kept by a copy alone was lost with it: every check decoded the key again).
#[derive(Clone, Default)]
struct Decoded(std::sync::Arc<std::sync::OnceLock<(String, Option<VerifyingKey>)>>);

impl PartialEq for Decoded {
    fn eq(&self, _: &Decoded) -> bool {
        true
    }
}

impl fmt::Debug for Decoded {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(if self.0.get().is_some() {
            "decoded"
        } else {
            "not yet decoded"
        })
    }
}

impl Registered {
    /// The ed25519 key its `public` names, if it names one. The kept decoding is used only
    /// while `public` is still the text it was decoded from (the field is public, and a key
    /// checked against a stale point would be a forgery's way in).
    fn verifying_key(&self) -> Option<VerifyingKey> {
        let decode = || unhex::<32>(&self.public).and_then(|b| VerifyingKey::from_bytes(&b).ok());
        match self
            .decoded
            .0
            .get_or_init(|| (self.public.clone(), decode()))
        {
            (text, key) if *text == self.public => *key,
            _ => decode(),
        }
    }
}

#[derive(Clone, Debug, Default, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Registry {
    #[serde(default, rename = "key")]
    pub keys: Vec<Registered>,
    /// Standing delegations withdrawn before their end, each as "KEY_ID/NONCE" (the person's
    /// key and the delegation's nonce): what the automaton signs under one is refused.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub revoked_delegations: Vec<String>,
    /// The input space every change of the net is verified over (the BLAKE3 of its text, as
    /// [`net_digest`] gives it): fixed by whoever keeps the registry, the deployment's trust
    /// root, never by the engineer who signs a change. Absent, no change of the net applies.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub change_space: Option<String>,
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
            if k.verifying_key().is_none() {
                problems.push(format!(
                    "{at}.public: not an ed25519 public key (64 hex digits)"
                ));
            }
            if r.keys[..i].iter().any(|o| o.id == k.id) {
                problems.push(format!("{at}.id: registered twice"));
            }
            // One key pair, one role: the same public key under a second id would let an
            // engineer's key decide, or an operator's change the net.
            if r.keys[..i]
                .iter()
                .any(|o| o.public.eq_ignore_ascii_case(&k.public))
            {
                problems.push(format!("{at}.public: registered twice (under another id)"));
            }
            if k.valid_until <= k.valid_from {
                problems.push(format!("{at}.valid_until: the period is empty"));
            }
            if k.delegated && (!k.mission_types.is_empty() || k.area.is_some() || k.may_delegate) {
                problems.push(format!(
                    "{at}.delegated: a delegated key has no authority of its own (no mission_types, area or may_delegate); its scope is its delegation's"
                ));
            }
            if k.relay
                && (!k.mission_types.is_empty()
                    || k.area.is_some()
                    || k.may_delegate
                    || k.delegated)
            {
                problems.push(format!(
                    "{at}.relay: a relay key (a node's) has no authority (no mission_types, area, may_delegate or delegated)"
                ));
            }
            if k.net_changes
                && (!k.mission_types.is_empty()
                    || k.area.is_some()
                    || k.may_delegate
                    || k.delegated
                    || k.relay)
            {
                problems.push(format!(
                    "{at}.net_changes: an engineer's key changes nets and decides nothing (no mission_types, area, may_delegate, delegated or relay)"
                ));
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
        at: Utc,
    },
    Expired {
        expires: Utc,
        now: Utc,
    },
    NotYetIssued {
        issued: Utc,
        now: Utc,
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
    /// A delegated key's decision without a valid standing delegation for it.
    NotDelegated {
        why: String,
    },
    /// A bound was reached (nonces remembered, denials per key, a denial's lifetime).
    Bound {
        bound: &'static str,
        limit: u64,
    },
    /// An approval issued before a denial of the same subject (the same evidence) that was
    /// admitted: the later decision stands.
    Superseded {
        denied_at: Utc,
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
            Rejection::NotDelegated { .. } => "not_delegated",
            Rejection::Bound { .. } => "bound_reached",
            Rejection::Superseded { .. } => "superseded",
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
            Rejection::KeyNotValid { at } => write!(f, "the key is not valid at {at}"),
            Rejection::Expired { expires, now } => write!(f, "expired at {expires} (now {now})"),
            Rejection::NotYetIssued { issued, now } => {
                write!(f, "issued in the future ({issued}, now {now})")
            }
            Rejection::SubjectMismatch { why } => write!(f, "not the signed subject: {why}"),
            Rejection::OutOfScope { why } => write!(f, "out of scope: {why}"),
            Rejection::Replayed { nonce } => write!(f, "replayed: nonce {nonce:?} was used before"),
            Rejection::NotDelegated { why } => write!(f, "not under a valid delegation: {why}"),
            Rejection::Bound { bound, limit } => write!(f, "bound {bound} = {limit} reached"),
            Rejection::Superseded { denied_at } => write!(
                f,
                "issued before a denial of the same subject, issued {denied_at}: the later decision stands"
            ),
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
/// The longest an approval may be valid (1 h): a decision is about a threat as it is now.
pub const APPROVAL_TTL_MAX_S: f64 = 3600.0;

/// Checks authorisations against the registry for one deployment, and remembers the nonces of
/// every authorisation whose signature verified, admitted or not.
#[derive(Clone, Debug, Default)]
pub struct Gate {
    pub registry: Registry,
    deployment: Deployment,
    /// (key id, nonce) → when its token expires (engine time). Scoped per key: a key can burn
    /// only its own nonces, never another person's.
    seen: BTreeMap<(String, String), Time>,
    /// The same by expiry, to forget them in order without a scan.
    seen_by_expiry: BTreeSet<(Time, (String, String))>,
    /// Key id → expiries of its live admitted denials.
    denials: BTreeMap<String, Vec<Time>>,
    /// Subject digest → the latest issue time of an admitted denial of it, until every
    /// approval issued before it has expired (its issue plus [`APPROVAL_TTL_MAX_S`]).
    denied: BTreeMap<String, Utc>,
    /// The evidence digest of every token that entered the net and has not expired (only a
    /// live token can be a subject or be bound into a new one), and the same by expiry, to
    /// forget them.
    evidence: HashMap<TokenId, [u8; 32]>,
    evidence_expiry: BTreeSet<(Time, TokenId)>,
    /// Standing delegations whose signature verified, each as the digest of the signer's
    /// public key, the signed form and the signature, the last [`DELEGATIONS_KEPT`] of them:
    /// an automaton decides every threat under the same delegation, and its signature check
    /// was one of the two on every decision. Only the signature is remembered; revocation,
    /// deployment and periods are checked at every decision.
    delegations_verified: std::collections::VecDeque<[u8; 32]>,
}

/// How many verified delegation signatures a gate remembers.
pub const DELEGATIONS_KEPT: usize = 64;

/// The fields of an authorisation token, read but not yet trusted.
struct Claim {
    grant: Grant,
    authorised_by: String,
    key_id: String,
    signature: [u8; 64],
    notes: Annotations,
}

/// The claim an authorisation token makes and the registered key whose signature it
/// carries, verified: the one signature check, which the gate and every audit go through.
/// Whose authority a decision is exercised under, and that the decision lies within it: the
/// key's own, or, for a delegated key, the delegating person's *and* the delegation's scope.
fn within_authority(
    k: &Registered,
    delegation: Option<&(Registered, Delegation)>,
    g: &Grant,
    subject: &Token,
    position_field: &str,
) -> Result<(), Rejection> {
    let Some((person, d)) = delegation else {
        return in_scope(
            &k.holder,
            &k.mission_types,
            k.area.as_ref(),
            g,
            subject,
            position_field,
        );
    };
    in_scope(
        &person.holder,
        &person.mission_types,
        person.area.as_ref(),
        g,
        subject,
        position_field,
    )?;
    in_scope(
        &format!("{}'s delegation {:?}", person.holder, d.nonce),
        &d.mission_types,
        d.area.as_ref(),
        g,
        subject,
        position_field,
    )
}

fn signed_by(registry: &Registry, token: &Token) -> Result<(Claim, Registered), Rejection> {
    let c = claim(token.payload())?;
    let k = registry
        .keys
        .iter()
        .find(|k| k.id == c.key_id)
        .ok_or_else(|| Rejection::UnknownKey {
            key_id: c.key_id.clone(),
        })?;
    let vk = k.verifying_key().ok_or_else(|| Rejection::UnknownKey {
        key_id: c.key_id.clone(),
    })?;
    vk.verify_strict(
        &canonical(
            token.head(),
            &c.grant,
            &c.authorised_by,
            &c.key_id,
            &c.notes,
        ),
        &Signature::from_bytes(&c.signature),
    )
    .map_err(|_| Rejection::BadSignature)?;
    Ok((c, k.clone()))
}

/// What an audit finds of one recorded authorisation's signature, against one registry.
#[derive(Clone, Debug, PartialEq)]
pub enum SignatureCheck {
    /// It verifies under key `key_id` (public key `public`, hex), registered to `holder`;
    /// `revoked` if the registry now says so (the signature still is that key's).
    Verifies {
        key_id: String,
        holder: String,
        public: String,
        revoked: bool,
    },
    /// It does not verify: the key is not in this registry, or the signature is not the
    /// registered key's over what the token says, or the token is not a signed decision.
    Fails { why: Rejection },
}

impl SignatureCheck {
    pub fn verifies(&self) -> bool {
        matches!(self, SignatureCheck::Verifies { .. })
    }
}

impl fmt::Display for SignatureCheck {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SignatureCheck::Verifies {
                key_id,
                holder,
                public,
                revoked,
            } => write!(
                f,
                "signature verifies: key {key_id} ({holder}, ed25519 {}…){}",
                public.get(..16).unwrap_or(public),
                if *revoked { ", revoked since" } else { "" }
            ),
            SignatureCheck::Fails { why } => write!(f, "signature does NOT verify: {why}"),
        }
    }
}

/// Checks the signature of the authorisation `token` against `registry` alone (no time, no
/// subject, no nonce: what an auditor re-checks on a record).
pub fn check_signature(registry: &Registry, token: &Token) -> SignatureCheck {
    match signed_by(registry, token) {
        Ok((_, k)) => SignatureCheck::Verifies {
            key_id: k.id,
            holder: k.holder,
            public: k.public,
            revoked: k.revoked,
        },
        Err(why) => SignatureCheck::Fails { why },
    }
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
            epoch: Utc(int("epoch_utc_us")?),
            target: s("target")?,
            reason: s("reason")?,
            issued: Utc(int("issued_utc_us")?),
            expires: Utc(int("expires_utc_us")?),
            nonce: s("nonce")?,
            delegation: match p.get("delegation") {
                None => None,
                Some(Value::Str(v)) => Some(v.to_string()),
                Some(_) => return Err(malformed("delegation")),
            },
        },
        authorised_by: s("authorised_by")?,
        key_id: s("key_id")?,
        signature: signature_hex(&s("signature")?).ok_or_else(|| malformed("signature"))?,
        notes: annotations(
            p.iter()
                .map(|(k, v)| (Arc::from(k), v.clone()))
                .collect::<Vec<_>>()
                .as_slice(),
        ),
    })
}

impl Gate {
    /// A gate for `deployment`: only authorisations signed for it (its id and its epoch) pass.
    pub fn new(registry: Registry, deployment: Deployment) -> Gate {
        Gate {
            registry,
            deployment,
            seen: BTreeMap::new(),
            seen_by_expiry: BTreeSet::new(),
            denials: BTreeMap::new(),
            denied: BTreeMap::new(),
            evidence: HashMap::new(),
            evidence_expiry: BTreeSet::new(),
            delegations_verified: std::collections::VecDeque::new(),
        }
    }

    /// Remembers the evidence digest of a token that entered the net, from its parents' (all
    /// live when it formed, so all remembered), and forgets those that have expired.
    fn witness(&mut self, now: Time, token: &Token) {
        while let Some(&(e, id)) = self.evidence_expiry.first() {
            if e >= now {
                break;
            }
            self.evidence_expiry.pop_first();
            self.evidence.remove(&id);
        }
        let d = link_digest(
            token,
            token
                .provenance()
                .iter()
                .map(|p| self.evidence.get(p).copied()),
        );
        self.evidence.insert(token.id(), d);
        self.evidence_expiry.insert((token.expiry(), token.id()));
    }

    /// The evidence digest of a live token the gate has seen enter its net, hex.
    pub fn evidence_of(&self, id: TokenId) -> Option<String> {
        self.evidence.get(&id).map(|d| hex(d))
    }

    pub fn deployment(&self) -> &Deployment {
        &self.deployment
    }

    /// Nonces remembered now (bounded by [`NONCES_MAX`]).
    pub fn nonces_remembered(&self) -> usize {
        self.seen.len()
    }

    /// Admits or refuses the authorisation `token` about `subject`, arriving at `now`; the
    /// subject's position is its payload field `position_field`. Once the signature verifies
    /// on the token as signed (time, lifetime, confidence, relevance) and its issue time has
    /// come, the nonce is remembered whatever the verdict: the same token is refused ever after.
    pub fn check(
        &mut self,
        now: Time,
        token: &Token,
        subject: &Token,
        position_field: &str,
    ) -> Result<(), Rejection> {
        let (c, k) = signed_by(&self.registry, token)?;
        let g = &c.grant;
        let (expires_here, now_utc) = self.as_signed(now, token, &c, &k)?;
        // From here on the verdict is about the signed token itself, as signed and in its
        // time: its nonce is spent whatever the verdict. A copy with its envelope altered
        // (time, lifetime, confidence, relevance, source), or sent before its issue, is
        // refused above without spending it (else anyone who saw the line could burn a
        // genuine decision before it arrived).
        self.remember(now, &c.key_id, &g.nonce, expires_here)?;
        if g.deployment != self.deployment.id || g.epoch != self.deployment.epoch {
            return Err(Rejection::OtherDeployment {
                signed_for: format!("{} (epoch {})", g.deployment, g.epoch),
                here: format!("{} (epoch {})", self.deployment.id, self.deployment.epoch),
            });
        }
        if !(k.valid_from..k.valid_until).contains(&now_utc) {
            return Err(Rejection::KeyNotValid { at: now_utc });
        }
        // Whose authority this is: the key's own, or, for a delegated key, the person's who
        // delegated to it, narrowed to the delegation's scope.
        let delegation = self.delegation_for(&k, g, now_utc)?;
        if now_utc >= g.expires {
            return Err(Rejection::Expired {
                expires: g.expires,
                now: now_utc,
            });
        }
        bound_to(g, subject, self.evidence.get(&subject.id()))?;
        within_authority(&k, delegation.as_ref(), g, subject, position_field)?;
        // A later denial stands: an approval of the same evidence issued before it (an old
        // approval replayed after the operator said no) is refused.
        let horizon = (APPROVAL_TTL_MAX_S * 1e6) as i64;
        self.denied
            .retain(|_, at| at.0.saturating_add(horizon) > now_utc.0);
        if let Some(at) = self.denied.get(&g.subject_digest) {
            if g.decision == "approve" && g.issued <= *at {
                return Err(Rejection::Superseded { denied_at: *at });
            }
        }
        match g.decision.as_str() {
            "approve" if (g.expires.0 - g.issued.0) as f64 / 1e6 > APPROVAL_TTL_MAX_S => {
                Err(Rejection::Bound {
                    bound: "approval_ttl_max_s",
                    limit: APPROVAL_TTL_MAX_S as u64,
                })
            }
            "approve" => Ok(()),
            "deny" => self.deny(now, &c.key_id, g, expires_here),
            _ => Err(Rejection::Malformed {
                field: "decision (approve or deny)".into(),
            }),
        }
    }

    /// The checks that spend nothing, so that a copy of a genuine decision with its envelope
    /// altered, or sent before its issue, cannot burn its nonce: the key is not revoked; the
    /// token says what was signed — its own time and lifetime (in this deployment's engine
    /// time), full confidence and full relevance (neither is signed, so a net must never read
    /// another value); it has been issued; and its claimed signer and its source (not signed
    /// either) are the key's holder. Returns the expiry in engine time and `now` in UTC.
    fn as_signed(
        &self,
        now: Time,
        token: &Token,
        c: &Claim,
        k: &Registered,
    ) -> Result<(Time, Utc), Rejection> {
        if k.revoked {
            return Err(Rejection::Revoked {
                key_id: c.key_id.clone(),
            });
        }
        let g = &c.grant;
        let expires_here = self.deployment.engine_time(g.expires);
        if token.t() != self.deployment.engine_time(g.issued) || token.expiry() != expires_here {
            return Err(Rejection::Malformed {
                field: "t/ttl (not as signed)".into(),
            });
        }
        if token.confidence() != 1.0 || token.head().topics().iter().any(|t| t.relevance != 1.0) {
            return Err(Rejection::Malformed {
                field: "confidence/relevance (a decision has 1, not as sent)".into(),
            });
        }
        let now_utc = self.deployment.utc(now);
        if g.issued > now_utc {
            return Err(Rejection::NotYetIssued {
                issued: g.issued,
                now: now_utc,
            });
        }
        for claimed in [c.authorised_by.as_str(), token.source()] {
            if claimed != k.holder.as_str() {
                return Err(Rejection::NotTheHolder {
                    holder: k.holder.clone(),
                    claimed: claimed.to_string(),
                });
            }
        }
        Ok((expires_here, now_utc))
    }

    /// For a delegated key's decision, the delegation it carries, checked: signed by a
    /// registered, unrevoked person's key that may delegate and is valid now, for this key,
    /// this deployment, and now. A key with authority of its own decides under none.
    fn delegation_for(
        &mut self,
        k: &Registered,
        g: &Grant,
        now: Utc,
    ) -> Result<Option<(Registered, Delegation)>, Rejection> {
        let not = |why: String| Err(Rejection::NotDelegated { why });
        let text = match (k.delegated, &g.delegation) {
            (false, None) => return Ok(None),
            (false, Some(_)) => {
                return not(format!(
                    "{} has authority of its own and decides under no delegation",
                    k.id
                ))
            }
            (true, None) => {
                return not(format!(
                    "{} is a delegated key and names no delegation",
                    k.id
                ))
            }
            (true, Some(t)) => t,
        };
        let d = match Delegation::parse(text) {
            Ok(d) => d,
            Err(e) => return not(format!("unreadable: {e}")),
        };
        if d.delegate != k.id {
            return not(format!("it delegates to {:?}, not {:?}", d.delegate, k.id));
        }
        let Some(person) = self
            .registry
            .keys
            .iter()
            .find(|p| p.id == d.key_id)
            .cloned()
        else {
            return not(format!("signed by unknown key {:?}", d.key_id));
        };
        if person.revoked {
            return not(format!("signed by revoked key {:?}", d.key_id));
        }
        let id = format!("{}/{}", d.key_id, d.nonce);
        if self.registry.revoked_delegations.contains(&id) {
            return not(format!("delegation {id:?} was revoked"));
        }
        if !person.may_delegate || person.delegated {
            return not(format!("{:?} may not delegate", d.key_id));
        }
        if d.signed_by != person.holder {
            return not(format!(
                "signed by {:?}, but the key is {:?}'s",
                d.signed_by, person.holder
            ));
        }
        if !self.delegation_signature_holds(&person, &d) {
            return not("its signature does not verify: forged or altered".into());
        }
        if d.deployment != self.deployment.id || d.epoch != self.deployment.epoch {
            return not(format!(
                "signed for deployment {:?} (epoch {}), this is {:?} (epoch {})",
                d.deployment, d.epoch, self.deployment.id, self.deployment.epoch
            ));
        }
        if !(d.valid_from..d.valid_until).contains(&now) {
            return not(format!(
                "valid {} to {}, now is {now}",
                d.valid_from, d.valid_until
            ));
        }
        if !(person.valid_from..person.valid_until).contains(&now) {
            return not(format!(
                "the delegator's key {:?} is not valid at {now}",
                d.key_id
            ));
        }
        Ok(Some((person, d)))
    }

    /// Whether `d`'s signature verifies under `person`'s key: checked once per (key, signed
    /// form, signature), then remembered (a different key, text or signature is a different
    /// entry, so nothing is ever taken on trust that was not verified as it stands).
    fn delegation_signature_holds(&mut self, person: &Registered, d: &Delegation) -> bool {
        let form = d.canonical();
        let mut h = blake3::Hasher::new();
        for part in [person.public.as_bytes(), &form, d.signature.as_bytes()] {
            h.update(&(part.len() as u64).to_le_bytes());
            h.update(part);
        }
        let entry: [u8; 32] = h.finalize().into();
        if self.delegations_verified.contains(&entry) {
            return true;
        }
        let sig = signature_hex(&d.signature).map(|b| Signature::from_bytes(&b));
        let verified = match (person.verifying_key(), sig) {
            (Some(vk), Some(sig)) => vk.verify_strict(&form, &sig).is_ok(),
            _ => false,
        };
        if verified {
            if self.delegations_verified.len() == DELEGATIONS_KEPT {
                self.delegations_verified.pop_front();
            }
            self.delegations_verified.push_back(entry);
        }
        verified
    }

    /// Remembers a nonce until its token expires; refuses one seen before, and any when the
    /// memory is full.
    fn remember(
        &mut self,
        now: Time,
        key_id: &str,
        nonce: &str,
        expires: Time,
    ) -> Result<(), Rejection> {
        while let Some((e, _)) = self.seen_by_expiry.first() {
            if *e > now {
                break;
            }
            if let Some((_, k)) = self.seen_by_expiry.pop_first() {
                self.seen.remove(&k);
            }
        }
        let entry = (key_id.to_string(), nonce.to_string());
        if self.seen.contains_key(&entry) {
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
        self.seen_by_expiry.insert((expires, entry.clone()));
        self.seen.insert(entry, expires);
        Ok(())
    }

    /// A denial: its lifetime is capped, and a key has at most [`DENIALS_PER_KEY_MAX`] live.
    fn deny(
        &mut self,
        now: Time,
        key_id: &str,
        g: &Grant,
        expires_here: Time,
    ) -> Result<(), Rejection> {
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
        live.push(expires_here);
        let at = self
            .denied
            .entry(g.subject_digest.clone())
            .or_insert(g.issued);
        *at = (*at).max(g.issued);
        Ok(())
    }
}

/// The subject the engine found must be the one signed for: same id, same digest, and the
/// same target as people name it.
fn bound_to(g: &Grant, subject: &Token, digest: Option<&[u8; 32]>) -> Result<(), Rejection> {
    if subject.id().0 != g.subject {
        return Err(Rejection::SubjectMismatch {
            why: format!("signed for #{}, found {}", g.subject, subject.id()),
        });
    }
    // A subject the gate has not seen enter is digested alone (its evidence unknown here).
    let digest = digest
        .copied()
        .unwrap_or_else(|| link_digest(subject, std::iter::empty()));
    if hex(&digest) != g.subject_digest {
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
    holder: &str,
    mission_types: &[String],
    area: Option<&Polygon>,
    g: &Grant,
    subject: &Token,
    position_field: &str,
) -> Result<(), Rejection> {
    if !mission_types.contains(&g.mission_type) {
        return Err(Rejection::OutOfScope {
            why: format!("{holder} may not decide on {:?}", g.mission_type),
        });
    }
    let Some(area) = area else {
        return Ok(());
    };
    let Some(Value::Pos(pos)) = subject.payload().get(position_field) else {
        return Err(Rejection::OutOfScope {
            why: format!(
                "{holder}'s area cannot be checked: the subject has no position `{position_field}`"
            ),
        });
    };
    if !area.contains(pos.e_m, pos.n_m) {
        return Err(Rejection::OutOfScope {
            why: format!(
                "the subject's evidence puts it at ({:.2}, {:.2}), outside {holder}'s area",
                pos.e_m, pos.n_m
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
    fn observe(&mut self, now: Time, token: &Arc<Token>) {
        self.witness(now, token);
    }
    fn clone_box(&self) -> Box<dyn tbcspn::Authority> {
        Box::new(self.clone())
    }
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }
}

#[cfg(test)]
mod tests {
    /// One key, one spelling: a sign or a short field is not hex (the hand-rolled reader
    /// this replaced took "+f" for 0x0f).
    #[test]
    fn hex_has_one_spelling() {
        assert_eq!(super::unhex::<2>("0f0a"), Some([0x0f, 0x0a]));
        assert_eq!(super::unhex::<2>("0F0A"), Some([0x0f, 0x0a]));
        for bad in ["+f0a", "0f+a", "f0a", "0f0a0", "0g0a", " f0a"] {
            assert_eq!(super::unhex::<2>(bad), None, "{bad:?}");
        }
    }

    /// The calendar is the `time` crate's: impossible dates, offsets, leap seconds and more
    /// than microseconds are refused; what is read prints back as it was written.
    #[test]
    fn utc_text_is_read_by_the_calendar_and_prints_back() {
        use super::Utc;
        for good in [
            "2027-03-14T09:00:00Z",
            "2028-02-29T23:59:59.5Z",
            "1970-01-01T00:00:00Z",
            "9999-12-31T23:59:59Z",
            "2026-12-24T01:02:03.000001Z",
        ] {
            let t = Utc::parse(good).unwrap_or_else(|e| panic!("{e}"));
            let back = t.to_string();
            let again = Utc::parse(&back).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(again, t, "{good} → {back}");
        }
        assert_eq!(
            Utc::parse("2028-02-29T23:59:59.5Z").map(|t| t.to_string()),
            Ok("2028-02-29T23:59:59.500000Z".into())
        );
        assert_eq!(Utc::END.to_string(), "9999-12-31T23:59:59Z");
        for bad in [
            "2027-02-31T09:00:00Z",
            "2027-02-29T09:00:00Z",
            "2027-03-14T09:00:00+01:00",
            "2027-03-14T09:00:00z",
            "2027-03-14T23:59:60Z",
            "2027-03-14T09:00:00.1234567Z",
            "1969-12-31T23:59:59Z",
            "27-03-14T09:00:00Z",
            "2027-03-14 09:00:00Z",
        ] {
            assert!(Utc::parse(bad).is_err(), "{bad}");
        }
    }
}
