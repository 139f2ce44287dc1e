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
use crate::core::analysis::cycle_build::{self, CycleConfig, Sums, Trip};
use crate::offline::cycle_output::{
    chosen_rows, headline, in_one_order, offered_rows, safd_table, side_by_side, steepest_line,
    write_cycle, write_tables,
};
use crate::offline::cycle_stats::stat_rows;
use crate::offline::format::write;
use crate::offline::session::{Collect, analyze_files_with, warn_skipped};
use crate::offline::trace::{cycle_speeds, trips_of};
use anyhow::{Context, bail};
use serde_json::json;
use std::path::PathBuf;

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
    #[cfg(feature = "lake")]
    #[command(flatten)]
    pub lake: crate::lake::read::LakeFilterArgs,
    #[cfg(feature = "lake")]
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

/// The recordings `cycle build` was given (not a lake): folders expanded, each a regular
/// file, and no lake filter.
fn recording_files(a: &BuildArgs) -> anyhow::Result<Vec<PathBuf>> {
    let files = crate::offline::recordings::expand_folders(&a.files)?;
    #[cfg(feature = "lake")]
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
    super::remote_needs_lake(&a.files)?;
    #[cfg(feature = "lake")]
    let lake = crate::lake::store::lake_input(&a.files);
    #[cfg(not(feature = "lake"))]
    let lake: Option<String> = None;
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
        #[cfg(feature = "lake")]
        Some(l) => {
            let (t, n, skipped) =
                crate::lake::trips::offered_by(l, &a.s3, &a.lake.filter()?, &cfg.limits())?;
            for s in &skipped {
                eprintln!("roadlog: warning: {s}");
            }
            (t, !skipped.is_empty(), n)
        }
        _ => {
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
    let written = write_cycle(&a.out, &a.files, &trips, &b)?;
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
    println!("{}", headline(&b, trips.len(), sessions_read, a.duration));
    print!("{}", side_by_side(&b, &cfg));
    println!("{}", steepest_line((up, down), &cfg, ramped));
    println!(
        "wrote {}: cycle.csv, cycle.mcap, microtrips.csv, all-microtrips.csv, stats.csv, classes.csv, cycle.json",
        a.out.display()
    );
    Ok(if lossy { super::EXIT_LOSSY } else { 0 })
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
                opener: Default::default(),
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
    print!("{}", safd_table(&st.safd));
    Ok(code)
}

pub fn run(a: CycleArgs) -> anyhow::Result<u8> {
    match a.cmd {
        CycleCmd::Build(b) => build(*b),
        CycleCmd::Stats(s) => stats(s),
    }
}
