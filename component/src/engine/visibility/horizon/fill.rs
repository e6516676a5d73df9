//! Filling the scratch box: each line copies, when it is reached, the heights over the eye that
//! its crossings can read, into its family's layout (row-major for row lines, transposed for
//! column lines, so each reads contiguous memory); the rest of the box is never read, so it is
//! never written.

use super::line::Family;
use crate::engine::grid::Grid;
use crate::engine::math::Real;

/// Where the box's heights come from.
#[derive(Clone, Copy)]
pub(super) struct Source<'a> {
    pub terrain: &'a Grid<f32>,
    /// the box's origin in the grid
    pub r0: usize,
    pub c0: usize,
    /// the eye's height
    pub z: Real,
    /// the squared range (cells), a little beyond it for rounding
    pub max_d2: Real,
}

/// Copies into `dst` (box line `k` of family `fam`, in its layout) the heights over the eye that
/// any crossing can read on that line: a target's segment crosses a line at major distance `e`
/// within `e` of the eye's minor coordinate (the cells a line spans lie within its own distance
/// along the minor axis: the rectangle grows nearest first), and within the range's chord there
/// (the segment lies in the disc); one post more for the interpolation, one for rounding.
/// The rest of the line is never read, so it is not copied.
pub(super) fn fill_line(src: &Source<'_>, fam: &Family, k: usize, dst: &mut [Real]) {
    let Source { terrain, r0, c0, z, max_d2 } = *src;
    let e = (k as Real - fam.om).abs();
    let half = (max_d2 - e * e).sqrt();
    // (beyond the range nothing reads the line but its eye-most posts)
    let reach = if half.is_nan() { 0.0 } else { half.min(e) };
    let lo = (fam.on - reach - 2.0).max(0.0) as usize;
    let hi = ((fam.on + reach + 3.0).max(0.0) as usize).min(fam.nlen - 1);
    if lo > hi {
        return;
    }
    let dst = &mut dst[lo..=hi];
    if fam.rows {
        let src = &terrain.row(r0 + k)[c0 + lo..=c0 + hi];
        for (d, &v) in dst.iter_mut().zip(src) {
            *d = v as Real - z;
        }
    } else {
        // one box column: every cols-th post of the terrain, from row r0 + lo
        let cols = terrain.cols();
        let mut src = &terrain.data()[(r0 + lo) * cols + c0 + k..];
        // four posts at a time (one bounds check), then the rest
        let mut quads = dst.chunks_exact_mut(4);
        for d in &mut quads {
            let s = &src[..3 * cols + 1];
            d[0] = s[0] as Real - z;
            d[1] = s[cols] as Real - z;
            d[2] = s[2 * cols] as Real - z;
            d[3] = s[3 * cols] as Real - z;
            src = &src[(4 * cols).min(src.len())..];
        }
        for (d, col) in quads.into_remainder().iter_mut().zip(src.chunks(cols)) {
            *d = col[0] as Real - z;
        }
    }
}
