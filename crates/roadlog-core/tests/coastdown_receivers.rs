//! The coast-down detector and fit on seeded sessions of receivers the project does not
//! make: 10–100 Hz, noisy speed, wind along and across the road, a grade (see
//! `support/coast_sim.rs`). The targets are issue 31's; the coverage table of
//! docs/analyses.md comes from `cargo bench -p roadlog-core --bench coastdown_study`.

mod support;

use roadlog_core::analysis::setup::{CoastdownConfig, GradeSource};
use support::coast_sim::{Case, analyse, err_pct, study_cases};
use support::coast_study::{Row, study, table};

const SEEDS: u64 = 10;

fn noisy_10hz() -> Case {
    Case::flat("flat, 10 Hz, 0.05 m/s", 10.0, 0.05)
}

fn wind_and_grade() -> Case {
    Case {
        wind_along_mps: 2.0,
        grade: 0.005,
        ..Case::flat("2 m/s wind + 0.5 % grade, 10 Hz, 0.05 m/s", 10.0, 0.05)
    }
}

#[test]
fn ten_hz_noisy_flat_sets_are_accepted_and_right() {
    let c = noisy_10hz();
    let mut accepted = 0;
    for seed in 0..SEEDS {
        let (s, runs) = analyse(&c, seed, CoastdownConfig::default());
        // Each manoeuvre is one run, whole: 6 runs from the top speed to the end.
        assert_eq!(runs.len(), 6, "seed {seed}: {runs:#?}");
        for r in &runs {
            assert!(
                r.v_start_kmh > 45.0 && r.v_end_kmh < 11.0,
                "seed {seed}: {r:?}"
            );
        }
        let (crr, cd) = (s.crr.unwrap(), s.cd.unwrap());
        assert!(
            err_pct(crr, c.truth.crr).abs() <= 1.0,
            "seed {seed}: Crr {crr}"
        );
        assert!(err_pct(cd, c.truth.cd).abs() <= 2.0, "seed {seed}: Cd {cd}");
        accepted += usize::from(s.accepted);
    }
    assert!(accepted >= 8, "accepted in {accepted} of {SEEDS}");
}

#[test]
fn wind_along_the_road_is_estimated_and_taken_out_of_crr() {
    let c = wind_and_grade();
    for seed in 0..SEEDS {
        let (s, _) = analyse(&c, seed, CoastdownConfig::default());
        let (crr, cd, w) = (s.crr.unwrap(), s.cd.unwrap(), s.wind_mps.unwrap());
        assert_eq!(s.pairs, 3);
        assert_eq!(s.grade, "paired");
        assert!(
            err_pct(crr, c.truth.crr).abs() <= 1.5,
            "seed {seed}: Crr {crr}"
        );
        assert!(err_pct(cd, c.truth.cd).abs() <= 1.0, "seed {seed}: Cd {cd}");
        assert!((w - 2.0).abs() <= 0.3, "seed {seed}: wind {w}");
        // Counted against the first run's heading, on which the wind blows head-on.
        let h = s.wind_heading_deg.unwrap();
        assert!((h - 60.0).abs() < 2.0, "seed {seed}: heading {h}");
        // Every pair's offset is the grade's m·g·sin θ (the first run climbs).
        for p in &s.pair_fits {
            let mg_sin = c.truth.mass_kg * 9.81 * 0.005f64.atan().sin();
            let off = p.offset_n.unwrap();
            assert!(
                (off / mg_sin - 1.0).abs() < 0.25,
                "seed {seed}: {off} vs {mg_sin}"
            );
        }
    }
}

#[test]
fn clean_100_hz_is_exact_and_accepted() {
    let c = Case::flat("flat, 100 Hz, clean", 100.0, 0.0);
    let (s, runs) = analyse(&c, 0, CoastdownConfig::default());
    assert_eq!(runs.len(), 6);
    assert!(s.accepted, "{s:#?}");
    assert!(err_pct(s.crr.unwrap(), c.truth.crr).abs() < 0.01);
    assert!(err_pct(s.cd.unwrap(), c.truth.cd).abs() < 0.01);
    for r in &runs {
        assert!(r.v_start_kmh > 49.5 && r.v_end_kmh < 10.6, "{r:?}");
    }
}

/// The measured grade is still available, and says so; on a flat road it only adds the
/// receiver's vertical noise, so the paired default is at least as precise.
#[test]
fn the_measured_grade_is_a_choice_stated_in_the_output() {
    let c = noisy_10hz();
    let measured = CoastdownConfig {
        grade: GradeSource::Measured,
        ..CoastdownConfig::default()
    };
    let (mut p_paired, mut p_measured) = (0.0, 0.0);
    for seed in 0..SEEDS {
        let (a, _) = analyse(&c, seed, CoastdownConfig::default());
        let (b, _) = analyse(&c, seed, measured.clone());
        assert_eq!((a.grade.as_str(), b.grade.as_str()), ("paired", "measured"));
        assert!(b.pair_fits.iter().all(|p| p.offset_n.is_none()));
        p_paired += a.precision_pct.unwrap();
        p_measured += b.precision_pct.unwrap();
    }
    assert!(p_paired <= p_measured, "{p_paired} vs {p_measured}");
}

/// The guidance and the verdict use one rule: a set that is not accepted is never told it
/// needs no more pairs.
#[test]
fn guidance_never_contradicts_the_verdict() {
    let mut not_accepted = 0;
    for c in [noisy_10hz(), wind_and_grade()] {
        for seed in 0..2 * SEEDS {
            let (s, _) = analyse(&c, seed, CoastdownConfig::default());
            let g = s.guidance.unwrap();
            if s.accepted {
                assert_eq!(g.pairs_more, Some(0), "{g:?}");
            } else {
                not_accepted += 1;
                assert!(g.pairs_more.is_none_or(|m| m >= 1), "seed {seed}: {g:?}");
                assert!(!g.advice.contains("about 0 more"), "{}", g.advice);
            }
        }
    }
    assert!(not_accepted > 0, "the sessions give rejected sets to check");
}

/// The simulation study: over 40 seeds in each of the four cases, the 95 % intervals of
/// Crr, Cd and the wind hold the truth in at least 90 % of sessions, accepted or not.
#[test]
fn intervals_cover_the_truth_in_nine_sessions_of_ten() {
    let rows: Vec<Row> = study_cases()[..4]
        .iter()
        .map(|c| study(c, 40, &CoastdownConfig::default()))
        .collect();
    let shown = table(&rows);
    for r in &rows {
        assert_eq!(r.fitted, 40, "{}\n{shown}", r.name);
        for (what, cov) in [
            ("Crr", r.crr_covered),
            ("Cd", r.cd_covered),
            ("wind", r.wind_covered),
        ] {
            assert!(
                cov.1 >= 39,
                "{}: {what} interval in {cov:?}\n{shown}",
                r.name
            );
            assert!(
                Row::share(cov) >= 0.9,
                "{}: {what} covered {cov:?}\n{shown}",
                r.name
            );
        }
    }
}

/// The rate does not decide what a run is: 10, 20, 25, 50 and 100 Hz with 0.05 m/s of
/// noise give the same six whole runs.
#[test]
fn segmentation_does_not_depend_on_the_rate() {
    for rate in [10.0, 20.0, 25.0, 50.0, 100.0] {
        let c = Case::flat("rate", rate, 0.05);
        for seed in 0..3 {
            let (_, runs) = analyse(&c, seed, CoastdownConfig::default());
            assert_eq!(runs.len(), 6, "{rate} Hz seed {seed}: {runs:#?}");
            assert!(
                runs.iter().all(|r| r.valid),
                "{rate} Hz seed {seed}: {runs:#?}"
            );
            for r in &runs {
                assert!(
                    r.v_start_kmh > 45.0 && r.v_end_kmh < 11.0,
                    "{rate} Hz: {r:?}"
                );
            }
        }
    }
}

/// With an anemometer mapped, the fit uses the wind each sample met: a wind changing from
/// run to run (which the pair's single fitted wind cannot follow) no longer biases Crr.
#[test]
fn an_anemometer_takes_the_wind_the_runs_met() {
    let gusty = Case {
        wind_along_mps: 2.0,
        gust_mps: 0.3,
        ..noisy_10hz()
    };
    let measured = Case {
        anemometer: true,
        ..gusty
    };
    let (mut worst_fitted, mut worst_measured) = (0.0f64, 0.0f64);
    for seed in 0..SEEDS {
        let (a, _) = analyse(&gusty, seed, CoastdownConfig::default());
        let (b, _) = analyse(&measured, seed, CoastdownConfig::default());
        assert!(
            b.pair_fits.iter().all(|p| p.wind_measured),
            "{:?}",
            b.pair_fits
        );
        assert!(a.pair_fits.iter().all(|p| !p.wind_measured));
        worst_fitted = worst_fitted.max(err_pct(a.crr.unwrap(), gusty.truth.crr).abs());
        worst_measured = worst_measured.max(err_pct(b.crr.unwrap(), gusty.truth.crr).abs());
        assert!(
            (b.wind_mps.unwrap() - 2.0).abs() < 0.3,
            "seed {seed}: {:?}",
            b.wind_mps
        );
    }
    assert!(
        worst_measured <= 1.0,
        "Crr off by {worst_measured} % with the anemometer"
    );
    assert!(
        worst_measured < worst_fitted / 2.0,
        "{worst_measured} vs {worst_fitted}"
    );
}
