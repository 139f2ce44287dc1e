//! Indexing recordings that already exist (what `roadlog index` runs): the inputs (files,
//! folders, `s3://` prefixes), each input's identity read first (an object's by ranged reads
//! of its summary and first chunk; an object without a recorded id is fetched, its identity
//! being its content), and one recording per worker: its objects fetched to temporary
//! files, analysed as one stream, its parts put, its copies removed.

use crate::lake::index::{Indexed, parts_with_progress, put_parts, recording_of};
use crate::lake::store::{Place, S3Args, is_url, open};
use crate::offline::recordings::{FileKey, key_of};
use anyhow::Context;
use object_store::ObjectStoreExt;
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

/// A temporary file that is removed when dropped.
struct TempFile(PathBuf);
impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// Copy an object to `to` chunk by chunk, as the server sends it: a job holds one chunk in
/// memory, not the whole recording.
async fn fetch_to(place: &Place, key: &object_store::path::Path, to: &Path) -> anyhow::Result<()> {
    use futures_util::StreamExt;
    use std::io::Write;
    let fail =
        |e: &dyn std::fmt::Display| anyhow::anyhow!("{}: cannot fetch {key}: {e}", place.shown);
    let mut body = place
        .store
        .get(key)
        .await
        .map_err(|e| fail(&e))?
        .into_stream();
    let mut f = std::fs::File::create(to)
        .with_context(|| format!("{}: cannot write a temporary copy", to.display()))?;
    while let Some(chunk) = body.next().await {
        let chunk = chunk.map_err(|e| fail(&e))?;
        f.write_all(&chunk)
            .with_context(|| format!("{}: cannot write a temporary copy", to.display()))?;
    }
    Ok(())
}

/// A temporary copy of an object (removed on drop).
fn fetch_copy(
    rt: &tokio::runtime::Handle,
    place: &Place,
    key: &object_store::path::Path,
) -> anyhow::Result<TempFile> {
    let name = format!(
        "roadlog-index-{}-{}.mcap",
        std::process::id(),
        crate::lake::index::safe_name(key.as_ref())
    );
    let tmp = TempFile(std::env::temp_dir().join(name));
    rt.block_on(fetch_to(place, key, &tmp.0))?;
    Ok(tmp)
}

/// An input read far enough to know its recording: its identity and first message (an
/// object by ranged reads of its summary and first chunk; one without a recorded id is
/// fetched, because its identity is its content), how it is shown, and the copy made.
pub struct Known {
    pub key: (FileKey, Option<String>),
    pub shown: String,
    copy: Option<TempFile>,
    pub input: Input,
}

pub fn know(
    rt: &tokio::runtime::Handle,
    input: &Input,
    opener: &crate::storage::read::Opener,
) -> anyhow::Result<Known> {
    let (path, shown) = match input {
        Input::File(p) => (p.clone(), p.display().to_string()),
        Input::Object(_, key, bucket, _) => (
            PathBuf::from(format!("s3://{bucket}/{key}")),
            key.to_string(),
        ),
    };
    let key = key_of(&path, opener)?;
    if let Input::Object(place, object, ..) = input
        && key.0.who.from_content
    {
        let copy = fetch_copy(rt, place, object)?;
        return Ok(Known {
            key: key_of(&copy.0, opener)?,
            shown,
            copy: Some(copy),
            input: input.clone(),
        });
    }
    Ok(Known {
        key,
        shown,
        copy: None,
        input: input.clone(),
    })
}

/// Index one recording (its files in recording order): fetch the objects not yet copied
/// (this job's copies are removed when it is done), analyse, encode, put.
pub fn index_known(
    rt: &tokio::runtime::Handle,
    lake: &Place,
    files: &[&Known],
    vehicle: Option<&str>,
    cycle: &crate::core::analysis::cycle_build::CycleConfig,
    pb: &indicatif::ProgressBar,
) -> anyhow::Result<Indexed> {
    let mut held = vec![];
    let mut local = vec![];
    for k in files {
        let path = match (&k.copy, &k.input) {
            (Some(c), _) => c.0.clone(),
            (None, Input::File(p)) => p.clone(),
            (None, Input::Object(place, object, ..)) => {
                let copy = fetch_copy(rt, place, object)?;
                let path = copy.0.clone();
                held.push(copy);
                path
            }
        };
        local.push((path, k.shown.clone()));
    }
    let Some(first) = files.first() else {
        anyhow::bail!("a recording without files");
    };
    let rec = recording_of(&first.key.0.who.id, &local, vehicle, None)?;
    let paths: Vec<PathBuf> = local.iter().map(|(p, _)| p.clone()).collect();
    // Workers share one bar: each adds what it read since it last said.
    let told = std::cell::Cell::new(0u64);
    let on_progress = |b: u64| {
        pb.inc(b.saturating_sub(told.get()));
        told.set(told.get().max(b));
    };
    let result = parts_with_progress(&paths, &rec, cycle, Some(&on_progress));
    let all: u64 = files.iter().map(|k| k.input.size()).sum();
    pb.inc(all.saturating_sub(told.get()));
    let (objects, done) = result.with_context(|| first.shown.clone())?;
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
