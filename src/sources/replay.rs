//! Replay: one or many MCAP files back into the event stream, in `log_time` order.
//!
//! Files are streamed (memory bounded by a chunk and a reorder window), merged across files,
//! and within a file re-sorted over a window of [`REORDER_WINDOW_NS`] (messages of different
//! channels are written in arrival order, which may differ slightly from `log_time` order).
//! Replayed envelopes carry `t_mono_ns = log_time` (the recorded stream's time base).

use crate::core::can_schema::CanLayout;
use crate::core::codec;
use crate::core::event::Envelope;
use crate::storage::read::McapFile;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub use crate::storage::read::read_metadata;

pub const REORDER_WINDOW_NS: u64 = 5_000_000_000;

/// One recorded message, as replay yields it.
#[derive(Debug, Clone)]
pub struct Recorded {
    pub topic: String,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    pub sequence: u32,
    pub data: Vec<u8>,
    /// The channel's decoded-CAN layout, when its schema gives one.
    pub layout: Option<Arc<CanLayout>>,
}

impl Recorded {
    /// The envelope for this message; `None` for derived or unknown channels.
    pub fn envelope(&self) -> Option<Envelope> {
        let payload = codec::decode_in(&self.topic, self.layout.as_ref(), &self.data)?;
        let own_time = (self.publish_time_ns != self.log_time_ns).then_some(self.publish_time_ns);
        Some(Envelope::at(self.log_time_ns, payload).with_source_time(own_time))
    }
}

struct FileStream {
    reader: McapFile,
    done: bool,
    last_t: u64,
}

/// Problems met while replaying (the replay goes on).
#[derive(Debug, Clone, Default)]
pub struct ReplayReport {
    /// What was skipped, per file: (file, one line per damaged region).
    pub unfinished: Vec<(PathBuf, String)>,
    pub messages: u64,
}

impl ReplayReport {
    /// Whether something was skipped (the commands then exit 3).
    pub fn lossy(&self) -> bool {
        !self.unfinished.is_empty()
    }
}

#[derive(PartialEq, Eq, PartialOrd, Ord)]
struct Key(u64, u64); // (log_time, arrival counter)

/// Merged, ordered messages from many files.
pub struct Replay {
    files: Vec<FileStream>,
    heap: BinaryHeap<Reverse<(Key, usize)>>,
    items: Vec<Option<Recorded>>,
    free: Vec<usize>,
    counter: u64,
    /// Only topics this accepts are yielded (the others are skipped before any copy).
    filter: Option<fn(&str) -> bool>,
    pub report: ReplayReport,
}

impl Replay {
    /// Open every file; an error names the first that cannot be opened or is not MCAP.
    pub fn open(paths: &[impl AsRef<Path>]) -> anyhow::Result<Self> {
        let mut files = vec![];
        for p in paths {
            files.push(FileStream {
                reader: McapFile::open(p.as_ref())?,
                done: false,
                last_t: 0,
            });
        }
        Ok(Self {
            files,
            heap: BinaryHeap::new(),
            items: vec![],
            free: vec![],
            counter: 0,
            filter: None,
            report: ReplayReport::default(),
        })
    }

    /// Bytes read so far, of all files (for a progress bar).
    pub fn bytes_read(&self) -> u64 {
        self.files.iter().map(|f| f.reader.position()).sum()
    }

    /// Yield only messages whose topic `keep` accepts.
    pub fn with_topic_filter(mut self, keep: fn(&str) -> bool) -> Self {
        self.filter = Some(keep);
        self
    }

    fn pull(&mut self, i: usize) -> bool {
        let f = &mut self.files[i];
        if f.done {
            return false;
        }
        match f.reader.next_message() {
            Some(m) if self.filter.is_some_and(|keep| !keep(&m.channel.topic)) => {
                f.last_t = f.last_t.max(m.log_time);
                true
            }
            Some(m) => {
                let r = Recorded {
                    topic: m.channel.topic.clone(),
                    log_time_ns: m.log_time,
                    publish_time_ns: m.publish_time,
                    sequence: m.sequence,
                    layout: m.channel.layout.clone(),
                    data: m.data,
                };
                f.last_t = f.last_t.max(r.log_time_ns);
                self.counter += 1;
                let key = Key(r.log_time_ns, self.counter);
                let slot = match self.free.pop() {
                    Some(s) => {
                        self.items[s] = Some(r);
                        s
                    }
                    None => {
                        self.items.push(Some(r));
                        self.items.len() - 1
                    }
                };
                self.heap.push(Reverse((key, slot)));
                true
            }
            None => {
                for p in f.reader.report.problems() {
                    self.report
                        .unfinished
                        .push((f.reader.path().to_path_buf(), p));
                }
                f.done = true;
                false
            }
        }
    }

    /// The open file that has been read least far, and how far.
    fn laggard(&self) -> Option<(usize, u64)> {
        self.files
            .iter()
            .enumerate()
            .filter(|(_, f)| !f.done)
            .map(|(i, f)| (i, f.last_t))
            .min_by_key(|&(_, t)| t)
    }
}

impl Iterator for Replay {
    type Item = Recorded;

    fn next(&mut self) -> Option<Recorded> {
        loop {
            let laggard = self.laggard();
            if let Some(Reverse((Key(t, _), _))) = self.heap.peek() {
                // Safe to release once every open file has read past it by the window.
                let safe = laggard.is_none_or(|(_, lt)| lt.saturating_sub(*t) > REORDER_WINDOW_NS);
                if safe {
                    let Reverse((_, slot)) = self.heap.pop()?;
                    self.free.push(slot);
                    self.report.messages += 1;
                    return self.items[slot].take();
                }
            }
            let (i, _) = laggard?;
            self.pull(i);
        }
    }
}
