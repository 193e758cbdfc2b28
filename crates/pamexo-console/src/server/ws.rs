//! The live socket (`GET /ws`). Every page receives the session's frames and events; one
//! connection at a time holds the operator's role (`claim`) and may start a session; its
//! `heartbeat` keeps that session going. Any page may press the emergency stop: stopping is
//! never refused.
//!
//! Messages from a page: `{"type": "claim"}`, `{"type": "release"}`, `{"type": "heartbeat"}`,
//! `{"type": "start", "protocol": ID}`, `{"type": "stop"}`. To a page: `hello`, `role`,
//! `started`, `frame`, `event`, `ended`, `stopping` (the stop was set, with the server's time),
//! `error`.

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

async fn send(socket: &mut WebSocket, text: String) -> bool {
    socket.send(Message::Text(text.into())).await.is_ok()
}

/// One page's connection: the hub's messages out, the page's commands in. When it closes, an
/// operator's role is released and the session it commands trips (operator_lost).
async fn connection(app: Arc<App>, mut socket: WebSocket) {
    let conn = app.next_conn.fetch_add(1, Ordering::SeqCst);
    let mut rx = app.hub.tx.subscribe();
    let running = app.running_id();
    let hello =
        json!({"type": "hello", "connection": conn, "running": running, "plant": app.plant_name()});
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
                    let reply = command(&app, conn, &t).await;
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
async fn command(app: &Arc<App>, conn: u64, text: &str) -> Option<String> {
    let msg: Value = match serde_json::from_str(text) {
        Ok(v) => v,
        Err(e) => return error(format!("not a JSON message: {e}")),
    };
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
                    Some(
                        json!({"type": "stopping", "session": c.id, "server_time": at}).to_string(),
                    )
                }
                None => error("no session is running"),
            }
        }
        "claim" => {
            app.operator().get_or_insert(conn);
            app.hub
                .send(json!({"type": "role_changed"}).to_string(), false);
            Some(role_message(app, conn))
        }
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
            match tokio::task::spawn_blocking(move || super::run::start(&a, pid, conn)).await {
                Ok(Ok(_)) => None,
                Ok(Err(e)) => error(e),
                Err(e) => error(e),
            }
        }
        other => error(format!("unknown message type {other:?}")),
    }
}
