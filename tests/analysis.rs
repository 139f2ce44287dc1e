//! Validation of the analyses on simulated sessions (the foundation's simulator: RK4 physics,
//! GNSS speed noise 0.03 m/s at 100 Hz), fed through the same pure stage the daemon runs.

use roadlog::config::{CoastdownConfig, Vehicle};
use roadlog::core::analysis::{Analyses, AnalysisSetup, Output, Report};
use roadlog::core::derive::Derive;
use roadlog::core::event::{Envelope, Payload};
use roadlog::sources::sim::fix_of;
use roadlog::sources::sim::scenario::{Scenario, SimParams};

const T0: u64 = 1_765_000_000_000_000_000;

fn run_sim(p: SimParams, setup: AnalysisSetup) -> (Report, Vec<Output>) {
    let g = p.vehicle.g_mps2;
    let mut a = Analyses::new(setup);
    let mut d = Derive::default();
    let mut out = vec![];
    let mut all = vec![];
    for s in Scenario::new(p) {
        let mut f = fix_of(&s, g, T0);
        f.utc_ns = Some(T0 + (s.t_s * 1e9).round() as u64);
        let t = f.utc_ns.unwrap_or(T0);
        d.apply(&mut f, t);
        let env = Envelope {
            t_mono_ns: t,
            log_time_ns: t,
            source_time_ns: Some(t),
            payload: Payload::Gnss(f),
        };
        a.on_envelope(&env, &mut out);
        all.append(&mut out);
    }
    a.finish(&mut out);
    all.append(&mut out);
    (a.report(), all)
}

fn coast_params(wind: f64, grade: f64) -> SimParams {
    let mut p = SimParams::new(Vehicle::default());
    p.drive_cycle = false;
    p.dyno = false;
    p.wind_mps = wind;
    p.coast_grade = grade;
    p.coast_runs = 6;
    p
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b
}

fn check_coast(wind: f64, grade: f64, fit_f1: bool, tol: f64) {
    let v = Vehicle::default();
    let setup = AnalysisSetup {
        vehicle: Vehicle {
            wind_mps: 0.0,
            ..v.clone()
        },
        coastdown: CoastdownConfig {
            fit_f1,
            ..Default::default()
        },
        ..Default::default()
    };
    let (r, outs) = run_sim(coast_params(wind, grade), setup);
    let c = &r.coastdown;
    let valid = c.runs.iter().filter(|r| r.valid).count();
    let (crr, cd) = (c.set.crr.unwrap(), c.set.cd.unwrap());
    eprintln!(
        "wind {wind} grade {grade} fit_f1 {fit_f1}: {valid} valid, {} pairs, Crr {crr:.5} ({:+.2} %), Cd {cd:.4} ({:+.2} %), precision {:?} %, time-in-band Crr {:?} Cd {:?}",
        c.set.pairs,
        (crr / v.crr - 1.0) * 100.0,
        (cd / v.cd - 1.0) * 100.0,
        c.set.precision_pct,
        c.set.time_in_band_crr,
        c.set.time_in_band_cd,
    );
    assert_eq!(valid, 6, "{:#?}", c.runs);
    assert_eq!(c.set.pairs, 3);
    assert!(rel(crr, v.crr) < tol, "Crr {crr}");
    assert!(rel(cd, v.cd) < tol, "Cd {cd}");
    // Time-in-band cross-check lands near the fit.
    assert!(rel(c.set.time_in_band_cd.unwrap(), v.cd) < 2.0 * tol);
    // Each run is published as soon as it ends, followed by the updated set.
    let runs_published = outs
        .iter()
        .filter(|o| matches!(o, Output::CoastRun(r) if r.valid))
        .count();
    assert_eq!(runs_published, 6);
}

#[test]
fn coastdown_flat_no_wind_within_2_percent() {
    check_coast(0.0, 0.0, false, 0.02);
    check_coast(0.0, 0.0, true, 0.02);
}

#[test]
fn coastdown_wind_and_grade_paired_within_5_percent() {
    check_coast(2.0, 0.01, false, 0.05);
    check_coast(2.0, 0.01, true, 0.05);
}
