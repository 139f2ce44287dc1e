//! Validation of the analyses beside the coast-down (`coastdown.rs`): power against FASTSim,
//! the drive-cycle CSV, the Foxglove layout, the battery sizing by hand.

use crate::common;

use common::rel;
use roadlog::core::analysis::setup::Vehicle;
use roadlog::core::analysis::{AnalysisSetup, Output};

const T0: u64 = 1_765_000_000_000_000_000;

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
    let fixes = trace.lines().skip(1).map(|line| {
        let f: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let t = T0 + (f[0] * 1e9).round() as u64;
        roadlog::core::event::GnssFix {
            protocol: "sim".into(),
            utc_ns: Some(t),
            speed_mps: Some(f[1]),
            grade: Some(f[2]),
            ..Default::default()
        }
    });
    let setup = AnalysisSetup {
        vehicle,
        ..Default::default()
    };
    // The trace's own grade: FASTSim is given it.
    let (_, ours) = common::power_trace::analyses_over(setup, fixes, false);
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
