//! Unlucky folders: two instances on one folder, a leftover beside a finished file of the same
//! name, leftovers that are not MCAP, the folder deleted while recording. Nothing recorded is
//! ever overwritten or deleted without a notice.

use crate::common;

use common::{bin, mcaps, python_check, wait_until};
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

fn has_active(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|rd| {
        rd.flatten()
            .any(|e| e.file_name().to_string_lossy().ends_with(".mcap.active"))
    })
}

#[test]
fn a_second_instance_on_one_folder_refuses_naming_the_first() {
    let dir = tempfile::tempdir().unwrap();
    let mut first = bin()
        .args([
            "demo",
            "--quiet",
            "--no-live",
            "--realtime",
            "--duration",
            "60s",
            "--out",
        ])
        .arg(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_until(Duration::from_secs(30), "the first demo's file", || {
        has_active(dir.path())
    });
    let second = common::one_second_demo(dir.path());
    let err = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(1), "{err}");
    assert!(
        err.contains("in use by another roadlog") && err.contains(&format!("pid {}", first.id())),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    // The first one's file was not touched.
    assert!(has_active(dir.path()));
    std::thread::sleep(Duration::from_millis(1500)); // some fixes recorded
    common::stop_cleanly(&mut first);
    let files = mcaps(dir.path());
    assert_eq!(files.len(), 1, "{files:?}");
    python_check(&files[0], &["--expect-topic", "/gnss/fields"]);
}

#[test]
fn startup_recovery_never_replaces_a_finished_file() {
    let src = tempfile::tempdir().unwrap();
    assert!(common::one_second_demo(src.path()).status.success());
    let good = mcaps(src.path()).remove(0);
    let dir = tempfile::tempdir().unwrap();
    let finished = dir.path().join("demo-s0001-001.mcap");
    std::fs::copy(&good, &finished).unwrap();
    let before = std::fs::read(&finished).unwrap();
    // A leftover of the same name: the same recording cut short.
    let cut = &before[..before.len() * 2 / 3];
    std::fs::write(dir.path().join("demo-s0001-001.mcap.active"), cut).unwrap();
    let out = common::one_second_demo(dir.path());
    common::assert_success(&out);
    assert_eq!(
        std::fs::read(&finished).unwrap(),
        before,
        "the finished file is intact"
    );
    let recovered = dir.path().join("demo-s0001-001.recovered.mcap");
    assert!(recovered.exists(), "{:?}", mcaps(dir.path()));
    python_check(&recovered, &[]);
}

#[test]
fn leftovers_that_are_not_mcap_are_kept_in_damaged() {
    let dir = tempfile::tempdir().unwrap();
    let noise: Vec<u8> = (0..5000u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
        .collect();
    let text = b"this is not a recording\n".repeat(100);
    std::fs::write(dir.path().join("demo-s0007-001.mcap.active"), &noise).unwrap();
    std::fs::write(dir.path().join("demo-s0008-001.mcap.active"), &text).unwrap();
    let out = common::one_second_demo(dir.path());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("not an MCAP file"), "{err}");
    let damaged = dir.path().join("damaged");
    assert_eq!(
        std::fs::read(damaged.join("demo-s0007-001.mcap.active")).unwrap(),
        noise
    );
    assert_eq!(
        std::fs::read(damaged.join("demo-s0008-001.mcap.active")).unwrap(),
        text
    );
    // Nothing near-empty pretends to be their recovery.
    for f in mcaps(dir.path()) {
        let n = f.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            !n.starts_with("demo-s0007") && !n.starts_with("demo-s0008"),
            "{n}"
        );
    }
}

#[test]
fn the_folder_deleted_while_recording_is_noticed_and_exits_3() {
    let base = tempfile::tempdir().unwrap();
    let dir = base.path().join("rec");
    let child = bin()
        .args(["demo", "--no-live", "--realtime", "--duration", "5s"])
        .args(["--flush-interval-s", "0.5", "--out"])
        .arg(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_until(Duration::from_secs(30), "the demo's file", || {
        has_active(&dir)
    });
    std::thread::sleep(Duration::from_millis(1500));
    std::fs::remove_dir_all(&dir).unwrap();
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(err.contains("was deleted while recording"), "{err}");
    // A new file was started in the folder made again, and says what happened.
    let files = mcaps(&dir);
    assert_eq!(files.len(), 1, "{files:?}");
    python_check(&files[0], &[]);
    let events: Vec<String> = common::read_messages(&files[0])
        .into_iter()
        .filter(|m| m.topic == "/roadlog/events")
        .map(|m| String::from_utf8_lossy(&m.data).into_owned())
        .collect();
    assert!(
        events.iter().any(|e| e.contains("file_deleted")),
        "{events:?}"
    );
}
