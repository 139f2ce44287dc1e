//! The offline library: what the commands that read recordings share — session analysis over
//! files with the replay check, the 1 Hz trace and micro-trip slicing, tables and CSV,
//! formatting of times and names, progress bars, writing envelopes to a new MCAP file. Each
//! command parses its arguments and calls in here; no command imports another.

pub mod analysis_text;
pub mod cycle_output;
pub mod cycle_stats;
pub mod format;
pub mod inspect;
pub mod progress;
pub mod recordings;
pub mod replay_check;
pub mod session;
pub mod spans;
pub mod tables;
pub mod trace;
pub mod vbo_export;
pub mod write;
