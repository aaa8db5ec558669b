//! A search's convergence: the best race time so far and, where known, the lower bound, against
//! the candidates evaluated, with the search's phases marked.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::palette::*;
use super::{DrawError, Drawn, Figure, Panel, PlotError, font, padded_range, steps, title_strip};
use crate::report::format::mmss;
use plotters::style::text_anchor::{HPos, VPos};

/// One row of `convergence.csv`, as `evlap optimise` writes it and the picture reads it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ConvergencePoint {
    /// Candidates evaluated so far.
    pub evaluations: u64,
    /// Best cost so far, s (the race time if it counts; penalised otherwise).
    #[serde(serialize_with = "shortest")]
    pub best_cost_s: f64,
    /// True if the best so far counts.
    pub best_feasible: bool,
    /// Lower bound on the race time, s, if known at this row (an empty cell: none).
    #[serde(default, serialize_with = "shortest_or_empty")]
    pub bound_s: Option<f64>,
    /// Search phase.
    #[serde(default)]
    pub phase: String,
    /// Wall time of the run so far, s (written to the millisecond).
    #[serde(default, serialize_with = "millis_or_empty")]
    pub elapsed_s: Option<f64>,
}

/// A number as `Display` prints it: the shortest text that reads back to the same `f64`.
fn shortest<S: serde::Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&v.to_string())
}

fn shortest_or_empty<S: serde::Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&v.map_or(String::new(), |x| x.to_string()))
}

fn millis_or_empty<S: serde::Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&v.map_or(String::new(), |x| format!("{x:.3}")))
}

/// The columns of `convergence.csv`, in the order of [`ConvergencePoint`]'s fields.
const CONVERGENCE_COLUMNS: [&str; 6] = [
    "evaluations",
    "best_cost_s",
    "best_feasible",
    "bound_s",
    "phase",
    "elapsed_s",
];

/// `convergence.csv`'s text: a header line, then one line per row.
pub fn convergence_csv(rows: &[ConvergencePoint]) -> Result<String, csv::Error> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    // The header even without rows (serde writes it only with the first row).
    w.write_record(CONVERGENCE_COLUMNS)?;
    for r in rows {
        w.serialize(r)?;
    }
    let bytes = w.into_inner().map_err(|e| e.into_error())?;
    Ok(String::from_utf8(bytes).expect("the CSV writer writes UTF-8"))
}

/// Reads `convergence.csv` by its column names: `evaluations`, `best_cost_s`, `best_feasible`,
/// and, if present, `bound_s` (an empty cell: no bound), `phase` and `elapsed_s`. Other columns
/// are ignored.
pub fn read_convergence_csv(path: &Path) -> Result<Vec<ConvergencePoint>, PlotError> {
    let err = |message: String| PlotError::Read {
        path: path.to_path_buf(),
        message,
    };
    let mut r = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| err(e.to_string()))?;
    let headers = r.headers().map_err(|e| err(e.to_string()))?.clone();
    let mut out = Vec::new();
    for rec in r.deserialize() {
        out.push(rec.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line());
            match e.kind() {
                csv::ErrorKind::Deserialize { err: d, .. } => {
                    let column = d
                        .field()
                        .and_then(|i| headers.get(i as usize))
                        .unwrap_or("?");
                    err(format!("row {line}, {column}: {}", d.kind()))
                }
                _ => err(format!("row {line}: {e}")),
            }
        })?);
    }
    Ok(out)
}

/// The convergence figure.
pub struct ConvergencePlot<'a> {
    /// Title (scenario and objective).
    pub title: String,
    /// The rows.
    pub points: &'a [ConvergencePoint],
}

/// Writes the convergence figure of `points` to `path` (SVG or PNG by its extension).
pub fn plot_convergence(
    title: &str,
    points: &[ConvergencePoint],
    path: &Path,
) -> Result<(), PlotError> {
    if points.is_empty() {
        return Err(PlotError::Data(format!(
            "{}: no convergence rows to plot",
            path.display()
        )));
    }
    super::save(
        &ConvergencePlot {
            title: title.to_string(),
            points,
        },
        path,
    )
}

impl ConvergencePlot<'_> {
    /// The summary line: the best race found and its gap to the bound.
    fn headline(&self) -> String {
        let Some(last) = self.points.last() else {
            return self.title.clone();
        };
        let mut s = format!(
            "{}: best {} ({:.1} s){} after {} evaluations",
            self.title,
            mmss(last.best_cost_s),
            last.best_cost_s,
            if last.best_feasible {
                ""
            } else {
                ", does not count"
            },
            last.evaluations
        );
        if let Some(b) = last.bound_s {
            s.push_str(&format!(
                "; lower bound {} ({b:.1} s), gap {:.2} %",
                mmss(b),
                100.0 * crate::report::format::gap(last.best_cost_s, b)
            ));
        }
        s
    }
}

impl Figure for ConvergencePlot<'_> {
    fn size_px(&self) -> (u32, u32) {
        (1200, 640)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
        let p = self.points;
        let body = title_strip(root, 40, &self.headline(), 20)?;
        let x_max = p.last().map_or(1.0, |r| r.evaluations as f64).max(1.0);
        let feasible: Vec<f64> = p
            .iter()
            .filter(|r| r.best_feasible)
            .map(|r| r.best_cost_s)
            .collect();
        let bounds: Vec<f64> = p.iter().filter_map(|r| r.bound_s).collect();
        // The axis covers the races that count and the bound; penalised costs of the early
        // rows would squash them, so they are drawn at the top edge.
        let basis: Vec<f64> = if feasible.is_empty() {
            p.iter().map(|r| r.best_cost_s).collect()
        } else {
            feasible.clone()
        };
        let y = padded_range(basis.iter().chain(&bounds).copied(), 0.08, Some(0.0));
        let clamp = |v: f64| v.clamp(y.start, y.end);
        let mut legend = vec![("best race that counts", SEARCH, false)];
        if p.iter().any(|r| !r.best_feasible) {
            legend.push(("best so far, does not count (penalised)", LIMIT, false));
        }
        if !bounds.is_empty() {
            legend.push(("lower bound", BOUND, true));
        }
        let mut chart = Panel {
            title: "convergence",
            legend: &legend,
            y_desc: "race time, s",
            x_desc: Some("candidates evaluated"),
        }
        .build(&body, super::SINGLE, 0.0..x_max, y.clone())?;
        // Phase boundaries.
        let mut starts: Vec<(f64, &str)> = Vec::new();
        for (i, r) in p.iter().enumerate() {
            if i == 0 || r.phase != p[i - 1].phase {
                let at = if i == 0 {
                    0.0
                } else {
                    p[i - 1].evaluations as f64
                };
                starts.push((at, r.phase.as_str()));
            }
        }
        chart
            .draw_series(starts.iter().skip(1).map(|&(x, _)| {
                PathElement::new(vec![(x, y.start), (x, y.end)], CORNER.stroke_width(1))
            }))
            .drawn()?;
        // Phase names at their starts, each moved down a line until its box overlaps none
        // placed before it (a short phase would print its name over the next one's).
        let named: Vec<(f64, &str)> = starts
            .iter()
            .filter(|(_, n)| !n.is_empty())
            .copied()
            .collect();
        let boxes: Vec<(i32, i32)> = named
            .iter()
            .map(|&(x, n)| {
                let (px, _) = chart.backend_coord(&(x, y.end));
                let w = root
                    .estimate_text_size(n, &font(PHASE_PX))
                    .map_or(8 * n.len() as i32, |(w, _)| w as i32);
                (px + 4, w)
            })
            .collect();
        let (_, top_px) = chart.backend_coord(&(0.0, y.end));
        for ((&(_, n), &(px, _)), row) in named.iter().zip(&boxes).zip(label_rows(&boxes)) {
            let py = top_px + 4 + (row as f64 * 1.3 * PHASE_PX) as i32;
            root.draw(&Text::new(
                n.to_string(),
                (px, py),
                super::anchored(PHASE_PX, HPos::Left, VPos::Top),
            ))
            .drawn()?;
        }
        // Best so far, one colour per run of feasibility.
        let mut k = 0;
        while k < p.len() {
            let f = p[k].best_feasible;
            let mut j = k;
            while j + 1 < p.len() && p[j + 1].best_feasible == f {
                j += 1;
            }
            // Join each run to the next row so that the line has no gap.
            let end = (j + 1).min(p.len() - 1);
            let xs: Vec<f64> = p[k..=end].iter().map(|r| r.evaluations as f64).collect();
            let ys: Vec<f64> = p[k..=end].iter().map(|r| clamp(r.best_cost_s)).collect();
            let colour = if f { SEARCH } else { LIMIT };
            chart
                .draw_series(LineSeries::new(steps(&xs, &ys), colour.stroke_width(2)))
                .drawn()?;
            k = j + 1;
        }
        // The bound where known.
        let b: Vec<(f64, f64)> = p
            .iter()
            .filter_map(|r| r.bound_s.map(|b| (r.evaluations as f64, clamp(b))))
            .collect();
        if !b.is_empty() {
            chart
                .draw_series(DashedLineSeries::new(b, 10, 6, BOUND.stroke_width(2)))
                .drawn()?;
        }
        Ok(())
    }
}

/// Size of the phase names, px.
const PHASE_PX: f64 = 13.0;

/// The line (0 = top) of each label whose box spans `x .. x + width` px, in order: the first
/// line on which it overlaps (with a 6 px gap) no label placed before it.
pub fn label_rows(boxes: &[(i32, i32)]) -> Vec<usize> {
    let mut placed: Vec<(i32, i32, usize)> = Vec::new();
    let mut rows = Vec::with_capacity(boxes.len());
    for &(x, w) in boxes {
        let row = (0..)
            .find(|r| {
                !placed
                    .iter()
                    .any(|&(a, b, pr)| pr == *r && x < b + 6 && a < x + w + 6)
            })
            .unwrap_or(0);
        placed.push((x, x + w, row));
        rows.push(row);
    }
    rows
}

#[cfg(test)]
mod label_tests {
    use super::label_rows;

    #[test]
    fn overlapping_labels_go_down_a_line() {
        assert_eq!(label_rows(&[(0, 60), (40, 50), (200, 50)]), vec![0, 1, 0]);
        assert_eq!(label_rows(&[(0, 60), (10, 50), (20, 50)]), vec![0, 1, 2]);
        assert_eq!(label_rows(&[(0, 10), (30, 10)]), vec![0, 0]);
    }
}
