//! `roadlog export FILE.mcap... --format vbo|candump|cycle-csv|fastsim-csv --out F`: the recorded GNSS
//! fixes as a Racelogic `.vbo` file that VBOX tools open, the CAN frames as a candump log that
//! can-utils' `canplayer` replays, or the drive cycle as a 1 Hz speed–time CSV (ours, or
//! FASTSim's).

use crate::core::event::Payload;
use crate::sources::candump;
use crate::sources::replay::Replay;
use anyhow::{Context, bail};
use std::path::PathBuf;

/// The suffix candump logs are known by (python-can's `LogReader`, can-utils' examples).
const CANDUMP_SUFFIX: &str = "log";

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ExportFormat {
    /// Racelogic .vbo (GNSS fixes).
    Vbo,
    /// candump -L log (CAN frames), replayable by can-utils' canplayer and read by
    /// python-can's `LogReader`, which knows the format by the `.log` suffix: an `--out`
    /// without one gets `.log`.
    Candump,
    /// The drive cycle as a 1 Hz speed–time CSV for a dyno schedule: the smoothed speed of
    /// the drive-cycle micro-trips (coast-down runs left out), time counted from 0.
    CycleCsv,
    /// The same drive cycle as NREL FASTSim 3 loads it (`fastsim.Cycle.from_file`):
    /// `time_seconds,speed_meters_per_second`.
    FastsimCsv,
}

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// Recorded MCAP files or folders of them (`.vbo`: one recording's files, any order).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// What to write.
    #[arg(long, value_enum)]
    pub format: ExportFormat,
    /// The file to write (`--format candump`: `.log` is added when it has no suffix).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(mut a: ExportArgs) -> anyhow::Result<u8> {
    a.files = crate::offline::recordings::expand_folders(&a.files)?;
    if let ExportFormat::CycleCsv | ExportFormat::FastsimCsv = a.format {
        let (text, n, lossy) = match a.format {
            ExportFormat::FastsimCsv => crate::offline::trace::fastsim_csv(&a.files)?,
            _ => crate::offline::trace::cycle_csv(&a.files)?,
        };
        std::fs::write(&a.out, text)
            .with_context(|| format!("{}: cannot write", a.out.display()))?;
        println!("wrote a {n} s drive cycle (1 Hz) to {}", a.out.display());
        return Ok(if lossy { super::EXIT_LOSSY } else { 0 });
    }
    // A .vbo file or a candump log is one recording: its files in recording order.
    let grouped = crate::offline::recordings::group(&a.files)?;
    if let [one] = &grouped.recordings[..] {
        a.files = one.files.clone();
    } else {
        anyhow::bail!(
            "the files are {} recordings ({}); a .vbo file or a candump log holds one: export each recording's files on their own",
            grouped.recordings.len(),
            grouped
                .recordings
                .iter()
                .map(|r| r.id.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    for n in &grouped.notes {
        eprintln!("roadlog: warning: {n}");
    }
    let mut replay = Replay::open(&a.files)?;
    let mut vbo = crate::offline::vbo_export::VboCollector::default();
    let mut lines = String::new();
    let (mut frames, mut unexpressible) = (0u64, 0u64);
    let mut first = None;
    let want_vbo = matches!(a.format, ExportFormat::Vbo);
    let pb = crate::offline::progress::labelled_progress_bar(&a.files, "exporting");
    let mut seen = 0u64;
    while let Some(r) = replay.next() {
        seen += 1;
        if seen.is_multiple_of(4096) {
            pb.set_position(replay.bytes_read());
        }
        match r
            .envelope()
            .map(|e| (e.log_time_ns, e.source_time_ns, e.payload))
        {
            Some((t, _, Payload::Gnss(f))) if want_vbo => {
                first.get_or_insert(t);
                vbo.fix(*f);
            }
            Some((_, _, Payload::CanSignals(s))) if want_vbo => vbo.signals(&s),
            Some((t, src, Payload::CanFrame(f))) if !want_vbo => {
                match candump::format_line(src.unwrap_or(t), &f) {
                    Some(l) => {
                        lines.push_str(&l);
                        lines.push('\n');
                        frames += 1;
                    }
                    None => unexpressible += 1,
                }
            }
            _ => {}
        }
    }
    pb.finish_and_clear();
    crate::offline::session::warn_skipped(&replay.report.unfinished, "exported what could be read");
    let code = if replay.report.lossy() {
        super::EXIT_LOSSY
    } else {
        0
    };
    match a.format {
        ExportFormat::Candump => write_candump(&lines, frames, unexpressible, &mut a.out)?,
        ExportFormat::CycleCsv | ExportFormat::FastsimCsv => unreachable!("handled above"),
        ExportFormat::Vbo => write_vbo(vbo, first.unwrap_or(0), &a)?,
    }
    Ok(code)
}

/// Write the candump lines to `out` (`.log` added when it has no suffix, as python-can reads
/// a candump log only by that suffix).
fn write_candump(
    lines: &str,
    frames: u64,
    unexpressible: u64,
    out: &mut std::path::PathBuf,
) -> anyhow::Result<()> {
    if frames == 0 {
        bail!("no CAN frames (/can/raw) in the input");
    }
    match out.extension().and_then(|e| e.to_str()) {
        None => {
            out.set_extension(CANDUMP_SUFFIX);
        }
        Some(CANDUMP_SUFFIX) => {}
        Some(other) => eprintln!(
            "roadlog: warning: {}: python-can's LogReader reads a candump log only by the .{CANDUMP_SUFFIX} suffix (not .{other}); rename it for python-can",
            out.display()
        ),
    }
    std::fs::write(&*out, lines).with_context(|| format!("{}: cannot write", out.display()))?;
    println!("wrote {frames} CAN frames to {}", out.display());
    if unexpressible > 0 {
        eprintln!("roadlog: warning: {unexpressible} frames could not be written as candump");
    }
    Ok(())
}

/// Write the gathered fixes and signals as a `.vbo` file, with the channels and units the
/// first file's metadata names.
fn write_vbo(
    vbo: crate::offline::vbo_export::VboCollector,
    created_ns: u64,
    a: &ExportArgs,
) -> anyhow::Result<()> {
    let n = vbo.fixes.len();
    if n == 0 {
        bail!("no GNSS fixes (/gnss/fields) in the input");
    }
    let meta = crate::storage::read::read_metadata(&a.files[0]).unwrap_or_default();
    let (text, warnings) = vbo.write(created_ns, &meta);
    for w in warnings {
        eprintln!("roadlog: warning: {}: {w}", a.files[0].display());
    }
    std::fs::write(&a.out, text).with_context(|| format!("{}: cannot write", a.out.display()))?;
    println!("wrote {n} fixes to {}", a.out.display());
    Ok(())
}
