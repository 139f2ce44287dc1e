//! A progress bar over the bytes of the files being read, on stderr (hidden when stderr is
//! not a terminal).

use std::path::PathBuf;

/// A progress bar over the bytes of `files` on stderr, hidden when stderr is not a terminal.
pub fn progress_bar(files: &[PathBuf]) -> indicatif::ProgressBar {
    labelled_progress_bar(files, "reading")
}

/// [`progress_bar`] with another verb in front (`uploading`).
pub fn labelled_progress_bar(files: &[PathBuf], label: &str) -> indicatif::ProgressBar {
    let total: u64 = files
        .iter()
        .filter_map(|f| f.metadata().ok())
        .map(|m| m.len())
        .sum();
    let pb = indicatif::ProgressBar::with_draw_target(
        Some(total),
        indicatif::ProgressDrawTarget::stderr(),
    );
    if let Ok(style) = indicatif::ProgressStyle::with_template(&format!(
        "{label} {{bar:40}} {{bytes}}/{{total_bytes}} ({{eta}} left)"
    )) {
        pb.set_style(style);
    }
    pb
}
