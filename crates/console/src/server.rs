//! The HTTP side: the page and its assets, the WebSocket that streams frames to it, and the
//! two POSTs a person's page sends (`/api/press`, `/api/send`). Every route checks the token;
//! POSTs and the stream check the origin; a body that is not the JSON asked for gets 400 and
//! changes nothing.

use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::Deserialize;
use serde_json::json;

use crate::access;
use crate::answers::{Direction, BEHAVIOURS};
use crate::Shared;

const PAGE: &str = include_str!("../assets/index.html");
const SCRIPT: &str = include_str!("../assets/console.js");
const STYLE: &str = include_str!("../assets/console.css");

/// The largest request body taken (a press is some 60 bytes).
const BODY_LIMIT: usize = 4096;

/// Serves until `stopped` fires.
pub(crate) async fn serve(
    listener: std::net::TcpListener,
    shared: Arc<Shared>,
    stopped: tokio::sync::oneshot::Receiver<()>,
) -> std::io::Result<()> {
    let listener = tokio::net::TcpListener::from_std(listener)?;
    let app = Router::new()
        .route("/", get(page))
        .route("/console.js", get(script))
        .route("/console.css", get(style))
        .route("/ws", get(stream))
        .route("/api/state", get(state))
        .route("/api/press", post(press))
        .route("/api/send", post(send))
        .layer(axum::extract::DefaultBodyLimit::max(BODY_LIMIT))
        .route_layer(middleware::from_fn_with_state(shared.clone(), guard))
        .with_state(shared);
    axum::serve(listener, app)
        .with_graceful_shutdown(async {
            let _ = stopped.await;
        })
        .await
}

/// An error answer: status and a JSON `{"error": ...}`.
fn refuse(status: StatusCode, why: impl Into<String>) -> Response {
    (status, Json(json!({ "error": why.into() }))).into_response()
}

/// Every route: the token first (401), then the origin of a POST or a stream (403).
async fn guard(State(s): State<Arc<Shared>>, req: Request, next: Next) -> Response {
    let given = access::token_of(req.uri().query(), req.headers());
    if !given.is_some_and(|t| access::token_matches(&s.token, &t)) {
        return refuse(
            StatusCode::UNAUTHORIZED,
            "a missing or wrong token: open the URL that `mpl launch` printed (it ends in ?token=...)",
        );
    }
    let checked = req.method() == axum::http::Method::POST || req.uri().path() == "/ws";
    if checked && !access::same_origin(req.headers()) {
        return refuse(
            StatusCode::FORBIDDEN,
            "this request comes from another site's page (its Origin is not the console's)",
        );
    }
    next.run(req).await
}

fn asset(kind: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, kind),
            (header::CACHE_CONTROL, "no-store"),
        ],
        body,
    )
        .into_response()
}

/// The page, its asset links carrying the token (letters, digits, '-', '_': safe in HTML).
async fn page(State(s): State<Arc<Shared>>) -> Response {
    let html = PAGE.replace("{{token}}", &s.token);
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        html,
    )
        .into_response()
}

async fn script() -> Response {
    asset("text/javascript; charset=utf-8", SCRIPT)
}

async fn style() -> Response {
    asset("text/css; charset=utf-8", STYLE)
}

/// The newest frame and the console's state, for scripts.
async fn state(State(s): State<Arc<Shared>>) -> Response {
    let frame = s.frame.borrow().clone();
    let team: serde_json::Value = serde_json::from_str(&frame).unwrap_or(serde_json::Value::Null);
    Json(json!({ "console": s.status(), "team": team })).into_response()
}

/// A body of the JSON type `T`, else 400 naming what is wrong.
fn parse<T: for<'de> Deserialize<'de>>(headers: &HeaderMap, body: &Bytes) -> Result<T, Response> {
    let json = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/json"));
    if !json {
        return Err(refuse(
            StatusCode::BAD_REQUEST,
            "send Content-Type: application/json",
        ));
    }
    serde_json::from_slice(body)
        .map_err(|e| refuse(StatusCode::BAD_REQUEST, format!("malformed request: {e}")))
}

/// `POST /api/press`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Press {
    /// The page's id (from its stream's hello).
    page: u64,
    /// One of [`BEHAVIOURS`].
    behaviour: String,
    /// `more` or `less`.
    direction: Direction,
}

/// `POST /api/send`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Send {
    /// The page's id.
    page: u64,
    /// The period answered.
    period: u64,
}

/// 409 unless `page` is the one that instructs.
fn instructing(s: &Shared, page: u64) -> Result<(), Response> {
    let instructor = s
        .pages
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .instructor();
    match instructor == Some(page) {
        true => Ok(()),
        false => Err(refuse(
            StatusCode::CONFLICT,
            format!(
                "another page instructs (page {}); this one watches",
                instructor.map_or("none".to_string(), |p| p.to_string())
            ),
        )),
    }
}

async fn press(State(s): State<Arc<Shared>>, headers: HeaderMap, body: Bytes) -> Response {
    let p: Press = match parse(&headers, &body) {
        Ok(p) => p,
        Err(r) => return r,
    };
    let Some(b) = BEHAVIOURS.iter().position(|n| *n == p.behaviour) else {
        return refuse(
            StatusCode::BAD_REQUEST,
            format!(
                "behaviour {:?} is unknown; allowed: {}",
                p.behaviour,
                BEHAVIOURS.join(", ")
            ),
        );
    };
    if let Err(r) = instructing(&s, p.page) {
        return r;
    }
    let pending = {
        let mut a = s.answers.lock().unwrap_or_else(|e| e.into_inner());
        a.press(b, p.direction);
        a.pending()
    };
    s.changed();
    Json(json!({ "pending": pending })).into_response()
}

async fn send(State(s): State<Arc<Shared>>, headers: HeaderMap, body: Bytes) -> Response {
    let m: Send = match parse(&headers, &body) {
        Ok(m) => m,
        Err(r) => return r,
    };
    if let Err(r) = instructing(&s, m.page) {
        return r;
    }
    let sent = s
        .answers
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .send(m.period);
    match sent {
        Ok(ins) => {
            s.answered.notify_all();
            s.changed();
            Json(json!({ "sent": ins, "period": m.period })).into_response()
        }
        Err(e) => refuse(StatusCode::CONFLICT, e.to_string()),
    }
}

async fn stream(State(s): State<Arc<Shared>>, ws: WebSocketUpgrade) -> Response {
    ws.on_upgrade(move |socket| session(socket, s))
}

/// One page's stream: a hello with its id, the site, then the newest frame and the console's
/// state whenever either changed, at most one message per `min_gap`.
async fn session(mut socket: WebSocket, s: Arc<Shared>) {
    let id = s.pages.lock().unwrap_or_else(|e| e.into_inner()).join();
    s.changed();
    let mut frames = s.frame.subscribe();
    let mut versions = s.version.subscribe();
    let mut sites = s.site.subscribe();
    let hello = json!({ "type": "hello", "page": id }).to_string();
    let mut open = socket.send(Message::Text(hello.into())).await.is_ok();
    let mut sent_site: Option<Arc<str>> = None;
    sites.mark_changed();
    frames.mark_changed();
    while open {
        tokio::select! {
            r = frames.changed() => open = r.is_ok(),
            r = versions.changed() => open = r.is_ok(),
            r = sites.changed() => open = r.is_ok(),
            m = socket.recv() => open = matches!(m, Some(Ok(m)) if !matches!(m, Message::Close(_))),
        }
        if !open {
            break;
        }
        let site = sites.borrow_and_update().clone();
        if !site.is_empty() && !sent_site.as_ref().is_some_and(|s| Arc::ptr_eq(s, &site)) {
            let msg = format!(r#"{{"type":"site","site":{site}}}"#);
            open = socket.send(Message::Text(msg.into())).await.is_ok();
            sent_site = Some(site);
        }
        let frame = frames.borrow_and_update().clone();
        versions.borrow_and_update();
        let team = if frame.is_empty() { "null" } else { &frame };
        let msg = format!(
            r#"{{"type":"frame","console":{},"team":{team}}}"#,
            s.status()
        );
        open = open && socket.send(Message::Text(msg.into())).await.is_ok();
        tokio::time::sleep(s.min_gap).await;
    }
    s.pages.lock().unwrap_or_else(|e| e.into_inner()).leave(id);
    s.changed();
}
