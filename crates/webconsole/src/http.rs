//! The connection side of the console: how sockets are accepted, bounded and timed out, which
//! `Host` a request may name, and the headers every answer carries.
//!
//! Why not `axum::serve`: it has no header-read timeout and no connection cap, so a few
//! thousand sockets that send half a request each hold the server (issue 19: 20,000 such
//! sockets made an operator's requests time out). Here each connection is served by hyper's
//! HTTP/1 connection with a header-read timeout, which also ends a keep-alive connection left
//! idle; at most [`Limits::connections`] are open at once, and one over the cap is closed at
//! once rather than left in the kernel's backlog, where it would delay everybody behind it.
//!
//! This module owns only the transport; it must not look at sessions or bodies (`api` does).

use axum::extract::ConnectInfo;
use axum::http::{header, HeaderValue, Request, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tower::ServiceExt;

/// What one console accepts.
#[derive(Clone, Debug)]
pub struct Limits {
    /// Connections open at once; one more is closed as soon as it is accepted.
    pub connections: usize,
    /// A request's headers must arrive within this, and a keep-alive connection is closed
    /// after this long without a new request.
    pub header_read: Duration,
    /// The `Host` names a request may carry besides the address bound (e.g. a name the
    /// console is reached by through a tunnel).
    pub hosts: Vec<String>,
}

impl Default for Limits {
    fn default() -> Limits {
        Limits {
            connections: 4096,
            header_read: Duration::from_secs(10),
            hosts: Vec::new(),
        }
    }
}

/// Counts what the transport refused, for the console's own state and the tests.
#[derive(Debug, Default)]
pub struct Counters {
    pub open: AtomicUsize,
    /// Connections closed at the cap because they had not sent a request head, to make
    /// room for a new one.
    pub shed: AtomicUsize,
    pub refused_over_cap: AtomicUsize,
}

/// The `Host` values this console answers to: its bound address, and `localhost` with its
/// port when bound to loopback, plus what [`Limits::hosts`] adds.
pub fn allowed_hosts(bound: SocketAddr, extra: &[String]) -> Vec<String> {
    let mut h = vec![bound.to_string()];
    if bound.ip().is_loopback() {
        h.push(format!("localhost:{}", bound.port()));
    }
    h.extend(extra.iter().cloned());
    h
}

const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'";

/// Refuses a request whose `Host` is not this console's (DNS rebinding: a page elsewhere
/// whose name resolves to 127.0.0.1 would otherwise be same-origin with it), and adds the
/// security headers to every answer.
pub async fn guard(
    hosts: Arc<Vec<String>>,
    req: Request<axum::body::Body>,
    next: Next,
) -> Response {
    let host = req
        .headers()
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
        .unwrap_or("");
    let mut r = if hosts.iter().any(|h| h.eq_ignore_ascii_case(host)) {
        json_errors(next.run(req).await).await
    } else {
        (
            StatusCode::MISDIRECTED_REQUEST,
            axum::Json(serde_json::json!({
                "error": format!("Host `{host}` is not this console's")
            })),
        )
            .into_response()
    };
    secure(&mut r);
    r
}

/// The security headers every answer carries.
fn secure(r: &mut Response) {
    let h = r.headers_mut();
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
}

/// An error answered in plain text by the framework (a query string that does not parse, a
/// body over the limit, a method the route does not take) becomes the JSON error every
/// other refusal is.
async fn json_errors(r: Response) -> Response {
    let is_json = r
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|c| c.as_bytes().starts_with(b"application/json"));
    if r.status().as_u16() < 400 || is_json {
        return r;
    }
    let status = r.status();
    let text = axum::body::to_bytes(r.into_body(), 4096)
        .await
        .map(|b| String::from_utf8_lossy(&b).into_owned())
        .unwrap_or_default();
    let why = if text.trim().is_empty() {
        status.canonical_reason().unwrap_or("refused").to_string()
    } else {
        text
    };
    (status, axum::Json(serde_json::json!({ "error": why }))).into_response()
}

/// The connections open now, oldest first: each with whether it has sent a whole request
/// head yet, and how to end it.
#[derive(Default)]
struct Open {
    next: u64,
    conns: std::collections::BTreeMap<u64, (Arc<AtomicBool>, tokio::task::AbortHandle)>,
}

/// Serves `app` on `listener` until the listener fails for good.
///
/// At the cap, a new connection does not wait and is not refused while some open one has
/// never sent a request head: the oldest such one is closed for it. Sockets that only hold
/// a slot (half a request, then nothing) are the cheapest attack there is; shedding them
/// first keeps a slot for an operator whose browser sends its request at once (issue 19's
/// outsider locked the operator out by reconnecting as fast as the cap refused them).
pub async fn serve(
    listener: tokio::net::TcpListener,
    app: Router,
    limits: Limits,
    counters: Arc<Counters>,
) -> std::io::Result<()> {
    let open = Arc::new(std::sync::Mutex::new(Open::default()));
    loop {
        let (stream, peer) = match listener.accept().await {
            Ok(x) => x,
            // Out of descriptors or a connection reset before it was taken: the listener
            // itself is fine; wait a little rather than spin.
            Err(e) if is_transient(&e) => {
                tokio::time::sleep(Duration::from_millis(20)).await;
                continue;
            }
            Err(e) => return Err(e),
        };
        let mut o = open
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if o.conns.len() >= limits.connections {
            let idle = o
                .conns
                .iter()
                .find(|(_, (served, _))| !served.load(Ordering::Relaxed))
                .map(|(k, _)| *k);
            match idle.and_then(|k| o.conns.remove(&k)) {
                Some((_, handle)) => {
                    handle.abort();
                    counters.open.fetch_sub(1, Ordering::Relaxed);
                    counters.shed.fetch_add(1, Ordering::Relaxed);
                }
                None => {
                    counters.refused_over_cap.fetch_add(1, Ordering::Relaxed);
                    drop(stream);
                    continue;
                }
            }
        }
        counters.open.fetch_add(1, Ordering::Relaxed);
        let _ = stream.set_nodelay(true);
        let served = Arc::new(AtomicBool::new(false));
        let (app, header_read, flag) = (app.clone(), limits.header_read, served.clone());
        let (id, registry, counters_done) = (o.next, open.clone(), counters.clone());
        o.next += 1;
        let task = tokio::spawn(async move {
            let svc = hyper::service::service_fn(move |mut req: Request<hyper::body::Incoming>| {
                flag.store(true, Ordering::Relaxed);
                req.extensions_mut().insert(ConnectInfo(peer));
                let app = app.clone();
                async move {
                    // A whole request, body included, within the deadline: a body that
                    // stalls holds nothing longer than a header that does. (A streamed
                    // answer, the SSE stream, is under way before its handler returns.)
                    match tokio::time::timeout(header_read, app.oneshot(req)).await {
                        Ok(r) => r,
                        Err(_) => Ok(timed_out()),
                    }
                }
            });
            let conn = hyper::server::conn::http1::Builder::new()
                .timer(TokioTimer::new())
                .header_read_timeout(header_read)
                .max_buf_size(64 * 1024)
                .serve_connection(TokioIo::new(stream), svc);
            let _ = conn.await;
            let mut o = registry
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            if o.conns.remove(&id).is_some() {
                counters_done.open.fetch_sub(1, Ordering::Relaxed);
            }
        });
        o.conns.insert(id, (served, task.abort_handle()));
    }
}

fn timed_out() -> Response {
    let mut r = (
        StatusCode::REQUEST_TIMEOUT,
        axum::Json(serde_json::json!({"error": "the request did not arrive in time"})),
    )
        .into_response();
    secure(&mut r);
    r.headers_mut()
        .insert(header::CONNECTION, HeaderValue::from_static("close"));
    r
}

fn is_transient(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::*;
    matches!(
        e.kind(),
        ConnectionAborted | ConnectionReset | Interrupted | WouldBlock
    ) || matches!(e.raw_os_error(), Some(23 | 24)) // ENFILE, EMFILE
}
