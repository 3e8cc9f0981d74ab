//! A change of a live net as a signed request: an engineer's key (`net_changes = true` in the
//! registry, a role distinct from operators') signs the new net text, bound to the text it
//! replaces (its BLAKE3 digest), to one deployment, and to a nonce. The node checks it here
//! (who, when, where, what it replaces) before it compiles and verifies the new net.

use crate::{hex, signature_hex, Deployment, Key, Registry, Utc};
use ed25519_dalek::{Signature, Signer};
use serde::{Deserialize, Serialize};

const NET_CHANGE_FORMAT: &str = "guarded-swarms/net-change/v1";

#[derive(Clone, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct NetChange {
    pub format: String,
    pub deployment: String,
    pub epoch: Utc,
    /// The BLAKE3 digest (hex) of the net text this change replaces ([`net_digest`]).
    pub net_before: String,
    /// The whole new net text.
    pub net_after: String,
    /// The BLAKE3 digest (hex) of the input space the new net must be verified over: the
    /// engineer commits to it, so that whoever applies the change cannot pick a weaker one.
    pub space: String,
    pub reason: String,
    pub nonce: String,
    pub issued: Utc,
    /// The engineer who signed it (their key's holder) and their key.
    pub signed_by: String,
    pub key_id: String,
    pub signature: String,
}

/// The digest a change names the net it replaces by.
pub fn net_digest(text: &str) -> String {
    hex(blake3::hash(text.as_bytes()).as_bytes())
}

impl NetChange {
    fn canonical(&self) -> Vec<u8> {
        serde_json::json!([
            NET_CHANGE_FORMAT,
            self.deployment,
            self.epoch.0,
            self.net_before,
            self.net_after,
            self.space,
            self.reason,
            self.nonce,
            self.issued.0,
            self.signed_by,
            self.key_id
        ])
        .to_string()
        .into_bytes()
    }

    /// The request to replace `before` by `after` in `deployment`, verified over the input
    /// space `space` (its text), signed with `key`.
    #[allow(clippy::too_many_arguments)] // each is a field of what is signed
    pub fn sign(
        key: &Key,
        deployment: &Deployment,
        before: &str,
        after: &str,
        space: &str,
        reason: &str,
        nonce: &str,
        issued: Utc,
    ) -> NetChange {
        let mut c = NetChange {
            format: NET_CHANGE_FORMAT.into(),
            deployment: deployment.id.clone(),
            epoch: deployment.epoch,
            net_before: net_digest(before),
            net_after: after.into(),
            space: net_digest(space),
            reason: reason.into(),
            nonce: nonce.into(),
            issued,
            signed_by: key.holder.clone(),
            key_id: key.id.clone(),
            signature: String::new(),
        };
        c.signature = hex(&key.signing.sign(&c.canonical()).to_bytes());
        c
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    pub fn parse(text: &str) -> Result<NetChange, String> {
        let c: NetChange = crate::json_object(text)?;
        if c.format != NET_CHANGE_FORMAT {
            return Err(format!("format {:?}, not {NET_CHANGE_FORMAT:?}", c.format));
        }
        Ok(c)
    }
}

impl Registry {
    /// Whether `c` may change the net `current` of `deployment` at `at`: an engineer's key,
    /// valid and not revoked, its holder's signature over the request, for this deployment
    /// and this very net. The reason if not.
    pub fn admit_change(
        &self,
        c: &NetChange,
        deployment: &Deployment,
        current: &str,
        at: Utc,
    ) -> Result<(), String> {
        let key = self
            .keys
            .iter()
            .find(|k| k.id == c.key_id)
            .ok_or_else(|| format!("key {:?} is not in the registry", c.key_id))?;
        if key.revoked {
            return Err(format!("key {:?} is revoked", key.id));
        }
        if at < key.valid_from || at >= key.valid_until {
            return Err(format!("key {:?} is not valid at {at}", key.id));
        }
        if c.issued < key.valid_from || c.issued >= key.valid_until || c.issued > at {
            return Err(format!(
                "issued at {}: outside its key's period, or after now ({at})",
                c.issued
            ));
        }
        if c.nonce.trim().is_empty() {
            return Err("its nonce is empty".into());
        }
        // What a reviewer reads of a change (`gswarm net diff`) must be what was signed: an
        // outside review's reason moved the cursor and rewrote the "signed by" line.
        for (what, text) in [
            ("reason", &c.reason),
            ("nonce", &c.nonce),
            ("signer", &c.signed_by),
        ] {
            if tbcspn::has_unprintable(text) {
                return Err(format!(
                    "its {what} holds a control or invisible character: what a reviewer reads \
                     must be what was signed"
                ));
            }
        }
        if !key.net_changes {
            return Err(format!(
                "key {:?} ({}) may not change the net: only an engineer's key (net_changes = true) may",
                key.id, key.holder
            ));
        }
        if c.signed_by != key.holder {
            return Err(format!(
                "signed by {:?}, but the key is {:?}'s",
                c.signed_by, key.holder
            ));
        }
        // One spelling of a signature: lowercase hex, as `sign` writes it.
        let sig = signature_hex(&c.signature)
            .filter(|_| !c.signature.bytes().any(|b| b.is_ascii_uppercase()))
            .map(|b| Signature::from_bytes(&b));
        let verified = match (key.verifying_key(), sig) {
            (Some(vk), Some(sig)) => vk.verify_strict(&c.canonical(), &sig).is_ok(),
            _ => false,
        };
        if !verified {
            return Err("its signature does not verify: forged or altered".into());
        }
        if c.deployment != deployment.id || c.epoch != deployment.epoch {
            return Err(format!(
                "signed for deployment {:?} (epoch {}), this is {:?} (epoch {})",
                c.deployment, c.epoch, deployment.id, deployment.epoch
            ));
        }
        if c.net_before != net_digest(current) {
            return Err("written against another version of the net than the one running".into());
        }
        match &self.change_space {
            None => Err(
                "the registry fixes no input space for changes of the net (`change_space`): none applies"
                    .into(),
            ),
            Some(space) if *space != c.space => Err(format!(
                "verified over the input space {}, but the registry fixes {space} for changes of the net",
                c.space
            )),
            Some(_) => Ok(()),
        }
    }
}
