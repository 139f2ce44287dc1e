//! Thin wrappers around the operating system that every other room may use: the clocks (the
//! one place they are read), the process's and threads' CPU time and memory, and the
//! termination and hang-up signals, the box's host name and the entropy of a new recording's
//! id.

pub mod clock;
pub mod cpu;
pub mod memory;
pub mod shutdown;

/// This box's host name (`unknown` when the system will not say): named in every recording's
/// metadata and in the live view's `serverInfo`.
pub fn host_name() -> String {
    hostname::get()
        .map(|h| h.to_string_lossy().into_owned())
        .unwrap_or_else(|_| "unknown".into())
}

/// A new recording's id, drawn at session start: a UUIDv7 (48 bits of Unix milliseconds, 74
/// random bits from the OS), unique by construction however the box's folders are wiped.
pub fn new_recording_id() -> String {
    uuid::Uuid::now_v7().to_string()
}
