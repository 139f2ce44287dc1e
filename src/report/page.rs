//! The report page: one self-contained HTML file (styles and figures inline, no script, no
//! network), laid out as the study reads: drive cycle, coast-down, power, dyno, motor,
//! vehicle, then where every number came from.

use super::figures::{self, Figure};
use super::{BuiltCycle, Content, table_file};
use crate::offline::format::provenance;
use crate::offline::format::{count, f1_warning, value as opt, value_ci};
use crate::offline::session::Analysis;
use crate::offline::tables::escape;
use std::path::Path;

/// The rendered figures (SVG text), by name.
pub struct Figures {
    pub svg: Vec<(&'static str, String)>,
}

impl Figures {
    pub fn render(a: &Analysis, built: Option<&BuiltCycle>, dir: &Path) -> anyhow::Result<Self> {
        let rep = &a.report;
        let trips = rep
            .drive_cycle
            .as_ref()
            .map_or(&[][..], |d| &d.microtrips[..]);
        fn one(f: &impl Figure, dir: &Path) -> anyhow::Result<(&'static str, String)> {
            Ok((f.name(), figures::render(f, dir)?))
        }
        let (runs, traces) = (&rep.coastdown.runs, &a.coast_traces);
        let bands: Vec<figures::Band> = trips.iter().map(figures::Band::of).collect();
        let mut svg = vec![
            one(
                &figures::DriveCycleFig {
                    trace_1hz: &a.trace_1hz,
                    trips: &bands,
                    name: "fig1-drive-cycle",
                    title: "Fig. 1  Drive cycle: speed and micro-trips",
                    x_desc: "time since the first fix",
                },
                dir,
            )?,
            one(&figures::CoastRunsFig { runs, traces }, dir)?,
            one(
                &figures::RoadLoadFig {
                    runs,
                    traces,
                    set: &rep.coastdown.set,
                },
                dir,
            )?,
            one(
                &figures::PowerFig {
                    seconds: &a.power_1hz,
                    stats: rep.power.as_ref(),
                    trips,
                },
                dir,
            )?,
            one(
                &figures::HistogramFig {
                    stats: rep.power.as_ref(),
                },
                dir,
            )?,
            one(
                &figures::DynoFig {
                    dyno: rep.dyno.as_ref(),
                },
                dir,
            )?,
        ];
        if let Some(b) = built {
            let trace: Vec<(i64, f64)> = b
                .speeds
                .iter()
                .enumerate()
                .map(|(i, &v)| (i as i64, v))
                .collect();
            let bands: Vec<figures::Band> = b
                .microtrips
                .iter()
                .enumerate()
                .map(|(i, m)| figures::Band {
                    start_s: m["cycle_start_s"].as_f64().unwrap_or(0.0),
                    duration_s: m["duration_s"].as_f64().unwrap_or(0.0),
                    index: i,
                    coastdown: false,
                })
                .collect();
            svg.push(one(
                &figures::DriveCycleFig {
                    trace_1hz: &trace,
                    trips: &bands,
                    name: "fig1b-built-cycle",
                    title: "Fig. 1b  The built drive cycle and its micro-trips",
                    x_desc: "time in the cycle",
                },
                dir,
            )?);
        }
        Ok(Self { svg })
    }

    pub fn count(&self) -> usize {
        self.svg.len()
    }

    fn figure(&self, name: &str, caption: &str) -> String {
        let svg = self
            .svg
            .iter()
            .find(|(n, _)| *n == name)
            .map_or("", |(_, s)| s.as_str());
        format!(
            "<figure id=\"{name}\">{svg}<figcaption>{} <a href=\"{name}.svg\">SVG</a> · <a href=\"{name}.png\">PNG</a></figcaption></figure>\n",
            escape(caption)
        )
    }
}

const STYLE: &str = "body{font-family:'DejaVu Sans',Arial,sans-serif;margin:24px auto;max-width:1160px;color:#222;line-height:1.4}\
h1{font-size:26px;margin-bottom:4px}h2{border-bottom:2px solid #ddd;padding-bottom:4px;margin-top:36px}\
figure{margin:16px 0}figure svg{max-width:100%;height:auto;border:1px solid #eee}\
figcaption{font-size:13px;color:#555}\
table{border-collapse:collapse;margin:12px 0;font-size:13px}caption{text-align:left;font-weight:bold;padding:4px 0}\
th,td{border:1px solid #ccc;padding:3px 7px;text-align:left}td{white-space:nowrap}th{background:#f4f4f4}td.n{text-align:right;font-variant-numeric:tabular-nums}\
.cards{display:flex;flex-wrap:wrap;gap:12px;margin:16px 0}.card{border:1px solid #ccc;border-radius:6px;padding:10px 14px;min-width:200px;flex:1}\
.card b{display:block;font-size:13px;color:#555}.card span{font-size:20px}\
.ok{background:#e8f6e8;border-color:#6b6}.bad{background:#fbeaea;border-color:#c66}\
.src{font-size:12px;color:#666}details{margin:8px 0}";

fn table_html(c: &Content, id: &str) -> String {
    match c.tables.iter().find(|t| t.id == id) {
        Some(t) => {
            let link = format!(
                "<p class=\"src\">CSV: <a href=\"{0}\">{0}</a></p>\n",
                table_file(t.id)
            );
            if t.rows.len() > 25 {
                format!(
                    "<details><summary>{} ({} rows)</summary>{}</details>{link}",
                    escape(&t.caption),
                    t.rows.len(),
                    t.html()
                )
            } else {
                format!("{}{link}", t.html())
            }
        }
        None => String::new(),
    }
}

fn card(title: &str, value: &str, class: &str) -> String {
    format!(
        "<div class=\"card {class}\"><b>{}</b><span>{}</span></div>",
        escape(title),
        escape(value)
    )
}

fn src(text: &str) -> String {
    format!("<p class=\"src\">Source: {}</p>\n", escape(text))
}

/// The whole page: a heading, the cards at a glance, then one section per analysis.
pub fn html(
    a: &Analysis,
    c: &Content,
    figs: &Figures,
    setup_source: &str,
    built: Option<&BuiltCycle>,
) -> String {
    let mut b = String::new();
    let names: Vec<String> = a
        .files
        .iter()
        .map(|f| escape(&f.path.display().to_string()))
        .collect();
    b.push_str(&format!(
        "<h1>roadlog report: {}</h1>\n<p class=\"src\">From {} · analyses configured {} · roadlog {}</p>\n",
        escape(&a.setup.vehicle.name),
        names.join(", "),
        escape(setup_source),
        crate::VERSION
    ));
    glance(a, &mut b);
    drive_cycle(a, c, figs, built, &mut b);
    coastdown(a, c, figs, &mut b);
    power(a, c, figs, &mut b);
    dyno(a, c, figs, &mut b);
    battery(a, c, &mut b);
    motor_vehicle_provenance(a, c, setup_source, &mut b);
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>roadlog report: {}</title><style>{STYLE}</style></head>\n<body>\n{b}</body></html>\n",
        escape(&a.setup.vehicle.name)
    )
}

/// The motor check's card class: ok, bad, or neither when something is unknown.
fn motor_class(m: &crate::core::analysis::motor::MotorCheck) -> &'static str {
    match (m.power_ok, m.torque_ok) {
        (Some(true), Some(true)) => "ok",
        (Some(false), _) | (_, Some(false)) => "bad",
        _ => "",
    }
}

/// The cards at a glance: drive cycle, RMS power, road load, dyno peak, motor verdict.
fn glance(a: &Analysis, b: &mut String) {
    let rep = &a.report;
    b.push_str("<div class=\"cards\" id=\"glance\">");
    b.push_str(&match &rep.drive_cycle {
        Some(d) => card(
            "Drive cycle",
            &format!(
                "{} micro-trips · {:.1} min · {:.2} km · mean {:.1} km/h",
                d.microtrips.iter().filter(|m| !m.coastdown).count(),
                d.duration_s / 60.0,
                d.distance_km,
                d.mean_speed_kmh
            ),
            "",
        ),
        None => card("Drive cycle", "no micro-trip", ""),
    });
    b.push_str(&match &rep.power {
        Some(p) => card(
            "RMS tractive power",
            &format!(
                "{} (P ≥ 0: {}) · peak {}",
                opt(p.rms_kw, 2, "kW"),
                opt(p.rms_positive_kw, 2, "kW"),
                opt(p.peak_kw, 2, "kW")
            ),
            "",
        ),
        None => card("RMS tractive power", "n/a", ""),
    });
    let set = &rep.coastdown.set;
    b.push_str(&card(
        "Road load (coast-down)",
        &format!(
            "Crr {} · Cd {} (95 %) · precision {}{}",
            value_ci(set.crr, set.crr_ci95, 5),
            value_ci(set.cd, set.cd_ci95, 4),
            opt(set.precision_pct, 2, "%"),
            if set.accepted { "" } else { " · not accepted" }
        ),
        if set.accepted { "ok" } else { "bad" },
    ));
    b.push_str(&match &rep.dyno {
        Some(d) => card(
            "Dyno peak torque",
            &format!(
                "{:.1} N·m at {:.0} rpm",
                d.peak_torque_nm, d.peak_torque_rpm
            ),
            "",
        ),
        None => card("Dyno peak torque", "no torque signal", ""),
    });
    let m = &rep.motor;
    let class = motor_class(m);
    b.push_str(&card(&format!("Motor: {}", m.name), &m.verdict, class));
    b.push_str(&match &rep.battery {
        Some(x) => card(
            &format!("Battery for {:.0} km a day", x.daily_km),
            &format!(
                "{:.2} kWh ({:.0} Ah at {} V) · {:.1} Wh/km · range {} new",
                x.capacity_kwh,
                x.capacity_ah,
                x.voltage_v,
                x.battery_wh_per_km,
                opt(x.range_km, 0, "km")
            ),
            "",
        ),
        None => card("Battery", "not sized: no drive cycle", ""),
    });
    b.push_str("</div>\n");
}

/// The battery and range sizing.
fn battery(a: &Analysis, c: &Content, b: &mut String) {
    b.push_str("<h2 id=\"battery-section\">Battery and range</h2>\n");
    match &a.report.battery {
        Some(x) => b.push_str(&src(&format!(
            "The drive cycle's {:.2} km ({}); efficiencies: {}",
            x.distance_km, a.report.power_scope, x.efficiency
        ))),
        None => b.push_str("<p>Not sized: the recordings hold no drive cycle.</p>\n"),
    }
    b.push_str(&table_html(c, "battery"));
    b.push_str(&table_html(c, "sensitivity"));
}

/// Fig. 1, Table 1 and the drive cycle; the built cycle when given.
fn drive_cycle(
    a: &Analysis,
    c: &Content,
    figs: &Figures,
    built: Option<&BuiltCycle>,
    b: &mut String,
) {
    let rep = &a.report;
    b.push_str("<h2 id=\"drive-cycle-section\">Drive cycle</h2>\n");
    b.push_str(&figs.figure(
        "fig1-drive-cycle",
        "Smoothed speed at 1 Hz; shaded bands are the micro-trips (numbered as in Table 1; grey C: coast-down manoeuvres, left out of the cycle).",
    ));
    if let Some(d) = &rep.drive_cycle
        && let (Some(f), Some(l)) = (d.microtrips.first(), d.microtrips.last())
    {
        b.push_str(&src(&provenance(a, f.start_s, l.start_s + l.duration_s)));
    }
    b.push_str(&table_html(c, "microtrips"));
    b.push_str(&table_html(c, "drive-cycle"));
    b.push_str("<p class=\"src\">1 Hz drive cycle (micro-trips only, re-timed from 0): <a href=\"drive-cycle-1hz.csv\">drive-cycle-1hz.csv</a></p>\n");

    if let Some(bc) = built {
        b.push_str("<h2 id=\"built-cycle-section\">Built drive cycle</h2>\n");
        b.push_str(&figs.figure(
            "fig1b-built-cycle",
            &format!(
                "{}: {:.1} min, {:.2} km, mean {:.1} km/h, max {:.1} km/h (shaded: its micro-trips, numbered in cycle order).",
                bc.path.display(),
                bc.stats.duration_s / 60.0,
                bc.stats.distance_km,
                bc.stats.mean_speed_kmh,
                bc.stats.max_speed_kmh
            ),
        ));
        b.push_str(&table_html(c, "built-cycle-stats"));
        b.push_str(&table_html(c, "built-cycle-microtrips"));
    }
}

/// Figs. 3a and 3b, the fitted set and the runs.
fn coastdown(a: &Analysis, c: &Content, figs: &Figures, b: &mut String) {
    let rep = &a.report;
    let set = &rep.coastdown.set;
    b.push_str("<h2 id=\"coastdown-section\">Coast-down</h2>\n");
    b.push_str(&figs.figure(
        "fig3a-coastdown-runs",
        "Each valid run's GNSS speed (dots, 10 Hz) and the integrated road-load model fitted to it (line), one panel per direction; repeats of one manoeuvre coincide, so each next run of a panel is drawn 4 km/h higher (its legend says by how much).",
    ));
    b.push_str(&figs.figure(
        "fig3b-road-load",
        &format!(
            "Road-load force from the smoothed deceleration (dots, F = −m_eff·a − m·g·sin θ), each run's fit (thin) and the set (thick), drawn over the measured speeds only; in the formula v is in m/s, the axis is in km/h: Crr {}, Cd {} (95 % over the pairs), precision {} ({}, {}).{}",
            value_ci(set.crr, set.crr_ci95, 5),
            value_ci(set.cd, set.cd_ci95, 4),
            opt(set.precision_pct, 2, "%"),
            count(set.pairs as u64, "pair"),
            if set.accepted { "accepted" } else { "not accepted" },
            f1_warning(set).map_or(String::new(), |w| format!(" Warning: {w}."))
        ),
    ));
    let runs = &rep.coastdown.runs;
    if let (Some(f), Some(l)) = (runs.first(), runs.last()) {
        b.push_str(&src(&provenance(a, f.start_s, l.end_s)));
    }
    b.push_str(&table_html(c, "coastdown-fit"));
    b.push_str(&table_html(c, "coastdown-runs"));
    b.push_str("<p class=\"src\">Run samples: <a href=\"coastdown-samples.csv\">coastdown-samples.csv</a> · force points: <a href=\"coastdown-force-points.csv\">coastdown-force-points.csv</a></p>\n");
}

/// Figs. 4a and 4b and the power tables.
fn power(a: &Analysis, c: &Content, figs: &Figures, b: &mut String) {
    let rep = &a.report;
    b.push_str("<h2 id=\"power-section\">Tractive power</h2>\n");
    b.push_str(&figs.figure(
        "fig4a-power",
        &format!(
            "Power at the wheels P = F·v, 1 s means over the whole recording (grey: coast-down trips). RMS lines over {}.",
            rep.power_scope
        ),
    ));
    b.push_str(&figs.figure(
        "fig4b-power-histogram",
        "Time of the drive cycle spent in each power band, as share of time per kW: each bar's area is its share, so bands of unequal width compare fairly (blue: braking, P < 0; orange: traction; lighter: the open end bands, drawn as wide as their neighbours; seconds above each bar).",
    ));
    if let (Some(f), Some(l)) = (a.power_1hz.first(), a.power_1hz.last()) {
        b.push_str(&src(&provenance(a, f.second as f64, l.second as f64 + 1.0)));
    }
    b.push_str(&table_html(c, "power"));
    b.push_str(&table_html(c, "power-histogram"));
    b.push_str(
        "<p class=\"src\">Power per second: <a href=\"power-1hz.csv\">power-1hz.csv</a></p>\n",
    );
}

/// Fig. 5, the CAN files it came from, and the dyno tables.
fn dyno(a: &Analysis, c: &Content, figs: &Figures, b: &mut String) {
    let rep = &a.report;
    b.push_str("<h2 id=\"dyno-section\">Dyno torque</h2>\n");
    b.push_str(&figs.figure(
        "fig5-dyno-torque",
        "Torque against engine speed per gear (the highest torque per 250 rpm bin), peak marked.",
    ));
    let can_files: Vec<String> = a
        .files
        .iter()
        .filter(|f| f.can_signal_messages > 0)
        .map(|f| {
            format!(
                "{} ({} CAN signal messages, {} to {})",
                crate::offline::format::file_name(&f.path),
                f.can_signal_messages,
                f.first_log_ns
                    .map_or("?".into(), |t| crate::offline::format::utc(t as f64 / 1e9)),
                f.last_log_ns
                    .map_or("?".into(), |t| crate::offline::format::utc(t as f64 / 1e9)),
            )
        })
        .collect();
    if !can_files.is_empty() {
        b.push_str(&src(&format!(
            "{}; torque signal {}",
            can_files.join(", "),
            a.setup.signals.torque.as_deref().unwrap_or("(none mapped)")
        )));
    }
    b.push_str(&table_html(c, "dyno"));
    b.push_str(&table_html(c, "dyno-gears"));
    if rep.dyno.is_some() {
        b.push_str(
            "<p class=\"src\">Curves: <a href=\"dyno-curves.csv\">dyno-curves.csv</a></p>\n",
        );
    }
}

/// The motor verdict, the vehicle, the files read, the replay check and the physics note.
fn motor_vehicle_provenance(a: &Analysis, c: &Content, setup_source: &str, b: &mut String) {
    let m = &a.report.motor;
    let class = motor_class(m);
    b.push_str("<h2 id=\"motor-section\">Motor check</h2>\n");
    b.push_str(&format!(
        "<p class=\"card {class}\" id=\"verdict\">{}</p>\n",
        escape(&m.verdict)
    ));
    b.push_str(&table_html(c, "motor"));
    b.push_str("<h2 id=\"vehicle-section\">Vehicle</h2>\n");
    b.push_str(&src(setup_source));
    b.push_str(&table_html(c, "vehicle"));
    b.push_str("<h2 id=\"provenance-section\">Where the numbers come from</h2>\n");
    b.push_str(&table_html(c, "files"));
    if let Some(o) = a.origin_s {
        b.push_str(&format!(
            "<p>Times are seconds since the first fix the analyses used, {} (GNSS time when the receiver gives it, else the recorder's log time).</p>\n",
            crate::offline::format::utc(o)
        ));
    }
    if let Some(k) = &a.check {
        b.push_str(&format!(
            "<p id=\"replay-check\">Replay check: {} analysis messages recorded live, {} recomputed here, {} differ{}.</p>\n",
            k.recorded,
            k.recomputed,
            k.differing,
            k.first_difference
                .as_ref()
                .map_or(String::new(), |d| format!(" (first: {})", escape(d)))
        ));
    }
    b.push_str("<p>All results as one JSON object (the output of <code>roadlog analyze --json</code>): <a href=\"report.json\">report.json</a>. Series: ");
    let links: Vec<String> = c
        .series
        .iter()
        .map(|(n, _)| format!("<a href=\"{n}\">{n}</a>"))
        .collect();
    b.push_str(&links.join(" · "));
    b.push_str("</p>\n");
    b.push_str("<h2>Physics</h2>\n<p>The study's equations are used corrected: grade force m·g·sin θ (the paper wrote cos), aerodynamic drag ½·ρ·Cd·A·v² (the paper dropped v²), wheel torque from every force including grade (the paper left grade out), and power P = F·v as a rate whose integral is energy (the paper wrote power as an integral). RMS is given both over all samples (P) and over traction only (max(P, 0)).</p>\n");
}

#[cfg(test)]
mod tests {
    #[test]
    fn style_has_no_external_reference() {
        assert!(!super::STYLE.contains("url("));
        assert!(!super::STYLE.contains("@import"));
    }
}
