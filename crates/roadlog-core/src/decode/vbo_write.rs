//! Writing Racelogic `.vbo` files: every channel a recording has, and none it has not.
//!
//! Columns: `sats`, `time`, `lat`, `long` always; velocity, heading, height, vertical
//! velocity, the VBOX's accelerations (`Longacc`, `Latacc`, g) and its `distance` only when
//! some fix carries them (a u-blox sends no accelerations or distance: no such columns, where
//! zeros were written before); then the fixes' extra channels (an imported `.vbo`'s, in its
//! order, with its titles and units); then channels resampled onto the fixes (decoded CAN
//! signals, [`VboColumn`]). The format has no empty cell: a fix without a value that others
//! have repeats the last earlier value (before the first one, the first one). Extra and
//! resampled values are written in Racelogic's mantissa–exponent form with the shortest
//! digits that read back to the same `f64`, so an imported file's values come back exactly.

use super::vbo::{
    COL_DISTANCE, COL_FIX_TYPE, COL_HACC, COL_HEADACC, COL_LAT_ACC, COL_LONG_ACC, COL_PDOP,
    COL_SACC, COL_VACC, NO_UNIT, SATS_BRAKE, SATS_COUNT, SATS_DGPS, VboChannel, is_standard_title,
};
use crate::event::GnssFix;
use crate::time::civil_from_days;

/// A channel resampled onto the fixes: one value per fix (`None`: none known yet or at all).
#[derive(Debug, Clone)]
pub struct VboColumn {
    pub channel: VboChannel,
    pub values: Vec<Option<f64>>,
}

/// What a `.vbo` file is written from.
#[derive(Debug, Clone, Default)]
pub struct VboWrite<'a> {
    pub fixes: &'a [GnssFix],
    /// The creation line's time (UTC ns).
    pub created_utc_ns: u64,
    /// Order, titles and units of the fixes' extra channels (an imported file's); extra
    /// keys not listed follow in name order, titled by name, with no unit.
    pub extras: Vec<VboChannel>,
    /// More channels, after the extras.
    pub more: Vec<VboColumn>,
}

/// A standard column: its name, its `[header]` title, the value of a fix in the file's
/// unit, and its text form.
struct Standard {
    column: &'static str,
    title: &'static str,
    /// `None` for Racelogic's standard channels (no `[channel units]` line).
    unit: Option<&'static str>,
    value: fn(&GnssFix) -> Option<f64>,
    text: fn(f64) -> String,
}

fn col(
    column: &'static str,
    title: &'static str,
    unit: Option<&'static str>,
    value: fn(&GnssFix) -> Option<f64>,
    text: fn(f64) -> String,
) -> Standard {
    Standard {
        column,
        title,
        unit,
        value,
        text,
    }
}

/// Racelogic's own channels (no unit line), then a u-blox's accuracies and fix type
/// (NAV-PVT), read back by `vbo::parse`.
fn standard_columns() -> impl Iterator<Item = Standard> {
    racelogic_columns().into_iter().chain(ublox_columns())
}

fn racelogic_columns() -> [Standard; 7] {
    [
        col(
            "velocity",
            "velocity kmh",
            None,
            |f| f.speed_mps.map(|v| v * 3.6),
            |v| format!("{v:07.3}"),
        ),
        col(
            "heading",
            "heading",
            None,
            |f| f.heading_deg,
            |v| format!("{v:07.3}"),
        ),
        col(
            "height",
            "height",
            None,
            |f| f.height_m,
            |v| format!("{v:+09.3}"),
        ),
        col(
            "vert-vel",
            "vertical velocity m/s",
            None,
            |f| f.vertical_velocity_mps,
            |v| format!("{v:+09.3}"),
        ),
        col(
            COL_LONG_ACC,
            "Long accel g",
            None,
            |f| f.longitudinal_accel_g,
            |v| format!("{v:+08.4}"),
        ),
        col(
            COL_LAT_ACC,
            "Lat accel g",
            None,
            |f| f.lateral_accel_g,
            |v| format!("{v:+08.4}"),
        ),
        col(
            COL_DISTANCE,
            "distance m",
            None,
            |f| f.distance_m,
            |v| format!("{v:+011.3}"),
        ),
    ]
}

fn ublox_columns() -> [Standard; 6] {
    [
        col(
            COL_HACC,
            COL_HACC,
            Some("m"),
            |f| f.horizontal_accuracy_m,
            |v| format!("{v:.3}"),
        ),
        col(
            COL_VACC,
            COL_VACC,
            Some("m"),
            |f| f.vertical_accuracy_m,
            |v| format!("{v:.3}"),
        ),
        col(
            COL_SACC,
            COL_SACC,
            Some("m/s"),
            |f| f.speed_accuracy_mps,
            |v| format!("{v:.3}"),
        ),
        col(
            COL_HEADACC,
            COL_HEADACC,
            Some("deg"),
            |f| f.heading_accuracy_deg,
            |v| format!("{v:.3}"),
        ),
        col(
            COL_PDOP,
            COL_PDOP,
            Some(NO_UNIT),
            |f| f.pdop,
            |v| format!("{v:.2}"),
        ),
        col(
            COL_FIX_TYPE,
            COL_FIX_TYPE,
            Some(NO_UNIT),
            |f| f.fix_type.map(f64::from),
            |v| format!("{v:.0}"),
        ),
    ]
}

/// Values with the gaps filled as the format needs (the last earlier value; the first one
/// before it); `None` when there is no value at all.
fn filled(values: impl Iterator<Item = Option<f64>>) -> Option<Vec<f64>> {
    let values: Vec<Option<f64>> = values.collect();
    let first = values.iter().flatten().next().copied()?;
    let mut last = first;
    Some(
        values
            .into_iter()
            .map(|v| {
                if let Some(x) = v {
                    last = x;
                }
                last
            })
            .collect(),
    )
}

/// `x` as Racelogic writes CAN-module channels (`+3.351000E+03`), with the shortest mantissa
/// that reads back to the same value.
pub fn sci(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    let s = format!("{x:E}");
    let (mantissa, exp) = s.split_once('E').unwrap_or((&s, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    let sign = if mantissa.starts_with('-') { "" } else { "+" };
    let mantissa = if mantissa.contains('.') {
        mantissa.to_string()
    } else {
        format!("{mantissa}.0")
    };
    format!("{sign}{mantissa}E{exp:+03}")
}

/// `HHMMSS.SSS`: milliseconds, as the VBOX 3i writes at 100 Hz.
fn fmt_time(tod: f64) -> String {
    let ms = (tod * 1000.0).round() as u64;
    let (h, m, s, c) = (
        ms / 3_600_000,
        (ms / 60_000) % 60,
        (ms / 1000) % 60,
        ms % 1000,
    );
    format!("{h:02}{m:02}{s:02}.{c:03}")
}

/// The `sats` column of a fix: the count with the brake-trigger and DGPS flags.
fn sats_value(f: &GnssFix) -> u32 {
    let flag = |b: Option<bool>, bit: u32| if b == Some(true) { bit } else { 0 };
    f.satellites.unwrap_or(0).min(SATS_COUNT)
        | flag(f.brake_trigger, SATS_BRAKE)
        | flag(f.dgps, SATS_DGPS)
}

/// The log rate the fixes were taken at (1 / the median interval), for the comments.
pub fn log_rate_hz(fixes: &[GnssFix]) -> Option<f64> {
    let times: Vec<f64> = fixes.iter().filter_map(|f| f.time_of_day_s).collect();
    let mut dt: Vec<f64> = times
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0 && *d < 60.0)
        .collect();
    if dt.is_empty() {
        return None;
    }
    dt.sort_by(f64::total_cmp);
    Some(1.0 / dt[dt.len() / 2])
}

/// The extra channels to write: the listed ones some fix has, then unlisted keys.
fn extra_channels(w: &VboWrite) -> Vec<VboChannel> {
    let has = |k: &str| w.fixes.iter().any(|f| f.extra.contains_key(k));
    let mut out: Vec<VboChannel> = w
        .extras
        .iter()
        .filter(|c| has(&c.column))
        .cloned()
        .collect();
    let mut rest = std::collections::BTreeSet::new();
    for f in w.fixes {
        for k in f.extra.keys() {
            if !out.iter().any(|c| &c.column == k) {
                rest.insert(k.clone());
            }
        }
    }
    out.extend(rest.into_iter().map(|k| VboChannel {
        title: k.clone(),
        column: k,
        unit: NO_UNIT.to_string(),
    }));
    out
}

/// One written column: its name, title, unit (standard: none) and texts per fix.
struct Written {
    column: String,
    title: String,
    unit: Option<String>,
    texts: Vec<String>,
}

/// Every column beyond `sats time lat long`, in the file's order.
fn columns(w: &VboWrite) -> Vec<Written> {
    let mut out = vec![];
    for s in standard_columns() {
        if let Some(v) = filled(w.fixes.iter().map(s.value)) {
            out.push(Written {
                column: s.column.into(),
                title: s.title.into(),
                unit: s.unit.map(String::from),
                texts: v.into_iter().map(s.text).collect(),
            });
        }
    }
    for c in extra_channels(w) {
        if let Some(v) = filled(w.fixes.iter().map(|f| f.extra.get(&c.column).copied())) {
            out.push(Written {
                unit: (!is_standard_title(&c.title)).then(|| c.unit.clone()),
                column: c.column,
                title: c.title,
                texts: v.into_iter().map(sci).collect(),
            });
        }
    }
    for m in &w.more {
        if m.values.len() == w.fixes.len()
            && let Some(v) = filled(m.values.iter().copied())
        {
            out.push(Written {
                column: m.channel.column.clone(),
                title: m.channel.title.clone(),
                unit: Some(m.channel.unit.clone()),
                texts: v.into_iter().map(sci).collect(),
            });
        }
    }
    out
}

/// Write a `.vbo` file (VBOX Tools conventions: CRLF, total minutes, West positive).
pub fn write_file(w: &VboWrite) -> String {
    let secs = w.created_utc_ns / 1_000_000_000;
    let (y, mo, d) = civil_from_days((secs / 86_400) as i64);
    let tod = secs % 86_400;
    let mut s = format!(
        "File created on {d:02}/{mo:02}/{y:04} @ {:02}:{:02}:{:02}\r\n\r\n",
        tod / 3600,
        (tod / 60) % 60,
        tod % 60
    );
    let cols = columns(w);
    s.push_str("[header]\r\nsatellites\r\ntime\r\nlatitude\r\nlongitude\r\n");
    for c in &cols {
        s.push_str(&c.title);
        s.push_str("\r\n");
    }
    let units: Vec<&str> = cols.iter().filter_map(|c| c.unit.as_deref()).collect();
    if !units.is_empty() {
        s.push_str("\r\n[channel units]\r\n");
        for u in units {
            s.push_str(if u.is_empty() { NO_UNIT } else { u });
            s.push_str("\r\n");
        }
    }
    s.push_str("\r\n[comments]\r\nWritten by roadlog\r\n");
    if let Some(hz) = log_rate_hz(w.fixes) {
        s.push_str(&format!("Log Rate (Hz) : {hz:.2}\r\n"));
    }
    s.push_str("\r\n[column names]\r\nsats time lat long");
    for c in &cols {
        s.push(' ');
        s.push_str(&c.column);
    }
    s.push_str("\r\n\r\n[data]\r\n");
    for (i, f) in w.fixes.iter().enumerate() {
        s.push_str(&format!(
            "{:03} {} {:+014.8} {:+014.8}",
            sats_value(f),
            fmt_time(f.time_of_day_s.unwrap_or(0.0)),
            f.latitude_deg.unwrap_or(0.0) * 60.0,
            -f.longitude_deg.unwrap_or(0.0) * 60.0,
        ));
        for c in &cols {
            s.push(' ');
            s.push_str(&c.texts[i]);
        }
        s.push_str("\r\n");
    }
    s
}

/// Write fixes alone (their extra channels titled by name).
pub fn write(fixes: &[GnssFix], created_utc_ns: u64) -> String {
    write_file(&VboWrite {
        fixes,
        created_utc_ns,
        ..Default::default()
    })
}

/// A sampled channel's value at each of `at` (sorted times): the latest sample at or before
/// it (zero-order hold, as a logger reads a CAN signal); `None` before the first sample.
/// `samples` are `(time, value)` sorted by time.
pub fn hold_at(samples: &[(u64, f64)], at: &[u64]) -> Vec<Option<f64>> {
    let mut out = Vec::with_capacity(at.len());
    let mut j = 0;
    let mut last = None;
    for &t in at {
        while j < samples.len() && samples[j].0 <= t {
            last = Some(samples[j].1);
            j += 1;
        }
        out.push(last);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::decode::vbo::{extra_channels as read_channels, parse};

    fn fix(t: f64) -> GnssFix {
        GnssFix {
            satellites: Some(9),
            time_of_day_s: Some(t),
            latitude_deg: Some(12.9716),
            longitude_deg: Some(77.5946),
            speed_mps: Some(12.345),
            heading_deg: Some(271.5),
            height_m: Some(920.4),
            ..Default::default()
        }
    }

    #[test]
    fn only_the_columns_the_fixes_have_are_written() {
        let text = write(&[fix(45_296.12), fix(45_296.22)], 1_765_000_000_000_000_000);
        let names = text
            .lines()
            .skip_while(|l| *l != "[column names]")
            .nth(1)
            .unwrap();
        assert_eq!(names, "sats time lat long velocity heading height");
        assert!(!text.contains("[channel units]"), "{text}");
        assert!(text.contains("Log Rate (Hz) : 10.00\r\n"), "{text}");
        let v = parse(text.as_bytes());
        let g = &v.fixes[0];
        assert!((g.latitude_deg.unwrap() - 12.9716).abs() < 1e-9);
        assert!((g.longitude_deg.unwrap() - 77.5946).abs() < 1e-9);
        assert!((g.speed_mps.unwrap() - 12.345).abs() < 0.001 / 3.6 + 1e-9);
        assert_eq!(g.time_of_day_s, Some(45_296.12));
        assert_eq!(g.vertical_velocity_mps, None);
    }

    #[test]
    fn extra_and_resampled_channels_come_back_with_titles_units_and_exact_values() {
        let mut a = fix(10.0);
        a.extra.insert("Engine_Speed".into(), 3351.0);
        a.extra.insert("ComboAcc".into(), 0.2656728);
        let mut b = fix(10.04);
        b.extra.insert("Engine_Speed".into(), 3293.0);
        b.extra.insert("ComboAcc".into(), -1.0e-7);
        let fixes = [a, b];
        let ch = |c: &str, t: &str, u: &str| VboChannel {
            column: c.into(),
            title: t.into(),
            unit: u.into(),
        };
        let w = VboWrite {
            fixes: &fixes,
            created_utc_ns: 1_765_000_000_000_000_000,
            extras: vec![
                ch("ComboAcc", "ComboAcc", "G"),
                ch("Engine_Speed", "Engine_Speed", "RPM"),
            ],
            more: vec![VboColumn {
                channel: ch("EngineTorque", "EngineTorque", "Nm"),
                values: vec![None, Some(41.5)],
            }],
        };
        let text = write_file(&w);
        let v = parse(text.as_bytes());
        assert_eq!(v.fixes[1].extra["ComboAcc"], -1.0e-7);
        assert_eq!(v.fixes[0].extra["ComboAcc"], 0.2656728);
        assert_eq!(
            v.fixes[0].extra["EngineTorque"], 41.5,
            "the first value before it"
        );
        let chans = read_channels(&v);
        assert_eq!(
            chans,
            [
                ch("ComboAcc", "ComboAcc", "G"),
                ch("Engine_Speed", "Engine_Speed", "RPM"),
                ch("EngineTorque", "EngineTorque", "Nm"),
            ]
        );
        assert!(
            text.contains("+2.656728E-01") && text.contains("+3.351E+03"),
            "{text}"
        );
    }

    #[test]
    fn sci_is_exact_and_racelogic_shaped() {
        for x in [0.0, 1.0, -40.0, 0.2656728, 1e-300, 123456.789, -2.5e17] {
            let s = sci(x);
            assert_eq!(s.parse::<f64>().unwrap(), x, "{s}");
            assert!(s.starts_with(['+', '-']) && s.contains('E'), "{s}");
        }
        assert_eq!(sci(-40.0), "-4.0E+01");
    }

    #[test]
    fn a_signal_holds_its_latest_value_at_each_fix() {
        let s = [(10, 1.0), (20, 2.0), (35, 3.0)];
        assert_eq!(
            hold_at(&s, &[5, 10, 15, 20, 30, 40]),
            [None, Some(1.0), Some(1.0), Some(2.0), Some(2.0), Some(3.0)]
        );
    }
}
