//! The dashboard's HTTP server, on its own thread and runtime so that pages never take time
//! from the task that classifies.
//!
//! - `GET /`: the page (compiled into the binary; it needs no network).
//! - `GET /events?token=T`: server-sent events named `state`, each `{"live": .., "board": ..}`
//!   with only the parts that changed, at most one per [`UPDATE_PERIOD`] (the first has both).
//! - `GET /api/state?token=T`: the same state as one JSON object.
//! - `POST /api/label` `{"grasp_id": N, "label": "..."}` and `POST /api/forget`
//!   `{"label": "..."}`: teaching, answered as the `stork/label` and `stork/forget_class`
//!   services answer.
//!
//! On a loopback address every route answers only requests naming it by its address or
//! `localhost` in `Host` (421 `wrong_host` otherwise). Every route but the page needs the
//! access token (`Authorization: Bearer T`, or `?token=T` where a browser cannot set a header);
//! teaching also needs a same-origin request (an `Origin` equal to `http://` + `Host`) with a
//! JSON body of at most [`MAX_BODY`] bytes, and its label passes the rule the service applies
//! before it reaches the node.

mod access;

use super::{Command, Station, Watchers};
use crate::classifier::validate_label;
use access::generate_token;
pub use access::{check_token, parse_addr};
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, Query, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::Deserialize;
use std::convert::Infallible;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;
use thiserror::Error;
use tokio::sync::{mpsc, oneshot};

/// The shortest time between two updates sent to one page.
pub const UPDATE_PERIOD: Duration = Duration::from_millis(100);
/// The largest request body.
pub const MAX_BODY: usize = 64 * 1024;
/// Pages connected at once.
pub const MAX_PAGES: usize = 16;
/// How long a request waits for the node's answer.
pub const ANSWER_TIMEOUT: Duration = Duration::from_secs(10);
/// Characters a token may hold.
const TOKEN_CHARS: &str = "A-Z, a-z, 0-9, '-', '_', '.' and '~'";

const PAGE: &str = include_str!("../page.html");

/// A dashboard that cannot start.
#[derive(Debug, Error)]
pub enum DashboardError {
    /// The address cannot be listened on.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// The token given breaks the rule.
    #[error("the dashboard token must be 16 to 256 characters of {TOKEN_CHARS}, got {0}")]
    Token(String),
    /// No token could be generated.
    #[error("cannot generate a dashboard token from /dev/urandom: {0}")]
    Random(std::io::Error),
    /// The server's thread or runtime could not start.
    #[error("cannot start the dashboard's server: {0}")]
    Start(std::io::Error),
}

/// A running dashboard; dropping it stops the server.
#[derive(Debug)]
pub struct Dashboard {
    addr: SocketAddr,
    token: String,
    shutdown: Option<oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Dashboard {
    /// Starts a server on `addr` (port 0: any free port) reading `watchers` and sending
    /// teaching to `commands`; `token` is the access token (generated when `None`).
    pub fn start(
        addr: SocketAddr,
        token: Option<String>,
        watchers: Watchers,
        commands: mpsc::Sender<Command>,
    ) -> Result<Self, DashboardError> {
        let token = match token {
            Some(t) => {
                check_token(&t)?;
                t
            }
            None => generate_token()?,
        };
        let listener = std::net::TcpListener::bind(addr)
            .map_err(|source| DashboardError::Bind { addr, source })?;
        let bound = listener
            .local_addr()
            .map_err(|source| DashboardError::Bind { addr, source })?;
        listener
            .set_nonblocking(true)
            .map_err(|source| DashboardError::Bind { addr, source })?;
        let port = bound.port();
        let loopback_hosts = bound.ip().is_loopback().then(|| {
            let ip = match bound.ip() {
                std::net::IpAddr::V6(ip) => format!("[{ip}]"),
                ip => ip.to_string(),
            };
            Arc::from(vec![format!("{ip}:{port}"), format!("localhost:{port}")])
        });
        let app = App {
            loopback_hosts,
            token: Arc::from(token.as_str()),
            watchers,
            commands,
            pages: Arc::new(AtomicUsize::new(0)),
        };
        let (shutdown_tx, shutdown_rx) = oneshot::channel();
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(DashboardError::Start)?;
        let thread = std::thread::Builder::new()
            .name("stork-dashboard".into())
            .spawn(move || {
                runtime.block_on(async move {
                    let listener = match tokio::net::TcpListener::from_std(listener) {
                        Ok(l) => l,
                        Err(e) => {
                            log::error!("dashboard: cannot listen: {e}");
                            return;
                        }
                    };
                    let serve = axum::serve(listener, router(app));
                    tokio::select! {
                        r = serve => if let Err(e) = r { log::error!("dashboard stopped: {e}") },
                        _ = shutdown_rx => {}
                    }
                });
            })
            .map_err(DashboardError::Start)?;
        Ok(Self {
            addr: bound,
            token,
            shutdown: Some(shutdown_tx),
            thread: Some(thread),
        })
    }

    /// The address listened on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The page's address with its token (after `#`, so that it stays out of requests).
    pub fn url(&self) -> String {
        format!("http://{}/#token={}", self.addr, self.token)
    }
}

impl Drop for Dashboard {
    fn drop(&mut self) {
        if let Some(s) = self.shutdown.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Opens a station for a run: its feed and commands for the owner, and the running server.
pub fn open(
    feed: super::Feed,
    watchers: Watchers,
    addr: SocketAddr,
    token: Option<String>,
) -> Result<(Station, Dashboard), DashboardError> {
    let (tx, rx) = mpsc::channel(super::COMMAND_QUEUE);
    let dashboard = Dashboard::start(addr, token, watchers, tx)?;
    Ok((Station { feed, commands: rx }, dashboard))
}

#[derive(Clone)]
struct App {
    /// Bound to loopback: the `Host` names a request may carry (a page under another name
    /// is a DNS-rebinding attempt).
    loopback_hosts: Option<Arc<[String]>>,
    token: Arc<str>,
    watchers: Watchers,
    commands: mpsc::Sender<Command>,
    pages: Arc<AtomicUsize>,
}

fn router(app: App) -> Router {
    Router::new()
        .route("/", get(page))
        .route("/events", get(events))
        .route("/api/state", get(state))
        .route("/api/label", post(label))
        .route("/api/forget", post(forget))
        .layer(DefaultBodyLimit::max(MAX_BODY))
        .with_state(app)
}

/// A refusal: `{"success": false, "message", "reason"}` with its status.
fn refuse(status: StatusCode, reason: &str, message: impl Into<String>) -> Response {
    let body = serde_json::json!({
        "success": false,
        "message": message.into(),
        "reason": reason,
        "created_class": false,
        "num_classes": 0,
    });
    (status, no_store(), Json(body)).into_response()
}

fn no_store() -> [(header::HeaderName, HeaderValue); 2] {
    [
        (header::CACHE_CONTROL, HeaderValue::from_static("no-store")),
        (
            header::X_CONTENT_TYPE_OPTIONS,
            HeaderValue::from_static("nosniff"),
        ),
    ]
}

#[derive(Deserialize)]
struct TokenQuery {
    token: Option<String>,
}

impl App {
    /// Sends a command to the owner and waits for its answer.
    async fn ask<T>(
        &self,
        make: impl FnOnce(oneshot::Sender<T>) -> Command,
    ) -> Result<T, Response> {
        let (tx, rx) = oneshot::channel();
        let gone = || {
            refuse(
                StatusCode::SERVICE_UNAVAILABLE,
                "unavailable",
                "the node is shutting down",
            )
        };
        let exchange = async {
            self.commands.send(make(tx)).await.ok()?;
            rx.await.ok()
        };
        match tokio::time::timeout(ANSWER_TIMEOUT, exchange).await {
            Ok(Some(answer)) => Ok(answer),
            Ok(None) => Err(gone()),
            Err(_) => Err(refuse(
                StatusCode::SERVICE_UNAVAILABLE,
                "unavailable",
                format!("the node did not answer in {} s", ANSWER_TIMEOUT.as_secs()),
            )),
        }
    }

    /// The state as one JSON object; `live`/`board` pick the parts.
    fn state_json(&mut self, live: bool, board: bool) -> String {
        let mut obj = serde_json::Map::new();
        // Cloned under the channel's lock, serialised after it: the owner never waits for it.
        if live {
            let l = self.watchers.live.borrow_and_update().clone();
            obj.insert("live".into(), serde_json::to_value(l).unwrap_or_default());
        }
        if board {
            let b = self.watchers.board.borrow_and_update().clone();
            obj.insert("board".into(), serde_json::to_value(b).unwrap_or_default());
        }
        serde_json::Value::Object(obj).to_string()
    }
}

async fn page(State(app): State<App>, headers: HeaderMap) -> Response {
    if let Err(r) = app.check_host(&headers) {
        return r.response();
    }
    let headers = [
        (header::CONTENT_TYPE, "text/html; charset=utf-8"),
        (header::CACHE_CONTROL, "no-store"),
        (
            header::CONTENT_SECURITY_POLICY,
            "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; \
             connect-src 'self'; img-src data:; frame-ancestors 'none'; base-uri 'none'; \
             form-action 'none'",
        ),
        (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
        (header::X_FRAME_OPTIONS, "DENY"),
        (header::REFERRER_POLICY, "no-referrer"),
    ];
    (headers, PAGE).into_response()
}

async fn state(
    State(mut app): State<App>,
    headers: HeaderMap,
    Query(q): Query<TokenQuery>,
) -> Response {
    if let Err(r) = app.authorised(&headers, q.token.as_deref()) {
        return r.response();
    }
    let body = app.state_json(true, true);
    (
        [
            (header::CONTENT_TYPE, "application/json"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        body,
    )
        .into_response()
}

/// Counts a connected page while it lives.
struct PageSlot(Arc<AtomicUsize>);

impl PageSlot {
    fn take(pages: &Arc<AtomicUsize>) -> Option<Self> {
        pages
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| {
                (n < MAX_PAGES).then_some(n + 1)
            })
            .ok()
            .map(|_| Self(Arc::clone(pages)))
    }
}

impl Drop for PageSlot {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

struct Updates {
    app: App,
    first: bool,
    tick: tokio::time::Interval,
    _slot: PageSlot,
}

async fn events(
    State(app): State<App>,
    headers: HeaderMap,
    Query(q): Query<TokenQuery>,
) -> Response {
    if let Err(r) = app.authorised(&headers, q.token.as_deref()) {
        return r.response();
    }
    let Some(slot) = PageSlot::take(&app.pages) else {
        return refuse(
            StatusCode::SERVICE_UNAVAILABLE,
            "too_many_pages",
            format!("at most {MAX_PAGES} pages at once"),
        );
    };
    let mut tick = tokio::time::interval(UPDATE_PERIOD);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let updates = Updates {
        app,
        first: true,
        tick,
        _slot: slot,
    };
    let stream = futures::stream::unfold(updates, |mut u| async move {
        loop {
            if !u.first {
                u.tick.tick().await;
            }
            // An error: the run is over and its feed gone, so the stream ends.
            let live = u.first || u.app.watchers.live.has_changed().ok()?;
            let board = u.first || u.app.watchers.board.has_changed().ok()?;
            u.first = false;
            if live || board {
                let data = u.app.state_json(live, board);
                let event = Event::default().event("state").data(data);
                return Some((Ok::<_, Infallible>(event), u));
            }
        }
    });
    (
        no_store(),
        Sse::new(stream).keep_alive(KeepAlive::default()),
    )
        .into_response()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LabelBody {
    grasp_id: u64,
    label: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ForgetBody {
    label: String,
}

/// The body as `T`, or the refusal naming what is wrong with it.
fn body_of<T: serde::de::DeserializeOwned>(body: &[u8], shape: &str) -> Result<T, Response> {
    serde_json::from_slice(body).map_err(|e| {
        refuse(
            StatusCode::BAD_REQUEST,
            "malformed",
            format!("the body must be JSON {shape}: {e}"),
        )
    })
}

/// The label rule the service applies, before the request reaches the node.
fn checked_label(label: &str) -> Result<(), Response> {
    validate_label(label)
        .map_err(|e| refuse(StatusCode::BAD_REQUEST, "invalid_label", e.to_string()))
}

/// The body, or the refusal of one too large or unreadable.
fn read_body(body: Result<Bytes, BytesRejection>) -> Result<Bytes, Response> {
    body.map_err(|e| {
        let status = e.status();
        let reason = if status == StatusCode::PAYLOAD_TOO_LARGE {
            "too_large"
        } else {
            "malformed"
        };
        refuse(
            status,
            reason,
            format!("{} (at most {MAX_BODY} bytes)", e.body_text()),
        )
    })
}

/// A teaching request: checked (token, origin, body, label), sent to the owner as the command
/// `make` builds, answered with the owner's answer.
async fn teach<B, T>(
    app: &App,
    headers: &HeaderMap,
    body: Result<Bytes, BytesRejection>,
    shape: &str,
    label_of: impl FnOnce(&B) -> &str,
    make: impl FnOnce(B, oneshot::Sender<T>) -> Command,
) -> Response
where
    B: serde::de::DeserializeOwned,
    T: serde::Serialize,
{
    let run = async {
        app.check_teaching(headers).map_err(|r| r.response())?;
        let body = read_body(body)?;
        let b: B = body_of(&body, shape)?;
        checked_label(label_of(&b))?;
        let answer = app.ask(|reply| make(b, reply)).await?;
        Ok::<_, Response>((no_store(), Json(answer)).into_response())
    };
    run.await.unwrap_or_else(|r| r)
}

async fn label(
    State(app): State<App>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Response {
    let shape = r#"{"grasp_id": N, "label": "..."}"#;
    teach(
        &app,
        &headers,
        body,
        shape,
        |b: &LabelBody| &b.label,
        |b, reply| Command::Label {
            grasp_id: b.grasp_id,
            label: b.label,
            reply,
        },
    )
    .await
}

async fn forget(
    State(app): State<App>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Response {
    let shape = r#"{"label": "..."}"#;
    teach(
        &app,
        &headers,
        body,
        shape,
        |b: &ForgetBody| &b.label,
        |b, reply| Command::Forget {
            label: b.label,
            reply,
        },
    )
    .await
}
