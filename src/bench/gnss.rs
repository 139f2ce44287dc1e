//! `roadlog bench gnss`: decode throughput of the `$VBOX3i` framer, the NMEA decoder beside
//! Python's `pynmea2` and the UBX framer beside `pyubx2` (`bench::gnss_ubx`), on the same
//! bytes in the same run.

use super::{best_of, report};
use crate::core::decode::nmea::NmeaDecoder;
use crate::core::decode::vbox3i::{VboxFramer, VboxOptions, encode_frame};
use crate::core::event::GnssFix;
use crate::sources::sim::SIM_MASK;
use crate::sources::sim::scenario::{Scenario, SimParams};
use std::path::Path;

fn checksum(body: &str) -> String {
    let s = body.bytes().fold(0u8, |a, b| a ^ b);
    format!("${body}*{s:02X}\r\n")
}

fn nmea_minutes(deg: f64, lat: bool) -> String {
    let d = deg.abs().floor();
    let m = (deg.abs() - d) * 60.0;
    let hemi = match (lat, deg >= 0.0) {
        (true, true) => "N",
        (true, false) => "S",
        (false, true) => "E",
        (false, false) => "W",
    };
    if lat {
        format!("{d:02.0}{m:08.5},{hemi}")
    } else {
        format!("{d:03.0}{m:08.5},{hemi}")
    }
}

fn sim_fixes(n: usize) -> Vec<GnssFix> {
    let mut p = SimParams::new(crate::core::analysis::setup::Vehicle::default());
    p.coastdown = false;
    p.dyno = false;
    let g = p.vehicle.g_mps2;
    Scenario::new(p)
        .take(n)
        .map(|s| crate::sources::sim::fix_of(&s, g, 43_200_000_000_000))
        .collect()
}

/// Decode `fixes` simulated fixes as VBOX frames and as NMEA (or the log `nmea`).
pub fn run(fixes: usize, nmea: Option<&Path>) -> anyhow::Result<u8> {
    let fixes = sim_fixes(fixes);
    let vbox: Vec<u8> = fixes
        .iter()
        .flat_map(|f| encode_frame(SIM_MASK, f))
        .collect();
    let nmea_bytes: Vec<u8> = match nmea {
        Some(p) => std::fs::read(p)?,
        None => nmea_of(&fixes),
    };
    println!("GNSS decode benchmark (best of 5; same bytes for every decoder)");
    let (n, secs) = best_of(5, || {
        let mut fr = VboxFramer::new(VboxOptions::default());
        let mut n = 0;
        for c in vbox.chunks(4096) {
            fr.push(c);
            while fr.next_frame().is_some() {
                n += 1;
            }
        }
        n
    });
    report("roadlog $VBOX3i", vbox.len(), n, secs);
    let (n, secs) = best_of(5, || {
        let mut d = NmeaDecoder::default();
        let mut n = 0;
        for c in nmea_bytes.chunks(4096) {
            d.push(c);
            while d.next_fix().is_some() {
                n += 1;
            }
        }
        d.flush();
        while d.next_fix().is_some() {
            n += 1;
        }
        n
    });
    report("roadlog NMEA (epochs)", nmea_bytes.len(), n, secs);

    pynmea2(&nmea_bytes)?;
    // pyubx2 reads about 5 000 NAV-PVT a second: both decode the first 20 000 fixes.
    let ubx = super::gnss_ubx::ubx_of(&fixes[..fixes.len().min(20_000)]);
    super::gnss_ubx::run(&ubx);
    Ok(0)
}

/// RMC + GGA sentences of each fix (what an NMEA receiver sends at 100 Hz).
fn nmea_of(fixes: &[GnssFix]) -> Vec<u8> {
    fixes
        .iter()
        .flat_map(|f| {
            let tod = f.time_of_day_s.unwrap_or(0.0);
            let (h, m, s) = (
                (tod / 3600.0) as u32,
                ((tod / 60.0) as u32) % 60,
                tod % 60.0,
            );
            let t = format!("{h:02}{m:02}{s:05.2}");
            let lat = nmea_minutes(f.latitude_deg.unwrap_or(0.0), true);
            let lon = nmea_minutes(f.longitude_deg.unwrap_or(0.0), false);
            let kn = f.speed_mps.unwrap_or(0.0) / (1852.0 / 3600.0);
            let rmc = checksum(&format!(
                "GPRMC,{t},A,{lat},{lon},{kn:.3},{:.2},141226,,,A",
                f.heading_deg.unwrap_or(0.0)
            ));
            let gga = checksum(&format!(
                "GPGGA,{t},{lat},{lon},1,{:02},0.9,{:.1},M,-86.0,M,,",
                f.satellites.unwrap_or(0),
                f.height_m.unwrap_or(0.0)
            ));
            [rmc, gga].concat().into_bytes()
        })
        .collect()
}

/// The peer: pynmea2 parsing every line of the same bytes, timed inside Python.
fn pynmea2(nmea_bytes: &[u8]) -> anyhow::Result<()> {
    let script = r#"
import sys, time
import pynmea2
lines = open(sys.argv[1], 'rb').read().decode('ascii', 'replace').splitlines()
best = 1e9
for _ in range(5):
    t = time.perf_counter(); ok = 0
    for l in lines:
        try:
            pynmea2.parse(l, check=True); ok += 1
        except Exception:
            pass
    best = min(best, time.perf_counter() - t)
print(ok, best)
"#;
    match super::python_peer(script, nmea_bytes, "nmea") {
        Ok((ok, secs)) => println!(
            "{:<28} {:>9.1} MB/s {:>12.0} sentences/s ({ok} sentences, {:.3} s)",
            "pynmea2 (per sentence)",
            nmea_bytes.len() as f64 / 1e6 / secs,
            ok as f64 / secs,
            secs
        ),
        Err(why) => {
            println!("pynmea2: not measured ({why}); install it with `pip install pynmea2`")
        }
    }
    Ok(())
}
