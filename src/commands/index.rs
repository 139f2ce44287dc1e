//! `roadlog index RECORDINGS... --out DIR|s3://BUCKET/PREFIX`: the lake's derived tables of
//! existing recordings (local files or folders, or `s3://…/raw/…` objects), every core at
//! work: `lake::indexing` reads each input's identity and indexes one recording per worker;
//! this groups the inputs into recordings (`offline::recordings`) and prints what was
//! written.

use crate::lake::index::Indexed;
use crate::lake::index::sweep_staging;
use crate::lake::indexing::{Input, Known, index_known, inputs, know, on_workers};
use crate::lake::store::{S3Args, open};
use std::path::Path;

#[derive(Debug, clap::Args)]
pub struct IndexArgs {
    /// MCAP files, folders of them, or `s3://BUCKET/PREFIX` (every `.mcap` object under it).
    #[arg(required = true)]
    pub inputs: Vec<String>,
    /// The lake: a folder or `s3://BUCKET/PREFIX` (parts go under `derived/`).
    #[arg(long)]
    pub out: String,
    /// The vehicle's name in the partitions (default: the raw key's `vehicle=`, the recorded
    /// config's `vehicle_id`, else the recording's host name).
    #[arg(long)]
    pub vehicle: Option<String>,
    /// Recordings analysed at once (default: every core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Print one JSON array of what was written.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub s3: S3Args,
}

pub fn run(a: IndexArgs) -> anyhow::Result<u8> {
    let rt = crate::lake::read::runtime()?;
    let lake = open(&a.out, &a.s3, true)?;
    if let Some(dir) = &lake.local {
        let n = sweep_staging(dir);
        if n > 0 {
            eprintln!("roadlog: removed {n} staging file(s) an interrupted index left");
        }
    }
    let todo = rt.block_on(inputs(&a.inputs, &a.s3))?;
    anyhow::ensure!(!todo.is_empty(), "no .mcap recording in the inputs");
    let cycle = crate::core::analysis::cycle_build::CycleConfig::default();
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
    let (mut done, mut failed, mut lossy) = (vec![], 0, false);
    let opener = if todo.iter().any(|i| matches!(i, Input::Object(..))) {
        crate::lake::ranged::opener(&a.s3)?
    } else {
        crate::storage::read::Opener::local()
    };
    // What recording each input belongs to, then the recordings among them.
    let mut known = vec![];
    for r in on_workers(&todo, jobs, |i| know(i, &opener)) {
        match r {
            Ok(k) => known.push(k),
            Err(e) => {
                failed += 1;
                eprintln!("roadlog: error: {e:#}");
            }
        }
    }
    let grouped =
        crate::offline::recordings::group_keys(known.iter().map(|k| k.key.clone()).collect());
    for n in &grouped.notes {
        eprintln!("roadlog: warning: {n}");
    }
    let by_path: std::collections::HashMap<&Path, &Known> =
        known.iter().map(|k| (k.key.0.path.as_path(), k)).collect();
    let recordings: Vec<Vec<&Known>> = grouped
        .recordings
        .iter()
        .map(|r| {
            r.files
                .iter()
                .filter_map(|f| by_path.get(f.as_path()).copied())
                .collect()
        })
        .collect();
    let total = recordings.iter().flatten().map(|k| k.input.size()).sum();
    let pb = crate::offline::progress::bytes_bar(Some(total), "indexing");
    let results = on_workers(&recordings, jobs, |files| {
        index_known(
            rt.handle(),
            &lake,
            files,
            a.vehicle.as_deref(),
            &cycle,
            &opener,
            &pb,
        )
    });
    pb.finish_and_clear();
    for r in results {
        match r {
            Ok(d) => {
                lossy |= !d.problems.is_empty();
                for p in &d.problems {
                    eprintln!(
                        "roadlog: warning: {}: {p}; indexed what could be read",
                        d.recording_id
                    );
                }
                done.push(d);
            }
            Err(e) => {
                failed += 1;
                eprintln!("roadlog: error: {e:#}");
            }
        }
    }
    print_done(&done, &lake.shown, a.json)?;
    Ok(if failed > 0 {
        1
    } else if lossy {
        super::EXIT_LOSSY
    } else {
        0
    })
}

/// What was written: one JSON array, or a line per recording and a count.
fn print_done(done: &[Indexed], lake: &str, json: bool) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(done)?);
    } else {
        for d in done {
            let rows: Vec<String> = d.rows.iter().map(|(t, n)| format!("{t} {n}")).collect();
            println!(
                "indexed {} ({}; vehicle={}, date={}): {}; {} bytes",
                d.recording_id,
                d.files.join(" "),
                d.vehicle,
                d.date,
                rows.join(", "),
                d.bytes
            );
        }
        println!("{} recording(s) into {}", done.len(), lake);
    }
    Ok(())
}
