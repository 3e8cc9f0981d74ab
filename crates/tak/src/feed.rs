//! The feed: a node offers its picture's events whenever it likes; one thread keeps each
//! object's latest event and sends it to the TAK server.
//!
//! - Nothing is sent while nothing changes: an event identical to the one last offered for
//!   its uid is counted and dropped.
//! - Rate-limited per object: at most one event per uid per `interval`; a change inside the
//!   interval waits, and only the latest version of it goes.
//! - A server that goes away (restarted, unreachable) is reconnected to every
//!   [`RECONNECT`]; on every connection every live object (stale after the node's now) is
//!   sent again as soon as its interval allows, so a client sees the whole picture within a
//!   reconnect and an interval of the server's return. A server that keeps accepting and
//!   dropping us is tried less often (up to [`RECONNECT_MAX`] apart). The latest state of
//!   every object is kept meanwhile, never a queue of old ones.
//! - Bounded: at most [`OBJECTS_MAX`] objects are kept. Past it the stale ones go first;
//!   then a new object moves one of lower [`precedence`] (a pending sensor track before a
//!   threat, anything before a mission) out to wait; one that still finds no room *waits*
//!   (at most [`OBJECTS_MAX`] more, its latest state only) and is taken in, highest first,
//!   as soon as room appears, so an object is not lost because the picture was full for a
//!   while (its offer was the only one the node would make until it changed again), and no
//!   flood of lower objects keeps a higher one out.
//! - A retraction ([`Feed::retract`]: a track nothing holds any more, sent going stale) is
//!   sent whatever its stale time and whenever a connection first comes up, once: it exists
//!   to make a server drop what it has, and the server may have it from before this process
//!   (a node restarted on a store whose net was changed meanwhile). Were it kept as an
//!   ordinary object it would be dropped as stale before it was ever sent, whenever the
//!   node's clock ran ahead of the connection (an unpaced replay does: an outside review's
//!   server kept a withdrawn track hostile until its old stale time).
//! - The node never waits for the network: `offer` takes a lock for a map update only.

use crate::target::Target;
use bridges::cot::{self, CotEvent};
use std::collections::{BTreeMap, BTreeSet};
use std::io::{Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// How long between connection attempts while the server is away.
pub const RECONNECT: Duration = Duration::from_millis(200);
/// A connection that lasted less than this was dropped by a flapping server: after
/// [`FLAPS_FREE`] of them in a row the pause before the next doubles, up to [`RECONNECT_MAX`] (a refused connection does not count:
/// a restarting server is found again within [`RECONNECT`]).
pub const STABLE: Duration = Duration::from_secs(2);
pub const RECONNECT_MAX: Duration = Duration::from_secs(5);
/// Short connections in a row before the pause grows.
pub const FLAPS_FREE: u32 = 2;
/// How long a connection attempt, one write, or a whole TLS handshake may take.
pub const IO_TIMEOUT: Duration = Duration::from_secs(2);
/// How often an idle connection is looked at (a server that closed it is noticed by then).
pub const LOOK: Duration = Duration::from_millis(100);
/// How long a connection must stay up after the last write before a node that exits calls
/// its picture sent ([`Feed::wait_sent`]): several looks, so a close is seen first.
pub const SETTLE: Duration = Duration::from_millis(500);
/// Objects kept at most; beyond it the stale ones go first, then lower ones make way for
/// higher (counted in [`FeedStats::displaced`]), then new objects wait for room (counted in
/// [`FeedStats::refused`]; at most as many wait, beyond that the lowest, soonest stale is
/// dropped, counted in [`FeedStats::lost`]).
pub const OBJECTS_MAX: usize = 20_000;
/// Bytes read and dropped from the server per round at most (its pings, other clients'
/// events: nothing from it is used).
const DRAIN_MAX: usize = 1 << 20;

#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FeedStats {
    pub connected: bool,
    /// Connections made.
    pub connects: u64,
    /// Attempts that failed, and connections that broke.
    pub failures: u64,
    /// Events written to the connection. Under TLS 1.3 a server that refuses our
    /// certificate says so only after the handshake, so a refused node counts its first
    /// writes here too, then a failure (`last_error` names the server's alert).
    pub sent: u64,
    /// Offers identical to the object's last one: nothing to send.
    pub unchanged: u64,
    /// Offers of a new object that found [`OBJECTS_MAX`] live and none stale: it waits.
    pub refused: u64,
    /// Objects waiting now for room (their latest state, taken in as objects go stale).
    pub waiting: u64,
    /// Objects moved out of a full picture to wait, for a new one of higher [`precedence`].
    pub displaced: u64,
    /// Waiting objects' states dropped live because as many were waiting already (an object
    /// dropped, offered again and dropped again counts twice).
    pub lost: u64,
    /// Events refused because their point is not on the Earth or a number in them is not
    /// finite (`CotEvent::is_placeable`): a client would misdraw or reject them.
    pub unplaceable: u64,
    /// Retractions written to a connection (each is written once per connection while a
    /// server could still hold its object).
    pub retracted: u64,
    /// Retractions not yet written on the connection up (or waiting for one).
    pub retracting: u64,
    /// Bytes the server sent us, dropped unread.
    pub ignored_bytes: u64,
    pub last_error: Option<String>,
}

struct Object {
    /// The event last offered, and its encoding: an unchanged offer is found without
    /// encoding it again.
    event: CotEvent,
    xml: Arc<str>,
    stale_us: i64,
    /// Its [`precedence`] now (a pending track that the net comes to hold hostile rises).
    rank: u8,
    /// Bumped on every change; `sent` is the version last written on this connection.
    version: u64,
    sent: u64,
    last_sent: Option<Instant>,
    /// Until when a server may hold some version of it (UTC, µs: the latest stale time it
    /// was ever offered with, or told it had before this run). A version stale by the node's
    /// clock before then is still sent, going stale by the wall clock: a track that fell
    /// back at a change of net, its stale time shortened, was skipped as stale, and a server
    /// kept its hostile version for eight minutes (an outside review).
    held_until: i64,
}

/// Which objects keep their place in a full picture, highest first: a mission, our own
/// vehicles and the node's zones (few, and the node's own); a track the net holds hostile;
/// one it holds suspect; then every other track (pending, unknown, neutral). A full picture
/// makes room for a new object by moving the lowest of lower precedence, soonest stale, out
/// to wait; so no flood of sensor tracks, however long they live, keeps a mission off the
/// server (an outsider's 20,000 tracks with a ttl of 30 years did, while the mission's
/// vehicles were dispatched), and no flood of suspect ones (radar and RF lines alone make a
/// candidate target) keeps a confirmed threat off (a second outsider's did, while suspect and
/// hostile ranked alike). Tracks that anyone who can write to every sensor feed has made
/// hostile rank with real threats: the picture then shows 20,000 threats, which an operator
/// sees.
pub fn precedence(e: &CotEvent) -> u8 {
    let k = e.kind.as_str();
    // Our vehicles by their uid as well as their type: a net may declare a sensor place
    // friend, and its tracks are then `a-f-A` too, made by whoever writes to that feed (an
    // outside review's 20,000 moved a real threat out). A track is never a mission's or a
    // zone's type.
    let vehicle = k.starts_with("a-f") && e.uid.starts_with(VEHICLE_UID);
    if vehicle || k.starts_with("b-m-p") || k.starts_with("u-d") {
        4
    } else if k.starts_with("a-h") {
        3
    } else if k.starts_with("a-s") {
        2
    } else {
        1
    }
}

/// The uid prefix of our own vehicles (`bridges::cot::uid_of`).
const VEHICLE_UID: &str = "gswarm.vehicle.";

/// An object's place in an order of precedence, then stale time: lowest and soonest first.
type Ranked = (u8, i64, String);

struct State {
    objects: BTreeMap<String, Object>,
    /// The objects by stale time, soonest first: room is made from the front, without a
    /// scan of every object for each new one (with a full picture that was quadratic).
    by_stale: BTreeSet<(i64, String)>,
    /// The objects by precedence, then stale time: the first is the one a higher object
    /// moves out when nothing is stale.
    by_rank: BTreeSet<Ranked>,
    /// Objects offered while the picture was full, and those moved out for a higher one:
    /// their latest event, and the same by precedence and stale time (the highest, latest
    /// stale go in first; the lowest, soonest stale are dropped if too many wait).
    waiting: BTreeMap<String, CotEvent>,
    waiting_order: BTreeSet<Ranked>,
    /// Retractions, each with when its object was last written (the interval holds for it
    /// too), kept until a server would have dropped its object unaided. At most `cap` times
    /// [`RETRACTIONS_PER_OBJECT`]; beyond it the one that matters least goes (counted lost):
    /// of the lowest precedence, then whose object a server would drop soonest unaided.
    retractions: BTreeMap<String, Retraction>,
    /// The same in that order, and the last number given (a retraction's identity).
    retract_order: BTreeMap<(u8, i64, u64), String>,
    retract_seq: u64,
    /// How many retractions are not yet written on the connection up (all, before the
    /// first), and when lapsed ones were last looked for.
    unsent: usize,
    lapsed_at: Option<Instant>,
    /// When the connection up was last written to (none before a first write on it).
    last_write: Option<Instant>,
    /// Objects kept at most ([`OBJECTS_MAX`]; smaller in tests).
    cap: usize,
    /// The node's now (UTC, µs): an object stale before it is not sent.
    now_us: i64,
    stop: bool,
    stats: FeedStats,
}

struct Retraction {
    event: CotEvent,
    /// Its place in `retract_order`: precedence, until when a server that has the object
    /// keeps it unaided (UTC, µs), and its number.
    key: (u8, i64, u64),
    last_sent: Option<Instant>,
    /// The connection (`FeedStats::connects`) it was last written on, if any.
    sent_on: Option<u64>,
}

/// Retractions kept at most, per object the picture keeps ([`OBJECTS_MAX`]): a retraction is
/// a few hundred bytes, and each one dropped leaves a server holding an object the node no
/// longer holds (an outside review's flood of 20,000 pushed a real threat's out).
pub const RETRACTIONS_PER_OBJECT: usize = 4;

/// How long after the wall clock's now a retraction is sent going stale, when its own stale
/// time is later (`picture::RETRACT_S` after the node's now, and a node's clock may run
/// ahead of the wall's: an unpaced replay's does).
pub const RETRACT_AHEAD: Duration = Duration::from_secs(1);

/// A retraction as it is written at the wall clock's `wall_us`: going stale at the latest
/// [`RETRACT_AHEAD`] from then, so that a server drops the object now, whatever the node's
/// clock says (an outside review's node, two hours ahead, told the server a withdrawn
/// hostile track was live for two hours more).
fn retraction_at(e: &CotEvent, wall_us: i64) -> CotEvent {
    let latest = wall_us.saturating_add(RETRACT_AHEAD.as_micros() as i64);
    if e.stale_us <= latest {
        return e.clone();
    }
    CotEvent {
        time_us: e.time_us.min(wall_us),
        start_us: e.start_us.min(wall_us),
        stale_us: latest,
        ..e.clone()
    }
}

fn ranked(e: &CotEvent) -> Ranked {
    (precedence(e), e.stale_us, e.uid.clone())
}

impl State {
    fn new(cap: usize) -> State {
        State {
            objects: BTreeMap::new(),
            by_stale: BTreeSet::new(),
            by_rank: BTreeSet::new(),
            waiting: BTreeMap::new(),
            waiting_order: BTreeSet::new(),
            retractions: BTreeMap::new(),
            retract_order: BTreeMap::new(),
            retract_seq: 0,
            unsent: 0,
            lapsed_at: None,
            last_write: None,
            cap,
            now_us: 0,
            stop: false,
            stats: FeedStats::default(),
        }
    }

    /// Takes an offer at the node's `now_us` (its events in order).
    #[cfg(test)]
    fn offer(&mut self, events: &[CotEvent], now_us: i64) {
        let held: Vec<_> = events.iter().map(|e| (e.clone(), e.stale_us)).collect();
        self.offer_held(&held, now_us);
    }

    /// Takes an offer at the node's `now_us`, each event with until when a server may hold
    /// some version of its object ([`Object::held_until`]).
    fn offer_held(&mut self, events: &[(CotEvent, i64)], now_us: i64) {
        self.now_us = self.now_us.max(now_us);
        self.take_waiting();
        for (e, held) in events {
            if !e.is_placeable() {
                self.stats.unplaceable += 1;
                continue;
            }
            self.take(e, *held);
        }
        self.stats.waiting = self.waiting.len() as u64;
    }

    /// Takes retractions at the node's `now_us`, each with until when a server that has its
    /// object keeps it unaided (UTC, µs): each replaces its object, live or waiting.
    fn retract(&mut self, events: &[(CotEvent, i64)], now_us: i64) {
        self.now_us = self.now_us.max(now_us);
        for (e, until_us) in events {
            if !e.is_placeable() {
                self.stats.unplaceable += 1;
                continue;
            }
            let again = self.unretract(&e.uid).and_then(|r| r.last_sent);
            let last_sent = self.remove(&e.uid).and_then(|o| o.last_sent).or(again);
            if let Some(w) = self.waiting.remove(&e.uid) {
                self.waiting_order.remove(&ranked(&w));
            }
            self.retract_seq += 1;
            let key = (precedence(e), *until_us, self.retract_seq);
            self.retractions.insert(
                e.uid.clone(),
                Retraction {
                    event: e.clone(),
                    key,
                    last_sent,
                    sent_on: None,
                },
            );
            self.retract_order.insert(key, e.uid.clone());
            self.unsent += 1;
            while self.retractions.len() > self.cap * RETRACTIONS_PER_OBJECT {
                let Some((_, uid)) = self.retract_order.pop_first() else {
                    break;
                };
                self.forget(&uid);
                self.stats.lost += 1;
            }
        }
        self.take_waiting();
        self.stats.waiting = self.waiting.len() as u64;
        self.note_retracting();
    }

    /// Retractions not yet written on the connection up, or all of them while there is
    /// none (each goes on the next).
    fn note_retracting(&mut self) {
        self.stats.retracting = if self.stats.connected {
            self.unsent
        } else {
            self.retractions.len()
        } as u64;
    }

    /// A retraction gone (its order entry is the caller's).
    fn forget(&mut self, uid: &str) -> Option<Retraction> {
        let r = self.retractions.remove(uid)?;
        if r.sent_on != Some(self.stats.connects) {
            self.unsent = self.unsent.saturating_sub(1);
        }
        Some(r)
    }

    /// Forgets the retractions whose objects a server would have dropped by the wall clock's
    /// `wall_us` unaided: there is nothing left for them to undo. At most once a second (a
    /// look at every retraction; the feed looks for what is due far more often).
    fn lapse_retractions(&mut self, wall_us: i64) {
        if self
            .lapsed_at
            .is_some_and(|t| t.elapsed() < Duration::from_secs(1))
        {
            return;
        }
        self.lapsed_at = Some(Instant::now());
        let lapsed: Vec<_> = self
            .retract_order
            .iter()
            .filter(|(k, _)| k.1 <= wall_us)
            .map(|(k, u)| (*k, u.clone()))
            .collect();
        for (k, uid) in lapsed {
            self.retract_order.remove(&k);
            self.forget(&uid);
        }
        self.note_retracting();
    }

    /// A retraction written on the connection up.
    fn written(&mut self, uid: &str, n: u64) {
        let on = self.stats.connects;
        let Some(r) = self.retractions.get_mut(uid).filter(|r| r.key.2 == n) else {
            return;
        };
        // Kept, and written again on the next connection, until its object would have
        // lapsed on the server anyway: a server that dropped a connection unread (a
        // restarting one does) never had it.
        if r.sent_on != Some(on) {
            self.unsent = self.unsent.saturating_sub(1);
        }
        r.sent_on = Some(on);
        r.last_sent = Some(Instant::now());
        self.stats.retracted += 1;
        self.note_retracting();
    }

    /// A new connection: every retraction is to be written on it.
    fn connected(&mut self) {
        self.stats.connected = true;
        self.stats.connects += 1;
        self.unsent = self.retractions.len();
        self.note_retracting();
    }

    fn unretract(&mut self, uid: &str) -> Option<Retraction> {
        let r = self.forget(uid)?;
        self.retract_order.remove(&r.key);
        self.note_retracting();
        Some(r)
    }

    fn take(&mut self, e: &CotEvent, held: i64) {
        // The object stands again: what was to retract it is void.
        let retracted = self.unretract(&e.uid).map_or(i64::MIN, |r| r.key.1);
        let held = held.max(e.stale_us).max(retracted);
        if let Some(o) = self.objects.get_mut(&e.uid) {
            o.held_until = o.held_until.max(held);
            if o.event == *e {
                self.stats.unchanged += 1;
                return;
            }
        }
        let rank = precedence(e);
        if !self.objects.contains_key(&e.uid) && !self.make_room(rank) {
            self.stats.refused += 1;
            self.wait(e.clone());
            return;
        }
        let xml = cot::encode(e);
        match self.objects.get_mut(&e.uid) {
            Some(o) if *o.xml == *xml => {
                o.event = e.clone();
                self.stats.unchanged += 1;
            }
            Some(o) => {
                if (o.rank, o.stale_us) != (rank, e.stale_us) {
                    self.by_stale.remove(&(o.stale_us, e.uid.clone()));
                    self.by_rank.remove(&(o.rank, o.stale_us, e.uid.clone()));
                    self.by_stale.insert((e.stale_us, e.uid.clone()));
                    self.by_rank.insert((rank, e.stale_us, e.uid.clone()));
                }
                o.event = e.clone();
                o.xml = xml.into();
                o.stale_us = e.stale_us;
                o.rank = rank;
                o.version += 1;
            }
            None => {
                // A newer offer of an object that was waiting supersedes it.
                if let Some(w) = self.waiting.remove(&e.uid) {
                    self.waiting_order.remove(&ranked(&w));
                }
                self.by_stale.insert((e.stale_us, e.uid.clone()));
                self.by_rank.insert((rank, e.stale_us, e.uid.clone()));
                self.objects.insert(
                    e.uid.clone(),
                    Object {
                        event: e.clone(),
                        xml: xml.into(),
                        stale_us: e.stale_us,
                        rank,
                        version: 1,
                        sent: 0,
                        last_sent: None,
                        held_until: held,
                    },
                );
            }
        }
    }

    fn remove(&mut self, uid: &str) -> Option<Object> {
        let o = self.objects.remove(uid)?;
        self.by_stale.remove(&(o.stale_us, uid.to_string()));
        self.by_rank.remove(&(o.rank, o.stale_us, uid.to_string()));
        Some(o)
    }

    /// Whether there is room for one more object of precedence `rank`: stale objects are
    /// dropped first, then one of lower precedence is moved out to wait.
    fn make_room(&mut self, rank: u8) -> bool {
        while self.objects.len() >= self.cap {
            if let Some((_, uid)) = self.by_stale.first().filter(|(s, _)| *s <= self.now_us) {
                let uid = uid.clone();
                self.remove(&uid);
                continue;
            }
            match self.by_rank.first() {
                Some((lower, _, uid)) if *lower < rank => {
                    let uid = uid.clone();
                    if let Some(o) = self.remove(&uid) {
                        self.stats.displaced += 1;
                        self.wait(o.event);
                    }
                }
                _ => return false,
            }
        }
        true
    }

    /// Keeps an object's latest event until there is room for it.
    fn wait(&mut self, e: CotEvent) {
        if let Some(old) = self.waiting.remove(&e.uid) {
            self.waiting_order.remove(&ranked(&old));
        }
        self.waiting_order.insert(ranked(&e));
        self.waiting.insert(e.uid.clone(), e);
        while self.waiting.len() > self.cap {
            let Some((_, stale, uid)) = self.waiting_order.pop_first() else {
                break;
            };
            self.waiting.remove(&uid);
            if stale > self.now_us {
                self.stats.lost += 1;
            }
        }
    }

    /// Takes in the waiting objects there is room for now, the highest and latest stale
    /// first; the ones gone stale meanwhile are dropped (a client would draw them stale).
    fn take_waiting(&mut self) {
        while let Some((rank, stale, uid)) = self.waiting_order.last().cloned() {
            if stale > self.now_us && !self.make_room(rank) {
                break;
            }
            self.waiting_order.remove(&(rank, stale, uid.clone()));
            let Some(e) = self.waiting.remove(&uid) else {
                continue;
            };
            if stale > self.now_us {
                let held = e.stale_us;
                self.take(&e, held);
            }
        }
    }
}

struct Inner {
    state: Mutex<State>,
    wake: Condvar,
}

impl Inner {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic on the feed's thread poisons nothing the node relies on: go on with it.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// A running feed; dropping it stops its thread.
pub struct Feed {
    inner: Arc<Inner>,
    thread: Option<std::thread::JoinHandle<()>>,
    target: String,
}

impl std::fmt::Debug for Feed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Feed")
            .field("target", &self.target)
            .field("stats", &self.stats())
            .finish()
    }
}

impl Feed {
    /// Starts the feed's thread; it connects in the background (an absent server is not an
    /// error: it is tried again until it answers).
    pub fn start(target: Target, interval: Duration) -> Result<Feed, std::io::Error> {
        let inner = Arc::new(Inner {
            state: Mutex::new(State::new(OBJECTS_MAX)),
            wake: Condvar::new(),
        });
        let name = format!("{target:?}");
        let i = inner.clone();
        let thread = std::thread::Builder::new()
            .name("tak-feed".into())
            .spawn(move || run(&i, &target, interval))?;
        Ok(Feed {
            inner,
            thread: Some(thread),
            target: name,
        })
    }

    /// The picture's events at the node's `now_us`: the changed ones become the objects'
    /// latest state.
    pub fn offer(&self, events: &[CotEvent], now_us: i64) {
        let held: Vec<_> = events.iter().map(|e| (e.clone(), e.stale_us)).collect();
        self.offer_held(&held, now_us);
    }

    /// The same, each event with until when a server may hold some version of its object
    /// (UTC, µs; the picture's `Picture::changes` says it: a track whose stale time a change
    /// of net shortened may be held by a server, from this run or an earlier one, until its
    /// old stale time). Such a version is sent even when stale by the node's clock, on every
    /// connection until then, going stale by the wall clock.
    pub fn offer_held(&self, events: &[(CotEvent, i64)], now_us: i64) {
        self.inner.lock().offer_held(events, now_us);
        self.inner.wake.notify_all();
    }

    /// Retractions at the node's `now_us`: events of objects nothing holds any more, each
    /// with until when a server that has the object would keep it unaided (UTC, µs: its
    /// stale time before it was withdrawn). Each is sent once, on the first connection up,
    /// whatever its stale time, going stale at the latest [`RETRACT_AHEAD`] after the wall
    /// clock's now (see the module's words); an object offered again afterwards stands again.
    pub fn retract(&self, events: &[(CotEvent, i64)], now_us: i64) {
        self.inner.lock().retract(events, now_us);
        self.inner.wake.notify_all();
    }

    /// Waits until every live object's latest state is on the server (or `timeout`): a node
    /// that ends with its input calls this before it exits. Says whether it got there.
    /// Written is not enough: the connection must have stayed up [`SETTLE`] since the last
    /// write, so that a server that closed it unread (a restarting one does) is noticed and
    /// the picture written again on the next (an outside review's node exited "done" into
    /// a dropped connection, and the server kept a withdrawn threat).
    pub fn wait_sent(&self, timeout: Duration) -> bool {
        let until = Instant::now() + timeout;
        loop {
            {
                let st = self.inner.lock();
                let (now, wall) = (st.now_us, wall_us());
                let done = st.stats.connected
                    && st.objects.values().all(|o| {
                        o.version == o.sent || (o.stale_us <= now && o.held_until <= wall)
                    })
                    && st.waiting.values().all(|e| e.stale_us <= now)
                    && st.unsent == 0
                    && st.last_write.is_none_or(|t| t.elapsed() >= SETTLE);
                if done {
                    return true;
                }
            }
            if Instant::now() >= until {
                return false;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    pub fn stats(&self) -> FeedStats {
        self.inner.lock().stats.clone()
    }
}

impl Drop for Feed {
    fn drop(&mut self) {
        self.inner.lock().stop = true;
        self.inner.wake.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

enum Conn {
    Plain(TcpStream),
    Tls(Box<rustls::StreamOwned<rustls::ClientConnection, TcpStream>>),
}

impl Conn {
    fn stream(&self) -> &TcpStream {
        match self {
            Conn::Plain(s) => s,
            Conn::Tls(s) => s.get_ref(),
        }
    }

    fn write_all(&mut self, b: &[u8]) -> std::io::Result<()> {
        match self {
            Conn::Plain(s) => s.write_all(b),
            Conn::Tls(s) => s.write_all(b).and_then(|()| s.flush()),
        }
    }

    /// Reads and drops what the server sent; an error (or the server's close) ends the
    /// connection.
    fn drain(&mut self) -> std::io::Result<u64> {
        self.stream().set_nonblocking(true)?;
        let mut buf = [0u8; 8192];
        let mut total = 0u64;
        let r = loop {
            let n = match self {
                Conn::Plain(s) => s.read(&mut buf),
                Conn::Tls(s) => s.read(&mut buf),
            };
            match n {
                Ok(0) => {
                    break Err(std::io::Error::new(
                        std::io::ErrorKind::ConnectionAborted,
                        "the server closed the connection",
                    ))
                }
                Ok(n) => {
                    total += n as u64;
                    if total as usize >= DRAIN_MAX {
                        break Ok(total);
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break Ok(total),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => break Err(e),
            }
        };
        self.stream().set_nonblocking(false)?;
        r
    }
}

fn connect(target: &Target) -> std::io::Result<Conn> {
    let addr = (target.host.as_str(), target.port)
        .to_socket_addrs()?
        .next()
        .ok_or_else(|| std::io::Error::other(format!("{} resolves to nothing", target.host)))?;
    let s = TcpStream::connect_timeout(&addr, IO_TIMEOUT)?;
    s.set_write_timeout(Some(IO_TIMEOUT))?;
    s.set_read_timeout(Some(IO_TIMEOUT))?;
    s.set_nodelay(true)?;
    match &target.tls {
        None => Ok(Conn::Plain(s)),
        Some(cfg) => {
            let name = rustls::pki_types::ServerName::try_from(target.host.clone())
                .map_err(std::io::Error::other)?;
            let c =
                rustls::ClientConnection::new(cfg.clone(), name).map_err(std::io::Error::other)?;
            let mut t = rustls::StreamOwned::new(c, s);
            // The handshake now, so a refused certificate is this attempt's error, and within
            // one deadline in all: a server that dribbles a byte a second never trips a
            // per-read timeout, and would hold the feed (and a node's exit) forever.
            let until = Instant::now() + IO_TIMEOUT;
            while t.conn.is_handshaking() {
                let left = until.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    return Err(std::io::Error::new(
                        std::io::ErrorKind::TimedOut,
                        "the TLS handshake did not finish in time",
                    ));
                }
                t.sock.set_read_timeout(Some(left))?;
                t.sock.set_write_timeout(Some(left))?;
                // One record at a time (rustls's `complete_io` would loop inside until the
                // handshake ends, past any deadline of ours).
                if t.conn.wants_write() {
                    t.conn.write_tls(&mut t.sock)?;
                } else if t.conn.wants_read() {
                    if t.conn.read_tls(&mut t.sock)? == 0 {
                        return Err(std::io::Error::new(
                            std::io::ErrorKind::UnexpectedEof,
                            "the server closed the connection during the TLS handshake",
                        ));
                    }
                    t.conn
                        .process_new_packets()
                        .map_err(std::io::Error::other)?;
                }
            }
            while t.conn.wants_write() {
                t.conn.write_tls(&mut t.sock)?;
            }
            t.sock.set_read_timeout(Some(IO_TIMEOUT))?;
            t.sock.set_write_timeout(Some(IO_TIMEOUT))?;
            Ok(Conn::Tls(Box::new(t)))
        }
    }
}

/// What is due on this connection now, and when the next deferred object comes due.
/// An event to write: its uid, its encoding and what it is.
type Due = (String, Arc<str>, Written);

/// What a written event was: a version of an object, or a retraction (by its number).
#[derive(Clone, Copy)]
enum Written {
    Version(u64),
    Retraction(u64),
}

/// The wall clock's now, UTC µs (a retraction is timed by it, see [`retraction_at`]).
fn wall_us() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_micros()).unwrap_or(i64::MAX))
}

fn due(st: &mut State, interval: Duration) -> (Vec<Due>, Option<Instant>) {
    let now = Instant::now();
    let node_now = st.now_us;
    let mut out = Vec::new();
    let mut next: Option<Instant> = None;
    let wall = wall_us();
    st.lapse_retractions(wall);
    let on = st.stats.connects;
    for (uid, r) in &st.retractions {
        if r.sent_on == Some(on) {
            continue;
        }
        match r.last_sent.map(|t| t + interval) {
            Some(at) if at > now => next = Some(next.map_or(at, |n| n.min(at))),
            _ => out.push((
                uid.clone(),
                cot::encode(&retraction_at(&r.event, wall)).into(),
                Written::Retraction(r.key.2),
            )),
        }
    }
    for (uid, o) in st.objects.iter_mut() {
        if o.version == o.sent {
            continue;
        }
        // Stale by the node's clock: gone stale before it could be sent, clients would draw
        // it stale anyway; unless a server may still hold a longer-lived version of it, which
        // this one, going stale by the wall clock, replaces.
        let replaces = o.stale_us <= node_now;
        if replaces && o.held_until <= wall {
            o.sent = o.version;
            continue;
        }
        match o.last_sent.map(|t| t + interval) {
            Some(at) if at > now => next = Some(next.map_or(at, |n| n.min(at))),
            _ if replaces => out.push((
                uid.clone(),
                cot::encode(&retraction_at(&o.event, wall)).into(),
                Written::Version(o.version),
            )),
            _ => out.push((uid.clone(), o.xml.clone(), Written::Version(o.version))),
        }
    }
    (out, next)
}

fn fail(inner: &Inner, why: String) {
    let mut st = inner.lock();
    st.stats.connected = false;
    st.stats.failures += 1;
    st.note_retracting();
    st.stats.last_error = Some(why);
}

fn run(inner: &Inner, target: &Target, interval: Duration) {
    let mut pause = RECONNECT;
    // Connections in a row that the server dropped within STABLE.
    let mut flaps = 0u32;
    loop {
        if inner.lock().stop {
            return;
        }
        match connect(target) {
            Ok(conn) => {
                let opened = Instant::now();
                {
                    let mut st = inner.lock();
                    st.connected();
                    // A new connection knows nothing: every live object goes again, as soon
                    // as its interval allows (an object sent just before on the last
                    // connection waits out its interval).
                    for o in st.objects.values_mut() {
                        o.sent = 0;
                    }
                }
                if let Err(e) = serve(inner, conn, interval) {
                    fail(inner, e.to_string());
                }
                // A server that keeps accepting and soon dropping us (flapping) is tried less
                // and less often, so it cannot make the feed resend the picture at its own
                // pace; a restarting server may drop a first connection or two, which costs
                // nothing.
                flaps = if opened.elapsed() < STABLE {
                    flaps + 1
                } else {
                    0
                };
                pause = if flaps > FLAPS_FREE {
                    (RECONNECT * 2u32.saturating_pow(flaps - FLAPS_FREE)).min(RECONNECT_MAX)
                } else {
                    RECONNECT
                };
            }
            Err(e) => fail(inner, e.to_string()),
        }
        // The whole pause, woken early only to stop: every offer notifies, and a busy node
        // with its server away made the feed try to connect on each (an outsider's 60,000
        // offers drew 3,290 refused connections in 0.26 s).
        let until = Instant::now() + pause;
        let mut st = inner.lock();
        loop {
            if st.stop {
                return;
            }
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            st = match inner.wake.wait_timeout(st, left) {
                Ok((st, _)) => st,
                Err(p) => p.into_inner().0,
            };
        }
    }
}

/// Sends on one connection until it breaks (an error) or the feed stops (`Ok`).
fn serve(inner: &Inner, mut conn: Conn, interval: Duration) -> std::io::Result<()> {
    loop {
        let (batch, next) = {
            let mut st = inner.lock();
            if st.stop {
                return Ok(());
            }
            due(&mut st, interval)
        };
        for (uid, xml, written) in &batch {
            conn.write_all(xml.as_bytes())?;
            let mut st = inner.lock();
            st.stats.sent += 1;
            st.last_write = Some(Instant::now());
            match *written {
                // Written on this connection, unless a newer retraction of it came since.
                Written::Retraction(n) => st.written(uid, n),
                Written::Version(v) => {
                    if let Some(o) = st.objects.get_mut(uid) {
                        o.sent = o.sent.max(v);
                        o.last_sent = Some(Instant::now());
                    }
                }
            }
        }
        let ignored = conn.drain()?;
        let mut st = inner.lock();
        st.stats.ignored_bytes += ignored;
        if st.stop {
            return Ok(());
        }
        // Until something is offered, a deferred object comes due, or a look passes (to
        // notice soon a server that went away while nothing changed).
        let wait = next
            .map_or(LOOK, |n| n.saturating_duration_since(Instant::now()))
            .min(LOOK);
        let pending = st.unsent > 0 || st.objects.values().any(|o| o.version != o.sent);
        if !pending || next.is_some() {
            let _ = inner
                .wake
                .wait_timeout(st, wait.max(Duration::from_millis(1)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bridges::cot::Point;

    fn event(uid: &str, remark: &str, stale_us: i64) -> CotEvent {
        CotEvent {
            uid: uid.into(),
            kind: "a-h-A".into(),
            how: "m-f".into(),
            time_us: 0,
            start_us: 0,
            stale_us,
            point: Point {
                lat: 43.7,
                lon: 10.3,
                hae: 120.0,
                ce: 50.0,
                le: 50.0,
            },
            callsign: None,
            remarks: Some(remark.into()),
            track: None,
            links: Vec::new(),
            account: None,
        }
    }

    fn uids(st: &State) -> Vec<&str> {
        st.objects.keys().map(String::as_str).collect()
    }

    #[test]
    fn a_full_picture_keeps_the_latest_of_what_waits_and_drops_the_soonest_stale_beyond_its_bound()
    {
        let mut st = State::new(2);
        st.offer(&[event("a", "1", 10), event("b", "1", 20)], 0);
        // No room: c, d and e wait; only two may, so the one soonest stale (d, at 15) goes.
        st.offer(&[event("c", "1", 30), event("d", "1", 15)], 1);
        st.offer(&[event("e", "1", 40)], 1);
        assert_eq!(
            (st.stats.refused, st.stats.waiting, st.stats.lost),
            (3, 2, 1)
        );
        // A newer offer of a waiting object replaces what waits, and counts as one wait more.
        st.offer(&[event("c", "2", 30)], 1);
        assert_eq!(st.waiting.len(), 2);
        assert_eq!(st.waiting["c"].remarks.as_deref(), Some("2"));
        // At 10 `a` is stale: one room, taken by the waiting object stale latest (e).
        st.offer(&[], 10);
        assert_eq!(uids(&st), ["b", "e"]);
        assert_eq!(st.stats.waiting, 1);
        // At 31 `c`, which waited too long, is stale: it is dropped, not sent (a client would
        // draw it stale) and not counted lost. `b` is stale too, kept (never sent) until its
        // room is needed.
        st.offer(&[], 31);
        assert_eq!(uids(&st), ["b", "e"]);
        assert_eq!((st.stats.waiting, st.stats.lost), (0, 1));
        // A new object now takes b's room.
        st.offer(&[event("f", "1", 50)], 31);
        assert_eq!(uids(&st), ["e", "f"]);
        assert_eq!(st.by_stale.len(), 2);
    }

    #[test]
    fn an_object_whose_stale_time_moves_is_found_by_its_new_one() {
        let mut st = State::new(1);
        st.offer(&[event("a", "1", 10)], 0);
        // Refreshed: stale at 100 now, so at 50 it is live and `b` must wait.
        st.offer(&[event("a", "2", 100)], 5);
        st.offer(&[event("b", "1", 200)], 50);
        assert_eq!(uids(&st), ["a"]);
        assert_eq!(st.stats.waiting, 1);
        st.offer(&[], 100);
        assert_eq!(uids(&st), ["b"]);
        assert_eq!(
            st.by_stale.iter().cloned().collect::<Vec<_>>(),
            [(200, "b".to_string())]
        );
    }

    #[test]
    fn a_full_picture_makes_way_for_what_ranks_higher_and_takes_it_back_highest_first() {
        let of = |uid: &str, kind: &str, stale_us: i64| CotEvent {
            kind: kind.into(),
            ..event(uid, "1", stale_us)
        };
        let mut st = State::new(2);
        st.offer(&[of("p1", "a-p-A", 1000), of("p2", "a-u-A", 900)], 0);
        // A hostile track moves out the pending one soonest stale (p2); a mission then the
        // other; a second mission the hostile track; a third finds only missions, and waits.
        st.offer(&[of("h", "a-h-A", 100)], 1);
        assert_eq!(uids(&st), ["h", "p1"]);
        st.offer(&[of("m1", "b-m-p-w-GOTO", 200)], 1);
        st.offer(&[of("m2", "b-m-p-w-GOTO", 300)], 1);
        assert_eq!(uids(&st), ["m1", "m2"]);
        st.offer(&[of("m3", "b-m-p-w-GOTO", 400)], 1);
        assert_eq!(
            (st.stats.displaced, st.stats.refused, st.stats.waiting),
            (3, 1, 2)
        );
        // Beyond two waiting, the lowest, soonest stale went: p2, then p1.
        assert_eq!(st.waiting.keys().collect::<Vec<_>>(), ["h", "m3"]);
        assert_eq!(st.stats.lost, 2);
        // At 200 m1 is stale: room, and the highest waiting (m3) goes in; h, stale since
        // 100, is dropped when its turn comes, not sent.
        st.offer(&[], 200);
        assert_eq!(uids(&st), ["m2", "m3"]);
        assert!(st.waiting.is_empty());
        // A pending track the net comes to hold hostile ranks higher in its place: a new
        // hostile one moves out the other pending track, not it.
        let mut up = State::new(2);
        up.offer(&[of("x", "a-p-A", 50), of("y", "a-p-A", 60)], 0);
        up.offer(&[of("x", "a-h-A", 50)], 1);
        up.offer(&[of("z", "a-h-A", 70)], 1);
        assert_eq!(uids(&up), ["x", "z"]);
        assert_eq!(up.waiting.keys().collect::<Vec<_>>(), ["y"]);
        // A confirmed threat moves out a suspect track; a suspect one, a pending one; and a
        // vehicle of ours (or a zone), ranked with missions, a threat.
        let mut up = State::new(2);
        up.offer(&[of("s1", "a-s-A", 900), of("s2", "a-s-A", 800)], 0);
        up.offer(&[of("h", "a-h-A", 10)], 1);
        assert_eq!(uids(&up), ["h", "s1"]);
        up.offer(&[of("p", "a-p-A", 5000)], 1);
        assert_eq!(uids(&up), ["h", "s1"], "a pending track moves nothing out");
        up.offer(
            &[
                of("gswarm.vehicle.uav-1", "a-f-A", 20),
                of("zone", "u-d-f", 30),
            ],
            1,
        );
        assert_eq!(uids(&up), ["gswarm.vehicle.uav-1", "zone"]);
        // A track the net reads friend is a track: it moves out nothing of ours or hostile.
        let mut blue = State::new(1);
        blue.offer(&[of("gswarm.track.t", "a-h-A", 10)], 0);
        blue.offer(&[of("gswarm.track.f", "a-f-A", 900)], 1);
        assert_eq!(uids(&blue), ["gswarm.track.t"]);
        assert_eq!(blue.waiting.keys().collect::<Vec<_>>(), ["gswarm.track.f"]);
        // The indices hold what the picture holds.
        assert_eq!(st.by_rank.len(), st.objects.len());
        assert_eq!(st.by_stale.len(), st.objects.len());
        assert_eq!(st.waiting_order.len(), st.waiting.len());
    }

    #[test]
    fn retractions_are_bounded_dropping_what_matters_least_and_replace_their_objects() {
        let pending = |uid: &str| CotEvent {
            kind: "a-p-A".into(),
            ..event(uid, "r", 1)
        };
        let far = i64::MAX / 2;
        let mut st = State::new(2);
        st.offer(&[event("a", "1", 100), event("b", "1", 100)], 0);
        st.offer(&[event("c", "1", 100)], 0);
        assert_eq!(st.waiting.len(), 1, "c waits for room");
        // Retracting a makes room: c goes in; a retraction of b replaces it.
        st.retract(&[(event("a", "r", 1), far)], 5);
        assert_eq!(uids(&st), ["b", "c"]);
        // Ten retractions, eight kept (two objects' worth each four): a pending track's goes
        // first, then of the hostile ones the one a server would drop soonest unaided (b,
        // kept until far - 1); never by name or by order offered (an outside review's flood
        // dropped a real threat's, the first by name).
        let mut more = vec![(event("b", "r", 1), far - 1), (pending("p"), far)];
        more.extend((0..7).map(|i| (event(&format!("x{i}"), "r", 1), far)));
        st.retract(&more, 5);
        assert_eq!(uids(&st), ["c"]);
        let kept: Vec<_> = st.retractions.keys().map(String::as_str).collect();
        assert_eq!(kept, ["a", "x0", "x1", "x2", "x3", "x4", "x5", "x6"]);
        assert_eq!((st.stats.lost, st.stats.retracting), (2, 8));
        assert_eq!(st.retract_order.len(), 8);
        // Offered again, x6 stands: its retraction is void.
        st.offer(&[event("x6", "2", 100)], 6);
        assert_eq!(st.retractions.len(), 7);
        assert_eq!(uids(&st), ["c", "x6"]);
        // A retraction whose object a server would have dropped by now is forgotten.
        st.retract(&[(event("old", "r", 1), 10)], 6);
        st.lapse_retractions(11);
        assert!(!st.retractions.contains_key("old"));
        assert_eq!(st.retract_order.len(), st.retractions.len());
        // The count of unwritten ones is kept step by step, not by a look at each: written
        // on a connection, then a new connection, each step checked against a count.
        let counted = |st: &State| {
            st.retractions
                .values()
                .filter(|r| r.sent_on != Some(st.stats.connects))
                .count()
        };
        assert_eq!(st.unsent, counted(&st));
        st.connected();
        let n = st.retractions["x0"].key.2;
        st.written("x0", n);
        st.written("x0", n);
        assert_eq!((st.unsent, counted(&st)), (6, 6), "seven kept, one written");
        st.unretract("x0");
        st.unretract("x1");
        assert_eq!((st.unsent, counted(&st)), (5, 5));
        st.connected();
        assert_eq!((st.unsent, counted(&st), st.stats.retracting), (5, 5, 5));
    }

    /// A retraction goes stale by the wall clock, not the node's: a node whose clock runs
    /// ahead (an unpaced replay) would otherwise tell the server the object lives on.
    #[test]
    fn a_retraction_goes_stale_by_the_wall_clock_when_the_nodes_runs_ahead() {
        let wall = 1_000_000_000;
        let ahead = CotEvent {
            time_us: wall + 7_200_000_000,
            start_us: wall + 7_200_000_000,
            ..event("a", "r", wall + 7_201_000_000)
        };
        let r = retraction_at(&ahead, wall);
        assert_eq!(
            (r.time_us, r.start_us, r.stale_us),
            (wall, wall, wall + 1_000_000)
        );
        // One already stale by then is sent as it is.
        let behind = CotEvent {
            time_us: wall - 10_000_000,
            ..event("b", "r", wall - 9_000_000)
        };
        assert_eq!(retraction_at(&behind, wall), behind);
    }

    /// An object whose stale time a change of net shortened is still sent when stale by the
    /// node's clock, while a server may hold a longer-lived version of it, and again on the
    /// next connection; one no server can hold any more is not (an outside review's track
    /// fell back from hostile and the server kept the hostile version eight minutes).
    #[test]
    fn a_version_stale_by_the_nodes_clock_goes_while_a_server_may_hold_an_older_one() {
        let mut st = State::new(10);
        let far = i64::MAX / 2;
        st.offer_held(
            &[
                (event("fell-back", "pending", 100), far),
                (event("done", "x", 100), 100),
            ],
            200,
        );
        let (due_now, _) = due(&mut st, Duration::from_millis(1));
        let names: Vec<_> = due_now.iter().map(|(u, _, _)| u.as_str()).collect();
        assert_eq!(names, ["fell-back"]);
        assert!(
            due_now[0].1.contains("remarks>pending<"),
            "{}",
            due_now[0].1
        );
        // Written; a new connection wants it again.
        st.objects.get_mut("fell-back").expect("kept").sent = 1;
        assert!(due(&mut st, Duration::from_millis(1)).0.is_empty());
        st.connected();
        for o in st.objects.values_mut() {
            o.sent = 0;
        }
        std::thread::sleep(Duration::from_millis(2));
        let again: Vec<_> = due(&mut st, Duration::from_millis(1))
            .0
            .into_iter()
            .map(|(u, _, _)| u)
            .collect();
        assert_eq!(again, ["fell-back"]);
    }
}
