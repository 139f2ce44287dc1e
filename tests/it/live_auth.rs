//! Who may watch the live view, with real clients: a token (`[live] token_file`, demo's
//! `--live-token-file`) carried in the URL's query or an `Authorization: Bearer` header by
//! Python `websockets`, the npm `@foxglove/ws-protocol` client and `roadlog watch`; a
//! guesser slowed while a right client elsewhere gets in; client certificates from
//! `[live] client_ca` checked in the TLS handshake (Python's `ssl` as the independent
//! client); a reachable address refused at start without either; the recording unchanged.

use crate::common;

use common::Daemon;
use common::bin;
use roadlog::runtime::ws_client::{self, Event, Flow};
use roadlog::sinks::live_auth::MAX_FAILURES;
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Stdio};

/// A random token in `DIR/live.token` (mode 0600); returns the token and the file.
fn token_file(dir: &Path) -> (String, std::path::PathBuf) {
    use std::os::unix::fs::PermissionsExt;
    let token = common::random_token();
    let p = dir.join("live.token");
    std::fs::write(&p, format!("{token}\n")).unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
    (token, p)
}

/// `roadlog demo` with a token on an ephemeral loopback port; returns it and its URL.
fn demo_with_token(dir: &Path, token: &Path, extra: &[&str]) -> (Daemon, String) {
    let mut child = bin()
        .args([
            "demo",
            "--quiet",
            "--live",
            "127.0.0.1:0",
            "--live-token-file",
        ])
        .arg(token)
        .arg("--out")
        .arg(dir.join("rec"))
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let url = common::live_url(&mut child);
    (Daemon(child), url)
}

/// tests/py/live_auth_client.py with `args`, its one line of JSON.
fn py(args: &[&str]) -> Value {
    let out = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/live_auth_client.py"
        ))
        .args(args)
        .output()
        .expect("python3 with websockets (pip install websockets==15.0.1)");
    serde_json::from_slice(&out.stdout).unwrap_or_else(|_| panic!("{}", common::output_text(&out)))
}

/// `roadlog watch URL --count 2` with `args` and `env`.
fn watch(url: &str, args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    bin()
        .args(["watch", url, "--count", "2", "--interval-s", "0.2"])
        .args(args)
        .env_remove(roadlog::commands::watch::TOKEN_ENV)
        .envs(env.iter().copied())
        .output()
        .unwrap()
}

#[test]
fn only_clients_that_carry_the_token_get_in() {
    let t = tempfile::tempdir().unwrap();
    let (token, file) = token_file(t.path());
    let (_demo, url) = demo_with_token(t.path(), &file, &["--speedup", "5", "--duration", "600s"]);
    let with_query = format!("{url}/?token={token}");
    // Python websockets: none, a wrong one, then the right one in the query and as Bearer.
    let none = py(&["try", &url]);
    assert_eq!(none["status"], 401, "{none}");
    assert!(
        none["body"].as_str().unwrap().starts_with("token refused"),
        "{none}"
    );
    let wrong = py(&["try", &format!("{url}/?token={}", &token[1..])]);
    assert_eq!(wrong["status"], 401, "{wrong}");
    for v in [py(&["try", &with_query]), py(&["try", &url, &token])] {
        assert_eq!(v["status"], 101, "{v}");
        assert!(v["server"].as_str().unwrap().starts_with("roadlog"), "{v}");
        assert!((v["latitude"].as_f64().unwrap() - 12.97).abs() < 0.1, "{v}");
    }
    // The npm Foxglove client carries the token in the URL, as the Foxglove app does.
    let js = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/js/legacy_client.js");
    let node = |u: &str| {
        Command::new("node")
            .arg(&js)
            .arg(u)
            .output()
            .expect("node runs")
    };
    let out = node(&with_query);
    let v: Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
    assert!(
        out.status.success() && v["fixes"] == 5,
        "{}",
        common::output_text(&out)
    );
    let out = node(&url);
    assert!(
        !out.status.success(),
        "the npm client got in without the token"
    );
    // `roadlog watch`: refused without it (one line, exit 1), in with the file or the env.
    let w = watch(&url, &[], &[]);
    let err = String::from_utf8_lossy(&w.stderr);
    assert_eq!(w.status.code(), Some(1), "{err}");
    assert!(
        err.contains("token refused") && err.contains("--token-file"),
        "{err}"
    );
    let w = watch(&url, &["--token-file", file.to_str().unwrap()], &[]);
    let screen = common::output_text(&w);
    assert!(
        w.status.success() && screen.contains("connected to roadlog"),
        "{screen}"
    );
    let w = watch(&url, &[], &[(roadlog::commands::watch::TOKEN_ENV, &token)]);
    assert!(w.status.success(), "{}", common::output_text(&w));
    // A URL with the token is shown without it.
    let w = watch(&with_query, &[], &[]);
    let screen = common::output_text(&w);
    assert!(
        w.status.success() && screen.contains("?token=…"),
        "{screen}"
    );
    assert!(!screen.contains(&token), "watch showed the token");
    // The refusals are counted on the live status: none, wrong, npm and watch without.
    let live = py(&["status", &with_query, "127.0.0.1"]);
    let failures = live["counters"]["auth_failures"].as_f64().unwrap();
    assert!(failures >= 4.0, "{live}");
    assert!(
        live["detail"]
            .as_str()
            .unwrap()
            .ends_with("who may watch: token"),
        "{live}"
    );
    assert!(!live.to_string().contains(&token));
}

#[test]
fn a_guesser_waits_while_a_right_client_elsewhere_gets_in() {
    let t = tempfile::tempdir().unwrap();
    let (token, file) = token_file(t.path());
    let (_demo, url) = demo_with_token(t.path(), &file, &["--speedup", "1", "--duration", "600s"]);
    let good = format!("{url}/?token={token}");
    // 1 000 wrong tokens from 127.0.0.1, 20 at a time; the right one from 127.0.0.2.
    let v = py(&["guess", &url, "1000", &good]);
    eprintln!("1 000 wrong tokens: {v}");
    let count = |k: &str| v["counts"][k].as_u64().unwrap_or(0);
    // Checked: at most the ten a minute, and those already in flight when the tenth failed.
    assert!(count("401") >= MAX_FAILURES as u64, "{v}");
    assert!(count("401") <= MAX_FAILURES as u64 + 20, "{v}");
    assert!(count("429") >= 900, "{v}");
    assert_eq!(count("401") + count("429") + count("None"), 1000, "{v}");
    let right = &v["right_client"];
    assert_eq!(right["status"], 101, "{v}");
    assert_eq!(right["during_the_guessing"], true, "{v}");
    // The guesser's address still waits, even with the right token; others do not.
    let again = py(&["try", &good]);
    assert_eq!(again["status"], 429, "{again}");
    let live = py(&["status", &good, "127.0.0.3"]);
    let c = &live["counters"];
    assert_eq!(
        c["auth_failures"].as_f64(),
        Some(count("401") as f64),
        "{live}"
    );
    assert!(c["auth_throttled"].as_f64().unwrap() >= 900.0, "{live}");
}

/// The daemon on a pty with a `wss://` live view that wants client certificates.
fn tls_daemon(dir: &Path, certs: &Path) -> (Daemon, String) {
    use serialport::SerialPort;
    let (_master, slave) = common::pty_pair();
    let live = format!(
        "[live]\nbind = \"127.0.0.1:0\"\ntls_cert = \"{c}/live.pem\"\n\
         tls_key = \"{c}/live.key\"\nclient_ca = \"{c}/ca.pem\"\n",
        c = certs.display()
    );
    let cfg = common::pty_daemon_config(dir, &slave.name().unwrap(), "vbox3i", &live);
    let (d, url, _) = run_daemon(&cfg);
    (d, url)
}

/// `roadlog run --config CFG`: the daemon, its live URL and its stderr as it comes.
fn run_daemon(cfg: &Path) -> (Daemon, String, common::Log) {
    let mut child = common::spawn_run(cfg);
    let (url, log) = common::live_url_keeping_log(&mut child);
    (Daemon(child), url, log)
}

#[test]
fn only_certificates_from_the_client_ca_get_in() {
    let t = tempfile::tempdir().unwrap();
    let certs = t.path().join("certs");
    common::certs::test_ca(&certs);
    common::certs::signed_cert(&certs, "live", "127.0.0.1", Some("IP:127.0.0.1"));
    common::certs::signed_cert(&certs, "client", "laptop", None);
    common::certs::dated_client_cert(&certs, "expired", -3, -1);
    common::certs::dated_client_cert(&certs, "fresh", -1, 1);
    let other = t.path().join("other");
    common::certs::test_ca(&other);
    common::certs::signed_cert(&other, "client", "laptop", None);
    let (_d, url) = tls_daemon(t.path(), &certs);
    assert!(url.starts_with("wss://127.0.0.1:"), "{url}");
    let port = url.rsplit(':').next().unwrap().to_string();
    let ca = certs.join("ca.pem");
    let upgrade = |pair: Option<(&Path, &str)>| {
        let mut c = Command::new("python3");
        c.arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/tls_upgrade.py"
        ));
        c.arg(&port).arg(&ca);
        if let Some((dir, name)) = pair {
            c.arg(dir.join(format!("{name}.pem")));
            c.arg(dir.join(format!("{name}.key")));
        }
        let out = c.output().unwrap();
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    };
    let right = upgrade(Some((&certs, "client")));
    assert!(
        right.starts_with("HTTP/1.1 101"),
        "the CA's client: {right}"
    );
    for (what, pair) in [
        ("no certificate", None),
        ("another CA's", Some((other.as_path(), "client"))),
        ("an expired one", Some((certs.as_path(), "expired"))),
    ] {
        let got = upgrade(pair);
        eprintln!("{what}: {got}");
        assert!(got.starts_with("refused"), "{what} got in: {got}");
    }
    // `roadlog watch --cert --key` gets in; without them it says why, once, exit 1.
    let cert = certs.join("client.pem");
    let key = certs.join("client.key");
    let w = watch(
        &url,
        &[
            "--ca",
            ca.to_str().unwrap(),
            "--cert",
            cert.to_str().unwrap(),
            "--key",
            key.to_str().unwrap(),
        ],
        &[],
    );
    let screen = common::output_text(&w);
    assert!(
        w.status.success() && screen.contains("connected to roadlog"),
        "{screen}"
    );
    let w = watch(&url, &["--ca", ca.to_str().unwrap()], &[]);
    let err = String::from_utf8_lossy(&w.stderr);
    assert_eq!(w.status.code(), Some(1), "{err}");
    assert!(err.contains("refused this client's certificate"), "{err}");
    // Counted: three Python clients and the watch without a certificate.
    let tls = ws_client::client_tls(Some(&ca), Some((&cert, &key))).unwrap();
    let mut live = Value::Null;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(ws_client::session_with(
        &url,
        Some(tls),
        |t| t == "/roadlog/status",
        |e| {
            if let Event::Message(m) = e {
                let v = common::payload_json(&m.topic, &m.data);
                if v["component"] == "live" {
                    live = v;
                    return Flow::Stop;
                }
            }
            Flow::Continue
        },
    ))
    .unwrap();
    assert!(
        live["counters"]["auth_failures"].as_f64().unwrap() >= 4.0,
        "{live}"
    );
    assert!(
        live["detail"]
            .as_str()
            .unwrap()
            .ends_with("client certificate"),
        "{live}"
    );
}

/// `roadlog ARGS` run to its end (it must not start serving).
fn refused(args: &[&str], cfg: Option<&Path>) -> (i32, String) {
    let mut c = bin();
    c.args(args);
    if let Some(p) = cfg {
        c.arg(p);
    }
    let out = c.stdin(Stdio::null()).output().unwrap();
    (out.status.code().unwrap_or(-1), common::output_text(&out))
}

#[test]
fn a_reachable_address_without_a_token_or_certificates_is_refused_at_start() {
    let t = tempfile::tempdir().unwrap();
    let cfg = t.path().join("roadlog.toml");
    let base = format!(
        "[gnss]\ndevice = \"{}\"\n[recorder]\ndir = \"rec\"\n",
        common::held_tty()
    );
    std::fs::write(&cfg, format!("{base}[live]\nbind = \"0.0.0.0:0\"\n")).unwrap();
    let (code, out) = refused(&["check-config"], Some(&cfg));
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains(":6:8: live.bind: the live view on 0.0.0.0:0 would let anyone"),
        "{out}"
    );
    let (code, out) = refused(&["run", "--quiet", "--config"], Some(&cfg));
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("token_file") && !out.contains("live view: ws"),
        "{out}"
    );
    // A loopback config, but --live on every address.
    std::fs::write(&cfg, format!("{base}[live]\nbind = \"127.0.0.1:0\"\n")).unwrap();
    let (code, out) = refused(
        &["run", "--quiet", "--live", "0.0.0.0:0", "--config"],
        Some(&cfg),
    );
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("would let anyone") && out.contains("(--live)"),
        "{out}"
    );
    let (code, out) = refused(
        &["demo", "--live", "0.0.0.0:0", "--duration", "1s", "--out"],
        Some(&t.path().join("d")),
    );
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("--live-token-file"), "{out}");
    // On purpose: it serves, and says so in the log and on the status.
    std::fs::write(
        &cfg,
        format!("{base}[live]\nbind = \"0.0.0.0:0\"\nallow_anyone = true\n"),
    )
    .unwrap();
    let (_d, url, log) = run_daemon(&cfg);
    let port = url.rsplit(':').next().unwrap();
    let live = py(&["status", &format!("ws://127.0.0.1:{port}"), "127.0.0.1"]);
    assert_eq!(live["counters"]["open_to_anyone"], 1.0, "{live}");
    assert!(
        live["detail"].as_str().unwrap().contains("anyone"),
        "{live}"
    );
    assert!(
        log.lock().unwrap().contains("open to anyone"),
        "{}",
        log.lock().unwrap()
    );
}

#[test]
fn check_config_judges_the_token_without_showing_it() {
    use std::os::unix::fs::PermissionsExt;
    let t = tempfile::tempdir().unwrap();
    let cfg = t.path().join("roadlog.toml");
    let text = "[live]\nbind = \"127.0.0.1:8765\"\ntoken_file = \"live.token\"\n";
    std::fs::write(&cfg, text).unwrap();
    let check = || refused(&["check-config"], Some(&cfg));
    let (code, out) = check();
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains(":3:14:") && out.contains("cannot read"),
        "{out}"
    );
    let tok = t.path().join("live.token");
    for (weak, says) in [
        ("8d3f0a1c9b2e4d7f", "64 bits"),
        ("", "empty"),
        ("correct horse battery staple", "characters other than"),
        (&"ab".repeat(40), "2 different"),
    ] {
        std::fs::write(&tok, format!("{weak}\n")).unwrap();
        std::fs::set_permissions(&tok, std::fs::Permissions::from_mode(0o600)).unwrap();
        let (code, out) = check();
        assert_eq!(code, 1, "{weak}: {out}");
        assert!(out.contains(says), "{weak}: {out}");
        assert!(
            weak.is_empty() || !out.contains(weak),
            "the token is shown: {out}"
        );
    }
    let (token, _) = token_file(t.path());
    let (code, out) = check();
    assert_eq!(code, 0, "{out}");
    std::fs::set_permissions(&tok, std::fs::Permissions::from_mode(0o644)).unwrap();
    let (code, out) = check();
    assert_eq!(code, 0, "{out}");
    assert!(
        out.contains("warning") && out.contains("readable by every user"),
        "{out}"
    );
    assert!(!out.contains(&token));
    // client_ca without TLS: the handshake that would check it does not happen.
    std::fs::write(&cfg, format!("{text}client_ca = \"ca.pem\"\n")).unwrap();
    let (code, out) = check();
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("live.client_ca") && out.contains("tls_cert"),
        "{out}"
    );
}

#[test]
fn refused_and_admitted_clients_leave_the_recording_as_it_was() {
    let args = [
        "--duration",
        "120s",
        "--seed",
        "3",
        "--start-unix-s",
        "1765000000",
    ];
    let with = tempfile::tempdir().unwrap();
    let (token, file) = token_file(with.path());
    let mut a = args.to_vec();
    a.extend(["--speedup", "5"]);
    let (mut demo, url) = demo_with_token(with.path(), &file, &a);
    // A guesser and a right client while it records.
    let v = py(&["guess", &url, "200", &format!("{url}/?token={token}")]);
    assert_eq!(v["right_client"]["status"], 101, "{v}");
    assert!(demo.0.wait().unwrap().success());
    let without = tempfile::tempdir().unwrap();
    let out = bin()
        .args([
            "demo",
            "--quiet",
            "--live",
            "127.0.0.1:0",
            "--speedup",
            "max",
            "--out",
        ])
        .arg(without.path().join("rec"))
        .args(args)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", common::output_text(&out));
    let (x, y) = (
        common::topic_counts(&with.path().join("rec")),
        common::topic_counts(&without.path().join("rec")),
    );
    assert!(x["/gnss/fields"] >= 11_000, "{x:?}");
    assert_eq!(x, y, "the live view's clients changed what was recorded");
}

/// Files the live view's set-up names are read bounded, under a 4 GiB address-space limit:
/// `token_file = "/dev/zero"` is refused by `check-config`, and `watch --ca /dev/zero`
/// (or `--cert`, `--key`) says so in one line instead of reading without end.
#[test]
fn the_live_views_files_are_read_bounded() {
    let t = tempfile::tempdir().unwrap();
    let cfg = t.path().join("roadlog.toml");
    std::fs::write(
        &cfg,
        "[live]\nbind = \"127.0.0.1:8765\"\ntoken_file = \"/dev/zero\"\n",
    )
    .unwrap();
    let o = common::bin_within(4096)
        .arg("check-config")
        .arg(&cfg)
        .output()
        .unwrap();
    let text = common::output_text(&o);
    assert_eq!(o.status.code(), Some(1), "{text}");
    assert!(
        text.contains("token_file") && text.contains("/dev/zero"),
        "{text}"
    );
    for flags in [
        vec!["--ca", "/dev/zero"],
        vec!["--cert", "/dev/zero", "--key", "/dev/zero"],
    ] {
        let o = common::bin_within(4096)
            .args(["watch", "wss://127.0.0.1:9", "--count", "1"])
            .args(&flags)
            .output()
            .unwrap();
        let text = common::output_text(&o);
        assert_eq!(o.status.code(), Some(1), "{flags:?}: {text}");
        assert!(
            text.contains(flags[0]) && text.contains("/dev/zero"),
            "{text}"
        );
    }
}
