//! `roadlog fleet summary LAKE [--json]`: per vehicle and over the fleet, from the lake's
//! derived tables (a folder or `s3://BUCKET/PREFIX`, with or without the `/derived`).

use crate::lake::read::{Filter, LakeFilterArgs, for_each_part, runtime};
use crate::lake::store::{S3Args, lake_root, open};
use crate::lake::summary::{Fleet, Totals};

#[derive(Debug, clap::Args)]
pub struct FleetArgs {
    #[command(subcommand)]
    pub cmd: FleetCmd,
}

#[derive(Debug, clap::Subcommand)]
pub enum FleetCmd {
    /// Days, km, hours, micro-trips, class shares, RMS power, Crr/Cd per vehicle; fleet
    /// percentiles of daily distance and energy.
    #[command(
        after_help = "Reference: docs/commands.md#fleet (in the source tree and on the project page)"
    )]
    Summary(SummaryArgs),
}

#[derive(Debug, clap::Args)]
pub struct SummaryArgs {
    /// The lake: a folder or `s3://BUCKET/PREFIX` (its `derived/` tables are read).
    pub lake: String,
    #[command(flatten)]
    pub filter: LakeFilterArgs,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub s3: S3Args,
}

/// The fleet summary of a lake.
pub fn fleet_summary(lake: &str, s3: &S3Args, f: &Filter) -> anyhow::Result<Fleet> {
    let place = open(&lake_root(lake), s3, false)?;
    let rt = runtime()?;
    // One table at a time, each part folded in as it arrives (memory for the totals, not
    // the rows); `recordings` first, because it says which recordings count.
    // A part that fails its check is left out and named (`skipped_parts`).
    let (totals, skipped) = rt.block_on(async {
        let mut t = Totals::default();
        let mut skipped = for_each_part(&place, "recordings", f, |p| t.recordings(&p))
            .await?
            .0;
        if t.recordings_known() == 0 {
            let why = crate::lake::read::nothing_found(&place, "recordings", f).await;
            anyhow::bail!(
                "{lake}: {why}{}",
                if skipped.is_empty() {
                    String::new()
                } else {
                    format!("; skipped: {}", skipped.join("; "))
                }
            );
        }
        skipped.extend(
            for_each_part(&place, "microtrips", f, |p| t.microtrips(&p))
                .await?
                .0,
        );
        skipped.extend(for_each_part(&place, "power", f, |p| t.power(&p)).await?.0);
        skipped.extend(
            for_each_part(&place, "coastdown_sets", f, |p| t.coastdown_sets(&p))
                .await?
                .0,
        );
        anyhow::Ok((t, skipped))
    })?;
    let mut fleet = totals.finish();
    fleet.skipped_parts = skipped;
    Ok(fleet)
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| crate::core::numbers::fixed(v, digits))
}

fn print(f: &Fleet) {
    println!(
        "fleet: {} vehicle(s), {} vehicle-day(s), {} recording(s), {:.1} km, {:.1} h, {} micro-trips",
        f.vehicles.len(),
        f.vehicle_days,
        f.recordings,
        f.distance_km,
        f.hours,
        f.microtrips
    );
    let shares: Vec<String> = f
        .class_shares
        .iter()
        .map(|(k, v)| format!("{k} {:.1} %", 100.0 * v))
        .collect();
    println!("  class shares (time): {}", shares.join(", "));
    let s = |x: &crate::lake::summary::Spread, d| {
        format!(
            "p50 {} p95 {} max {}",
            opt(x.p50, d),
            opt(x.p95, d),
            opt(x.max, d)
        )
    };
    println!("  daily distance km:     {}", s(&f.daily_distance_km, 1));
    println!("  daily battery kWh:     {}", s(&f.daily_battery_kwh, 2));
    println!(
        "  daily battery Wh/km:   {}",
        s(&f.daily_battery_wh_per_km, 1)
    );
    println!(
        "{:<14} {:>4} {:>9} {:>7} {:>6} {:>7} {:>7} {:>8} {:>21} {:>19}",
        "vehicle",
        "days",
        "km",
        "hours",
        "trips",
        "rms kW",
        "rms+ kW",
        "Wh/km",
        "Crr ± 95 %",
        "Cd ± 95 %"
    );
    for v in &f.vehicles {
        let pm = |x: Option<f64>, ci: Option<f64>, d| match x {
            Some(v) => match ci {
                Some(c) => crate::core::numbers::plus_minus(v, c),
                None => opt(x, d),
            },
            None => "-".into(),
        };
        println!(
            "{:<14} {:>4} {:>9.1} {:>7.2} {:>6} {:>7} {:>7} {:>8} {:>21} {:>19}",
            v.vehicle,
            v.days,
            v.distance_km,
            v.hours,
            v.microtrips,
            opt(v.rms_kw, 2),
            opt(v.rms_positive_kw, 2),
            opt(v.battery_wh_per_km, 1),
            pm(v.crr, v.crr_ci95, 4),
            pm(v.cd, v.cd_ci95, 3)
        );
    }
}

fn summary(a: SummaryArgs) -> anyhow::Result<u8> {
    let f = fleet_summary(&a.lake, &a.s3, &a.filter.filter()?)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&f)?);
    } else {
        print(&f);
    }
    for s in &f.skipped_parts {
        eprintln!("roadlog: warning: {s}");
    }
    Ok(if f.skipped_parts.is_empty() {
        0
    } else {
        eprintln!(
            "roadlog: {} lake part(s) failed their check and were left out of the summary",
            f.skipped_parts.len()
        );
        super::EXIT_LOSSY
    })
}

pub fn run(a: FleetArgs) -> anyhow::Result<u8> {
    match a.cmd {
        FleetCmd::Summary(s) => summary(s),
    }
}
