//! Sinks: where the event stream goes — the MCAP recorder and the live WebSocket server.

pub mod live;
pub mod live_auth;
pub mod live_gate;
mod live_nodelay;
pub mod log_order;
pub mod mcap;
