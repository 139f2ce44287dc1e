//! The daemon's runtime: the pipeline loop that pulls the core stream's envelopes and fans
//! them out to the sinks, the terminal's live line, and the WebSocket client `watch` uses.

pub mod daemon;
pub mod demo;
pub mod live_print;
pub mod pipeline;
pub mod watch_view;
pub mod ws_client;
