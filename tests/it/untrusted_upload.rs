//! What the uploader finds is checked, against a real S3 server (SeaweedFS on 127.0.0.1) and
//! an independent client (boto3): a multipart journal whose ETag the server refuses starts
//! its upload over (it failed with InvalidPart forever), a 300 MB journal line is no
//! journal (it took 1.19 GB), and the same bytes already at the key — put by another tool,
//! without roadlog's SHA-256 metadata — count as uploaded, never as a second copy.

use crate::common;
use common::output_text as text;
use common::s3::upload as upload_all;
use common::s3::{self, SeaweedFs};
use std::path::Path;
use std::process::{Command, Output};

fn upload(cfg: &Path, file: &Path) -> Output {
    upload_all(cfg, &[file])
}

/// The object key roadlog gives a recording of the fixed-time demo.
fn key_of(file: &Path) -> String {
    format!(
        "study/raw/vehicle=rick-07/date=2025-12-15/{}",
        file.file_name().unwrap().to_string_lossy()
    )
}

/// Every raw object: (key, size, SHA-256 of its bytes), and the multipart uploads left open.
fn raw_objects(s: &SeaweedFs) -> (Vec<(String, u64, String)>, u64) {
    let (objs, open) = s.objects("study/raw/");
    let v = objs
        .iter()
        .map(|o| {
            (
                o["key"].as_str().unwrap().to_string(),
                o["size"].as_u64().unwrap(),
                o["sha256"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    (v, open)
}

fn sha256(p: &Path) -> String {
    roadlog::upload::transfer::sha256_file(p).unwrap()
}

#[test]
fn a_journal_the_server_refuses_starts_its_upload_over() {
    let t = tempfile::tempdir().unwrap();
    let s = SeaweedFs::start(&t.path().join("s3"));
    let big = s3::recordings(t.path())[0].clone();
    assert!(big.metadata().unwrap().len() > 5 << 20);
    let cfg = s3::upload_config(t.path(), &s.endpoint(), "max_kbps = 20000\n");
    // Stop an upload once its journal holds the first acknowledged part…
    let journal = s3::upload_killed_after_first_part(&cfg, &big);
    // …and give that part an ETag the server never issued.
    let j = std::fs::read_to_string(&journal).unwrap();
    let head = j.lines().next().unwrap();
    std::fs::write(
        &journal,
        format!("{head}\n{{\"part\":0,\"etag\":\"\\\"0123456789abcdef0123456789abcdef\\\"\"}}\n"),
    )
    .unwrap();
    let o = upload(&cfg, &big);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("started over"), "{}", text(&o));
    let (objs, open) = raw_objects(&s);
    let size = big.metadata().unwrap().len();
    assert_eq!(objs, vec![(key_of(&big), size, sha256(&big))]);
    assert_eq!(open, 0, "multipart uploads left open");
    assert!(!journal.exists());
}

#[test]
fn a_huge_journal_line_is_no_journal_and_needs_no_memory() {
    let t = tempfile::tempdir().unwrap();
    let s = SeaweedFs::start(&t.path().join("s3"));
    let big = s3::recordings(t.path())[0].clone();
    let cfg = s3::upload_config(t.path(), &s.endpoint(), "");
    let journal = s3::journal_of(&big);
    std::fs::create_dir_all(journal.parent().unwrap()).unwrap();
    {
        use std::io::Write;
        let mut f = std::fs::File::create(&journal).unwrap();
        let line = vec![b'x'; 1 << 20];
        for _ in 0..300 {
            f.write_all(&line).unwrap();
        }
        f.write_all(b"\n").unwrap();
    }
    let (code, rss, err) = common::run_peak_rss_within(
        &[
            "upload".as_ref(),
            big.as_os_str(),
            "--config".as_ref(),
            cfg.as_os_str(),
        ],
        Some(4096),
    );
    println!(
        "upload beside a 300 MB journal line: max RSS {} MB",
        rss / 1024
    );
    assert_eq!(code, 0, "{err}");
    assert!(rss < 200 * 1024, "max RSS {rss} KiB");
    let (objs, open) = raw_objects(&s);
    assert_eq!(objs.len(), 1, "{objs:?}");
    assert_eq!(open, 0);
}

#[test]
fn the_same_bytes_put_by_another_tool_count_as_uploaded() {
    let t = tempfile::tempdir().unwrap();
    let s = SeaweedFs::start(&t.path().join("s3"));
    let file = s3::recordings(t.path())[2].clone();
    let cfg = s3::upload_config(t.path(), &s.endpoint(), "derived_tables = false\n");
    // boto3 puts the identical file at roadlog's key, without x-amz-meta-sha256.
    let put = Command::new("python3")
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/py/s3_put.py"))
        .args([&s.endpoint(), s3::BUCKET, &key_of(&file)])
        .arg(&file)
        .env("AWS_ACCESS_KEY_ID", s3::KEY_ID)
        .env("AWS_SECRET_ACCESS_KEY", s3::SECRET)
        .output()
        .unwrap();
    common::assert_success(&put);
    let o = upload(&cfg, &file);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("already in the bucket"), "{}", text(&o));
    let (objs, _) = raw_objects(&s);
    let size = file.metadata().unwrap().len();
    assert_eq!(
        objs,
        vec![(key_of(&file), size, sha256(&file))],
        "one copy only"
    );
}
