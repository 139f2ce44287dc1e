//! `roadlog inspect FILE`: one MCAP file's channels, schemas, message counts, time range,
//! gaps and state (`offline::inspect` reads them), as text or JSON.

use crate::offline::inspect::{fmt_time, inspect};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct InspectArgs {
    /// The MCAP file (a finished `.mcap`, or an unfinished `.mcap.active`).
    pub file: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: InspectArgs) -> anyhow::Result<u8> {
    let info = inspect(&a.file)?;
    let code = if info.damaged.is_empty() {
        0
    } else {
        super::EXIT_LOSSY
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&info)?);
        return Ok(code);
    }
    println!("file:     {}", info.file);
    if let Some(r) = &info.recording {
        let split = if r.split > 0 {
            format!(" split {}", r.split)
        } else {
            String::new()
        };
        let how = match (&r.refused, r.from_content) {
            (Some(why), _) => format!(" (derived from the content: {why})"),
            (None, true) => " (derived from the content: the file records no id)".to_string(),
            (None, false) => match (&r.session, &r.host) {
                // As recorded, escaped: a file's text never moves the terminal's cursor.
                (Some(s), Some(h)) => {
                    format!(" (session {} on {})", s.escape_debug(), h.escape_debug())
                }
                _ => String::new(),
            },
        };
        println!("recording: {}{split}{how}", r.id);
    }
    println!(
        "status:   {}",
        if info.finished {
            "finished (footer present)".to_string()
        } else {
            format!(
                "{}: {}; `roadlog recover {}` writes a valid file of what is intact",
                if info.damaged.is_empty() {
                    "UNFINISHED"
                } else {
                    "DAMAGED"
                },
                info.problem.as_deref().unwrap_or(""),
                info.file
            )
        }
    );
    if let (Some(s), Some(e)) = (info.start_ns, info.end_ns) {
        println!(
            "time:     {} .. {} ({:.1} s)",
            fmt_time(s),
            fmt_time(e),
            (e - s) as f64 / 1e9
        );
    }
    println!("messages: {}", info.messages);
    println!(
        "{:<22} {:<40} {:>9} {:>9} {:>6} {:>10}",
        "topic", "schema", "messages", "period_s", "gaps", "longest_s"
    );
    for c in &info.channels {
        // Gaps only mean something on a channel that comes at a steady rate.
        let (gaps, longest) = if c.periodic {
            (c.gaps.to_string(), format!("{:.3}", c.longest_gap_s))
        } else {
            ("-".into(), "events".into())
        };
        println!(
            "{:<22} {:<40} {:>9} {:>9} {:>6} {:>10}",
            c.topic,
            format!("{} ({})", c.schema, c.schema_encoding),
            c.messages,
            c.nominal_period_s.map_or("-".into(), |p| format!("{p:.3}")),
            gaps,
            longest
        );
    }
    for d in &info.damaged {
        println!("damaged:  {d}");
    }
    Ok(code)
}
