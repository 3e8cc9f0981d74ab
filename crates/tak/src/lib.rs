//! The picture where operators already look: what a live node knows, streamed to a TAK
//! server as Cursor on Target.
//!
//! This crate owns the reading of a node's record as the objects of a common operational
//! picture ([`picture`]: sensor tracks with the affiliation the net has decided, missions
//! linked to their vehicles and target, each with the tokens and evidence it rests on and who
//! authorised it), the TAK server address and its TLS client identity ([`target`]), and the
//! feed ([`feed`]): one thread that keeps each object's latest event, sends only what changed,
//! at most one event per object per interval, and, after a server restart, reconnects and
//! sends every live object again. The events themselves are `bridges::cot`'s.
//!
//! It must not decide or authorise anything, and nothing it reads from a TAK server reaches
//! a node: the feed drains what the server sends it (other clients' markers, chat, pings)
//! and drops it unread. A CoT event carries no signature a node's gate could check, so a
//! marker is never an authorisation; a node that wanted operators' markers would have to take
//! them as ordinary, unsigned observation tokens, and none does.

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

pub mod feed;
pub mod picture;
pub mod target;

pub use bridges::cot::Site;
pub use bridges::geo::{LocalFrame, COASTAL};
pub use feed::{Feed, FeedStats};

/// What a live node needs to feed a TAK server: where, how often per object at most, and
/// where its site is on the Earth.
#[derive(Clone, Debug)]
pub struct Config {
    pub target: Target,
    /// At most one event per object per this interval.
    pub interval: std::time::Duration,
    /// The site's local frame (its origin in WGS84): the net's positions are metres from it.
    pub frame: LocalFrame,
}

/// The default interval between two events of one object.
pub const INTERVAL: std::time::Duration = std::time::Duration::from_millis(500);

/// A keep-alive: an object that has not changed for this long is sent again (with its time
/// moved on), so that a client does not draw it stale while it is not.
pub const KEEP_ALIVE_S: f64 = 300.0;

/// A live node's feed: the picture read from its record, the site, and the feed's thread.
#[derive(Debug)]
pub struct Live {
    pub picture: Picture,
    pub site: Site,
    pub feed: Feed,
    /// The feed's counts of a full picture last told the operator, and when.
    told: (Fullness, Option<std::time::Instant>),
}

/// How a full picture has shown so far: offers that waited, objects moved out for higher
/// ones, states dropped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Fullness {
    refused: u64,
    displaced: u64,
    lost: u64,
}

/// A full picture is told the operator at most this often while it stays full.
pub const NOTICE_EVERY: std::time::Duration = std::time::Duration::from_secs(10);

impl Live {
    /// Starts the feed for a node running `spec` whose engine time 0 is `epoch_us` (UTC).
    pub fn start(c: &Config, spec: &netspec::NetSpec, epoch_us: i64) -> std::io::Result<Live> {
        Ok(Live {
            picture: Picture::new(spec),
            site: Site::new(c.frame, epoch_us),
            feed: Feed::start(c.target.clone(), c.interval)?,
            told: (Fullness::default(), None),
        })
    }

    /// Keeps the feed's UTC on the wall clock for a node whose engine time `now_s` does not
    /// run one second a second from its epoch (a console at `rate` times, paused, or
    /// restarted on its store: [`Site::keep_to_wall`]). When the mapping moves, every object
    /// is offered again by the new one: what a server holds was written by the old.
    pub fn keep_to_wall(&mut self, now_s: f64, rate: f64) -> bool {
        let wall_us = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| i64::try_from(d.as_micros()).unwrap_or(i64::MAX));
        let moved = self.site.keep_to_wall(now_s, wall_us, rate);
        if moved {
            self.picture.touch_all();
        }
        moved
    }

    /// Every net the node ran, by version (`node::Node::net_versions`: 0 its first, the
    /// last the one in force): the picture reads each part of the record by the net it ran
    /// under ([`Picture::know`]); a version is parsed once, when it is first told. A text
    /// that does not parse (each was checked when it was applied, so it should) is skipped
    /// and said; what follows its change is read by the net before it.
    pub fn follow(&mut self, versions: &[String]) -> Result<(), netspec::NetFileError> {
        self.picture.reader.follow(versions)
    }

    /// Reads the record's new events and offers what they changed in the picture, with
    /// `more` (the node's vehicles and zones, if it has any), at engine time `now_s`. The
    /// feed keeps every object's latest event, so what did not change is not built again:
    /// a publish costs what changed, not the whole picture.
    pub fn publish(
        &mut self,
        record: &tbcspn::Record,
        more: Vec<bridges::cot::Entity>,
        now_s: f64,
    ) {
        self.picture.update(record);
        self.picture.at(now_s);
        let (standing, retracted) = self.picture.changes();
        let site = &self.site;
        // Each with until when a server may hold some version of it (UTC, µs).
        let held = |es: Vec<(bridges::cot::Entity, f64)>| -> Vec<_> {
            es.iter()
                .map(|(e, until_s)| (bridges::cot::event_of(e, site), site.utc_us(*until_s)))
                .collect()
        };
        let now_us = site.utc_us(now_s);
        // Retractions first: an object retracted and standing again in one publish stands.
        self.feed.retract(&held(retracted), now_us);
        let mut offers = held(standing);
        offers.extend(more.iter().map(|e| {
            let ev = bridges::cot::event_of(e, site);
            let stale = ev.stale_us;
            (ev, stale)
        }));
        self.feed.offer_held(&offers, now_us);
    }
}
impl Live {
    /// A line for the operator when the picture has been full since the last one (objects
    /// waiting for room, moved out for higher ones, lost), at most one a [`NOTICE_EVERY`]:
    /// what TAK shows is then not all the node knows, and an operator must not learn that
    /// only when the node exits (an outside review's flood said so on stderr at the end only).
    pub fn notice(&mut self) -> Option<String> {
        let st = self.feed.stats();
        let now = Fullness {
            refused: st.refused,
            displaced: st.displaced,
            lost: st.lost,
        };
        let (was, at) = self.told;
        if now == was || at.is_some_and(|t| t.elapsed() < NOTICE_EVERY) {
            return None;
        }
        self.told = (now, Some(std::time::Instant::now()));
        Some(fullness(&st))
    }

    /// While the picture is full (objects wait for room) or has dropped objects, what it
    /// lacks, in the words of [`Live::notice`]; `None` while TAK shows all the node knows.
    /// The console shows it on its page for as long as it holds.
    pub fn full_picture(&self) -> Option<String> {
        let st = self.feed.stats();
        (st.waiting > 0 || st.lost > 0).then(|| fullness(&st))
    }
}

fn fullness(st: &feed::FeedStats) -> String {
    format!(
        "TAK picture full ({} objects): {} wait for room, {} moved out for higher ones \
         (missions, threats), {} dropped; what TAK shows is not all the node knows",
        feed::OBJECTS_MAX,
        st.waiting,
        st.displaced,
        st.lost
    )
}

pub use picture::Picture;
pub use target::{Target, TargetError};
