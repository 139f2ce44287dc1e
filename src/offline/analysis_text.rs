//! The analysis of recordings as text, as `roadlog analyze` prints it: the drive cycle and
//! Table 1, power, coast-down (runs, wind, guidance), dyno, motor, battery, and the replay
//! check. Every number goes through `core::numbers`.

use crate::core::analysis::Report;
use crate::offline::format::{count, f1_warning, value as opt, value_ci};
use crate::offline::session::Analysis;
use std::fmt::Write;
use std::path::PathBuf;

/// `writeln!` into a `String`, which cannot fail.
macro_rules! say {
    ($out:expr) => {{
        let _ = writeln!($out);
    }};
    ($out:expr, $($arg:tt)*) => {{
        let _ = writeln!($out, $($arg)*);
    }};
}

/// The analysis of `files` as `roadlog analyze` prints it.
pub fn text(r: &Analysis, files: &[PathBuf]) -> String {
    let mut out = String::new();
    let out_ = &mut out;
    let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    say!(out_, "roadlog analyze: {}", names.join(", "));
    say!(out_, "vehicle: {}", r.setup.vehicle.name);
    let rep = &r.report;
    drive_cycle(rep, out_);
    power(rep, out_);
    coastdown(rep, out_);
    dyno(rep, out_);
    say!(out_, "motor: {}", rep.motor.verdict);
    battery(rep, out_);
    if let Some(k) = &r.check {
        say!(
            out_,
            "replay check: {} recorded analysis messages, {} recomputed, {} differ{}",
            k.recorded,
            k.recomputed,
            k.differing,
            k.first_difference
                .as_ref()
                .map_or(String::new(), |d| format!(" (first: {d})"))
        );
        if let Some(s) = &k.skipped {
            say!(out_, "replay check: {s}");
        }
    }
    out
}

/// The drive cycle and Table 1.
fn drive_cycle(rep: &Report, out: &mut String) {
    match &rep.drive_cycle {
        Some(c) => {
            say!(
                out,
                "drive cycle: {} micro-trips, {:.1} min, {:.2} km, max {:.1} km/h, mean {:.1} km/h ({} coast-down micro-trips left out)",
                c.microtrips.iter().filter(|m| !m.coastdown).count(),
                c.duration_s / 60.0,
                c.distance_km,
                c.max_speed_kmh,
                c.mean_speed_kmh,
                c.excluded_coastdown_microtrips
            );
            say!(
                out,
                "  #   start_s  dur_s  dist_m  max_kmh mean_kmh run_kmh idle acc  cru  crp  dec  RPA   PKE"
            );
            for m in &c.microtrips {
                say!(
                    out,
                    "  {:<3} {:>7.1} {:>6.1} {:>7.1} {:>7.1} {:>7.1} {:>7} {:>4.2} {:>4.2} {:>4.2} {:>4.2} {:>4.2} {:>5} {:>5}{}",
                    m.index,
                    m.start_s,
                    m.duration_s,
                    m.distance_m,
                    m.max_speed_kmh,
                    m.mean_speed_kmh,
                    m.running_speed_kmh
                        .map_or("-".into(), |v| format!("{v:.1}")),
                    m.idle_share,
                    m.accel_share,
                    m.cruise_share,
                    m.creep_share,
                    m.decel_share,
                    m.rpa_mps2.map_or("-".into(), |v| format!("{v:.3}")),
                    m.pke_mps2.map_or("-".into(), |v| format!("{v:.3}")),
                    if m.coastdown { "  coast-down" } else { "" }
                );
            }
        }
        None => say!(out, "drive cycle: no micro-trip"),
    }
}

/// The power statistics.
fn power(rep: &Report, out: &mut String) {
    match &rep.power {
        Some(p) => say!(
            out,
            "power ({}): RMS {} (P>=0: {}), peak {}, mean positive {}, traction {:.1} Wh, braking {:.1} Wh, peak wheel torque {}",
            rep.power_scope,
            opt(p.rms_kw, 2, "kW"),
            opt(p.rms_positive_kw, 2, "kW"),
            opt(p.peak_kw, 2, "kW"),
            opt(p.mean_positive_kw, 2, "kW"),
            p.energy_traction_wh,
            p.energy_braking_wh,
            opt(p.peak_wheel_torque_nm, 1, "N·m")
        ),
        None => say!(out, "power: no GNSS speed"),
    }
}

/// The battery sizing.
fn battery(rep: &Report, out: &mut String) {
    let Some(b) = &rep.battery else {
        say!(out, "battery: not sized: no drive cycle in the recordings");
        return;
    };
    say!(
        out,
        "battery: {:.1} Wh/km at the battery ({:.1} Wh/km traction at the wheel, {:.1} regenerated); {:.0} km a day: {:.2} kWh = {:.0} Ah at {} V ({} usable, {} left at end of life); C-rate {} peak, {} RMS; a {:.2} kWh pack: {} new, {} at end of life",
        b.battery_wh_per_km,
        b.wheel_traction_wh_per_km,
        b.regenerated_wh_per_km,
        b.daily_km,
        b.capacity_kwh,
        b.capacity_ah,
        b.voltage_v,
        b.usable_dod,
        b.end_of_life_capacity,
        opt(b.c_rate_peak, 2, "C"),
        opt(b.c_rate_rms, 2, "C"),
        b.pack_kwh,
        opt(b.range_km, 0, "km"),
        opt(b.range_end_of_life_km, 0, "km"),
    );
    say!(out, "  efficiencies: {}", b.efficiency);
    for r in &rep.sensitivity {
        say!(
            out,
            "  {:<5} {:+.0} % ({}): RMS {} ({}), {} at the battery ({})",
            r.parameter,
            r.change_pct,
            match r.parameter.as_str() {
                "mass" => format!("{:.0} kg", r.value),
                "wind" => format!("{:.2} m/s", r.value),
                _ => format!("{:.4}", r.value),
            },
            opt(r.rms_kw, 3, "kW"),
            opt(r.rms_change_pct, 2, "%"),
            opt(r.battery_wh_per_km, 1, "Wh/km"),
            opt(r.battery_wh_per_km_change_pct, 2, "%"),
        );
    }
}

/// The coast-down set, its runs, and the candidates that were not runs (counted by reason).
fn coastdown(rep: &Report, out: &mut String) {
    let c = &rep.coastdown;
    say!(
        out,
        "coast-down: {} runs ({} valid), {}; f0 {}, f1 {}, f2 {}; Crr {}, Cd {}; precision {}; {}",
        c.runs.len(),
        c.set.valid_runs,
        count(c.set.pairs as u64, "pair"),
        opt(c.set.f0_n, 2, "N"),
        opt(c.set.f1_n_per_mps, 3, "N/(m/s)"),
        opt(c.set.f2_n_per_mps2, 4, "N/(m/s)²"),
        value_ci(c.set.crr, c.set.crr_ci95, 5),
        value_ci(c.set.cd, c.set.cd_ci95, 4),
        opt(c.set.precision_pct, 2, "%"),
        if c.set.accepted {
            "accepted"
        } else {
            "not accepted"
        }
    );
    say!(out, "  {}", wind_and_grade(&c.set));
    if let Some(w) = f1_warning(&c.set) {
        say!(out, "  warning: {w}");
    }
    if let Some(g) = c.set.guidance.as_ref().filter(|_| !c.runs.is_empty()) {
        say!(out, "  guidance: {}", g.advice);
    }
    for run in &c.runs {
        say!(
            out,
            "  run {:<3} {:>7.1}–{:<7.1} s {:>5.1}→{:<5.1} km/h heading {:>5} {}",
            run.index,
            run.start_s,
            run.end_s,
            run.v_start_kmh,
            run.v_end_kmh,
            run.heading_deg.map_or("-".into(), |h| format!("{h:.0}°")),
            if run.valid {
                "valid".to_string()
            } else {
                format!("invalid: {}", run.reason)
            }
        );
    }
    let others: usize = c.set.candidate_reasons.values().sum();
    if others > 0 {
        let why: Vec<String> = c
            .set
            .candidate_reasons
            .iter()
            .map(|(why, n)| format!("{n} {why}"))
            .collect();
        say!(
            out,
            "  {} not runs: {} (candidate_reasons in --json)",
            count(others as u64, "candidate"),
            why.join(", ")
        );
    }
}

/// The along-road wind the pairs show and where the grade came from, in one line.
fn wind_and_grade(s: &crate::core::analysis::coastdown::CoastSet) -> String {
    let wind = match (s.wind_mps, s.wind_heading_deg) {
        (Some(w), h) => format!(
            "wind along the road {} m/s (a head wind on {}), f2·w² taken out of f0",
            s.wind_ci95_mps.map_or_else(
                || crate::core::numbers::fixed(w, 2),
                |c| crate::core::numbers::plus_minus(w, c)
            ),
            h.map_or("the first run's heading".into(), |h| format!("{h:.0}°")),
        ),
        (None, _) => "wind not estimated (no pair): f2·w² is in f0".to_string(),
    };
    format!(
        "{wind}; grade {}",
        if s.grade.is_empty() {
            "measured"
        } else {
            &s.grade
        }
    )
}

/// The dyno peak and the peak per gear.
fn dyno(rep: &Report, out: &mut String) {
    match &rep.dyno {
        Some(d) => {
            say!(
                out,
                "dyno: peak {:.2} N·m at {:.0} rpm; gears {}",
                d.peak_torque_nm,
                d.peak_torque_rpm,
                d.gear_source
            );
            for g in &d.gears {
                say!(
                    out,
                    "  gear {}: peak {:.2} N·m at {:.0} rpm{}",
                    g.gear,
                    g.peak_torque_nm,
                    g.peak_torque_rpm,
                    g.ratio.map_or(String::new(), |r| format!(", ratio {r:.2}"))
                );
            }
        }
        None => say!(out, "dyno: no torque signal"),
    }
}
