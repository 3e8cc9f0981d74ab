//! The engine: the marking of a net over time, and the firing rule.
//!
//! Callers push inputs with the current time ([`Engine::publish`], [`Engine::advance`]) and
//! drain events ([`Engine::take_events`]); the engine never reads a clock and does no I/O.
//!
//! Enabling is incremental. After every call the engine runs to *quiescence*: no transition
//! is enabled. From a quiescent marking, a binding can only become enabled through a token
//! that arrived since (a new input or a produced token), or through an inhibiting token that
//! left. So each new token is queued as an *anchor* on the transitions that bind from its
//! place, and only those transitions are searched, only for bindings that contain the anchor.
//! A search that an inhibiting token blocked is *parked* with that token's id; when the token
//! leaves, exactly those searches are taken up again. Nothing else is ever re-examined (the
//! property test checks the result against a fresh full search after every input).

use crate::authority::{gate, Admitted, Authority, AuthorityRole};
use crate::event::{Alternatives, Blocked, DropReason, Event, EventBody, Firing};
use crate::net::{ChoicePolicy, Net, PlaceIdx, TransitionIdx};
use crate::place::PlaceStore;
use crate::rng::SplitMix64;
use crate::search::{Candidate, Outputs, Search};
use crate::time::{Span, Time};
use crate::token::{Provenance, Token, TokenDraft, TokenId};
use crate::Error;
use std::collections::VecDeque;
use std::hash::Hasher;
use std::sync::Arc;

/// Bounds and the seed. Every bound that is reached is recorded as a `bound_reached` event.
#[derive(Clone, Debug)]
pub struct Config {
    /// Seed of the `random` choice policy.
    pub seed: u64,
    /// Firings per call to `advance` (and per expiry instant) before the engine stops and
    /// reports; protects against nets that never quiesce.
    pub steps_max: u64,
    /// Candidate tokens one search may visit.
    pub search_visits_max: u64,
    /// Pending anchors per transition; the oldest are dropped (and reported) beyond this.
    pub anchors_max: usize,
    /// Record a `not_fired` event whenever an examination finds no binding.
    pub record_not_fired: bool,
}

// The engine clock starts at `Time::ZERO`: callers give times relative to their epoch.

impl Default for Config {
    fn default() -> Self {
        Config {
            seed: 0,
            steps_max: 100_000,
            search_visits_max: 1_000_000,
            anchors_max: 100_000,
            record_not_fired: true,
        }
    }
}

/// How far ahead of the engine's clock an input's own time `t` may lie: a sensor's clock
/// or another node's may run a little ahead of this one, never a minute. Without a bound one
/// report dated far ahead pinned its track (every real report was older) and wrote its CoT
/// times out of range (an outsider's find).
pub const AHEAD_MAX: Span = Span(60_000_000);

/// A search blocked by inhibiting tokens: its anchor (`None`: a full search) and the tokens.
type Parked = (
    Option<(PlaceIdx, Time, TokenId)>,
    smallvec::SmallVec<[TokenId; 2]>,
);

#[derive(Clone, Debug, Default)]
struct TransitionState {
    /// New tokens still to be searched from: place, expiry and id (a key, not a reference).
    anchors: VecDeque<(PlaceIdx, Time, TokenId)>,
    full_search: bool,
    dirty: bool,
    /// The candidate binding, written in place by the search that found it (a search
    /// returning it would have it copied straight after writing it, which stalls).
    found: Candidate,
    /// Whether `found` is a live candidate.
    has_candidate: bool,
    /// What the candidate would produce (reused from one candidate to the next).
    produced: Outputs,
    /// Searches that an inhibiting token blocked, kept until one of those tokens leaves:
    /// an anchor (or `None` for a full search) and the tokens that inhibited it.
    parked: Vec<Parked>,
}

impl TransitionState {
    fn candidate(&self) -> Option<&Candidate> {
        self.has_candidate.then_some(&self.found)
    }
}

/// Appends an event to the record (a function of the record alone, so that it can be called
/// while other parts of the engine are borrowed).
fn record(events: &mut Vec<Event>, seq: &mut u64, t: Time, body: EventBody) {
    events.push(Event { seq: *seq, t, body });
    *seq += 1;
}

/// Queues transition `t` for examination, once.
fn mark(state: &mut [TransitionState], dirty: &mut Vec<TransitionIdx>, t: TransitionIdx) {
    let st = &mut state[t.0 as usize];
    if !st.dirty {
        st.dirty = true;
        dirty.push(t);
    }
}

/// A running net. Cloning one is cheap next to running it (the net itself is shared): a
/// verifier branches from a state by cloning it.
#[derive(Clone, Debug)]
pub struct Engine {
    net: Arc<Net>,
    config: Config,
    places: Vec<PlaceStore>,
    state: Vec<TransitionState>,
    dirty: Vec<TransitionIdx>,
    /// Transitions with a candidate binding, sorted (a vector: it is small and churns on
    /// every firing, which a tree would pay for in allocations).
    enabled: Vec<TransitionIdx>,
    clock: Time,
    /// A lower bound on the earliest expiry in any place, so that advancing the clock does
    /// not look at every place each time.
    expiry_floor: Time,
    next_id: u64,
    firings: u64,
    seq: u64,
    rng: SplitMix64,
    events: Vec<Event>,
    /// Decides what enters authority places from outside; none admits nothing there.
    authority: Option<Box<dyn Authority>>,
    /// Changes of net applied so far (`change_net`): the version of the net now running.
    version: u32,
}

impl Engine {
    pub fn new(net: Net, config: Config) -> Engine {
        let places = net
            .needs_created_index
            .iter()
            .map(|c| PlaceStore::new(*c))
            .collect();
        let state = (0..net.transitions.len())
            .map(|_| TransitionState::default())
            .collect();
        Engine {
            rng: SplitMix64::new(config.seed),
            net: Arc::new(net),
            config,
            places,
            state,
            dirty: Vec::new(),
            enabled: Vec::new(),
            clock: Time::ZERO,
            expiry_floor: Time::MAX,
            next_id: 1,
            firings: 0,
            seq: 0,
            events: Vec::new(),
            authority: None,
            version: 0,
        }
    }

    /// Runs `net` from now on, at the engine's clock: every live token of a place the new
    /// net still has (by name) is carried over as it is (same id, provenance, expiry) and
    /// searched again under the new net's guards and windows, as if it had just arrived;
    /// the tokens of places it no longer has leave, named in the [`EventBody::NetChanged`]
    /// event that marks the change in the record, and so do those of a place the new net
    /// makes an authority place that the old did not (nothing enters an authority place but
    /// through the gate), and those the new place's door refuses (its schema, its bound on a
    /// token's life, its room). The clock, the token counter, the choice
    /// policy's stream and the authority stay. Returns the new version.
    pub fn change_net(&mut self, net: Net) -> u32 {
        let live: Vec<(Arc<str>, Arc<Token>, bool)> = self
            .net
            .places
            .iter()
            .zip(&self.places)
            .flat_map(|(d, s)| {
                s.iter()
                    .map(move |t| (d.name.clone(), t.clone(), d.authority.is_some()))
            })
            .collect();
        let places = net
            .needs_created_index
            .iter()
            .map(|c| PlaceStore::new(*c))
            .collect();
        self.state = (0..net.transitions.len())
            .map(|_| TransitionState::default())
            .collect();
        self.places = places;
        self.net = Arc::new(net);
        self.dirty.clear();
        self.enabled.clear();
        self.expiry_floor = Time::MAX;
        self.version += 1;
        let mut left = Vec::new();
        let mut carried = 0u64;
        for (place, token, was_authority) in live {
            let to = self.net.place_index(&place).and_then(|p| {
                let is_authority = self.net.places[p.0 as usize].authority.is_some();
                crate::authority::carried(was_authority, is_authority).map(|a| (p, a))
            });
            // Carried through the new place's door as if it had just arrived: a net change
            // that bounds a place's tokens' life, schema or room holds those already there
            // to it (an outside review's radar token of 10^9 s stayed on TAK through a change
            // that capped the place at 600 s).
            match to.filter(|(p, _)| self.admit(*p, &token).is_ok()) {
                Some((p, admitted)) => {
                    self.place_input(p, &token, &admitted);
                    carried += 1;
                }
                // Gone from the new net, an authority place of it the token was never
                // admitted to, or refused at the new place's door.
                None => left.push((token.id(), place)),
            }
        }
        self.emit(EventBody::NetChanged {
            net: self.net.name.clone(),
            version: self.version,
            carried,
            left,
        });
        self.run_to_quiescence();
        self.version
    }

    /// How many times the net was changed (0: the net the engine started with).
    pub fn net_version(&self) -> u32 {
        self.version
    }

    /// Installs the authority that decides which outside tokens enter the net's authority
    /// places. Without one, those places admit nothing from outside.
    pub fn with_authority(mut self, authority: Box<dyn Authority>) -> Engine {
        self.authority = Some(authority);
        self
    }

    /// The installed authority, for its owner to update (its key registry, say).
    pub fn authority_mut(&mut self) -> Option<&mut (dyn Authority + 'static)> {
        self.authority.as_deref_mut()
    }

    pub fn net(&self) -> &Net {
        &self.net
    }
    /// The last time the engine was advanced to.
    pub fn now(&self) -> Time {
        self.clock
    }
    pub fn firings(&self) -> u64 {
        self.firings
    }

    /// Takes the events recorded since the last call, as a vector of their own: the engine's
    /// buffer goes with them and the next event starts a new one. On a path taken per input,
    /// [`Engine::drain_events`] keeps the buffer.
    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }
    /// The events recorded since the last call, moved out one by one; the engine keeps its
    /// buffer's capacity, so an engine that runs for long stops allocating for its record once
    /// it has seen its largest step (a vector taken whole regrows from nothing each time).
    pub fn drain_events(&mut self) -> std::vec::Drain<'_, Event> {
        self.events.drain(..)
    }
    /// Makes room in the record for `additional` more events before a step that will record
    /// them (a replay, a run to quiescence from a large marking): the buffer then grows once,
    /// not by doubling and copying everything recorded so far on the way (issue 22: the
    /// growth was a tenth of a fork/join run's instructions).
    pub fn reserve_record(&mut self, additional: usize) {
        self.events.reserve(additional);
    }
    /// Discards the pending events (for callers that only count, such as benchmarks).
    pub fn clear_events(&mut self) -> usize {
        let n = self.events.len();
        self.events.clear();
        n
    }

    /// Records that something at the edge could not become a token (a malformed line, a
    /// packet that did not decode), so the record shows it even though nothing entered.
    pub fn reject_input(&mut self, now: Time, origin: &str, reason: &str) -> Result<(), Error> {
        self.advance(now)?;
        self.emit(EventBody::InputRejected {
            origin: origin.to_string(),
            reason: reason.to_string(),
        });
        Ok(())
    }

    /// Puts a token straight into a place, bypassing topics: the initial marking of a net
    /// (and, later, a marking rebuilt from a store). Nothing fires until the next `advance`.
    /// Checked and recorded like any input.
    pub fn mark(&mut self, place: &str, draft: TokenDraft) -> Result<TokenId, Error> {
        let token = self.new_input(draft)?;
        let id = token.id();
        let Some(p) = self.net.place_index(place) else {
            return Err(self.dropped(token, DropReason::NoSubscriber));
        };
        let admitted = match self.authorise(&token, &[p]) {
            Ok(a) => a,
            Err(reason) => return Err(self.dropped(token, reason)),
        };
        if let Err(reason) = self.admit(p, &token) {
            return Err(self.dropped(token, reason));
        }
        self.place_input(p, &token, &admitted);
        self.observed(&token);
        let places = smallvec::smallvec![self.net.place_name(p).clone()];
        self.emit(EventBody::TokenEntered { token, places });
        Ok(id)
    }

    /// Publishes `draft` and then runs the net to quiescence at `now`.
    pub fn inject(&mut self, now: Time, draft: TokenDraft) -> Result<TokenId, Error> {
        let r = self.publish(now, draft);
        self.run_to_quiescence();
        r
    }

    /// Delivers `draft` to every place that subscribes to one of its topics, without firing
    /// yet (several tokens of the same instant can be published before one `advance`).
    /// Expiries due before `now` are processed first, with their consequences.
    pub fn publish(&mut self, now: Time, draft: TokenDraft) -> Result<TokenId, Error> {
        self.advance(now)?;
        let token = self.new_input(draft)?;
        let id = token.id();
        let targets = self.subscribers(&token);
        if targets.is_empty() {
            return Err(self.dropped(token, DropReason::NoSubscriber));
        }
        let admitted = match self.authorise(&token, &targets) {
            Ok(a) => a,
            Err(reason) => return Err(self.dropped(token, reason)),
        };
        let mut placed = smallvec::SmallVec::new();
        let mut last_drop = None;
        for p in targets {
            match self.admit(p, &token) {
                Ok(()) => {
                    self.place_input(p, &token, &admitted);
                    placed.push(self.net.place_name(p).clone());
                }
                Err(reason) => last_drop = Some(self.dropped(token.clone(), reason)),
            }
        }
        if placed.is_empty() {
            return Err(last_drop.unwrap_or(Error::Dropped {
                token: id,
                reason: DropReason::NoSubscriber,
            }));
        }
        self.observed(&token);
        self.emit(EventBody::TokenEntered {
            token,
            places: placed,
        });
        Ok(id)
    }

    /// Moves time forward to `now`: expires tokens at their exact expiry instants (running
    /// the net to quiescence at each), then runs it to quiescence at `now`.
    pub fn advance(&mut self, now: Time) -> Result<(), Error> {
        if now < self.clock {
            return Err(Error::TimeWentBackwards {
                now,
                clock: self.clock,
            });
        }
        while let Some(next) = self.next_expiry(now) {
            self.clock = next;
            self.expire(next);
            self.run_to_quiescence();
        }
        self.clock = now;
        self.run_to_quiescence();
        Ok(())
    }

    /// Every live token with its place, in place order, each place's tokens by expiry:
    /// [`Engine::marking`] without copying it (the verifier keys every state by it).
    pub fn live(&self) -> impl Iterator<Item = (&Arc<str>, &Arc<Token>)> + '_ {
        self.net
            .places
            .iter()
            .zip(&self.places)
            .flat_map(|(d, s)| s.iter().map(move |t| (&d.name, t)))
    }

    /// The live tokens of every place, in place order, each place's tokens by expiry.
    pub fn marking(&self) -> Vec<(Arc<str>, Vec<Arc<Token>>)> {
        self.net
            .places
            .iter()
            .zip(&self.places)
            .map(|(d, s)| (d.name.clone(), s.iter().cloned().collect()))
            .collect()
    }

    /// The live tokens of one place, by expiry.
    pub fn tokens_in(&self, place: &str) -> Vec<Arc<Token>> {
        match self.net.place_index(place) {
            Some(p) => self.places[p.0 as usize].iter().cloned().collect(),
            None => Vec::new(),
        }
    }

    /// Feeds `h` what, beyond the marking, decides what the engine does next: each
    /// transition's candidate binding, whether it must search afresh, the new tokens it has
    /// yet to search from, the searches parked on inhibiting tokens, and the random choice's
    /// state. A transition keeps its candidate while new tokens queue behind it, so two
    /// engines with one marking reached in different orders can fire differently: an
    /// explorer that merged states by their marking alone merged states that differ in what
    /// they do next (an outsider saw the verifier's counts change with its thread count).
    /// Tokens are given by `name`, the caller's canonical naming of live tokens; one no
    /// longer live is left out, as the engine itself skips it.
    pub fn hash_schedule(&self, name: &dyn Fn(TokenId) -> Option<u64>, h: &mut dyn Hasher) {
        for (i, st) in self.state.iter().enumerate() {
            h.write_usize(i);
            h.write_u8(u8::from(st.has_candidate) | u8::from(st.full_search) << 1);
            if st.has_candidate {
                for k in &st.found.keys {
                    h.write_u64(name(k.1).unwrap_or(u64::MAX));
                }
            }
            h.write_u8(0xA0);
            for &(p, _, id) in &st.anchors {
                if let Some(n) = name(id) {
                    h.write_u32(p.0);
                    h.write_u64(n);
                }
            }
            h.write_u8(0xA1);
            for (anchor, inhibitors) in &st.parked {
                match anchor.and_then(|(_, _, id)| name(id)) {
                    Some(n) => h.write_u64(n),
                    None if anchor.is_none() => h.write_u64(u64::MAX - 1),
                    // A parked anchor whose token has gone wakes to nothing.
                    None => continue,
                }
                for &id in inhibitors {
                    h.write_u64(name(id).unwrap_or(u64::MAX));
                }
                h.write_u8(0xA2);
            }
        }
        h.write_u64(self.rng.peek());
    }

    /// Why `transition` cannot fire now (`Err`), or the tokens it would bind (`Ok`). Used to
    /// explain a marking; it changes nothing. `None` for an unknown transition.
    pub fn why_not(&self, transition: &str) -> Option<Result<Vec<TokenId>, Blocked>> {
        let ti = self.net.transition_index(transition)?;
        let tr = &self.net.transitions[ti.0 as usize];
        let (mut produced, mut found) = (Vec::new(), Candidate::default());
        let visits = self.config.search_visits_max;
        let s = Search::new(
            &self.net,
            tr,
            &self.places,
            (&mut produced, &mut found),
            visits,
        );
        Some(
            s.run(None)
                .map(|()| found.ids().to_vec())
                .map_err(|f| f.blocked),
        )
    }

    /// Shows the installed authority a token that entered the net.
    fn observed(&mut self, token: &Arc<Token>) {
        if let Some(a) = self.authority.as_mut() {
            a.observe(self.clock, token);
        }
    }

    fn emit(&mut self, body: EventBody) {
        record(&mut self.events, &mut self.seq, self.clock, body);
    }

    /// Gives an input draft its id and checks it: valid, and not stale at the current time.
    /// A refused draft is recorded as a dropped token.
    fn new_input(&mut self, draft: TokenDraft) -> Result<Arc<Token>, Error> {
        let id = TokenId(self.next_id);
        self.next_id += 1;
        // The net's own labels never come from outside: checked here, in the one function
        // every outside token is made by (`mark` and `publish`).
        let problem = self.net.draft_problem(&draft);
        let token = Arc::new(draft.into_token(id, Provenance::new()));
        if let Some(problem) = problem {
            return Err(self.dropped(token, DropReason::Invalid { problem }));
        }
        if token.expiry() <= self.clock {
            let reason = DropReason::ExpiredOnArrival {
                expiry: token.expiry(),
            };
            return Err(self.dropped(token, reason));
        }
        if token.t() > self.clock.plus(AHEAD_MAX) {
            let reason = DropReason::DatedAhead {
                t: token.t(),
                now: self.clock,
            };
            return Err(self.dropped(token, reason));
        }
        Ok(token)
    }

    fn dropped(&mut self, token: Arc<Token>, reason: DropReason) -> Error {
        let err = Error::Dropped {
            token: token.id(),
            reason: reason.clone(),
        };
        self.emit(EventBody::TokenDropped { token, reason });
        err
    }

    fn subscribers(&self, token: &Token) -> smallvec::SmallVec<[PlaceIdx; 4]> {
        self.net.subscribers(token.topics())
    }

    /// The authority check of an outside token bound for `targets`: the one path by which
    /// anything from outside reaches an authority place (`mark` and `publish` call it, and
    /// place what it admits with its witness only).
    fn authorise(&mut self, token: &Token, targets: &[PlaceIdx]) -> Result<Admitted, DropReason> {
        let mut authority = self.authority.take();
        let roles: smallvec::SmallVec<[(Arc<str>, Option<&AuthorityRole>); 4]> = targets
            .iter()
            .map(|p| {
                let def = &self.net.places[p.0 as usize];
                (def.name.clone(), def.authority.as_ref())
            })
            .collect();
        let live = |place: &str, id: TokenId| {
            let p = self.net.place_index(place)?;
            self.places[p.0 as usize]
                .iter()
                .find(|t| t.id() == id)
                .cloned()
        };
        let verdict = gate(self.clock, token, &roles, authority.as_mut(), &live);
        self.authority = authority;
        verdict.map_err(|(place, r)| DropReason::Unauthorised {
            place,
            kind: r.kind,
            detail: Arc::from(r.detail),
        })
    }

    /// Places an outside token; only [`Engine::authorise`]'s witness lets it.
    fn place_input(&mut self, p: PlaceIdx, token: &Arc<Token>, _: &Admitted) {
        self.place_token(p, token);
    }

    /// Whether place `p` accepts `token` from outside: room left, a life no longer than the
    /// place allows (a sensor report that lived for years held its track on every picture:
    /// an outsider's flood), and the schema satisfied.
    fn admit(&self, p: PlaceIdx, token: &Token) -> Result<(), DropReason> {
        let def = &self.net.places[p.0 as usize];
        if self.places[p.0 as usize].len() >= def.capacity {
            return Err(DropReason::PlaceFull {
                place: def.name.clone(),
                capacity: def.capacity,
            });
        }
        match self.net.place_refuses(p, token.ttl(), token.payload()) {
            Some(reason) => Err(reason),
            None => Ok(()),
        }
    }

    fn mark_dirty(&mut self, t: TransitionIdx) {
        mark(&mut self.state, &mut self.dirty, t);
    }

    /// Puts a token in a place and tells the transitions that care.
    fn place_token(&mut self, p: PlaceIdx, token: &Arc<Token>) {
        let pi = p.0 as usize;
        self.places[pi].insert(token.clone());
        let (expiry, id) = (token.expiry(), token.id());
        self.expiry_floor = self.expiry_floor.min(expiry);
        // The net is borrowed apart from the state it describes, so the loops below index
        // the state directly.
        let net = &*self.net;
        let mut overflowed = 0;
        for &t in &net.users[pi] {
            let st = &mut self.state[t.0 as usize];
            st.anchors.push_back((p, expiry, id));
            if st.anchors.len() > self.config.anchors_max {
                st.anchors.pop_front();
                overflowed += 1;
            }
            // A transition that already has a candidate keeps it: new anchors queue behind
            // it and are searched once it has fired or lost it.
            if !st.has_candidate {
                mark(&mut self.state, &mut self.dirty, t);
            }
        }
        for &t in &net.inhibited[pi] {
            if self.state[t.0 as usize].has_candidate {
                mark(&mut self.state, &mut self.dirty, t);
            }
        }
        for _ in 0..overflowed {
            let limit = self.config.anchors_max as u64;
            self.emit(EventBody::BoundReached {
                bound: "anchors_max",
                limit,
            });
        }
    }

    /// Tells the transitions that care that a token has left place `p` (already removed).
    fn token_left(&mut self, p: PlaceIdx, id: TokenId) {
        let pi = p.0 as usize;
        let net = &*self.net;
        // A binding refused because `p` was full is searched again once there is room.
        if self.places[pi].len() + 1 == net.places[pi].capacity {
            for &t in &net.producers[pi] {
                self.state[t.0 as usize].full_search = true;
                mark(&mut self.state, &mut self.dirty, t);
            }
        }
        for &t in &net.users[pi] {
            let uses = self.state[t.0 as usize]
                .candidate()
                .is_some_and(|c| c.contains(id));
            if uses {
                mark(&mut self.state, &mut self.dirty, t);
            }
        }
        // Only the searches this token blocked can succeed now that it is gone: they are
        // taken up again, and nothing else is.
        for i in 0..self.net.inhibited[p.0 as usize].len() {
            let t = self.net.inhibited[p.0 as usize][i];
            let st = &mut self.state[t.0 as usize];
            if !st.parked.iter().any(|e| e.1.contains(&id)) {
                continue;
            }
            let (wake, keep): (Vec<Parked>, Vec<Parked>) = std::mem::take(&mut st.parked)
                .into_iter()
                .partition(|e| e.1.contains(&id));
            st.parked = keep;
            // Woken anchors are older than the queued ones: they go first, in their order.
            for (anchor, _) in wake.into_iter().rev() {
                match anchor {
                    Some(a) => st.anchors.push_front(a),
                    None => st.full_search = true,
                }
            }
            self.mark_dirty(t);
        }
    }

    /// The earliest expiry at or before `until`, if any.
    fn next_expiry(&mut self, until: Time) -> Option<Time> {
        if self.expiry_floor > until {
            return None;
        }
        let next = self.places.iter().filter_map(|p| p.first_expiry()).min();
        self.expiry_floor = next.unwrap_or(Time::MAX);
        next.filter(|e| *e <= until)
    }

    fn expire(&mut self, now: Time) {
        for pi in 0..self.places.len() {
            let p = PlaceIdx(pi as u32);
            for tok in self.places[pi].expire_until(now) {
                self.emit(EventBody::Expired {
                    token: tok.id(),
                    label: tok.label_arc().clone(),
                    place: self.net.place_name(p).clone(),
                });
                self.token_left(p, tok.id());
            }
        }
    }

    fn run_to_quiescence(&mut self) {
        let mut steps = 0u64;
        loop {
            self.examine_dirty();
            let Some(chosen) = self.choose() else {
                return;
            };
            self.fire(chosen);
            steps += 1;
            if steps >= self.config.steps_max {
                let limit = self.config.steps_max;
                self.emit(EventBody::BoundReached {
                    bound: "steps_max",
                    limit,
                });
                return;
            }
        }
    }

    fn examine_dirty(&mut self) {
        let mut dirty = std::mem::take(&mut self.dirty);
        dirty.sort_unstable();
        for &t in &dirty {
            self.state[t.0 as usize].dirty = false;
            self.examine(t);
        }
        dirty.clear();
        // Reuse the allocation; examining never marks anything dirty.
        self.dirty = dirty;
    }

    /// Finds the transition's candidate binding: a full search if one was asked for, then
    /// one search per pending anchor, oldest first, dropping anchors that bind nothing.
    fn examine(&mut self, ti: TransitionIdx) {
        let i = ti.0 as usize;
        let tr = &self.net.transitions[i];
        let visits = self.config.search_visits_max;
        let mut found = false;
        // Each search that finds nothing is recorded as it ends (the closure borrows only
        // the record, so the transition's state stays open meanwhile).
        let (events, seq, clock) = (&mut self.events, &mut self.seq, self.clock);
        let record_not_fired = self.config.record_not_fired;
        let mut report = |prompted_by: Option<TokenId>, reason: Blocked| {
            let mut push = |body| record(events, seq, clock, body);
            if let Blocked::SearchBudget { visits } = reason {
                push(EventBody::BoundReached {
                    bound: "search_visits_max",
                    limit: visits,
                });
            }
            // A firing held back by a full place is a bound being hit, like a search budget:
            // recorded always, so that whoever checks boundedness sees it.
            if record_not_fired || matches!(reason, Blocked::OutputPlaceFull { .. }) {
                push(EventBody::NotFired {
                    transition: tr.name.clone(),
                    prompted_by,
                    reason,
                });
            }
        };
        let st = &mut self.state[i];
        st.has_candidate = false;
        if st.full_search {
            let out = (&mut st.produced, &mut st.found);
            match Search::new(&self.net, tr, &self.places, out, visits).run(None) {
                Ok(()) => found = true,
                Err(f) => {
                    st.full_search = false;
                    if !f.inhibited_by.is_empty() {
                        st.parked.push((None, f.inhibited_by));
                    }
                    report(None, f.blocked);
                }
            }
        }
        while !found {
            let Some(&(p, expiry, id)) = st.anchors.front() else {
                break;
            };
            let Some(tok) = self.places[p.0 as usize].get(expiry, id) else {
                // Consumed or expired since it arrived.
                st.anchors.pop_front();
                continue;
            };
            let out = (&mut st.produced, &mut st.found);
            let search = Search::new(&self.net, tr, &self.places, out, visits);
            match search.run(Some((p, tok))) {
                Ok(()) => found = true,
                Err(f) => {
                    if !f.inhibited_by.is_empty() {
                        st.parked.push((Some((p, expiry, id)), f.inhibited_by));
                    }
                    report(Some(id), f.blocked);
                    st.anchors.pop_front();
                }
            }
        }
        let enabled = found;
        st.has_candidate = found;
        match (self.enabled.binary_search(&ti), enabled) {
            (Err(at), true) => self.enabled.insert(at, ti),
            (Ok(at), false) => {
                self.enabled.remove(at);
            }
            _ => {}
        }
    }

    fn choose(&mut self) -> Option<TransitionIdx> {
        match self.net.policy {
            ChoicePolicy::Priority => self.enabled.iter().copied().min_by(|a, b| {
                let (ta, tb) = (
                    &self.net.transitions[a.0 as usize],
                    &self.net.transitions[b.0 as usize],
                );
                let ca = self.state[a.0 as usize].candidate();
                let cb = self.state[b.0 as usize].candidate();
                tb.priority
                    .cmp(&ta.priority)
                    .then(ca.map(|c| c.oldest_t).cmp(&cb.map(|c| c.oldest_t)))
                    .then(a.cmp(b))
            }),
            ChoicePolicy::Random => {
                let n = self.enabled.len() as u64;
                if n == 0 {
                    return None;
                }
                let k = self.rng.below(n) as usize;
                self.enabled.get(k).copied()
            }
        }
    }

    fn fire(&mut self, ti: TransitionIdx) {
        let i = ti.0 as usize;
        if let Ok(at) = self.enabled.binary_search(&ti) {
            self.enabled.remove(at);
        }
        let st = &mut self.state[i];
        if !st.has_candidate {
            return;
        }
        st.has_candidate = false;
        let cand = st.found.clone();
        // The provenance every produced token carries, as a plain array copied whole into
        // each (a vector's clone is written id by id and read back at once: a stall).
        let n = cand.keys.len();
        let mut ids = [TokenId(0); 4];
        for (slot, k) in ids.iter_mut().zip(&cand.keys) {
            *slot = k.1;
        }
        let provenance = || match n {
            0..=4 => Provenance::from_buf_and_len(ids, n),
            _ => cand.ids(),
        };
        // Built first, and filled in place: a small vector moved straight after being
        // filled is read back before its stores have landed, which stalls (measured).
        let mut firing = Firing {
            meta: self.net.transitions[i].meta.clone(),
            firing: self.firings + 1,
            tokens: smallvec::SmallVec::new(),
            produced: smallvec::SmallVec::new(),
            alternatives: Alternatives::new(),
        };
        for o in &self.enabled {
            firing.alternatives.push(o.0);
        }
        // The bound tokens move out of their places into the record (read ones are shared).
        // Every one is still there: a token leaving a place invalidates candidates using it.
        for (slot_i, &(expiry, id)) in cand.keys.iter().enumerate() {
            let slot = self.net.transitions[i].slots[slot_i];
            let store = &mut self.places[slot.place.0 as usize];
            let tok = if slot.consume {
                store.take(expiry, id)
            } else {
                store.get(expiry, id).cloned()
            };
            match tok {
                Some(t) => firing.tokens.push(t),
                None => {
                    // A broken invariant: put back what was taken, record it, search again.
                    for (k, t) in firing.tokens.drain(..).enumerate() {
                        let s = self.net.transitions[i].slots[k];
                        if s.consume {
                            self.places[s.place.0 as usize].insert(t);
                        }
                    }
                    self.emit(EventBody::BoundReached {
                        bound: "stale_candidate",
                        limit: 0,
                    });
                    self.mark_dirty(ti);
                    return;
                }
            }
            if slot.consume {
                self.token_left(slot.place, id);
            }
        }
        // The anchor that found this binding is spent if the firing consumed its token:
        // dropped now rather than looked up in vain at the next examination.
        let st = &mut self.state[i];
        if let Some(&(_, _, a)) = st.anchors.front() {
            let slots = &self.net.transitions[i].slots;
            if cand
                .keys
                .iter()
                .zip(slots)
                .any(|(k, s)| s.consume && k.1 == a)
            {
                st.anchors.pop_front();
            }
        }
        // The firing invariants, checked on every firing in every build (STYLE.md). The
        // search guarantees them; a broken one means the engine's own bookkeeping is wrong,
        // and the engine fails stop (the node's supervisor restarts it from the store)
        // rather than record a firing the net's semantics forbid.
        if let Some(why) = firing.invariant_broken(self.clock) {
            panic!("firing invariant broken: {why}");
        }
        self.firings += 1;
        // Every produced token is made, then every one is placed (in the same order).
        let mut outputs = std::mem::take(&mut self.state[i].produced);
        for (p, pr) in outputs.drain(..) {
            let id = TokenId(self.next_id);
            self.next_id += 1;
            let token = Arc::new(Token::produced(id, pr, self.clock, provenance()));
            firing.produced.push((p, token));
        }
        self.state[i].produced = outputs;
        for (p, token) in &firing.produced {
            self.place_token(*p, token);
        }
        if let Some(a) = self.authority.as_mut() {
            for (_, token) in &firing.produced {
                a.observe(self.clock, token);
            }
        }
        self.mark_dirty(ti);
        self.emit(EventBody::Fired(firing));
    }
}
