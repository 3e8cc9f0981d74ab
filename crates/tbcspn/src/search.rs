//! Binding search: finding tokens for a transition's arcs that satisfy its window,
//! inhibitors, guard and output expressions.
//!
//! The search is a depth-first walk over the arcs in declaration order. Each arc's candidates
//! come from a range query on its place's index, narrowed by the window of the tokens chosen
//! so far, so a join against a large place visits only the tokens inside the window. A search
//! may be *anchored* on one new token: only bindings that contain it are looked for, which is
//! what keeps enabling incremental (see `engine`). Every search has a visit budget.

use crate::event::Blocked;
use crate::net::{
    Binding, EvalError, EvalErrorKind, Inhibitor, InhibitorScope, Net, PlaceIdx, Produced,
    Transition,
};
use crate::place::{window_key, PlaceStore};
use crate::time::Time;
use crate::token::{holds_bad_number, Provenance, Token, TokenId};
use smallvec::SmallVec;
use std::sync::Arc;

/// Bindings of up to this many tokens are searched without touching the heap.
pub(crate) const SLOTS_INLINE: usize = 3;

/// A binding that passed every check. What firing it would produce is in the output buffer
/// the search was given (kept by the transition, so that neither a search nor a firing
/// moves or allocates it).
#[derive(Debug, Clone, Default)]
pub(crate) struct Candidate {
    /// The bound tokens' keys in their places (expiry, id), in slot order: the candidate
    /// holds no reference, so the tokens move straight from their places into the record
    /// when it fires. The ids are the provenance of every produced token.
    pub keys: SmallVec<[(Time, TokenId); SLOTS_INLINE]>,
    /// The oldest creation time among the bound tokens (the "oldest evidence" key).
    pub oldest_t: Time,
}

impl Candidate {
    pub fn contains(&self, id: TokenId) -> bool {
        self.keys.iter().any(|k| k.1 == id)
    }
    pub fn ids(&self) -> Provenance {
        self.keys.iter().map(|k| k.1).collect()
    }
}

/// What a candidate binding would produce: output place and token, per output arc.
pub(crate) type Outputs = Vec<(PlaceIdx, Produced)>;

pub(crate) struct Search<'a, 'b> {
    net: &'a Net,
    tr: &'a Transition,
    places: &'a [PlaceStore],
    /// Filled with what the found binding produces (its contents are meaningless otherwise).
    produced: &'b mut Outputs,
    /// Filled with the found binding.
    found: &'b mut Candidate,
    assigned: SmallVec<[Option<&'a Arc<Token>>; SLOTS_INLINE]>,
    fixed: Option<usize>,
    visits: u64,
    visits_max: u64,
    aborted: bool,
    best: Option<Blocked>,
    /// Every inhibiting token that blocked some binding in this search.
    inhibited_by: SmallVec<[TokenId; 2]>,
}

/// A search that found nothing: the most telling reason, and the inhibiting tokens that
/// blocked a binding (the search is worth repeating when one of them leaves).
#[derive(Debug)]
pub(crate) struct Failed {
    pub blocked: Blocked,
    pub inhibited_by: SmallVec<[TokenId; 2]>,
}

impl<'a, 'b> Search<'a, 'b> {
    pub fn new(
        net: &'a Net,
        tr: &'a Transition,
        places: &'a [PlaceStore],
        (produced, found): (&'b mut Outputs, &'b mut Candidate),
        visits_max: u64,
    ) -> Search<'a, 'b> {
        Search {
            net,
            tr,
            places,
            produced,
            found,
            // Built from an array value rather than by `memset`: the search reads it back at
            // once, and a read of memory just `memset` waits for the store to drain.
            assigned: match tr.slots.len() {
                n @ 0..=SLOTS_INLINE => SmallVec::from_buf_and_len([None; SLOTS_INLINE], n),
                n => smallvec::smallvec![None; n],
            },
            fixed: None,
            visits: 0,
            visits_max,
            aborted: false,
            best: None,
            inhibited_by: SmallVec::new(),
        }
    }

    /// The first binding in search order (written to the candidate given), or the deepest
    /// reason there is none.
    pub fn run(mut self, anchor: Option<(PlaceIdx, &'a Arc<Token>)>) -> Result<(), Failed> {
        if self.tr.plain {
            if self.first_binding(anchor) && self.complete() {
                return Ok(());
            }
            // Not the first binding: the walk below looks further, from a clean slate.
            self.assigned.iter_mut().for_each(|a| *a = None);
            self.visits = 0;
            self.best = None;
        }
        match anchor {
            None => {
                if self.dfs(0) {
                    return Ok(());
                }
            }
            // One slot, filled by the anchor: nothing to search, only to check.
            Some((place, tok)) if self.tr.slots.len() == 1 && self.tr.slots[0].place == place => {
                self.assigned[0] = Some(tok);
                if self.complete() {
                    return Ok(());
                }
            }
            Some((place, tok)) => {
                for s in 0..self.tr.slots.len() {
                    if self.tr.slots[s].place != place || self.aborted {
                        continue;
                    }
                    self.fixed = Some(s);
                    self.assigned[s] = Some(tok);
                    let found = self.dfs(0);
                    self.assigned[s] = None;
                    if found {
                        return Ok(());
                    }
                }
            }
        }
        let blocked = self.best.unwrap_or_else(|| Blocked::MissingToken {
            place: self.net.place_name(self.tr.slots[0].place).clone(),
        });
        Err(Failed {
            blocked,
            inhibited_by: self.inhibited_by,
        })
    }

    /// Binds the first binding the walk would try on a plain transition (`Transition::plain`):
    /// the anchor in its slot, and each other slot's place's first token by expiry, the order
    /// the walk visits them in without a window. False, with nothing noted, when that is not
    /// a binding (a place is empty, one token is in two places) or the walk's budget would
    /// stop it first: the walk then finds what it finds, as it would have anyway.
    fn first_binding(&mut self, anchor: Option<(PlaceIdx, &'a Arc<Token>)>) -> bool {
        let slots = &self.tr.slots;
        // An anchor no slot takes binds nothing; the walk says why.
        let taken = anchor.is_none_or(|(place, _)| slots.iter().any(|s| s.place == place));
        if !taken || self.visits_max < slots.len() as u64 {
            return false;
        }
        for (s, slot) in slots.iter().enumerate() {
            let tok = match anchor {
                Some((place, tok)) if place == slot.place => tok,
                _ => match self.places[slot.place.0 as usize].first() {
                    Some(t) => t,
                    None => return false,
                },
            };
            if self.assigned[..s]
                .iter()
                .flatten()
                .any(|a| a.id() == tok.id())
            {
                return false;
            }
            self.assigned[s] = Some(tok);
        }
        true
    }

    fn note(&mut self, b: Blocked) {
        if self.best.as_ref().is_none_or(|old| b.rank() >= old.rank()) {
            self.best = Some(b);
        }
    }

    fn key(&self, t: &Token) -> Time {
        window_key(self.tr.window.as_ref(), t)
    }

    /// The interval of keys a further token may have, given those bound so far.
    fn window_range(&self) -> (Time, Time) {
        let Some(w) = self.tr.window.as_ref() else {
            return (Time(i64::MIN), Time::MAX);
        };
        let mut lo = Time::MAX;
        let mut hi = Time(i64::MIN);
        for t in self.assigned.iter().flatten() {
            let k = self.key(t);
            lo = lo.min(k);
            hi = hi.max(k);
        }
        if lo > hi {
            return (Time(i64::MIN), Time::MAX);
        }
        (hi.minus(w.bound()), lo.plus(w.bound()))
    }

    /// Whether `tok` may fill slot `s`: not already bound elsewhere, and sorted after the
    /// previous slot of the same arc.
    fn admissible(&self, s: usize, tok: &Token) -> bool {
        for (i, a) in self.assigned.iter().enumerate() {
            if i != s && a.is_some_and(|a| a.id() == tok.id()) {
                return false;
            }
        }
        match self.tr.slots[s].prev_same_arc {
            Some(p) => match self.assigned[p as usize] {
                Some(prev) => (self.key(prev), prev.id()) < (self.key(tok), tok.id()),
                None => true,
            },
            None => true,
        }
    }

    fn dfs(&mut self, s: usize) -> bool {
        if s == self.tr.slots.len() {
            return self.complete();
        }
        if self.fixed == Some(s) {
            let Some(tok) = self.assigned[s] else {
                return false;
            };
            let (lo, hi) = self.window_range_without(s);
            let k = self.key(tok);
            if !self.admissible(s, tok) {
                return false;
            }
            if k < lo || k > hi {
                self.note_window(s);
                return false;
            }
            return self.dfs(s + 1);
        }
        let slot = self.tr.slots[s];
        let store: &'a PlaceStore = &self.places[slot.place.0 as usize];
        if store.len() == 0 {
            self.note(Blocked::MissingToken {
                place: self.net.place_name(slot.place).clone(),
            });
            return false;
        }
        let (lo, hi) = self.window_range();
        let mut any = false;
        for tok in store.range(self.tr.window.as_ref(), lo, hi) {
            self.visits += 1;
            if self.visits > self.visits_max {
                self.aborted = true;
                self.note(Blocked::SearchBudget {
                    visits: self.visits_max,
                });
                break;
            }
            if !self.admissible(s, tok) {
                continue;
            }
            any = true;
            self.assigned[s] = Some(tok);
            if self.dfs(s + 1) {
                return true;
            }
            if self.aborted {
                break;
            }
        }
        self.assigned[s] = None;
        if !any && !self.aborted {
            self.note_window(s);
        }
        false
    }

    fn window_range_without(&mut self, s: usize) -> (Time, Time) {
        let keep = self.assigned[s].take();
        let r = self.window_range();
        self.assigned[s] = keep;
        r
    }

    fn note_window(&mut self, s: usize) {
        let place = self.net.place_name(self.tr.slots[s].place).clone();
        match self.tr.window {
            Some(w) => self.note(Blocked::WindowClosed {
                place,
                bound: w.bound(),
            }),
            None => self.note(Blocked::MissingToken { place }),
        }
    }

    /// Whether an inhibitor (the plain ones, or the conditional ones) blocks the binding in
    /// `refs`; the reason is noted. A condition that cannot be evaluated inhibits: failing
    /// safe means not firing.
    fn inhibited(
        &mut self,
        refs: &mut SmallVec<[&'a Token; SLOTS_INLINE]>,
        conditional: bool,
        lo: Time,
        hi: Time,
    ) -> bool {
        let bound = refs.len();
        for inh in &self.tr.inhibitors {
            if inh.when.is_some() != conditional {
                continue;
            }
            let store = &self.places[inh.place.0 as usize];
            let found = match inh.scope {
                InhibitorScope::Any => first_inhibiting(store.iter(), inh, refs, self.tr),
                InhibitorScope::Window => first_inhibiting(
                    store.range(self.tr.window.as_ref(), lo, hi),
                    inh,
                    refs,
                    self.tr,
                ),
            };
            refs.truncate(bound);
            let hit = match found {
                Ok((hit, visits)) => {
                    self.visits += visits;
                    hit
                }
                Err((tokens, error)) => {
                    self.note(Blocked::EvalFailed { tokens, error });
                    return true;
                }
            };
            if let Some(t) = hit {
                if !self.inhibited_by.contains(&t.id()) {
                    self.inhibited_by.push(t.id());
                }
                self.note(Blocked::Inhibited {
                    place: self.net.place_name(inh.place).clone(),
                    token: t.id(),
                    label: t.label_arc().clone(),
                    scope: inh.scope,
                });
                return true;
            }
        }
        false
    }

    fn complete(&mut self) -> bool {
        let mut refs: SmallVec<[&Token; SLOTS_INLINE]> =
            self.assigned.iter().flatten().map(|t| &***t).collect();
        // Plain inhibitors cost a look-up: they go first. Conditional ones cost an
        // evaluation per token in the place: they go after the guard, which is usually the
        // more selective test.
        let inhibitors = !self.tr.inhibitors.is_empty();
        let (lo, hi) = if inhibitors {
            self.window_range()
        } else {
            (Time::ZERO, Time::ZERO)
        };
        if inhibitors && self.inhibited(&mut refs, false, lo, hi) {
            return false;
        }
        if let Some(g) = &self.tr.guard {
            let b = Binding {
                tokens: &refs,
                vars: &self.tr.vars,
            };
            let verdict = g.eval(&b);
            let ids = || refs.iter().map(|t| t.id()).collect::<Provenance>();
            match verdict {
                Ok(true) => {}
                Ok(false) => {
                    let tokens = ids();
                    self.note(Blocked::GuardFalse { tokens });
                    return false;
                }
                Err(error) => {
                    let tokens = ids();
                    self.note(Blocked::EvalFailed { tokens, error });
                    return false;
                }
            }
        }
        if inhibitors && self.inhibited(&mut refs, true, lo, hi) {
            return false;
        }
        let b = Binding {
            tokens: &refs,
            vars: &self.tr.vars,
        };
        let ids = || refs.iter().map(|t| t.id()).collect::<Provenance>();
        self.produced.clear();
        for (p, out) in &self.tr.outputs {
            match out.produce_into(&b, *p, self.produced) {
                Ok(true) => {
                    let checked = match self.produced.last() {
                        Some((_, pr)) => self.check_produced(*p, pr),
                        None => Ok(()),
                    };
                    if let Err(error) = checked {
                        let tokens = ids();
                        self.note(Blocked::EvalFailed { tokens, error });
                        return false;
                    }
                }
                Ok(false) => {}
                Err(error) => {
                    let tokens = ids();
                    self.note(Blocked::EvalFailed { tokens, error });
                    return false;
                }
            }
        }
        if let Some(full) = self.full_output(self.produced) {
            self.note(Blocked::OutputPlaceFull {
                place: self.net.place_name(full).clone(),
            });
            return false;
        }
        // One pass for the keys and the oldest evidence, written where the candidate is kept.
        let found = &mut *self.found;
        found.keys.clear();
        let mut oldest_t = Time::MAX;
        for t in &refs {
            found.keys.push((t.expiry(), t.id()));
            oldest_t = oldest_t.min(t.t());
        }
        found.oldest_t = oldest_t;
        true
    }

    /// A produced token must be as valid as an input: confidence in [0, 1], positive ttl,
    /// and the target place's schema satisfied.
    fn check_produced(&self, p: PlaceIdx, pr: &Produced) -> Result<(), EvalError> {
        if !(0.0..=1.0).contains(&pr.confidence) {
            let detail = format!("produced confidence {} is outside [0, 1]", pr.confidence);
            return Err(EvalError::new(EvalErrorKind::OutOfRange, detail));
        }
        if pr.ttl.0 <= 0 {
            let detail = "produced ttl must be greater than zero";
            return Err(EvalError::new(EvalErrorKind::OutOfRange, detail));
        }
        // A number no worker or picture can use (a division by zero in an expression, a
        // position beyond the frame) is refused as it would be from outside.
        for (name, v) in pr.payload.iter() {
            if holds_bad_number(v) {
                let detail = format!(
                    "produced payload field `{name}` holds a number that is not finite, or {}",
                    crate::Position::plausible_rule()
                );
                return Err(EvalError::new(EvalErrorKind::OutOfRange, detail));
            }
        }
        let def = &self.net.places[p.0 as usize];
        for (field, kind) in &self.net.schemas[p.0 as usize] {
            if !field.get(&pr.payload).is_some_and(|v| v.fits(*kind)) {
                let field = field.name();
                let detail = format!(
                    "place `{}` needs payload field `{field}` of type {}",
                    def.name,
                    kind.name()
                );
                return Err(EvalError::new(EvalErrorKind::TypeMismatch, detail));
            }
        }
        Ok(())
    }

    /// The first output place that would overflow its capacity if this binding fired.
    fn full_output(&self, produced: &[(PlaceIdx, Produced)]) -> Option<PlaceIdx> {
        for (i, (p, _)) in produced.iter().enumerate() {
            // Almost always there is room for everything: no need to count.
            let room = self.net.places[p.0 as usize]
                .capacity
                .saturating_sub(self.places[p.0 as usize].len());
            if room >= produced.len() {
                continue;
            }
            if produced[..i].iter().any(|(q, _)| q == p) {
                continue;
            }
            let adding = produced.iter().filter(|(q, _)| q == p).count();
            let removing = self
                .tr
                .slots
                .iter()
                .filter(|s| s.consume && s.place == *p)
                .count();
            let len = self.places[p.0 as usize].len();
            if len + adding > self.net.places[p.0 as usize].capacity + removing {
                return Some(*p);
            }
        }
        None
    }
}

/// The inhibiting token found, if any, and how many tokens were examined.
type Inhibiting<'t> = (Option<&'t Arc<Token>>, u64);

/// The first token of an inhibitor place that inhibits the binding in `refs` (its tokens
/// come first; the candidate inhibitor is bound after them), with how many were examined.
fn first_inhibiting<'t>(
    tokens: impl Iterator<Item = &'t Arc<Token>>,
    inh: &Inhibitor,
    refs: &mut SmallVec<[&'t Token; SLOTS_INLINE]>,
    tr: &Transition,
) -> Result<Inhibiting<'t>, (Provenance, EvalError)> {
    let mut tokens = tokens;
    let Some(when) = &inh.when else {
        return Ok((tokens.next(), 0));
    };
    let bound = refs.len();
    let mut visits = 0;
    for t in tokens {
        visits += 1;
        refs.truncate(bound);
        refs.push(t);
        let b = Binding {
            tokens: refs,
            vars: &tr.vars,
        };
        match when.eval(&b) {
            Ok(false) => {}
            Ok(true) => return Ok((Some(t), visits)),
            Err(error) => return Err((refs.iter().map(|t| t.id()).collect(), error)),
        }
    }
    Ok((None, visits))
}

#[cfg(test)]
mod tests {
    //! The plain transitions' shortcut (`Search::first_binding`) against the walk alone: the
    //! same event stream, firing by firing, over seeded random traffic that reaches each way
    //! the first binding is not one (an empty place, one token in two places, an output that
    //! yields nothing or fails, a full output place, a budget of one visit).
    use crate::engine::{Config, Engine};
    use crate::net::{Binding, Net, NetBuilder, PlaceDef, Produced, TransitionDef};
    use crate::time::{Span, Time};
    use crate::token::{Payload, TokenDraft, TokenHead, Topic};
    use crate::value::Value;

    fn net() -> Net {
        let out = |label: &'static str| {
            let head = TokenHead::new(label, Vec::new(), "t");
            move |b: &Binding<'_>| {
                // The first bound token's `n` decides: 0 yields nothing, 1 an invalid token.
                let n = match b.tokens[0].payload().get("n") {
                    Some(Value::Int(n)) => *n,
                    _ => -1,
                };
                Ok((n != 0).then(|| Produced {
                    head: head.clone(),
                    confidence: if n == 1 { 2.0 } else { 1.0 },
                    ttl: Span(5_000_000),
                    payload: Payload::default(),
                }))
            }
        };
        NetBuilder::new("plain")
            // One topic puts a token in both `a` and `b`.
            .place(PlaceDef::new("a").subscribe("x").subscribe("a"))
            .place(PlaceDef::new("b").subscribe("x").subscribe("b"))
            .place(PlaceDef::new("c").subscribe("c"))
            .place(PlaceDef::new("ab").capacity(3))
            .place(PlaceDef::new("done"))
            .transition(
                TransitionDef::new("join")
                    .input("a", "p", 1)
                    .input("b", "q", 1)
                    .output("ab", out("AB")),
            )
            .transition(
                TransitionDef::new("use")
                    .input("ab", "r", 1)
                    .read("c", "s")
                    .output("done", out("D")),
            )
            .build()
            .expect("valid")
    }

    fn run(plain: bool, seed: u64, visits: u64) -> Vec<crate::event::Event> {
        let mut net = net();
        for t in &mut net.transitions {
            t.plain &= plain;
        }
        let config = Config {
            search_visits_max: visits,
            ..Config::default()
        };
        let mut engine = Engine::new(net, config);
        let mut x = seed | 1;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let mut now = 0i64;
        let mut events = Vec::new();
        for _ in 0..400 {
            now += (next() % 700_000) as i64;
            let topic = ["x", "a", "b", "c"][(next() % 4) as usize];
            let n = (next() % 4) as i64;
            let draft = TokenDraft {
                head: TokenHead::new("In", vec![Topic::new(topic)], "s"),
                confidence: 1.0,
                t: Time(now),
                ttl: Span(1_000_000 + (next() % 4_000_000) as i64),
                payload: Payload::new(vec![("n".into(), Value::Int(n))]),
            };
            let _ = engine.inject(Time(now), draft);
            events.extend(engine.take_events());
        }
        events
    }

    #[test]
    fn the_shortcut_gives_the_walks_event_stream() {
        let mut fired = 0;
        for seed in 1..=20 {
            for visits in [1, 2, 1_000_000] {
                let (ours, walk) = (run(true, seed, visits), run(false, seed, visits));
                assert_eq!(ours, walk, "seed {seed}, visits {visits}");
                fired += ours
                    .iter()
                    .filter(|e| matches!(e.body, crate::event::EventBody::Fired(_)))
                    .count();
            }
        }
        assert!(fired > 1_000, "the traffic fires the transitions ({fired})");
    }
}
