//! The I/O shell's runtime: the one place clocks are read, and the pipeline loop that turns
//! source inputs into the one ordered event stream and fans it out to the sinks.

pub mod clock;
pub mod live_print;
pub mod memory;
pub mod pipeline;
pub mod shutdown;
pub mod ws_client;
