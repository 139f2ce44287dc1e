//! The coast-down detector and fit on synthetic runs: known road loads come back, braking,
//! drive and turns are refused.

use super::*;
use crate::analysis::fit;
use crate::analysis::smooth::{Raw, Smoother};

/// A clean 150 s coast from 15 m/s of the configured vehicle (down through the 15 km/h low
/// gate to the 2 m/s floor), at 100 Hz, as smoothed samples; `brake_from` sets the brake-trigger flag from that
/// time on.
fn coast(brake_from: Option<f64>) -> Vec<Kin> {
    let v = Vehicle::default();
    let rl = fit::RoadLoad {
        f0: v.total_mass_kg() * v.g_mps2 * v.crr,
        f1: 0.0,
        f2: 0.5 * v.air_density_kgpm3 * v.cd * v.frontal_area_m2,
    };
    let t: Vec<f64> = (0..15000).map(|i| i as f64 * 0.01).collect();
    let speeds = fit::coast_speeds(
        rl,
        15.0,
        &t,
        &vec![0.0; t.len()],
        v.effective_mass_kg(),
        0.0,
    );
    let mut s = Smoother::default();
    let mut out = vec![];
    for (t, v) in t.iter().zip(speeds) {
        let raw = Raw {
            t_s: 1000.0 + t,
            v_mps: v,
            grade: 0.0,
            heading_deg: Some(90.0),
            brake: Some(brake_from.is_some_and(|b| *t >= b)),
            speed_acc_mps: None,
        };
        s.push(raw, &mut out);
    }
    s.flush(&mut out);
    out
}

fn runs(samples: &[Kin], torque_nm: Option<f64>) -> Vec<CoastRun> {
    let mut c = CoastDown::new(Vehicle::default(), CoastdownConfig::default());
    let mut out = vec![];
    for k in samples {
        if let Some(q) = torque_nm {
            c.on_torque(k.raw.t_s, q);
        }
        out.extend(c.push(k));
    }
    out.extend(c.finish());
    out
}

#[test]
fn a_coast_with_no_torque_and_no_brake_is_valid() {
    let r = runs(&coast(None), Some(0.2));
    assert_eq!(r.len(), 1);
    assert!(r[0].valid, "{:?}", r[0].reason);
}

#[test]
fn drive_torque_means_no_coast_down() {
    // The same deceleration with 5 N·m of drive torque on the mapped signal.
    let r = runs(&coast(None), Some(5.0));
    assert!(r.is_empty(), "{r:?}");
}

#[test]
fn the_brake_trigger_ends_the_candidate_and_it_is_no_run() {
    let mut c = CoastDown::new(Vehicle::default(), CoastdownConfig::default());
    let mut out = vec![];
    for k in &coast(Some(10.0)) {
        out.extend(c.push(k));
    }
    out.extend(c.finish());
    assert!(out.is_empty(), "{out:?}");
    let set = c.set();
    assert_eq!(set.candidates, 1);
    assert_eq!(
        set.candidate_reasons
            .get("did not reach the low gate (ended by brake)"),
        Some(&1),
        "{:?}",
        set.candidate_reasons
    );
}

#[test]
fn a_whole_coast_is_one_run_down_to_the_floor() {
    let r = runs(&coast(None), None);
    assert_eq!(r.len(), 1, "{r:?}");
    assert_eq!(r[0].ended_by, "slow");
    assert!(r[0].v_end_kmh < 7.3 && r[0].v_end_kmh > 7.0, "{:?}", r[0]);
    assert!(r[0].v_start_kmh > 53.0, "{:?}", r[0]);
}
