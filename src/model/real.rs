//! The number type the step's physics is written over: `f64` for the scalar reference, and
//! [`Lanes`] (W cars side by side, one per SIMD lane) for the batch kernel.
//!
//! Every operation is the IEEE operation of `f64` applied lane by lane, in the same order, so a
//! lane of a [`Lanes`] computes the very bits the scalar path computes (there is no fused
//! multiply–add: Rust never contracts `a * b + c` by itself). Branches on a lane's values become
//! masks and [`Real::select`]: both sides are computed and each lane keeps its own.
//! [`Real::max`] and [`Real::min`] are the kernel's plain comparisons (`a > b ? a : b`, one
//! `maxpd`), [`Real::max_num`] and [`Real::min_num`] are `f64::max` and `f64::min`.

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

/// A lane mask: one truth value per lane.
pub trait Mask:
    Copy + std::fmt::Debug + BitAnd<Output = Self> + BitOr<Output = Self> + Not<Output = Self>
{
    /// The same truth value in every lane.
    fn splat(b: bool) -> Self;
    /// True if any lane is true.
    fn any(self) -> bool;
    /// Lane `i`.
    fn lane(self, i: usize) -> bool;
    /// One bit per lane, lane `i` at bit `i`.
    fn bits(self) -> u32;
}

/// The lanes of `m` that are true, in order.
#[inline(always)]
pub fn true_lanes<M: Mask>(m: M) -> impl Iterator<Item = usize> {
    let mut bits = m.bits();
    std::iter::from_fn(move || {
        (bits != 0).then(|| {
            let i = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            i
        })
    })
}

/// A number of the step kernel: one car's value (`f64`) or W cars' values side by side.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
{
    /// One truth value per lane.
    type Mask: Mask;
    /// A value of another type per lane (an index, a count, a borrowed strategy).
    type Of<T: Copy>: Copy;
    /// Number of lanes.
    const LANES: usize;

    /// The same value in every lane.
    fn splat(x: f64) -> Self;
    /// Lane `i`.
    fn lane(self, i: usize) -> f64;
    /// Sets lane `i`.
    fn set_lane(&mut self, i: usize, x: f64);
    /// Square root, correctly rounded.
    fn sqrt(self) -> Self;
    /// Absolute value.
    fn abs(self) -> Self;
    /// `self < o` per lane.
    fn lt(self, o: Self) -> Self::Mask;
    /// `self <= o` per lane.
    fn le(self, o: Self) -> Self::Mask;
    /// `self == o` per lane.
    fn eq(self, o: Self) -> Self::Mask;
    /// `m ? a : b` per lane.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
    /// `f64::max` per lane (NaN-ignoring).
    fn max_num(self, o: Self) -> Self;
    /// `f64::min` per lane (NaN-ignoring).
    fn min_num(self, o: Self) -> Self;
    /// A mask from one truth value per lane.
    fn mask_from(f: impl FnMut(usize) -> bool) -> Self::Mask;
    /// A value from one `f64` per lane.
    fn from_fn(f: impl FnMut(usize) -> f64) -> Self;
    /// The lanes as a per-lane value (an array; one store).
    fn to_of(self) -> Self::Of<f64>;
    /// A value from its lanes (one load).
    fn from_of(a: &Self::Of<f64>) -> Self;
    /// Lane `i` of a per-lane value.
    fn of<T: Copy>(a: &Self::Of<T>, i: usize) -> T;
    /// Lane `i` of a per-lane value, to change.
    fn of_mut<T: Copy>(a: &mut Self::Of<T>, i: usize) -> &mut T;
    /// The same value in every lane.
    fn splat_of<T: Copy>(t: T) -> Self::Of<T>;

    /// `self > o` per lane.
    #[inline(always)]
    fn gt(self, o: Self) -> Self::Mask {
        o.lt(self)
    }
    /// `self >= o` per lane.
    #[inline(always)]
    fn ge(self, o: Self) -> Self::Mask {
        o.le(self)
    }
    /// The larger of the two per lane (`a > b ? a : b`; operands must not be NaN).
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        Self::select(self.gt(o), self, o)
    }
    /// The smaller of the two per lane (`a < b ? a : b`; operands must not be NaN).
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        Self::select(self.lt(o), self, o)
    }
    /// Finite per lane (neither infinite nor NaN).
    #[inline(always)]
    fn is_finite(self) -> Self::Mask {
        self.abs().lt(Self::splat(f64::INFINITY))
    }
}

impl Mask for bool {
    #[inline(always)]
    fn splat(b: bool) -> Self {
        b
    }
    #[inline(always)]
    fn any(self) -> bool {
        self
    }
    #[inline(always)]
    fn lane(self, _: usize) -> bool {
        self
    }
    #[inline(always)]
    fn bits(self) -> u32 {
        self as u32
    }
}

impl Real for f64 {
    type Mask = bool;
    type Of<T: Copy> = T;
    const LANES: usize = 1;

    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn lane(self, _: usize) -> f64 {
        self
    }
    #[inline(always)]
    fn set_lane(&mut self, _: usize, x: f64) {
        *self = x;
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn lt(self, o: Self) -> bool {
        self < o
    }
    #[inline(always)]
    fn le(self, o: Self) -> bool {
        self <= o
    }
    #[inline(always)]
    fn eq(self, o: Self) -> bool {
        self == o
    }
    #[inline(always)]
    fn select(m: bool, a: Self, b: Self) -> Self {
        if m { a } else { b }
    }
    #[inline(always)]
    fn max_num(self, o: Self) -> Self {
        f64::max(self, o)
    }
    #[inline(always)]
    fn min_num(self, o: Self) -> Self {
        f64::min(self, o)
    }
    #[inline(always)]
    fn mask_from(mut f: impl FnMut(usize) -> bool) -> bool {
        f(0)
    }
    #[inline(always)]
    fn from_fn(mut f: impl FnMut(usize) -> f64) -> Self {
        f(0)
    }
    #[inline(always)]
    fn to_of(self) -> f64 {
        self
    }
    #[inline(always)]
    fn from_of(a: &f64) -> Self {
        *a
    }
    #[inline(always)]
    fn of<T: Copy>(a: &T, _: usize) -> T {
        *a
    }
    #[inline(always)]
    fn of_mut<T: Copy>(a: &mut T, _: usize) -> &mut T {
        a
    }
    #[inline(always)]
    fn splat_of<T: Copy>(t: T) -> T {
        t
    }
}

/// W cars' values side by side: one SIMD register of f64 (W = 4 for AVX2, 8 for AVX-512).
/// The operations are written lane by lane and compiled, inside the batch kernel's
/// `target_feature` region, to one vector instruction each.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C, align(64))]
pub struct Lanes<const W: usize>(pub [f64; W]);

/// One truth value per lane of a [`Lanes`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LaneMask<const W: usize>(pub [bool; W]);

macro_rules! lanewise {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const W: usize> std::ops::$tr for Lanes<W> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                Self(std::array::from_fn(|i| self.0[i] $op o.0[i]))
            }
        }
        impl<const W: usize> std::ops::$tr<f64> for Lanes<W> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: f64) -> Self {
                Self(std::array::from_fn(|i| self.0[i] $op o))
            }
        }
    };
}
lanewise!(Add, add, +);
lanewise!(Sub, sub, -);
lanewise!(Mul, mul, *);
lanewise!(Div, div, /);

impl<const W: usize> Neg for Lanes<W> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Self(std::array::from_fn(|i| -self.0[i]))
    }
}

macro_rules! maskwise {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const W: usize> $tr for LaneMask<W> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                Self(std::array::from_fn(|i| self.0[i] $op o.0[i]))
            }
        }
    };
}
maskwise!(BitAnd, bitand, &);
maskwise!(BitOr, bitor, |);

impl<const W: usize> Not for LaneMask<W> {
    type Output = Self;
    #[inline(always)]
    fn not(self) -> Self {
        Self(std::array::from_fn(|i| !self.0[i]))
    }
}

impl<const W: usize> Mask for LaneMask<W> {
    #[inline(always)]
    fn splat(b: bool) -> Self {
        Self([b; W])
    }
    #[inline(always)]
    fn any(self) -> bool {
        self.0.iter().fold(false, |a, &b| a | b)
    }
    #[inline(always)]
    fn lane(self, i: usize) -> bool {
        self.0[i]
    }
    #[inline(always)]
    fn bits(self) -> u32 {
        (0..W).fold(0, |a, i| a | (self.0[i] as u32) << i)
    }
}

impl<const W: usize> Real for Lanes<W> {
    type Mask = LaneMask<W>;
    type Of<T: Copy> = [T; W];
    const LANES: usize = W;

    #[inline(always)]
    fn splat(x: f64) -> Self {
        Self([x; W])
    }
    #[inline(always)]
    fn lane(self, i: usize) -> f64 {
        self.0[i]
    }
    #[inline(always)]
    fn set_lane(&mut self, i: usize, x: f64) {
        self.0[i] = x;
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        Self(std::array::from_fn(|i| self.0[i].sqrt()))
    }
    #[inline(always)]
    fn abs(self) -> Self {
        Self(std::array::from_fn(|i| self.0[i].abs()))
    }
    #[inline(always)]
    fn lt(self, o: Self) -> LaneMask<W> {
        LaneMask(std::array::from_fn(|i| self.0[i] < o.0[i]))
    }
    #[inline(always)]
    fn le(self, o: Self) -> LaneMask<W> {
        LaneMask(std::array::from_fn(|i| self.0[i] <= o.0[i]))
    }
    #[inline(always)]
    fn eq(self, o: Self) -> LaneMask<W> {
        LaneMask(std::array::from_fn(|i| self.0[i] == o.0[i]))
    }
    #[inline(always)]
    fn select(m: LaneMask<W>, a: Self, b: Self) -> Self {
        Self(std::array::from_fn(
            |i| if m.0[i] { a.0[i] } else { b.0[i] },
        ))
    }
    #[inline(always)]
    fn max_num(self, o: Self) -> Self {
        Self(std::array::from_fn(|i| self.0[i].max(o.0[i])))
    }
    #[inline(always)]
    fn min_num(self, o: Self) -> Self {
        Self(std::array::from_fn(|i| self.0[i].min(o.0[i])))
    }
    #[inline(always)]
    fn mask_from(f: impl FnMut(usize) -> bool) -> LaneMask<W> {
        LaneMask(std::array::from_fn(f))
    }
    #[inline(always)]
    fn from_fn(f: impl FnMut(usize) -> f64) -> Self {
        Self(std::array::from_fn(f))
    }
    #[inline(always)]
    fn to_of(self) -> [f64; W] {
        self.0
    }
    #[inline(always)]
    fn from_of(a: &[f64; W]) -> Self {
        Self(*a)
    }
    #[inline(always)]
    fn of<T: Copy>(a: &[T; W], i: usize) -> T {
        a[i]
    }
    #[inline(always)]
    fn of_mut<T: Copy>(a: &mut [T; W], i: usize) -> &mut T {
        &mut a[i]
    }
    #[inline(always)]
    fn splat_of<T: Copy>(t: T) -> [T; W] {
        [t; W]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_compute_the_scalar_bits() {
        let xs = [0.1, -2.5, 3.0e-300, 7.0, f64::INFINITY, -0.0, 1e17, 0.3];
        let ys = [0.7, 1.5, -1.0, 7.0, 2.0, 0.0, 3.0, f64::NAN];
        let (a, b) = (Lanes(xs), Lanes(ys));
        type Op = fn(f64, f64) -> f64;
        let ops: [(Lanes<8>, Op); 6] = [
            (a + b, |x, y| x + y),
            (a - b, |x, y| x - y),
            (a * b, |x, y| x * y),
            (a / b, |x, y| x / y),
            (a.abs().sqrt(), |x, _| x.abs().sqrt()),
            (a.max_num(b), f64::max),
        ];
        for (got, f) in ops {
            for i in 0..8 {
                let want = f(std::hint::black_box(xs[i]), std::hint::black_box(ys[i]));
                // A NaN's sign may differ between a constant folded at compile time and the
                // hardware's default NaN; the kernel lets no NaN out (NumericalFailure).
                if want.is_nan() {
                    assert!(got.0[i].is_nan(), "lane {i}");
                } else if want == 0.0 && xs[i] == 0.0 && ys[i] == 0.0 {
                    // `f64::max(-0.0, 0.0)` may be either zero (its lowering decides; the
                    // kernel's two `max_num`s never see a ±0 tie, docs/simd.md).
                    assert_eq!(got.0[i], 0.0, "lane {i}");
                } else {
                    assert_eq!(got.0[i].to_bits(), want.to_bits(), "lane {i}");
                }
            }
        }
        let m = a.lt(b);
        for i in 0..8 {
            assert_eq!(m.0[i], xs[i] < ys[i]);
            let want = if xs[i] > ys[i] { xs[i] } else { ys[i] };
            assert_eq!(a.max(b).0[i].to_bits(), want.to_bits());
        }
        assert!(m.any() && !LaneMask::<8>::splat(false).any());
    }
}
