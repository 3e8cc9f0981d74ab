//! The operator's web console: `gswarm serve`.
//!
//! This crate owns the live coordination node the console watches (a `node::Node` recording
//! into the store, fed the coastal case study's sensor reports in real time or faster, and
//! the operators' signed decisions), the HTTP API and its OpenAPI description, operators'
//! accounts (argon2 hashes, sessions, CSRF, roles), and the page itself, served from the
//! binary (no CDN: the page draws its net, token bars and map as SVG itself).
//!
//! It must not decide anything the net decides: an approval is an Authorisation token,
//! signed with the operator's key and admitted by the node's gate like any other; the
//! console only reads the engine through the node. It binds where it is told, 127.0.0.1 by
//! default.

// A function longer than this is cut into named steps (issue 23; threshold in clippy.toml).
#![warn(clippy::too_many_lines)]

pub mod api;
pub mod http;
pub mod live;
pub mod picture;
pub mod replay;
pub mod throttle;
pub mod users;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Clone, Debug)]
pub struct ConsoleConfig {
    pub listen: SocketAddr,
    pub db: PathBuf,
    pub users: PathBuf,
    /// Where operators' signing keys live (`<name>.key`); created as needed.
    pub keys_dir: PathBuf,
    /// Simulated seconds per wall-clock second.
    pub speed: f64,
    /// `Secure` on the session cookie (browsers accept it on http://127.0.0.1 and localhost).
    pub secure_cookies: bool,
    /// Faults injected into the simulated executors.
    pub faults: scenario::FaultPlan,
    /// When the operators' keys are valid, UTC (from, until): what the node's registry says
    /// of each operator's key.
    pub key_valid: (authority::Utc, authority::Utc),
    /// Sensor reports to feed instead of the case study's (the text of an input-event file).
    pub inputs: Option<String>,
    /// Connections, timeouts and the `Host` names answered to.
    pub limits: http::Limits,
    /// Login attempts before a lockout.
    pub logins: throttle::Policy,
    /// Serve the store at `db` as a read-only replay with a time scrubber, instead of
    /// running a live node on it.
    pub replay: bool,
    /// Stream the picture to a TAK server as Cursor on Target (`--tak`).
    pub tak: Option<tak::Config>,
}

#[derive(Debug)]
pub enum ConsoleError {
    Users(users::UsersError),
    Node(String),
    Io(std::io::Error),
}

impl std::fmt::Display for ConsoleError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ConsoleError::Users(e) => write!(f, "{e}"),
            ConsoleError::Node(e) => write!(f, "node: {e}"),
            ConsoleError::Io(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for ConsoleError {}

/// Starts the node and serves the console until the process ends. `ready` is called with the
/// address actually bound (for `--listen 127.0.0.1:0`).
pub fn serve(cfg: ConsoleConfig, ready: impl FnOnce(SocketAddr)) -> Result<(), ConsoleError> {
    let users = users::Users::load(&cfg.users).map_err(ConsoleError::Users)?;
    let shared = if cfg.replay {
        replay::start(&cfg.db).map_err(ConsoleError::Node)?
    } else {
        live::start(live::LiveConfig {
            db: cfg.db.clone(),
            keys_dir: cfg.keys_dir.clone(),
            speed: cfg.speed,
            operators: users
                .users
                .iter()
                .map(|u| (u.name.clone(), u.role))
                .collect(),
            faults: cfg.faults,
            key_valid: cfg.key_valid,
            inputs: cfg.inputs.clone(),
            tak: cfg.tak.clone(),
        })
        .map_err(ConsoleError::Node)?
    };
    let app = Arc::new(api::App::new(
        shared,
        users,
        cfg.secure_cookies,
        cfg.logins.clone(),
    ));
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(ConsoleError::Io)?;
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(cfg.listen)
            .await
            .map_err(ConsoleError::Io)?;
        let bound = listener.local_addr().map_err(ConsoleError::Io)?;
        let hosts = Arc::new(http::allowed_hosts(bound, &cfg.limits.hosts));
        let counters = app.counters.clone();
        let router = api::router(app).layer(axum::middleware::from_fn(move |req, next| {
            http::guard(hosts.clone(), req, next)
        }));
        ready(bound);
        http::serve(listener, router, cfg.limits.clone(), counters)
            .await
            .map_err(ConsoleError::Io)
    })
}
