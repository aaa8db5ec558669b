//! A per-lane cache of a piecewise-linear lookup: the segment a lane's last query landed in,
//! with what the interpolation needs there, held over a [`Real`] (one lane at `f64`, W lanes
//! side by side in a SIMD register).
//!
//! A lookup of a [`super::table::Table1`] (or of several tables over one axis: the track's
//! elevation, grade and cornering envelope; the cell's OCV and resistance) finds the segment `i`
//! of its query `x` and computes `t = min(max((x − p_i) / (p_{i+1} − p_i), 0), 1)` and
//! `y_i + t (y_{i+1} − y_i)` ([`super::table::Axis::locate`], [`super::table::Table1::interpolate`]).
//! A [`Piece`] holds one segment's part of that: the range of queries that land in it, `p_i`,
//! `1 / (p_{i+1} − p_i)`, and each value's `y_i` and rise. [`Cached::values`] computes the same
//! expression, operation for operation, from a piece, so a query inside its lane's cached piece
//! gets the table's bits with vector arithmetic only; [`Cached::lookup`] relocates, lane by lane,
//! only the lanes whose query left their piece (one compare of the whole register tells).
//!
//! A value that does not vary along the segment (a grade, a constant profile) is a piece value
//! with rise `−0`: `t` lies in `[+0, 1]`, so `t · (−0) = −0` and `y + (−0) = y` for every `y`,
//! the value itself to the bit. A lookup that is not piecewise linear in its query (an
//! implementor's own formula) gives a piece of its value at one query with an empty range
//! ([`Piece::once`]): every query misses, and the value is the lookup's own, recomputed each step.

use super::real::{Mask, Real, true_lanes};

/// One segment of a piecewise-linear lookup of `N` values over one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Piece<const N: usize> {
    /// Queries `x` with `lo ≤ x < hi` land in this segment (NaN: none do).
    pub lo: f64,
    /// See `lo`.
    pub hi: f64,
    /// The segment's start `p_i`.
    pub start: f64,
    /// `1 / (p_{i+1} − p_i)`.
    pub inv_width: f64,
    /// Each value at the start, `y_i`.
    pub y0: [f64; N],
    /// Each value's rise to the end, `y_{i+1} − y_i` (`−0`: constant along the segment).
    pub rise: [f64; N],
}

impl<const N: usize> Piece<N> {
    /// Values that hold for every query in `[lo, hi)`.
    #[inline(always)]
    pub fn constant(y: [f64; N], lo: f64, hi: f64) -> Self {
        Self {
            lo,
            hi,
            start: 0.0,
            inv_width: 0.0,
            y0: y,
            rise: [-0.0; N],
        }
    }

    /// Values that hold for every query.
    #[inline(always)]
    pub fn everywhere(y: [f64; N]) -> Self {
        Self::constant(y, f64::NEG_INFINITY, f64::INFINITY)
    }

    /// The values of one query only (the next query looks up again).
    #[inline(always)]
    pub fn once(y: [f64; N]) -> Self {
        Self::constant(y, f64::NAN, f64::NAN)
    }

    /// The values at `x` ([`Cached::values`] at `f64`: the one formula).
    #[inline(always)]
    pub fn values(&self, x: f64) -> [f64; N] {
        let mut c = Cached::<f64, N>::empty();
        c.set_lane(0, self);
        c.values(x)
    }
}

/// The [`Piece`] each lane's last query landed in, over a [`Real`].
#[derive(Debug, Clone, Copy)]
pub struct Cached<R: Real, const N: usize> {
    lo: R,
    hi: R,
    start: R,
    inv_width: R,
    y0: [R; N],
    rise: [R; N],
}

impl<R: Real, const N: usize> Cached<R, N> {
    /// No lane holds a piece: every query misses.
    #[inline(always)]
    pub fn empty() -> Self {
        let nan = R::splat(f64::NAN);
        Self {
            lo: nan,
            hi: nan,
            start: R::splat(0.0),
            inv_width: R::splat(0.0),
            y0: [R::splat(0.0); N],
            rise: [R::splat(0.0); N],
        }
    }

    /// Lane `i` holds no piece.
    #[inline(always)]
    pub fn clear_lane(&mut self, i: usize) {
        self.lo.set_lane(i, f64::NAN);
        self.hi.set_lane(i, f64::NAN);
    }

    /// Lane `i` holds `p`.
    #[inline(always)]
    pub fn set_lane(&mut self, i: usize, p: &Piece<N>) {
        self.lo.set_lane(i, p.lo);
        self.hi.set_lane(i, p.hi);
        self.start.set_lane(i, p.start);
        self.inv_width.set_lane(i, p.inv_width);
        for k in 0..N {
            self.y0[k].set_lane(i, p.y0[k]);
            self.rise[k].set_lane(i, p.rise[k]);
        }
    }

    /// The lanes whose query `x` lies in their piece.
    #[inline(always)]
    pub fn hits(&self, x: R) -> R::Mask {
        x.ge(self.lo) & x.lt(self.hi)
    }

    /// The fraction of the way along each lane's segment, `t = min(max((x − p_i) · inv_width,
    /// 0), 1)`: [`crate::model::table::Axis::locate`]'s expression.
    #[inline(always)]
    pub fn fraction(&self, x: R) -> R {
        ((x - self.start) * self.inv_width)
            .max(R::splat(0.0))
            .min(R::splat(1.0))
    }

    /// The values at `x` from each lane's piece: `y_i + t · rise` at [`Cached::fraction`], the
    /// table's expression.
    #[inline(always)]
    pub fn values(&self, x: R) -> [R; N] {
        let t = self.fraction(x);
        std::array::from_fn(|k| self.y0[k] + t * self.rise[k])
    }

    /// The values at `x`; a lane whose query left its piece gets a new one from `refill(lane,
    /// x)` (which must give a piece whose [`Cached::values`] at that query are the lookup's).
    #[inline(always)]
    pub fn lookup(&mut self, x: R, mut refill: impl FnMut(usize, f64) -> Piece<N>) -> [R; N] {
        let miss = !self.hits(x);
        if miss.any() {
            for i in true_lanes(miss) {
                let p = refill(i, x.lane(i));
                self.set_lane(i, &p);
            }
        }
        self.values(x)
    }
}

/// One cell of a bilinear lookup ([`crate::model::table::Table2`]): a segment of each axis
/// (values-free [`Piece`]s) and the cell's lower corners with their rises along the second axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Piece2 {
    /// The first axis's segment.
    pub x: Piece<0>,
    /// The second axis's segment.
    pub y: Piece<0>,
    /// `z(x_i, y_j)`, `z(x_i, y_{j+1}) − z(x_i, y_j)`, `z(x_{i+1}, y_j)`,
    /// `z(x_{i+1}, y_{j+1}) − z(x_{i+1}, y_j)`.
    pub z: [f64; 4],
}

/// The [`Piece2`] each lane's last query landed in, over a [`Real`].
#[derive(Debug, Clone, Copy)]
pub struct Cached2<R: Real> {
    x: Cached<R, 0>,
    y: Cached<R, 0>,
    z: [R; 4],
}

impl<R: Real> Cached2<R> {
    /// No lane holds a cell: every query misses.
    #[inline(always)]
    pub fn empty() -> Self {
        Self {
            x: Cached::empty(),
            y: Cached::empty(),
            z: [R::splat(0.0); 4],
        }
    }

    /// Lane `i` holds no cell.
    #[inline(always)]
    pub fn clear_lane(&mut self, i: usize) {
        self.x.clear_lane(i);
    }

    /// Lane `i` holds `p`.
    #[inline(always)]
    pub fn set_lane(&mut self, i: usize, p: &Piece2) {
        self.x.set_lane(i, &p.x);
        self.y.set_lane(i, &p.y);
        for k in 0..4 {
            self.z[k].set_lane(i, p.z[k]);
        }
    }

    /// The bilinear value at `(x, y)` from each lane's cell: `z0 = z00 + t_y rise0`, `z1 = z10 +
    /// t_y rise1`, `z0 + t_x (z1 − z0)`, the table's expression.
    #[inline(always)]
    pub fn value(&self, x: R, y: R) -> R {
        let (tx, ty) = (self.x.fraction(x), self.y.fraction(y));
        let [z00, rise0, z10, rise1] = self.z;
        let z0 = z00 + ty * rise0;
        let z1 = z10 + ty * rise1;
        z0 + tx * (z1 - z0)
    }

    /// The value at `(x, y)` in the lanes of `want` (the others' values are meaningless); a lane
    /// of `want` whose query left its cell gets a new one from `refill(lane, x, y)`.
    #[inline(always)]
    pub fn lookup_where(
        &mut self,
        want: R::Mask,
        x: R,
        y: R,
        mut refill: impl FnMut(usize, f64, f64) -> Piece2,
    ) -> R {
        let miss = want & !(self.x.hits(x) & self.y.hits(y));
        if miss.any() {
            for i in true_lanes(miss) {
                let p = refill(i, x.lane(i), y.lane(i));
                self.set_lane(i, &p);
            }
        }
        self.value(x, y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::real::Lanes;
    use crate::model::table::{Table1, Table2};
    use crate::model::track::Track;

    fn grid(lo: f64, hi: f64, n: usize, nodes: &[f64]) -> Vec<f64> {
        let mut xs: Vec<f64> = (0..=n)
            .map(|k| lo + (hi - lo) * k as f64 / n as f64)
            .collect();
        xs.extend_from_slice(nodes);
        xs
    }

    /// A piece found for `x` gives the table's value at `x` and at every query in its range.
    fn check<const N: usize>(
        xs: &[f64],
        piece: impl Fn(usize, f64) -> Piece<N>,
        want: impl Fn(f64) -> [f64; N],
    ) {
        for &x in xs {
            for hint in [0, 1, 3, 7, 20, 1000] {
                let p = piece(hint, x);
                for &x2 in xs
                    .iter()
                    .filter(|&&x2| x2 == x || (p.lo <= x2 && x2 < p.hi))
                {
                    let (got, want) = (p.values(x2), want(x2));
                    for k in 0..N {
                        assert_eq!(
                            got[k].to_bits(),
                            want[k].to_bits(),
                            "x {x}, x2 {x2}, hint {hint}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn pieces_give_the_tables_bits_over_their_range() {
        let pts: Vec<f64> = (0..30).map(|i| i as f64 * 5.0 + (i as f64).sin()).collect();
        let ys: Vec<f64> = (0..30)
            .map(|i| (i as f64 * 0.7).cos() * 3.0 + 0.1)
            .collect();
        let t = Table1::new("x", pts.clone(), ys).unwrap();
        let xs = grid(-5.0, 155.0, 300, &pts);
        check(&xs, |h, x| t.piece_from(h, x).0, |x| [t.eval(x)]);

        let (cx, cy): (Vec<f64>, Vec<f64>) = (
            (0..8).map(f64::from).collect(),
            (0..6).map(|j| 100.0 * j as f64).collect(),
        );
        let z: Vec<f64> = (0..48).map(|k| (k as f64 * 0.37).sin()).collect();
        let m = Table2::new("i", cx, "rpm", cy, z).unwrap();
        let (xs, ys) = (grid(-1.0, 8.0, 40, &[]), grid(-50.0, 560.0, 40, &[]));
        for &x in &xs {
            for &y in &ys {
                for hint in [(0, 0), (3, 2), (9, 9)] {
                    let p = m.piece_near(hint, x, y).0;
                    let mut c = Cached2::<f64>::empty();
                    c.set_lane(0, &p);
                    assert_eq!(
                        c.value(x, y).to_bits(),
                        m.eval(x, y).to_bits(),
                        "({x}, {y})"
                    );
                    for (&x2, &y2) in xs.iter().zip(&ys) {
                        if p.x.lo <= x2 && x2 < p.x.hi && p.y.lo <= y2 && y2 < p.y.hi {
                            assert_eq!(c.value(x2, y2).to_bits(), m.eval(x2, y2).to_bits());
                        }
                    }
                }
            }
        }

        let nodes: Vec<f64> = (0..40)
            .map(|i| i as f64 * 5.0 + 0.3 * (i as f64).sin())
            .collect();
        let elevation: Vec<f64> = (0..40).map(|i| (i as f64 * 0.3).sin() * 2.0).collect();
        let curvature: Vec<f64> = (0..40).map(|i| 0.02 * (i as f64 * 0.4).cos()).collect();
        let track = Track::closed_loop(nodes.clone(), elevation, 201.0)
            .unwrap()
            .with_corner_envelope(&curvature, 3.0, 0.5)
            .unwrap();
        let xs = grid(-10.0, 215.0, 400, &nodes);
        let point = |x: f64| {
            let p = track.at(x);
            [p.elevation_m, p.sin_grade, p.cos_grade, p.speed_limit_mps]
        };
        check(&xs, |h, x| track.piece_from(h, x).0, point);
        let flat = Track::flat(100.0);
        let point = |x: f64| {
            let p = flat.at(x);
            [p.elevation_m, p.sin_grade, p.cos_grade, p.speed_limit_mps]
        };
        check(
            &grid(-5.0, 105.0, 50, &[]),
            |h, x| flat.piece_from(h, x).0,
            point,
        );
    }

    #[test]
    fn a_constant_piece_gives_its_value_to_the_bit() {
        for y in [0.0, -0.0, 1.5, -3.25e-300, f64::INFINITY, f64::NEG_INFINITY] {
            let p = Piece::everywhere([y]);
            for x in [
                -1e300,
                -1.0,
                -0.0,
                0.0,
                0.5,
                7.0,
                1e300,
                f64::INFINITY,
                f64::NAN,
            ] {
                assert_eq!(p.values(x)[0].to_bits(), y.to_bits(), "y = {y}, x = {x}");
            }
        }
    }

    #[test]
    fn lanes_refill_only_where_they_miss() {
        let piece = |i: usize| Piece {
            lo: i as f64,
            hi: i as f64 + 1.0,
            start: i as f64,
            inv_width: 1.0,
            y0: [10.0 * i as f64],
            rise: [10.0],
        };
        let mut c = Cached::<Lanes<4>, 1>::empty();
        let mut refills = 0;
        let mut at = |c: &mut Cached<Lanes<4>, 1>, x: [f64; 4]| {
            c.lookup(Lanes(x), |_, x| {
                refills += 1;
                piece(x.floor() as usize)
            })[0]
                .0
        };
        assert_eq!(at(&mut c, [0.5, 1.5, 2.5, 3.5]), [5.0, 15.0, 25.0, 35.0]);
        assert_eq!(at(&mut c, [0.75, 1.5, 3.25, 3.75]), [7.5, 15.0, 32.5, 37.5]);
        assert_eq!(refills, 5);
    }
}
