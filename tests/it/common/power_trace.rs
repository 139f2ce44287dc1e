//! roadlog's power estimator over a real trace's fixes (through the derive stage and the
//! analyses, as `analyze` runs them), and the stated vehicle of the real-trace references
//! (`tests/py/real_trace_reference.py`).

use roadlog::core::analysis::setup::Vehicle;
use roadlog::core::analysis::{Analyses, AnalysisSetup, Output};
use roadlog::core::derive::Derive;
use roadlog::core::event::{Envelope, GnssFix, Payload};
use roadlog::core::results::PowerSample;

/// The vehicle of the references: a 1 000 kg race car with driver, still air, g 9.81 and
/// air density 1.2 (the zero-phase reference's; the FASTSim comparison passes FASTSim's).
pub fn stated_vehicle(r: &serde_json::Value) -> Vehicle {
    let num = |k: &str| r["vehicle"][k].as_f64().unwrap_or_else(|| panic!("{k}"));
    Vehicle {
        name: "stated race car".into(),
        mass_vehicle_kg: num("mass_vehicle_kg"),
        mass_payload_kg: num("mass_payload_kg"),
        crr: num("crr"),
        cd: num("cd"),
        frontal_area_m2: num("frontal_area_m2"),
        wheel_radius_m: num("wheel_radius_m"),
        rotational_inertia_factor: num("rotational_inertia_factor"),
        wind_mps: num("wind_mps"),
        g_mps2: 9.81,
        air_density_kgpm3: 1.2,
        ..Vehicle::default()
    }
}

/// The analyses with `setup`, finished, over `fixes` (each logged at its UTC), and every
/// output they gave; with the daemon's derived distance and grade when `derive` (a fix's
/// own grade stays otherwise).
pub fn analyses_over(
    setup: AnalysisSetup,
    fixes: impl IntoIterator<Item = GnssFix>,
    derive: bool,
) -> (Analyses, Vec<Output>) {
    let mut a = Analyses::new(setup);
    let mut d = Derive::default();
    let (mut out, mut all) = (vec![], vec![]);
    for mut f in fixes {
        let t = f.utc_ns.expect("each fix has its UTC");
        if derive {
            d.apply(&mut f, t);
        }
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
    (a, all)
}

/// The power samples of `fixes` (each with its UTC) and the statistics over all of them:
/// (samples, RMS kW, traction energy Wh).
pub fn power_over(fixes: Vec<GnssFix>, v: Vehicle) -> (Vec<PowerSample>, f64, f64) {
    let setup = AnalysisSetup {
        vehicle: v,
        ..Default::default()
    };
    let (_, all) = analyses_over(setup, fixes, true);
    let stats = all
        .iter()
        .rev()
        .find_map(|o| match o {
            Output::PowerStats(s) => Some(s.clone()),
            _ => None,
        })
        .expect("power statistics at the end");
    let samples = all
        .into_iter()
        .filter_map(|o| match o {
            Output::Power(p) => Some(p),
            _ => None,
        })
        .collect();
    (
        samples,
        stats.rms_kw.unwrap_or(0.0),
        stats.energy_traction_wh,
    )
}

/// Percent off `b`.
pub fn off_pct(a: f64, b: f64) -> f64 {
    (a / b - 1.0) * 100.0
}
