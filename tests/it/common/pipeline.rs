//! The daemon's pipeline with its recorder in a folder, fed by hand: no threads, no devices.

use roadlog::core::stream::StreamOptions;
use roadlog::core::time::ClockSample;
use roadlog::runtime::pipeline::{Pipeline, PipelineOptions};
use roadlog::sinks::mcap::{Recorder, RecorderConfig};
use std::path::Path;

/// The host clock's wall time at mono 0 in these tests (2025-12-06).
pub const WALL0: u64 = 1_765_000_000_000_000_000;

/// Decoding a VBOX 3i, with no DBC.
pub fn vbox_stream() -> StreamOptions {
    StreamOptions {
        gnss_protocol: roadlog::core::decode::gnss::Protocol::Vbox3i,
        dbc: None,
        ..Default::default()
    }
}

/// A pipeline recording into `dir` (the recorder's defaults), its clock at mono 0 =
/// `wall_ns`, decoding as `stream` says.
pub fn recording_pipeline(dir: &Path, wall_ns: u64, stream: StreamOptions) -> Pipeline {
    let (rec, _) = Recorder::start(RecorderConfig::new(dir), Default::default()).unwrap();
    Pipeline::new(
        ClockSample {
            mono_ns: 0,
            wall_ns,
        },
        PipelineOptions {
            stream,
            ..Default::default()
        },
        Some(rec),
    )
}
