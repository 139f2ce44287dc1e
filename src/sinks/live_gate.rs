//! The live server's front door: a TCP gate in front of the Foxglove SDK's WebSocket server.
//!
//! The SDK (0.30) accepts every connection and waits for its WebSocket handshake without a
//! time limit or a connection cap, and takes no listener of ours: 200 sockets that sent only
//! `GET / HTTP/1.1\r\n` were all held open, and with the box's file limit the real laptop was
//! locked out. The gate listens on the public address, admits at most `max_clients`
//! connections at once (the rest are closed at once and counted), gives each
//! `handshake_timeout` to send its complete HTTP upgrade request (else closed and counted),
//! and then joins it to the SDK's server on 127.0.0.1 byte for byte. Both sockets have
//! `TCP_NODELAY`; the extra hop is one loopback copy.
//!
//! With `[live] tls_cert`/`tls_key` the gate also terminates TLS (`tokio-rustls`; clients
//! use `wss://`, a plain `ws://` connection fails its TLS handshake and is closed). The SDK's
//! own `websocket-tls` is not used: behind it the gate would see only ciphertext, and it must
//! read the upgrade request to keep its handshake deadline and to answer the legacy
//! subprotocol, so TLS ends here and the SDK stays plain on 127.0.0.1.
//!
//! Who gets in is decided here too (`live_auth.rs`): with `[live] token_file` every
//! request must carry the token (else `401`, counted), with `[live] client_ca` the TLS
//! handshake wants a certificate from that CA, and an address that keeps failing waits
//! (`429`) before it takes a slot.

use super::live_auth::{self, Throttle};
use crate::config::live_access::LiveToken;
use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
pub use tokio_rustls::TlsAcceptor;

/// Time a new connection has to send its WebSocket upgrade request.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(5);
/// The largest upgrade request read (browsers send about 1 KiB).
const MAX_REQUEST_BYTES: usize = 16 * 1024;
/// Connections of waiting addresses answered `429` at once (more are closed unanswered).
const THROTTLED_ANSWERS: usize = 32;
/// Time a waiting address's connection has to send its request before it gets its `429`.
const THROTTLED_READ: Duration = Duration::from_secs(1);

/// What the gate counts, for `/roadlog/status`.
#[derive(Debug, Default)]
pub struct GateCounters {
    pub open: AtomicU64,
    pub refused_full: AtomicU64,
    pub handshake_timeouts: AtomicU64,
    /// Connections whose TLS handshake failed (a plain `ws://` client among them).
    pub tls_failures: AtomicU64,
    /// Requests without the right token, and TLS clients without a certificate from the
    /// client CA.
    pub auth_failures: AtomicU64,
    /// Connections of an address that made too many refused attempts, refused unchecked.
    pub auth_throttled: AtomicU64,
}

/// Who the gate lets in: every client must present `token` when there is one, and a
/// certificate from the client CA when the TLS set-up asks for one.
#[derive(Clone, Default)]
pub struct GateAccess {
    pub token: Option<LiveToken>,
    pub client_certs: bool,
}

/// What every connection's task shares.
struct Shared {
    inner: SocketAddr,
    counters: Arc<GateCounters>,
    handshake_timeout: Duration,
    tls: Option<TlsAcceptor>,
    access: GateAccess,
    throttle: Throttle,
    throttled_answers: Arc<tokio::sync::Semaphore>,
}

pub struct Gate {
    pub addr: SocketAddr,
    pub counters: Arc<GateCounters>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Gate {
    /// The public listener on `public` (bound before the SDK starts, so a port in use is
    /// one warning and nothing else).
    pub fn bind(public: SocketAddr) -> anyhow::Result<std::net::TcpListener> {
        let l = std::net::TcpListener::bind(public)
            .map_err(|e| anyhow::anyhow!("live server on {public}: {e}; is the port in use?"))?;
        l.set_nonblocking(true)?;
        Ok(l)
    }

    /// Serve `std_listener` ([`Gate::bind`]) and pass admitted connections to `inner`.
    pub fn start(
        std_listener: std::net::TcpListener,
        inner: SocketAddr,
        max_clients: usize,
        handshake_timeout: Duration,
        tls: Option<TlsAcceptor>,
        access: GateAccess,
    ) -> anyhow::Result<Self> {
        let addr = std_listener.local_addr()?;
        let counters = Arc::new(GateCounters::default());
        let shared = Arc::new(Shared {
            inner,
            counters: counters.clone(),
            handshake_timeout,
            tls,
            access,
            throttle: Throttle::default(),
            throttled_answers: Arc::new(tokio::sync::Semaphore::new(THROTTLED_ANSWERS)),
        });
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel();
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        let thread = std::thread::Builder::new()
            .name("live-gate".into())
            .spawn(move || {
                rt.block_on(async move {
                    let Ok(listener) = tokio::net::TcpListener::from_std(std_listener) else {
                        return;
                    };
                    let slots = Arc::new(tokio::sync::Semaphore::new(max_clients.max(1)));
                    tokio::select! {
                        _ = accept_loop(listener, slots, shared) => {}
                        _ = stop_rx => {}
                    }
                });
            })?;
        Ok(Self {
            addr,
            counters,
            stop: Some(stop_tx),
            thread: Some(thread),
        })
    }

    pub fn stop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Gate {
    fn drop(&mut self) {
        self.stop();
    }
}

async fn accept_loop(
    listener: tokio::net::TcpListener,
    slots: Arc<tokio::sync::Semaphore>,
    sh: Arc<Shared>,
) {
    let c = sh.counters.clone();
    loop {
        let Ok((sock, peer)) = listener.accept().await else {
            // EMFILE and the like: wait a little instead of spinning.
            tokio::time::sleep(Duration::from_millis(50)).await;
            continue;
        };
        // A guesser waits before it takes a slot: it never crowds out anyone else.
        if let Some(wait) = sh.throttle.wait(peer.ip(), Instant::now()) {
            c.auth_throttled.fetch_add(1, Ordering::Relaxed);
            answer_throttled(sock, wait, &sh);
            continue;
        }
        let Ok(permit) = slots.clone().try_acquire_owned() else {
            c.refused_full.fetch_add(1, Ordering::Relaxed);
            drop(sock);
            continue;
        };
        let sh = sh.clone();
        tokio::spawn(async move {
            let c = &sh.counters;
            c.open.fetch_add(1, Ordering::Relaxed);
            let _ = sock.set_nodelay(true);
            let ip = peer.ip();
            match &sh.tls {
                None => serve(sock, ip, &sh, sh.handshake_timeout).await,
                // The TLS handshake counts against the same deadline as the upgrade request.
                Some(t) => {
                    let t0 = tokio::time::Instant::now();
                    match tokio::time::timeout(sh.handshake_timeout, t.accept(sock)).await {
                        Ok(Ok(s)) => {
                            let left = sh.handshake_timeout.saturating_sub(t0.elapsed());
                            serve(s, ip, &sh, left).await;
                        }
                        Ok(Err(e)) if is_client_certificate_refusal(&e) => {
                            c.auth_failures.fetch_add(1, Ordering::Relaxed);
                            sh.throttle.failed(ip, Instant::now());
                        }
                        Ok(Err(_)) => {
                            c.tls_failures.fetch_add(1, Ordering::Relaxed);
                        }
                        Err(_) => {
                            c.handshake_timeouts.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                }
            }
            c.open.fetch_sub(1, Ordering::Relaxed);
            drop(permit);
        });
    }
}

/// A TLS handshake that failed on the client's certificate: none, or not from the CA,
/// expired, or not for client authentication.
fn is_client_certificate_refusal(e: &std::io::Error) -> bool {
    use tokio_rustls::rustls::Error;
    e.get_ref()
        .and_then(|i| i.downcast_ref::<Error>())
        .is_some_and(|r| {
            matches!(
                r,
                Error::NoCertificatesPresented | Error::InvalidCertificate(_)
            )
        })
}

/// A waiting address's connection: plain, it gets its `429` once its request is in (or a
/// second has passed); with TLS it is closed. At most [`THROTTLED_ANSWERS`] at once.
fn answer_throttled(sock: tokio::net::TcpStream, wait: Duration, sh: &Shared) {
    if sh.tls.is_some() {
        return;
    }
    let Ok(permit) = sh.throttled_answers.clone().try_acquire_owned() else {
        return;
    };
    tokio::spawn(async move {
        let mut sock = sock;
        let _ = tokio::time::timeout(THROTTLED_READ, read_head(&mut sock)).await;
        let _ = sock.write_all(&live_auth::too_many_response(wait)).await;
        let _ = sock.shutdown().await;
        drop(permit);
    });
}

/// Read until the end of an HTTP head (`None`: the peer closed, failed or sent too much).
async fn read_head<S: AsyncRead + Unpin>(sock: &mut S) -> Option<Vec<u8>> {
    let mut req = Vec::with_capacity(1024);
    let mut buf = [0u8; 2048];
    loop {
        let n = sock.read(&mut buf).await.ok()?;
        if n == 0 {
            return None;
        }
        req.extend_from_slice(&buf[..n]);
        if req.windows(4).any(|w| w == b"\r\n\r\n") {
            return Some(req);
        }
        if req.len() > MAX_REQUEST_BYTES {
            return None;
        }
    }
}

/// Wait for the complete upgrade request, check its token, then join the client to the
/// SDK's server.
async fn serve<S: AsyncRead + AsyncWrite + Unpin>(
    mut sock: S,
    ip: IpAddr,
    sh: &Shared,
    handshake_timeout: Duration,
) {
    let c = &sh.counters;
    let req = match tokio::time::timeout(handshake_timeout, read_head(&mut sock)).await {
        Ok(Some(r)) => r,
        Ok(None) => return,
        Err(_) => {
            c.handshake_timeouts.fetch_add(1, Ordering::Relaxed);
            return;
        }
    };
    let req = match &sh.access.token {
        None => req,
        Some(token) => {
            let end = head_end(&req).unwrap_or(req.len());
            match live_auth::check_token(&req[..end], token) {
                Ok(mut head) => {
                    head.extend_from_slice(&req[end..]);
                    head
                }
                Err(refusal) => {
                    c.auth_failures.fetch_add(1, Ordering::Relaxed);
                    sh.throttle.failed(ip, Instant::now());
                    let _ = sock.write_all(&refusal.response()).await;
                    let _ = sock.shutdown().await;
                    return;
                }
            }
        }
    };
    if sh.access.token.is_some() || sh.access.client_certs {
        sh.throttle.succeeded(ip);
    }
    let Ok(mut up) = tokio::net::TcpStream::connect(sh.inner).await else {
        return;
    };
    let _ = up.set_nodelay(true);
    let (req, legacy) = offer_sdk_subprotocol(req);
    if up.write_all(&req).await.is_err() {
        return;
    }
    if legacy {
        // Answer with the subprotocol the client offered: read the SDK's response head,
        // name the legacy protocol in it, pass on what follows unchanged.
        let Some(head) = read_head(&mut up).await else {
            return;
        };
        let end = head_end(&head).unwrap_or(head.len());
        let (h, rest) = head.split_at(end);
        let h = replace_protocol(h, LEGACY_SUBPROTOCOL);
        if sock.write_all(&h).await.is_err() || sock.write_all(rest).await.is_err() {
            return;
        }
    }
    let _ = tokio::io::copy_bidirectional(&mut sock, &mut up).await;
}

/// Where an HTTP head ends (after its blank line).
fn head_end(b: &[u8]) -> Option<usize> {
    b.windows(4).position(|w| w == b"\r\n\r\n").map(|i| i + 4)
}

/// The subprotocol the SDK speaks, and the older name of the same protocol that
/// `@foxglove/ws-protocol` clients (and Lichtblick before its SDK support) offer. Foxglove
/// states the two are the same protocol today; the SDK's handshake accepts only the first.
const SDK_SUBPROTOCOL: &str = "foxglove.sdk.v1";
const LEGACY_SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// The value of the `Sec-WebSocket-Protocol` header(s) of an HTTP head, comma-split.
fn offered_protocols(head: &[u8]) -> Vec<String> {
    String::from_utf8_lossy(head)
        .split("\r\n")
        .filter_map(|l| {
            let (k, v) = l.split_once(':')?;
            k.trim()
                .eq_ignore_ascii_case("sec-websocket-protocol")
                .then(|| v.to_string())
        })
        .flat_map(|v| {
            v.split(',')
                .map(|p| p.trim().to_string())
                .collect::<Vec<_>>()
        })
        .collect()
}

/// The head with its `Sec-WebSocket-Protocol` header(s) replaced by one naming `protocol`.
fn replace_protocol(head: &[u8], protocol: &str) -> Vec<u8> {
    let text = String::from_utf8_lossy(head);
    let mut out = String::with_capacity(text.len());
    let mut done = false;
    for line in text.split_inclusive("\r\n") {
        let is_protocol = line
            .split_once(':')
            .is_some_and(|(k, _)| k.trim().eq_ignore_ascii_case("sec-websocket-protocol"));
        if is_protocol {
            if !done {
                out.push_str(&format!("Sec-WebSocket-Protocol: {protocol}\r\n"));
                done = true;
            }
        } else {
            out.push_str(line);
        }
    }
    out.into_bytes()
}

/// A request that offers only the legacy subprotocol is passed on offering the SDK's (true:
/// the response must name the legacy one again); any other request passes unchanged.
fn offer_sdk_subprotocol(req: Vec<u8>) -> (Vec<u8>, bool) {
    let Some(end) = head_end(&req) else {
        return (req, false);
    };
    let offered = offered_protocols(&req[..end]);
    if offered.iter().any(|p| p == SDK_SUBPROTOCOL)
        || !offered.iter().any(|p| p == LEGACY_SUBPROTOCOL)
    {
        return (req, false);
    }
    let mut out = replace_protocol(&req[..end], SDK_SUBPROTOCOL);
    out.extend_from_slice(&req[end..]);
    (out, true)
}

#[cfg(test)]
mod subprotocol_tests {
    use super::*;

    #[test]
    fn a_legacy_offer_is_passed_on_as_the_sdk_protocol_and_others_unchanged() {
        let req = b"GET / HTTP/1.1\r\nHost: x\r\nsec-websocket-protocol: foxglove.websocket.v1\r\nSec-WebSocket-Key: k\r\n\r\n".to_vec();
        let (out, legacy) = offer_sdk_subprotocol(req);
        assert!(legacy);
        let text = String::from_utf8(out).unwrap();
        assert!(
            text.contains("Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n"),
            "{text}"
        );
        assert!(!text.contains("websocket.v1"), "{text}");
        assert!(text.contains("Sec-WebSocket-Key: k\r\n") && text.ends_with("\r\n\r\n"));
        let both = b"GET / HTTP/1.1\r\nSec-WebSocket-Protocol: foxglove.websocket.v1, foxglove.sdk.v1\r\n\r\n".to_vec();
        assert_eq!(offer_sdk_subprotocol(both.clone()), (both, false));
        let none = b"GET / HTTP/1.1\r\nHost: x\r\n\r\n".to_vec();
        assert_eq!(offer_sdk_subprotocol(none.clone()), (none, false));
        let resp =
            b"HTTP/1.1 101 Switching Protocols\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n";
        let back = String::from_utf8(replace_protocol(resp, LEGACY_SUBPROTOCOL)).unwrap();
        assert_eq!(
            back,
            "HTTP/1.1 101 Switching Protocols\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n"
        );
    }
}
