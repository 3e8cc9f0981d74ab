//! Key expressions, as Zenoh writes them: `/`-separated chunks, `*` for exactly one chunk,
//! `**` for any number (zero included). The coordination space's keys:
//!
//! | key | what |
//! |---|---|
//! | `gswarm/<sector>/sensor/<modality>` | a sensor gateway's observation tokens |
//! | `gswarm/<sector>/border/<from>/<modality>` | a report near sector `<from>`'s boundary, forwarded to its neighbour `<sector>` |
//! | `gswarm/<sector>/coord/<label>` | coordination-level tokens a sector forwards upward |
//! | `gswarm/<sector>/summary` | a sector's vehicle availability summary |
//! | `gswarm/<sector>/ack` | the command node has a sector's ConfirmedThreat |
//! | `gswarm/<sector>/heartbeat` | the command node is reachable (once a second) |
//! | `gswarm/<sector>/vehicle/<id>/task` | a task for one vehicle |
//! | `gswarm/<sector>/vehicle/<id>/status` | that vehicle's status |
//! | `gswarm/<sector>/vehicle/<id>/ack` | that vehicle has a task (its mission id) |

pub fn sensor(sector: &str, modality: &str) -> String {
    format!("gswarm/{sector}/sensor/{modality}")
}
/// Where sector `from` forwards a report near its boundary with `to`.
pub fn border(to: &str, from: &str, modality: &str) -> String {
    format!("gswarm/{to}/border/{from}/{modality}")
}
pub fn coord(sector: &str, label: &str) -> String {
    format!("gswarm/{sector}/coord/{label}")
}
pub fn summary(sector: &str) -> String {
    format!("gswarm/{sector}/summary")
}
pub fn heartbeat(sector: &str) -> String {
    format!("gswarm/{sector}/heartbeat")
}
pub fn ack(sector: &str) -> String {
    format!("gswarm/{sector}/ack")
}
pub fn task(sector: &str, vehicle: &str) -> String {
    format!("gswarm/{sector}/vehicle/{vehicle}/task")
}

/// A vehicle's acknowledgement of a task it received (acted on or not).
pub fn task_ack(sector: &str, vehicle: &str) -> String {
    format!("gswarm/{sector}/vehicle/{vehicle}/ack")
}

/// Where a vehicle's seal on a task it took is addressed: never published, only kept in its
/// store, so that a copy of its acknowledgements (which it sends for every task it receives,
/// acted on or not) cannot stand for it.
pub fn task_took(sector: &str, vehicle: &str) -> String {
    format!("gswarm/{sector}/vehicle/{vehicle}/took")
}

/// Whether `name` can stand as one chunk of a key (a sector's or a vehicle's name): not empty,
/// and only letters, digits, `-`, `_` and `.` (no `/`, no wildcard).
pub fn is_chunk(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

/// Whether `key` (no wildcards) is in the set `expr` denotes. Parses `expr` on every call:
/// a router holding subscriptions keeps them as [`KeyExpr`]s.
pub fn matches(expr: &str, key: &str) -> bool {
    KeyExpr::new(expr).matches(key)
}

/// One chunk of a key expression.
#[derive(Clone, Debug, PartialEq, Eq)]
enum Chunk {
    Literal(Box<str>),
    /// `*`: exactly one chunk.
    One,
    /// `**`: any number of chunks, zero included.
    Any,
}

/// A key expression parsed once into its chunks, so that routing a publication splits only
/// the key (once, for every subscription it is matched against), never the expressions.
/// Every matcher of the crate, [`matches`] included, is this one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct KeyExpr {
    chunks: Box<[Chunk]>,
}

/// A key split into its chunks, held inline for the keys of the coordination space (at most
/// six chunks).
pub type KeyChunks<'a> = smallvec::SmallVec<[&'a str; 8]>;

/// `key`'s chunks, for [`KeyExpr::matches_chunks`].
pub fn chunks(key: &str) -> KeyChunks<'_> {
    key.split('/').collect()
}

impl KeyExpr {
    pub fn new(text: &str) -> KeyExpr {
        let chunks = text
            .split('/')
            .map(|c| match c {
                "*" => Chunk::One,
                "**" => Chunk::Any,
                lit => Chunk::Literal(lit.into()),
            })
            .collect();
        KeyExpr { chunks }
    }

    /// The literal chunks it starts with, up to `n` of them (a router indexes its
    /// subscriptions by them).
    pub fn literal_prefix(&self, n: usize) -> Option<smallvec::SmallVec<[&str; 2]>> {
        let lits: smallvec::SmallVec<[&str; 2]> = self
            .chunks
            .iter()
            .take(n)
            .map_while(|c| match c {
                Chunk::Literal(l) => Some(&**l),
                _ => None,
            })
            .collect();
        (lits.len() == n).then_some(lits)
    }

    pub fn matches(&self, key: &str) -> bool {
        self.matches_chunks(&chunks(key))
    }

    /// Whether the key whose chunks are `key` is in the set.
    pub fn matches_chunks(&self, key: &[&str]) -> bool {
        fn go(e: &[Chunk], k: &[&str]) -> bool {
            match (e.first(), k.first()) {
                (None, None) => true,
                (Some(Chunk::Any), _) => go(&e[1..], k) || (!k.is_empty() && go(e, &k[1..])),
                (Some(Chunk::One), Some(_)) => go(&e[1..], &k[1..]),
                (Some(Chunk::Literal(a)), Some(b)) if **a == **b => go(&e[1..], &k[1..]),
                _ => false,
            }
        }
        go(&self.chunks, key)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wildcards_match_as_in_zenoh() {
        assert!(matches("gswarm/**", "gswarm/s1/sensor/radar"));
        assert!(matches(
            "gswarm/*/coord/**",
            "gswarm/s7/coord/ConfirmedThreat"
        ));
        assert!(!matches("gswarm/*/coord/**", "gswarm/s7/sensor/radar"));
        assert!(matches("gswarm/s1/sensor/**", "gswarm/s1/sensor/radar"));
        assert!(!matches("gswarm/s1/sensor/**", "gswarm/s10/sensor/radar"));
        assert!(matches(
            "gswarm/s1/vehicle/uav-3/task",
            "gswarm/s1/vehicle/uav-3/task"
        ));
        assert!(!matches(
            "gswarm/s1/vehicle/uav-3/task",
            "gswarm/s1/vehicle/uav-30/task"
        ));
        assert!(matches("a/**/b", "a/b") && matches("a/**/b", "a/x/y/b"));
        assert!(!matches("a/*", "a") && !matches("a/*", "a/b/c") && matches("a/*", "a/b"));
    }

    #[test]
    fn a_literal_prefix_is_read_off_the_leading_chunks() {
        let e = KeyExpr::new("gswarm/s1/vehicle/*/task");
        assert_eq!(e.literal_prefix(2).as_deref(), Some(&["gswarm", "s1"][..]));
        assert_eq!(KeyExpr::new("gswarm/*/coord/**").literal_prefix(2), None);
        assert_eq!(KeyExpr::new("gswarm").literal_prefix(2), None);
    }
}
