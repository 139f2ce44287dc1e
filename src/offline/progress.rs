//! Progress on long work, on stderr: a bar over the bytes of the files being read (a
//! spinner with the bytes read when their size is not known here, as for `s3://` objects),
//! hidden when stderr is not a terminal — a pipe or a log gets none of it.

use super::session::{Analysis, Collect, analyze_files_with};
use crate::core::analysis::AnalysisSetup;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::path::PathBuf;

/// A progress bar over the bytes of `files` on stderr, hidden when stderr is not a terminal.
pub fn progress_bar(files: &[PathBuf]) -> ProgressBar {
    labelled_progress_bar(files, "reading")
}

/// [`progress_bar`] with another verb in front (`uploading`).
pub fn labelled_progress_bar(files: &[PathBuf], label: &str) -> ProgressBar {
    bytes_bar(total_bytes(files), label)
}

/// The bytes of `files`, or `None` when one's size is not known here (a remote object).
pub fn total_bytes(files: &[PathBuf]) -> Option<u64> {
    files
        .iter()
        .map(|f| f.metadata().ok().map(|m| m.len()))
        .sum()
}

/// A bar over `total` bytes labelled `label` (a spinner counting bytes when `None`), on
/// stderr when it is a terminal.
pub fn bytes_bar(total: Option<u64>, label: &str) -> ProgressBar {
    let target = ProgressDrawTarget::stderr();
    let (pb, template) = match total {
        Some(n) => (
            ProgressBar::with_draw_target(Some(n), target),
            format!("{label} {{bar:40}} {{bytes}}/{{total_bytes}} ({{eta}} left)"),
        ),
        None => (
            ProgressBar::with_draw_target(None, target),
            format!("{label} {{spinner}} {{bytes}} ({{elapsed}})"),
        ),
    };
    if let Ok(style) = ProgressStyle::with_template(&template) {
        pb.set_style(style);
    }
    pb
}

/// Analyse `files` as one session (`session::analyze_files`) with a bar over their bytes.
pub fn analyze_with_bar(
    files: &[PathBuf],
    setup: Option<AnalysisSetup>,
    opener: crate::storage::read::Opener,
) -> anyhow::Result<Analysis> {
    let files = super::recordings::expand_folders(files)?;
    let pb = labelled_progress_bar(&files, "analysing");
    let on_progress = |b: u64| pb.set_position(b);
    let collect = Collect {
        traces: false,
        progress: Some(&on_progress),
        opener,
    };
    let r = analyze_files_with(&files, setup, &collect);
    pb.finish_and_clear();
    r
}
