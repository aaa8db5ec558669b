//! One lap against distance: a stack of panels sharing the distance axis.
//!
//! Top to bottom: the elevation profile with the corners (turn numbers from the track's corner
//! table, their extent shaded); speed, actual and target, over the elevation profile; battery
//! and motor current with the breaker rating; battery voltage; SOC; gear and motor speed. Every
//! panel carries faint lines at the corner apexes.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::palette::*;
use super::stroke::clip_polyline;
use super::{
    DrawError, Drawn, Figure, Panel, PanelLayout, anchored, clipped, decimate, font, line,
    padded_range, steps, title_strip,
};
use crate::model::track::Track;
use crate::sim::Trace;
use plotters::style::text_anchor::{HPos, VPos};

const LAYOUT: PanelLayout = PanelLayout {
    left_px: 90,
    right_px: 90,
    bottom_px: 26,
};

/// Width of the lap figure, px.
const WIDTH_PX: u32 = 1400;

/// A lap's figure: the trace and the track it was run on.
pub struct LapPlot<'a> {
    /// Title (scenario, attack, result).
    pub title: String,
    /// The lap's trace.
    pub trace: &'a Trace,
    /// The track (elevation profile and corners).
    pub track: &'a Track,
    /// The breaker rating drawn in the current panel, A (`None`: not drawn).
    pub rated_current_a: Option<f64>,
}

/// The short label of a corner on a plot: its turn number.
pub fn corner_label(turn: u32) -> String {
    format!("T{turn}")
}

/// The panel heights of the lap figure, px (elevation, speed, current, voltage, SOC, gear).
const PANELS_PX: [u32; 6] = [190, 330, 260, 200, 200, 290];
const TITLE_PX: u32 = 36;

fn kmh(v: &[f64]) -> Vec<f64> {
    v.iter().map(|x| x * 3.6).collect()
}

/// Draws the elevation profile (filled) on a chart whose y axis is elevation.
fn elevation_fill<DB: DrawingBackend, CT>(
    chart: &mut ChartContext<'_, DB, CT>,
    track: &Track,
    base_m: f64,
    alpha: f64,
) -> Result<(), DrawError>
where
    CT: CoordTranslate<From = (f64, f64)>,
{
    let mut pts: Vec<(f64, f64)> = vec![(0.0, base_m)];
    pts.extend(
        track
            .nodes_m()
            .iter()
            .zip(track.node_elevations_m())
            .map(|(&d, &z)| (d, z)),
    );
    pts.push((track.length_m, base_m));
    chart
        .plotting_area()
        .draw(&Polygon::new(pts, ELEVATION.mix(alpha).filled()))
        .drawn()
}

/// Faint vertical lines at the corner apexes over `y`.
fn corner_lines<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, super::XY>,
    track: &Track,
    y: (f64, f64),
) -> Result<(), DrawError> {
    chart
        .draw_series(track.corners.iter().map(|c| {
            PathElement::new(
                vec![(c.apex_m, y.0), (c.apex_m, y.1)],
                CORNER.mix(0.6).stroke_width(1),
            )
        }))
        .drawn()?;
    Ok(())
}

/// The elevation panel with the corners named: shaded from entry to exit, the turn number
/// above the apex, a line lower where it would overlap a name to its left (so that close
/// corners stay readable); the profile sits below the names.
pub(crate) fn elevation_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    track: &Track,
    x_desc: Option<&str>,
    layout: PanelLayout,
) -> Result<(), DrawError> {
    let z = track.node_elevations_m();
    let r = padded_range(z.iter().copied(), 0.15, None);
    // Where the names go, from the plotting area's width (the chart's margins and label areas).
    let (w_px, h_px) = area.dim_in_pixel();
    let (x0, x1) = (
        8.0 + layout.left_px as f64,
        w_px as f64 - layout.right_px as f64,
    );
    let apex_px = |m: f64| x0 + (x1 - x0) * m / track.length_m;
    let boxes: Vec<(i32, i32)> = track
        .corners
        .iter()
        .map(|c| {
            let w = area
                .estimate_text_size(&corner_label(c.turn), &font(CORNER_PX))
                .map_or(24, |(w, _)| w as i32);
            (apex_px(c.apex_m) as i32 - w / 2, w)
        })
        .collect();
    let rows = super::convergence::label_rows(&boxes);
    let lines = rows.iter().max().map_or(1, |m| m + 1);
    let plot_h = (h_px as f64 - (super::HEADER_PX + 4 + layout.bottom_px) as f64).max(20.0);
    let line_px = CORNER_PX + 2.0;
    let band_px = (lines as f64 * line_px + 2.0).min(0.7 * plot_h);
    let y = r.start..(r.end + band_px / (plot_h - band_px) * (r.end - r.start));
    let mut chart = Panel {
        title: "elevation and corners",
        legend: &[],
        y_desc: "elevation, m",
        x_desc,
    }
    .build(area, layout, 0.0..track.length_m, y.clone())?;
    chart
        .draw_series(track.corners.iter().map(|c| {
            Rectangle::new(
                [(c.start_m, y.start), (c.end_m, y.end)],
                CORNER.mix(0.15).filled(),
            )
        }))
        .drawn()?;
    elevation_fill(&mut chart, track, y.start, 0.8)?;
    corner_lines(&mut chart, track, (y.start, y.end))?;
    let per_px = (y.end - y.start) / plot_h;
    chart
        .draw_series(track.corners.iter().zip(&rows).map(|(c, &row)| {
            let below_top_px = 1.0 + (row as f64 + 0.5) * line_px;
            Text::new(
                corner_label(c.turn),
                (c.apex_m, y.end - below_top_px * per_px),
                anchored(CORNER_PX, HPos::Center, VPos::Center),
            )
        }))
        .drawn()?;
    Ok(())
}

/// Size of the corner names, px.
const CORNER_PX: f64 = 13.0;

impl Figure for LapPlot<'_> {
    fn size_px(&self) -> (u32, u32) {
        (WIDTH_PX, TITLE_PX + PANELS_PX.iter().sum::<u32>())
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
        let tr = self.trace;
        let x_range = 0.0..self.track.length_m;
        let d = &tr.distance_m;
        let mut rest = title_strip(root, TITLE_PX, &self.title, LAYOUT.left_px as i32)?;
        let mut areas = Vec::new();
        for (i, h) in PANELS_PX.iter().enumerate() {
            if i + 1 == PANELS_PX.len() {
                areas.push(rest.clone());
            } else {
                let (a, b) = rest.split_vertically(*h);
                areas.push(a);
                rest = b;
            }
        }

        // 1. Elevation and corners.
        elevation_panel(&areas[0], self.track, None, LAYOUT)?;

        // 2. Speed over the elevation profile.
        let speed = kmh(&tr.speed_mps);
        let target = kmh(&tr.target_speed_mps);
        let top = padded_range(speed.iter().chain(&target).copied(), 0.08, Some(0.0)).end;
        let panel = Panel {
            title: "speed",
            legend: &[
                ("actual", ACTUAL, false),
                ("target (after the cornering limit)", TARGET, true),
                ("elevation (right axis)", ELEVATION, false),
            ],
            y_desc: "speed, km/h",
            x_desc: None,
        };
        let chart = panel.chart(&areas[1], LAYOUT, x_range.clone(), 0.0..top, true)?;
        let z = self.track.node_elevations_m();
        let zr = padded_range(z.iter().copied(), 0.1, None);
        // The profile fills the lower half of the panel.
        let z_axis = zr.start..(zr.start + 2.2 * (zr.end - zr.start));
        let mut chart = chart.set_secondary_coord(x_range.clone(), z_axis.clone());
        panel.mesh(&mut chart)?;
        chart
            .configure_secondary_axes()
            .label_style(font(13.0))
            .axis_desc_style(font(14.0))
            .y_desc("elevation, m")
            .y_label_formatter(&super::tick)
            .y_labels(4)
            .draw()
            .drawn()?;
        let mut prof: Vec<(f64, f64)> = vec![(0.0, z_axis.start)];
        prof.extend(self.track.nodes_m().iter().zip(z).map(|(&d, &z)| (d, z)));
        prof.push((self.track.length_m, z_axis.start));
        chart
            .draw_secondary_series(std::iter::once(Polygon::new(
                prof,
                ELEVATION.mix(0.45).filled(),
            )))
            .drawn()?;
        corner_lines(&mut chart, self.track, (0.0, top))?;
        line(&mut chart, d, &target, TARGET, 2, true)?;
        line(&mut chart, d, &speed, ACTUAL, 2, false)?;

        // 3. Currents.
        let rating = self.rated_current_a.filter(|r| r.is_finite() && *r > 0.0);
        let top = padded_range(
            tr.battery_current_a
                .iter()
                .chain(&tr.motor_current_a)
                .copied()
                .chain(rating),
            0.08,
            Some(0.0),
        )
        .end;
        let rating_label = rating.map(|r| format!("breaker rating {r:.0} A"));
        let mut legend = vec![("battery", BATTERY, false), ("motor", MOTOR, false)];
        if let Some(l) = &rating_label {
            legend.push((l.as_str(), LIMIT, true));
        }
        let mut chart = Panel {
            title: "current",
            legend: &legend,
            y_desc: "current, A",
            x_desc: None,
        }
        .build(&areas[2], LAYOUT, x_range.clone(), 0.0..top)?;
        corner_lines(&mut chart, self.track, (0.0, top))?;
        if let Some(r) = rating {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(0.0, r), (self.track.length_m, r)],
                    8,
                    6,
                    LIMIT.stroke_width(2),
                ))
                .drawn()?;
        }
        line(&mut chart, d, &tr.motor_current_a, MOTOR, 1, false)?;
        line(&mut chart, d, &tr.battery_current_a, BATTERY, 2, false)?;

        // 4. Voltage.
        let y = padded_range(tr.battery_voltage_v.iter().copied(), 0.1, Some(0.0));
        let mut chart = Panel {
            title: "battery terminal voltage",
            legend: &[],
            y_desc: "battery voltage, V",
            x_desc: None,
        }
        .build(&areas[3], LAYOUT, x_range.clone(), y.clone())?;
        corner_lines(&mut chart, self.track, (y.start, y.end))?;
        line(&mut chart, d, &tr.battery_voltage_v, VOLTAGE, 2, false)?;

        // 5. SOC.
        let soc: Vec<f64> = tr.soc.iter().map(|s| 100.0 * s).collect();
        let y = padded_range(soc.iter().copied(), 0.1, Some(0.0));
        let mut chart = Panel {
            title: "state of charge",
            legend: &[],
            y_desc: "SOC, %",
            x_desc: None,
        }
        .build(&areas[4], LAYOUT, x_range.clone(), y.clone())?;
        corner_lines(&mut chart, self.track, (y.start, y.end))?;
        line(&mut chart, d, &soc, SOC, 2, false)?;

        // 6. Gear and motor speed.
        let gears: Vec<f64> = tr.gear.iter().map(|&g| g as f64).collect();
        let g_top = gears.iter().copied().fold(1.0, f64::max) + 0.5;
        let layout = PanelLayout {
            bottom_px: 56,
            ..LAYOUT
        };
        let panel = Panel {
            title: "gear and motor speed",
            legend: &[
                ("gear", GEAR, false),
                ("motor speed (right axis)", RPM, false),
            ],
            y_desc: "gear",
            x_desc: Some("distance from the line, m"),
        };
        let chart = panel.chart(&areas[5], layout, x_range.clone(), 0.5..g_top, true)?;
        let rpm_top = padded_range(tr.motor_speed_rpm.iter().copied(), 0.08, Some(0.0)).end;
        let mut chart = chart.set_secondary_coord(x_range.clone(), 0.0..rpm_top);
        panel.mesh(&mut chart)?;
        chart
            .configure_secondary_axes()
            .label_style(font(13.0))
            .axis_desc_style(font(14.0))
            .y_desc("motor speed, rpm")
            .y_label_formatter(&super::tick)
            .draw()
            .drawn()?;
        corner_lines(&mut chart, self.track, (0.5, g_top))?;
        let rpm = decimate(d, &tr.motor_speed_rpm, super::BUCKETS);
        for piece in clip_polyline(&rpm, &x_range, &(0.0..rpm_top)) {
            chart
                .draw_secondary_series(LineSeries::new(piece, RPM.mix(0.8).stroke_width(1)))
                .drawn()?;
        }
        clipped(&mut chart, &steps(d, &gears), GEAR.stroke_width(2), false)?;
        Ok(())
    }
}

/// The driver's card strip of one attack: the elevation profile with the corners, the car's
/// simulated speed in this attack (black) and in the others (grey, dashed: told apart in
/// greyscale), and the starts of the card's rows.
pub struct CardStrip<'a> {
    /// The track.
    pub track: &'a Track,
    /// Per attack: distance, m, and the car's speed, m/s (from its trace).
    pub speeds: Vec<(&'a [f64], &'a [f64])>,
    /// The attack the card is for, 0-based.
    pub attack: usize,
    /// Where the card's rows start, m (drawn as ticks along the bottom).
    pub marks_m: Vec<f64>,
}

/// Size of the card strip, px. The card prints it across the page's 194 mm, so a pixel is
/// 0.28 mm and the 13 px labels (which plotters writes as 10.5–12.1 px fonts, by their glyphs)
/// print at 8.2 pt and more.
pub const CARD_STRIP_PX: (u32, u32) = (700, 230);

impl Figure for CardStrip<'_> {
    fn size_px(&self) -> (u32, u32) {
        CARD_STRIP_PX
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
        let (top, bottom) = root.split_vertically(112);
        elevation_panel(&top, self.track, None, STRIP_LAYOUT)?;
        let x = 0.0..self.track.length_m;
        let all = self
            .speeds
            .iter()
            .flat_map(|(_, v)| v.iter().map(|s| s * 3.6));
        let y_top = padded_range(all, 0.08, Some(0.0)).end;
        let this = format!("attack {}", self.attack + 1);
        let mut legend: Vec<(&str, RGBColor, bool)> = vec![(this.as_str(), BLACK, false)];
        if self.speeds.len() > 1 {
            legend.push(("other attacks", OTHER_ATTACK, true));
        }
        let mut chart = Panel {
            title: "speed; ticks: rows; x: m from the line",
            legend: &legend,
            y_desc: "speed, km/h",
            x_desc: None,
        }
        .build(&bottom, STRIP_LAYOUT, x, 0.0..y_top)?;
        corner_lines(&mut chart, self.track, (0.0, y_top))?;
        chart
            .draw_series(self.marks_m.iter().map(|&m| {
                PathElement::new(vec![(m, 0.0), (m, 0.06 * y_top)], BLACK.stroke_width(2))
            }))
            .drawn()?;
        for (i, (d, v)) in self.speeds.iter().enumerate() {
            if i != self.attack {
                line(&mut chart, d, &kmh(v), OTHER_ATTACK, 2, true)?;
            }
        }
        if let Some((d, v)) = self.speeds.get(self.attack) {
            line(&mut chart, d, &kmh(v), BLACK, 4, false)?;
        }
        Ok(())
    }
}

/// The card strip's panels (both the same, so that their distance axes line up).
const STRIP_LAYOUT: PanelLayout = PanelLayout {
    left_px: 70,
    right_px: 16,
    bottom_px: 26,
};

/// Grey of the other attacks on a card strip.
const OTHER_ATTACK: RGBColor = RGBColor(150, 150, 150);
