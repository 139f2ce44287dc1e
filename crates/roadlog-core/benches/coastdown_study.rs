//! `cargo bench -p roadlog-core --bench coastdown_study [-- SEEDS]`: the coast-down set over
//! seeded sessions of receivers the project does not make (40 seeds per case by default),
//! printed as the Markdown table of docs/analyses.md: acceptance, worst errors, and how often
//! each 95 % interval covers the truth.

// A bench is a program of its own, not the core: it reads its arguments and prints its table.
#![allow(clippy::disallowed_methods, clippy::disallowed_macros)]

#[path = "../tests/support/mod.rs"]
mod support;

use roadlog_core::analysis::setup::CoastdownConfig;
use support::coast_sim::Case;
use support::coast_study::{study, table};

fn main() {
    let seeds = std::env::args()
        .skip(1)
        .find_map(|a| a.parse::<u64>().ok())
        .unwrap_or(40);
    let cfg = CoastdownConfig::default();
    let cases = support::coast_sim::study_cases();
    let rows: Vec<_> = cases.iter().map(|c: &Case| study(c, seeds, &cfg)).collect();
    println!("{seeds} seeds per case, default [coastdown] settings\n");
    print!("{}", table(&rows));
}
