//! The verifier's model of the gate: an authorisation in an input space stands for one that a
//! person validly signed for the subject they saw.
//!
//! The explorer checks coordination, not cryptography (the `authority` crate's gate is tested
//! on its own, attack by attack): an input bound for one of the net's authority places is
//! bound, as it arrives, to the first live token of that place's subject places (what a
//! supervisor would sign for), and [`ModelAuthority`] admits what names a live subject, which
//! the engine has already checked. With no live subject, the input names none and the engine
//! refuses it, as it would refuse a real one: nobody can sign for a threat that is not there.
//! It must not be installed in anything that runs missions; it lives here, in the pure
//! verifier, and the architecture test refuses any other implementation outside `authority`.

use netspec::NetSpec;
use std::sync::Arc;
use tbcspn::{Authority, Engine, Petition, Refusal, TokenDraft, Value, SUBJECT_FIELD};

/// Admits every authority token that names a live subject (the engine checks that).
#[derive(Clone, Copy, Debug, Default)]
pub struct ModelAuthority;

impl Authority for ModelAuthority {
    fn admit(&mut self, _: &Petition<'_>) -> Result<(), Refusal> {
        Ok(())
    }
    fn clone_box(&self) -> Box<dyn Authority> {
        Box::new(*self)
    }
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }
}

/// The subject places of the authority place `draft` is bound for, if it is bound for one.
fn subjects_for<'a>(spec: &'a NetSpec, draft: &TokenDraft) -> Option<&'a [String]> {
    spec.authority_for(draft.head.topics())
        .map(|a| a.subjects.as_slice())
}

/// The fields `draft` carries as it arrives: its own, and the subject an authority input is
/// signed for ([`signed_for`]).
pub fn fields_on_arrival<'a>(spec: &NetSpec, draft: &'a TokenDraft) -> Vec<&'a str> {
    let mut v: Vec<&str> = draft.payload.iter().map(|(k, _)| k).collect();
    if subjects_for(spec, draft).is_some() && !v.contains(&SUBJECT_FIELD) {
        v.push(SUBJECT_FIELD);
    }
    v
}

/// What field `field` of `draft` is as it arrives.
#[derive(Debug)]
pub enum OnArrival<'a> {
    /// The value the draft holds.
    Given(&'a Value),
    /// A value chosen then, of this kind: the subject an authority input is signed for (any
    /// live subject's id, whatever the draft wrote; [`bindings`]).
    Chosen(tbcspn::ValueKind),
}

/// [`OnArrival`] of `field` on `draft`, if the token it arrives as carries that field.
pub fn on_arrival<'a>(spec: &NetSpec, draft: &'a TokenDraft, field: &str) -> Option<OnArrival<'a>> {
    if field == SUBJECT_FIELD && subjects_for(spec, draft).is_some() {
        return Some(OnArrival::Chosen(tbcspn::ValueKind::Int));
    }
    draft.payload.get(field).map(OnArrival::Given)
}

/// `draft` as it arrives: an authority input is signed for the first live subject, unless it
/// names its subject already (a schedule written by the explorer names the one it chose).
pub fn bind(spec: &NetSpec, engine: &Engine, draft: TokenDraft) -> TokenDraft {
    if matches!(draft.payload.get(SUBJECT_FIELD), Some(Value::Int(_))) {
        return draft;
    }
    let first = subjects_for(spec, &draft).and_then(|subjects| {
        subjects
            .iter()
            .flat_map(|p| engine.tokens_in(p))
            .map(|t| t.id().0)
            .min()
    });
    match first {
        Some(s) => signed_for(draft, s),
        None => draft,
    }
}

/// Every way `draft` may arrive: an authority input signed for each live subject in turn
/// (a supervisor may sign for any threat they see), with its id; anything else, or an
/// authority input with no live subject (nobody can sign for what is not there), as it is.
pub fn bindings(
    spec: &NetSpec,
    engine: &Engine,
    draft: TokenDraft,
) -> Vec<(Option<u64>, TokenDraft)> {
    let Some(subjects) = subjects_for(spec, &draft) else {
        return vec![(None, draft)];
    };
    let mut ids: Vec<u64> = subjects
        .iter()
        .flat_map(|p| engine.tokens_in(p))
        .map(|t| t.id().0)
        .collect();
    ids.sort_unstable();
    ids.dedup();
    if ids.is_empty() {
        return vec![(None, draft)];
    }
    ids.into_iter()
        .map(|s| (Some(s), signed_for(draft.clone(), s)))
        .collect()
}

/// `draft` as the engine's door sees it, whatever subject is live then: an authority input
/// carries the subject it is signed for (one stands in here: its kind is what the door
/// reads), any other input is as written.
pub fn at_the_door(spec: &NetSpec, draft: &TokenDraft) -> TokenDraft {
    match subjects_for(spec, draft) {
        Some(_) => signed_for(draft.clone(), 1),
        None => draft.clone(),
    }
}

/// `draft` signed for the subject with id `subject`, as the engine's gate expects.
pub fn signed_for(draft: TokenDraft, subject: u64) -> TokenDraft {
    let mut fields: Vec<(Arc<str>, Value)> = draft
        .payload
        .iter()
        .filter(|(k, _)| *k != SUBJECT_FIELD)
        .map(|(k, v)| (Arc::from(k), v.clone()))
        .collect();
    fields.push((Arc::from(SUBJECT_FIELD), Value::Int(subject as i64)));
    TokenDraft {
        payload: tbcspn::Payload::new(fields),
        ..draft
    }
}
