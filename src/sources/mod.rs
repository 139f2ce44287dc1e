//! Sources: where inputs come from (serial GNSS, SocketCAN, MCAP replay, the simulator).

pub mod can;
pub mod candump;
pub mod import;
pub mod reopen;
pub mod replay;
pub mod serial;
pub mod sim;
pub mod ublox_setup;

/// Whether someone watches live (a client of the live view is connected): a busy CAN source
/// then hands its frames over every [`can::LINGER`], otherwise every
/// [`can::LINGER_UNWATCHED`] (fewer wake-ups; the recording's timestamps are the kernel's
/// either way). The runtime gets it from the live server.
pub type Watched = std::sync::Arc<dyn Fn() -> bool + Send + Sync>;
