//! The numbers of line of sight in one place: the tolerances every algorithm compares with,
//! and the fast-math helpers of the production kernel (floor, ceil and splits without the
//! library calls or float-to-int conversions the baseline x86-64 would pay for).

use crate::engine::math::Real;

/// A crossing whose fraction between two posts is below this lies on the first post: its
/// height is that post's, not an interpolation (which would read the second post, NaN or not).
pub const ON_POST: Real = 1e-12;

/// The rounding margin of a comparison of a height with a sight line from an eye at elevation
/// `z`: differences within it are ties, which go to R3's own arithmetic.
#[inline(always)]
pub fn sight_line_margin(z: Real) -> Real {
    1e-9 * (1.0 + z.abs())
}

/// `1.5 * 2^52`: adding it to a double of magnitude below `2^51` rounds it to an integer held in
/// the low bits of the sum's mantissa.
pub(super) const ROUND: Real = 6_755_399_441_055_744.0;

/// For `x` in `[0, 2^31)`: `floor(x)` and `x - floor(x)`, by rounding `x - 0.5` to nearest (no
/// float-to-int conversion, whose saturation checks cost more than the rest of this); an
/// integer `x` can round to `x - 1` with fraction 1, which is moved back.
#[inline(always)]
pub(super) fn split(x: Real) -> (usize, Real) {
    let s = (x - 0.5) + ROUND;
    let (a, f) = (s.to_bits() as u32 as usize, x - (s - ROUND));
    if f >= 1.0 { (a + 1, 0.0) } else { (a, f) }
}

/// `x.floor()` without the library call (the baseline x86-64 has no rounding instruction):
/// `x` rounded to nearest, less one if that rounded up.
#[inline(always)]
pub(super) fn floor_fast(x: Real) -> Real {
    if x.abs() >= 2_251_799_813_685_248.0 || x.is_nan() {
        // (|x| >= 2^51, infinite or NaN; an infinity or a NaN is its own floor, without the
        // library call: an unlimited range's chords are infinite)
        return if x.is_finite() { x.floor() } else { x };
    }
    let r = (x + ROUND) - ROUND;
    if r > x { r - 1.0 } else { r }
}

/// A cell index (of a grid or a box) as a coordinate. (Through `u32`: cheaper than from
/// `usize`, and the same value, every index being below 2^31.)
#[inline(always)]
pub(super) fn coord(i: usize) -> Real {
    Real::from(i as u32)
}

/// A non-negative coordinate below 2^31 as a cell index, truncated (through `u32`, as
/// [`coord`]).
#[inline(always)]
pub(super) fn index(x: Real) -> usize {
    x as u32 as usize
}

/// `x.ceil()` without the library call.
#[inline(always)]
pub(super) fn ceil_fast(x: Real) -> Real {
    -floor_fast(-x)
}

/// `x` clamped to `[0, hi]` (`x` not NaN), as two plain comparisons.
#[inline(always)]
pub(super) fn clamp0(x: Real, hi: Real) -> Real {
    let x = if x > 0.0 { x } else { 0.0 };
    if x < hi { x } else { hi }
}
