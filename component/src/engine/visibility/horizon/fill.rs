//! Filling the scratch box: each line copies, when it is reached, the heights over the eye that
//! its crossings can read, into its family's layout (row-major for row lines, transposed for
//! column lines, so each reads contiguous memory); the rest of the box is never read, so it is
//! never written.

use super::super::numeric::{coord, index};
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

/// The posts of box line `k` of family `fam` that any crossing can read, as an inclusive run
/// (`None`: none): a target's segment crosses a line at major distance `e` within `e` of the
/// eye's minor coordinate (the cells a line spans lie within its own distance along the minor
/// axis: the rectangle grows nearest first), and within the range's chord there (the segment
/// lies in the disc); one post more for the interpolation, one for rounding.
fn read_run(src: &Source<'_>, fam: &Family, k: usize) -> Option<(usize, usize)> {
    let e = (coord(k) - fam.om).abs();
    let half = (src.max_d2 - e * e).sqrt();
    // (beyond the range nothing reads the line but its eye-most posts)
    let reach = if half.is_nan() { 0.0 } else { half.min(e) };
    let lo = index((fam.on - reach - 2.0).max(0.0));
    let hi = index((fam.on + reach + 3.0).max(0.0)).min(fam.nlen - 1);
    (lo <= hi).then_some((lo, hi))
}

/// Copies into `dst` (box row line `k`, row-major) the heights over the eye that any crossing
/// can read on that line ([`read_run`]). The rest of the line is never read, so it is not
/// copied.
pub(super) fn fill_row(src: &Source<'_>, fam: &Family, k: usize, dst: &mut [Real]) {
    let Some((lo, hi)) = read_run(src, fam, k) else { return };
    let row = &src.terrain.row(src.r0 + k)[src.c0 + lo..=src.c0 + hi];
    for (d, &v) in dst[lo..=hi].iter_mut().zip(row) {
        *d = v as Real - src.z;
    }
}

/// How many box columns one pass over the terrain's rows fills (the columns a side of the
/// rectangle reaches next): each terrain row is read once for all of them, not once a column
/// (a column alone reads one post of every row it crosses, each from its own cache line).
const COLUMN_BATCH: usize = 8;

/// The box columns already filled: `lo..=hi` (empty when `lo > hi`).
#[derive(Debug, Clone, Copy)]
pub(super) struct Filled {
    lo: usize,
    hi: usize,
}

impl Filled {
    pub(super) const NONE: Filled = Filled { lo: usize::MAX, hi: 0 };
}

/// Makes sure box column line `k` (family `fam`, the transposed layout `h_cols`, lines `fam.hs`
/// apart) holds the heights over the eye that any crossing can read ([`read_run`]): columns come
/// in the rectangle's order (outwards on either side of the eye's), so a column not yet filled
/// is filled together with the next [`COLUMN_BATCH`] - 1 its side reaches, in one pass over the
/// terrain's rows. The rest of the box is never read, so it is not copied.
pub(super) fn fill_column(src: &Source<'_>, fam: &Family, k: usize, h_cols: &mut [Real], filled: &mut Filled) {
    if filled.lo <= k && k <= filled.hi {
        return;
    }
    let (a, b) = if filled.lo > filled.hi {
        // the first: the eye's column alone
        (k, k)
    } else if k < filled.lo {
        (k.saturating_sub(COLUMN_BATCH - 1), k)
    } else {
        (k, (k + COLUMN_BATCH - 1).min(fam.mlen - 1))
    };
    *filled = Filled { lo: filled.lo.min(a), hi: if filled.lo > filled.hi { b } else { filled.hi.max(b) } };
    // the rows any of them reads (their union: a post more is never read)
    let runs = (a..=b).filter_map(|c| read_run(src, fam, c));
    let Some((lo, hi)) = runs.reduce(|(l0, h0), (l1, h1)| (l0.min(l1), h0.max(h1))) else { return };
    let (z, c0) = (src.z, src.c0);
    // a whole batch: each column's line cut to the rows filled, so the loop over the rows writes
    // a fixed eight posts without a bounds check each
    let mut lines = h_cols[a * fam.hs..].chunks_mut(fam.hs).map(|l| l.get_mut(lo..=hi));
    let batch: [Option<&mut [Real]>; COLUMN_BATCH] = std::array::from_fn(|_| lines.next().flatten());
    if let (true, [Some(l0), Some(l1), Some(l2), Some(l3), Some(l4), Some(l5), Some(l6), Some(l7)]) =
        (b + 1 - a == COLUMN_BATCH, batch)
    {
        let n = hi - lo + 1;
        let (l0, l1, l2, l3) = (&mut l0[..n], &mut l1[..n], &mut l2[..n], &mut l3[..n]);
        let (l4, l5, l6, l7) = (&mut l4[..n], &mut l5[..n], &mut l6[..n], &mut l7[..n]);
        for (i, r) in (lo..=hi).enumerate() {
            let &[p0, p1, p2, p3, p4, p5, p6, p7] = &src.terrain.row(src.r0 + r)[c0 + a..c0 + a + COLUMN_BATCH] else {
                unreachable!("a batch is {COLUMN_BATCH} columns")
            };
            (l0[i], l1[i], l2[i], l3[i]) = (p0 as Real - z, p1 as Real - z, p2 as Real - z, p3 as Real - z);
            (l4[i], l5[i], l6[i], l7[i]) = (p4 as Real - z, p5 as Real - z, p6 as Real - z, p7 as Real - z);
        }
        return;
    }
    for r in lo..=hi {
        let posts = &src.terrain.row(src.r0 + r)[c0 + a..=c0 + b];
        for (c, &v) in (a..).zip(posts) {
            h_cols[c * fam.hs + r] = v as Real - z;
        }
    }
}
