//! Arithmetic on one value (`f64`) or on `L` values side by side (`Lanes<L>`), so that a
//! formula is written once and runs either for one rig or for `L` rigs in lockstep.
//!
//! `Lanes<L>` is a structure-of-arrays value: each operation is a short loop over the lanes
//! that the compiler turns into one SIMD instruction (four lanes of `f64` in one AVX
//! register), so the square roots and divisions of four rigs cost about as much as one.
//! Every operation is `f64`'s own IEEE-754 operation applied lane by lane: no fused
//! multiply-add, no reassociation. A lane's result is therefore bit-identical to the scalar
//! computation, which the determinism tests rely on.

use nalgebra::{ClosedAddAssign, ClosedDivAssign, ClosedMulAssign, ClosedSubAssign, Scalar};
use std::ops::{
    Add, AddAssign, BitAnd, BitOr, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign,
};

/// A real number, or several of them in lanes, with the operations the physics needs. It is
/// a nalgebra `Scalar` with closed arithmetic, so the integrator's `SVector` state can hold
/// either.
pub trait Real:
    Copy
    + Scalar
    + ClosedAddAssign
    + ClosedSubAssign
    + ClosedMulAssign
    + ClosedDivAssign
    + Neg<Output = Self>
{
    /// Result of a comparison: `bool` for one value, one `bool` per lane for `Lanes`.
    type Mask: Copy + BitAnd<Output = Self::Mask> + BitOr<Output = Self::Mask>;
    /// The same value in every lane.
    fn splat(value: f64) -> Self;
    fn sqrt(self) -> Self;
    /// `f64::max` per lane (a NaN operand yields the other one).
    fn max(self, other: Self) -> Self;
    /// `f64::min` per lane (a NaN operand yields the other one).
    fn min(self, other: Self) -> Self;
    /// `f64::clamp` per lane, for `low <= high` (NaN stays NaN).
    fn clamp(self, low: Self, high: Self) -> Self;
    fn greater(self, other: Self) -> Self::Mask;
    fn less(self, other: Self) -> Self::Mask;
    fn greater_equal(self, other: Self) -> Self::Mask;
    fn less_equal(self, other: Self) -> Self::Mask;
    /// Per lane: `if_true` where `mask` holds, else `if_false`.
    fn select(mask: Self::Mask, if_true: Self, if_false: Self) -> Self;
    /// `select` of two computed sides, where one value (or one lane) computes only the side
    /// it needs (the same result, bit for bit, either way).
    fn select_lazy(
        mask: Self::Mask,
        if_true: impl FnOnce() -> Self,
        if_false: impl FnOnce() -> Self,
    ) -> Self;
}

impl Real for f64 {
    type Mask = bool;
    #[inline(always)]
    fn splat(value: f64) -> Self {
        value
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        f64::max(self, other)
    }
    #[inline(always)]
    fn min(self, other: Self) -> Self {
        f64::min(self, other)
    }
    #[inline(always)]
    fn clamp(self, low: Self, high: Self) -> Self {
        // f64::clamp without its `low <= high` assertion, which callers guarantee.
        let mut value = self;
        if value < low {
            value = low;
        }
        if value > high {
            value = high;
        }
        value
    }
    #[inline(always)]
    fn greater(self, other: Self) -> bool {
        self > other
    }
    #[inline(always)]
    fn less(self, other: Self) -> bool {
        self < other
    }
    #[inline(always)]
    fn greater_equal(self, other: Self) -> bool {
        self >= other
    }
    #[inline(always)]
    fn less_equal(self, other: Self) -> bool {
        self <= other
    }
    #[inline(always)]
    fn select(mask: bool, if_true: Self, if_false: Self) -> Self {
        if mask {
            if_true
        } else {
            if_false
        }
    }
    #[inline(always)]
    fn select_lazy(
        mask: bool,
        if_true: impl FnOnce() -> Self,
        if_false: impl FnOnce() -> Self,
    ) -> Self {
        if mask {
            if_true()
        } else {
            if_false()
        }
    }
}

/// `L` values of `f64`, one per lane (rig).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lanes<const L: usize>(pub [f64; L]);

/// One `bool` per lane.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LaneMask<const L: usize>(pub [bool; L]);

impl<const L: usize> Lanes<L> {
    /// Lane j holds `value(j)`.
    #[inline(always)]
    pub fn from_fn(value: impl FnMut(usize) -> f64) -> Self {
        Lanes(std::array::from_fn(value))
    }
    /// Lane j holds `field(items[j])`: one quantity of `L` structs side by side.
    #[inline(always)]
    pub fn gather<T>(items: [&T; L], field: impl Fn(&T) -> f64) -> Self {
        Lanes(std::array::from_fn(|j| field(items[j])))
    }
    #[inline(always)]
    fn map(self, operation: impl Fn(f64) -> f64) -> Self {
        let mut out = self.0;
        for value in &mut out {
            *value = operation(*value);
        }
        Lanes(out)
    }
    #[inline(always)]
    fn zip(self, other: Self, operation: impl Fn(f64, f64) -> f64) -> Self {
        Lanes(zip_lanes(self.0, other.0, operation))
    }
    #[inline(always)]
    fn compare(self, other: Self, operation: impl Fn(f64, f64) -> bool) -> LaneMask<L> {
        let mut out = [false; L];
        for (j, value) in out.iter_mut().enumerate() {
            *value = operation(self.0[j], other.0[j]);
        }
        LaneMask(out)
    }
}

impl<const L: usize> LaneMask<L> {
    #[inline(always)]
    pub fn from_fn(value: impl FnMut(usize) -> bool) -> Self {
        LaneMask(std::array::from_fn(value))
    }
    /// Whether any lane holds.
    #[inline(always)]
    pub fn any(self) -> bool {
        self.0.iter().any(|&value| value)
    }
    #[inline(always)]
    fn zip(self, other: Self, operation: impl Fn(bool, bool) -> bool) -> Self {
        LaneMask(zip_lanes(self.0, other.0, operation))
    }
}

/// Lane j of the result is `operation(first[j], second[j])`.
#[inline(always)]
fn zip_lanes<T: Copy, const L: usize>(
    mut first: [T; L],
    second: [T; L],
    operation: impl Fn(T, T) -> T,
) -> [T; L] {
    for (value, other) in first.iter_mut().zip(second) {
        *value = operation(*value, other);
    }
    first
}

impl<const L: usize> Neg for Lanes<L> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|value| -value)
    }
}

/// `$name { field: Lanes::gather($items, |item| item.field), ..., other: value, ... }`: a
/// struct of lanes from `L` structs of numbers, lane j of each listed field from `$items[j]`,
/// and any `other: value` fields after the `;` as given.
macro_rules! gather_fields {
    ($name:ident from $items:ident: $($field:ident),+ $(; $($other:ident: $value:expr),+)?) => {
        $name {
            $($field: $crate::physics::lanes::Lanes::gather($items, |item| item.$field),)+
            $($($other: $value,)+)?
        }
    };
}
pub(crate) use gather_fields;

/// Lane-by-lane operators: arithmetic on `Lanes`, logic on `LaneMask`.
macro_rules! lane_operator {
    ($type:ident, $trait:ident, $method:ident, $operator:tt) => {
        impl<const L: usize> $trait for $type<L> {
            type Output = Self;
            #[inline(always)]
            fn $method(self, other: Self) -> Self {
                self.zip(other, |a, b| a $operator b)
            }
        }
    };
}
lane_operator!(Lanes, Add, add, +);
lane_operator!(Lanes, Sub, sub, -);
lane_operator!(Lanes, Mul, mul, *);
lane_operator!(Lanes, Div, div, /);
lane_operator!(LaneMask, BitAnd, bitand, &);
lane_operator!(LaneMask, BitOr, bitor, |);

/// `a op= b` as `a = a op b`: the same lane-by-lane operation (nalgebra's vector arithmetic
/// is written with the assigning forms).
macro_rules! lane_assign_operator {
    ($trait:ident, $method:ident, $operator:tt) => {
        impl<const L: usize> $trait for Lanes<L> {
            #[inline(always)]
            fn $method(&mut self, other: Self) {
                *self = *self $operator other;
            }
        }
    };
}
lane_assign_operator!(AddAssign, add_assign, +);
lane_assign_operator!(SubAssign, sub_assign, -);
lane_assign_operator!(MulAssign, mul_assign, *);
lane_assign_operator!(DivAssign, div_assign, /);

impl<const L: usize> Real for Lanes<L> {
    type Mask = LaneMask<L>;
    #[inline(always)]
    fn splat(value: f64) -> Self {
        Lanes([value; L])
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        self.zip(other, f64::max)
    }
    #[inline(always)]
    fn min(self, other: Self) -> Self {
        self.zip(other, f64::min)
    }
    #[inline(always)]
    fn clamp(self, low: Self, high: Self) -> Self {
        let mut out = self.0;
        for (j, value) in out.iter_mut().enumerate() {
            *value = Real::clamp(*value, low.0[j], high.0[j]);
        }
        Lanes(out)
    }
    #[inline(always)]
    fn greater(self, other: Self) -> LaneMask<L> {
        self.compare(other, |a, b| a > b)
    }
    #[inline(always)]
    fn less(self, other: Self) -> LaneMask<L> {
        self.compare(other, |a, b| a < b)
    }
    #[inline(always)]
    fn greater_equal(self, other: Self) -> LaneMask<L> {
        self.compare(other, |a, b| a >= b)
    }
    #[inline(always)]
    fn less_equal(self, other: Self) -> LaneMask<L> {
        self.compare(other, |a, b| a <= b)
    }
    #[inline(always)]
    fn select(mask: LaneMask<L>, if_true: Self, if_false: Self) -> Self {
        let mut out = if_false.0;
        for (j, value) in out.iter_mut().enumerate() {
            if mask.0[j] {
                *value = if_true.0[j];
            }
        }
        Lanes(out)
    }
    #[inline(always)]
    fn select_lazy(
        mask: LaneMask<L>,
        if_true: impl FnOnce() -> Self,
        if_false: impl FnOnce() -> Self,
    ) -> Self {
        // Several lanes: both sides, without branches (lanes often disagree, and a
        // mispredicted branch costs more than the vector arithmetic). One lane: a branch.
        if L > 1 {
            Self::select(mask, if_true(), if_false())
        } else if mask.0[0] {
            if_true()
        } else {
            if_false()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Awkward inputs: signed zeros, NaN, infinities, subnormals, ordinary values.
    const VALUES: [f64; 8] = [
        0.0,
        -0.0,
        f64::NAN,
        f64::INFINITY,
        -1.5,
        2.0e-310,
        3.25,
        1.0e300,
    ];

    #[test]
    #[allow(clippy::double_comparisons)] // see the comparison check below
    fn every_lane_operation_matches_the_scalar_bit_for_bit() {
        let same = |lanes: Lanes<4>, scalar: [f64; 4]| {
            for (j, expected) in scalar.iter().enumerate() {
                assert_eq!(
                    lanes.0[j].to_bits(),
                    expected.to_bits(),
                    "lane {j}: {} vs {}",
                    lanes.0[j],
                    scalar[j]
                );
            }
        };
        for a in VALUES.windows(4) {
            for b in VALUES.windows(4).rev() {
                let (x, y) = (
                    Lanes([a[0], a[1], a[2], a[3]]),
                    Lanes([b[0], b[1], b[2], b[3]]),
                );
                let each = |f: fn(f64, f64) -> f64| std::array::from_fn(|j| f(x.0[j], y.0[j]));
                same(x + y, each(|p, q| p + q));
                same(x - y, each(|p, q| p - q));
                same(x * y, each(|p, q| p * q));
                same(x / y, each(|p, q| p / q));
                same(x.max(y), each(f64::max));
                same(x.min(y), each(f64::min));
                same(x.sqrt(), each(|p, _| p.sqrt()));
                same(-x, each(|p, _| -p));
                let (low, high) = (Lanes::splat(-1.0), Lanes::splat(2.5));
                same(x.clamp(low, high), each(|p, _| p.clamp(-1.0, 2.5)));
                let mask = x.greater(y) & x.less_equal(Lanes::splat(3.25));
                same(
                    Lanes::select(mask, x, y),
                    each(|p, q| if p > q && p <= 3.25 { p } else { q }),
                );
                same(
                    Lanes::select_lazy(mask, || x, || y),
                    each(|p, q| if p > q && p <= 3.25 { p } else { q }),
                );
                assert_eq!(
                    x.greater_equal(y).0,
                    std::array::from_fn(|j| x.0[j] >= y.0[j])
                );
                // Not `!=`: with a NaN both comparisons are false, which is what is checked.
                let expected: [bool; 4] =
                    std::array::from_fn(|j| x.0[j] < y.0[j] || x.0[j] > y.0[j]);
                assert_eq!((x.less(y) | x.greater(y)).0, expected);
            }
        }
    }
}
