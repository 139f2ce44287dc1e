//! The live view over TLS (`[live] tls_cert`/`tls_key`): a `wss://` client that trusts the
//! test CA gets the live channels; a plain `ws://` client, and a client that does not trust
//! the CA, are refused; Python's `ssl` module (an independent TLS stack) completes the
//! handshake against the CA and gets the WebSocket upgrade.

use crate::common;

use common::Daemon;
use common::bin;
use roadlog::runtime::ws_client::{self, Event, Flow};
use std::time::{Duration, Instant};

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
}

/// Status messages of `url` seen within 15 s with `tls` (`Err`: the connection failed).
fn statuses(url: &str, tls: Option<tokio_tungstenite::Connector>) -> Result<usize, String> {
    let t0 = Instant::now();
    let mut n = 0;
    rt().block_on(ws_client::session_with(
        url,
        tls,
        |t| t == "/roadlog/status",
        |e| {
            if let Event::Message(_) = e {
                n += 1;
            }
            if n >= 2 || t0.elapsed() > Duration::from_secs(15) {
                Flow::Stop
            } else {
                Flow::Continue
            }
        },
    ))
    .map_err(|e| e.to_string())?;
    Ok(n)
}

#[test]
fn wss_with_the_test_ca_is_served_and_plain_ws_is_refused() {
    use serialport::SerialPort;
    let t = tempfile::tempdir().unwrap();
    let certs = t.path().join("certs");
    common::certs::test_ca(&certs);
    common::certs::signed_cert(&certs, "live", "127.0.0.1", Some("IP:127.0.0.1"));
    let (_master, slave) = common::pty_pair();
    let live = "[live]\nbind = \"127.0.0.1:0\"\ntls_cert = \"certs/live.pem\"\ntls_key = \"certs/live.key\"\n";
    let cfg = common::pty_daemon_config(t.path(), &slave.name().unwrap(), "vbox3i", live);
    let mut child = common::spawn_run(&cfg);
    let url = common::live_url(&mut child);
    let _d = Daemon(child);
    assert!(url.starts_with("wss://127.0.0.1:"), "{url}");
    let ca = certs.join("ca.pem");
    let n = statuses(&url, Some(ws_client::trusting(&ca).unwrap())).unwrap();
    assert!(n >= 2, "{n} status messages over wss://");
    // Plain ws:// to the same port: the gate wants a TLS handshake and closes.
    let plain = url.replacen("wss://", "ws://", 1);
    assert!(statuses(&plain, None).is_err(), "plain ws:// was served");
    // A client that trusts only the system's roots does not trust this certificate.
    let e = statuses(&url, None).unwrap_err();
    assert!(
        e.to_lowercase().contains("certificate") || e.contains("tls"),
        "{e}"
    );
    // `roadlog watch --ca` on the wss:// view.
    let w = bin()
        .args(["watch", &url, "--count", "3", "--interval-s", "0.5", "--ca"])
        .arg(&ca)
        .output()
        .unwrap();
    let screen = String::from_utf8_lossy(&w.stdout);
    assert!(
        w.status.success(),
        "{screen}{}",
        String::from_utf8_lossy(&w.stderr)
    );
    assert!(screen.contains("connected to roadlog"), "{screen}");
    // `watch --ca` with a CA that did not sign the daemon's certificate: one line, exit 1
    // (it drew "waiting" screens and exited 0).
    let other = t.path().join("other");
    common::certs::test_ca(&other);
    let w = bin()
        .args(["watch", &url, "--count", "3", "--interval-s", "0.5", "--ca"])
        .arg(other.join("ca.pem"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&w.stderr);
    assert_eq!(w.status.code(), Some(1), "{err}");
    assert!(err.contains("certificate is not trusted"), "{err}");
    // Python's ssl against the test CA, then the WebSocket upgrade over it.
    let port = url.rsplit(':').next().unwrap().trim_end_matches('/');
    let out = std::process::Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/tls_upgrade.py"
        ))
        .args([port, ca.to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.starts_with("HTTP/1.1 101"),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.to_lowercase()
            .contains("sec-websocket-protocol: foxglove.sdk.v1"),
        "{text}"
    );
}
