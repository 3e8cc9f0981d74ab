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

/// Whether `key` (no wildcards) is in the set `expr` denotes.
/// Whether `name` can stand as one chunk of a key (a sector's or a vehicle's name): not empty,
/// and only letters, digits, `-`, `_` and `.` (no `/`, no wildcard).
pub fn is_chunk(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

pub fn matches(expr: &str, key: &str) -> bool {
    fn go(e: &[&str], k: &[&str]) -> bool {
        match (e.first(), k.first()) {
            (None, None) => true,
            (Some(&"**"), _) => go(&e[1..], k) || (!k.is_empty() && go(e, &k[1..])),
            (Some(&"*"), Some(_)) => go(&e[1..], &k[1..]),
            (Some(a), Some(b)) if a == b => go(&e[1..], &k[1..]),
            _ => false,
        }
    }
    let e: Vec<&str> = expr.split('/').collect();
    let k: Vec<&str> = key.split('/').collect();
    go(&e, &k)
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
    }
}
