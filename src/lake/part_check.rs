//! A lake part is believed only once checked, against its key and its table: the lake is
//! written by boxes and by anyone with the bucket's keys, and one part printed "NaN km", a
//! 300-digit hours figure, a fourth recording made of string columns, eight vehicles out of
//! `vehicle=` and `date=2026-13-45`, or made 19 km vanish by naming another recording.
//!
//! * **The key**: `…derived/<table>/vehicle=<V>/date=<D>/<recording_id>.parquet`, in that
//!   order, `V` a plain name and `D` a real day.
//! * **The schema**: every column the table defines has, when present, the type roadlog
//!   writes (`recording_id` must be there).
//! * **The rows**: `recording_id` is the key's name in every row; numbers are finite and within
//!   ±10¹² (durations and distances not negative).
//!
//! A part that fails is skipped whole, named in one line and counted ([`Skipped`]); the
//! others are read as if it were not there.

use super::index::partition_of;
use arrow_array::{Array, Float64Array, Int32Array, RecordBatch, StringArray};
use arrow_schema::{DataType, SchemaRef};
use std::collections::BTreeMap;
use std::sync::OnceLock;

/// The largest magnitude a lake number may have.
const MAX_ABS: f64 = 1e12;
/// Columns that are never negative.
const NOT_NEGATIVE: [&str; 3] = ["duration_s", "distance_km", "distance_m"];

/// Parts skipped, one line each.
#[derive(Debug, Default, Clone, serde::Serialize)]
pub struct Skipped(pub Vec<String>);

/// What a part's key says: vehicle, day and recording, checked.
pub fn key_parts(key: &str, table: &str) -> Result<(String, String, String), String> {
    let segs: Vec<&str> = key.split('/').collect();
    let at = segs
        .windows(2)
        .position(|w| w[0] == "derived" && w[1] == table)
        .ok_or_else(|| format!("{key}: not under derived/{table}/"))?;
    let rest = &segs[at + 2..];
    let [v, d, name] = rest else {
        return Err(format!(
            "{key}: not derived/{table}/vehicle=ID/date=YYYY-MM-DD/NAME.parquet"
        ));
    };
    let vehicle = v
        .strip_prefix("vehicle=")
        .filter(|v| crate::config::valid_segment(v))
        .ok_or_else(|| format!("{key}: `{v}` is not vehicle=ID with a plain ID"))?;
    let date = day_segment(d)
        .ok_or_else(|| format!("{key}: `{d}` is not date=YYYY-MM-DD with a real day"))?;
    let recording = name
        .strip_suffix(".parquet")
        .filter(|n| !n.is_empty())
        .ok_or_else(|| format!("{key}: not a .parquet part"))?;
    debug_assert_eq!(partition_of(key, "vehicle").as_deref(), Some(vehicle));
    Ok((vehicle.into(), date.into(), recording.into()))
}

/// The day of a key's `date=YYYY-MM-DD` segment, when it is a real day written so.
pub fn day_segment(seg: &str) -> Option<&str> {
    seg.strip_prefix("date=").filter(|d| {
        chrono::NaiveDate::parse_from_str(d, "%Y-%m-%d")
            .is_ok_and(|x| x.format("%Y-%m-%d").to_string() == **d)
    })
}

/// The column types roadlog writes for `table` (from the tables of an empty analysis).
fn expected(table: &str) -> Option<&'static BTreeMap<String, DataType>> {
    static TYPES: OnceLock<BTreeMap<String, BTreeMap<String, DataType>>> = OnceLock::new();
    TYPES
        .get_or_init(|| {
            let mut out = BTreeMap::new();
            if let Ok(tables) = super::tables::empty_tables() {
                for (name, schema) in tables {
                    let cols = schema
                        .fields()
                        .iter()
                        .map(|f| (f.name().clone(), f.data_type().clone()))
                        .collect();
                    out.insert(name.to_string(), cols);
                }
            }
            out
        })
        .get(table)
}

/// Whether a part's schema is its table's.
pub fn check_schema(table: &str, schema: &SchemaRef) -> Result<(), String> {
    let Some(want) = expected(table) else {
        return Ok(());
    };
    if schema.field_with_name("recording_id").is_err() {
        return Err(
            "it has no `recording_id` column (a part of schema 1, one per file, from a roadlog before recording ids): run `roadlog index` over the recordings again"
                .into(),
        );
    }
    for f in schema.fields() {
        if let Some(t) = want.get(f.name())
            && t != f.data_type()
        {
            return Err(format!(
                "column `{}` is {}, the table's is {t}",
                f.name(),
                f.data_type()
            ));
        }
    }
    Ok(())
}

/// Whether every row of `batch` belongs to `recording` and holds plausible numbers.
pub fn check_rows(batch: &RecordBatch, recording: &str) -> Result<(), String> {
    if let Some(c) = batch.column_by_name("recording_id") {
        let Some(a) = c.as_any().downcast_ref::<StringArray>() else {
            return Err("its `recording_id` column is not text".into());
        };
        if let Some(i) = (0..a.len()).find(|&i| !a.is_valid(i) || a.value(i) != recording) {
            let got = if a.is_valid(i) { a.value(i) } else { "null" };
            return Err(format!(
                "row {i} names recording `{got}`, its key names `{recording}`"
            ));
        }
    }
    check_values(batch)
}

/// Whether a compacted file's schema is its table's with a text `vehicle` column.
pub fn check_compacted_schema(table: &str, schema: &SchemaRef) -> Result<(), String> {
    match schema.field_with_name("vehicle").map(|f| f.data_type()) {
        Ok(DataType::Utf8) => check_schema(table, schema),
        Ok(t) => Err(format!("column `vehicle` is {t}, not text")),
        Err(_) => Err("it has no `vehicle` column".into()),
    }
}

/// Whether every row of a compacted batch names a plain vehicle and a recording, and holds
/// plausible numbers.
pub fn check_compacted_rows(batch: &RecordBatch) -> Result<(), String> {
    for (name, plain) in [("vehicle", true), ("recording_id", false)] {
        let Some(a) = batch
            .column_by_name(name)
            .and_then(|c| c.as_any().downcast_ref::<StringArray>())
        else {
            return Err(format!("its `{name}` column is missing or not text"));
        };
        if let Some(i) = (0..a.len()).find(|&i| {
            !a.is_valid(i)
                || a.value(i).is_empty()
                || (plain && !crate::config::valid_segment(a.value(i)))
        }) {
            let got = if a.is_valid(i) { a.value(i) } else { "null" };
            return Err(format!("row {i}: `{got}` is not a plain {name}"));
        }
    }
    check_values(batch)
}

/// Whether every number of `batch` is plausible and its schema version one this reads.
fn check_values(batch: &RecordBatch) -> Result<(), String> {
    check_version(batch)?;
    for (f, c) in batch.schema().fields().iter().zip(batch.columns()) {
        let Some(a) = c.as_any().downcast_ref::<Float64Array>() else {
            continue;
        };
        let low = if NOT_NEGATIVE.contains(&f.name().as_str()) {
            0.0
        } else {
            -MAX_ABS
        };
        if let Some(i) = (0..a.len()).find(|&i| {
            a.is_valid(i) && !(a.value(i).is_finite() && a.value(i) >= low && a.value(i) <= MAX_ABS)
        }) {
            return Err(format!(
                "column `{}` row {i} holds {:e}, not a plausible value",
                f.name(),
                a.value(i)
            ));
        }
    }
    Ok(())
}

/// Whether every row's `schema_version` is one this roadlog reads (2 and 3 alike: it reads
/// none of the columns 3 renamed). A newer part would be read by names it may have changed.
fn check_version(batch: &RecordBatch) -> Result<(), String> {
    use super::tables::{OLDEST_READ_SCHEMA, SCHEMA_VERSION};
    let Some(c) = batch.column_by_name("schema_version") else {
        return Ok(());
    };
    let Some(a) = c.as_any().downcast_ref::<Int32Array>() else {
        return Err("its `schema_version` column is not a 32-bit integer".into());
    };
    let Some(v) = (0..a.len())
        .filter(|&i| a.is_valid(i))
        .map(|i| a.value(i))
        .find(|v| !(OLDEST_READ_SCHEMA..=SCHEMA_VERSION).contains(v))
    else {
        return Ok(());
    };
    Err(if v > SCHEMA_VERSION {
        format!(
            "a part of schema {v}, newer than this roadlog reads ({OLDEST_READ_SCHEMA} to {SCHEMA_VERSION}): upgrade roadlog"
        )
    } else {
        format!(
            "a part of schema {v} (this roadlog reads {OLDEST_READ_SCHEMA} to {SCHEMA_VERSION}): run `roadlog index` over the recordings again"
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_checked() {
        let ok = "p/derived/power/vehicle=rick-03/date=2026-12-01/demo-s0001-001.parquet";
        assert_eq!(
            key_parts(ok, "power").unwrap(),
            (
                "rick-03".into(),
                "2026-12-01".into(),
                "demo-s0001-001".into()
            )
        );
        for bad in [
            "derived/power/vehicle=/date=2026-12-01/x.parquet",
            "derived/power/vehicle=a/date=notadate/x.parquet",
            "derived/power/vehicle=a/date=2026-13-45/x.parquet",
            "derived/power/date=2026-12-01/vehicle=a/x.parquet",
            "derived/power/vehicle=a/date=2026-12-01/extra/x.parquet",
        ] {
            assert!(key_parts(bad, "power").is_err(), "{bad}");
        }
    }
}
