//! The coast-down analysis on simulated sessions (RK4 physics, GNSS speed noise 0.03 m/s at
//! 100 Hz) through the same pure stage the daemon runs: Crr and Cd recovered flat and in
//! wind and grade, a hidden vehicle found by the default model, a fitted f1 with its
//! interval, the guidance's next direction, the demo's six runs.

use crate::common;

use common::rel;
use roadlog::core::analysis::setup::{CoastdownConfig, Vehicle};
use roadlog::core::analysis::{AnalysisSetup, Output, Report};
use roadlog::sources::sim::fix_of;
use roadlog::sources::sim::scenario::{Scenario, SimParams};

const T0: u64 = 1_765_000_000_000_000_000;

fn run_sim(p: SimParams, setup: AnalysisSetup) -> (Report, Vec<Output>) {
    let g = p.vehicle.g_mps2;
    let fixes = Scenario::new(p).map(|s| {
        let mut f = fix_of(&s, g, T0);
        f.utc_ns = Some(T0 + (s.t_s * 1e9).round() as u64);
        f
    });
    let (a, all) = common::power_trace::analyses_over(setup, fixes, true);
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

fn check_coast(wind: f64, grade: f64, fit_f1: bool, tol: f64) {
    let v = Vehicle::default();
    let setup = AnalysisSetup {
        vehicle: Vehicle {
            wind_mps: 0.0,
            ..v.clone()
        },
        // A 1 % grade with the wind behind levels the downhill coasts out at 20–26 km/h: the
        // low gate above that (see `a_coast_that_levels_out_above_the_low_gate_is_no_run`).
        coastdown: CoastdownConfig {
            fit_f1,
            gate_low_kmh: if grade > 0.005 { 28.0 } else { 15.0 },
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

/// Down a 1 % grade with 2 m/s of wind behind it the default vehicle stops decelerating at
/// 20–26 km/h (f0 + f2·(v − w)² = m·g·sin θ plus the level rule's 0.02 m/s²): those coasts never
/// reach the default 15 km/h low gate, so they are candidates, not runs, unless the gate is
/// set where such a stretch lets the vehicle go.
#[test]
fn a_coast_that_levels_out_above_the_low_gate_is_no_run() {
    let setup = AnalysisSetup {
        vehicle: Vehicle {
            wind_mps: 0.0,
            ..Vehicle::default()
        },
        ..Default::default()
    };
    let (r, _) = run_sim(coast_params(2.0, 0.01), setup);
    let s = &r.coastdown.set;
    assert_eq!(r.coastdown.runs.len(), 3, "{:#?}", r.coastdown.runs);
    assert_eq!(s.pairs, 0);
    assert_eq!(
        s.candidate_reasons
            .get("did not reach the low gate (ended by level)")
            .copied(),
        Some(3),
        "{:?}",
        s.candidate_reasons
    );
}

/// A vehicle the code was never tuned on: heavier, draggier, rolling harder than the
/// default one. The analysis is told its masses, frontal area and air density (what a user
/// measures) but not its Crr or Cd (it keeps the default vehicle's as priors).
fn hidden_vehicle() -> Vehicle {
    Vehicle {
        name: "hidden".into(),
        mass_vehicle_kg: 410.0,
        mass_payload_kg: 160.0,
        crr: 0.0142,
        cd: 0.63,
        frontal_area_m2: 1.85,
        air_density_kgpm3: 1.16,
        wind_mps: 0.0,
        ..Vehicle::default()
    }
}

/// The study's road-load model (f1 = 0) by default: on the hidden vehicle, flat and still,
/// Crr and Cd within 1 % and the set accepted; with a 1 % grade and 1.5 m/s of wind, paired,
/// within 3 %. Crr and Cd come with 95 % intervals over the pairs that hold the truth.
#[test]
fn the_default_model_recovers_a_hidden_vehicle() {
    assert!(
        !CoastdownConfig::default().fit_f1,
        "f1 is fixed to 0 by default"
    );
    for (wind, grade, tol) in [(0.0, 0.0, 0.01), (1.5, 0.01, 0.03)] {
        let truth = hidden_vehicle();
        let mut p = coast_params(wind, grade);
        p.vehicle = truth.clone();
        let setup = AnalysisSetup {
            vehicle: Vehicle {
                crr: Vehicle::default().crr,
                cd: Vehicle::default().cd,
                ..truth.clone()
            },
            ..Default::default()
        };
        let (r, _) = run_sim(p, setup);
        let s = &r.coastdown.set;
        let (crr, cd) = (s.crr.unwrap(), s.cd.unwrap());
        eprintln!(
            "hidden vehicle, wind {wind} grade {grade}: Crr {crr:.5} ± {:.5} ({:+.2} %), Cd {cd:.4} ± {:.4} ({:+.2} %), precision {:?} %, accepted {}",
            s.crr_ci95.unwrap_or(f64::NAN),
            (crr / truth.crr - 1.0) * 100.0,
            s.cd_ci95.unwrap_or(f64::NAN),
            (cd / truth.cd - 1.0) * 100.0,
            s.precision_pct,
            s.accepted
        );
        assert_eq!(s.pairs, 3);
        assert!(rel(crr, truth.crr) < tol, "Crr {crr} vs {}", truth.crr);
        assert!(rel(cd, truth.cd) < tol, "Cd {cd} vs {}", truth.cd);
        assert_eq!(s.f1_n_per_mps, Some(0.0));
        assert_eq!((s.f1_ci95_n_per_mps, s.f1_significant), (None, None));
        let (hc, hd) = (s.crr_ci95.unwrap(), s.cd_ci95.unwrap());
        assert!(hc > 0.0 && hd > 0.0);
        for run in r.coastdown.runs.iter().filter(|r| r.valid) {
            let se = run
                .fit_se
                .expect("a valid run has the fit's standard errors");
            assert!(se.f0_n > 0.0 && se.f2_n_per_mps2 > 0.0, "{se:?}");
            assert_eq!(se.f1_n_per_mps, 0.0);
        }
        if wind == 0.0 {
            assert!(s.accepted, "{s:#?}");
            assert!(
                (crr - truth.crr).abs() <= hc,
                "Crr {crr} ± {hc} misses {}",
                truth.crr
            );
            assert!(
                (cd - truth.cd).abs() <= hd,
                "Cd {cd} ± {hd} misses {}",
                truth.cd
            );
        }
    }
}

/// With f1 fitted, its 95 % interval over the pairs is reported, and on a vehicle whose f1 is
/// 0 (the simulator's) the interval holds 0: not significant, so the user is told to fix it.
#[test]
fn a_fitted_f1_is_reported_with_its_interval() {
    let setup = AnalysisSetup {
        vehicle: Vehicle {
            wind_mps: 0.0,
            ..Vehicle::default()
        },
        coastdown: CoastdownConfig {
            fit_f1: true,
            ..Default::default()
        },
        ..Default::default()
    };
    let (r, _) = run_sim(coast_params(0.0, 0.0), setup);
    let s = &r.coastdown.set;
    let (f1, h) = (s.f1_n_per_mps.unwrap(), s.f1_ci95_n_per_mps.unwrap());
    eprintln!("f1 {f1:.3} ± {h:.3} N/(m/s)");
    assert!(h > 0.0);
    assert_eq!(s.f1_significant, Some(f1.abs() > h));
    assert_eq!(
        s.f1_significant,
        Some(false),
        "the simulator's f1 is 0: {f1} ± {h}"
    );
}

/// The sets published after each run of a coast-down session of `pairs` pairs whose wind
/// changes from run to run (`gust` m/s, 1 sigma, around 1 m/s).
fn gusty_sets(seed: u64, gust: f64, pairs: usize) -> Vec<roadlog::core::results::CoastSet> {
    let mut p = coast_params(1.0, 0.0);
    p.seed = seed;
    p.wind_gust_mps = gust;
    p.coast_runs = 2 * pairs;
    let setup = AnalysisSetup {
        vehicle: Vehicle {
            wind_mps: 0.0,
            ..Vehicle::default()
        },
        ..Default::default()
    };
    let (_, out) = run_sim(p, setup);
    out.into_iter()
        .filter_map(|o| match o {
            Output::CoastSet(s) => Some(*s),
            _ => None,
        })
        .collect()
}

/// Guidance after each run: the heading of the next one (opposite to a run waiting for its
/// partner, free after a pair), and after 2 pairs an estimate of the pairs needed for the
/// precision that is within ±1 pair of the pairs the set actually needed. The wind changes
/// by 0.1 m/s (1 sigma) from run to run around 1 m/s: enough that the precision, not only
/// `min_pairs`, decides for some seeds.
#[test]
fn the_guidance_names_the_next_direction_and_the_pairs_still_needed() {
    let mut decided_by_precision = 0;
    let mut estimated_above_min = 0;
    for seed in 1..=12 {
        let sets = gusty_sets(seed, 0.1, 10);
        for s in &sets {
            let g = s.guidance.as_ref().expect("every set has guidance");
            if s.valid_runs % 2 == 1 {
                let h = g.next_heading_deg.expect("a run waits for its partner");
                assert!((h - 240.0).abs() < 1e-6, "{g:?}");
                assert!(g.advice.starts_with("next: heading "), "{}", g.advice);
            } else if s.valid_runs > 0 {
                assert_eq!(g.next_heading_deg, None, "{g:?}");
            }
            if s.accepted {
                assert_eq!(g.pairs_more, Some(0));
            }
        }
        let after2 = sets
            .iter()
            .find(|s| s.pairs == 2)
            .and_then(|s| s.guidance.clone())
            .expect("a set after 2 pairs");
        let estimate = after2.pairs_needed.expect("an estimate after 2 pairs");
        assert_eq!(after2.pairs_more, Some(estimate - 2));
        let actual = sets
            .iter()
            .find(|s| s.accepted)
            .map(|s| s.pairs)
            .expect("accepted within 10 pairs");
        eprintln!(
            "seed {seed}: estimate after 2 pairs {estimate}, needed {actual}: {}",
            after2.advice
        );
        assert!(
            estimate.abs_diff(actual) <= 1,
            "seed {seed}: estimated {estimate} pairs, needed {actual}"
        );
        decided_by_precision += usize::from(actual > 3);
        estimated_above_min += usize::from(estimate > 3);
    }
    assert!(
        decided_by_precision >= 3 && estimated_above_min >= 3,
        "{decided_by_precision} {estimated_above_min}"
    );
}

/// The whole pipeline (the simulated VBOX's frames, the decoder, the recording, `analyze`)
/// with a 10 Hz receiver, 0.05 m/s of speed noise and the 2 m/s wind along the coast-down
/// stretch: six runs each time, Crr within 1 %, Cd within 2 %, the wind within 0.3 m/s and
/// inside its interval; the candidates that are not runs only counted.
#[test]
fn the_demo_at_ten_hertz_with_noise_and_wind_recovers_the_vehicle() {
    let truth = Vehicle::default();
    for seed in 1..=3 {
        let dir = tempfile::tempdir().unwrap();
        let seed_s = seed.to_string();
        let receiver = [
            "--gnss-hz",
            "10",
            "--speed-noise",
            "0.05",
            "--wind",
            "2",
            "--seed",
            &seed_s,
        ];
        let files = common::seeded_demo_with(&dir.path().join("d"), "coastdown", &receiver);
        let j = analyze_json(&files);
        let c = &j["coastdown"];
        let runs = c["runs"].as_array().unwrap();
        assert_eq!(runs.len(), 6, "seed {seed}: {runs:#?}");
        for r in runs {
            for k in ["index", "valid", "reason", "heading_deg"] {
                assert!(r.get(k).is_some(), "runs[] keeps `{k}`");
            }
            assert_eq!(r["valid"], true, "seed {seed}: {r}");
        }
        assert!(c["candidate_reasons"].is_object(), "{c}");
        let f = |k: &str| c[k].as_f64().unwrap_or_else(|| panic!("{k}: {c}"));
        assert!(
            rel(f("crr"), truth.crr) <= 0.01,
            "seed {seed}: Crr {}",
            f("crr")
        );
        assert!(
            rel(f("cd"), truth.cd) <= 0.02,
            "seed {seed}: Cd {}",
            f("cd")
        );
        assert!(
            (f("wind_mps") - 2.0).abs() <= 0.3,
            "seed {seed}: wind {}",
            f("wind_mps")
        );
        assert!(
            (f("wind_mps") - 2.0).abs() <= f("wind_ci95_mps"),
            "seed {seed}: {c}"
        );
        assert!(
            (f("crr") - truth.crr).abs() <= f("crr_ci95"),
            "seed {seed}: {c}"
        );
        assert_eq!(c["grade"], "paired");
    }
}

/// The demo's own session (its drive, six coast-downs and the dyno) lists its six runs and
/// only counts the rest; its Crr is the simulated one, the wind's f2·w² out of it.
#[test]
fn the_demo_lists_its_six_runs_and_its_crr_holds_the_wind_out() {
    let dir = tempfile::tempdir().unwrap();
    let files = common::seeded_demo(&dir.path().join("d"), "drive,coastdown,dyno");
    let mut args = vec!["analyze".to_string()];
    args.extend(files.iter().map(|p| p.display().to_string()));
    let o = common::roadlog_ok(&args);
    let text = String::from_utf8_lossy(&o.stdout);
    let listed = text
        .lines()
        .filter(|l| l.trim_start().starts_with("run "))
        .count();
    assert_eq!(listed, 6, "{text}");
    assert!(
        text.contains("coast-down: 6 runs (6 valid), 3 pairs"),
        "{text}"
    );
    assert!(text.contains("not runs:"), "{text}");
    let j = analyze_json(&files);
    let crr = j["coastdown"]["crr"].as_f64().unwrap();
    let truth = Vehicle::default().crr;
    assert!(
        rel(crr, truth) < 0.002,
        "Crr {crr} vs the simulated {truth}"
    );
}

/// `roadlog analyze --json` of some files.
fn analyze_json(files: &[std::path::PathBuf]) -> serde_json::Value {
    let mut args = vec!["analyze".to_string(), "--json".to_string()];
    args.extend(files.iter().map(|p| p.display().to_string()));
    serde_json::from_slice(&common::roadlog_ok(&args).stdout).unwrap()
}
