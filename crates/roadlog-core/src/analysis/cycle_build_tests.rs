//! Tests of the drive-cycle builder.

use super::*;

/// A micro-trip: `idle` s at rest, ramp at 1 m/s² to `v`, hold, brake at 1 m/s² to 0.
fn trip(idle: usize, v: f64, hold: usize) -> Vec<f64> {
    let mut s = vec![0.0; idle];
    let ramp = v.ceil() as usize;
    s.extend((1..=ramp).map(|i| (i as f64).min(v)));
    s.extend(std::iter::repeat_n(v, hold));
    s.extend((0..ramp).rev().map(|i| (i as f64).min(v)));
    s
}

#[test]
fn sums_of_a_known_trace() {
    // 10 s idle, 0→5 m/s in 5 s, 20 s at 5 m/s, 5→0 in 5 s.
    let v = trip(10, 5.0, 20);
    let s = Sums::of(&v);
    let st = s.stats();
    assert_eq!(st.duration_s, v.len() as f64);
    assert!((st.distance_km * 1000.0 - v.iter().sum::<f64>()).abs() < 1e-9);
    assert_eq!(s.stops, 1);
    assert!((st.max_speed_kmh - 18.0).abs() < 1e-9);
    // Idle: the 10 leading zeros and the final 0.
    assert_eq!(s.idle_s, 11.0);
    assert!((st.safd.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    // PKE: 25 (m/s)² over the distance.
    assert!((st.pke_mps2.unwrap() - 25.0 / s.distance_m).abs() < 1e-12);
    // Additivity: two copies sum to the trace of both.
    let mut two = s.clone();
    two.add(&s);
    let both = Sums::of(&[v.clone(), v].concat());
    assert_eq!(two.duration_s, both.duration_s);
    assert_eq!(two.stops, both.stops);
    assert!((two.pke - both.pke).abs() < 1e-9);
}

fn offered() -> Vec<Trip> {
    // 30 slow, 20 medium, 10 fast micro-trips of varied lengths.
    let mut t = vec![];
    for i in 0..60 {
        let (v, hold) = match i % 6 {
            0..=2 => (2.0, 60 + 7 * i),
            3 | 4 => (4.5, 80 + 5 * i),
            _ => (11.0, 100 + 3 * i),
        };
        t.push(Trip {
            ramped: false,
            source: format!("f{}", i / 20),
            start_s: i as f64 * 100.0,
            start_utc_s: None,
            speeds: trip(10 + i % 7, v, hold),
        });
    }
    t
}

#[test]
fn class_shares_and_statistics_follow_the_data() {
    let trips = offered();
    let cfg = CycleConfig::default();
    let b = build(&trips, &cfg, 3600.0, 7).unwrap();
    for (c, (x, y)) in b
        .class_share_cycle
        .iter()
        .zip(&b.class_share_data)
        .enumerate()
    {
        assert!((x - y).abs() < 0.08, "class {c}: cycle {x:.3} data {y:.3}");
    }
    let rel = |a: f64, b: f64| (a - b).abs() / b;
    assert!(rel(b.cycle.mean_speed_kmh, b.data.mean_speed_kmh) < 0.05);
    assert!(rel(b.cycle.idle_share, b.data.idle_share) < 0.05);
    assert!(rel(b.cycle.duration_s, 3600.0) < 0.1);
    assert!(b.score <= b.first_score);
    // The same seed gives the same cycle; another seed may not.
    assert_eq!(build(&trips, &cfg, 3600.0, 7).unwrap().chosen, b.chosen);
    let mut uniq = b.chosen.clone();
    uniq.sort();
    uniq.dedup();
    assert_eq!(uniq.len(), b.chosen.len(), "a micro-trip used twice");
}

#[test]
fn classes_by_mean_speed_and_config_checks() {
    let c = CycleConfig::default();
    assert_eq!(c.class_of(5.0), 0);
    assert_eq!(c.class_of(10.0), 1);
    assert_eq!(c.class_of(29.9), 2);
    assert_eq!(c.class_of(80.0), 3);
    assert!(c.problems().is_empty());
    let bad = CycleConfig {
        classes: vec![
            TrafficClass {
                name: "a".into(),
                below_kmh: Some(20.0),
            },
            TrafficClass {
                name: "b".into(),
                below_kmh: Some(10.0),
            },
        ],
        ..CycleConfig::default()
    };
    assert_eq!(bad.problems().len(), 1, "{:?}", bad.problems());
    assert!(build(&[], &c, 100.0, 1).is_none());
}
