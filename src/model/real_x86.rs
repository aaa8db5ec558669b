//! [`Real`] on x86-64 registers: [`F64x8`] (AVX-512, a `zmm` register and a `k` mask) and
//! [`F64x4`] (AVX2, a `ymm` register and a `ymm` mask), written with `core::arch` intrinsics.
//!
//! The operations are only valid inside a region compiled with the instruction set (the batch
//! kernel's `pulp` dispatch checks the CPU and enters one); every method is inlined into it.
//! Each intrinsic is the IEEE operation of `f64` lane by lane (`vaddpd`, `vdivpd`, `vsqrtpd`, the
//! ordered comparisons), so a lane computes the scalar step's bits. `max_num` and `min_num`
//! (`f64::max`, `f64::min`) run lane by lane.

#![allow(unsafe_code, unused_unsafe)]

use std::arch::x86_64::*;
use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

use super::real::{Mask, Real};

macro_rules! simd_real {
    (
        $name:ident, $mask:ident, $w:literal, $reg:ty, $mreg:ty,
        set1: $set1:ident, add: $add:ident, sub: $sub:ident, mul: $mul:ident, div: $div:ident,
        sqrt: $sqrt:ident, abs: |$aa:ident| $abs:expr, neg: |$na:ident| $neg:expr,
        cmp: |$cp:ident, $ca:ident, $cb:ident| $cmp:expr,
        select: |$sm:ident, $sa:ident, $sb:ident| $select:expr,
        mand: |$ma:ident, $mb:ident| $mand:expr, mor: |$oa:ident, $ob:ident| $mor:expr,
        mnot: |$nm:ident| $mnot:expr, msplat: |$bs:ident| $msplat:expr,
        mbits: |$bm:ident| $mbits:expr,
        set: |$ta:ident, $ti:ident, $tx:ident| $set:expr
    ) => {
        /// W f64 lanes in one register.
        #[derive(Debug, Clone, Copy)]
        pub struct $name(pub $reg);

        /// One truth value per lane of the register.
        #[derive(Debug, Clone, Copy)]
        pub struct $mask(pub $mreg);

        impl $name {
            #[inline(always)]
            fn array(self) -> [f64; $w] {
                // SAFETY: the register is $w f64 side by side.
                unsafe { std::mem::transmute::<$reg, [f64; $w]>(self.0) }
            }
            #[inline(always)]
            fn of_array(a: [f64; $w]) -> Self {
                // SAFETY: as above.
                Self(unsafe { std::mem::transmute::<[f64; $w], $reg>(a) })
            }
        }

        macro_rules! op {
            ($tr:ident, $f:ident, $intr:ident) => {
                impl $tr for $name {
                    type Output = Self;
                    #[inline(always)]
                    fn $f(self, o: Self) -> Self {
                        // SAFETY: called inside the kernel's region of this instruction set.
                        Self(unsafe { $intr(self.0, o.0) })
                    }
                }
                impl $tr<f64> for $name {
                    type Output = Self;
                    #[inline(always)]
                    fn $f(self, o: f64) -> Self {
                        // SAFETY: as above.
                        Self(unsafe { $intr(self.0, $set1(o)) })
                    }
                }
            };
        }
        op!(Add, add, $add);
        op!(Sub, sub, $sub);
        op!(Mul, mul, $mul);
        op!(Div, div, $div);

        impl Neg for $name {
            type Output = Self;
            #[inline(always)]
            fn neg(self) -> Self {
                let $na = self.0;
                // SAFETY: called inside the kernel's region of this instruction set.
                Self(unsafe { $neg })
            }
        }

        impl BitAnd for $mask {
            type Output = Self;
            #[inline(always)]
            fn bitand(self, o: Self) -> Self {
                let ($ma, $mb) = (self.0, o.0);
                // SAFETY: as above.
                Self(unsafe { $mand })
            }
        }
        impl BitOr for $mask {
            type Output = Self;
            #[inline(always)]
            fn bitor(self, o: Self) -> Self {
                let ($oa, $ob) = (self.0, o.0);
                // SAFETY: as above.
                Self(unsafe { $mor })
            }
        }
        impl Not for $mask {
            type Output = Self;
            #[inline(always)]
            fn not(self) -> Self {
                let $nm = self.0;
                // SAFETY: as above.
                Self(unsafe { $mnot })
            }
        }
        impl Mask for $mask {
            #[inline(always)]
            fn splat(b: bool) -> Self {
                let $bs = b;
                // SAFETY: as above.
                Self(unsafe { $msplat })
            }
            #[inline(always)]
            fn any(self) -> bool {
                let $bm = self.0;
                // SAFETY: as above.
                unsafe { $mbits != 0 }
            }
            #[inline(always)]
            fn lane(self, i: usize) -> bool {
                let $bm = self.0;
                // SAFETY: as above.
                (unsafe { $mbits } >> i) & 1 == 1
            }
            #[inline(always)]
            fn bits(self) -> u32 {
                let $bm = self.0;
                // SAFETY: as above.
                unsafe { $mbits }
            }
        }

        impl Real for $name {
            type Mask = $mask;
            type Of<T: Copy> = [T; $w];
            const LANES: usize = $w;

            #[inline(always)]
            fn splat(x: f64) -> Self {
                // SAFETY: as above.
                Self(unsafe { $set1(x) })
            }
            #[inline(always)]
            fn lane(self, i: usize) -> f64 {
                self.array()[i]
            }
            #[inline(always)]
            fn set_lane(&mut self, i: usize, x: f64) {
                // A blend in the register: writing the lane through memory would stall the next
                // load of the whole register (a failed store forwarding).
                let ($ta, $ti, $tx) = (self.0, i, x);
                // SAFETY: as above.
                self.0 = unsafe { $set };
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                // SAFETY: as above.
                Self(unsafe { $sqrt(self.0) })
            }
            #[inline(always)]
            fn abs(self) -> Self {
                let $aa = self.0;
                // SAFETY: as above.
                Self(unsafe { $abs })
            }
            #[inline(always)]
            fn lt(self, o: Self) -> $mask {
                const $cp: i32 = _CMP_LT_OQ;
                let ($ca, $cb) = (self.0, o.0);
                // SAFETY: as above.
                $mask(unsafe { $cmp })
            }
            #[inline(always)]
            fn le(self, o: Self) -> $mask {
                const $cp: i32 = _CMP_LE_OQ;
                let ($ca, $cb) = (self.0, o.0);
                // SAFETY: as above.
                $mask(unsafe { $cmp })
            }
            #[inline(always)]
            fn eq(self, o: Self) -> $mask {
                const $cp: i32 = _CMP_EQ_OQ;
                let ($ca, $cb) = (self.0, o.0);
                // SAFETY: as above.
                $mask(unsafe { $cmp })
            }
            #[inline(always)]
            fn select(m: $mask, a: Self, b: Self) -> Self {
                let ($sm, $sa, $sb) = (m.0, a.0, b.0);
                // SAFETY: as above.
                Self(unsafe { $select })
            }
            #[inline(always)]
            fn max_num(self, o: Self) -> Self {
                let (a, b) = (self.array(), o.array());
                Self::of_array(std::array::from_fn(|i| a[i].max(b[i])))
            }
            #[inline(always)]
            fn min_num(self, o: Self) -> Self {
                let (a, b) = (self.array(), o.array());
                Self::of_array(std::array::from_fn(|i| a[i].min(b[i])))
            }
            #[inline(always)]
            fn mask_from(mut f: impl FnMut(usize) -> bool) -> $mask {
                let mut bits = [false; $w];
                for (i, b) in bits.iter_mut().enumerate() {
                    *b = f(i);
                }
                let ones = Self::of_array(std::array::from_fn(|i| if bits[i] { 1.0 } else { 0.0 }));
                ones.eq(Self::splat(1.0))
            }
            #[inline(always)]
            fn from_fn(mut f: impl FnMut(usize) -> f64) -> Self {
                let mut a = [0.0; $w];
                for (i, x) in a.iter_mut().enumerate() {
                    *x = f(i);
                }
                Self::of_array(a)
            }
            #[inline(always)]
            fn to_of(self) -> [f64; $w] {
                self.array()
            }
            #[inline(always)]
            fn from_of(a: &[f64; $w]) -> Self {
                Self::of_array(*a)
            }
            #[inline(always)]
            fn of<T: Copy>(a: &[T; $w], i: usize) -> T {
                a[i]
            }
            #[inline(always)]
            fn of_mut<T: Copy>(a: &mut [T; $w], i: usize) -> &mut T {
                &mut a[i]
            }
            #[inline(always)]
            fn splat_of<T: Copy>(t: T) -> [T; $w] {
                [t; $w]
            }
        }
    };
}

// The expressions below are intrinsics of the region's instruction set, only ever run inside
// that region (see the module's documentation).
simd_real!(
    F64x8, M8, 8, __m512d, __mmask8,
    set1: _mm512_set1_pd, add: _mm512_add_pd, sub: _mm512_sub_pd, mul: _mm512_mul_pd,
    div: _mm512_div_pd, sqrt: _mm512_sqrt_pd,
    abs: |a| _mm512_abs_pd(a),
    neg: |a| _mm512_castsi512_pd(_mm512_xor_si512(
        _mm512_castpd_si512(a),
        _mm512_set1_epi64(i64::MIN)
    )),
    cmp: |P, a, b| _mm512_cmp_pd_mask::<P>(a, b),
    select: |m, a, b| _mm512_mask_blend_pd(m, b, a),
    mand: |a, b| a & b, mor: |a, b| a | b, mnot: |a| !a,
    msplat: |b| if b { 0xff } else { 0 },
    mbits: |m| m as u32,
    set: |a, i, x| _mm512_mask_blend_pd(1 << i, a, _mm512_set1_pd(x))
);

simd_real!(
    F64x4, M4, 4, __m256d, __m256d,
    set1: _mm256_set1_pd, add: _mm256_add_pd, sub: _mm256_sub_pd, mul: _mm256_mul_pd,
    div: _mm256_div_pd, sqrt: _mm256_sqrt_pd,
    abs: |a| _mm256_andnot_pd(_mm256_set1_pd(-0.0), a),
    neg: |a| _mm256_xor_pd(a, _mm256_set1_pd(-0.0)),
    cmp: |P, a, b| _mm256_cmp_pd::<P>(a, b),
    select: |m, a, b| _mm256_blendv_pd(b, a, m),
    mand: |a, b| _mm256_and_pd(a, b),
    mor: |a, b| _mm256_or_pd(a, b),
    mnot: |a| _mm256_xor_pd(a, _mm256_castsi256_pd(_mm256_set1_epi64x(-1))),
    msplat: |b| _mm256_castsi256_pd(_mm256_set1_epi64x(if b { -1 } else { 0 })),
    mbits: |m| _mm256_movemask_pd(m) as u32,
    set: |a, i, x| _mm256_blendv_pd(
        a,
        _mm256_set1_pd(x),
        _mm256_castsi256_pd(_mm256_cmpeq_epi64(
            _mm256_set1_epi64x(i as i64),
            _mm256_setr_epi64x(0, 1, 2, 3)
        ))
    )
);

/// Two registers of 8 lanes stepped side by side (16 lanes; AVX-512). The step is one long
/// chain of dependent operations (its divisions and square roots have long latencies), and one
/// step of a register waits for the one before; two independent registers give the CPU a second
/// chain to run while the first waits. Each operation is its half's, so each lane computes the
/// scalar step's bits.
#[derive(Debug, Clone, Copy)]
pub struct F64x8x2(pub F64x8, pub F64x8);

/// One truth value per lane of an [`F64x8x2`].
#[derive(Debug, Clone, Copy)]
pub struct M8x2(pub M8, pub M8);

const HALF: usize = 8;

macro_rules! pair_op {
    ($tr:ident, $f:ident) => {
        impl $tr for F64x8x2 {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                Self(self.0.$f(o.0), self.1.$f(o.1))
            }
        }
        impl $tr<f64> for F64x8x2 {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: f64) -> Self {
                Self(self.0.$f(o), self.1.$f(o))
            }
        }
    };
}
pair_op!(Add, add);
pair_op!(Sub, sub);
pair_op!(Mul, mul);
pair_op!(Div, div);

impl Neg for F64x8x2 {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Self(-self.0, -self.1)
    }
}

impl BitAnd for M8x2 {
    type Output = Self;
    #[inline(always)]
    fn bitand(self, o: Self) -> Self {
        Self(self.0 & o.0, self.1 & o.1)
    }
}
impl BitOr for M8x2 {
    type Output = Self;
    #[inline(always)]
    fn bitor(self, o: Self) -> Self {
        Self(self.0 | o.0, self.1 | o.1)
    }
}
impl Not for M8x2 {
    type Output = Self;
    #[inline(always)]
    fn not(self) -> Self {
        Self(!self.0, !self.1)
    }
}
impl Mask for M8x2 {
    #[inline(always)]
    fn splat(b: bool) -> Self {
        Self(M8::splat(b), M8::splat(b))
    }
    #[inline(always)]
    fn any(self) -> bool {
        self.bits() != 0
    }
    #[inline(always)]
    fn lane(self, i: usize) -> bool {
        (self.bits() >> i) & 1 == 1
    }
    #[inline(always)]
    fn bits(self) -> u32 {
        self.0.bits() | self.1.bits() << HALF
    }
}

impl Real for F64x8x2 {
    type Mask = M8x2;
    type Of<T: Copy> = [T; 2 * HALF];
    const LANES: usize = 2 * HALF;

    #[inline(always)]
    fn splat(x: f64) -> Self {
        Self(F64x8::splat(x), F64x8::splat(x))
    }
    #[inline(always)]
    fn lane(self, i: usize) -> f64 {
        if i < HALF {
            self.0.lane(i)
        } else {
            self.1.lane(i - HALF)
        }
    }
    #[inline(always)]
    fn set_lane(&mut self, i: usize, x: f64) {
        if i < HALF {
            self.0.set_lane(i, x)
        } else {
            self.1.set_lane(i - HALF, x)
        }
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        Self(self.0.sqrt(), self.1.sqrt())
    }
    #[inline(always)]
    fn abs(self) -> Self {
        Self(self.0.abs(), self.1.abs())
    }
    #[inline(always)]
    fn lt(self, o: Self) -> M8x2 {
        M8x2(self.0.lt(o.0), self.1.lt(o.1))
    }
    #[inline(always)]
    fn le(self, o: Self) -> M8x2 {
        M8x2(self.0.le(o.0), self.1.le(o.1))
    }
    #[inline(always)]
    fn eq(self, o: Self) -> M8x2 {
        M8x2(self.0.eq(o.0), self.1.eq(o.1))
    }
    #[inline(always)]
    fn select(m: M8x2, a: Self, b: Self) -> Self {
        Self(F64x8::select(m.0, a.0, b.0), F64x8::select(m.1, a.1, b.1))
    }
    #[inline(always)]
    fn max_num(self, o: Self) -> Self {
        Self(self.0.max_num(o.0), self.1.max_num(o.1))
    }
    #[inline(always)]
    fn min_num(self, o: Self) -> Self {
        Self(self.0.min_num(o.0), self.1.min_num(o.1))
    }
    #[inline(always)]
    fn mask_from(mut f: impl FnMut(usize) -> bool) -> M8x2 {
        let bits: [bool; 2 * HALF] = std::array::from_fn(&mut f);
        M8x2(
            F64x8::mask_from(|i| bits[i]),
            F64x8::mask_from(|i| bits[i + HALF]),
        )
    }
    #[inline(always)]
    fn from_fn(f: impl FnMut(usize) -> f64) -> Self {
        Self::from_of(&std::array::from_fn(f))
    }
    #[inline(always)]
    fn to_of(self) -> [f64; 2 * HALF] {
        let (a, b) = (self.0.to_of(), self.1.to_of());
        std::array::from_fn(|i| if i < HALF { a[i] } else { b[i - HALF] })
    }
    #[inline(always)]
    fn from_of(a: &[f64; 2 * HALF]) -> Self {
        Self(
            F64x8::from_of(&std::array::from_fn(|i| a[i])),
            F64x8::from_of(&std::array::from_fn(|i| a[i + HALF])),
        )
    }
    #[inline(always)]
    fn of<T: Copy>(a: &[T; 2 * HALF], i: usize) -> T {
        a[i]
    }
    #[inline(always)]
    fn of_mut<T: Copy>(a: &mut [T; 2 * HALF], i: usize) -> &mut T {
        &mut a[i]
    }
    #[inline(always)]
    fn splat_of<T: Copy>(t: T) -> [T; 2 * HALF] {
        [t; 2 * HALF]
    }
}
