//! Tokens: immutable, typed facts in the communication space.
//!
//! One struct serves the paper's ObsToken, InterpToken, MissionToken, authorisation and task
//! tokens: they differ by label, topic and payload, not by Rust type, because nets are data.
//! A token is built once (by the engine, from a [`TokenDraft`] or a firing) and then only
//! shared behind an `Arc`; nothing can change it afterwards.

use crate::time::{Span, Time};
use crate::value::{Position, Value};
use serde::Serialize;
use smallvec::SmallVec;
use std::fmt;
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};
use std::sync::Arc;

/// Ids of the tokens a token was made from: inline up to four, which covers every
/// transition of the shipped nets without a heap allocation.
pub type Provenance = SmallVec<[TokenId; 4]>;

/// A token's identity, unique within one engine run and assigned in arrival order, so that
/// the same inputs always give the same ids.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(transparent)]
pub struct TokenId(pub u64);

impl fmt::Display for TokenId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "#{}", self.0)
    }
}

/// Payload fields, sorted by name so that look-ups are a binary search and the serialised
/// form is canonical.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Payload(Vec<(Arc<str>, Value)>);

impl Payload {
    /// Builds a payload; a later duplicate name replaces an earlier one.
    pub fn new(mut fields: Vec<(Arc<str>, Value)>) -> Payload {
        // Producers usually hand fields over already sorted (a net's output arcs do).
        if fields.windows(2).all(|w| w[0].0 < w[1].0) {
            return Payload(fields);
        }
        fields.sort_by(|a, b| a.0.cmp(&b.0));
        fields.dedup_by(|later, earlier| {
            if later.0 == earlier.0 {
                std::mem::swap(later, earlier);
                true
            } else {
                false
            }
        });
        Payload(fields)
    }
    /// A payload from fields already sorted by name without duplicates (a net's outputs,
    /// sorted once when the net is compiled): skips [`Payload::new`]'s check, which costs a
    /// string comparison per field. Checked in debug builds; unsorted fields here would make
    /// look-ups miss, never anything unsafe.
    pub fn from_sorted(fields: Vec<(Arc<str>, Value)>) -> Payload {
        debug_assert!(fields.windows(2).all(|w| w[0].0 < w[1].0));
        Payload(fields)
    }
    pub fn get(&self, name: &str) -> Option<&Value> {
        self.position(name).map(|i| &self.0[i].1)
    }
    fn position(&self, name: &str) -> Option<usize> {
        // Payloads are small: a scan that compares lengths, then words, beats a binary search
        // whose every step is a string comparison.
        if self.0.len() <= 8 {
            return self.0.iter().position(|(k, _)| same_text(k, name));
        }
        self.0.binary_search_by(|(k, _)| (**k).cmp(name)).ok()
    }
    pub fn iter(&self) -> impl Iterator<Item = (&str, &Value)> {
        self.0.iter().map(|(k, v)| (&**k, v))
    }
    pub fn len(&self) -> usize {
        self.0.len()
    }
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// A payload field name prepared for look-ups repeated over many tokens: a place's schema
/// field, or a field a guard reads.
///
/// Tokens of one kind carry their fields in the same order, so the field is almost always at
/// the index where it was last found; it is tried there first (a pointer comparison when the
/// token's name and this one are the same allocation, as a net's own names are), and only a
/// miss scans the payload. The index is a hint, never a result: a wrong one costs a scan.
#[derive(Debug)]
pub struct FieldName {
    name: Arc<str>,
    // Atomic so that one net can serve engines on several threads; relaxed, because any
    // value is correct.
    hint: AtomicU32,
}

impl Clone for FieldName {
    fn clone(&self) -> FieldName {
        FieldName {
            name: self.name.clone(),
            hint: AtomicU32::new(self.hint.load(Relaxed)),
        }
    }
}

impl PartialEq for FieldName {
    fn eq(&self, other: &FieldName) -> bool {
        self.name == other.name
    }
}

impl FieldName {
    pub fn new(name: Arc<str>) -> FieldName {
        FieldName {
            name,
            hint: AtomicU32::new(0),
        }
    }
    pub fn name(&self) -> &Arc<str> {
        &self.name
    }
    /// The field's value in `payload`, if it has the field.
    #[inline]
    pub fn get<'p>(&self, payload: &'p Payload) -> Option<&'p Value> {
        let fields = &payload.0;
        let at = self.hint.load(Relaxed) as usize;
        if let Some((k, v)) = fields.get(at) {
            if Arc::ptr_eq(k, &self.name) || same_text(k, &self.name) {
                return Some(v);
            }
        }
        self.find(payload)
    }
    /// The scan behind a wrong hint, kept out of line so that the hinted path inlines.
    #[cold]
    #[inline(never)]
    fn find<'p>(&self, payload: &'p Payload) -> Option<&'p Value> {
        let at = payload.position(&self.name)?;
        self.hint.store(at as u32, Relaxed);
        Some(&payload.0[at].1)
    }
}

/// Whether two short strings (field names, labels, enumerated payload values such as
/// `"small_uav"`) are equal: two overlapping word loads per side compare up to 16 bytes
/// without a call to `memcmp`, which costs more than the comparison itself.
#[inline(always)]
pub fn same_text(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    let n = a.len();
    if n != b.len() {
        return false;
    }
    let w8 = |s: &[u8], at: usize| -> u64 {
        let mut w = [0u8; 8];
        w.copy_from_slice(&s[at..at + 8]);
        u64::from_ne_bytes(w)
    };
    let w4 = |s: &[u8], at: usize| -> u32 {
        let mut w = [0u8; 4];
        w.copy_from_slice(&s[at..at + 4]);
        u32::from_ne_bytes(w)
    };
    match n {
        0 => true,
        1..=3 => a == b,
        4..=7 => (w4(a, 0) ^ w4(b, 0)) | (w4(a, n - 4) ^ w4(b, n - 4)) == 0,
        8..=16 => (w8(a, 0) ^ w8(b, 0)) | (w8(a, n - 8) ^ w8(b, n - 8)) == 0,
        _ => a == b,
    }
}

impl Serialize for Payload {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(&**k, v)?;
        }
        m.end()
    }
}

/// A topic a token is published on, with its TB-CSPN relevance weight in [0, 1].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Topic {
    pub name: Arc<str>,
    pub relevance: f64,
}

impl Topic {
    /// A topic with relevance 1.
    pub fn new(name: &str) -> Topic {
        Topic {
            name: Arc::from(name),
            relevance: 1.0,
        }
    }
}

/// What a source repeats on every token it makes — label, topics, source — kept once and
/// shared, so that making a token copies one pointer instead of three. Its check (a label,
/// relevances in [0, 1], nothing unprintable) is made once, when it is made, and kept beside
/// it: a source's thousandth token costs no second look at the same text. Its fields are read
/// through accessors, so that nothing can change what was checked.
#[derive(Debug, PartialEq, Serialize)]
pub struct TokenHead {
    label: Arc<str>,
    topics: Vec<Topic>,
    source: Arc<str>,
    /// The verdict of [`TokenHead::fault_of`] on the fields above, made in [`TokenHead::new`],
    /// the one way to make a head.
    #[serde(skip)]
    fault: Option<DraftProblem>,
}

impl TokenHead {
    pub fn new(label: &str, topics: Vec<Topic>, source: &str) -> Arc<TokenHead> {
        let fault = TokenHead::fault_of(label, &topics, source);
        Arc::new(TokenHead {
            label: Arc::from(label),
            topics,
            source: Arc::from(source),
            fault,
        })
    }
    /// The semantic type, e.g. `PossibleUAV`.
    pub fn label(&self) -> &str {
        &self.label
    }
    pub fn label_arc(&self) -> &Arc<str> {
        &self.label
    }
    pub fn topics(&self) -> &[Topic] {
        &self.topics
    }
    pub fn source(&self) -> &str {
        &self.source
    }
    /// Why a token with this head may not enter the net, whatever its payload; `None` when
    /// it may.
    pub fn fault(&self) -> Option<&DraftProblem> {
        self.fault.as_ref()
    }

    fn fault_of(label: &str, topics: &[Topic], source: &str) -> Option<DraftProblem> {
        if label.is_empty() {
            return Some(DraftProblem::EmptyLabel);
        }
        if let Some(t) = topics.iter().find(|t| !(0.0..=1.0).contains(&t.relevance)) {
            return Some(DraftProblem::RelevanceOutOfRange {
                topic: t.name.to_string(),
            });
        }
        let at = |field: &str| {
            Some(DraftProblem::ControlCharacter {
                field: field.into(),
            })
        };
        let long = |field: &str| {
            Some(DraftProblem::TextTooLong {
                field: field.into(),
            })
        };
        if label.len() > TEXT_MAX {
            return long("the label");
        }
        if source.len() > TEXT_MAX {
            return long("the source");
        }
        if topics.iter().any(|t| t.name.len() > TEXT_MAX) {
            return long("a topic");
        }
        if has_unprintable(label) {
            return at("the label");
        }
        if has_unprintable(source) {
            return at("the source");
        }
        if topics.iter().any(|t| has_unprintable(&t.name)) {
            return at("a topic");
        }
        None
    }
}

/// A token. Fields are read through accessors; there is no way to mutate one.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Token {
    id: TokenId,
    #[serde(flatten)]
    head: Arc<TokenHead>,
    confidence: f64,
    t: Time,
    ttl: Span,
    payload: Payload,
    provenance: Provenance,
}

impl Token {
    pub fn id(&self) -> TokenId {
        self.id
    }
    /// The semantic type, e.g. `PossibleUAV`.
    pub fn label(&self) -> &str {
        &self.head.label
    }
    pub fn label_arc(&self) -> &Arc<str> {
        &self.head.label
    }
    pub fn topics(&self) -> &[Topic] {
        &self.head.topics
    }
    /// The sensor, consultant, supervisor or transition the token came from.
    pub fn source(&self) -> &str {
        &self.head.source
    }
    pub fn head(&self) -> &Arc<TokenHead> {
        &self.head
    }
    pub fn confidence(&self) -> f64 {
        self.confidence
    }
    pub(crate) fn produced(
        id: TokenId,
        p: crate::net::Produced,
        t: Time,
        provenance: Provenance,
    ) -> Token {
        Token {
            id,
            head: p.head,
            confidence: p.confidence,
            t,
            ttl: p.ttl,
            payload: p.payload,
            provenance,
        }
    }
    /// Creation time: sensor time for observations, firing time for produced tokens.
    pub fn t(&self) -> Time {
        self.t
    }
    pub fn ttl(&self) -> Span {
        self.ttl
    }
    /// The instant the token stops counting: `t + ttl`. At exactly this instant it is gone.
    pub fn expiry(&self) -> Time {
        self.t.plus(self.ttl)
    }
    pub fn payload(&self) -> &Payload {
        &self.payload
    }
    /// The ids of the tokens this one was produced from (empty for inputs).
    pub fn provenance(&self) -> &[TokenId] {
        &self.provenance
    }
    pub fn is_alive_at(&self, now: Time) -> bool {
        now < self.expiry()
    }
}

/// What a caller (a bridge, a consultant, a supervisor, a test) submits; the engine checks it
/// and turns it into a [`Token`] with an id.
#[derive(Clone, Debug, PartialEq)]
pub struct TokenDraft {
    /// Label, topics and source; a bridge reuses one head for all tokens of one kind.
    pub head: Arc<TokenHead>,
    pub confidence: f64,
    pub t: Time,
    pub ttl: Span,
    pub payload: Payload,
}

/// Why a draft cannot become a token.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "problem")]
pub enum DraftProblem {
    ConfidenceOutOfRange {
        confidence: f64,
    },
    NonPositiveTtl,
    EmptyLabel,
    RelevanceOutOfRange {
        topic: String,
    },
    /// A control or invisible character ([`is_unprintable`]) in a label, source, topic, field
    /// name or string value: printed in a timeline or an explanation, it could forge lines.
    ControlCharacter {
        field: String,
    },
    /// A number that is not finite, or a position [`Position::is_plausible`] refuses, in
    /// payload field `field` (at any depth).
    NumberOutOfRange {
        field: String,
    },
    /// Text from outside longer than [`TEXT_MAX`] bytes in `field` (a label, source, topic,
    /// field name or string value, at any depth): no report needs it, and a 200,000-byte
    /// track id became a 400 KB event on every TAK client (an outside review).
    TextTooLong {
        field: String,
    },
    /// A label the net's own transitions alone produce (a mission, task or vehicle command):
    /// from outside it would reach the vehicles past every decision.
    InternalLabel {
        label: String,
    },
}

impl fmt::Display for DraftProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DraftProblem::ConfidenceOutOfRange { confidence } => {
                write!(f, "confidence {confidence} is outside [0, 1]")
            }
            DraftProblem::NonPositiveTtl => write!(f, "ttl must be greater than zero"),
            DraftProblem::EmptyLabel => write!(f, "label is empty"),
            DraftProblem::RelevanceOutOfRange { topic } => {
                write!(f, "relevance of topic {topic:?} is outside [0, 1]")
            }
            DraftProblem::ControlCharacter { field } => {
                write!(f, "{field} holds a control or invisible character")
            }
            DraftProblem::NumberOutOfRange { field } => write!(
                f,
                "payload field {field:?} holds a number that is not finite, or {}",
                Position::plausible_rule()
            ),
            DraftProblem::TextTooLong { field } => {
                write!(f, "{field} is longer than {TEXT_MAX} bytes")
            }
            DraftProblem::InternalLabel { label } => write!(
                f,
                "label {label:?} is the net's own (a mission, task or command): it never comes from outside"
            ),
        }
    }
}

/// `s` as it may be printed: every character [`is_unprintable`] refuses written as its
/// escape (`\u{202e}`), newlines kept where `keep_newlines` (multi-line text such as a diff);
/// borrowed when there is nothing to escape. The one rule every printer of text from
/// outside or from a file uses (timelines, explanations, net diagnostics, drawings, diffs).
pub fn escape_unprintable(s: &str, keep_newlines: bool) -> std::borrow::Cow<'_, str> {
    if !has_unprintable(s) {
        return std::borrow::Cow::Borrowed(s);
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        if is_unprintable(c) && !(keep_newlines && c == '\n') {
            out.extend(c.escape_unicode());
        } else {
            out.push(c);
        }
    }
    std::borrow::Cow::Owned(out)
}

/// The longest text a token from outside may carry in one place (a label, a source, a
/// topic, a field name, a string value), in bytes.
pub const TEXT_MAX: usize = 4096;

/// Whether `c` must not appear in text from outside: a control character (a newline, an
/// escape), a line or paragraph separator, an interlinear annotation mark, or one of
/// Unicode's default-ignorable code points, which render as nothing (zero-width spaces and
/// joiners, bidi marks, overrides and isolates, the byte-order mark, variation selectors,
/// Hangul fillers, tags, …): printed, any of them could forge a line, reverse a name or make
/// two names look alike. (An emoji written with a variation selector or a joiner is refused
/// with them: no label, source or value of a sensor report needs one.)
pub fn is_unprintable(c: char) -> bool {
    c.is_control()
        || matches!(
            c,
            '\u{2028}' | '\u{2029}' | '\u{FFF9}'..='\u{FFFB}'
                // Default_Ignorable_Code_Point (Unicode 15, DerivedCoreProperties.txt).
                | '\u{00AD}'
                | '\u{034F}'
                | '\u{061C}'
                | '\u{115F}'..='\u{1160}'
                | '\u{17B4}'..='\u{17B5}'
                | '\u{180B}'..='\u{180F}'
                | '\u{200B}'..='\u{200F}'
                | '\u{202A}'..='\u{202E}'
                | '\u{2060}'..='\u{206F}'
                | '\u{3164}'
                | '\u{FE00}'..='\u{FE0F}'
                | '\u{FEFF}'
                | '\u{FFA0}'
                | '\u{FFF0}'..='\u{FFF8}'
                | '\u{1BCA0}'..='\u{1BCA3}'
                | '\u{1D173}'..='\u{1D17A}'
                | '\u{E0000}'..='\u{E0FFF}'
        )
}

/// Whether `s` holds a character [`is_unprintable`] refuses. Every name and value of every
/// input token is checked, and nearly all are ASCII: they are read eight bytes at a time
/// (the only unprintable ASCII is C0 and DEL), and only a string holding a flagged byte is
/// decoded char by char (measured: the char-by-char check was a sixth of the coastal net's
/// instructions per observation).
pub fn has_unprintable(s: &str) -> bool {
    // Eight bytes at a time, flagging C0, DEL and every non-ASCII byte; only a string with a
    // flagged byte is decoded and checked by the rule itself. (Names are short: a byte loop
    // over them was most of the check's cost.)
    const ONES: u64 = u64::from_le_bytes([0x01; 8]);
    const HIGH: u64 = u64::from_le_bytes([0x80; 8]);
    let flagged = |x: u64| {
        // A byte below 0x20 (exact for "any", as the classic has-less test is), a byte
        // with its high bit set, a byte equal to 0x7f.
        let below = x.wrapping_sub(ONES * 0x20) & !x & HIGH;
        let del = x ^ (ONES * 0x7f);
        let is_del = del.wrapping_sub(ONES) & !del & HIGH;
        (below | (x & HIGH) | is_del) != 0
    };
    let mut chunks = s.as_bytes().chunks_exact(8);
    let mut any = chunks.any(|c| {
        let mut w = [0u8; 8];
        w.copy_from_slice(c);
        flagged(u64::from_le_bytes(w))
    });
    if !any {
        // The tail, padded with a printable byte.
        let mut w = [b'A'; 8];
        let r = chunks.remainder();
        w[..r.len()].copy_from_slice(r);
        any = flagged(u64::from_le_bytes(w));
    }
    any && s.chars().any(is_unprintable)
}

/// What makes a payload value unfit to enter the net, at any depth.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ValueFault {
    /// A string holding a character [`is_unprintable`] refuses.
    Unprintable,
    /// A number that is not finite, or a position [`Position::is_plausible`] refuses: nothing a
    /// guard, a worker or the picture can compute with (an outsider's 1e308 reached the TAK
    /// feed as `speed="inf"`).
    Number,
    /// A string or map key longer than [`TEXT_MAX`] bytes.
    TooLong,
}

/// The first fault of a value, depth-first.
#[inline]
pub fn value_fault(v: &Value) -> Option<ValueFault> {
    fault(v, true)
}

/// Whether a value holds a number [`ValueFault::Number`] names, at any depth: the check of
/// what a firing produces, whose strings come from checked inputs and the net's own text
/// (not read again: that was most of the check's cost on the coastal net).
pub(crate) fn holds_bad_number(v: &Value) -> bool {
    fault(v, false).is_some()
}

/// The first fault of a value, strings included or not (inlined: nearly every value is a
/// leaf, and the call cost more than its check).
#[inline(always)]
fn fault(v: &Value, strings: bool) -> Option<ValueFault> {
    match v {
        Value::Str(s) => strings.then(|| text_fault(s)).flatten(),
        Value::Float(f) => (!f.is_finite()).then_some(ValueFault::Number),
        Value::Pos(p) => (!p.is_plausible()).then_some(ValueFault::Number),
        Value::List(_) | Value::Map(_) => nested_fault(v, strings),
        Value::Null | Value::Bool(_) | Value::Int(_) => None,
    }
}

/// What is wrong with a string from outside, if anything: too long, or a character no
/// text may hold.
#[inline(always)]
fn text_fault(s: &str) -> Option<ValueFault> {
    if s.len() > TEXT_MAX {
        Some(ValueFault::TooLong)
    } else if has_unprintable(s) {
        Some(ValueFault::Unprintable)
    } else {
        None
    }
}

/// [`fault`] of a list or a map: depth-first with an explicit stack, so that a deeply
/// nested input cannot overflow the call stack.
fn nested_fault(v: &Value, strings: bool) -> Option<ValueFault> {
    let mut stack = vec![v];
    while let Some(v) = stack.pop() {
        match v {
            Value::List(l) => stack.extend(l.iter()),
            Value::Map(m) => {
                if let Some(f) = m
                    .keys()
                    .find_map(|k| strings.then(|| text_fault(k)).flatten())
                {
                    return Some(f);
                }
                stack.extend(m.values());
            }
            leaf => {
                if let Some(f) = fault(leaf, strings) {
                    return Some(f);
                }
            }
        }
    }
    None
}

impl TokenDraft {
    pub fn check(&self) -> Result<(), DraftProblem> {
        if !(0.0..=1.0).contains(&self.confidence) {
            return Err(DraftProblem::ConfidenceOutOfRange {
                confidence: self.confidence,
            });
        }
        if self.ttl.0 <= 0 {
            return Err(DraftProblem::NonPositiveTtl);
        }
        if let Some(problem) = self.head.fault() {
            return Err(problem.clone());
        }
        let at = |field: &str| {
            Err(DraftProblem::ControlCharacter {
                field: field.into(),
            })
        };
        for (name, v) in self.payload.iter() {
            if has_unprintable(name) {
                return at("a payload field name");
            }
            if name.len() > TEXT_MAX {
                return Err(DraftProblem::TextTooLong {
                    field: "a payload field name".into(),
                });
            }
            match value_fault(v) {
                Some(ValueFault::Unprintable) => return at(&format!("payload field {name:?}")),
                Some(ValueFault::TooLong) => {
                    return Err(DraftProblem::TextTooLong {
                        field: format!("payload field {name:?}"),
                    })
                }
                Some(ValueFault::Number) => {
                    return Err(DraftProblem::NumberOutOfRange {
                        field: name.to_string(),
                    })
                }
                None => {}
            }
        }
        Ok(())
    }

    pub(crate) fn into_token(self, id: TokenId, provenance: Provenance) -> Token {
        Token {
            id,
            head: self.head,
            confidence: self.confidence,
            t: self.t,
            ttl: self.ttl,
            payload: self.payload,
            provenance,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn payload(fields: &[(&str, i64)]) -> Payload {
        Payload::new(
            fields
                .iter()
                .map(|(k, v)| (Arc::from(*k), Value::Int(*v)))
                .collect(),
        )
    }

    #[test]
    fn a_field_name_finds_its_field_whatever_the_hint_says() {
        let name = FieldName::new(Arc::from("speed"));
        let a = payload(&[("alt", 1), ("speed", 2)]);
        let b = payload(&[("speed", 3), ("track", 4), ("zone", 5)]);
        let c = payload(&[("alt", 6), ("track", 7)]);
        // Alternating layouts move the hint back and forth; every answer stays right.
        for _ in 0..3 {
            assert_eq!(name.get(&a), Some(&Value::Int(2)));
            assert_eq!(name.get(&b), Some(&Value::Int(3)));
            assert_eq!(name.get(&c), None);
        }
        // Names of 4 to 16 bytes are compared by words: every byte still counts.
        for (x, y) in [
            ("altitude", "altitude"),
            ("altitude", "altitudf"),
            ("altitude_m", "altitude_n"),
            ("altitude_m", "bltitude_m"),
            ("a_sixteen_byte_k", "a_sixteen_byte_k"),
            ("a_sixteen_byte_k", "a_sixteen_bytE_k"),
            ("short", "shorT"),
            ("short", "short"),
            ("pos", "pos"),
            ("pos", "poz"),
            ("band", "bend"),
            ("band", "band"),
            ("", ""),
            ("seventeen_bytes_x", "seventeen_bytes_y"),
        ] {
            assert_eq!(same_text(x, y), x == y, "{x} / {y}");
        }
        // A same-length name at the hinted index is not taken for it.
        let d = payload(&[("alt", 8), ("speex", 9)]);
        assert_eq!(name.get(&a), Some(&Value::Int(2)));
        assert_eq!(name.get(&d), None);
        // A shared allocation is found by pointer, a copy by content.
        let shared: Arc<str> = Arc::from("speed");
        let e = Payload::new(vec![(shared.clone(), Value::Int(10))]);
        assert_eq!(FieldName::new(shared).get(&e), Some(&Value::Int(10)));
    }
}
