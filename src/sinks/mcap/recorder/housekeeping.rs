//! The recorder's housekeeping between writes: the folder quota (uploaded files first, then
//! the oldest finished files, never the session's newest), noticing a file or folder deleted under it, recovering
//! files abandoned after a write error, and retrying when no file is open.

use super::*;
use crate::storage::upload_ledger;

impl Recorder {
    /// Delete the oldest finished recordings of this prefix until the folder is under
    /// `max_total_bytes` (the open file counts but is never deleted).
    pub(super) fn enforce_quota(&mut self) {
        let Some(max) = self.cfg.max_total_bytes else {
            return;
        };
        let prefix = format!("{}-s", self.cfg.prefix);
        let Ok(dir) = std::fs::read_dir(&self.cfg.dir) else {
            return;
        };
        let mut finished: Vec<(PathBuf, u64)> = dir
            .flatten()
            .filter_map(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                (name.starts_with(&prefix) && name.ends_with(".mcap"))
                    .then(|| Some((e.path(), e.metadata().ok()?.len())))?
            })
            .collect();
        // Uploaded and verified files go first (they are safe in the bucket), then the rest;
        // within each, names carry the zero-padded session and split: name order is
        // recording order.
        finished.sort_by_cached_key(|(p, _)| (!upload_ledger::is_uploaded(p), p.clone()));
        let open = self
            .file
            .as_ref()
            .map_or(0, |f| f.stats.bytes.load(Ordering::Relaxed));
        let mut total: u64 = finished.iter().map(|f| f.1).sum::<u64>() + open;
        // The session's newest finished file is never deleted (a quota smaller than one file
        // would otherwise delete each file as it closes).
        let newest = self.closed.last().cloned();
        for (path, len) in finished {
            if total <= max {
                break;
            }
            if Some(&path) == newest.as_ref() {
                if !self.quota_warned {
                    self.quota_warned = true;
                    let msg = format!(
                        "{} kept although the folder is over max_total_gb: the newest recording is never deleted; raise max_total_gb above max_file_mb",
                        path.display()
                    );
                    tracing::warn!("{msg}");
                    self.notices.push(notice("quota_too_small", msg));
                }
                continue;
            }
            let lost = self.cfg.uploading && !upload_ledger::is_uploaded(&path);
            match std::fs::remove_file(&path) {
                Ok(()) => {
                    total -= len;
                    self.counters.deleted_for_quota += 1;
                    upload_ledger::forget(&path);
                    let (kind, what) = if lost {
                        (
                            "deleted_not_uploaded",
                            "; it was NOT uploaded: its data is gone",
                        )
                    } else if self.cfg.uploading {
                        ("deleted_for_quota", "; it was uploaded")
                    } else {
                        ("deleted_for_quota", "")
                    };
                    tracing::info!(
                        "deleted {} (folder over max_total_gb{what})",
                        path.display()
                    );
                    self.notices.push(notice(
                        kind,
                        format!("{} ({len} bytes{what})", path.display()),
                    ));
                    self.closed.retain(|p| p != &path);
                }
                Err(e) => tracing::warn!("{}: cannot delete for the quota: {e}", path.display()),
            }
        }
    }

    /// Whether the open file is still linked into the folder (someone may have deleted it or
    /// the whole folder): if not, say so, count what it held as lost, and start a new file.
    pub(super) fn check_deleted(&mut self) {
        use std::os::unix::fs::MetadataExt;
        let Some(f) = self.file.as_ref() else { return };
        let gone = f
            .probe
            .as_ref()
            .and_then(|p| p.metadata().ok())
            .is_some_and(|m| m.nlink() == 0);
        if !gone {
            return;
        }
        let Some(f) = self.file.take() else { return };
        let msg = format!(
            "{} was deleted while recording: its {} messages are gone; starting a new file",
            f.path_active.display(),
            f.messages
        );
        tracing::error!("recorder: {msg}");
        self.counters.files_lost += 1;
        self.counters.messages_lost += f.messages;
        self.last_error = Some(msg.clone());
        self.notices.push(notice("file_deleted", msg));
        drop(f.writer.into_inner());
        if let Err(e) = self.open_next() {
            self.fail("open", format!("{e:#}"));
        }
    }

    /// Turn abandoned `.active` files into valid `.mcap` files; keep those that still fail.
    pub(super) fn recover_abandoned(&mut self) {
        let mut still = vec![];
        for p in std::mem::take(&mut self.abandoned) {
            let l = recover_leftover(&p, &self.cfg.dir);
            match &l {
                Leftover::Failed(_) => still.push(p),
                Leftover::Empty => {}
                Leftover::Recovered { report, .. } => {
                    self.closed.push(report.output.clone());
                    let (kind, text) = leftover_notice(&p, &l);
                    self.notices.push(notice(kind, text));
                }
                Leftover::NotMcap { .. } => {
                    let (kind, text) = leftover_notice(&p, &l);
                    self.notices.push(notice(kind, text));
                }
            }
        }
        self.abandoned = still;
    }

    pub(super) fn retry(&mut self) {
        self.recover_abandoned();
        match self.open_next() {
            Ok(()) => {
                tracing::info!("recorder: writing again");
                self.last_error = None;
                self.notices
                    .push(notice("resumed", format!("split {}", self.split)));
            }
            Err(e) => {
                tracing::warn!("recorder: still cannot write: {e}");
            }
        }
    }
}
