//! Cursor on Target (CoT) events: the picture as TAK servers and their clients (ATAK,
//! WinTAK, iTAK) read it. XML, through quick-xml's reader and writer.
//!
//! An event is one object's latest state: `uid` (stable across updates), `type` (the atom's
//! affiliation and dimension, e.g. `a-h-A` hostile air), `how`, the three times (`time`,
//! `start`, `stale`, here in microseconds of UTC), a WGS84 point, and a `<detail>`: the
//! callsign, remarks, course and speed, links (a route's points, or the objects a mission
//! joins), and our own `<__gswarm>` element naming the tokens the object rests on, its
//! evidence and, for a mission, who authorised it. [`event_of`] makes one from an
//! [`Entity`] of the node's picture; [`encode`] and [`decode`] are exact inverses on every
//! event the picture makes (`tests/cot.rs`); [`Framer`] cuts a TCP stream into events.
//!
//! TAK's protobuf encoding (protocol version 1) is not here: it needs the `.proto` files
//! compiled in and TAK servers negotiate down to XML, which every one of them and `taky`
//! speak. Nothing decoded here is authority: a node that reads CoT at all reads it as
//! unsigned observations.

use crate::geo::LocalFrame;
use quick_xml::events::{BytesStart, BytesText, Event};
use quick_xml::reader::Reader;
use quick_xml::writer::Writer;
use quick_xml::XmlVersion;
use serde::Serialize;
use tbcspn::Position;

/// The largest event [`decode`] and [`Framer`] accept: a CoT event is a few hundred bytes;
/// a zone's polygon a few kilobytes.
pub const EVENT_MAX: usize = 64 * 1024;
/// Links one event carries at most (a zone's vertices, a mission's vehicles).
pub const LINKS_MAX: usize = 512;
/// CoT's "unknown" circular and linear error.
pub const ERROR_UNKNOWN: f64 = 9_999_999.0;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Point {
    pub lat: f64,
    pub lon: f64,
    /// Height above the WGS84 ellipsoid, metres.
    pub hae: f64,
    /// Circular and linear error, metres.
    pub ce: f64,
    pub le: f64,
}

/// A `<link>`: another object (`uid`, `type`, `relation`) or a route's or shape's vertex
/// (`point`, latitude and longitude).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum Link {
    Object {
        uid: String,
        kind: String,
        relation: String,
    },
    Point {
        lat: f64,
        lon: f64,
    },
}

/// What our nodes say of the object beyond CoT's own fields (`<__gswarm>`).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Account {
    /// The net's label of the object's latest token (e.g. ConfirmedThreat).
    pub label: String,
    /// The engine's ids of the tokens the object rests on.
    pub tokens: Vec<u64>,
    /// The sensor reports (their sources) the object's evidence comes from.
    pub evidence: Vec<String>,
    /// A mission: who authorised it.
    pub authorised_by: Option<String>,
    /// Civilian traffic: its Remote ID serial.
    pub remote_id: Option<String>,
    /// A vehicle: its mode, its battery, its safety board's state.
    pub mode: Option<String>,
    pub battery: Option<String>,
    pub board: Option<String>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CotEvent {
    pub uid: String,
    /// The event's `type`.
    pub kind: String,
    pub how: String,
    /// Microseconds since 1970-01-01T00:00:00Z.
    pub time_us: i64,
    pub start_us: i64,
    pub stale_us: i64,
    pub point: Point,
    pub callsign: Option<String>,
    pub remarks: Option<String>,
    /// Course (degrees from true north) and speed (m/s).
    pub track: Option<(f64, f64)>,
    pub links: Vec<Link>,
    pub account: Option<Account>,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CotError {
    /// Not well-formed XML, at this byte.
    Xml { at: u64, why: String },
    /// No `<event>` element, or one without this attribute or element.
    Missing(&'static str),
    /// An attribute that is not a finite number, a time, or an integer list.
    Value { field: &'static str, value: String },
    /// Longer than [`EVENT_MAX`], or more links than [`LINKS_MAX`].
    TooLarge { what: &'static str, max: usize },
}

impl std::fmt::Display for CotError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CotError::Xml { at, why } => write!(f, "not XML at byte {at}: {why}"),
            CotError::Missing(what) => write!(f, "no {what}"),
            CotError::Value { field, value } => write!(f, "{field} {value:?} is not valid"),
            CotError::TooLarge { what, max } => write!(f, "{what} beyond {max}"),
        }
    }
}

impl std::error::Error for CotError {}

/// `2027-03-14T09:00:00.000000Z`: CoT's time format, to the microsecond.
pub fn utc_text(us: i64) -> String {
    let secs = us.div_euclid(1_000_000);
    let micros = us.rem_euclid(1_000_000);
    match time::OffsetDateTime::from_unix_timestamp(secs) {
        Ok(d) => format!(
            "{:04}-{:02}-{:02}T{:02}:{:02}:{:02}.{micros:06}Z",
            d.year(),
            u8::from(d.month()),
            d.day(),
            d.hour(),
            d.minute(),
            d.second()
        ),
        // Beyond the calendar `time` covers (±9999 years): the epoch, which no picture uses.
        Err(_) => "1970-01-01T00:00:00.000000Z".into(),
    }
}

/// An RFC 3339 time (what TAK servers write: to the millisecond, `Z` or an offset), in
/// microseconds since the Unix epoch; the calendar is checked (no 31 February).
pub fn parse_utc(s: &str) -> Option<i64> {
    let d = time::OffsetDateTime::parse(s, &time::format_description::well_known::Rfc3339).ok()?;
    i64::try_from(d.unix_timestamp_nanos().div_euclid(1000)).ok()
}

/// Text for XML: the markup characters escaped, and the whitespace that a parser would
/// normalise (tab, line feed, carriage return) as character references, so that
/// [`decode`] returns it exactly. Characters XML 1.0 cannot carry at all (other C0
/// controls) become U+FFFD.
fn xml_text(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '&' => out.push_str("&amp;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\t' => out.push_str("&#9;"),
            '\n' => out.push_str("&#10;"),
            '\r' => out.push_str("&#13;"),
            c if (c as u32) < 0x20 || c == '\u{FFFE}' || c == '\u{FFFF}' => out.push('\u{FFFD}'),
            c => out.push(c),
        }
    }
    out
}

fn start<'a>(name: &'a str, attrs: &[(&str, String)]) -> BytesStart<'a> {
    let mut e = BytesStart::new(name);
    for (k, v) in attrs {
        // Already escaped: pushed as raw bytes, so quick-xml does not escape it twice.
        e.push_attribute(quick_xml::events::attributes::Attribute {
            key: quick_xml::name::QName(k),
            value: std::borrow::Cow::Owned(xml_text(v)),
        });
    }
    e
}

fn list<T: ToString>(xs: &[T]) -> String {
    xs.iter().map(T::to_string).collect::<Vec<_>>().join(",")
}

impl CotEvent {
    /// Whether a client can draw it: its point on the Earth (latitude within ±90°,
    /// longitude within ±180°) and every number of it finite (a non-finite one is not even
    /// an XML Schema double that every client reads).
    pub fn is_placeable(&self) -> bool {
        let p = &self.point;
        let on_earth = |lat: f64, lon: f64| lat.abs() <= 90.0 && lon.abs() <= 180.0;
        let finite = [p.lat, p.lon, p.hae, p.ce, p.le]
            .iter()
            .chain(self.track.iter().flat_map(|(c, s)| [c, s]))
            .all(|x| x.is_finite());
        finite
            && on_earth(p.lat, p.lon)
            && self.links.iter().all(|l| match l {
                Link::Point { lat, lon } => on_earth(*lat, *lon),
                Link::Object { .. } => true,
            })
    }
}

/// The event as one XML document (declaration, then `<event>`).
pub fn encode(e: &CotEvent) -> String {
    let mut w = Writer::new(Vec::new());
    // Writing into a Vec cannot fail; an error here would be quick-xml's own.
    let _ = write_event(&mut w, e);
    let body = String::from_utf8(w.into_inner()).unwrap_or_default();
    format!("<?xml version=\"1.0\" encoding=\"UTF-8\" standalone=\"yes\"?>{body}")
}

fn write_event(w: &mut Writer<Vec<u8>>, e: &CotEvent) -> std::io::Result<()> {
    let p = &e.point;
    w.write_event(Event::Start(start(
        "event",
        &[
            ("version", "2.0".into()),
            ("uid", e.uid.clone()),
            ("type", e.kind.clone()),
            ("how", e.how.clone()),
            ("time", utc_text(e.time_us)),
            ("start", utc_text(e.start_us)),
            ("stale", utc_text(e.stale_us)),
        ],
    )))?;
    w.write_event(Event::Empty(start(
        "point",
        &[
            ("lat", p.lat.to_string()),
            ("lon", p.lon.to_string()),
            ("hae", p.hae.to_string()),
            ("ce", p.ce.to_string()),
            ("le", p.le.to_string()),
        ],
    )))?;
    w.write_event(Event::Start(BytesStart::new("detail")))?;
    write_detail(w, e)?;
    w.write_event(Event::End(quick_xml::events::BytesEnd::new("detail")))?;
    w.write_event(Event::End(quick_xml::events::BytesEnd::new("event")))?;
    Ok(())
}

fn write_detail(w: &mut Writer<Vec<u8>>, e: &CotEvent) -> std::io::Result<()> {
    if let Some(c) = &e.callsign {
        w.write_event(Event::Empty(start("contact", &[("callsign", c.clone())])))?;
    }
    if let Some((course, speed)) = e.track {
        w.write_event(Event::Empty(start(
            "track",
            &[("course", course.to_string()), ("speed", speed.to_string())],
        )))?;
    }
    for l in &e.links {
        let attrs = match l {
            Link::Object {
                uid,
                kind,
                relation,
            } => vec![
                ("uid", uid.clone()),
                ("type", kind.clone()),
                ("relation", relation.clone()),
            ],
            Link::Point { lat, lon } => vec![("point", format!("{lat},{lon}"))],
        };
        w.write_event(Event::Empty(start("link", &attrs)))?;
    }
    if let Some(a) = &e.account {
        let mut attrs = vec![
            ("label", a.label.clone()),
            ("tokens", list(&a.tokens)),
            ("evidence", a.evidence.join(" ")),
        ];
        for (k, v) in [
            ("authorised_by", &a.authorised_by),
            ("remote_id", &a.remote_id),
            ("mode", &a.mode),
            ("battery", &a.battery),
            ("board", &a.board),
        ] {
            if let Some(v) = v {
                attrs.push((k, v.clone()));
            }
        }
        w.write_event(Event::Empty(start("__gswarm", &attrs)))?;
    }
    if let Some(r) = &e.remarks {
        w.write_event(Event::Start(BytesStart::new("remarks")))?;
        w.write_event(Event::Text(BytesText::from_escaped(xml_text(r))))?;
        w.write_event(Event::End(quick_xml::events::BytesEnd::new("remarks")))?;
    }
    Ok(())
}

fn attr(e: &BytesStart<'_>, name: &str) -> Result<Option<String>, CotError> {
    for a in e.attributes() {
        let a = a.map_err(|err| CotError::Xml {
            at: 0,
            why: err.to_string(),
        })?;
        if a.key.local_name().as_ref() == name {
            let v = a
                .normalized_value(XmlVersion::Implicit1_0)
                .map_err(|err| CotError::Xml {
                    at: 0,
                    why: err.to_string(),
                })?;
            return Ok(Some(v.into_owned()));
        }
    }
    Ok(None)
}

fn need(e: &BytesStart<'_>, name: &'static str) -> Result<String, CotError> {
    attr(e, name)?.ok_or(CotError::Missing(name))
}

fn number(field: &'static str, v: &str) -> Result<f64, CotError> {
    v.trim()
        .parse::<f64>()
        .ok()
        .filter(|x| x.is_finite())
        .ok_or_else(|| CotError::Value {
            field,
            value: v.into(),
        })
}

fn time_of(e: &BytesStart<'_>, field: &'static str) -> Result<i64, CotError> {
    let v = need(e, field)?;
    parse_utc(&v).ok_or(CotError::Value { field, value: v })
}

/// One event from a document (a declaration before it is allowed; anything after its end is
/// not read). Unknown detail elements are skipped.
pub fn decode(bytes: &[u8]) -> Result<CotEvent, CotError> {
    if bytes.len() > EVENT_MAX {
        return Err(CotError::TooLarge {
            what: "an event's bytes",
            max: EVENT_MAX,
        });
    }
    let text = std::str::from_utf8(bytes).map_err(|e| CotError::Xml {
        at: e.valid_up_to() as u64,
        why: "not UTF-8".into(),
    })?;
    let mut r = Reader::from_str(text);
    let mut ev: Option<CotEvent> = None;
    let mut in_remarks = false;
    let mut depth = 0usize;
    loop {
        let at = r.buffer_position();
        let x = r.read_event().map_err(|e| CotError::Xml {
            at,
            why: e.to_string(),
        })?;
        match x {
            Event::Start(ref e) | Event::Empty(ref e) => {
                let empty = matches!(x, Event::Empty(_));
                if e.local_name().as_ref() == "event" && ev.is_none() {
                    ev = Some(event_head(e)?);
                } else if let Some(ev) = ev.as_mut() {
                    element(ev, e)?;
                    in_remarks = e.local_name().as_ref() == "remarks" && !empty;
                    if in_remarks {
                        ev.remarks.get_or_insert_with(String::new);
                    }
                }
                if !empty {
                    depth += 1;
                }
            }
            Event::Text(t) if in_remarks => {
                if let Some(r) = ev.as_mut().and_then(|e| e.remarks.as_mut()) {
                    r.push_str(&t.xml_content(XmlVersion::Implicit1_0));
                }
            }
            Event::GeneralRef(g) if in_remarks => {
                if let Some(r) = ev.as_mut().and_then(|e| e.remarks.as_mut()) {
                    crate::xml::push_reference(&g, r);
                }
            }
            Event::End(e) => {
                in_remarks = false;
                depth = depth.saturating_sub(1);
                if e.local_name().as_ref() == "event" && depth == 0 {
                    break;
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    let ev = ev.ok_or(CotError::Missing("event"))?;
    if ev.point.lat.is_nan() {
        return Err(CotError::Missing("point"));
    }
    Ok(ev)
}

fn event_head(e: &BytesStart<'_>) -> Result<CotEvent, CotError> {
    Ok(CotEvent {
        uid: need(e, "uid")?,
        kind: need(e, "type")?,
        how: attr(e, "how")?.unwrap_or_default(),
        time_us: time_of(e, "time")?,
        start_us: time_of(e, "start")?,
        stale_us: time_of(e, "stale")?,
        // Filled by `<point>`; an event without one is refused.
        point: Point {
            lat: f64::NAN,
            lon: f64::NAN,
            hae: 0.0,
            ce: ERROR_UNKNOWN,
            le: ERROR_UNKNOWN,
        },
        callsign: None,
        remarks: None,
        track: None,
        links: Vec::new(),
        account: None,
    })
}

fn opt_number(e: &BytesStart<'_>, field: &'static str, default: f64) -> Result<f64, CotError> {
    attr(e, field)?.map_or(Ok(default), |v| number(field, &v))
}

fn element(ev: &mut CotEvent, e: &BytesStart<'_>) -> Result<(), CotError> {
    match e.local_name().as_ref() {
        "point" => {
            let lat = number("lat", &need(e, "lat")?)?;
            let lon = number("lon", &need(e, "lon")?)?;
            if !(-90.0..=90.0).contains(&lat) || !(-180.0..=180.0).contains(&lon) {
                return Err(CotError::Value {
                    field: "point",
                    value: format!("{lat},{lon}"),
                });
            }
            ev.point = Point {
                lat,
                lon,
                hae: opt_number(e, "hae", 0.0)?,
                ce: opt_number(e, "ce", ERROR_UNKNOWN)?,
                le: opt_number(e, "le", ERROR_UNKNOWN)?,
            };
        }
        "contact" => ev.callsign = attr(e, "callsign")?,
        "track" => {
            ev.track = Some((opt_number(e, "course", 0.0)?, opt_number(e, "speed", 0.0)?));
        }
        "link" => {
            if ev.links.len() >= LINKS_MAX {
                return Err(CotError::TooLarge {
                    what: "links",
                    max: LINKS_MAX,
                });
            }
            ev.links.push(link(e)?);
        }
        "__gswarm" => ev.account = Some(account(e)?),
        _ => {}
    }
    Ok(())
}

fn link(e: &BytesStart<'_>) -> Result<Link, CotError> {
    if let Some(p) = attr(e, "point")? {
        let (lat, lon) = p.split_once(',').ok_or_else(|| CotError::Value {
            field: "link point",
            value: p.clone(),
        })?;
        return Ok(Link::Point {
            lat: number("link point", lat)?,
            lon: number("link point", lon)?,
        });
    }
    Ok(Link::Object {
        uid: need(e, "uid")?,
        kind: attr(e, "type")?.unwrap_or_default(),
        relation: attr(e, "relation")?.unwrap_or_default(),
    })
}

fn account(e: &BytesStart<'_>) -> Result<Account, CotError> {
    let tokens = attr(e, "tokens")?.unwrap_or_default();
    let tokens = if tokens.is_empty() {
        Vec::new()
    } else {
        tokens
            .split(',')
            .map(|t| t.parse::<u64>())
            .collect::<Result<Vec<_>, _>>()
            .map_err(|_| CotError::Value {
                field: "tokens",
                value: tokens.clone(),
            })?
    };
    let evidence = attr(e, "evidence")?.unwrap_or_default();
    Ok(Account {
        label: attr(e, "label")?.unwrap_or_default(),
        tokens,
        evidence: evidence
            .split(' ')
            .filter(|s| !s.is_empty())
            .map(str::to_string)
            .collect(),
        authorised_by: attr(e, "authorised_by")?,
        remote_id: attr(e, "remote_id")?,
        mode: attr(e, "mode")?,
        battery: attr(e, "battery")?,
        board: attr(e, "board")?,
    })
}

/// Cuts a TCP stream of concatenated CoT documents into events, holding at most
/// [`EVENT_MAX`] bytes of one unfinished event.
#[derive(Debug, Default)]
pub struct Framer {
    buf: Vec<u8>,
}

/// What a [`Framer`] gives back: an event's bytes, or an event too long (dropped, and the
/// stream resynchronised at the next `<event`).
#[derive(Debug, PartialEq, Eq)]
pub enum Frame {
    Event(Vec<u8>),
    TooLong { dropped: usize },
}

const END: &[u8] = b"</event>";

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

impl Framer {
    pub fn push(&mut self, bytes: &[u8]) -> Vec<Frame> {
        self.buf.extend_from_slice(bytes);
        let mut out = Vec::new();
        while let Some(end) = find(&self.buf, END) {
            let rest = self.buf.split_off(end + END.len());
            let event = std::mem::replace(&mut self.buf, rest);
            out.push(Frame::Event(event));
        }
        if self.buf.len() > EVENT_MAX {
            // Keep from the last `<event` that might still be whole, else nothing.
            let keep = self
                .buf
                .windows(6)
                .rposition(|w| w == b"<event")
                .filter(|at| self.buf.len() - at <= EVENT_MAX)
                .unwrap_or(self.buf.len());
            out.push(Frame::TooLong { dropped: keep });
            self.buf.drain(..keep);
        }
        out
    }
}

/// The site: its local frame's origin in WGS84, and how engine time maps to UTC: engine
/// time 0 stands for `epoch_us`, and `rate` engine seconds pass a second (1 for a node on
/// real time).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Site {
    pub frame: LocalFrame,
    pub epoch_us: i64,
    pub rate: f64,
}

/// How far (µs) a site's mapping of engine time may drift from the wall clock before
/// [`Site::keep_to_wall`] moves it.
pub const DRIFT_MAX_US: i64 = 1_000_000;

impl Site {
    /// A site whose engine runs on real time from `epoch_us`.
    pub fn new(frame: LocalFrame, epoch_us: i64) -> Site {
        Site {
            frame,
            epoch_us,
            rate: 1.0,
        }
    }

    pub fn utc_us(&self, engine_s: f64) -> i64 {
        self.epoch_us
            .saturating_add((engine_s * 1e6 / self.rate).round() as i64)
    }

    /// Keeps the mapping on the wall clock for an engine that does not run one second a
    /// second from a fixed epoch (a console running its scenario `rate` times faster,
    /// paused, or restarted on its store after a while): engine time `now_s` is
    /// `wall_now_us`. A TAK server judges staleness by the wall clock: mapped from the epoch
    /// alone, a console at ten times kept a threat live there minutes after it had expired,
    /// and after a pause sent tracks already stale (an outside review's). Moves the mapping
    /// only when the rate changed or it drifted more than [`DRIFT_MAX_US`], and says so:
    /// what was written by the old mapping is then off.
    pub fn keep_to_wall(&mut self, now_s: f64, wall_now_us: i64, rate: f64) -> bool {
        let rate = if rate.is_finite() && rate > 0.0 {
            rate
        } else {
            1.0
        };
        let drift = self
            .utc_us(now_s)
            .saturating_sub(wall_now_us)
            .saturating_abs();
        if rate == self.rate && drift <= DRIFT_MAX_US {
            return false;
        }
        self.rate = rate;
        self.epoch_us = wall_now_us.saturating_sub((now_s * 1e6 / rate).round() as i64);
        true
    }

    /// A position of the local frame (east, north, up of the origin, metres) in WGS84:
    /// exactly, through Earth-centred coordinates (not the bridges' tangent plane, whose
    /// error reaches metres at the perimeter's edge).
    pub fn wgs84(&self, p: &Position) -> (f64, f64, f64) {
        crate::geo::enu_to_geodetic(&self.frame, p)
    }
}

pub use netspec::Affiliation;

/// CoT's affiliation letter (the atom's second field).
fn letter(a: Affiliation) -> char {
    match a {
        Affiliation::Pending => 'p',
        Affiliation::Unknown => 'u',
        Affiliation::Friend => 'f',
        Affiliation::Neutral => 'n',
        Affiliation::Suspect => 's',
        Affiliation::Hostile => 'h',
    }
}

/// One object of the node's picture, in the site's frame and engine time.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum Entity {
    /// A sensor track and what the net has made of it.
    Track {
        track: String,
        affiliation: Affiliation,
        pos: Position,
        /// Course (degrees) and speed (m/s), from its last two fixes.
        motion: Option<(f64, f64)>,
        /// Its latest token's time, and the latest expiry among its tokens.
        t_s: f64,
        expiry_s: f64,
        account: Account,
    },
    /// One of our vehicles.
    Vehicle {
        id: String,
        ground: bool,
        pos: Position,
        motion: Option<(f64, f64)>,
        t_s: f64,
        stale_s: f64,
        account: Account,
    },
    /// A mission: from its target, linked to the vehicles tasked and the target's track.
    Mission {
        mission_id: String,
        target: String,
        pos: Position,
        vehicles: Vec<String>,
        t_s: f64,
        expiry_s: f64,
        account: Account,
    },
    /// A zone (no-engagement, corridor) as a closed polygon of the local frame.
    Zone {
        name: String,
        kind: String,
        polygon: Vec<[f64; 2]>,
        t_s: f64,
        stale_s: f64,
    },
}

/// The uid an entity keeps across every update.
pub fn uid_of(e: &Entity) -> String {
    match e {
        Entity::Track { track, .. } => format!("gswarm.track.{track}"),
        Entity::Vehicle { id, .. } => format!("gswarm.vehicle.{id}"),
        Entity::Mission { mission_id, .. } => format!("gswarm.mission.{mission_id}"),
        Entity::Zone { name, .. } => format!("gswarm.zone.{name}"),
    }
}

fn point(site: &Site, p: &Position, ce: f64) -> Point {
    let (lat, lon, hae) = site.wgs84(p);
    Point {
        lat,
        lon,
        hae,
        ce,
        le: ce,
    }
}

/// An event with the entity's uid, type and times, and nothing in its detail yet.
fn head(
    uid: String,
    kind: String,
    how: &str,
    (t_s, stale_s): (f64, f64),
    site: &Site,
    point: Point,
) -> CotEvent {
    CotEvent {
        uid,
        kind,
        how: how.into(),
        time_us: site.utc_us(t_s),
        start_us: site.utc_us(t_s),
        stale_us: site.utc_us(stale_s),
        point,
        callsign: None,
        remarks: None,
        track: None,
        links: Vec::new(),
        account: None,
    }
}

/// The CoT event of an entity: its uid, its type, its times in UTC, its point in WGS84.
pub fn event_of(e: &Entity, site: &Site) -> CotEvent {
    let uid = uid_of(e);
    match e {
        Entity::Track {
            track,
            affiliation,
            pos,
            motion,
            t_s,
            expiry_s,
            account,
        } => CotEvent {
            callsign: Some(track.clone()),
            track: *motion,
            account: Some(account.clone()),
            // Fused from machine sensors.
            ..head(
                uid,
                format!("a-{}-A", letter(*affiliation)),
                "m-f",
                (*t_s, *expiry_s),
                site,
                point(site, pos, 50.0),
            )
        },
        Entity::Vehicle {
            id,
            ground,
            pos,
            motion,
            t_s,
            stale_s,
            account,
        } => CotEvent {
            callsign: Some(id.clone()),
            track: *motion,
            account: Some(account.clone()),
            ..head(
                uid,
                if *ground { "a-f-G" } else { "a-f-A" }.into(),
                "m-g",
                (*t_s, *stale_s),
                site,
                point(site, pos, 5.0),
            )
        },
        Entity::Mission {
            mission_id,
            target,
            pos,
            vehicles,
            t_s,
            expiry_s,
            account,
        } => {
            let mut links: Vec<Link> = vehicles
                .iter()
                .map(|v| Link::Object {
                    uid: format!("gswarm.vehicle.{v}"),
                    kind: "a-f".into(),
                    relation: "p-p".into(),
                })
                .collect();
            links.push(Link::Object {
                uid: format!("gswarm.track.{target}"),
                kind: "a-h-A".into(),
                relation: "t-t".into(),
            });
            CotEvent {
                callsign: Some(mission_id.clone()),
                remarks: Some(format!(
                    "{mission_id}: intercept {target}, authorised by {}",
                    account
                        .authorised_by
                        .as_deref()
                        .unwrap_or("nobody on record")
                )),
                links,
                account: Some(account.clone()),
                // A "go to" waypoint at its target: a point TAK servers keep for clients that
                // connect later (a tasking, `t-s`, they forward once and forget).
                ..head(
                    uid,
                    "b-m-p-w-GOTO".into(),
                    "h-e",
                    (*t_s, *expiry_s),
                    site,
                    point(site, pos, 50.0),
                )
            }
        }
        Entity::Zone {
            name,
            kind,
            polygon,
            t_s,
            stale_s,
        } => zone_event(uid, name, kind, polygon, (*t_s, *stale_s), site),
    }
}

/// A zone as a drawn polygon (`u-d-f`): its vertices as links, its point at their centre.
fn zone_event(
    uid: String,
    name: &str,
    kind: &str,
    polygon: &[[f64; 2]],
    times: (f64, f64),
    site: &Site,
) -> CotEvent {
    let links: Vec<Link> = polygon
        .iter()
        .take(LINKS_MAX)
        .map(|[e_m, n_m]| {
            let (lat, lon, _) = site.wgs84(&Position {
                e_m: *e_m,
                n_m: *n_m,
                u_m: 0.0,
            });
            Link::Point { lat, lon }
        })
        .collect();
    let n = polygon.len().max(1) as f64;
    let centre = Position {
        e_m: polygon.iter().map(|p| p[0]).sum::<f64>() / n,
        n_m: polygon.iter().map(|p| p[1]).sum::<f64>() / n,
        u_m: 0.0,
    };
    CotEvent {
        callsign: Some(name.to_string()),
        remarks: Some(kind.to_string()),
        links,
        ..head(
            uid,
            "u-d-f".into(),
            "h-e",
            times,
            site,
            point(site, &centre, ERROR_UNKNOWN),
        )
    }
}
