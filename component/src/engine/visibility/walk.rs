//! R3 on a scratch box, fast: the exact test of [`super::horizon`]'s uncertain cells.
//!
//! The box's heights are held in both layouts (a row line and a column line are each
//! contiguous) together with the maxima of aligned blocks of `B + 1` x `B + 1` posts (blocks
//! share their edge posts, so every grid-line crossing interpolates between posts of the block
//! its point lies in). The walk goes from the eye outwards through strips of `B` lines across the
//! segment's major axis; a strip whose blocks all lie below the sight line's lowest point over
//! the strip cannot block (nor tie), so its crossings are skipped; the other strips' crossings
//! are evaluated exactly as R3 does, with multiplications where R3 divides. Answers that a
//! crossing within rounding of the sight line could change are left to R3's own arithmetic
//! ([`super::sweep::exact_r3`]).

use crate::engine::math::Real;

/// Lines per strip, posts per block side minus one.
const B: usize = 8;
const INV_B: Real = 1.0 / B as Real;

/// `1.5 * 2^52`: adding it to a double of magnitude below `2^51` rounds it to an integer held in
/// the low bits of the sum's mantissa.
const ROUND: Real = 6_755_399_441_055_744.0;

/// For `x` in `[0, 2^31)`: `floor(x)` and `x - floor(x)`, by rounding `x - 0.5` to nearest (no
/// float-to-int conversion, whose saturation checks cost more than the rest of this); an
/// integer `x` can round to `x - 1` with fraction 1, which is moved back.
#[inline(always)]
pub(super) fn split(x: Real) -> (usize, Real) {
    let s = (x - 0.5) + ROUND;
    let (a, f) = (s.to_bits() as u32 as usize, x - (s - ROUND));
    if f >= 1.0 { (a + 1, 0.0) } else { (a, f) }
}

/// `floor(x)` for `|x| < 2^31`, as [`split`] does it.
#[inline(always)]
fn floor_i(x: Real) -> i64 {
    let s = (x - 0.5) + ROUND;
    let a = s.to_bits() as u32 as i32 as i64;
    if x - (s - ROUND) >= 1.0 { a + 1 } else { a }
}

/// `x` clamped to `[0, hi]` (`x` not NaN), as two plain comparisons.
#[inline(always)]
pub(super) fn clamp0(x: Real, hi: Real) -> Real {
    let x = if x > 0.0 { x } else { 0.0 };
    if x < hi { x } else { hi }
}

/// Maxima of the blocks of a `rows` x `cols` box (row-major heights), for both layouts: block
/// `(I, J)` holds posts `[B I, B I + B] x [B J, B J + B]`; unknown posts are ignored (they never
/// block); a block of unknown posts holds minus infinity.
#[derive(Debug, Clone, Default)]
pub(super) struct BlockMax {
    /// [row block][col block]
    by_rows: Vec<f32>,
    /// [col block][row block]
    by_cols: Vec<f32>,
    /// per row, the maxima of its column blocks (scratch)
    row_max: Vec<f32>,
    nbr: usize,
    nbc: usize,
}

/// Number of blocks along a side of `n` posts.
fn blocks(n: usize) -> usize {
    (n.saturating_sub(1)).div_ceil(B).max(1)
}

impl BlockMax {
    /// Recomputes the maxima for the heights `h` (row-major, `rows` x `cols`).
    pub(super) fn build(&mut self, h: &[f32], rows: usize, cols: usize) {
        let (nbr, nbc) = (blocks(rows), blocks(cols));
        self.nbr = nbr;
        self.nbc = nbc;
        let max = |m: f32, v: f32| if v > m { v } else { m };
        self.row_max.clear();
        for row in h.chunks_exact(cols) {
            for jb in 0..nbc {
                let (c0, c1) = (jb * B, (jb * B + B).min(cols - 1));
                self.row_max.push(row[c0..=c1].iter().fold(f32::NEG_INFINITY, |m, &v| max(m, v)));
            }
        }
        self.by_rows.clear();
        self.by_rows.resize(nbr * nbc, f32::NEG_INFINITY);
        for ib in 0..nbr {
            let (r0, r1) = (ib * B, (ib * B + B).min(rows - 1));
            let out = &mut self.by_rows[ib * nbc..(ib + 1) * nbc];
            for r in r0..=r1 {
                for (o, &v) in out.iter_mut().zip(&self.row_max[r * nbc..(r + 1) * nbc]) {
                    *o = max(*o, v);
                }
            }
        }
        self.by_cols.clear();
        self.by_cols.resize(nbr * nbc, f32::NEG_INFINITY);
        for ib in 0..nbr {
            for jb in 0..nbc {
                self.by_cols[jb * nbr + ib] = self.by_rows[ib * nbc + jb];
            }
        }
    }
}

/// R3 on the scratch box: its heights in both layouts, their block maxima and the eye, in
/// box-local coordinates (the centre of box cell (r, c) at (r, c)).
#[derive(Clone, Copy)]
pub(super) struct Walk<'a> {
    pub(super) h_rows: &'a [f32],
    pub(super) h_cols: &'a [f32],
    pub(super) blocks: &'a BlockMax,
    pub(super) rows: usize,
    pub(super) cols: usize,
    pub(super) orow: Real,
    pub(super) ocol: Real,
    pub(super) z: Real,
}

/// One orientation of a walk: the major axis is the one the segment runs along the most.
struct Axes<'a> {
    /// lines of constant major coordinate, each `nlen` long
    h_maj: &'a [f32],
    /// lines of constant minor coordinate, each `mlen` long
    h_min: &'a [f32],
    /// block maxima, [major block][minor block]
    bmax: &'a [f32],
    mlen: usize,
    nlen: usize,
    nbm: usize,
    nbn: usize,
}

/// How one crossing stands against the sight line.
#[derive(PartialEq)]
enum Crossing {
    Clear,
    Tie,
    Blocks,
}

#[inline(always)]
fn judge(margin: Real, tol: Real) -> Crossing {
    // NaN (an unknown post) compares false both ways: it never blocks, as in R3
    if margin > tol {
        Crossing::Blocks
    } else if margin > -tol {
        Crossing::Tie
    } else {
        Crossing::Clear
    }
}

impl Walk<'_> {
    /// R3 for the box-local target (row `tr`, column `tc`) at elevation `tz`: `Some(visible)`
    /// when no crossing lies within rounding of the sight line (the answer is then R3's), `None`
    /// on such a near tie, for the caller to ask R3's own arithmetic.
    pub(super) fn visible(&self, tr: usize, tc: usize, tz: Real) -> Option<bool> {
        let (dr, dc) = (tr as Real - self.orow, tc as Real - self.ocol);
        let b = self.blocks;
        if dc.abs() >= dr.abs() {
            let ax = Axes {
                h_maj: self.h_cols,
                h_min: self.h_rows,
                bmax: &b.by_cols,
                mlen: self.cols,
                nlen: self.rows,
                nbm: b.nbc,
                nbn: b.nbr,
            };
            self.walk(&ax, self.ocol, self.orow, tc as Real, tr as Real, tz)
        } else {
            let ax = Axes {
                h_maj: self.h_rows,
                h_min: self.h_cols,
                bmax: &b.by_rows,
                mlen: self.rows,
                nlen: self.cols,
                nbm: b.nbr,
                nbn: b.nbc,
            };
            self.walk(&ax, self.orow, self.ocol, tr as Real, tc as Real, tz)
        }
    }

    /// The same answer without the blocks: every crossing, family by family (the tests' second
    /// opinion).
    #[cfg(test)]
    fn visible_plain(&self, tr: usize, tc: usize, tz: Real) -> Option<bool> {
        let z = self.z;
        let (dr, dc, dz) = (tr as Real - self.orow, tc as Real - self.ocol, tz - z);
        let tol = 1e-6 * (1.0 + z.abs().max(tz.abs()));
        let mut tie = false;
        let between = |a: Real, b: Real| {
            let (lo, hi) = if a < b { (a, b) } else { (b, a) };
            (floor_i(lo) + 1)..(-floor_i(-hi))
        };
        let inv = 1.0 / dc;
        let last = (self.rows - 1) as Real;
        for k in between(self.ocol, tc as Real) {
            let t = (k as Real - self.ocol) * inv;
            let (r, f) = split(clamp0(self.orow + t * dr, last));
            let line = &self.h_cols[k as usize * self.rows..(k as usize + 1) * self.rows];
            let a = line[r] as Real;
            let h = if f == 0.0 { a } else { a + f * (line[r + 1] as Real - a) };
            match judge(h - (z + t * dz), tol) {
                Crossing::Blocks => return Some(false),
                Crossing::Tie => tie = true,
                Crossing::Clear => {}
            }
        }
        let inv = 1.0 / dr;
        let last = (self.cols - 1) as Real;
        for j in between(self.orow, tr as Real) {
            let t = (j as Real - self.orow) * inv;
            let (c, f) = split(clamp0(self.ocol + t * dc, last));
            let line = &self.h_rows[j as usize * self.cols..(j as usize + 1) * self.cols];
            let a = line[c] as Real;
            let h = if f == 0.0 { a } else { a + f * (line[c + 1] as Real - a) };
            match judge(h - (z + t * dz), tol) {
                Crossing::Blocks => return Some(false),
                Crossing::Tie => tie = true,
                Crossing::Clear => {}
            }
        }
        (!tie).then_some(true)
    }

    /// The walk in major / minor coordinates (eye `om, on`, target `tm, tn`, `|tm - om|` at
    /// least `|tn - on|` and positive).
    fn walk(&self, ax: &Axes<'_>, om: Real, on: Real, tm: Real, tn: Real, tz: Real) -> Option<bool> {
        let z = self.z;
        let (dm, dn, dz) = (tm - om, tn - on, tz - z);
        if dm == 0.0 {
            // the target is the eye's own post: no crossing
            return Some(true);
        }
        let tol = 1e-6 * (1.0 + z.abs().max(tz.abs()));
        let (inv_m, inv_n) = (1.0 / dm, 1.0 / dn);
        let (m_last, n_last) = ((ax.mlen - 1) as Real, (ax.nlen - 1) as Real);
        // the integer lines strictly between eye and target, along each axis
        let (m_lo, m_hi) = if om < tm { (om, tm) } else { (tm, om) };
        let (n_lo, n_hi) = if on < tn { (on, tn) } else { (tn, on) };
        let (k_first, k_last) = (floor_i(m_lo) + 1, -floor_i(-m_hi) - 1);
        let (j_first, j_last) = (floor_i(n_lo) + 1, -floor_i(-n_hi) - 1);
        let s_first = floor_i(m_lo * INV_B).max(0);
        let s_last = floor_i(m_hi * INV_B).min(ax.nbm as i64 - 1);
        let mut tie = false;
        let mut s = if dm > 0.0 { s_first } else { s_last };
        let step = if dm > 0.0 { 1 } else { -1 };
        while s >= s_first && s <= s_last {
            let sb = (s as usize * B) as Real;
            // the part of the segment over the strip's majors [B s, B s + B]
            // (the first and last strips reach out to the segment's ends, which may lie in the
            // outer half cell beyond the blocks, where R3 clamps to the edge posts)
            let a = if s == s_first { m_lo } else { sb };
            let bb = if s == s_last { m_hi } else { sb + B as Real };
            let (ta, tb) = ((a - om) * inv_m, (bb - om) * inv_m);
            let (t_lo, t_hi) = if ta < tb { (ta, tb) } else { (tb, ta) };
            let (na, nb) = (on + ta * dn, on + tb * dn);
            let (nmin, nmax) = if na < nb { (na, nb) } else { (nb, na) };
            let q0 = (floor_i(clamp0(nmin, n_last) * INV_B) as usize).min(ax.nbn - 1);
            let q1 = (floor_i(clamp0(nmax, n_last) * INV_B) as usize).min(ax.nbn - 1);
            let row = &ax.bmax[s as usize * ax.nbn..(s as usize + 1) * ax.nbn];
            let top = row[q0..=q1].iter().fold(f32::NEG_INFINITY, |m, &v| if v > m { v } else { m }) as Real;
            // the sight line is linear in t: lowest at one end of the strip
            let low = z + if dz >= 0.0 { t_lo } else { t_hi } * dz;
            if top >= low - tol {
                // the strip's major lines, exactly
                let k0 = k_first.max(s * B as i64);
                let k1 = k_last.min(s * B as i64 + B as i64 - 1);
                for k in k0..=k1 {
                    let t = (k as Real - om) * inv_m;
                    let (r, f) = split(clamp0(on + t * dn, n_last));
                    let line = &ax.h_maj[k as usize * ax.nlen..(k as usize + 1) * ax.nlen];
                    let h0 = line[r] as Real;
                    let h = if f == 0.0 { h0 } else { h0 + f * (line[r + 1] as Real - h0) };
                    match judge(h - (z + t * dz), tol) {
                        Crossing::Blocks => return Some(false),
                        Crossing::Tie => tie = true,
                        Crossing::Clear => {}
                    }
                }
                // and the minor lines crossed over the strip
                let j0 = j_first.max(-floor_i(-nmin));
                let j1 = j_last.min(floor_i(nmax));
                for j in j0..=j1 {
                    let t = (j as Real - on) * inv_n;
                    let (c, f) = split(clamp0(om + t * dm, m_last));
                    let line = &ax.h_min[j as usize * ax.mlen..(j as usize + 1) * ax.mlen];
                    let h0 = line[c] as Real;
                    let h = if f == 0.0 { h0 } else { h0 + f * (line[c + 1] as Real - h0) };
                    match judge(h - (z + t * dz), tol) {
                        Crossing::Blocks => return Some(false),
                        Crossing::Tie => tie = true,
                        Crossing::Clear => {}
                    }
                }
            }
            s += step;
        }
        (!tie).then_some(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::grid::{Grid, GridGeometry};
    use crate::engine::visibility::SightOrigin;
    use crate::engine::visibility::reference::visible_r3;
    use proptest::prelude::*;

    #[test]
    fn split_and_floor_are_floor() {
        for x in [0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 7.999999, 8.0, 123.456, 1e6 + 0.5] {
            let (a, f) = split(x);
            assert_eq!(a as Real, x.floor(), "{x}");
            assert_eq!(f, x - x.floor(), "{x}");
            assert_eq!(floor_i(x), x.floor() as i64, "{x}");
            assert_eq!(floor_i(-x), (-x).floor() as i64, "{}", -x);
        }
        for x in [-0.5, -0.25, -1.0, -1.5, -7.0] {
            assert_eq!(floor_i(x), x.floor() as i64, "{x}");
        }
    }

    #[test]
    fn block_maxima_cover_their_posts_and_skip_unknown_ones() {
        let (rows, cols) = (19, 11);
        let mut h: Vec<f32> = (0..rows * cols).map(|i| ((i * 37) % 101) as f32).collect();
        h[3] = f32::NAN;
        let mut b = BlockMax::default();
        b.build(&h, rows, cols);
        assert_eq!((b.nbr, b.nbc), (3, 2));
        for ib in 0..b.nbr {
            for jb in 0..b.nbc {
                let mut m = f32::NEG_INFINITY;
                for r in ib * B..=(ib * B + B).min(rows - 1) {
                    for c in jb * B..=(jb * B + B).min(cols - 1) {
                        if h[r * cols + c] > m {
                            m = h[r * cols + c];
                        }
                    }
                }
                assert_eq!(b.by_rows[ib * b.nbc + jb], m);
                assert_eq!(b.by_cols[jb * b.nbr + ib], m);
            }
        }
    }

    /// Rough terrain (to make blocking common) on a box of the given size.
    fn terrain(rows: usize, cols: usize, seed: u64, rough: f32) -> Vec<f32> {
        let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
        (0..rows * cols)
            .map(|i| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let (r, c) = ((i / cols) as f32, (i % cols) as f32);
                (r * 0.3).sin() * 3.0 + (c * 0.21).cos() * 2.0 + rough * ((s >> 40) as f32 / (1u64 << 24) as f32)
            })
            .collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// The block walk answers as R3 itself for every cell of the box (or declines on a tie).
        #[test]
        fn the_block_walk_is_r3(
            rows in 2usize..70, cols in 2usize..70, seed in any::<u64>(), rough in 0.0f32..4.0,
            fr in 0.0f64..1.0, fc in 0.0f64..1.0, mast in 0.0f64..4.0, th in 0.0f64..1.0,
            holes in 0usize..4,
        ) {
            let mut h = terrain(rows, cols, seed, rough);
            for i in 0..holes {
                let k = (seed as usize).wrapping_add(i * 7919) % h.len();
                h[k] = f32::NAN;
            }
            let g = GridGeometry::new(rows, cols, 1.0, 0.0, rows as f64).expect("geometry");
            let grid = Grid::from_vec(g, h.clone()).expect("sized");
            // anywhere over the grid's cells, the outer half cells included
            let (orow, ocol) = (-0.5 + fr * rows as f64, -0.5 + fc * cols as f64);
            let ground = h[((orow + 0.5).floor() as usize).min(rows - 1) * cols + ((ocol + 0.5).floor() as usize).min(cols - 1)];
            let z = if ground.is_nan() { 1.0 } else { ground as f64 } + mast;
            let mut h_cols = vec![0.0; h.len()];
            for r in 0..rows {
                for c in 0..cols {
                    h_cols[c * rows + r] = h[r * cols + c];
                }
            }
            let mut blocks = BlockMax::default();
            blocks.build(&h, rows, cols);
            let w = Walk { h_rows: &h, h_cols: &h_cols, blocks: &blocks, rows, cols, orow, ocol, z };
            let o = SightOrigin { row: orow, col: ocol, z };
            let mut decided = 0;
            for r in 0..rows {
                for c in 0..cols {
                    let tz = h[r * cols + c] as f64 + th;
                    if tz.is_nan() {
                        continue;
                    }
                    let plain = w.visible_plain(r, c, tz);
                    if let Some(v) = w.visible(r, c, tz) {
                        prop_assert_eq!(v, visible_r3(&grid, &o, r, c, tz), "cell ({}, {})", r, c);
                        decided += 1;
                    }
                    if let Some(v) = plain {
                        prop_assert_eq!(v, visible_r3(&grid, &o, r, c, tz), "plain walk, cell ({}, {})", r, c);
                    }
                }
            }
            prop_assert!(decided > 0);
        }
    }
}
