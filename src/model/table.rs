//! Lookup tables: 1-D piecewise-linear and 2-D bilinear, both clamped at their edges.
//!
//! Both are exact at their nodes. Lookups are O(1): each axis keeps a uniform bucket index that
//! points at the segment containing the bucket's start, so a query needs one multiplication and at
//! most a few comparisons even on a non-uniform axis (the Suzuka profile is spaced 5.00–5.01 m).
//! The step kernel's lookups are cheaper still: they start from the segment where the previous
//! step's lookup landed ([`Axis::locate_from`], [`Axis::locate_near`]), which nearly always holds
//! the query, and return exactly what a search from scratch returns. Each segment (and each cell
//! of a 2-D table) is one record, so a lookup reads one place.

use thiserror::Error;

use super::lookup::{Piece, Piece2};
use super::num::{max, min};

/// Why a table could not be built. The I/O layer adds the file and the column.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TableError {
    /// An axis needs at least two points.
    #[error("{axis} needs at least 2 points, got {len}")]
    TooShort {
        /// Name of the axis.
        axis: &'static str,
        /// Number of points given.
        len: usize,
    },
    /// An axis must be strictly increasing.
    #[error(
        "{axis} must be strictly increasing: point {index} ({value}) is not above the one before ({previous})"
    )]
    NotIncreasing {
        /// Name of the axis.
        axis: &'static str,
        /// Index (0-based) of the offending point.
        index: usize,
        /// The offending value.
        value: f64,
        /// The value before it.
        previous: f64,
    },
    /// Values must be finite.
    #[error("{what} point {index} is not finite ({value})")]
    NotFinite {
        /// Axis or value name.
        what: &'static str,
        /// Index (0-based).
        index: usize,
        /// The value.
        value: f64,
    },
    /// Axis and value lengths disagree.
    #[error("{what}: expected {expected} values, got {got}")]
    LengthMismatch {
        /// What was counted.
        what: &'static str,
        /// Expected number of values.
        expected: usize,
        /// Number given.
        got: usize,
    },
}

/// One segment `[p_i, p_{i+1}]` of an axis: what a lookup in it reads, side by side.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    /// p_i.
    start: f64,
    /// p_{i+1}.
    end: f64,
    /// 1 / (p_{i+1} − p_i), so that a lookup multiplies instead of dividing.
    inv_width: f64,
}

/// A strictly increasing axis with an O(1) segment finder.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    points: Vec<f64>,
    /// One per segment (one fewer than the points).
    segments: Vec<Segment>,
    /// For a uniform axis, 1 / spacing: the segment index is computed directly.
    uniform_inv: Option<f64>,
    /// 1 / bucket width.
    bucket_inv: f64,
    /// For each bucket, the segment that contains the bucket's lower edge.
    bucket_segment: Vec<u32>,
}

impl Axis {
    /// Builds an axis; `name` is used in errors.
    pub fn new(name: &'static str, points: Vec<f64>) -> Result<Self, TableError> {
        if points.len() < 2 {
            return Err(TableError::TooShort {
                axis: name,
                len: points.len(),
            });
        }
        for (i, &p) in points.iter().enumerate() {
            if !p.is_finite() {
                return Err(TableError::NotFinite {
                    what: name,
                    index: i,
                    value: p,
                });
            }
            if i > 0 && p <= points[i - 1] {
                return Err(TableError::NotIncreasing {
                    axis: name,
                    index: i,
                    value: p,
                    previous: points[i - 1],
                });
            }
        }
        let segments = points.len() - 1;
        let span = points[segments] - points[0];
        // Four buckets per average segment keeps the forward scan short on mildly uneven axes.
        let buckets = 4 * segments;
        let width = span / buckets as f64;
        let mut bucket_segment = Vec::with_capacity(buckets + 1);
        let mut seg = 0usize;
        for b in 0..=buckets {
            let edge = points[0] + b as f64 * width;
            while seg + 1 < segments && points[seg + 1] <= edge {
                seg += 1;
            }
            bucket_segment.push(seg as u32);
        }
        let segments_of_axis: Vec<Segment> = points
            .windows(2)
            .map(|w| Segment {
                start: w[0],
                end: w[1],
                inv_width: 1.0 / (w[1] - w[0]),
            })
            .collect();
        let h = span / segments as f64;
        let uniform = points
            .iter()
            .enumerate()
            .all(|(i, &p)| (p - (points[0] + i as f64 * h)).abs() <= 1e-12 * span.max(1.0));
        Ok(Self {
            points,
            segments: segments_of_axis,
            uniform_inv: uniform.then_some(1.0 / h),
            bucket_inv: 1.0 / width,
            bucket_segment,
        })
    }

    /// The axis points.
    pub fn points(&self) -> &[f64] {
        &self.points
    }

    /// First point.
    pub fn first(&self) -> f64 {
        self.points[0]
    }

    /// Last point.
    pub fn last(&self) -> f64 {
        self.points[self.points.len() - 1]
    }

    /// Like [`Axis::locate`], starting the search at segment `hint`: O(1) for a query that
    /// moves forward slowly (a car along its track). Falls back to `locate` when `x` lies before
    /// the hint.
    ///
    /// Exact: from the hint it steps to the segment `i` with `p_i ≤ x < p_{i+1}` (the last one
    /// from `p_{last}` on), the one `locate` finds, and the fraction is `locate`'s expression
    /// (its clamp at 0 cannot act there), so for any `x` but NaN the result equals `locate(x)`
    /// bit for bit whatever the hint.
    #[inline(always)]
    pub fn locate_from(&self, hint: usize, x: f64) -> (usize, f64) {
        let segments = self.segments.as_slice();
        let last_seg = segments.len() - 1;
        let mut i = hint.min(last_seg);
        let mut seg = segments[i];
        if x < seg.start {
            return self.locate_cold(x);
        }
        while x >= seg.end && i < last_seg {
            i += 1;
            seg = segments[i];
        }
        let t = min((x - seg.start) * seg.inv_width, 1.0);
        (i, t)
    }

    /// Like [`Axis::locate`], trying segment `hint` first: O(1) for a query that stays in the
    /// segment of the previous one, in either direction (a pack's SOC, a motor's speed). Falls
    /// back to `locate` when `x` lies outside that segment.
    ///
    /// Exact: `hint` is accepted only when `x` lies in the segment that `locate` finds (segment
    /// `i` holds `p_i ≤ x < p_{i+1}`, the first one everything below `p_1`, the last one everything
    /// from `p_{last}` on), and the fraction is then computed by the same expression, so the
    /// result equals `locate(x)` bit for bit whatever the hint.
    #[inline(always)]
    pub fn locate_near(&self, hint: usize, x: f64) -> (usize, f64) {
        let segments = self.segments.as_slice();
        let last_seg = segments.len() - 1;
        let i = hint.min(last_seg);
        let seg = segments[i];
        let from_start = x >= seg.start || i == 0;
        let before_end = x < seg.end || i == last_seg;
        if !(from_start && before_end) {
            return self.locate_cold(x);
        }
        let t = min(max((x - seg.start) * seg.inv_width, 0.0), 1.0);
        (i, t)
    }

    /// Index `i` of the segment `[p_i, p_{i+1}]` for `x` and the fraction of the way along it,
    /// clamped to `[0, 1]` outside the axis.
    #[inline(always)]
    pub fn locate(&self, x: f64) -> (usize, f64) {
        let p = &self.points;
        let last_seg = p.len() - 2;
        let i = match self.uniform_inv {
            // `as usize` saturates: negative and NaN give 0.
            Some(inv) => {
                let mut i = (((x - p[0]) * inv) as usize).min(last_seg);
                // Rounding may land one segment off at a node; nodes must stay exact.
                if i < last_seg && x >= p[i + 1] {
                    i += 1;
                } else if i > 0 && x < p[i] {
                    i -= 1;
                }
                i
            }
            None => {
                let rel = (x - p[0]) * self.bucket_inv;
                let b = (rel as usize).min(self.bucket_segment.len() - 1);
                let mut i = self.bucket_segment[b] as usize;
                while i < last_seg && x >= p[i + 1] {
                    i += 1;
                }
                i
            }
        };
        let seg = self.segments[i];
        let t = min(max((x - seg.start) * seg.inv_width, 0.0), 1.0);
        (i, t)
    }

    /// Segment `i` as a [`Piece`] of values with starts `y0` and rises `rise` on it: its range
    /// is the queries that [`Axis::locate`] puts into segment `i` (`p_i ≤ x < p_{i+1}`, the first
    /// segment everything below, the last everything above), so that the piece's
    /// [`crate::model::lookup::Cached::values`] are `locate`'s fraction interpolated, to the bit.
    #[inline(always)]
    pub fn piece<const N: usize>(&self, i: usize, y0: [f64; N], rise: [f64; N]) -> Piece<N> {
        let last = self.segments.len() - 1;
        let seg = self.segments[i];
        Piece {
            lo: if i == 0 { f64::NEG_INFINITY } else { seg.start },
            hi: if i == last { f64::INFINITY } else { seg.end },
            start: seg.start,
            inv_width: seg.inv_width,
            y0,
            rise,
        }
    }

    /// Linear interpolation of `values` (one per axis point) at segment `i`, fraction `t`.
    #[inline]
    pub fn interpolate(values: &[f64], i: usize, t: f64) -> f64 {
        let ends = &values[i..i + 2];
        ends[0] + t * (ends[1] - ends[0])
    }

    /// The search from scratch behind the hinted lookups, kept out of their inlined fast path.
    #[cold]
    #[inline(never)]
    fn locate_cold(&self, x: f64) -> (usize, f64) {
        self.locate(x)
    }
}

/// One segment of a [`Table1`]: the value at its start and the rise to its end, so that an
/// interpolation reads one record. `start + t · rise` is [`Axis::interpolate`]'s expression with
/// its subtraction done once, ahead: the same bits.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Span {
    /// y_i.
    start: f64,
    /// y_{i+1} − y_i.
    rise: f64,
}

/// y(x), piecewise linear, clamped to the end values outside the axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Table1 {
    axis: Axis,
    values: Vec<f64>,
    /// One per segment.
    spans: Vec<Span>,
}

impl Table1 {
    /// Builds a table from an increasing axis and the values at its points.
    pub fn new(x_name: &'static str, x: Vec<f64>, y: Vec<f64>) -> Result<Self, TableError> {
        if x.len() != y.len() {
            return Err(TableError::LengthMismatch {
                what: "values",
                expected: x.len(),
                got: y.len(),
            });
        }
        if let Some((index, &value)) = y.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(TableError::NotFinite {
                what: "value",
                index,
                value,
            });
        }
        let spans = y
            .windows(2)
            .map(|w| Span {
                start: w[0],
                rise: w[1] - w[0],
            })
            .collect();
        Ok(Self {
            axis: Axis::new(x_name, x)?,
            values: y,
            spans,
        })
    }

    /// Interpolated value at `x`.
    #[inline]
    pub fn eval(&self, x: f64) -> f64 {
        let (i, t) = self.axis.locate(x);
        self.interpolate(i, t)
    }

    /// Interpolated value at fraction `t` of segment `i` (as [`Axis::locate`] gives them).
    #[inline(always)]
    pub fn interpolate(&self, i: usize, t: f64) -> f64 {
        let span = self.spans[i];
        span.start + t * span.rise
    }

    /// Interpolated value at `x`, searching forward from segment `hint` ([`Axis::locate_from`]);
    /// returns the value and the segment found, the hint for the next query. The value equals
    /// [`Table1::eval`]'s whatever the hint.
    #[inline(always)]
    pub fn eval_from(&self, hint: usize, x: f64) -> (f64, usize) {
        let (i, t) = self.axis.locate_from(hint, x);
        (self.interpolate(i, t), i)
    }

    /// Segment `i`'s value at its start and rise to its end (`start + t · rise` is
    /// [`Table1::interpolate`]).
    #[inline(always)]
    pub fn span(&self, i: usize) -> (f64, f64) {
        let span = self.spans[i];
        (span.start, span.rise)
    }

    /// The segment of `x`, searching forward from segment `hint` ([`Axis::locate_from`]), as a
    /// [`Piece`] ([`Axis::piece`]: its values are [`Table1::eval`]'s), and the segment found.
    #[inline(always)]
    pub fn piece_from(&self, hint: usize, x: f64) -> (Piece<1>, usize) {
        let (i, _) = self.axis.locate_from(hint, x);
        let (start, rise) = self.span(i);
        (self.axis.piece(i, [start], [rise]), i)
    }

    /// The axis.
    pub fn axis(&self) -> &Axis {
        &self.axis
    }

    /// The values at the axis points.
    pub fn values(&self) -> &[f64] {
        &self.values
    }
}

/// z(x, y), bilinear, clamped to the edges of both axes. Values are stored row-major: all y for
/// the first x, then all y for the second x, and so on.
#[derive(Debug, Clone, PartialEq)]
pub struct Table2 {
    x: Axis,
    y: Axis,
    values: Vec<f64>,
    /// One per cell, row-major (`(nx − 1) · (ny − 1)`).
    cells: Vec<Cell>,
}

/// One cell `[x_i, x_{i+1}] × [y_j, y_{j+1}]` of a [`Table2`]: the values at its two lower
/// corners and the rises along y to the upper ones, so that a lookup reads one record. The
/// rises are the subtractions the bilinear form makes, done ahead: the same bits.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Cell {
    /// z(x_i, y_j).
    z00: f64,
    /// z(x_i, y_{j+1}) − z(x_i, y_j).
    rise0: f64,
    /// z(x_{i+1}, y_j).
    z10: f64,
    /// z(x_{i+1}, y_{j+1}) − z(x_{i+1}, y_j).
    rise1: f64,
}

impl Table2 {
    /// Builds a table; `values[ix * ny + iy]` is the value at `(x[ix], y[iy])`.
    pub fn new(
        x_name: &'static str,
        x: Vec<f64>,
        y_name: &'static str,
        y: Vec<f64>,
        values: Vec<f64>,
    ) -> Result<Self, TableError> {
        let expected = x.len() * y.len();
        if values.len() != expected {
            return Err(TableError::LengthMismatch {
                what: "grid values",
                expected,
                got: values.len(),
            });
        }
        if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(TableError::NotFinite {
                what: "grid value",
                index,
                value,
            });
        }
        let (nx, ny) = (x.len(), y.len());
        let mut cells = Vec::with_capacity(nx.saturating_sub(1) * ny.saturating_sub(1));
        for i in 0..nx.saturating_sub(1) {
            for j in 0..ny.saturating_sub(1) {
                let z = |a: usize, b: usize| values[a * ny + b];
                cells.push(Cell {
                    z00: z(i, j),
                    rise0: z(i, j + 1) - z(i, j),
                    z10: z(i + 1, j),
                    rise1: z(i + 1, j + 1) - z(i + 1, j),
                });
            }
        }
        Ok(Self {
            x: Axis::new(x_name, x)?,
            y: Axis::new(y_name, y)?,
            values,
            cells,
        })
    }

    /// Bilinear value at `(x, y)`.
    #[inline]
    pub fn eval(&self, x: f64, y: f64) -> f64 {
        let (i, tx) = self.x.locate(x);
        let (j, ty) = self.y.locate(y);
        self.bilinear(i, tx, j, ty)
    }

    /// Bilinear value at `(x, y)`, trying the cell `hint` (x segment, y segment) first
    /// ([`Axis::locate_near`] on each axis); returns the value and the cell found, the hint for
    /// the next query. The value equals [`Table2::eval`]'s whatever the hint.
    #[inline(always)]
    pub fn eval_near(&self, hint: (usize, usize), x: f64, y: f64) -> (f64, (usize, usize)) {
        let (i, tx) = self.x.locate_near(hint.0, x);
        let (j, ty) = self.y.locate_near(hint.1, y);
        (self.bilinear(i, tx, j, ty), (i, j))
    }

    /// [`Table2::eval_near`] as the [`Piece2`] of the cell found (its value is `eval`'s at every
    /// point of the cell's range), and the cell.
    #[inline(always)]
    pub fn piece_near(&self, hint: (usize, usize), x: f64, y: f64) -> (Piece2, (usize, usize)) {
        let (i, _) = self.x.locate_near(hint.0, x);
        let (j, _) = self.y.locate_near(hint.1, y);
        let cell = self.cells[i * (self.y.points.len() - 1) + j];
        let piece = Piece2 {
            x: self.x.piece(i, [], []),
            y: self.y.piece(j, [], []),
            z: [cell.z00, cell.rise0, cell.z10, cell.rise1],
        };
        (piece, (i, j))
    }

    #[inline(always)]
    fn bilinear(&self, i: usize, tx: f64, j: usize, ty: f64) -> f64 {
        let cell = self.cells[i * (self.y.points.len() - 1) + j];
        let z0 = cell.z00 + ty * cell.rise0;
        let z1 = cell.z10 + ty * cell.rise1;
        z0 + tx * (z1 - z0)
    }

    /// First axis.
    pub fn x_axis(&self) -> &Axis {
        &self.x
    }

    /// Second axis.
    pub fn y_axis(&self) -> &Axis {
        &self.y
    }

    /// Value stored at node `(ix, iy)`.
    pub fn node(&self, ix: usize, iy: usize) -> f64 {
        self.values[ix * self.y.points.len() + iy]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table1_exact_at_nodes_and_clamped() {
        let t = Table1::new("x", vec![0.0, 1.0, 3.0, 3.5], vec![2.0, -1.0, 4.0, 0.5]).unwrap();
        for (x, y) in [(0.0, 2.0), (1.0, -1.0), (3.0, 4.0), (3.5, 0.5)] {
            assert_eq!(t.eval(x), y);
        }
        assert_eq!(t.eval(-5.0), 2.0);
        assert_eq!(t.eval(9.0), 0.5);
        assert!((t.eval(2.0) - 1.5).abs() < 1e-15);
    }

    #[test]
    fn axis_locate_matches_binary_search_on_uneven_axis() {
        let pts: Vec<f64> = (0..200)
            .map(|i| i as f64 * 5.0 + (i as f64 * 0.37).sin() * 2.0)
            .collect();
        let axis = Axis::new("s", pts.clone()).unwrap();
        for k in 0..5000 {
            let x = k as f64 * 0.2;
            let (i, _) = axis.locate(x);
            let expect = pts
                .partition_point(|&p| p <= x)
                .saturating_sub(1)
                .min(pts.len() - 2);
            assert_eq!(i, expect, "x = {x}");
        }
    }

    #[test]
    fn uniform_axis_locates_like_the_general_one() {
        let pts: Vec<f64> = (0..=30).map(|i| i as f64 * 100.0).collect();
        let axis = Axis::new("rpm", pts.clone()).unwrap();
        assert!(axis.uniform_inv.is_some());
        for k in -10..3200 {
            let x = k as f64 * 0.97;
            let (i, t) = axis.locate(x);
            let expect = pts
                .partition_point(|&p| p <= x)
                .saturating_sub(1)
                .min(pts.len() - 2);
            assert_eq!(i, expect, "x = {x}");
            let want = ((x - pts[i]) / 100.0).clamp(0.0, 1.0);
            assert!((t - want).abs() < 1e-12);
        }
    }

    #[test]
    fn locate_from_agrees_with_locate() {
        let pts: Vec<f64> = (0..100)
            .map(|i| i as f64 * 5.0 + (i as f64).sin())
            .collect();
        let axis = Axis::new("s", pts).unwrap();
        let mut hint = 0;
        for k in 0..6000 {
            let x = (k as f64 * 0.37) % 520.0 - 10.0;
            let (i, t) = axis.locate_from(hint, x);
            assert_eq!((i, t), axis.locate(x), "x = {x}");
            hint = i;
        }
    }

    #[test]
    fn hinted_lookups_agree_with_locate_whatever_the_hint() {
        let uneven: Vec<f64> = (0..40).map(|i| i as f64 * 5.0 + (i as f64).sin()).collect();
        let uniform: Vec<f64> = (0..=20).map(|i| i as f64 * 0.05).collect();
        for pts in [uneven, uniform] {
            let axis = Axis::new("x", pts.clone()).unwrap();
            let (lo, hi) = (pts[0] - 3.0, pts[pts.len() - 1] + 3.0);
            let mut xs: Vec<f64> = (0..=2000)
                .map(|k| lo + (hi - lo) * k as f64 / 2000.0)
                .collect();
            xs.extend_from_slice(&pts);
            xs.push(f64::NAN);
            for &x in &xs {
                let want = axis.locate(x);
                for hint in 0..pts.len() + 2 {
                    let got = axis.locate_near(hint, x);
                    assert_eq!(got.0, want.0, "x = {x}, hint {hint}");
                    assert_eq!(got.1.to_bits(), want.1.to_bits(), "x = {x}, hint {hint}");
                    if !x.is_nan() {
                        let got = axis.locate_from(hint, x);
                        assert_eq!(got.0, want.0, "x = {x}, hint {hint}");
                        assert_eq!(got.1.to_bits(), want.1.to_bits(), "x = {x}, hint {hint}");
                    }
                }
            }
        }
    }

    #[test]
    fn axis_rejects_non_monotonic() {
        let e = Axis::new("rpm", vec![0.0, 2.0, 2.0]).unwrap_err();
        assert!(matches!(e, TableError::NotIncreasing { index: 2, .. }));
    }

    #[test]
    fn table2_exact_at_nodes_bilinear_between() {
        let x = vec![0.0, 1.0, 2.0];
        let y = vec![0.0, 10.0];
        let vals = vec![0.0, 1.0, 2.0, 5.0, 4.0, 9.0];
        let t = Table2::new("x", x.clone(), "y", y.clone(), vals).unwrap();
        for (ix, &xv) in x.iter().enumerate() {
            for (iy, &yv) in y.iter().enumerate() {
                assert_eq!(t.eval(xv, yv), t.node(ix, iy));
            }
        }
        // centre of the first cell: mean of its four corners
        assert!((t.eval(0.5, 5.0) - (0.0 + 1.0 + 2.0 + 5.0) / 4.0).abs() < 1e-15);
        // clamped
        assert_eq!(t.eval(-1.0, -1.0), 0.0);
        assert_eq!(t.eval(5.0, 50.0), 9.0);
    }
}
