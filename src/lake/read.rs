//! Reading a table of the lake: its parts are listed under `derived/<table>/`, kept by the
//! hive partition of their key (`--vehicles`, `--from`, `--to`), with the compacted files
//! of the days compacted (`compacted/<table>/`, read by the rule of [`super::compacted`]:
//! each recording once), fetched and decoded several at a time (the fetches overlap, the
//! decoding runs on every core).

use super::columns::Read;
pub use super::part_check::Skipped;
use super::store::Place;
use super::{parquet_file, part_check};
use arrow_array::RecordBatch;
use futures_util::StreamExt;
use object_store::ObjectStoreExt;

/// Which parts to read.
#[derive(Debug, Clone, Default)]
pub struct Filter {
    /// Only these vehicles (empty: all).
    pub vehicles: Vec<String>,
    /// Days from and to (inclusive, `YYYY-MM-DD`).
    pub from: Option<String>,
    pub to: Option<String>,
}

impl Filter {
    pub fn keeps(&self, vehicle: &str, date: &str) -> bool {
        (self.vehicles.is_empty() || self.vehicles.iter().any(|v| v == vehicle))
            && self.from.as_deref().is_none_or(|f| date >= f)
            && self.to.as_deref().is_none_or(|t| date <= t)
    }

    /// Whether some vehicle's rows of `date` are kept.
    pub fn keeps_day(&self, date: &str) -> bool {
        self.from.as_deref().is_none_or(|f| date >= f)
            && self.to.as_deref().is_none_or(|t| date <= t)
    }
}

/// Which part of a lake to read, as the commands take it.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct LakeFilterArgs {
    /// Only these vehicles (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub vehicles: Vec<String>,
    /// From this UTC day (`YYYY-MM-DD`, inclusive).
    #[arg(long)]
    pub from: Option<String>,
    /// To this UTC day (inclusive).
    #[arg(long)]
    pub to: Option<String>,
}

impl LakeFilterArgs {
    pub fn filter(&self) -> anyhow::Result<Filter> {
        for d in self.from.iter().chain(&self.to) {
            anyhow::ensure!(
                chrono::NaiveDate::parse_from_str(d, "%Y-%m-%d").is_ok(),
                "`{d}` is not a day; use YYYY-MM-DD"
            );
        }
        Ok(Filter {
            vehicles: self.vehicles.clone(),
            from: self.from.clone(),
            to: self.to.clone(),
        })
    }
}

/// One part of a table: its partition and rows.
pub struct Part {
    pub vehicle: String,
    pub date: String,
    pub batches: Vec<RecordBatch>,
}

impl Part {
    pub fn rows(&self) -> usize {
        self.batches.iter().map(|b| b.num_rows()).sum()
    }
    /// Each batch as typed columns.
    pub fn reads(&self) -> impl Iterator<Item = Read<'_>> {
        self.batches.iter().map(Read)
    }
}

/// A part fetched and checked: its partition, its bytes, and its rows when they fit in one
/// batch (larger parts are decoded again, batch by batch, as they are handed on).
struct Checked {
    vehicle: String,
    date: String,
    bytes: bytes::Bytes,
    one: Option<Vec<RecordBatch>>,
    compacted: bool,
}

/// A file to read: a landing part (vehicle, day, recording) or a compacted file (its day;
/// `vehicle` and `recording` empty).
struct ToRead {
    vehicle: String,
    date: String,
    recording: String,
    loc: object_store::path::Path,
    compacted: bool,
}

/// Hands each part of `table` the filter keeps to `on`, in the order of vehicle, day and
/// key, holding only the parts in flight (a few per core) and, of a large part, one batch at
/// a time: what folds a table into totals needs memory for the totals, not for the table.
/// Every part is checked first (`part_check`): one that fails is skipped whole and named in
/// the returned list, and the others are read.
pub async fn for_each_part(
    lake: &Place,
    table: &str,
    f: &Filter,
    mut on: impl FnMut(Part),
) -> anyhow::Result<Skipped> {
    // One copy of the reader for every caller (each closure type would be a copy of its
    // whole state machine: 0.1–0.2 MB of the binary each).
    read_parts(lake, table, f, &mut on).await
}

async fn read_parts(
    lake: &Place,
    table: &str,
    f: &Filter,
    on: &mut dyn FnMut(Part),
) -> anyhow::Result<Skipped> {
    let (todo, view, mut skipped) = to_read(lake, table, f).await?;
    let parallel = 4 * std::thread::available_parallelism().map_or(2, |n| n.get());
    let mut fetched = futures_util::stream::iter(todo)
        .map(|t| {
            let store = lake.store.clone();
            let table = table.to_string();
            async move {
                let got = async { store.get(&t.loc).await?.bytes().await }.await;
                let bytes = match got {
                    Ok(b) => b,
                    Err(e) => {
                        let why = super::store::store_error("cannot read it", &e);
                        return (t.loc, Err(format!("{why:#}")));
                    }
                };
                let b = bytes.clone();
                let (rec, compacted) = (t.recording.clone(), t.compacted);
                let checked = tokio::task::spawn_blocking(move || {
                    check_part(&table, (!compacted).then_some(rec.as_str()), b)
                })
                .await
                .unwrap_or_else(|e| Err(format!("its check failed: {e}")));
                let r = checked.map(|one| Checked {
                    vehicle: t.vehicle,
                    date: t.date,
                    bytes,
                    one,
                    compacted,
                });
                (t.loc, r)
            }
        })
        .buffered(parallel);
    while let Some((loc, part)) = fetched.next().await {
        let c = match part {
            Ok(c) => c,
            Err(why) => {
                skipped.0.push(format!("{loc}: {why}; skipped"));
                continue;
            }
        };
        let mut hand = |batch: RecordBatch| {
            if c.compacted {
                for p in compacted_runs(&batch, &c.date, &view, f) {
                    on(p);
                }
            } else {
                on(Part {
                    vehicle: c.vehicle.clone(),
                    date: c.date.clone(),
                    batches: vec![batch],
                });
            }
        };
        match c.one {
            Some(batches) if !c.compacted => on(Part {
                vehicle: c.vehicle,
                date: c.date,
                batches,
            }),
            Some(batches) => batches.into_iter().for_each(&mut hand),
            None => {
                // Checked whole before: each batch is handed on as it is decoded.
                for batch in parquet_file::batches(c.bytes.clone())? {
                    hand(batch?);
                }
            }
        }
    }
    Ok(skipped)
}

/// The files of `table` to read, the view that says which rows count, and the keys
/// skipped: the landing parts the filter keeps, then the compacted files of the days
/// compacted.
async fn to_read(
    lake: &Place,
    table: &str,
    f: &Filter,
) -> anyhow::Result<(Vec<ToRead>, super::compacted::View, Skipped)> {
    let (keys, mut skipped) = part_keys(lake, table, f).await?;
    let (view, more) = super::compacted::View::load(lake, f).await?;
    skipped.0.extend(more.0);
    let (files, more) = super::compacted::current_files(lake, table, &view, f).await?;
    skipped.0.extend(more.0);
    // A landing part counts with its recording's `recordings` part: without it, it is an
    // orphan of an unfinished index, or the rest of a recording being compacted (whose
    // `recordings` part goes first), which its compacted rows now give.
    let mut todo: Vec<ToRead> = keys
        .into_iter()
        .filter(|(v, d, r, _)| {
            table == "recordings" || view.landing.contains(&(v.clone(), d.clone(), r.clone()))
        })
        .map(|(vehicle, date, recording, loc)| ToRead {
            vehicle,
            date,
            recording,
            loc,
            compacted: false,
        })
        .collect();
    todo.extend(files.into_iter().map(|(date, key)| ToRead {
        vehicle: String::new(),
        date,
        recording: String::new(),
        loc: object_store::path::Path::from(key),
        compacted: true,
    }));
    Ok((todo, view, skipped))
}

/// A compacted batch as parts: runs of rows of one vehicle that the view counts and the
/// filter keeps (zero-copy slices).
fn compacted_runs(
    batch: &RecordBatch,
    date: &str,
    view: &super::compacted::View,
    f: &Filter,
) -> Vec<Part> {
    use arrow_array::{Array, StringArray};
    let col = |n: &str| {
        batch
            .column_by_name(n)
            .and_then(|c| c.as_any().downcast_ref::<StringArray>())
    };
    let (Some(veh), Some(rec)) = (col("vehicle"), col("recording_id")) else {
        return vec![];
    };
    let keep = |i: usize| {
        veh.is_valid(i)
            && rec.is_valid(i)
            && f.keeps(veh.value(i), date)
            && view.counts(veh.value(i), date, rec.value(i))
    };
    let mut out = vec![];
    let mut i = 0;
    while i < batch.num_rows() {
        let (k, v) = (keep(i), veh.value(i));
        let mut j = i + 1;
        while j < batch.num_rows() && keep(j) == k && veh.value(j) == v {
            j += 1;
        }
        if k {
            out.push(Part {
                vehicle: v.to_string(),
                date: date.to_string(),
                batches: vec![batch.slice(i, j - i)],
            });
        }
        i = j;
    }
    out
}

/// Check a part's schema and every row (a batch at a time) — of a landing part, against
/// its recording; of a compacted file (`recording` `None`), its vehicles and recordings —;
/// its rows when one batch holds them all.
fn check_part(
    table: &str,
    recording: Option<&str>,
    bytes: bytes::Bytes,
) -> Result<Option<Vec<RecordBatch>>, String> {
    let reader =
        parquet_file::batches(bytes).map_err(|e| format!("not a readable Parquet file: {e}"))?;
    use arrow_array::RecordBatchReader;
    match recording {
        Some(_) => part_check::check_schema(table, &reader.schema()),
        None => part_check::check_compacted_schema(table, &reader.schema()),
    }
    .map_err(|e| format!("not a {table} part: {e}"))?;
    let (mut kept, mut many) = (vec![], false);
    for b in reader {
        let b = b.map_err(|e| format!("not a readable Parquet file: {e}"))?;
        match recording {
            Some(r) => part_check::check_rows(&b, r)?,
            None => part_check::check_compacted_rows(&b)?,
        }
        if !many {
            kept.push(b);
            if kept.len() > 1 {
                // More than one batch: not kept, decoded again when handed on.
                kept.clear();
                many = true;
            }
        }
    }
    Ok((!many).then_some(kept))
}

/// Why a filtered read of `table` found nothing, for the user: the lake has no such parts
/// at all (run `index` first), or it has some but none the filter keeps (then which
/// vehicles and days it holds).
pub async fn nothing_found(lake: &Place, table: &str, f: &Filter) -> String {
    let all = part_keys(lake, table, &Filter::default())
        .await
        .map(|k| k.0)
        .unwrap_or_default();
    if all.is_empty() {
        let compacted = super::compacted::View::load(lake, &Filter::default())
            .await
            .map(|v| v.0.current)
            .unwrap_or_default();
        if let (Some((first, _)), Some((last, _))) =
            (compacted.first_key_value(), compacted.last_key_value())
        {
            return format!(
                "nothing matches the filter: the lake's compacted days are {first} to {last}"
            );
        }
        return format!(
            "no derived/{table} tables (run `roadlog index RECORDINGS --out {}` first)",
            lake.shown
        );
    }
    let mut vehicles: Vec<&str> = all.iter().map(|k| k.0.as_str()).collect();
    vehicles.sort_unstable();
    vehicles.dedup();
    let (first, last) = (
        all.iter().map(|k| k.1.as_str()).min().unwrap_or(""),
        all.iter().map(|k| k.1.as_str()).max().unwrap_or(""),
    );
    let mut asked = vec![];
    if !f.vehicles.is_empty() {
        asked.push(format!("--vehicles {}", f.vehicles.join(",")));
    }
    if let Some(d) = &f.from {
        asked.push(format!("--from {d}"));
    }
    if let Some(d) = &f.to {
        asked.push(format!("--to {d}"));
    }
    format!(
        "nothing matches {}: the lake holds vehicle(s) {} from {first} to {last}",
        if asked.is_empty() {
            "the filter".to_string()
        } else {
            asked.join(" ")
        },
        vehicles.join(", ")
    )
}

/// The keys of `table`'s parts the filter keeps, with their partition and recording,
/// sorted; keys that are not a part's are skipped and named.
async fn part_keys(
    lake: &Place,
    table: &str,
    f: &Filter,
) -> anyhow::Result<(
    Vec<(String, String, String, object_store::path::Path)>,
    Skipped,
)> {
    let dir = lake.key(&format!("derived/{table}"));
    let mut keys = vec![];
    let mut skipped = Skipped::default();
    let mut list = lake.store.list(Some(&dir));
    while let Some(m) = list.next().await {
        let m = m.map_err(|e| {
            super::store::store_error(&format!("{}: cannot list {dir}", lake.shown), &e)
        })?;
        let k = m.location.to_string();
        if !k.ends_with(".parquet") {
            continue;
        }
        match part_check::key_parts(&k, table) {
            Ok((v, d, r)) => {
                if f.keeps(&v, &d) {
                    keys.push((v, d, r, m.location));
                }
            }
            Err(why) => skipped.0.push(format!("{why}; skipped")),
        }
    }
    keys.sort_by(|a, b| (&a.0, &a.1, a.3.as_ref()).cmp(&(&b.0, &b.1, b.3.as_ref())));
    Ok((keys, skipped))
}

/// A runtime for the lake commands (every core).
pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?)
}
