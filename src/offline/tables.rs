//! The report's tables, built from the same JSON values `analyze --json` prints, written both
//! as HTML (numbers rounded for reading, by the unit their key names) and as CSV (every
//! number exactly as in the JSON, so a spreadsheet gets the same values).

use crate::core::numbers;
use serde_json::Value;

/// A table: named columns, rows of JSON values.
#[derive(Debug, Clone)]
pub struct Table {
    pub id: &'static str,
    pub caption: String,
    pub columns: Vec<String>,
    pub rows: Vec<Vec<Value>>,
}

/// Nested objects flattened to dotted keys (`fit.f0_n`); a list of numbers or texts becomes
/// one value, its items joined by `, ` (the gear ratios); other arrays are left out.
fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, Value)>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, x, out);
            }
        }
        Value::Array(a) if !a.is_empty() && a.iter().all(|x| x.is_number() || x.is_string()) => {
            out.push((prefix.to_string(), Value::String(join_list(a))))
        }
        Value::Array(_) => {}
        x => out.push((prefix.to_string(), x.clone())),
    }
}

/// A list of numbers or texts as one cell: `24.0, 14.5, 9.8, 7.0`.
pub fn join_list(a: &[Value]) -> String {
    a.iter()
        .map(|x| match x {
            Value::String(s) => s.clone(),
            other => other.to_string(),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

impl Table {
    /// One row per record, one column per (flattened) key any record has: the keys in
    /// `first` in that order, then the others alphabetically; `skip` left out. A key that is
    /// null in one record and an object in another gives the object's columns.
    pub fn from_records(
        id: &'static str,
        caption: impl Into<String>,
        records: &[Value],
        first: &[&str],
        skip: &[&str],
    ) -> Self {
        let flat: Vec<Vec<(String, Value)>> = records
            .iter()
            .map(|r| {
                let mut kv = vec![];
                flatten("", r, &mut kv);
                kv.retain(|(k, _)| !skip.contains(&k.as_str()));
                kv
            })
            .collect();
        let mut keys: std::collections::BTreeSet<String> =
            flat.iter().flatten().map(|(k, _)| k.clone()).collect();
        let parents: Vec<String> = keys
            .iter()
            .filter(|k| keys.iter().any(|o| o.starts_with(&format!("{k}."))))
            .cloned()
            .collect();
        for p in parents {
            keys.remove(&p);
        }
        let mut columns: Vec<String> = first
            .iter()
            .filter(|f| records.is_empty() || keys.contains(**f))
            .map(|f| f.to_string())
            .collect();
        let rest: Vec<String> = keys.into_iter().filter(|k| !columns.contains(k)).collect();
        columns.extend(rest);
        let rows = flat
            .iter()
            .map(|kv| {
                columns
                    .iter()
                    .map(|c| {
                        kv.iter()
                            .find(|(k, _)| k == c)
                            .map_or(Value::Null, |(_, v)| v.clone())
                    })
                    .collect()
            })
            .collect();
        Self {
            id,
            caption: caption.into(),
            columns,
            rows,
        }
    }

    /// A two-column table (quantity, value) of an object's (flattened) fields.
    pub fn key_value(
        id: &'static str,
        caption: impl Into<String>,
        obj: &Value,
        skip: &[&str],
    ) -> Self {
        let mut kv = vec![];
        flatten("", obj, &mut kv);
        Self {
            id,
            caption: caption.into(),
            columns: vec!["quantity".into(), "value".into()],
            rows: kv
                .into_iter()
                .filter(|(k, _)| !skip.contains(&k.as_str()))
                .map(|(k, v)| vec![Value::String(k), v])
                .collect(),
        }
    }

    fn is_key_value(&self) -> bool {
        self.columns.len() == 2 && self.columns[0] == "quantity"
    }

    /// The key a value's unit is read from: its column, or in a key/value table its row's key.
    fn key_of<'a>(&'a self, row: &'a [Value], col: usize) -> &'a str {
        if self.is_key_value() && col == 1 {
            row[0].as_str().unwrap_or("")
        } else {
            &self.columns[col]
        }
    }

    pub fn csv(&self) -> String {
        let mut out = self
            .columns
            .iter()
            .map(|c| csv_field(c))
            .collect::<Vec<_>>()
            .join(",");
        out.push('\n');
        for r in &self.rows {
            let cells: Vec<String> = r.iter().map(|v| csv_field(&csv_value(v))).collect();
            out.push_str(&cells.join(","));
            out.push('\n');
        }
        out
    }

    pub fn html(&self) -> String {
        let mut s = format!(
            "<table id=\"{}\"><caption>{}</caption>\n<thead><tr>",
            self.id,
            escape(&self.caption)
        );
        for c in &self.columns {
            s.push_str(&format!("<th>{}</th>", escape(&label(c))));
        }
        s.push_str("</tr></thead>\n<tbody>\n");
        for r in &self.rows {
            s.push_str("<tr>");
            for (i, v) in r.iter().enumerate() {
                let key_cell = i == 0 && self.is_key_value();
                let text = if key_cell {
                    label(v.as_str().unwrap_or(""))
                } else {
                    display(self.key_of(r, i), v)
                };
                let class = if v.is_number() { " class=\"n\"" } else { "" };
                s.push_str(&format!("<td{class}>{}</td>", escape(&text)));
            }
            s.push_str("</tr>\n");
        }
        s.push_str("</tbody></table>\n");
        s
    }
}

/// A value as a CSV cell: numbers exactly as JSON writes them, null empty.
pub fn csv_value(v: &Value) -> String {
    match v {
        Value::Null => String::new(),
        Value::String(s) => s.clone(),
        x => x.to_string(),
    }
}

/// Quoted when it holds a comma, quote or line break (RFC 4180).
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Decimals shown for a number by the unit its key ends in (longest suffix first).
pub fn decimals(key: &str) -> Option<usize> {
    let last = key.rsplit('.').next().unwrap_or(key);
    const BY_SUFFIX: [(&str, usize); 23] = [
        ("_wh_per_km", 1),
        ("_kwh", 2),
        ("_ah", 0),
        ("_n_per_mps2", 4),
        ("_n_per_mps", 3),
        ("_kgpm3", 3),
        ("_pct", 2),
        ("_kmh", 1),
        ("_km", 2),
        ("_kw", 2),
        ("_wh", 1),
        ("_nm", 1),
        ("_rpm", 0),
        ("_share", 2),
        ("_mps2", 3),
        ("_mps", 3),
        ("_kg", 1),
        ("_m2", 3),
        ("_m", 1),
        ("_s", 1),
        ("_n", 2),
        ("_deg", 0),
        ("_v", 1),
    ];
    match last {
        // A grade is a fraction (rise over run); GNSS heights resolve about 0.0001.
        "grade" | "mean_grade" => return Some(4),
        "crr" | "time_in_band_crr" => return Some(5),
        "cd" | "time_in_band_cd" => return Some(4),
        _ => {}
    }
    BY_SUFFIX
        .iter()
        .find(|(s, _)| last.ends_with(s))
        .map(|&(_, d)| d)
}

/// A key as a heading: words, and the unit its suffix names in brackets
/// (`max_speed_kmh` → `max speed (km/h)`).
pub fn label(key: &str) -> String {
    const UNITS: [(&str, &str); 23] = [
        ("_wh_per_km", "Wh/km"),
        ("_kwh", "kWh"),
        ("_ah", "Ah"),
        ("_n_per_mps2", "N/(m/s)²"),
        ("_n_per_mps", "N/(m/s)"),
        ("_kgpm3", "kg/m³"),
        ("_pct", "%"),
        ("_kmh", "km/h"),
        ("_km", "km"),
        ("_kw", "kW"),
        ("_wh", "Wh"),
        ("_nm", "N·m"),
        ("_rpm", "rpm"),
        ("_mps2", "m/s²"),
        ("_mps", "m/s"),
        ("_kg", "kg"),
        ("_m2", "m²"),
        ("_m", "m"),
        ("_s", "s"),
        ("_n", "N"),
        ("_deg", "°"),
        ("_v", "V"),
        ("_ns", "ns"),
    ];
    let (head, last) = match key.rsplit_once('.') {
        Some((h, l)) => (format!("{} ", h.replace('_', " ")), l),
        None => (String::new(), key),
    };
    match UNITS
        .iter()
        .find(|(s, _)| last.ends_with(s) && last.len() > s.len())
    {
        Some((s, unit)) => format!("{head}{} ({unit})", words(&last[..last.len() - s.len()])),
        None => format!("{head}{}", words(last)),
    }
}

/// A key's words, coefficients spelled as usual (`time_in_band_crr` → `time in band Crr`).
fn words(key: &str) -> String {
    key.replace("c_rate", "C-rate")
        .split('_')
        .map(|w| match w {
            "crr" => "Crr",
            "cd" => "Cd",
            "rms" => "RMS",
            "dod" => "DoD",
            w => w,
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// A 95 % half-width (`crr_ci95`, `f1_ci95_n_per_mps`) or a standard error (`fit_se.f0_n`):
/// shown to [`numbers::UNCERTAINTY_DIGITS`] significant digits.
fn is_uncertainty(key: &str) -> bool {
    let last = key.rsplit('.').next().unwrap_or(key);
    last.contains("ci95") || key.starts_with("fit_se.") || last.ends_with("_se")
}

/// A value as the page shows it.
pub fn display(key: &str, v: &Value) -> String {
    match v {
        Value::Null => "–".into(),
        Value::Bool(b) => if *b { "yes" } else { "no" }.into(),
        Value::String(s) => s.clone(),
        Value::Number(n) => {
            if let Some(i) = n.as_i64() {
                return i.to_string();
            }
            let x = n.as_f64().unwrap_or(f64::NAN);
            if is_uncertainty(key) {
                return numbers::significant(x, numbers::UNCERTAINTY_DIGITS);
            }
            match decimals(key) {
                Some(d) => numbers::in_unit(x, d),
                None if x == x.trunc() && x.abs() < 1e15 => format!("{x:.0}"),
                None => numbers::significant(x, 4),
            }
        }
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn csv_keeps_exact_numbers_and_quotes_text() {
        let t = Table::from_records(
            "t",
            "c",
            &[
                json!({"a_kmh": 0.1 + 0.2, "why": "slow, \"gap\"", "fit": {"f0_n": 1.5}, "xs": [1, 2.5], "runs": [{"a": 1}]}),
            ],
            &["why"],
            &[],
        );
        // A list of numbers is one cell; a list of records is left out.
        assert_eq!(t.columns, ["why", "a_kmh", "fit.f0_n", "xs"]);
        assert_eq!(
            t.csv(),
            "why,a_kmh,fit.f0_n,xs\n\"slow, \"\"gap\"\"\",0.30000000000000004,1.5,\"1, 2.5\"\n"
        );
        let back: f64 = "0.30000000000000004".parse().unwrap();
        assert_eq!(back, 0.1 + 0.2);
    }

    #[test]
    fn labels_name_the_unit() {
        assert_eq!(label("max_speed_kmh"), "max speed (km/h)");
        assert_eq!(label("fit.f2_n_per_mps2"), "fit f2 (N/(m/s)²)");
        assert_eq!(label("valid"), "valid");
        assert_eq!(label("idle_share"), "idle share");
        assert_eq!(label("battery_wh_per_km"), "battery (Wh/km)");
        assert_eq!(label("capacity_kwh"), "capacity (kWh)");
        assert_eq!(label("capacity_ah"), "capacity (Ah)");
        assert_eq!(label("c_rate_rms"), "C-rate RMS");
        assert_eq!(label("usable_dod"), "usable DoD");
        assert_eq!(label("battery_rms_kw"), "battery RMS (kW)");
    }

    #[test]
    fn columns_are_the_union_of_the_records() {
        let t = Table::from_records(
            "t",
            "c",
            &[
                json!({"i": 0, "fit": null}),
                json!({"i": 1, "fit": {"f0_n": 2.0}}),
            ],
            &["i"],
            &[],
        );
        assert_eq!(t.columns, ["i", "fit.f0_n"]);
        assert_eq!(t.csv(), "i,fit.f0_n\n0,\n1,2.0\n");
    }

    #[test]
    fn display_rounds_by_unit() {
        assert_eq!(display("mean_speed_kmh", &json!(23.456)), "23.5");
        assert_eq!(display("crr", &json!(0.0109123)), "0.01091");
        assert_eq!(display("f2_n_per_mps2", &json!(0.30119)), "0.3012");
        assert_eq!(display("fit.f1_n_per_mps", &json!(1.23456)), "1.235");
        assert_eq!(display("samples", &json!(42)), "42");
        assert_eq!(display("wheel_radius_m", &json!(0.2365)), "0.2365");
        assert_eq!(display("distance_m", &json!(731.84)), "731.8");
        assert_eq!(display("x", &json!(null)), "–");
        assert_eq!(escape("<a&b>"), "&lt;a&amp;b&gt;");
    }

    #[test]
    fn key_value_tables_read_units_from_the_row() {
        let t = Table::key_value("kv", "c", &json!({"rms_kw": 4.1234, "name": "x"}), &[]);
        assert!(
            t.html().contains("<td class=\"n\">4.12</td>"),
            "{}",
            t.html()
        );
        // In the object's own order (JSON objects keep it), not alphabetical.
        assert_eq!(t.csv(), "quantity,value\nrms_kw,4.1234\nname,x\n");
    }
}
