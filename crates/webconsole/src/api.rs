//! The HTTP side: the console's page, the JSON API under `/api` (documented in
//! `crates/webconsole/openapi.json`, which a test checks against [`ROUTES`]), sessions, CSRF,
//! roles and login throttling, and the live stream (server-sent events). Every answer is
//! bounded: lists come in pages of at most [`crate::live::PAGE_MAX`] (events: 500, and under
//! a megabyte).
//!
//! Sessions: `POST /api/login` checks the password against its argon2 hash and sets an
//! `HttpOnly; Secure; SameSite=Strict` cookie holding a random 256-bit session id (the
//! server keeps the session; the cookie is only its name). Every other `/api` route needs a
//! session. Every mutating request needs, besides the session, the session's CSRF token in
//! `X-CSRF-Token` and, when the browser sends one, an `Origin` of this server. Authorising
//! needs the operator role. Bodies are JSON, at most 16 KiB; anything else is a clear 4xx
//! with a JSON `{"error": ...}` and changes nothing.

use crate::live::{Cmd, Control, Shared};
use crate::throttle::{Locked, Policy, Throttle};
use crate::users::{Role, User, Users};
use axum::body::Bytes;
use axum::extract::{ConnectInfo, DefaultBodyLimit, Path, Query, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde_json::{json, Value};
use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Every route: method and path, as the router serves them and the OpenAPI file documents
/// them.
pub const ROUTES: &[(&str, &str)] = &[
    ("GET", "/"),
    ("GET", "/console.js"),
    ("GET", "/console.css"),
    ("GET", "/api/openapi.json"),
    ("POST", "/api/login"),
    ("POST", "/api/logout"),
    ("GET", "/api/session"),
    ("GET", "/api/state"),
    ("GET", "/api/net"),
    ("GET", "/api/places/{place}"),
    ("GET", "/api/transitions/{name}"),
    ("GET", "/api/tokens/{id}/evidence"),
    ("GET", "/api/queue"),
    ("POST", "/api/queue/{id}/decision"),
    ("GET", "/api/missions"),
    ("GET", "/api/events"),
    ("GET", "/api/map"),
    ("GET", "/api/tracks"),
    ("GET", "/api/alerts"),
    ("POST", "/api/control"),
    ("POST", "/api/net/check"),
    ("POST", "/api/net/change"),
    ("GET", "/api/net/changes"),
    ("GET", "/api/replay"),
    ("GET", "/api/stream"),
];

/// Logins hashing or waiting to: beyond, a login is refused as busy rather than queued.
const LOGINS_WAITING_MAX: usize = 8;
/// The most a list of events may weigh in one answer.
const EVENTS_BYTES_MAX: usize = 700 * 1024;

pub const OPENAPI: &str = include_str!("../openapi.json");
const INDEX: &str = include_str!("../assets/index.html");
const JS: &str = include_str!("../assets/console.js");
const CSS: &str = include_str!("../assets/console.css");
const BODY_MAX: usize = 16 * 1024;
const SESSION_TTL: Duration = Duration::from_secs(8 * 3600);

#[derive(Clone, Debug)]
struct Session {
    user: String,
    role: Role,
    csrf: String,
    expires: Instant,
}

pub struct App {
    pub shared: Arc<Shared>,
    pub users: Arc<Users>,
    sessions: Mutex<HashMap<String, Session>>,
    secure_cookies: bool,
    throttle: Mutex<Throttle>,
    devices: Mutex<HashMap<String, Device>>,
    /// One password hash at a time, on a blocking thread: argon2 is meant to be slow, and on
    /// the async workers six guessing loops slowed every other request to hundreds of ms.
    hashing: tokio::sync::Semaphore,
    logins_waiting: AtomicUsize,
    pub counters: Arc<crate::http::Counters>,
}

impl std::fmt::Debug for App {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("App")
    }
}

struct Fail(StatusCode, String);

impl IntoResponse for Fail {
    fn into_response(self) -> Response {
        (self.0, Json(json!({"error": self.1}))).into_response()
    }
}

fn fail(code: u16, why: impl Into<String>) -> Fail {
    Fail(
        StatusCode::from_u16(code).unwrap_or(StatusCode::BAD_REQUEST),
        why.into(),
    )
}

fn random_hex() -> Result<String, Fail> {
    let mut b = [0u8; 32];
    getrandom::getrandom(&mut b).map_err(|_| fail(500, "no randomness"))?;
    Ok(hex::encode(b))
}

/// Every value of the cookies named `name`, in the order sent. The header's bytes are read
/// lossily (outside review: one non-ASCII byte anywhere dropped the whole header, and with it
/// the operator's session), and every same-named cookie is kept: a browser sends cookies set
/// by other servers on 127.0.0.1 (any port) too, a longer path first, so a planted
/// `gs_session` may come before the real one.
fn cookies_named(headers: &HeaderMap, name: &str) -> Vec<String> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .map(|v| String::from_utf8_lossy(v.as_bytes()).into_owned())
        .flat_map(|text| {
            cookie::Cookie::split_parse(text)
                .filter_map(Result::ok)
                .filter(|c| c.name() == name)
                .map(|c| c.value().to_string())
                .collect::<Vec<_>>()
        })
        .collect()
}

/// A `Set-Cookie` value: HttpOnly, SameSite=Strict, scoped to `path`, for `ttl`, and Secure
/// when the console is told so.
fn set_cookie(
    name: &'static str,
    value: String,
    path: &'static str,
    ttl: std::time::Duration,
    secure: bool,
) -> Result<HeaderValue, Fail> {
    let max_age = cookie::time::Duration::seconds(i64::try_from(ttl.as_secs()).unwrap_or(i64::MAX));
    let c = cookie::Cookie::build((name, value))
        .http_only(true)
        .same_site(cookie::SameSite::Strict)
        .path(path)
        .max_age(max_age)
        .secure(secure)
        .build();
    HeaderValue::from_str(&c.to_string()).map_err(|_| fail(500, "cookie"))
}

/// A browser an account has logged in from before (OWASP's "device cookie"): its log-ins
/// for that account pass the lockouts, which otherwise a process on this machine could use
/// to shut the real operator out (every local client shares 127.0.0.1). Five wrong
/// passwords from it and it is forgotten.
#[derive(Clone, Debug)]
struct Device {
    account: String,
    failures: u32,
}

const DEVICES_MAX: usize = 10_000;
const DEVICE_FAILURES_MAX: u32 = 5;
const DEVICE_TTL: Duration = Duration::from_secs(30 * 24 * 3600);
/// Sessions one account may hold at once; a new log-in beyond ends the oldest.
const SESSIONS_PER_USER_MAX: usize = 16;

impl App {
    pub fn new(shared: Arc<Shared>, users: Users, secure_cookies: bool, logins: Policy) -> App {
        App {
            shared,
            users: Arc::new(users),
            sessions: Mutex::new(HashMap::new()),
            secure_cookies,
            throttle: Mutex::new(Throttle::new(logins)),
            devices: Mutex::new(HashMap::new()),
            hashing: tokio::sync::Semaphore::new(1),
            logins_waiting: AtomicUsize::new(0),
            counters: Arc::default(),
        }
    }

    /// What every act of an operator needs (a decision, a control of the node): a mutating
    /// request's session and CSRF token, the operator role, and a live console (a replay
    /// changes nothing). The one path every such route goes through.
    fn operator_act(&self, headers: &HeaderMap, what: &str) -> Result<Session, Fail> {
        self.act_as(headers, Role::Operator, what)
    }

    /// [`App::operator_act`] for `role`: a mutating request by a user of that role, on a live
    /// console. An engineer changes nets and decides nothing; an operator the reverse.
    fn act_as(&self, headers: &HeaderMap, role: Role, what: &str) -> Result<Session, Fail> {
        let s = self.mutating(headers)?;
        if s.role != role {
            let (is, only) = (role_name(s.role), role_name(role));
            return Err(fail(
                403,
                format!("{} is {is}: only {only}s {what}", s.user),
            ));
        }
        if self.shared.replay.is_some() {
            return Err(fail(
                403,
                "a replay is read-only: nothing is decided or controlled here",
            ));
        }
        Ok(s)
    }

    /// Checks a password off the async workers, one at a time, unless the account or the
    /// address is locked (then nothing is hashed) or too many are waiting.
    async fn check_password(
        &self,
        user: &str,
        password: &str,
        from: std::net::IpAddr,
        device: Option<&str>,
    ) -> Result<User, Fail> {
        let now = Instant::now();
        let locked = |l: Locked| {
            let secs = l.retry_after().as_secs().max(1);
            let who = match l {
                Locked::Account { .. } => "this account",
                Locked::Address { .. } => "this address",
            };
            fail(
                429,
                format!("too many wrong passwords for {who}: try again in {secs} s"),
            )
        };
        let trusted = device.is_some_and(|d| {
            self.devices
                .lock()
                .is_ok_and(|ds| ds.get(d).is_some_and(|x| x.account == user))
        });
        if !trusted {
            self.throttle
                .lock()
                .map_err(|_| fail(500, "throttle"))?
                .attempt(user, from, now)
                .map_err(locked)?;
        }
        if self.logins_waiting.fetch_add(1, Ordering::SeqCst) >= LOGINS_WAITING_MAX {
            self.logins_waiting.fetch_sub(1, Ordering::SeqCst);
            if !trusted {
                self.throttle
                    .lock()
                    .map_err(|_| fail(500, "throttle"))?
                    .refund(user, from);
            }
            return Err(fail(503, "too many log-ins at once: try again"));
        }
        let result = async {
            let _permit = self
                .hashing
                .acquire()
                .await
                .map_err(|_| fail(500, "hashing"))?;
            let (users, u, p) = (self.users.clone(), user.to_string(), password.to_string());
            tokio::task::spawn_blocking(move || users.check(&u, &p).cloned())
                .await
                .map_err(|_| fail(500, "hashing"))
        }
        .await;
        self.logins_waiting.fetch_sub(1, Ordering::SeqCst);
        match (result?, trusted) {
            (Some(u), false) => {
                self.throttle
                    .lock()
                    .map_err(|_| fail(500, "throttle"))?
                    .succeeded(user, from);
                Ok(u)
            }
            (Some(u), true) => Ok(u),
            (None, trusted) => {
                if let (true, Some(d)) = (trusted, device) {
                    let mut ds = self.devices.lock().map_err(|_| fail(500, "devices"))?;
                    let gone = ds.get_mut(d).is_some_and(|x| {
                        x.failures += 1;
                        x.failures >= DEVICE_FAILURES_MAX
                    });
                    if gone {
                        ds.remove(d);
                    }
                }
                Err(fail(401, "wrong user name or password"))
            }
        }
    }

    /// A device cookie for `user`'s browser, remembered (see [`Device`]).
    fn remember_device(&self, user: &str) -> Result<String, Fail> {
        let id = random_hex()?;
        let mut ds = self.devices.lock().map_err(|_| fail(500, "devices"))?;
        if ds.len() >= DEVICES_MAX {
            if let Some(k) = ds.keys().next().cloned() {
                ds.remove(&k);
            }
        }
        ds.insert(
            id.clone(),
            Device {
                account: user.to_string(),
                failures: 0,
            },
        );
        Ok(id)
    }

    fn session(&self, headers: &HeaderMap) -> Result<Session, Fail> {
        self.session_with_id(headers).map(|(_, s)| s)
    }

    /// The live session a `gs_session` cookie of the request names (the first that does), and
    /// its id.
    fn session_with_id(&self, headers: &HeaderMap) -> Result<(String, Session), Fail> {
        let ids = cookies_named(headers, "gs_session");
        if ids.is_empty() {
            return Err(fail(401, "log in first"));
        }
        let mut s = self.sessions.lock().map_err(|_| fail(500, "sessions"))?;
        s.retain(|_, v| v.expires > Instant::now());
        ids.into_iter()
            .find_map(|id| s.get(&id).cloned().map(|v| (id, v)))
            .ok_or_else(|| fail(401, "session expired or unknown: log in again"))
    }

    /// A session, plus what every mutating request needs.
    fn mutating(&self, headers: &HeaderMap) -> Result<Session, Fail> {
        let s = self.session(headers)?;
        same_origin(headers)?;
        let token = headers.get("x-csrf-token").and_then(|v| v.to_str().ok());
        if token != Some(s.csrf.as_str()) {
            return Err(fail(403, "missing or wrong X-CSRF-Token"));
        }
        Ok(s)
    }
}

/// A request a browser sends with an `Origin` must come from this server's own page (the
/// `Host` itself is checked by `http::guard`); an `Origin` that is not even text is refused.
fn same_origin(headers: &HeaderMap) -> Result<(), Fail> {
    let Some(origin) = headers.get(header::ORIGIN) else {
        return Ok(());
    };
    let origin = origin
        .to_str()
        .map_err(|_| fail(403, "an Origin that is not text: refused"))?;
    let host = headers
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
        .unwrap_or("");
    if origin != format!("http://{host}") && origin != format!("https://{host}") {
        return Err(fail(403, "cross-origin request refused"));
    }
    Ok(())
}

/// The reason an act states, trimmed: 1 to [`REASON_CHARS_MAX`] characters, or `what` is
/// refused for the want of one.
fn reason_of(given: Option<&str>, what: &str) -> Result<String, Fail> {
    let reason = given.unwrap_or("").trim().to_string();
    if reason.is_empty() || reason.chars().count() > REASON_CHARS_MAX {
        return Err(fail(
            400,
            format!("{what} needs a \"reason\" (1 to {REASON_CHARS_MAX} characters)"),
        ));
    }
    Ok(reason)
}

/// The longest reason a decision or a change of the net may give.
const REASON_CHARS_MAX: usize = 500;

fn role_name(r: Role) -> &'static str {
    match r {
        Role::Operator => "an operator",
        Role::Viewer => "a viewer",
        Role::Engineer => "an engineer",
    }
}

/// A net edit's request body: the edit and, to apply it, why. Read strictly (no member
/// unknown, none twice), as the node reads the signed request it becomes.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct EditBody {
    edit: netspec::edit::TransitionEdit,
    #[serde(default)]
    reason: Option<String>,
}

fn edit_body(body: &Bytes) -> Result<EditBody, Fail> {
    serde_json::from_slice(body).map_err(|e| fail(400, format!("not an edit of a transition: {e}")))
}

async fn net_check(
    State(app): AppState,
    headers: HeaderMap,
    body: Bytes,
) -> Result<Json<Value>, Fail> {
    // Checking changes nothing, but it runs the verifier: only for a signed-in user, with
    // the CSRF token of a mutating request.
    app.mutating(&headers)?;
    let EditBody { edit, reason } = edit_body(&body)?;
    if reason.is_some() {
        return Err(fail(400, "a check signs nothing: it takes no \"reason\""));
    }
    Ok(Json(
        ask(&app, |reply| Cmd::NetCheck { edit, reply }).await?,
    ))
}

async fn net_change(
    State(app): AppState,
    headers: HeaderMap,
    body: Bytes,
) -> Result<Json<Value>, Fail> {
    let s = app.act_as(&headers, Role::Engineer, "change the net")?;
    let EditBody { edit, reason } = edit_body(&body)?;
    let reason = reason_of(reason.as_deref(), "a change")?;
    let user = s.user.clone();
    Ok(Json(
        ask(&app, |reply| Cmd::NetChange {
            edit,
            reason,
            user,
            reply,
        })
        .await?,
    ))
}

async fn net_changes(State(app): AppState, headers: HeaderMap) -> Result<Json<Value>, Fail> {
    app.session(&headers)?;
    Ok(Json(ask(&app, |reply| Cmd::NetChanges { reply }).await?))
}

fn body_json(body: &Bytes) -> Result<Value, Fail> {
    let v: Value =
        serde_json::from_slice(body).map_err(|e| fail(400, format!("body is not JSON: {e}")))?;
    if !v.is_object() {
        return Err(fail(400, "body must be a JSON object"));
    }
    Ok(v)
}

type AppState = State<Arc<App>>;

async fn index() -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "text/html; charset=utf-8")], INDEX)
}
async fn script() -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "text/javascript; charset=utf-8")],
        JS,
    )
}
async fn style() -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "text/css; charset=utf-8")], CSS)
}
async fn openapi() -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "application/json")], OPENAPI)
}

async fn login(
    State(app): AppState,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    headers: HeaderMap,
    body: Bytes,
) -> Result<Response, Fail> {
    let v = body_json(&body)?;
    let (Some(user), Some(password)) = (v["user"].as_str(), v["password"].as_str()) else {
        return Err(fail(400, "needs \"user\" and \"password\" strings"));
    };
    same_origin(&headers)?;
    if user.len() > 64 || password.len() > 1024 {
        return Err(fail(400, "user name or password too long"));
    }
    // The first device cookie this console remembered (others on 127.0.0.1 may be planted).
    let device = cookies_named(&headers, "gs_device")
        .into_iter()
        .find(|d| app.devices.lock().is_ok_and(|ds| ds.get(d).is_some()));
    let u = app
        .check_password(user, password, peer.ip(), device.as_deref())
        .await?;
    let (id, csrf) = (random_hex()?, random_hex()?);
    let s = Session {
        user: u.name.clone(),
        role: u.role,
        csrf: csrf.clone(),
        expires: Instant::now() + SESSION_TTL,
    };
    {
        let mut all = app.sessions.lock().map_err(|_| fail(500, "sessions"))?;
        let mut mine: Vec<(Instant, String)> = all
            .iter()
            .filter(|(_, v)| v.user == s.user)
            .map(|(k, v)| (v.expires, k.clone()))
            .collect();
        mine.sort();
        for (_, k) in mine
            .iter()
            .take((mine.len() + 1).saturating_sub(SESSIONS_PER_USER_MAX))
        {
            all.remove(k);
        }
        all.insert(id.clone(), s);
    }
    let c = set_cookie("gs_session", id, "/", SESSION_TTL, app.secure_cookies)?;
    let mut r = Json(json!({"user": u.name, "role": u.role, "csrf": csrf})).into_response();
    r.headers_mut().insert(header::SET_COOKIE, c);
    let known = device.is_some_and(|d| {
        app.devices
            .lock()
            .is_ok_and(|ds| ds.get(&d).is_some_and(|x| x.account == u.name))
    });
    if !known {
        let device = app.remember_device(&u.name)?;
        let d = set_cookie(
            "gs_device",
            device,
            "/api/login",
            DEVICE_TTL,
            app.secure_cookies,
        )?;
        r.headers_mut().append(header::SET_COOKIE, d);
    }
    Ok(r)
}

async fn logout(State(app): AppState, headers: HeaderMap) -> Result<Response, Fail> {
    app.mutating(&headers)?;
    let (id, _) = app.session_with_id(&headers)?;
    app.sessions
        .lock()
        .map_err(|_| fail(500, "sessions"))?
        .remove(&id);
    let mut r = StatusCode::NO_CONTENT.into_response();
    r.headers_mut().insert(
        header::SET_COOKIE,
        HeaderValue::from_static("gs_session=; HttpOnly; SameSite=Strict; Path=/; Max-Age=0"),
    );
    Ok(r)
}

async fn session(State(app): AppState, headers: HeaderMap) -> Result<Json<Value>, Fail> {
    let s = app.session(&headers)?;
    Ok(Json(
        json!({"user": s.user, "role": s.role, "csrf": s.csrf}),
    ))
}

fn read<T>(app: &App, f: impl FnOnce(&crate::live::Snapshot) -> T) -> Result<T, Fail> {
    let s = app
        .shared
        .snapshot
        .read()
        .map_err(|_| fail(500, "snapshot"))?;
    Ok(f(&s))
}

async fn state(State(app): AppState, headers: HeaderMap) -> Result<Json<Value>, Fail> {
    app.session(&headers)?;
    Ok(Json(read(&app, |s| s.state.clone())?))
}

async fn net(State(app): AppState, headers: HeaderMap) -> Result<Json<Value>, Fail> {
    app.session(&headers)?;
    Ok(Json(read(&app, |s| s.net.clone())?))
}

#[derive(serde::Deserialize)]
struct Page {
    offset: Option<usize>,
    limit: Option<usize>,
}

async fn place(
    State(app): AppState,
    headers: HeaderMap,
    Path(name): Path<String>,
    Query(p): Query<Page>,
) -> Result<Json<Value>, Fail> {
    app.session(&headers)?;
    let (offset, limit) = (p.offset.unwrap_or(0), p.limit.unwrap_or(100));
    Ok(Json(
        ask(&app, |reply| Cmd::Place {
            name,
            offset,
            limit,
            reply,
        })
        .await?,
    ))
}

async fn transition(
    State(app): AppState,
    headers: HeaderMap,
    Path(name): Path<String>,
) -> Result<Json<Value>, Fail> {
    app.session(&headers)?;
    Ok(Json(
        ask(&app, |reply| Cmd::Transition { name, reply }).await?,
    ))
}

async fn ask(
    app: &App,
    cmd: impl FnOnce(tokio::sync::oneshot::Sender<Result<Value, (u16, String)>>) -> Cmd,
) -> Result<Value, Fail> {
    let (tx, rx) = tokio::sync::oneshot::channel();
    app.shared
        .cmds
        .lock()
        .map_err(|_| fail(500, "node"))?
        .try_send(cmd(tx))
        .map_err(|e| match e {
            std::sync::mpsc::TrySendError::Full(_) => fail(503, "the node is busy: try again"),
            std::sync::mpsc::TrySendError::Disconnected(_) => fail(503, "the node has stopped"),
        })?;
    // Within the request's own deadline (the transport's, answered 408 as a request that
    // did not arrive): a node that cannot answer now (waiting on its store, say) is said so.
    match tokio::time::timeout(NODE_ANSWER_MAX, rx).await {
        Err(_) => Err(fail(503, "the node did not answer in time: try again")),
        Ok(r) => r
            .map_err(|_| fail(503, "the node has stopped"))?
            .map_err(|(c, w)| fail(c, w)),
    }
}

/// How long a request waits for the node thread's answer; shorter than the transport's
/// whole-request deadline (`http::Limits::header_read`, 10 s by default).
pub const NODE_ANSWER_MAX: std::time::Duration = std::time::Duration::from_secs(5);

async fn evidence(
    State(app): AppState,
    headers: HeaderMap,
    Path(id): Path<String>,
) -> Result<Json<Value>, Fail> {
    app.session(&headers)?;
    let token: u64 = id
        .trim_start_matches('#')
        .parse()
        .map_err(|_| fail(400, format!("`{id}` is not a token id")))?;
    Ok(Json(
        ask(&app, |reply| Cmd::Evidence { token, reply }).await?,
    ))
}

async fn queue(State(app): AppState, headers: HeaderMap) -> Result<Json<Value>, Fail> {
    app.session(&headers)?;
    Ok(Json(read(&app, |s| s.queue.clone())?))
}

async fn decide(
    State(app): AppState,
    headers: HeaderMap,
    Path(id): Path<String>,
    body: Bytes,
) -> Result<Json<Value>, Fail> {
    let s = app.operator_act(&headers, "authorise")?;
    let threat: u64 = id
        .parse()
        .map_err(|_| fail(400, format!("`{id}` is not a token id")))?;
    let v = body_json(&body)?;
    let approve = match v["decision"].as_str() {
        Some("approve") => true,
        Some("deny") => false,
        _ => return Err(fail(400, "\"decision\" must be \"approve\" or \"deny\"")),
    };
    let reason = reason_of(v["reason"].as_str(), "a decision")?;
    let user = s.user.clone();
    Ok(Json(
        ask(&app, |reply| Cmd::Decide {
            threat,
            approve,
            reason,
            user,
            reply,
        })
        .await?,
    ))
}

async fn missions(State(app): AppState, headers: HeaderMap) -> Result<Json<Value>, Fail> {
    app.session(&headers)?;
    Ok(Json(read(&app, |s| s.missions.clone())?))
}

#[derive(serde::Deserialize)]
struct EventQuery {
    /// Text anywhere in the event (ASCII case ignored).
    q: Option<String>,
    /// One kind (`fired`, `expired`, ...); empty or absent: every kind.
    kind: Option<String>,
    /// Events that name this token (entered, bound, produced, expired, dropped).
    token: Option<u64>,
    /// Events that name this mission id (exactly, not as a prefix).
    mission: Option<String>,
    /// Engine time range, seconds.
    from: Option<f64>,
    to: Option<f64>,
    /// Only events before this sequence number (the next page back).
    before: Option<u64>,
    limit: Option<usize>,
}

fn contains_ignore_case(hay: &str, needle: &str) -> bool {
    let (h, n) = (hay.as_bytes(), needle.as_bytes());
    n.is_empty() || h.windows(n.len()).any(|w| w.eq_ignore_ascii_case(n))
}

async fn events(
    State(app): AppState,
    headers: HeaderMap,
    Query(q): Query<EventQuery>,
) -> Result<Json<Value>, Fail> {
    app.session(&headers)?;
    let limit = q.limit.unwrap_or(200).min(500);
    let needle = q.q.unwrap_or_default();
    let kind = q.kind.filter(|k| !k.is_empty());
    let mission = q
        .mission
        .filter(|m| !m.is_empty())
        .map(|m| serde_json::to_string(&m).unwrap_or_default());
    let rows = app.shared.events.read().map_err(|_| fail(500, "events"))?;
    let matching = rows.iter().rev().filter(|r| {
        q.before.is_none_or(|b| r.seq < b)
            && kind.as_deref().is_none_or(|k| r.kind == k)
            && q.token.is_none_or(|t| r.tokens.contains(&t))
            && q.from.is_none_or(|f| r.t >= f)
            && q.to.is_none_or(|t| r.t <= t)
            && mission.as_deref().is_none_or(|m| r.json.contains(m))
            && contains_ignore_case(&r.json, &needle)
    });
    let (mut out, mut bytes, mut total) = (Vec::new(), 0, 0usize);
    for r in matching {
        total += 1;
        if out.len() < limit && bytes + r.json.len() <= EVENTS_BYTES_MAX {
            bytes += r.json.len();
            out.push(serde_json::from_str::<Value>(&r.json).unwrap_or(Value::Null));
        }
    }
    drop(rows);
    let next = out
        .last()
        .and_then(|e| e["seq"].as_u64())
        .filter(|_| total > out.len());
    let (decisions, alerts) = read(&app, |s| (s.decisions.clone(), s.alerts.clone()))?;
    Ok(Json(json!({
        "total": total, "events": out, "before": next,
        "decisions": decisions, "safety": alerts,
    })))
}

async fn map(State(app): AppState, headers: HeaderMap) -> Result<Json<Value>, Fail> {
    app.session(&headers)?;
    Ok(Json(read(&app, |s| {
        let mut m = s.map.clone();
        m["tracks"] = s.tracks.clone();
        m
    })?))
}

async fn tracks(State(app): AppState, headers: HeaderMap) -> Result<Json<Value>, Fail> {
    app.session(&headers)?;
    Ok(Json(read(
        &app,
        |s| json!({"total": s.map["tracks_total"], "tracks": s.tracks}),
    )?))
}

async fn alerts(State(app): AppState, headers: HeaderMap) -> Result<Json<Value>, Fail> {
    app.session(&headers)?;
    Ok(Json(read(&app, |s| json!(s.alerts))?))
}

#[derive(serde::Deserialize)]
struct At {
    t: Option<f64>,
}

async fn replay_at(
    State(app): AppState,
    headers: HeaderMap,
    Query(at): Query<At>,
) -> Result<Json<Value>, Fail> {
    app.session(&headers)?;
    let r = app
        .shared
        .replay
        .as_ref()
        .ok_or_else(|| {
            fail(
                404,
                "this console is live, not a replay (gswarm serve --replay DB)",
            )
        })?
        .clone();
    let t = at.t.unwrap_or(r.end);
    if !t.is_finite() {
        return Err(fail(400, "`t` must be a number of seconds"));
    }
    // Reading a long record takes a while: off the async workers.
    tokio::task::spawn_blocking(move || Json(r.at(t)))
        .await
        .map_err(|_| fail(500, "replay"))
}

async fn control(
    State(app): AppState,
    headers: HeaderMap,
    body: Bytes,
) -> Result<Json<Value>, Fail> {
    app.operator_act(&headers, "control the node")?;
    let control = match body_json(&body)?["action"].as_str() {
        Some("pause") => Control::Pause,
        Some("step") => Control::Step,
        Some("resume") => Control::Resume,
        _ => {
            return Err(fail(
                400,
                "\"action\" must be \"pause\", \"step\" or \"resume\"",
            ))
        }
    };
    Ok(Json(
        ask(&app, |reply| Cmd::Control { control, reply }).await?,
    ))
}

async fn stream(State(app): AppState, headers: HeaderMap) -> Result<Response, Fail> {
    app.session(&headers)?;
    let rx = app.shared.changed.subscribe();
    let first = read(&app, |s| s.version)?;
    let s = futures_util::stream::unfold((rx, Some(first)), |(mut rx, first)| async move {
        if let Some(v) = first {
            return Some((
                Ok::<_, std::convert::Infallible>(
                    Event::default().event("change").data(v.to_string()),
                ),
                (rx, None),
            ));
        }
        loop {
            match rx.recv().await {
                Ok(v) => {
                    return Some((
                        Ok(Event::default().event("change").data(v.to_string())),
                        (rx, None),
                    ))
                }
                Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => continue,
                Err(tokio::sync::broadcast::error::RecvError::Closed) => return None,
            }
        }
    });
    Ok(Sse::new(s).keep_alive(KeepAlive::default()).into_response())
}

async fn not_found() -> Fail {
    fail(404, "no such route")
}

pub fn router(app: Arc<App>) -> Router {
    Router::new()
        .route("/", get(index))
        .route("/console.js", get(script))
        .route("/console.css", get(style))
        .route("/api/openapi.json", get(openapi))
        .route("/api/login", post(login))
        .route("/api/logout", post(logout))
        .route("/api/session", get(session))
        .route("/api/state", get(state))
        .route("/api/net", get(net))
        .route("/api/places/{place}", get(place))
        .route("/api/transitions/{name}", get(transition))
        .route("/api/tokens/{id}/evidence", get(evidence))
        .route("/api/queue", get(queue))
        .route("/api/queue/{id}/decision", post(decide))
        .route("/api/missions", get(missions))
        .route("/api/events", get(events))
        .route("/api/map", get(map))
        .route("/api/tracks", get(tracks))
        .route("/api/alerts", get(alerts))
        .route("/api/control", post(control))
        .route("/api/net/check", post(net_check))
        .route("/api/net/change", post(net_change))
        .route("/api/net/changes", get(net_changes))
        .route("/api/replay", get(replay_at))
        .route("/api/stream", get(stream))
        .fallback(not_found)
        .layer(DefaultBodyLimit::max(BODY_MAX))
        .with_state(app)
}
