//! `roadlog lake compact LAKE --date D`: merge each day's per-recording parts into a few large
//! files per table (`lake::compact`); `roadlog lake spark-job`: print the same job as a
//! Spark SQL script, for a fleet whose lake a cluster compacts.

use crate::lake::store::{S3Args, lake_root, open};

#[derive(Debug, clap::Args)]
pub struct LakeArgs {
    #[command(subcommand)]
    pub cmd: LakeCmd,
}

#[derive(Debug, clap::Subcommand)]
pub enum LakeCmd {
    /// Merge the days' per-recording parts of every vehicle into a few large files per
    /// table (a new generation); the parts go once the files are read back and checked.
    #[command(
        after_help = "Reference: docs/commands.md#lake and docs/fleet-lake.md#compaction (in the source tree and on the project page)"
    )]
    Compact(CompactArgs),
    /// Print the same compaction as a PySpark script (`spark-submit compact.py LAKE DAY…`).
    #[command(
        after_help = "Reference: docs/commands.md#lake and docs/fleet-lake.md#compaction (in the source tree and on the project page)"
    )]
    SparkJob,
}

#[derive(Debug, clap::Args)]
pub struct CompactArgs {
    /// The lake: a folder or `s3://BUCKET/PREFIX`.
    pub lake: String,
    /// The UTC days to compact (`YYYY-MM-DD`, repeatable or comma-separated).
    #[arg(long = "date", required = true, value_delimiter = ',')]
    pub dates: Vec<String>,
    /// Where the compacted files are written before they are put (default: the system's
    /// temporary folder).
    #[arg(long)]
    pub work: Option<std::path::PathBuf>,
    /// Print one JSON array of what was done.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub s3: S3Args,
}

/// The Spark job, shipped in the binary.
pub const SPARK_JOB: &str = include_str!("../lake/spark/compact.py");

pub fn run(a: LakeArgs) -> anyhow::Result<u8> {
    match a.cmd {
        LakeCmd::Compact(c) => compact(c),
        LakeCmd::SparkJob => {
            print!("{SPARK_JOB}");
            Ok(0)
        }
    }
}

fn compact(a: CompactArgs) -> anyhow::Result<u8> {
    for d in &a.dates {
        anyhow::ensure!(
            crate::lake::part_check::day_segment(&format!("date={d}")).is_some(),
            "`{d}` is not a day; use YYYY-MM-DD"
        );
    }
    let lake = open(&lake_root(&a.lake), &a.s3, false)?;
    let work = match &a.work {
        Some(w) => w.clone(),
        None => std::env::temp_dir().join(format!("roadlog-compact-{}", std::process::id())),
    };
    std::fs::create_dir_all(&work)
        .map_err(|e| anyhow::anyhow!("{}: cannot create the work folder: {e}", work.display()))?;
    let rt = crate::lake::read::runtime()?;
    let mut out = vec![];
    let mut result = Ok(());
    for d in &a.dates {
        match rt.block_on(crate::lake::compact::compact_day(&lake, d, &work)) {
            Ok(c) => out.push(c),
            Err(e) => {
                result = Err(e.context(format!("{}: compacting {d}", a.lake)));
                break;
            }
        }
    }
    if a.work.is_none() {
        let _ = std::fs::remove_dir_all(&work);
    }
    result?;
    let skipped = out.iter().any(|c| !c.skipped_parts.is_empty());
    if a.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        for c in &out {
            match &c.generation {
                None => println!("{}: nothing to compact", c.date),
                Some(g) => {
                    let rows: usize = c.tables.iter().map(|t| t.1).sum();
                    let files: usize = c.tables.iter().map(|t| t.2).sum();
                    println!(
                        "{}: {} recordings, {rows} rows in {files} files (generation {g}); {} parts removed",
                        c.date, c.recordings, c.removed
                    );
                }
            }
            for s in &c.skipped_parts {
                eprintln!("roadlog: warning: {s}");
            }
        }
    }
    Ok(if skipped { 3 } else { 0 })
}
