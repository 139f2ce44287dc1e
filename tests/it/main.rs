//! The integration tests, one binary (each topic a module): one link of the library instead
//! of one per file (44 binaries took most of CI's `cargo test` linking). `tests/allocator.rs`
//! stays apart: it installs its own global allocator and measures the whole process's
//! resident memory, which other tests running beside it would disturb.

mod common;

mod analysis;
mod architecture;
mod architecture_deps;
mod can;
mod can_vm;
mod check_config;
mod coastdown;
mod config_one_check;
mod cycle;
mod damaged;
mod docs;
mod end_to_end;
mod fixtures;
mod folders;
mod foxglove_schemas;
mod hostile_input;
mod interop;
mod lake;
mod lake_compact;
mod lake_s3;
mod live;
mod live_auth;
mod live_tls;
mod messages;
mod mqtt;
mod numbers_shown;
mod product;
mod real_data;
mod real_trace;
mod recording_durability;
mod recording_identity;
mod report;
mod report_figures;
mod report_fixtures;
mod serial_pty;
mod soak;
mod stream;
mod systemd;
mod terminal;
mod time_base;
mod ubx;
mod ubx_receiver;
mod untrusted_config;
mod untrusted_lake;
mod untrusted_recordings;
mod untrusted_setup;
mod untrusted_upload;
mod upload;
mod upload_disk;
mod vbo_export;
mod vbox_golden;
