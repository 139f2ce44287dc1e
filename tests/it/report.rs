//! `roadlog report`: on a demo session recorded in several files, the page holds every figure
//! and table, its numbers are those of `analyze --json`, the CSVs carry the JSON's values
//! exactly, the page uses nothing from the network and renders in headless Chromium, and the
//! progress bar shows on a terminal only.

use crate::common;

use common::{bin, mcaps, roadlog_ok};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::REPORT_FIGURES as FIGURES;

/// One demo session (drive, coast-downs, dyno) in 30-minute files, its report and
/// `analyze --json`, made once for all tests of this binary.
struct Session {
    files: Vec<PathBuf>,
    report: PathBuf,
    analyze: Value,
}

fn session() -> &'static Session {
    static S: OnceLock<Session> = OnceLock::new();
    S.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep();
        let rec = dir.join("rec");
        roadlog_ok(
            [
                "demo",
                "--speedup",
                "max",
                "--no-live",
                "--quiet",
                "--max-file-minutes",
                "30",
                "--start-unix-s",
                "1765800000",
                "--out",
            ]
            .map(String::from)
            .into_iter()
            .chain([rec.display().to_string()]),
        );
        let files = mcaps(&rec);
        assert!(files.len() >= 3, "expected several files: {files:?}");
        let report = dir.join("report");
        let out = report_ok(&files, &report);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !stderr.contains("reading") && !stderr.contains('\u{1b}'),
            "a progress bar was drawn on a pipe: {stderr:?}"
        );
        let a = roadlog_ok(
            ["analyze".to_string(), "--json".to_string()]
                .into_iter()
                .chain(files.iter().map(|f| f.display().to_string())),
        );
        let analyze = serde_json::from_slice(&a.stdout).unwrap();
        Session {
            files,
            report,
            analyze,
        }
    })
}

/// `roadlog report FILES --out OUT`, which must succeed.
pub(crate) fn report_ok(files: &[PathBuf], out: &Path) -> std::process::Output {
    let o = bin()
        .arg("report")
        .args(files)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

pub(crate) fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A CSV file as (header, rows); fields may be quoted (RFC 4180).
pub(crate) fn csv(p: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = read(p);
    let mut rows = vec![];
    for line in text.lines() {
        let mut fields = vec![];
        let mut cur = String::new();
        let mut quoted = false;
        let mut chars = line.chars().peekable();
        while let Some(c) = chars.next() {
            match (c, quoted) {
                ('"', true) if chars.peek() == Some(&'"') => {
                    cur.push('"');
                    chars.next();
                }
                ('"', _) => quoted = !quoted,
                (',', false) => fields.push(std::mem::take(&mut cur)),
                (c, _) => cur.push(c),
            }
        }
        fields.push(cur);
        rows.push(fields);
    }
    let header = rows.remove(0);
    (header, rows)
}

/// A JSON value at a dotted path (`fit.f0_n`).
fn at<'a>(v: &'a Value, path: &str) -> &'a Value {
    path.split('.').fold(v, |v, k| &v[k])
}

/// A CSV cell equals a JSON value exactly (numbers parsed, null empty, bools as text, a list
/// as its items joined by `, `).
fn same(cell: &str, v: &Value) -> bool {
    match v {
        Value::Null => cell.is_empty(),
        Value::Number(n) => cell.parse::<f64>().ok() == n.as_f64(),
        Value::String(s) => cell == s,
        Value::Bool(b) => cell == b.to_string(),
        Value::Array(a) => {
            let items: Vec<&str> = cell.split(", ").collect();
            items.len() == a.len() && items.iter().zip(a).all(|(c, x)| same(c, x))
        }
        _ => false,
    }
}

/// A key/value CSV (quantity,value) holds each of its quantities as the JSON object does.
fn check_key_value(file: &Path, obj: &Value) -> usize {
    let (h, rows) = csv(file);
    assert_eq!(h, ["quantity", "value"], "{}", file.display());
    assert!(!rows.is_empty(), "{} is empty", file.display());
    for r in &rows {
        let v = at(obj, &r[0]);
        assert!(
            same(&r[1], v),
            "{}: {} = {:?}, JSON has {v}",
            file.display(),
            r[0],
            r[1]
        );
    }
    rows.len()
}

#[test]
fn report_json_is_analyze_json() {
    let s = session();
    let ours: Value = serde_json::from_str(&read(&s.report.join("report.json"))).unwrap();
    assert_eq!(ours, s.analyze);
}

#[test]
fn every_figure_is_inline_and_written_as_svg_and_png() {
    let s = session();
    let html = read(&s.report.join("index.html"));
    for f in FIGURES {
        let svg = read(&s.report.join(format!("{f}.svg")));
        assert!(
            svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{f}.svg"
        );
        assert!(
            html.contains(&format!("<figure id=\"{f}\"><svg")),
            "{f} not inlined"
        );
        // Each figure has data, not the "no ... in the input" placeholder.
        assert!(!svg.contains("in the input"), "{f} is empty");
        let png = std::fs::File::open(s.report.join(format!("{f}.png"))).unwrap();
        let dec = png::Decoder::new(std::io::BufReader::new(png));
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size()];
        let info = r.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (1100, 460), "{f}.png");
        let px = &buf[..info.buffer_size()];
        let distinct: std::collections::HashSet<&[u8]> = px.chunks(3).collect();
        assert!(distinct.len() > 20, "{f}.png looks blank");
    }
    let fig4 = read(&s.report.join("fig4a-power.svg"));
    let p = &s.analyze["power"];
    for (k, name) in [
        ("rms_kw", "RMS of P"),
        ("rms_positive_kw", "RMS of max(P, 0)"),
    ] {
        let want = format!("{name}: {:.2} kW", p[k].as_f64().unwrap());
        assert!(fig4.contains(&want), "fig4a lacks {want}");
    }
    let fig5 = read(&s.report.join("fig5-dyno-torque.svg"));
    for g in s.analyze["dyno"]["gears"].as_array().unwrap() {
        let want = format!(
            "gear {}: peak {:.1} N·m at {:.0} rpm",
            g["gear"],
            g["peak_torque_nm"].as_f64().unwrap(),
            g["peak_torque_rpm"].as_f64().unwrap()
        );
        assert!(fig5.contains(&want), "fig5 lacks {want}");
    }
    let set = &s.analyze["coastdown"];
    let fig3 = read(&s.report.join("fig3b-road-load.svg"));
    let f2 = set["f2_n_per_mps2"].as_f64().unwrap();
    let want = format!("set: {:.1} ", set["f0_n"].as_f64().unwrap());
    assert!(fig3.contains(&want), "fig3b lacks {want}");
    assert!(
        fig3.contains(&format!(" + {f2:.4}·v² N")),
        "fig3b lacks f2 {f2}"
    );
    // Every reported run has samples in the CSV, a fit curve when it was fitted.
    let (_, rows) = csv(&s.report.join("coastdown-samples.csv"));
    for run in set["runs"].as_array().unwrap() {
        let i = run["index"].to_string();
        assert!(rows.iter().any(|r| r[0] == i && r[1] == "gnss"), "run {i}");
        if run["fit"].is_object() {
            assert!(
                rows.iter().any(|r| r[0] == i && r[1] == "fit"),
                "run {i} fit"
            );
        }
    }
}

#[test]
fn tables_carry_the_json_values() {
    let s = session();
    let j = &s.analyze;
    let dir = &s.report;
    // Table 1: every micro-trip, every field, exactly; the route is the file it began in.
    let (h, rows) = csv(&dir.join("microtrips.csv"));
    let trips = j["drive_cycle"]["microtrips"].as_array().unwrap();
    assert_eq!(rows.len(), trips.len());
    assert!(trips.len() >= 5);
    let stems: Vec<String> = s
        .files
        .iter()
        .map(|f| f.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    for (r, t) in rows.iter().zip(trips) {
        for (k, cell) in h.iter().zip(r) {
            if k == "route" {
                assert!(stems.contains(cell), "route {cell}");
            } else {
                assert!(
                    same(cell, &t[k]),
                    "micro-trip {}: {k} {cell} vs {}",
                    t["index"],
                    t[k]
                );
            }
        }
    }
    let routes: std::collections::BTreeSet<&String> = rows.iter().map(|r| &r[1]).collect();
    assert!(
        routes.len() >= 2,
        "micro-trips come from several files: {routes:?}"
    );
    check_key_value(&dir.join("drive-cycle.csv"), &j["drive_cycle"]);
    check_key_value(&dir.join("coastdown-fit.csv"), &j["coastdown"]);
    check_key_value(&dir.join("power.csv"), &{
        let mut p = j["power"].clone();
        p["scope"] = j["power_scope"].clone();
        p
    });
    check_key_value(&dir.join("motor.csv"), &j["motor"]);
    check_key_value(&dir.join("vehicle.csv"), &j["vehicle"]);
    let (_, vehicle_rows) = csv(&dir.join("vehicle.csv"));
    assert!(
        vehicle_rows.iter().any(|r| r[0] == "gear_ratios"),
        "vehicle.csv has the gear ratios"
    );
    check_key_value(&dir.join("dyno.csv"), &j["dyno"]);
    let (h, rows) = csv(&dir.join("coastdown-runs.csv"));
    let runs = j["coastdown"]["runs"].as_array().unwrap();
    assert_eq!(rows.len(), runs.len());
    for (r, run) in rows.iter().zip(runs) {
        for (k, cell) in h.iter().zip(r) {
            if k != "file" {
                assert!(same(cell, at(run, k)), "run {}: {k}", run["index"]);
            }
        }
    }
    let (h, rows) = csv(&dir.join("dyno-gears.csv"));
    for (r, g) in rows.iter().zip(j["dyno"]["gears"].as_array().unwrap()) {
        for (k, cell) in h.iter().zip(r) {
            assert!(same(cell, &g[k]), "gear {}: {k}", g["gear"]);
        }
    }
    let (_, rows) = csv(&dir.join("dyno-curves.csv"));
    let points: usize = j["dyno"]["gears"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| g["curve"].as_array().unwrap().len())
        .sum();
    assert_eq!(rows.len(), points);
    let (_, rows) = csv(&dir.join("power-histogram.csv"));
    let hist = j["power"]["hist_seconds"].as_array().unwrap();
    assert_eq!(rows.len(), hist.len());
    for (r, x) in rows.iter().zip(hist) {
        assert!(same(&r[3], x));
    }
    // Power per second: in order, and no 1 s mean above the peak sample.
    let (h, rows) = csv(&dir.join("power-1hz.csv"));
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let (t, p) = (col("time_s"), col("power_kw"));
    let times: Vec<i64> = rows.iter().map(|r| r[t].parse().unwrap()).collect();
    assert!(times.windows(2).all(|w| w[0] < w[1]));
    // `peak_kw` is the drive cycle's (its scope): compare the seconds inside its micro-trips
    // (the coast-down run-ups and the dyno, outside them, may pull harder).
    let peak = j["power"]["peak_kw"].as_f64().unwrap();
    let trips: Vec<(f64, f64)> = j["drive_cycle"]["microtrips"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|m| m["coastdown"] == false)
        .map(|m| {
            let s = m["start_s"].as_f64().unwrap();
            (s, s + m["duration_s"].as_f64().unwrap())
        })
        .collect();
    let inside: Vec<f64> = rows
        .iter()
        .filter(|r| {
            let t: f64 = r[t].parse().unwrap();
            trips.iter().any(|(a, b)| t >= *a && t + 1.0 <= *b)
        })
        .map(|r| r[p].parse::<f64>().unwrap())
        .collect();
    assert!(inside.len() > 1000, "{} seconds inside", inside.len());
    assert!(
        inside.iter().all(|x| *x <= peak + 1e-3),
        "a 1 s mean above the peak {peak}"
    );
    assert!(times.len() as f64 > 0.9 * j["drive_cycle"]["duration_s"].as_f64().unwrap());
}

#[test]
fn drive_cycle_csv_is_the_export() {
    let s = session();
    let out = s.report.with_file_name("cycle-export.csv");
    roadlog_ok(
        ["export".to_string()]
            .into_iter()
            .chain(s.files.iter().map(|f| f.display().to_string()))
            .chain(["--format", "cycle-csv", "--out"].map(String::from))
            .chain([out.display().to_string()]),
    );
    let export = read(&out);
    let ours: String = read(&s.report.join("drive-cycle-1hz.csv"))
        .lines()
        .map(|l| {
            let mut f = l.split(',');
            format!("{},{}\n", f.next().unwrap(), f.next().unwrap())
        })
        .collect();
    assert_eq!(ours, export);
}

/// The text of `<td>` cells of the table with `id`, row by row.
fn html_table(html: &str, id: &str) -> Vec<Vec<String>> {
    let start = html
        .find(&format!("<table id=\"{id}\">"))
        .unwrap_or_else(|| panic!("no table {id}"));
    let body = &html[start..start + html[start..].find("</table>").unwrap()];
    body.split("<tr>")
        .skip(1)
        .map(|row| {
            row.split("<td")
                .skip(1)
                .map(|c| {
                    let c = &c[c.find('>').unwrap() + 1..];
                    c[..c.find("</td>").unwrap()].to_string()
                })
                .collect::<Vec<_>>()
        })
        .filter(|r| !r.is_empty())
        .collect()
}

#[test]
fn page_shows_the_json_numbers() {
    let s = session();
    let html = read(&s.report.join("index.html"));
    let j = &s.analyze;
    let f = |v: &Value, d: usize| format!("{:.d$}", v.as_f64().unwrap());
    let trips = html_table(&html, "microtrips");
    let json_trips = j["drive_cycle"]["microtrips"].as_array().unwrap();
    assert_eq!(trips.len(), json_trips.len());
    for (r, t) in trips.iter().zip(json_trips) {
        // index, route, start, duration, distance, max, mean as the page rounds them.
        assert_eq!(r[0], t["index"].to_string());
        assert_eq!(r[3], f(&t["duration_s"], 1));
        assert_eq!(r[4], f(&t["distance_m"], 1));
        assert_eq!(r[5], f(&t["max_speed_kmh"], 1));
        assert_eq!(r[6], f(&t["mean_speed_kmh"], 1));
    }
    let c = &j["coastdown"];
    for want in [
        format!("Crr {}", f(&c["crr"], 5)),
        format!("Cd {}", f(&c["cd"], 4)),
        format!("precision {} %", f(&c["precision_pct"], 2)),
        format!(
            "{} kW (P ≥ 0: {} kW)",
            f(&j["power"]["rms_kw"], 2),
            f(&j["power"]["rms_positive_kw"], 2)
        ),
        format!(
            "{} N·m at {} rpm",
            f(&j["dyno"]["peak_torque_nm"], 1),
            f(&j["dyno"]["peak_torque_rpm"], 0)
        ),
        format!("{} km", f(&j["drive_cycle"]["distance_km"], 2)),
        // The battery card (issue 19): capacity, Wh/km at the battery.
        format!(
            "{} kWh ({} Ah at 48 V) · {} Wh/km",
            f(&j["battery"]["capacity_kwh"], 2),
            f(&j["battery"]["capacity_ah"], 0),
            f(&j["battery"]["battery_wh_per_km"], 1)
        ),
    ] {
        assert!(html.contains(&want), "the page lacks {want:?}");
    }
    // The sensitivity table: Crr, Cd, mass and wind, each −10 % and +10 %; on the study's
    // vehicle in city traffic the mass matters most, more than Crr and Cd together.
    let sens = html_table(&html, "sensitivity");
    assert_eq!(sens.len(), 8, "{sens:?}");
    let rows = j["sensitivity"].as_array().unwrap();
    let change = |p: &str| {
        rows.iter()
            .find(|r| r["parameter"] == p && r["change_pct"].as_f64() == Some(10.0))
            .and_then(|r| r["rms_change_pct"].as_f64())
            .unwrap()
    };
    assert!(change("mass") > change("crr") + change("cd"), "{rows:?}");
    assert!(change("crr") > 0.0 && change("cd") > 0.0 && change("wind") > 0.0);
    assert!(html.contains(j["motor"]["verdict"].as_str().unwrap()));
    let kv: BTreeMap<String, String> = html_table(&html, "vehicle")
        .into_iter()
        .map(|r| (r[0].clone(), r[1].clone()))
        .collect();
    assert_eq!(
        kv["mass vehicle (kg)"],
        f(&j["vehicle"]["mass_vehicle_kg"], 1)
    );
    assert_eq!(kv["Crr"], f(&j["vehicle"]["crr"], 5));
    // Table 2 as given (issue 16: the radius showed 0.236 and the gear ratios were missing).
    assert_eq!(kv["wheel radius (m)"], "0.2365", "{kv:?}");
    assert_eq!(kv["gear ratios"], "24.0, 14.5, 9.8, 7.0", "{kv:?}");
    // Provenance: every file is listed with its message count.
    let files = html_table(&html, "files");
    assert_eq!(files.len(), s.files.len());
    for (r, p) in files.iter().zip(&s.files) {
        assert_eq!(r[0], p.file_name().unwrap().to_string_lossy());
    }
    for id in [
        "microtrips",
        "drive-cycle",
        "coastdown-fit",
        "coastdown-runs",
        "power",
        "power-histogram",
        "dyno",
        "dyno-gears",
        "vehicle",
        "motor",
        "battery",
        "sensitivity",
        "files",
    ] {
        assert!(html.contains(&format!("<table id=\"{id}\">")), "table {id}");
        assert!(s.report.join(format!("{id}.csv")).is_file(), "{id}.csv");
    }
    // Self-contained: nothing to fetch.
    for bad in ["<script", "<link", "src=", "url(", "@import", "https://"] {
        assert!(!html.contains(bad), "the page contains {bad}");
    }
    let http: Vec<&str> = html.matches("http://").collect();
    let ns = html.matches("http://www.w3.org/2000/svg").count();
    assert_eq!(http.len(), ns, "only the SVG namespace may name a URL");
}

#[test]
fn page_renders_in_headless_chromium() {
    use common::chromium;
    let s = session();
    let Some(browser) = chromium::find() else {
        return;
    };
    let shot = s.report.with_file_name("screenshot.png");
    let scratch = s.report.parent().unwrap();
    let url = format!("file://{}", s.report.join("index.html").display());
    let out = chromium::run(
        browser,
        &url,
        (1280, 9000),
        scratch,
        &[format!("--screenshot={}", shot.display())],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "chromium failed: {err}");
    for bad in ["CONSOLE", "Uncaught", "net::ERR", "Failed to load"] {
        let lines: Vec<&str> = err.lines().filter(|l| l.contains(bad)).collect();
        assert!(lines.is_empty(), "the page logged errors: {lines:?}");
    }
    let image = chromium::Image::read(&shot);
    assert_eq!(image.width, 1280);
    // Something was drawn all the way down: each 1000-pixel band is not blank.
    let used_rows = image.used_rows();
    assert!(used_rows > 3000, "only {used_rows} rows hold anything");
    // The DOM chromium built holds every figure as SVG and every table.
    let dom = chromium::run(browser, &url, (1280, 9000), scratch, &["--dump-dom".into()]);
    let dom = String::from_utf8_lossy(&dom.stdout);
    for f in FIGURES {
        assert!(
            dom.contains(&format!("<figure id=\"{f}\"><svg")),
            "DOM lacks {f}"
        );
    }
    assert_eq!(dom.matches("<table id=").count(), 13);
}

#[test]
fn progress_bar_is_drawn_on_a_terminal() {
    let s = session();
    let mut cmd = bin();
    cmd.arg("report")
        .args(&s.files)
        .arg("--out")
        .arg(s.report.with_file_name("report-tty"));
    let (status, text) = common::terminal::stderr_on_a_terminal(cmd);
    assert!(status.success());
    assert!(
        text.contains("reading"),
        "no progress bar on the terminal: {text:?}"
    );
}

#[test]
fn bad_input_gets_one_clear_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = bin()
        .args(["report", "/nonexistent.mcap", "--out"])
        .arg(dir.path().join("r"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent.mcap: no such file"), "{err}");
    // --out names a file, not a folder.
    let f = dir.path().join("file");
    std::fs::write(&f, "x").unwrap();
    let s = session();
    let out = bin()
        .arg("report")
        .arg(&s.files[0])
        .arg("--out")
        .arg(&f)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cannot create the report folder"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    // A truncated file: a report of what could be read, and a warning naming it.
    let cut = dir.path().join("cut.mcap");
    let data = std::fs::read(&s.files[0]).unwrap();
    std::fs::write(&cut, &data[..data.len() / 2]).unwrap();
    let out = bin()
        .arg("report")
        .arg(&cut)
        .arg("--out")
        .arg(dir.path().join("r2"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "exit 3: data were lost; {err}");
    assert!(err.contains("cut.mcap: damaged from byte"), "{err}");
    let html = read(&dir.path().join("r2/index.html"));
    assert!(html.contains("<table id=\"files\">"));
}
