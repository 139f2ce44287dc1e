//! An object read by ranges, for the MCAP reader: `roadlog analyze s3://BUCKET/KEY.mcap`
//! reads the footer and summary first (the chunk index, channels and schemas), then the
//! data front to back, in blocks of [`BLOCK`] fetched with ranged GETs — never the whole
//! object at once, and never more than two blocks in memory. What is read front to back is
//! hashed on the way (SHA-256), so `roadlog index s3://…` reads an object once for both its
//! messages and its hash, with no temporary copy (issue 36).

use super::store::{S3Args, open};
use object_store::ObjectStoreExt;
use object_store::path::Path as Key;
use std::io::{Read, Seek, SeekFrom};
use std::sync::Arc;

/// Bytes per ranged GET.
pub const BLOCK: u64 = 4 << 20;

/// A seekable view of one object.
pub struct RangedObject {
    rt: Arc<tokio::runtime::Runtime>,
    store: Arc<dyn object_store::ObjectStore>,
    key: Key,
    len: u64,
    pos: u64,
    /// The last two blocks fetched (start, bytes): the data block and the summary's.
    blocks: [(u64, bytes::Bytes); 2],
    pub requests: u64,
    pub fetched: u64,
    /// SHA-256 of bytes `0..hashed_to`, fed as reads pass `hashed_to`.
    hash: sha2::Sha256,
    hashed_to: u64,
}

impl RangedObject {
    fn block_at(&mut self, at: u64) -> std::io::Result<&bytes::Bytes> {
        if let Some(i) = self
            .blocks
            .iter()
            .position(|(s, b)| at >= *s && at < s + b.len() as u64)
        {
            return Ok(&self.blocks[i].1);
        }
        let start = at - at % BLOCK;
        let end = (start + BLOCK).min(self.len);
        let (store, key) = (self.store.clone(), self.key.clone());
        let b = self
            .rt
            .block_on(async move { store.get_range(&key, start..end).await })
            .map_err(|e| {
                let why = super::store::store_error(&format!("GET {}", self.key), &e);
                std::io::Error::other(format!("{why:#}"))
            })?;
        self.requests += 1;
        self.fetched += b.len() as u64;
        if b.len() as u64 != end - start {
            // The object changed, or a server that does not honour ranges.
            return Err(std::io::Error::new(
                std::io::ErrorKind::UnexpectedEof,
                format!(
                    "GET {} bytes {start}..{end}: the server sent {} bytes; the object changed while being read",
                    self.key,
                    b.len()
                ),
            ));
        }
        // Keep the newer of the two: the block just used moves to slot 0.
        self.blocks.swap(0, 1);
        self.blocks[0] = (start, b);
        Ok(&self.blocks[0].1)
    }
}

impl Read for RangedObject {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.pos >= self.len || buf.is_empty() {
            return Ok(0);
        }
        let pos = self.pos;
        let b = self.block_at(pos)?;
        let start = pos - pos % BLOCK;
        let off = (pos - start) as usize;
        let n = buf.len().min(b.len() - off);
        buf[..n].copy_from_slice(&b[off..off + n]);
        self.pos += n as u64;
        if (pos..self.pos).contains(&self.hashed_to) {
            use sha2::Digest;
            self.hash.update(&buf[(self.hashed_to - pos) as usize..n]);
            self.hashed_to = self.pos;
        }
        Ok(n)
    }
}

impl crate::storage::read::source::RemoteBytes for RangedObject {
    fn sha256_of_all(&mut self) -> Option<std::io::Result<String>> {
        use sha2::Digest;
        let mut rest = || {
            while self.hashed_to < self.len {
                let at = self.hashed_to;
                let start = at - at % BLOCK;
                let b = self.block_at(at)?.clone();
                let off = (at - start) as usize;
                self.hash.update(&b[off..]);
                self.hashed_to = start + b.len() as u64;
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
/// reads from `s3`'s server.
pub fn opener(s3: &S3Args) -> anyhow::Result<crate::storage::read::Opener> {
    let rt = Arc::new(
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?,
    );
    let s3 = s3.clone();
    let remote = move |url: &str| {
        let rest = url.strip_prefix("s3://").unwrap_or(url);
        let (bucket, key) = rest
            .split_once('/')
            .ok_or_else(|| anyhow::anyhow!("{url}: use s3://BUCKET/KEY"))?;
        let place = open(&format!("s3://{bucket}"), &s3, false)?;
        let key = Key::from(key);
        let (store, k) = (place.store.clone(), key.clone());
        let meta = rt
            .block_on(async move { store.head(&k).await })
            .map_err(|e| super::store::store_error(&format!("{url}: HEAD"), &e))?;
        let obj = RangedObject {
            rt: rt.clone(),
            store: place.store,
            key,
            len: meta.size,
            pos: 0,
            blocks: [(0, bytes::Bytes::new()), (0, bytes::Bytes::new())],
            requests: 0,
            fetched: 0,
            hash: Default::default(),
            hashed_to: 0,
        };
        Ok((
            Box::new(obj) as Box<dyn crate::storage::read::source::RemoteBytes>,
            meta.size,
        ))
    };
    Ok(crate::storage::read::Opener::with_remote(Arc::new(remote)))
}
