//! Validation of the analyses on simulated sessions (the foundation's simulator: RK4 physics,
//! GNSS speed noise 0.03 m/s at 100 Hz), fed through the same pure stage the daemon runs.

mod common;

use roadlog::core::analysis::setup::{CoastdownConfig, Vehicle};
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
            payload: Payload::Gnss(Box::new(f)),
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

/// The same speed trace and parameters through NREL FASTSim 3.1 (reference numbers committed
/// in fixtures/fastsim/, made by tests/py/fastsim_reference.py) and through roadlog's
/// estimator agree within 1 % on tractive power (mean positive, traction energy) and on RMS.
/// FASTSim has no wind and its own ρ and g: the reference records both and they are used here.
#[test]
fn power_agrees_with_fastsim_within_1_percent() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/fastsim");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("reference.json")).unwrap())
            .unwrap();
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    let vehicle = Vehicle {
        wind_mps: 0.0,
        g_mps2: r["fastsim_g_mps2"].as_f64().unwrap(),
        air_density_kgpm3: r["fastsim_air_density_kgpm3"].as_f64().unwrap(),
        ..Vehicle::default()
    };
    for (k, v) in r["vehicle"].as_object().unwrap() {
        let ours = serde_json::to_value(&vehicle).unwrap()[k].as_f64().unwrap();
        assert_eq!(
            ours,
            v.as_f64().unwrap(),
            "{k}: same parameters as the reference"
        );
    }
    let mut a = Analyses::new(AnalysisSetup {
        vehicle,
        ..Default::default()
    });
    let mut out = vec![];
    let mut ours = vec![];
    for line in trace.lines().skip(1) {
        let f: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let t = T0 + (f[0] * 1e9).round() as u64;
        let fix = roadlog::core::event::GnssFix {
            protocol: "sim".into(),
            utc_ns: Some(t),
            speed_mps: Some(f[1]),
            grade: Some(f[2]),
            ..Default::default()
        };
        let env = Envelope {
            t_mono_ns: t,
            log_time_ns: t,
            source_time_ns: Some(t),
            payload: Payload::Gnss(Box::new(fix)),
        };
        a.on_envelope(&env, &mut out);
        ours.append(&mut out);
    }
    a.finish(&mut out);
    ours.append(&mut out);
    // All samples, idle included, as FASTSim averages (the report's `power` leaves the
    // trailing idle out, being the drive cycle's micro-trips).
    let p = ours
        .iter()
        .rev()
        .find_map(|o| match o {
            Output::PowerStats(s) => Some(s.clone()),
            _ => None,
        })
        .unwrap();
    let theirs: Vec<f64> = r["pwr_tractive_kw"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let samples: Vec<f64> = ours
        .iter()
        .filter_map(|o| match o {
            Output::Power(s) => Some(s.power_kw),
            _ => None,
        })
        .collect();
    assert_eq!(samples.len(), theirs.len());
    // FASTSim has no standstill rule: below the 1 km/h idle threshold roadlog sees no
    // tractive demand (rolling resistance acts only when rolling), FASTSim a little. The mean
    // over the time P > 0 depends on which samples count as positive, so it is compared with
    // FASTSim's samples taken where roadlog's vehicle moves (each sample weighs the same:
    // the trace is evenly spaced); the other figures are unaffected within 1 %.
    let speeds: Vec<f64> = ours
        .iter()
        .filter_map(|o| match o {
            Output::Power(s) => Some(s.speed_mps),
            _ => None,
        })
        .collect();
    let moving: Vec<f64> = theirs
        .iter()
        .zip(&speeds)
        .filter(|(p, v)| **v >= 1.0 / 3.6 && **p > 0.0)
        .map(|(p, _)| *p)
        .collect();
    let fastsim_mean_positive_moving = moving.iter().sum::<f64>() / moving.len() as f64;
    eprintln!(
        "mean_positive_kw: FASTSim {:.4} over all its positive samples, {fastsim_mean_positive_moving:.4} over those where roadlog's vehicle moves",
        r["mean_positive_kw"].as_f64().unwrap()
    );
    for (name, mine, fs) in [
        ("rms_kw", p.rms_kw.unwrap(), r["rms_kw"].as_f64().unwrap()),
        (
            "rms_positive_kw",
            p.rms_positive_kw.unwrap(),
            r["rms_positive_kw"].as_f64().unwrap(),
        ),
        (
            "mean_positive_kw",
            p.mean_positive_kw.unwrap(),
            fastsim_mean_positive_moving,
        ),
        (
            "energy_traction_wh",
            p.energy_traction_wh,
            r["energy_traction_wh"].as_f64().unwrap(),
        ),
    ] {
        eprintln!(
            "{name}: roadlog {mine:.4}, FASTSim {fs:.4} ({:+.3} %)",
            (mine / fs - 1.0) * 100.0
        );
        assert!(rel(mine, fs) < 0.01, "{name}: {mine} vs FASTSim {fs}");
    }
    // Sample by sample (FASTSim's step i covers t[i-1]..t[i]; ours is at t[i]): the typical
    // difference is small against the RMS.
    let mad = samples
        .iter()
        .zip(&theirs)
        .map(|(a, b)| (a - b).abs())
        .sum::<f64>()
        / samples.len() as f64;
    eprintln!("mean |difference| per sample {mad:.4} kW");
    assert!(mad < 0.02 * p.rms_kw.unwrap(), "{mad}");
}

/// `export --format cycle-csv` writes the drive cycle at 1 Hz: one row per second of the
/// micro-trips (and a ramp to rest where one is cut on the move), and its integral is the
/// cycle's distance.
#[test]
fn cycle_csv_export_is_the_1hz_drive_cycle() {
    let fx = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/sim-drive-60s.mcap");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cycle.csv");
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_roadlog"))
        .args(["export", "--format", "cycle-csv", "--out"])
        .arg(&out)
        .arg(&fx)
        .status()
        .unwrap();
    assert!(st.success());
    let text = std::fs::read_to_string(&out).unwrap();
    let rows: Vec<(u64, f64)> = text
        .lines()
        .skip(1)
        .map(|l| {
            let (t, v) = l.split_once(',').unwrap();
            (t.parse().unwrap(), v.parse().unwrap())
        })
        .collect();
    assert_eq!(text.lines().next(), Some("time_s,speed_kmh"));
    // The fixture's one micro-trip is 60 s, cut by the end of the file on the move: it is
    // ended on the 1.5 m/s² ramp to a stop (issue 34; it dropped to rest in one second).
    let ramp = roadlog::core::analysis::cycle_schedule::TRUNCATED_RAMP_MPS2;
    let last_moving = rows[59].1 / 3.6;
    assert!(
        last_moving > ramp,
        "the fixture ends on the move: {last_moving} m/s"
    );
    let ramp_s = (last_moving / ramp).ceil() as usize;
    assert!(
        (60 + ramp_s - 1..=60 + ramp_s + 1).contains(&rows.len()),
        "{}",
        rows.len()
    );
    assert_eq!(rows.last().map(|r| r.1), Some(0.0));
    for w in rows[59..].windows(2) {
        assert!((w[0].1 - w[1].1) / 3.6 <= ramp + 0.01, "{w:?}");
    }
    assert!(rows.iter().enumerate().all(|(i, r)| r.0 == i as u64));
    let km: f64 = rows.iter().map(|r| r.1 / 3600.0).sum();
    let rep = roadlog::offline::session::analyze_files(&[fx], None)
        .unwrap()
        .report;
    let d = rep.drive_cycle.unwrap().distance_km;
    assert!((km - d).abs() / d < 0.03, "{km} vs {d}");
}

/// config/foxglove-layout.json: every panel in the layout tree has a config, and every topic
/// and message path it names is a channel (and, for paths, a field) the demo records.
#[test]
fn foxglove_layout_names_only_recorded_channels_and_fields() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/foxglove-layout.json"),
    )
    .unwrap();
    let layout: serde_json::Value = serde_json::from_str(&text).unwrap();
    fn leaves(v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::String(s) => out.push(s.clone()),
            serde_json::Value::Object(m) => {
                leaves(&m["first"], out);
                leaves(&m["second"], out);
            }
            _ => panic!("bad layout node {v}"),
        }
    }
    let mut panels = vec![];
    leaves(&layout["layout"], &mut panels);
    let configs = layout["configById"].as_object().unwrap();
    assert_eq!(panels.len(), configs.len());
    for p in &panels {
        assert!(configs.contains_key(p), "{p} has no config");
        // Foxglove reads a panel's title from `foxglovePanelTitle` (a `title` key is ignored).
        let c = &configs[p];
        assert!(
            c.get("title").is_none(),
            "{p}: `title` is not Foxglove's key"
        );
        if p.starts_with("Plot!") {
            assert!(
                c["foxglovePanelTitle"].is_string(),
                "{p} has no foxglovePanelTitle"
            );
        }
    }
    // Topics and fields of a short demo recording (drive, coast-down and dyno).
    let dir = tempfile::tempdir().unwrap();
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_roadlog"))
        .args([
            "demo",
            "--quiet",
            "--no-live",
            "--speedup",
            "max",
            "--parts",
            "coastdown,dyno",
            "--coast-runs",
            "2",
            "--out",
        ])
        .arg(dir.path())
        .status()
        .unwrap();
    assert!(st.success());
    let file = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap();
    // The last message of each topic as JSON (the last coast-down set has its guidance).
    let mut values: std::collections::BTreeMap<String, serde_json::Value> = Default::default();
    let f = std::fs::File::open(&file).unwrap();
    for m in mcap::io::MessageReader::new(std::io::BufReader::new(f)) {
        let m = m.unwrap();
        let topic = m.channel.topic.clone();
        let layout = m.channel.schema.as_ref().and_then(|s| {
            roadlog::core::codec::channel_layout(
                &topic,
                &m.channel.message_encoding,
                &s.name,
                &s.data,
            )
        });
        let v = match roadlog::core::codec::decode_in(&topic, layout.as_ref(), &m.data) {
            Some(roadlog::core::event::Payload::Gnss(f)) => serde_json::to_value(f).unwrap(),
            Some(roadlog::core::event::Payload::CanSignals(s)) => {
                serde_json::to_value(&s.signals).unwrap()
            }
            Some(roadlog::core::event::Payload::Analysis(o)) => serde_json::to_value(o).unwrap(),
            _ => serde_json::json!({}),
        };
        values.insert(topic, v);
    }
    for (id, cfg) in configs {
        let mut paths: Vec<String> = cfg["paths"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|p| p["value"].as_str().unwrap().to_string())
            .collect();
        paths.extend(cfg["topicPath"].as_str().map(str::to_string));
        paths.extend(cfg["followTopic"].as_str().map(str::to_string));
        for p in paths {
            // Topics hold no '.': the rest is a path of fields, e.g. `.guidance.advice`.
            let (topic, fields) = match p.split_once('.') {
                Some((t, f)) => (t.to_string(), f.split('.').collect::<Vec<_>>()),
                None => (p.clone(), vec![]),
            };
            let mut v = values
                .get(&topic)
                .unwrap_or_else(|| panic!("{id}: {topic} is not recorded"));
            for f in fields {
                v = v
                    .get(f)
                    .unwrap_or_else(|| panic!("{id}: {topic} has no field {p}: {v}"));
            }
        }
    }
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

/// Battery sizing against a hand calculation on `fixtures/hand-cycle.csv` (10 s idle, 10 s
/// at +1 m/s² to 10 m/s, 600 s at 10 m/s, 10 s at −1 m/s², 10 s idle), imported and analysed
/// by the binary with a `[battery]` table: the wheel energies are integrated here from the
/// study's road-load equation on the same profile, then taken through the efficiencies.
#[test]
fn battery_sizing_matches_a_hand_calculation_on_a_fixture() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("hand.mcap");
    let csv = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/hand-cycle.csv");
    common::roadlog_ok([
        "import".as_ref(),
        csv.as_os_str(),
        "--out".as_ref(),
        mcap.as_os_str(),
    ]);
    let cfg = dir.path().join("roadlog.toml");
    std::fs::write(
        &cfg,
        "[battery]\ndaily_km = 80\nusable_dod = 0.9\nend_of_life_capacity = 0.75\nregen_share = 0.5\n\
         controller_efficiency = 0.96\nmotor_efficiency = 0.88\npack_kwh = 7.2\nvoltage_v = 51.2\n",
    )
    .unwrap();
    let out = common::roadlog_ok([
        "analyze".as_ref(),
        "--json".as_ref(),
        "--config".as_ref(),
        cfg.as_os_str(),
        mcap.as_os_str(),
    ]);
    let rep: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let b = &rep["battery"];
    // By hand: the study's vehicle (Table 2) with its 2 m/s head wind.
    let v = Vehicle::default();
    let (m, m_eff) = (v.total_mass_kg(), v.effective_mass_kg());
    let road = |u: f64| {
        m * v.g_mps2 * v.crr
            + 0.5 * v.air_density_kgpm3 * v.cd * v.frontal_area_m2 * (u + 2.0).powi(2)
    };
    let (mut pull_j, mut brake_j, mut dist_m) = (0.0, 0.0, 0.0);
    let dt = 1e-3;
    for (a, secs, u0) in [(1.0, 10.0, 0.0), (0.0, 600.0, 10.0), (-1.0, 10.0, 10.0)] {
        let mut t = 0.0;
        while t < secs {
            let u = u0 + a * (t + dt / 2.0);
            let p = (road(u) + m_eff * a) * u;
            if p > 0.0 {
                pull_j += p * dt
            } else {
                brake_j -= p * dt
            }
            dist_m += u * dt;
            t += dt;
        }
    }
    let km = dist_m / 1000.0;
    let eta = v.driveline_efficiency * 0.88 * 0.96;
    let wh_per_km = (pull_j / eta - brake_j * 0.5 * eta) / 3600.0 / km;
    let capacity = wh_per_km * 80.0 / 1000.0 / (0.9 * 0.75);
    let f = |k: &str| b[k].as_f64().unwrap_or_else(|| panic!("battery.{k}: {b}"));
    eprintln!(
        "by hand: {:.2} km, traction {:.2} Wh/km, braking {:.2} Wh/km, battery {:.2} Wh/km, {:.3} kWh; roadlog: {b}",
        km,
        pull_j / 3600.0 / km,
        brake_j / 3600.0 / km,
        wh_per_km,
        capacity
    );
    let close = |k: &str, want: f64, tol: f64| {
        assert!(
            (f(k) - want).abs() <= tol * want.abs(),
            "battery.{k} = {} vs {want} by hand",
            f(k)
        );
    };
    close("distance_km", km, 0.01);
    close("wheel_traction_wh_per_km", pull_j / 3600.0 / km, 0.01);
    close("wheel_braking_wh_per_km", brake_j / 3600.0 / km, 0.05);
    close(
        "regenerated_wh_per_km",
        brake_j * 0.5 * eta / 3600.0 / km,
        0.05,
    );
    close("battery_wh_per_km", wh_per_km, 0.01);
    close("daily_energy_kwh", wh_per_km * 80.0 / 1000.0, 0.01);
    close("capacity_kwh", capacity, 0.01);
    close("capacity_ah", capacity * 1000.0 / 51.2, 0.01);
    close("range_km", 7.2 * 0.9 * 1000.0 / wh_per_km, 0.01);
    close(
        "range_end_of_life_km",
        7.2 * 0.75 * 0.9 * 1000.0 / wh_per_km,
        0.01,
    );
    // The peak is pulling away at 10 m/s: (F_road + m_eff·a)·v / η; the 1.3 s local cubic
    // follows the step from +1 m/s² to 0 there closely, overshooting it by under 1 %.
    let peak = (road(10.0) + m_eff) * 10.0 / eta / 1000.0;
    assert!(
        (0.98 * peak..=1.02 * peak).contains(&f("battery_peak_kw")),
        "peak {} vs {peak}",
        f("battery_peak_kw")
    );
    close("c_rate_peak", f("battery_peak_kw") / capacity, 0.01);
    assert_eq!(f("pack_kwh"), 7.2);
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
