//! The live socket (`GET /ws`). Every page receives the session's frames and events; one
//! connection at a time holds the operator's role (`claim`) and may start a session; its
//! `heartbeat` keeps that session going. Any page may press the emergency stop: stopping is
//! never refused.
//!
//! Messages from a page: `{"type": "claim"}`, `{"type": "release"}`, `{"type": "heartbeat"}`,
//! `{"type": "start", "protocol": ID}`, `{"type": "stop"}`, `{"type": "ack", "session": ID}`
//! (the trip's alarm acknowledged); any may carry `"by": NAME`, the operator's name the page
//! was given, which the audit log records. To a page: `hello`, `role`, `role_changed`,
//! `started`, `frame`, `event`, `ended`, `stopping` (the stop was set, with the server's time),
//! `acknowledged`, `watchers` (how many pages watch), `error`.
//!
//! Each socket has a budget ([`Budget`]): a page that sends more than it needs (a flood) has
//! the excess dropped and is told once a second, so that it cannot starve the others. A stop is
//! never dropped. A claim that changes nothing is answered to its page only.

use super::App;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::response::Response;
use serde_json::{json, Value};
use std::sync::atomic::Ordering;
use std::sync::Arc;

/// `GET /ws`: upgrades (after the guard's checks).
pub async fn upgrade(State(app): State<Arc<App>>, ws: WebSocketUpgrade) -> Response {
    ws.max_message_size(16 * 1024)
        .on_upgrade(move |socket| connection(app, socket))
}

fn role_message(app: &App, conn: u64) -> String {
    let holder = *app.operator();
    json!({"type": "role", "role": if holder == Some(conn) { "operator" } else { "watcher" }, "held": holder.is_some()})
        .to_string()
}

/// A page's message budget: a token bucket of [`Budget::BURST`] messages refilled at
/// [`Budget::RATE`] a second. An operator's page needs 10 a second (its heartbeat) and a few
/// commands; a watcher fewer.
pub struct Budget {
    tokens: f64,
    at: std::time::Instant,
    dropped: u64,
    told: Option<std::time::Instant>,
}

impl Budget {
    /// Messages a second, sustained.
    pub const RATE: f64 = 30.0;
    /// Messages at once.
    pub const BURST: f64 = 60.0;

    pub fn new() -> Self {
        Budget {
            tokens: Self::BURST,
            at: std::time::Instant::now(),
            dropped: 0,
            told: None,
        }
    }

    /// Whether one more message fits; one that does not is counted as dropped.
    pub fn take(&mut self) -> bool {
        let now = std::time::Instant::now();
        let dt = now.duration_since(self.at).as_secs_f64();
        self.at = now;
        self.tokens = (self.tokens + dt * Self::RATE).min(Self::BURST);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            self.dropped += 1;
            false
        }
    }

    /// The page's notice of what was dropped, at most once a second.
    fn notice(&mut self) -> Option<String> {
        let now = std::time::Instant::now();
        if self.dropped == 0
            || self
                .told
                .is_some_and(|t| now.duration_since(t).as_secs_f64() < 1.0)
        {
            return None;
        }
        self.told = Some(now);
        let n = std::mem::take(&mut self.dropped);
        error(format!(
            "this page sent more than {} messages a second: {n} dropped (a stop is never dropped)",
            Self::RATE
        ))
    }
}

/// The operator's name a message carries (`by`), cleaned for the audit log: at most 64
/// characters, no control characters.
fn by(msg: &Value) -> String {
    super::api::operator_name(msg["by"].as_str().unwrap_or(""))
}

async fn send(socket: &mut WebSocket, text: String) -> bool {
    socket.send(Message::Text(text.into())).await.is_ok()
}

/// One page's connection: the hub's messages out, the page's commands in. When it closes, an
/// operator's role is released and the session it commands trips (operator_lost).
async fn connection(app: Arc<App>, mut socket: WebSocket) {
    let conn = app.next_conn.fetch_add(1, Ordering::SeqCst);
    let watchers = app.watchers.fetch_add(1, Ordering::SeqCst) + 1;
    let mut rx = app.hub.tx.subscribe();
    let running = app.running_id();
    let hello = json!({"type": "hello", "connection": conn, "running": running, "plant": app.plant_name(),
        "heartbeat_ms": app.heartbeat.as_millis() as u64, "alarm": app.hub.alarm()});
    if !send(&mut socket, hello.to_string()).await
        || !send(&mut socket, role_message(&app, conn)).await
    {
        return closed(&app, conn);
    }
    if running.is_some() {
        for m in app.hub.history() {
            if !send(&mut socket, m.to_string()).await {
                return closed(&app, conn);
            }
        }
    }
    app.hub.send(
        json!({"type": "watchers", "pages": watchers}).to_string(),
        false,
    );
    let mut budget = Budget::new();
    loop {
        tokio::select! {
            msg = rx.recv() => match msg {
                Ok(m) => if !send(&mut socket, m.to_string()).await { break },
                // a page that fell behind loses frames, not the connection
                Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => continue,
                Err(_) => break,
            },
            incoming = socket.recv() => match incoming {
                Some(Ok(Message::Text(t))) => {
                    // a stop is never dropped; anything else over the budget is
                    let reply = match serde_json::from_str::<Value>(&t) {
                        Err(e) => budget.take().then(|| error(format!("not a JSON message: {e}"))).flatten(),
                        Ok(m) if m["type"] == "stop" || budget.take() => command(&app, conn, m).await,
                        Ok(_) => budget.notice(),
                    };
                    if let Some(r) = reply {
                        if !send(&mut socket, r).await { break }
                    }
                }
                Some(Ok(Message::Close(_))) | None | Some(Err(_)) => break,
                Some(Ok(_)) => {}
            },
        }
    }
    closed(&app, conn);
}

/// `conn` lets go of the operator's role, if it holds it; every page is told.
fn release(app: &App, conn: u64) {
    {
        let mut op = app.operator();
        if *op == Some(conn) {
            *op = None;
        }
    }
    app.hub
        .send(json!({"type": "role_changed"}).to_string(), false);
}

/// The connection is gone: its role goes, and a session it commands trips.
fn closed(app: &App, conn: u64) {
    let left = app
        .watchers
        .fetch_sub(1, Ordering::SeqCst)
        .saturating_sub(1);
    app.hub.send(
        json!({"type": "watchers", "pages": left}).to_string(),
        false,
    );
    if let Some(c) = app
        .current()
        .as_ref()
        .filter(|c| c.operator == conn && !c.ended)
    {
        c.watch.connection_closed();
    }
    release(app, conn);
}

fn error(message: impl std::fmt::Display) -> Option<String> {
    Some(json!({"type": "error", "message": message.to_string()}).to_string())
}

/// One command from a page; returns the reply to that page.
async fn command(app: &Arc<App>, conn: u64, msg: Value) -> Option<String> {
    let is_operator = || *app.operator() == Some(conn);
    match msg["type"].as_str().unwrap_or("") {
        "heartbeat" => {
            if let Some(c) = app.current().as_ref().filter(|c| c.operator == conn) {
                c.watch.beat();
            }
            None
        }
        "stop" => {
            let at = super::store::now();
            let current = app.current();
            match current.as_ref().filter(|c| !c.ended) {
                Some(c) => {
                    c.watch.emergency_stop();
                    let id = c.id;
                    drop(current);
                    app.audit(
                        &by(&msg),
                        "stop",
                        &format!("session {id}: the emergency stop"),
                    );
                    Some(json!({"type": "stopping", "session": id, "server_time": at}).to_string())
                }
                // a start still being checked (its dry run) is cancelled: a stop is never lost
                None if app.starting.load(Ordering::SeqCst) => {
                    // set under the session's lock, which the start takes to launch
                    app.cancel_start.store(true, Ordering::SeqCst);
                    drop(current);
                    app.audit(&by(&msg), "stop", "the start being checked: cancelled");
                    Some(json!({"type": "stopping", "session": null, "server_time": at, "cancelled_start": true}).to_string())
                }
                None => error("no session is running"),
            }
        }
        "claim" => {
            // only a change of holder is news for the other pages
            let taken = {
                let mut op = app.operator();
                op.is_none().then(|| *op = Some(conn)).is_some()
            };
            if taken {
                app.audit(&by(&msg), "claim", &format!("page {conn} commands"));
                app.hub
                    .send(json!({"type": "role_changed"}).to_string(), false);
            }
            Some(role_message(app, conn))
        }
        "ack" => acknowledge(app, &msg),
        "release" => {
            release(app, conn);
            Some(role_message(app, conn))
        }
        "role" => Some(role_message(app, conn)),
        "start" => {
            if !is_operator() {
                return error(
                    "only the operator's page may start a session: another page holds the role",
                );
            }
            let Some(pid) = msg["protocol"].as_i64() else {
                return error("start: expected {\"protocol\": ID}");
            };
            let a = Arc::clone(app);
            let who = by(&msg);
            match tokio::task::spawn_blocking(move || super::run::start(&a, pid, conn, &who)).await
            {
                Ok(Ok(_)) => None,
                Ok(Err(e)) => error(e),
                Err(e) => error(e),
            }
        }
        other => error(format!("unknown message type {other:?}")),
    }
}

/// `ack`: the operator acknowledges the alarm of a session's trip; the audit log records who
/// and when, and every page is told (each lifts its latched alarm).
fn acknowledge(app: &App, msg: &Value) -> Option<String> {
    let Some(id) = msg["session"].as_i64() else {
        return error("ack: expected {\"session\": ID}");
    };
    match app.db().session(id) {
        Ok(Some(_)) => {}
        Ok(None) => return error(format!("ack: no session {id}")),
        Err(e) => return error(e),
    }
    let who = by(msg);
    app.hub.acknowledge(id);
    app.audit(
        &who,
        "acknowledge",
        &format!("session {id}: the trip's alarm"),
    );
    app.hub.send(
        json!({"type": "acknowledged", "session": id, "by": who, "server_time": super::store::now()})
            .to_string(),
        false,
    );
    None
}
