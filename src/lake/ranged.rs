//! An object read by ranges, for the MCAP reader: `roadlog analyze s3://BUCKET/KEY.mcap`
//! reads the footer and summary first (the chunk index, channels and schemas) in blocks of
//! [`BLOCK`] fetched with ranged GETs, then the data front to back as one streamed GET — a
//! read that carries on where the last one ended starts the stream, which the reader then
//! drains piece by piece as the HTTP body arrives. Memory is one block and the stream's
//! current piece, whatever the object's size; a forward seek of at most [`SKIP`] is read
//! through on the stream, a farther one or a backward one is a block of its own. What is
//! read front to back is hashed on the way (SHA-256), so `roadlog index s3://…` reads an
//! object once for both its messages and its hash, with no temporary copy (issue 36).
//!
//! Two blocks of 4 MiB (the first version) held 2 × 4 MiB per worker plus the GET being
//! collected: `index` of 5 one-hour objects peaked at 66.9 MB (two workers) against 24.8 MB
//! from local files; docs/measured.md has the figures of this one.

use super::store::{S3Args, open};
use futures_util::StreamExt;
use futures_util::stream::BoxStream;
use object_store::path::Path as Key;
use object_store::{GetOptions, GetRange, ObjectStore, ObjectStoreExt};
use std::collections::HashMap;
use std::io::{Read, Seek, SeekFrom};
use std::sync::{Arc, Mutex};

/// Bytes per ranged GET of a block (the footer, the summary, a seek).
pub const BLOCK: u64 = 1 << 20;
/// A forward seek of at most this many bytes is read through on the stream.
pub const SKIP: u64 = 4 << 20;
/// A stream that fails mid-way is started again where it broke, this many times.
const RESTARTS: u32 = 3;

/// The streamed GET of `start..len`: the piece it last gave, which starts at `at`.
struct Streamed {
    body: BoxStream<'static, object_store::Result<bytes::Bytes>>,
    at: u64,
    piece: bytes::Bytes,
}

/// A seekable view of one object.
pub struct RangedObject {
    rt: Arc<tokio::runtime::Runtime>,
    store: Arc<dyn ObjectStore>,
    key: Key,
    len: u64,
    pos: u64,
    /// The last block fetched (start, bytes).
    block: (u64, bytes::Bytes),
    stream: Option<Streamed>,
    /// Where the last bytes handed out ended: a read there continues front to back.
    last_end: u64,
    restarts: u32,
    pub requests: u64,
    pub fetched: u64,
    /// SHA-256 of bytes `0..hashed_to`, fed as fetched bytes pass `hashed_to`.
    hash: sha2::Sha256,
    hashed_to: u64,
}

fn io_error(why: anyhow::Error) -> std::io::Error {
    std::io::Error::other(format!("{why:#}"))
}

impl RangedObject {
    fn new(
        rt: Arc<tokio::runtime::Runtime>,
        store: Arc<dyn ObjectStore>,
        key: Key,
        len: u64,
    ) -> Self {
        Self {
            rt,
            store,
            key,
            len,
            pos: 0,
            block: (0, bytes::Bytes::new()),
            stream: None,
            last_end: 0,
            restarts: 0,
            requests: 0,
            fetched: 0,
            hash: Default::default(),
            hashed_to: 0,
        }
    }

    /// Hash what of `bytes` (at `start`) carries the hash on.
    fn hash_on(&mut self, start: u64, bytes: &[u8]) {
        use sha2::Digest;
        let end = start + bytes.len() as u64;
        if (start..end).contains(&self.hashed_to) {
            self.hash
                .update(&bytes[(self.hashed_to - start) as usize..]);
            self.hashed_to = end;
        }
    }

    fn short(&self, start: u64, end: u64, got: u64) -> std::io::Error {
        // The object changed, or a server that does not honour ranges.
        std::io::Error::new(
            std::io::ErrorKind::UnexpectedEof,
            format!(
                "GET {} bytes {start}..{end}: the server sent {got} bytes; the object changed while being read",
                self.key
            ),
        )
    }

    /// The block of [`BLOCK`] bytes that holds `at`, by one ranged GET.
    fn fetch_block(&mut self, at: u64) -> std::io::Result<()> {
        let start = at - at % BLOCK;
        let end = (start + BLOCK).min(self.len);
        let (store, key) = (self.store.clone(), self.key.clone());
        // The old block goes before the new one comes: one block in memory.
        self.block = (0, bytes::Bytes::new());
        let b = self
            .rt
            .block_on(async move { store.get_range(&key, start..end).await })
            .map_err(|e| io_error(super::store::store_error(&format!("GET {}", self.key), &e)))?;
        self.requests += 1;
        self.fetched += b.len() as u64;
        if b.len() as u64 != end - start {
            return Err(self.short(start, end, b.len() as u64));
        }
        self.hash_on(start, &b);
        self.block = (start, b);
        Ok(())
    }

    /// Start the streamed GET of `at..len`.
    fn start_stream(&mut self, at: u64) -> std::io::Result<()> {
        self.stream = None;
        let (store, key, len) = (self.store.clone(), self.key.clone(), self.len);
        let opts = GetOptions {
            range: Some(GetRange::Bounded(at..len)),
            ..Default::default()
        };
        let got = self
            .rt
            .block_on(async move { store.get_opts(&key, opts).await })
            .map_err(|e| io_error(super::store::store_error(&format!("GET {}", self.key), &e)))?;
        self.requests += 1;
        if got.range != (at..len) {
            return Err(self.short(at, len, got.range.end.saturating_sub(got.range.start)));
        }
        self.stream = Some(Streamed {
            body: got.into_stream(),
            at,
            piece: bytes::Bytes::new(),
        });
        Ok(())
    }

    /// The stream's next piece; a stream that breaks is started again where it broke.
    fn next_piece(&mut self) -> std::io::Result<()> {
        let Some(s) = self.stream.as_mut() else {
            return Err(std::io::Error::other("no stream"));
        };
        let end = s.at + s.piece.len() as u64;
        let next = self.rt.block_on(s.body.next());
        match next {
            Some(Ok(piece)) if !piece.is_empty() => {
                self.fetched += piece.len() as u64;
                self.hash_on(end, &piece);
                if let Some(s) = self.stream.as_mut() {
                    (s.at, s.piece) = (end, piece);
                }
                Ok(())
            }
            Some(Ok(_)) => Ok(()),
            None if end >= self.len => Err(std::io::ErrorKind::UnexpectedEof.into()),
            None => Err(self.short(end, self.len, end)),
            Some(Err(e)) if self.restarts < RESTARTS => {
                self.restarts += 1;
                tracing::debug!("{}: the stream broke at byte {end} ({e}); again", self.key);
                self.start_stream(end)
            }
            Some(Err(e)) => Err(io_error(super::store::store_error(
                &format!("GET {}", self.key),
                &e,
            ))),
        }
    }

    /// Bytes of the object from `at` on (at least one), by the block, the stream, or a
    /// new one of either; `front_to_back` says the caller reads on from here.
    fn bytes_at(&mut self, at: u64, front_to_back: bool) -> std::io::Result<bytes::Bytes> {
        let (bs, b) = (self.block.0, self.block.1.len() as u64);
        if at >= bs && at < bs + b {
            self.last_end = bs + b;
            return Ok(self.block.1.slice((at - bs) as usize..));
        }
        let on_stream = self
            .stream
            .as_ref()
            .is_some_and(|s| at >= s.at && at <= s.at + s.piece.len() as u64 + SKIP);
        if !on_stream {
            if front_to_back || at == self.last_end {
                self.start_stream(at)?;
            } else {
                self.fetch_block(at)?;
                return self.bytes_at(at, false);
            }
        }
        loop {
            match self.stream.as_ref() {
                Some(s) if at < s.at + s.piece.len() as u64 => {
                    self.last_end = s.at + s.piece.len() as u64;
                    return Ok(s.piece.slice((at - s.at) as usize..));
                }
                Some(_) => self.next_piece()?,
                None => return Err(std::io::Error::other("no stream")),
            }
        }
    }
}

impl Read for RangedObject {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.pos >= self.len || buf.is_empty() {
            return Ok(0);
        }
        let b = self.bytes_at(self.pos, false)?;
        let n = buf.len().min(b.len());
        buf[..n].copy_from_slice(&b[..n]);
        self.pos += n as u64;
        Ok(n)
    }
}

impl crate::storage::read::source::RemoteBytes for RangedObject {
    fn sha256_of_all(&mut self) -> Option<std::io::Result<String>> {
        use sha2::Digest;
        let mut rest = || {
            while self.hashed_to < self.len {
                // Bytes fetched are hashed as they come; bytes held from before are here.
                let at = self.hashed_to;
                let b = self.bytes_at(at, true)?;
                if self.hashed_to == at {
                    self.hash.update(&b);
                    self.hashed_to = at + b.len() as u64;
                }
            }
            std::io::Result::Ok(crate::core::event::hex_encode(
                &self.hash.clone().finalize(),
            ))
        };
        Some(rest())
    }
}

impl Seek for RangedObject {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        let p = match to {
            SeekFrom::Start(p) => p as i128,
            SeekFrom::End(d) => self.len as i128 + d as i128,
            SeekFrom::Current(d) => self.pos as i128 + d as i128,
        };
        if p < 0 {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "seek before the start",
            ));
        }
        self.pos = p as u64;
        Ok(self.pos)
    }
}

impl Drop for RangedObject {
    fn drop(&mut self) {
        tracing::debug!(
            "{}: {} bytes of {} in {} ranged reads",
            self.key,
            self.fetched,
            self.len,
            self.requests
        );
    }
}

/// An opener for the MCAP reader: local files, and `s3://BUCKET/KEY` paths by ranged
/// reads from `s3`'s server — one client (and its pool of connections) per bucket, shared
/// by every object opened.
pub fn opener(s3: &S3Args) -> anyhow::Result<crate::storage::read::Opener> {
    let rt = Arc::new(
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?,
    );
    let s3 = s3.clone();
    let clients: Mutex<HashMap<String, Arc<dyn ObjectStore>>> = Mutex::default();
    let remote = move |url: &str| {
        let rest = url.strip_prefix("s3://").unwrap_or(url);
        let (bucket, key) = rest
            .split_once('/')
            .ok_or_else(|| anyhow::anyhow!("{url}: use s3://BUCKET/KEY"))?;
        let store = {
            let mut clients = clients
                .lock()
                .map_err(|_| anyhow::anyhow!("{url}: a reader thread failed"))?;
            match clients.get(bucket) {
                Some(s) => s.clone(),
                None => {
                    let s = open(&format!("s3://{bucket}"), &s3, false)?.store;
                    clients.insert(bucket.to_string(), s.clone());
                    s
                }
            }
        };
        let key = Key::from(key);
        let (st, k) = (store.clone(), key.clone());
        let meta = rt
            .block_on(async move { st.head(&k).await })
            .map_err(|e| super::store::store_error(&format!("{url}: HEAD"), &e))?;
        let obj = RangedObject::new(rt.clone(), store, key, meta.size);
        Ok((
            Box::new(obj) as Box<dyn crate::storage::read::source::RemoteBytes>,
            meta.size,
        ))
    };
    Ok(crate::storage::read::Opener::with_remote(Arc::new(remote)))
}
