//! The compacted lake and the rule every reader follows to see each recording once.
//!
//! `roadlog lake compact` (and the same job in Spark, `src/lake/spark/compact.py`) rewrites
//! one day's per-recording parts of every vehicle into a few large files per table:
//!
//! ```text
//! PREFIX/compacted/<table>/date=YYYY-MM-DD/generation=G/NAME.parquet   (`vehicle` a column)
//! ```
//!
//! `G` is 13 digits (Unix milliseconds when it was written: a later run has a larger one).
//! A day's **current generation** is the largest with a `recordings` file: that file is
//! written last, so a generation whose `recordings` file is there is whole. A reader counts
//! * every landing part as before (joined to its `recordings` row), and
//! * the compacted rows of each day's current generation whose recording has **no**
//!   `recordings` part in the landing zone.
//!
//! The landing zone wins, so a recording indexed again after its day was compacted is read
//! from its new parts at once, and in the window where both copies exist (compacted, the
//! landing parts not yet removed) each recording is still counted once. The compactor
//! removes a recording's `recordings` part first and its other parts after. The SQL of
//! docs/fleet-lake.md says the same rule in views.

use super::part_check;
use super::read::{Filter, Skipped};
use super::store::Place;
use futures_util::StreamExt;
use std::collections::{BTreeMap, HashSet};

/// The compacted tables' folder under the lake's prefix.
pub const ROOT: &str = "compacted";
/// Digits of a generation.
pub const GENERATION_DIGITS: usize = 13;

/// What the lake's listing says each reader counts.
#[derive(Debug, Default, Clone)]
pub struct View {
    /// Recordings whose `recordings` part is in the landing zone: (vehicle, day, id).
    pub landing: HashSet<(String, String, String)>,
    /// Each compacted day's current generation.
    pub current: BTreeMap<String, String>,
}

impl View {
    /// The view of the days `f` keeps (its vehicles are a row filter, not a listing's).
    pub async fn load(lake: &Place, f: &Filter) -> anyhow::Result<(View, Skipped)> {
        let mut view = View::default();
        let mut skipped = Skipped::default();
        let all_vehicles = Filter {
            vehicles: vec![],
            ..f.clone()
        };
        for (k, _) in list(lake, "derived/recordings").await? {
            if let Ok((v, d, r)) = part_check::key_parts(&k, "recordings")
                && all_vehicles.keeps(&v, &d)
            {
                view.landing.insert((v, d, r));
            }
        }
        for (k, _) in list(lake, &format!("{ROOT}/recordings")).await? {
            match key_parts(&k, "recordings") {
                Ok((d, g)) if all_vehicles.keeps("", &d) => {
                    let cur = view.current.entry(d).or_default();
                    if g > *cur {
                        *cur = g;
                    }
                }
                Ok(_) => {}
                Err(why) => skipped.0.push(format!("{why}; skipped")),
            }
        }
        Ok((view, skipped))
    }

    /// Whether a compacted row of `vehicle`'s recording `rec` on `date` counts (its
    /// generation being the day's current one, checked by the caller).
    pub fn counts(&self, vehicle: &str, date: &str, rec: &str) -> bool {
        !self
            .landing
            .contains(&(vehicle.to_string(), date.to_string(), rec.to_string()))
    }
}

/// The `.parquet` keys under `rest` (relative to the lake's prefix), with their sizes.
pub async fn list(lake: &Place, rest: &str) -> anyhow::Result<Vec<(String, u64)>> {
    let dir = lake.key(rest);
    let mut out = vec![];
    let mut l = lake.store.list(Some(&dir));
    while let Some(m) = l.next().await {
        let m = m.map_err(|e| {
            super::store::store_error(&format!("{}: cannot list {dir}", lake.shown), &e)
        })?;
        if m.location.as_ref().ends_with(".parquet") {
            out.push((m.location.to_string(), m.size));
        }
    }
    out.sort();
    Ok(out)
}

/// What a compacted file's key says: its day and generation, checked.
pub fn key_parts(key: &str, table: &str) -> Result<(String, String), String> {
    let segs: Vec<&str> = key.split('/').collect();
    let at = segs
        .windows(2)
        .position(|w| w[0] == ROOT && w[1] == table)
        .ok_or_else(|| format!("{key}: not under {ROOT}/{table}/"))?;
    let [d, g, name] = &segs[at + 2..] else {
        return Err(format!(
            "{key}: not {ROOT}/{table}/date=YYYY-MM-DD/generation=G/NAME.parquet"
        ));
    };
    let date = part_check::day_segment(d)
        .ok_or_else(|| format!("{key}: `{d}` is not date=YYYY-MM-DD with a real day"))?;
    let generation = g
        .strip_prefix("generation=")
        .filter(|g| g.len() == GENERATION_DIGITS && g.bytes().all(|b| b.is_ascii_digit()))
        .ok_or_else(|| {
            format!("{key}: `{g}` is not generation=G with {GENERATION_DIGITS} digits")
        })?;
    if !name.ends_with(".parquet") || name.starts_with('.') {
        return Err(format!("{key}: not a .parquet file"));
    }
    Ok((date.to_string(), generation.to_string()))
}

/// The key of compacted file `n` of `table`'s day `date`, generation `g`.
pub fn file_key(lake: &Place, table: &str, date: &str, g: &str, n: usize) -> String {
    lake.key(&format!(
        "{ROOT}/{table}/date={date}/generation={g}/part-{n:05}.parquet"
    ))
    .to_string()
}

/// The compacted files of `table` that `view` counts (each day's current generation of the
/// days `f` keeps), sorted: (day, key).
pub async fn current_files(
    lake: &Place,
    table: &str,
    view: &View,
    f: &Filter,
) -> anyhow::Result<(Vec<(String, String)>, Skipped)> {
    let mut out = vec![];
    let mut skipped = Skipped::default();
    for (k, _) in list(lake, &format!("{ROOT}/{table}")).await? {
        match key_parts(&k, table) {
            Ok((d, g)) => {
                if f.keeps_day(&d) && view.current.get(&d) == Some(&g) {
                    out.push((d, k));
                }
            }
            Err(why) => skipped.0.push(format!("{why}; skipped")),
        }
    }
    Ok((out, skipped))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compacted_keys_are_checked() {
        let ok = "p/compacted/power/date=2026-12-01/generation=1797400800000/part-00000.parquet";
        assert_eq!(
            key_parts(ok, "power").unwrap(),
            ("2026-12-01".into(), "1797400800000".into())
        );
        for bad in [
            "p/compacted/power/date=2026-13-01/generation=1797400800000/a.parquet",
            "p/compacted/power/date=2026-12-01/generation=17974008/a.parquet",
            "p/compacted/power/date=2026-12-01/generation=x797400800000/a.parquet",
            "p/compacted/power/date=2026-12-01/a.parquet",
            "p/compacted/power/vehicle=a/date=2026-12-01/generation=1797400800000/a.parquet",
            "p/derived/power/date=2026-12-01/generation=1797400800000/a.parquet",
        ] {
            assert!(key_parts(bad, "power").is_err(), "{bad}");
        }
    }
}
