//! Wire-format decoders: bytes or frames in, typed payloads out.

pub mod cycle_csv;
pub mod dbc;
pub mod frame;
pub mod gnss;
pub mod nmea;
pub mod ubx;
pub mod ubx_messages;
pub mod ubx_setup;
pub mod ubx_wire;
pub mod vbo;
mod vbo_write;
pub mod vbox3i;
pub mod vbox_can;
