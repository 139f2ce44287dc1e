//! Indexing recordings that already exist (what `roadlog index` runs): the inputs (files,
//! folders, `s3://` prefixes), each input's identity read first (an object's by ranged reads
//! of its summary and first chunk; an object without a recorded id is read through, its
//! identity being its content), and one recording per worker: its objects read by ranges
//! and hashed as they are read (no temporary copy: memory is a few blocks per worker,
//! whatever the number and size of the objects), analysed as one stream, its parts put.

use crate::lake::index::{Indexed, analyse, encode_parts, hashed_as_read, put_parts, recording_of};
use crate::lake::store::{Place, S3Args, is_url, open};
use crate::offline::recordings::{FileKey, key_of};
use anyhow::Context;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// One file to index: a local file, or an object (in the bucket named last) and its size.
#[derive(Clone)]
pub enum Input {
    File(PathBuf),
    Object(Place, object_store::path::Path, String, u64),
}

impl Input {
    /// Its size in bytes, for the progress bar (0 when a local file cannot be looked at: the
    /// error comes when it is read).
    pub fn size(&self) -> u64 {
        match self {
            Input::File(p) => p.metadata().map_or(0, |m| m.len()),
            Input::Object(.., size) => *size,
        }
    }
}

/// The files `inputs` names: local files, the `.mcap` files of folders, the `.mcap`
/// objects under `s3://` prefixes (of the server `s3` names), in order.
pub async fn inputs(inputs: &[String], s3: &S3Args) -> anyhow::Result<Vec<Input>> {
    use futures_util::StreamExt;
    let mut out = vec![];
    for s in inputs {
        if is_url(s) {
            let place = open(s, s3, false)?;
            let under = (!place.prefix.is_empty()).then(|| place.key(""));
            let mut list = place.store.list(under.as_ref());
            let mut keys = vec![];
            while let Some(m) = list.next().await {
                let m = m.map_err(|e| anyhow::anyhow!("{s}: cannot list: {e}"))?;
                if m.location.as_ref().ends_with(".mcap") {
                    keys.push((m.location, m.size));
                }
            }
            keys.sort();
            let bucket = s
                .strip_prefix("s3://")
                .and_then(|r| r.split('/').next())
                .unwrap_or_default()
                .to_string();
            out.extend(
                keys.into_iter()
                    .map(|(k, size)| Input::Object(place.clone(), k, bucket.clone(), size)),
            );
        } else {
            let p = PathBuf::from(s);
            if p.is_dir() {
                let files = crate::offline::recordings::mcap_files_in(&p, true)
                    .with_context(|| format!("{s}: cannot list"))?;
                out.extend(files.into_iter().map(Input::File));
            } else {
                if let Some(why) = crate::storage::regular::not_regular(&p) {
                    anyhow::bail!("{why}");
                }
                out.push(Input::File(p));
            }
        }
    }
    Ok(out)
}

/// SHA-256 of an object, read front to back (by ranges: one block in memory at a time).
fn sha256_streamed(path: &Path, opener: &crate::storage::read::Opener) -> anyhow::Result<String> {
    use sha2::Digest;
    use std::io::Read;
    let (mut r, _) = opener.open_remote(path)?;
    let mut hash = sha2::Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        match r.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => hash.update(&buf[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => anyhow::bail!("{}: cannot read: {e}", path.display()),
        }
    }
    Ok(crate::core::event::hex_encode(&hash.finalize()))
}

/// An input read far enough to know its recording: its identity and first message (an
/// object by ranged reads of its summary and first chunk; one without a recorded id is read
/// through once, because its identity is its content), how it is shown, and the path its
/// reader opens (`s3://BUCKET/KEY` for an object).
pub struct Known {
    pub key: (FileKey, Option<String>),
    pub shown: String,
    pub path: PathBuf,
    pub input: Input,
}

pub fn know(input: &Input, opener: &crate::storage::read::Opener) -> anyhow::Result<Known> {
    let (path, shown) = match input {
        Input::File(p) => (p.clone(), p.display().to_string()),
        Input::Object(_, key, bucket, _) => (
            PathBuf::from(format!("s3://{bucket}/{key}")),
            key.to_string(),
        ),
    };
    let mut key = key_of(&path, opener)?;
    if matches!(input, Input::Object(..)) && key.0.who.from_content {
        let sha = sha256_streamed(&path, opener)?;
        key.0.who = crate::storage::identity::of_content(&sha, key.0.who.split);
    }
    Ok(Known {
        key,
        shown,
        path,
        input: input.clone(),
    })
}

/// Index one recording (its files in recording order, objects read by ranges as `opener`
/// opens them and hashed as they are read: no temporary copy): analyse, encode, put.
pub fn index_known(
    rt: &tokio::runtime::Handle,
    lake: &Place,
    files: &[&Known],
    vehicle: Option<&str>,
    cycle: &crate::core::analysis::cycle_build::CycleConfig,
    opener: &crate::storage::read::Opener,
    pb: &indicatif::ProgressBar,
) -> anyhow::Result<Indexed> {
    let Some(first) = files.first() else {
        anyhow::bail!("a recording without files");
    };
    let local: Vec<(PathBuf, String)> = files
        .iter()
        .map(|k| (k.path.clone(), k.shown.clone()))
        .collect();
    let paths: Vec<PathBuf> = local.iter().map(|(p, _)| p.clone()).collect();
    // Workers share one bar: each adds what it read since it last said.
    let told = std::cell::Cell::new(0u64);
    let on_progress = |b: u64| {
        pb.inc(b.saturating_sub(told.get()));
        told.set(told.get().max(b));
    };
    let analysed = analyse(&paths, opener, Some(&on_progress));
    let all: u64 = files.iter().map(|k| k.input.size()).sum();
    pb.inc(all.saturating_sub(told.get()));
    let a = analysed.with_context(|| first.shown.clone())?;
    let rec = recording_of(
        &first.key.0.who.id,
        &local,
        vehicle,
        &hashed_as_read(&a),
        opener,
    )?;
    let (objects, done) = encode_parts(&a, &rec, cycle).with_context(|| first.shown.clone())?;
    rt.block_on(put_parts(lake, objects))?;
    Ok(done)
}

/// Run `f` on every item with `jobs` worker threads; the results in the items' order.
pub fn on_workers<T: Sync, R: Send>(
    items: &[T],
    jobs: usize,
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, R)>> = Mutex::new(vec![]);
    std::thread::scope(|s| {
        for _ in 0..jobs.clamp(1, items.len().max(1)) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(item) = items.get(i) else { break };
                    let r = f(item);
                    if let Ok(mut v) = results.lock() {
                        v.push((i, r));
                    }
                }
            });
        }
    });
    let mut results = results.into_inner().unwrap_or_default();
    results.sort_by_key(|r| r.0);
    results.into_iter().map(|(_, r)| r).collect()
}
