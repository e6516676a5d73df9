//! One new line of the growing rectangle: its heights filled, its cells near the eye answered
//! exactly, the others set up for the cell kernel ([`super::kernel`]), and its answers copied
//! into the requested window.

use super::super::grid_lines::crossings;
use super::super::numeric::{ceil_fast, clamp0, coord, floor_fast, index, sight_line_margin, split};
use super::super::r3::visible_r3;
use super::super::{SightOrigin, ViewshedRequest};
use super::fill::{Filled, Source, fill_column, fill_row};
use super::kernel::{self, LineCells, LineGeo};
use super::{HorizonStats, NEAR, NONE, SHADOW_FROM, code_of};
use crate::engine::grid::{CellWindow, Grid};
use crate::engine::math::Real;

/// One family of lines in box-local coordinates: the major axis is the one a line of cells is
/// perpendicular to (rows for row lines).
#[derive(Debug, Clone, Copy)]
pub(super) struct Family {
    /// eye's major and minor coordinates (box-local, continuous)
    pub om: Real,
    pub on: Real,
    /// box lengths along the major and the minor axis
    pub mlen: usize,
    pub nlen: usize,
    /// the distance between two lines of heights in the family's layout (a few posts more than
    /// `nlen`: see [`super::H_PAD`])
    pub hs: usize,
    /// are the lines rows (major axis = row axis)?
    pub rows: bool,
}

/// The scratch box and what every line needs.
pub(super) struct Ctx<'a> {
    pub terrain: &'a Grid<f32>,
    /// the eye in grid coordinates (for the exact answers on the terrain)
    pub o: SightOrigin,
    /// the box's origin in the grid
    pub r0: usize,
    pub c0: usize,
    pub target_height: Real,
    pub max_d2: Real,
    pub src: Source<'a>,
    /// the box columns whose heights are filled
    pub filled: Filled,
    pub h_rows: &'a mut [Real],
    pub h_cols: &'a mut [Real],
    pub t_rows: &'a mut [f32],
    pub t_cols: &'a mut [f32],
    /// one line's answer codes (scratch)
    pub codes: &'a mut [u8],
    /// the requested window and where it receives the answers
    pub window: CellWindow,
    pub out: &'a mut [u8],
    pub stats: &'a mut HorizonStats,
}

/// The horizon height `Y` of the target (row, col): the maximum over R3's grid-line crossings
/// of `(h - z) / t`, `t` the sight-line parameter; the target is visible iff its height over the
/// eye is at least this. [`NONE`] if there is no crossing; and the parameter `t` of the crossing
/// that gives it (the first of equals).
pub(super) fn exact_horizon(terrain: &Grid<f32>, o: &SightOrigin, row: usize, col: usize) -> (Real, Real) {
    crossings(terrain, o, row, col).fold((NONE, 0.5), |(best, best_t), c| {
        let v = (c.h - o.z) / c.t;
        if v > best { (v, c.t) } else { (best, best_t) }
    })
}

/// [`ViewshedRequest::is_beyond`], the same arithmetic, with cheaper integer conversions.
#[inline(always)]
pub(super) fn beyond(req: &ViewshedRequest, row: usize, col: usize) -> bool {
    let dr = coord(row) - req.origin.row;
    let dc = coord(col) - req.origin.col;
    dr * dr + dc * dc > req.max_distance_cells * req.max_distance_cells
}

/// The cells (box-local major `k`, minor `j_lo..=j_hi`, the growing rectangle's span) of one
/// new line: propagate and answer. `inv_m`: 1 / distance from the eye of every major box line.
///
/// A line's ridges are read by later lines of its own family, and by the other family only at
/// the span's two ends (a row added later lies beyond the rows every earlier column spans), so
/// only those two are copied into the other layout.
pub(super) fn line(ctx: &mut Ctx<'_>, fam: &Family, inv_m: &[Real], k: usize, j_lo: usize, j_hi: usize) {
    let (mlen, nlen, hs) = (fam.mlen, fam.nlen, fam.hs);
    // the ridges' line strides in this family's layout and in the other's (one slot after each
    // line's posts, so the post after any `P` has a ridge to read)
    let (ts, ts_oth) = (nlen + 1, mlen + 1);
    if fam.rows {
        fill_row(&ctx.src, fam, k, &mut ctx.h_rows[k * hs..k * hs + nlen]);
    } else {
        fill_column(&ctx.src, fam, k, ctx.h_cols, &mut ctx.filled);
    }
    let (h_maj, t_maj, t_oth) = if fam.rows {
        (&mut *ctx.h_rows, &mut *ctx.t_rows, &mut *ctx.t_cols)
    } else {
        (&mut *ctx.h_cols, &mut *ctx.t_cols, &mut *ctx.t_rows)
    };
    let h_maj = &*h_maj;
    let ans_maj = &mut ctx.codes[..nlen];
    let (span_lo, span_hi) = (j_lo, j_hi);
    let z = ctx.o.z;
    let dm = coord(k) - fam.om;
    let u = dm.abs();
    // the cells of this line within range
    let half = (ctx.max_d2 - dm * dm).sqrt();
    // (no range: the whole span)
    let (j_lo, j_hi) = if half == Real::INFINITY {
        (j_lo, j_hi)
    } else {
        (j_lo.max(index(ceil_fast(fam.on - half).max(0.0))), j_hi.min(index(floor_fast(fam.on + half))))
    };
    // the span's cells out of range keep the neutral ridge parameter 0.5 (a later line can read
    // them as posts; nothing is left from an earlier call)
    if half.is_nan() || j_lo > j_hi {
        t_maj[k * ts + span_lo..=k * ts + span_hi].fill(0.5);
        for j in [span_lo, span_hi] {
            t_oth[j * ts_oth + k] = 0.5;
        }
        return;
    }
    t_maj[k * ts + span_lo..k * ts + j_lo].fill(0.5);
    t_maj[k * ts + j_hi + 1..=k * ts + span_hi].fill(0.5);
    ctx.stats.propagated += j_hi - j_lo + 1;
    let cur_h = &h_maj[k * hs..k * hs + nlen];
    let eps = sight_line_margin(z);
    let (terrain, o, r0, c0, th) = (ctx.terrain, ctx.o, ctx.r0, ctx.c0, ctx.target_height);
    // the cell j of this line in the grid, and R3's own answer for it
    let cell = |j: usize| if fam.rows { (k + r0, j + c0) } else { (j + r0, k + c0) };
    let r3 = |(row, col): (usize, usize)| visible_r3(terrain, &o, row, col, terrain.at(row, col) as Real + th);
    if u <= NEAR {
        // near the eye: the exact horizon (a few crossings) and its ridge
        for j in j_lo..=j_hi {
            let (row, col) = cell(j);
            let zt = cur_h[j] + th;
            let (hx, tx) = exact_horizon(terrain, &o, row, col);
            let vis = if zt > hx + eps {
                true
            } else if zt < hx - eps || zt.is_nan() {
                false
            } else {
                r3((row, col))
            };
            // (no hidden flag: only the lines from SHADOW_FROM - 1 on carry them)
            t_maj[k * ts + j] = tx as f32;
            ans_maj[j] = code_of(vis);
        }
        ctx.stats.exact += j_hi - j_lo + 1;
    } else {
        // the previous major line, towards the eye, at major distance u - 1: the segment to a
        // cell of this line crosses it at t = (u - 1) / u
        let kp = if dm > 0.0 { k - 1 } else { k + 1 };
        let u_prev = u - 1.0;
        let inv_u = inv_m[k];
        let (p_scale, t_p) = (u * inv_m[kp], u_prev * inv_u);
        let (prev_t, cur_t) = if kp < k {
            let (lo, hi) = t_maj.split_at_mut(k * ts);
            (&lo[kp * ts..(kp + 1) * ts], &mut hi[..nlen])
        } else {
            let (lo, hi) = t_maj.split_at_mut(kp * ts);
            (&hi[..ts], &mut lo[k * ts..k * ts + nlen])
        };
        let n_last = coord(nlen - 1);
        let sign = dm.signum();
        let geo = LineGeo { h_maj, stride: hs, inv_m, om: fam.om, on: fam.on, sign, u, inv_u, n_last };
        // P's minor coordinate, affine in the cell's: np = j - (j - on) / u; it steps by
        // np_step < 1 from cell to cell, so its post and fraction can be carried along unless
        // the clamp at the box's edge is in play
        let (np_step, np0) = (1.0 - inv_u, fam.on * inv_u);
        let (np_first, np_last) = (coord(j_lo) * np_step + np0, coord(j_hi) * np_step + np0);
        let carried = np_first >= 0.0 && np_last <= n_last;
        // the ridge crossings can be carried while the eye's minor coordinate lies over the box
        let inside = fam.on >= 0.0 && fam.on <= n_last;
        let (a, f) = split(clamp0(np_first, n_last));
        let cells = LineCells {
            geo: &geo,
            prev_h: &h_maj[kp * hs..],
            prev_t,
            p_first: (a, f),
            p_minor: (np_step, np0),
            p_scale,
            t_p: t_p as f32,
            eps,
            target_height: th,
            // the major coordinate of a ridge at parameter t* of a post of the previous line
            ridge0: fam.om + 0.5,
            ridge_step: sign * u_prev,
            m_last: coord(mlen - 1),
            // (one line before the first that looks: it flags the hidden cells that one reads)
            shadows: u >= SHADOW_FROM - 1.0,
            j_lo,
        };
        let (mut exact, mut retested) = (0, 0);
        let mut tie = |j: usize| {
            exact += 1;
            r3(cell(j))
        };
        let span = j_lo..=j_hi;
        kernel::run(
            (carried, inside, th == 0.0),
            &cells,
            &cur_h[span.clone()],
            &mut cur_t[span.clone()],
            &mut ans_maj[span],
            &mut tie,
            &mut retested,
        );
        ctx.stats.exact += exact;
        ctx.stats.retested += retested;
    }
    for j in [span_lo, span_hi] {
        t_oth[j * ts_oth + k] = t_maj[k * ts + j];
    }
    write_answers(ctx, fam, k, j_lo, j_hi);
}

/// Copies the answers of the line's cells `j_lo..=j_hi` (in `ctx.codes`) that lie inside the
/// requested window into it.
fn write_answers(ctx: &mut Ctx<'_>, fam: &Family, k: usize, j_lo: usize, j_hi: usize) {
    let w = ctx.window;
    let (row0, col0) = (ctx.r0, ctx.c0);
    if fam.rows {
        let row = k + row0;
        let (c_lo, c_hi) = ((j_lo + col0).max(w.col0), (j_hi + col0).min(w.col_end() - 1));
        if row >= w.row0 && row < w.row_end() && c_lo <= c_hi {
            let at = (row - w.row0) * w.cols;
            ctx.out[at + c_lo - w.col0..=at + c_hi - w.col0].copy_from_slice(&ctx.codes[c_lo - col0..=c_hi - col0]);
        }
    } else {
        let col = k + col0;
        let (r_lo, r_hi) = ((j_lo + row0).max(w.row0), (j_hi + row0).min(w.row_end() - 1));
        if col >= w.col0 && col < w.col_end() && r_lo <= r_hi {
            // one window column: every w.cols-th byte from the first row's
            // (the first byte of each chunk, the last chunk ending there)
            let first = (r_lo - w.row0) * w.cols + col - w.col0;
            let column = &mut ctx.out[first..=first + (r_hi - r_lo) * w.cols];
            for (o, &code) in column.chunks_mut(w.cols).zip(&ctx.codes[r_lo - row0..=r_hi - row0]) {
                if let Some(o) = o.first_mut() {
                    *o = code;
                }
            }
        }
    }
}
