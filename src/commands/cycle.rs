//! `roadlog cycle build FILES.mcap... --out DIR` and `roadlog cycle stats FILE`: a
//! representative drive cycle from many recordings (see `core::analysis::cycle_build`), and
//! the statistics of any cycle.
//!
//! Files (or folders of them) are grouped into recordings by their identity
//! (`offline::recordings`), each recording is analysed as `analyze` does (so micro-trips
//! that cross a file boundary stay whole), and the drive-cycle micro-trips
//! (coast-down manoeuvres left out) are offered to the search with their 1 Hz speed.

use super::SetupArgs;
use crate::config::Config;
use crate::core::analysis::cycle_build::{self, Built, CycleConfig, Sums, Trip};
use crate::core::decode::cycle_csv;
use crate::core::event::{Envelope, Payload};
use crate::offline::cycle_stats::{MICROTRIP_COLUMNS, comparison, stat_rows};
use crate::offline::format::write;
use crate::offline::session::{Collect, analyze_files_with, warn_skipped};
use crate::offline::tables::{Table, csv_field};
use crate::offline::trace::{cycle_speeds, trips_of};
use anyhow::{Context, bail};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct CycleArgs {
    #[command(subcommand)]
    pub cmd: CycleCmd,
}

#[derive(Debug, clap::Subcommand)]
pub enum CycleCmd {
    /// Build a representative cycle from recordings' micro-trips: DIR/cycle.csv (1 Hz),
    /// DIR/cycle.mcap, DIR/microtrips.csv (the chosen ones), DIR/all-microtrips.csv (every
    /// one, with statistics and class), DIR/stats.csv, DIR/classes.csv, DIR/cycle.json.
    #[command(after_help = REFERENCE)]
    Build(Box<BuildArgs>),
    /// The statistics of a cycle: a `time_s,speed_kmh` CSV or a recording (its drive cycle).
    #[command(after_help = REFERENCE)]
    Stats(StatsArgs),
}

/// Where `cycle build` and `cycle stats` are told about.
const REFERENCE: &str =
    "Reference: docs/commands.md#cycle (in the source tree and on the project page)";

#[derive(Debug, clap::Args)]
pub struct BuildArgs {
    /// Recorded MCAP files or folders of them (any number of recordings and vehicles), or
    /// one lake (a folder with `derived/`
    /// or `s3://BUCKET/PREFIX`, with or without `/derived`): its `microtrips` and
    /// `trace_1hz` tables.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// A lake's vehicles and days to take.
    #[command(flatten)]
    pub lake: crate::lake::read::LakeFilterArgs,
    #[command(flatten)]
    pub s3: crate::lake::store::S3Args,
    /// Folder for the cycle and its tables (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Target length of the cycle (the study's is 79 minutes).
    #[arg(long, default_value = "79m", value_parser = super::parse_duration_s)]
    pub duration: f64,
    /// Seed of the search: the same files and seed give the same cycle.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Random candidate cycles to draw (default: [cycle] candidates, 20 000).
    #[arg(long)]
    pub candidates: Option<usize>,
    #[command(flatten)]
    pub setup: SetupArgs,
}

#[derive(Debug, clap::Args)]
pub struct StatsArgs {
    /// A cycle CSV (`time_s,speed_kmh`) or an MCAP recording.
    pub file: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

fn print_side_by_side(b: &Built, cfg: &CycleConfig) {
    println!(
        "{:<20} {:>12} {:>12} {:>9}",
        "", "cycle", "data set", "diff"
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
        println!("{k:<20} {:>12} {:>12} {d:>9}", f(x), f(y));
    }
    println!(
        "{:<20} {:>12.1} {:>12.1} {:>+8.1} %",
        "duration vs target",
        b.cycle.duration_s,
        b.target_s,
        100.0 * (b.cycle.duration_s - b.target_s) / b.target_s
    );
    println!(
        "{:<20} {:>12.4} {:>12} {:>9}",
        "SAFD distance",
        cycle_build::safd_distance(&b.cycle.safd, &b.data.safd),
        "0",
        ""
    );
    for (i, c) in cfg.classes.iter().enumerate() {
        println!(
            "class {:<14} {:>11.1}% {:>11.1}%",
            c.name,
            100.0 * b.class_share_cycle[i],
            100.0 * b.class_share_data[i]
        );
    }
}

/// The one lake among the inputs, if they are one.
fn lake_input(files: &[PathBuf]) -> Option<String> {
    let [f] = files else { return None };
    let s = f.to_string_lossy().into_owned();
    let root = PathBuf::from(crate::lake::store::lake_root(&s));
    (crate::lake::store::is_url(&s) || root.join("derived").is_dir()).then_some(s)
}

/// The micro-trips a lake offers, and from how many recordings.
fn lake_trips(
    a: &BuildArgs,
    lake: &str,
    cfg: &CycleConfig,
) -> anyhow::Result<(Vec<Trip>, usize, Vec<String>)> {
    let place = crate::lake::store::open(&crate::lake::store::lake_root(lake), &a.s3, false)?;
    let f = a.lake.filter()?;
    let rt = crate::lake::read::runtime()?;
    rt.block_on(async {
        let got = crate::lake::trips::lake_trips(&place, &f, &cfg.limits()).await?;
        let filtered = !f.vehicles.is_empty() || f.from.is_some() || f.to.is_some();
        if got.0.is_empty() && filtered {
            let why = crate::lake::read::nothing_found(&place, "microtrips", &f).await;
            bail!("{lake}: {why}");
        }
        Ok(got)
    })
}

/// The recordings `cycle build` was given (not a lake): folders expanded, each a regular
/// file, and no lake filter.
fn recording_files(a: &BuildArgs) -> anyhow::Result<Vec<PathBuf>> {
    let files = crate::offline::recordings::expand_folders(&a.files)?;
    anyhow::ensure!(
        a.lake.vehicles.is_empty() && a.lake.from.is_none() && a.lake.to.is_none(),
        "--vehicles, --from and --to choose from a lake; give one lake (a folder with derived/ or s3://…) instead of files"
    );
    for f in &files {
        if let Some(why) = crate::storage::regular::not_regular(f) {
            bail!("{why}");
        }
    }
    Ok(files)
}

fn build(mut a: BuildArgs) -> anyhow::Result<u8> {
    let lake = lake_input(&a.files);
    if lake.is_none() {
        a.files = recording_files(&a)?;
    }
    let mut cfg = match &a.setup.config {
        Some(c) => Config::load(c)?.cycle,
        None => CycleConfig::default(),
    };
    if let Some(n) = a.candidates {
        anyhow::ensure!(n > 0, "--candidates: use at least 1");
        cfg.candidates = n;
    }
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("{}: cannot create the output folder", a.out.display()))?;
    let (trips, lossy, sessions_read) = match &lake {
        Some(l) => {
            let (t, n, skipped) = lake_trips(&a, l, &cfg)?;
            for s in &skipped {
                eprintln!("roadlog: warning: {s}");
            }
            (t, !skipped.is_empty(), n)
        }
        None => {
            let grouped = crate::offline::recordings::group(&a.files)?;
            for n in &grouped.notes {
                eprintln!("roadlog: warning: {n}");
            }
            let groups: Vec<Vec<PathBuf>> =
                grouped.recordings.into_iter().map(|r| r.files).collect();
            let (t, lossy) = offered_trips(&a, &groups, &cfg)?;
            (t, lossy, groups.len())
        }
    };
    let trips = in_one_order(trips);
    let Some(mut b) = cycle_build::build(&trips, &cfg, a.duration, a.seed) else {
        bail!("no drive-cycle micro-trip in the input (a GNSS speed with stops is needed)");
    };
    // The statistics of what is written (the CSV's 0.01 km/h), not of the search's trace.
    let written = write_cycle(&a, &trips, &b)?;
    b.cycle = cycle_build::Sums::of(&written).stats();
    let ramped = b.chosen.iter().filter(|&&i| trips[i].ramped).count();
    let (up, down) = crate::core::analysis::cycle_schedule::steepest(&written);
    let chosen = chosen_rows(&trips, &b, &cfg);
    let offered = offered_rows(&trips, &b, &cfg)?;
    write_tables(&a.out, &chosen, &offered, &b, &cfg)?;
    let doc = json!({
        "seed": b.seed,
        "target_s": b.target_s,
        "sessions": sessions_read,
        "offered_microtrips": trips.len(),
        "candidates": b.candidates,
        "improvements_kept": b.improvements_kept,
        "score": b.score,
        "first_candidate_score": b.first_score,
        "classes": cfg.classes,
        "weights": cfg.weights,
        "class_share_cycle": b.class_share_cycle,
        "class_share_data_set": b.class_share_data,
        "cycle": b.cycle,
        "data_set": b.data,
        "max_accel_mps2": up,
        "max_decel_mps2": down,
        "limits_mps2": cfg.limits(),
        "ramped_microtrips": ramped,
        "microtrips": chosen,
        "offered": offered,
    });
    write(
        &a.out.join("cycle.json"),
        serde_json::to_string_pretty(&doc)?,
    )?;
    println!(
        "cycle: {} of {} micro-trips from {} session(s), {:.1} min, {:.2} km (target {:.1} min; seed {}, {} candidates, criterion {:.4} from {:.4})",
        b.chosen.len(),
        trips.len(),
        sessions_read,
        b.cycle.duration_s / 60.0,
        b.cycle.distance_km,
        a.duration / 60.0,
        b.seed,
        b.candidates,
        b.score,
        b.first_score
    );
    print_side_by_side(&b, &cfg);
    print_steepest((up, down), &cfg, ramped);
    println!(
        "wrote {}: cycle.csv, cycle.mcap, microtrips.csv, all-microtrips.csv, stats.csv, classes.csv, cycle.json",
        a.out.display()
    );
    Ok(if lossy { super::EXIT_LOSSY } else { 0 })
}

/// The written cycle's steepest steps against the limits, and the ramped micro-trips.
fn print_steepest((up, down): (f64, f64), cfg: &CycleConfig, ramped: usize) {
    let ramps = if ramped > 0 {
        format!(
            "; {ramped} micro-trip(s) cut by the start or end of their recording begun or ended on a {:.1} m/s² ramp",
            crate::core::analysis::cycle_schedule::TRUNCATED_RAMP_MPS2
        )
    } else {
        String::new()
    };
    println!(
        "steepest step: +{up:.2} / -{down:.2} m/s² (limits +{:.1} / -{:.1}){ramps}",
        cfg.max_accel_mps2, cfg.max_decel_mps2,
    );
}

/// Every session analysed (with a progress bar): the drive-cycle micro-trips it offers to
/// the search, and whether something could not be read.
fn offered_trips(
    a: &BuildArgs,
    groups: &[Vec<PathBuf>],
    cfg: &CycleConfig,
) -> anyhow::Result<(Vec<Trip>, bool)> {
    let pb = crate::offline::progress::progress_bar(&a.files);
    let mut done = 0u64;
    let mut lossy = false;
    let mut trips = vec![];
    for g in groups {
        let (setup, _) = a.setup.resolve(g)?;
        let on_progress = |b: u64| pb.set_position(done + b);
        let an = analyze_files_with(
            g,
            setup,
            &Collect {
                traces: false,
                progress: Some(&on_progress),
            },
        )?;
        done += an.files.iter().map(|f| f.bytes).sum::<u64>();
        warn_skipped(
            &an.unfinished,
            "the micro-trips of what could be read are used",
        );
        lossy |= !an.unfinished.is_empty();
        trips.extend(trips_of(&an, &cfg.limits()));
    }
    pb.finish_and_clear();
    Ok((trips, lossy))
}

/// The trips in one order, whatever they came from (files in any order, a lake's parts named
/// by recording id): by when they started, then where, so that a seed's search is the same.
fn in_one_order(mut trips: Vec<Trip>) -> Vec<Trip> {
    trips.sort_by(|x, y| {
        let t = |t: &Trip| t.start_utc_s.unwrap_or(f64::INFINITY);
        t(x).total_cmp(&t(y))
            .then_with(|| x.source.cmp(&y.source))
            .then_with(|| x.start_s.total_cmp(&y.start_s))
    });
    trips
}

/// cycle.csv, and cycle.mcap driving the CSV's (rounded) speeds as `import cycle.csv` would.
/// Write `cycle.csv` and `cycle.mcap`; the speeds written (m/s, as the CSV reads back).
fn write_cycle(a: &BuildArgs, trips: &[Trip], b: &Built) -> anyhow::Result<Vec<f64>> {
    let speeds = cycle_build::assemble(trips, &b.chosen);
    let mut csv = String::from("time_s,speed_kmh\n");
    for (i, v) in speeds.iter().enumerate() {
        csv.push_str(&format!("{i},{:.2}\n", v * 3.6));
    }
    write(&a.out.join("cycle.csv"), &csv)?;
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
    let mcap_path = a.out.join("cycle.mcap");
    if mcap_path.exists() {
        std::fs::remove_file(&mcap_path)
            .with_context(|| format!("{}: cannot replace", mcap_path.display()))?;
    }
    crate::offline::write::write_mcap(&mcap_path, &envs, "cycle build", &a.files)?;
    Ok(written)
}

/// The chosen micro-trips in cycle order (Table 1's columns).
fn chosen_rows(trips: &[Trip], b: &Built, cfg: &CycleConfig) -> Vec<Value> {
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
fn offered_rows(trips: &[Trip], b: &Built, cfg: &CycleConfig) -> anyhow::Result<Vec<Value>> {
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
fn write_tables(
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

fn stats(a: StatsArgs) -> anyhow::Result<u8> {
    let (speeds, lossy) = cycle_speeds(&a.file)?;
    let code = if lossy { super::EXIT_LOSSY } else { 0 };
    let st = Sums::of(&speeds).stats();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&st)?);
        return Ok(code);
    }
    println!("cycle {}", a.file.display());
    for (k, v) in stat_rows(&st) {
        println!("  {k:<18} {}", v.map_or("-".into(), |v| format!("{v:.4}")));
    }
    println!("  SAFD (% of time), speed bins × acceleration bins (m/s²):");
    let a_edges = cycle_build::SAFD_ACCEL_EDGES_MPS2;
    let mut head = format!("  {:>10}", "km/h");
    for i in 0..=a_edges.len() {
        head.push_str(&format!(
            " {:>12}",
            crate::offline::format::bin_label(&a_edges, i)
        ));
    }
    println!("{head}");
    let v_edges = cycle_build::SAFD_SPEED_EDGES_KMH;
    for s in 0..=v_edges.len() {
        let mut line = format!("  {:>10}", crate::offline::format::bin_label(&v_edges, s));
        for c in 0..=a_edges.len() {
            line.push_str(&format!(
                " {:>12.2}",
                100.0 * st.safd[s * (a_edges.len() + 1) + c]
            ));
        }
        println!("{line}");
    }
    Ok(code)
}

pub fn run(a: CycleArgs) -> anyhow::Result<u8> {
    match a.cmd {
        CycleCmd::Build(b) => build(*b),
        CycleCmd::Stats(s) => stats(s),
    }
}
