//! zstd for the chunked writer on a thread of its own: a chunk that is full is compressed
//! (and its CRC taken) while the next one fills, so an offline write (`import`, `bench can`)
//! keeps one core on parsing, decoding and building records. The live recorder's chunks
//! mostly end at its 1 s flush, which waits for them, so its CPU is the same either way.
//!
//! Measured (`roadlog bench can`, 200 000 frames, 2 cores): zstd level 1 of a chunk is about
//! 0.15 µs a frame (137 bytes at 914 MB/s), a fifth of the whole parse + decode + record.

use std::io;

/// A chunk's records, sealed: compressed on the thread, then written by the writer.
pub(super) struct Sealed {
    pub records: Vec<u8>,
    /// (first, last) log time.
    pub bounds: (u64, u64),
    /// By channel id: (log_time, offset in `records`) of each message.
    pub index: Vec<Vec<(u64, u64)>>,
    /// Filled on the thread, with the CRC of `records`.
    pub compressed: Vec<u8>,
    pub uncompressed_crc: u32,
}

/// The compression thread, with at most one chunk in flight.
pub(super) struct Compressor {
    jobs: Option<crossbeam_channel::Sender<Sealed>>,
    done: crossbeam_channel::Receiver<io::Result<Sealed>>,
    thread: Option<std::thread::JoinHandle<()>>,
    in_flight: bool,
}

fn stopped() -> io::Error {
    io::Error::other("the MCAP compression thread stopped")
}

impl Compressor {
    pub fn new(level: i32) -> io::Result<Self> {
        let mut zstd = zstd::bulk::Compressor::new(level)?;
        let (jobs, job_rx) = crossbeam_channel::bounded::<Sealed>(1);
        let (done_tx, done) = crossbeam_channel::bounded(1);
        let thread = std::thread::Builder::new()
            .name("mcap-zstd".into())
            .spawn(move || {
                for mut c in job_rx {
                    c.uncompressed_crc = crc32fast::hash(&c.records);
                    c.compressed.clear();
                    c.compressed
                        .reserve(zstd::zstd_safe::compress_bound(c.records.len()));
                    let r = zstd
                        .compress_to_buffer(&c.records, &mut c.compressed)
                        .map(|_| c);
                    if done_tx.send(r).is_err() {
                        break;
                    }
                }
            })?;
        Ok(Self {
            jobs: Some(jobs),
            done,
            thread: Some(thread),
            in_flight: false,
        })
    }

    /// Hand a chunk over (the one before must have been taken with [`take`](Self::take)).
    pub fn start(&mut self, c: Sealed) -> io::Result<()> {
        debug_assert!(!self.in_flight, "one chunk in flight at a time");
        self.jobs
            .as_ref()
            .ok_or_else(stopped)?
            .send(c)
            .map_err(|_| stopped())?;
        self.in_flight = true;
        Ok(())
    }

    /// The chunk handed over, compressed, once it is (`None`: nothing in flight).
    pub fn take(&mut self) -> Option<io::Result<Sealed>> {
        if !self.in_flight {
            return None;
        }
        self.in_flight = false;
        Some(self.done.recv().map_err(|_| stopped()).and_then(|r| r))
    }
}

impl Drop for Compressor {
    fn drop(&mut self) {
        self.jobs.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
