//! `roadlog report FILE.mcap... --out DIR`: the study's figures and tables from recordings
//! (the `report` room writes them; this reads the arguments, runs the analysis with a
//! progress bar and prints what was written).

use super::SetupArgs;
use crate::offline::progress::progress_bar;
use crate::offline::session::{Collect, analyze_files_with, warn_skipped};
use crate::report::{BuiltCycle, write_report};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// Recorded MCAP files (one or more sessions, any order).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    #[command(flatten)]
    pub setup: SetupArgs,
    /// Folder for index.html, the figures and the CSV files (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// A built cycle to show beside the recordings' drive cycle: `cycle build`'s cycle.csv
    /// (its cycle.json beside it names the micro-trips) or any `time_s,speed_kmh` CSV.
    #[arg(long)]
    pub cycle: Option<PathBuf>,
}

pub fn run(mut a: ReportArgs) -> anyhow::Result<u8> {
    a.files = crate::offline::recordings::expand_folders(&a.files)?;
    for f in &a.files {
        if let Some(why) = crate::storage::regular::not_regular(f) {
            anyhow::bail!("{why}");
        }
    }
    let (setup, setup_source) = a.setup.resolve(&a.files)?;
    let pb = progress_bar(&a.files);
    let on_progress = |b: u64| pb.set_position(b);
    let analysis = analyze_files_with(
        &a.files,
        setup,
        &Collect {
            traces: true,
            progress: Some(&on_progress),
            opener: Default::default(),
        },
    )?;
    pb.finish_and_clear();
    let built = a.cycle.as_deref().map(BuiltCycle::load).transpose()?;
    let w = write_report(&analysis, built.as_ref(), &setup_source, &a.out)?;
    println!(
        "report: {} ({} figures as SVG and PNG, {} tables and {} series as CSV, report.json)",
        w.index.display(),
        w.figures,
        w.tables,
        w.series
    );
    warn_skipped(&analysis.unfinished, "the report covers what could be read");
    if let Some(k) = analysis.check.as_ref().filter(|k| k.differing > 0) {
        eprintln!(
            "roadlog: warning: {} recomputed analysis messages differ from the recorded ones ({})",
            k.differing,
            k.first_difference.as_deref().unwrap_or("")
        );
    }
    Ok(if analysis.unfinished.is_empty() {
        0
    } else {
        crate::commands::EXIT_LOSSY
    })
}
