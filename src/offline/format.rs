//! Formatting shared by the offline commands: UTC times, file names, where a span of the
//! results came from, histogram bin labels; and writing an output file with a clear error.

use super::session::Analysis;
pub use super::spans::file_at;
use anyhow::Context;
use std::path::Path;

pub fn stem(p: &Path) -> String {
    p.file_stem().map_or_else(
        || p.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    )
}

pub fn file_name(p: &Path) -> String {
    p.file_name().map_or_else(
        || p.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    )
}

/// `YYYY-MM-DD hh:mm:ss.sss UTC` of seconds since the Unix epoch.
pub fn utc(t_s: f64) -> String {
    use chrono::{Datelike, Timelike};
    let secs = t_s.floor();
    let nanos = ((t_s - secs) * 1e9).round().min(999_999_999.0) as u32;
    match chrono::DateTime::from_timestamp(secs as i64, nanos) {
        Some(d) => format!(
            "{:04}-{:02}-{:02} {:02}:{:02}:{:06.3} UTC",
            d.year(),
            d.month(),
            d.day(),
            d.hour(),
            d.minute(),
            f64::from(d.second()) + f64::from(d.nanosecond()) / 1e9
        ),
        None => format!("{t_s:.3} s"),
    }
}

/// Where a span of the results (seconds since the first fix) came from, in words.
pub fn provenance(a: &Analysis, from_s: f64, to_s: f64) -> String {
    let mut files: Vec<String> = a
        .files
        .iter()
        .filter(|s| match (a.origin_s, s.first_fix_s, s.last_fix_s) {
            (Some(o), Some(f), Some(l)) => f <= o + to_s + 1e-6 && l >= o + from_s - 1e-6,
            _ => false,
        })
        .map(|s| file_name(&s.path))
        .collect();
    if files.is_empty() {
        files.push("(no file with GNSS fixes)".into());
    }
    let when = a.origin_s.map_or(String::new(), |o| {
        format!(" ({} to {})", utc(o + from_s), utc(o + to_s))
    });
    format!(
        "{}, t = {from_s:.1}–{to_s:.1} s since the first fix{when}",
        files.join(", ")
    )
}

/// `< e0`, `e0 to e1`, …, `≥ e_last`: the label of histogram bin `i` over `edges`.
pub fn bin_label(edges: &[f64], i: usize) -> String {
    match i {
        0 => format!("< {}", edges[0]),
        i if i >= edges.len() => format!("≥ {}", edges[edges.len() - 1]),
        i => format!("{} to {}", edges[i - 1], edges[i]),
    }
}

/// Write a whole output file; the error names it.
pub fn write(path: &Path, data: impl AsRef<[u8]>) -> anyhow::Result<()> {
    std::fs::write(path, data).with_context(|| format!("{}: cannot write", path.display()))
}

pub use crate::core::numbers::{count, f1_warning, value, value_ci};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_and_counts_read_as_text() {
        assert_eq!(value(Some(0.011265), 5, ""), "0.01127");
        assert_eq!(value(Some(2.2805), 2, "kW"), "2.28 kW");
        assert_eq!(value(None, 2, "kW"), "n/a");
        assert_eq!(count(1u64, "pair"), "1 pair");
        assert_eq!(
            value_ci(Some(0.011265), Some(0.000081), 5),
            "0.011265 ± 0.000081"
        );
        assert_eq!(value_ci(Some(0.4798), None, 4), "0.4798");
        assert_eq!(count(3u64, "pair"), "3 pairs");
    }

    #[test]
    fn histogram_labels() {
        let e = [-1.0, 0.0, 1.0];
        assert_eq!(bin_label(&e, 0), "< -1");
        assert_eq!(bin_label(&e, 1), "-1 to 0");
        assert_eq!(bin_label(&e, 3), "≥ 1");
    }
}
