//! The recorder's unit tests: disk full, rotation, quota, clamping, leftovers.

use super::*;
use crate::core::event::{GnssFix, Payload};
use crate::storage::folder::DAMAGED_DIR;

fn fix_env(i: u64) -> Envelope {
    Envelope {
        t_mono_ns: i * 10_000_000,
        log_time_ns: 1_765_000_000_000_000_000 + i * 10_000_000,
        source_time_ns: None,
        payload: Payload::Gnss(Box::new(GnssFix {
            protocol: "test".into(),
            latitude_deg: Some(12.9),
            longitude_deg: Some(77.6),
            speed_mps: Some(i as f64),
            ..Default::default()
        })),
    }
}

fn read_all(paths: &[PathBuf]) -> Vec<(String, u32, u64)> {
    let mut out = vec![];
    for p in paths {
        let f = std::fs::File::open(p).unwrap();
        for m in mcap::io::MessageReader::new(std::io::BufReader::new(f)) {
            let m = m.unwrap();
            out.push((m.channel.topic.clone(), m.sequence, m.log_time));
        }
    }
    out
}

#[test]
fn disk_full_is_reported_then_recording_resumes_in_a_new_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = RecorderConfig::new(dir.path());
    cfg.fail_after_bytes = Some(40_000);
    cfg.retry_interval_ns = 1_000_000_000;
    let (mut r, _) = Recorder::start(cfg, BTreeMap::new()).unwrap();
    let mut now = 0;
    let mut failed_seen = false;
    for i in 0..3000 {
        r.write(&fix_env(i));
        if i % 100 == 0 {
            now += 500_000_000;
            r.tick(now);
        }
        if r.status(now).state == "failed" {
            failed_seen = true;
        }
    }
    let notices = r.take_notices();
    assert!(failed_seen);
    assert!(
        notices.iter().any(|n| n.kind == "write_error"),
        "{notices:?}"
    );
    assert!(notices.iter().any(|n| n.kind == "resumed"), "{notices:?}");
    let st = r.status(now);
    assert!(st.counters["write_errors"] >= 1.0);
    assert!(st.counters["dropped"] >= 1.0);
    let closed = r.close();
    // Every file left behind is valid and readable; abandoned ones were recovered, and
    // the originals of lossy recoveries kept in damaged/.
    let all: Vec<PathBuf> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    if let Ok(rd) = std::fs::read_dir(dir.path().join(DAMAGED_DIR)) {
        for e in rd {
            let p = e.unwrap().path();
            assert!(p.to_string_lossy().ends_with(".mcap.active"), "{p:?}");
        }
    }
    assert!(
        all.iter()
            .all(|p| p.extension().is_some_and(|e| e == "mcap")),
        "{all:?}"
    );
    assert!(closed.len() >= 2);
    let msgs = read_all(&all);
    assert!(!msgs.is_empty());
}

#[test]
fn rotation_by_size_keeps_sequences_continuous() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = RecorderConfig::new(dir.path());
    cfg.max_file_bytes = Some(30_000);
    cfg.chunk_size = 8 * 1024;
    let (mut r, _) = Recorder::start(cfg, BTreeMap::new()).unwrap();
    for i in 0..5000 {
        r.write(&fix_env(i));
    }
    let files = r.close();
    assert!(files.len() > 3, "{}", files.len());
    let msgs = read_all(&files);
    for topic in ["/gnss/fix", "/gnss/fields"] {
        let seqs: Vec<u32> = msgs.iter().filter(|m| m.0 == topic).map(|m| m.1).collect();
        assert_eq!(seqs, (1..=5000).collect::<Vec<u32>>(), "{topic}");
    }
}

#[test]
fn a_quota_smaller_than_one_file_never_deletes_the_newest() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = RecorderConfig::new(dir.path());
    cfg.max_file_bytes = Some(30_000);
    cfg.chunk_size = 8 * 1024;
    cfg.max_total_bytes = Some(1_000);
    let (mut r, _) = Recorder::start(cfg, BTreeMap::new()).unwrap();
    for i in 0..3000 {
        r.write(&fix_env(i));
        if let Some(newest) = r.closed.last() {
            assert!(newest.exists(), "the file just closed is kept");
        }
    }
    let notices = r.take_notices();
    assert!(
        notices.iter().any(|n| n.kind == "quota_too_small"),
        "{notices:?}"
    );
    assert!(notices.iter().any(|n| n.kind == "deleted_for_quota"));
    let kept = r.close();
    assert!(!kept.is_empty());
    assert!(kept.iter().all(|p| p.exists()));
}

#[test]
fn quota_deletes_the_oldest_finished_files_never_the_open_one() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = RecorderConfig::new(dir.path());
    cfg.max_file_bytes = Some(30_000);
    cfg.chunk_size = 8 * 1024;
    cfg.max_total_bytes = Some(100_000);
    let (mut r, _) = Recorder::start(cfg, BTreeMap::new()).unwrap();
    let mut max_seen = 0u64;
    for i in 0..8000 {
        r.write(&fix_env(i));
        if i % 500 == 0 {
            let total: u64 = std::fs::read_dir(dir.path())
                .unwrap()
                .flatten()
                .map(|e| e.metadata().unwrap().len())
                .sum();
            max_seen = max_seen.max(total);
            assert!(
                r.current_file().is_some_and(|p| p.exists()),
                "open file kept"
            );
        }
    }
    let notices = r.take_notices();
    let kept = r.close();
    let deleted: Vec<_> = notices
        .iter()
        .filter(|n| n.kind == "deleted_for_quota")
        .collect();
    assert!(deleted.len() >= 3, "{}", deleted.len());
    // The folder stayed near the quota (one file's worth of slack while it is open).
    assert!(max_seen <= 100_000 + 40_000, "{max_seen}");
    // What is left is the newest files, contiguous up to the end of the recording.
    let msgs = read_all(&kept);
    let seqs: Vec<u32> = msgs
        .iter()
        .filter(|m| m.0 == "/gnss/fix")
        .map(|m| m.1)
        .collect();
    assert_eq!(*seqs.last().unwrap(), 8000);
    assert!(
        seqs.windows(2).all(|w| w[1] == w[0] + 1),
        "no hole inside what is kept"
    );
    assert!(seqs[0] > 1, "the oldest were deleted");
}

#[test]
fn backward_time_is_clamped_within_a_file_and_large_steps_rotate() {
    let dir = tempfile::tempdir().unwrap();
    let (mut r, _) = Recorder::start(RecorderConfig::new(dir.path()), BTreeMap::new()).unwrap();
    let mut e = fix_env(10);
    r.write(&e);
    e.log_time_ns -= 300_000_000; // small step back: clamped
    r.write(&e);
    r.on_time_base_change(-3_600_000_000_000); // large: new file
    e.log_time_ns -= 3_600_000_000_000;
    r.write(&e);
    let files = r.close();
    assert_eq!(files.len(), 2);
    let a = read_all(&files[..1]);
    let fix: Vec<u64> = a
        .iter()
        .filter(|m| m.0 == "/gnss/fix")
        .map(|m| m.2)
        .collect();
    assert_eq!(fix.len(), 2);
    assert_eq!(fix[0], fix[1], "clamped, not backwards");
}

#[test]
fn leftover_active_file_is_recovered_at_start_with_metadata() {
    let dir = tempfile::tempdir().unwrap();
    let (mut r, _) = Recorder::start(
        RecorderConfig::new(dir.path()),
        BTreeMap::from([("software".to_string(), "test".to_string())]),
    )
    .unwrap();
    for i in 0..500 {
        r.write(&fix_env(i));
    }
    r.tick(0); // flush: these messages are durable
    for i in 500..520 {
        r.write(&fix_env(i));
    }
    let active = r.current_file().unwrap().to_path_buf();
    r._lock = None; // a killed process's lock goes with it
    std::mem::forget(r); // like SIGKILL: nothing more is written
    let (r2, reports) = Recorder::start(RecorderConfig::new(dir.path()), BTreeMap::new()).unwrap();
    assert_eq!(reports.len(), 1);
    assert!(!active.exists());
    let rec = &reports[0];
    assert!(rec.messages >= 1000, "{rec:?}");
    assert_eq!(rec.metadata, 1);
    assert_eq!(r2.session(), 2);
    drop(r2);
}

#[test]
fn with_an_uploader_the_quota_deletes_uploaded_files_first_and_says_when_it_cannot() {
    use crate::storage::upload_ledger::{Done, mark_done};
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = RecorderConfig::new(dir.path());
    cfg.max_file_bytes = Some(30_000);
    cfg.chunk_size = 8 * 1024;
    let (mut r, _) = Recorder::start(cfg.clone(), BTreeMap::new()).unwrap();
    for i in 0..5000 {
        r.write(&fix_env(i));
    }
    let first = r.close();
    assert!(first.len() >= 4, "{}", first.len());
    // The third file was uploaded and verified; the others were not.
    let uploaded = first[2].clone();
    let done = Done {
        key: "k".into(),
        size: uploaded.metadata().unwrap().len(),
        sha256: "s".into(),
    };
    mark_done(&uploaded, &done).unwrap();
    cfg.uploading = true;
    cfg.max_total_bytes = Some(first.iter().map(|p| p.metadata().unwrap().len()).sum());
    let (mut r, _) = Recorder::start(cfg, BTreeMap::new()).unwrap();
    for i in 0..3000 {
        r.write(&fix_env(i));
    }
    let notices = r.take_notices();
    let deleted: Vec<&Notice> = notices
        .iter()
        .filter(|n| n.kind.starts_with("deleted_"))
        .collect();
    assert!(deleted.len() >= 2, "{notices:?}");
    assert_eq!(deleted[0].kind, "deleted_for_quota");
    assert!(
        deleted[0].detail.contains(&*uploaded.to_string_lossy()),
        "{deleted:?}"
    );
    assert!(!uploaded.exists());
    // Then the oldest file that was not uploaded, with an event that says so.
    assert_eq!(deleted[1].kind, "deleted_not_uploaded");
    assert!(
        deleted[1].detail.contains(&*first[0].to_string_lossy()),
        "{deleted:?}"
    );
    assert!(deleted[1].detail.contains("NOT uploaded"), "{deleted:?}");
    r.close();
}
