//! Reading a table of the lake: its parts are listed under `derived/<table>/`, kept by the
//! hive partition of their key (`--vehicles`, `--from`, `--to`), fetched and decoded
//! several at a time (the fetches overlap, the decoding runs on every core).

use super::columns::Read;
use super::index::partition_of;
use super::store::Place;
use arrow::array::RecordBatch;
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

/// Hands each part of `table` the filter keeps to `on`, in the order of vehicle, day and
/// key, holding only the parts in flight (a few per core): what folds a table into totals
/// needs memory for the totals, not for the table.
pub async fn for_each_part(
    lake: &Place,
    table: &str,
    f: &Filter,
    mut on: impl FnMut(Part),
) -> anyhow::Result<()> {
    let keys = part_keys(lake, table, f).await?;
    let parallel = 4 * std::thread::available_parallelism().map_or(2, |n| n.get());
    let mut fetched = futures_util::stream::iter(keys)
        .map(|(vehicle, date, loc)| {
            let store = lake.store.clone();
            async move {
                let bytes = store
                    .get(&loc)
                    .await
                    .map_err(|e| anyhow::anyhow!("cannot read {loc}: {e}"))?
                    .bytes()
                    .await
                    .map_err(|e| anyhow::anyhow!("cannot read {loc}: {e}"))?;
                let batches = tokio::task::spawn_blocking(move || {
                    super::parquet_file::decode(bytes)
                        .map_err(|e| anyhow::anyhow!("{loc}: not a readable Parquet file: {e}"))
                })
                .await??;
                anyhow::Ok(Part {
                    vehicle,
                    date,
                    batches,
                })
            }
        })
        .buffered(parallel);
    while let Some(part) = fetched.next().await {
        on(part?);
    }
    Ok(())
}

/// The keys of `table`'s parts the filter keeps, with their partition, sorted.
async fn part_keys(
    lake: &Place,
    table: &str,
    f: &Filter,
) -> anyhow::Result<Vec<(String, String, object_store::path::Path)>> {
    let dir = lake.key(&format!("derived/{table}"));
    let mut keys = vec![];
    let mut list = lake.store.list(Some(&dir));
    while let Some(m) = list.next().await {
        let m = m.map_err(|e| anyhow::anyhow!("{}: cannot list {dir}: {e}", lake.shown))?;
        let k = m.location.to_string();
        if !k.ends_with(".parquet") {
            continue;
        }
        let (Some(v), Some(d)) = (partition_of(&k, "vehicle"), partition_of(&k, "date")) else {
            continue;
        };
        if f.keeps(&v, &d) {
            keys.push((v, d, m.location));
        }
    }
    keys.sort_by(|a, b| (&a.0, &a.1, a.2.as_ref()).cmp(&(&b.0, &b.1, b.2.as_ref())));
    Ok(keys)
}

/// A runtime for the lake commands (every core).
pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?)
}
