//! What `cycle build` writes and prints of a built cycle: the trips in one order,
//! `cycle.csv` and `cycle.mcap`, the chosen and offered micro-trips (microtrips.csv,
//! all-microtrips.csv), stats.csv and classes.csv, the statistics side by side with the
//! data set's, the steepest steps, and `cycle stats`'s SAFD table.

use crate::core::analysis::cycle_build::{self, Built, CycleConfig, Sums, Trip};
use crate::core::decode::cycle_csv;
use crate::core::event::{Envelope, Payload};
use crate::offline::cycle_stats::{MICROTRIP_COLUMNS, comparison, stat_rows};
use crate::offline::format::write;
use crate::offline::tables::{Table, csv_field};
use anyhow::Context;
use serde_json::{Value, json};
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// `writeln!` into a `String`, which cannot fail.
macro_rules! say {
    ($out:expr, $($arg:tt)*) => {{
        let _ = writeln!($out, $($arg)*);
    }};
}

/// The trips in one order, whatever they came from (files in any order, a lake's parts named
/// by recording id): by when they started, then where, so that a seed's search is the same.
pub fn in_one_order(mut trips: Vec<Trip>) -> Vec<Trip> {
    trips.sort_by(|x, y| {
        let t = |t: &Trip| t.start_utc_s.unwrap_or(f64::INFINITY);
        t(x).total_cmp(&t(y))
            .then_with(|| x.source.cmp(&y.source))
            .then_with(|| x.start_s.total_cmp(&y.start_s))
    });
    trips
}

/// Writes `cycle.csv`, and `cycle.mcap` driving the CSV's (rounded) speeds as `import
/// cycle.csv` would; the speeds written (m/s, as the CSV reads back).
pub fn write_cycle(
    out: &Path,
    sources: &[PathBuf],
    trips: &[Trip],
    b: &Built,
) -> anyhow::Result<Vec<f64>> {
    let speeds = cycle_build::assemble(trips, &b.chosen);
    let mut csv = String::from("time_s,speed_kmh\n");
    for (i, v) in speeds.iter().enumerate() {
        csv.push_str(&format!("{i},{:.2}\n", v * 3.6));
    }
    write(&out.join("cycle.csv"), &csv)?;
    // The MCAP drives the CSV's (rounded) speeds, as `import cycle.csv` would.
    let rows = cycle_csv::parse(&csv).map(|r| r.0).unwrap_or_default();
    let written = cycle_csv::speeds_1hz(&rows);
    let start_ns = trips[b.chosen[0]]
        .start_utc_s
        .map_or(946_684_800_000_000_000, |s| (s.max(0.0) * 1e9) as u64);
    let envs: Vec<Envelope> = cycle_csv::fixes(&written, start_ns)
        .into_iter()
        .map(|f| {
            let t = f.utc_ns.unwrap_or(start_ns);
            Envelope::at(t, Payload::Gnss(Box::new(f))).with_source_time(Some(t))
        })
        .collect();
    let mcap_path = out.join("cycle.mcap");
    if mcap_path.exists() {
        std::fs::remove_file(&mcap_path)
            .with_context(|| format!("{}: cannot replace", mcap_path.display()))?;
    }
    crate::offline::write::write_mcap(&mcap_path, &envs, "cycle build", sources)?;
    Ok(written)
}

/// The chosen micro-trips in cycle order (Table 1's columns).
pub fn chosen_rows(trips: &[Trip], b: &Built, cfg: &CycleConfig) -> Vec<Value> {
    let mut t = 0.0;
    b.chosen
        .iter()
        .enumerate()
        .map(|(n, &i)| {
            let tr = &trips[i];
            let st = Sums::of(&tr.speeds).stats();
            let row = json!({
                "order": n,
                "cycle_start_s": t,
                "class": cfg.classes[b.classes[i]].name,
                "source": tr.source,
                "start_utc": tr.start_utc_s.map(crate::offline::format::utc),
                "source_start_s": tr.start_s,
                "duration_s": st.duration_s,
                "distance_m": st.distance_km * 1000.0,
                "mean_speed_kmh": st.mean_speed_kmh,
                "max_speed_kmh": st.max_speed_kmh,
            });
            t += st.duration_s;
            row
        })
        .collect()
}

/// Every offered micro-trip with its statistics, class and place in the cycle.
pub fn offered_rows(trips: &[Trip], b: &Built, cfg: &CycleConfig) -> anyhow::Result<Vec<Value>> {
    trips
        .iter()
        .enumerate()
        .map(|(i, tr)| {
            let mut v = serde_json::to_value(Sums::of(&tr.speeds).stats())?;
            v["class"] = json!(cfg.classes[b.classes[i]].name);
            v["source"] = json!(tr.source);
            v["start_utc"] = json!(tr.start_utc_s.map(crate::offline::format::utc));
            v["source_start_s"] = json!(tr.start_s);
            v["cycle_order"] = json!(b.chosen.iter().position(|&c| c == i));
            Ok(v)
        })
        .collect::<anyhow::Result<_>>()
}

/// microtrips.csv, all-microtrips.csv, stats.csv and classes.csv.
pub fn write_tables(
    out: &Path,
    chosen: &[Value],
    offered: &[Value],
    b: &Built,
    cfg: &CycleConfig,
) -> anyhow::Result<()> {
    let table = Table::from_records(
        "cycle-microtrips",
        "The chosen micro-trips (Table 1)",
        chosen,
        &MICROTRIP_COLUMNS,
        &[],
    );
    write(&out.join("microtrips.csv"), table.csv())?;
    let all = Table::from_records(
        "offered-microtrips",
        "Every micro-trip of the recordings",
        offered,
        &[
            "source",
            "start_utc",
            "source_start_s",
            "class",
            "cycle_order",
            "duration_s",
            "distance_km",
            "mean_speed_kmh",
            "running_speed_kmh",
            "max_speed_kmh",
        ],
        &[],
    );
    write(&out.join("all-microtrips.csv"), all.csv())?;
    let cmp = comparison(&b.cycle, &b.data);
    let stats = Table::from_records(
        "cycle-stats",
        "Cycle against the data set",
        &cmp,
        &["quantity", "cycle", "data_set", "relative_difference"],
        &[],
    );
    write(&out.join("stats.csv"), stats.csv())?;
    let mut classes = String::from("class,below_kmh,share_cycle,share_data_set\n");
    for (i, c) in cfg.classes.iter().enumerate() {
        classes.push_str(&format!(
            "{},{},{},{}\n",
            csv_field(&c.name),
            c.below_kmh.map_or(String::new(), |b| b.to_string()),
            b.class_share_cycle[i],
            b.class_share_data[i]
        ));
    }
    write(&out.join("classes.csv"), classes)?;
    Ok(())
}

/// The cycle's statistics beside the data set's, its length against the target, the
/// SAFD distance and each class's share, as `cycle build` prints them.
pub fn side_by_side(b: &Built, cfg: &CycleConfig) -> String {
    let mut out = String::new();
    say!(
        out,
        "{:<20} {:>12} {:>12} {:>9}",
        "",
        "cycle",
        "data set",
        "diff"
    );
    for ((k, x), (_, y)) in stat_rows(&b.cycle).into_iter().zip(stat_rows(&b.data)) {
        let f = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.4}"));
        // Duration and distance are the cycle's size, not a statistic to match.
        let size = matches!(k, "duration_s" | "distance_km");
        let d = match (x, y) {
            (Some(x), Some(y)) if y.abs() > 1e-12 && !size => {
                format!("{:+.1} %", 100.0 * (x - y) / y)
            }
            _ => "-".into(),
        };
        say!(out, "{k:<20} {:>12} {:>12} {d:>9}", f(x), f(y));
    }
    say!(
        out,
        "{:<20} {:>12.1} {:>12.1} {:>+8.1} %",
        "duration vs target",
        b.cycle.duration_s,
        b.target_s,
        100.0 * (b.cycle.duration_s - b.target_s) / b.target_s
    );
    say!(
        out,
        "{:<20} {:>12.4} {:>12} {:>9}",
        "SAFD distance",
        cycle_build::safd_distance(&b.cycle.safd, &b.data.safd),
        "0",
        ""
    );
    for (i, c) in cfg.classes.iter().enumerate() {
        say!(
            out,
            "class {:<14} {:>11.1}% {:>11.1}%",
            c.name,
            100.0 * b.class_share_cycle[i],
            100.0 * b.class_share_data[i]
        );
    }
    out
}

/// The written cycle's steepest steps against the limits, and the ramped micro-trips.
pub fn steepest_line((up, down): (f64, f64), cfg: &CycleConfig, ramped: usize) -> String {
    let ramps = if ramped > 0 {
        format!(
            "; {ramped} micro-trip(s) cut by the start or end of their recording begun or ended on a {:.1} m/s² ramp",
            crate::core::analysis::cycle_schedule::TRUNCATED_RAMP_MPS2
        )
    } else {
        String::new()
    };
    format!(
        "steepest step: +{up:.2} / -{down:.2} m/s² (limits +{:.1} / -{:.1}){ramps}",
        cfg.max_accel_mps2, cfg.max_decel_mps2,
    )
}

/// A cycle's SAFD as `cycle stats` prints it: percent of time per speed bin (rows) and
/// acceleration bin (columns).
pub fn safd_table(safd: &[f64]) -> String {
    let mut out = String::new();
    say!(
        out,
        "  SAFD (% of time), speed bins × acceleration bins (m/s²):"
    );
    let a_edges = cycle_build::SAFD_ACCEL_EDGES_MPS2;
    let mut head = format!("  {:>10}", "km/h");
    for i in 0..=a_edges.len() {
        head.push_str(&format!(
            " {:>12}",
            crate::offline::format::bin_label(&a_edges, i)
        ));
    }
    say!(out, "{head}");
    let v_edges = cycle_build::SAFD_SPEED_EDGES_KMH;
    for s in 0..=v_edges.len() {
        let mut line = format!("  {:>10}", crate::offline::format::bin_label(&v_edges, s));
        for c in 0..=a_edges.len() {
            line.push_str(&format!(
                " {:>12.2}",
                100.0 * safd[s * (a_edges.len() + 1) + c]
            ));
        }
        say!(out, "{line}");
    }
    out
}

/// The line `cycle build` starts its printout with: how many micro-trips of how many, from
/// how many sessions, the cycle's length against the target, and the search.
pub fn headline(b: &Built, offered: usize, sessions: usize, target_s: f64) -> String {
    format!(
        "cycle: {} of {} micro-trips from {} session(s), {:.1} min, {:.2} km (target {:.1} min; seed {}, {} candidates, criterion {:.4} from {:.4})",
        b.chosen.len(),
        offered,
        sessions,
        b.cycle.duration_s / 60.0,
        b.cycle.distance_km,
        target_s / 60.0,
        b.seed,
        b.candidates,
        b.score,
        b.first_score
    )
}
