//! The pure core: event model, time base, decoders and codecs.
//!
//! Nothing under `core` performs I/O, reads a clock or spawns a thread: every time is an input.
//! That is what lets live capture and replay of a recording give identical results, and what
//! lets every piece be tested on fixtures alone.

pub mod analysis;
pub mod can_payload;
pub mod can_schema;
pub mod codec;
pub mod decode;
pub mod derive;
pub mod event;
pub mod fix_watch;
pub mod numbers;
pub mod results;
pub mod stream;
pub mod time;
