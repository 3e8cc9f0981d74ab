//! The HTTP side: the console's page, the JSON API under `/api` (documented in
//! `crates/console/openapi.json`, which a test checks against [`ROUTES`]), sessions, CSRF
//! and roles, and the live stream (server-sent events).
//!
//! Sessions: `POST /api/login` checks the password against its argon2 hash and sets an
//! `HttpOnly; Secure; SameSite=Strict` cookie holding a random 256-bit session id (the
//! server keeps the session; the cookie is only its name). Every other `/api` route needs a
//! session. Every mutating request needs, besides the session, the session's CSRF token in
//! `X-CSRF-Token` and, when the browser sends one, an `Origin` of this server. Authorising
//! needs the operator role. Bodies are JSON, at most 16 KiB; anything else is a clear 4xx
//! with a JSON `{"error": ...}` and changes nothing.

use crate::live::{Cmd, Shared};
use crate::users::{Role, Users};
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, Path, Query, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde_json::{json, Value};
use std::collections::HashMap;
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
    ("GET", "/api/stream"),
];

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
    pub users: Users,
    sessions: Mutex<HashMap<String, Session>>,
    secure_cookies: bool,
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
    Ok(b.iter().map(|x| format!("{x:02x}")).collect())
}

fn cookie(headers: &HeaderMap) -> Option<String> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .find_map(|kv| kv.trim().strip_prefix("gs_session=").map(str::to_string))
}

impl App {
    pub fn new(shared: Arc<Shared>, users: Users, secure_cookies: bool) -> App {
        App {
            shared,
            users,
            sessions: Mutex::new(HashMap::new()),
            secure_cookies,
        }
    }

    fn session(&self, headers: &HeaderMap) -> Result<Session, Fail> {
        let id = cookie(headers).ok_or_else(|| fail(401, "log in first"))?;
        let mut s = self.sessions.lock().map_err(|_| fail(500, "sessions"))?;
        s.retain(|_, v| v.expires > Instant::now());
        s.get(&id)
            .cloned()
            .ok_or_else(|| fail(401, "session expired or unknown: log in again"))
    }

    /// A session, plus what every mutating request needs.
    fn mutating(&self, headers: &HeaderMap) -> Result<Session, Fail> {
        let s = self.session(headers)?;
        if let Some(origin) = headers.get(header::ORIGIN).and_then(|o| o.to_str().ok()) {
            let host = headers
                .get(header::HOST)
                .and_then(|h| h.to_str().ok())
                .unwrap_or("");
            if origin != format!("http://{host}") && origin != format!("https://{host}") {
                return Err(fail(403, "cross-origin request refused"));
            }
        }
        let token = headers.get("x-csrf-token").and_then(|v| v.to_str().ok());
        if token != Some(s.csrf.as_str()) {
            return Err(fail(403, "missing or wrong X-CSRF-Token"));
        }
        Ok(s)
    }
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

async fn login(State(app): AppState, headers: HeaderMap, body: Bytes) -> Result<Response, Fail> {
    let v = body_json(&body)?;
    let (Some(user), Some(password)) = (v["user"].as_str(), v["password"].as_str()) else {
        return Err(fail(400, "needs \"user\" and \"password\" strings"));
    };
    if let Some(origin) = headers.get(header::ORIGIN).and_then(|o| o.to_str().ok()) {
        let host = headers
            .get(header::HOST)
            .and_then(|h| h.to_str().ok())
            .unwrap_or("");
        if origin != format!("http://{host}") {
            return Err(fail(403, "cross-origin request refused"));
        }
    }
    let Some(u) = app.users.check(user, password) else {
        return Err(fail(401, "wrong user name or password"));
    };
    let (id, csrf) = (random_hex()?, random_hex()?);
    let s = Session {
        user: u.name.clone(),
        role: u.role,
        csrf: csrf.clone(),
        expires: Instant::now() + SESSION_TTL,
    };
    app.sessions
        .lock()
        .map_err(|_| fail(500, "sessions"))?
        .insert(id.clone(), s);
    let c = format!(
        "gs_session={id}; HttpOnly; SameSite=Strict; Path=/; Max-Age={}{}",
        SESSION_TTL.as_secs(),
        if app.secure_cookies { "; Secure" } else { "" }
    );
    let mut r = Json(json!({"user": u.name, "role": u.role, "csrf": csrf})).into_response();
    r.headers_mut().insert(
        header::SET_COOKIE,
        HeaderValue::from_str(&c).map_err(|_| fail(500, "cookie"))?,
    );
    Ok(r)
}

async fn logout(State(app): AppState, headers: HeaderMap) -> Result<Response, Fail> {
    app.mutating(&headers)?;
    if let Some(id) = cookie(&headers) {
        app.sessions
            .lock()
            .map_err(|_| fail(500, "sessions"))?
            .remove(&id);
    }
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

async fn place(
    State(app): AppState,
    headers: HeaderMap,
    Path(name): Path<String>,
) -> Result<Json<Value>, Fail> {
    app.session(&headers)?;
    read(&app, |s| s.places.get(&name).cloned())?
        .map(Json)
        .ok_or_else(|| fail(404, format!("no place `{name}`")))
}

async fn transition(
    State(app): AppState,
    headers: HeaderMap,
    Path(name): Path<String>,
) -> Result<Json<Value>, Fail> {
    app.session(&headers)?;
    read(&app, |s| s.transitions.get(&name).cloned())?
        .map(Json)
        .ok_or_else(|| fail(404, format!("no transition `{name}`")))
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
        .send(cmd(tx))
        .map_err(|_| fail(503, "the node has stopped"))?;
    rx.await
        .map_err(|_| fail(503, "the node has stopped"))?
        .map_err(|(c, w)| fail(c, w))
}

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
    let s = app.mutating(&headers)?;
    if s.role != Role::Operator {
        return Err(fail(
            403,
            format!("{} is a viewer: only operators authorise", s.user),
        ));
    }
    let threat: u64 = id
        .parse()
        .map_err(|_| fail(400, format!("`{id}` is not a token id")))?;
    let v = body_json(&body)?;
    let approve = match v["decision"].as_str() {
        Some("approve") => true,
        Some("deny") => false,
        _ => return Err(fail(400, "\"decision\" must be \"approve\" or \"deny\"")),
    };
    let reason = v["reason"].as_str().unwrap_or("").trim().to_string();
    if reason.is_empty() || reason.len() > 500 {
        return Err(fail(
            400,
            "a decision needs a \"reason\" (1 to 500 characters)",
        ));
    }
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
    q: Option<String>,
    kind: Option<String>,
    limit: Option<usize>,
}

async fn events(
    State(app): AppState,
    headers: HeaderMap,
    Query(q): Query<EventQuery>,
) -> Result<Json<Value>, Fail> {
    app.session(&headers)?;
    let limit = q.limit.unwrap_or(200).min(5000);
    let needle = q.q.unwrap_or_default().to_lowercase();
    read(&app, |s| {
        let mut out: Vec<Value> = s
            .events
            .iter()
            .filter(|e| q.kind.as_deref().is_none_or(|k| e["kind"] == k))
            .filter(|e| needle.is_empty() || e.to_string().to_lowercase().contains(&needle))
            .cloned()
            .collect();
        let total = out.len();
        if out.len() > limit {
            out.drain(..out.len() - limit);
        }
        Json(
            json!({"total": total, "events": out, "decisions": s.decisions,
            "safety": s.safety}),
        )
    })
}

async fn map(State(app): AppState, headers: HeaderMap) -> Result<Json<Value>, Fail> {
    app.session(&headers)?;
    Ok(Json(read(&app, |s| s.map.clone())?))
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
        .route("/api/stream", get(stream))
        .fallback(not_found)
        .layer(DefaultBodyLimit::max(BODY_MAX))
        .with_state(app)
}
