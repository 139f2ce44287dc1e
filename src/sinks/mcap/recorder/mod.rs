//! The recorder sink: writes the event stream to rotating MCAP files.
//!
//! * Files are `DIR/PREFIX-sSSSS-NNN.mcap.active` while open and renamed to `.mcap` when
//!   closed (session number `SSSS` = one more than any in DIR; split number `NNN`).
//! * Chunks are zstd-compressed and indexed; the current chunk is finished and the file fsync'd
//!   every `flush_interval` (driven by [`Recorder::tick`] with the caller's real-time clock).
//! * A new file starts when the current one reaches `max_file_bytes` or spans
//!   `max_file_duration` of monotonic time; the message that triggers it is the first of the new
//!   file, so nothing is lost or duplicated. MCAP `sequence` counts per topic across the whole
//!   session, so concatenated files show any gap.
//! * `log_time` never goes backwards per channel within a file: small backward steps of the
//!   time base are clamped, large ones start a new file.
//! * Write errors (disk full, I/O) are returned by every `mcap` call here (unlike the foxglove
//!   channel API, which hides them): the file is abandoned as `.active`, the error is reported
//!   as a notice, messages are counted as dropped while no file is open, and a new file is
//!   tried every `retry_interval`. Abandoned files are recovered when writing works again.
//! * At start every leftover `.active` file in DIR is recovered to a valid `.mcap`.

use crate::core::codec::{self, ChannelSpec};
use crate::core::event::{Envelope, Notice, Payload, Status};
use crate::sinks::log_order::{LogOrder, is_large_step_back};
use crate::sinks::mcap::chunked::{ChunkedWriter, MessageHeader};
use crate::storage::file::{FileStats, SyncFile, sync_dir};
use crate::storage::folder::{
    FolderLock, Leftover, leftover_notice, recover_leftover, recover_leftovers,
};
use crate::storage::metadata;
use crate::storage::recover::RecoverReport;
use std::collections::{BTreeMap, HashMap};
use std::fs::OpenOptions;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;

#[derive(Debug, Clone)]
pub struct RecorderConfig {
    pub dir: PathBuf,
    pub prefix: String,
    pub flush_interval_ns: u64,
    pub max_file_bytes: Option<u64>,
    pub max_file_duration_ns: Option<u64>,
    pub retry_interval_ns: u64,
    pub chunk_size: u64,
    /// Test hook: every file fails like a full disk after this many bytes.
    pub fail_after_bytes: Option<u64>,
    /// Write exactly this one file (import/export): no session numbering, no rotation.
    pub single_file: Option<PathBuf>,
    /// Keep the folder's finished recordings (`PREFIX-s*.mcap`) under this many bytes, with
    /// the open file counted: the oldest finished files are deleted first, never an open one.
    pub max_total_bytes: Option<u64>,
    /// An uploader takes the finished files: the quota deletes uploaded ones first, and
    /// deleting one not yet uploaded is a `deleted_not_uploaded` event.
    pub uploading: bool,
}

impl RecorderConfig {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self {
            dir: dir.into(),
            prefix: "roadlog".into(),
            flush_interval_ns: 1_000_000_000,
            max_file_bytes: None,
            max_file_duration_ns: None,
            retry_interval_ns: 5_000_000_000,
            chunk_size: 1024 * 1024,
            fail_after_bytes: None,
            single_file: None,
            max_total_bytes: None,
            uploading: false,
        }
    }
}

struct OpenFile {
    writer: ChunkedWriter<SyncFile>,
    path_active: PathBuf,
    stats: Arc<FileStats>,
    /// A second handle on the file, to see its link count drop to 0 (deleted).
    probe: Option<std::fs::File>,
    /// This file's channel id of each topic, by the recorder's topic index.
    channels: Vec<Option<u16>>,
    /// Keeps `log_time` non-decreasing per channel id within this file.
    order: LogOrder<u16>,
    first_mono: Option<u64>,
    messages: u64,
    dirty: bool,
}

/// What the recorder has done (published on the status channel, returned by
/// [`Recorder::counts`]).
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct RecorderCounts {
    /// Messages written.
    pub messages: u64,
    /// Messages dropped because no file was open.
    pub dropped: u64,
    pub files_closed: u64,
    /// Finished files deleted to keep the folder under its quota.
    pub deleted_for_quota: u64,
    pub write_errors: u64,
    pub flushes: u64,
    /// log_times moved forward to keep a channel non-decreasing.
    pub clamped: u64,
    /// Files deleted by someone else while being written, and the messages they held.
    pub files_lost: u64,
    pub messages_lost: u64,
}

pub struct Recorder {
    cfg: RecorderConfig,
    metadata: BTreeMap<String, String>,
    session: u32,
    split: u32,
    file: Option<OpenFile>,
    /// Every topic seen, its index into `sequences` and each file's `channels` (one hash
    /// lookup per message, with a fast hasher: the sip hash and two string-keyed maps were
    /// ~5 % of the daemon thread at 4 × 8 000 CAN frames/s).
    topics: HashMap<String, usize, foldhash::fast::RandomState>,
    /// Sequence number of the last message per topic, continuous across files.
    sequences: Vec<u32>,
    last_flush_ns: Option<u64>,
    last_retry_ns: Option<u64>,
    abandoned: Vec<PathBuf>,
    closed: Vec<PathBuf>,
    notices: Vec<Notice>,
    counters: RecorderCounts,
    last_error: Option<String>,
    quota_warned: bool,
    /// The folder lock (held while the recorder lives).
    _lock: Option<FolderLock>,
}

/// An error shown with every cause under it, `outer: inner: root`.
fn chain(err: &dyn std::error::Error) -> String {
    let mut s = err.to_string();
    let mut cause = err.source();
    while let Some(c) = cause {
        let c_s = c.to_string();
        if !s.contains(&c_s) {
            s.push_str(": ");
            s.push_str(&c_s);
        }
        cause = c.source();
    }
    s
}

fn notice(kind: &str, detail: String) -> Notice {
    Notice::new("recorder", kind, detail)
}

/// Session numbers already used in `dir` (from file names `PREFIX-sNNNN-…`).
fn max_session(dir: &Path, prefix: &str) -> u32 {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return 0;
    };
    let pat = format!("{prefix}-s");
    rd.filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            let rest = name.strip_prefix(&pat)?;
            rest.get(..4)?.parse::<u32>().ok()
        })
        .max()
        .unwrap_or(0)
}

impl Recorder {
    /// Create the directory, recover leftovers, open the first file.
    pub fn start(
        cfg: RecorderConfig,
        metadata: BTreeMap<String, String>,
    ) -> anyhow::Result<(Self, Vec<RecoverReport>)> {
        use anyhow::Context;
        std::fs::create_dir_all(&cfg.dir).with_context(|| {
            format!(
                "recording folder {}: cannot create it; set [recorder] dir to a writable folder",
                cfg.dir.display()
            )
        })?;
        let mut reports = vec![];
        let mut notices = vec![];
        let lock = if cfg.single_file.is_some() {
            None
        } else {
            Some(FolderLock::acquire(&cfg.dir)?)
        };
        let leftovers = if cfg.single_file.is_some() {
            vec![]
        } else {
            recover_leftovers(&cfg.dir)
        };
        for (p, l) in leftovers {
            let (kind, text) = leftover_notice(&p, &l);
            if kind == "recovered" {
                tracing::warn!("recovered leftover {text}");
            } else {
                tracing::error!("could not recover a leftover file: {text}");
            }
            notices.push(notice(kind, text));
            if let Leftover::Recovered { report, .. } = l {
                reports.push(report);
            }
        }
        let session = max_session(&cfg.dir, &cfg.prefix) + 1;
        let mut metadata = metadata; // every session is a recording, whoever starts it
        let id = metadata.entry(metadata::RECORDING_ID.into());
        id.or_insert_with(crate::os::new_recording_id);
        let mut rec = Self {
            cfg,
            metadata,
            session,
            split: 0,
            file: None,
            topics: HashMap::default(),
            sequences: vec![],
            last_flush_ns: None,
            last_retry_ns: None,
            abandoned: vec![],
            closed: vec![],
            notices,
            counters: RecorderCounts::default(),
            last_error: None,
            quota_warned: false,
            _lock: lock,
        };
        rec.open_next().with_context(|| {
            format!(
                "recording folder {}: cannot open a new file",
                rec.cfg.dir.display()
            )
        })?;
        Ok((rec, reports))
    }

    pub fn session(&self) -> u32 {
        self.session
    }

    pub fn current_file(&self) -> Option<&Path> {
        self.file.as_ref().map(|f| f.path_active.as_path())
    }

    /// Notices produced since the last call (rotation, errors, recovery).
    pub fn take_notices(&mut self) -> Vec<Notice> {
        std::mem::take(&mut self.notices)
    }

    fn open_next(&mut self) -> anyhow::Result<()> {
        if self.cfg.single_file.is_none() && !self.cfg.dir.exists() {
            // The folder was deleted under us: make it again, and lock it again.
            std::fs::create_dir_all(&self.cfg.dir)?;
            self._lock = Some(FolderLock::acquire(&self.cfg.dir)?);
        }
        self.split += 1;
        let path = match &self.cfg.single_file {
            Some(p) => {
                let mut s = p.clone().into_os_string();
                s.push(".active");
                PathBuf::from(s)
            }
            None => self.cfg.dir.join(format!(
                "{}-s{:04}-{:03}.mcap.active",
                self.cfg.prefix, self.session, self.split
            )),
        };
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)?;
        // A file created but not initialised is abandoned, and recovered or removed later.
        self.init_file(file, path.clone())
            .inspect_err(|_| self.abandoned.push(path))
    }

    /// Header, metadata record and first fsync of a newly created file.
    fn init_file(&mut self, file: std::fs::File, path: PathBuf) -> anyhow::Result<()> {
        let stats = Arc::new(FileStats::default());
        let probe = file.try_clone().ok();
        let sync = SyncFile::new(file, stats.clone(), self.cfg.fail_after_bytes);
        let library = concat!("roadlog/", env!("CARGO_PKG_VERSION"));
        let mut writer = ChunkedWriter::new(sync, self.cfg.chunk_size as usize, library)?;
        let mut meta = self.metadata.clone();
        meta.insert(metadata::SESSION.into(), self.session.to_string());
        meta.insert(metadata::SPLIT.into(), self.split.to_string());
        writer.write_metadata(metadata::SESSION_RECORD, &meta)?;
        writer.flush()?;
        sync_dir(&self.cfg.dir)?;
        tracing::info!("recording to {}", path.display());
        self.file = Some(OpenFile {
            writer,
            path_active: path,
            stats,
            probe,
            channels: vec![],
            order: LogOrder::default(),
            first_mono: None,
            messages: 0,
            dirty: false,
        });
        Ok(())
    }

    /// `err` with its causes: the `mcap` crate's I/O error says only "I/O error from writing",
    /// the cause underneath says "No space left on device".
    fn fail(&mut self, what: &str, err: String) {
        let msg = format!("{what}: {err}");
        tracing::error!("recorder: {msg}; recording paused, will retry");
        self.counters.write_errors += 1;
        self.last_error = Some(msg.clone());
        self.notices.push(notice("write_error", msg));
        if let Some(f) = self.file.take() {
            // The writer is in its failed state; its file stays as `.active` for recovery.
            drop(f.writer.into_inner());
            if f.path_active.exists() {
                self.abandoned.push(f.path_active);
            }
        }
    }

    /// Finish the current file and rename it. Errors are reported, not returned.
    fn close_current(&mut self, reason: &str) {
        let Some(mut f) = self.file.take() else {
            return;
        };
        match f.writer.finish() {
            Ok(_) => {
                drop(f.writer.into_inner());
                let done = f.path_active.with_extension("");
                match std::fs::rename(&f.path_active, &done).and_then(|_| sync_dir(&self.cfg.dir)) {
                    Ok(()) => {
                        self.counters.files_closed += 1;
                        tracing::info!("closed {} ({reason})", done.display());
                        self.notices.push(notice(
                            "file_closed",
                            format!("{} ({reason}, {} messages)", done.display(), f.messages),
                        ));
                        self.closed.push(done);
                        self.enforce_quota();
                    }
                    Err(e) => {
                        self.file = None;
                        self.fail("rename", chain(&e));
                        self.abandoned.push(f.path_active);
                    }
                }
            }
            Err(e) => {
                self.file = Some(f);
                self.fail("finish", chain(&e));
            }
        }
    }

    /// Start a new file now (SIGHUP, clock step).
    pub fn rotate(&mut self, reason: &str) {
        if self.file.is_none() {
            return;
        }
        self.close_current(reason);
        if let Err(e) = self.open_next() {
            self.fail("open", format!("{e:#}"));
        }
    }

    /// The time base changed by `delta_ns`; a large backward change starts a new file.
    pub fn on_time_base_change(&mut self, delta_ns: i64) {
        if is_large_step_back(delta_ns) {
            self.rotate("clock stepped back");
        }
    }

    fn needs_rotation(&self, f: &OpenFile, t_mono: u64) -> Option<&'static str> {
        if f.messages == 0 || self.cfg.single_file.is_some() {
            return None;
        }
        if let Some(max) = self.cfg.max_file_bytes
            && f.stats.bytes.load(Ordering::Relaxed) >= max
        {
            return Some("size limit");
        }
        if let (Some(max), Some(first)) = (self.cfg.max_file_duration_ns, f.first_mono)
            && t_mono.saturating_sub(first) >= max
        {
            return Some("duration limit");
        }
        None
    }

    /// Record one envelope (all its channels). A clock anchor that moved the time base far
    /// back starts a new file first ([`Self::on_time_base_change`]).
    pub fn write(&mut self, env: &Envelope) {
        if let Payload::Clock(a) = &env.payload
            && a.offset_change_ns != 0
        {
            self.on_time_base_change(a.offset_change_ns);
        }
        if let Some(reason) = self
            .file
            .as_ref()
            .and_then(|f| self.needs_rotation(f, env.t_mono_ns))
        {
            self.rotate(reason);
        }
        match codec::direct(env) {
            Some(d) => self.write_message(env, d.topic, || d.spec(), |b| d.encode_into(b)),
            None => {
                for e in &codec::encode(env) {
                    self.write_message(
                        env,
                        &e.topic,
                        || e.spec(),
                        |b| b.extend_from_slice(&e.data),
                    );
                }
            }
        }
    }

    /// One message of `topic_name`: `spec` gives its channel's schema when the file has no
    /// such channel yet, `data` appends its bytes.
    fn write_message(
        &mut self,
        env: &Envelope,
        topic_name: &str,
        spec: impl FnOnce() -> ChannelSpec,
        data: impl FnOnce(&mut Vec<u8>),
    ) {
        let topic = match self.topics.get(topic_name) {
            Some(&i) => i,
            None => {
                self.topics
                    .insert(topic_name.to_string(), self.sequences.len());
                self.sequences.push(0);
                self.sequences.len() - 1
            }
        };
        self.sequences[topic] = self.sequences[topic].wrapping_add(1);
        let seq = self.sequences[topic];
        let Some(f) = self.file.as_mut() else {
            self.counters.dropped += 1;
            return;
        };
        if f.channels.len() <= topic {
            f.channels.resize(topic + 1, None);
        }
        let cid = match f.channels[topic] {
            Some(c) => c,
            None => {
                let ChannelSpec {
                    schema_name,
                    schema_encoding,
                    schema_data,
                    message_encoding,
                } = spec();
                let r = f
                    .writer
                    .add_schema(&schema_name, &schema_encoding, &schema_data)
                    .and_then(|sid| {
                        f.writer
                            .add_channel(sid, topic_name, &message_encoding, &BTreeMap::new())
                    });
                match r {
                    Ok(c) => {
                        f.channels[topic] = Some(c);
                        c
                    }
                    Err(err) => {
                        self.counters.dropped += 1;
                        self.fail("write", chain(&err));
                        return;
                    }
                }
            }
        };
        let log_time = f.order.stamp(cid, env.log_time_ns);
        if log_time != env.log_time_ns {
            self.counters.clamped += 1;
        }
        let header = MessageHeader {
            channel_id: cid,
            sequence: seq,
            log_time,
            publish_time: env.source_time_ns.unwrap_or(log_time),
        };
        match f.writer.write_with(&header, data) {
            Ok(()) => {
                f.messages += 1;
                f.dirty = true;
                f.first_mono.get_or_insert(env.t_mono_ns);
                self.counters.messages += 1;
            }
            Err(err) => {
                self.counters.dropped += 1;
                self.fail("write", chain(&err));
            }
        }
    }

    /// Flush + fsync when due; retry after errors. `now_ns` is the real monotonic time.
    pub fn tick(&mut self, now_ns: u64) {
        if let Some(f) = self.file.as_mut() {
            let due = self
                .last_flush_ns
                .is_none_or(|t| now_ns.saturating_sub(t) >= self.cfg.flush_interval_ns);
            if due {
                self.last_flush_ns = Some(now_ns);
                if f.dirty {
                    match f.writer.flush() {
                        Ok(()) => {
                            f.dirty = false;
                            self.counters.flushes += 1;
                        }
                        Err(e) => self.fail("flush", chain(&e)),
                    }
                }
                self.check_deleted();
            }
        } else {
            let due = self
                .last_retry_ns
                .is_none_or(|t| now_ns.saturating_sub(t) >= self.cfg.retry_interval_ns);
            if due {
                self.last_retry_ns = Some(now_ns);
                self.retry();
            }
        }
    }

    /// Status for the status channel.
    /// The counts so far.
    pub fn counts(&self) -> RecorderCounts {
        self.counters.clone()
    }

    pub fn status(&self, now_ns: u64) -> Status {
        let c = &self.counters;
        let mut counters = BTreeMap::from([
            ("messages".to_string(), c.messages as f64),
            ("dropped".to_string(), c.dropped as f64),
            ("files_closed".to_string(), c.files_closed as f64),
            ("deleted_for_quota".to_string(), c.deleted_for_quota as f64),
            ("files_lost".to_string(), c.files_lost as f64),
            ("messages_lost".to_string(), c.messages_lost as f64),
            ("write_errors".to_string(), c.write_errors as f64),
            ("flushes".to_string(), c.flushes as f64),
            ("clamped_log_times".to_string(), c.clamped as f64),
        ]);
        if let Some(f) = &self.file {
            counters.insert(
                "file_bytes".into(),
                f.stats.bytes.load(Ordering::Relaxed) as f64,
            );
            counters.insert(
                "fsyncs".into(),
                f.stats.syncs.load(Ordering::Relaxed) as f64,
            );
        }
        if let Some(free) = crate::storage::folder::free_bytes(&self.cfg.dir) {
            counters.insert("free_bytes".into(), free as f64);
        }
        if let Some(t) = self.last_flush_ns {
            counters.insert(
                "since_flush_s".into(),
                now_ns.saturating_sub(t) as f64 / 1e9,
            );
        }
        Status {
            component: "recorder".into(),
            state: if self.file.is_some() {
                "recording".into()
            } else {
                "failed".into()
            },
            counters,
            detail: match (&self.file, &self.last_error) {
                (Some(f), _) => f.path_active.display().to_string(),
                (None, Some(e)) => e.clone(),
                (None, None) => String::new(),
            },
        }
    }

    /// Finish and rename the current file. Returns the closed files of the session.
    pub fn close(mut self) -> Vec<PathBuf> {
        self.close_current("shutdown");
        self.recover_abandoned();
        self.closed.sort();
        self.closed
    }
}

mod housekeeping;

#[cfg(test)]
mod tests;
