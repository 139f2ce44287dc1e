//! `roadlog index RECORDINGS... --out DIR|s3://BUCKET/PREFIX`: the lake's derived tables of
//! existing recordings (local files or folders, or `s3://…/raw/…` objects), every core at
//! work. Each input's identity is read first (an object's by ranged reads of its summary and
//! first chunk; an object without a recorded id is fetched, its identity being its
//! content), the inputs are grouped into recordings (`offline::recordings`), and each
//! worker indexes one recording at a time: it fetches that recording's objects to temporary
//! files, analyses them as one stream, puts the parts and removes its copies.

use crate::lake::index::{Indexed, parts_with_progress, put_parts, recording_of, sweep_staging};
use crate::lake::store::{Place, S3Args, is_url, open};
use crate::offline::recordings::{FileKey, key_of};
use anyhow::Context;
use object_store::ObjectStoreExt;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

#[derive(Debug, clap::Args)]
pub struct IndexArgs {
    /// MCAP files, folders of them, or `s3://BUCKET/PREFIX` (every `.mcap` object under it).
    #[arg(required = true)]
    pub inputs: Vec<String>,
    /// The lake: a folder or `s3://BUCKET/PREFIX` (parts go under `derived/`).
    #[arg(long)]
    pub out: String,
    /// The vehicle's name in the partitions (default: the raw key's `vehicle=`, the recorded
    /// config's `vehicle_id`, else the recording's host name).
    #[arg(long)]
    pub vehicle: Option<String>,
    /// Recordings analysed at once (default: every core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Print one JSON array of what was written.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub s3: S3Args,
}

/// One file to index: a local file, or an object (in the bucket named last) and its size.
#[derive(Clone)]
enum Input {
    File(PathBuf),
    Object(Place, object_store::path::Path, String, u64),
}

impl Input {
    /// Its size in bytes, for the progress bar (0 when a local file cannot be looked at: the
    /// error comes when it is read).
    fn size(&self) -> u64 {
        match self {
            Input::File(p) => p.metadata().map_or(0, |m| m.len()),
            Input::Object(.., size) => *size,
        }
    }
}

async fn inputs(a: &IndexArgs) -> anyhow::Result<Vec<Input>> {
    use futures_util::StreamExt;
    let mut out = vec![];
    for s in &a.inputs {
        if is_url(s) {
            let place = open(s, &a.s3, false)?;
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
struct Known {
    key: (FileKey, Option<String>),
    shown: String,
    copy: Option<TempFile>,
    input: Input,
}

fn know(rt: &tokio::runtime::Handle, input: &Input) -> anyhow::Result<Known> {
    let (path, shown) = match input {
        Input::File(p) => (p.clone(), p.display().to_string()),
        Input::Object(_, key, bucket, _) => (
            PathBuf::from(format!("s3://{bucket}/{key}")),
            key.to_string(),
        ),
    };
    let key = key_of(&path)?;
    if let Input::Object(place, object, ..) = input
        && key.0.who.from_content
    {
        let copy = fetch_copy(rt, place, object)?;
        return Ok(Known {
            key: key_of(&copy.0)?,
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
fn index_known(
    rt: &tokio::runtime::Handle,
    lake: &Place,
    files: &[&Known],
    a: &IndexArgs,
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
    let rec = recording_of(&first.key.0.who.id, &local, a.vehicle.as_deref(), None)?;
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
fn on_workers<T: Sync, R: Send>(items: &[T], jobs: usize, f: impl Fn(&T) -> R + Sync) -> Vec<R> {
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

pub fn run(a: IndexArgs) -> anyhow::Result<u8> {
    let rt = crate::lake::read::runtime()?;
    let lake = open(&a.out, &a.s3, true)?;
    if let Some(dir) = &lake.local {
        let n = sweep_staging(dir);
        if n > 0 {
            eprintln!("roadlog: removed {n} staging file(s) an interrupted index left");
        }
    }
    let todo = rt.block_on(inputs(&a))?;
    anyhow::ensure!(!todo.is_empty(), "no .mcap recording in the inputs");
    let cycle = crate::core::analysis::cycle_build::CycleConfig::default();
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
    let (mut done, mut failed, mut lossy) = (vec![], 0, false);
    if todo.iter().any(|i| matches!(i, Input::Object(..))) {
        crate::lake::ranged::register(&a.s3)?;
    }
    // What recording each input belongs to, then the recordings among them.
    let mut known = vec![];
    for r in on_workers(&todo, jobs, |i| know(rt.handle(), i)) {
        match r {
            Ok(k) => known.push(k),
            Err(e) => {
                failed += 1;
                eprintln!("roadlog: error: {e:#}");
            }
        }
    }
    let grouped =
        crate::offline::recordings::group_keys(known.iter().map(|k| k.key.clone()).collect());
    for n in &grouped.notes {
        eprintln!("roadlog: warning: {n}");
    }
    let by_path: std::collections::HashMap<&Path, &Known> =
        known.iter().map(|k| (k.key.0.path.as_path(), k)).collect();
    let recordings: Vec<Vec<&Known>> = grouped
        .recordings
        .iter()
        .map(|r| {
            r.files
                .iter()
                .filter_map(|f| by_path.get(f.as_path()).copied())
                .collect()
        })
        .collect();
    let total = recordings.iter().flatten().map(|k| k.input.size()).sum();
    let pb = crate::offline::progress::bytes_bar(Some(total), "indexing");
    let results = on_workers(&recordings, jobs, |files| {
        index_known(rt.handle(), &lake, files, &a, &cycle, &pb)
    });
    pb.finish_and_clear();
    for r in results {
        match r {
            Ok(d) => {
                lossy |= !d.problems.is_empty();
                for p in &d.problems {
                    eprintln!(
                        "roadlog: warning: {}: {p}; indexed what could be read",
                        d.recording_id
                    );
                }
                done.push(d);
            }
            Err(e) => {
                failed += 1;
                eprintln!("roadlog: error: {e:#}");
            }
        }
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&done)?);
    } else {
        for d in &done {
            let rows: Vec<String> = d.rows.iter().map(|(t, n)| format!("{t} {n}")).collect();
            println!(
                "indexed {} ({}; vehicle={}, date={}): {}; {} bytes",
                d.recording_id,
                d.files.join(" "),
                d.vehicle,
                d.date,
                rows.join(", "),
                d.bytes
            );
        }
        println!("{} recording(s) into {}", done.len(), lake.shown);
    }
    Ok(if failed > 0 {
        1
    } else if lossy {
        super::EXIT_LOSSY
    } else {
        0
    })
}
