//! Strategies side by side (`evlap compare-gears`) and race time against energy
//! (`evlap pareto`).

use std::ops::Range;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::palette::*;
use super::{
    DrawError, Drawn, Figure, Panel, PlotError, anchored, font, left_text, padded_range,
    title_strip,
};
use crate::report::format::mmss;
use plotters::style::text_anchor::{HPos, VPos};

/// One strategy of a comparison.
#[derive(Debug, Clone, PartialEq)]
pub struct GearRow {
    /// What the strategy is, in words (e.g. `scenario thresholds 3000/1500 rpm`).
    pub name: String,
    /// Race time, s.
    pub race_time_s: f64,
    /// Battery energy over the race, W·h.
    pub energy_wh: f64,
    /// Gear shifts over the race.
    pub shifts: u32,
    /// How far the row's race time moves with the search's seed, s (drawn as a bar of ± this
    /// around the dot; rows closer than their spreads are not ranked).
    pub spread_s: f64,
}

/// The comparison figure: one row per strategy; race time, energy and shifts in three panels
/// side by side, every axis from zero; the lower bound as a dashed line in the race-time
/// panel; the fastest strategy's dots in green only if it is ahead of every other row by more
/// than both rows' seed spreads.
pub struct GearComparison<'a> {
    /// Title.
    pub title: String,
    /// The strategies, in the order to list them (top to bottom).
    pub rows: &'a [GearRow],
    /// The lower bound on the race time that holds every row, s.
    pub bound_s: Option<f64>,
}

/// Writes the comparison of `rows` (with the lower bound `bound_s`) to `path` (SVG or PNG by
/// its extension).
pub fn plot_gear_comparison(
    rows: &[GearRow],
    bound_s: Option<f64>,
    path: &Path,
) -> Result<(), PlotError> {
    if rows.is_empty() {
        return Err(PlotError::Data(format!(
            "{}: no strategies to compare",
            path.display()
        )));
    }
    if let Some(r) = rows
        .iter()
        .find(|r| !(r.race_time_s.is_finite() && r.energy_wh.is_finite() && r.spread_s.is_finite()))
    {
        return Err(PlotError::Data(format!(
            "{}: strategy {:?} has no finite race time, energy or spread",
            path.display(),
            r.name
        )));
    }
    super::save(
        &GearComparison {
            title: "Gear strategies compared".into(),
            rows,
            bound_s: bound_s.filter(|b| b.is_finite()),
        },
        path,
    )
}

/// The row that is fastest by more than the seed spreads of it and of every other row, if
/// one is.
pub fn ranked_fastest(rows: &[GearRow]) -> Option<usize> {
    let (best, b) = rows
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.race_time_s.total_cmp(&b.1.race_time_s))?;
    rows.iter()
        .enumerate()
        .filter(|(i, _)| *i != best)
        .all(|(_, r)| r.race_time_s - b.race_time_s > r.spread_s.max(b.spread_s))
        .then_some(best)
}

const ROW_PX: u32 = 44;

/// A dot plot panel: one dot per row at its value, a stem from the axis, the value as text.
struct DotPanel<'a> {
    title: &'a str,
    x_desc: &'a str,
    x: Range<f64>,
    /// Per row: value, its label, and the half width of its spread bar (0: none).
    values: Vec<(f64, String, f64)>,
    best: Option<usize>,
    names: Option<&'a [String]>,
    /// A dashed vertical reference line and its label.
    reference: Option<(f64, String)>,
}

impl DotPanel<'_> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
        let (n, x) = (self.values.len(), self.x.clone());
        let names = self.names;
        let left = if names.is_some() { 330 } else { 20 };
        let (head, body) = area.split_vertically(super::HEADER_PX);
        left_text(&head, self.title, (left, super::HEADER_PX as i32 / 2), 15.0)?;
        // Rows at y = n-1 (top) … 0 (bottom); room above the top row for the reference label.
        let mut chart = ChartBuilder::on(&body)
            .margin_right(30)
            .x_label_area_size(56)
            .y_label_area_size(left)
            .build_cartesian_2d(x.clone(), -0.5..(n as f64 - 0.2))
            .drawn()?;
        let label = |v: &f64| {
            let i = v.round();
            match names {
                Some(names) if (v - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < n => {
                    names[n - 1 - i as usize].clone()
                }
                _ => String::new(),
            }
        };
        chart
            .configure_mesh()
            .disable_y_mesh()
            .label_style(font(13.0))
            .axis_desc_style(font(14.0))
            .x_desc(self.x_desc)
            .y_labels(n + 1)
            .y_label_formatter(&label)
            .x_labels(6)
            .x_label_formatter(&super::tick)
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()
            .drawn()?;
        if let Some((v, text)) = &self.reference {
            let top = n as f64 - 0.2;
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(*v, -0.5), (*v, top)],
                    8,
                    5,
                    BOUND.stroke_width(2),
                ))
                .drawn()?;
            chart
                .draw_series(std::iter::once(Text::new(
                    text.clone(),
                    (*v, top),
                    anchored(13.0, HPos::Right, VPos::Top),
                )))
                .drawn()?;
        }
        for (k, (v, text, half)) in self.values.iter().enumerate() {
            let y = (n - 1 - k) as f64;
            let colour = if Some(k) == self.best {
                BATTERY
            } else {
                SEARCH
            };
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x.start, y), (*v, y)],
                    colour.mix(0.5).stroke_width(3),
                )))
                .drawn()?;
            if *half > 0.0 {
                let bar = SPREAD.stroke_width(2);
                chart
                    .draw_series([
                        PathElement::new(vec![(v - half, y), (v + half, y)], bar),
                        PathElement::new(vec![(v - half, y - 0.2), (v - half, y + 0.2)], bar),
                        PathElement::new(vec![(v + half, y - 0.2), (v + half, y + 0.2)], bar),
                    ])
                    .drawn()?;
            }
            chart
                .draw_series(std::iter::once(Circle::new((*v, y), 7, colour.filled())))
                .drawn()?;
            // The value right of the dot and above its stem.
            chart
                .draw_series(std::iter::once(
                    EmptyElement::at((*v, y))
                        + Text::new(
                            text.clone(),
                            (10, -4),
                            anchored(13.0, HPos::Left, VPos::Bottom),
                        ),
                ))
                .drawn()?;
        }
        Ok(())
    }
}

/// The seed-spread bars.
const SPREAD: RGBColor = RGBColor(60, 60, 60);

/// A range from zero that leaves room for the value labels right of the dots.
fn dot_range(values: impl IntoIterator<Item = f64>) -> Range<f64> {
    let hi = values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let hi = if hi > 0.0 { hi } else { 1.0 };
    0.0..(1.45 * hi)
}

impl Figure for GearComparison<'_> {
    fn size_px(&self) -> (u32, u32) {
        (
            1500,
            40 + super::HEADER_PX + 56 + 40 + ROW_PX * self.rows.len() as u32,
        )
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
        let rows = self.rows;
        let best = ranked_fastest(rows);
        let title = match best {
            Some(i) => format!(
                "{}; fastest beyond the seed spread: {}",
                self.title, rows[i].name
            ),
            None => format!(
                "{}; no row is ahead of the others by more than the seed spread (bars: ± spread)",
                self.title
            ),
        };
        let body = title_strip(root, 40, &title, 20)?;
        let names: Vec<String> = rows.iter().map(|r| r.name.clone()).collect();
        let (a, rest) = body.split_horizontally(780);
        let (b, c) = rest.split_horizontally(370);
        let gap = |t: f64| {
            self.bound_s
                .map(|b| format!(", +{:.1} %", 100.0 * (t - b) / b))
                .unwrap_or_default()
        };
        DotPanel {
            title: "race time (from zero; the bound dashed)",
            x_desc: "race time, s",
            x: dot_range(rows.iter().map(|r| r.race_time_s).chain(self.bound_s)),
            values: rows
                .iter()
                .map(|r| {
                    (
                        r.race_time_s,
                        format!(
                            "{} ({:.1} s{})",
                            mmss(r.race_time_s),
                            r.race_time_s,
                            gap(r.race_time_s)
                        ),
                        r.spread_s,
                    )
                })
                .collect(),
            best,
            names: Some(&names),
            reference: self
                .bound_s
                .map(|b| (b, format!("lower bound {} ", mmss(b)))),
        }
        .draw(&a)?;
        DotPanel {
            title: "battery energy",
            x_desc: "energy, W·h",
            x: dot_range(rows.iter().map(|r| r.energy_wh)),
            values: rows
                .iter()
                .map(|r| (r.energy_wh, format!("{:.1} Wh", r.energy_wh), 0.0))
                .collect(),
            best,
            names: None,
            reference: None,
        }
        .draw(&b)?;
        DotPanel {
            title: "gear shifts",
            x_desc: "shifts over the race",
            x: dot_range(rows.iter().map(|r| r.shifts as f64)),
            values: rows
                .iter()
                .map(|r| (r.shifts as f64, r.shifts.to_string(), 0.0))
                .collect(),
            best,
            names: None,
            reference: None,
        }
        .draw(&c)?;
        Ok(())
    }
}

/// Race time against the energy budget: the convex lower bound and what the search found.
pub struct ParetoPlot<'a> {
    /// Title.
    pub title: String,
    /// Lower bound: (energy budget, W·h; race time, s).
    pub bound: &'a [(f64, f64)],
    /// Search: (energy budget, W·h; race time, s).
    pub search: &'a [(f64, f64)],
}

/// Writes the time–energy front to `path` (SVG or PNG by its extension): `points_bound` and
/// `points_search` are (energy budget, W·h; race time, s); either may be empty, not both.
pub fn plot_pareto(
    points_bound: &[(f64, f64)],
    points_search: &[(f64, f64)],
    path: &Path,
) -> Result<(), PlotError> {
    let finite = |p: &[(f64, f64)]| {
        p.iter()
            .filter(|(e, t)| e.is_finite() && t.is_finite())
            .count()
    };
    if finite(points_bound) + finite(points_search) == 0 {
        return Err(PlotError::Data(format!(
            "{}: no finite (energy, time) points to plot",
            path.display()
        )));
    }
    super::save(
        &ParetoPlot {
            title: "Race time against energy budget".into(),
            bound: points_bound,
            search: points_search,
        },
        path,
    )
}

fn sorted(p: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut v: Vec<(f64, f64)> = p
        .iter()
        .copied()
        .filter(|(e, t)| e.is_finite() && t.is_finite())
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    v
}

impl Figure for ParetoPlot<'_> {
    fn size_px(&self) -> (u32, u32) {
        (1100, 700)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
        let (bound, search) = (sorted(self.bound), sorted(self.search));
        let body = title_strip(root, 40, &self.title, 20)?;
        let all = || bound.iter().chain(&search);
        let x = padded_range(all().map(|p| p.0), 0.08, None);
        let y = padded_range(all().map(|p| p.1), 0.1, None);
        let mut legend = Vec::new();
        if !bound.is_empty() {
            legend.push(("lower bound (convex relaxation)", BOUND, true));
        }
        if !search.is_empty() {
            legend.push(("best found by the search", SEARCH, false));
        }
        let mut chart = Panel {
            title: "time–energy front",
            legend: &legend,
            y_desc: "race time, s",
            x_desc: Some("energy budget, W·h"),
        }
        .build(&body, super::SINGLE, x, y)?;
        if !bound.is_empty() {
            chart
                .draw_series(DashedLineSeries::new(
                    bound.clone(),
                    10,
                    6,
                    BOUND.stroke_width(2),
                ))
                .drawn()?;
            chart
                .draw_series(bound.iter().map(|&p| {
                    EmptyElement::at(p) + Rectangle::new([(-5, -5), (5, 5)], BOUND.filled())
                }))
                .drawn()?;
        }
        if !search.is_empty() {
            chart
                .draw_series(LineSeries::new(search.clone(), SEARCH.stroke_width(2)))
                .drawn()?;
            chart
                .draw_series(search.iter().map(|&p| Circle::new(p, 6, SEARCH.filled())))
                .drawn()?;
        }
        Ok(())
    }
}
