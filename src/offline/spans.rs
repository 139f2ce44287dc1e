//! Where the numbers of an analysis came from: each recording's span of files, micro-trips
//! and trace seconds, each file's span of messages and fixes, and the file a time falls in.

use std::path::PathBuf;

/// One recording of an analysis: its id and where its files, micro-trips and seconds of the
/// 1 Hz trace are in the `Analysis`. Recordings are analysed one after the other, each as
/// a stream of its own, so their seconds may overlap: a micro-trip's seconds are looked up in
/// its own recording's part of the trace (`Analysis::trip_seconds`).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RecordingSpan {
    pub id: String,
    pub vehicle: Option<String>,
    /// Ranges into `files`, the report's micro-trips and `trace_1hz`.
    pub files: std::ops::Range<usize>,
    pub microtrips: std::ops::Range<usize>,
    #[serde(skip)]
    pub trace: std::ops::Range<usize>,
}

/// What one file contributed: where each number of a report came from.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct FileSpan {
    pub path: PathBuf,
    pub bytes: u64,
    pub messages: u64,
    /// Log times (ns since the Unix epoch) of the first and last message.
    pub first_log_ns: Option<u64>,
    pub last_log_ns: Option<u64>,
    /// GNSS fixes the analyses read, and their times on the results' time base (seconds).
    pub fixes: u64,
    pub first_fix_s: Option<f64>,
    pub last_fix_s: Option<f64>,
    /// Decoded CAN signal messages.
    pub can_signal_messages: u64,
    /// SHA-256 of an object read by ranges, hashed as it was read (`None`: a local file).
    pub sha256: Option<String>,
}

/// The file a time (seconds since the first fix) falls in.
pub fn file_at(spans: &[FileSpan], origin: Option<f64>, t: f64) -> Option<&FileSpan> {
    let abs = origin? + t;
    spans
        .iter()
        .filter(|s| s.first_fix_s.is_some_and(|f| f <= abs + 1e-6))
        .max_by(|a, b| {
            a.first_fix_s
                .unwrap_or(0.0)
                .total_cmp(&b.first_fix_s.unwrap_or(0.0))
        })
}
