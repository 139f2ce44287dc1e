//! Figure helpers: envelopes, segments, legends, labels.

use super::coastdown::signed_term;
use super::*;

#[test]
fn envelope_keeps_extremes_and_order() {
    let pts: Vec<(f64, f64)> = (0..10_000)
        .map(|i| (i as f64, if i == 7777 { 99.0 } else { (i % 7) as f64 }))
        .collect();
    let e = envelope(&pts, 200);
    assert!(e.len() <= 200);
    assert!(e.iter().any(|p| p.1 == 99.0));
    assert!(e.windows(2).all(|w| w[0].0 <= w[1].0));
    assert_eq!(envelope(&pts[..50], 200).len(), 50);
}

#[test]
fn segments_break_at_gaps() {
    let s = segments(&[(0.0, 1.0), (1.0, 1.0), (5.0, 1.0), (6.0, 1.0)], 1.5, 100);
    assert_eq!(s.len(), 2);
    // A long gapless series is cut without breaking it.
    let long: Vec<(f64, f64)> = (0..10_000).map(|i| (i as f64, (i % 13) as f64)).collect();
    let s = segments(&long, 1.5, 200);
    assert_eq!(s.len(), 1);
    assert!(s[0].len() <= 200 && s[0].len() > 100);
}

#[test]
fn only_valid_runs_are_plotted() {
    use crate::core::analysis::coastdown::Coefficients;
    let run = |index: usize, valid: bool| CoastRun {
        index,
        start_s: 0.0,
        end_s: 10.0,
        v_start_kmh: 40.0,
        v_end_kmh: 20.0,
        heading_deg: None,
        mean_grade: 0.0,
        valid,
        reason: String::new(),
        ended_by: String::new(),
        fit: Some(Coefficients {
            f0_n: 500.0,
            f1_n_per_mps: 0.0,
            f2_n_per_mps2: 0.1,
        }),
        fit_se: None,
        fit_rmse_mps: None,
        time_in_band: None,
    };
    let trace = |index: usize| RunTrace {
        index,
        ..RunTrace::default()
    };
    // A braking candidate with a fit is no road load: nothing to plot.
    let runs = [run(0, false)];
    assert!(plotted_runs(&runs, &[trace(0)]).is_empty());
    let runs = [run(0, false), run(1, true)];
    let traces = [trace(0), trace(1)];
    let p = plotted_runs(&runs, &traces);
    assert_eq!(p.iter().map(|(r, _)| r.index).collect::<Vec<_>>(), [1]);
}

#[test]
fn legends_stop_at_eight_runs() {
    let names: Vec<Option<String>> = (0..20)
        .map(|i| legend_entry(i, 20, format!("r{i}")))
        .collect();
    assert_eq!(names.iter().flatten().count(), LEGEND_RUNS);
    assert_eq!(names[7].as_deref(), Some("… and 13 more runs"));
    assert!((0..8).all(|i| legend_entry(i, 8, "x".into()).as_deref() == Some("x")));
    assert_eq!(stride(10_000, 4000), 3);
    assert_eq!(stride(10, 4000), 1);
}

#[test]
fn terms_carry_their_sign() {
    assert_eq!(signed_term(-0.02, 2, "·v"), " − 0.02·v");
    assert_eq!(signed_term(0.6017, 4, "·v²"), " + 0.6017·v²");
}
