//! Figs. 4a and 4b: tractive power against time, and time at power.

use super::*;

/// Fig. 4a: tractive power (1 s means) against time with the two RMS lines.
pub struct PowerFig<'a> {
    pub seconds: &'a [PowerSecond],
    pub stats: Option<&'a PowerStats>,
    pub trips: &'a [MicroTrip],
}

impl Figure for PowerFig<'_> {
    fn name(&self) -> &'static str {
        "fig4a-power"
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn
    where
        DB::ErrorType: 'static,
    {
        let title = "Fig. 4a  Instantaneous tractive power (1 s means) and RMS";
        if self.seconds.is_empty() {
            return empty(root, title, "no GNSS speed in the input");
        }
        root.fill(&WHITE)?;
        let end = self.seconds.last().map_or(1.0, |s| s.second as f64 + 1.0);
        let (k, unit) = time_unit(end);
        let xdesc = format!("time since the first fix ({unit})");
        let pts: Vec<(f64, f64)> = self
            .seconds
            .iter()
            .map(|s| (s.second as f64 / k, s.power_kw))
            .collect();
        let (lo, hi) = range(pts.iter().map(|p| p.1), 0.08);
        let (lo, hi) = (lo.min(-0.5), hi.max(1.0));
        // Headroom above the data for the legend, which would otherwise cover the peaks.
        let top = hi + 0.3 * (hi - lo);
        let mut chart = axes(
            root,
            Axes {
                title,
                x: 0.0..end / k,
                y: lo..top,
                x_desc: &xdesc,
                y_desc: "power at the wheels (kW)",
                y_label_px: 56,
                title_px: 22,
            },
        )?;
        for m in self.trips.iter().filter(|m| m.coastdown) {
            chart.draw_series(std::iter::once(Rectangle::new(
                [(m.start_s / k, lo), ((m.start_s + m.duration_s) / k, hi)],
                RGBColor(150, 150, 150).mix(0.3).filled(),
            )))?;
        }
        let line = colour(0);
        for (i, seg) in segments(&pts, 1.5 / k, MAX_POINTS).into_iter().enumerate() {
            let s = chart.draw_series(LineSeries::new(seg, line.stroke_width(1)))?;
            if i == 0 {
                s.label("P = F·v (1 s mean)")
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], line));
            }
        }
        if let Some(st) = self.stats {
            self.rms_lines(&mut chart, st, end / k)?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    }
}

impl PowerFig<'_> {
    /// The two RMS values as lines of different dash patterns, named with their values in the
    /// legend only: names at the lines' ends printed over each other and over the trace when
    /// the two values are close (2.12 and 1.90 kW on the study's cycle).
    fn rms_lines<'a, DB: DrawingBackend + 'a>(
        &self,
        chart: &mut Chart<'a, DB>,
        st: &PowerStats,
        x_end: f64,
    ) -> Drawn
    where
        DB::ErrorType: 'static,
    {
        let lines = [
            (st.rms_kw, "RMS of P", colour(3), (12, 6)),
            (st.rms_positive_kw, "RMS of max(P, 0)", colour(2), (3, 4)),
        ];
        for (v, name, c, (dash, gap)) in lines {
            let Some(v) = v else { continue };
            chart
                .draw_series(DashedLineSeries::new(
                    [(0.0, v), (x_end, v)],
                    dash,
                    gap,
                    c.stroke_width(2),
                ))?
                .label(format!("{name}: {} kW", crate::core::numbers::fixed(v, 2)))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        Ok(())
    }
}

/// Fig. 4b: time at power (the drive cycle's histogram).
pub struct HistogramFig<'a> {
    pub stats: Option<&'a PowerStats>,
}

impl Figure for HistogramFig<'_> {
    fn name(&self) -> &'static str {
        "fig4b-power-histogram"
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn
    where
        DB::ErrorType: 'static,
    {
        let title = "Fig. 4b  Time at power (drive cycle): bar area = share of time";
        let Some(st) = self.stats.filter(|s| !s.hist_seconds.is_empty()) else {
            return empty(root, title, "no power samples");
        };
        root.fill(&WHITE)?;
        let bins = histogram_bins(&st.hist_edges_kw, &st.hist_seconds);
        let ymax = bins.iter().map(|b| b.density).fold(0.5, f64::max) * 1.18;
        let (x0, x1) = (
            bins.first().map_or(-1.0, |b| b.lo),
            bins.last().map_or(1.0, |b| b.hi),
        );
        let mut chart = axes(
            root,
            Axes {
                title,
                x: x0..x1,
                y: 0.0..ymax,
                x_desc: "power at the wheels (kW); the open end bins are drawn as wide as \
                         their neighbours (lighter)",
                y_desc: "share of time per kW (%/kW)",
                y_label_px: 56,
                title_px: 22,
            },
        )?;
        let standing = st.standstill_s.unwrap_or(0.0);
        for b in &bins {
            draw_bar(root, &mut chart, b, bar_standing_s(b, standing))?;
        }
        bar_legend(&mut chart, standing)?;
        Ok(())
    }
}

/// The seconds of `b` spent standing still: all of them are in the bar that starts at 0 kW
/// (P is 0 when standing), none anywhere else.
fn bar_standing_s(b: &Bin, standing_s: f64) -> f64 {
    if b.lo == 0.0 && !b.open {
        standing_s.min(b.seconds)
    } else {
        0.0
    }
}

/// Grey of the standing-still part of the 0 kW bar.
const STANDING: RGBColor = RGBColor(150, 150, 150);

/// One bar: blue when braking, orange when pulling; the 0 kW bar stacked, its standing-still
/// seconds grey at the bottom (idle is not traction), each part labelled with its seconds.
fn draw_bar<'a, DB: DrawingBackend + 'a>(
    root: &DrawingArea<DB, Shift>,
    chart: &mut Chart<'a, DB>,
    b: &Bin,
    standing_s: f64,
) -> Drawn
where
    DB::ErrorType: 'static,
{
    let c = if b.hi <= 0.0 { colour(0) } else { colour(1) };
    let fill = if b.open { c.mix(0.45) } else { c.mix(1.0) };
    let split = b.density * standing_s / b.seconds.max(1e-9);
    let parts = [(0.0, split, STANDING.mix(1.0)), (split, b.density, fill)];
    for (y0, y1, fill) in parts.into_iter().filter(|(y0, y1, _)| y1 > y0) {
        chart.draw_series(std::iter::once(Rectangle::new(
            [(b.lo, y0), (b.hi, y1)],
            fill.filled(),
        )))?;
    }
    chart.draw_series(std::iter::once(Rectangle::new(
        [(b.lo, 0.0), (b.hi, b.density)],
        WHITE.stroke_width(1),
    )))?;
    let style =
        TextStyle::from(("sans-serif", 12).into_font()).pos(Pos::new(HPos::Center, VPos::Bottom));
    let (px, py) = chart.backend_coord(&((b.lo + b.hi) / 2.0, b.density));
    let moving = (b.seconds - standing_s).round();
    let text = match (b.open, standing_s > 0.0) {
        (true, _) => format!("{} s ({})", b.seconds.round(), b.label),
        (false, true) => format!("{moving} s moving + {} s standing", standing_s.round()),
        (false, false) => format!("{} s", b.seconds.round()),
    };
    root.draw(&Text::new(text, (px, py - 2), style))?;
    Ok(())
}

/// What the colours mean, with the standing-still seconds.
fn bar_legend<'a, DB: DrawingBackend + 'a>(chart: &mut Chart<'a, DB>, standing_s: f64) -> Drawn
where
    DB::ErrorType: 'static,
{
    let entries = [
        ("braking (P < 0)".to_string(), colour(0)),
        ("pulling or rolling (P ≥ 0, moving)".to_string(), colour(1)),
        (
            format!(
                "standing still (below 1 km/h, P = 0): {} s",
                standing_s.round()
            ),
            STANDING,
        ),
    ];
    for (name, c) in entries {
        // An empty series carries each legend entry: the bars are drawn one by one.
        chart
            .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())?
            .label(name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 16, y + 5)], c.filled()));
    }
    legend(chart, SeriesLabelPosition::UpperLeft)
}

/// One bar of Fig. 4b: its power range, whether it is an open end bin (drawn as wide as its
/// neighbour), its seconds and its height: share of time per kW, so the area is the share.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Bin {
    pub lo: f64,
    pub hi: f64,
    pub open: bool,
    pub seconds: f64,
    pub density: f64,
    pub label: String,
}

/// The bars of a histogram with `edges` (bins: below the first edge, between edges, at or
/// above the last) and `seconds` per bin.
pub(super) fn histogram_bins(edges: &[f64], seconds: &[f64]) -> Vec<Bin> {
    let total: f64 = seconds.iter().sum::<f64>().max(1e-9);
    let n = edges.len();
    seconds
        .iter()
        .enumerate()
        .filter_map(|(i, &s)| {
            let (lo, hi, open) = match i {
                0 => {
                    let w = edges.get(1).map_or(1.0, |e1| e1 - edges[0]);
                    (*edges.first()? - w, edges[0], true)
                }
                i if i >= n => {
                    let w = if n >= 2 {
                        edges[n - 1] - edges[n - 2]
                    } else {
                        1.0
                    };
                    (edges[n - 1], edges[n - 1] + w, true)
                }
                i => (edges[i - 1], edges[i], false),
            };
            Some(Bin {
                lo,
                hi,
                open,
                seconds: s,
                density: 100.0 * s / total / (hi - lo).max(1e-9),
                label: crate::offline::format::bin_label(edges, i),
            })
        })
        .collect()
}
