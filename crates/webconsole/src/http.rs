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
use std::sync::atomic::{AtomicUsize, Ordering};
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
        next.run(req).await
    } else {
        (
            StatusCode::MISDIRECTED_REQUEST,
            axum::Json(serde_json::json!({
                "error": format!("Host `{host}` is not this console's")
            })),
        )
            .into_response()
    };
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
    r
}

/// Serves `app` on `listener` until the listener fails for good.
pub async fn serve(
    listener: tokio::net::TcpListener,
    app: Router,
    limits: Limits,
    counters: Arc<Counters>,
) -> std::io::Result<()> {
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
        if counters.open.load(Ordering::Relaxed) >= limits.connections {
            counters.refused_over_cap.fetch_add(1, Ordering::Relaxed);
            drop(stream);
            continue;
        }
        counters.open.fetch_add(1, Ordering::Relaxed);
        let _ = stream.set_nodelay(true);
        let app = app.clone();
        let counters = counters.clone();
        let header_read = limits.header_read;
        tokio::spawn(async move {
            let svc = hyper::service::service_fn(move |mut req: Request<hyper::body::Incoming>| {
                req.extensions_mut().insert(ConnectInfo(peer));
                app.clone().oneshot(req)
            });
            let conn = hyper::server::conn::http1::Builder::new()
                .timer(TokioTimer::new())
                .header_read_timeout(header_read)
                .max_buf_size(64 * 1024)
                .serve_connection(TokioIo::new(stream), svc);
            let _ = conn.await;
            counters.open.fetch_sub(1, Ordering::Relaxed);
        });
    }
}

fn is_transient(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::*;
    matches!(
        e.kind(),
        ConnectionAborted | ConnectionReset | Interrupted | WouldBlock
    ) || matches!(e.raw_os_error(), Some(23 | 24)) // ENFILE, EMFILE
}
