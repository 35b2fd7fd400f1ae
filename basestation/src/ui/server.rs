//! The HTTP side of the web UI (axum): the two pages and their assets, the JSON API,
//! and the astronaut panel's commands. The WebSocket lives in [`super::ws`].

use std::net::SocketAddr;
use std::sync::atomic::AtomicUsize;
use std::sync::{Arc, Mutex, PoisonError};

use axum::Router;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde_json::json;
use tokio::net::TcpListener;
use tokio::sync::{broadcast, watch};

use super::history::History;
use super::panel::{self, PanelAuth, PanelError};
use super::view::{MissionView, mission_view};
use super::{UiError, assets, ws};
use crate::executive::{Interfaces, Observers, Snapshot, TimedEvent};
use crate::planner::scenario::Scenario;

/// Largest request body accepted, bytes (a panel command is well under 200).
pub const MAX_BODY: usize = 4096;

/// What the UI serves: the mission's observers and what it needs to read them.
pub struct UiContext {
    /// The scenario flown.
    pub scenario: Scenario,
    /// Mission clock rate against the wall clock.
    pub speedup: f64,
    /// Which astronauts a panel may speak for.
    pub auth: PanelAuth,
    /// The running mission.
    pub observers: Observers,
}

/// State shared by every request.
pub(super) struct Shared {
    pub(super) scenario: Scenario,
    pub(super) speedup: f64,
    pub(super) auth: PanelAuth,
    pub(super) snapshot: watch::Receiver<Snapshot>,
    pub(super) events: broadcast::Sender<TimedEvent>,
    pub(super) interfaces: Interfaces,
    pub(super) history: Mutex<History>,
    /// WebSocket sessions open now.
    pub(super) sockets: AtomicUsize,
    /// Turns true when the server stops; WebSocket sessions end with it.
    pub(super) stop: watch::Receiver<bool>,
}

impl Shared {
    /// The view now.
    pub(super) fn view(&self) -> MissionView {
        let snap = self.snapshot.borrow().clone();
        let history = self.history.lock().unwrap_or_else(PoisonError::into_inner);
        mission_view(&snap, &self.scenario, &history, self.speedup)
    }
}

/// The UI's listener, bound before the mission starts so a busy port is an error at
/// once.
pub struct UiListener {
    listener: TcpListener,
    addr: SocketAddr,
}

impl UiListener {
    /// Binds `addr` (port 0: any free port).
    pub async fn bind(addr: SocketAddr) -> Result<Self, UiError> {
        let listener = TcpListener::bind(addr)
            .await
            .map_err(|source| UiError::Bind { addr, source })?;
        let addr = listener
            .local_addr()
            .map_err(|source| UiError::Bind { addr, source })?;
        Ok(Self { listener, addr })
    }

    /// The address bound.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Serves `ctx` until `shutdown` completes; the history is fed from the
    /// snapshots for as long as the mission sends them.
    pub fn serve(
        self,
        ctx: UiContext,
        shutdown: impl std::future::Future<Output = ()> + Send + 'static,
    ) -> tokio::task::JoinHandle<()> {
        let (stop_tx, stop_rx) = watch::channel(false);
        let shared = Arc::new(Shared {
            scenario: ctx.scenario,
            speedup: ctx.speedup,
            auth: ctx.auth,
            snapshot: ctx.observers.snapshot.clone(),
            events: ctx.observers.events.clone(),
            interfaces: ctx.observers.interfaces.clone(),
            history: Mutex::new(History::new()),
            sockets: AtomicUsize::new(0),
            stop: stop_rx,
        });
        let feeder = tokio::spawn(feed_history(Arc::clone(&shared)));
        let app = router(shared);
        tokio::spawn(async move {
            let stopping = async move {
                shutdown.await;
                let _ = stop_tx.send(true);
            };
            if let Err(e) = axum::serve(self.listener, app)
                .with_graceful_shutdown(stopping)
                .await
            {
                tracing::error!("web UI server failed: {e}");
            }
            feeder.abort();
        })
    }
}

async fn feed_history(s: Arc<Shared>) {
    let mut rx = s.snapshot.clone();
    loop {
        {
            let snap = rx.borrow_and_update();
            s.history
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .observe(&snap);
        }
        if rx.changed().await.is_err() {
            return;
        }
    }
}

fn router(shared: Arc<Shared>) -> Router {
    Router::new()
        .route("/", get(index))
        .route("/astronaut/{name}", get(astronaut_page))
        .route("/assets/{file}", get(asset))
        .route("/api/snapshot", get(snapshot))
        .route("/api/approvals/{task}/image", get(approval_image))
        .route("/api/astronaut/{name}/command", post(command))
        .route("/api/events", get(ws::events))
        .fallback(not_found)
        .layer(DefaultBodyLimit::max(MAX_BODY))
        .with_state(shared)
}

/// A JSON error body `{"error": ..., "code": ...}` with `status`.
pub(super) fn json_error(status: StatusCode, code: &str, message: impl Into<String>) -> Response {
    let body = json!({"error": message.into(), "code": code});
    (status, axum::Json(body)).into_response()
}

/// The pages allow only their own scripts, styles, images and WebSocket.
const CSP: &str = "default-src 'self'; img-src 'self' data:; connect-src 'self'; \
                   object-src 'none'; base-uri 'none'; frame-ancestors 'none'";

fn page(html: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CONTENT_SECURITY_POLICY, CSP),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        html,
    )
        .into_response()
}

async fn index() -> Response {
    page(assets::INDEX_HTML)
}

async fn astronaut_page(State(s): State<Arc<Shared>>, Path(name): Path<String>) -> Response {
    if !s.auth.is_astronaut(&name) {
        return (
            StatusCode::NOT_FOUND,
            [(header::CONTENT_TYPE, "text/plain; charset=utf-8")],
            "no astronaut of that name in this mission\n",
        )
            .into_response();
    }
    page(assets::ASTRONAUT_HTML)
}

async fn asset(Path(file): Path<String>) -> Response {
    match assets::find(&file) {
        Some((mime, body)) => (
            [
                (header::CONTENT_TYPE, mime),
                (header::CACHE_CONTROL, "no-cache"),
                (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
            ],
            body,
        )
            .into_response(),
        None => json_error(StatusCode::NOT_FOUND, "not_found", "no such asset"),
    }
}

async fn snapshot(State(s): State<Arc<Shared>>) -> Response {
    let view = s.view();
    ([(header::CACHE_CONTROL, "no-store")], axum::Json(view)).into_response()
}

async fn approval_image(State(s): State<Arc<Shared>>, Path(task): Path<String>) -> Response {
    let bytes = s
        .snapshot
        .borrow()
        .approvals
        .iter()
        .find(|a| a.task == task)
        .and_then(|a| a.image_bytes.clone());
    let Some(bytes) = bytes else {
        return json_error(
            StatusCode::NOT_FOUND,
            "not_found",
            format!("no picture waits for approval under task {task:.32}"),
        );
    };
    let (mime, body) = super::image::for_browser(&bytes);
    (
        [
            (header::CONTENT_TYPE, mime),
            (header::CACHE_CONTROL, "no-store"),
            (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
        ],
        body.into_owned(),
    )
        .into_response()
}

/// The `Authorization: Bearer TOKEN` value, if any.
fn bearer(headers: &HeaderMap) -> Option<&str> {
    headers
        .get(header::AUTHORIZATION)
        .and_then(|v: &HeaderValue| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
}

fn refused(e: &PanelError) -> Response {
    let status = StatusCode::from_u16(e.status()).unwrap_or(StatusCode::BAD_REQUEST);
    json_error(status, e.code(), e.to_string())
}

async fn command(
    State(s): State<Arc<Shared>>,
    Path(name): Path<String>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Response {
    if let Err(e) = s.auth.check(&name, bearer(&headers)) {
        return refused(&e);
    }
    // Only a JSON body: a page elsewhere cannot send one without the browser asking
    // first (CORS), which this server never grants.
    let json = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| {
            v.split(';')
                .next()
                .is_some_and(|t| t.trim().eq_ignore_ascii_case("application/json"))
        });
    if !json {
        return json_error(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "content_type",
            "a command is sent as Content-Type: application/json",
        );
    }
    let body = match body {
        Ok(b) => b,
        Err(r) => return json_error(r.status(), "body", r.body_text()),
    };
    let cmd = match panel::parse_command(&body) {
        Ok(c) => c,
        Err(e) => return refused(&e),
    };
    let snap = s.snapshot.borrow().clone();
    match panel::apply(&cmd, &name, &s.scenario, &snap, &s.interfaces) {
        Ok(done) => axum::Json(json!({"ok": true, "done": done})).into_response(),
        Err(e) => refused(&e),
    }
}

async fn not_found() -> Response {
    json_error(StatusCode::NOT_FOUND, "not_found", "no such page")
}
