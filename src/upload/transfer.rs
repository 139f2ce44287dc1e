//! One file to the bucket, never twice and never half:
//!
//! 1. SHA-256 of the file; a `.upload/NAME.done` marker with the same size and hash means
//!    done already.
//! 2. HEAD of its deterministic key: the same size and `x-amz-meta-sha256` means it is there
//!    (a reply lost after an earlier upload); a different object keeps its key and this file
//!    goes to the content key (see [`super::key`]).
//! 3. A file up to one part is sent with `PutMode::Create` (`If-None-Match: *`): a
//!    concurrent or earlier copy makes the server answer 412, and the HEAD decides.
//! 4. A larger file goes by multipart: the upload id and every acknowledged part's ETag are
//!    fsync'd to `.upload/NAME.journal` before the next request, so a restart or power cut
//!    resumes after the last acknowledged part; an upload id the server no longer knows
//!    starts over.
//! 5. A HEAD must show the size and SHA-256; only then the marker is written and, with
//!    `delete_after_upload`, the local file deleted.

use super::key::{content_key, object_key, recording_date};
use super::pace::Pace;
use super::parts::{StartedOver, parts_in_budget, server_refused};
use super::store_error::{StoreResult, store_error};
use crate::storage::file::sync_dir;
use crate::storage::upload_ledger::{self as ledger, Done, JournalHead, JournalWriter};
use anyhow::Context;
use object_store::aws::AmazonS3;
use object_store::multipart::{MultipartStore, PartId};
use object_store::path::Path as Key;
use object_store::{
    Attribute, Attributes, GetOptions, ObjectStore, ObjectStoreExt, PutMode, PutMultipartOptions,
    PutOptions, PutPayload,
};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The metadata name of the object's SHA-256 (`x-amz-meta-sha256`).
pub const SHA256_META: &str = "sha256";

/// Where and how files go.
pub struct Target {
    pub store: Arc<AmazonS3>,
    pub prefix: String,
    pub vehicle_id: String,
    /// Files above this size go by multipart, in parts of this size.
    pub part_size: u64,
    pub pace: Pace,
    pub delete_after_upload: bool,
    /// Makes the derived lake tables of each file it verifies (`None`: none put).
    pub lake_hook: Option<Arc<dyn LakeHook>>,
    /// Room for the parts in memory, shared by every file of this uploader
    /// ([`parts_in_budget`] permits).
    pub parts_room: Arc<tokio::sync::Semaphore>,
}

/// A file the uploader has verified in the bucket: where it is, its key, its vehicle and the
/// SHA-256 the upload computed (the hook need not read the file again for it).
#[derive(Debug, Clone)]
pub struct VerifiedFile {
    pub path: PathBuf,
    pub key: String,
    pub vehicle: String,
    pub sha256: String,
}

/// The derived tables of the recording a verified file belongs to, as `(key under the
/// prefix, bytes)` in the order to put them (the lake, which uses this room, provides it).
pub trait LakeHook: Send + Sync {
    fn parts(&self, file: &VerifiedFile) -> anyhow::Result<Vec<(String, Vec<u8>)>>;
}

/// How a file reached the bucket.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum How {
    /// One `PUT` with `If-None-Match: *`.
    Put,
    /// Multipart; `resumed` parts were acknowledged before this run; `restarted`: the
    /// server refused the journal's parts and the upload started over.
    Multipart {
        parts: usize,
        resumed: usize,
        restarted: bool,
    },
    /// The object was already there with the same size and SHA-256.
    FoundInBucket,
    /// The local marker says it was uploaded and verified.
    AlreadyDone,
}

/// A verified upload.
#[derive(Debug, Clone)]
pub struct Uploaded {
    pub path: PathBuf,
    pub key: String,
    pub size: u64,
    pub sha256: String,
    pub how: How,
    /// The local file was deleted after the verification.
    pub deleted: bool,
    /// When the file was last written (closed), as found before the upload.
    pub modified: Option<std::time::SystemTime>,
    /// The derived lake tables put beside it: how many parts, or why not (`None`: not
    /// asked, or uploaded before).
    pub derived: Option<Result<usize, String>>,
}

impl Uploaded {
    /// One line: where it went and how.
    pub fn describe(&self) -> String {
        let how = match self.how {
            How::Put => "uploaded".to_string(),
            How::Multipart {
                parts,
                restarted: true,
                ..
            } => format!(
                "uploaded in {parts} parts (started over: the server refused the parts its journal named)"
            ),
            How::Multipart {
                parts, resumed: 0, ..
            } => format!("uploaded in {parts} parts"),
            How::Multipart { parts, resumed, .. } => {
                format!("uploaded in {parts} parts ({resumed} resumed)")
            }
            How::FoundInBucket => "already in the bucket".to_string(),
            How::AlreadyDone => "already uploaded".to_string(),
        };
        let deleted = if self.deleted {
            "; local file deleted"
        } else {
            ""
        };
        let derived = match &self.derived {
            Some(Ok(n)) => format!("; {n} derived table parts put"),
            Some(Err(e)) => format!("; derived tables not put: {e}"),
            None => String::new(),
        };
        format!(
            "{}: {how} to {} ({} bytes, SHA-256 {}){derived}{deleted}",
            self.path.display(),
            self.key,
            self.size,
            self.sha256
        )
    }
}

/// What a HEAD shows: size and the SHA-256 the object carries.
type Head = Option<(u64, Option<String>)>;

async fn head(store: &AmazonS3, key: &Key) -> anyhow::Result<Head> {
    let opts = GetOptions {
        head: true,
        ..Default::default()
    };
    match store.get_opts(key, opts).await {
        Ok(r) => {
            let sha = r
                .attributes
                .get(&Attribute::Metadata(SHA256_META.into()))
                .map(|v| v.as_ref().to_string());
            Ok(Some((r.meta.size, sha)))
        }
        Err(object_store::Error::NotFound { .. }) => Ok(None),
        Err(e) => Err(store_error(&format!("HEAD {key}"), &e)),
    }
}

/// Whether the object at `key` holds `size` bytes with SHA-256 `sha`: by its
/// `x-amz-meta-sha256`, or — an object put by another tool carries none — by fetching and
/// hashing it (a copy that is already there is never put a second time).
async fn holds(
    store: &AmazonS3,
    key: &Key,
    h: &Head,
    size: u64,
    sha: &str,
) -> anyhow::Result<bool> {
    use futures_util::StreamExt;
    use sha2::Digest;
    match h {
        Some((s, Some(x))) => Ok(*s == size && x == sha),
        Some((s, None)) if *s == size => {
            let r = store
                .get(key)
                .await
                .during(|| format!("GET {key} (to compare it with the local file)"))?;
            let mut stream = r.into_stream();
            let mut hash = sha2::Sha256::new();
            while let Some(chunk) = stream.next().await {
                hash.update(&chunk.during(|| format!("GET {key}"))?);
            }
            Ok(crate::core::event::hex_encode(&hash.finalize()) == sha)
        }
        _ => Ok(false),
    }
}

fn attributes(sha: &str) -> Attributes {
    let mut a = Attributes::new();
    a.insert(
        Attribute::Metadata(SHA256_META.into()),
        sha.to_string().into(),
    );
    a.insert(Attribute::ContentType, "application/x-mcap".into());
    a
}

/// SHA-256 of a file as lowercase hex, read in 1 MiB blocks.
pub use crate::storage::identity::sha256_file;

fn read_range(path: &Path, offset: u64, len: usize) -> std::io::Result<Vec<u8>> {
    use std::os::unix::fs::FileExt;
    let f = crate::storage::regular::open_regular(path)?;
    let mut buf = vec![0u8; len];
    f.read_exact_at(&mut buf, offset)?;
    Ok(buf)
}

async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> std::io::Result<T> + Send + 'static,
) -> anyhow::Result<T> {
    Ok(tokio::task::spawn_blocking(f)
        .await
        .context("upload: a file read was cancelled")??)
}

impl Target {
    /// Upload `path` (a closed recording), verify it, mark it done; `progress` is told the
    /// bytes of each request that succeeded.
    pub async fn upload(
        &self,
        path: &Path,
        progress: &(dyn Fn(u64) + Send + Sync),
    ) -> anyhow::Result<Uploaded> {
        let meta =
            std::fs::metadata(path).with_context(|| format!("{}: cannot read", path.display()))?;
        let (size, modified) = (meta.len(), meta.modified().ok());
        let p = path.to_path_buf();
        let sha = blocking(move || sha256_file(&p)).await?;
        let done = |key: String, how: How| Uploaded {
            path: path.to_path_buf(),
            key,
            size,
            sha256: sha.clone(),
            how,
            deleted: false,
            modified,
            derived: None,
        };
        if let Some(d) = ledger::read_done(path)
            && d.size == size
            && d.sha256 == sha
        {
            progress(size);
            return self.finish(done(d.key, How::AlreadyDone), None).await;
        }
        let p = path.to_path_buf();
        let date = blocking(move || Ok(recording_date(&p))).await?;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        // The object key, then (another file has it) the content-named key beside it: the
        // first that holds these bytes means done; the first that is free is where it goes.
        let first = object_key(&self.prefix, &self.vehicle_id, &date, &name);
        let mut key = first.clone();
        for candidate in [first.clone(), content_key(&first, &sha)] {
            key = candidate;
            let k = parse_key(&key)?;
            let h = head(&self.store, &k).await?;
            if holds(&self.store, &k, &h, size, &sha).await? {
                progress(size);
                let d = self.put_lake_parts(path, &key, &sha).await;
                return self.finish(done(key, How::FoundInBucket), d).await;
            }
            if h.is_none() {
                break;
            }
            if key != first {
                anyhow::bail!(
                    "{}: two different objects want {key}; the local file is kept",
                    path.display()
                );
            }
        }
        let how = if size <= self.part_size {
            self.put_whole(path, &key, &sha, size).await?;
            progress(size);
            How::Put
        } else {
            self.multipart(path, &key, &sha, size, progress).await?
        };
        match head(&self.store, &parse_key(&key)?).await? {
            Some((s, Some(h))) if s == size && h == sha => {}
            other => anyhow::bail!(
                "{}: after the upload, {key} shows {other:?} instead of {size} bytes with SHA-256 {sha}; the local file is kept",
                path.display()
            ),
        }
        let d = self.put_lake_parts(path, &key, &sha).await;
        self.finish(done(key, how), d).await
    }

    /// Put the derived lake tables of `path`, uploaded at `key` (its partitions and name
    /// name the parts), when asked. Runs on a blocking thread: it analyses the whole file.
    async fn put_lake_parts(
        &self,
        path: &Path,
        key: &str,
        sha: &str,
    ) -> Option<Result<usize, String>> {
        let hook = self.lake_hook.clone()?;
        let file = VerifiedFile {
            path: path.to_path_buf(),
            key: key.to_string(),
            vehicle: self.vehicle_id.clone(),
            sha256: sha.to_string(),
        };
        let r = async {
            let parts = tokio::task::spawn_blocking(move || hook.parts(&file))
                .await
                .map_err(|e| anyhow::anyhow!("the analysis stopped: {e}"))??;
            let n = parts.len();
            let prefix = self.prefix.trim_matches('/');
            for (rest, data) in parts {
                let key = if prefix.is_empty() {
                    rest
                } else {
                    format!("{prefix}/{rest}")
                };
                self.store
                    .put(&parse_key(&key)?, PutPayload::from(data))
                    .await
                    .during(|| format!("PUT {key}"))?;
            }
            anyhow::Ok(n)
        }
        .await;
        Some(r.map_err(|e| format!("{e:#}")))
    }

    async fn finish(
        &self,
        mut u: Uploaded,
        derived: Option<Result<usize, String>>,
    ) -> anyhow::Result<Uploaded> {
        u.derived = derived;
        let d = Done {
            key: u.key.clone(),
            size: u.size,
            sha256: u.sha256.clone(),
        };
        let (p, delete) = (u.path.clone(), self.delete_after_upload);
        u.deleted = blocking(move || {
            ledger::mark_done(&p, &d)?;
            ledger::remove_journal(&p);
            if delete {
                std::fs::remove_file(&p)?;
                ledger::forget(&p);
                if let Some(dir) = p.parent() {
                    sync_dir(dir)?;
                }
            }
            Ok(delete)
        })
        .await
        .with_context(|| format!("{}: uploaded, but", u.path.display()))?;
        Ok(u)
    }

    async fn put_whole(&self, path: &Path, key: &str, sha: &str, size: u64) -> anyhow::Result<()> {
        let p = path.to_path_buf();
        let data = blocking(move || std::fs::read(&p)).await?;
        if data.len() as u64 != size {
            anyhow::bail!("{}: changed while being uploaded", path.display());
        }
        self.pace.wait(size).await;
        let opts = PutOptions {
            mode: PutMode::Create,
            attributes: attributes(sha),
            ..Default::default()
        };
        match self
            .store
            .put_opts(&parse_key(key)?, PutPayload::from(data), opts)
            .await
        {
            // Someone (an earlier try whose reply was lost) put it: the HEAD decides.
            Ok(_) | Err(object_store::Error::AlreadyExists { .. }) => Ok(()),
            Err(object_store::Error::Precondition { .. }) => Ok(()),
            Err(e) => Err(store_error(&format!("PUT {key}"), &e)),
        }
    }

    /// A multipart upload, resumed from its journal; when the server refuses what the journal
    /// says (a wrong ETag, an upload it no longer knows), once more from the start.
    async fn multipart(
        &self,
        path: &Path,
        key: &str,
        sha: &str,
        size: u64,
        progress: &(dyn Fn(u64) + Send + Sync),
    ) -> anyhow::Result<How> {
        match self.multipart_once(path, key, sha, size, progress).await {
            Err(e) if e.is::<StartedOver>() => {
                tracing::warn!("{}: {e:#}", path.display());
                let how = self.multipart_once(path, key, sha, size, progress).await?;
                Ok(match how {
                    How::Multipart { parts, resumed, .. } => How::Multipart {
                        parts,
                        resumed,
                        restarted: true,
                    },
                    other => other,
                })
            }
            r => r,
        }
    }

    /// The multipart upload to continue for `path`: its journal's when the journal is for this
    /// key, size, hash and part size (its upload id, the parts done, the journal to append
    /// to), else a new one (another journal's upload is aborted first).
    async fn journal_for(
        &self,
        path: &Path,
        key: &str,
        k: &object_store::path::Path,
        sha: &str,
        size: u64,
    ) -> anyhow::Result<(String, Vec<Option<String>>, JournalWriter)> {
        let ps = self.part_size;
        let journal = ledger::read_journal(path);
        let resumable = journal.filter(|j| {
            j.head.key == key
                && j.head.size == size
                && j.head.sha256 == sha
                && j.head.part_size == ps
        });
        if resumable.is_none()
            && let Some(old) = ledger::read_journal(path)
        {
            // A journal for another key, size or part size: its upload is abandoned.
            let _ = self
                .store
                .abort_multipart(&parse_key(&old.head.key)?, &old.head.upload_id)
                .await;
            ledger::remove_journal(path);
        }
        Ok(match resumable {
            Some(j) => (j.head.upload_id, j.parts, JournalWriter::append_to(path)?),
            None => {
                let opts = PutMultipartOptions {
                    attributes: attributes(sha),
                    ..Default::default()
                };
                let id = self
                    .store
                    .create_multipart_opts(k, opts)
                    .await
                    .during(|| format!("starting the multipart upload of {key}"))?;
                let head = JournalHead {
                    key: key.to_string(),
                    upload_id: id.clone(),
                    size,
                    sha256: sha.to_string(),
                    part_size: ps,
                };
                (id, vec![], JournalWriter::create(path, &head)?)
            }
        })
    }

    async fn multipart_once(
        &self,
        path: &Path,
        key: &str,
        sha: &str,
        size: u64,
        progress: &(dyn Fn(u64) + Send + Sync),
    ) -> anyhow::Result<How> {
        use futures_util::StreamExt;
        let k = parse_key(key)?;
        let ps = self.part_size;
        let n_parts = size.div_ceil(ps) as usize;
        let (id, mut etags, mut writer) = self.journal_for(path, key, &k, sha, size).await?;
        etags.resize(n_parts, None);
        let resumed = etags.iter().flatten().count();
        let part_len = |i: usize| (size - i as u64 * ps).min(ps) as usize;
        for i in (0..n_parts).filter(|&i| etags[i].is_some()) {
            progress(part_len(i) as u64);
        }
        // The parts still to send, several at a time: each waits for room in the uploader's
        // part budget (every file's parts share it), is read, paced and put; each part
        // acknowledged is journaled before anything else is done with it.
        let (store, k_ref, id_ref) = (&self.store, &k, &id);
        let todo: Vec<usize> = (0..n_parts).filter(|&i| etags[i].is_none()).collect();
        let sends = futures_util::stream::iter(todo)
            .map(|i| async move {
                let _room = self.parts_room.acquire().await;
                let (offset, len) = (i as u64 * ps, part_len(i));
                let p = path.to_path_buf();
                let data = blocking(move || read_range(&p, offset, len)).await?;
                self.pace.wait(len as u64).await;
                let sent = store
                    .put_part(k_ref, id_ref, i, PutPayload::from(data))
                    .await;
                anyhow::Ok((i, len, sent))
            })
            .buffer_unordered(self.parts_at_once());
        futures_util::pin_mut!(sends);
        while let Some(done) = sends.next().await {
            let (i, len, sent) = done?;
            match sent {
                Ok(part) => {
                    writer.part_done(i, &part.content_id)?;
                    etags[i] = Some(part.content_id);
                    progress(len as u64);
                }
                Err(object_store::Error::NotFound { .. }) => {
                    // The server forgot the upload (aborted, expired, reset): start over.
                    ledger::remove_journal(path);
                    return Err(anyhow::Error::new(StartedOver(format!(
                        "{key}: the server no longer knows upload {id}; the upload starts over"
                    ))));
                }
                Err(e) => return Err(store_error(&format!("part {} of {key}", i + 1), &e)),
            }
        }
        let parts = etags
            .into_iter()
            .map(|e| PartId {
                content_id: e.unwrap_or_default(),
            })
            .collect();
        if let Err(e) = self.store.complete_multipart(&k, &id, parts).await {
            // A completion whose reply was lost leaves the object there: the HEAD decides.
            match head(&self.store, &k).await? {
                Some((s, Some(h))) if s == size && h == sha => {}
                _ if server_refused(&e) => {
                    // The server contradicts the journal (a wrong ETag, an upload it no
                    // longer knows): resuming would fail the same way forever.
                    let _ = self.store.abort_multipart(&k, &id).await;
                    ledger::remove_journal(path);
                    return Err(anyhow::Error::new(StartedOver(format!(
                        "completing {key}: the server refused the journal's parts ({e}); the upload starts over"
                    ))));
                }
                _ => return Err(store_error(&format!("completing {key}"), &e)),
            }
        }
        Ok(How::Multipart {
            parts: n_parts,
            resumed,
            restarted: false,
        })
    }

    /// How many parts of one file may be in flight: as many as the part budget holds.
    fn parts_at_once(&self) -> usize {
        parts_in_budget(self.part_size)
    }

    /// Abort the multipart uploads of recordings that are gone from `dir`.
    pub async fn abort_orphans(&self, dir: &Path) -> usize {
        let mut n = 0;
        for (rec, j) in ledger::orphan_journals(dir) {
            if let Ok(k) = parse_key(&j.head.key)
                && self
                    .store
                    .abort_multipart(&k, &j.head.upload_id)
                    .await
                    .is_ok()
            {
                n += 1;
            }
            ledger::remove_journal(&rec);
        }
        n
    }
}

fn parse_key(key: &str) -> anyhow::Result<Key> {
    Key::parse(key).with_context(|| format!("{key:?} is not a valid object key"))
}
