//! Racelogic `.vbo` text files: parse into fixes, and write them.
//!
//! Format facts (the project's VBOX 3i protocol reference, §4): sections `[header]`,
//! `[channel units]`, `[comments]`, `[column names]`, `[data]`, ...; coordinates are **total
//! minutes**, West positive (not NMEA `DDMM.MMMM`); `time` is `HHMMSS.SS[S]` text split by
//! digit position (never a float of seconds); the creation line uses `@` or `at`, with or
//! without seconds, and may be local time; files are Latin-1 or UTF-8 with CRLF and trailing
//! spaces; column names may repeat (a repeat gets `_2`, `_3`...) and come in any order; the
//! velocity unit comes from the `[header]` line `velocity kmh` / `velocity mph`. Every other
//! numeric column is kept in `GnssFix::extra` under its column name, and its title and unit
//! are told by [`extra_channels`]. Writing is `vbo_write.rs`.

pub use super::vbo_write::{VboColumn, VboWrite, hold_at, log_rate_hz, sci, write, write_file};

use crate::event::GnssFix;
use crate::time::{resolve_following, resolve_time_of_day};

/// A parsed file.
#[derive(Debug, Default, Clone)]
pub struct VboFile {
    pub columns: Vec<String>,
    /// The `[header]` lines (channel titles, one per column in real files).
    pub header: Vec<String>,
    /// The `[channel units]` lines (one per non-standard channel).
    pub units: Vec<String>,
    /// Creation stamp from the first line, as UTC-ish ns (may really be local time).
    pub created_ns: Option<u64>,
    pub fixes: Vec<GnssFix>,
    /// Data rows that could not be used (wrong field count, unparsable numbers).
    pub malformed_rows: u64,
    pub rows: u64,
}

/// Bytes to text: UTF-8 when valid, else Latin-1 (every byte is a char).
pub fn decode_text(bytes: &[u8]) -> String {
    match std::str::from_utf8(bytes) {
        Ok(s) => s.to_string(),
        Err(_) => bytes.iter().map(|&b| b as char).collect(),
    }
}

/// "File created on 01/08/2025 @ 14:52:19" (DD/MM/YYYY, `@` or `at`, seconds optional).
pub fn parse_created(line: &str) -> Option<u64> {
    let rest = line.trim().strip_prefix("File created on")?.trim();
    let (date, time) = rest.split_once('@').or_else(|| rest.split_once(" at "))?;
    let mut d = date.trim().split('/').map(|x| x.trim().parse::<i64>());
    let (day, month, year) = (d.next()?.ok()?, d.next()?.ok()?, d.next()?.ok()?);
    let mut t = time.trim().split(':').map(|x| x.trim().parse::<i64>());
    let (h, mi) = (t.next()?.ok()?, t.next()?.ok()?);
    let s = t.next().and_then(|x| x.ok()).unwrap_or(0);
    if !(1..=12).contains(&month) || !(1..=31).contains(&day) || h > 23 || mi > 59 || s > 60 {
        return None;
    }
    crate::time::civil_to_ns(year, month, day, h * 3600 + mi * 60 + s)
}

/// `HHMMSS.SS[S]` → seconds since midnight.
pub fn parse_time(s: &str) -> Option<f64> {
    let s = s.trim();
    // Digit positions: only ASCII can be split by byte index (found by the fuzzer).
    if s.len() < 6 || !s.is_ascii() {
        return None;
    }
    let h: f64 = s[0..2].parse().ok()?;
    let m: f64 = s[2..4].parse().ok()?;
    let sec: f64 = s[4..].parse().ok()?;
    if h > 23.0 || m > 59.0 || !(0.0..61.0).contains(&sec) {
        return None;
    }
    Some(h * 3600.0 + m * 60.0 + sec)
}

/// Parse a whole file.
pub fn parse(bytes: &[u8]) -> VboFile {
    let text = decode_text(bytes);
    let mut p = VboParser::default();
    for line in text.lines() {
        if let Some(f) = p.line(line) {
            p.file.fixes.push(f);
        }
    }
    p.file
}

/// A `.vbo` parser fed one line at a time (an import streams files of any size through it;
/// [`parse`] feeds it a whole file). `file` holds the header facts and counts; fixes are
/// returned by [`VboParser::line`].
#[derive(Debug, Clone)]
pub struct VboParser {
    pub file: VboFile,
    section: String,
    vel_factor: f64,
    lines: u64,
    prev_utc: Option<u64>,
}

impl Default for VboParser {
    fn default() -> Self {
        Self {
            file: VboFile::default(),
            section: String::new(),
            vel_factor: 1.0 / 3.6, // km/h unless the header says otherwise
            lines: 0,
            prev_utc: None,
        }
    }
}

impl VboParser {
    /// Bytes of one line (UTF-8 when valid, else Latin-1).
    pub fn line_bytes(&mut self, raw: &[u8]) -> Option<GnssFix> {
        match std::str::from_utf8(raw) {
            Ok(s) => self.line(s),
            Err(_) => self.line(&decode_text(raw)),
        }
    }

    /// One line; the fix when it is a usable data row.
    pub fn line(&mut self, raw: &str) -> Option<GnssFix> {
        let first = self.lines == 0;
        self.lines += 1;
        let line = raw.trim_end_matches(['\r', '\n', ' ', '\t']);
        if first && line.trim_start().starts_with("File created") {
            self.file.created_ns = parse_created(line);
            return None;
        }
        let t = line.trim();
        if t.starts_with('[') && t.ends_with(']') {
            self.section = t[1..t.len() - 1].to_ascii_lowercase();
            return None;
        }
        if t.is_empty() {
            return None;
        }
        match self.section.as_str() {
            "channel units" => {
                if self.file.units.len() < MAX_HEADER_LINES {
                    self.file.units.push(t.to_string());
                }
                None
            }
            "header" => {
                if self.file.header.len() < MAX_HEADER_LINES {
                    self.file.header.push(t.to_string());
                }
                let h = t.to_ascii_lowercase();
                if h.starts_with("velocity") {
                    if h.contains("mph") {
                        self.vel_factor = 0.447_04;
                    } else if h.contains("knot") {
                        self.vel_factor = 1852.0 / 3600.0;
                    }
                }
                None
            }
            "column names" => {
                let mut seen = std::collections::HashMap::<String, u32>::new();
                self.file.columns = t
                    .split_whitespace()
                    .map(|c| {
                        let n = seen.entry(c.to_string()).or_insert(0);
                        *n += 1;
                        if *n == 1 {
                            c.to_string()
                        } else {
                            format!("{c}_{n}")
                        }
                    })
                    .collect();
                None
            }
            "data" => {
                self.file.rows += 1;
                match parse_row(&self.file.columns, t, self.vel_factor) {
                    Some(mut f) => {
                        // The date: the creation line's for the first row, then each row's
                        // follows the previous one (rows cross UTC midnight).
                        if let Some(tod) = f.time_of_day_s {
                            f.utc_ns = match (self.prev_utc, self.file.created_ns) {
                                (Some(p), _) => resolve_following(tod, p),
                                (None, Some(c)) => resolve_time_of_day(tod, c),
                                (None, None) => None,
                            };
                        }
                        self.prev_utc = f.utc_ns.or(self.prev_utc);
                        Some(f)
                    }
                    None => {
                        self.file.malformed_rows += 1;
                        None
                    }
                }
            }
            _ => None,
        }
    }
}

/// The most `[header]` and `[channel units]` lines kept (a file streams through the parser:
/// a damaged one with millions of them must not grow memory without end).
pub const MAX_HEADER_LINES: usize = 4096;

/// A channel of a `.vbo` file that no [`GnssFix`] field holds (kept in `GnssFix::extra`):
/// its column name, its `[header]` title and its `[channel units]` unit (`(null)` when the
/// file has none for it).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct VboChannel {
    pub column: String,
    pub title: String,
    pub unit: String,
}

/// The unit Racelogic writes for a channel without one.
pub const NO_UNIT: &str = "(null)";

/// The `[header]` titles of the standard channels, which have no line in `[channel units]`
/// (lower case). A real HD2 file has 33 titles and 22 units: the 8 GNSS channels and
/// `solution type`, `avifileindex`, `avisynctime` have none, `sampleperiod` has `s`.
const STANDARD_TITLES: [&str; 9] = [
    "satellites",
    "time",
    "latitude",
    "longitude",
    "heading",
    "height",
    "solution type",
    "avifileindex",
    "avisynctime",
];
/// Standard titles that name their unit after them (`velocity kmh`, `vertical velocity
/// m/s`, roadlog's `Long accel g`, `Lat accel g`, `distance m`).
const STANDARD_TITLE_PREFIXES: [&str; 5] = [
    "velocity ",
    "vertical velocity",
    "long accel",
    "lat accel",
    "distance ",
];

/// Whether a `[header]` title is a standard channel's (no unit line).
pub fn is_standard_title(title: &str) -> bool {
    let t = title.trim().to_ascii_lowercase();
    STANDARD_TITLES.contains(&t.as_str())
        || STANDARD_TITLE_PREFIXES.iter().any(|p| t.starts_with(p))
}

/// Whether a column is read into a [`GnssFix`] field (not `extra`).
pub fn is_mapped_column(name: &str) -> bool {
    matches!(
        name,
        "time" | "sats" | "lat" | "long" | "velocity" | "heading" | "height" | "vert-vel"
    ) || [
        COL_HACC,
        COL_VACC,
        COL_SACC,
        COL_HEADACC,
        COL_PDOP,
        COL_FIX_TYPE,
    ]
    .contains(&name)
        || [COL_LONG_ACC, COL_LAT_ACC, COL_DISTANCE]
            .iter()
            .any(|c| name.eq_ignore_ascii_case(c))
}

/// The file's channels that go into `GnssFix::extra`, in column order, with the titles and
/// units the file gives them (a title is the header line at the column's position when
/// there is one per column; the units go to the non-standard titles in order when their
/// counts agree, else every unit is `(null)`).
pub fn extra_channels(file: &VboFile) -> Vec<VboChannel> {
    let titles: Vec<String> = if file.header.len() == file.columns.len() {
        file.header.clone()
    } else {
        file.columns.clone()
    };
    let non_standard = titles.iter().filter(|t| !is_standard_title(t)).count();
    let mut units = (non_standard == file.units.len()).then(|| file.units.iter());
    let mut out = vec![];
    for (column, title) in file.columns.iter().zip(&titles) {
        let unit = if is_standard_title(title) {
            None
        } else {
            units.as_mut().and_then(|u| u.next()).cloned()
        };
        if !is_mapped_column(column) {
            out.push(VboChannel {
                column: column.clone(),
                title: title.clone(),
                unit: unit.unwrap_or_else(|| NO_UNIT.to_string()),
            });
        }
    }
    out
}

fn parse_row(columns: &[String], line: &str, vel_factor: f64) -> Option<GnssFix> {
    let fields: Vec<&str> = line.split_whitespace().collect();
    if columns.is_empty() || fields.len() != columns.len() {
        return None;
    }
    let mut f = GnssFix {
        protocol: "vbo".into(),
        ..Default::default()
    };
    for (name, v) in columns.iter().zip(fields) {
        match name.as_str() {
            "time" => f.time_of_day_s = Some(parse_time(v)?),
            "sats" => {
                let s: f64 = v.parse().ok()?;
                // One byte: the count in the low 6 bits, +64 while the brake trigger is
                // active, +128 with DGPS (Racelogic's VBO format; anything else is noise).
                if !(0.0..=255.0).contains(&s) || s.fract() != 0.0 {
                    return None;
                }
                let s = s as u32;
                f.satellites = Some(s & SATS_COUNT);
                f.brake_trigger = Some(s & SATS_BRAKE != 0);
                f.dgps = Some(s & SATS_DGPS != 0);
            }
            n if n.eq_ignore_ascii_case(COL_LONG_ACC) => {
                f.longitudinal_accel_g = Some(v.parse().ok()?)
            }
            n if n.eq_ignore_ascii_case(COL_LAT_ACC) => f.lateral_accel_g = Some(v.parse().ok()?),
            n if n.eq_ignore_ascii_case(COL_DISTANCE) => f.distance_m = Some(v.parse().ok()?),
            COL_HACC => f.horizontal_accuracy_m = Some(v.parse().ok()?),
            COL_VACC => f.vertical_accuracy_m = Some(v.parse().ok()?),
            COL_SACC => f.speed_accuracy_mps = Some(v.parse().ok()?),
            COL_HEADACC => f.heading_accuracy_deg = Some(v.parse().ok()?),
            COL_PDOP => f.pdop = Some(v.parse().ok()?),
            COL_FIX_TYPE => f.fix_type = Some(v.parse().ok()?),
            "lat" => f.latitude_deg = Some(v.parse::<f64>().ok()? / 60.0),
            "long" => f.longitude_deg = Some(-v.parse::<f64>().ok()? / 60.0),
            "velocity" => f.speed_mps = Some(v.parse::<f64>().ok()? * vel_factor),
            "heading" => f.heading_deg = Some(v.parse().ok()?),
            "height" => f.height_m = Some(v.parse().ok()?),
            "vert-vel" => f.vertical_velocity_mps = Some(v.parse().ok()?),
            _ => {
                if let Ok(x) = v.parse::<f64>() {
                    f.extra.insert(name.clone(), x);
                }
            }
        }
    }
    if f.latitude_deg.is_none() || f.longitude_deg.is_none() || f.implausible().is_some() {
        return None;
    }
    Some(f)
}

/// The `sats` column's satellite count (low 6 bits) and flags.
pub(crate) const SATS_COUNT: u32 = 0x3f;
pub(crate) const SATS_BRAKE: u32 = 64;
pub(crate) const SATS_DGPS: u32 = 128;
/// Column names of the VBOX 3i's accelerations (g) and its distance (m).
pub(crate) const COL_LONG_ACC: &str = "Longacc";
pub(crate) const COL_LAT_ACC: &str = "Latacc";
pub(crate) const COL_DISTANCE: &str = "distance";
/// Columns roadlog writes for a u-blox's NAV-PVT accuracies (m, m, m/s, deg), pDOP and fix
/// type, read back into their fields.
pub(crate) const COL_HACC: &str = "HAcc";
pub(crate) const COL_VACC: &str = "VAcc";
pub(crate) const COL_SACC: &str = "SAcc";
pub(crate) const COL_HEADACC: &str = "HeadAcc";
pub(crate) const COL_PDOP: &str = "PDOP";
pub(crate) const COL_FIX_TYPE: &str = "FixType";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn creation_line_variants() {
        let a = parse_created("File created on 01/08/2025 @ 14:52:19").unwrap();
        let b = parse_created("File created on 01/08/2025 at 14:52").unwrap();
        assert_eq!(a - b, 19_000_000_000);
        // 2025-08-01 14:52:19 UTC
        assert_eq!(a / 1_000_000_000, 1_754_059_939);
        assert!(parse_created("File created on 41/08/2025 @ 14:52").is_none());
        assert!(parse_created("File created on 30/02/2025 @ 14:52").is_none());
        assert!(parse_created("File created on 29/02/2024 @ 14:52").is_some());
    }

    #[test]
    fn time_by_digit_position() {
        assert_eq!(
            parse_time("195220.880"),
            Some(19.0 * 3600.0 + 52.0 * 60.0 + 20.88)
        );
        assert_eq!(parse_time("000001.5"), Some(1.5));
        assert!(parse_time("12.5").is_none());
        assert!(
            parse_time("1\u{e9}2345.00").is_none(),
            "non-ASCII: no panic"
        );
        assert!(parse_time("996000.00").is_none());
    }

    #[test]
    fn latin1_crlf_duplicates_and_units() {
        let mut b = b"File created on 02/01/2026 @ 23:59\r\n\r\n[header]\r\nvelocity mph\r\n\r\n[channel units]\r\n\xb0C\r\n\r\n[column names]\r\nsats time lat long velocity Temp Temp \r\n\r\n[data]\r\n".to_vec();
        b.extend_from_slice(b"011 235959.90 +3141.68909263 -4655.4 010.000 +1.5 +2.5   \r\n");
        b.extend_from_slice(b"011 000000.10 +3141.68909263 -4655.4 010.000 +1.5 +2.5\r\n");
        b.extend_from_slice(b"011 000000.20 +3141.6890 garbage\r\n");
        let v = parse(&b);
        assert_eq!(v.fixes.len(), 2);
        assert_eq!(v.malformed_rows, 1);
        let f = &v.fixes[0];
        assert!((f.latitude_deg.unwrap() - 3141.68909263 / 60.0).abs() < 1e-12);
        assert!(
            (f.longitude_deg.unwrap() - 4655.4 / 60.0).abs() < 1e-12,
            "East positive"
        );
        assert!((f.speed_mps.unwrap() - 4.4704).abs() < 1e-9);
        assert_eq!(f.extra["Temp_2"], 2.5);
        // across midnight: 0.2 s apart
        let dt = v.fixes[1].utc_ns.unwrap() - v.fixes[0].utc_ns.unwrap();
        assert_eq!(dt, 200_000_000);
    }

    #[test]
    fn header_and_unit_lines_are_kept_to_a_bound() {
        let mut p = VboParser::default();
        p.line("File created on 01/08/2025 @ 14:52:19");
        p.line("[header]");
        for _ in 0..(MAX_HEADER_LINES + 10) {
            p.line("x");
        }
        p.line("[channel units]");
        for _ in 0..(MAX_HEADER_LINES + 10) {
            p.line("s");
        }
        assert_eq!(p.file.header.len(), MAX_HEADER_LINES);
        assert_eq!(p.file.units.len(), MAX_HEADER_LINES);
    }

    #[test]
    fn columns_in_another_order_map_by_name() {
        // RaceBox-style: time first, satellites last, UTF-8, `at` without seconds.
        let t = "File created on 05/07/2026 at 11:03\n\n[column names]\ntime lat long velocity heading height sats Lap\n\n[data]\n090358.200 +2677.500 -655.000 100.000 45.0 +00034.00 017 3\n";
        let v = parse(t.as_bytes());
        assert_eq!(v.fixes.len(), 1);
        let f = &v.fixes[0];
        assert_eq!(f.satellites, Some(17));
        assert!((f.longitude_deg.unwrap() - 655.0 / 60.0).abs() < 1e-12);
        assert_eq!(f.extra["Lap"], 3.0);
        assert_eq!(f.time_of_day_s, Some(9.0 * 3600.0 + 3.0 * 60.0 + 58.2));
        assert_eq!(
            f.utc_ns.unwrap() / 1_000_000_000 % 86_400,
            9 * 3600 + 3 * 60 + 58
        );
    }
}
