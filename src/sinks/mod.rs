//! Sinks: where the event stream goes (the MCAP recorder; the live server comes later).

pub mod mcap;
