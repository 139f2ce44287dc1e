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

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
pub use tokio_rustls::TlsAcceptor;

/// Time a new connection has to send its WebSocket upgrade request.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(5);
/// The largest upgrade request read (browsers send about 1 KiB).
const MAX_REQUEST_BYTES: usize = 16 * 1024;

/// What the gate counts, for `/roadlog/status`.
#[derive(Debug, Default)]
pub struct GateCounters {
    pub open: AtomicU64,
    pub refused_full: AtomicU64,
    pub handshake_timeouts: AtomicU64,
    /// Connections whose TLS handshake failed (a plain `ws://` client among them).
    pub tls_failures: AtomicU64,
}

pub struct Gate {
    pub addr: std::net::SocketAddr,
    pub counters: Arc<GateCounters>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Gate {
    /// Listen on `public` and pass admitted connections to `inner`.
    pub fn start(
        public: std::net::SocketAddr,
        inner: std::net::SocketAddr,
        max_clients: usize,
        handshake_timeout: Duration,
        tls: Option<TlsAcceptor>,
    ) -> anyhow::Result<Self> {
        let std_listener = std::net::TcpListener::bind(public)
            .map_err(|e| anyhow::anyhow!("live server on {public}: {e}; is the port in use?"))?;
        std_listener.set_nonblocking(true)?;
        let addr = std_listener.local_addr()?;
        let counters = Arc::new(GateCounters::default());
        let c = counters.clone();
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
                        _ = accept_loop(listener, inner, slots, c, handshake_timeout, tls) => {}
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
    inner: std::net::SocketAddr,
    slots: Arc<tokio::sync::Semaphore>,
    c: Arc<GateCounters>,
    handshake_timeout: Duration,
    tls: Option<TlsAcceptor>,
) {
    loop {
        let Ok((sock, _)) = listener.accept().await else {
            // EMFILE and the like: wait a little instead of spinning.
            tokio::time::sleep(Duration::from_millis(50)).await;
            continue;
        };
        let Ok(permit) = slots.clone().try_acquire_owned() else {
            c.refused_full.fetch_add(1, Ordering::Relaxed);
            drop(sock);
            continue;
        };
        let (c, tls) = (c.clone(), tls.clone());
        tokio::spawn(async move {
            c.open.fetch_add(1, Ordering::Relaxed);
            let _ = sock.set_nodelay(true);
            match tls {
                None => serve(sock, inner, &c, handshake_timeout).await,
                // The TLS handshake counts against the same deadline as the upgrade request.
                Some(t) => {
                    let t0 = tokio::time::Instant::now();
                    match tokio::time::timeout(handshake_timeout, t.accept(sock)).await {
                        Ok(Ok(s)) => {
                            let left = handshake_timeout.saturating_sub(t0.elapsed());
                            serve(s, inner, &c, left).await;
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

/// Wait for the complete upgrade request, then join the client to the SDK's server.
async fn serve<S: AsyncRead + AsyncWrite + Unpin>(
    mut sock: S,
    inner: std::net::SocketAddr,
    c: &GateCounters,
    handshake_timeout: Duration,
) {
    let mut req = Vec::with_capacity(1024);
    let got = tokio::time::timeout(handshake_timeout, async {
        let mut buf = [0u8; 2048];
        loop {
            let n = sock.read(&mut buf).await.ok()?;
            if n == 0 {
                return None;
            }
            req.extend_from_slice(&buf[..n]);
            if req.windows(4).any(|w| w == b"\r\n\r\n") {
                return Some(());
            }
            if req.len() > MAX_REQUEST_BYTES {
                return None;
            }
        }
    })
    .await;
    match got {
        Ok(Some(())) => {}
        Ok(None) => return,
        Err(_) => {
            c.handshake_timeouts.fetch_add(1, Ordering::Relaxed);
            return;
        }
    }
    let Ok(mut up) = tokio::net::TcpStream::connect(inner).await else {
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
        let mut head = Vec::with_capacity(512);
        let mut buf = [0u8; 2048];
        let end = loop {
            match up.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(n) => head.extend_from_slice(&buf[..n]),
            }
            if let Some(i) = head.windows(4).position(|w| w == b"\r\n\r\n") {
                break i + 4;
            }
            if head.len() > MAX_REQUEST_BYTES {
                return;
            }
        };
        let (h, rest) = head.split_at(end);
        let h = replace_protocol(h, LEGACY_SUBPROTOCOL);
        if sock.write_all(&h).await.is_err() || sock.write_all(rest).await.is_err() {
            return;
        }
    }
    let _ = tokio::io::copy_bidirectional(&mut sock, &mut up).await;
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
    let Some(end) = req.windows(4).position(|w| w == b"\r\n\r\n").map(|i| i + 4) else {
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
