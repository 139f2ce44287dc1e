//! The study's report as a library: from one analysis of recordings (the same as
//! `roadlog analyze`'s) to `DIR/index.html` (one page, figures inlined as SVG, nothing
//! fetched), each figure as SVG and PNG, the tables and series as CSV, and `report.json`
//! (what `analyze --json` prints). `roadlog report` only reads its arguments and prints.

pub mod content;
pub mod figures;
pub mod page;

pub use content::{BuiltCycle, Content, content, table_file};

use crate::offline::format::write;
use crate::offline::session::Analysis;
use anyhow::Context;
use std::path::{Path, PathBuf};

/// What [`write_report`] wrote.
pub struct Written {
    pub index: PathBuf,
    pub figures: usize,
    pub tables: usize,
    pub series: usize,
}

/// Writes the report of `analysis` (and of `built`, a cycle to show beside it) into `out`,
/// creating the folder. `setup_source` says where the vehicle's setup came from.
pub fn write_report(
    analysis: &Analysis,
    built: Option<&BuiltCycle>,
    setup_source: &str,
    out: &Path,
) -> anyhow::Result<Written> {
    figures::register_font()?;
    std::fs::create_dir_all(out)
        .with_context(|| format!("{}: cannot create the report folder", out.display()))?;
    let c = content(analysis, built)?;
    let figs = page::Figures::render(analysis, built, out)?;
    for t in &c.tables {
        write(&out.join(table_file(t.id)), t.csv())?;
    }
    for (name, text) in &c.series {
        write(&out.join(name), text)?;
    }
    write(
        &out.join("report.json"),
        serde_json::to_string_pretty(&c.json)?,
    )?;
    let html = page::html(analysis, &c, &figs, setup_source, built);
    let index = out.join("index.html");
    write(&index, html)?;
    Ok(Written {
        index,
        figures: figs.count(),
        tables: c.tables.len(),
        series: c.series.len(),
    })
}
