//! The MCAP recorder: chunked zstd files, flush + fsync on a timer, `.active` files renamed
//! when closed, rotation by size and duration, leftovers recovered at start.

pub mod file;
pub mod recorder;
pub mod recover;

pub use recorder::{Recorder, RecorderConfig};
pub use recover::{RecoverReport, recover_file};
