//! The simulation study of the coast-down set: over many seeds of one case, how often the
//! set is accepted, its worst errors, and how often each 95 % interval covers the truth.

use super::coast_sim::{Case, analyse, err_pct};
use roadlog_core::analysis::coastdown::CoastSet;
use roadlog_core::analysis::setup::CoastdownConfig;

/// One case over `seeds` sessions.
#[derive(Debug, Clone, Default)]
pub struct Row {
    pub name: String,
    pub sessions: usize,
    /// Sessions whose set has a fit (a Crr and a Cd).
    pub fitted: usize,
    pub accepted: usize,
    pub crr_err_max_pct: f64,
    pub cd_err_max_pct: f64,
    pub wind_err_max_mps: f64,
    /// Sessions whose interval holds the truth, of those with an interval.
    pub crr_covered: (usize, usize),
    pub cd_covered: (usize, usize),
    pub wind_covered: (usize, usize),
    /// Sums of the half-widths (Crr and Cd in percent of the truth, wind in m/s), for means.
    pub half_sums: [f64; 3],
}

impl Row {
    pub fn share(c: (usize, usize)) -> f64 {
        if c.1 == 0 {
            0.0
        } else {
            c.0 as f64 / c.1 as f64
        }
    }
}

fn count(c: &mut (usize, usize), x: Option<f64>, half: Option<f64>, truth: f64) {
    if let (Some(x), Some(h)) = (x, half) {
        c.1 += 1;
        c.0 += usize::from((x - truth).abs() <= h);
    }
}

/// The study of `case` over seeds `0..seeds`.
pub fn study(case: &Case, seeds: u64, cfg: &CoastdownConfig) -> Row {
    let tr = case.truth;
    let mut row = Row {
        name: case.name.to_string(),
        ..Row::default()
    };
    for seed in 0..seeds {
        let (s, _) = analyse(case, seed, cfg.clone());
        row.sessions += 1;
        add(&mut row, &s, case, tr.crr, tr.cd);
    }
    row
}

fn add(row: &mut Row, s: &CoastSet, case: &Case, crr: f64, cd: f64) {
    let (Some(c), Some(d)) = (s.crr, s.cd) else {
        return;
    };
    row.fitted += 1;
    row.accepted += usize::from(s.accepted);
    row.crr_err_max_pct = row.crr_err_max_pct.max(err_pct(c, crr).abs());
    row.cd_err_max_pct = row.cd_err_max_pct.max(err_pct(d, cd).abs());
    if let Some(w) = s.wind_mps {
        row.wind_err_max_mps = row.wind_err_max_mps.max((w - case.wind_along_mps).abs());
    }
    count(&mut row.crr_covered, s.crr, s.crr_ci95, crr);
    count(&mut row.cd_covered, s.cd, s.cd_ci95, cd);
    count(
        &mut row.wind_covered,
        s.wind_mps,
        s.wind_ci95_mps,
        case.wind_along_mps,
    );
    row.half_sums[0] += s.crr_ci95.unwrap_or(0.0) / crr * 100.0;
    row.half_sums[1] += s.cd_ci95.unwrap_or(0.0) / cd * 100.0;
    row.half_sums[2] += s.wind_ci95_mps.unwrap_or(0.0);
}

/// The table's header and one line per row (Markdown).
pub fn table(rows: &[Row]) -> String {
    let mut out = String::from(
        "| case | sessions | accepted | max \\|Crr err\\| | max \\|Cd err\\| | max \\|wind err\\| | Crr covered | Cd covered | wind covered | mean ± Crr, Cd, wind |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let pct = |c: (usize, usize)| format!("{:.0} % ({}/{})", Row::share(c) * 100.0, c.0, c.1);
    for r in rows {
        out.push_str(&format!(
            "| {} | {} | {} | {:.2} % | {:.2} % | {:.2} m/s | {} | {} | {} | {:.2} %, {:.2} %, {:.2} m/s |\n",
            r.name,
            r.sessions,
            r.accepted,
            r.crr_err_max_pct,
            r.cd_err_max_pct,
            r.wind_err_max_mps,
            pct(r.crr_covered),
            pct(r.cd_covered),
            pct(r.wind_covered),
            r.half_sums[0] / r.fitted.max(1) as f64,
            r.half_sums[1] / r.fitted.max(1) as f64,
            r.half_sums[2] / r.fitted.max(1) as f64,
        ));
    }
    out
}
