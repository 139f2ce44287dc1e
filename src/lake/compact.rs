//! `roadlog lake compact LAKE --date D`: one day's rows of every vehicle, each table in a
//! few large files of a new generation (`super::compacted` has the layout and the rule
//! readers follow), without losing or duplicating a row however it is stopped:
//!
//! 1. the day is read as every reader reads it (the landing parts of recordings with a
//!    `recordings` row, the current generation's rows of the others), the `recordings`
//!    table first, because it says which recordings count;
//! 2. each table is written to local files of at most [`FILE_ROWS`] rows, put, and read back
//!    to check its SHA-256 and size — `recordings` last: once it is in, the generation is
//!    the day's current one;
//! 3. only then are the landing parts removed (a recording's `recordings` part first) and
//!    the other generations of the day.
//!
//! A run stopped anywhere leaves the lake reading as before it or as after it; the next run
//! starts from whatever is there and finishes the job.

use super::compacted::{GENERATION_DIGITS, ROOT, View, file_key, list};
use super::read::{Filter, Part, for_each_part};
use super::store::Place;
use anyhow::Context;
use arrow_array::{Array, ArrayRef, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use object_store::ObjectStoreExt;
use std::collections::HashSet;
use std::path::Path;
use std::sync::Arc;

/// Rows per compacted file (a day of trace at 1 Hz of ~70 vehicles; ~30 MB of Parquet).
pub const FILE_ROWS: usize = 2 << 20;
/// Rows per row group.
const GROUP_ROWS: usize = 128 * 1024;
/// Bytes the Parquet writer's buffer holds before they go to the file.
const DRAIN: usize = 1 << 20;
/// Bytes per part of a multipart put.
const PUT_PART: usize = 8 << 20;

/// What a compaction did.
#[derive(Debug, Default, serde::Serialize)]
pub struct Compacted {
    pub date: String,
    /// The new generation (`None`: nothing to do).
    pub generation: Option<String>,
    /// Rows and files per table.
    pub tables: Vec<(String, usize, usize)>,
    pub recordings: usize,
    /// Landing parts and files of other generations removed.
    pub removed: usize,
    pub skipped_parts: Vec<String>,
}

/// Stops the process after a number of writes and removals (`ROADLOG_COMPACT_ABORT_AFTER`):
/// what the tests use to stop a compaction at each of its steps, as a power cut would.
struct Steps {
    left: Option<u64>,
}

impl Steps {
    fn from_env() -> Self {
        Self {
            left: std::env::var("ROADLOG_COMPACT_ABORT_AFTER")
                .ok()
                .and_then(|v| v.parse().ok()),
        }
    }
    fn done_one(&mut self) {
        if let Some(n) = self.left.as_mut() {
            *n = n.saturating_sub(1);
            if *n == 0 {
                std::process::abort();
            }
        }
    }
}

/// Compact day `date` of `lake`, writing its files in `work` first.
pub async fn compact_day(lake: &Place, date: &str, work: &Path) -> anyhow::Result<Compacted> {
    let f = Filter {
        vehicles: vec![],
        from: Some(date.to_string()),
        to: Some(date.to_string()),
    };
    let (view, _) = View::load(lake, &f).await?;
    let current = view.current.get(date).cloned();
    let stale = stale_files(lake, date, current.as_deref()).await?;
    let mut done = Compacted {
        date: date.to_string(),
        ..Default::default()
    };
    let landing = landing_of_day(lake, date).await?;
    if landing.is_empty() && stale.is_empty() {
        return Ok(done);
    }
    let generation = next_generation(current.as_deref());
    let mut steps = Steps::from_env();
    // The recordings that count, from their rows (the landing ones and the current
    // generation's others).
    let mut recordings = vec![];
    let mut counted: HashSet<(String, String)> = HashSet::new();
    let skipped = for_each_part(lake, "recordings", &f, |p| {
        for (v, r) in rows_of(&p) {
            counted.insert((v, r));
        }
        recordings.push(p);
    })
    .await?;
    done.skipped_parts.extend(skipped.0);
    done.recordings = counted.len();
    for table in super::tables::TABLES {
        let schema = compacted_schema(table)?;
        let mut out = Rolling::new(work, table, schema);
        if table == "recordings" {
            for p in &recordings {
                out.write_part(p, &counted)?;
            }
        } else {
            let mut failed = None;
            let skipped = for_each_part(lake, table, &f, |p| {
                if failed.is_none()
                    && let Err(e) = out.write_part(&p, &counted)
                {
                    failed = Some(e);
                }
            })
            .await?;
            if let Some(e) = failed {
                return Err(e);
            }
            done.skipped_parts.extend(skipped.0);
        }
        let (rows, files) = out.finish()?;
        for (n, path) in files.iter().enumerate() {
            let key = file_key(lake, table, date, &generation, n);
            put_verified(lake, &key, path).await?;
            let _ = std::fs::remove_file(path);
            steps.done_one();
        }
        done.tables.push((table.to_string(), rows, files.len()));
    }
    done.generation = Some(generation.clone());
    // The generation is the day's current one: the landing copies and the others go.
    // A part that failed its check was not compacted: it stays, named.
    let unread: HashSet<&str> = done
        .skipped_parts
        .iter()
        .filter_map(|l| l.split(": ").next())
        .collect();
    // Every landing part of a compacted recording — also the rest of one a stopped run
    // began to remove —, a recording's `recordings` part first.
    let mut landing: Vec<_> = landing
        .into_iter()
        .filter(|(v, r, _, k)| {
            counted.contains(&(v.clone(), r.clone())) && !unread.contains(k.as_str())
        })
        .collect();
    landing.sort();
    for (.., key) in landing {
        remove(lake, &object_store::path::Path::from(key)).await?;
        done.removed += 1;
        steps.done_one();
    }
    for key in stale_files(lake, date, Some(&generation)).await? {
        remove(lake, &object_store::path::Path::from(key)).await?;
        done.removed += 1;
        steps.done_one();
    }
    if let Some(dir) = &lake.local {
        for table in super::tables::TABLES {
            prune_empty(&dir.join("derived").join(table));
            prune_empty(&dir.join(ROOT).join(table));
        }
    }
    done.skipped_parts.sort();
    done.skipped_parts.dedup();
    Ok(done)
}

/// Every landing part of `date`: (vehicle, recording, rank, key), a recording's
/// `recordings` part ranked first (it goes first).
async fn landing_of_day(
    lake: &Place,
    date: &str,
) -> anyhow::Result<Vec<(String, String, usize, String)>> {
    let mut out = vec![];
    for (rank, table) in super::tables::TABLES.iter().rev().enumerate() {
        for (k, _) in list(lake, &format!("derived/{table}")).await? {
            if let Ok((v, d, r)) = super::part_check::key_parts(&k, table)
                && d == date
            {
                out.push((v, r, rank, k));
            }
        }
    }
    Ok(out)
}

/// The compacted files of `date` that are not of generation `keep`.
async fn stale_files(lake: &Place, date: &str, keep: Option<&str>) -> anyhow::Result<Vec<String>> {
    let mut out = vec![];
    for table in super::tables::TABLES {
        for (k, _) in list(lake, &format!("{ROOT}/{table}/date={date}")).await? {
            let g = super::compacted::key_parts(&k, table).ok().map(|x| x.1);
            if g.is_some() && g.as_deref() != keep {
                out.push(k);
            }
        }
    }
    Ok(out)
}

/// A generation after `current`: now in Unix milliseconds, or one more than `current`.
fn next_generation(current: Option<&str>) -> String {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64);
    let after = current
        .and_then(|c| c.parse::<u64>().ok())
        .map_or(0, |c| c + 1);
    format!("{:0w$}", now.max(after), w = GENERATION_DIGITS)
}

/// A landing part's or compacted run's (vehicle, recording) of each row.
fn rows_of(p: &Part) -> Vec<(String, String)> {
    p.batches
        .iter()
        .flat_map(|b| {
            let rec = b
                .column_by_name("recording_id")
                .and_then(|c| c.as_any().downcast_ref::<StringArray>().cloned());
            (0..b.num_rows()).filter_map(move |i| {
                let r = rec.as_ref()?;
                r.is_valid(i)
                    .then(|| (p.vehicle.clone(), r.value(i).to_string()))
            })
        })
        .collect()
}

/// A compacted table's schema: `vehicle`, then the table's columns, every one nullable.
fn compacted_schema(table: &str) -> anyhow::Result<SchemaRef> {
    let tables = super::tables::empty_tables()?;
    let (_, schema) = tables
        .iter()
        .find(|(n, _)| *n == table)
        .with_context(|| format!("no table {table}"))?;
    let mut fields = vec![Field::new("vehicle", DataType::Utf8, true)];
    fields.extend(
        schema
            .fields()
            .iter()
            .filter(|f| f.name() != "vehicle")
            .map(|f| f.as_ref().clone().with_nullable(true)),
    );
    Ok(Arc::new(Schema::new(fields)))
}

/// `n` nulls of a lake column's type (the types `lake::columns` writes; arrow's
/// `new_null_array`, for every type there is, added 0.25 MB to the binary).
fn nulls(t: &DataType, n: usize) -> ArrayRef {
    use arrow_array::{
        BooleanArray, Float64Array, Int32Array, Int64Array, TimestampMicrosecondArray,
    };
    match t {
        DataType::Float64 => Arc::new(Float64Array::from(vec![None; n])),
        DataType::Int64 => Arc::new(Int64Array::from(vec![None; n])),
        DataType::Int32 => Arc::new(Int32Array::from(vec![None; n])),
        DataType::Boolean => Arc::new(BooleanArray::from(vec![None; n])),
        DataType::Timestamp(_, tz) => {
            Arc::new(TimestampMicrosecondArray::from(vec![None; n]).with_timezone_opt(tz.clone()))
        }
        _ => Arc::new(StringArray::from(vec![None::<&str>; n])),
    }
}

/// Local Parquet files of one table, a new one every [`FILE_ROWS`] rows.
struct Rolling<'a> {
    work: &'a Path,
    table: &'a str,
    schema: SchemaRef,
    /// The Parquet writer over a buffer drained into the file as it grows (over a `File`,
    /// the writer's code would be in the binary twice: +0.7 MB).
    writer: Option<(parquet::arrow::ArrowWriter<Vec<u8>>, std::fs::File)>,
    in_file: usize,
    rows: usize,
    files: Vec<std::path::PathBuf>,
}

impl<'a> Rolling<'a> {
    fn new(work: &'a Path, table: &'a str, schema: SchemaRef) -> Self {
        Self {
            work,
            table,
            schema,
            writer: None,
            in_file: 0,
            rows: 0,
            files: vec![],
        }
    }

    /// The rows of `p` whose recording counts, with its vehicle, in the table's columns.
    fn write_part(&mut self, p: &Part, counted: &HashSet<(String, String)>) -> anyhow::Result<()> {
        for b in &p.batches {
            let rec = b
                .column_by_name("recording_id")
                .and_then(|c| c.as_any().downcast_ref::<StringArray>());
            let Some(rec) = rec else { continue };
            let keep = |i: usize| {
                rec.is_valid(i) && counted.contains(&(p.vehicle.clone(), rec.value(i).to_string()))
            };
            let mut i = 0;
            while i < b.num_rows() {
                let k = keep(i);
                let mut j = i + 1;
                while j < b.num_rows() && keep(j) == k && rec.value(j) == rec.value(i) {
                    j += 1;
                }
                if k {
                    self.write(&p.vehicle, &b.slice(i, j - i))?;
                }
                i = j;
            }
        }
        Ok(())
    }

    fn write(&mut self, vehicle: &str, b: &RecordBatch) -> anyhow::Result<()> {
        let n = b.num_rows();
        let cols: Vec<ArrayRef> = self
            .schema
            .fields()
            .iter()
            .map(|f| match f.name().as_str() {
                "vehicle" => Arc::new(StringArray::from(vec![vehicle; n])) as ArrayRef,
                name => b
                    .column_by_name(name)
                    .filter(|c| c.data_type() == f.data_type())
                    .cloned()
                    .unwrap_or_else(|| nulls(f.data_type(), n)),
            })
            .collect();
        let batch = RecordBatch::try_new(self.schema.clone(), cols)?;
        if self.writer.is_none() || self.in_file >= FILE_ROWS {
            self.close_file()?;
            let path = self
                .work
                .join(format!("{}-{:05}.parquet", self.table, self.files.len()));
            let props = parquet::file::properties::WriterProperties::builder()
                .set_compression(parquet::basic::Compression::ZSTD(
                    parquet::basic::ZstdLevel::try_new(3)?,
                ))
                .set_max_row_group_row_count(Some(GROUP_ROWS))
                .set_created_by(format!("roadlog {}", crate::VERSION))
                .build();
            let file = std::fs::File::create(&path)
                .with_context(|| format!("{}: cannot write", path.display()))?;
            self.writer = Some((
                parquet::arrow::ArrowWriter::try_new(Vec::new(), self.schema.clone(), Some(props))?,
                file,
            ));
            self.files.push(path);
            self.in_file = 0;
        }
        if let Some((w, file)) = self.writer.as_mut() {
            w.write(&batch)?;
            // Only bytes the writer has counted leave its buffer: its offsets stay right.
            if w.inner().len() >= DRAIN {
                use std::io::Write;
                file.write_all(&std::mem::take(w.inner_mut()))?;
            }
        }
        self.in_file += n;
        self.rows += n;
        Ok(())
    }

    fn close_file(&mut self) -> anyhow::Result<()> {
        if let Some((mut w, mut file)) = self.writer.take() {
            use std::io::Write;
            w.finish()?;
            file.write_all(&std::mem::take(w.inner_mut()))?;
            file.sync_all()?;
        }
        Ok(())
    }

    /// Rows written, and the files (none for a table with no rows that day).
    fn finish(mut self) -> anyhow::Result<(usize, Vec<std::path::PathBuf>)> {
        self.close_file()?;
        Ok((self.rows, self.files))
    }
}

/// SHA-256 (hex) of a local file.
fn sha256_of(path: &Path) -> anyhow::Result<(String, u64)> {
    use sha2::Digest;
    use std::io::Read;
    let mut f = std::fs::File::open(path)?;
    let (mut h, mut n, mut buf) = (sha2::Sha256::new(), 0u64, vec![0u8; 1 << 16]);
    loop {
        let k = f.read(&mut buf)?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
        n += k as u64;
    }
    Ok((crate::core::event::hex_encode(&h.finalize()), n))
}

/// Put `path` at `key` (in parts when large), then read it back: its SHA-256 and size must
/// be the file's, or the compaction stops before anything is removed.
async fn put_verified(lake: &Place, key: &str, path: &Path) -> anyhow::Result<()> {
    use futures_util::StreamExt;
    use std::io::Read;
    let k = object_store::path::Path::from(key);
    let (want, size) = sha256_of(path)?;
    let cannot = |e: object_store::Error| {
        super::store::store_error(&format!("{}: cannot write {k}", lake.shown), &e)
    };
    if size as usize <= PUT_PART {
        let data = std::fs::read(path)?;
        lake.store
            .put(&k, object_store::PutPayload::from(data))
            .await
            .map_err(cannot)?;
    } else {
        // Part after part, each awaited (no task pool: the file is on local disk).
        let mut upload = lake.store.put_multipart(&k).await.map_err(cannot)?;
        let mut f = std::fs::File::open(path)?;
        let sent = async {
            loop {
                let mut buf = vec![0u8; PUT_PART];
                let mut n = 0;
                while n < PUT_PART {
                    match f.read(&mut buf[n..])? {
                        0 => break,
                        k => n += k,
                    }
                }
                if n == 0 {
                    break;
                }
                buf.truncate(n);
                upload
                    .put_part(object_store::PutPayload::from(buf))
                    .await
                    .map_err(cannot)?;
            }
            upload.complete().await.map_err(cannot)?;
            anyhow::Ok(())
        }
        .await;
        if let Err(e) = sent {
            let _ = upload.abort().await;
            return Err(e);
        }
    }
    // Read back.
    use sha2::Digest;
    let got = lake.store.get(&k).await.map_err(cannot)?;
    let mut body = got.into_stream();
    let (mut h, mut n) = (sha2::Sha256::new(), 0u64);
    while let Some(piece) = body.next().await {
        let piece = piece.map_err(cannot)?;
        h.update(&piece);
        n += piece.len() as u64;
    }
    let have = crate::core::event::hex_encode(&h.finalize());
    anyhow::ensure!(
        have == want && n == size,
        "{}: {k} reads back as {n} bytes with SHA-256 {have}, not the {size} bytes written ({want}); nothing was removed",
        lake.shown
    );
    Ok(())
}

/// Remove `key`; one already gone is fine. In a local folder, the checksum file Hadoop
/// writes beside a file (`.NAME.crc`, Spark's) goes with it.
async fn remove(lake: &Place, key: &object_store::path::Path) -> anyhow::Result<()> {
    if let (Some(dir), Some(name)) = (&lake.local, key.filename()) {
        let mut p = dir.join(key.as_ref());
        p.set_file_name(format!(".{name}.crc"));
        let _ = std::fs::remove_file(p);
    }
    match lake.store.delete(key).await {
        Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
        Err(e) => Err(super::store::store_error(
            &format!("{}: cannot remove {key}", lake.shown),
            &e,
        )),
    }
}

/// Remove the empty folders under `dir` (a local lake's partitions whose parts went).
fn prune_empty(dir: &Path) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            prune_empty(&p);
            let _ = std::fs::remove_dir(&p);
        }
    }
}
