//! `GET /api/events`: the live WebSocket. Each message is one JSON object with a
//! `type`:
//!
//! - `snapshot` (`{"type":"snapshot","snapshot":{...}}`): the whole view, as
//!   `/api/snapshot` returns it; first on every connection, then whenever the mission
//!   changed, at most every [`SNAPSHOT_PERIOD`];
//! - `event` (`{"type":"event","event":{...}}`): one executive event as it happens;
//! - `lagged` (`{"type":"lagged","missed":N}`): this connection fell behind and missed
//!   N events (the next snapshot has the recent ones);
//! - `heartbeat` (`{"type":"heartbeat","mission_s":..,"finished":..}`) every
//!   [`HEARTBEAT_PERIOD`], so a page that hears nothing for longer knows its link is
//!   gone rather than the mission quiet;
//! - `pong`, the answer to a client's `{"type":"ping"}`.
//!
//! Anything else a client sends is dropped and counted; a message over
//! [`MAX_CLIENT_MESSAGE`] bytes ends that connection. At most [`MAX_SOCKETS`]
//! connections are open at once.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use axum::extract::State;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde_json::{Value, json};
use tokio::sync::broadcast::error::RecvError;

use super::server::{Shared, json_error};

/// Largest message a client may send, bytes.
pub const MAX_CLIENT_MESSAGE: usize = 1024;
/// WebSocket connections open at once.
pub const MAX_SOCKETS: usize = 32;
/// Shortest time between two snapshots on one connection.
pub const SNAPSHOT_PERIOD: Duration = Duration::from_millis(250);
/// Time between two heartbeats.
pub const HEARTBEAT_PERIOD: Duration = Duration::from_secs(1);

/// Gives a connection slot back when the session (or a failed upgrade) ends.
struct Slot(Arc<Shared>);

impl Drop for Slot {
    fn drop(&mut self) {
        self.0.sockets.fetch_sub(1, Ordering::SeqCst);
    }
}

/// Upgrades to the event stream, or refuses when too many are open.
pub(super) async fn events(ws: WebSocketUpgrade, State(s): State<Arc<Shared>>) -> Response {
    if s.sockets.fetch_add(1, Ordering::SeqCst) >= MAX_SOCKETS {
        s.sockets.fetch_sub(1, Ordering::SeqCst);
        return json_error(
            StatusCode::SERVICE_UNAVAILABLE,
            "busy",
            format!("{MAX_SOCKETS} live views are open already"),
        );
    }
    let slot = Slot(s);
    ws.max_message_size(MAX_CLIENT_MESSAGE)
        .max_frame_size(MAX_CLIENT_MESSAGE)
        .on_upgrade(move |socket| async move {
            let dropped = session(socket, &slot.0).await;
            if dropped > 0 {
                tracing::debug!("web UI: {dropped} unusable messages from a client dropped");
            }
            drop(slot);
        })
        .into_response()
}

async fn send(socket: &mut WebSocket, v: &Value) -> bool {
    let text = v.to_string();
    socket.send(Message::Text(text.into())).await.is_ok()
}

fn snapshot_message(s: &Shared) -> Value {
    json!({"type": "snapshot", "snapshot": s.view()})
}

/// Whether a client's text is a ping (`{"type":"ping"}`).
pub fn is_ping(text: &str) -> bool {
    serde_json::from_str::<Value>(text).is_ok_and(|v| v.get("type") == Some(&json!("ping")))
}

/// One connection until it closes or the server stops; returns the number of client
/// messages dropped.
async fn session(mut socket: WebSocket, s: &Shared) -> u64 {
    let mut events = s.events.subscribe();
    let mut snapshots = s.snapshot.clone();
    let mut stop = s.stop.clone();
    let mut dropped = 0u64;
    snapshots.mark_unchanged();
    if !send(&mut socket, &snapshot_message(s)).await {
        return dropped;
    }
    let mut snap_tick = tokio::time::interval(SNAPSHOT_PERIOD);
    let mut beat = tokio::time::interval(HEARTBEAT_PERIOD);
    snap_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    beat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut events_open = true;
    loop {
        let out = tokio::select! {
            _ = stop.changed() => break,
            incoming = socket.recv() => match incoming {
                None | Some(Err(_)) | Some(Ok(Message::Close(_))) => break,
                Some(Ok(Message::Text(t))) if is_ping(t.as_str()) => json!({"type": "pong"}),
                // Binary frames, unknown text: dropped. Control frames are answered by
                // the WebSocket layer itself.
                Some(Ok(Message::Text(_) | Message::Binary(_))) => {
                    dropped += 1;
                    continue;
                }
                Some(Ok(_)) => continue,
            },
            e = events.recv(), if events_open => match e {
                Ok(e) => json!({"type": "event", "event": e}),
                Err(RecvError::Lagged(n)) => json!({"type": "lagged", "missed": n}),
                Err(RecvError::Closed) => {
                    events_open = false;
                    continue;
                }
            },
            _ = snap_tick.tick() => {
                // Err: the mission is over and sends no more; the last one stands.
                if !snapshots.has_changed().unwrap_or(false) {
                    continue;
                }
                snapshots.mark_unchanged();
                snapshot_message(s)
            },
            _ = beat.tick() => {
                let snap = s.snapshot.borrow();
                json!({"type": "heartbeat", "mission_s": snap.mission_s, "finished": snap.finished})
            },
        };
        if !send(&mut socket, &out).await {
            break;
        }
    }
    let _ = socket.send(Message::Close(None)).await;
    dropped
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_ping_object_is_a_ping() {
        assert!(is_ping(r#"{"type":"ping"}"#));
        for other in [
            "ping",
            "",
            "{}",
            r#"{"type":"pong"}"#,
            "[1,2]",
            "\u{0}",
            "{\"type\":",
        ] {
            assert!(!is_ping(other), "{other:?}");
        }
    }
}
