//! Indexing recordings into the lake: the files of each recording (one session, told apart
//! by its identity, `storage::identity`) are analysed as one stream (the same analyses as
//! `analyze`), its tables are encoded and put under
//! `PREFIX/derived/<table>/vehicle=ID/date=YYYY-MM-DD/<recording_id>.parquet`. A micro-trip
//! that spans a file rotation is one row, as in `analyze` of the whole session.
//!
//! **No duplicates, no partial rows.** A part's key is made from the recording's identity
//! alone, so re-indexing replaces it (with every file of the recording known so far) and two
//! recordings never share a key, whatever their files are called. Each part is put whole (an S3 PUT is atomic; the local store
//! writes a staging file and renames it), and the `recordings` part goes last: a recording
//! with a `recordings` row has all its parts. Staging files an interrupted local run left
//! behind are removed before the next run writes.

use super::store::Place;
use super::tables::{Recording, RecordingFile, TABLES, tables};
use crate::core::analysis::cycle_build::CycleConfig;
use crate::offline::session::{Analysis, Collect, analyze_files_with};
use crate::storage::metadata;
use crate::storage::read::source::is_remote;
use crate::storage::read::{Opener, read_metadata, read_metadata_with};
use anyhow::Context;
use object_store::ObjectStoreExt;
use std::path::{Path, PathBuf};

/// The object key of a recording's part of `table` (under the lake's prefix).
pub fn part_key(table: &str, rec: &Recording) -> String {
    format!(
        "derived/{table}/vehicle={}/date={}/{}.parquet",
        rec.vehicle, rec.date, rec.recording_id
    )
}

/// `vehicle=ID` and `date=D` in a path or key, if any.
pub fn partition_of(path: &str, name: &str) -> Option<String> {
    let head = format!("{name}=");
    path.split('/')
        .find_map(|p| p.strip_prefix(&head))
        .map(str::to_string)
}

/// The vehicle of a recording: `--vehicle`, its raw key's `vehicle=`, the recorded config's
/// `[upload]` or `[mqtt]` `vehicle_id`, its host name, else `unknown`.
fn vehicle_of(shown: &str, m: &std::collections::BTreeMap<String, String>) -> String {
    if let Some(v) = partition_of(shown, "vehicle") {
        return v;
    }
    safe_name(&crate::offline::recordings::vehicle_named(m).unwrap_or_else(|| "unknown".into()))
}

/// A partition value that is safe in a key and a hive path (no `/`, `=`, spaces).
pub fn safe_name(s: &str) -> String {
    let v: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if v.is_empty() { "unknown".into() } else { v }
}

/// What identifies the recording `id` of `files` (in recording order, each with how it is
/// shown: its raw object key when it came from one) in the lake, their metadata read as
/// `opener` opens them. `known` gives a file's SHA-256 and size already found (the
/// uploader's hash, an object's hashed as the analysis read it); any other file is read
/// for its hash here (local files only).
pub fn recording_of(
    id: &str,
    files: &[(PathBuf, String)],
    vehicle: Option<&str>,
    known: &dyn Fn(&Path) -> Option<(String, u64)>,
    opener: &Opener,
) -> anyhow::Result<Recording> {
    let Some((path, shown)) = files.first() else {
        anyhow::bail!("a recording without files");
    };
    let m = read_metadata_with(path, opener).unwrap_or_default();
    let num = |k: &str| m.get(k).and_then(|v| v.parse::<i64>().ok());
    let mut out = Recording {
        vehicle: vehicle.map_or_else(|| vehicle_of(shown, &m), safe_name),
        date: partition_of(shown, "date")
            .unwrap_or_else(|| crate::upload::key::recording_date(path)),
        recording_id: id.to_string(),
        files: vec![],
        session: num(metadata::SESSION),
        host: m.get(metadata::HOST).cloned(),
        software: m.get(metadata::SOFTWARE).cloned(),
    };
    for (path, shown) in files {
        let split = read_metadata_with(path, opener)
            .map(|m| i64::from(crate::storage::identity::split_of(&m)))
            .filter(|&s| s > 0);
        let name = Path::new(shown)
            .file_name()
            .or_else(|| path.file_name())
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "recording.mcap".into());
        let (sha256, bytes) = match known(path) {
            Some(k) => k,
            None if is_remote(path) => {
                anyhow::bail!("{}: its hash was not taken as it was read", path.display())
            }
            None => (
                crate::upload::transfer::sha256_file(path)
                    .with_context(|| format!("{}: cannot read", path.display()))?,
                std::fs::metadata(path).map(|m| m.len()).unwrap_or(0),
            ),
        };
        out.files.push(RecordingFile {
            file_name: name,
            split,
            sha256,
            bytes,
        });
    }
    Ok(out)
}

/// What indexing one recording wrote.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Indexed {
    pub recording_id: String,
    /// Its files' names, in recording order.
    pub files: Vec<String>,
    pub vehicle: String,
    pub date: String,
    /// Rows per table.
    pub rows: Vec<(String, usize)>,
    pub bytes: u64,
    /// Problems of the file (damage that was skipped).
    pub problems: Vec<String>,
}

/// One encoded part: its key and its Parquet bytes.
pub type Part = (String, Vec<u8>);

/// The analysis of one recording's files (in recording order) that its tables are made
/// of, read as `opener` opens them; `progress` is told now and then the bytes read so far.
pub fn analyse(
    files: &[PathBuf],
    opener: &Opener,
    progress: Option<&dyn Fn(u64)>,
) -> anyhow::Result<Analysis> {
    analyze_files_with(
        files,
        None,
        &Collect {
            traces: true,
            progress,
            opener: opener.clone(),
        },
    )
}

/// The SHA-256 and size of each file the analysis `a` read by ranges (hashed as read).
pub fn hashed_as_read(a: &Analysis) -> impl Fn(&Path) -> Option<(String, u64)> + '_ {
    |p: &Path| {
        a.files
            .iter()
            .find(|f| f.path == p)
            .and_then(|f| Some((f.sha256.clone()?, f.bytes)))
    }
}

/// The encoded parts of the analysed recording `rec` in [`TABLES`] order.
pub fn encode_parts(
    a: &Analysis,
    rec: &Recording,
    cycle: &CycleConfig,
) -> anyhow::Result<(Vec<Part>, Indexed)> {
    let mut out = vec![];
    let mut rows = vec![];
    let mut bytes = 0;
    for (name, batch) in tables(a, rec, cycle)? {
        debug_assert!(TABLES.contains(&name));
        let data = super::parquet_file::encode(&batch)?;
        bytes += data.len() as u64;
        rows.push((name.to_string(), batch.num_rows()));
        out.push((part_key(name, rec), data));
    }
    let problems = a.unfinished.iter().map(|(_, p)| p.clone()).collect();
    let done = Indexed {
        recording_id: rec.recording_id.clone(),
        files: rec.files.iter().map(|f| f.file_name.clone()).collect(),
        vehicle: rec.vehicle.clone(),
        date: rec.date.clone(),
        rows,
        bytes,
        problems,
    };
    Ok((out, done))
}

/// Put the parts in order (`recordings` last).
pub async fn put_parts(lake: &Place, parts: Vec<(String, Vec<u8>)>) -> anyhow::Result<()> {
    for (key, data) in parts {
        let k = lake.key(&key);
        lake.store
            .put(&k, object_store::PutPayload::from(data))
            .await
            .with_context(|| format!("{}: cannot write {k}", lake.shown))?;
    }
    Ok(())
}

/// Remove the staging files (`NAME#N`) an interrupted run left in a local lake.
pub fn sweep_staging(dir: &Path) -> usize {
    let mut removed = 0;
    let mut stack = vec![dir.join("derived")];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p
                .file_name()
                .is_some_and(|n| n.to_string_lossy().contains('#'))
                && std::fs::remove_file(&p).is_ok()
            {
                removed += 1;
            }
        }
    }
    removed
}

/// The upload's hook: the parts of the recording a verified file belongs to, from every
/// finished file of that recording still in the file's folder (so they are replaced, whole,
/// as each split is uploaded). The part's day is the recording's first file's.
struct LakeParts;

impl crate::upload::transfer::LakeHook for LakeParts {
    fn parts(
        &self,
        file: &crate::upload::transfer::VerifiedFile,
    ) -> anyhow::Result<Vec<(String, Vec<u8>)>> {
        let (path, key, vehicle) = (file.path.as_path(), file.key.as_str(), &file.vehicle);
        let (id, files) = same_recording(path)?;
        let shown: Vec<(PathBuf, String)> = files
            .iter()
            .map(|f| {
                let k = if f == path {
                    key.to_string()
                } else {
                    f.display().to_string()
                };
                (f.clone(), k)
            })
            .collect();
        // The uploaded file's hash is the upload's: each file is read for it once.
        let size = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        let known = |p: &Path| (p == path).then(|| (file.sha256.clone(), size));
        let local = Opener::local();
        let mut rec = recording_of(&id, &shown, Some(vehicle), &known, &local)?;
        if let Some(first) = files.first() {
            rec.date = crate::upload::key::recording_date(first);
        }
        let a = analyse(&files, &local, None)?;
        Ok(encode_parts(&a, &rec, &CycleConfig::default())?.0)
    }
}

/// The recording `path` belongs to: its id, and its finished files (`*.mcap`) in `path`'s
/// folder in recording order (`path` itself included).
fn same_recording(path: &Path) -> anyhow::Result<(String, Vec<PathBuf>)> {
    use crate::storage::identity::is_valid_id;
    // Only the session records are read to find the siblings: a file without an id (or of
    // another recording) is never hashed here.
    let id_of = |p: &Path| {
        read_metadata(p)
            .and_then(|mut m| m.remove(metadata::RECORDING_ID))
            .filter(|id| is_valid_id(id))
    };
    let Some(id) = id_of(path) else {
        let (who, _) = crate::storage::identity::of_file(path, &Default::default())?;
        return Ok((who.id, vec![path.to_path_buf()]));
    };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let mut candidates = vec![path.to_path_buf()];
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p != path
                && p.extension().is_some_and(|x| x == "mcap")
                && e.file_type().is_ok_and(|t| t.is_file())
                && id_of(&p).as_deref() == Some(id.as_str())
            {
                candidates.push(p);
            }
        }
    }
    let grouped = crate::offline::recordings::group(&candidates)?;
    let files = grouped
        .recordings
        .into_iter()
        .find(|r| r.files.iter().any(|f| f == path))
        .map_or_else(|| vec![path.to_path_buf()], |r| r.files);
    Ok((id, files))
}

/// The hook an `[upload]` section asks for (`derived_tables`, on by default).
pub fn lake_hook_for(
    u: &crate::config::UploadSection,
) -> Option<std::sync::Arc<dyn crate::upload::transfer::LakeHook>> {
    u.derived_tables.then(|| {
        std::sync::Arc::new(LakeParts) as std::sync::Arc<dyn crate::upload::transfer::LakeHook>
    })
}
