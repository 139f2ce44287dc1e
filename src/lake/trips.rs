//! The drive-cycle micro-trips of a lake, as the cycle search takes them: each
//! `microtrips` row (coast-downs left out) with its seconds of `trace_1hz`, in the order of
//! vehicle, day, recording and micro-trip — the same trips, with the same speeds, that
//! `cycle build` finds in the recordings themselves.

use super::read::{Filter, Part, for_each_part};
use super::store::Place;
use crate::core::analysis::cycle_build::Trip;
use crate::offline::trace::{ScheduleLimits, schedule_trip};
use std::collections::{BTreeMap, HashSet};

type TripKey = (String, String, i64);

/// The offered trips, how many recordings they came from, and the parts left out (failed
/// their check).
pub async fn lake_trips(
    lake: &Place,
    f: &Filter,
    limits: &ScheduleLimits,
) -> anyhow::Result<(Vec<Trip>, usize, Vec<String>)> {
    // One table at a time, each part folded in as it arrives: what is held is the trips'
    // speeds, not the tables' rows.
    let mut known: HashSet<(String, String)> = HashSet::new();
    let mut names: BTreeMap<(String, String), String> = BTreeMap::new();
    let mut skipped = for_each_part(lake, "recordings", f, |p| {
        for r in p.reads() {
            for (rec, name) in r.str("recording_id").into_iter().zip(r.str("file_name")) {
                if let Some(rec) = rec {
                    known.insert((p.vehicle.clone(), rec.clone()));
                    names.insert((p.vehicle.clone(), rec.clone()), name.unwrap_or(rec));
                }
            }
        }
    })
    .await?
    .0;
    let mut speeds: BTreeMap<TripKey, Vec<(i64, f64)>> = BTreeMap::new();
    let s = for_each_part(lake, "trace_1hz", f, |p| {
        add_speeds(&mut speeds, &p, &known)
    })
    .await?;
    skipped.extend(s.0);
    for v in speeds.values_mut() {
        v.sort_by_key(|x| x.0);
    }
    // (vehicle, date, recording, index) → trip.
    let mut trips: BTreeMap<(String, String, String, i64), Trip> = BTreeMap::new();
    let s = for_each_part(lake, "microtrips", f, |p| {
        for r in p.reads() {
            let (rec, idx, cd) = (
                r.str("recording_id"),
                r.i64("microtrip"),
                r.bool("coastdown"),
            );
            let (start, start_utc) = (r.f64("start_s"), r.utc_ns("start_utc"));
            for i in 0..r.len() {
                let (Some(rec), Some(idx)) = (rec[i].clone(), idx[i]) else {
                    continue;
                };
                if cd[i] != Some(false) || !known.contains(&(p.vehicle.clone(), rec.clone())) {
                    continue;
                }
                // Taken, not copied: each trip's speeds are held once.
                let Some(v) = speeds.remove(&(p.vehicle.clone(), rec.clone(), idx)) else {
                    continue;
                };
                let source = names
                    .get(&(p.vehicle.clone(), rec.clone()))
                    .cloned()
                    .unwrap_or_else(|| rec.clone());
                let s = schedule_trip(v.iter().map(|&(_, s)| s), limits);
                trips.insert(
                    (p.vehicle.clone(), p.date.clone(), rec, idx),
                    Trip {
                        source,
                        start_s: start[i].unwrap_or(0.0),
                        start_utc_s: start_utc[i].map(|n| n as f64 / 1e9),
                        ramped: s.ramped_start || s.ramped_end,
                        speeds: s.speeds,
                    },
                );
            }
        }
    })
    .await?;
    skipped.extend(s.0);
    let trips: Vec<Trip> = trips
        .into_values()
        .filter(|t| !t.speeds.is_empty())
        .collect();
    Ok((trips, known.len(), skipped))
}

/// Adds a `trace_1hz` part's (second, speed) rows to their micro-trips.
fn add_speeds(
    out: &mut BTreeMap<TripKey, Vec<(i64, f64)>>,
    p: &Part,
    known: &HashSet<(String, String)>,
) {
    for r in p.reads() {
        let (rec, t, v, m) = (
            r.str("recording_id"),
            r.i64("t_s"),
            r.f64("speed_mps"),
            r.i64("microtrip"),
        );
        for i in 0..r.len() {
            let (Some(rec), Some(t), Some(v), Some(m)) = (rec[i].clone(), t[i], v[i], m[i]) else {
                continue;
            };
            if known.contains(&(p.vehicle.clone(), rec.clone())) {
                out.entry((p.vehicle.clone(), rec, m))
                    .or_default()
                    .push((t, v));
            }
        }
    }
}

/// The micro-trips a lake offers, and from how many recordings.
/// (`lake` as the user wrote it; an error names the filter that found nothing).
pub fn offered_by(
    lake: &str,
    s3: &crate::lake::store::S3Args,
    f: &Filter,
    limits: &ScheduleLimits,
) -> anyhow::Result<(Vec<Trip>, usize, Vec<String>)> {
    let place = crate::lake::store::open(&crate::lake::store::lake_root(lake), s3, false)?;
    let rt = crate::lake::read::runtime()?;
    rt.block_on(async {
        let got = crate::lake::trips::lake_trips(&place, f, limits).await?;
        let filtered = !f.vehicles.is_empty() || f.from.is_some() || f.to.is_some();
        if got.0.is_empty() && filtered {
            let why = crate::lake::read::nothing_found(&place, "microtrips", f).await;
            anyhow::bail!("{lake}: {why}");
        }
        Ok(got)
    })
}
