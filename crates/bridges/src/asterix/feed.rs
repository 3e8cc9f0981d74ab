//! A radar feed as radars and trackers send it: a datagram holds any number of data blocks,
//! each of any category and with any number of records; service messages (CAT034 beside
//! CAT048 plots, CAT065 beside CAT062 tracks) are interleaved with the data. [`datagram`]
//! reads every record of every block, and refuses — typed, never silently — what it cannot
//! read; [`RadarWatch`] follows a radar's north markers and notices when it falls silent.

use super::{blocks, cat034, cat048, cat062, cat065, AsterixError};
use serde::Serialize;

/// One record of a datagram, typed by its category.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum Record {
    Plot(cat048::TargetReport),
    Track(cat062::SystemTrack),
    RadarService(cat034::ServiceMessage),
    TrackerService(cat065::SdpsMessage),
}

/// A refused part of a datagram: the block it was in (its index and category, when its
/// header could be read) and why.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Refused {
    pub block: usize,
    pub cat: Option<u8>,
    pub error: String,
}

/// Everything read from one datagram, in the order it was sent.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Datagram {
    pub records: Vec<Record>,
    pub refused: Vec<Refused>,
}

impl Datagram {
    /// The CAT048 target reports, in order.
    pub fn plots(&self) -> impl Iterator<Item = &cat048::TargetReport> {
        self.records.iter().filter_map(|r| match r {
            Record::Plot(p) => Some(p),
            _ => None,
        })
    }
}

fn push<R>(
    out: &mut Datagram,
    block: usize,
    cat: u8,
    decoded: Result<Vec<Result<R, AsterixError>>, AsterixError>,
    wrap: fn(R) -> Record,
) {
    let refuse = |e: AsterixError| Refused {
        block,
        cat: Some(cat),
        error: e.to_string(),
    };
    match decoded {
        Ok(records) => {
            for r in records {
                match r {
                    Ok(r) => out.records.push(wrap(r)),
                    Err(e) => out.refused.push(refuse(e)),
                }
            }
        }
        Err(e) => out.refused.push(refuse(e)),
    }
}

/// Reads every block and record of a datagram. A block of a category not read here is
/// refused whole (its LEN still finds the next block); a block whose LEN does not fit ends
/// the datagram (nothing after it can be found); a record that cannot be split ends its
/// block; a record that splits but does not decode is refused alone.
pub fn datagram(data: &[u8]) -> Datagram {
    let mut out = Datagram::default();
    for (i, b) in blocks(data).into_iter().enumerate() {
        match b {
            Ok((cat, block)) => match cat {
                cat048::CAT => push(&mut out, i, cat, cat048::decode_block(block), Record::Plot),
                cat062::CAT => push(&mut out, i, cat, cat062::decode_block(block), Record::Track),
                cat034::CAT => push(
                    &mut out,
                    i,
                    cat,
                    cat034::decode_block(block),
                    Record::RadarService,
                ),
                cat065::CAT => push(
                    &mut out,
                    i,
                    cat,
                    cat065::decode_block(block),
                    Record::TrackerService,
                ),
                other => out.refused.push(Refused {
                    block: i,
                    cat: Some(other),
                    error: AsterixError::Category { cat: other }.to_string(),
                }),
            },
            Err(e) => out.refused.push(Refused {
                block: i,
                cat: None,
                error: e.to_string(),
            }),
        }
    }
    out
}

/// What a radar's service messages say about it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum RadarEvent {
    /// The first north marker of a radar, or the first after a silence.
    Up { radar: (u8, u8), tod_s: f64 },
    /// No north marker for longer than [`RadarWatch::SILENT_TURNS`] rotations.
    Silent {
        radar: (u8, u8),
        last_north_s: f64,
        noticed_s: f64,
    },
    /// The radar says its data must not be used operationally (I034/050 NOGO).
    NoGo { radar: (u8, u8), tod_s: f64 },
}

/// Follows one radar's north markers. Time is the feed's time of day, passed in.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RadarWatch {
    /// The last north marker's time and the rotation period it gave.
    last_north: Option<(f64, f64)>,
    radar: Option<(u8, u8)>,
    silent: bool,
    nogo: bool,
}

impl RadarWatch {
    /// Turns without a north marker before the radar is called silent: one missed marker is
    /// a lost datagram, two in a row is a radar that has stopped turning or sending.
    pub const SILENT_TURNS: f64 = 2.5;
    /// The rotation period assumed when a marker does not say (a typical 4 s surveillance
    /// radar turn).
    pub const DEFAULT_ROTATION_S: f64 = 4.0;

    /// Takes a service message; returns what it changes.
    pub fn service(&mut self, m: &cat034::ServiceMessage) -> Option<RadarEvent> {
        let radar = (m.sac, m.sic);
        let tod_s = m.tod_s?;
        if m.com.is_some_and(|c| c.nogo) {
            let first = !self.nogo;
            self.nogo = true;
            self.radar = Some(radar);
            return first.then_some(RadarEvent::NoGo { radar, tod_s });
        }
        self.nogo = false;
        if m.kind != cat034::MessageType::NorthMarker {
            return None;
        }
        let rotation = m
            .rotation_s
            .filter(|r| *r > 0.0)
            .unwrap_or(Self::DEFAULT_ROTATION_S);
        let was_up = self.last_north.is_some() && !self.silent;
        self.last_north = Some((tod_s, rotation));
        self.radar = Some(radar);
        self.silent = false;
        (!was_up).then_some(RadarEvent::Up { radar, tod_s })
    }

    /// Whether the radar fell silent by `now_s`; says so once per silence.
    pub fn tick(&mut self, now_s: f64) -> Option<RadarEvent> {
        let (last, rotation) = self.last_north?;
        if self.silent || now_s - last <= Self::SILENT_TURNS * rotation {
            return None;
        }
        self.silent = true;
        Some(RadarEvent::Silent {
            radar: self.radar.unwrap_or((0, 0)),
            last_north_s: last,
            noticed_s: now_s,
        })
    }

    /// Whether the radar is heard and its data usable.
    pub fn healthy(&self) -> bool {
        self.last_north.is_some() && !self.silent && !self.nogo
    }
}
