//! The report's figures, drawn with `plotters` once as SVG (inlined in the page and written
//! beside it) and once as PNG, from the same drawing code.
//!
//! Text is laid out with DejaVu Sans, embedded (a fresh machine may have no font installed
//! and plotters' own font lookup needs fontconfig); the SVG names the family `sans-serif`.
//! Long series are cut to a min/max envelope per column so a day of data stays a small
//! file and no peak is lost.
//!
//! Font sizes are even: plotters 0.3.7's ab_glyph text placement truncates half the size to
//! whole pixels, and at odd sizes small glyphs (`.`, `,`) land a few pixels above the line
//! in the PNGs (seen on the first figures; the SVGs are laid out by the browser).

use crate::core::analysis::coastdown::{CoastRun, CoastSet, RunTrace};
use crate::core::analysis::cycle::MicroTrip;
use crate::core::analysis::dyno::DynoSummary;
use crate::core::analysis::power::{PowerSecond, PowerStats};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

type Drawn = Result<(), Box<dyn std::error::Error>>;

const FONT: &[u8] = include_bytes!("DejaVuSans-subset.ttf");
pub const SIZE: (u32, u32) = (1100, 460);
/// Points per series at most: twice the plot's width in pixels (a min and a max each).
const MAX_POINTS: usize = 2 * 1100;
/// Dots of all runs together in a coast-down figure at most (a day holds dozens of runs).
const MAX_DOTS: usize = 4000;
/// Runs named in a legend; past that, one entry says how many more.
const LEGEND_RUNS: usize = 8;

/// Every `k`-th item so that `total` items give at most `budget`.
fn stride(total: usize, budget: usize) -> usize {
    total.div_ceil(budget.max(1)).max(1)
}

/// The legend text of the `i`-th of `n` runs, `None` past the legend's length.
fn legend_entry(i: usize, n: usize, name: String) -> Option<String> {
    match i {
        i if n <= LEGEND_RUNS || i + 1 < LEGEND_RUNS => Some(name),
        i if i + 1 == LEGEND_RUNS => Some(format!("… and {} more runs", n - i)),
        _ => None,
    }
}

/// Make the embedded font the one plotters lays text out with (once per process).
pub fn register_font() -> anyhow::Result<()> {
    static DONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    anyhow::ensure!(ok, "the embedded report font could not be read");
    Ok(())
}

const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn colour(i: usize) -> RGBColor {
    COLOURS[i % COLOURS.len()]
}

/// At most `max` points that keep each bucket's minimum and maximum (in time order).
pub fn envelope(points: &[(f64, f64)], max: usize) -> Vec<(f64, f64)> {
    if points.len() <= max || max < 2 {
        return points.to_vec();
    }
    let per = points.len().div_ceil(max / 2);
    let mut out = Vec::with_capacity(max);
    for b in points.chunks(per) {
        let lo = b.iter().min_by(|a, c| a.1.total_cmp(&c.1));
        let hi = b.iter().max_by(|a, c| a.1.total_cmp(&c.1));
        if let (Some(&lo), Some(&hi)) = (lo, hi) {
            if lo.0 <= hi.0 {
                out.extend([lo, hi]);
            } else {
                out.extend([hi, lo]);
            }
        }
    }
    out
}

/// Runs of points without a time gap longer than `gap`, for lines that break at gaps, each
/// cut to its share of `max` points by [`envelope`].
fn segments(points: &[(f64, f64)], gap: f64, max: usize) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = vec![];
    for &p in points {
        match out.last_mut() {
            Some(s) if s.last().is_some_and(|l| p.0 - l.0 <= gap) => s.push(p),
            _ => out.push(vec![p]),
        }
    }
    let n = points.len().max(1);
    out.into_iter()
        .map(|s| {
            let share = (max * s.len()).div_ceil(n).max(4);
            envelope(&s, share)
        })
        .collect()
}

fn range(xs: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
    let (lo, hi) = xs
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let span = (hi - lo).max(1e-9);
    (lo - pad * span, hi + pad * span)
}

/// Time axis in minutes for long recordings, else seconds: (seconds per unit, unit).
fn time_unit(duration_s: f64) -> (f64, &'static str) {
    if duration_s > 1800.0 {
        (60.0, "min")
    } else {
        (1.0, "s")
    }
}

/// What a chart's frame shows.
struct Axes<'t> {
    title: &'t str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    x_desc: &'t str,
    y_desc: &'t str,
    y_label_px: u32,
    /// Caption size, px (22 for a figure, smaller for a panel of one).
    title_px: u32,
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The common frame: caption, margins, axes with their names, grid.
fn axes<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, Shift>,
    a: Axes,
) -> Result<Chart<'a, DB>, Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let mut chart = ChartBuilder::on(root)
        .caption(a.title, ("sans-serif", a.title_px))
        .margin(12)
        .margin_right(RIGHT_MARGIN)
        .x_label_area_size(42)
        .y_label_area_size(a.y_label_px)
        .build_cartesian_2d(a.x, a.y)?;
    chart
        .configure_mesh()
        .x_desc(a.x_desc)
        .y_desc(a.y_desc)
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()?;
    Ok(chart)
}

/// Right margin, px: room for half of the last x tick's label ("6000" centred on the edge).
const RIGHT_MARGIN: u32 = 28;

/// A tick value without needless decimals (`1500`, `0.5`, `0.25`): ticks are round numbers,
/// and six decimals are enough to hide the float noise of their steps.
pub(super) fn tick(v: &f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

/// The series' legend, boxed, at `pos`.
fn legend<'a, DB: DrawingBackend + 'a>(chart: &mut Chart<'a, DB>, pos: SeriesLabelPosition) -> Drawn
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(pos)
        .draw()?;
    Ok(())
}

pub trait Figure {
    /// File name without extension.
    fn name(&self) -> &'static str;
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn
    where
        DB::ErrorType: 'static;
}

/// Draw `fig` to `dir/NAME.svg` and `dir/NAME.png`; returns the SVG text.
pub fn render(fig: &impl Figure, dir: &Path) -> anyhow::Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        fig.draw(&root)
            .and_then(|_| root.present().map_err(Into::into))
            .map_err(|e| anyhow::anyhow!("figure {}: {e}", fig.name()))?;
    }
    let svg_path = dir.join(format!("{}.svg", fig.name()));
    std::fs::write(&svg_path, &svg)
        .map_err(|e| anyhow::anyhow!("{}: cannot write: {e}", svg_path.display()))?;
    let png_path = dir.join(format!("{}.png", fig.name()));
    {
        let root = BitMapBackend::new(&png_path, SIZE).into_drawing_area();
        fig.draw(&root)
            .and_then(|_| root.present().map_err(Into::into))
            .map_err(|e| anyhow::anyhow!("{}: cannot draw: {e}", png_path.display()))?;
    }
    Ok(svg)
}

fn empty<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, title: &str, why: &str) -> Drawn
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (w, h) = root.dim_in_pixel();
    root.draw(&Text::new(
        title.to_string(),
        (20, 20),
        ("sans-serif", 22).into_font(),
    ))?;
    root.draw(&Text::new(
        why.to_string(),
        (w as i32 / 2 - 200, h as i32 / 2),
        ("sans-serif", 18)
            .into_font()
            .color(&RGBColor(120, 120, 120)),
    ))?;
    Ok(())
}

mod coastdown;
mod drive;
mod dyno;
mod power;

pub use coastdown::{CoastRunsFig, RoadLoadFig, plotted_runs};
pub use drive::{Band, DriveCycleFig};
pub use dyno::DynoFig;
pub use power::{HistogramFig, PowerFig};

#[cfg(test)]
mod tests;
