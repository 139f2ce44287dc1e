//! Fig. 5: dyno torque against engine speed per gear.

use super::*;

/// Fig. 5: dyno torque against engine speed, a curve per gear, peaks marked.
pub struct DynoFig<'a> {
    pub dyno: Option<&'a DynoSummary>,
}

impl Figure for DynoFig<'_> {
    fn name(&self) -> &'static str {
        "fig5-dyno-torque"
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn
    where
        DB::ErrorType: 'static,
    {
        let title = "Fig. 5  Dyno torque against engine speed, per gear";
        let Some(d) = self
            .dyno
            .filter(|d| d.gears.iter().any(|g| !g.curve.is_empty()))
        else {
            return empty(root, title, "no dyno torque in the input");
        };
        root.fill(&WHITE)?;
        let (x0, x1) = range(
            d.gears.iter().flat_map(|g| g.curve.iter().map(|p| p[0])),
            0.03,
        );
        let (_, y1) = range(
            d.gears.iter().flat_map(|g| g.curve.iter().map(|p| p[1])),
            0.12,
        );
        let mut chart = axes(
            root,
            Axes {
                title,
                x: x0.max(0.0)..x1,
                y: 0.0..y1.max(1.0),
                x_desc: "engine speed (rpm)",
                y_desc: "torque (N·m)",
                y_label_px: 56,
                title_px: 22,
            },
        )?;
        for (i, g) in d.gears.iter().enumerate() {
            let c = colour(i);
            chart
                .draw_series(LineSeries::new(
                    g.curve.iter().map(|p| (p[0], p[1])),
                    c.stroke_width(2),
                ))?
                .label(format!(
                    "gear {}: peak {:.1} N·m at {:.0} rpm",
                    g.gear, g.peak_torque_nm, g.peak_torque_rpm
                ))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            chart.draw_series(std::iter::once(Circle::new(
                (g.peak_torque_rpm, g.peak_torque_nm),
                5,
                c.filled(),
            )))?;
        }
        legend(&mut chart, SeriesLabelPosition::LowerRight)?;
        Ok(())
    }
}
