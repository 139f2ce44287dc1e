//! The recording folder: one recorder per folder (an exclusive `flock`), and what is found
//! in it at start — leftover `.active` files recovered to `.mcap` (never over an existing
//! file), originals that could not be fully recovered kept in `DIR/damaged/`.

use super::file::sync_dir;
use super::recover::{RecoverReport, describe, output_path_for, recover_file};
use std::path::{Path, PathBuf};

/// An exclusive `flock` on the recording folder itself: one recorder per folder. A second
/// instance would otherwise "recover" the first one's live `.active` file from under it.
/// No lock file is left behind; the holder is found in `/proc/locks` by the folder's inode.
pub struct FolderLock {
    _dir: std::fs::File,
}

impl FolderLock {
    /// Take the lock, or fail naming the process that holds it.
    pub fn acquire(dir: &Path) -> anyhow::Result<Self> {
        use anyhow::Context;
        use std::os::fd::AsRawFd;
        use std::os::unix::fs::MetadataExt;
        let f = std::fs::File::open(dir)
            .with_context(|| format!("recording folder {}: cannot open", dir.display()))?;
        // SAFETY: flock on a descriptor we own.
        if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0 {
            return Ok(Self { _dir: f });
        }
        let err = std::io::Error::last_os_error();
        if err.raw_os_error() != Some(libc::EWOULDBLOCK) {
            return Err(err)
                .with_context(|| format!("recording folder {}: cannot lock", dir.display()));
        }
        let holder = f.metadata().ok().and_then(|m| lock_holder(m.ino()));
        let who = match holder {
            Some(pid) => {
                let cmd = std::fs::read(format!("/proc/{pid}/cmdline"))
                    .map(|b| {
                        String::from_utf8_lossy(&b)
                            .replace('\0', " ")
                            .trim()
                            .to_string()
                    })
                    .unwrap_or_default();
                if cmd.is_empty() {
                    format!("pid {pid}")
                } else {
                    format!("pid {pid}: {cmd}")
                }
            }
            None => "pid unknown".into(),
        };
        anyhow::bail!(
            "recording folder {} is in use by another roadlog ({who}); stop it or choose another folder",
            dir.display()
        )
    }
}

/// The process holding a `flock` on inode `ino`, from `/proc/locks`
/// (`1: FLOCK  ADVISORY  WRITE 1234 08:01:5678 0 EOF`).
fn lock_holder(ino: u64) -> Option<u32> {
    let text = std::fs::read_to_string("/proc/locks").ok()?;
    text.lines().find_map(|l| {
        let f: Vec<&str> = l.split_whitespace().collect();
        let (kind, pid, id) = (*f.get(1)?, f.get(4)?, f.get(5)?);
        let inode: u64 = id.rsplit(':').next()?.parse().ok()?;
        (kind == "FLOCK" && inode == ino).then(|| pid.parse().ok())?
    })
}

/// The folder beside the recordings where originals that could not be fully recovered are
/// kept.
pub const DAMAGED_DIR: &str = "damaged";

/// Where a leftover `.active` file is recovered to: `X.mcap`, or `X.recovered.mcap`,
/// `X.recovered-2.mcap`, … when that exists: a recovery never replaces a file.
pub fn unused_output_path(input: &Path) -> PathBuf {
    let first = output_path_for(input);
    if !first.exists() {
        return first;
    }
    let stem = first.with_extension("");
    (1..)
        .map(|i| {
            let suffix = if i == 1 {
                "recovered.mcap".to_string()
            } else {
                format!("recovered-{i}.mcap")
            };
            PathBuf::from(format!("{}.{suffix}", stem.display()))
        })
        .find(|p| !p.exists())
        .unwrap_or(first)
}

/// Move `p` into `dir/damaged/` (never over an existing file there); the new path.
fn keep_damaged(p: &Path, dir: &Path) -> anyhow::Result<PathBuf> {
    use anyhow::Context;
    let dd = dir.join(DAMAGED_DIR);
    std::fs::create_dir_all(&dd).with_context(|| format!("{}: cannot create", dd.display()))?;
    let name = p.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    let mut to = dd.join(&name);
    let mut i = 2;
    while to.exists() {
        to = dd.join(format!("{}.{i}", name.to_string_lossy()));
        i += 1;
    }
    std::fs::rename(p, &to)
        .with_context(|| format!("{}: cannot move to {}", p.display(), to.display()))?;
    let _ = sync_dir(&dd);
    let _ = sync_dir(dir);
    Ok(to)
}

/// What became of a leftover `.active` file.
pub enum Leftover {
    /// Recovered to `output`; `kept` is where the original went when the recovery was lossy
    /// (complete recoveries remove it).
    Recovered {
        report: RecoverReport,
        kept: Option<PathBuf>,
    },
    /// Empty (created, never written): removed, nothing was in it.
    Empty,
    /// Not MCAP at all (its header never reached the disk, or it is something else): moved to
    /// `damaged/` (`kept`, when the move worked).
    NotMcap { why: String, kept: Option<PathBuf> },
    /// Could not be recovered now (an I/O error, a full disk): left in place for a retry.
    Failed(String),
}

/// Recover one leftover `.active` file of `dir`, never replacing a file and never deleting
/// an original that was not fully recovered.
pub fn recover_leftover(p: &Path, dir: &Path) -> Leftover {
    if std::fs::metadata(p).is_ok_and(|m| m.len() == 0) {
        let _ = std::fs::remove_file(p);
        return Leftover::Empty;
    }
    let out = unused_output_path(p);
    match recover_file(p, &out) {
        Ok(report) => {
            // The original is kept unless it holds nothing more than the recovery: complete,
            // or short only of the chunk being written when it was cut (a compressed stream
            // never finished, which no reader can use).
            let kept = if report.lossy && !report.only_unfinished_chunk {
                keep_damaged(p, dir).ok()
            } else {
                let _ = std::fs::remove_file(p).and_then(|_| sync_dir(dir));
                None
            };
            Leftover::Recovered { report, kept }
        }
        Err(e) => {
            let _ = std::fs::remove_file(out.with_extension("mcap.recovering"));
            if starts_like_mcap(p) || !p.exists() {
                Leftover::Failed(format!("{e:#}"))
            } else {
                Leftover::NotMcap {
                    why: format!("{e:#}"),
                    kept: keep_damaged(p, dir).ok(),
                }
            }
        }
    }
}

/// Whether `p` starts with the MCAP magic and a header record's opcode and length (what
/// [`crate::storage::read::McapFile::open`] requires): a recovery of such a file that
/// failed is worth retrying.
fn starts_like_mcap(p: &Path) -> bool {
    use std::io::Read;
    let mut b = [0u8; 17];
    std::fs::File::open(p)
        .and_then(|mut f| f.read_exact(&mut b))
        .is_ok()
        && b[..8] == *mcap::MAGIC
        && b[8] == 0x01
}

/// A notice for a leftover's fate: (kind, text).
pub fn leftover_notice(p: &Path, l: &Leftover) -> (&'static str, String) {
    match l {
        Leftover::Recovered { report, kept } => (
            "recovered",
            match kept {
                Some(k) => format!("{}; original kept as {}", describe(report), k.display()),
                None => describe(report),
            },
        ),
        Leftover::Empty => (
            "recovered",
            format!("{}: empty leftover removed", p.display()),
        ),
        Leftover::NotMcap { why, kept } => (
            "recover_failed",
            format!(
                "{why}; original kept as {}",
                kept.as_ref()
                    .map_or_else(|| p.display().to_string(), |k| k.display().to_string())
            ),
        ),
        Leftover::Failed(why) => (
            "recover_failed",
            format!("{}: {why}; left in place", p.display()),
        ),
    }
}

/// Recover every `*.mcap.active` file in `dir`.
pub fn recover_leftovers(dir: &Path) -> Vec<(PathBuf, Leftover)> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return vec![];
    };
    let mut paths: Vec<PathBuf> = rd
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_file() && p.to_string_lossy().ends_with(".mcap.active"))
        .collect();
    paths.sort();
    paths
        .into_iter()
        .map(|p| {
            let l = recover_leftover(&p, dir);
            (p, l)
        })
        .collect()
}

/// Free bytes on the file system of `dir` (for unprivileged users).
pub fn free_bytes(dir: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: a valid NUL-terminated path and a struct to fill.
    (unsafe { libc::statvfs(c.as_ptr(), &mut s) } == 0)
        .then(|| s.f_bavail as u64 * s.f_frsize as u64)
}
