//! What a config names is checked by `check-config` exactly as `run` checks it, and neither
//! believes it: certificate and key files that are devices, folders, the wrong kind or the
//! wrong pair, expired or not yet valid; endpoint URLs with impossible ports or a password
//! in them; regions that are not names; MQTT URLs that do not parse; a GNSS "device" that is
//! not a terminal. `check-config` reports each at its line and `run` refuses to start with
//! the same words (quickly, under an address-space limit), and no command panics.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A self-signed certificate and key valid from `from` to `to` days from now (`kind`: rsa or
/// ec), made by Python's `cryptography` (tests/py/make_cert.py).
fn cert(dir: &Path, name: &str, from: f64, to: f64, kind: &str) -> (PathBuf, PathBuf) {
    let (c, k) = (
        dir.join(format!("{name}.pem")),
        dir.join(format!("{name}.key")),
    );
    let out = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/make_cert.py"
        ))
        .args([&c, &k])
        .args([from.to_string(), to.to_string(), kind.to_string()])
        .output()
        .expect("python3 with cryptography (pip install moto brings it)");
    common::assert_success(&out);
    (c, k)
}

fn check_config(cfg: &Path) -> (i32, String) {
    // Under a 4 GiB address-space limit: `/dev/zero` as a certificate read without end.
    let out = common::bin_within(4096)
        .arg("check-config")
        .arg(cfg)
        .output()
        .unwrap();
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!said.contains("panicked"), "{said}");
    (out.status.code().unwrap_or(-1), said)
}

/// `run --config cfg` under a 4 GiB address-space limit: its exit code and stderr, or a
/// failure if it is still running after 30 s (it must refuse at once).
fn run_refuses(cfg: &Path) -> (i32, String) {
    let mut child = common::bin_within(4096)
        .args(["run", "--quiet", "--config"])
        .arg(cfg)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if t0.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "run --config {} did not refuse within 30 s: {}",
                cfg.display(),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!err.contains("panicked"), "{err}");
    (out.status.code().unwrap_or(-1), err)
}

fn config(dir: &Path, name: &str, body: &str) -> PathBuf {
    let p = dir.join(name);
    let text = format!(
        "[gnss]\ndevice = \"{}\"\n[recorder]\ndir = \"rec\"\n{body}",
        common::held_tty()
    );
    std::fs::write(&p, text).unwrap();
    p
}

fn live(cert: &Path, key: &Path) -> String {
    format!(
        "[live]\nbind = \"127.0.0.1:0\"\ntls_cert = \"{}\"\ntls_key = \"{}\"\n",
        cert.display(),
        key.display()
    )
}

#[test]
fn the_live_views_certificate_and_key_are_checked_the_same_by_check_config_and_run() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let (good_c, good_k) = cert(dir, "good", -1.0, 365.0, "rsa");
    let (_, other_k) = cert(dir, "other", -1.0, 365.0, "rsa");
    let (_, ec_k) = cert(dir, "ec", -1.0, 365.0, "ec");
    let (old_c, old_k) = cert(dir, "expired", -10.0, -1.0, "rsa");
    let (new_c, new_k) = cert(dir, "future", 5.0, 100.0, "rsa");
    let none = dir.join("missing.pem");
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "zero",
            live(Path::new("/dev/zero"), &good_k),
            "a character device, not a regular file",
        ),
        (
            "urandom",
            live(&good_c, Path::new("/dev/urandom")),
            "a character device, not a regular file",
        ),
        ("pair", live(&good_c, &other_k), "do not go together"),
        ("ec", live(&good_c, &ec_k), "do not go together"),
        (
            "key-as-cert",
            live(&good_k, &good_k),
            "holds a private key, not a certificate",
        ),
        (
            "cert-as-key",
            live(&good_c, &good_c),
            "holds a certificate, not a private key",
        ),
        ("missing", live(&none, &good_k), "cannot read"),
        ("folder", live(dir, &good_k), "a folder, not a regular file"),
        (
            "empty",
            "[live]\nbind = \"127.0.0.1:0\"\ntls_cert = \"\"\ntls_key = \"good.key\"\n".into(),
            "a folder, not a regular file",
        ),
        (
            "expired",
            live(&old_c, &old_k),
            "the certificate expired on",
        ),
        (
            "future",
            live(&new_c, &new_k),
            "the certificate is not valid before",
        ),
    ];
    for (name, body, said) in cases {
        let cfg = config(dir, &format!("{name}.toml"), &body);
        let (code, out) = check_config(&cfg);
        assert_eq!(code, 1, "{name}: check-config: {out}");
        assert!(out.contains(said), "{name}: check-config: {out}");
        let (code, err) = run_refuses(&cfg);
        assert_eq!(code, 1, "{name}: run: {err}");
        assert!(err.contains(said), "{name}: run: {err}");
    }
    // A good pair is fine; one that expires within 30 days is a warning with the days left.
    let (code, out) = check_config(&config(dir, "ok.toml", &live(&good_c, &good_k)));
    assert_eq!(code, 0, "{out}");
    assert!(!out.contains("warning"), "{out}");
    let (soon_c, soon_k) = cert(dir, "soon", -1.0, 10.5, "rsa");
    let (code, out) = check_config(&config(dir, "soon.toml", &live(&soon_c, &soon_k)));
    assert_eq!(code, 0, "{out}");
    assert!(
        out.contains("warning: [live] tls_cert") && out.contains("(in 10 days)"),
        "{out}"
    );
}

/// An `[upload]` section with `endpoint` and `region` as given.
fn upload(endpoint: &str, region: &str) -> String {
    format!(
        "[upload]\nendpoint = {endpoint:?}\nregion = {region:?}\nbucket = \"fleet\"\nvehicle_id = \"rick-03\"\ncredentials_file = \"s3.key\"\n"
    )
}

#[test]
fn urls_and_regions_are_checked_before_any_library_sees_them() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    std::fs::write(
        dir.join("s3.key"),
        "access_key_id = AKIA1\nsecret_access_key = s3cr3t\n",
    )
    .unwrap();
    std::fs::create_dir_all(dir.join("rec")).unwrap();
    let cases = [
        (
            "port",
            upload("http://127.0.0.1:99999", "us-east-1"),
            "upload.endpoint",
            "not a URL",
        ),
        (
            "userinfo",
            upload("http://box:EndpointPw-777@127.0.0.1:27199", "us-east-1"),
            "upload.endpoint",
            "user name or password",
        ),
        (
            "region-header",
            upload("http://127.0.0.1:27199", "us-east-1\nX-Evil: 1"),
            "upload.region",
            "not a region name",
        ),
        (
            "region-empty",
            upload("http://127.0.0.1:27199", ""),
            "upload.region",
            "not a region name",
        ),
        (
            "mqtt",
            "[mqtt]\nurl = \"mqtt://[::1\"\nvehicle_id = \"r1\"\n".to_string(),
            "mqtt.url",
            "not a URL",
        ),
    ];
    for (name, body, key, said) in cases {
        let cfg = config(dir, &format!("{name}.toml"), &body);
        let (code, out) = check_config(&cfg);
        assert_eq!(code, 1, "{name}: {out}");
        assert!(
            out.contains(&format!("{key}: ")) && out.contains(said),
            "{name}: {out}"
        );
        assert!(
            !out.contains("EndpointPw-777"),
            "{name}: the password is shown: {out}"
        );
        let (code, err) = run_refuses(&cfg);
        assert_eq!(code, 1, "{name}: run: {err}");
        assert!(!err.contains("EndpointPw-777"), "{name}: {err}");
        if name == "port" || name == "userinfo" {
            let r = common::bin()
                .args(["upload", "--config"])
                .arg(&cfg)
                .arg(dir.join("rec"))
                .output()
                .unwrap();
            let e = String::from_utf8_lossy(&r.stderr);
            assert_eq!(r.status.code(), Some(1), "{name} upload: {e}");
            assert!(
                !e.contains("panicked") && !e.contains("EndpointPw-777"),
                "{e}"
            );
        }
    }
    // The commands that take an endpoint on their command line check it the same way.
    let creds = dir.join("s3.key");
    let out = dir.join("lake");
    for args in [
        vec!["fleet", "summary", "s3://fleet/study"],
        vec!["analyze", "s3://fleet/study/raw/x.mcap"],
        vec![
            "index",
            "s3://fleet/study/raw/",
            "--out",
            out.to_str().unwrap(),
        ],
    ] {
        for endpoint in [
            "http://127.0.0.1:99999",
            "http://u:EndpointPw-777@127.0.0.1:1",
        ] {
            let r = common::bin()
                .args(&args)
                .args(["--endpoint", endpoint, "--credentials"])
                .arg(&creds)
                .output()
                .unwrap();
            let e = String::from_utf8_lossy(&r.stderr);
            assert_eq!(r.status.code(), Some(1), "{args:?} {endpoint}: {e}");
            assert!(e.contains("S3 endpoint"), "{args:?}: {e}");
            assert!(
                !e.contains("panicked") && !e.contains("EndpointPw-777"),
                "{args:?}: {e}"
            );
        }
    }
}

#[test]
fn check_config_and_run_agree_on_mqtt_files_backlog_and_the_gnss_device() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let (ca, ca_key) = cert(dir, "ca", -1.0, 365.0, "rsa");
    let mqtt = |extra: &str| {
        format!("[mqtt]\nurl = \"mqtts://127.0.0.1:8883\"\nvehicle_id = \"r1\"\n{extra}")
    };
    let cases = [
        (
            "client-without-ca",
            mqtt(&format!(
                "client_cert = {:?}\nclient_key = {:?}\n",
                ca, ca_key
            )),
            "client_cert needs ca_file",
        ),
        (
            "ca-is-a-key",
            mqtt(&format!("ca_file = {:?}\n", ca_key)),
            "holds a private key, not a certificate",
        ),
        (
            "backlog-0",
            "[live]\nbind = \"127.0.0.1:0\"\nbacklog = 0\n".to_string(),
            "live.backlog",
        ),
        (
            "backlog-huge",
            "[live]\nbind = \"127.0.0.1:0\"\nbacklog = 10000000000\n".to_string(),
            "live.backlog",
        ),
    ];
    for (name, body, said) in cases {
        let cfg = config(dir, &format!("{name}.toml"), &body);
        let (code, out) = check_config(&cfg);
        assert_eq!(code, 1, "{name}: {out}");
        assert!(out.contains(said), "{name}: {out}");
        let (code, err) = run_refuses(&cfg);
        assert_eq!(code, 1, "{name}: run: {err}");
        assert!(err.contains(said), "{name}: run: {err}");
    }
    // /dev/null is a character device but no terminal: refused by both, not retried forever.
    let cfg = dir.join("null.toml");
    std::fs::write(
        &cfg,
        "[gnss]\ndevice = \"/dev/null\"\n[recorder]\ndir = \"rec\"\n",
    )
    .unwrap();
    let (code, out) = check_config(&cfg);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("not a terminal"), "{out}");
    let (code, err) = run_refuses(&cfg);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("not a terminal"), "{err}");
}
