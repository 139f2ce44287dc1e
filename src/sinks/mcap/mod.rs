//! The MCAP recorder: chunked zstd files, flush + fsync on a timer, `.active` files renamed
//! when closed, rotation by size and duration, leftovers recovered at start
//! (through `crate::storage`).

pub mod chunked;
pub mod recorder;

pub use recorder::{Recorder, RecorderConfig};
