//! Helpers shared by the engine's integration tests.

#![allow(dead_code)]

use tbcspn::*;

pub fn span(s: f64) -> Span {
    Span::from_secs_f64(s).expect("finite")
}

/// An output arc producing a payload-less `label` token with the given TTL.
pub fn out(
    label: &'static str,
    ttl_s: f64,
) -> impl Fn(&Binding<'_>) -> Result<Option<Produced>, EvalError> {
    let head = TokenHead::new(label, Vec::new(), "t");
    let ttl = span(ttl_s);
    move |_b: &Binding<'_>| {
        Ok(Some(Produced {
            head: head.clone(),
            confidence: 1.0,
            ttl,
            payload: Payload::default(),
        }))
    }
}
