//! A Foxglove WebSocket client (subprotocol `foxglove.sdk.v1`) for `roadlog watch`, the
//! live-view tests and the latency benchmark.
//!
//! Written here because the only published client library (`@foxglove/ws-protocol`, npm) is
//! deprecated and speaks the legacy subprotocol, and the SDK's protocol types are
//! `#[doc(hidden)]`. The protocol part needed is small: read `advertise`, send `subscribe`,
//! read binary message frames (opcode 1, subscription id u32 LE, log time u64 LE, payload).

use crate::core::can_schema::CanLayout;
use crate::core::codec;
use futures_util::{SinkExt, StreamExt};
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;
use tokio_tungstenite::tungstenite::{self, Message};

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
    /// The protobuf layout of a decoded-CAN channel, from its advertised schema
    /// (`codec::decode_in` reads the message with it).
    pub layout: Option<Arc<CanLayout>>,
}

/// The decoded-CAN layout an advertised channel's schema gives (base64 protobuf schema).
fn advertised_layout(c: &serde_json::Value, topic: &str) -> Option<Arc<CanLayout>> {
    use base64::Engine as _;
    let schema = base64::engine::general_purpose::STANDARD
        .decode(c["schema"].as_str()?)
        .ok()?;
    codec::channel_layout(
        topic,
        c["encoding"].as_str()?,
        c["schemaName"].as_str()?,
        &schema,
    )
}

/// What the server said about itself (`serverInfo`): its name, session id and metadata
/// (roadlog's: host, mode, session number, recording folder).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ServerInfo {
    pub name: String,
    pub session_id: Option<String>,
    pub metadata: BTreeMap<String, String>,
}

/// One thing the connection brought.
#[derive(Debug, Clone)]
pub enum Event {
    /// The server's `serverInfo` (first, right after the handshake).
    Info(ServerInfo),
    Message(Received),
}

/// What the callback tells the client to do next.
pub enum Flow {
    Continue,
    Stop,
}

/// Why a connection failed: `retry` when waiting may help (nothing listening yet, the
/// daemon restarting, the connection cut), not when the address is not a live view at all.
#[derive(Debug, Clone, PartialEq)]
pub struct ConnectError {
    pub retry: bool,
    pub message: String,
}

impl std::fmt::Display for ConnectError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for ConnectError {}

/// The WebSocket URL a user meant: `ws://` or `wss://HOST:PORT[/…]` as given, a bare
/// `HOST:PORT` as `ws://HOST:PORT`; an `http(s)://` address is refused with what to type
/// instead.
pub fn live_url(given: &str) -> Result<String, ConnectError> {
    let fatal = |message: String| ConnectError {
        retry: false,
        message,
    };
    let (scheme, rest) = match given.split_once("://") {
        Some((s, r)) => (s.to_ascii_lowercase(), r),
        None => ("ws".to_string(), given),
    };
    let host_port = rest.split('/').next().unwrap_or("");
    match scheme.as_str() {
        "ws" | "wss" => {}
        "http" | "https" => {
            let ws = if scheme == "https" { "wss" } else { "ws" };
            return Err(fatal(format!(
                "{given} is a web address; the live view is a WebSocket: use {ws}://{host_port}"
            )));
        }
        other => {
            return Err(fatal(format!(
                "{given}: unknown scheme `{other}://`; use ws://HOST:PORT"
            )));
        }
    }
    if host_port.is_empty() || !host_port.contains(':') {
        return Err(fatal(format!(
            "{given}: no port; use ws://HOST:PORT (the daemon's [live] bind, 8765 by default)"
        )));
    }
    Ok(format!("{scheme}://{rest}"))
}

/// A live-view token on the client side (`watch --token-file`, `ROADLOG_LIVE_TOKEN`), sent
/// as `Authorization: Bearer`; `Debug` never shows it.
#[derive(Clone)]
pub struct ClientToken(pub String);

impl std::fmt::Debug for ClientToken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ClientToken(hidden)")
    }
}

/// How a client connects: the TLS set-up of a `wss://` URL (`None`: the system's roots, no
/// client certificate) and the token to present.
#[derive(Default)]
pub struct ClientOptions {
    pub tls: Option<tokio_tungstenite::Connector>,
    pub token: Option<ClientToken>,
}

/// `url` as it may be shown: a `token=` query value replaced by `…` (an error, a screen or
/// a log line never carries the token).
pub fn shown_url(url: &str) -> String {
    let Some((base, query)) = url.split_once('?') else {
        return url.to_string();
    };
    let kept: Vec<String> = query
        .split('&')
        .map(|p| match p.split_once('=') {
            Some((k, _)) if k.eq_ignore_ascii_case("token") => format!("{k}=…"),
            _ => p.to_string(),
        })
        .collect();
    format!("{base}?{}", kept.join("&"))
}

/// The TLS client set-up for `wss://` trusting only the CA certificates (PEM) in `ca`.
pub fn trusting(ca: &std::path::Path) -> Result<tokio_tungstenite::Connector, ConnectError> {
    client_tls(Some(ca), None)
}

/// The TLS client set-up for `wss://`: trusting the CA certificates (PEM) in `ca` (`None`:
/// the system's), presenting the certificate chain and key of `identity` (PEM files) when
/// the live view asks for client certificates.
pub fn client_tls(
    ca: Option<&std::path::Path>,
    identity: Option<(&std::path::Path, &std::path::Path)>,
) -> Result<tokio_tungstenite::Connector, ConnectError> {
    use rustls::pki_types::{CertificateDer, PrivateKeyDer, pem::PemObject};
    use tokio_rustls::rustls;
    let fatal = |message: String| ConnectError {
        retry: false,
        message,
    };
    // Each file read as a regular file, size-limited (`--ca /dev/zero` read forever).
    let read = |flag: &str, p: &std::path::Path| {
        crate::storage::regular::read_limited(p, crate::config::named_files::SMALL_FILE_LIMIT)
            .map_err(|e| fatal(format!("{flag} {}: {e}", p.display())))
    };
    let mut roots = rustls::RootCertStore::empty();
    match ca {
        Some(ca) => {
            let certs = CertificateDer::pem_slice_iter(&read("--ca", ca)?)
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| fatal(format!("--ca {}: {e}", ca.display())))?;
            let (added, _) = roots.add_parsable_certificates(certs);
            if added == 0 {
                return Err(fatal(format!(
                    "--ca {}: no CA certificate in it",
                    ca.display()
                )));
            }
        }
        None => {
            let found = rustls_native_certs::load_native_certs();
            roots.add_parsable_certificates(found.certs);
        }
    }
    let provider = crate::config::named_files::tls_provider();
    let builder = rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| fatal(format!("TLS set-up: {e}")))?
        .with_root_certificates(roots);
    let cfg = match identity {
        None => builder.with_no_client_auth(),
        Some((cert, key)) => {
            let chain = CertificateDer::pem_slice_iter(&read("--cert", cert)?)
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| fatal(format!("--cert {}: {e}", cert.display())))?;
            if chain.is_empty() {
                return Err(fatal(format!(
                    "--cert {}: no PEM certificate in it",
                    cert.display()
                )));
            }
            let k = PrivateKeyDer::from_pem_slice(&read("--key", key)?)
                .map_err(|e| fatal(format!("--key {}: {e}", key.display())))?;
            builder.with_client_auth_cert(chain, k).map_err(|e| {
                fatal(format!(
                    "--cert {} and --key {} do not go together: {e}",
                    cert.display(),
                    key.display()
                ))
            })?
        }
    };
    Ok(tokio_tungstenite::Connector::Rustls(Arc::new(cfg)))
}

/// Connect, subscribe to every advertised channel `want` accepts, and call `on_message` for
/// each message until it returns [`Flow::Stop`] or the server goes away (`Ok(false)`).
/// Returns `Ok(true)` when stopped by the callback.
pub async fn run(
    url: &str,
    want: impl Fn(&str) -> bool,
    mut on_message: impl FnMut(Received) -> Flow,
) -> anyhow::Result<bool> {
    Ok(session(url, want, |e| match e {
        Event::Message(m) => on_message(m),
        Event::Info(_) => Flow::Continue,
    })
    .await?)
}

/// [`run`] that also hands over the server's `serverInfo`, with failures told apart into
/// worth retrying or not ([`ConnectError::retry`]).
pub async fn session(
    url: &str,
    want: impl Fn(&str) -> bool,
    on_event: impl FnMut(Event) -> Flow,
) -> Result<bool, ConnectError> {
    session_with(url, None, want, on_event).await
}

/// [`session`] with the TLS set-up of a `wss://` URL (`None`: the system's roots).
pub async fn session_with(
    url: &str,
    tls: Option<tokio_tungstenite::Connector>,
    want: impl Fn(&str) -> bool,
    on_event: impl FnMut(Event) -> Flow,
) -> Result<bool, ConnectError> {
    let opts = ClientOptions { tls, token: None };
    session_opts(url, opts, want, on_event).await
}

/// [`session`] with a TLS set-up and a token ([`ClientOptions`]).
pub async fn session_opts(
    given_url: &str,
    opts: ClientOptions,
    want: impl Fn(&str) -> bool,
    mut on_event: impl FnMut(Event) -> Flow,
) -> Result<bool, ConnectError> {
    let shown = shown_url(given_url);
    let url = shown.as_str();
    let fatal = |message: String| ConnectError {
        retry: false,
        message,
    };
    let mut req = given_url
        .into_client_request()
        .map_err(|e| fatal(format!("{url}: not a WebSocket URL ({e})")))?;
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        HeaderValue::from_static(SUBPROTOCOL),
    );
    if let Some(ClientToken(t)) = &opts.token {
        let mut v = HeaderValue::from_str(&format!("Bearer {t}"))
            .map_err(|_| fatal("the token has characters a header cannot carry".into()))?;
        v.set_sensitive(true);
        req.headers_mut().insert("Authorization", v);
    }
    let (ws, _) = tokio_tungstenite::connect_async_tls_with_config(req, None, false, opts.tls)
        .await
        .map_err(|e| connect_error(url, e))?;
    let (mut tx, mut rx) = ws.split();
    let mut by_sub: HashMap<u32, (String, Option<Arc<CanLayout>>)> = HashMap::new();
    let mut next_sub: u32 = 1;
    let cut = |e: tungstenite::Error| ConnectError {
        retry: true,
        message: format!("{url}: connection lost ({e})"),
    };
    while let Some(msg) = rx.next().await {
        match msg.map_err(cut)? {
            Message::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(&t).unwrap_or_default();
                if v["op"] == "serverInfo" {
                    if let Flow::Stop = on_event(Event::Info(server_info(&v))) {
                        close(&mut tx, &mut rx).await;
                        return Ok(true);
                    }
                    continue;
                }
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
                        let layout = advertised_layout(c, topic);
                        by_sub.insert(next_sub, (topic.to_string(), layout));
                        next_sub += 1;
                    }
                }
                if !subs.is_empty() {
                    let m = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                    tx.send(Message::Text(m.to_string().into()))
                        .await
                        .map_err(cut)?;
                }
            }
            Message::Binary(b) => {
                if b.len() < 13 || b[0] != 1 {
                    continue;
                }
                let sub = u32::from_le_bytes([b[1], b[2], b[3], b[4]]);
                let mut t = [0u8; 8];
                t.copy_from_slice(&b[5..13]);
                let Some((topic, layout)) = by_sub.get(&sub) else {
                    continue;
                };
                let r = Received {
                    topic: topic.clone(),
                    log_time_ns: u64::from_le_bytes(t),
                    data: b[13..].to_vec(),
                    layout: layout.clone(),
                };
                if let Flow::Stop = on_event(Event::Message(r)) {
                    close(&mut tx, &mut rx).await;
                    return Ok(true);
                }
            }
            Message::Close(_) => break,
            _ => {}
        }
    }
    Ok(false)
}

/// Close as the protocol asks: send a close frame and wait (at most a second) for the
/// server's, so the server logs a clean close, not a connection reset.
async fn close<S, R>(tx: &mut S, rx: &mut R)
where
    S: futures_util::Sink<Message> + Unpin,
    R: futures_util::Stream + Unpin,
{
    let _ = tx.send(Message::Close(None)).await;
    let drain = async { while rx.next().await.is_some() {} };
    let _ = tokio::time::timeout(std::time::Duration::from_secs(1), drain).await;
}

/// A failed handshake: an HTTP answer other than 101 means something that is not a live
/// view listens there (not worth retrying); an I/O error may pass (nothing listening yet).
fn connect_error(url: &str, e: tungstenite::Error) -> ConnectError {
    match e {
        tungstenite::Error::Http(resp) if resp.status() == 401 => ConnectError {
            retry: false,
            message: format!(
                "{url}: {} (HTTP 401); give the live view's token with --token-file FILE or \
                 ROADLOG_LIVE_TOKEN",
                Some(http_body_line(resp.body()))
                    .filter(|b| b.starts_with("token refused"))
                    .unwrap_or_else(|| "token refused".into())
            ),
        },
        tungstenite::Error::Http(resp) if resp.status() == 429 => ConnectError {
            retry: false,
            message: format!(
                "{url}: {} (HTTP 429)",
                Some(http_body_line(resp.body()))
                    .filter(|b| !b.is_empty())
                    .unwrap_or_else(|| "too many wrong tokens from this address; wait".into())
            ),
        },
        tungstenite::Error::Http(resp) => ConnectError {
            retry: false,
            message: format!(
                "{url} answered HTTP {} instead of a Foxglove WebSocket handshake: not a \
                 roadlog live view (check the port)",
                resp.status()
            ),
        },
        tungstenite::Error::Protocol(p) => ConnectError {
            retry: false,
            message: format!(
                "{url} does not speak WebSocket ({p}): not a roadlog live view (check the port)"
            ),
        },
        tungstenite::Error::Url(u) => ConnectError {
            retry: false,
            message: format!("{url}: {u}"),
        },
        // The server's certificate is not trusted (expired, another CA, another name):
        // waiting does not change that, so `watch` says so and exits non-zero.
        tungstenite::Error::Io(io)
            if io
                .get_ref()
                .and_then(|e| e.downcast_ref::<tokio_rustls::rustls::Error>())
                .is_some_and(|e| {
                    matches!(e, tokio_rustls::rustls::Error::InvalidCertificate(_))
                }) =>
        {
            ConnectError {
                retry: false,
                message: format!(
                    "{url}: TLS: {io}; the live view's certificate is not trusted (check --ca, and the daemon's [live] tls_cert and its dates)"
                ),
            }
        }
        // The live view asked for a client certificate and refused ours (or none).
        tungstenite::Error::Io(io)
            if io
                .get_ref()
                .and_then(|e| e.downcast_ref::<tokio_rustls::rustls::Error>())
                .is_some_and(is_certificate_alert) =>
        {
            ConnectError {
                retry: false,
                message: format!(
                    "{url}: TLS: {io}; the live view refused this client's certificate (give one from its client CA with --cert and --key, and check its dates)"
                ),
            }
        }
        tungstenite::Error::Io(io) if io.kind() == std::io::ErrorKind::ConnectionRefused => {
            ConnectError {
                retry: true,
                message: format!("{url}: connection refused (is the daemon running?)"),
            }
        }
        other => ConnectError {
            retry: true,
            message: format!("{url}: {other}"),
        },
    }
}

/// The first line of an HTTP error body, short and printable.
fn http_body_line(body: &Option<Vec<u8>>) -> String {
    let text = body
        .as_deref()
        .map(String::from_utf8_lossy)
        .unwrap_or_default();
    text.lines()
        .next()
        .unwrap_or("")
        .trim()
        .chars()
        .filter(|c| !c.is_control())
        .take(200)
        .collect()
}

/// A TLS alert a server sends when it refuses the client's certificate.
fn is_certificate_alert(e: &tokio_rustls::rustls::Error) -> bool {
    use tokio_rustls::rustls::{AlertDescription as A, Error};
    matches!(
        e,
        Error::AlertReceived(
            A::CertificateRequired
                | A::BadCertificate
                | A::UnknownCA
                | A::CertificateExpired
                | A::CertificateUnknown
                | A::CertificateRevoked
                | A::UnsupportedCertificate
                | A::AccessDenied
                | A::DecryptError
        )
    )
}

fn server_info(v: &serde_json::Value) -> ServerInfo {
    ServerInfo {
        name: v["name"].as_str().unwrap_or("").to_string(),
        session_id: v["sessionId"].as_str().map(str::to_string),
        metadata: v["metadata"]
            .as_object()
            .into_iter()
            .flatten()
            .filter_map(|(k, v)| Some((k.clone(), v.as_str()?.to_string())))
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::live_url;

    #[test]
    fn live_urls_as_users_type_them() {
        assert_eq!(
            live_url("ws://10.0.0.2:8765").unwrap(),
            "ws://10.0.0.2:8765"
        );
        assert_eq!(live_url("127.0.0.1:8765").unwrap(), "ws://127.0.0.1:8765");
        assert_eq!(live_url("box.local:9000").unwrap(), "ws://box.local:9000");
        assert_eq!(live_url("wss://box:8765").unwrap(), "wss://box:8765");
        assert!(
            live_url("https://box:8765/")
                .unwrap_err()
                .message
                .contains("wss://box:8765")
        );
        for bad in [
            "http://127.0.0.1:8765",
            "ftp://box:1",
            "127.0.0.1",
            "ws://box",
        ] {
            let e = live_url(bad).unwrap_err();
            assert!(!e.retry, "{bad}");
            assert!(e.message.contains("ws://"), "{bad}: {}", e.message);
        }
    }
}
