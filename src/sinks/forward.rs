//! A sink that forwards part of the stream elsewhere while the daemon runs (the MQTT
//! publisher is one): the pipeline hands it every envelope, asks its status with the others'
//! and stops it at the end, without knowing what it is.

use crate::core::event::{Envelope, Status};

/// What the pipeline needs of a forwarding sink.
pub trait Forward: Send {
    /// Offer one envelope (the sink keeps what it wants; it must not block the pipeline).
    fn send(&mut self, env: &Envelope);
    /// Its status, published beside the recorder's and the live view's.
    fn status(&self) -> Status;
    /// Send what is left and stop (the run is ending).
    fn stop(&mut self);
}
