//! Absolute time for authority: UTC instants (µs since the Unix epoch), and a deployment's
//! mapping from them to its engine's time.
//!
//! People sign and keys are valid in calendar time; the engine counts microseconds from its
//! deployment's *epoch* (the UTC instant its engine time 0 stands for, fixed when its store is
//! created). This module owns that mapping and the RFC 3339 text form (`2027-03-14T09:00:00Z`)
//! registries and commands use; it reads no clock (the caller passes the instant).

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use tbcspn::Time;

/// A UTC instant, microseconds since 1970-01-01T00:00:00Z.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Utc(pub i64);

impl Utc {
    /// The last instant the text form can say (9999-12-31T23:59:59Z): "no end".
    pub const END: Utc = Utc(253_402_300_799_000_000);

    /// Parses `YYYY-MM-DDTHH:MM:SS[.ffffff]Z` (UTC only: an offset would make the same text
    /// mean different instants to different readers). The calendar is the `time` crate's
    /// RFC 3339 reader, so 2027-02-31 is refused rather than read as March 3; on top of it, a
    /// year from 1970, at most microseconds, and no leap second (the engine's clock has none).
    pub fn parse(text: &str) -> Result<Utc, String> {
        let bad = || format!("{text:?} is not a UTC time like 2027-03-14T09:00:00Z");
        let body = text.strip_suffix('Z').ok_or_else(bad)?;
        let (date, clock) = body.split_once('T').ok_or_else(bad)?;
        let frac = clock.split_once('.').map_or("", |(_, f)| f);
        if date.len() != 10 || frac.len() > 6 || clock.get(6..8) == Some("60") {
            return Err(bad());
        }
        let t = time::OffsetDateTime::parse(text, &time::format_description::well_known::Rfc3339)
            .map_err(|_| bad())?;
        if t.year() < 1970 {
            return Err(bad());
        }
        i64::try_from(t.unix_timestamp_nanos() / 1000)
            .map(Utc)
            .map_err(|_| bad())
    }

    pub fn plus_secs(self, s: f64) -> Utc {
        Utc(self.0.saturating_add((s * 1e6).round() as i64))
    }
}

impl fmt::Display for Utc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Never an error: `to_string` panics on one, and an instant past the calendar's
        // years (a clock pushed there by a configuration) is still printed, as its count.
        let Ok(t) = time::OffsetDateTime::from_unix_timestamp_nanos(i128::from(self.0) * 1000)
        else {
            return write!(f, "{} µs from 1970-01-01T00:00:00Z", self.0);
        };
        write!(
            f,
            "{:04}-{:02}-{:02}T{:02}:{:02}:{:02}",
            t.year(),
            u8::from(t.month()),
            t.day(),
            t.hour(),
            t.minute(),
            t.second()
        )?;
        if t.microsecond() != 0 {
            write!(f, ".{:06}", t.microsecond())?;
        }
        f.write_str("Z")
    }
}

impl Serialize for Utc {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Utc {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Utc, D::Error> {
        let text = String::deserialize(d)?;
        Utc::parse(&text).map_err(serde::de::Error::custom)
    }
}

/// Who a store is, and when its engine's time 0 is: authorisations are signed for both.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct Deployment {
    pub id: String,
    /// The UTC instant engine time 0 stands for.
    pub epoch: Utc,
}

impl Deployment {
    pub fn new(id: &str, epoch: Utc) -> Deployment {
        Deployment {
            id: id.into(),
            epoch,
        }
    }
    /// The UTC instant of engine time `t`.
    pub fn utc(&self, t: Time) -> Utc {
        Utc(self.epoch.0.saturating_add(t.0))
    }
    /// The engine time of `u` (negative, and so unusable, before the epoch).
    pub fn engine_time(&self, u: Utc) -> Time {
        Time(u.0.saturating_sub(self.epoch.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_round_trips_and_refuses_what_it_cannot_mean() {
        for s in [
            "1970-01-01T00:00:00Z",
            "2027-03-14T09:00:00Z",
            "2028-02-29T23:59:59.000001Z",
            "2400-12-31T12:00:00.5Z",
        ] {
            let u = Utc::parse(s).expect(s);
            let back = Utc::parse(&u.to_string()).expect("own output");
            assert_eq!(u, back, "{s} -> {u}");
        }
        assert_eq!(Utc::parse("1970-01-02T00:00:01Z"), Ok(Utc(86_401_000_000)));
        assert_eq!(Utc::parse(&Utc::END.to_string()), Ok(Utc::END));
        assert_eq!(
            Utc::parse("2027-03-14T09:00:00Z").map(|u| u.0),
            Ok(1_805_014_800_000_000)
        );
        // An instant past the calendar prints (as its count) and does not read back.
        let far = Utc(i64::MAX).to_string();
        assert!(far.contains("µs from 1970"), "{far}");
        assert!(Utc::parse(&far).is_err());
        for bad in [
            "2027-02-29T00:00:00Z",
            "2027-03-14T09:00:00",
            "2027-03-14T09:00:00+01:00",
            "2027-3-14T09:00:00Z",
            "2027-03-14 09:00:00Z",
            "2027-03-14T24:00:00Z",
            "2027-03-14T09:00:00.1234567Z",
            "",
            "-2027-03-14T09:00:00Z",
        ] {
            assert!(Utc::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_deployment_maps_engine_time_both_ways() {
        let d = Deployment::new("x", Utc::parse("2027-03-14T09:00:00Z").expect("t"));
        let t = Time::from_secs_f64(25.0).expect("t");
        assert_eq!(d.utc(t).to_string(), "2027-03-14T09:00:25Z");
        assert_eq!(d.engine_time(d.utc(t)), t);
    }
}
