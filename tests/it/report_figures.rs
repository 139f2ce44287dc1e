//! The report's figures looked at as a reader would, from the SVGs of the seeded demo's
//! report: every micro-trip named inside its band, ticks without needless decimals and
//! inside the figure, coast-down runs that do not hide each other, fits only over the
//! measured speeds with the formula's unit said, the RMS lines told apart and the legend off
//! the data, histogram bars as wide as their bins. (`tests/it/report.rs` renders the page in
//! Chromium; these checks read what it draws.)

use crate::common;

use common::svg::{Text, attr, extent, is_tick, legend_box, num, points, tags, tags_at, texts};

use std::path::Path;
use std::sync::OnceLock;

struct Report {
    dir: tempfile::TempDir,
}

impl Report {
    fn svg(&self, name: &str) -> String {
        std::fs::read_to_string(self.dir.path().join("r").join(format!("{name}.svg"))).unwrap()
    }
    fn json(&self) -> serde_json::Value {
        let p = self.dir.path().join("r").join("report.json");
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    }
}

fn report() -> &'static Report {
    static R: OnceLock<Report> = OnceLock::new();
    R.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let files = common::seeded_demo(&dir.path().join("d"), "drive,coastdown,dyno");
        let out: &Path = &dir.path().join("r");
        let mut args = vec!["report".to_string()];
        args.extend(files.iter().map(|f| f.display().to_string()));
        args.extend(["--out".to_string(), out.display().to_string()]);
        common::roadlog_ok(&args);
        Report { dir }
    })
}

use common::REPORT_FIGURES as FIGURES;

#[test]
fn ticks_have_no_needless_decimals_and_stay_inside_the_figure() {
    for name in FIGURES {
        let svg = report().svg(name);
        let width = num(tags(&svg, "svg")[0], "width");
        let ticks: Vec<Text> = texts(&svg).into_iter().filter(is_tick).collect();
        assert!(ticks.len() >= 6, "{name}: ticks {ticks:?}");
        for t in &ticks {
            assert!(
                !t.text.ends_with(".0") && !t.text.ends_with('.'),
                "{name}: tick `{}`",
                t.text
            );
            let (a, b) = extent(t);
            assert!(
                a >= 0.0 && b <= width,
                "{name}: tick `{}` at {a:.0}..{b:.0} outside 0..{width}",
                t.text
            );
        }
        for t in texts(&svg).iter().filter(|t| !t.rotated) {
            let (a, b) = extent(t);
            assert!(
                a >= -2.0 && b <= width + 2.0,
                "{name}: `{}` at {a:.0}..{b:.0} is cut",
                t.text
            );
        }
    }
}

#[test]
fn every_micro_trip_is_named_inside_its_band() {
    let r = report();
    let trips = r.json()["drive_cycle"]["microtrips"]
        .as_array()
        .unwrap()
        .clone();
    assert!(trips.len() >= 10, "{}", trips.len());
    let svg = r.svg("fig1-drive-cycle");
    let labels = texts(&svg);
    // The band rectangles in time order: pixel x = a + b·t; take a and b from the first and
    // last trip's band edges.
    let rects: Vec<(f64, f64)> = tags(&svg, "rect")
        .iter()
        .map(|t| (num(t, "x"), num(t, "width")))
        .filter(|(_, w)| *w > 0.0)
        .collect();
    let plot_w = rects.iter().map(|r| r.1).fold(0.0, f64::max);
    let bands: Vec<(f64, f64)> = rects
        .iter()
        .filter(|r| r.1 < plot_w)
        .map(|&(x, w)| (x, x + w))
        .collect();
    assert_eq!(bands.len(), trips.len(), "a band per micro-trip");
    for (t, (a, b)) in trips.iter().zip(&bands) {
        let name = if t["coastdown"].as_bool().unwrap() {
            format!("C{}", t["index"])
        } else {
            t["index"].to_string()
        };
        let l = labels
            .iter()
            .find(|l| l.text == name && l.y < 120.0) // at the top, not a tick
            .unwrap_or_else(|| panic!("micro-trip {name} has no label"));
        assert_eq!(l.anchor, "middle", "{name}");
        assert!(
            l.x >= *a - 1.0 && l.x <= *b + 1.0,
            "label {name} at {} outside its band {a}..{b}",
            l.x
        );
    }
}

#[test]
fn coinciding_coast_down_runs_stay_apart() {
    let svg = report().svg("fig3a-coastdown-runs");
    let all = texts(&svg);
    let panels = all
        .iter()
        .filter(|t| t.text.starts_with("heading "))
        .count();
    assert_eq!(panels, 2, "one panel per direction");
    // The fitted lines (width 2): in each panel no two runs' lines coincide.
    let lines: Vec<Vec<(f64, f64)>> = tags(&svg, "polyline")
        .iter()
        .filter(|t| attr(t, "stroke-width").as_deref() == Some("2"))
        .map(|t| points(t))
        .filter(|p| p.len() > 20)
        .collect();
    assert!(lines.len() >= 6, "{}", lines.len());
    for (i, a) in lines.iter().enumerate() {
        for b in &lines[i + 1..] {
            let (a0, b0) = (a[0], b[0]);
            if (a0.0 - b0.0).abs() > 5.0 {
                continue; // the other panel
            }
            assert!(
                (a0.1 - b0.1).abs() >= 10.0,
                "two runs start within 10 px of each other: {a0:?} {b0:?}"
            );
        }
    }
    assert!(
        all.iter().any(|t| t.text.contains("+4 km/h")),
        "the offset is said"
    );
}

#[test]
fn road_load_fits_stay_over_the_measured_speeds_and_say_their_unit() {
    let svg = report().svg("fig3b-road-load");
    let all = texts(&svg);
    assert!(
        all.iter().any(|t| t.text.contains("v in m/s")),
        "the formula's unit is said"
    );
    let dots: Vec<f64> = tags(&svg, "circle").iter().map(|c| num(c, "cx")).collect();
    let lo = dots.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = dots.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let curves: Vec<Vec<(f64, f64)>> = tags(&svg, "polyline")
        .iter()
        .map(|t| points(t))
        .filter(|p| p.len() > 50)
        .collect();
    assert!(curves.len() >= 7, "six fits and the set: {}", curves.len());
    for c in &curves {
        let x0 = c.first().unwrap().0;
        let x1 = c.last().unwrap().0;
        assert!(
            x0 >= lo - 3.0 && x1 <= hi + 3.0,
            "a fit drawn at {x0}..{x1} px beyond the data at {lo}..{hi} px"
        );
        // Smooth: no step of more than 3 px between neighbouring points.
        assert!(
            c.windows(2).all(|w| (w[1].0 - w[0].0).abs() <= 3.0),
            "a stair-stepped curve"
        );
    }
}

#[test]
fn the_rms_lines_are_told_apart_and_the_legend_is_off_the_data() {
    let svg = report().svg("fig4a-power");
    let all = texts(&svg);
    // Named with their values in the legend, and nowhere over the trace: two names at the
    // lines' ends printed over each other when the values were close.
    let named: Vec<&Text> = all
        .iter()
        .filter(|t| t.text.starts_with("RMS of"))
        .collect();
    assert_eq!(named.len(), 2, "each RMS line named once: {named:?}");
    assert!(
        named
            .iter()
            .all(|t| t.text.ends_with(" kW") && t.anchor == "start"),
        "the names are the legend's entries, with the value: {named:?}"
    );
    let dashes: Vec<&str> = tags(&svg, "polyline")
        .into_iter()
        .filter(|t| attr(t, "stroke-width").as_deref() == Some("2") && points(t).len() == 2)
        .collect();
    let colours: std::collections::BTreeSet<String> =
        dashes.iter().filter_map(|t| attr(t, "stroke")).collect();
    assert!(
        colours.len() >= 2,
        "two RMS lines in two colours: {colours:?}"
    );
    // The legend's box (the translucent white rectangle with a border) holds no point of
    // the power trace.
    let legend = legend_box(&svg);
    for t in &named {
        let inside = t.x > legend.0 && t.x < legend.2 && t.y > legend.1 && t.y < legend.3;
        assert!(inside, "an RMS name outside the legend: {t:?}");
    }
    let trace: Vec<(f64, f64)> = tags(&svg, "polyline")
        .iter()
        .filter(|t| attr(t, "stroke").as_deref() == Some("#1F77B4"))
        .map(|t| points(t))
        .filter(|p| p.len() > 2) // not the legend's own sample line
        .flatten()
        .collect();
    assert!(trace.len() > 100);
    let inside = trace
        .iter()
        .filter(|(x, y)| *x > legend.0 && *x < legend.2 && *y > legend.1 && *y < legend.3)
        .count();
    assert_eq!(inside, 0, "the legend {legend:?} covers {inside} points");
}

#[test]
fn coast_down_speeds_are_open_beads_over_their_fits() {
    let svg = report().svg("fig3a-coastdown-runs");
    let fits: Vec<(usize, String)> = tags_at(&svg, "polyline")
        .into_iter()
        .filter(|(_, t)| attr(t, "stroke-width").as_deref() == Some("2") && points(t).len() > 20)
        .filter_map(|(at, t)| Some((at, attr(t, "stroke")?)))
        .collect();
    assert!(fits.len() >= 6, "a fit per run: {}", fits.len());
    let circles = tags_at(&svg, "circle");
    for (at, colour) in &fits {
        // The run's rings: its colour around, big enough to see, each over a white disc at
        // the same centre, all drawn after (over) the run's fitted line.
        let rings: Vec<(usize, &str)> = circles
            .iter()
            .copied()
            .filter(|(_, c)| attr(c, "stroke").as_deref() == Some(colour.as_str()))
            .filter(|(_, c)| attr(c, "fill").as_deref() == Some("none"))
            .collect();
        assert!(rings.len() >= 20, "run in {colour}: {} rings", rings.len());
        for (ring_at, ring) in &rings {
            assert!(num(ring, "r") >= 2.5, "a dot too small to see: {ring}");
            assert!(ring_at > at, "a dot of {colour} drawn under its fit");
            let centre = (num(ring, "cx"), num(ring, "cy"));
            let disc = circles.iter().any(|(_, c)| {
                attr(c, "fill").as_deref() == Some("#FFFFFF")
                    && (num(c, "cx"), num(c, "cy")) == centre
            });
            assert!(
                disc,
                "a ring of {colour} at {centre:?} is not open (no white inside)"
            );
        }
    }
}

#[test]
fn road_load_legend_names_each_direction_the_set_and_the_coefficients() {
    let r = report();
    let set = &r.json()["coastdown"];
    let svg = r.svg("fig3b-road-load");
    let all = texts(&svg);
    let directions: Vec<&Text> = all
        .iter()
        .filter(|t| t.text.starts_with("heading ") && t.text.ends_with("(points and fits)"))
        .collect();
    assert_eq!(
        directions.len(),
        2,
        "one legend entry per direction: {directions:?}"
    );
    for d in &directions {
        assert!(
            d.text.contains("runs "),
            "the direction's runs are named: {}",
            d.text
        );
    }
    let set_line: Vec<&Text> = all.iter().filter(|t| t.text.starts_with("set: ")).collect();
    assert_eq!(set_line.len(), 1, "{set_line:?}");
    let f1_fixed = set["f1_significant"].is_null();
    let text = &set_line[0].text;
    assert_eq!(
        text.contains("f1 fixed at 0"),
        f1_fixed,
        "the set says whether f1 was fitted: {text}"
    );
    if f1_fixed {
        assert!(
            !text.contains("·v "),
            "a term fixed at zero is printed: {text}"
        );
    }
    // Crr and Cd on the figure itself, as the PNG is often seen without the page.
    let crr = set["crr"].as_f64().expect("a fitted Crr");
    let coefficients = all
        .iter()
        .find(|t| t.text.starts_with("Crr ") && t.text.contains("Cd "))
        .unwrap_or_else(|| panic!("no Crr/Cd line in Fig. 3b: {all:?}"));
    let shown: f64 = coefficients.text["Crr ".len()..]
        .split_whitespace()
        .next()
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN);
    assert!(
        (shown - crr).abs() <= 5e-4 * crr.abs().max(1e-3) + 1e-5,
        "Crr shown {shown}, fitted {crr}"
    );
    // Written where no measured point is.
    let (left, right) = extent(coefficients);
    let (top, bottom) = coefficients.rows();
    let covered = tags(&svg, "circle")
        .iter()
        .filter(|c| {
            let (x, y) = (num(c, "cx"), num(c, "cy"));
            x >= left && x <= right && y >= top && y <= bottom
        })
        .count();
    assert_eq!(covered, 0, "the Crr/Cd line covers {covered} points");
}

#[test]
fn histogram_bars_are_as_wide_as_their_bins() {
    let r = report();
    let edges: Vec<f64> = r.json()["power"]["hist_edges_kw"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let svg = r.svg("fig4b-power-histogram");
    // Bars: filled rectangles of the two bar colours, in x order (not the legend's swatches).
    let legend = legend_box(&svg);
    let mut bars: Vec<(f64, f64)> = tags(&svg, "rect")
        .iter()
        .filter(|t| {
            matches!(attr(t, "fill").as_deref(), Some("#1F77B4" | "#FF7F0E"))
                && num(t, "width") > 0.0
                && !(num(t, "x") > legend.0
                    && num(t, "x") < legend.2
                    && num(t, "y") > legend.1
                    && num(t, "y") < legend.3)
        })
        .map(|t| (num(t, "x"), num(t, "width")))
        .collect();
    bars.sort_by(|a, b| a.0.total_cmp(&b.0));
    bars.dedup_by(|a, b| (a.0 - b.0).abs() < 0.5);
    assert_eq!(bars.len(), edges.len() + 1, "{bars:?}");
    // Pixels per kW from the 1 kW bin "0 to 1"; every closed bin's width follows its range.
    let k = edges.iter().position(|&e| e == 1.0).unwrap();
    let px_per_kw = bars[k + 1].1 / (edges[k] - edges[k - 1]);
    for i in 1..edges.len() {
        let want = px_per_kw * (edges[i] - edges[i - 1]);
        assert!(
            (bars[i].1 - want).abs() <= 2.0,
            "bin {} to {}: {} px wide, want {want:.0}",
            edges[i - 1],
            edges[i],
            bars[i].1
        );
    }
    assert!(
        texts(&svg).iter().any(|t| t.text.contains("%/kW")),
        "the axis says the bar height is per kW"
    );
}

#[test]
fn standing_still_is_not_counted_as_traction() {
    let r = report();
    let power = &r.json()["power"];
    let standing = power["standstill_s"]
        .as_f64()
        .expect("standstill_s in report.json");
    assert!(
        standing > 1.0,
        "the seeded drive stands at its stops: {standing}"
    );
    let edges: Vec<f64> = power["hist_edges_kw"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let zero_bin = edges.iter().position(|&e| e == 0.0).unwrap() + 1;
    let in_bin = power["hist_seconds"][zero_bin].as_f64().unwrap();
    let svg = r.svg("fig4b-power-histogram");
    let bar = |fill: &str| -> Vec<(f64, f64, f64, f64)> {
        tags(&svg, "rect")
            .into_iter()
            .filter(|t| attr(t, "fill").as_deref() == Some(fill) && num(t, "width") > 20.0)
            .map(|t| (num(t, "x"), num(t, "y"), num(t, "width"), num(t, "height")))
            .collect()
    };
    let grey = bar("#969696");
    assert_eq!(grey.len(), 1, "one grey standing part: {grey:?}");
    let g = grey[0];
    let traction = bar("#FF7F0E")
        .into_iter()
        .find(|o| (o.0 - g.0).abs() < 0.5)
        .expect("the moving part sits on the standing part");
    assert!(
        (traction.1 + traction.3 - g.1).abs() <= 1.0,
        "stacked: {traction:?} on {g:?}"
    );
    // Heights in the ratio of the seconds.
    let share = g.3 / (g.3 + traction.3);
    assert!(
        (share - standing / in_bin).abs() < 0.02,
        "grey is {share:.3} of the bar, standing is {:.3} of its seconds",
        standing / in_bin
    );
    let all = texts(&svg);
    let label = format!(
        "{} s moving + {} s standing",
        (in_bin - standing).round(),
        standing.round()
    );
    assert!(all.iter().any(|t| t.text == label), "no label {label:?}");
    assert!(
        all.iter().any(|t| t.text.starts_with("standing still")
            && t.text.ends_with(&format!("{} s", standing.round()))),
        "the legend names the standing time"
    );
}

/// The key/value tables list their quantities in the order of the analysis (what is counted,
/// then what is fitted, then the verdict), not alphabetically.
#[test]
fn key_value_tables_keep_a_logical_order() {
    let dir = report().dir.path().join("r");
    let keys = |name: &str| -> Vec<String> {
        std::fs::read_to_string(dir.join(name))
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').next().unwrap_or("").to_string())
            .collect()
    };
    let pos = |k: &[String], what: &str| {
        k.iter()
            .position(|x| x == what)
            .unwrap_or_else(|| panic!("{what} in {k:?}"))
    };
    let fit = keys("coastdown-fit.csv");
    assert_eq!(fit[0], "candidates", "{fit:?}");
    assert!(pos(&fit, "f0_n") < pos(&fit, "crr") && pos(&fit, "crr") < pos(&fit, "cd"));
    assert!(pos(&fit, "cd") < pos(&fit, "accepted"), "{fit:?}");
    let vehicle = keys("vehicle.csv");
    assert_eq!(vehicle[0], "name", "{vehicle:?}");
    assert!(pos(&vehicle, "mass_vehicle_kg") < pos(&vehicle, "wheel_radius_m"));
    let power = keys("power.csv");
    assert!(
        pos(&power, "duration_s") < pos(&power, "rms_kw"),
        "{power:?}"
    );
    for (name, k) in [
        ("coastdown-fit", &fit),
        ("vehicle", &vehicle),
        ("power", &power),
    ] {
        let mut sorted = k.clone();
        sorted.sort();
        assert_ne!(&sorted, k, "{name}: alphabetical");
    }
}

/// Crr and Cd are shown with their 95 % intervals where a user reads them: the report's
/// card and Fig. 3b's caption, and `analyze`'s summary (with the wind's).
#[test]
fn crr_and_cd_are_shown_with_their_intervals() {
    let r = report();
    let c = &r.json()["coastdown"];
    // The half-width to two significant digits, the value to the same decimal.
    let pm = |k: &str, ci: &str| {
        let (x, u) = (c[k].as_f64().unwrap(), c[ci].as_f64().unwrap());
        let d = (1 - u.log10().floor() as i32).max(0) as usize;
        format!("{x:.d$} ± {u:.d$}")
    };
    let crr = pm("crr", "crr_ci95");
    let cd = pm("cd", "cd_ci95");
    let html = std::fs::read_to_string(r.dir.path().join("r").join("index.html")).unwrap();
    assert!(
        html.matches(&crr).count() >= 2,
        "card and caption show {crr}"
    );
    assert!(html.matches(&cd).count() >= 2, "card and caption show {cd}");
    let files = common::mcaps(&r.dir.path().join("d"));
    let mut args = vec!["analyze".to_string()];
    args.extend(files.iter().map(|p| p.display().to_string()));
    let out = common::roadlog_ok(&args);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains(&format!("Crr {crr}, Cd {cd}")), "{text}");
    let wind = format!(
        "wind along the road {} m/s",
        pm("wind_mps", "wind_ci95_mps")
    );
    assert!(text.contains(&wind), "{text}");
}

/// What Chromium draws of the figures, pixel by pixel: the open dots of Fig. 3a are white
/// inside and in their run's colour around (over the fitted line, which crosses each
/// centre), and the standing part of Fig. 4b's 0 kW bar is grey.
#[test]
fn figures_read_right_in_chromium() {
    use common::chromium;
    let Some(browser) = chromium::find() else {
        return;
    };
    let r = report();
    let scratch = tempfile::tempdir().unwrap();
    let file = |name: &str| r.dir.path().join("r").join(format!("{name}.svg"));
    let size = (1100, 460);

    let svg = r.svg("fig3a-coastdown-runs");
    let shot = chromium::figure(browser, &file("fig3a-coastdown-runs"), size, scratch.path());
    let rings: Vec<&str> = tags(&svg, "circle")
        .into_iter()
        .filter(|c| attr(c, "fill").as_deref() == Some("none"))
        .collect();
    assert!(rings.len() > 100, "{} rings", rings.len());
    let open = rings
        .iter()
        .filter(|c| {
            let (x, y, rad) = (num(c, "cx"), num(c, "cy"), num(c, "r"));
            let colour = chromium::hex(&attr(c, "stroke").unwrap_or_default());
            let centre_white = chromium::near(shot.at(x, y), [255, 255, 255], 40);
            let ring_coloured = [(rad, 0.0), (-rad, 0.0), (0.0, rad), (0.0, -rad)]
                .iter()
                .any(|(dx, dy)| chromium::near(shot.at(x + dx, y + dy), colour, 90));
            centre_white && ring_coloured
        })
        .count();
    assert!(
        open * 10 >= rings.len() * 9,
        "only {open} of {} dots are seen as open rings in the run's colour",
        rings.len()
    );

    let svg = r.svg("fig4b-power-histogram");
    let shot = chromium::figure(
        browser,
        &file("fig4b-power-histogram"),
        size,
        scratch.path(),
    );
    let grey = tags(&svg, "rect")
        .into_iter()
        .find(|t| attr(t, "fill").as_deref() == Some("#969696") && num(t, "width") > 20.0)
        .expect("a standing part");
    let (x, y) = (
        num(grey, "x") + num(grey, "width") / 2.0,
        num(grey, "y") + num(grey, "height") / 2.0,
    );
    assert!(
        chromium::near(shot.at(x, y), [150, 150, 150], 20),
        "the standing part at ({x}, {y}) is drawn {:?}",
        shot.at(x, y)
    );
}
