//! A file for the MCAP writer whose `flush()` also fsyncs.
//!
//! `mcap::Writer::flush()` finishes the current chunk and calls `flush()` on its stream, but a
//! `std::fs::File` flush does not reach the disk; this wrapper makes that call the durability
//! point (`sync_data`). It also counts bytes and syncs for the status channel, and can be told
//! to fail like a full disk after a number of bytes (for tests of the error path).

use std::fs::File;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// Counters shared with the recorder while the writer owns the file.
#[derive(Debug, Default)]
pub struct FileStats {
    /// Highest byte offset written (the file size).
    pub bytes: AtomicU64,
    pub syncs: AtomicU64,
}

pub struct SyncFile {
    inner: BufWriter<File>,
    pos: u64,
    stats: Arc<FileStats>,
    fail_after: Option<u64>,
}

impl SyncFile {
    pub fn new(file: File, stats: Arc<FileStats>, fail_after: Option<u64>) -> Self {
        Self {
            inner: BufWriter::with_capacity(256 * 1024, file),
            pos: 0,
            stats,
            fail_after,
        }
    }
}

impl Write for SyncFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if let Some(limit) = self.fail_after
            && self.pos + buf.len() as u64 > limit
        {
            return Err(io::Error::from_raw_os_error(libc::ENOSPC));
        }
        let n = self.inner.write(buf)?;
        self.pos += n as u64;
        self.stats.bytes.fetch_max(self.pos, Ordering::Relaxed);
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()?;
        self.inner.get_ref().sync_data()?;
        self.stats.syncs.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }
}

impl Seek for SyncFile {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.pos = self.inner.seek(pos)?;
        Ok(self.pos)
    }
}

/// fsync a directory so a rename in it is durable.
pub use roadlog_mcap::sync_dir;
