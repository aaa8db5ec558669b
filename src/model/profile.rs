//! Quantities that vary along the lap: a target speed, a current cap.

use super::lookup::Piece;
use super::table::{Table1, TableError};

/// A value by distance along the lap: a constant, or piecewise linear between knots (clamped
/// outside them).
#[derive(Debug, Clone, PartialEq)]
pub enum Profile {
    /// The same value everywhere.
    Constant(f64),
    /// Piecewise linear in distance, m.
    Table(Table1),
}

impl Profile {
    /// Piecewise-linear profile through `(distance_m[i], value[i])`.
    pub fn from_knots(distance_m: Vec<f64>, value: Vec<f64>) -> Result<Self, TableError> {
        Ok(Self::Table(Table1::new("distance_m", distance_m, value)?))
    }

    /// Value at `distance_m`.
    #[inline]
    pub fn at(&self, distance_m: f64) -> f64 {
        match self {
            Profile::Constant(v) => *v,
            Profile::Table(t) => t.eval(distance_m),
        }
    }

    /// Value at `distance_m`, searching the knots forward from segment `hint` (the segment of
    /// the previous query: O(1) along a lap). Returns the value and the segment found, the next
    /// hint. The value equals `at(distance_m)` bit for bit whatever the hint
    /// ([`crate::model::table::Axis::locate_from`]).
    #[inline(always)]
    pub fn at_from(&self, hint: usize, distance_m: f64) -> (f64, usize) {
        match self {
            Profile::Constant(v) => (*v, hint),
            Profile::Table(t) => t.eval_from(hint, distance_m),
        }
    }

    /// [`Profile::at_from`] as the [`Piece`] of the segment found (a constant: every distance),
    /// for a lane's cache ([`crate::model::lookup::Cached`]); returns it and the segment.
    #[inline(always)]
    pub fn piece_from(&self, hint: usize, distance_m: f64) -> (Piece<1>, usize) {
        match self {
            Profile::Constant(v) => (Piece::everywhere([*v]), hint),
            Profile::Table(t) => t.piece_from(hint, distance_m),
        }
    }

    /// Largest value.
    pub fn max(&self) -> f64 {
        match self {
            Profile::Constant(v) => *v,
            Profile::Table(t) => t.values().iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}
