//! A node's configuration file (TOML), as `gswarm node --config FILE` reads it:
//!
//! ```toml
//! role = "sector"              # router | sector | command | vehicle | gateway
//! sector = "s0"                # sector, vehicle and gateway
//! slot = 0                     # vehicle: which of the net's fleet (coastal: uav-1, uav-2, ugv-1)
//! routing = "hierarchical"     # or "flat"
//! endpoint = "tcp/127.0.0.1:7447"   # the router listens here, the others connect
//! skew_bound_s = 0.5           # sector: windows shrunk by twice this (crates/mesh/src/skew.rs)
//! run_s = 30                   # then exit
//! start_s = 2                  # gateway: first report this long after start
//! target = 0                   # gateway: which target of its sector (trk-<sector>-<target>)
//! router_connect = "tcp/127.0.0.1:7447"   # router: link to another router
//! sectors = ["s0", "s1"]       # command: whom to send heartbeats
//! clock_s = 8                  # scenario time at start (heartbeats, watchdogs)
//! border_margin_deg = 15       # sector, on a shared site: forward reports this near a neighbour
//! wedges = [{ sector = "s0", from_deg = 0, to_deg = 120 }, ...]   # sector: the site's split
//! bearing_deg = 117            # gateway: report a target at this bearing from the shared site
//! track = "trk-edge"           # gateway: its track id (with bearing_deg)
//! modalities = ["radar"]       # gateway: only these of its reports (radar, rf, eo)
//! db = "s0.db"                 # sector, command, vehicle: its store (see `db` below)
//! checkpoints = "/var/anchor/s0.heads"   # with db: its signed heads, checked at every start
//! key = "s0.key"               # sector, vehicle: the relay key it seals with (default: the
//!                              # simulated one, which only a simulated command node accepts);
//!                              # command with db: the automaton's key
//! relay_key = "cmd-relay.key"  # command with db: seals its tasks (default: the simulated one)
//! registry = "registry.toml"   # command with db: keys; sector, vehicle: whose seals count
//! deployment = "site-7"        # what seals are bound to (default: the simulated deployment's);
//! epoch = "2027-06-01T00:00:00Z"  # with `epoch`; a recording command node needs both
//! tak = "tcp://127.0.0.1:8087" # command with db: its picture to a TAK server (also ssl://
//!                              # with tak_ca, tak_cert, tak_key; site = [lat, lon, alt])
//! ```

use crate::RoleError;
use mesh::deploy::{Routing, Seals};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::Arc;

/// What a node of a deployment is (`role = "..."`): serde refuses anything else, naming
/// the choices.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    Router,
    Sector,
    Command,
    Vehicle,
    Gateway,
}

/// `routing = "..."`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RoutingName {
    Hierarchical,
    Flat,
}

impl RoutingName {
    pub fn routing(self) -> Routing {
        match self {
            RoutingName::Hierarchical => Routing::Hierarchical,
            RoutingName::Flat => Routing::Flat,
        }
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub role: Role,
    #[serde(default)]
    pub sector: String,
    #[serde(default)]
    pub slot: usize,
    #[serde(default = "hierarchical")]
    pub routing: RoutingName,
    #[serde(default = "endpoint")]
    pub endpoint: String,
    #[serde(default)]
    pub skew_bound_s: f64,
    #[serde(default = "run_s")]
    pub run_s: f64,
    #[serde(default = "start_s")]
    pub start_s: f64,
    /// Command: the sectors it sends heartbeats to.
    #[serde(default)]
    pub sectors: Vec<String>,
    /// The scenario time at this process's start (command heartbeats and vehicle
    /// watchdogs count from it; the gateways' reports start at 10 s).
    #[serde(default = "clock_s")]
    pub clock_s: f64,
    /// Router: another router to link to (a sector's router to the command's).
    #[serde(default)]
    pub router_connect: Option<String>,
    /// Gateway: which of its sector's targets it reports (track `trk-<sector>-<target>`).
    #[serde(default)]
    pub target: usize,
    /// Sector: record every delivery into this store and replay it after a restart.
    /// Command: record into this store and resume from it after a restart (missions are
    /// dispatched exactly once across crashes); authorisations are then signed with `key`
    /// and admitted by the gate against `registry`.
    /// Vehicle: commit every task it takes before acting on it, and hold those missions
    /// again after a restart (a replayed copy of a task it flew is not flown again).
    #[serde(default)]
    pub db: Option<PathBuf>,
    /// Sector, command, vehicle with `db`: after every commit the store's signed head is
    /// appended here, and a start checks the store against the heads written so far, so a
    /// store rolled back (a deleted WAL, an old copy) or deleted is refused, not resumed.
    /// Keep it where whoever can write the store cannot (docs/store.md).
    #[serde(default)]
    pub checkpoints: Option<PathBuf>,
    /// Sector: the shared site's wedges (crates/mesh/src/sectors.rs) and the border margin.
    #[serde(default)]
    pub wedges: Vec<mesh::sectors::Wedge>,
    #[serde(default = "margin")]
    pub border_margin_deg: f64,
    /// Gateway: a target at this bearing from the shared site, with this track id, and
    /// only these modalities of its reports (all three if empty).
    #[serde(default)]
    pub bearing_deg: Option<f64>,
    #[serde(default)]
    pub track: Option<String>,
    #[serde(default)]
    pub modalities: Vec<String>,
    #[serde(default)]
    pub key: Option<PathBuf>,
    /// Command with a store: the relay key its tasks are sealed with.
    #[serde(default)]
    pub relay_key: Option<PathBuf>,
    /// Command with a store: who may decide, delegate and relay; vehicle: whose tasks it
    /// acts on (a command node's relay key).
    #[serde(default)]
    pub registry: Option<PathBuf>,
    /// Command: the standing delegation a person signed for `key` (`gswarm auth delegate`),
    /// carried in every decision it signs; without one, `key` must have authority of its own.
    #[serde(default)]
    pub delegation: Option<PathBuf>,
    /// Command: the deployment a new store is created as, and its epoch (UTC), so that a
    /// delegation can be signed for it before the node first starts (default: random, now).
    #[serde(default)]
    pub deployment: Option<String>,
    #[serde(default)]
    pub epoch: Option<String>,
    /// Command with a store: stream its picture to this TAK server (`tcp://HOST:PORT`, or
    /// `ssl://HOST:PORT` with `tak_ca`, `tak_cert`, `tak_key`), the site's origin at `site`
    /// (`[lat, lon, alt]`, default the coastal case study's).
    #[serde(default)]
    pub tak: Option<String>,
    #[serde(default)]
    pub tak_ca: Option<PathBuf>,
    #[serde(default)]
    pub tak_cert: Option<PathBuf>,
    #[serde(default)]
    pub tak_key: Option<PathBuf>,
    #[serde(default)]
    pub site: Option<[f64; 3]>,
}

/// The largest clock-skew bound a node accepts: windows shrink by twice it.
pub const SKEW_BOUND_MAX_S: f64 = 60.0;

/// The farthest a node's scenario clock may start from its epoch (`clock_s`, either way):
/// about 31 years. Beyond it every key's period is missed, or the instant is past the
/// calendar (a vehicle configured at 1.7e308 s panicked printing the time it refused a seal
/// at: found by outside testing).
pub const CLOCK_MAX_S: f64 = 1.0e9;

fn clock_s() -> f64 {
    10.0 - start_s()
}
fn margin() -> f64 {
    15.0
}
fn hierarchical() -> RoutingName {
    RoutingName::Hierarchical
}
fn endpoint() -> String {
    "tcp/127.0.0.1:7447".into()
}
fn run_s() -> f64 {
    30.0
}
fn start_s() -> f64 {
    2.0
}

impl Config {
    /// Parses a configuration file's text; serde names the field or value it refuses, and
    /// [`Config::check`] what serde cannot see.
    pub fn parse(text: &str) -> Result<Config, RoleError> {
        let c: Config = toml::from_str(text).map_err(|e| RoleError::Config(e.to_string()))?;
        c.check()?;
        Ok(c)
    }

    /// Times that are numbers, names that are one chunk of a key expression, modalities a
    /// gateway has: a NaN run time would never end, a sector named `**` would subscribe to
    /// every sector's sensors.
    fn check(&self) -> Result<(), RoleError> {
        let bad = |what: &str, why: &str| Err(RoleError::Config(format!("{what} {why}")));
        for (name, v, min) in [
            ("run_s", self.run_s, 0.0),
            ("start_s", self.start_s, 0.0),
            ("skew_bound_s", self.skew_bound_s, 0.0),
            ("clock_s", self.clock_s, -CLOCK_MAX_S),
            ("border_margin_deg", self.border_margin_deg, 0.0),
        ] {
            if !v.is_finite() || v < min {
                return bad(
                    name,
                    &format!("= {v} is not a finite number at least {min}"),
                );
            }
        }
        if self.clock_s > CLOCK_MAX_S {
            return bad(
                "clock_s",
                &format!(
                    "= {:e} is beyond {CLOCK_MAX_S:e} s of scenario time",
                    self.clock_s
                ),
            );
        }
        if self.skew_bound_s > SKEW_BOUND_MAX_S {
            return bad(
                "skew_bound_s",
                &format!("beyond {SKEW_BOUND_MAX_S} s would close every window"),
            );
        }
        if let Some(b) = self.bearing_deg.filter(|b| !b.is_finite()) {
            return bad("bearing_deg", &format!("= {b} is not a finite number"));
        }
        let named = matches!(self.role, Role::Sector | Role::Vehicle | Role::Gateway);
        if named && !mesh::keys::is_chunk(&self.sector) {
            return bad(
                "sector",
                &format!(
                    "{:?} is not a name (letters, digits, `-`, `_`, `.`)",
                    self.sector
                ),
            );
        }
        if let Some(m) = self
            .modalities
            .iter()
            .find(|m| !["radar", "rf", "eo"].contains(&m.as_str()))
        {
            return bad("modalities", &format!("{m:?} is not one of radar, rf, eo"));
        }
        match self
            .endpoint
            .strip_prefix("tcp/")
            .and_then(|a| a.rsplit_once(':'))
        {
            Some((host, port)) if !host.is_empty() && port.parse::<u16>().is_ok() => Ok(()),
            _ => bad(
                "endpoint",
                &format!("{:?} is not tcp/HOST:PORT", self.endpoint),
            ),
        }
    }

    /// Whether `endpoint` is on this machine.
    pub fn on_loopback(&self) -> bool {
        self.endpoint.starts_with("tcp/127.") || self.endpoint.starts_with("tcp/localhost:")
    }

    /// The net a node runs: `net`, its windows narrowed under the skew bound.
    pub fn spec(&self, net: &netspec::NetSpec) -> Result<netspec::NetSpec, RoleError> {
        if self.skew_bound_s > 0.0 {
            let skew = tbcspn::Span::from_secs_f64(self.skew_bound_s).ok_or_else(|| {
                RoleError::Config(format!("skew_bound_s {} is not a span", self.skew_bound_s))
            })?;
            Ok(mesh::skew::conservative(net, skew))
        } else {
            Ok(net.clone())
        }
    }

    /// The configured epoch, if any.
    pub fn epoch(&self) -> Result<Option<authority::Utc>, RoleError> {
        self.epoch
            .as_deref()
            .map(|e| authority::Utc::parse(e).map_err(|e| RoleError::Config(format!("epoch: {e}"))))
            .transpose()
    }

    /// What a node seals with and checks against: `key`, the configured `deployment` and
    /// `epoch` (default: the simulated deployment's), and the registry's relay keys (default:
    /// the simulated deployment's, whose secrets are public).
    pub fn seals(
        &self,
        key: Option<authority::Key>,
        registry: Option<&authority::Registry>,
    ) -> Result<Seals, RoleError> {
        let mut s = Seals::simulated(
            key,
            Arc::new(mesh::deploy::simulated_command(&self.sectors).registry),
        );
        if let Some(r) = registry {
            s.registry = Arc::new(r.clone());
        }
        if let Some(d) = &self.deployment {
            s.deployment = d.clone();
        }
        if let Some(e) = self.epoch()? {
            s.epoch = e;
        }
        Ok(s)
    }
}
