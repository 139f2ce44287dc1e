//! The power estimator on a real GNSS trace (issue 19, item 4): `fixtures/road-america-run05.vbo`
//! (a real Racelogic Video VBOX HD2, 25 Hz, 223 s, 0–265 km/h) through roadlog's own `.vbo`
//! decoder, derive stage and analyses, against the reference numbers made by
//! `tests/py/real_trace_reference.py` (committed in `fixtures/real-trace/`): NREL FASTSim
//! 3.1 on the same trace, zero-phase filtered and resampled to 10 Hz, for the same stated
//! vehicle; and a zero-phase reference acceleration (4th-order Butterworth low-pass at 1 Hz,
//! run forwards and backwards over the whole trace).

use crate::common;

use common::power_trace::{off_pct, power_over, stated_vehicle};
use roadlog::core::analysis::setup::Vehicle;
use std::path::Path;

fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name)
}

fn reference() -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(fixture("real-trace/reference.json")).unwrap())
        .unwrap()
}

/// The trace's power samples and the statistics over all of them.
fn roadlog_on(name: &str, v: Vehicle) -> (Vec<roadlog::core::results::PowerSample>, f64, f64) {
    let bytes = std::fs::read(fixture(name)).unwrap();
    let file = roadlog::core::decode::vbo::parse(&bytes);
    assert_eq!(file.malformed_rows, 0);
    power_over(file.fixes, v)
}

/// RMS tractive power and traction energy within 1 % of the zero-phase reference (a
/// 4th-order Butterworth low-pass at 1 Hz, forwards and backwards, of the speed) on both real
/// Road America traces.
#[test]
fn power_on_real_traces_is_within_one_percent_of_the_zero_phase_reference() {
    let r = reference();
    for (name, file) in [
        ("run05", "road-america-run05.vbo"),
        ("run01", "road-america-run01.vbo"),
    ] {
        let z = &r["zero_phase"][name];
        let (_, rms, energy) = roadlog_on(file, stated_vehicle(&r));
        let want = |k: &str| z[k].as_f64().unwrap_or_else(|| panic!("{name} {k}"));
        let (d_rms, d_e) = (
            off_pct(rms, want("rms_kw")),
            off_pct(energy, want("energy_traction_wh")),
        );
        eprintln!(
            "{name}: RMS {rms:.2} kW ({d_rms:+.2} % off the zero-phase reference), traction {energy:.1} Wh ({d_e:+.2} %)"
        );
        assert!(d_rms.abs() <= 1.0, "{name}: RMS {d_rms:+.2} %");
        assert!(d_e.abs() <= 1.0, "{name}: traction energy {d_e:+.2} %");
    }
}

#[test]
fn power_on_a_real_trace_agrees_with_fastsim_and_a_zero_phase_reference() {
    let r = reference();
    let fs = &r["fastsim_filtered"];
    let raw = &r["fastsim_raw"];
    let num = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k}"));
    let rv = &r["vehicle"];
    // The stated vehicle, with FASTSim's own g and air density (it has no setting for them).
    let vehicle = Vehicle {
        name: "stated race car".into(),
        mass_vehicle_kg: num(rv, "mass_vehicle_kg"),
        mass_payload_kg: num(rv, "mass_payload_kg"),
        crr: num(rv, "crr"),
        cd: num(rv, "cd"),
        frontal_area_m2: num(rv, "frontal_area_m2"),
        wheel_radius_m: num(rv, "wheel_radius_m"),
        rotational_inertia_factor: num(rv, "rotational_inertia_factor"),
        wind_mps: num(rv, "wind_mps"),
        g_mps2: num(fs, "fastsim_g_mps2"),
        air_density_kgpm3: num(fs, "fastsim_air_density_kgpm3"),
        ..Vehicle::default()
    };
    let (samples, rms, energy) = roadlog_on("road-america-run05.vbo", vehicle);
    assert_eq!(
        samples.len() as u64,
        num(&r, "rows") as u64,
        "one sample per row"
    );
    let rel = off_pct;
    eprintln!(
        "RMS power: roadlog {rms:.2} kW, FASTSim on the zero-phase trace {:.2} kW ({:+.2} %), on the raw trace {:.2} kW ({:+.2} %)",
        num(fs, "rms_kw"),
        rel(rms, num(fs, "rms_kw")),
        num(raw, "rms_kw"),
        rel(rms, num(raw, "rms_kw")),
    );
    eprintln!(
        "traction energy: roadlog {energy:.1} Wh, FASTSim zero-phase {:.1} Wh ({:+.2} %), raw {:.1} Wh ({:+.2} %)",
        num(fs, "energy_traction_wh"),
        rel(energy, num(fs, "energy_traction_wh")),
        num(raw, "energy_traction_wh"),
        rel(energy, num(raw, "energy_traction_wh")),
    );
    let rms_off = rel(rms, num(fs, "rms_kw"));
    let energy_off = rel(energy, num(fs, "energy_traction_wh"));
    // Acceleration against the zero-phase reference, sample by sample (same row times).
    let reference = std::fs::read_to_string(fixture("real-trace/accel-reference.csv")).unwrap();
    let a_ref: Vec<f64> = reference
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert_eq!(a_ref.len(), samples.len());
    let t0 = samples[0].t_s;
    let (mut sum2, mut sum2_ref, mut n) = (0.0, 0.0, 0.0);
    for (p, (line, a)) in samples.iter().zip(reference.lines().skip(1).zip(&a_ref)) {
        let t: f64 = line.split(',').next().unwrap().parse().unwrap();
        assert!(
            (p.t_s - t0 - t).abs() < 1e-3,
            "row times {} vs {t}",
            p.t_s - t0
        );
        // The first and last second: each filter's edge, not the trace.
        if t < 1.0 || t > num(&r, "duration_s") - 1.0 {
            continue;
        }
        sum2 += (p.accel_mps2 - a).powi(2);
        sum2_ref += a * a;
        n += 1.0;
    }
    let noise = (sum2 / n).sqrt();
    let signal = (sum2_ref / n).sqrt();
    eprintln!(
        "acceleration: RMS of a − a_ref {noise:.3} m/s² against an RMS acceleration of {signal:.3} m/s² ({:.1} %)",
        noise / signal * 100.0
    );
    assert!(noise < 0.1 * signal, "acceleration noise {noise} m/s²");
    // Measured with the 1.3 s local cubic: RMS +0.00 %, energy −0.04 % (the 1 s local
    // linear fit gave −2.05 % and −1.5 %: docs/analyses.md).
    assert!(rms_off.abs() < 1.0, "RMS {rms_off:+.2} % off FASTSim");
    assert!(
        energy_off.abs() < 1.0,
        "traction energy {energy_off:+.2} % off FASTSim"
    );
}
