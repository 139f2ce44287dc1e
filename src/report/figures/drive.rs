//! Fig. 1: the drive cycle's speed, micro-trips shaded and numbered.

use super::*;

/// A shaded stretch of a speed trace: a micro-trip (grey when it is a coast-down).
pub struct Band {
    pub start_s: f64,
    pub duration_s: f64,
    pub index: usize,
    pub coastdown: bool,
}

impl Band {
    pub fn of(m: &MicroTrip) -> Self {
        Self {
            start_s: m.start_s,
            duration_s: m.duration_s,
            index: m.index,
            coastdown: m.coastdown,
        }
    }
}

/// Fig. 1: speed against time, micro-trips shaded and numbered (coast-down trips grey).
pub struct DriveCycleFig<'a> {
    pub trace_1hz: &'a [(i64, f64)],
    pub trips: &'a [Band],
    pub name: &'static str,
    pub title: &'static str,
    /// The time axis's name, without its unit.
    pub x_desc: &'static str,
}

/// Rows of band labels at the top of Fig. 1: a label too wide for the room its neighbour
/// leaves goes one row down, so every band is named, centred on it.
const LABEL_ROWS: usize = 3;

impl DriveCycleFig<'_> {
    /// Name every band (`3`, or `C9` for a coast-down trip) centred on it, in the first row
    /// where it does not touch the label before it.
    fn label_bands<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        chart: &Chart<'_, DB>,
        k: f64,
        vmax: f64,
    ) -> Drawn
    where
        DB::ErrorType: 'static,
    {
        let style =
            TextStyle::from(("sans-serif", 14).into_font()).pos(Pos::new(HPos::Center, VPos::Top));
        let top = chart.backend_coord(&(0.0, vmax)).1 + 3;
        let mut row_end = [i32::MIN; LABEL_ROWS];
        for m in self.trips {
            let label = if m.coastdown {
                format!("C{}", m.index)
            } else {
                format!("{}", m.index)
            };
            let xa = chart.backend_coord(&(m.start_s / k, 0.0)).0;
            let xb = chart
                .backend_coord(&((m.start_s + m.duration_s) / k, 0.0))
                .0;
            let w = root.estimate_text_size(&label, &style)?.0 as i32;
            let centre = (xa + xb) / 2;
            let Some(row) = (0..LABEL_ROWS).find(|&r| row_end[r] + 4 <= centre - w / 2) else {
                continue;
            };
            row_end[row] = centre + w / 2 + 1;
            root.draw(&Text::new(
                label,
                (centre, top + 17 * row as i32),
                style.clone(),
            ))?;
        }
        Ok(())
    }
}

impl Figure for DriveCycleFig<'_> {
    fn name(&self) -> &'static str {
        self.name
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn
    where
        DB::ErrorType: 'static,
    {
        let title = self.title;
        if self.trace_1hz.is_empty() {
            return empty(root, title, "no GNSS speed in the input");
        }
        root.fill(&WHITE)?;
        let end = self.trace_1hz.last().map_or(1.0, |p| p.0 as f64).max(1.0);
        let (k, unit) = time_unit(end);
        let xdesc = format!("{} ({unit})", self.x_desc);
        let pts: Vec<(f64, f64)> = self
            .trace_1hz
            .iter()
            .map(|&(s, v)| (s as f64 / k, v * 3.6))
            .collect();
        // Headroom above the fastest speed for the rows of band labels.
        let vmax = pts.iter().map(|p| p.1).fold(10.0, f64::max) * 1.22;
        let mut chart = axes(
            root,
            Axes {
                title,
                x: 0.0..end / k,
                y: 0.0..vmax,
                x_desc: &xdesc,
                y_desc: "speed (km/h)",
                y_label_px: 56,
                title_px: 22,
            },
        )?;
        for (i, m) in self.trips.iter().enumerate() {
            let (a, b) = (m.start_s / k, (m.start_s + m.duration_s) / k);
            let fill = if m.coastdown {
                RGBColor(150, 150, 150).mix(0.35)
            } else if i % 2 == 0 {
                RGBColor(31, 119, 180).mix(0.10)
            } else {
                RGBColor(255, 127, 14).mix(0.10)
            };
            chart.draw_series(std::iter::once(Rectangle::new(
                [(a, 0.0), (b, vmax)],
                fill.filled(),
            )))?;
        }
        self.label_bands(root, &chart, k, vmax)?;
        for seg in segments(&pts, 1.5 / k, MAX_POINTS) {
            chart.draw_series(LineSeries::new(seg, BLACK.stroke_width(1)))?;
        }
        Ok(())
    }
}
