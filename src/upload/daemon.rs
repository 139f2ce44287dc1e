//! The uploader inside the daemon: its own thread (`upload`) and single-threaded tokio
//! runtime, so recording never waits for the network. Once a second it looks for closed
//! recordings in the folder, uploads up to `parallel` at a time, and tells the pipeline
//! (with `try_send`: a full queue drops the report, never blocks) what happened:
//!
//! * events on `/roadlog/events` (component `upload`): `file_uploaded` with the key, size,
//!   SHA-256 and the seconds since the file was closed; `upload_failed` (the first failure of
//!   a file and each new error text, not every retry); `deleted_for_free_space`;
//! * its status on `/roadlog/status` every second: files and bytes queued, in flight,
//!   uploaded, failures, seconds since the last success, the last error.
//!
//! A failed file is tried again after 2, 4, 8 … s (at most 5 min), resuming where it stopped.
//! At a stop it gets `GRACE` to upload what the recorder closed last (the last file of a trip
//! goes with that trip, not the next one).

use super::Target;
use crate::config::UploadSection;
use crate::core::event::{Notice, Status};
use crate::core::stream::Input;
use crate::os::clock;
use crossbeam_channel::Sender;
use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How long a stopping daemon keeps uploading what is left.
pub const GRACE: Duration = Duration::from_secs(10);
/// The longest pause before a failed file is tried again.
const MAX_BACKOFF: Duration = Duration::from_secs(300);

/// The running uploader; [`DaemonUploader::finish`] stops it.
pub struct DaemonUploader {
    closing: Arc<AtomicBool>,
    /// The upload thread itself failed (not a file: those are retried).
    failed: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// A panic's message.
fn panic_text(p: &Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "no message".into())
}

/// Tell the pipeline the upload thread is gone: an `upload_failed` event and the status
/// `failed` (shown live, recorded, and in systemd's `STATUS=`).
fn thread_failed(tx: &Sender<Input>, why: &str) {
    let detail = format!("the upload thread stopped: {why}; restart the daemon");
    let _ = tx.send(Input::Notice {
        t_mono_ns: clock::mono_ns(),
        notice: Notice {
            component: "upload".into(),
            kind: "upload_failed".into(),
            detail: detail.clone(),
            uploaded: None,
        },
        reset: None,
    });
    let _ = tx.send(Input::Status {
        t_mono_ns: clock::mono_ns(),
        status: Status {
            component: "upload".into(),
            state: "failed".into(),
            counters: BTreeMap::new(),
            detail,
        },
    });
}

impl DaemonUploader {
    /// Start uploading the closed recordings of `dir`. Fails only if the `[upload]` section
    /// cannot make a client (its credentials file unreadable).
    /// `lake_hook` makes each verified file's derived lake tables (`None`: none are put).
    pub fn spawn(
        u: &UploadSection,
        key_pair: super::credentials::Credentials,
        dir: PathBuf,
        tx: Sender<Input>,
        lake_hook: Option<Arc<dyn super::transfer::LakeHook>>,
    ) -> anyhow::Result<Self> {
        let mut target = super::target(u, key_pair)?;
        target.lake_hook = lake_hook;
        let closing = Arc::new(AtomicBool::new(false));
        let c = closing.clone();
        let failed = Arc::new(AtomicBool::new(false));
        let failed_in = failed.clone();
        let (parallel, min_free) = (u.parallel, (u.min_free_gb * 1e9) as u64);
        let thread = std::thread::Builder::new()
            .name("upload".into())
            .spawn(move || {
                let tell = tx.clone();
                // A failure of the thread itself (its runtime, a panic in a library) must be
                // seen: an event, the status `failed`, and a non-zero exit of the daemon.
                let why = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    let rt = tokio::runtime::Builder::new_current_thread()
                        .enable_all()
                        .build()
                        .map_err(|e| format!("cannot start its runtime: {e}"))?;
                    let mut w = Worker {
                        target,
                        dir,
                        tx,
                        parallel,
                        min_free,
                        state: State::default(),
                        retry: HashMap::new(),
                    };
                    rt.block_on(w.run(&c));
                    Ok::<(), String>(())
                })) {
                    Ok(Ok(())) => return,
                    Ok(Err(e)) => e,
                    Err(p) => format!("it stopped on an internal error ({})", panic_text(&p)),
                };
                failed_in.store(true, Ordering::Relaxed);
                tracing::error!(
                    "upload: {why}; nothing more is uploaded until the daemon restarts"
                );
                thread_failed(&tell, &why);
            })?;
        Ok(Self {
            closing,
            failed,
            thread: Some(thread),
        })
    }

    /// Upload what is left for at most [`GRACE`], then stop. `false` when the upload thread
    /// failed (the daemon then exits non-zero).
    pub fn finish(mut self) -> bool {
        self.closing.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        !self.failed.load(Ordering::Relaxed)
    }
}

/// What `/roadlog/status` shows of the uploader.
#[derive(Default)]
struct State {
    queued_files: usize,
    queued_bytes: u64,
    in_flight: usize,
    uploaded_files: u64,
    uploaded_bytes: u64,
    failures: u64,
    deleted_for_space: u64,
    /// Below `min_free_gb` with nothing uploaded left to delete (told once until it clears).
    low_disk_told: bool,
    last_success: Option<Instant>,
    last_error: String,
}

/// A failed file: how often, when next, and the last error text.
struct Retry {
    fails: u32,
    next: Instant,
    error: String,
}

struct Worker {
    target: Target,
    dir: PathBuf,
    tx: Sender<Input>,
    parallel: usize,
    min_free: u64,
    state: State,
    retry: HashMap<PathBuf, Retry>,
}

impl Worker {
    async fn run(&mut self, closing: &AtomicBool) {
        let aborted = self.target.abort_orphans(&self.dir).await;
        if aborted > 0 {
            self.event(
                "aborted_orphan_uploads",
                format!("{aborted} unfinished upload(s) of deleted files aborted"),
            );
        }
        let mut deadline: Option<Instant> = None;
        loop {
            if closing.load(Ordering::Relaxed) && deadline.is_none() {
                deadline = Some(Instant::now() + GRACE);
                // Files failing with a pause get one more try now.
                self.retry
                    .values_mut()
                    .for_each(|r| r.next = Instant::now());
            }
            let due = self.due();
            if due.is_empty() {
                if deadline.is_some() {
                    break;
                }
                self.free_space();
                self.publish();
                tokio::time::sleep(Duration::from_secs(1)).await;
                continue;
            }
            let batch = self.upload_batch(due);
            let results = match deadline {
                Some(d) => match tokio::time::timeout_at(d.into(), batch).await {
                    Ok(r) => r,
                    Err(_) => {
                        tracing::warn!(
                            "upload: stopping with files left; they resume at the next start"
                        );
                        break;
                    }
                },
                None => batch.await,
            };
            for (path, r) in results {
                self.record(path, r);
            }
            self.publish();
            if deadline.is_some_and(|d| Instant::now() >= d) {
                break;
            }
        }
        self.state.in_flight = 0;
        self.publish();
    }

    /// The pending files whose retry pause is over, oldest first, at most `parallel`.
    fn due(&mut self) -> Vec<PathBuf> {
        let pending = super::pending(&self.dir);
        self.state.queued_files = pending.len();
        self.state.queued_bytes = pending
            .iter()
            .filter_map(|p| p.metadata().ok())
            .map(|m| m.len())
            .sum();
        self.retry.retain(|p, _| pending.contains(p));
        let now = Instant::now();
        pending
            .into_iter()
            .filter(|p| self.retry.get(p).is_none_or(|r| r.next <= now))
            .take(self.parallel)
            .collect()
    }

    fn upload_batch(
        &mut self,
        files: Vec<PathBuf>,
    ) -> impl std::future::Future<Output = Vec<(PathBuf, anyhow::Result<super::Uploaded>)>> + '_
    {
        self.state.in_flight = files.len();
        self.publish();
        let target = &self.target;
        async move {
            let jobs = files.into_iter().map(|f| async move {
                let r = target.upload(&f, &|_| {}).await;
                (f, r)
            });
            futures_util::future::join_all(jobs).await
        }
    }

    fn record(&mut self, path: PathBuf, r: anyhow::Result<super::Uploaded>) {
        match r {
            Ok(u) => {
                self.retry.remove(&path);
                self.state.uploaded_files += 1;
                self.state.uploaded_bytes += u.size;
                self.state.last_success = Some(Instant::now());
                let after = closed_ago(u.modified);
                tracing::info!("{}", u.describe());
                if matches!(
                    u.how,
                    super::How::Multipart {
                        restarted: true,
                        ..
                    }
                ) {
                    self.event(
                        "upload_restarted",
                        format!(
                            "{}: the server refused the parts its journal named; the upload started over",
                            u.path.display()
                        ),
                    );
                }
                if let Some(Err(e)) = &u.derived {
                    self.event(
                        "derive_failed",
                        format!(
                            "{}: its derived lake tables were not put: {e}; the upload stands (`roadlog index` rebuilds them)",
                            u.path.display()
                        ),
                    );
                }
                let mut n = Notice::new(
                    "upload",
                    "file_uploaded",
                    super::uploaded_detail(&u.path, &u.key, u.size, &u.sha256, &after, u.deleted),
                );
                n.uploaded = Some(crate::core::event::Uploaded {
                    key: u.key.clone(),
                    bytes: u.size,
                    sha256: u.sha256.clone(),
                });
                self.notice(n);
            }
            Err(e) => {
                self.state.failures += 1;
                let text = format!("{e:#}");
                self.state.last_error = text.clone();
                let r = self.retry.entry(path.clone()).or_insert(Retry {
                    fails: 0,
                    next: Instant::now(),
                    error: String::new(),
                });
                r.fails += 1;
                let pause = Duration::from_secs(1u64 << r.fails.min(9)).min(MAX_BACKOFF);
                r.next = Instant::now() + pause;
                if r.fails == 1 || r.error != text {
                    r.error = text.clone();
                    tracing::warn!("upload: {}: {text}; kept, tried again", path.display());
                    self.event(
                        "upload_failed",
                        format!(
                            "{}: {text}; the local file is kept and tried again in {} s",
                            path.display(),
                            pause.as_secs()
                        ),
                    );
                }
            }
        }
    }

    /// Below `min_free_gb` free, delete uploaded (verified) recordings, oldest first.
    fn free_space(&mut self) {
        if self.min_free == 0 {
            return;
        }
        let mut uploaded: Vec<PathBuf> = std::fs::read_dir(&self.dir)
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .filter(|p| {
                p.extension().is_some_and(|x| x == "mcap")
                    && crate::storage::upload_ledger::is_uploaded(p)
            })
            .collect();
        uploaded.sort();
        for p in uploaded {
            match crate::storage::folder::free_bytes(&self.dir) {
                Some(free) if free < self.min_free => {}
                _ => {
                    self.state.low_disk_told = false;
                    return;
                }
            }
            let len = p.metadata().map(|m| m.len()).unwrap_or(0);
            if std::fs::remove_file(&p).is_ok() {
                crate::storage::upload_ledger::forget(&p);
                let _ = crate::storage::file::sync_dir(&self.dir);
                self.state.deleted_for_space += 1;
                self.event(
                    "deleted_for_free_space",
                    format!("{} ({len} bytes; uploaded and verified)", p.display()),
                );
            }
        }
        // Still below: what is left waits for the link, and recording goes on.
        if let Some(free) = crate::storage::folder::free_bytes(&self.dir)
            && free < self.min_free
            && !self.state.low_disk_told
        {
            self.state.low_disk_told = true;
            self.event(
                "low_disk_space",
                format!(
                    "{:.2} GB free, below min_free_gb {:.2}; nothing uploaded is left to delete; \
                     {} file(s), {:.1} MB wait for the upload and are kept",
                    free as f64 / 1e9,
                    self.min_free as f64 / 1e9,
                    self.state.queued_files,
                    self.state.queued_bytes as f64 / 1e6
                ),
            );
        }
    }

    fn event(&self, kind: &str, detail: String) {
        self.notice(Notice::new("upload", kind, detail));
    }

    fn notice(&self, notice: Notice) {
        let _ = self.tx.try_send(Input::Notice {
            t_mono_ns: clock::mono_ns(),
            notice,
            reset: None,
        });
    }

    fn publish(&self) {
        let s = &self.state;
        let mut c = BTreeMap::new();
        c.insert("files_queued".to_string(), s.queued_files as f64);
        c.insert("bytes_queued".to_string(), s.queued_bytes as f64);
        c.insert("in_flight".to_string(), s.in_flight as f64);
        c.insert("files_uploaded".to_string(), s.uploaded_files as f64);
        c.insert("bytes_uploaded".to_string(), s.uploaded_bytes as f64);
        c.insert("failures".to_string(), s.failures as f64);
        c.insert(
            "deleted_for_free_space".to_string(),
            s.deleted_for_space as f64,
        );
        if let Some(t) = s.last_success {
            c.insert("last_success_age_s".to_string(), t.elapsed().as_secs_f64());
        }
        let state = if s.in_flight > 0 {
            "uploading"
        } else if !self.retry.is_empty() {
            "retrying"
        } else {
            "idle"
        };
        let _ = self.tx.try_send(Input::Status {
            t_mono_ns: clock::mono_ns(),
            status: Status {
                component: "upload".into(),
                state: state.into(),
                counters: c,
                detail: s.last_error.clone(),
            },
        });
    }
}

/// How long ago a file was last written (its close), as `12.3 s`.
fn closed_ago(modified: Option<std::time::SystemTime>) -> String {
    match modified.and_then(|m| m.elapsed().ok()) {
        Some(d) => format!("{:.1} s", d.as_secs_f64()),
        None => "? s".into(),
    }
}
