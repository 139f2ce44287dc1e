//! A Foxglove WebSocket client (subprotocol `foxglove.sdk.v1`) for `roadlog watch`, the
//! live-view tests and the latency benchmark.
//!
//! Written here because the only published client library (`@foxglove/ws-protocol`, npm) is
//! deprecated and speaks the legacy subprotocol, and the SDK's protocol types are
//! `#[doc(hidden)]`. The protocol part needed is small: read `advertise`, send `subscribe`,
//! read binary message frames (opcode 1, subscription id u32 LE, log time u64 LE, payload).

use futures_util::{SinkExt, StreamExt};
use std::collections::HashMap;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;

pub const SUBPROTOCOL: &str = "foxglove.sdk.v1";

/// An advertised channel.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    pub id: u64,
    pub topic: String,
    pub encoding: String,
    pub schema_name: String,
}

/// One message as it arrived.
#[derive(Debug, Clone)]
pub struct Received {
    pub topic: String,
    pub log_time_ns: u64,
    pub data: Vec<u8>,
}

/// What the callback tells the client to do next.
pub enum Flow {
    Continue,
    Stop,
}

/// Connect, subscribe to every advertised channel `want` accepts, and call `on_message` for
/// each message until it returns [`Flow::Stop`] or the server goes away (`Ok(false)`).
/// Returns `Ok(true)` when stopped by the callback.
pub async fn run(
    url: &str,
    want: impl Fn(&str) -> bool,
    mut on_message: impl FnMut(Received) -> Flow,
) -> anyhow::Result<bool> {
    let mut req = url
        .into_client_request()
        .map_err(|e| anyhow::anyhow!("{url}: not a WebSocket URL ({e})"))?;
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        HeaderValue::from_static(SUBPROTOCOL),
    );
    let (ws, _) = tokio_tungstenite::connect_async(req)
        .await
        .map_err(|e| anyhow::anyhow!("{url}: {e}"))?;
    let (mut tx, mut rx) = ws.split();
    let mut by_sub: HashMap<u32, String> = HashMap::new();
    let mut next_sub: u32 = 1;
    while let Some(msg) = rx.next().await {
        match msg? {
            Message::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(&t).unwrap_or_default();
                if v["op"] != "advertise" {
                    continue;
                }
                let mut subs = vec![];
                for c in v["channels"].as_array().into_iter().flatten() {
                    let (Some(id), Some(topic)) = (c["id"].as_u64(), c["topic"].as_str()) else {
                        continue;
                    };
                    if want(topic) {
                        subs.push(serde_json::json!({"id": next_sub, "channelId": id}));
                        by_sub.insert(next_sub, topic.to_string());
                        next_sub += 1;
                    }
                }
                if !subs.is_empty() {
                    let m = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                    tx.send(Message::Text(m.to_string().into())).await?;
                }
            }
            Message::Binary(b) => {
                if b.len() < 13 || b[0] != 1 {
                    continue;
                }
                let sub = u32::from_le_bytes([b[1], b[2], b[3], b[4]]);
                let mut t = [0u8; 8];
                t.copy_from_slice(&b[5..13]);
                let Some(topic) = by_sub.get(&sub) else {
                    continue;
                };
                let r = Received {
                    topic: topic.clone(),
                    log_time_ns: u64::from_le_bytes(t),
                    data: b[13..].to_vec(),
                };
                if let Flow::Stop = on_message(r) {
                    let _ = tx.send(Message::Close(None)).await;
                    return Ok(true);
                }
            }
            Message::Close(_) => break,
            _ => {}
        }
    }
    Ok(false)
}
