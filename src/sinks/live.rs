//! Live view: every recorded and analysis channel on a Foxglove WebSocket server (the
//! `foxglove` SDK, subprotocol `foxglove.sdk.v1`).
//!
//! Recording must never wait for it. The pipeline hands each envelope to a bounded queue with
//! `try_send` (a full queue drops the envelope and counts it); a `live` thread encodes it with
//! the recorder's codec (same topics, schemas and bytes as the file) and logs it on the SDK's
//! raw channels. The SDK gives every client its own bounded backlog (`backlog` messages) and,
//! when a client falls behind, drops that client's oldest messages: a stalled or vanished
//! client costs neither the recorder nor the other clients. (The SDK does not expose its
//! per-client drop count; it logs "outbox for client … full".)
//!
//! Read-only: the server advertises no capabilities, so clients can subscribe and nothing
//! else (no client publishing, services or parameters).

use crate::core::codec::{self, ChannelSpec};
use crate::core::event::{Envelope, Status};
use crossbeam_channel::{Receiver, Sender, TrySendError};
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// Envelopes waiting for the live thread.
const QUEUE: usize = 16_384;

#[derive(Debug, Default)]
struct Counters {
    queued: AtomicU64,
    dropped: AtomicU64,
    logged: AtomicU64,
    clients: AtomicU64,
    channels: AtomicU64,
}

/// The running live server.
pub struct LiveSink {
    tx: Option<Sender<Envelope>>,
    counters: Arc<Counters>,
    thread: Option<std::thread::JoinHandle<()>>,
    pub addr: std::net::SocketAddr,
}

impl LiveSink {
    /// Start the server on `bind` (`HOST:PORT`; port 0 picks one) with a per-client backlog.
    pub fn start(bind: &str, backlog: usize) -> anyhow::Result<Self> {
        let addr: std::net::SocketAddr = bind.parse().map_err(|_| {
            anyhow::anyhow!("live bind `{bind}` is not HOST:PORT (e.g. 127.0.0.1:8765)")
        })?;
        let ctx = foxglove::Context::new();
        let server = foxglove::WebSocketServer::new()
            .name(format!("roadlog {}", crate::VERSION))
            .bind(addr.ip().to_string(), addr.port())
            .context(&ctx)
            .message_backlog_size(backlog.max(1))
            .start_blocking()
            .map_err(|e| anyhow::anyhow!("live server on {bind}: {e}; is the port in use?"))?;
        let addr = std::net::SocketAddr::new(addr.ip(), server.port());
        let (tx, rx) = crossbeam_channel::bounded(QUEUE);
        let counters = Arc::new(Counters::default());
        let c = counters.clone();
        let thread = std::thread::Builder::new()
            .name("live".into())
            .spawn(move || run(rx, ctx, server, c))?;
        Ok(Self {
            tx: Some(tx),
            counters,
            thread: Some(thread),
            addr,
        })
    }

    /// Offer an envelope to the live view; never blocks.
    pub fn send(&self, env: &Envelope) {
        let Some(tx) = &self.tx else { return };
        match tx.try_send(env.clone()) {
            Ok(()) => {
                self.counters.queued.fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Counters for `/roadlog/status`.
    pub fn status(&self) -> Status {
        let c = &self.counters;
        let clients = c.clients.load(Ordering::Relaxed);
        Status {
            component: "live".into(),
            state: if clients > 0 { "serving" } else { "listening" }.into(),
            counters: BTreeMap::from([
                ("clients".to_string(), clients as f64),
                (
                    "queued".to_string(),
                    c.queued.load(Ordering::Relaxed) as f64,
                ),
                (
                    "dropped".to_string(),
                    c.dropped.load(Ordering::Relaxed) as f64,
                ),
                (
                    "logged".to_string(),
                    c.logged.load(Ordering::Relaxed) as f64,
                ),
                (
                    "channels".to_string(),
                    c.channels.load(Ordering::Relaxed) as f64,
                ),
            ]),
            detail: format!("ws://{}", self.addr),
        }
    }

    /// Stop: the queue is closed and the live thread ends after what it holds.
    pub fn stop(&mut self) {
        self.tx.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for LiveSink {
    fn drop(&mut self) {
        self.stop();
    }
}

fn run(
    rx: Receiver<Envelope>,
    ctx: Arc<foxglove::Context>,
    server: foxglove::WebSocketServerHandle,
    c: Arc<Counters>,
) {
    let mut channels: HashMap<String, Arc<foxglove::RawChannel>> = HashMap::new();
    loop {
        c.clients
            .store(server.client_count() as u64, Ordering::Relaxed);
        let env = match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(e) => e,
            Err(crossbeam_channel::RecvTimeoutError::Timeout) => continue,
            Err(crossbeam_channel::RecvTimeoutError::Disconnected) => break,
        };
        for e in codec::encode(&env) {
            let ch = match channels.get(e.topic.as_ref()) {
                Some(ch) => ch.clone(),
                None => {
                    let ChannelSpec {
                        schema_name,
                        schema_encoding,
                        schema_data,
                        message_encoding,
                    } = (e.spec)(&e);
                    let built = foxglove::ChannelBuilder::new(e.topic.as_ref())
                        .context(&ctx)
                        .message_encoding(message_encoding)
                        .schema(foxglove::Schema::new(
                            schema_name,
                            schema_encoding,
                            schema_data.into_owned(),
                        ))
                        .build_raw();
                    match built {
                        Ok(ch) => {
                            channels.insert(e.topic.to_string(), ch.clone());
                            c.channels.store(channels.len() as u64, Ordering::Relaxed);
                            ch
                        }
                        Err(err) => {
                            tracing::warn!("live: channel {}: {err}", e.topic);
                            continue;
                        }
                    }
                }
            };
            ch.log_with_meta(
                &e.data,
                foxglove::PartialMetadata {
                    log_time: Some(env.log_time_ns),
                },
            );
            c.logged.fetch_add(1, Ordering::Relaxed);
        }
    }
    let _ = server.stop();
}
