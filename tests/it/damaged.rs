//! Damaged and hostile files through every command that reads recordings: bit flips inside a
//! chunk, an impossible chunk length, a zeroed region, a zeroed summary, a truncated `.active`
//! whose last record claims 1 GiB, and files that are not MCAP at all. Each command must read
//! what is intact, name what it skipped and exit 3 — never panic, abort or allocate wildly.

use crate::common;

use common::damaged::*;
use common::{bin, python_check};
use std::path::Path;
use std::process::Stdio;

#[test]
fn flipped_bytes_in_one_chunk_lose_that_chunk_only_in_every_command() {
    let l = layout();
    let f = write_tmp("flipped.mcap", &flipped_chunk4(&l));
    let (code, info) = inspected(&f);
    assert_eq!(code, 3);
    assert_eq!(
        info["messages"].as_u64().unwrap(),
        l.messages - l.chunks[3].4,
        "{info}"
    );
    let damaged = info["damaged"].as_array().unwrap();
    assert_eq!(damaged.len(), 1, "{info}");
    let d = damaged[0].as_str().unwrap();
    assert!(
        d.starts_with(&format!("damaged from byte {} (chunk 4)", l.chunks[3].0)),
        "{d}"
    );
    every_command_reads_past_damage(&f);
}

#[test]
fn an_impossible_chunk_length_skips_to_the_next_chunk() {
    let l = layout();
    let f = write_tmp("huge.mcap", &huge_length_chunk4(&l));
    let (code, info) = inspected(&f);
    assert_eq!(code, 3);
    assert_eq!(
        info["messages"].as_u64().unwrap(),
        l.messages - l.chunks[3].4
    );
    every_command_reads_past_damage(&f);
}

#[test]
fn a_zeroed_region_loses_only_the_chunks_it_touches() {
    let l = layout();
    let f = write_tmp("zeroed.mcap", &zeroed_middle(&l));
    let mid = l.bytes.len() as u64 / 2;
    let touched: u64 = l
        .chunks
        .iter()
        .filter(|c| c.0 < mid + 65536 && c.0 + 9 + c.1 > mid)
        .map(|c| c.4)
        .sum();
    let (code, info) = inspected(&f);
    assert_eq!(code, 3);
    assert_eq!(info["messages"].as_u64().unwrap(), l.messages - touched);
    every_command_reads_past_damage(&f);
}

#[test]
fn recover_keeps_every_intact_chunk_and_names_the_lost_one() {
    let l = layout();
    let f = write_tmp("x.mcap", &flipped_chunk4(&l));
    let out = f.with_file_name("kept.mcap");
    let r = run(&["recover", "--output", out.to_str().unwrap()], &f);
    assert_eq!(r.code, 3, "{}{}", r.stdout, r.stderr);
    assert!(r.stdout.contains("(chunk 4)"), "{}", r.stdout);
    let py = python_check(&out, &[]);
    assert_eq!(
        py["messages"].as_u64().unwrap(),
        l.messages - l.chunks[3].4,
        "{py}"
    );
}

#[test]
fn recover_without_a_summary_scans_for_the_next_chunk() {
    let l = layout();
    let mut b = flipped_chunk4(&l);
    let n = b.len();
    b[l.summary_start as usize..n].fill(0);
    // And the length of chunk 6 destroyed: only a scan finds chunk 7.
    let at = l.chunks[5].0 as usize;
    b[at..at + 9].fill(0xFF);
    let f = write_tmp("x.mcap.active", &b);
    let out = f.with_file_name("kept.mcap");
    let r = run(&["recover", "--output", out.to_str().unwrap()], &f);
    assert_eq!(r.code, 3, "{}{}", r.stdout, r.stderr);
    let py = python_check(&out, &[]);
    let kept = py["messages"].as_u64().unwrap();
    let intact = l.messages - l.chunks[3].4 - l.chunks[5].4;
    // Messages of a channel first defined in a lost chunk cannot be kept without the
    // summary; they are counted in the output.
    let orphans: u64 = r
        .stdout
        .split("; ")
        .find_map(|p| {
            p.strip_suffix(" messages skipped: their channel was defined in a lost chunk")
        })
        .map_or(0, |n| n.rsplit(' ').next().unwrap().parse().unwrap());
    assert_eq!(kept + orphans, intact, "{}", r.stdout);
    assert!(kept > intact * 9 / 10, "{}", r.stdout);
}

#[test]
fn recover_of_a_zeroed_summary_keeps_everything_and_exits_0() {
    let l = layout();
    let f = write_tmp("x.mcap", &zeroed_summary(&l));
    let out = f.with_file_name("kept.mcap");
    let r = run(&["recover", "--output", out.to_str().unwrap()], &f);
    assert_eq!(r.code, 0, "{}{}", r.stdout, r.stderr);
    let py = python_check(&out, &[]);
    assert_eq!(py["messages"].as_u64().unwrap(), l.messages);
}

#[test]
fn a_last_record_claiming_1_gib_needs_no_more_memory_than_the_file() {
    let l = layout();
    // The first 3 chunks, then a chunk record header claiming 1 GiB.
    let end = (l.chunks[2].0 + 9 + l.chunks[2].1) as usize;
    let mut b = l.bytes[..end].to_vec();
    b.push(0x06);
    b.extend_from_slice(&(1u64 << 30).to_le_bytes());
    b.extend_from_slice(&[7u8; 3000]);
    let f = write_tmp("y.mcap.active", &b);
    let out = f.with_file_name("y.mcap");
    let (code, rss, _) = common::run_peak_rss(&[
        "recover",
        "--output",
        out.to_str().unwrap(),
        f.to_str().unwrap(),
    ]);
    assert_eq!(code, 3);
    let kept = python_check(&out, &[])["messages"].as_u64().unwrap();
    assert_eq!(kept, l.chunks[..3].iter().map(|c| c.4).sum::<u64>());
    println!(
        "recover of a {} KB .active claiming 1 GiB: max RSS {} MB",
        b.len() / 1000,
        rss / 1024
    );
    assert!(rss < 60 * 1024, "max RSS {rss} KiB");
    let (code, rss, _) = common::run_peak_rss(&["inspect", f.to_str().unwrap()]);
    assert_eq!(code, 3);
    assert!(rss < 60 * 1024, "max RSS {rss} KiB");
}

#[test]
fn files_that_are_not_mcap_are_an_error_naming_the_file() {
    let magic_only = write_tmp("magic.mcap", b"\x89MCAP0\r\n");
    let cases = [
        write_tmp("passwd.mcap", b"root:x:0:0:root:/root:/bin/bash\n"),
        write_tmp("empty.mcap", b""),
        magic_only,
    ];
    for f in &cases {
        let dir = f.parent().unwrap().join("r");
        let dir = dir.to_str().unwrap();
        for args in [
            vec!["inspect"],
            vec!["inspect", "--json"],
            vec!["analyze"],
            vec!["report", "--out", dir],
            vec!["recover"],
            vec!["cycle", "stats"],
        ] {
            let r = run(&args, f);
            assert_eq!(
                r.code,
                1,
                "{args:?} {}: {}{}",
                f.display(),
                r.stdout,
                r.stderr
            );
            // `cycle stats` takes CSVs too: text that is neither says so.
            assert!(
                r.stderr.contains("not an MCAP file") || r.stderr.contains("not a cycle"),
                "{args:?}: {}",
                r.stderr
            );
            assert!(r.stderr.contains(&f.display().to_string()), "{}", r.stderr);
        }
    }
}

#[test]
fn a_closed_stdout_ends_quietly() {
    let f = demo_file();
    for args in [
        vec!["inspect", "--json"],
        vec!["analyze"],
        vec!["analyze", "--json"],
        vec!["cycle", "stats", "--json"],
    ] {
        let mut child = bin()
            .args(&args)
            .arg(f)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        {
            use std::io::Read;
            let mut so = child.stdout.take().unwrap();
            let mut b = [0u8; 20];
            so.read_exact(&mut b).unwrap();
        } // like `| head -c 20`: the pipe's reader goes away
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert_ne!(out.status.code(), Some(101), "{args:?}: {err}");
    }
}

/// `analyze`'s replay check on what is not a whole, intact session: compare what it can,
/// say what it skipped, never exit 4 for it.
#[test]
fn the_replay_check_compares_only_what_the_files_allow() {
    let dir = tempfile::tempdir().unwrap();
    let files = demo_4min(dir.path(), &["--max-file-mb", "1"]);
    assert!(files.len() >= 3, "{files:?}");
    let analyze = |args: &[&Path]| {
        let o = bin().arg("analyze").args(args).output().unwrap();
        (
            o.status.code().unwrap(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let all: Vec<&Path> = files.iter().map(|p| p.as_path()).collect();
    let (code, so, _) = analyze(&all);
    assert_eq!(code, 0, "{so}");
    assert!(so.contains(" 0 differ"), "{so}");
    // One file of the rotated session: not comparable, said so, exit 0.
    let (code, so, se) = analyze(&[files[1].as_path()]);
    assert_eq!(code, 0, "{so}{se}");
    assert!(
        so.contains("not compared: the files are splits [2]"),
        "{so}"
    );
    // The same file twice: read once.
    let (code, so, se) = analyze(&[
        all[0],
        all[1],
        all[1],
        all[2..].iter().copied().next().unwrap(),
    ]);
    let _ = &so;
    assert!(se.contains("given twice"), "{se}");
    assert_ne!(code, 4, "{so}{se}");
    // A session whose last file was cut (a crash) and then recovered: the prefix compares.
    let last = files.last().unwrap();
    let bytes = std::fs::read(last).unwrap();
    let cut = dir.path().join("cut.mcap.active");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let rec = dir.path().join("cut.recovered.mcap");
    let r = run(&["recover", "--output", rec.to_str().unwrap()], &cut);
    assert_eq!(r.code, 3, "{}", r.stdout);
    let mut session: Vec<&Path> = all[..all.len() - 1].to_vec();
    session.push(&rec);
    let (code, so, se) = analyze(&session);
    assert_eq!(code, 0, "{so}{se}");
    assert!(so.contains(" 0 differ"), "{so}");
    assert!(
        so.contains("not compared: ") && so.contains("recovered"),
        "{so}"
    );
    // The cut file itself: exit 3 (its tail is lost), the prefix compares.
    let mut session: Vec<&Path> = all[..all.len() - 1].to_vec();
    session.push(&cut);
    let (code, so, se) = analyze(&session);
    assert_eq!(code, 3, "{so}{se}");
    assert!(so.contains(" 0 differ"), "{so}");
}

/// Start-up recovery of the same `.active` (last record claiming 1 GiB) stays as small.
#[test]
fn startup_recovery_of_a_huge_claim_needs_no_more_memory_than_the_file() {
    let l = layout();
    let end = (l.chunks[2].0 + 9 + l.chunks[2].1) as usize;
    let mut b = l.bytes[..end].to_vec();
    b.push(0x06);
    b.extend_from_slice(&(1u64 << 30).to_le_bytes());
    b.extend_from_slice(&[7u8; 3000]);
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("demo-s0001-001.mcap.active"), &b).unwrap();
    let d = dir.path().to_str().unwrap();
    let args: Vec<&str> = common::ONE_SECOND_DEMO
        .into_iter()
        .chain(["--out", d])
        .collect();
    let (code, rss, err) = common::run_peak_rss(&args);
    assert_eq!(code, 0, "{err}");
    let recovered = dir.path().join("demo-s0001-001.mcap");
    let kept = python_check(&recovered, &[])["messages"].as_u64().unwrap();
    assert_eq!(kept, l.chunks[..3].iter().map(|c| c.4).sum::<u64>());
    assert!(
        dir.path()
            .join("damaged/demo-s0001-001.mcap.active")
            .exists()
    );
    println!(
        "demo with start-up recovery of a 1 GiB claim: max RSS {} MB",
        rss / 1024
    );
    assert!(rss < 80 * 1024, "max RSS {rss} KiB");
}

/// What a killed writer leaves: finished chunks, then the chunk it was writing with the
/// `mcap` writer's placeholder length (u64::MAX). Start-up recovery keeps every finished
/// chunk and removes the original (the unfinished compressed stream is of no use to anyone),
/// so a full disk is not filled further by copies.
#[test]
fn a_crash_leftover_losing_only_its_unfinished_chunk_is_not_kept_twice() {
    let l = layout();
    let end = l.chunks[3].0 as usize; // chunk 3 and its message indexes, as written
    let mut b = l.bytes[..end].to_vec();
    b.push(0x06);
    b.extend_from_slice(&u64::MAX.to_le_bytes());
    for _ in 0..3 {
        b.extend_from_slice(&0u64.to_le_bytes()); // start, end
    }
    b.truncate(b.len() - 8);
    b.extend_from_slice(&u64::MAX.to_le_bytes()); // uncompressed size
    b.extend_from_slice(&u32::MAX.to_le_bytes()); // crc
    b.extend_from_slice(&4u32.to_le_bytes());
    b.extend_from_slice(b"zstd");
    b.extend_from_slice(&u64::MAX.to_le_bytes()); // compressed size
    b.extend_from_slice(&[0x28, 0xb5, 0x2f, 0xfd, 1, 2, 3, 4, 5, 6, 7, 8]); // a cut zstd frame
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("demo-s0001-001.mcap.active"), &b).unwrap();
    let out = common::one_second_demo(dir.path());
    common::assert_success(&out);
    let kept = python_check(&dir.path().join("demo-s0001-001.mcap"), &[])["messages"]
        .as_u64()
        .unwrap();
    assert_eq!(kept, l.chunks[..3].iter().map(|c| c.4).sum::<u64>());
    assert!(!dir.path().join("demo-s0001-001.mcap.active").exists());
    assert!(!dir.path().join("damaged").exists(), "nothing more to keep");
    let r = run(&["inspect"], &{
        let p = dir.path().join("again.mcap.active");
        std::fs::write(&p, &b).unwrap();
        p
    });
    assert_eq!(r.code, 3);
    assert!(
        r.stdout
            .contains("the chunk being written when the file was cut"),
        "{}",
        r.stdout
    );
}
