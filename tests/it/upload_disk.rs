//! A nearly full disk with an upload backlog, end to end: the daemon records while the S3
//! server is down, below `min_free_gb` it deletes the files already uploaded (oldest first)
//! and keeps the one that is not, says so (`deleted_for_free_space`, `low_disk_space`), and
//! when the server is back it uploads the backlog through its own retries, verifies it and
//! only then frees its space. "Nearly full" is real: `min_free_gb` is set just above what
//! `statvfs` reports free on the test machine.

use crate::common;

use common::s3::{self, SeaweedFs};
use common::{Daemon, wait_until};
use std::io::BufRead;
use std::path::Path;
use std::process::Stdio;
use std::sync::{Arc, Mutex};
use std::time::Duration;

fn free_gb(dir: &Path) -> f64 {
    roadlog::storage::folder::free_bytes(dir).unwrap() as f64 / 1e9
}

#[test]
fn below_min_free_uploaded_files_go_first_and_the_backlog_waits_for_the_link() {
    use serialport::SerialPort;
    let t = tempfile::tempdir().unwrap();
    let mut s = SeaweedFs::start(&t.path().join("s3"));
    let files = s3::recordings(t.path());
    assert_eq!(files.len(), 3, "{files:?}");
    let cfg = s3::upload_config(t.path(), &s.endpoint(), "");
    // The first two are uploaded (and verified) before; the third is the backlog.
    let out = common::bin()
        .args(["upload", "--config"])
        .arg(&cfg)
        .args(&files[..2])
        .output()
        .unwrap();
    common::assert_success(&out);
    let backlog = files[2].clone();
    let backlog_sha = roadlog::upload::transfer::sha256_file(&backlog).unwrap();
    s.kill();
    let (_master, slave) = common::pty_pair();
    let min_free = free_gb(t.path()) + 2.0;
    let text = std::fs::read_to_string(&cfg).unwrap().replace(
        "[recorder]\ndir = \"rec\"\n",
        &format!(
            "[gnss]\ndevice = \"{}\"\nprotocol = \"vbox3i\"\n[recorder]\ndir = \"rec\"\n",
            slave.name().unwrap()
        ),
    ) + &format!("min_free_gb = {min_free:.3}\ndelete_after_upload = false\n");
    std::fs::write(&cfg, text).unwrap();
    let mut child = common::bin()
        .args(["run", "--config"])
        .arg(&cfg)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let log = Arc::new(Mutex::new(String::new()));
    {
        let (log, err) = (log.clone(), child.stderr.take().unwrap());
        std::thread::spawn(move || {
            for l in std::io::BufReader::new(err).lines().map_while(Result::ok) {
                let mut g = log.lock().unwrap();
                g.push_str(&l);
                g.push('\n');
            }
        });
    }
    let daemon = Daemon(child);
    drop(slave);
    let logged = |what: &str| log.lock().unwrap().contains(what);
    wait_until(Duration::from_secs(30), "the uploaded files to go", || {
        !files[0].exists() && !files[1].exists()
    });
    assert!(backlog.exists(), "a file not uploaded was deleted");
    wait_until(Duration::from_secs(10), "low_disk_space", || {
        logged("low_disk_space")
    });
    assert!(logged("deleted_for_free_space"), "{}", log.lock().unwrap());
    assert!(logged("upload_failed"), "{}", log.lock().unwrap());
    // The link is back: the daemon's own retry uploads the backlog, verifies it, and only
    // then, still below the minimum, deletes it.
    s.restart();
    wait_until(Duration::from_secs(90), "the backlog's upload", || {
        logged(&format!("SHA-256 {backlog_sha}"))
    });
    wait_until(Duration::from_secs(10), "the backlog's deletion", || {
        !backlog.exists()
    });
    let (objs, open) = s3::objects_at(&s.endpoint(), "study/");
    let name = backlog.file_name().unwrap().to_string_lossy().into_owned();
    let o = objs
        .iter()
        .find(|o| o["key"].as_str().unwrap().ends_with(&name))
        .unwrap_or_else(|| panic!("{name} not in the bucket: {objs:?}"));
    assert_eq!(o["sha256"], backlog_sha);
    assert_eq!(open, 0);
    let log = log.lock().unwrap().clone();
    assert!(!log.contains("deleted_not_uploaded"), "{log}");
    // Recording went on throughout: the daemon's own file is there and growing.
    let own = common::mcaps(&t.path().join("rec"));
    assert!(
        !own.is_empty()
            || std::fs::read_dir(t.path().join("rec")).unwrap().any(|e| {
                e.unwrap()
                    .file_name()
                    .to_string_lossy()
                    .ends_with(".active")
            }),
        "{log}"
    );
    drop(daemon);
}
