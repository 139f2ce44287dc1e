//! Figs. 3a and 3b: the coast-down runs with their fits, and the road-load force.

use super::*;

/// Fig. 3a: each plotted coast-down run's speed against time from its start, with the fit.
pub struct CoastRunsFig<'a> {
    pub runs: &'a [CoastRun],
    pub traces: &'a [RunTrace],
}

/// The runs a report plots: the valid ones. (Invalid candidates are traffic decelerations,
/// braking or drive; their fits are no road load and are only listed in the runs table.)
pub fn plotted_runs<'a>(
    runs: &'a [CoastRun],
    traces: &'a [RunTrace],
) -> Vec<(&'a CoastRun, &'a RunTrace)> {
    runs.iter()
        .filter(|r| r.valid)
        .filter_map(|r| Some((r, traces.iter().find(|t| t.index == r.index)?)))
        .collect()
}

/// The plotted runs split by direction: runs within 90° of the first run's heading, then
/// the rest (the opposite direction); one group when headings are unknown.
fn by_direction<'a>(
    runs: &[(&'a CoastRun, &'a RunTrace)],
) -> Vec<Vec<(&'a CoastRun, &'a RunTrace)>> {
    let Some(h0) = runs.iter().find_map(|(r, _)| r.heading_deg) else {
        return vec![runs.to_vec()];
    };
    let same = |h: f64| {
        let d = (h - h0).rem_euclid(360.0);
        d.min(360.0 - d) < 90.0
    };
    let (a, b): (Vec<_>, Vec<_>) = runs
        .iter()
        .partition(|(r, _)| r.heading_deg.is_none_or(same));
    [a, b].into_iter().filter(|g| !g.is_empty()).collect()
}

/// Each next run of a panel is drawn this much higher (km/h), and its legend says so: repeats
/// of one manoeuvre coincide and would hide each other.
pub(super) const RUN_OFFSET_KMH: f64 = 4.0;
/// GNSS dots drawn per run in Fig. 3a (about one a second of a one-minute run: beads a few
/// pixels apart, not a solid band) and their radius, px.
const RUN_DOTS: usize = 70;
const DOT_PX: i32 = 3;

impl Figure for CoastRunsFig<'_> {
    fn name(&self) -> &'static str {
        "fig3a-coastdown-runs"
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn
    where
        DB::ErrorType: 'static,
    {
        let title = "Fig. 3a  Coast-down runs per direction: GNSS speed (open dots) and fitted \
                     v(t) (lines), each next run offset by +4 km/h";
        let runs = plotted_runs(self.runs, self.traces);
        if runs.is_empty() {
            return empty(root, title, "no valid coast-down run in the input");
        }
        root.fill(&WHITE)?;
        let tmax = runs
            .iter()
            .map(|(r, _)| r.end_s - r.start_s)
            .fold(1.0, f64::max);
        let groups = by_direction(&runs);
        let most = groups.iter().map(Vec::len).max().unwrap_or(1);
        let vmax = (runs
            .iter()
            .flat_map(|(_, t)| t.v_kmh.iter().copied())
            .fold(10.0, f64::max)
            + RUN_OFFSET_KMH * (most - 1) as f64)
            * 1.1;
        let body = root.titled(title, ("sans-serif", 17))?;
        let panels = body.split_evenly((1, groups.len()));
        let every_fit = stride(runs.iter().map(|(_, t)| t.fit_t_s.len()).sum(), MAX_DOTS);
        let mut colour_index = 0;
        for (panel, group) in panels.iter().zip(&groups) {
            let heading = group
                .iter()
                .find_map(|(r, _)| r.heading_deg)
                .map_or("all runs".to_string(), |h| format!("heading {h:.0}°"));
            let mut chart = axes(
                panel,
                Axes {
                    title: &heading,
                    x: 0.0..tmax * 1.02,
                    y: 0.0..vmax,
                    x_desc: "time since the start of the run (s)",
                    y_desc: "speed (km/h), runs offset",
                    y_label_px: 56,
                    title_px: 16,
                },
            )?;
            for (j, (r, t)) in group.iter().enumerate() {
                let c = colour(colour_index);
                colour_index += 1;
                let t0 = r.start_s;
                let dv = RUN_OFFSET_KMH * j as f64;
                let anno = chart.draw_series(LineSeries::new(
                    t.fit_t_s
                        .iter()
                        .zip(&t.fit_v_kmh)
                        .enumerate()
                        .filter(|(j, _)| j % every_fit == 0 || j + 1 == t.fit_t_s.len())
                        .map(|(_, (&x, &v))| (x - t0, v + dv)),
                    c.stroke_width(2),
                ))?;
                let name = if j == 0 {
                    format!("run {}", r.index)
                } else {
                    format!("run {}, +{dv:.0} km/h", r.index)
                };
                if let Some(label) = legend_entry(j, group.len(), name) {
                    anno.label(label).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                    });
                }
                // The GNSS speeds over the fit, as open beads (white inside, the run's colour
                // around): dots in the line's colour under it could not be seen.
                let every = stride(t.t_s.len(), RUN_DOTS);
                chart.draw_series(t.t_s.iter().zip(&t.v_kmh).step_by(every).map(|(&x, &v)| {
                    EmptyElement::at((x - t0, v + dv))
                        + Circle::new((0, 0), DOT_PX, WHITE.filled())
                        + Circle::new((0, 0), DOT_PX, c.stroke_width(1))
                }))?;
            }
            legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        }
        Ok(())
    }
}

/// ` + 1.23·v` or ` − 1.23·v`.
pub(super) fn signed_term(x: f64, digits: usize, what: &str) -> String {
    if x < 0.0 {
        format!(" − {:.digits$}{what}", -x)
    } else {
        format!(" + {x:.digits$}{what}")
    }
}

/// A direction's legend entry: `heading 60°: runs 0, 2, 4 (points and fits)`.
fn direction_label(group: &[(&CoastRun, &RunTrace)]) -> String {
    let heading = group
        .iter()
        .find_map(|(r, _)| r.heading_deg)
        .map_or("all runs".to_string(), |h| format!("heading {h:.0}°"));
    let names: Vec<String> = group.iter().map(|(r, _)| r.index.to_string()).collect();
    let runs = if names.len() > LEGEND_RUNS {
        format!("{} runs", names.len())
    } else if names.len() == 1 {
        format!("run {}", names[0])
    } else {
        format!("runs {}", names.join(", "))
    };
    format!("{heading}: {runs} (points and fits)")
}

/// The set's legend entry; a term fixed at zero is not written (`f1 fixed at 0` said).
fn set_label(set: &CoastSet, f0: f64, f1: f64, f2: f64) -> String {
    let fitted_f1 = set.f1_significant.is_some();
    let f1_term = if fitted_f1 {
        signed_term(f1, 2, "·v")
    } else {
        String::new()
    };
    format!(
        "set: {f0:.1}{f1_term}{} N (v in m/s{}){}",
        signed_term(f2, 4, "·v²"),
        if fitted_f1 { "" } else { "; f1 fixed at 0" },
        if set.paired { "" } else { " (unpaired)" }
    )
}

/// Crr and Cd with their 95 % intervals, and the wind, as the figure states them.
fn coefficients_line(set: &CoastSet) -> Option<String> {
    use crate::offline::format::value_ci;
    let crr = set.crr?;
    let mut s = format!(
        "Crr {}   Cd {}",
        value_ci(Some(crr), set.crr_ci95, 5),
        value_ci(set.cd, set.cd_ci95, 4)
    );
    if let Some(w) = set.wind_mps {
        s.push_str(&format!(
            "   wind {} m/s",
            value_ci(Some(w), set.wind_ci95_mps, 2)
        ));
    }
    Some(s)
}

/// 400 speeds from `lo` to `hi`: a smooth curve at the figure's width (a coarse grid drew
/// the wide set line as stairs in the PNG).
fn curve_grid(lo: f64, hi: f64) -> impl Iterator<Item = f64> {
    (0..=400).map(move |i| lo + (hi - lo) * f64::from(i) / 400.0)
}

fn road_load(f0: f64, f1: f64, f2: f64, kmh: f64) -> f64 {
    let v = kmh / 3.6;
    f0 + f1 * v + f2 * v * v
}

/// Fig. 3b: road-load force against speed: points from the runs, each run's fit, the set.
pub struct RoadLoadFig<'a> {
    pub runs: &'a [CoastRun],
    pub traces: &'a [RunTrace],
    pub set: &'a CoastSet,
}

impl Figure for RoadLoadFig<'_> {
    fn name(&self) -> &'static str {
        "fig3b-road-load"
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn
    where
        DB::ErrorType: 'static,
    {
        let title = "Fig. 3b  Road load F = f0 + f1·v + f2·v² (v in m/s), over the measured speeds";
        let runs = plotted_runs(self.runs, self.traces);
        if runs.is_empty() {
            return empty(root, title, "no valid coast-down run in the input");
        }
        root.fill(&WHITE)?;
        let vmax = runs
            .iter()
            .flat_map(|(_, t)| t.force.iter().map(|p| p[0]))
            .fold(10.0, f64::max)
            * 1.05;
        let (_, fmax) = range(
            runs.iter().flat_map(|(_, t)| t.force.iter().map(|p| p[1])),
            0.1,
        );
        let fmax = fmax.max(10.0);
        let mut chart = axes(
            root,
            Axes {
                title,
                x: 0.0..vmax,
                y: 0.0..fmax,
                x_desc: "speed (km/h)",
                y_desc: "road-load force (N)",
                y_label_px: 64,
                title_px: 22,
            },
        )?;
        let every = stride(runs.iter().map(|(_, t)| t.force.len()).sum(), MAX_DOTS);
        // One colour per direction: its points and its runs' fits, one legend entry each
        // (three fits per direction coincide; a legend entry per run showed 2 of 6).
        for (g, group) in by_direction(&runs).iter().enumerate() {
            let c = colour(g);
            let mut named = false;
            for (r, t) in group {
                chart.draw_series(
                    t.force
                        .iter()
                        .step_by(every)
                        .map(|p| Circle::new((p[0], p[1]), 2, c.mix(0.5).filled())),
                )?;
                let Some(f) = r.fit.filter(|_| !t.force.is_empty()) else {
                    continue;
                };
                // Over this run's own speeds only: a fit says nothing outside its data.
                let (lo, hi) = range(t.force.iter().map(|p| p[0]), 0.0);
                let anno = chart.draw_series(LineSeries::new(
                    curve_grid(lo, hi)
                        .map(|v| (v, road_load(f.f0_n, f.f1_n_per_mps, f.f2_n_per_mps2, v))),
                    c.stroke_width(1),
                ))?;
                if !named {
                    named = true;
                    anno.label(direction_label(group))
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
                }
            }
        }
        let (lo, hi) = range(
            runs.iter().flat_map(|(_, t)| t.force.iter().map(|p| p[0])),
            0.0,
        );
        if let (Some(f0), Some(f2)) = (self.set.f0_n, self.set.f2_n_per_mps2) {
            let f1 = self.set.f1_n_per_mps.unwrap_or(0.0);
            chart
                .draw_series(LineSeries::new(
                    curve_grid(lo, hi).map(|v| (v, road_load(f0, f1, f2, v))),
                    BLACK.stroke_width(2),
                ))?
                .label(set_label(self.set, f0, f1, f2))
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2))
                });
        }
        if let Some(text) = coefficients_line(self.set) {
            // Lower right: under the curves, which rise with speed.
            let style = TextStyle::from(("sans-serif", 15).into_font())
                .pos(Pos::new(HPos::Right, VPos::Bottom));
            chart.draw_series(std::iter::once(Text::new(
                text,
                (vmax * 0.985, fmax * 0.03),
                style,
            )))?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        Ok(())
    }
}
