//! `gswarm`, the one command-line binary of Guarded Swarms.
//!
//! It owns argument parsing, file and terminal I/O and exit codes, and nothing else: every
//! piece of behaviour lives in a library crate, so what the binary does, tests can do.

// The binary's functions are held to 100 lines too, as the library crates' are (issue 23).
#![warn(clippy::too_many_lines)]

#[macro_use]
mod out;
mod bench_cmd;
mod choices;
mod files;
mod mesh_cmd;
mod net_cmd;
mod verify_cmd;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use files::FileKind;
use std::path::PathBuf;
use std::process::ExitCode;
use tbcspn::Config;

/// mimalloc, chosen by measurement: the verifier on two threads went from 0.81 to 1.27–1.37 M
/// states/s with it (glibc's arenas contend when both threads clone states; docs/verify.md),
/// and one thread from 0.59 to 0.71–0.77 M.
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(
    name = "gswarm",
    version,
    about = "Guarded Swarms: TB-CSPN coordination for UAV/UGV swarms"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run a net over timestamped input tokens and print the timeline.
    Run(RunArgs),
    /// Check or render net files.
    Net {
        #[command(subcommand)]
        command: NetCommand,
    },
    /// List the built-in scenarios.
    Scenarios,
    /// Monte Carlo evaluation on the coastal-surveillance simulator, with a report.
    Sim(SimArgs),
    /// Signing keys for authorisations.
    Keys {
        #[command(subcommand)]
        command: KeysCommand,
    },
    /// Sign an authorisation as an input line (for an events file).
    Auth {
        #[command(subcommand)]
        command: AuthCommand,
    },
    /// Check a store's chain.
    Audit {
        #[command(subcommand)]
        command: AuditCommand,
    },
    /// The evidence tree of a mission in a store, from observations to safety interventions.
    Explain {
        /// The store the mission was recorded in (`gswarm run --db`, `gswarm node --db`).
        db: PathBuf,
        /// The mission id (e.g. M-trk-17-9) or its token id.
        mission: String,
        /// Print the evidence tree, what the mission became and its safety interventions as one
        /// JSON object.
        #[arg(long)]
        json: bool,
        /// A sector node's store (`gswarm node` with `db`): evidence the mission's command
        /// node received from that sector is followed into it, down to the sensor reports.
        #[arg(long = "sector", value_name = "DB")]
        sectors: Vec<PathBuf>,
        /// A mesh vehicle's store (`gswarm node` with `db`): the mission's tasks it took are
        /// listed, with the command node's seal on each opened again.
        #[arg(long = "vehicle", value_name = "DB")]
        vehicles: Vec<PathBuf>,
        /// The checkpoint file of each `--vehicle` store, in the same order: a store rolled
        /// back to before a task it took is then refused.
        #[arg(long = "vehicle-heads", value_name = "HEADS")]
        vehicle_heads: Vec<PathBuf>,
        /// A key registry you trust: each authorisation's signature is checked against it
        /// too, not only against the registry the store recorded, and each forwarding seal
        /// against it instead.
        #[arg(long)]
        registry: Option<PathBuf>,
        #[command(flatten)]
        anchors: AnchorArgs,
    },
    /// Re-run a store's record and check every entry against it: input lines against the
    /// calls recorded, calls against the events, dispatches and acknowledgements against
    /// the missions formed; re-check every authorisation's signature.
    Replay {
        /// The store to re-run (`gswarm run --db`, `gswarm node --db`).
        db: PathBuf,
        /// A key registry you trust: every admitted authorisation must verify against it
        /// too.
        #[arg(long)]
        registry: Option<PathBuf>,
        #[command(flatten)]
        anchors: AnchorArgs,
    },
    /// A coordination node: runs a net on an input file, recording into a store; started
    /// again on the same store it recovers, resumes after the last input it recorded, and
    /// dispatches every mission exactly once.
    Node(NodeArgs),
    /// Verify a net before it flies: every schedule of a bounded input space explored on the
    /// engine, coordination properties checked, counterexamples that replay.
    Verify(verify_cmd::VerifyArgs),
    /// The operator's web console: a live coordination node on the coastal scenario,
    /// recording into a store, served on 127.0.0.1:8080.
    Serve(ServeArgs),
    /// Benchmarks that write reports (`gswarm bench scale`).
    Bench {
        #[command(subcommand)]
        command: bench_cmd::BenchCommand,
    },
    /// Console accounts.
    Users {
        #[command(subcommand)]
        command: UsersCommand,
    },
}

#[derive(clap::Args, Debug)]
struct ServeArgs {
    /// The store to record into (created if absent; an existing one is resumed).
    #[arg(long, default_value = "console.db")]
    db: PathBuf,
    /// Where to listen (loopback by default; `127.0.0.1:0` picks a free port and prints it).
    #[arg(long, default_value = "127.0.0.1:8080")]
    listen: std::net::SocketAddr,
    /// The operators' accounts (`gswarm users add`).
    #[arg(long, default_value = "console-users.toml")]
    users: PathBuf,
    /// The operators' signing keys (default: next to the store, `<db>.keys/`).
    #[arg(long)]
    keys: Option<PathBuf>,
    /// Simulated seconds per second (0.01 to 1000).
    #[arg(long, default_value_t = 1.0, value_parser = speed)]
    speed: f64,
    /// Leave `Secure` off the session cookie (for a browser that refuses it on plain http).
    #[arg(long)]
    insecure_cookies: bool,
    /// `compromised-worker`: uav-1's controller attacks its motors once tasked (its safety
    /// board clamps, then cuts; the record view shows it).
    #[arg(long, value_enum)]
    faults: Option<choices::FaultsArg>,
    /// The operators' keys are valid from this UTC time (e.g. 2027-03-14T08:00:00Z; default:
    /// the window the key directory kept from an earlier start, else 24 h before the console
    /// first starts) …
    #[arg(long, value_parser = utc_time)]
    key_valid_from: Option<authority::Utc>,
    /// … until this one (after --key-valid-from; default: kept, else 12 h after the console
    /// first starts): what the node's registry says of them.
    #[arg(long, value_parser = utc_time)]
    key_valid_until: Option<authority::Utc>,
    /// Sensor reports to feed instead of the coastal case study's (an input-event file).
    #[arg(long)]
    inputs: Option<PathBuf>,
    /// A `Host` name the console also answers to (e.g. `console.example:443` behind a
    /// proxy); it always answers to the address it is bound to. Repeatable.
    #[arg(long = "host")]
    hosts: Vec<String>,
    /// Connections open at once; more are closed as they arrive.
    #[arg(long, default_value_t = 4096)]
    max_connections: usize,
    /// Replay the store at --db, read-only, with a time scrubber (it is verified first; no
    /// node runs, nothing is decided).
    #[arg(long)]
    replay: bool,
    #[command(flatten)]
    tak: TakArgs,
}

/// A live node's feed to a TAK server (`gswarm serve`, `gswarm node`).
#[derive(clap::Args, Debug, Clone)]
struct TakArgs {
    /// Stream the picture (tracks, threats, missions, vehicles, zones) to a TAK server as
    /// Cursor on Target: `tcp://127.0.0.1:8087`, or `ssl://HOST:8089` with --tak-ca,
    /// --tak-cert and --tak-key. Nothing the server sends is read.
    #[arg(long)]
    tak: Option<String>,
    /// The CA that signed the TAK server's certificate (PEM).
    #[arg(long, requires = "tak")]
    tak_ca: Option<PathBuf>,
    /// This node's client certificate (PEM), as the TAK server requires.
    #[arg(long, requires = "tak")]
    tak_cert: Option<PathBuf>,
    /// Its private key (PEM).
    #[arg(long, requires = "tak")]
    tak_key: Option<PathBuf>,
    /// At most one event per object per this many milliseconds (10 to 60000).
    #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u64).range(10..=60_000))]
    tak_interval_ms: u64,
    /// The site's origin in WGS84 as LAT,LON,ALT (degrees, degrees, metres): the net's
    /// positions are metres east and north of it (default: the coastal case study's,
    /// 43.70,10.30,0).
    // A southern or western site starts with a minus: taken as a value, not an option.
    #[arg(long, requires = "tak", value_parser = site_origin, allow_hyphen_values = true)]
    site: Option<tak::LocalFrame>,
}

/// A site's altitude above the ellipsoid, metres: from the Dead Sea shore to above any
/// mountain a site stands on.
const SITE_ALT_M: (f64, f64) = (-500.0, 9_000.0);

/// `--site LAT,LON,ALT`.
fn site_origin(s: &str) -> Result<tak::LocalFrame, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    site_frame(&v).map_err(|why| format!("{s:?} is not LAT,LON,ALT ({why})"))
}

/// A site's origin from latitude, longitude and altitude (`--site`, a mesh node's `site`),
/// each within its range.
fn site_frame(v: &[f64]) -> Result<tak::LocalFrame, String> {
    match *v {
        [lat, lon, alt]
            if (-90.0..=90.0).contains(&lat)
                && (-180.0..=180.0).contains(&lon)
                && (SITE_ALT_M.0..=SITE_ALT_M.1).contains(&alt) =>
        {
            Ok(tak::LocalFrame {
                lat0_deg: lat,
                lon0_deg: lon,
                alt0_m: alt,
            })
        }
        _ => Err(format!(
            "latitude -90 to 90, longitude -180 to 180, altitude {} to {} m",
            SITE_ALT_M.0, SITE_ALT_M.1
        )),
    }
}

/// The interval between two events of one object when none is configured.
const TAK_INTERVAL_MS: u64 = 500;

impl TakArgs {
    fn config(&self) -> Result<Option<tak::Config>> {
        tak_config(
            &self.tak,
            [&self.tak_ca, &self.tak_cert, &self.tak_key],
            self.tak_interval_ms,
            self.site,
        )
    }
}

/// A TAK feed's configuration from its URL, its TLS files (CA, certificate, key: all three
/// or none), its interval and the site's origin (default: the coastal case study's).
fn tak_config(
    url: &Option<String>,
    [ca, cert, key]: [&Option<PathBuf>; 3],
    interval_ms: u64,
    site: Option<tak::LocalFrame>,
) -> Result<Option<tak::Config>> {
    let Some(url) = url else {
        return Ok(None);
    };
    let tls = match (ca, cert, key) {
        (None, None, None) => None,
        (Some(ca), Some(cert), Some(key)) => Some(tak::target::TlsFiles {
            ca: ca.clone(),
            cert: cert.clone(),
            key: key.clone(),
        }),
        _ => bail!("--tak-ca, --tak-cert and --tak-key go together"),
    };
    let target =
        tak::Target::parse(url, tls.as_ref()).map_err(|e| anyhow::anyhow!("--tak: {e}"))?;
    if !target.on_loopback() {
        eprintln!("gswarm: the TAK server {url} is beyond this machine");
    }
    let frame = site.unwrap_or(tak::COASTAL);
    Ok(Some(tak::Config {
        target,
        interval: std::time::Duration::from_millis(interval_ms),
        frame,
    }))
}

#[derive(Subcommand, Debug)]
enum UsersCommand {
    /// Adds or replaces an account; the password is read from standard input.
    Add {
        /// The account's name (letters, digits, `.`, `-`, `_`).
        name: String,
        /// operator (may authorise), viewer (may look) or engineer (may change the net, decides nothing).
        #[arg(long, value_enum, default_value_t = choices::RoleArg::Viewer)]
        role: choices::RoleArg,
        /// The users file to add to (created if absent; `gswarm serve --users` reads it).
        #[arg(long, default_value = "console-users.toml")]
        users: PathBuf,
    },
}

#[derive(Subcommand)]
enum AuditCommand {
    /// Verify every entry's link in the chain and the store key's signature of its head;
    /// name the first bad entry. Each anchor given checks what the file alone cannot show.
    Verify {
        /// The store to check.
        db: PathBuf,
        #[command(flatten)]
        anchors: AnchorArgs,
        /// A key registry you trust: the record is replayed and every admitted
        /// authorisation's signature must verify against it (and against the store's own).
        #[arg(long)]
        registry: Option<PathBuf>,
    },
    /// Print the store's head (hash, then sequence number, then the store's public key),
    /// after verifying it: publish it to detect a rewritten store later.
    Head {
        /// The store whose head to print.
        db: PathBuf,
    },
    /// Print the store's signed head as one checkpoint line (JSON), after verifying it:
    /// append it to a checkpoint file kept elsewhere.
    Checkpoint {
        /// The store whose signed head to print.
        db: PathBuf,
    },
    /// Print the store's entries (its blocks are compressed, so the `sqlite3` shell cannot):
    /// one line each, `seq t_us kind body`. A store that does not verify is printed as the
    /// file holds it, and the command then fails naming its first bad entry.
    Entries {
        /// The store to print.
        db: PathBuf,
        /// Only entries of this kind (net, input, call, engine, dispatch, ack, ...).
        #[arg(long)]
        kind: Option<String>,
        /// One JSON object per entry (`seq`, `kind`, `t_us`, `body` as JSON).
        #[arg(long)]
        json: bool,
    },
}

impl NodeArgs {
    /// Whose clock places a new store's input lines: `--clock`, else the node's for the
    /// deployment a node makes and the feed's for one named (a rehearsal on its epoch).
    /// Given, it is insisted on: a store made with the other is refused.
    fn input_clock(&self) -> node::ClockAsked {
        let clock = match (self.clock.as_deref(), &self.deployment) {
            (Some("node"), _) | (None, None) => node::InputClock::Node,
            _ => node::InputClock::Feed,
        };
        node::ClockAsked {
            clock,
            insisted: self.clock.is_some(),
        }
    }
}

/// What an auditor trusts beyond a store's file: every command that reads a store verifies
/// it against these first, on the connection it then reads (`open_verified`).
#[derive(clap::Args, Debug, Default)]
struct AnchorArgs {
    /// A head (hex) published earlier by `audit head`: it must be one of the store's
    /// entries (the store may have grown since).
    #[arg(long)]
    head: Option<String>,
    /// The store's public key (hex) as you know it (`audit head` prints it): a store
    /// rewritten whole under another key fails.
    #[arg(long)]
    store_key: Option<String>,
    /// A checkpoint file of signed heads (`gswarm node --checkpoints`, or lines of
    /// `audit checkpoint`): a store rolled back past one, or edited before one, fails.
    #[arg(long)]
    checkpoints: Option<PathBuf>,
}

impl AnchorArgs {
    fn anchors(&self) -> Result<store::Anchors> {
        let checkpoints = match &self.checkpoints {
            Some(p) => store::Anchors::checkpoints_from(&files::read(p, FileKind::Checkpoints)?)
                .map_err(|b| anyhow::anyhow!("{}: {b}", p.display()))?,
            None => Vec::new(),
        };
        Ok(store::Anchors {
            head: self.head.clone(),
            store_key: self.store_key.clone(),
            checkpoints,
        })
    }
}

#[derive(clap::Args)]
struct NodeArgs {
    /// One node of a distributed deployment on Zenoh (role, sector, routing, endpoints):
    /// see docs/mesh.md. Without it, a single recording node on `--db` and `--events`.
    /// Everything it runs on is named in the file (`db`, `checkpoints`, `registry`,
    /// `deployment`, `tak`, ...): every other flag of `gswarm node` is refused beside it,
    /// never silently dropped.
    #[arg(long, conflicts_with_all = [
        "db", "events", "net", "registry", "deployment", "epoch", "clock", "pace_ms",
        "checkpoints", "change_registry", "crash_after_formed", "crash_after_dispatch",
        "tak", "tak_ca", "tak_cert", "tak_key", "tak_interval_ms", "site",
    ])]
    config: Option<PathBuf>,
    /// The store to record into: created if absent, recovered and resumed if it exists.
    #[arg(long)]
    db: Option<PathBuf>,
    /// The input-event file (JSON lines).
    #[arg(long)]
    events: Option<PathBuf>,
    /// The net (default: the built-in coastal net).
    #[arg(long)]
    net: Option<PathBuf>,
    /// The key registry (default: keys/registry.toml).
    #[arg(long)]
    registry: Option<PathBuf>,
    /// The deployment a new store is created as (default: a random id, printed on start);
    /// authorisations must be signed for it.
    #[arg(long)]
    deployment: Option<String>,
    /// With --deployment: the UTC instant its engine time 0 stands for (default: the case
    /// study's, 2027-03-14T09:00:00Z). A random deployment's epoch is when its store is made.
    #[arg(long, value_parser = utc_time, requires = "deployment")]
    epoch: Option<authority::Utc>,
    /// Whose clock places the input lines of a new store: `node` (a line no earlier than
    /// this node received it by its own UTC clock, less 2 s, so a line held back cannot be
    /// placed in the past, nor an authorisation used after it really expired) or `feed` (each
    /// line at its own `at`: a rehearsal on the deployment's epoch). Default: `node` for the
    /// deployment a node makes, `feed` with --deployment. A store keeps the clock it was
    /// made with; naming the other is refused.
    #[arg(long, value_parser = ["node", "feed"])]
    clock: Option<String>,
    /// Wait this long between input lines, as a live feed would (0 to 60000 ms).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=60_000))]
    pace_ms: u64,
    /// Append the store's signed head to this file after every commit (created if absent):
    /// keep it, or ship it, where the store's writers cannot reach, and check the store
    /// against it with `gswarm audit verify --checkpoints`.
    #[arg(long)]
    checkpoints: Option<PathBuf>,
    /// On an existing store recorded with another registry than `--registry`: record the
    /// change as an entry and admit under the new registry from now on (without it, the node
    /// refuses to start).
    #[arg(long)]
    change_registry: bool,
    #[command(flatten)]
    tak: TakArgs,
    /// Testing aid: abort the process after the N-th mission formed in this process is
    /// recorded, before it is dispatched (phase one done, phase two not).
    #[arg(long, hide = true)]
    crash_after_formed: Option<u32>,
    /// Testing aid: abort after the N-th dispatch decision is recorded, before delivery.
    #[arg(long, hide = true)]
    crash_after_dispatch: Option<u32>,
}

#[derive(Subcommand)]
enum KeysCommand {
    /// Create a new ed25519 key file (owner-readable only). Prints the public key and the
    /// registry entry to add; never the secret.
    New {
        /// Key id, e.g. `lt.rossi-2026`.
        #[arg(long)]
        id: String,
        /// Who holds it, as recorded on what it signs, e.g. `operator/lt.rossi`.
        #[arg(long)]
        holder: String,
        /// Where to write the key file (refused if it exists).
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Subcommand)]
enum AuthCommand {
    /// Print a signed Authorisation input line.
    Sign(SignArgs),
    /// Sign a standing delegation: let an automaton's delegated key decide on your behalf,
    /// within a scope and a period, in one deployment. Writes it as JSON; the automaton
    /// carries it in every decision it signs, and the gate checks it against each threat.
    Delegate(DelegateArgs),
}

#[derive(clap::Args, Debug)]
struct SignArgs {
    /// The signer's key file (`gswarm keys new`).
    #[arg(long)]
    key: PathBuf,
    /// Arrival and issue time (s of engine time, 0 or more).
    #[arg(long, value_parser = secs_at, allow_hyphen_values = true)]
    at: f64,
    /// approve, or deny (a denial needs no mission scope).
    #[arg(long, value_enum, default_value_t = choices::DecisionArg::Approve)]
    decision: choices::DecisionArg,
    /// The mission type decided on; the key's registry entry must list it (default: the
    /// one the net decides the subject under, e.g. `intercept` for a ConfirmedThreat,
    /// `conflict_resolution` for a HeldConflict).
    #[arg(long)]
    mission_type: Option<String>,
    /// The token id of what is decided on (e.g. 9 for the ConfirmedThreat #9): the
    /// decision is signed for that very token and its evidence.
    #[arg(long)]
    subject: u64,
    /// The input-event file the subject forms in: it is run up to --at to find the
    /// subject as the deployment will have it.
    #[arg(long)]
    events: PathBuf,
    /// The net (default: the built-in coastal net).
    #[arg(long)]
    net: Option<PathBuf>,
    /// The key registry the deployment checks against (default: keys/registry.toml).
    #[arg(long)]
    registry: Option<PathBuf>,
    #[command(flatten)]
    deployment: DeploymentArgs,
    /// The decision token's label (default: the one the net declares for the authority place
    /// of the subject, `[[authority]] label`).
    #[arg(long)]
    label: Option<String>,
    /// The topic it is published on (default: that authority place's first subscription).
    #[arg(long)]
    topic: Option<String>,
    /// Why, in the signer's words; recorded with the decision and shown by `explain`.
    #[arg(long)]
    reason: String,
    /// How long the decision stays valid after --at (s, more than 0).
    #[arg(long, default_value_t = 120.0, value_parser = positive_secs)]
    ttl_s: f64,
    /// A value never used before by this key (default: derived from the other fields).
    #[arg(long)]
    nonce: Option<String>,
    /// Find the subject as a node on the wire has it (`gswarm run --wire`): the reports go
    /// through their codecs on 127.0.0.1 first, which quantise them, so its evidence differs.
    #[arg(long)]
    wire: bool,
}

#[derive(clap::Args, Debug)]
struct DelegateArgs {
    /// Your key file (its registry entry must say `may_delegate = true`).
    #[arg(long)]
    key: PathBuf,
    /// The delegated key's id (its registry entry says `delegated = true`).
    #[arg(long)]
    to: String,
    /// A mission type it may decide (repeat for several); within your own.
    #[arg(long = "mission-type", required = true)]
    mission_types: Vec<String>,
    /// Where: a polygon "e,n;e,n;e,n;..." in metres of the site frame (default: wherever
    /// you may decide). The threat's own position must be inside it, and inside yours.
    #[arg(long, value_parser = polygon)]
    area: Option<authority::Polygon>,
    /// From (UTC, e.g. 2027-03-14T08:00:00Z) …
    #[arg(long, value_parser = utc_time)]
    valid_from: authority::Utc,
    /// … until (UTC, after --valid-from).
    #[arg(long, value_parser = utc_time)]
    valid_until: authority::Utc,
    #[command(flatten)]
    deployment: DeploymentArgs,
    /// Why, in your words (the rules of engagement it stands for).
    #[arg(long)]
    reason: String,
    /// A value you never used before for a delegation.
    #[arg(long)]
    nonce: String,
    /// Where to write it.
    #[arg(long)]
    out: PathBuf,
}

/// A polygon "e,n;e,n;e,n" (at least three vertices, with an area).
fn polygon(s: &str) -> Result<authority::Polygon, String> {
    let bad =
        || format!("{s:?}: a polygon \"e,n;e,n;e,n;...\" of at least three vertices, in metres");
    let pts: Vec<[f64; 2]> = s
        .split(';')
        .map(|p| {
            let (e, n) = p.split_once(',').ok_or_else(bad)?;
            let (e, n) = (
                e.trim().parse::<f64>().map_err(|_| bad())?,
                n.trim().parse::<f64>().map_err(|_| bad())?,
            );
            if e.is_finite() && n.is_finite() {
                Ok([e, n])
            } else {
                Err(bad())
            }
        })
        .collect::<Result<_, _>>()?;
    let poly = authority::Polygon(pts);
    if poly.0.len() < 3 || poly.area2().abs() < 1e-6 {
        return Err(bad());
    }
    Ok(poly)
}

#[derive(clap::Args)]
struct SimArgs {
    /// Worlds per condition, each run with every strategy (1 to 100000).
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    runs: u64,
    /// The study's seed: the same seed and runs give the same worlds and the same report.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Directory for report.html, summary.json and the plots.
    #[arg(long, default_value = "sim-report")]
    out: PathBuf,
    /// Conditions to run (comma-separated; default: all).
    #[arg(long, value_delimiter = ',')]
    conditions: Vec<String>,
    /// Worker threads (default: the machine's cores; 1 to 1024).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=1024))]
    threads: Option<u16>,
    /// A supervisor policy file (default: policies/coastal.toml, built in).
    #[arg(long)]
    policy: Option<PathBuf>,
    /// A fleet file (default: vehicles/fleet.toml, built in).
    #[arg(long)]
    fleet: Option<PathBuf>,
    /// Print summary.json to stdout instead of the table.
    #[arg(long)]
    json: bool,
}

/// Which deployment: its id and its epoch (what decisions are signed for and checked against).
#[derive(clap::Args, Debug, Clone)]
struct DeploymentArgs {
    /// The deployment (its id): a recording node prints its own when it starts; `gswarm run`
    /// runs as the built-in case study's. Decisions signed for another are refused.
    #[arg(long, default_value = scenario::DEPLOYMENT)]
    deployment: String,
    /// Its epoch: the UTC instant its engine time 0 stands for (a recording node prints it).
    #[arg(long, value_parser = utc_time, default_value = scenario::EPOCH_TEXT)]
    epoch: authority::Utc,
}

impl DeploymentArgs {
    fn deployment(&self) -> authority::Deployment {
        authority::Deployment::new(&self.deployment, self.epoch)
    }
}

impl Default for DeploymentArgs {
    /// The built-in case study's, as the command line's defaults say.
    fn default() -> Self {
        DeploymentArgs {
            deployment: scenario::DEPLOYMENT.into(),
            epoch: scenario::EPOCH,
        }
    }
}

#[derive(clap::Args, Default)]
struct RunArgs {
    /// A built-in scenario on the coastal net (see `gswarm scenarios`).
    #[arg(long, conflicts_with = "events")]
    scenario: Option<String>,
    /// A net file (default: the built-in coastal net).
    #[arg(long)]
    net: Option<PathBuf>,
    /// A JSON-lines file of timestamped input tokens.
    #[arg(long)]
    events: Option<PathBuf>,
    /// Print one JSON object per event instead of the timeline.
    #[arg(long)]
    json: bool,
    /// Seed: of the `random` choice policy, and of the world in simulator scenarios
    /// (default 1 there).
    #[arg(long)]
    seed: Option<u64>,
    /// Simulator scenarios: the fusion strategy.
    #[arg(long, value_enum, default_value_t = choices::StrategyArg::TbCspn)]
    strategy: choices::StrategyArg,
    /// Simulator scenarios: a supervisor policy file (default: policies/coastal.toml).
    #[arg(long)]
    policy: Option<PathBuf>,
    /// Simulator scenarios: `human` makes every ConfirmedThreat wait for an operator's
    /// answer on the terminal; `delegated` uses the policy's delegation.
    #[arg(long, value_enum)]
    supervisor: Option<choices::SupervisorArg>,
    /// Simulator scenarios: the operator's name, recorded on human authorisations.
    #[arg(long, default_value = "operator")]
    operator: String,
    /// Simulator scenarios: a fleet file (default: vehicles/fleet.toml, built in).
    #[arg(long)]
    fleet: Option<PathBuf>,
    /// Record the run into a new store (SQLite, hash-chained): `gswarm audit verify`,
    /// `gswarm explain` and `gswarm replay` read it.
    #[arg(long)]
    db: Option<PathBuf>,
    /// The key registry authorisations are checked against (default: keys/registry.toml).
    #[arg(long)]
    registry: Option<PathBuf>,
    #[command(flatten)]
    deployment: DeploymentArgs,
    /// The case study on the wire: every sensor report through its encoder onto 127.0.0.1
    /// and back (ASTERIX, RF and acoustic report lines, Remote ID, ONVIF); in simulator
    /// scenarios every node ↔ vehicle message too (heartbeats, tasks as mission uploads,
    /// track updates, recalls, status) over signed MAVLink 2 to UAVs and ROS 2/DDS to UGVs
    /// (domain `ROS_DOMAIN_ID`, default 0, loopback only).
    #[arg(long)]
    wire: bool,
    /// With --wire on a simulator scenario: show the UAVs to a ground station (MAVSDK,
    /// QGroundControl, pymavlink) listening at this loopback address, e.g. 127.0.0.1:14550,
    /// on a second, read-only MAVLink channel per autopilot (telemetry and the accepted plan;
    /// every upload, command or mode change from the station is refused).
    #[arg(long, requires = "wire")]
    gcs: Option<std::net::SocketAddr>,
    /// How long the ground channel keeps showing the UAVs' final state after the run, in
    /// seconds (the simulator runs faster than real time).
    #[arg(long, default_value_t = 0, requires = "gcs", value_parser = clap::value_parser!(u64).range(0..=3600))]
    gcs_hold: u64,
}

#[derive(Subcommand)]
enum NetCommand {
    /// Parse, type-check and compile a net file; print every problem with its position.
    Check {
        /// The net file (TOML, docs/net-format.md), e.g. nets/coastal.toml.
        file: PathBuf,
    },
    /// Print the net as a Graphviz graph (render it with Graphviz: `| dot -Tsvg > net.svg`).
    Dot {
        /// The net file (TOML, docs/net-format.md), e.g. nets/coastal.toml.
        file: PathBuf,
    },
    #[command(flatten)]
    Change(net_cmd::ChangeCommand),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        None => run(RunArgs::default()),
        Some(Command::Run(a)) => run(a),
        Some(Command::Net { command }) => net(command),
        Some(Command::Scenarios) => scenarios(),
        Some(Command::Sim(a)) => monte_carlo(a),
        Some(Command::Keys { command }) => keys(command),
        Some(Command::Auth { command }) => auth(command),
        Some(Command::Audit { command }) => audit(command),
        Some(Command::Explain {
            db,
            mission,
            json,
            sectors,
            vehicles,
            vehicle_heads,
            registry,
            anchors,
        }) => explain(
            &db,
            &anchors,
            &mission,
            json,
            (&sectors, &vehicles, &vehicle_heads),
            registry.as_deref(),
        ),
        Some(Command::Replay {
            db,
            registry,
            anchors,
        }) => replay(&db, &anchors, registry.as_deref()),
        Some(Command::Node(a)) => run_node(a),
        Some(Command::Verify(a)) => verify_cmd::verify(a),
        Some(Command::Serve(a)) => serve(a),
        Some(Command::Bench { command }) => bench_cmd::bench(command),
        Some(Command::Users { command }) => users(command),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // The reader closed our standard output (`| head`): it wanted no more.
        Err(e) if out::is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gswarm: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Seconds of engine time at which something happens: finite, not negative.
fn secs_at(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x >= 0.0 => Ok(x),
        _ => Err("seconds of engine time: a finite number, 0 or more".into()),
    }
}

/// A UTC time, RFC 3339 with `Z` (2027-03-14T09:00:00Z).
fn utc_time(s: &str) -> Result<authority::Utc, String> {
    authority::Utc::parse(s)
}

/// Now, UTC: for what a person means by "now" (a key's period), never for engine time.
fn wall_clock() -> authority::Utc {
    authority::Utc(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as i64),
    )
}

/// A duration in seconds: finite and more than zero.
fn positive_secs(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err("a duration in seconds: a finite number more than 0".into()),
    }
}

/// Simulated seconds per wall-clock second.
fn speed(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if (0.01..=1000.0).contains(&x) => Ok(x),
        _ => Err("simulated seconds per second: a number from 0.01 to 1000".into()),
    }
}

fn scenarios() -> Result<()> {
    for b in scenario::BUILTINS {
        outln!("{:<24} {}", b.name, b.about)?;
    }
    for (name, about) in sim::condition::SCENARIOS {
        outln!("{name:<24} (simulator) {about}")?;
    }
    Ok(())
}

fn serve(a: ServeArgs) -> Result<()> {
    if !a.listen.ip().is_loopback() {
        eprintln!(
            "gswarm serve: listening on {}, beyond this machine",
            a.listen
        );
    }
    let keys = a.keys.clone().unwrap_or_else(|| {
        let mut p = a.db.clone().into_os_string();
        p.push(".keys");
        PathBuf::from(p)
    });
    let (from, until) =
        webconsole::live::key_window(&keys, (a.key_valid_from, a.key_valid_until), wall_clock())
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    if until <= from {
        bail!("--key-valid-until ({until}) must be after --key-valid-from ({from})");
    }
    webconsole::serve(
        webconsole::ConsoleConfig {
            listen: a.listen,
            db: a.db,
            users: a.users,
            keys_dir: keys,
            speed: a.speed,
            secure_cookies: !a.insecure_cookies,
            key_valid: (from, until),
            faults: a.faults.map_or(&[], choices::FaultsArg::plan),
            inputs: match &a.inputs {
                Some(p) => Some(
                    std::fs::read_to_string(p)
                        .map_err(|e| anyhow::anyhow!("--inputs {}: {e}", p.display()))?,
                ),
                None => None,
            },
            limits: webconsole::http::Limits {
                connections: a.max_connections.max(1),
                hosts: a.hosts,
                ..webconsole::http::Limits::default()
            },
            logins: webconsole::throttle::Policy::default(),
            replay: a.replay,
            tak: a.tak.config()?,
        },
        |addr| {
            // The server outlives a closed standard output; the address then goes to stderr.
            if outln!("console on http://{addr}/").is_err() {
                eprintln!("console on http://{addr}/");
            }
        },
    )
    .map_err(|e| match e {
        webconsole::ConsoleError::Users(webconsole::users::UsersError::Missing(p)) => {
            FileKind::Users.missing(&p)
        }
        e => anyhow::anyhow!("{e}"),
    })
}

fn users(c: UsersCommand) -> Result<()> {
    match c {
        UsersCommand::Add { name, role, users } => {
            let role = role.role();
            let mut pw = String::new();
            std::io::stdin().read_line(&mut pw)?;
            webconsole::users::Users::add(&users, &name, role, pw.trim_end_matches(['\n', '\r']))
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            eprintln!("{name} ({role:?}) written to {}", users.display());
            Ok(())
        }
    }
}

/// The DDS domain of the ROS 2 links: `ROS_DOMAIN_ID`, as ROS 2 itself reads it; 0 without.
fn ros_domain() -> u16 {
    std::env::var("ROS_DOMAIN_ID")
        .ok()
        .and_then(|d| d.parse().ok())
        .unwrap_or(0)
}

fn load_net(path: &std::path::Path) -> Result<netspec::NetSpec> {
    let text = files::read(path, FileKind::Net)?;
    netspec::parse_net(&path.display().to_string(), &text).map_err(|e| anyhow::anyhow!("{e}"))
}

fn run(a: RunArgs) -> Result<()> {
    if let Some(cond) = a.scenario.as_deref().and_then(sim::condition::scenario) {
        return run_sim(&a, &cond);
    }
    if a.gcs.is_some() {
        bail!("--gcs shows a simulator scenario's UAVs (e.g. --scenario sim-nominal); the case study's vehicles are not simulated autopilots");
    }
    let (net_file, net_text) = match &a.net {
        Some(p) => (p.display().to_string(), files::read(p, FileKind::Net)?),
        None => (
            "nets/coastal.toml".to_string(),
            scenario::COASTAL_NET.to_string(),
        ),
    };
    let spec = netspec::parse_net(&net_file, &net_text).map_err(|e| anyhow::anyhow!("{e}"))?;
    let (registry_text, registry) = load_registry(&a.registry)?;
    let mut faults: scenario::FaultPlan = &[];
    let inputs = match (&a.events, &a.scenario) {
        (Some(p), _) => files::read(p, FileKind::Events)?,
        (None, name) => {
            let name = name.as_deref().unwrap_or("nominal");
            match scenario::builtin(name) {
                Some(b) => {
                    faults = b.faults;
                    if a.wire { b.wire_inputs } else { b.inputs }.to_string()
                }
                None => {
                    let names: Vec<&str> = scenario::BUILTINS
                        .iter()
                        .map(|b| b.name)
                        .chain(sim::condition::SCENARIOS.iter().map(|s| s.0))
                        .collect();
                    bail!("unknown scenario {name:?}; built-in: {}", names.join(", "))
                }
            }
        }
    };
    let config = Config {
        seed: a.seed.unwrap_or(0),
        ..Config::default()
    };
    let deployment = a.deployment.deployment();
    let gate = authority::Gate::new(registry, deployment.clone());
    let (out, traffic) = if a.wire {
        let (o, t) = wire::run(&spec, &inputs, config.clone(), faults, gate, ros_domain())
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        (o, Some(t))
    } else {
        let o = scenario::run_gated(&spec, &inputs, config.clone(), faults, gate)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        (o, None)
    };
    if let Some(db) = &a.db {
        let net = node::NetSource {
            file: &net_file,
            text: &net_text,
            without_windows: false,
        };
        record_into(db, net, &registry_text, &deployment, &config, &out)?;
    }
    if a.json {
        out!("{}", scenario::to_json_lines(&out))?;
    } else {
        out!("{}", scenario::render_timeline(&out))?;
    }
    for e in &out.input_errors {
        eprintln!("gswarm: input {e}");
    }
    if let Some(t) = traffic {
        eprintln!(
            "on the wire (127.0.0.1): {} ASTERIX, {} RF-report and {} ONVIF datagrams ({} bytes) in; {} signed MAVLink guided targets out, {} acknowledged; {} ROS 2 goals out; {} refused for their sender, {} lost",
            t.asterix_datagrams, t.rf_report_datagrams, t.onvif_datagrams, t.bytes_in, t.mavlink_frames_out, t.mavlink_acks_in, t.ros2_goals, t.refused_datagrams, t.lost
        );
    }
    Ok(())
}

fn net(c: NetCommand) -> Result<()> {
    match c {
        NetCommand::Check { file } => {
            let spec = load_net(&file)?;
            outln!(
                "{}: net `{}` is valid: {} places, {} transitions",
                file.display(),
                spec.name,
                spec.places.len(),
                spec.transitions.len()
            )?;
            Ok(())
        }
        NetCommand::Dot { file } => {
            let spec = load_net(&file)?;
            out!("{}", netspec::to_dot(&spec))?;
            Ok(())
        }
        NetCommand::Change(c) => net_cmd::run(c),
    }
}

fn load_policy(path: &Option<PathBuf>) -> Result<agents::policy::Policy> {
    match path {
        Some(p) => {
            let text = files::read(p, FileKind::Policy)?;
            agents::policy::Policy::parse(&p.display().to_string(), &text)
                .map_err(|e| anyhow::anyhow!("{e}"))
        }
        None => sim::coastal_policy().map_err(|e| anyhow::anyhow!("{e}")),
    }
}

/// The operator on the terminal: each ConfirmedThreat is put to them, and the simulation
/// waits for the answer. End of input, or anything but `a`/`approve`, is a denial.
struct Terminal {
    who: String,
}

impl agents::supervisor::Operator for Terminal {
    fn decide(
        &mut self,
        req: &agents::supervisor::ThreatRequest,
    ) -> agents::supervisor::OperatorAnswer {
        use std::io::{BufRead, Write};
        eprintln!(
            "\n[{:.1}s] ConfirmedThreat {} on {} at ({:.0} E, {:.0} N, {:.0} U), confidence {:.2}.",
            req.at.as_secs_f64(),
            req.threat,
            req.target,
            req.pos.e_m,
            req.pos.n_m,
            req.pos.u_m,
            req.confidence
        );
        eprint!("Authorise interception? [a]pprove / [d]eny, then a reason: ");
        let _ = std::io::stderr().flush();
        let mut line = String::new();
        let read = std::io::stdin().lock().read_line(&mut line).unwrap_or(0);
        let line = line.trim();
        let (word, reason) = line.split_once(' ').unwrap_or((line, ""));
        let approve = read > 0 && matches!(word, "a" | "approve" | "y" | "yes");
        let reason = match (reason.trim(), approve, read) {
            (_, _, 0) => "no answer from the operator (end of input)".to_string(),
            ("", true, _) => "approved at the console".to_string(),
            ("", false, _) => "denied at the console".to_string(),
            (r, _, _) => r.to_string(),
        };
        agents::supervisor::OperatorAnswer {
            approve,
            who: self.who.clone(),
            reason,
        }
    }
}

fn load_fleet(path: &Option<PathBuf>) -> Result<Option<Vec<sim::condition::VehicleSpec>>> {
    let Some(p) = path else {
        return Ok(None);
    };
    let text = files::read(p, FileKind::Fleet)?;
    sim::condition::parse_fleet(&p.display().to_string(), &text)
        .map(Some)
        .map_err(|e| anyhow::anyhow!("{e}"))
}

fn run_sim(a: &RunArgs, cond: &sim::Condition) -> Result<()> {
    let mut cond = cond.clone();
    if let Some(fleet) = load_fleet(&a.fleet)? {
        cond.fleet = fleet;
    }
    let cond = &cond;
    let mut policy = load_policy(&a.policy)?;
    if let Some(s) = a.supervisor {
        policy.supervisor.mode = s.mode();
    }
    let opts = sim::Options {
        strategy: a.strategy.strategy(),
        seed: a.seed.unwrap_or(1),
        policy,
        record_not_fired: true,
        skew_bound_s: 0.0,
    };
    let mut terminal = Terminal {
        who: a.operator.clone(),
    };
    let human = opts.policy.supervisor.mode == agents::policy::Mode::Human;
    let operator: Option<&mut dyn agents::supervisor::Operator> =
        if human { Some(&mut terminal) } else { None };
    let mut carrier = if a.wire {
        Some(wire::SimWire::new(&cond.fleet, ros_domain()).map_err(|e| anyhow::anyhow!("{e}"))?)
    } else {
        None
    };
    if let (Some(gcs), Some(w)) = (a.gcs, carrier.as_mut()) {
        let channels = w
            .vehicles
            .show_to(gcs)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        for (id, addr) in &channels {
            eprintln!("{id}: ground channel {addr} → {gcs} (read-only MAVLink)");
        }
    }
    let transport: Option<&mut dyn sim::Transport> = match carrier.as_mut() {
        Some(w) => Some(w),
        None => None,
    };
    let run =
        sim::simulate_with(cond, &opts, operator, transport).map_err(|e| anyhow::anyhow!("{e}"))?;
    if let Some(w) = &carrier {
        wire_traffic(a, w);
    }
    if let Some(db) = &a.db {
        record_sim(db, &opts, &run)?;
    }
    if a.json {
        out!("{}", scenario::to_json_lines(&run.output))?;
    } else {
        out!("{}", sim::score::render(&run))?;
    }
    Ok(())
}

/// What crossed the wire in a simulated run, on stderr; then the ground station's view held.
fn wire_traffic(a: &RunArgs, w: &wire::SimWire) {
    if let Some(s) = &w.sensors {
        let t = &s.traffic;
        eprintln!(
            "sensors on the wire (127.0.0.1): {} ASTERIX plot and {} CAT034 north-marker, {} RF-report, {} Remote ID, {} acoustic and {} ONVIF datagrams, {} bytes; {} lost; {} refused for their sender, {} ASTERIX parts refused",
            t.asterix, t.north_markers, t.rf_reports, t.remote_id, t.acoustic, t.onvif, t.bytes, t.lost, t.refused, t.asterix_refused
        );
    }
    let v = &w.vehicles.traffic;
    eprintln!(
        "vehicles on the wire: MAVLink {} frames out, {} in ({} mission uploads, {} items, {} track updates, {} recalls); ROS 2 {} samples out, {} in; {} bytes; {} refused, {} refused for their sender, {} ROS 2 samples refused, {} lost",
        v.mavlink_out, v.mavlink_in, v.mission_uploads, v.mission_items, v.position_targets, v.recalls, v.ros2_out, v.ros2_in, v.bytes, v.refused, v.refused_senders, v.refused_samples, v.lost
    );
    if a.gcs_hold > 0 {
        eprintln!(
            "showing the final state to the ground station for {} s",
            a.gcs_hold
        );
        std::thread::sleep(std::time::Duration::from_secs(a.gcs_hold));
    }
    if let Some(g) = w.vehicles.ground_traffic() {
        eprintln!(
            "ground channel: {} frames out, {} download requests answered, {} writes refused, {} refused for their sender, {} malformed",
            g.frames_out, g.downloads, g.refused_writes, g.refused_senders, g.malformed
        );
    }
}

/// A simulated run recorded into store `db`, as a node would have recorded it.
fn record_sim(db: &std::path::Path, opts: &sim::Options, run: &sim::SimRun) -> Result<()> {
    let (file, text) = match opts.strategy {
        sim::Strategy::SingleSensor => ("nets/single-sensor.toml", sim::run::SINGLE_SENSOR_NET),
        _ => ("nets/swarm.toml", sim::run::SWARM_NET),
    };
    let net = node::NetSource {
        file,
        text,
        without_windows: opts.strategy == sim::Strategy::Opportunistic,
    };
    let config = Config {
        seed: opts.seed,
        record_not_fired: opts.record_not_fired,
        ..Config::default()
    };
    let registry = run.registry.to_toml();
    let deployment = agents::supervisor::sim_deployment();
    record_into(db, net, &registry, &deployment, &config, &run.output)
}

/// A run recorded into store `db` as a node records it, said on stderr.
fn record_into(
    db: &std::path::Path,
    net: node::NetSource,
    registry: &str,
    deployment: &authority::Deployment,
    config: &Config,
    out: &scenario::RunOutput,
) -> Result<()> {
    let head = node::record_run(db, net, Some(registry), deployment, config, out)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    eprintln!(
        "recorded into {}: {} entries, head {}",
        db.display(),
        head.0,
        head.1
    );
    Ok(())
}

fn monte_carlo(a: SimArgs) -> Result<()> {
    let policy = load_policy(&a.policy)?;
    let all = sim::Condition::all();
    let conditions: Vec<sim::Condition> = if a.conditions.is_empty() {
        all
    } else {
        a.conditions
            .iter()
            .map(|n| {
                sim::Condition::by_name(n).with_context(|| {
                    let names: Vec<String> =
                        sim::Condition::all().into_iter().map(|c| c.name).collect();
                    format!("unknown condition {n:?}; known: {}", names.join(", "))
                })
            })
            .collect::<Result<_>>()?
    };
    let mut conditions = conditions;
    if let Some(fleet) = load_fleet(&a.fleet)? {
        for c in &mut conditions {
            c.fleet = fleet.clone();
        }
    }
    let threads = a
        .threads
        .map(usize::from)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let total = conditions.len() as u64 * a.runs * sim::Strategy::ALL.len() as u64;
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} runs ({per_sec}, eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let started = std::time::Instant::now();
    let summary = sim::montecarlo::study(a.runs, a.seed, &conditions, &policy, threads, &|_, _| {
        bar.inc(1)
    })
    .map_err(|e| anyhow::anyhow!("{e}"))?;
    bar.finish_and_clear();
    let elapsed = started.elapsed().as_secs_f64();
    let footer = format!(
        "gswarm sim --runs {} --seed {} --out {}: {} simulated runs on {threads} threads in {elapsed:.1} s",
        a.runs,
        a.seed,
        a.out.display(),
        total
    );
    let written =
        sim::report::write_report(&a.out, &summary, &footer).map_err(|e| anyhow::anyhow!("{e}"))?;
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&summary)?)?;
    } else {
        out!("{}", sim::montecarlo::table(&summary))?;
        eprintln!("{footer}");
        for p in written {
            eprintln!("wrote {}", p.display());
        }
    }
    Ok(())
}

fn keys(c: KeysCommand) -> Result<()> {
    let KeysCommand::New { id, holder, out } = c;
    let key = authority::Key::generate(&id, &holder).map_err(|e| anyhow::anyhow!("{e}"))?;
    write_secret(&out, &key.to_file())?;
    outln!("wrote {} (secret, owner-readable only)", out.display())?;
    outln!("public key {}", key.public_hex())?;
    // A year from the start of today (UTC): a period a person would write.
    let now = wall_clock();
    let today = authority::Utc(now.0 - now.0.rem_euclid(86_400_000_000));
    outln!(
        "registry entry:\n[[key]]\nid = {:?}\nholder = {:?}\npublic = {:?}\nmission_types = [\"intercept\"]\nvalid_from = \"{}\"\nvalid_until = \"{}\"",
        id,
        holder,
        key.public_hex(),
        today,
        today.plus_secs(365.0 * 86_400.0)
    )?;
    Ok(())
}

/// Writes a secret file: created new, owner-only where the platform has permissions.
fn write_secret(path: &PathBuf, text: &str) -> Result<()> {
    use std::io::Write;
    let mut o = std::fs::OpenOptions::new();
    o.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        o.mode(0o600);
    }
    let mut f = o
        .open(path)
        .with_context(|| format!("cannot create {} (it must not exist)", path.display()))?;
    f.write_all(text.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

fn auth(c: AuthCommand) -> Result<()> {
    match c {
        AuthCommand::Sign(a) => auth_sign(a),
        AuthCommand::Delegate(a) => auth_delegate(a),
    }
}

/// `gswarm auth delegate`: a person's standing delegation to an automaton's key.
fn auth_delegate(a: DelegateArgs) -> Result<()> {
    let DelegateArgs {
        key,
        to,
        mission_types,
        area,
        valid_from,
        valid_until,
        deployment,
        reason,
        nonce,
        out,
    } = a;
    let deployment = deployment.deployment();
    if valid_until <= valid_from {
        bail!("--valid-until ({valid_until}) must be after --valid-from ({valid_from})");
    }
    let key = files::key(&key)?;
    let d = authority::Delegation::sign(
        &key,
        authority::Delegation {
            format: String::new(),
            delegate: to,
            deployment: deployment.id,
            epoch: deployment.epoch,
            mission_types,
            area,
            valid_from,
            valid_until,
            reason,
            nonce,
            signed_by: String::new(),
            key_id: String::new(),
            signature: String::new(),
        },
    );
    std::fs::write(&out, d.to_json() + "\n")
        .map_err(|e| anyhow::anyhow!("{}: {e}", out.display()))?;
    eprintln!(
        "{} delegates {:?} to {} in {} (epoch {}), {} to {}: wrote {}",
        d.signed_by,
        d.mission_types,
        d.delegate,
        d.deployment,
        d.epoch,
        d.valid_from,
        d.valid_until,
        out.display()
    );
    Ok(())
}

/// Token `subject` as it is live at `t` after `inputs` (on the wire, as a node there has it),
/// with the digest of its evidence: what a decision about it is signed for.
fn subject_as_signed(
    spec: &netspec::NetSpec,
    inputs: &str,
    gate: authority::Gate,
    wire: bool,
    t: tbcspn::Time,
    subject: u64,
) -> Result<Option<(std::sync::Arc<tbcspn::Token>, String)>> {
    Ok(if wire {
        // The wire loop runs the whole feed; the subject's evidence is in its record.
        let (out, _) = wire::run(
            spec,
            inputs,
            tbcspn::Config::default(),
            &[],
            gate,
            ros_domain(),
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?;
        out.record
            .token(tbcspn::TokenId(subject))
            .filter(|tok| tok.t() <= t && tok.expiry() > t)
            .map(|tok| (tok.clone(), authority::evidence_digest_in(&out.record, tok)))
    } else {
        scenario::subject_at(spec, inputs, gate, t, tbcspn::TokenId(subject))
            .map_err(|e| anyhow::anyhow!("{e}"))?
    })
}

/// `gswarm auth sign`: a signed decision about one live token, as an input line.
fn auth_sign(a: SignArgs) -> Result<()> {
    let SignArgs {
        key,
        at,
        decision,
        mission_type,
        subject,
        events,
        net,
        registry,
        deployment,
        label,
        topic,
        reason,
        ttl_s,
        nonce,
        wire,
    } = a;
    let deployment = deployment.deployment();
    let key = files::key(&key)?;
    let (Some(t), Some(expires)) = (
        tbcspn::Time::from_secs_f64(at),
        tbcspn::Time::from_secs_f64(at + ttl_s),
    ) else {
        bail!("--at and --ttl-s must be finite seconds");
    };
    let spec = match &net {
        Some(p) => load_net(p)?,
        None => scenario::coastal_net().map_err(|e| anyhow::anyhow!("{e}"))?,
    };
    let gate = authority::Gate::new(load_registry(&registry)?.1, deployment.clone());
    let inputs = files::read(&events, FileKind::Events)?;
    let found = subject_as_signed(&spec, &inputs, gate, wire, t, subject)?;
    let Some((token, evidence)) = found else {
        bail!(
            "no token #{subject} is live at {at} s in {} run on net `{}`: name a live token with --subject",
            events.display(),
            spec.name
        );
    };
    let nonce = nonce.unwrap_or_else(|| format!("{}/{subject}-{decision}-{}", key.id, t.0));
    // The net's authority place for this subject: its declared label, topic and the mission
    // type the net decides it under.
    let place = spec.decision_for(token.label());
    let mission_type = match (mission_type, place.map(|(_, _, m)| m)) {
        (Some(m), _) => m,
        (None, Some([one])) => one.clone(),
        (None, Some([])) | (None, None) => "intercept".to_string(),
        (None, Some(many)) => bail!(
            "the net decides a {} under {}: name one with --mission-type",
            token.label(),
            many.join(" or ")
        ),
    };
    let grant = authority::grant_for(
        &token,
        evidence,
        &deployment,
        decision.as_str(),
        &mission_type,
        &reason,
        deployment.utc(t),
        deployment.utc(expires),
        &nonce,
    );
    let place = place.map(|(a, _, _)| a);
    let label = label
        .or_else(|| place.map(|a| a.label.clone()))
        .ok_or_else(|| {
            anyhow::anyhow!(
                "the net declares no [[authority]] place deciding a {}: name the decision's --label and --topic",
                token.label()
            )
        })?;
    let topic = topic
        .or_else(|| place.map(|a| a.topic.clone()))
        .ok_or_else(|| anyhow::anyhow!("name the decision's --topic"))?;
    let draft = authority::sign_as(&key, &grant, &label, &topic, Vec::new());
    eprintln!(
        "signed for {} {} (digest {}) in deployment {:?} (epoch {}), valid {} to {}",
        token.id(),
        token.label(),
        grant.subject_digest,
        deployment.id,
        deployment.epoch,
        grant.issued,
        grant.expires
    );
    outln!("{}", netspec::draft_line(t, &draft))?;
    Ok(())
}

/// The key registry named by `--registry` (its text and the parsed registry), or the built-in.
fn load_registry(path: &Option<PathBuf>) -> Result<(String, authority::Registry)> {
    match path {
        Some(p) => files::registry(p),
        None => {
            let text = scenario::REGISTRY.to_string();
            let registry = authority::Registry::parse("keys/registry.toml", &text)
                .map_err(|e| anyhow::anyhow!("{}", e.join("\n")))?;
            Ok((text, registry))
        }
    }
}

fn audit(c: AuditCommand) -> Result<()> {
    match c {
        AuditCommand::Verify {
            db,
            anchors,
            registry,
        } => {
            files::existing(&db, FileKind::Store)?;
            // Replayed from the very entries verified, read once.
            let (_, v, entries) = store::Store::read_verified_entries(&db, &anchors.anchors()?)
                .map_err(|b| anyhow::anyhow!("{}: {b}", db.display()))?;
            outln!(
                "{}: ok, {} entries, head {} signed by store key {}{}; anchored by {}",
                db.display(),
                v.entries,
                v.head,
                v.store_key,
                v.expected_at
                    .map(|n| format!("; the expected head is entry {n}'s"))
                    .unwrap_or_default(),
                anchored_by(&v)
            )?;
            // What the entries say is checked too: a record is replayed, and every
            // authorisation's signature re-checked. A store that is not a recorded run (a
            // mesh sector's) has its chain only.
            match node::replay_entries(&entries) {
                Err(node::NodeError::NoNet) => outln!(
                    "{}: not a recorded run: its chain and head only",
                    db.display()
                )?,
                r => {
                    let r = r.map_err(|e| anyhow::anyhow!("{}: {e}", db.display()))?;
                    report_replay(&db, &r, registry.as_deref())?;
                }
            }
            Ok(())
        }
        AuditCommand::Head { db } => {
            let h = verified_head(&db)?;
            outln!("{} {} {}", h.head, h.seq, h.store_key)?;
            Ok(())
        }
        AuditCommand::Checkpoint { db } => {
            let h = verified_head(&db)?;
            outln!("{}", h.to_line())?;
            Ok(())
        }
        AuditCommand::Entries { db, kind, json } => {
            files::existing(&db, FileKind::Store)?;
            // Printed as the verification reads each entry, before it is checked: what is
            // printed is the very bytes the verdict is on (printed from one read and verified
            // from another, a cut tail or an altered entry was printed without a word: found
            // by outside testing), up to the first entry that breaks the chain, that one
            // included. One block in memory at a time: a store larger than memory prints too.
            let mut s = store::Store::read(&db).map_err(|e| anyhow::anyhow!("{e}"))?;
            let mut failed: Option<std::io::Error> = None;
            let mut print = |e: store::Entry| {
                if failed.is_some() || kind.as_deref().is_some_and(|k| e.kind != k) {
                    return;
                }
                let printed = if json {
                    let body = serde_json::from_str::<serde_json::Value>(&e.body)
                        .unwrap_or(serde_json::Value::String(e.body));
                    outln!(
                        "{}",
                        serde_json::json!({"seq": e.seq, "kind": e.kind, "t_us": e.t_us, "body": body})
                    )
                } else {
                    outln!("{} {} {} {}", e.seq, e.t_us, e.kind, e.body)
                };
                failed = printed.err();
            };
            let verdict = s.visit_verified(&store::Anchors::default(), &mut print);
            if let Some(e) = failed {
                return Err(e.into());
            }
            verdict.map_err(|b| anyhow::anyhow!("{}: {b}", db.display()))?;
            Ok(())
        }
    }
}

/// What anchored a verified store, as the audit prints it.
fn anchored_by(v: &store::Verified) -> String {
    if v.anchored_by.is_empty() {
        "nothing beyond the file (give --store-key, --head or --checkpoints)".to_string()
    } else {
        v.anchored_by.join(", ")
    }
}

/// The store's signed head, once its chain and signature verify: a head is published only
/// for a store that verifies.
fn verified_head(db: &std::path::Path) -> Result<store::SignedHead> {
    files::existing(db, FileKind::Store)?;
    let (s, _) = store::Store::read_verified(db, &store::Anchors::default())
        .map_err(|b| anyhow::anyhow!("{}: {b}", db.display()))?;
    Ok(s.signed_head())
}

/// A store verified against its chain, signed head, key and the anchors given, and its
/// entries, read once as they were verified (`Store::read_verified_entries`), replayed: what
/// is replayed and explained is the very bytes that verified, whatever is put at the path or
/// written into the file meanwhile. A store nothing beyond its file anchors is said so, on
/// standard error.
fn open_verified(
    db: &std::path::Path,
    anchors: &AnchorArgs,
) -> Result<(Vec<store::Entry>, node::Replayed)> {
    files::existing(db, FileKind::Store)?;
    let (_, v, entries) = store::Store::read_verified_entries(db, &anchors.anchors()?)
        .map_err(|b| anyhow::anyhow!("{}: {b}", db.display()))?;
    if v.anchored_by.is_empty() {
        eprintln!("gswarm: {}: anchored by {}", db.display(), anchored_by(&v));
    }
    let r = node::replay_entries(&entries).map_err(|e| anyhow::anyhow!("{}: {e}", db.display()))?;
    Ok((entries, r))
}

fn replay(
    db: &std::path::Path,
    anchors: &AnchorArgs,
    registry: Option<&std::path::Path>,
) -> Result<()> {
    let (_, r) = open_verified(db, anchors)?;
    report_replay(db, &r, registry)
}

/// What a replay checked, and every admitted authorisation's signature, against the
/// registry the store recorded and, if given, one the auditor trusts; fails naming the
/// first entry whose signature does not verify.
fn report_replay(
    db: &std::path::Path,
    r: &node::Replayed,
    trusted: Option<&std::path::Path>,
) -> Result<()> {
    outln!(
        "{}: replay identical on net `{}`: {} input lines re-derived into their calls, {} calls re-run, {} events each equal to the record, {} dispatches and {} acknowledgements each of a mission formed, {} registry changes applied; {} agent and safety entries read (the world is not re-simulated)",
        db.display(),
        r.spec.name,
        r.inputs,
        r.calls,
        r.events,
        r.dispatches,
        r.acks,
        r.registry_changes,
        r.world
    )?;
    if r.net_changes > 0 {
        outln!(
            "  {} changes of the net re-checked against the registry, verified again over the deployment's input space and re-applied where they were recorded (`gswarm net diff` shows them)",
            r.net_changes
        )?;
    }
    let trusted = match trusted {
        Some(p) => Some((p, files::registry(p)?.1)),
        None => None,
    };
    let mut failed = Vec::new();
    for a in &r.authorisations {
        outln!(
            "  authorisation #{} (entry {}): against the recorded registry, {}",
            a.token.id().0,
            a.seq,
            a.signature
        )?;
        if !a.signature.verifies() {
            failed.push(a.seq);
        }
        if let Some((p, reg)) = &trusted {
            let c = authority::check_signature(reg, &a.token);
            outln!("    against {}: {c}", p.display())?;
            if !c.verifies() {
                failed.push(a.seq);
            }
        }
    }
    if let Some(first) = failed.first() {
        bail!(
            "{}: {} authorisation signature(s) do not verify; the first at entry {first}",
            db.display(),
            failed.len()
        );
    }
    outln!(
        "{}: authorisations admitted: {}, every signature verifies{}",
        db.display(),
        r.authorisations.len(),
        trusted
            .map(|(p, _)| format!(" against the recorded registry and {}", p.display()))
            .unwrap_or_default()
    )?;
    Ok(())
}

fn explain(
    db: &std::path::Path,
    anchors: &AnchorArgs,
    mission: &str,
    json: bool,
    (sector_dbs, vehicle_dbs, vehicle_heads): (&[PathBuf], &[PathBuf], &[PathBuf]),
    trusted: Option<&std::path::Path>,
) -> Result<()> {
    let trusted = match trusted {
        Some(p) => Some(files::registry(p)?.1),
        None => None,
    };
    let sectors: Vec<(String, tbcspn::Record)> = sector_dbs
        .iter()
        .map(|p| mesh_cmd::sector_record(p))
        .collect::<Result<_>>()?;
    let (entries, r) = open_verified(db, anchors)?;
    let mut x = node::explain::explain(&r, &entries, mission, trusted.as_ref())
        .map_err(|e| anyhow::anyhow!("{}: {e}", db.display()))?;
    let followed = mesh::deploy::graft_sectors(&mut x.evidence, &sectors);
    follow_vehicles(&mut x, &r, trusted.as_ref(), vehicle_dbs, vehicle_heads)?;
    // An authorisation that does not verify is printed as such, and the command fails, as
    // `audit verify` does: a script reading the exit code learns it too.
    let unverified = || {
        let mut checked = format!("{} authorisation(s)", x.decisions.len());
        if !x.seals.is_empty() || !x.taken.is_empty() {
            checked += &format!(
                ", {} forwarding seal(s) and {} task seal(s)",
                x.seals.len(),
                x.taken.len()
            );
        }
        match x.unverified() {
            0 => Ok(()),
            n => Err(anyhow::anyhow!(
                "{n} of the mission's {checked} do not verify (see above)"
            )),
        }
    };
    if json {
        outln!("{}", serde_json::to_string_pretty(&x.to_json())?)?;
        return unverified();
    }
    outln!(
        "Mission {} ({}) at {:.3}s, from {}:",
        x.id,
        x.mission.id(),
        x.mission.t().as_secs_f64(),
        db.display()
    )?;
    if !sectors.is_empty() {
        outln!(
            "(evidence followed into {followed} forwarded token(s) of {} sector store(s))",
            sectors.len()
        )?;
    }
    out!("{}", x.render())?;
    unverified()
}

/// A checkpoint file taken, and where it is.
type Heads = Option<(PathBuf, store::HeadsFile)>;

/// Each vehicle store given, verified (its chain, signed head, key file, and its checkpoint
/// file when one is given in the same place of `--vehicle-heads`: without it, an earlier
/// genuine copy of a vehicle's store would hide a task it took), then followed.
fn follow_vehicles(
    x: &mut node::explain::Explanation,
    r: &node::Replayed,
    trusted: Option<&authority::Registry>,
    dbs: &[PathBuf],
    heads: &[PathBuf],
) -> Result<()> {
    if !heads.is_empty() && heads.len() != dbs.len() {
        bail!(
            "--vehicle-heads is given {} times for {} --vehicle stores: one for each, in the same order",
            heads.len(),
            dbs.len()
        );
    }
    if heads.is_empty() && !dbs.is_empty() {
        eprintln!("gswarm explain: the vehicle stores are read without their checkpoints (--vehicle-heads): an earlier copy of one would hide a task it took");
    }
    for (i, p) in dbs.iter().enumerate() {
        let mut anchors = store::Anchors::default();
        if let Some(h) = heads.get(i) {
            anchors.checkpoints =
                store::Anchors::checkpoints_from(&files::read(h, FileKind::Checkpoints)?)
                    .map_err(|b| anyhow::anyhow!("{}: {b}", h.display()))?;
        }
        // Read once as verified, as every store is.
        let (_, _, v) = store::Store::read_verified_entries(p, &anchors)
            .map_err(|b| anyhow::anyhow!("{}: does not verify: {b}", p.display()))?;
        x.follow_vehicle(r, trusted, &v)
            .map_err(|why| anyhow::anyhow!("{}: {why}", p.display()))?;
    }
    Ok(())
}

/// The anchors a node's store is checked against before it resumes: the checkpoints written
/// so far; and the checkpoint file, taken first, so that a second node on the same record (a
/// copy of a running node's store put at its path) is refused before it dispatches anything.
fn checkpoint_anchors(a: &NodeArgs, db: &std::path::Path) -> Result<(store::Anchors, Heads)> {
    let Some(p) = &a.checkpoints else {
        return Ok((store::Anchors::default(), None));
    };
    let heads = store::HeadsFile::take(p).map_err(|e| anyhow::anyhow!("{e}"))?;
    // The checkpoints written so far anchor the store it resumes on: one rolled back (a
    // deleted or cut WAL, an old copy) or rewritten is refused, and so is a store that is
    // gone while its checkpoints say it had entries.
    let text = files::read(p, FileKind::Checkpoints)?;
    let anchors = store::Anchors::for_resuming(db, Some(&text))
        .map_err(|b| anyhow::anyhow!("{} (checkpoints {}): {b}", db.display(), p.display()))?;
    Ok((anchors, Some((p.clone(), heads))))
}

/// The lines of the feed a restarted node has not recorded yet.
fn unrecorded_lines<'f>(
    n: &mut node::Node,
    events: &'f str,
    feed: &std::path::Path,
) -> Result<std::str::Lines<'f>> {
    // A restarted node skips what its store recorded: only if the feed begins with exactly
    // that (another feed, or one edited since, would be fed from the wrong place).
    let recorded = n.take_recorded_inputs();
    let mut fed = events.lines();
    for (k, want) in recorded.iter().enumerate() {
        match fed.next() {
            Some(got) if want.is(got) => {}
            Some(_) => bail!(
                "{}: line {} differs from the input {} this store recorded; a restarted node is fed the feed it was fed, then what follows",
                feed.display(),
                k + 1,
                k + 1
            ),
            None => bail!(
                "{}: {} lines, but this store recorded {} inputs: it is not the feed this node was fed",
                feed.display(),
                k,
                recorded.len()
            ),
        }
    }
    Ok(fed)
}

/// A single node's TAK feed, if `--tak` asks for one.
fn node_tak(
    a: &TakArgs,
    n: &node::Node,
    net_file: &str,
    net_text: &str,
) -> Result<Option<tak::Live>> {
    let Some(c) = a.config()? else {
        return Ok(None);
    };
    let spec = netspec::parse_net(net_file, net_text).map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(Some(tak::Live::start(&c, &spec, n.deployment().epoch.0)?))
}

/// What the node's record gained, offered to its TAK feed; a full picture is said on stderr.
fn tak_publish(t: Option<&mut tak::Live>, n: &node::Node) {
    if let Some(t) = t {
        if let Err(e) = t.follow(n.net_versions()) {
            eprintln!("node: the TAK picture reads by the net before the change: {e}");
        }
        t.publish(n.record(), Vec::new(), n.engine().now().as_secs_f64());
        if let Some(line) = t.notice() {
            eprintln!("node: {line}");
        }
    }
}

/// The input ends here: the picture's last state reaches the server before the node exits.
fn tak_done(t: &tak::Live) {
    if !t.feed.wait_sent(std::time::Duration::from_secs(5)) {
        eprintln!(
            "node: the TAK server did not take the picture: {:?}",
            t.feed.stats()
        );
    }
}

fn run_node(a: NodeArgs) -> Result<()> {
    if let Some(c) = &a.config {
        return mesh_cmd::run(c);
    }
    let (Some(db), Some(events)) = (a.db.clone(), a.events.clone()) else {
        bail!("gswarm node needs --config FILE, or --db and --events");
    };
    let (net_file, net_text) = match &a.net {
        Some(p) => (p.display().to_string(), files::read(p, FileKind::Net)?),
        None => (
            "nets/coastal.toml".to_string(),
            scenario::COASTAL_NET.to_string(),
        ),
    };
    let registry = match &a.registry {
        Some(p) => files::read(p, FileKind::Registry)?,
        None => scenario::REGISTRY.to_string(),
    };
    let feed = events.clone();
    let events = files::read(&events, FileKind::Events)?;
    let crash_dispatch = a.crash_after_dispatch;
    let mut delivered = 0u32;
    let deliver = Box::new(
        move |id: &str, _m: &tbcspn::Token, _tasks: &[std::sync::Arc<tbcspn::Token>]| {
            delivered += 1;
            if crash_dispatch == Some(delivered) {
                std::process::abort();
            }
            // Printing is this node's delivery: unprinted, the mission stays unacknowledged and is
            // delivered again when the node restarts.
            outln!("dispatched {id}").is_ok()
        },
    );
    let named = a
        .deployment
        .as_deref()
        .map(|d| authority::Deployment::new(d, a.epoch.unwrap_or(scenario::EPOCH)));
    let (anchors, heads) = checkpoint_anchors(&a, &db)?;
    let (mut n, rec) = node::Node::start_with(
        &db,
        &net_file,
        &net_text,
        &registry,
        named.as_ref(),
        if a.change_registry {
            node::OnRegistry::RecordChange
        } else {
            node::OnRegistry::Keep
        },
        &anchors,
        a.input_clock(),
        deliver,
    )
    .map_err(|e| anyhow::anyhow!("{}: {e}", db.display()))?;
    if let Some((p, h)) = heads {
        n.keep_heads(&p, h)
            .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
    }
    if let Some(k) = a.crash_after_formed {
        let mut formed = 0u32;
        n.on_before_dispatch(Box::new(move |_| {
            formed += 1;
            if formed == k {
                std::process::abort();
            }
        }));
    }
    eprintln!(
        "node on {} (deployment {}, epoch {}, inputs by the {}'s clock): {} inputs recorded before ({} calls, {} events replayed and checked); dispatched now {:?}, redelivered {:?}",
        db.display(),
        n.deployment().id,
        n.deployment().epoch,
        n.clock().name(),
        rec.inputs,
        rec.calls,
        rec.events,
        rec.dispatched_now,
        rec.redelivered
    );
    let fed = unrecorded_lines(&mut n, &events, &feed)?;
    let mut tak = node_tak(&a.tak, &n, &net_file, &net_text)?;
    // What the record holds already (a node started again on its store) is the picture
    // before any new line: a new TAK connection gets it even when nothing new comes (an
    // outsider's restarted node sent its server nothing, a live track notwithstanding).
    tak_publish(tak.as_mut(), &n);
    let mut refused = Refused::after(&n);
    for line in fed {
        n.feed(line).map_err(|e| anyhow::anyhow!("{e}"))?;
        refused.tell(&n);
        tak_publish(tak.as_mut(), &n);
        if a.pace_ms > 0 {
            // The feed goes quiet: what is staged is committed before the wait.
            n.flush().map_err(|e| anyhow::anyhow!("{e}"))?;
            std::thread::sleep(std::time::Duration::from_millis(a.pace_ms));
        }
    }
    n.flush().map_err(|e| anyhow::anyhow!("{e}"))?;
    if let Some(t) = &tak {
        tak_done(t);
    }
    let (seq, head) = n.head();
    eprintln!(
        "node done: {} inputs, {seq} entries, head {head}{}",
        n.inputs(),
        refused.summary()
    );
    Ok(())
}

/// What the node refused of its input this run, told on stderr as it comes (the first
/// [`Refused::TOLD`]; the rest counted at the end): a node that exits 0 on a feed it dropped
/// lines of must say so (an outside review's bad lines went unsaid; `gswarm run` shows them
/// in its timeline). Each is in the record too.
struct Refused {
    read: usize,
    total: usize,
}

impl Refused {
    const TOLD: usize = 20;

    /// Counting from what the record holds now (refusals of an earlier run are not told).
    fn after(n: &node::Node) -> Refused {
        Refused {
            read: n.record().events().len(),
            total: 0,
        }
    }

    fn tell(&mut self, n: &node::Node) {
        let events = n.record().events();
        for e in events.get(self.read..).unwrap_or(&[]) {
            if let Some(line) = scenario::refusal_line(e) {
                self.total += 1;
                if self.total <= Self::TOLD {
                    eprintln!("node: {line}");
                }
            }
        }
        self.read = events.len();
    }

    fn summary(&self) -> String {
        match self.total {
            0 => String::new(),
            n => format!("; {n} inputs or tokens refused (recorded; `gswarm explain` and `gswarm replay` read them)"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Cli;
    use clap::CommandFactory;

    /// Every argument of every command, as `path: --name` for those without a help line.
    fn undocumented(cmd: &clap::Command, path: &str, out: &mut Vec<String>) {
        for a in cmd.get_arguments() {
            let builtin = matches!(a.get_id().as_str(), "help" | "version");
            if !builtin && a.get_help().is_none() {
                out.push(format!("{path}: {}", a.get_id()));
            }
        }
        for s in cmd.get_subcommands() {
            if s.get_about().is_none() {
                out.push(format!("{path} {}: (no about)", s.get_name()));
            }
            undocumented(s, &format!("{path} {}", s.get_name()), out);
        }
    }

    // Issue 24: every argument has a help line.
    #[test]
    fn every_argument_and_command_has_a_help_line() {
        let mut missing = Vec::new();
        undocumented(&Cli::command(), "gswarm", &mut missing);
        assert!(missing.is_empty(), "no help text: {missing:#?}");
    }
}
