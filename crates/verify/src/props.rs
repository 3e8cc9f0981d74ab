//! Properties: a small language over markings and provenance, checked after every event of
//! every explored path.
//!
//! ```text
//! property := "never" formula | "always" formula | "nominal" "eventually" formula
//! formula  := conj ("||" conj)*        conj := unary ("&&" unary)*
//! unary    := "!" unary | "(" formula ")" | atom
//! atom     := count(PLACE) CMP INT     live tokens in a place        CMP: < <= == != >= >
//!           | produced(LABEL)          this event produced a LABEL token
//!           | lacks(LABEL, ANCESTOR [, FIELD = VALUE])
//!                                      it produced a LABEL token none of whose ancestors is
//!                                      an ANCESTOR (with that payload field; VALUE a
//!                                      "string", true, false or a number)
//!           | descends(LABEL, ANCESTOR [, FIELD = VALUE])
//!                                      it produced a LABEL token with an ANCESTOR (with that
//!                                      payload field) among its ancestors
//!           | unsync(LABEL, expiry|creation, SECONDS)
//!                                      it produced a LABEL token whose evidence (the tokens
//!                                      the firing bound) spreads beyond that window
//!           | conflict(LABEL, OTHER, SECONDS)
//!                                      it produced a LABEL token while an OTHER token was
//!                                      live in the window of the firing's binding (its key,
//!                                      the expiry or, where the transition's window is by
//!                                      creation, the creation time, within SECONDS of every
//!                                      bound token's: the engine's windowed inhibitor), or
//!                                      with an OTHER among its ancestors
//!           | full()                   a bound was hit: a token dropped at a full place, a
//!                                      firing held back by one, or an engine bound (steps_max)
//! ```
//!
//! `never F`: F holds after no event. `always F`: F holds after every event.
//! `nominal eventually F`: on every path of the nominal evidence set (nominal inputs in their
//! first class, the others never), F held after some event.
//!
//! Built in (their parameters come from the input space):
//! - `authorised`: no token of a mission label the net declares (`[[mission]]`) forms without
//!   an approving decision among its ancestors (an outside token on a topic of one of the
//!   net's declared authority places, `[[authority]]`, with `decision = "approve"`), nor
//!   outside the window of the transition that forms it, where it has one;
//! - `windows`: `never unsync(L, expiry, ths)` for every required window of the space, and
//!   every firing within its own transition's declared window;
//! - `coherent`: `never conflict(L, OTHER, ths)` for every conflict of the space;
//! - `bounded`: `never full()`, and the largest count of every place is reported;
//! - `happy-path`: `nominal eventually produced(GOAL)`.

use crate::space::Space;
use crate::VerifyError;
use netspec::NetSpec;
use std::sync::Arc;
use tbcspn::{Span, Time, Token, TokenId, Value, ValueKind, WindowRule};

pub const BUILT_IN: &[&str] = &["authorised", "windows", "coherent", "bounded", "happy-path"];

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cmp {
    Lt,
    Le,
    Eq,
    Ne,
    Ge,
    Gt,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Atom {
    Count {
        place: String,
        cmp: Cmp,
        n: usize,
    },
    Produced {
        label: String,
    },
    Lacks {
        label: String,
        ancestor: String,
        field: Option<(String, Literal)>,
    },
    /// A LABEL token formed with an ANCESTOR (whose field has the value, if given) among its
    /// ancestors: evidence it must never rest on.
    Descends {
        label: String,
        ancestor: String,
        field: Option<(String, Literal)>,
    },
    /// It produced a token of one of `missions` with no approving authority token among its
    /// ancestors: an outside token on one of `topics` (the authority places' subscriptions)
    /// whose `decision` is `approve`. Built from the net's declarations.
    Unauthorised {
        missions: Vec<String>,
        topics: Vec<String>,
    },
    Unsync {
        label: String,
        rule: WindowRule,
    },
    Conflict {
        label: String,
        other: String,
        ths: Span,
    },
    Full,
    /// The firing left its own transition's declared window (the engine's self-check).
    OwnWindow,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Formula {
    Atom(Atom),
    Not(Box<Formula>),
    And(Box<Formula>, Box<Formula>),
    Or(Box<Formula>, Box<Formula>),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    Never,
    Always,
    NominalEventually,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Property {
    /// The name it was asked for by (a built-in's name, or the text).
    pub name: String,
    pub mode: Mode,
    pub formula: Formula,
}

impl Property {
    /// Every time constant the property compares with, in microseconds: they join the
    /// quantum (`timing::grid`), or a bound between two grid points would be decided wrongly
    /// (issue 18: `unsync(CandidateTarget, expiry, 3.6) && !unsync(CandidateTarget, expiry,
    /// 3.9)` "held" on a quantum of 1 s while a spread of 3.8 s is reachable).
    pub fn constants(&self) -> Vec<i64> {
        fn walk(f: &Formula, out: &mut Vec<i64>) {
            match f {
                Formula::Atom(Atom::Unsync { rule, .. }) => out.push(rule.bound().0),
                Formula::Atom(Atom::Conflict { ths, .. }) => out.push(ths.0),
                Formula::Atom(_) => {}
                Formula::Not(f) => walk(f, out),
                Formula::And(a, b) | Formula::Or(a, b) => {
                    walk(a, out);
                    walk(b, out);
                }
            }
        }
        let mut out = Vec::new();
        walk(&self.formula, &mut out);
        out
    }
}

/// What one event looks like to a property.
#[derive(Debug)]
pub struct Moment<'a> {
    pub now: Time,
    /// The firing of this event: transition, bound tokens, produced tokens, its own window.
    pub firing: Option<&'a tbcspn::Firing>,
    /// A bound was hit: an input dropped at a full place, a firing held back by one, or a
    /// named engine bound (`steps_max`, a search budget).
    pub dropped_full: bool,
    /// Live tokens after the event, by place.
    pub live: &'a crate::fxmap::FxMap<Arc<str>, std::collections::BTreeMap<TokenId, Arc<Token>>>,
    /// Every token seen on the path, for provenance.
    pub seen: &'a crate::fxmap::FxMap<TokenId, Arc<Token>>,
}

fn ancestors<'a>(
    t: &Token,
    seen: &'a crate::fxmap::FxMap<TokenId, Arc<Token>>,
) -> Vec<&'a Arc<Token>> {
    let mut out = Vec::new();
    let mut stack: Vec<TokenId> = t.provenance().to_vec();
    let mut visited = std::collections::HashSet::new();
    while let Some(id) = stack.pop() {
        if !visited.insert(id) {
            continue;
        }
        if let Some(a) = seen.get(&id) {
            stack.extend(a.provenance().iter().copied());
            out.push(a);
        }
    }
    out
}

/// A value a property compares a field with, as it was written: text equals only text, a
/// boolean only a boolean, a number only a number (a whole one exactly, however large: it is
/// kept as written, not as an f64 that rounds past 2^53).
#[derive(Clone, Debug, PartialEq)]
pub enum Literal {
    Text(String),
    Bool(bool),
    Number(String),
}

/// A number written as a whole one, exactly: `8`, `-3`, `9007199254740993.0` (a fraction of
/// zeros only), read without going through an f64.
fn whole(n: &str) -> Option<i64> {
    let digits = match n.split_once('.') {
        Some((w, f)) if f.bytes().all(|b| b == b'0') => w,
        Some(_) => return None,
        None => n,
    };
    digits.parse().ok()
}

impl Literal {
    /// Whether `v` is this value.
    pub fn is(&self, v: &Value) -> bool {
        match (self, v) {
            (Literal::Text(s), Value::Str(x)) => **x == **s,
            (Literal::Bool(b), Value::Bool(x)) => b == x,
            (Literal::Number(n), Value::Int(i)) => match whole(n) {
                Some(w) => w == *i,
                // `8.0` is the whole number 8; a float stands for a whole number exactly
                // only up to 2^53.
                None => n
                    .parse::<f64>()
                    .is_ok_and(|f| i.unsigned_abs() <= 1 << 53 && f == *i as f64),
            },
            // A whole number as written equals a float only if the float is that very whole
            // number (9007199254740993 is no f64: through one it equalled 2^53).
            (Literal::Number(n), Value::Float(x)) => match whole(n) {
                Some(w) => x.fract() == 0.0 && x.abs() < 9.2e18 && *x as i64 == w,
                None => n.parse::<f64>().is_ok_and(|f| f == *x),
            },
            _ => false,
        }
    }

    /// Whether a value of kind `k` could be this one.
    fn fits(&self, k: ValueKind) -> bool {
        match (self, k) {
            (Literal::Text(_), ValueKind::Str) | (Literal::Bool(_), ValueKind::Bool) => true,
            (Literal::Text(t), ValueKind::Id) => tbcspn::is_name(t),
            (Literal::Number(n), ValueKind::Int) => {
                whole(n).is_some()
                    || n.parse::<f64>()
                        .is_ok_and(|f| f.fract() == 0.0 && f.abs() <= (1u64 << 53) as f64)
            }
            (Literal::Number(n), ValueKind::Float) => n.parse::<f64>().is_ok_and(f64::is_finite),
            _ => false,
        }
    }
}

impl std::fmt::Display for Literal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Literal::Text(s) => write!(f, "{s:?}"),
            Literal::Bool(b) => write!(f, "{b}"),
            Literal::Number(n) => f.write_str(n),
        }
    }
}

/// Whether the payload field `field` of `t` is `value`.
fn field_is(t: &Token, field: &str, value: &Literal) -> bool {
    t.payload().get(field).is_some_and(|v| value.is(v))
}

/// Whether a value of this kind can be written after `=` in a property at all.
fn comparable(k: ValueKind) -> bool {
    matches!(
        k,
        ValueKind::Str | ValueKind::Id | ValueKind::Bool | ValueKind::Int | ValueKind::Float
    )
}

fn spread(rule: &WindowRule, tokens: &[&Arc<Token>]) -> (Span, Span) {
    let key = |t: &Token| match rule {
        WindowRule::Expiry { .. } => t.expiry().0,
        WindowRule::Creation { .. } => t.t().0,
    };
    let lo = tokens.iter().map(|t| key(t)).min().unwrap_or(0);
    let hi = tokens.iter().map(|t| key(t)).max().unwrap_or(0);
    (Span(hi - lo), rule.bound())
}

impl Atom {
    fn holds(&self, m: &Moment<'_>) -> bool {
        let produced = || {
            m.firing
                .into_iter()
                .flat_map(|f| f.produced().map(|(_, t)| t))
        };
        let bound = || -> Vec<&Arc<Token>> {
            m.firing
                .map(|f| f.bound().map(|b| b.token).collect())
                .unwrap_or_default()
        };
        match self {
            Atom::Count { place, cmp, n } => {
                let c = m.live.get(place.as_str()).map_or(0, |ts| ts.len());
                match cmp {
                    Cmp::Lt => c < *n,
                    Cmp::Le => c <= *n,
                    Cmp::Eq => c == *n,
                    Cmp::Ne => c != *n,
                    Cmp::Ge => c >= *n,
                    Cmp::Gt => c > *n,
                }
            }
            Atom::Produced { label } => produced().any(|t| t.label() == label),
            Atom::Descends {
                label,
                ancestor,
                field,
            } => produced().filter(|t| t.label() == label).any(|t| {
                ancestors(t, m.seen).iter().any(|a| {
                    a.label() == ancestor && field.as_ref().is_none_or(|(f, v)| field_is(a, f, v))
                })
            }),
            Atom::Lacks {
                label,
                ancestor,
                field,
            } => produced().filter(|t| t.label() == label).any(|t| {
                !ancestors(t, m.seen).iter().any(|a| {
                    a.label() == ancestor && field.as_ref().is_none_or(|(f, v)| field_is(a, f, v))
                })
            }),
            // A mission formed outside its transition's window is not authorised either: the
            // approval it binds was not given for the evidence it flies on.
            Atom::Unauthorised { missions, topics } => produced()
                .filter(|t| missions.iter().any(|m| m == t.label()))
                .any(|t| {
                    let outside = m
                        .firing
                        .and_then(|f| f.window())
                        .is_some_and(|w| w.spread > w.bound);
                    outside
                        || !ancestors(t, m.seen).iter().any(|a| {
                            a.provenance().is_empty()
                                && a.topics()
                                    .iter()
                                    .any(|x| topics.iter().any(|y| &*x.name == y.as_str()))
                                && a.payload().get("decision").is_some_and(
                                    |v| matches!(v, Value::Str(s) if &**s == "approve"),
                                )
                        })
                }),
            Atom::Unsync { label, rule } => {
                produced().any(|t| t.label() == label) && {
                    let (s, b) = spread(rule, &bound());
                    s > b
                }
            }
            Atom::Conflict { label, other, ths } => {
                // The engine's windowed-inhibitor rule (issue 18: the property flagged an
                // OTHER within `ths` of *any* bound token, and so failed nets the engine ran
                // as designed): OTHER conflicts when it lies in the window of the binding,
                // its key within `ths` of every bound token's, the key being the creation
                // time where the firing's window is by creation, else the expiry.
                let by_creation = m
                    .firing
                    .and_then(|f| f.window())
                    .is_some_and(|w| w.rule == "creation");
                let key = |t: &Token| if by_creation { t.t() } else { t.expiry() };
                let evidence = bound();
                let lo = evidence.iter().map(|e| key(e)).max();
                let hi = evidence.iter().map(|e| key(e)).min();
                let in_window = |o: &Token| match (lo, hi) {
                    (Some(lo), Some(hi)) => {
                        key(o).0 >= lo.0.saturating_sub(ths.0)
                            && key(o).0 <= hi.0.saturating_add(ths.0)
                    }
                    _ => false,
                };
                produced().filter(|t| t.label() == label).any(|t| {
                    let near = m
                        .live
                        .values()
                        .flat_map(|ts| ts.values())
                        .any(|o| o.label() == other && in_window(o));
                    near || ancestors(t, m.seen).iter().any(|a| a.label() == other)
                })
            }
            Atom::Full => m.dropped_full,
            Atom::OwnWindow => m
                .firing
                .is_some_and(|f| f.window().is_some_and(|w| w.spread > w.bound)),
        }
    }
}

impl Formula {
    pub fn holds(&self, m: &Moment<'_>) -> bool {
        match self {
            Formula::Atom(a) => a.holds(m),
            Formula::Not(f) => !f.holds(m),
            Formula::And(a, b) => a.holds(m) && b.holds(m),
            Formula::Or(a, b) => a.holds(m) || b.holds(m),
        }
    }
}

fn or_all(mut v: Vec<Formula>) -> Formula {
    let first = v
        .pop()
        .unwrap_or(Formula::Not(Box::new(Formula::Atom(Atom::Full))));
    let first = if v.is_empty() && matches!(first, Formula::Not(_)) {
        // No requirement: never (full ∧ ¬full).
        Formula::And(
            Box::new(Formula::Atom(Atom::Full)),
            Box::new(Formula::Not(Box::new(Formula::Atom(Atom::Full)))),
        )
    } else {
        first
    };
    v.into_iter()
        .fold(first, |acc, f| Formula::Or(Box::new(f), Box::new(acc)))
}

/// What the happy path must reach: the space's `goal`, else the net's first declared mission.
pub fn goal(space: &Space, spec: &NetSpec) -> Result<String, VerifyError> {
    space
        .goal
        .clone()
        .or_else(|| spec.roles.missions.first().map(|(l, _)| l.clone()))
        .ok_or_else(|| VerifyError::Property {
            text: "happy-path".into(),
            why: "the space names no `goal` and the net declares no [[mission]]".into(),
        })
}

/// A property by built-in name or as text; built-ins read the net's declared roles. Every
/// place and label it names must be one the net or the space can hold ([`named`]).
pub fn property(text: &str, space: &Space, spec: &NetSpec) -> Result<Property, VerifyError> {
    let p = unchecked_property(text, space, spec)?;
    named(&p.formula, space, spec).map_err(|why| VerifyError::Property {
        text: text.into(),
        why,
    })?;
    Ok(p)
}

/// Whether every place `f` counts is a place of the net, and every label it names is one a
/// token can carry there: one a transition produces where the atom reads what firings
/// formed, else that or an input of the space. A name nothing can hold makes a property hold
/// without saying anything (an outsider's `never produced(InterceptMision)` "held", and so
/// did `coherent` over a space whose conflict misspelt its label); it is refused, with what
/// the net has.
fn named(f: &Formula, space: &Space, spec: &NetSpec) -> Result<(), String> {
    let outputs = || {
        spec.transitions
            .iter()
            .flat_map(|t| &t.outputs)
            .map(|o| o.label.as_str())
    };
    let inputs = || space.inputs.iter().map(|i| i.draft.head.label());
    let list = |it: &mut dyn Iterator<Item = &str>| {
        let mut v: Vec<&str> = it.collect();
        v.sort_unstable();
        v.dedup();
        v.join(", ")
    };
    // What a firing formed: `produced`, `unsync`, the first label of `lacks`, `descends` and
    // `conflict` read only the tokens firings produce, so an input's label there held too
    // (an outsider's `never produced(RadarTrack)`).
    let formed = |l: &str| {
        if outputs().any(|o| o == l) {
            Ok(())
        } else {
            Err(format!(
                "no firing ever forms a `{l}` token: the net produces only {}",
                list(&mut outputs())
            ))
        }
    };
    // What a token may carry, formed or given: an ancestor, a conflicting interpretation.
    let carried = |l: &str| {
        if outputs().chain(inputs()).any(|o| o == l) {
            Ok(())
        } else {
            Err(format!(
                "no token is ever labelled `{l}`: the net produces, and the space gives, only {}",
                list(&mut outputs().chain(inputs()))
            ))
        }
    };
    match f {
        Formula::Not(a) => named(a, space, spec),
        Formula::And(a, b) | Formula::Or(a, b) => {
            named(a, space, spec)?;
            named(b, space, spec)
        }
        Formula::Atom(a) => match a {
            Atom::Count { place, .. } => {
                if spec.places.iter().any(|p| p.name == *place) {
                    Ok(())
                } else {
                    Err(format!("the net has no place `{place}`"))
                }
            }
            Atom::Produced { label: l } | Atom::Unsync { label: l, .. } => formed(l),
            Atom::Lacks {
                label: l,
                ancestor,
                field,
            }
            | Atom::Descends {
                label: l,
                ancestor,
                field,
            } => {
                formed(l)?;
                carried(ancestor)?;
                match field {
                    Some((f, v)) => carries_field(ancestor, f, space, spec)
                        .and_then(|()| comparable_value(ancestor, f, v, space, spec)),
                    None => Ok(()),
                }
            }
            Atom::Conflict {
                label: l, other, ..
            } => formed(l).and_then(|()| carried(other)),
            Atom::Unauthorised { .. } | Atom::Full | Atom::OwnWindow => Ok(()),
        },
    }
}

/// The field an ancestor is asked for must be one a token of its label carries: a misspelt
/// one makes `descends` never hold, so `never descends(...)` held whatever the net did.
fn carries_field(l: &str, field: &str, space: &Space, spec: &NetSpec) -> Result<(), String> {
    let mut fields: Vec<&str> = spec
        .transitions
        .iter()
        .flat_map(|t| &t.outputs)
        .filter(|o| o.label == l)
        .flat_map(|o| o.fields.iter().map(String::as_str))
        .chain(
            space
                .inputs
                .iter()
                .filter(|i| i.draft.head.label() == l)
                .flat_map(|i| crate::model_authority::fields_on_arrival(spec, &i.draft)),
        )
        .collect();
    if fields.contains(&field) {
        return Ok(());
    }
    fields.sort_unstable();
    fields.dedup();
    Err(format!(
        "no `{l}` token carries a field `{field}`: they carry only {}",
        if fields.is_empty() {
            "no field".to_string()
        } else {
            fields.join(", ")
        }
    ))
}

/// The value an ancestor's field is asked to have must be one it can have: `=` reads only
/// text, booleans and numbers, so a position, list or map field never equalled anything (an
/// outsider's `never descends(InterceptMission, RadarTrack, pos = "...")` held); a value
/// written as no kind the field has never matched (`remote_id = 1` of a boolean, `type = 3`
/// of a string); and where every token that carries the field has a value known before the
/// run (an input of the space, or an output whose expression reads no token, `role =
/// "intercept"`), a value none of them has (`decision = "dney"`, `role = "intercpet"`) never
/// matched either. Each made a `never` hold without saying anything, and is refused. (The
/// subject an authority input is signed for is chosen as it arrives,
/// [`crate::model_authority::on_arrival`]: any whole number is taken.)
fn comparable_value(
    label: &str,
    field: &str,
    value: &Literal,
    space: &Space,
    spec: &NetSpec,
) -> Result<(), String> {
    use crate::model_authority::{on_arrival, OnArrival};
    // Every way a `label` token comes to carry `field`: its kind where known, and its value
    // where known before the run.
    let mut sources: Vec<(Option<ValueKind>, Option<Value>)> = space
        .inputs
        .iter()
        .filter(|i| i.draft.head.label() == label)
        .filter_map(|i| on_arrival(spec, &i.draft, field))
        .map(|a| match a {
            OnArrival::Given(v) => (Some(v.kind()), Some(v.clone())),
            OnArrival::Chosen(k) => (Some(k), None),
        })
        .collect();
    for o in spec.transitions.iter().flat_map(|t| &t.outputs) {
        let Some(at) = o.fields.iter().position(|f| f == field) else {
            continue;
        };
        if o.label != label {
            continue;
        }
        let fact = &o.payload[at];
        // A place's schema is what the engine holds a produced token to.
        let schema = spec
            .places
            .iter()
            .find(|p| p.name == o.place)
            .and_then(|p| p.schema.iter().find(|(f, _)| f == field))
            .map(|(_, k)| *k);
        sources.push((schema.or(fact.kind), fact.constant.clone()));
    }
    let mut kinds: Vec<ValueKind> = sources.iter().filter_map(|s| s.0).collect();
    kinds.sort_unstable_by_key(|k| k.name());
    kinds.dedup();
    let names = || {
        kinds
            .iter()
            .map(|k| k.name())
            .collect::<Vec<_>>()
            .join(" or ")
    };
    // Only where every source's kind is known can a kind be ruled out.
    let kinds_known = !sources.is_empty() && sources.iter().all(|s| s.0.is_some());
    if kinds_known && !kinds.iter().any(|k| comparable(*k)) {
        return Err(format!(
            "field `{field}` of a `{label}` token holds a {}, which `=` cannot compare: it \
             compares text, booleans and numbers",
            names()
        ));
    }
    if kinds_known && !kinds.iter().any(|k| value.fits(*k)) {
        return Err(format!(
            "field `{field}` of a `{label}` token is a {}: {value} is never one",
            names()
        ));
    }
    // The subject chosen on arrival is a token's id: a whole number from 1 up. Where every
    // other source's value is known, a value no id can be and no source gives never matched
    // (an outside review's `subject = -3`).
    let chosen = sources
        .iter()
        .any(|s| s.1.is_none() && s.0 == Some(ValueKind::Int));
    let an_id = matches!(value, Literal::Number(n) if whole(n).is_some_and(|w| w >= 1));
    let others: Option<Vec<&Value>> = sources
        .iter()
        .filter(|s| !(chosen && s.1.is_none() && s.0 == Some(ValueKind::Int)))
        .map(|s| s.1.as_ref())
        .collect();
    if chosen
        && !an_id
        && others
            .as_ref()
            .is_some_and(|o| !o.iter().any(|v| value.is(v)))
    {
        return Err(format!(
            "field `{field}` of a `{label}` token is the id of the subject it is signed for, a \
             whole number from 1: {value} is never one"
        ));
    }
    let known: Option<Vec<&Value>> = sources.iter().map(|s| s.1.as_ref()).collect();
    if let Some(known) = known.filter(|k| !k.is_empty()) {
        if !known.iter().any(|v| value.is(v)) {
            let mut seen: Vec<String> = known.iter().map(|v| v.to_string()).collect();
            seen.sort_unstable();
            seen.dedup();
            return Err(format!(
                "no `{label}` token has {field} = {value}: the space and the net give it only {}",
                seen.join(", ")
            ));
        }
    }
    Ok(())
}

fn unchecked_property(text: &str, space: &Space, spec: &NetSpec) -> Result<Property, VerifyError> {
    let built = |mode, formula| {
        Ok(Property {
            name: text.to_string(),
            mode,
            formula,
        })
    };
    match text {
        "authorised" => {
            let missions: Vec<String> =
                spec.roles.missions.iter().map(|(l, _)| l.clone()).collect();
            if missions.is_empty() || spec.roles.authority.is_empty() {
                return Err(VerifyError::Property {
                    text: text.into(),
                    why: "the net declares no [[mission]] or no [[authority]] place, so there is \
                          nothing whose authorisation could be checked"
                        .into(),
                });
            }
            let topics = spec
                .places
                .iter()
                .filter(|p| spec.roles.is_authority_place(&p.name))
                .flat_map(|p| p.topics.iter().map(|(t, _)| t.to_string()))
                .collect();
            built(
                Mode::Never,
                Formula::Atom(Atom::Unauthorised { missions, topics }),
            )
        }
        "windows" => {
            let mut v: Vec<Formula> = space
                .windows
                .iter()
                .map(|(l, s)| {
                    Formula::Atom(Atom::Unsync {
                        label: l.clone(),
                        rule: WindowRule::Expiry { ths: *s },
                    })
                })
                .collect();
            v.push(Formula::Atom(Atom::OwnWindow));
            built(Mode::Never, or_all(v))
        }
        "coherent" => built(
            Mode::Never,
            or_all(
                space
                    .conflicts
                    .iter()
                    .map(|c| {
                        Formula::Atom(Atom::Conflict {
                            label: c.label.clone(),
                            other: c.with.clone(),
                            ths: c.ths,
                        })
                    })
                    .collect(),
            ),
        ),
        "bounded" => built(Mode::Never, Formula::Atom(Atom::Full)),
        "happy-path" => built(
            Mode::NominalEventually,
            Formula::Atom(Atom::Produced {
                label: goal(space, spec)?,
            }),
        ),
        _ => parse(text),
    }
}

// --- the parser -------------------------------------------------------------------------

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Ident(String),
    Str(String),
    /// As written; it parses as a finite f64.
    Num(String),
    Sym(&'static str),
}

/// How deeply a property may nest `(` and `!`, and how many atoms it may hold: the parser
/// and the evaluation recurse once a level, so a property of 10,000 nested parentheses
/// overflowed the stack.
pub const MAX_DEPTH: usize = 64;
pub const MAX_ATOMS: usize = 512;

/// The tokens of `text`, each with the character offset it starts at.
fn lex(text: &str) -> Result<(Vec<Tok>, Vec<usize>), String> {
    let mut out = Vec::new();
    let mut at = Vec::new();
    let c: Vec<char> = text.chars().collect();
    let mut i = 0;
    while i < c.len() {
        let ch = c[i];
        let start = i;
        if ch.is_whitespace() {
            i += 1;
        } else if ch.is_ascii_alphabetic() || ch == '_' {
            let s: String = c[i..]
                .iter()
                .take_while(|c| c.is_ascii_alphanumeric() || **c == '_' || **c == '-')
                .collect();
            i += s.chars().count();
            out.push(Tok::Ident(s));
        } else if ch.is_ascii_digit()
            || ch == '.'
            || (ch == '-'
                && c.get(i + 1)
                    .is_some_and(|d| d.is_ascii_digit() || *d == '.'))
        {
            // A number as written (sign, digits, point, exponent), kept as text so that a
            // whole number compares exactly however large it is.
            let mut j = i + 1;
            while j < c.len() {
                let d = c[j];
                let exponent_sign = (d == '-' || d == '+') && matches!(c[j - 1], 'e' | 'E');
                if d.is_ascii_digit() || d == '.' || d == 'e' || d == 'E' || exponent_sign {
                    j += 1;
                } else {
                    break;
                }
            }
            let s: String = c[i..j].iter().collect();
            i = j;
            match s.parse::<f64>() {
                Ok(x) if x.is_finite() => out.push(Tok::Num(s)),
                _ => return Err(format!("`{s}` is not a number")),
            }
        } else if ch == '"' {
            let s: String = c[i + 1..].iter().take_while(|c| **c != '"').collect();
            if i + 1 + s.chars().count() >= c.len() {
                return Err("unterminated string".into());
            }
            i += s.chars().count() + 2;
            out.push(Tok::Str(s));
        } else {
            let two: String = c[i..(i + 2).min(c.len())].iter().collect();
            let sym = ["&&", "||", "<=", ">=", "==", "!="]
                .into_iter()
                .find(|s| *s == two);
            if let Some(s) = sym {
                out.push(Tok::Sym(s));
                i += 2;
            } else {
                let one = ["(", ")", ",", "!", "<", ">", "="]
                    .into_iter()
                    .find(|s| s.starts_with(ch))
                    .ok_or_else(|| format!("unexpected `{ch}`"))?;
                out.push(Tok::Sym(one));
                i += 1;
            }
        }
        at.resize(out.len(), start);
    }
    Ok((out, at))
}

struct Parser {
    toks: Vec<Tok>,
    /// The character offset of each token.
    offsets: Vec<usize>,
    at: usize,
    depth: usize,
    atoms: usize,
}

impl Parser {
    fn peek(&self) -> Option<&Tok> {
        self.toks.get(self.at)
    }
    fn next(&mut self) -> Option<Tok> {
        let t = self.toks.get(self.at).cloned();
        self.at += 1;
        t
    }
    fn sym(&mut self, s: &'static str) -> Result<(), String> {
        match self.next() {
            Some(Tok::Sym(x)) if x == s => Ok(()),
            other => Err(format!("expected `{s}`, found {other:?}")),
        }
    }
    fn ident(&mut self) -> Result<String, String> {
        match self.next() {
            Some(Tok::Ident(s)) => Ok(s),
            other => Err(format!("expected a name, found {other:?}")),
        }
    }
    fn num(&mut self) -> Result<f64, String> {
        match self.next() {
            Some(Tok::Num(x)) => x.parse().map_err(|_| format!("`{x}` is not a number")),
            other => Err(format!("expected a number, found {other:?}")),
        }
    }
    fn formula(&mut self) -> Result<Formula, String> {
        let mut f = self.conj()?;
        while self.peek() == Some(&Tok::Sym("||")) {
            self.next();
            f = Formula::Or(Box::new(f), Box::new(self.conj()?));
        }
        Ok(f)
    }
    fn conj(&mut self) -> Result<Formula, String> {
        let mut f = self.unary()?;
        while self.peek() == Some(&Tok::Sym("&&")) {
            self.next();
            f = Formula::And(Box::new(f), Box::new(self.unary()?));
        }
        Ok(f)
    }
    fn unary(&mut self) -> Result<Formula, String> {
        let here = self.offsets.get(self.at).copied().unwrap_or(0);
        if matches!(self.peek(), Some(Tok::Sym("!" | "("))) {
            if self.depth >= MAX_DEPTH {
                return Err(format!(
                    "nested more than {MAX_DEPTH} deep (at character {here})"
                ));
            }
            self.depth += 1;
            let f = match self.next() {
                Some(Tok::Sym("!")) => self.unary().map(|f| Formula::Not(Box::new(f))),
                _ => self.formula().and_then(|f| self.sym(")").map(|()| f)),
            };
            self.depth -= 1;
            return f;
        }
        self.atoms += 1;
        if self.atoms > MAX_ATOMS {
            return Err(format!(
                "more than {MAX_ATOMS} atoms (at character {here}): split the property"
            ));
        }
        Ok(Formula::Atom(self.atom()?))
    }
    fn atom(&mut self) -> Result<Atom, String> {
        let name = self.ident()?;
        self.sym("(")?;
        let a = match name.as_str() {
            "count" => {
                let place = self.ident()?;
                self.sym(")")?;
                let cmp = match self.next() {
                    Some(Tok::Sym("<")) => Cmp::Lt,
                    Some(Tok::Sym("<=")) => Cmp::Le,
                    Some(Tok::Sym("==")) => Cmp::Eq,
                    Some(Tok::Sym("!=")) => Cmp::Ne,
                    Some(Tok::Sym(">=")) => Cmp::Ge,
                    Some(Tok::Sym(">")) => Cmp::Gt,
                    other => return Err(format!("expected a comparison, found {other:?}")),
                };
                let n = self.num()?;
                if n < 0.0 || n.fract() != 0.0 {
                    return Err(format!("count is compared with a whole number, not {n}"));
                }
                return Ok(Atom::Count {
                    place,
                    cmp,
                    n: n as usize,
                });
            }
            "produced" => Atom::Produced {
                label: self.ident()?,
            },
            "lacks" | "descends" => {
                let label = self.ident()?;
                self.sym(",")?;
                let ancestor = self.ident()?;
                let field = if self.peek() == Some(&Tok::Sym(",")) {
                    self.next();
                    let f = self.ident()?;
                    self.sym("=")?;
                    match self.next() {
                        Some(Tok::Str(v)) => Some((f, Literal::Text(v))),
                        Some(Tok::Ident(v)) if v == "true" || v == "false" => {
                            Some((f, Literal::Bool(v == "true")))
                        }
                        Some(Tok::Num(x)) => Some((f, Literal::Number(x))),
                        other => {
                            return Err(format!(
                                "expected a string, true, false or a number, found {other:?}"
                            ))
                        }
                    }
                } else {
                    None
                };
                if name == "lacks" {
                    Atom::Lacks {
                        label,
                        ancestor,
                        field,
                    }
                } else {
                    Atom::Descends {
                        label,
                        ancestor,
                        field,
                    }
                }
            }
            "unsync" => {
                let label = self.ident()?;
                self.sym(",")?;
                let rule = self.ident()?;
                self.sym(",")?;
                let s = Span::from_secs_f64(self.num()?).ok_or("bad window")?;
                let rule = match rule.as_str() {
                    "expiry" => WindowRule::Expiry { ths: s },
                    "creation" => WindowRule::Creation { w: s },
                    r => return Err(format!("window rule `{r}`: expiry or creation")),
                };
                Atom::Unsync { label, rule }
            }
            "conflict" => {
                let label = self.ident()?;
                self.sym(",")?;
                let other = self.ident()?;
                self.sym(",")?;
                let ths = Span::from_secs_f64(self.num()?).ok_or("bad threshold")?;
                Atom::Conflict { label, other, ths }
            }
            "full" => Atom::Full,
            other => return Err(format!("unknown atom `{other}`")),
        };
        self.sym(")")?;
        Ok(a)
    }
}

/// Parses a property in the language above.
pub fn parse(text: &str) -> Result<Property, VerifyError> {
    let bad = |why: String| VerifyError::Property {
        text: text.to_string(),
        why,
    };
    let (toks, offsets) = lex(text).map_err(bad)?;
    let mut p = Parser {
        toks,
        offsets,
        at: 0,
        depth: 0,
        atoms: 0,
    };
    let mode = match p.next() {
        Some(Tok::Ident(m)) if m == "never" => Mode::Never,
        Some(Tok::Ident(m)) if m == "always" => Mode::Always,
        Some(Tok::Ident(m)) if m == "nominal" => match p.next() {
            Some(Tok::Ident(e)) if e == "eventually" => Mode::NominalEventually,
            _ => return Err(bad("`nominal` is followed by `eventually`".into())),
        },
        _ => {
            return Err(bad(format!(
                "a property starts with never, always or nominal eventually (or is one of {})",
                BUILT_IN.join(", ")
            )))
        }
    };
    let formula = p.formula().map_err(bad)?;
    if p.at < p.toks.len() {
        return Err(bad(format!("unexpected {:?}", p.toks[p.at])));
    }
    Ok(Property {
        name: text.to_string(),
        mode,
        formula,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A number is compared as written: a whole one exactly past 2^53 (it went through an
    /// f64, so 2^53 + 1 equalled 2^53), and text never equals a number.
    #[test]
    fn a_literal_equals_only_a_value_of_its_own_kind_exactly() {
        let big = Literal::Number("9007199254740993".into());
        assert!(big.is(&Value::Int(9_007_199_254_740_993)));
        assert!(!big.is(&Value::Int(9_007_199_254_740_992)));
        assert!(Literal::Number("8.0".into()).is(&Value::Int(8)));
        assert!(Literal::Number("9007199254740993.0".into()).is(&Value::Int(9_007_199_254_740_993)));
        assert!(
            !Literal::Number("9007199254740993.0".into()).is(&Value::Int(9_007_199_254_740_992))
        );
        assert!(Literal::Number("-2.5e1".into()).is(&Value::Float(-25.0)));
        assert!(!Literal::Number("9007199254740993".into()).is(&Value::Float(9007199254740992.0)));
        assert!(Literal::Number("20".into()).is(&Value::Float(20.0)));
        assert!(!Literal::Text("8".into()).is(&Value::Int(8)));
        assert!(!Literal::Number("1".into()).is(&Value::Bool(true)));
        assert!(!Literal::Text("1".into()).fits(ValueKind::Int));
        assert!(!Literal::Number("1".into()).fits(ValueKind::Str));
        assert!(!Literal::Number("0.5".into()).fits(ValueKind::Int));
        let (toks, _) = lex("x = -5 y = 1e3 z = 2.5E-2").expect("lexes");
        let nums: Vec<&Tok> = toks.iter().filter(|t| matches!(t, Tok::Num(_))).collect();
        assert_eq!(nums.len(), 3, "{toks:?}");
        assert!(lex("x = 1e999").is_err(), "an infinite number is refused");
    }

    #[test]
    fn the_language_parses_and_rejects_with_reasons() {
        let p = parse("never count(intercept_mission) > 1 || lacks(InterceptMission, Authorisation, decision = \"approve\")").expect("parses");
        assert_eq!(p.mode, Mode::Never);
        assert!(matches!(p.formula, Formula::Or(_, _)));
        let p = parse("nominal eventually produced(InterceptMission)").expect("parses");
        assert_eq!(p.mode, Mode::NominalEventually);
        for bad in [
            "sometimes produced(X)",
            "never count(p) > 1.5",
            "never unsync(X, sideways, 3)",
            "never produced(X",
            "never frobnicate(X)",
            "never produced(X) extra",
        ] {
            assert!(
                matches!(parse(bad), Err(VerifyError::Property { .. })),
                "{bad}"
            );
        }
    }

    /// Issue 18: a property of 10,000 nested parentheses overflowed the stack of `verify`.
    /// Depth and size are bounded, with the place of the excess named.
    #[test]
    fn deep_or_huge_properties_are_located_errors_not_crashes() {
        let why = |text: &str| match parse(text) {
            Err(VerifyError::Property { why, .. }) => why,
            other => panic!("expected an error, got {:?}", other.map(|p| p.name)),
        };
        let deep = format!(
            "never {}produced(X){}",
            "(".repeat(10_000),
            ")".repeat(10_000)
        );
        assert!(
            why(&deep).contains("nested more than 64 deep (at character 70)"),
            "{}",
            why(&deep)
        );
        let nots = format!("never {}produced(X)", "!".repeat(10_000));
        assert!(why(&nots).contains("nested more than 64"));
        let wide = format!("never {}", vec!["produced(X)"; 1_000].join(" || "));
        assert!(why(&wide).contains("more than 512 atoms"), "{}", why(&wide));
        let fine = format!("never {}produced(X){}", "(".repeat(64), ")".repeat(64));
        assert!(parse(&fine).is_ok());
        assert!(parse(&format!("never {}", vec!["produced(X)"; 512].join(" && "))).is_ok());
    }
}
