//! Sinks: where the event stream goes — the MCAP recorder, the live WebSocket server, and
//! what a forwarding sink (`forward::Forward`, e.g. MQTT) must offer the pipeline.

pub mod forward;
pub mod live;
pub mod live_auth;
pub mod live_gate;
mod live_nodelay;
pub mod log_order;
pub mod mcap;
