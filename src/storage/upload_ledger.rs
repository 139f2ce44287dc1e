//! What the uploader has done to a recording folder, kept beside the recordings in
//! `DIR/.upload/` so that it survives a power cut and a restart:
//!
//! * `NAME.done`: the file was uploaded and a HEAD of its object showed the same size and
//!   SHA-256 (key, size, SHA-256 as JSON). The quota deletes these files first.
//! * `NAME.journal`: a multipart upload in progress: one JSON line with the key, upload id,
//!   size, SHA-256 and part size, then one line per part the server acknowledged (its ETag).
//!   Every line is fsync'd before the next request, so a restart resumes after the last
//!   acknowledged part; a torn last line is ignored (that part is sent again).
//!
//! Nothing here talks to the network.

use super::file::sync_dir;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The folder of upload state inside a recording folder.
pub const LEDGER_DIR: &str = ".upload";

/// A verified upload.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Done {
    pub key: String,
    pub size: u64,
    pub sha256: String,
}

/// The first line of a multipart journal.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct JournalHead {
    pub key: String,
    pub upload_id: String,
    pub size: u64,
    pub sha256: String,
    pub part_size: u64,
}

/// A part line of a multipart journal.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
struct PartLine {
    part: usize,
    etag: String,
}

/// A journal read back: its head and the ETag of each acknowledged part (by index).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Journal {
    pub head: JournalHead,
    pub parts: Vec<Option<String>>,
}

fn ledger_dir(recording: &Path) -> PathBuf {
    recording
        .parent()
        .unwrap_or(Path::new("."))
        .join(LEDGER_DIR)
}

fn side_file(recording: &Path, ext: &str) -> PathBuf {
    let name = recording
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    ledger_dir(recording).join(format!("{name}.{ext}"))
}

fn ensure_ledger_dir(recording: &Path) -> std::io::Result<PathBuf> {
    let d = ledger_dir(recording);
    if !d.exists() {
        std::fs::create_dir_all(&d)?;
        if let Some(parent) = d.parent() {
            let _ = sync_dir(parent);
        }
    }
    Ok(d)
}

/// The verified upload of `recording`, if its marker is there and readable.
pub fn read_done(recording: &Path) -> Option<Done> {
    let text = std::fs::read_to_string(side_file(recording, "done")).ok()?;
    serde_json::from_str(&text).ok()
}

/// Whether `recording` was uploaded and verified, and is still the file that was.
pub fn is_uploaded(recording: &Path) -> bool {
    match (read_done(recording), std::fs::metadata(recording)) {
        (Some(d), Ok(m)) => d.size == m.len(),
        _ => false,
    }
}

/// Record a verified upload (written to a temporary name, fsync'd, renamed, folder fsync'd).
pub fn mark_done(recording: &Path, done: &Done) -> std::io::Result<()> {
    let dir = ensure_ledger_dir(recording)?;
    let to = side_file(recording, "done");
    let tmp = side_file(recording, "done.tmp");
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(serde_json::to_string(done).unwrap_or_default().as_bytes())?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, &to)?;
    sync_dir(&dir)
}

/// Forget the upload state of a recording that is gone (deleted after upload or by the quota).
pub fn forget(recording: &Path) {
    for ext in ["done", "journal"] {
        let _ = std::fs::remove_file(side_file(recording, ext));
    }
}

/// S3's largest part number: a journal names no part beyond it.
pub const MAX_PARTS: usize = 10_000;
/// The longest journal line read (a head with a long upload id is a few hundred bytes; a
/// part line is under 100).
pub const MAX_JOURNAL_LINE: usize = 4096;

/// The multipart journal of `recording`, if one is there with a readable head. A journal
/// that is not one (too large, a line too long, a part number beyond S3's) is none: its
/// upload starts over. A 300 MB line took 1.19 GB to read.
pub fn read_journal(recording: &Path) -> Option<Journal> {
    let limit = (MAX_PARTS as u64 + 1) * MAX_JOURNAL_LINE as u64;
    let text = super::regular::read_text_limited(&side_file(recording, "journal"), limit).ok()?;
    let mut lines = text.split_inclusive('\n');
    let first = lines.next()?;
    if first.len() > MAX_JOURNAL_LINE {
        return None;
    }
    let head: JournalHead = serde_json::from_str(first.trim_end()).ok()?;
    let mut parts = vec![];
    for line in lines {
        // A line without its newline was torn by a power cut: that part goes again.
        let Some(line) = line.strip_suffix('\n') else {
            break;
        };
        if line.len() > MAX_JOURNAL_LINE {
            return None;
        }
        // A torn line ended by a later append is skipped (its part was sent again after it).
        let Ok(p) = serde_json::from_str::<PartLine>(line) else {
            continue;
        };
        if p.part >= MAX_PARTS {
            return None;
        }
        if parts.len() <= p.part {
            parts.resize(p.part + 1, None);
        }
        parts[p.part] = Some(p.etag);
    }
    Some(Journal { head, parts })
}

/// An open journal: appends part lines, each fsync'd.
pub struct JournalWriter {
    file: std::fs::File,
}

impl JournalWriter {
    /// Start a new journal for `recording` (replacing any old one) with its head.
    pub fn create(recording: &Path, head: &JournalHead) -> std::io::Result<Self> {
        let dir = ensure_ledger_dir(recording)?;
        let path = side_file(recording, "journal");
        let mut file = std::fs::File::create(&path)?;
        let mut line = serde_json::to_string(head).unwrap_or_default();
        line.push('\n');
        file.write_all(line.as_bytes())?;
        file.sync_all()?;
        sync_dir(&dir)?;
        Ok(Self { file })
    }

    /// Continue the journal of `recording` (after [`read_journal`]).
    pub fn append_to(recording: &Path) -> std::io::Result<Self> {
        let path = side_file(recording, "journal");
        let mut file = std::fs::OpenOptions::new().append(true).open(&path)?;
        // A torn last line is ended so that the next line stands on its own.
        let len = file.metadata()?.len();
        if len > 0 {
            use std::io::{Read, Seek, SeekFrom};
            let mut r = std::fs::File::open(&path)?;
            r.seek(SeekFrom::Start(len - 1))?;
            let mut last = [0u8];
            r.read_exact(&mut last)?;
            if last[0] != b'\n' {
                file.write_all(b"\n")?;
            }
        }
        Ok(Self { file })
    }

    /// Record that part `part` was acknowledged with `etag`; fsync'd before returning.
    pub fn part_done(&mut self, part: usize, etag: &str) -> std::io::Result<()> {
        let mut line = serde_json::to_string(&PartLine {
            part,
            etag: etag.to_string(),
        })
        .unwrap_or_default();
        line.push('\n');
        self.file.write_all(line.as_bytes())?;
        self.file.sync_data()
    }
}

/// Remove the journal of `recording` (its upload completed or was aborted).
pub fn remove_journal(recording: &Path) {
    let _ = std::fs::remove_file(side_file(recording, "journal"));
    let _ = sync_dir(&ledger_dir(recording));
}

/// Journals in `dir` whose recording is gone: `(recording path, journal)`, for the uploader
/// to abort their uploads.
pub fn orphan_journals(dir: &Path) -> Vec<(PathBuf, Journal)> {
    let Ok(rd) = std::fs::read_dir(dir.join(LEDGER_DIR)) else {
        return vec![];
    };
    let mut out = vec![];
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(rec) = name.strip_suffix(".journal") else {
            continue;
        };
        let recording = dir.join(rec);
        if recording.exists() {
            continue;
        }
        if let Some(j) = read_journal(&recording) {
            out.push((recording, j));
        } else {
            let _ = std::fs::remove_file(e.path());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn head() -> JournalHead {
        JournalHead {
            key: "p/raw/vehicle=a/date=2026-12-16/x.mcap".into(),
            upload_id: "id-1".into(),
            size: 20 << 20,
            sha256: "ab".repeat(32),
            part_size: 5 << 20,
        }
    }

    #[test]
    fn a_journal_reads_back_its_parts_and_ignores_a_torn_line() {
        let t = tempfile::tempdir().unwrap();
        let rec = t.path().join("x.mcap");
        std::fs::write(&rec, b"data").unwrap();
        let mut w = JournalWriter::create(&rec, &head()).unwrap();
        w.part_done(0, "\"e0\"").unwrap();
        w.part_done(1, "\"e1\"").unwrap();
        drop(w);
        // A power cut in the middle of the third line.
        let jp = t.path().join(LEDGER_DIR).join("x.mcap.journal");
        let mut f = std::fs::OpenOptions::new().append(true).open(&jp).unwrap();
        f.write_all(b"{\"part\":2,\"et").unwrap();
        drop(f);
        let j = read_journal(&rec).unwrap();
        assert_eq!(j.head, head());
        assert_eq!(j.parts, vec![Some("\"e0\"".into()), Some("\"e1\"".into())]);
        // Appending after the torn line keeps every line readable.
        JournalWriter::append_to(&rec)
            .unwrap()
            .part_done(2, "e2")
            .unwrap();
        assert_eq!(read_journal(&rec).unwrap().parts.len(), 3);
    }

    #[test]
    fn a_done_marker_counts_only_for_the_same_size() {
        let t = tempfile::tempdir().unwrap();
        let rec = t.path().join("x.mcap");
        std::fs::write(&rec, b"data").unwrap();
        assert!(!is_uploaded(&rec));
        let done = Done {
            key: "k".into(),
            size: 4,
            sha256: "s".into(),
        };
        mark_done(&rec, &done).unwrap();
        assert!(is_uploaded(&rec));
        assert_eq!(read_done(&rec), Some(done));
        std::fs::write(&rec, b"other data").unwrap();
        assert!(!is_uploaded(&rec));
    }

    #[test]
    fn journals_of_deleted_recordings_are_orphans() {
        let t = tempfile::tempdir().unwrap();
        let rec = t.path().join("x.mcap");
        std::fs::write(&rec, b"data").unwrap();
        JournalWriter::create(&rec, &head()).unwrap();
        assert!(orphan_journals(t.path()).is_empty());
        std::fs::remove_file(&rec).unwrap();
        let o = orphan_journals(t.path());
        assert_eq!(o.len(), 1);
        assert_eq!(o[0].1.head.upload_id, "id-1");
    }
}
