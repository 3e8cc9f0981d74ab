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

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's `days_from_civil`).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The date of a day count since 1970-01-01 (`civil_from_days`).
fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (
        if m <= 2 {
            yoe + era * 400 + 1
        } else {
            yoe + era * 400
        },
        m,
        d,
    )
}

const US_PER_DAY: i64 = 86_400_000_000;

impl Utc {
    /// The last instant the text form can say (9999-12-31T23:59:59Z): "no end".
    pub const END: Utc = Utc(253_402_300_799_000_000);

    /// Parses `YYYY-MM-DDTHH:MM:SS[.ffffff]Z` (UTC only: an offset would make the same text
    /// mean different instants to different readers).
    pub fn parse(text: &str) -> Result<Utc, String> {
        let bad = || format!("{text:?} is not a UTC time like 2027-03-14T09:00:00Z");
        let s = text.strip_suffix('Z').ok_or_else(bad)?;
        let (date, time) = s.split_once('T').ok_or_else(bad)?;
        let num = |p: &str, lo: i64, hi: i64| -> Result<i64, String> {
            if p.is_empty() || !p.bytes().all(|b| b.is_ascii_digit()) {
                return Err(bad());
            }
            let v: i64 = p.parse().map_err(|_| bad())?;
            if (lo..=hi).contains(&v) {
                Ok(v)
            } else {
                Err(bad())
            }
        };
        let mut d = date.split('-');
        let (y, m, day) = match (d.next(), d.next(), d.next(), d.next()) {
            (Some(y), Some(m), Some(dd), None) if y.len() == 4 && m.len() == 2 && dd.len() == 2 => {
                (num(y, 1970, 9999)?, num(m, 1, 12)?, num(dd, 1, 31)?)
            }
            _ => return Err(bad()),
        };
        let (hms, frac) = time.split_once('.').unwrap_or((time, ""));
        let mut t = hms.split(':');
        let (hh, mm, ss) = match (t.next(), t.next(), t.next(), t.next()) {
            (Some(h), Some(m), Some(s), None) if h.len() == 2 && m.len() == 2 && s.len() == 2 => {
                (num(h, 0, 23)?, num(m, 0, 59)?, num(s, 0, 59)?)
            }
            _ => return Err(bad()),
        };
        let us = if frac.is_empty() {
            0
        } else if frac.len() <= 6 {
            num(frac, 0, 999_999)? * 10_i64.pow(6 - frac.len() as u32)
        } else {
            return Err(bad());
        };
        let days = days_from_civil(y, m, day);
        // 2027-02-31 would silently become March 3: refuse a date that does not round-trip.
        if civil_from_days(days) != (y, m, day) {
            return Err(bad());
        }
        Ok(Utc(days * US_PER_DAY
            + ((hh * 60 + mm) * 60 + ss) * 1_000_000
            + us))
    }

    pub fn plus_secs(self, s: f64) -> Utc {
        Utc(self.0.saturating_add((s * 1e6).round() as i64))
    }
}

impl fmt::Display for Utc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let days = self.0.div_euclid(US_PER_DAY);
        let rem = self.0.rem_euclid(US_PER_DAY);
        let (y, m, d) = civil_from_days(days);
        let secs = rem / 1_000_000;
        let us = rem % 1_000_000;
        write!(
            f,
            "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}",
            secs / 3600,
            secs / 60 % 60,
            secs % 60
        )?;
        if us != 0 {
            write!(f, ".{us:06}")?;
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
