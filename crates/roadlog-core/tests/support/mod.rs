//! Helpers shared by the core's integration tests and the coast-down study bench.
pub mod coast_sim;
pub mod coast_study;
