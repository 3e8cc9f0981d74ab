//! The input-event format: one JSON object per line, each an instant and optionally a token
//! published at it. Blank lines and lines starting with `#` are skipped.
//!
//! ```text
//! {"at": 10.0, "token": {"label": "RadarTrack", "topics": ["sensor/radar"],
//!   "source": "radar-1", "confidence": 0.8, "t": 9.9, "ttl_s": 20,
//!   "payload": {"altitude_m": 120, "pos": {"$pos": [900, 2400, 120]}}}}
//! {"at": 60.0}
//! ```
//! `t` defaults to `at` (sensor time and arrival time are kept apart when they differ);
//! `topics` entries are names or `{"topic": ..., "relevance": ...}`. A malformed line is an
//! [`InputLineError`] with its line number; the lines around it are still read.

use serde::Deserialize;
use std::collections::HashMap;
use std::sync::Arc;
use tbcspn::{Payload, Span, Time, TokenDraft, TokenHead, Topic, Value};

#[derive(Clone, Debug, PartialEq)]
pub struct InputEvent {
    /// 1-based line in the file.
    pub line: usize,
    pub at: Time,
    pub token: Option<TokenDraft>,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct InputLineError {
    pub line: usize,
    pub message: String,
}

impl std::fmt::Display for InputLineError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "line {}: {}", self.line, self.message)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Line {
    at: f64,
    #[serde(default)]
    token: Option<Object<RawToken>>,
}

/// A struct read from a JSON object only. Serde also reads a struct from an array of its
/// fields in order, so one input line had two spellings (found by outside testing: an
/// authorisation line written `[at, [label, topics, …]]` was admitted as the object one).
struct Object<T>(T);

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Object<T> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Object<T>, D::Error> {
        struct Fields<T>(std::marker::PhantomData<T>);
        impl<'de, T: Deserialize<'de>> serde::de::Visitor<'de> for Fields<T> {
            type Value = T;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a JSON object")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<T, A::Error> {
                T::deserialize(serde::de::value::MapAccessDeserializer::new(map))
            }
        }
        d.deserialize_map(Fields(std::marker::PhantomData))
            .map(Object)
    }
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RawTopic {
    Name(String),
    Weighted { topic: String, relevance: f64 },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawToken {
    label: String,
    topics: Vec<RawTopic>,
    source: String,
    confidence: f64,
    #[serde(default)]
    t: Option<f64>,
    ttl_s: f64,
    #[serde(default)]
    payload: Distinct,
}

/// A JSON object whose keys are distinct at every depth. A key written twice is read as its
/// first value by some parsers and its last by others (serde_json keeps the last), so such a
/// line says two things, and the record would keep a line that reads otherwise than the
/// token made of it: it is refused.
#[derive(Default)]
struct Distinct(serde_json::Map<String, serde_json::Value>);

/// A JSON value whose objects are [`Distinct`].
struct DistinctValue(serde_json::Value);

impl<'de> Deserialize<'de> for Distinct {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Distinct, D::Error> {
        d.deserialize_map(DistinctVisitor).map(|v| match v {
            serde_json::Value::Object(m) => Distinct(m),
            _ => Distinct::default(),
        })
    }
}

impl<'de> Deserialize<'de> for DistinctValue {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<DistinctValue, D::Error> {
        d.deserialize_any(DistinctVisitor).map(DistinctValue)
    }
}

struct DistinctVisitor;

impl<'de> serde::de::Visitor<'de> for DistinctVisitor {
    type Value = serde_json::Value;
    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a JSON value whose objects name each key once")
    }
    fn visit_bool<E>(self, v: bool) -> Result<serde_json::Value, E> {
        Ok(v.into())
    }
    fn visit_i64<E>(self, v: i64) -> Result<serde_json::Value, E> {
        Ok(v.into())
    }
    fn visit_u64<E>(self, v: u64) -> Result<serde_json::Value, E> {
        Ok(v.into())
    }
    fn visit_f64<E>(self, v: f64) -> Result<serde_json::Value, E> {
        Ok(v.into())
    }
    fn visit_str<E>(self, v: &str) -> Result<serde_json::Value, E> {
        Ok(v.into())
    }
    fn visit_string<E>(self, v: String) -> Result<serde_json::Value, E> {
        Ok(v.into())
    }
    fn visit_unit<E>(self) -> Result<serde_json::Value, E> {
        Ok(serde_json::Value::Null)
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(
        self,
        mut seq: A,
    ) -> Result<serde_json::Value, A::Error> {
        let mut v = Vec::new();
        while let Some(DistinctValue(x)) = seq.next_element()? {
            v.push(x);
        }
        Ok(serde_json::Value::Array(v))
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(
        self,
        mut map: A,
    ) -> Result<serde_json::Value, A::Error> {
        let mut m = serde_json::Map::new();
        while let Some(k) = map.next_key::<String>()? {
            let DistinctValue(v) = map.next_value()?;
            if m.contains_key(&k) {
                return Err(serde::de::Error::custom(format!(
                    "the key {k:?} is written twice in one object (parsers differ on which counts)"
                )));
            }
            m.insert(k, v);
        }
        Ok(serde_json::Value::Object(m))
    }
}

/// Field names and token heads seen so far in one file: repeated ones are shared, as a
/// bridge would share them, instead of allocated per line.
#[derive(Default)]
struct Interner {
    keys: HashMap<String, Arc<str>>,
    /// By label, source and topics kept apart (a joined text would let a label holding the
    /// separator pass for another label and source: a refused line then recorded under
    /// the head of another).
    heads: HashMap<(String, String, String), Arc<TokenHead>>,
}

impl Interner {
    fn key(&mut self, k: &str) -> Arc<str> {
        self.keys
            .entry(k.to_string())
            .or_insert_with(|| Arc::from(k))
            .clone()
    }
    fn head(&mut self, label: &str, source: &str, topics: Vec<Topic>) -> Arc<TokenHead> {
        // Topics by their debug form, which quotes and escapes every name.
        let id = (label.to_string(), source.to_string(), format!("{topics:?}"));
        self.heads
            .entry(id)
            .or_insert_with(|| TokenHead::new(label, topics, source))
            .clone()
    }
}

/// Reads every line; good lines and bad lines come back in file order.
/// What [`text_from_bytes`] puts in place of a line that is not UTF-8: it starts with this
/// character, and [`parse_inputs`] reports the line as the error it names.
const NOT_UTF8: char = '\u{FFFD}';

/// The text of a feed read as bytes: each line that is UTF-8 as it is, each line that is not
/// replaced by a note [`parse_inputs`] reports as that line's error (so one bad line costs only
/// itself, and keeps its line number).
pub fn text_from_bytes(bytes: &[u8]) -> String {
    let mut out = String::with_capacity(bytes.len());
    for (i, line) in bytes.split(|b| *b == b'\n').enumerate() {
        if i > 0 {
            out.push('\n');
        }
        match std::str::from_utf8(line) {
            Ok(l) => out.push_str(l),
            Err(e) => out.push_str(&format!(
                "{NOT_UTF8} not valid UTF-8 (at byte {} of the line): the line is refused",
                e.valid_up_to() + 1
            )),
        }
    }
    out
}

pub fn parse_inputs(text: &str) -> Vec<Result<InputEvent, InputLineError>> {
    let mut interner = Interner::default();
    text.lines()
        .enumerate()
        .filter(|(_, l)| {
            let l = l.trim();
            !l.is_empty() && !l.starts_with('#')
        })
        .map(|(i, l)| parse_line(i + 1, l, &mut interner))
        .collect()
}

fn parse_line(
    line: usize,
    text: &str,
    interner: &mut Interner,
) -> Result<InputEvent, InputLineError> {
    let err = |message: String| InputLineError { line, message };
    if let Some(note) = text.strip_prefix(NOT_UTF8) {
        return Err(err(note.trim().to_string()));
    }
    let Object(raw): Object<Line> = serde_json::from_str(text).map_err(|e| err(e.to_string()))?;
    let at = Time::from_secs_f64(raw.at).ok_or_else(|| err("`at` is not a valid time".into()))?;
    let token = match raw.token {
        None => None,
        Some(Object(t)) => {
            let created = match t.t {
                Some(s) => {
                    Time::from_secs_f64(s).ok_or_else(|| err("`t` is not a valid time".into()))?
                }
                None => at,
            };
            let ttl = Span::from_secs_f64(t.ttl_s)
                .ok_or_else(|| {
                    err("`ttl_s` must be a finite number of seconds, 0 or more, within the engine's time range (about 292,000 years)".into())
                })?;
            let mut fields = Vec::with_capacity(t.payload.0.len());
            for (k, v) in &t.payload.0 {
                let v = Value::from_json(v).map_err(|m| err(format!("payload.{k}: {m}")))?;
                fields.push((interner.key(k), v));
            }
            let topics = t
                .topics
                .into_iter()
                .map(|x| match x {
                    RawTopic::Name(n) => Topic::new(&n),
                    RawTopic::Weighted { topic, relevance } => Topic {
                        name: Arc::from(topic.as_str()),
                        relevance,
                    },
                })
                .collect();
            Some(TokenDraft {
                head: interner.head(&t.label, &t.source, topics),
                confidence: t.confidence,
                t: created,
                ttl,
                payload: Payload::new(fields),
            })
        }
    };
    Ok(InputEvent { line, at, token })
}

/// One line of the input-event format that publishes `token` at `at`: what a store keeps of
/// every input so that a run can be replayed. [`parse_inputs`] reads it back to the same draft.
pub fn input_line(at: Time, token: &tbcspn::Token) -> String {
    draft_line(
        at,
        &TokenDraft {
            head: token.head().clone(),
            confidence: token.confidence(),
            t: token.t(),
            ttl: token.ttl(),
            payload: token.payload().clone(),
        },
    )
}

/// One line of the input-event format that publishes `draft` at `at`.
///
/// The line is canonical: keys in byte order at every level, so that it is the line a
/// `serde_json::Value` would print (stores compare recorded lines byte for byte). It is
/// written straight from the draft: building a `Value` first cost a fifth of the live
/// node's time.
pub fn draft_line(at: Time, draft: &TokenDraft) -> String {
    serde_json::to_string(&DraftLine {
        at: at.as_secs_f64(),
        token: LineToken {
            confidence: draft.confidence,
            label: draft.head.label(),
            payload: &draft.payload,
            source: draft.head.source(),
            t: draft.t.as_secs_f64(),
            topics: LineTopics(draft.head.topics()),
            ttl_s: draft.ttl.as_secs_f64(),
        },
    })
    .unwrap_or_default()
}

// Fields in byte order: see `draft_line`.
#[derive(serde::Serialize)]
struct DraftLine<'a> {
    at: f64,
    token: LineToken<'a>,
}

#[derive(serde::Serialize)]
struct LineToken<'a> {
    confidence: f64,
    label: &'a str,
    payload: &'a Payload,
    source: &'a str,
    t: f64,
    topics: LineTopics<'a>,
    ttl_s: f64,
}

/// A topic of full relevance as its name alone; any other as `{relevance, topic}`.
struct LineTopics<'a>(&'a [Topic]);

impl serde::Serialize for LineTopics<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::{SerializeMap, SerializeSeq};
        struct Weighted<'a>(&'a Topic);
        impl serde::Serialize for Weighted<'_> {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                if self.0.relevance == 1.0 {
                    return s.serialize_str(&self.0.name);
                }
                let mut m = s.serialize_map(Some(2))?;
                m.serialize_entry("relevance", &self.0.relevance)?;
                m.serialize_entry("topic", &*self.0.name)?;
                m.end()
            }
        }
        let mut q = s.serialize_seq(Some(self.0.len()))?;
        for t in self.0 {
            q.serialize_element(&Weighted(t))?;
        }
        q.end()
    }
}

/// A line that only advances the clock to `at`.
pub fn advance_line(at: Time) -> String {
    serde_json::json!({ "at": at.as_secs_f64() }).to_string()
}

/// One call made on an engine, as a store keeps it: replaying the calls of a run in order on
/// a fresh engine of the same net gives the same events.
#[derive(Clone, Debug, PartialEq)]
pub enum Call {
    /// `Engine::inject`: publish and run.
    Inject {
        at: Time,
        draft: TokenDraft,
    },
    /// `Engine::publish`: publish, run at the next advance.
    Publish {
        at: Time,
        draft: TokenDraft,
    },
    Advance {
        at: Time,
    },
    /// `Engine::reject_input`: something at the edge was refused.
    Reject {
        at: Time,
        origin: String,
        reason: String,
    },
}

impl Call {
    pub fn at(&self) -> Time {
        match self {
            Call::Inject { at, .. }
            | Call::Publish { at, .. }
            | Call::Advance { at }
            | Call::Reject { at, .. } => *at,
        }
    }

    /// The call as a store keeps it; canonical like [`draft_line`].
    pub fn to_json(&self) -> String {
        #[derive(serde::Serialize)]
        struct Line<'a> {
            call: &'a str,
            line: String,
        }
        #[derive(serde::Serialize)]
        struct At<'a> {
            at: i64,
            call: &'a str,
            #[serde(skip_serializing_if = "Option::is_none")]
            origin: Option<&'a str>,
            #[serde(skip_serializing_if = "Option::is_none")]
            reason: Option<&'a str>,
        }
        let text = match self {
            Call::Inject { at, draft } => serde_json::to_string(&Line {
                call: "inject",
                line: draft_line(*at, draft),
            }),
            Call::Publish { at, draft } => serde_json::to_string(&Line {
                call: "publish",
                line: draft_line(*at, draft),
            }),
            Call::Advance { at } => serde_json::to_string(&At {
                at: at.0,
                call: "advance",
                origin: None,
                reason: None,
            }),
            Call::Reject { at, origin, reason } => serde_json::to_string(&At {
                at: at.0,
                call: "reject",
                origin: Some(origin),
                reason: Some(reason),
            }),
        };
        text.unwrap_or_default()
    }

    pub fn from_json(text: &str) -> Result<Call, String> {
        let v: serde_json::Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
        let micros = |k: &str| {
            v.get(k)
                .and_then(|x| x.as_i64())
                .map(Time)
                .ok_or(format!("`{k}` missing"))
        };
        let line = || -> Result<(Time, TokenDraft), String> {
            let l = v
                .get("line")
                .and_then(|x| x.as_str())
                .ok_or("`line` missing")?;
            match parse_inputs(l).pop() {
                Some(Ok(InputEvent {
                    at, token: Some(d), ..
                })) => Ok((at, d)),
                Some(Err(e)) => Err(e.message),
                _ => Err("no token in `line`".into()),
            }
        };
        match v.get("call").and_then(|c| c.as_str()) {
            Some("inject") => line().map(|(at, draft)| Call::Inject { at, draft }),
            Some("publish") => line().map(|(at, draft)| Call::Publish { at, draft }),
            Some("advance") => Ok(Call::Advance { at: micros("at")? }),
            Some("reject") => Ok(Call::Reject {
                at: micros("at")?,
                origin: v
                    .get("origin")
                    .and_then(|x| x.as_str())
                    .unwrap_or_default()
                    .to_string(),
                reason: v
                    .get("reason")
                    .and_then(|x| x.as_str())
                    .unwrap_or_default()
                    .to_string(),
            }),
            other => Err(format!("unknown call {other:?}")),
        }
    }

    /// The one function from a read input line to an engine call, for every driver (the
    /// case-study runner, the wire loop, the recording node, the console's node): a token is
    /// injected, an instant without one advances the clock, and a line that did not parse is
    /// a reject at the engine's current time, named `origin`. Authority is not decided here:
    /// whatever a token is, the engine's authority decides whether it may enter an authority
    /// place, so no driver can let one in by calling something else.
    pub fn for_input(item: &Result<InputEvent, InputLineError>, now: Time, origin: &str) -> Call {
        match item {
            Ok(InputEvent {
                at, token: Some(d), ..
            }) => Call::Inject {
                at: *at,
                draft: d.clone(),
            },
            Ok(InputEvent {
                at, token: None, ..
            }) => Call::Advance { at: *at },
            Err(e) => Call::Reject {
                at: now,
                origin: origin.to_string(),
                reason: e.message.clone(),
            },
        }
    }

    /// Makes the call on `engine` and returns every call made, for the record: a call whose
    /// time is before the engine's clock is refused by the engine without a trace, so a
    /// reject saying so is made too. The result is the original call's: the id of the token
    /// it placed, if it placed one. Every driver reaches its engine through this function.
    pub fn feed(
        self,
        engine: &mut tbcspn::Engine,
        origin: &str,
    ) -> (Vec<Call>, Result<Option<tbcspn::TokenId>, tbcspn::Error>) {
        let result = self.apply(engine);
        let mut made = vec![self];
        if let Err(e @ tbcspn::Error::TimeWentBackwards { .. }) = &result {
            let reject = Call::Reject {
                at: engine.now(),
                origin: origin.to_string(),
                reason: e.to_string(),
            };
            // At the engine's own time, a reject cannot go backwards.
            if reject.apply(engine).is_ok() {
                made.push(reject);
            }
        }
        (made, result)
    }

    /// Makes the call on `engine` (replay makes recorded calls again with it).
    pub fn apply(
        &self,
        engine: &mut tbcspn::Engine,
    ) -> Result<Option<tbcspn::TokenId>, tbcspn::Error> {
        match self {
            Call::Inject { at, draft } => engine.inject(*at, draft.clone()).map(Some),
            Call::Publish { at, draft } => engine.publish(*at, draft.clone()).map(Some),
            Call::Advance { at } => engine.advance(*at).map(|_| None),
            Call::Reject { at, origin, reason } => {
                engine.reject_input(*at, origin, reason).map(|_| None)
            }
        }
    }
}
