//! `roadlog analyze FILE.mcap...`: run the analyses over recordings and print the result
//! (readable, or one JSON object with `--json`).
//!
//! The analyses are configured as the recording was: the `analysis_setup` the daemon wrote
//! into each file's metadata, else the built-in vehicle with the demo's signal names.
//! `--vehicle` and `--config` override it. When the files hold the analysis channels the
//! daemon published live and the setup is unchanged, every recomputed message is compared
//! with the recorded one (`replay_check`): live and replay run the same code on the same
//! stream, so they must be equal.

use super::SetupArgs;
use crate::core::analysis::Report;
use crate::offline::format::{count, f1_warning, value as opt, value_ci};
use crate::offline::session::{Analysis, warn_skipped};
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct AnalyzeArgs {
    /// Recorded MCAP files or folders of them (any recordings, any order: each recording is
    /// analysed as a stream of its own and the results combine), or objects
    /// `s3://BUCKET/KEY.mcap` (read by ranged requests, the summary first, never downloaded
    /// whole).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    #[command(flatten)]
    pub setup: SetupArgs,
    /// Print one JSON object (keys documented in docs/analyses.md).
    #[arg(long)]
    pub json: bool,
    /// The S3 server of `s3://` recordings.
    #[command(flatten)]
    pub s3: crate::lake::store::S3Args,
}

fn print_text(r: &Analysis, files: &[PathBuf]) {
    let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    println!("roadlog analyze: {}", names.join(", "));
    println!("vehicle: {}", r.setup.vehicle.name);
    let rep = &r.report;
    print_drive_cycle(rep);
    print_power(rep);
    print_coastdown(rep);
    print_dyno(rep);
    println!("motor: {}", rep.motor.verdict);
    print_battery(rep);
    if let Some(k) = &r.check {
        println!(
            "replay check: {} recorded analysis messages, {} recomputed, {} differ{}",
            k.recorded,
            k.recomputed,
            k.differing,
            k.first_difference
                .as_ref()
                .map_or(String::new(), |d| format!(" (first: {d})"))
        );
        if let Some(s) = &k.skipped {
            println!("replay check: {s}");
        }
    }
}

/// The drive cycle and Table 1.
fn print_drive_cycle(rep: &Report) {
    match &rep.drive_cycle {
        Some(c) => {
            println!(
                "drive cycle: {} micro-trips, {:.1} min, {:.2} km, max {:.1} km/h, mean {:.1} km/h ({} coast-down micro-trips left out)",
                c.microtrips.iter().filter(|m| !m.coastdown).count(),
                c.duration_s / 60.0,
                c.distance_km,
                c.max_speed_kmh,
                c.mean_speed_kmh,
                c.excluded_coastdown_microtrips
            );
            println!(
                "  #   start_s  dur_s  dist_m  max_kmh mean_kmh run_kmh idle acc  cru  crp  dec  RPA   PKE"
            );
            for m in &c.microtrips {
                println!(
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
        None => println!("drive cycle: no micro-trip"),
    }
}

/// The power statistics.
fn print_power(rep: &Report) {
    match &rep.power {
        Some(p) => println!(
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
        None => println!("power: no GNSS speed"),
    }
}

/// The battery sizing.
fn print_battery(rep: &Report) {
    let Some(b) = &rep.battery else {
        println!("battery: not sized: no drive cycle in the recordings");
        return;
    };
    println!(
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
    println!("  efficiencies: {}", b.efficiency);
    for r in &rep.sensitivity {
        println!(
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
fn print_coastdown(rep: &Report) {
    let c = &rep.coastdown;
    println!(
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
    println!("  {}", wind_and_grade(&c.set));
    if let Some(w) = f1_warning(&c.set) {
        println!("  warning: {w}");
    }
    if let Some(g) = c.set.guidance.as_ref().filter(|_| !c.runs.is_empty()) {
        println!("  guidance: {}", g.advice);
    }
    for run in &c.runs {
        println!(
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
        println!(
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
fn print_dyno(rep: &Report) {
    match &rep.dyno {
        Some(d) => {
            println!(
                "dyno: peak {:.2} N·m at {:.0} rpm; gears {}",
                d.peak_torque_nm, d.peak_torque_rpm, d.gear_source
            );
            for g in &d.gears {
                println!(
                    "  gear {}: peak {:.2} N·m at {:.0} rpm{}",
                    g.gear,
                    g.peak_torque_nm,
                    g.peak_torque_rpm,
                    g.ratio.map_or(String::new(), |r| format!(", ratio {r:.2}"))
                );
            }
        }
        None => println!("dyno: no torque signal"),
    }
}

pub fn run(mut a: AnalyzeArgs) -> anyhow::Result<u8> {
    a.files = crate::offline::recordings::expand_folders(&a.files)?;
    if a.files
        .iter()
        .any(|f| crate::storage::read::source::is_remote(f))
    {
        crate::lake::ranged::register(&a.s3)?;
    }
    for f in &a.files {
        if !crate::storage::read::source::is_remote(f) && !Path::new(f).is_file() {
            anyhow::bail!(
                "{}",
                crate::storage::regular::not_regular(f)
                    .unwrap_or_else(|| format!("{}: no such file", f.display()))
            );
        }
    }
    let (setup, _) = a.setup.resolve(&a.files)?;
    let r = crate::offline::progress::analyze_with_bar(&a.files, setup)?;
    if a.json {
        let mut v = serde_json::to_value(&r.report)?;
        if let serde_json::Value::Object(m) = &mut v {
            m.insert("replay_check".into(), serde_json::to_value(&r.check)?);
            m.insert("vehicle".into(), serde_json::to_value(&r.setup.vehicle)?);
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print_text(&r, &a.files);
    }
    warn_skipped(&r.unfinished, "analysed what could be read");
    for n in &r.notes {
        eprintln!("roadlog: warning: {n}");
    }
    Ok(match &r.check {
        _ if !r.unfinished.is_empty() => super::EXIT_LOSSY,
        Some(c) if c.differing > 0 => 4,
        _ => 0,
    })
}
