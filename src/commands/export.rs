//! `roadlog export FILE.mcap... --format vbo|candump --out F`: the recorded GNSS fixes as a
//! Racelogic `.vbo` file that VBOX tools open, or the CAN frames as a candump log that
//! can-utils' `canplayer` replays.

use crate::core::decode::{candump, vbo};
use crate::core::event::Payload;
use crate::sources::replay::Replay;
use anyhow::{Context, bail};
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ExportFormat {
    /// Racelogic .vbo (GNSS fixes).
    Vbo,
    /// candump -L log (CAN frames), replayable by can-utils' canplayer.
    Candump,
}

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    #[arg(long, value_enum)]
    pub format: ExportFormat,
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(a: ExportArgs) -> anyhow::Result<u8> {
    let mut replay = Replay::open(&a.files)?;
    let mut fixes = vec![];
    let mut lines = String::new();
    let (mut frames, mut unexpressible) = (0u64, 0u64);
    let mut first = None;
    for r in replay.by_ref() {
        match r
            .envelope()
            .map(|e| (e.log_time_ns, e.source_time_ns, e.payload))
        {
            Some((t, _, Payload::Gnss(f))) => {
                first.get_or_insert(t);
                fixes.push(f);
            }
            Some((t, src, Payload::CanFrame(f))) => {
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
    for (f, why) in &replay.report.unfinished {
        eprintln!(
            "roadlog: warning: {}: {why}; exported what could be read",
            f.display()
        );
    }
    match a.format {
        ExportFormat::Candump => {
            if frames == 0 {
                bail!("no CAN frames (/can/raw) in the input");
            }
            std::fs::write(&a.out, lines)
                .with_context(|| format!("{}: cannot write", a.out.display()))?;
            println!("wrote {frames} CAN frames to {}", a.out.display());
            if unexpressible > 0 {
                eprintln!(
                    "roadlog: warning: {unexpressible} frames could not be written as candump"
                );
            }
            return Ok(0);
        }
        ExportFormat::Vbo => {
            if fixes.is_empty() {
                bail!("no GNSS fixes (/gnss/fields) in the input");
            }
            let text = vbo::write(&fixes, first.unwrap_or(0));
            std::fs::write(&a.out, text)
                .with_context(|| format!("{}: cannot write", a.out.display()))?;
        }
    }
    println!("wrote {} fixes to {}", fixes.len(), a.out.display());
    Ok(0)
}
