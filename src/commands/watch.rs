//! `roadlog watch [ws://HOST:PORT]`: a terminal live view over the Foxglove WebSocket
//! protocol, for a laptop without Foxglove (`runtime::watch_view` is the screen). Redraws in
//! place on a terminal (plain screens separated by blank lines otherwise), reconnects when
//! the daemon restarts, exits cleanly on Ctrl-C, and exits with an error for an address that
//! is not a live view (`http://…`, a web server's port).

use crate::runtime::watch_view::{Link, View, want};
use crate::runtime::ws_client::{self, ConnectError, Event, Flow};
use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

#[derive(Debug, clap::Args)]
pub struct WatchArgs {
    /// The daemon's live view: ws://HOST:PORT (wss:// with `[live] tls_cert`), or just
    /// HOST:PORT.
    #[arg(default_value = "ws://127.0.0.1:8765")]
    pub url: String,
    /// For wss://: trust only the CA certificate(s) in this PEM file (default: the system's).
    #[arg(long, value_name = "FILE")]
    pub ca: Option<std::path::PathBuf>,
    /// For wss:// with `[live] client_ca`: this client's certificate (PEM; with --key).
    #[arg(long, value_name = "FILE", requires = "key")]
    pub cert: Option<std::path::PathBuf>,
    /// The private key (PEM) of --cert.
    #[arg(long, value_name = "FILE", requires = "cert")]
    pub key: Option<std::path::PathBuf>,
    /// The live view's token (`[live] token_file`): its first line is sent as
    /// `Authorization: Bearer`. Without it, the environment's ROADLOG_LIVE_TOKEN.
    #[arg(long, value_name = "FILE")]
    pub token_file: Option<std::path::PathBuf>,
    /// Redraw at most this often, seconds.
    #[arg(long, default_value_t = 0.5)]
    pub interval_s: f64,
    /// Exit after this many screens (for scripts and tests).
    #[arg(long)]
    pub count: Option<u64>,
}

/// The environment variable `watch` takes the live view's token from.
pub const TOKEN_ENV: &str = "ROADLOG_LIVE_TOKEN";

pub fn run(a: WatchArgs) -> anyhow::Result<u8> {
    let url = ws_client::live_url(&a.url).map_err(|e| anyhow::anyhow!("{e}"))?;
    let shown = ws_client::shown_url(&url);
    for (given, flag) in [(a.ca.is_some(), "--ca"), (a.cert.is_some(), "--cert")] {
        if given && !url.starts_with("wss://") {
            anyhow::bail!("{flag} is for a wss:// live view; {shown} is not one");
        }
    }
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(watch(url, a))
}

/// The token to present: `--token-file`'s first line, else `ROADLOG_LIVE_TOKEN`.
fn client_token(a: &WatchArgs) -> anyhow::Result<Option<ws_client::ClientToken>> {
    if let Some(p) = &a.token_file {
        let t = crate::config::live_access::read_token_text("--token-file", p)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        return Ok(Some(ws_client::ClientToken(t)));
    }
    Ok(std::env::var(TOKEN_ENV)
        .ok()
        .map(|t| t.trim().to_string())
        .filter(|t| !t.is_empty())
        .map(ws_client::ClientToken))
}

async fn watch(url: String, a: WatchArgs) -> anyhow::Result<u8> {
    let tty = std::io::stdout().is_terminal();
    let mut view = View::default();
    let mut link = Link::NotYet("connecting".into());
    let mut screens = 0u64;
    let mut last = Instant::now() - Duration::from_secs(10);
    let interval = Duration::from_secs_f64(a.interval_s.max(0.05));
    let draw = |view: &View, link: &Link, screens: &mut u64| {
        let text = view.render(&ws_client::shown_url(&url), link);
        let mut out = std::io::stdout().lock();
        if tty {
            // Home, clear to the end, draw.
            let _ = write!(out, "\x1b[H\x1b[J{text}");
        } else {
            let _ = writeln!(out, "{text}");
        }
        let _ = out.flush();
        *screens += 1;
    };
    if tty {
        print!("\x1b[?25l\x1b[2J");
    }
    // One listener for the whole run: a Ctrl-C while reconnecting is not lost.
    use tokio::signal::unix::{SignalKind, signal};
    let mut sigint = signal(SignalKind::interrupt())?;
    let mut sigterm = signal(SignalKind::terminate())?;
    let token = client_token(&a)?;
    let result = loop {
        let identity = a.cert.as_deref().zip(a.key.as_deref());
        let tls = if a.ca.is_some() || identity.is_some() {
            Some(
                ws_client::client_tls(a.ca.as_deref(), identity)
                    .map_err(|e| anyhow::anyhow!("{e}"))?,
            )
        } else {
            None
        };
        let opts = ws_client::ClientOptions {
            tls,
            token: token.clone(),
        };
        let session = ws_client::session_opts(&url, opts, want, |e| {
            match e {
                Event::Info(info) => {
                    // A new connection: nothing of the last one stays on screen.
                    view = View::connected(info);
                    link = Link::Connected;
                }
                Event::Message(m) => {
                    link = Link::Connected;
                    view.update(m);
                }
            }
            if last.elapsed() >= interval {
                last = Instant::now();
                draw(&view, &link, &mut screens);
            }
            if a.count.is_some_and(|c| screens >= c) {
                Flow::Stop
            } else {
                Flow::Continue
            }
        });
        let ended = tokio::select! {
            r = session => r,
            _ = sigint.recv() => break Ok(0),
            _ = sigterm.recv() => break Ok(0),
        };
        let why = match ended {
            Ok(true) => break Ok(0),
            Ok(false) => "the daemon closed the connection".to_string(),
            Err(ConnectError {
                retry: false,
                message,
            }) => break Err(anyhow::anyhow!("{message}")),
            Err(e) => e.message,
        };
        link = match link {
            Link::NotYet(_) => Link::NotYet(why),
            _ => Link::Lost(why),
        };
        draw(&view, &link, &mut screens);
        if a.count.is_some_and(|c| screens >= c) {
            break Ok(0);
        }
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_secs(1)) => {}
            _ = sigint.recv() => break Ok(0),
            _ = sigterm.recv() => break Ok(0),
        }
    };
    if tty {
        println!("\x1b[?25h");
    }
    result
}
