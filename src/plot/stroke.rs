//! How series are stroked: clipped to their panel in data coordinates (for every backend), and,
//! in PNG, drawn segment by segment with round joins.
//!
//! Why the PNG needs its own stroke: plotters' default `draw_path` turns a line wider than one
//! pixel into a single polygon, offsetting the whole path to both sides with mitred corners. On
//! a decimated trace (the lowest and highest value of each pixel column, so the path reverses
//! direction hundreds of times) that polygon folds over itself, and the scanline fill paints
//! triangles far beyond the data: a battery current capped at 5 A was drawn with spikes to
//! 10 A, and spikes crossed into the panels above and below. The SVG backend writes the same
//! points as a `<polyline>`, which the viewer strokes correctly. [`RoundJoins`] wraps the
//! bitmap backend and strokes a wide path as one quadrilateral per segment plus a disc at each
//! joint, so that every painted pixel lies within half the line width of the data.

use std::ops::Range;

use plotters::prelude::DrawingBackend;
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind,
};

/// A backend that forwards everything to `B` but strokes wide paths without miter joins.
pub struct RoundJoins<B>(pub B);

impl<B: DrawingBackend> DrawingBackend for RoundJoins<B> {
    type ErrorType = B::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.0.get_size()
    }

    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.ensure_prepared()
    }

    fn present(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.present()
    }

    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_pixel(point, color)
    }

    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_line(from, to, style)
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        let width = style.stroke_width();
        if width <= 1 {
            return self.0.draw_path(path, style);
        }
        if style.color().alpha == 0.0 {
            return Ok(());
        }
        let pts: Vec<BackendCoord> = path.into_iter().collect();
        let radius = width / 2;
        for w in pts.windows(2) {
            if w[0] != w[1] {
                self.0.draw_line(w[0], w[1], style)?;
            }
        }
        // Round joins (and caps): a disc of the line's half width at every vertex.
        if radius >= 1 {
            for p in &pts {
                self.0.draw_circle(*p, radius, style, true)?;
            }
        }
        Ok(())
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.fill_polygon(vert, style)
    }

    fn draw_text<T: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &T,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_text(text, style, pos)
    }

    fn estimate_text_size<T: BackendTextStyle>(
        &self,
        text: &str,
        style: &T,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        self.0.estimate_text_size(text, style)
    }

    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.blit_bitmap(pos, size, src)
    }
}

/// The pieces of the polyline `pts` inside the box `x` × `y` (Liang–Barsky on each segment):
/// a segment that leaves the box ends on its edge, and the line starts a new piece where it
/// comes back. Pieces of one point are dropped.
pub fn clip_polyline(pts: &[(f64, f64)], x: &Range<f64>, y: &Range<f64>) -> Vec<Vec<(f64, f64)>> {
    let mut pieces: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    if pts.len() == 1 && on_edge(pts[0], x, y) {
        return vec![pts.to_vec()];
    }
    for w in pts.windows(2) {
        match clip_segment(w[0], w[1], x, y) {
            Some((a, b)) => {
                if cur.last() != Some(&a) {
                    if cur.len() > 1 {
                        pieces.push(std::mem::take(&mut cur));
                    }
                    cur.clear();
                    cur.push(a);
                }
                cur.push(b);
                // The segment was cut at its end: the line leaves the box here.
                if b != w[1] {
                    pieces.push(std::mem::take(&mut cur));
                }
            }
            None => {
                if cur.len() > 1 {
                    pieces.push(std::mem::take(&mut cur));
                }
                cur.clear();
            }
        }
    }
    if cur.len() > 1 {
        pieces.push(cur);
    }
    pieces
}

/// Whether `p` lies in the closed box.
fn on_edge(p: (f64, f64), x: &Range<f64>, y: &Range<f64>) -> bool {
    p.0 >= x.start && p.0 <= x.end && p.1 >= y.start && p.1 <= y.end
}

/// The part of the segment `a`–`b` inside the closed box, if any.
fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    x: &Range<f64>,
    y: &Range<f64>,
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    for (p, q) in [
        (-dx, a.0 - x.start),
        (dx, x.end - a.0),
        (-dy, a.1 - y.start),
        (dy, y.end - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let at = |t: f64| {
        if t == 0.0 {
            a
        } else if t == 1.0 {
            b
        } else {
            (a.0 + t * dx, a.1 + t * dy)
        }
    };
    Some((at(t0), at(t1)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_inside_stays_whole() {
        let pts = vec![(0.0, 0.0), (1.0, 1.0), (2.0, 0.5)];
        assert_eq!(clip_polyline(&pts, &(0.0..2.0), &(0.0..1.0)), vec![pts]);
    }

    #[test]
    fn a_line_that_leaves_and_returns_is_cut_at_the_edge() {
        let pts = vec![(0.0, 0.5), (1.0, 2.5), (2.0, 0.5), (3.0, 0.5)];
        let p = clip_polyline(&pts, &(0.0..3.0), &(0.0..1.0));
        assert_eq!(p.len(), 2, "{p:?}");
        assert_eq!(p[0], vec![(0.0, 0.5), (0.25, 1.0)]);
        assert_eq!(p[1], vec![(1.75, 1.0), (2.0, 0.5), (3.0, 0.5)]);
        for piece in &p {
            for q in piece {
                assert!(q.1 <= 1.0 && q.1 >= 0.0, "{q:?}");
            }
        }
    }

    #[test]
    fn a_line_wholly_outside_draws_nothing() {
        let pts = vec![(0.0, 5.0), (3.0, 6.0)];
        assert!(clip_polyline(&pts, &(0.0..3.0), &(0.0..1.0)).is_empty());
    }
}
