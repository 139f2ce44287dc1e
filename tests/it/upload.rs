//! The fleet upload against a real S3 server (SeaweedFS on 127.0.0.1), checked with an
//! independent client (boto3): every object byte-identical to its file, at its deterministic
//! key, once; a killed upload resumed; wrong credentials and a missing bucket keep the file.

use crate::common;
use common::s3::upload;
use common::s3::{self, SeaweedFs};
use common::{bin, mcaps, output_text as text};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn sha256(p: &Path) -> String {
    roadlog::upload::transfer::sha256_file(p).unwrap()
}

/// The bucket holds exactly `files`, each once, byte-identical, with its SHA-256 as metadata,
/// at `study/raw/vehicle=rick-07/date=2025-12-15/NAME` (the demo started 2025-12-15 12:00 UTC).
fn assert_bucket_holds(s: &SeaweedFs, files: &[(String, u64, String)]) {
    assert_holds_at(&s.endpoint(), files);
}

fn assert_holds_at(endpoint: &str, files: &[(String, u64, String)]) {
    // The raw objects; the derived lake parts beside them (`[upload] derived_tables`, on by
    // default) are the lake tests' subject, and carry no SHA-256 metadata.
    let (objs, open) = s3::objects_at(endpoint, "study/raw/");
    let mut got: Vec<(String, u64, String)> = objs
        .iter()
        .map(|o| {
            assert_eq!(o["metadata"]["sha256"], o["sha256"], "{o}");
            (
                o["key"].as_str().unwrap().to_string(),
                o["size"].as_u64().unwrap(),
                o["sha256"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    got.sort();
    let mut want: Vec<(String, u64, String)> = files
        .iter()
        .map(|(name, size, sha)| {
            (
                format!("study/raw/vehicle=rick-07/date=2025-12-15/{name}"),
                *size,
                sha.clone(),
            )
        })
        .collect();
    want.sort();
    assert_eq!(got, want);
    assert_eq!(open, 0, "multipart uploads left open");
}

fn described(files: &[PathBuf]) -> Vec<(String, u64, String)> {
    files
        .iter()
        .map(|f| {
            (
                f.file_name().unwrap().to_string_lossy().into_owned(),
                f.metadata().unwrap().len(),
                sha256(f),
            )
        })
        .collect()
}

#[test]
fn every_file_lands_once_byte_identical_and_a_rerun_adds_nothing() {
    let t = tempfile::tempdir().unwrap();
    let s = SeaweedFs::start(&t.path().join("s3"));
    let files = s3::recordings(t.path());
    assert_eq!(files.len(), 3);
    let want = described(&files);
    let cfg = s3::upload_config(t.path(), &s.endpoint(), "");
    let rec = t.path().join("rec");

    let o = upload(&cfg, &[&rec]);
    assert!(o.status.success(), "{}", text(&o));
    let out = text(&o);
    assert!(out.contains("uploaded in 2 parts"), "{out}");
    assert_eq!(out.matches(": uploaded").count(), 3, "{out}");
    assert_bucket_holds(&s, &want);

    // Again: the markers say done, nothing is sent; each file says so (it said only
    // "nothing to upload").
    let o = upload(&cfg, &[&rec]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        text(&o).matches(": already uploaded").count(),
        3,
        "{}",
        text(&o)
    );
    assert!(text(&o).contains("nothing new to upload"), "{}", text(&o));
    // Without the markers (a new SD card with the old files, a laptop backfill): HEAD finds
    // each object with the same size and SHA-256, and no second copy is made.
    std::fs::remove_dir_all(rec.join(".upload")).unwrap();
    let o = upload(&cfg, &[&rec]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        text(&o).matches("already in the bucket").count(),
        3,
        "{}",
        text(&o)
    );
    assert_bucket_holds(&s, &want);
}

#[test]
fn a_different_file_under_a_used_name_keeps_both_objects() {
    let t = tempfile::tempdir().unwrap();
    let s = SeaweedFs::start(&t.path().join("s3"));
    let files = s3::recordings(t.path());
    let small = files.last().unwrap().clone();
    let cfg = s3::upload_config(t.path(), &s.endpoint(), "");
    let o = upload(&cfg, &[&small]);
    assert!(o.status.success(), "{}", text(&o));
    // The folder is wiped and a new recording gets the same name (same session number).
    let first = described(std::slice::from_ref(&small));
    std::fs::remove_dir_all(small.parent().unwrap().join(".upload")).unwrap();
    let mut bytes = std::fs::read(&small).unwrap();
    let n = bytes.len();
    bytes[n / 2] ^= 0x55; // another file's bytes (the HEAD sees another SHA-256)
    std::fs::write(&small, &bytes).unwrap();
    let o = upload(&cfg, &[&small]);
    assert!(o.status.success(), "{}", text(&o));
    let sha = sha256(&small);
    let name = small
        .file_name()
        .unwrap()
        .to_string_lossy()
        .replace(".mcap", &format!(".{}.mcap", &sha[..12]));
    let mut want = first;
    want.push((name, n as u64, sha));
    assert_bucket_holds(&s, &want);
}

#[test]
fn a_killed_multipart_upload_resumes_after_its_acknowledged_parts() {
    let t = tempfile::tempdir().unwrap();
    let s = SeaweedFs::start(&t.path().join("s3"));
    let files = s3::recordings(t.path());
    let big = files[0].clone();
    assert!(big.metadata().unwrap().len() > 5 << 20);
    // 20 Mbit/s: the second 5 MiB part waits about 2 s behind the first.
    let cfg = s3::upload_config(t.path(), &s.endpoint(), "max_kbps = 20000\n");
    // Killed once the journal holds the first acknowledged part.
    let journal = s3::upload_killed_after_first_part(&cfg, &big);
    let (objs, open) = s.objects("study/");
    assert!(objs.is_empty(), "{objs:?}");
    assert_eq!(open, 1, "the killed upload is still open on the server");

    let o = upload(&cfg, &[&big]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("uploaded in 2 parts (1 resumed)"),
        "{}",
        text(&o)
    );
    assert_bucket_holds(&s, &described(&[big]));
    assert!(!journal.exists());
}

#[test]
fn wrong_credentials_and_a_missing_bucket_keep_the_file_and_exit_3() {
    let t = tempfile::tempdir().unwrap();
    let s = SeaweedFs::start(&t.path().join("s3"));
    let files = s3::recordings(t.path());
    let small = files.last().unwrap().clone();
    let before = sha256(&small);

    let cfg = s3::upload_config(t.path(), &s.endpoint(), "delete_after_upload = true\n");
    std::fs::write(
        t.path().join("s3.key"),
        format!(
            "access_key_id = {}\nsecret_access_key = wrong\n",
            s3::KEY_ID
        ),
    )
    .unwrap();
    let o = upload(&cfg, &[&small]);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert!(text(&o).contains("not uploaded"), "{}", text(&o));
    // One line that says what to check, the server's answer once (it was repeated three
    // times, and credentials_file was not named).
    let said = text(&o);
    assert_eq!(said.matches("403 Forbidden").count(), 1, "{said}");
    assert!(said.contains("credentials_file"), "{said}");
    assert!(
        !text(&o).contains("wrong\n"),
        "the secret was printed: {}",
        text(&o)
    );
    assert_eq!(sha256(&small), before);

    let cfg = s3::upload_config(t.path(), &s.endpoint(), "delete_after_upload = true\n");
    let text_cfg = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("bucket = \"fleet\"", "bucket = \"no-such-bucket\"");
    std::fs::write(&cfg, text_cfg).unwrap();
    let o = upload(&cfg, &[&small]);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert_eq!(sha256(&small), before);

    // Right bucket: uploaded, verified, and only then deleted.
    let cfg = s3::upload_config(t.path(), &s.endpoint(), "delete_after_upload = true\n");
    let want = described(std::slice::from_ref(&small));
    let o = upload(&cfg, &[&small]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("local file deleted"), "{}", text(&o));
    assert!(!small.exists());
    assert_bucket_holds(&s, &want);
}

#[test]
fn the_server_restarted_mid_upload_is_resumed_by_the_next_run() {
    let t = tempfile::tempdir().unwrap();
    let mut s = SeaweedFs::start(&t.path().join("s3"));
    let files = s3::recordings(t.path());
    let cfg = s3::upload_config(t.path(), &s.endpoint(), "max_kbps = 20000\n");
    let rec = t.path().join("rec");
    let child = bin()
        .arg("upload")
        .arg(&rec)
        .arg("--config")
        .arg(&cfg)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    s.kill();
    let out = child.wait_with_output().unwrap();
    let first = String::from_utf8_lossy(&out.stdout).into_owned();
    assert_eq!(out.status.code(), Some(3), "{first}");
    s.restart();
    let o = upload(&cfg, &[&rec]);
    assert!(o.status.success(), "{}{}", first, text(&o));
    assert_bucket_holds(&s, &described(&files));
}

/// `roadlog run` with `[upload]` (its key from `$CREDENTIALS_DIRECTORY`, as systemd's
/// `LoadCredential=` gives it): a file closed by SIGHUP is uploaded while recording goes on, the event and the uploader's status reach the live view and the next file, the last
/// file goes at the stop, and the secret is in no recording and no live message.
#[test]
fn the_daemon_uploads_closed_files_reports_them_and_never_shows_the_secret() {
    use roadlog::runtime::ws_client::{self, Flow};
    use serialport::SerialPort;
    let t = tempfile::tempdir().unwrap();
    let s = SeaweedFs::start(&t.path().join("s3"));
    let (_master, slave) = common::pty_pair();
    let device = slave.name().unwrap();
    let cfg = s3::upload_config(t.path(), &s.endpoint(), "");
    let text_cfg = std::fs::read_to_string(&cfg).unwrap().replace(
        "[recorder]\ndir = \"rec\"\n",
        &format!(
            "[gnss]\ndevice = \"{device}\"\nprotocol = \"vbox3i\"\n\
             [recorder]\ndir = \"rec\"\nflush_interval_s = 0.5\n[live]\nbind = \"127.0.0.1:0\"\n"
        ),
    );
    std::fs::write(&cfg, text_cfg).unwrap();
    // The key as systemd's LoadCredential= hands it over: in $CREDENTIALS_DIRECTORY only.
    let creds = t.path().join("credentials");
    std::fs::create_dir(&creds).unwrap();
    std::fs::rename(t.path().join("s3.key"), creds.join("s3.key")).unwrap();
    let mut child = common::run_command(&cfg)
        .env("CREDENTIALS_DIRECTORY", &creds)
        .spawn()
        .unwrap();
    let url = common::live_url(&mut child);
    drop(slave);
    let pid = child.id() as i32;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let (mut uploaded_event, mut upload_status, mut secret_seen) = (None, false, false);
    let t0 = Instant::now();
    let mut hup_sent = false;
    rt.block_on(ws_client::run(
        &url,
        |topic| topic == "/roadlog/status" || topic == "/roadlog/events",
        |m| {
            if !hup_sent {
                // Subscribed: close the first file.
                hup_sent = true;
                std::thread::sleep(Duration::from_millis(1500));
                unsafe { libc::kill(pid, libc::SIGHUP) };
            }
            let body = String::from_utf8_lossy(&m.data).into_owned();
            secret_seen |= body.contains(s3::SECRET);
            if body.contains("\"upload\"") && m.topic == "/roadlog/status" {
                upload_status = true;
            }
            if body.contains("file_uploaded") {
                uploaded_event = Some(body);
            }
            if (uploaded_event.is_some() && upload_status) || t0.elapsed() > Duration::from_secs(60)
            {
                Flow::Stop
            } else {
                Flow::Continue
            }
        },
    ))
    .unwrap();
    let event = uploaded_event.expect("a file_uploaded event on /roadlog/events");
    assert!(event.contains("study/raw/vehicle=rick-07/date="), "{event}");
    assert!(event.contains("after the file closed"), "{event}");
    assert!(upload_status, "the uploader's status on /roadlog/status");
    assert!(!secret_seen, "the secret was served live");
    // The stop: the last file is closed, then uploaded before the daemon exits.
    unsafe { libc::kill(pid, libc::SIGTERM) };
    assert!(child.wait().unwrap().success());
    let files = mcaps(&t.path().join("rec"));
    assert_eq!(files.len(), 2, "{files:?}");
    // The derived lake parts of the recording went up beside its files: one `recordings`
    // part for the session, replaced as each split was uploaded.
    let (derived, _) = s.objects("study/derived/recordings/");
    assert_eq!(derived.len(), 1, "{derived:?}");
    let (objs, _) = s.objects("study/raw/");
    let mut got: Vec<(u64, String)> = objs
        .iter()
        .map(|o| {
            (
                o["size"].as_u64().unwrap(),
                o["sha256"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    got.sort();
    let mut want: Vec<(u64, String)> = described(&files)
        .into_iter()
        .map(|(_, size, sha)| (size, sha))
        .collect();
    want.sort();
    assert_eq!(got, want, "both files in the bucket, byte-identical");
    // The event was recorded into the second file; no recording holds the secret.
    let second = common::read_messages(&files[1]);
    assert!(
        second.iter().any(|m| m.topic == "/roadlog/events"
            && String::from_utf8_lossy(&m.data).contains("file_uploaded")),
        "the upload event is recorded"
    );
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        let hit = bytes
            .windows(s3::SECRET.len())
            .any(|w| w == s3::SECRET.as_bytes());
        assert!(!hit, "{} holds the secret", f.display());
    }
}

/// Through a loopback proxy at 8 Mbit/s: the link is cut after the first part is
/// acknowledged; the upload fails with the file kept (exit 3), and once the link is back the
/// next run sends only the rest (fewer bytes through the proxy than the file holds).
#[test]
fn a_cut_link_fails_cleanly_and_the_next_run_sends_only_the_rest() {
    use common::proxy::Proxy;
    use std::sync::atomic::Ordering;
    let t = tempfile::tempdir().unwrap();
    let s = SeaweedFs::start(&t.path().join("s3"));
    let files = s3::recordings(t.path());
    let big = files[0].clone();
    let size = big.metadata().unwrap().len();
    let proxy = Proxy::start(s.s3_port, Some(1_000_000));
    let endpoint = format!("http://127.0.0.1:{}", proxy.port);
    let cfg = s3::upload_config(t.path(), &endpoint, "request_timeout_s = 30\n");
    let journal = big.parent().unwrap().join(".upload").join(format!(
        "{}.journal",
        big.file_name().unwrap().to_string_lossy()
    ));
    let child = bin()
        .arg("upload")
        .arg(&big)
        .arg("--config")
        .arg(&cfg)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while std::fs::read_to_string(&journal)
        .map(|j| j.lines().count())
        .unwrap_or(0)
        < 2
    {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no part acknowledged"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    proxy.cut();
    let out = child.wait_with_output().unwrap();
    let first = String::from_utf8_lossy(&out.stdout).into_owned();
    assert_eq!(out.status.code(), Some(3), "{first}");
    assert!(first.contains("not uploaded"), "{first}");
    assert!(big.exists() && journal.exists());

    proxy.restore();
    let before = proxy.up_bytes.load(Ordering::Relaxed);
    let o = upload(&cfg, &[&big]);
    assert!(o.status.success(), "{first}{}", text(&o));
    assert!(text(&o).contains("(1 resumed)"), "{}", text(&o));
    let sent = proxy.up_bytes.load(Ordering::Relaxed) - before;
    assert!(
        sent < size,
        "the first part went again: {sent} bytes for a {size}-byte file"
    );
    assert_bucket_holds(&s, &described(&[big]));
}

/// moto's server, a second S3 implementation, gets the same objects, and a rerun without
/// the markers finds them by HEAD there too.
#[test]
fn moto_as_a_second_server_gets_every_file_once() {
    let t = tempfile::tempdir().unwrap();
    let m = s3::Moto::start();
    let files = s3::recordings(t.path());
    let cfg = s3::upload_config(t.path(), &m.endpoint(), "");
    let rec = t.path().join("rec");
    let o = upload(&cfg, &[&rec]);
    assert!(o.status.success(), "{}", text(&o));
    assert_holds_at(&m.endpoint(), &described(&files));
    std::fs::remove_dir_all(rec.join(".upload")).unwrap();
    let o = upload(&cfg, &[&rec]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        text(&o).matches("already in the bucket").count(),
        3,
        "{}",
        text(&o)
    );
    assert_holds_at(&m.endpoint(), &described(&files));
}
