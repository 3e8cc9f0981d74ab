//! A node of the mesh as a running process: what `gswarm node --config FILE` runs.
//!
//! This crate owns a node's configuration ([`Config`]), its roles as steppable state
//! (router, sector, command, vehicle, gateway: [`Running`]), the loop that drives one over
//! any [`mesh::bus::Bus`] and [`Clock`] ([`run`]), and the stores of the sector and command
//! nodes and vehicles with their recovery: a sector replays its committed deliveries, a
//! recording command node resumes on its `node::Node` and sends every task of every stored
//! mission again until its vehicle acknowledges it, a vehicle holds again the missions it
//! took. Because the roles take the bus and the time as arguments, the
//! in-process router runs a whole deployment, kills a node and starts it again on its store,
//! in one test, with no sockets and no sleeps.
//!
//! It must not open a socket, read a file other than its stores and their checkpoint files,
//! or read the wall clock
//! except through [`Wall`]: keys, registries and delegations come in already read
//! ([`Files`]), the bus is the caller's (Zenoh at the edge), and what a node does comes out as
//! [`Said`] values, which the binary prints as JSON lines. The roles' protocol (seals,
//! forwards, acknowledgements, heartbeats) is `mesh`'s; the engine, the gate and the
//! exactly-once dispatch are `node`'s. Nothing here decides anything of its own.

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

mod command;
mod config;
mod gateway;
mod sector;
mod vehicle;

pub use command::{RecordingCommand, SimulatedCommand};
pub use config::{Config, Role, RoutingName};
pub use gateway::Gateway;
pub use sector::{sector_record, Sector, SECTOR_CONFIG};
pub use vehicle::{Vehicle, TASK_TAKEN, VEHICLE_CONFIG};

use mesh::bus::{Bus, NodeId};
use std::time::Duration;

/// How long a node's loop rests on its bus when nothing is due: the resolution of its
/// once-a-second duties (heartbeats, resends) and of a vehicle's watchdog.
pub const ROUND: Duration = Duration::from_millis(100);

/// Seconds since this process started: the only time a role reads.
pub trait Clock {
    fn now_s(&self) -> f64;
}

/// The process's monotonic clock.
#[derive(Debug)]
pub struct Wall(std::time::Instant);

impl Wall {
    pub fn start() -> Wall {
        Wall(std::time::Instant::now())
    }
}

impl Clock for Wall {
    fn now_s(&self) -> f64 {
        self.0.elapsed().as_secs_f64()
    }
}

/// What the configuration's paths hold, read (and checked) by the caller: a node reads no
/// key file itself.
#[derive(Debug, Default)]
pub struct Files {
    /// `key`: a sector's or vehicle's relay key; a recording command node's signing key.
    pub key: Option<authority::Key>,
    /// `relay_key`: the key a recording command node seals its tasks with.
    pub relay_key: Option<authority::Key>,
    /// `registry`: its text (a recording command node's store keeps it) and parsed.
    pub registry: Option<(String, authority::Registry)>,
    /// `delegation`: the standing delegation's text, as signed.
    pub delegation: Option<String>,
}

/// What the node does, one value per line of its output.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(untagged)]
pub enum Said {
    Up {
        node: Role,
        sector: String,
        slot: usize,
        routing: RoutingName,
        up: bool,
    },
    /// A sector replayed this many stored deliveries.
    Recovered {
        recovered_inputs: usize,
    },
    /// A recording command node resumed on its store.
    Resumed {
        recovered_inputs: u64,
        dispatched_now: Vec<String>,
        redelivered: Vec<String>,
    },
    Forwarded {
        forwarded: String,
    },
    Mission {
        mission: String,
        target: String,
    },
    TaskSent {
        task_sent: String,
    },
    Delivered {
        delivered: String,
        target: String,
    },
    Released {
        released: String,
        target: String,
    },
    Fallback {
        fallback: String,
        at: f64,
    },
    VehicleTask {
        vehicle: String,
        task: String,
    },
    /// A vehicle started on its store holds again the missions it took.
    VehicleRecovered {
        vehicle: String,
        missions_held: usize,
    },
    VehicleIgnored {
        vehicle: String,
        ignored: String,
    },
    VehicleRefused {
        vehicle: String,
        refused: &'static str,
        detail: String,
    },
    /// A message refused, with why: nothing followed from it.
    Refused {
        refused: &'static str,
        key: String,
        detail: String,
    },
    Report {
        report: String,
    },
}

/// Why a node could not start or go on. Input a node receives is never one of these: a
/// malformed or forged message is refused and said ([`Said::Refused`]); these are its own
/// configuration, its store and its net.
#[derive(Debug)]
pub enum RoleError {
    /// The configuration cannot run (a missing key, a slot not in the fleet, ...).
    Config(String),
    /// The net or the deployment derived from it.
    Net(String),
    /// A store that cannot be opened, read or written.
    Store(String),
    /// The recording command node's `node::Node`.
    Node(node::NodeError),
}

impl std::fmt::Display for RoleError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RoleError::Config(s) => write!(f, "{s}"),
            RoleError::Net(s) => write!(f, "the net: {s}"),
            RoleError::Store(s) => write!(f, "the store: {s}"),
            RoleError::Node(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for RoleError {}

impl From<node::NodeError> for RoleError {
    fn from(e: node::NodeError) -> RoleError {
        RoleError::Node(e)
    }
}

impl From<store::StoreError> for RoleError {
    fn from(e: store::StoreError) -> RoleError {
        RoleError::Store(e.to_string())
    }
}

impl From<mesh::deploy::DeployError> for RoleError {
    fn from(e: mesh::deploy::DeployError) -> RoleError {
        RoleError::Net(e.to_string())
    }
}

/// A node in one of its roles, between two steps.
#[derive(Debug)]
pub enum Running {
    /// Routes and nothing else (the middleware does it): the process only stays up.
    Router,
    Sector(Box<Sector>),
    Command(Box<SimulatedCommand>),
    Recording(Box<RecordingCommand>),
    Vehicle(Box<Vehicle>),
    Gateway(Gateway),
}

/// What every role is given at its start.
#[derive(Debug)]
pub struct Start<'a> {
    pub config: &'a Config,
    /// The configuration file's text (a sector's store keeps it, to rebuild its record).
    pub config_text: &'a str,
    pub files: Files,
    /// The net before the skew bound narrows its windows (the coastal net).
    pub net: &'a netspec::NetSpec,
    /// A recording command node's epoch when its configuration names none.
    pub default_epoch: authority::Utc,
    /// This node's address on the bus.
    pub id: NodeId,
}

impl Running {
    /// Builds the role, recovers it from its store if it has one, and subscribes it; returns
    /// what it said while doing so.
    pub fn start<B: Bus>(mut s: Start<'_>, bus: &mut B) -> Result<(Running, Vec<Said>), RoleError> {
        let c = s.config;
        let mut said = vec![Said::Up {
            node: c.role,
            sector: c.sector.clone(),
            slot: c.slot,
            routing: c.routing,
            up: true,
        }];
        let spec = c.spec(s.net)?;
        let running = match c.role {
            Role::Router => Running::Router,
            Role::Sector => {
                Running::Sector(Box::new(Sector::start(&mut s, &spec, bus, &mut said)?))
            }
            Role::Command if c.db.is_some() => Running::Recording(Box::new(
                RecordingCommand::start(&mut s, &spec, bus, &mut said)?,
            )),
            Role::Command => Running::Command(Box::new(SimulatedCommand::start(&s, &spec, bus)?)),
            Role::Vehicle => {
                Running::Vehicle(Box::new(Vehicle::start(&mut s, &spec, bus, &mut said)?))
            }
            Role::Gateway => Running::Gateway(Gateway::start(c)?),
        };
        Ok((running, said))
    }

    /// One round at `now_s` (seconds since the process started): what is due, then what
    /// arrived.
    pub fn step<B: Bus>(&mut self, bus: &mut B, now_s: f64) -> Result<Vec<Said>, RoleError> {
        let mut said = Vec::new();
        match self {
            Running::Router => {}
            Running::Sector(r) => r.step(bus, now_s, &mut said)?,
            Running::Command(r) => r.step(bus, now_s, &mut said),
            Running::Recording(r) => r.step(bus, now_s, &mut said)?,
            Running::Vehicle(r) => r.step(bus, now_s, &mut said)?,
            Running::Gateway(r) => r.step(bus, now_s, &mut said),
        }
        Ok(said)
    }

    /// A recording node's record, its engine's now (s) and its epoch (UTC, µs): what a TAK
    /// feed reads.
    pub fn record(&self) -> Option<(&tbcspn::Record, f64, i64)> {
        match self {
            Running::Recording(r) => {
                let n = r.node();
                Some((
                    n.record(),
                    n.engine().now().as_secs_f64(),
                    n.deployment().epoch.0,
                ))
            }
            _ => None,
        }
    }

    /// Every net a recording node ran, by version (a change of net applied to its store
    /// replaces the one it was configured with): what its TAK picture reads its record by.
    pub fn net_versions(&self) -> Option<&[String]> {
        match self {
            Running::Recording(r) => Some(r.node().net_versions()),
            _ => None,
        }
    }

    /// When something of its own is next due (a gateway's next report), if sooner than a
    /// round.
    pub fn next_due(&self) -> Option<f64> {
        match self {
            Running::Gateway(g) => g.next_due(),
            _ => None,
        }
    }
}

/// Runs `role` until `clock` reads `until_s`, each round resting on the bus until a delivery
/// arrives, a round passes or the role's next duty is due; every line said goes to `say`,
/// and `after` sees the role after every round (a TAK feed reads its record there).
pub fn run<B: Bus, C: Clock>(
    role: &mut Running,
    bus: &mut B,
    clock: &C,
    until_s: f64,
    say: &mut dyn FnMut(&Said),
    after: &mut dyn FnMut(&Running),
) -> Result<(), RoleError> {
    loop {
        let now = clock.now_s();
        if now >= until_s {
            return Ok(());
        }
        // A due time the configuration made absurd waits a round, never panics.
        let rest = role.next_due().map_or(ROUND, |due| {
            Duration::try_from_secs_f64((due - now).clamp(0.0, ROUND.as_secs_f64()))
                .unwrap_or(ROUND)
        });
        bus.wait(rest);
        for s in role.step(bus, clock.now_s())? {
            say(&s);
        }
        after(role);
    }
}

/// The checkpoint file a recording node keeps, taken (locked) before its store is opened,
/// and what its store is resumed against.
struct Resume {
    anchors: store::Anchors,
    heads: Option<(std::path::PathBuf, store::HeadsFile)>,
}

/// Takes the checkpoint file the configuration names (a second writer of the same record is
/// refused here, before it opens anything) and reads the heads written so far: the anchors
/// the store at `db` is resumed against ([`store::Anchors::for_resuming`]).
fn resume_anchors(c: &Config, db: &std::path::Path) -> Result<Resume, RoleError> {
    let Some(p) = &c.checkpoints else {
        return Ok(Resume {
            anchors: store::Anchors::default(),
            heads: None,
        });
    };
    let heads = store::HeadsFile::take(p)?;
    let text = std::fs::read_to_string(p)
        .map_err(|e| RoleError::Store(format!("{}: {e}", p.display())))?;
    let anchors =
        store::Anchors::for_resuming(db, Some(&text)).map_err(|b| does_not_verify(db, b))?;
    Ok(Resume {
        anchors,
        heads: Some((p.clone(), heads)),
    })
}

/// A sector's or vehicle's own store at `db` (the command node's is a `node::Node`, which
/// verifies its own): its checkpoint file taken first, the store opened and verified
/// against it (chain, signed head, key file, checkpoints), marked with `mark` (kind, body)
/// when it holds no entry of that kind yet, `accept`ed by its node (refused: nothing is
/// written to the checkpoint file), and its signed head kept in the checkpoint file after
/// every commit from here on. The entries returned are the very ones verified (a forger's
/// write between a verification and a second read would be used unchecked).
fn open_own_store(
    c: &Config,
    db: &std::path::Path,
    mark: (&'static str, String),
    accept: impl FnOnce(&[store::Entry]) -> Result<(), RoleError>,
) -> Result<(store::Store, Vec<store::Entry>), RoleError> {
    let resume = resume_anchors(c, db)?;
    let mut st = store::patiently(|| store::Store::open_or_create(db), &mut |_| {})?;
    let verified = |st: &mut store::Store| {
        st.verified_entries(&resume.anchors)
            .map(|(_, entries)| entries)
            .map_err(|b| does_not_verify(db, b))
    };
    let mut entries = verified(&mut st)?;
    if !entries.iter().any(|e| e.kind == mark.0) {
        st.append([(mark.0, 0, mark.1)])?;
        entries = verified(&mut st)?;
    }
    accept(&entries)?;
    if let Some((p, h)) = resume.heads {
        st.keep_heads(h)
            .map_err(|e| RoleError::Store(format!("{}: {e}", p.display())))?;
    }
    Ok((st, entries))
}

/// A store that does not verify, as a node refuses it.
fn does_not_verify(db: &std::path::Path, b: store::Broken) -> RoleError {
    RoleError::Store(format!("{}: does not verify: {b}", db.display()))
}

/// A duty done once a second: due when a second has passed since it was last done.
#[derive(Debug, Default)]
struct EverySecond {
    last_s: f64,
}

impl EverySecond {
    fn due(&mut self, now_s: f64) -> bool {
        let due = now_s - self.last_s >= 1.0;
        if due {
            self.last_s = now_s;
        }
        due
    }
}
