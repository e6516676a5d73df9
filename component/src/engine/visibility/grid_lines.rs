//! The grid lines a sight line crosses, walked once for everyone: R3 ([`super::r3`]), the ray
//! sweep's exact re-tests ([`super::rays`]) and the production viewshed's exact horizons
//! ([`super::horizon`]) all read the terrain through [`crossings`].
//!
//! The segment from the eye to a target cell's centre crosses every vertical grid line (constant
//! column) and every horizontal one (constant row) strictly between the two; at each crossing
//! the terrain height is the linear interpolation of the two posts of that line around it, the
//! crossing clamped to the grid (so the outer half cell takes the nearest post), and unknown when
//! a post it uses is (NaN). The walk yields the vertical lines first, from the eye's side, then
//! the horizontal ones, each family in increasing order of the lines' coordinate (as R3 was first
//! written: a maximum over the crossings keeps the same one among equals), each crossing with its
//! parameter `t` in (0, 1) along the segment.
//!
//! The walk is written for speed as well as exactness (it is most of the exact re-tests' time):
//! a clamped coordinate is `>= 0`, so truncation is its floor, and an unknown post propagates as
//! NaN, which compares false with any sight line, rather than as an `Option`. The test module
//! keeps R3 as first written, with `floor` and `Option`, and checks the two equal.

use super::SightOrigin;
use crate::engine::grid::Grid;
use crate::engine::math::Real;

/// One crossing of the segment from the eye to a target with a grid line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    /// the crossing's parameter along the segment, in (0, 1) (0 at the eye, 1 at the target)
    pub t: Real,
    /// the terrain height there (R3's interpolation); NaN when a post it uses is unknown
    pub h: Real,
}

/// The crossings of one family of grid lines (all of constant column, or all of constant row)
/// with a segment, in increasing order of the lines' coordinate.
#[derive(Debug, Clone)]
pub struct LineCrossings<'a> {
    data: &'a [f32],
    /// the lines still to cross: `next..end` (grid coordinates across the lines)
    next: i64,
    end: i64,
    /// the eye's coordinate across the lines and the target's offset from it
    across: Real,
    d_across: Real,
    /// the eye's coordinate along the lines, the target's offset, the last post along a line
    along: Real,
    d_along: Real,
    last: Real,
    /// the index steps of one line and of one post along a line in the terrain's data
    line_stride: usize,
    post_stride: usize,
}

impl<'a> LineCrossings<'a> {
    /// The lines of constant coordinate strictly between the eye's `from` and the target's `to`
    /// (across them).
    #[inline(always)]
    #[allow(clippy::too_many_arguments, reason = "a private constructor of the two families")]
    fn new(
        data: &'a [f32],
        (from, to): (Real, Real),
        (along, d_along): (Real, Real),
        last: Real,
        line_stride: usize,
        post_stride: usize,
    ) -> Self {
        let (lo, hi) = if from < to { (from, to) } else { (to, from) };
        let (next, end) = (lo.floor() as i64 + 1, hi.ceil() as i64);
        Self { data, next, end, across: from, d_across: to - from, along, d_along, last, line_stride, post_stride }
    }
}

impl Iterator for LineCrossings<'_> {
    type Item = Crossing;

    #[inline(always)]
    fn next(&mut self) -> Option<Crossing> {
        while self.next < self.end {
            let k = self.next;
            self.next += 1;
            let t = (k as Real - self.across) / self.d_across;
            if t <= 0.0 || t >= 1.0 {
                continue;
            }
            let y = (self.along + t * self.d_along).clamp(0.0, self.last);
            let p = y as usize;
            let f = y - p as Real;
            let i = k as usize * self.line_stride + p * self.post_stride;
            let a = self.data[i] as Real;
            let h = if f == 0.0 { a } else { a + f * (self.data[i + self.post_stride] as Real - a) };
            return Some(Crossing { t, h });
        }
        None
    }
}

/// Every crossing of the segment from the eye `o` to the centre of cell (`row`, `col`) with a
/// grid line: the vertical lines, then the horizontal ones, each in increasing coordinate. `row` and `col` must be inside the
/// grid. Folds (`all`, `fold`, `any`) run each family as its own loop.
#[inline(always)]
pub fn crossings<'a>(
    terrain: &'a Grid<f32>,
    o: &SightOrigin,
    row: usize,
    col: usize,
) -> std::iter::Chain<LineCrossings<'a>, LineCrossings<'a>> {
    let (data, cols) = (terrain.data(), terrain.cols());
    let (tr, tc) = (row as Real, col as Real);
    let last_row = (terrain.rows() - 1) as Real;
    let last_col = (cols - 1) as Real;
    // vertical lines (constant column `k`): posts down the column, one row apart
    let vertical = LineCrossings::new(data, (o.col, tc), (o.row, tr - o.row), last_row, 1, cols);
    // horizontal lines (constant row `j`): posts along the row
    let horizontal = LineCrossings::new(data, (o.row, tr), (o.col, tc - o.col), last_col, cols, 1);
    vertical.chain(horizontal)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::grid::GridGeometry;

    /// R3 as first written: the integers strictly between, `floor`, heights as `Option`.
    fn textbook_r3(terrain: &Grid<f32>, o: &SightOrigin, row: usize, col: usize, target_z: Real) -> bool {
        let between = |a: Real, b: Real| {
            let (lo, hi) = if a < b { (a, b) } else { (b, a) };
            ((lo.floor() as i64) + 1, (hi.ceil() as i64) - 1)
        };
        let height = |line: usize, y: Real, last: usize, at: &dyn Fn(usize, usize) -> f32| {
            let y = y.clamp(0.0, last as Real);
            let p = y.floor() as usize;
            let f = y - p as Real;
            let a = at(line, p) as Real;
            if f == 0.0 {
                return (!a.is_nan()).then_some(a);
            }
            let b = at(line, p + 1) as Real;
            (!(a.is_nan() || b.is_nan())).then_some(a + f * (b - a))
        };
        let (tr, tc) = (row as Real, col as Real);
        let dz = target_z - o.z;
        // the vertical lines (constant column k, rows along them), then the horizontal ones
        let col_line = |k: usize, r: usize| terrain.at(r, k);
        let row_line = |j: usize, c: usize| terrain.at(j, c);
        // (eye and target across the lines, eye and offset along them, last post, post at)
        type Family<'a> = (Real, Real, Real, Real, usize, &'a dyn Fn(usize, usize) -> f32);
        let families: [Family<'_>; 2] = [
            (o.col, tc, o.row, tr - o.row, terrain.rows() - 1, &col_line),
            (o.row, tr, o.col, tc - o.col, terrain.cols() - 1, &row_line),
        ];
        for (from, to, along, d_along, last, at) in families {
            let (lo, hi) = between(from, to);
            for k in lo..=hi {
                let t = (k as Real - from) / (to - from);
                if t > 0.0
                    && t < 1.0
                    && let Some(h) = height(k as usize, along + t * d_along, last, at)
                    && h > o.z + t * dz
                {
                    return false;
                }
            }
        }
        true
    }

    #[test]
    fn a_segment_crosses_each_line_once_in_order() {
        let g = GridGeometry::new(5, 5, 1.0, 0.0, 5.0).expect("geometry");
        let t = Grid::from_vec(g, (0..25).map(|i| i as f32).collect()).expect("grid");
        let o = SightOrigin { row: 0.0, col: 0.0, z: 100.0 };
        let all: Vec<Crossing> = crossings(&t, &o, 4, 2).collect();
        // columns 1 (t = 1/2); rows 1, 2, 3 (t = 1/4, 1/2, 3/4)
        let ts: Vec<Real> = all.iter().map(|c| c.t).collect();
        assert_eq!(ts, [0.5, 0.25, 0.5, 0.75]);
        // column 1 at row 2: post 11; row 1 at column 0.5: between posts 5 and 6
        assert_eq!(all[0].h, 11.0);
        assert_eq!(all[1].h, 5.5);
        // from the other side: the same lines, still in increasing coordinate
        let o = SightOrigin { row: 4.0, col: 4.0, z: 100.0 };
        let ts: Vec<Real> = crossings(&t, &o, 0, 2).map(|c| c.t).collect();
        assert_eq!(ts, [0.5, 0.75, 0.5, 0.25]);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 48, .. Default::default() })]

        #[test]
        fn the_walk_is_r3(
            rows in 1usize..30, cols in 1usize..30, seed in proptest::prelude::any::<u64>(),
            fr in 0.0f64..1.0, fc in 0.0f64..1.0, mast in 0.0f64..4.0, th in 0.0f64..1.0,
        ) {
            let mut x = seed | 1;
            let g = GridGeometry::new(rows, cols, 1.0, 0.0, rows as f64).expect("geometry");
            let data = (0..rows * cols)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    let v = (x % 1000) as f32 / 100.0;
                    if x % 29 == 0 { f32::NAN } else if x % 7 == 0 { v.round() } else { v }
                })
                .collect();
            let t = Grid::from_vec(g, data).expect("grid");
            // continuous observers, and exactly on posts and cell edges
            let quantise = |v: f64, n: usize| if seed % 3 == 0 { (v * n as f64).round() / n as f64 } else { v };
            let o = SightOrigin {
                row: quantise(fr, 2 * rows) * rows as f64 - 0.5,
                col: quantise(fc, 2 * cols) * cols as f64 - 0.5,
                z: 5.0 + mast,
            };
            for r in 0..rows {
                for c in 0..cols {
                    let ground = t.at(r, c);
                    if ground.is_nan() {
                        continue;
                    }
                    let tz = ground as Real + th;
                    proptest::prop_assert_eq!(
                        super::super::r3::visible_r3(&t, &o, r, c, tz),
                        textbook_r3(&t, &o, r, c, tz),
                        "cell ({}, {}) from {:?}", r, c, o
                    );
                }
            }
        }
    }
}
