//! Live view: every recorded and analysis channel on a Foxglove WebSocket server (the
//! `foxglove` SDK, subprotocol `foxglove.sdk.v1`).
//!
//! Recording must never wait for it. The pipeline hands each envelope to a bounded queue with
//! `try_send`; a full queue drops its *oldest* envelope and counts it (dropping the newest
//! starved whole channels: the pipeline offers a fix and then its analysis outputs, so each
//! slot the live thread freed went to the next fix and the analysis channels got nothing —
//! seen in CI under load). A `live` thread encodes each envelope with
//! the recorder's codec (same topics, schemas and bytes as the file) and logs it on the SDK's
//! raw channels. The SDK gives every client its own bounded backlog (`backlog` messages) and,
//! when a client falls behind, drops that client's oldest messages: a stalled or vanished
//! client costs neither the recorder nor the other clients. (The SDK does not expose its
//! per-client drop count; it logs "outbox for client … full".)
//!
//! Read-only: the server advertises no capabilities, so clients can subscribe and nothing
//! else (no client publishing, services or parameters).

use crate::core::codec::{self, ChannelSpec};
use crate::core::event::{Envelope, Payload, Status};
use crate::sinks::log_order::{LogOrder, is_large_step_back};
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
    /// High-rate envelopes not queued because no client was connected.
    idle_skipped: AtomicU64,
    /// Messages whose log_time was moved forward to keep their topic in order.
    clamped: AtomicU64,
}

/// What the live server has queued and dropped ([`LiveSink::counts`]).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct LiveCounts {
    pub queued: u64,
    pub dropped: u64,
}

/// The channels that come many times a second (fixes, CAN, instantaneous power). With no
/// client connected they are not queued at all: queueing wakes the live thread a thousand
/// times a second for nothing (measured at real time: 0.55 % of a core of the 2.15 % the
/// whole demo took). They reappear on the next message after a client connects; everything
/// else (status, events, analysis results) is always queued, so its channels are advertised
/// to a client that connects later.
fn is_high_rate(p: &crate::core::event::Payload) -> bool {
    use crate::core::analysis::Output;
    use crate::core::event::Payload;
    matches!(
        p,
        Payload::Gnss(_)
            | Payload::CanFrame(_)
            | Payload::CanSignals(_)
            | Payload::Analysis(Output::Power(_))
    )
}

/// Queue `env`; when the queue is full, drop the oldest queued envelope to make room.
fn offer(tx: &Sender<Envelope>, evict: &Receiver<Envelope>, env: Envelope, c: &Counters) {
    match tx.try_send(env) {
        Ok(()) => {
            c.queued.fetch_add(1, Ordering::Relaxed);
        }
        Err(TrySendError::Full(env)) => {
            if evict.try_recv().is_ok() {
                c.dropped.fetch_add(1, Ordering::Relaxed);
            }
            match tx.try_send(env) {
                Ok(()) => c.queued.fetch_add(1, Ordering::Relaxed),
                Err(_) => c.dropped.fetch_add(1, Ordering::Relaxed),
            };
        }
        Err(TrySendError::Disconnected(_)) => {
            c.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// `serverInfo` metadata key: host name of the box.
pub const INFO_HOST: &str = "host";
/// `serverInfo` metadata key: `run` or `demo`.
pub const INFO_MODE: &str = "mode";
/// `serverInfo` metadata key: the recorder's session number.
pub const INFO_SESSION: &str = "session";
/// `serverInfo` metadata key: the recording folder.
pub const INFO_RECORDING: &str = "recording";

/// What a live view tells its clients about the session (shown by `roadlog watch`, so a
/// user sees which box and session answered): host, mode, session number and folder.
pub fn session_info(
    mode: &str,
    session: Option<u32>,
    folder: Option<&std::path::Path>,
) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert(INFO_HOST.to_string(), crate::os::host_name());
    m.insert(INFO_MODE.to_string(), mode.to_string());
    if let Some(n) = session {
        m.insert(INFO_SESSION.to_string(), format!("{n:04}"));
    }
    if let Some(d) = folder {
        let d = std::path::absolute(d).unwrap_or_else(|_| d.to_path_buf());
        m.insert(INFO_RECORDING.to_string(), d.display().to_string());
    }
    m
}

/// The TLS set-up of a `wss://` live view (its files read and checked by
/// `config::named_files`).
pub type LiveTls = Arc<tokio_rustls::rustls::ServerConfig>;

/// How the live view is served: `[live]` (or `--live`) and what its files hold.
#[derive(Debug, Clone)]
pub struct LiveSettings {
    /// `HOST:PORT`; port 0 picks one.
    pub bind: String,
    /// Messages queued per client before its oldest are dropped.
    pub backlog: usize,
    /// Connections admitted at once.
    pub max_clients: usize,
    pub tls: Option<LiveTls>,
    /// The token every client must present.
    pub token: Option<crate::config::live_access::LiveToken>,
    /// `tls` asks every client for a certificate from the client CA.
    pub client_certs: bool,
    /// A non-loopback bind without token or certificates, served on purpose.
    pub allow_anyone: bool,
}

impl LiveSettings {
    /// A plain live view on `bind` that lets in whoever reaches it (a loopback address, or
    /// the caller has checked [`crate::config::live_access::open_to_anyone`]).
    pub fn plain(bind: &str) -> Self {
        Self {
            bind: bind.to_string(),
            backlog: 1024,
            max_clients: crate::config::DEFAULT_MAX_CLIENTS,
            tls: None,
            token: None,
            client_certs: false,
            allow_anyone: false,
        }
    }

    /// Who gets in on `bind`.
    fn access(&self, bind: std::net::SocketAddr) -> Access {
        match (self.token.is_some(), self.client_certs) {
            (true, true) => Access::TokenAndCertificate,
            (true, false) => Access::Token,
            (false, true) => Access::Certificate,
            (false, false) if bind.ip().is_loopback() => Access::Loopback,
            (false, false) => Access::Anyone,
        }
    }
}

/// Who may watch a running live view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Access {
    TokenAndCertificate,
    Token,
    Certificate,
    Loopback,
    /// A non-loopback bind served on purpose (`allow_anyone`).
    Anyone,
}

impl Access {
    /// As the status and the log say it.
    fn said(self) -> &'static str {
        match self {
            Access::TokenAndCertificate => "token and client certificate",
            Access::Token => "token",
            Access::Certificate => "client certificate",
            Access::Loopback => "this box only (loopback)",
            Access::Anyone => "anyone who can reach it (allow_anyone = true)",
        }
    }
}

/// The running live server.
pub struct LiveSink {
    tx: Option<Sender<Envelope>>,
    /// The queue's receiving end, held to evict the oldest envelope when the queue is full.
    evict: Receiver<Envelope>,
    counters: Arc<Counters>,
    thread: Option<std::thread::JoinHandle<()>>,
    gate: super::live_gate::Gate,
    pub addr: std::net::SocketAddr,
    /// Clients connect with `wss://`.
    tls: bool,
    /// Who gets in ([`LiveSettings::access`]).
    access: Access,
}

impl LiveSink {
    /// Start the server when settings are given. A failure (port in use, bad address) is
    /// reported and the run goes on without it: recording matters more than the live view.
    /// `info` is served as the `serverInfo` metadata (see [`session_info`]).
    pub fn start_or_warn(
        settings: Option<LiveSettings>,
        info: BTreeMap<String, String>,
    ) -> Option<Self> {
        match Self::start_with(&settings?, info) {
            Ok(l) => {
                // Machine-readable for tests and scripts (port 0 picks a port). Never the
                // token: stderr goes to the journal.
                eprintln!(
                    "live view: {} (Foxglove: open connection, Foxglove WebSocket)",
                    l.url()
                );
                if l.access == Access::Anyone {
                    tracing::warn!(
                        "live view on {} is open to anyone who can reach it ([live] allow_anyone = true)",
                        l.addr
                    );
                }
                Some(l)
            }
            Err(e) => {
                tracing::warn!("no live view: {e:#}");
                None
            }
        }
    }

    /// A plain live view on `bind` with a per-client backlog (benchmarks and tests).
    pub fn start(bind: &str, backlog: usize) -> anyhow::Result<Self> {
        let mut s = LiveSettings::plain(bind);
        s.backlog = backlog;
        Self::start_with(&s, BTreeMap::new())
    }

    /// `ws://HOST:PORT`, or `wss://` with TLS.
    pub fn url(&self) -> String {
        let scheme = if self.tls { "wss" } else { "ws" };
        format!("{scheme}://{}", self.addr)
    }

    /// Start the server as `s` says, serving `info` in its `serverInfo`.
    pub fn start_with(s: &LiveSettings, info: BTreeMap<String, String>) -> anyhow::Result<Self> {
        let bind = s.bind.as_str();
        let public: std::net::SocketAddr = bind.parse().map_err(|_| {
            anyhow::anyhow!("live bind `{bind}` is not HOST:PORT (e.g. 127.0.0.1:8765)")
        })?;
        let listener = super::live_gate::Gate::bind(public)?;
        let ctx = foxglove::Context::new();
        // The SDK listens on loopback only; the gate (live_gate.rs) is the public door.
        // A session id per start: Foxglove clients (and `watch`) clear what they show when
        // it changes, so values of a previous run never stay on screen after a restart.
        let session_id = format!(
            "{}-{}",
            info.get(INFO_HOST).map_or("roadlog", String::as_str),
            crate::os::clock::sample().wall_ns
        );
        let server = foxglove::WebSocketServer::new()
            .name(format!("roadlog {}", crate::VERSION))
            .server_info(info.into_iter().collect())
            .session_id(session_id)
            .bind("127.0.0.1", 0)
            .context(&ctx)
            .message_backlog_size(s.backlog.max(1))
            .start_blocking()
            .map_err(|e| anyhow::anyhow!("live server on {bind}: {e}; is the port in use?"))?;
        let inner = std::net::SocketAddr::from(([127, 0, 0, 1], server.port()));
        let nodelay = super::live_nodelay::set_listener_nodelay(server.port());
        let access = super::live_gate::GateAccess {
            token: s.token.clone(),
            client_certs: s.client_certs,
        };
        let gate = match super::live_gate::Gate::start(
            listener,
            inner,
            s.max_clients,
            super::live_gate::HANDSHAKE_TIMEOUT,
            s.tls.clone().map(super::live_gate::TlsAcceptor::from),
            access,
        ) {
            Ok(g) => g,
            Err(e) => {
                let _ = server.stop();
                return Err(e);
            }
        };
        let addr = gate.addr;
        let (tx, rx) = crossbeam_channel::bounded(QUEUE);
        let rx_evict = rx.clone();
        let counters = Arc::new(Counters::default());
        let c = counters.clone();
        let thread = std::thread::Builder::new()
            .name("live".into())
            .spawn(move || run(rx, ctx, server, c))?;
        if !nodelay {
            tracing::warn!(
                "live: could not set TCP_NODELAY on the server socket; expect tens of ms of latency"
            );
        }
        Ok(Self {
            tx: Some(tx),
            evict: rx_evict,
            counters,
            thread: Some(thread),
            gate,
            addr,
            tls: s.tls.is_some(),
            access: s.access(addr),
        })
    }

    /// Whether a client is connected now (updated by the live thread at least every 100 ms),
    /// for the sources that hand over less often when nobody watches.
    pub fn watched(&self) -> std::sync::Arc<dyn Fn() -> bool + Send + Sync> {
        let c = self.counters.clone();
        std::sync::Arc::new(move || c.clients.load(Ordering::Relaxed) > 0)
    }

    /// Offer an envelope to the live view; never blocks.
    pub fn send(&self, env: &Envelope) {
        let Some(tx) = &self.tx else { return };
        if self.counters.clients.load(Ordering::Relaxed) == 0 && is_high_rate(&env.payload) {
            self.counters.idle_skipped.fetch_add(1, Ordering::Relaxed);
            return;
        }
        offer(tx, &self.evict, env.clone(), &self.counters);
    }

    /// Counters for `/roadlog/status`.
    /// Envelopes queued for clients so far, and dropped because a client's queue was full.
    pub fn counts(&self) -> LiveCounts {
        LiveCounts {
            queued: self.counters.queued.load(Ordering::Relaxed),
            dropped: self.counters.dropped.load(Ordering::Relaxed),
        }
    }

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
                    "skipped_no_client".to_string(),
                    c.idle_skipped.load(Ordering::Relaxed) as f64,
                ),
                (
                    "clamped_log_times".to_string(),
                    c.clamped.load(Ordering::Relaxed) as f64,
                ),
                (
                    "logged".to_string(),
                    c.logged.load(Ordering::Relaxed) as f64,
                ),
                (
                    "channels".to_string(),
                    c.channels.load(Ordering::Relaxed) as f64,
                ),
                (
                    "connections".to_string(),
                    self.gate.counters.open.load(Ordering::Relaxed) as f64,
                ),
                (
                    "refused_full".to_string(),
                    self.gate.counters.refused_full.load(Ordering::Relaxed) as f64,
                ),
                (
                    "tls_failures".to_string(),
                    self.gate.counters.tls_failures.load(Ordering::Relaxed) as f64,
                ),
                (
                    "handshake_timeouts".to_string(),
                    self.gate
                        .counters
                        .handshake_timeouts
                        .load(Ordering::Relaxed) as f64,
                ),
                (
                    "auth_failures".to_string(),
                    self.gate.counters.auth_failures.load(Ordering::Relaxed) as f64,
                ),
                (
                    "auth_throttled".to_string(),
                    self.gate.counters.auth_throttled.load(Ordering::Relaxed) as f64,
                ),
                (
                    "open_to_anyone".to_string(),
                    if self.access == Access::Anyone {
                        1.0
                    } else {
                        0.0
                    },
                ),
            ]),
            detail: format!("{}; who may watch: {}", self.url(), self.access.said()),
        }
    }

    /// Stop: the queue is closed and the live thread ends after what it holds.
    pub fn stop(&mut self) {
        self.tx.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.gate.stop();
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
    // Clients plot and sort by log_time: keep it non-decreasing per topic, as in the file.
    let mut order: LogOrder<foxglove::ChannelId> = LogOrder::default();
    loop {
        c.clients
            .store(server.client_count() as u64, Ordering::Relaxed);
        let env = match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(e) => e,
            Err(crossbeam_channel::RecvTimeoutError::Timeout) => continue,
            Err(crossbeam_channel::RecvTimeoutError::Disconnected) => break,
        };
        if let Payload::Clock(a) = &env.payload
            && is_large_step_back(a.offset_change_ns)
        {
            order.restart();
        }
        for e in codec::encode(&env) {
            let ch = match channels.get(e.topic.as_ref()) {
                Some(ch) => ch.clone(),
                None => {
                    let ChannelSpec {
                        schema_name,
                        schema_encoding,
                        schema_data,
                        message_encoding,
                    } = e.spec();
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
            let log_time = order.stamp(ch.id(), env.log_time_ns);
            ch.log_with_meta(
                &e.data,
                foxglove::PartialMetadata {
                    log_time: Some(log_time),
                },
            );
            c.logged.fetch_add(1, Ordering::Relaxed);
        }
        c.clamped.store(order.clamped(), Ordering::Relaxed);
    }
    let _ = server.stop();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_queue_drops_the_oldest_so_no_channel_starves() {
        use crate::core::event::{Notice, Payload};
        let (tx, rx) = crossbeam_channel::bounded(8);
        let c = Counters::default();
        // The pipeline's pattern: a fix, then what the analyses made of it; nobody reads.
        for t in 0..100 {
            offer(&tx, &rx, Envelope::at(t, Payload::Gnss(Box::default())), &c);
            let n = Notice {
                component: "analysis".into(),
                kind: "x".into(),
                detail: String::new(),
                uploaded: None,
            };
            offer(&tx, &rx, Envelope::at(t, Payload::Event(n)), &c);
        }
        let kept: Vec<Envelope> = rx.try_iter().collect();
        assert_eq!(kept.len(), 8);
        // The newest eight, both kinds.
        assert!(kept.iter().all(|e| e.log_time_ns >= 96));
        assert_eq!(
            kept.iter()
                .filter(|e| matches!(e.payload, Payload::Event(_)))
                .count(),
            4
        );
        assert_eq!(c.dropped.load(Ordering::Relaxed), 192);
    }
}
