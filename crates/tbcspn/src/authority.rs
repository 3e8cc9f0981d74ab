//! Authority places and the one way into them.
//!
//! A net declares some places *authority places* ([`AuthorityRole`] on a [`PlaceDef`]): the
//! places that hold a supervisor's decisions. A token may enter one from outside only when the
//! engine's installed [`Authority`] admits it, and only naming a *subject*: a live token, in one
//! of the place's declared subject places, that the decision is about. This module owns that
//! check; [`Engine`](crate::Engine) calls it from the one function every outside token goes
//! through (`mark`, `publish` and `inject` all do), and places an outside token only with the
//! [`Admitted`] witness that check returns. Tokens a firing produces are the net's own and are
//! not checked here.
//!
//! It must not verify signatures or know keys: that is an [`Authority`] implementation's job
//! (the `authority` crate's gate). Without one installed, authority places admit nothing.
//!
//! [`PlaceDef`]: crate::PlaceDef

use crate::token::{Token, TokenId};
use crate::{Time, Value};
use std::fmt;
use std::sync::Arc;

/// The payload field in which an authority token names its subject: the subject token's id.
pub const SUBJECT_FIELD: &str = "subject";

/// The payload field in which an authority token says what kind of decision it is (an
/// interception, the resolution of a conflict, ...).
pub const MISSION_TYPE_FIELD: &str = "mission_type";

/// What makes a place an authority place.
#[derive(Clone, Debug, PartialEq)]
pub struct AuthorityRole {
    /// The places an authority token's subject must be live in.
    pub subjects: Vec<Arc<str>>,
    /// The subject's payload field holding its position: scope (an area) is checked against
    /// it, never against anything the signer claims.
    pub position_field: Arc<str>,
    /// Per subject place, the kinds of decision ([`MISSION_TYPE_FIELD`]) the net takes about
    /// its tokens; a token of another kind about such a subject is refused before any
    /// authority is asked (an approval to resolve a conflict is no approval to intercept). A
    /// subject place not listed, or listed with none, takes any kind.
    pub decided_as: Vec<(Arc<str>, Vec<Arc<str>>)>,
}

/// What an [`Authority`] is asked about one token.
#[derive(Debug)]
pub struct Petition<'a> {
    pub now: Time,
    /// The authority place the token is for.
    pub place: &'a str,
    pub token: &'a Token,
    /// The live subject the token names, found by the engine in a declared subject place.
    pub subject: &'a Token,
    /// The subject's position field (as declared by the net).
    pub position_field: &'a str,
}

/// Why an authority token was refused, as recorded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Refusal {
    /// A short, stable name callers can branch on (`bad_signature`, `out_of_scope`, …).
    pub kind: &'static str,
    pub detail: String,
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.kind, self.detail)
    }
}

/// Decides which tokens may enter authority places.
///
/// Implementations must be deterministic (the same petitions in the same order get the same
/// answers: replay and verification depend on it) and must not do I/O. They must remember
/// what they need to refuse a replay (nonces) themselves, whatever the answer was.
pub trait Authority: fmt::Debug + Send + Sync {
    fn admit(&mut self, p: &Petition<'_>) -> Result<(), Refusal>;
    /// Every token that enters the net (an outside token once placed, each token a firing
    /// produces), in order, at `now`: what an implementation needs to recognise a subject's
    /// evidence later (a digest of its evidence tree, say). Anything it keeps it must bound.
    fn observe(&mut self, _now: Time, _token: &Arc<Token>) {}
    /// A copy with the same memory (the verifier branches engines by cloning them).
    fn clone_box(&self) -> Box<dyn Authority>;
    /// The implementation, for its owner to reach (to update a key registry, say); it must
    /// not be a way to admit anything but through [`Authority::admit`].
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any;
}

impl Clone for Box<dyn Authority> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// Proof that an outside token passed the authority check for the places it is going to.
/// Only [`gate`] makes one; the engine places outside tokens only with one.
///
/// A driver cannot bypass the check: the witness cannot be named, made or forged outside this
/// crate, and the functions that place a token are private. Each of these fails to compile
/// (the doctests below are the proof, run with the workspace's tests):
///
/// ```compile_fail
/// // The witness is not exported, so no driver can make one.
/// let _ = tbcspn::Admitted(());
/// ```
///
/// ```compile_fail
/// // The engine's placing functions are private: only `mark`/`publish`/`inject` reach them,
/// // and those go through the authority check.
/// fn bypass(e: &mut tbcspn::Engine, t: std::sync::Arc<tbcspn::Token>) {
///     e.place_token(tbcspn::PlaceIdx(0), &t);
/// }
/// ```
///
/// ```compile_fail
/// // Nor can a driver pass anything in the witness's place.
/// fn bypass<W>(e: &mut tbcspn::Engine, t: std::sync::Arc<tbcspn::Token>, w: &W) {
///     e.place_input(tbcspn::PlaceIdx(0), &t, w);
/// }
/// ```
#[derive(Debug)]
pub(crate) struct Admitted(());

/// A token carried across a change of net (`Engine::change_net`) keeps the admission it had:
/// into a place that is an authority place of the new net only if the place it held was one
/// of the old net too (the gate admitted it there, once: it is not asked again, or its nonce
/// would be refused as replayed); into any other place, as any token may.
pub(crate) fn carried(was_authority: bool, is_authority: bool) -> Option<Admitted> {
    (was_authority || !is_authority).then_some(Admitted(()))
}

/// The one check: `token` may go to `targets` (the places it would enter) if none of them is
/// an authority place, or if `authority` admits it for the first authority place among them,
/// naming a subject that `live` finds in one of that place's subject places.
pub(crate) fn gate(
    now: Time,
    token: &Token,
    targets: &[(Arc<str>, Option<&AuthorityRole>)],
    authority: Option<&mut Box<dyn Authority>>,
    live: &dyn Fn(&str, TokenId) -> Option<Arc<Token>>,
) -> Result<Admitted, (Arc<str>, Refusal)> {
    let Some((place, role)) = targets.iter().find_map(|(p, r)| r.map(|r| (p.clone(), r))) else {
        return Ok(Admitted(()));
    };
    let refuse = |kind, detail: String| Err((place.clone(), Refusal { kind, detail }));
    let Some(authority) = authority else {
        return refuse(
            "no_authority",
            "no authority is installed in this engine, so its authority places admit nothing"
                .into(),
        );
    };
    let id = match token.payload().get(SUBJECT_FIELD) {
        Some(Value::Int(i)) if *i > 0 => TokenId(*i as u64),
        _ => {
            return refuse(
                "no_subject",
                format!("an authority token must name its subject's token id in `{SUBJECT_FIELD}`"),
            )
        }
    };
    let Some((subject_place, subject)) = role
        .subjects
        .iter()
        .find_map(|s| live(s, id).map(|t| (s.clone(), t)))
    else {
        return refuse(
            "no_subject",
            format!(
                "its subject {id} is not live in {}",
                role.subjects
                    .iter()
                    .map(|s| &**s)
                    .collect::<Vec<_>>()
                    .join(" or ")
            ),
        );
    };
    let kinds = role
        .decided_as
        .iter()
        .find(|(p, _)| *p == subject_place)
        .map_or(&[][..], |(_, k)| k.as_slice());
    if !kinds.is_empty() {
        let kind = match token.payload().get(MISSION_TYPE_FIELD) {
            Some(Value::Str(k)) => Some(k.clone()),
            _ => None,
        };
        if !kind.as_ref().is_some_and(|k| kinds.contains(k)) {
            return refuse(
                "wrong_decision",
                format!(
                    "a {} decision is not one this net takes about {} {} in {subject_place} (it decides those as {})",
                    kind.as_deref().unwrap_or("(no kind)"),
                    subject.label(),
                    subject.id(),
                    kinds.iter().map(|k| &**k).collect::<Vec<_>>().join(" or ")
                ),
            );
        }
    }
    let petition = Petition {
        now,
        place: &place,
        token,
        subject: &subject,
        position_field: &role.position_field,
    };
    match authority.admit(&petition) {
        Ok(()) => Ok(Admitted(())),
        Err(r) => Err((place, r)),
    }
}
