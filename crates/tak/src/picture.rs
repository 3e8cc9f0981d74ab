//! A node's record read as the objects of a common operational picture, from its new events
//! only.
//!
//! A token names a track by its `track_id` or `target` field; a track's affiliation is the
//! one the net declares for the place of its furthest token (`affiliation = "..."` on the
//! place; undeclared, a subject of decision is hostile, a sensor place's report pending, any
//! other interpretation unknown) while a token there lives, its position and motion its latest
//! fixes, its stale time the latest expiry of its tokens. When the token that earned a track its
//! affiliation expires, the track falls back to the furthest place where one of its tokens
//! still lives: evidence that lapsed no longer marks a track hostile. A mission is its token (id, target, who authorised it) with
//! the vehicles its tasks name. Tokens without a position are not drawn (an RF bearing alone
//! places nothing on a map).

use bridges::cot::{Account, Affiliation, Entity};
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::sync::Arc;
use tbcspn::{EventBody, Position, Token, Value};

/// Token ids and evidence sources kept per object at most (the newest).
pub const CITED_MAX: usize = 32;

#[derive(Debug, Clone)]
struct TrackState {
    fixes: Fixes,
    t_s: f64,
    expiry_s: f64,
    rank: usize,
    affiliation: Affiliation,
    label: String,
    tokens: VecDeque<u64>,
    evidence: BTreeSet<String>,
    remote_id: Option<String>,
    /// Nothing holds it any more: its tokens left at a change of net; with the stale time it
    /// had before (s), until when a server that has it would keep it unaided. It is sent
    /// once more, going stale [`RETRACT_S`] after the node's now, so that a server that has
    /// it (from this run, or from before a restart) drops it.
    withdrawn: Option<f64>,
    /// The latest expiry any of its tokens ever had (s): until then a server may hold a
    /// version of it, though a change of net has since shortened its stale time.
    held_s: f64,
}

/// How soon after the node's now a withdrawn track is drawn going stale: read on a restart,
/// long after the change, it is stale after its own time, not before it. A feed sends it as a
/// retraction ([`Picture::changes`], [`crate::Feed::retract`]) whatever its stale time.
pub const RETRACT_S: f64 = 1.0;

#[derive(Debug, Clone)]
struct MissionState {
    target: String,
    pos: Option<Position>,
    vehicles: BTreeSet<String>,
    t_s: f64,
    expiry_s: f64,
    account: Account,
}

/// An object of the picture, with the latest stale time (engine s) it ever had: until then
/// a server may hold some version of it.
pub type Held = (Entity, f64);

/// What a net reads its places as: its roles, and each place's rank along its flow
/// ([`netspec::NetSpec::flow_ranks`]) and affiliation.
#[derive(Debug, Clone)]
struct NetReading {
    roles: netspec::Roles,
    places: BTreeMap<String, (usize, Affiliation)>,
}

impl NetReading {
    fn of(spec: &netspec::NetSpec) -> NetReading {
        let (ranks, affiliations) = (spec.flow_ranks(), spec.affiliations());
        NetReading {
            roles: spec.roles.clone(),
            places: spec
                .places
                .iter()
                .zip(ranks.into_iter().zip(affiliations))
                .map(|(p, ra)| (p.name.clone(), ra))
                .collect(),
        }
    }
}

/// How a track reads, by the token that holds it furthest along the net's flow: that
/// place's affiliation, the token's label, and the place.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Stand {
    pub affiliation: Affiliation,
    pub label: String,
    pub place: String,
}

/// What an event did to a track's standing before its own tokens are read
/// ([`Reader::before`]), with the rank of the place it stands at now.
#[derive(Debug)]
pub enum Shift<'a> {
    /// The token that held it furthest expired: it falls back to this.
    Lapsed(usize, &'a Stand),
    /// A change of net read its tokens anew, by the new net's reading of their places.
    Reread(usize, &'a Stand),
    /// A token of it left at a change of net: it stands as this, until the latest expiry of
    /// what still holds it (µs).
    Withdrawn(usize, &'a Stand, i64),
    /// Its tokens left at a change of net and nothing holds it any more.
    Gone,
}

/// The one reading of a record's tokens as tracks, shared by the TAK picture and the console:
/// every version of the net the record ran under ([`Reader::know`], [`Reader::follow`]), the
/// one its events are read by now (switched at each `net_changed`), and what each track
/// stands as ([`Standings`]). Two readings of their own let the console show a track hostile
/// that TAK showed neutral after a change of net (the console neither read by the net each
/// event ran under nor read carried tokens anew).
#[derive(Debug)]
pub struct Reader<K> {
    /// The net the record is being read by: the one its events ran under.
    now: NetReading,
    /// Every version of the net known, and the one read by now.
    versions: BTreeMap<u32, NetReading>,
    version: u32,
    /// Versions told by [`Reader::follow`] so far. The first is told too: a caller may
    /// start with the net in force (the console does), which is not the one the record
    /// began under.
    versions_told: usize,
    /// A token claims its tracks once per place it is in (a topic two places subscribe to
    /// puts one token in both): each (token, place) is a claim of its own, by this id. One
    /// claim per token let a change that removed one of its places withdraw it from all
    /// (its track retracted on TAK while the token still lived in the other place), and
    /// re-read it by the last place it was seen in (a doc-only change demoted a track
    /// whose token sat in a suspect place): an outside review's.
    /// With each claim's id its token's label, read again at a change of net by the new
    /// net's reading of the place.
    claims: BTreeMap<(u64, String), (u64, String)>,
    /// The id the next new claim takes.
    next_claim: u64,
    /// What each track stands as, by claim (not by token) id.
    standings: Standings<K, Stand>,
}

impl<K: Ord + Clone> Reader<K> {
    /// A reading of a record whose net is `spec` (version 0; later versions are told with
    /// [`Reader::know`] or [`Reader::follow`]).
    pub fn new(spec: &netspec::NetSpec) -> Reader<K> {
        let first = NetReading::of(spec);
        Reader {
            now: first.clone(),
            versions: BTreeMap::from([(0, first)]),
            version: 0,
            versions_told: 0,
            claims: BTreeMap::new(),
            next_claim: 0,
            standings: Standings::default(),
        }
    }

    /// The net of `version` (the engine's count of changes of net): the record's events
    /// after its change of net (`net_changed` of that version) are read by it, those before
    /// by the one before, so a record read whole (a node restarted on its store, after any
    /// number of changes) reads every token by the net it entered under and withdraws it at
    /// the change that removed its place. Told before the record's change is read (a node
    /// tells its versions before each publish); a version told late is read from there on.
    pub fn know(&mut self, version: u32, spec: &netspec::NetSpec) {
        let r = NetReading::of(spec);
        if version == self.version {
            self.now = r.clone();
        }
        self.versions.insert(version, r);
    }

    /// Tells the texts of the node's nets, version by version (`Node::net_versions`); a
    /// version is parsed once, when it is first told. A text that does not parse (each was
    /// checked when it was applied, so it should) is skipped and said; what follows its
    /// change is read by the net before it.
    pub fn follow(&mut self, versions: &[String]) -> Result<(), netspec::NetFileError> {
        let mut failed = None;
        for (v, text) in versions.iter().enumerate().skip(self.versions_told) {
            let Ok(v) = u32::try_from(v) else { break };
            match netspec::parse_net(&format!("net version {v}"), text) {
                Ok(spec) => self.know(v, &spec),
                Err(e) => failed = Some(e),
            }
        }
        self.versions_told = self.versions_told.max(versions.len());
        failed.map_or(Ok(()), Err)
    }

    /// The roles of the net the record is being read by.
    pub fn roles(&self) -> &netspec::Roles {
        &self.now.roles
    }

    /// A place's rank along the flow and affiliation, by the net being read by.
    pub fn place(&self, place: &str) -> Option<(usize, Affiliation)> {
        self.now.places.get(place).copied()
    }

    /// Reads what event `e` changes before its own tokens are read: claims that have lapsed
    /// by its time and, at a change of net, the tokens that left (withdrawn) and those
    /// carried over (read anew by the new net); `shift` is told each track it moved.
    pub fn before(&mut self, e: &tbcspn::Event, mut shift: impl FnMut(&K, Shift<'_>)) {
        self.standings.lapse(e.t.0, |key, (rank, s, _)| {
            shift(key, Shift::Lapsed(rank, s))
        });
        let EventBody::NetChanged { left, version, .. } = &e.body else {
            return;
        };
        for (id, place) in left {
            // Only the claim of the place it left: it may still live in another.
            let Some(&(claim, _)) = self.claims.get(&(id.0, place.to_string())) else {
                continue;
            };
            self.standings
                .withdraw(claim, |key, standing| match standing {
                    Some((rank, s, until)) => shift(key, Shift::Withdrawn(rank, s, until)),
                    None => shift(key, Shift::Gone),
                });
        }
        self.version = *version;
        let Some(r) = self.versions.get(version) else {
            return;
        };
        self.now = r.clone();
        self.prune();
        let standings = &mut self.standings;
        for ((_, place), (claim, label)) in &self.claims {
            let Some(&(rank, affiliation)) = self.now.places.get(place) else {
                continue;
            };
            let what = Stand {
                affiliation,
                label: label.clone(),
                place: place.clone(),
            };
            standings.reclaim(*claim, rank, &what, |key, (rank, s, _)| {
                shift(key, Shift::Reread(rank, s));
            });
        }
    }

    /// Forgets the claims that no longer hold anything (lapsed or withdrawn).
    fn prune(&mut self) {
        let standings = &self.standings;
        self.claims.retain(|_, (claim, _)| standings.holds(*claim));
    }

    /// Token `t` in `place` speaks of track `key`: the track's standing after, or `None`
    /// (and no claim) if the net being read by has no such place.
    pub fn claim(&mut self, key: &K, t: &Token, place: &str) -> Option<(usize, &Stand)> {
        let (rank, affiliation) = self.place(place)?;
        // Kept to about what still claims: pruned whenever it has doubled.
        if self.claims.len() > 2 * self.standings.tokens() + 1024 {
            self.prune();
        }
        let next = &mut self.next_claim;
        let (id, _) = *self
            .claims
            .entry((t.id().0, place.to_string()))
            .or_insert_with(|| {
                *next += 1;
                (*next, t.label().to_string())
            });
        let what = Stand {
            affiliation,
            label: t.label().to_string(),
            place: place.to_string(),
        };
        self.standings.claim(key, id, rank, t.expiry().0, what)
    }
}

#[derive(Debug)]
pub struct Picture {
    /// How the record's tokens read as tracks, by the net each ran under.
    pub(crate) reader: Reader<String>,
    tracks: BTreeMap<String, TrackState>,
    missions: BTreeMap<String, MissionState>,
    read: usize,
    /// The node's engine time at the last [`Picture::at`] (s).
    now_s: f64,
    /// The tracks and missions changed since [`Picture::changed`] last read them: a feed
    /// rebuilt every object's event on every input (an outsider's 8,000 one-report tracks
    /// took 92 s to feed, 0.2 s without TAK).
    dirty: BTreeSet<Key>,
}

/// An object of the picture, as the change set names it.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
enum Key {
    Track(String),
    Mission(String),
}

fn text(v: Option<&Value>) -> Option<String> {
    match v {
        Some(Value::Str(s)) if !s.is_empty() => Some(s.to_string()),
        _ => None,
    }
}

/// The tracks a token names, each once: its `track_id` and its `target`. The one reading of
/// tokens as tracks, the operator console's and the TAK feed's, so that both pictures hold
/// the same tracks.
pub fn track_names(t: &Token) -> Vec<String> {
    let mut names: Vec<String> = ["track_id", "target"]
        .iter()
        .filter_map(|f| text(t.payload().get(f)))
        .collect();
    names.dedup();
    names
}

/// Whether a token labelled `label` says something of the tracks it names. A decision about
/// a target, a task and a vehicle's command name it too, but say nothing of what it is: they
/// are never a track's fix nor its interpretation, in the console or the TAK feed (an
/// outsider's report labelled as a decision moved the console's track and not TAK's).
pub fn speaks_of_track(roles: &netspec::Roles, label: &str) -> bool {
    roles.task(label).is_none()
        && roles.command(label).is_none()
        && !roles.authority.iter().any(|a| a.label == label)
}

/// Where a token puts the tracks it names: its `pos` field. A report's other positions (a
/// receiver's `site`, a buoy's) are where the sensor is, never the track.
fn position_of(t: &Token) -> Option<Position> {
    match t.payload().get("pos") {
        Some(Value::Pos(p)) => Some(*p),
        _ => None,
    }
}

/// A token's fix of the tracks it names: its position, and the time it holds for; the one
/// reading of fixes, the console's and the TAK feed's.
///
/// `formed_from` is `None` for a token that entered the net (a report, a consultant's
/// reading, a token another node forwarded): its own time. For a token a firing formed it is
/// the token's evidence (`Record::explain`): such a token carries a position from its
/// evidence but the time of its forming, and holds for the time of the report its position
/// came from: the newest report beneath it with that very position, else (a position the net
/// computed) the newest report beneath it with any position. Taken at its forming time, it
/// moved a track back to a late report's old position; taken at the newest report's, an RF
/// bearing's (which places nothing), it moved a track back to an older radar fix and
/// stopped it a moment later (outsiders' breaks).
///
/// A mission is never a fix: its position is its target's, copied when it was authorised
/// (taken as a fix, the console held an old position at the approval's time).
pub fn fix(
    roles: &netspec::Roles,
    t: &Token,
    formed_from: Option<&tbcspn::Evidence>,
) -> Option<(f64, Position)> {
    if roles.is_mission(t.label()) || !speaks_of_track(roles, t.label()) {
        return None;
    }
    let p = position_of(t)?;
    let at = match formed_from {
        None => t.t().as_secs_f64(),
        Some(ev) => {
            let newest = |same: bool| {
                ev.inputs()
                    .iter()
                    .filter(|i| position_of(i).is_some_and(|q| !same || q == p))
                    .map(|i| i.t().as_secs_f64())
                    .fold(f64::NEG_INFINITY, f64::max)
            };
            let at = newest(true);
            if at.is_finite() {
                at
            } else {
                newest(false)
            }
        }
    };
    at.is_finite().then_some((at, p))
}

/// A track's latest fix and its motion, from its last two fixes in time order: the one
/// reckoning of position, heading and speed that the console and the TAK feed both show.
/// Until there are two, there is no motion (a report's own `speed_mps` is not reckoned).
#[derive(Clone, Copy, Debug)]
pub struct Fixes {
    pub pos: Option<Position>,
    /// When the latest fix was taken (s of engine time).
    pub at: f64,
    /// Heading (degrees from north, clockwise) and speed (m/s) between the last two fixes.
    pub motion: Option<(f64, f64)>,
    /// The fix before the latest, taken earlier.
    before: Option<(Position, f64)>,
}

impl Default for Fixes {
    fn default() -> Fixes {
        Fixes {
            pos: None,
            at: f64::NEG_INFINITY,
            motion: None,
            before: None,
        }
    }
}

impl Fixes {
    /// Takes a fix made at `at`. One older than the latest changes nothing (reports arrive
    /// out of order); one of the same moment replaces the latest, and the motion is reckoned
    /// again from the fix before it, so that position and motion always go together.
    pub fn add(&mut self, at: f64, p: Position) {
        if at < self.at {
            return;
        }
        if at > self.at {
            self.before = self.pos.map(|p0| (p0, self.at));
        }
        (self.pos, self.at) = (Some(p), at);
        self.motion = self.before.and_then(|(p0, t0)| {
            let (de, dn, du) = (p.e_m - p0.e_m, p.n_m - p0.n_m, p.u_m - p0.u_m);
            let dt = at - t0;
            // The limit is on the motion in space; what is shown is over the ground (a
            // climb of 5,000 km in a second was shown as a stop).
            (de.hypot(dn).hypot(du) / dt <= Fixes::SPEED_MAX_MPS).then(|| {
                (
                    de.atan2(dn).to_degrees().rem_euclid(360.0),
                    de.hypot(dn) / dt,
                )
            })
        });
    }

    /// The fastest motion reckoned between two fixes, m/s (about Mach 9), over the ground
    /// and in height together. Two fixes further apart than this allows, for the time
    /// between them, are not one object's motion (a bad report, or two objects under one
    /// name): the course and speed are then unknown and not shown, rather than a speed no
    /// aerial object has (an outsider's two fixes 20,000 km and 1 µs apart were sent to TAK
    /// at 2.8e13 m/s).
    pub const SPEED_MAX_MPS: f64 = 3_000.0;
}

/// What each object is, by the furthest place where a token of it still lives: a token
/// at a place of rank `r` (along the net's flow) *claims* the object for that place's
/// reading (`T`: an affiliation, a stage) until it expires, or until it leaves the net at a
/// change of net. The furthest live claim is what the object is; when it lapses, the object
/// falls back to the next. Without this, a track kept the highest reading any token ever
/// gave it, and a candidate long expired still showed a long-lived radar report as suspect
/// (a second outside review). The TAK feed and the console read their tracks through this
/// one type.
#[derive(Debug, Clone)]
pub struct Standings<K, T> {
    /// Per object and rank, the reading and the tokens claiming it.
    claims: BTreeMap<K, BTreeMap<usize, Claim<T>>>,
    /// Every claim by expiry, so that those lapsing are found without looking at every
    /// object.
    lapses: BTreeSet<(i64, u64, K, usize)>,
    /// Every claim by its token, for a token that leaves before it expires.
    by_token: BTreeMap<u64, Vec<(K, usize, i64)>>,
}

/// A rank's reading and the tokens claiming it, by (expiry µs, id).
type Claim<T> = (T, BTreeSet<(i64, u64)>);

impl<K, T> Default for Standings<K, T> {
    fn default() -> Self {
        Standings {
            claims: BTreeMap::new(),
            lapses: BTreeSet::new(),
            by_token: BTreeMap::new(),
        }
    }
}

/// What an object stands as: the rank and reading of its furthest live claim, and the
/// latest expiry (µs) of its live claims.
pub type Standing<'a, T> = (usize, &'a T, i64);

impl<K: Ord + Clone, T: Clone> Standings<K, T> {
    /// Token `token` of `key` at rank `rank`, expiring at `expiry`: the object's standing
    /// now, its furthest live claim.
    pub fn claim(
        &mut self,
        key: &K,
        token: u64,
        rank: usize,
        expiry: i64,
        what: T,
    ) -> Option<(usize, &T)> {
        let claims = self.claims.entry(key.clone()).or_default();
        let entry = claims
            .entry(rank)
            .or_insert_with(|| (what.clone(), BTreeSet::new()));
        // The rank's reading is its newest claim's: a change of net that reads a place anew
        // re-claims its tokens one by one, and a reading kept from the first claim held a
        // track with two tokens to the old net's (an outside review's stayed hostile).
        entry.0 = what;
        if entry.1.insert((expiry, token)) {
            self.lapses.insert((expiry, token, key.clone(), rank));
            self.by_token
                .entry(token)
                .or_default()
                .push((key.clone(), rank, expiry));
        }
        // Always some: the claim was just made.
        claims.last_key_value().map(|(&r, (w, _))| (r, w))
    }

    /// Drops one claim; tells `changed` the object's standing if the claim dropped was its
    /// furthest, or `None` if it has no live claim left.
    fn drop_claim(
        &mut self,
        key: &K,
        token: u64,
        rank: usize,
        expiry: i64,
        changed: &mut impl FnMut(&K, Option<Standing<'_, T>>),
    ) {
        let Some(claims) = self.claims.get_mut(key) else {
            return;
        };
        let latest = |claims: &BTreeMap<usize, Claim<T>>| {
            claims
                .values()
                .filter_map(|c| c.1.last().map(|l| l.0))
                .max()
        };
        let (top, was) = (claims.last_key_value().map(|(r, _)| *r), latest(claims));
        if let Some(c) = claims.get_mut(&rank) {
            c.1.remove(&(expiry, token));
            if c.1.is_empty() {
                claims.remove(&rank);
            }
        }
        let until = latest(claims);
        match (claims.last_key_value(), until) {
            (Some((&r, (w, _))), Some(until)) => {
                // Told when the standing changes, or only how long it lasts: a long-lived
                // report below a threat, withdrawn, left the track's stale time at the
                // report's, and a server showed the threat five minutes past its own expiry
                // (an outside review).
                if top != Some(r) || was != Some(until) {
                    changed(key, Some((r, w, until)));
                }
            }
            _ => {
                self.claims.remove(key);
                changed(key, None);
            }
        }
    }

    /// Drops the claims that have expired at engine time `now` (a token has expired once its
    /// expiry is not ahead, as in the engine); `fell_back` is told each object whose
    /// furthest claim lapsed, with its new standing. An object with no claim left is not
    /// told: it keeps what it was, its stale time passed.
    pub fn lapse(&mut self, now: i64, mut fell_back: impl FnMut(&K, Standing<'_, T>)) {
        while self.lapses.first().is_some_and(|l| l.0 <= now) {
            let Some((expiry, token, key, rank)) = self.lapses.pop_first() else {
                break;
            };
            if let Some(v) = self.by_token.get_mut(&token) {
                v.retain(|c| !(c.0 == key && c.1 == rank && c.2 == expiry));
                if v.is_empty() {
                    self.by_token.remove(&token);
                }
            }
            self.drop_claim(&key, token, rank, expiry, &mut |k, s| {
                if let Some(s) = s {
                    fell_back(k, s);
                }
            });
        }
    }

    /// Whether `token` has a live claim.
    pub fn holds(&self, token: u64) -> bool {
        self.by_token.contains_key(&token)
    }

    /// How many tokens have a live claim.
    pub fn tokens(&self) -> usize {
        self.by_token.len()
    }

    /// Moves every claim of `token` to `rank`, reading `what` (a change of net reads the
    /// place it is in anew); `changed` is told each of its objects' standing after.
    pub fn reclaim(
        &mut self,
        token: u64,
        rank: usize,
        what: &T,
        mut changed: impl FnMut(&K, Standing<'_, T>),
    ) {
        for (key, old, expiry) in self.by_token.remove(&token).unwrap_or_default() {
            self.lapses.remove(&(expiry, token, key.clone(), old));
            self.drop_claim(&key, token, old, expiry, &mut |_, _| {});
            self.claim(&key, token, rank, expiry, what.clone());
            let standing = self.claims.get(&key).and_then(|claims| {
                let until = claims
                    .values()
                    .filter_map(|c| c.1.last().map(|l| l.0))
                    .max()?;
                claims.last_key_value().map(|(&r, (w, _))| (r, w, until))
            });
            if let Some(s) = standing {
                changed(&key, s);
            }
        }
    }

    /// Drops every claim of a token that left the net before it expired (a change of net
    /// that no longer holds it: an outside review's token of 10^9 s, refused by the new net,
    /// stayed on TAK for decades); `changed` is told each object whose standing changed, or
    /// `None` for one with no live claim left (it is gone now).
    pub fn withdraw(&mut self, token: u64, mut changed: impl FnMut(&K, Option<Standing<'_, T>>)) {
        for (key, rank, expiry) in self.by_token.remove(&token).unwrap_or_default() {
            self.lapses.remove(&(expiry, token, key.clone(), rank));
            self.drop_claim(&key, token, rank, expiry, &mut changed);
        }
    }
}

fn cite<T: Ord>(q: &mut VecDeque<T>, x: T) {
    if q.len() >= CITED_MAX {
        q.pop_front();
    }
    q.push_back(x);
}

impl Picture {
    /// A picture of a record whose net is `spec` (version 0; a node's later versions are
    /// told with [`Picture::know`]).
    pub fn new(spec: &netspec::NetSpec) -> Picture {
        Picture {
            reader: Reader::new(spec),
            tracks: BTreeMap::new(),
            missions: BTreeMap::new(),
            read: 0,
            now_s: 0.0,
            dirty: BTreeSet::new(),
        }
    }

    /// The net of `version` ([`Reader::know`]).
    pub fn know(&mut self, version: u32, spec: &netspec::NetSpec) {
        self.reader.know(version, spec);
    }

    /// What event `e` changed in the tracks' standings before its tokens are read
    /// ([`Reader::before`]): a track that fell back, was read anew or lost a token at a
    /// change of net is offered again; one that nothing holds any more goes stale now.
    fn before(&mut self, e: &tbcspn::Event) {
        let now_s = e.t.as_secs_f64();
        let (tracks, dirty) = (&mut self.tracks, &mut self.dirty);
        self.reader.before(e, |name, shift| {
            let Some(k) = tracks.get_mut(name) else {
                return;
            };
            let was = (k.rank, k.affiliation, k.label.clone());
            match shift {
                Shift::Lapsed(rank, s) | Shift::Reread(rank, s) => {
                    (k.rank, k.affiliation, k.label) = (rank, s.affiliation, s.label.clone());
                }
                Shift::Withdrawn(rank, s, until) => {
                    (k.rank, k.affiliation, k.label) = (rank, s.affiliation, s.label.clone());
                    k.expiry_s = tbcspn::Time(until).as_secs_f64();
                }
                Shift::Gone => {
                    k.withdrawn = Some(k.expiry_s);
                    k.expiry_s = now_s;
                }
            }
            // Read anew to what it already was, it is not sent again.
            if !matches!(shift, Shift::Reread(..))
                || was != (k.rank, k.affiliation, k.label.clone())
            {
                dirty.insert(Key::Track(name.clone()));
            }
        });
    }

    /// Reads the events the record gained since the last call.
    pub fn update(&mut self, record: &tbcspn::Record) {
        let events = record.events();
        let new = events.get(self.read..).unwrap_or(&[]);
        self.read = events.len();
        for e in new {
            self.before(e);
            match &e.body {
                EventBody::TokenEntered { token, places } => {
                    for p in places {
                        let sources = [token.source().to_string()];
                        let held = fix(self.reader.roles(), token, None);
                        self.token(p, token, &sources, held);
                    }
                }
                EventBody::Fired(f) => {
                    for (p, t) in f.produced() {
                        // What a fused token rests on: the sources of the sensor reports at
                        // the leaves of its evidence tree (a few per token, read once, for its
                        // sources and its fix).
                        let evidence = record.explain(t.id());
                        let sources: BTreeSet<String> = evidence
                            .as_ref()
                            .map(|ev| ev.inputs().iter().map(|i| i.source().to_string()).collect())
                            .unwrap_or_default();
                        let sources: Vec<String> = sources.into_iter().collect();
                        let held = evidence
                            .as_ref()
                            .and_then(|ev| fix(self.reader.roles(), t, Some(ev)));
                        self.token(p, t, &sources, held);
                    }
                }
                _ => {}
            }
        }
    }

    /// `held`: the token's fix of its tracks ([`fix`]), if it has one.
    fn token(
        &mut self,
        place: &str,
        t: &Arc<Token>,
        sources: &[String],
        held: Option<(f64, Position)>,
    ) {
        let label = t.label();
        if self.reader.roles().is_mission(label) {
            return self.mission(t);
        }
        if let Some(task) = self.reader.roles().task(label) {
            if let (Some(m), Some(v)) = (
                text(t.payload().get(task.mission.as_str())),
                text(t.payload().get(task.vehicle.as_str())),
            ) {
                if let Some(ms) = self.missions.get_mut(&m) {
                    if ms.vehicles.insert(v) {
                        self.dirty.insert(Key::Mission(m));
                    }
                }
            }
            return;
        }
        if !speaks_of_track(self.reader.roles(), label) {
            return;
        }
        let Some((rank, affiliation)) = self.reader.place(place) else {
            return;
        };
        let at = t.t().as_secs_f64();
        for name in track_names(t) {
            self.dirty.insert(Key::Track(name.clone()));
            let k = self
                .tracks
                .entry(name.clone())
                .or_insert_with(|| TrackState {
                    fixes: Fixes::default(),
                    t_s: at,
                    expiry_s: 0.0,
                    rank,
                    affiliation,
                    label: label.to_string(),
                    tokens: VecDeque::new(),
                    evidence: BTreeSet::new(),
                    remote_id: None,
                    withdrawn: None,
                    held_s: 0.0,
                });
            k.withdrawn = None;
            k.t_s = k.t_s.max(at);
            k.expiry_s = k.expiry_s.max(t.expiry().as_secs_f64());
            k.held_s = k.held_s.max(k.expiry_s);
            cite(&mut k.tokens, t.id().0);
            for s in sources {
                if k.evidence.len() < CITED_MAX {
                    k.evidence.insert(s.clone());
                }
            }
            if let Some((r, st)) = self.reader.claim(&name, t, place) {
                (k.rank, k.affiliation, k.label) = (r, st.affiliation, st.label.clone());
            }
            if let Some(r) = ["remote_id_serial", "serial"]
                .iter()
                .find_map(|f| text(t.payload().get(f)))
            {
                k.remote_id = Some(r);
            }
            if let Some((held_at, p)) = held {
                k.fixes.add(held_at, p);
            }
        }
    }

    fn mission(&mut self, m: &Arc<Token>) {
        let Some(id) = self
            .reader
            .roles()
            .mission_id_field(m.label())
            .and_then(|f| text(m.payload().get(f)))
        else {
            return;
        };
        let target = text(m.payload().get("target")).unwrap_or_default();
        let pos = position_of(m).or_else(|| self.tracks.get(&target).and_then(|t| t.fixes.pos));
        let evidence = self
            .tracks
            .get(&target)
            .map(|t| t.evidence.iter().cloned().collect())
            .unwrap_or_default();
        self.dirty.insert(Key::Mission(id.clone()));
        self.missions.insert(
            id,
            MissionState {
                target,
                pos,
                vehicles: BTreeSet::new(),
                t_s: m.t().as_secs_f64(),
                expiry_s: m.expiry().as_secs_f64(),
                account: Account {
                    label: m.label().to_string(),
                    tokens: std::iter::once(m.id().0)
                        .chain(m.provenance().iter().map(|p| p.0))
                        .collect(),
                    evidence,
                    authorised_by: text(m.payload().get("authorised_by")),
                    ..Account::default()
                },
            },
        );
    }

    /// Every track with a position and every mission, as entities of the site's frame.
    pub fn entities(&self) -> Vec<Entity> {
        let tracks = self.tracks.keys().map(|n| Key::Track(n.clone()));
        let missions = self.missions.keys().map(|m| Key::Mission(m.clone()));
        tracks
            .chain(missions)
            .filter_map(|k| self.entity(&k))
            .collect()
    }

    /// The entities of the tracks and missions changed since the last call (or since the
    /// picture began): what a feed that keeps every object's last event must be offered.
    pub fn changed(&mut self) -> Vec<Entity> {
        let (standing, retracted) = self.changes();
        standing
            .into_iter()
            .chain(retracted)
            .map(|(e, _)| e)
            .collect()
    }

    /// What [`Picture::changed`] gives, parted: the objects that stand, and the tracks that
    /// nothing holds any more (withdrawn at a change of net), which a feed must send as
    /// retractions whatever their stale time ([`crate::Feed::retract`]); each with the latest
    /// stale time it ever had (engine s): until when a server that has some version of it
    /// would keep it unaided ([`crate::Feed::offer_held`]).
    pub fn changes(&mut self) -> (Vec<Held>, Vec<Held>) {
        let mut standing = Vec::new();
        let mut retracted = Vec::new();
        for k in std::mem::take(&mut self.dirty) {
            let (was, held) = match &k {
                Key::Track(n) => self
                    .tracks
                    .get(n)
                    .map_or((None, 0.0), |t| (t.withdrawn, t.held_s)),
                Key::Mission(m) => (None, self.missions.get(m).map_or(0.0, |m| m.expiry_s)),
            };
            if let Some(e) = self.entity(&k) {
                match was {
                    Some(until) => retracted.push((e, until.max(held))),
                    None => standing.push((e, held)),
                }
            }
        }
        (standing, retracted)
    }

    /// Every track and mission is offered again at the next [`Picture::changes`]: the feed's
    /// mapping of engine time to UTC moved, so what a server holds is off.
    pub fn touch_all(&mut self) {
        let tracks = self.tracks.keys().map(|n| Key::Track(n.clone()));
        let missions = self.missions.keys().map(|m| Key::Mission(m.clone()));
        self.dirty.extend(tracks.chain(missions));
    }

    /// The node's engine time now (s), before reading what changed: a withdrawn track goes
    /// stale just after it ([`RETRACT_S`]).
    pub fn at(&mut self, now_s: f64) {
        self.now_s = now_s;
    }

    /// The object `k` as an entity, if it has a position.
    fn entity(&self, k: &Key) -> Option<Entity> {
        match k {
            Key::Track(name) => {
                let k = self.tracks.get(name)?;
                let expiry_s = if k.withdrawn.is_some() {
                    k.expiry_s.max(self.now_s + RETRACT_S)
                } else {
                    k.expiry_s
                };
                Some(Entity::Track {
                    track: name.clone(),
                    affiliation: k.affiliation,
                    pos: k.fixes.pos?,
                    motion: k.fixes.motion,
                    t_s: k.t_s,
                    expiry_s,
                    account: Account {
                        label: k.label.clone(),
                        tokens: k.tokens.iter().copied().collect(),
                        evidence: k.evidence.iter().cloned().collect(),
                        remote_id: k.remote_id.clone(),
                        ..Account::default()
                    },
                })
            }
            Key::Mission(id) => {
                let m = self.missions.get(id)?;
                Some(Entity::Mission {
                    mission_id: id.clone(),
                    target: m.target.clone(),
                    pos: m.pos?,
                    vehicles: m.vehicles.iter().cloned().collect(),
                    t_s: m.t_s,
                    expiry_s: m.expiry_s,
                    account: m.account.clone(),
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Standings;

    /// The furthest live claim is the standing; a claim renewed by a later token lasts to the
    /// later expiry; only the lapse of the standing claim is told, with the one before it.
    #[test]
    fn an_object_stands_where_its_furthest_live_token_is() {
        let mut s: Standings<&str, &str> = Standings::default();
        assert_eq!(s.claim(&"a", 1, 0, 100, "report"), Some((0, &"report")));
        assert_eq!(
            s.claim(&"a", 2, 2, 30, "candidate"),
            Some((2, &"candidate"))
        );
        assert_eq!(s.claim(&"a", 3, 1, 20, "possible"), Some((2, &"candidate")));
        // A second candidate token, living longer, holds the rank after the first lapses.
        assert_eq!(
            s.claim(&"a", 4, 2, 50, "candidate"),
            Some((2, &"candidate"))
        );
        let mut told = Vec::new();
        s.lapse(30, |k, (r, w, until)| told.push((*k, r, *w, until)));
        assert!(
            told.is_empty(),
            "rank 2 keeps its second token; rank 1 is not the standing"
        );
        s.lapse(50, |k, (r, w, until)| told.push((*k, r, *w, until)));
        assert_eq!(told, [("a", 0, "report", 100)]);
        s.lapse(100, |k, (r, w, until)| told.push((*k, r, *w, until)));
        assert_eq!(
            told.len(),
            1,
            "the last claim lapsing leaves the object as it was"
        );
        // Claimed afresh after all lapsed; a token that leaves at a change withdraws its
        // claim at once.
        assert_eq!(s.claim(&"a", 5, 1, 200, "possible"), Some((1, &"possible")));
        assert_eq!(s.claim(&"a", 6, 3, 900, "threat"), Some((3, &"threat")));
        let mut changed = Vec::new();
        s.withdraw(6, |k, st| {
            changed.push((*k, st.map(|(r, w, u)| (r, *w, u))))
        });
        assert_eq!(changed, [("a", Some((1, "possible", 200)))]);
        s.withdraw(5, |k, st| {
            changed.push((*k, st.map(|(r, w, u)| (r, *w, u))))
        });
        assert_eq!(changed[1], ("a", None), "nothing left: gone");
        s.lapse(1000, |_, _| panic!("no claim is left to lapse"));
        // A long-lived claim below the standing one, withdrawn: the standing stays, but it
        // lasts only as long as what is left, and that is told (an outside review's track
        // kept the withdrawn report's stale time, five minutes past its threat's).
        s.claim(&"b", 7, 0, 600, "report");
        s.claim(&"b", 8, 3, 300, "threat");
        let mut told = Vec::new();
        s.withdraw(7, |k, st| told.push((*k, st.map(|(r, w, u)| (r, *w, u)))));
        assert_eq!(told, [("b", Some((3, "threat", 300)))]);
    }
}
