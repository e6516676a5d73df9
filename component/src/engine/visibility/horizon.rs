//! The production viewshed: a one-pass propagation over the window in order of distance from
//! the observer (in the spirit of Franklin's XDraw and Wang et al. 2000) that carries, instead
//! of an interpolated horizon, *where* each cell's horizon lies, and evaluates R3's own
//! crossings there for the cells behind it.
//!
//! # Algorithm
//!
//! For a target `T`, R3 asks whether any grid-line crossing of the segment from the eye to `T`
//! lies above the segment; in slope form, whether `Y(T)`, the maximum over the crossings of
//! `(h - z) / t` (`t` the crossing's parameter along the segment), exceeds `T`'s own height over
//! the eye. Let the major axis of `T` be the one along which it lies farther from the eye
//! (distance `u`). The segment crosses the previous major line (`u - 1`) at a point `P` between
//! two posts `a` and `b` of that line. Each answered cell keeps `t*`, the parameter of the
//! crossing that gave its horizon (its "ridge"). `T` evaluates exactly, on its own segment:
//!
//! * the crossing at `P` (R3's interpolation of `a` and `b`), and
//! * for each of `a` and `b`, the crossing with the major line nearest that post's ridge (at
//!   major distance `t* (u - 1)`): the ridge that hides the neighbours most likely hides `T`.
//!
//! The largest of these is `T`'s horizon estimate and its `t*` goes on to the cells behind.
//! Every term is one of R3's crossings of `T`'s own segment, so the estimate never exceeds
//! `Y(T)`: a cell answered hidden **is** hidden (exactly, up to a rounding margin whose ties go
//! to R3 itself); a visible answer can only be wrong where `T`'s ridge is none of its
//! neighbours', rare on terrain (the tests bound the share of such cells on the DEMs of
//! `tests/data` and the synthetic site, `BENCHMARKS.md` reports it; planes and bowls agree
//! exactly). Because a cell's neighbours are those its box holds, the answer for such a rare
//! cell can depend on the box the viewshed runs over; R3's never does.
//! Cells within 3 lines of the eye get their exact horizon (and ridge) from R3's crossings.
//! O(1) per cell: at most three crossings, no divisions, no float-to-int conversions.
//!
//! Cells are visited by growing a rectangle around the observer's cell one row or column at a
//! time, always the one nearest the eye, so every cell's `a` and `b` (strictly nearer along the
//! major axis) come first; the box's heights and ridges are held in both layouts so a row line
//! and a column line each read contiguous memory, each line copying into its layout, when it is
//! reached, only the heights its crossings can read (the disc's cells about once in all; no
//! copy or transpose of the whole box). The box holds heights over the eye as f64, so a
//! crossing neither converts nor subtracts. Lines that need no clamp at the box's edge (the
//! common case) run their own, non-inlined cell loop. Boxes under 48 x 48 cells go to the ray
//! sweep [`RayViewshed`]. All scratch lives in the struct: warmed up, [`Viewshed::compute`] does
//! not allocate.

use super::numeric::{ON_POST, ceil_fast, clamp0, floor_fast, sight_line_margin, split, strictly_between};
use super::rays::{RayViewshed, exact_r3};
use super::{SightOrigin, Viewshed, ViewshedRequest, Visibility, VisibilityError};
use crate::engine::grid::{CellWindow, Grid};
use crate::engine::math::Real;

/// Cells this close to the eye along their major axis are answered exactly (few crossings).
const NEAR: Real = 3.0;
/// Boxes of fewer cells than this (radius below about 24 cells, thin grids) go to the ray sweep
/// ([`RayViewshed`]), which agreed with R3 on every cell tested. The propagation would be faster
/// there but not exact (`BENCHMARKS.md` has both); small boxes (most overlays) keep the exact
/// answer.
const SMALL_BOX: usize = 48 * 48;
/// "No crossing" as a slope: below every real one, which is finite whatever the heights (a
/// finite value such as -1e30 would collide with the slopes of an eye that high).
const NONE: Real = Real::NEG_INFINITY;

/// Counters of the last [`ProductionViewshed::compute`] call, for tests and benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HorizonStats {
    /// cells whose horizon was propagated (in range, in the scratch box; 0 when a small box went
    /// to the ray sweep)
    pub propagated: usize,
    /// in-range cells of the window answered
    pub cells: usize,
    /// cells answered from their exact horizon (near the eye) or by R3 itself (a tie within
    /// rounding), window or not
    pub exact: usize,
}

/// The production viewshed (propagation of horizon ridges); see the module docs.
#[derive(Debug, Clone)]
pub struct ProductionViewshed {
    /// the viewshed for small boxes
    small: RayViewshed,
    /// the scratch box's heights over the eye (`h - z`, widened once: the loop neither converts
    /// nor subtracts), row-major (a row line is contiguous) and transposed (a column line is
    /// contiguous), so both families of lines read contiguous memory
    h_rows: Vec<Real>,
    h_cols: Vec<Real>,
    /// per cell of the scratch box: the parameter `t*` of its horizon's crossing, in both layouts
    t_rows: Vec<f32>,
    t_cols: Vec<f32>,
    /// one line's answer codes, before they go to the window
    codes: Vec<u8>,
    /// 1 / |col - eye col| for every box column, 1 / |row - eye row| for every box row
    inv_col: Vec<Real>,
    inv_row: Vec<Real>,
    stats: HorizonStats,
}

impl Default for ProductionViewshed {
    fn default() -> Self {
        Self::new()
    }
}

impl ProductionViewshed {
    /// A viewshed with empty scratch.
    pub fn new() -> Self {
        Self {
            small: RayViewshed::new(),
            h_rows: Vec::new(),
            h_cols: Vec::new(),
            t_rows: Vec::new(),
            t_cols: Vec::new(),
            codes: Vec::new(),
            inv_col: Vec::new(),
            inv_row: Vec::new(),
            stats: HorizonStats::default(),
        }
    }

    /// Counters of the last successful [`Viewshed::compute`] call.
    pub fn stats(&self) -> HorizonStats {
        self.stats
    }
}

/// One family of lines in box-local coordinates: the major axis is the one a line of cells is
/// perpendicular to (rows for row lines).
#[derive(Debug, Clone, Copy)]
struct Family {
    /// eye's major and minor coordinates (box-local, continuous)
    om: Real,
    on: Real,
    /// box lengths along the major and the minor axis
    mlen: usize,
    nlen: usize,
    /// are the lines rows (major axis = row axis)?
    rows: bool,
}

/// The scratch box and what every line needs.
struct Ctx<'a> {
    terrain: &'a Grid<f32>,
    /// the eye in grid coordinates (for the exact answers on the terrain)
    o: SightOrigin,
    /// the box's origin in the grid
    r0: usize,
    c0: usize,
    target_height: Real,
    max_d2: Real,
    src: Source<'a>,
    h_rows: &'a mut [Real],
    h_cols: &'a mut [Real],
    t_rows: &'a mut [f32],
    t_cols: &'a mut [f32],
    /// one line's answer codes (scratch)
    codes: &'a mut [u8],
    /// the requested window and where it receives the answers
    window: CellWindow,
    out: &'a mut [u8],
    stats: &'a mut HorizonStats,
}

/// [`ViewshedRequest::is_beyond`], the same arithmetic, with cheaper integer conversions.
#[inline(always)]
fn beyond(req: &ViewshedRequest, row: usize, col: usize) -> bool {
    let dr = Real::from(row as u32) - req.origin.row;
    let dc = Real::from(col as u32) - req.origin.col;
    dr * dr + dc * dc > req.max_distance_cells * req.max_distance_cells
}

/// The horizon height `Y` of the target (row, col): the maximum over R3's grid-line crossings
/// (the same crossings and interpolation as R3) of `(h - z) / t`, `t` the sight-line parameter;
/// the target is visible iff its height over the eye is at least this. [`NONE`] if there is no
/// crossing; and the parameter `t` of the crossing that gives it.
fn exact_horizon(terrain: &Grid<f32>, o: &SightOrigin, row: usize, col: usize) -> (Real, Real) {
    let data = terrain.data();
    let cols = terrain.cols();
    let (tr, tc) = (row as Real, col as Real);
    let (dr, dc) = (tr - o.row, tc - o.col);
    let last_row = (terrain.rows() - 1) as Real;
    let last_col = (cols - 1) as Real;
    let (mut best, mut best_t) = (NONE, 0.5);
    for k in strictly_between(o.col, tc) {
        let t = (k as Real - o.col) / dc;
        if t <= 0.0 || t >= 1.0 {
            continue;
        }
        let y = (o.row + t * dr).clamp(0.0, last_row);
        let r0 = y as usize;
        let f = y - r0 as Real;
        let a = data[r0 * cols + k as usize] as Real;
        let h = if f == 0.0 { a } else { a + f * (data[(r0 + 1) * cols + k as usize] as Real - a) };
        let v = (h - o.z) / t;
        if v > best {
            (best, best_t) = (v, t);
        }
    }
    for j in strictly_between(o.row, tr) {
        let t = (j as Real - o.row) / dr;
        if t <= 0.0 || t >= 1.0 {
            continue;
        }
        let x = (o.col + t * dc).clamp(0.0, last_col);
        let c0 = x as usize;
        let f = x - c0 as Real;
        let rs = j as usize * cols;
        let a = data[rs + c0] as Real;
        let h = if f == 0.0 { a } else { a + f * (data[rs + c0 + 1] as Real - a) };
        let v = (h - o.z) / t;
        if v > best {
            (best, best_t) = (v, t);
        }
    }
    (best, best_t)
}

/// The cells (box-local major `k`, minor `j_lo..=j_hi`, the growing rectangle's span) of one
/// new line: propagate and answer. `inv_m`: 1 / distance from the eye of every major box line.
///
/// A line's ridges are read by later lines of its own family, and by the other family only at
/// the span's two ends (a row added later lies beyond the rows every earlier column spans), so
/// only those two are copied into the other layout.
fn line(ctx: &mut Ctx<'_>, fam: &Family, inv_m: &[Real], k: usize, j_lo: usize, j_hi: usize) {
    let (mlen, nlen) = (fam.mlen, fam.nlen);
    let (h_maj, t_maj, t_oth) = if fam.rows {
        (&mut *ctx.h_rows, &mut *ctx.t_rows, &mut *ctx.t_cols)
    } else {
        (&mut *ctx.h_cols, &mut *ctx.t_cols, &mut *ctx.t_rows)
    };
    fill_line(&ctx.src, fam, k, &mut h_maj[k * nlen..(k + 1) * nlen]);
    let h_maj = &*h_maj;
    let ans_maj = &mut ctx.codes[..nlen];
    let (span_lo, span_hi) = (j_lo, j_hi);
    let z = ctx.o.z;
    let dm = k as Real - fam.om;
    let u = dm.abs();
    // the cells of this line within range
    let half = (ctx.max_d2 - dm * dm).sqrt();
    let j_lo = j_lo.max(ceil_fast(fam.on - half).max(0.0) as usize);
    let j_hi = j_hi.min(floor_fast(fam.on + half) as usize);
    // the span's cells out of range keep the neutral ridge parameter 0.5 (a later line can read
    // them as posts; nothing is left from an earlier call)
    if half.is_nan() || j_lo > j_hi {
        t_maj[k * nlen + span_lo..=k * nlen + span_hi].fill(0.5);
        for j in [span_lo, span_hi] {
            t_oth[j * mlen + k] = 0.5;
        }
        return;
    }
    t_maj[k * nlen + span_lo..k * nlen + j_lo].fill(0.5);
    t_maj[k * nlen + j_hi + 1..=k * nlen + span_hi].fill(0.5);
    ctx.stats.propagated += j_hi - j_lo + 1;
    let cur_h = &h_maj[k * nlen..(k + 1) * nlen];
    // the rounding margin of a comparison with the sight line
    let eps = sight_line_margin(z);
    if u <= NEAR {
        // near the eye: the exact horizon (a few crossings) and its ridge
        for j in j_lo..=j_hi {
            let (row, col) = if fam.rows { (k, j) } else { (j, k) };
            let (row, col) = (row + ctx.r0, col + ctx.c0);
            let zt = cur_h[j] + ctx.target_height;
            let (hx, tx) = exact_horizon(ctx.terrain, &ctx.o, row, col);
            let vis = if zt > hx + eps {
                true
            } else if zt < hx - eps || zt.is_nan() {
                false
            } else {
                exact_r3(ctx.terrain, &ctx.o, row, col, ctx.terrain.at(row, col) as Real + ctx.target_height)
            };
            ctx.stats.exact += 1;
            t_maj[k * nlen + j] = tx as f32;
            ans_maj[j] = code_of(vis);
        }
    } else {
        // the previous major line, towards the eye, at major distance u - 1: the segment to a
        // cell of this line crosses it at t = (u - 1) / u
        let kp = if dm > 0.0 { k - 1 } else { k + 1 };
        let u_prev = u - 1.0;
        let inv_u = inv_m[k];
        let (p_scale, t_p) = (u * inv_m[kp], u_prev * inv_u);
        let prev_h = &h_maj[kp * nlen..(kp + 1) * nlen];
        let (prev_t, cur_t) = if kp < k {
            let (lo, hi) = t_maj.split_at_mut(k * nlen);
            (&lo[kp * nlen..(kp + 1) * nlen], &mut hi[..nlen])
        } else {
            let (lo, hi) = t_maj.split_at_mut(kp * nlen);
            (&hi[..nlen], &mut lo[k * nlen..(k + 1) * nlen])
        };
        let n_last = (nlen - 1) as Real;
        let m_last = (mlen - 1) as Real;
        // the major coordinate of a ridge at parameter t* of a post of the previous line
        let sign = dm.signum();
        let (ridge0, ridge_step) = (fam.om + 0.5, sign * u_prev);
        // P's minor coordinate, affine in the cell's: np = j - (j - on) / u
        let (np_step, np0) = (1.0 - inv_u, fam.on * inv_u);
        let line_geo = LineGeo { h_maj, inv_m, nlen, om: fam.om, on: fam.on, sign, u, inv_u, n_last };
        // P's minor coordinate steps by np_step < 1 from cell to cell: its post and fraction are
        // carried along (recomputed per cell where the clamp at the box's edge is in play)
        let (np_first, np_last) = (j_lo as Real * np_step + np0, j_hi as Real * np_step + np0);
        let carried = np_first >= 0.0 && np_last <= n_last;
        let (mut a, mut f) = split(clamp0(np_first, n_last));
        // the ridge lines of the last cells (cells in a row mostly share them)
        let (mut last_t, mut last_ridge) = (f32::NAN, Ridge::NONE);
        // and the last b's that was not a's (the next cell's a, mostly)
        let (mut b_t, mut b_ridge) = (f32::NAN, Ridge::NONE);
        // where the last cell's segment crossed that line (carried while the eye's minor
        // coordinate lies over the box, so no crossing needs the edge clamp)
        let inside = fam.on >= 0.0 && fam.on <= n_last;
        let (mut rr, mut rg) = (0usize, 0.0);
        let mut jf = j_lo as Real;
        let cells = cur_h[j_lo..=j_hi].iter().zip(cur_t[j_lo..=j_hi].iter_mut()).zip(ans_maj[j_lo..=j_hi].iter_mut());
        if carried && inside && np_last < n_last - 0.5 {
            // the common case, no crossing near the box's edge
            let fast = FastLine {
                geo: &line_geo,
                // (P's post a stays below the line's last post, so a + 1 is on the line)
                prev_h: &h_maj[kp * nlen + a..],
                prev_t: &prev_t[a..],
                f,
                np_step,
                p_scale,
                t_p: t_p as f32,
                eps,
                target_height: ctx.target_height,
                ridge0,
                ridge_step,
                m_last,
                j_lo,
            };
            let (terrain, o, r0, c0, th) = (ctx.terrain, ctx.o, ctx.r0, ctx.c0, ctx.target_height);
            let exact = &mut ctx.stats.exact;
            let mut tie = |j: usize| {
                *exact += 1;
                let (row, col) = if fam.rows { (k + r0, j + c0) } else { (j + r0, k + c0) };
                exact_r3(terrain, &o, row, col, terrain.at(row, col) as Real + th)
            };
            let cells = (&cur_h[j_lo..=j_hi], &mut cur_t[j_lo..=j_hi], &mut ans_maj[j_lo..=j_hi]);
            if th == 0.0 {
                fast_cells::<true>(&fast, cells.0, cells.1, cells.2, &mut tie);
            } else {
                fast_cells::<false>(&fast, cells.0, cells.1, cells.2, &mut tie);
            }
        } else {
            for (j, ((&hq, t_out), code_out)) in (j_lo..).zip(cells) {
                let dn = jf - fam.on;
                let zt = hq + ctx.target_height;
                // the crossing at P, between posts a and a + 1 of the previous line
                if !carried {
                    (a, f) = split(clamp0(jf * np_step + np0, n_last));
                }
                jf += 1.0;
                let ha = prev_h[a];
                let hp = if f < ON_POST { ha } else { ha + f * (prev_h[a + 1] - ha) };
                // (an unknown post never blocks: a NaN compares false)
                let yp = p_scale * hp;
                let mut best = if yp > NONE { yp } else { NONE };
                let mut best_t = t_p;
                // the crossings of this cell's own segment with the major lines nearest the ridges of
                // a and b (one line when they share it)
                let t_a = prev_t[a];
                if t_a != last_t {
                    last_t = t_a;
                    // (mostly the last cell's b: a moved on to it)
                    last_ridge = if t_a == b_t {
                        b_ridge
                    } else {
                        let (ka, _) = split(clamp0(ridge0 + ridge_step * t_a as Real, m_last));
                        Ridge::of_line(&line_geo, ka)
                    };
                    (rr, rg) = split(clamp0(fam.on + last_ridge.t * dn, n_last));
                } else if inside {
                    // the same line as the last cell's: its crossing moved on by t
                    rg += last_ridge.t;
                    if rg >= 1.0 {
                        rg -= 1.0;
                        rr += 1;
                    }
                } else {
                    (rr, rg) = split(clamp0(fam.on + last_ridge.t * dn, n_last));
                }
                if last_ridge.between {
                    let i = last_ridge.line * nlen + rr;
                    let h0 = h_maj[i];
                    let h = if rg < ON_POST { h0 } else { h0 + rg * (h_maj[i + 1] - h0) };
                    let v = h * last_ridge.scale;
                    if v > best {
                        (best, best_t) = (v, last_ridge.t);
                    }
                }
                if f >= ON_POST {
                    let t_b = prev_t[a + 1];
                    if t_b != t_a {
                        if t_b != b_t {
                            b_t = t_b;
                            let (kb, _) = split(clamp0(ridge0 + ridge_step * t_b as Real, m_last));
                            b_ridge = Ridge::of_line(&line_geo, kb);
                        }
                        if b_ridge.line != last_ridge.line {
                            let v = b_ridge.crossing(&line_geo, dn);
                            if v > best {
                                (best, best_t) = (v, b_ridge.t);
                            }
                        }
                    }
                }
                if carried {
                    f += np_step;
                    if f >= 1.0 {
                        f -= 1.0;
                        a += 1;
                    }
                }
                // (an unknown target compares false: hidden; its ridge still serves the cells behind)
                let mut visible = zt > best + eps;
                if (zt - best).abs() <= eps {
                    // within rounding of the sight line: R3's own arithmetic decides
                    ctx.stats.exact += 1;
                    let (row, col) = if fam.rows { (k, j) } else { (j, k) };
                    let (row, col) = (row + ctx.r0, col + ctx.c0);
                    visible =
                        exact_r3(ctx.terrain, &ctx.o, row, col, ctx.terrain.at(row, col) as Real + ctx.target_height);
                }
                *t_out = best_t as f32;
                *code_out = code_of(visible);
            }
        }
    }
    for j in [span_lo, span_hi] {
        t_oth[j * mlen + k] = t_maj[k * nlen + j];
    }
    // the answers of the cells inside the requested window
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

/// What [`fast_cells`] needs of a line besides its cells.
struct FastLine<'a> {
    geo: &'a LineGeo<'a>,
    /// the previous line's heights and ridges from the first cell's post `a` on
    prev_h: &'a [Real],
    prev_t: &'a [f32],
    /// the first cell's fraction of P between posts `a` and `a + 1`, and its step per cell
    f: Real,
    np_step: Real,
    /// P's factor from height to slope and its parameter
    p_scale: Real,
    t_p: f32,
    eps: Real,
    target_height: Real,
    /// the major coordinate of a post's ridge: `ridge0 + ridge_step * t*` (floor)
    ridge0: Real,
    ridge_step: Real,
    m_last: Real,
    /// the first cell's minor coordinate
    j_lo: usize,
}

/// The cell loop of [`line`] for a line none of whose crossings needs the clamp at the box's
/// edge (the eye's minor coordinate lies over the box and P before the previous line's last
/// post): the same crossings and the same arithmetic as the general loop there, its edge cases
/// folded away, P's posts and the ridge line read through slices that move on with them. Kept
/// out of line so that its register allocation does not depend on the code around it. `tie`
/// answers a cell within rounding of the sight line (R3 itself).
#[inline(never)]
fn fast_cells<const ON_GROUND: bool>(
    p: &FastLine<'_>,
    cur_h: &[Real],
    cur_t: &mut [f32],
    codes: &mut [u8],
    tie: &mut dyn FnMut(usize) -> bool,
) {
    let g = p.geo;
    let (on, n_last, nlen, h_maj) = (g.on, g.n_last, g.nlen, g.h_maj);
    let (eps, th, t_p32, p_scale, np_step) = (p.eps, p.target_height, p.t_p, p.p_scale, p.np_step);
    let mut f = p.f;
    let (mut pa, mut ta) = (p.prev_h, p.prev_t);
    // the ridge lines of the last cells (cells in a row mostly share them), and the last b's
    // that was not a's (the next cell's a, mostly)
    // (ridge parameters are positive, never NaN: they compare as their bits, a NaN's for none)
    let (mut last_t, mut last_ridge) = (u32::MAX, Ridge::NONE);
    let (mut b_t, mut b_ridge) = (u32::MAX, Ridge::NONE);
    let t_p32 = t_p32.to_bits();
    // where the last cell's segment crossed that line: the ridge line from the crossing's post
    // on (empty: no crossing) and the fraction
    let mut rw: &[Real] = &[];
    let mut rg = 0.0;
    let cells = cur_h.iter().zip(cur_t.iter_mut()).zip(codes.iter_mut());
    for (j, ((&hq, t_out), code_out)) in (p.j_lo..).zip(cells) {
        // (a target height of 0 adds nothing: the same comparisons)
        let zt = if ON_GROUND { hq } else { hq + th };
        let (&[ha, hb, ..], &[t_a, t_b, ..]) = (pa, ta) else {
            unreachable!("P lies before the previous line's last post")
        };
        let (t_a, t_b) = (t_a.to_bits(), t_b.to_bits());
        let hp = if f < ON_POST { ha } else { ha + f * (hb - ha) };
        let yp = p_scale * hp;
        let mut best = if yp > NONE { yp } else { NONE };
        let mut best_t = t_p32;
        if t_a != last_t {
            last_t = t_a;
            last_ridge = if t_a == b_t {
                b_ridge
            } else {
                let (ka, _) = split(clamp0(p.ridge0 + p.ridge_step * f32::from_bits(t_a) as Real, p.m_last));
                Ridge::of_line(g, ka)
            };
            let rr;
            (rr, rg) = split(clamp0(on + last_ridge.t * (Real::from(j as u32) - on), n_last));
            rw = if last_ridge.between { &h_maj[last_ridge.line * nlen + rr..] } else { &[] };
        } else {
            rg += last_ridge.t;
            if rg >= 1.0 {
                rg -= 1.0;
                rw = rw.get(1..).unwrap_or_default();
            }
        }
        if let &[h0, h1, ..] = rw {
            let h = if rg < ON_POST { h0 } else { h0 + rg * (h1 - h0) };
            let v = h * last_ridge.scale;
            if v > best {
                (best, best_t) = (v, last_ridge.t32.to_bits());
            }
        }
        if f >= ON_POST && t_b != t_a {
            if t_b != b_t {
                b_t = t_b;
                let (kb, _) = split(clamp0(p.ridge0 + p.ridge_step * f32::from_bits(t_b) as Real, p.m_last));
                b_ridge = Ridge::of_line(g, kb);
            }
            if b_ridge.line != last_ridge.line {
                let v = b_ridge.crossing(g, Real::from(j as u32) - on);
                if v > best {
                    (best, best_t) = (v, b_ridge.t32.to_bits());
                }
            }
        }
        f += np_step;
        if f >= 1.0 {
            f -= 1.0;
            (pa, ta) = (&pa[1..], &ta[1..]);
        }
        let mut visible = zt > best + eps;
        if (zt - best).abs() <= eps {
            visible = tie(j);
        }
        *t_out = f32::from_bits(best_t);
        *code_out = code_of(visible);
    }
}

/// Where the box's heights come from.
#[derive(Clone, Copy)]
struct Source<'a> {
    terrain: &'a Grid<f32>,
    /// the box's origin in the grid
    r0: usize,
    c0: usize,
    /// the eye's height
    z: Real,
    /// the squared range (cells), a little beyond it for rounding
    max_d2: Real,
}

/// Copies into `dst` (box line `k` of family `fam`, in its layout) the heights over the eye that
/// any crossing can read on that line: a target's segment crosses a line at major distance `e`
/// within `e` of the eye's minor coordinate (the cells a line spans lie within its own distance
/// along the minor axis: the rectangle grows nearest first), and within the range's chord there
/// (the segment lies in the disc); one post more for the interpolation, one for rounding.
/// The rest of the line is never read, so it is not copied.
fn fill_line(src: &Source<'_>, fam: &Family, k: usize, dst: &mut [Real]) {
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

/// What a ridge crossing of one line's cells needs.
struct LineGeo<'a> {
    /// the family's heights, lines of constant major coordinate
    h_maj: &'a [Real],
    inv_m: &'a [Real],
    nlen: usize,
    om: Real,
    on: Real,
    /// direction of the line from the eye along the major axis
    sign: Real,
    /// the line's major distance from the eye, and its inverse
    u: Real,
    inv_u: Real,
    n_last: Real,
}

/// A major line between the eye and a line of cells, as the cells' segments cross it.
#[derive(Clone, Copy)]
struct Ridge {
    /// the line's index (box-local major coordinate)
    line: usize,
    /// does it lie strictly between the eye and the cells?
    between: bool,
    /// the segments' parameter there, and the factor from a height over the eye to a slope
    t: Real,
    scale: Real,
    /// `t` as stored for the cells behind
    t32: f32,
}

impl Ridge {
    const NONE: Ridge = Ridge { line: usize::MAX, between: false, t: 0.5, scale: 0.0, t32: 0.5 };

    /// Major line `line` for the cells of the line described by `g`.
    #[inline(always)]
    fn of_line(g: &LineGeo<'_>, line: usize) -> Ridge {
        let e = (line as Real - g.om) * g.sign;
        if e > 0.0 && e < g.u {
            let t = e * g.inv_u;
            Ridge { line, between: true, t, scale: g.u * g.inv_m[line], t32: t as f32 }
        } else {
            Ridge { line, between: false, ..Ridge::NONE }
        }
    }

    /// The crossing of a cell's own segment (minor offset `dn` from the eye) with this line: its
    /// horizon height `(h - z) / t`; [`NONE`] when the line is not between (NaN when a post it
    /// uses is unknown, which compares false).
    #[inline(always)]
    fn crossing(&self, g: &LineGeo<'_>, dn: Real) -> Real {
        if !self.between {
            return NONE;
        }
        let (r, f) = split(clamp0(g.on + self.t * dn, g.n_last));
        let i = self.line * g.nlen + r;
        let h0 = g.h_maj[i];
        let h = if f == 0.0 { h0 } else { h0 + f * (g.h_maj[i + 1] - h0) };
        h * self.scale
    }
}

/// The columns of the window's row `r` within range, as an inclusive run (`None`: none): the
/// disc's chord, its ends moved to where [`ViewshedRequest::is_beyond`] changes.
fn in_range_run(req: &ViewshedRequest, r: usize) -> Option<(usize, usize)> {
    let w = req.window;
    let (first, last) = (w.col0, w.col_end() - 1);
    let (lo, hi) = if req.max_distance_cells.is_finite() {
        let dr = Real::from(r as u32) - req.origin.row;
        let half2 = req.max_distance_cells * req.max_distance_cells - dr * dr;
        if half2 < 0.0 {
            return None;
        }
        let half = half2.sqrt();
        let lo = ceil_fast(req.origin.col - half).max(first as Real);
        let hi = floor_fast(req.origin.col + half).min(last as Real);
        if lo > hi {
            // the chord misses every column of the window (up to rounding, settled below)
            let c = (req.origin.col.round().max(first as Real) as usize).min(last);
            (c, c)
        } else {
            (lo as usize, hi as usize)
        }
    } else {
        (first, last)
    };
    let (mut lo, mut hi) = (lo, hi);
    // settle the ends: is_beyond grows with the distance from the eye's column
    while lo > first && !beyond(req, r, lo - 1) {
        lo -= 1;
    }
    while hi < last && !beyond(req, r, hi + 1) {
        hi += 1;
    }
    while lo <= hi && beyond(req, r, lo) {
        lo += 1;
    }
    while hi >= lo && beyond(req, r, hi) {
        if hi == 0 {
            return None;
        }
        hi -= 1;
    }
    (lo <= hi).then_some((lo, hi))
}

/// The code of a visible / hidden answer.
#[inline(always)]
fn code_of(visible: bool) -> u8 {
    if visible { Visibility::Visible.code() } else { Visibility::Hidden.code() }
}

impl Viewshed for ProductionViewshed {
    fn name(&self) -> &'static str {
        "horizon"
    }

    fn compute(&mut self, terrain: &Grid<f32>, req: &ViewshedRequest, out: &mut [u8]) -> Result<(), VisibilityError> {
        req.check(terrain, out.len())?;
        let w = req.window;
        let o = req.origin;
        let in_range = req.in_range_window();
        let Some(iw) = in_range else {
            out.fill(Visibility::Beyond.code());
            self.stats = HorizonStats::default();
            return Ok(());
        };
        let (rows, cols) = (terrain.rows(), terrain.cols());
        // the observer's cell (inside: checked); the box: the in-range cells, the eye's cell and
        // its neighbours (a crossing next to the eye can interpolate from them)
        let (orc, occ) = req.eye_cell(terrain);
        let r0 = iw.row0.min(orc.saturating_sub(1));
        let c0 = iw.col0.min(occ.saturating_sub(1));
        let r1 = (iw.row_end() - 1).max((orc + 1).min(rows - 1));
        let c1 = (iw.col_end() - 1).max((occ + 1).min(cols - 1));
        let b = CellWindow { row0: r0, col0: c0, rows: r1 - r0 + 1, cols: c1 - c0 + 1 };
        if b.len() < SMALL_BOX {
            self.small.compute(terrain, req, out)?;
            let st = self.small.stats();
            self.stats = HorizonStats { propagated: 0, cells: st.cells, exact: st.exact };
            return Ok(());
        }
        let (br, bc) = (b.rows, b.cols);
        // the box's heights (over the eye) and ridges in both layouts; each line fills what is
        // read of it when it is reached, so nothing here is initialised
        // (one post of padding: a crossing's post pair can start at the last post)
        for v in [&mut self.h_rows, &mut self.h_cols] {
            if v.len() < b.len() + 1 {
                v.resize(b.len() + 1, 0.0);
            }
        }
        for t in [&mut self.t_rows, &mut self.t_cols] {
            if t.len() < b.len() {
                t.resize(b.len(), 0.5);
            }
        }
        self.codes.resize(br.max(bc), 0);
        // the eye in box-local coordinates
        let (orow, ocol) = (o.row - r0 as Real, o.col - c0 as Real);
        self.inv_col.clear();
        self.inv_col.extend((0..bc).map(|c| 1.0 / (c as Real - ocol).abs()));
        self.inv_row.clear();
        self.inv_row.extend((0..br).map(|r| 1.0 / (r as Real - orow).abs()));
        self.stats = HorizonStats::default();
        // a little beyond the range, for rounding
        let md = req.max_distance_cells;
        let max_d2 = if md.is_finite() { (md + 1e-6) * (md + 1e-6) } else { Real::INFINITY };

        let col_lines = Family { om: ocol, on: orow, mlen: bc, nlen: br, rows: false };
        let row_lines = Family { om: orow, on: ocol, mlen: br, nlen: bc, rows: true };
        {
            let mut ctx = Ctx {
                terrain,
                o,
                r0,
                c0,
                target_height: req.target_height,
                max_d2,
                src: Source { terrain, r0, c0, z: o.z, max_d2 },
                h_rows: &mut self.h_rows[..b.len() + 1],
                h_cols: &mut self.h_cols[..b.len() + 1],
                t_rows: &mut self.t_rows[..b.len()],
                t_cols: &mut self.t_cols[..b.len()],
                codes: &mut self.codes,
                window: w,
                out: &mut *out,
                stats: &mut self.stats,
            };
            let (inv_col, inv_row) = (&self.inv_col, &self.inv_row);
            // the eye's own cell, then grow the rectangle [rlo, rhi] x [clo, chi] (box-local) by
            // the row or column nearest the eye
            let (orc, occ) = (orc - r0, occ - c0);
            // the eye's row is no row line (the rectangle starts with it), but row lines' ridges
            // can lie on it
            fill_line(&ctx.src, &row_lines, orc, &mut ctx.h_rows[orc * bc..(orc + 1) * bc]);
            line(&mut ctx, &col_lines, inv_col, occ, orc, orc);
            let (mut rlo, mut rhi, mut clo, mut chi) = (orc, orc, occ, occ);
            let max_d = if md.is_finite() { md + 1e-6 } else { Real::INFINITY };
            loop {
                let dist = |v: usize, ov: Real| (v as Real - ov).abs();
                let mut best = (Real::INFINITY, 4u8);
                if rlo > 0 {
                    best = (dist(rlo - 1, orow), 0);
                }
                if rhi + 1 < br && dist(rhi + 1, orow) < best.0 {
                    best = (dist(rhi + 1, orow), 1);
                }
                if clo > 0 && dist(clo - 1, ocol) < best.0 {
                    best = (dist(clo - 1, ocol), 2);
                }
                if chi + 1 < bc && dist(chi + 1, ocol) < best.0 {
                    best = (dist(chi + 1, ocol), 3);
                }
                if best.1 == 4 || best.0 > max_d {
                    break;
                }
                match best.1 {
                    0 => {
                        rlo -= 1;
                        line(&mut ctx, &row_lines, inv_row, rlo, clo, chi);
                    }
                    1 => {
                        rhi += 1;
                        line(&mut ctx, &row_lines, inv_row, rhi, clo, chi);
                    }
                    2 => {
                        clo -= 1;
                        line(&mut ctx, &col_lines, inv_col, clo, rlo, rhi);
                    }
                    _ => {
                        chi += 1;
                        line(&mut ctx, &col_lines, inv_col, chi, rlo, rhi);
                    }
                }
            }
        }
        // the propagation wrote every in-range cell of the window; Beyond around each row's
        // in-range run (its ends settled by `is_beyond` itself, so they match every other
        // viewshed to the cell)
        let beyond = Visibility::Beyond.code();
        for (wi, r) in (w.row0..w.row_end()).enumerate() {
            let row_out = &mut out[wi * w.cols..(wi + 1) * w.cols];
            let Some((c_lo, c_hi)) = in_range_run(req, r) else {
                row_out.fill(beyond);
                continue;
            };
            row_out[..c_lo - w.col0].fill(beyond);
            row_out[c_hi + 1 - w.col0..].fill(beyond);
            self.stats.cells += c_hi - c_lo + 1;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_is_floor_and_fraction() {
        for x in [0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 7.999999, 8.0, 123.456, 1e6 + 0.5, 4095.0] {
            let (a, f) = split(x);
            assert_eq!(a as Real, x.floor(), "{x}");
            assert_eq!(f, x - x.floor(), "{x}");
        }
        assert_eq!(clamp0(-0.3, 5.0), 0.0);
        assert_eq!(clamp0(7.0, 5.0), 5.0);
        assert_eq!(clamp0(2.5, 5.0), 2.5);
    }

    #[test]
    fn the_fast_floor_and_ceil_are_the_library_ones() {
        let mut xs = vec![0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.5, -2.5, 3.0, 1e-300, -1e-300, 0.49999999999999994];
        xs.extend([4503599627370495.5, 2251799813685247.5, -2251799813685247.5, 1e300, -1e300]);
        xs.extend([Real::INFINITY, Real::NEG_INFINITY, 123456.789, -98765.4321, 7.0 - 1e-15, -7.0 + 1e-15]);
        xs.extend((0..2000).map(|i| (i as Real - 1000.0) * 0.37 + 0.001 * (i % 7) as Real));
        // (equal values; a zero's sign can differ, which no use of theirs sees)
        for x in xs {
            assert_eq!(floor_fast(x), x.floor(), "floor {x}");
            assert_eq!(ceil_fast(x), x.ceil(), "ceil {x}");
        }
        assert!(floor_fast(Real::NAN).is_nan() && ceil_fast(Real::NAN).is_nan());
        let req = ViewshedRequest {
            origin: SightOrigin { row: 10.3, col: 7.6, z: 0.0 },
            target_height: 0.0,
            max_distance_cells: 5.5,
            window: CellWindow { row0: 0, col0: 0, rows: 30, cols: 30 },
        };
        for (r, c) in (0..30).flat_map(|r| (0..30).map(move |c| (r, c))) {
            assert_eq!(beyond(&req, r, c), req.is_beyond(r, c), "({r}, {c})");
        }
    }

    /// Fills the scratch with `h` heights and `t` ridges, as a previous call could leave it.
    fn poison(v: &mut ProductionViewshed, h: Real, t: f32) {
        const LEN: usize = 400 * 400 + 1;
        (v.h_rows, v.h_cols) = (vec![h; LEN], vec![h; LEN]);
        (v.t_rows, v.t_cols) = (vec![t; LEN], vec![t; LEN]);
    }

    #[test]
    fn nothing_is_read_from_an_earlier_call() {
        // Each line copies only the heights its crossings can read and writes the ridges of its
        // whole span, nothing is initialised per call: scratch full of heights far above (below)
        // the eye and of other ridges must not change a single answer, for observers in the
        // middle and at the edges (the clamped crossings) of the grid, with and without a range.
        use crate::engine::terrain::SyntheticSite;
        let t = SyntheticSite::parse("synthetic:craters?seed=3&size=150&cell=0.5").expect("spec").generate();
        let g = t.geometry();
        let mut cases = 0;
        for (row, col) in [(75.3, 74.8), (0.2, 60.0), (149.4, 3.7), (40.0, 149.45), (10.5, 0.0), (120.0, 130.0)] {
            let p = crate::engine::math::Point2::new(g.origin_x + (col + 0.5) * 0.5, g.origin_y - (row + 0.5) * 0.5);
            let origin = SightOrigin::standing_at(&t, &p, 1.5).expect("observer");
            for range in [30.0, 70.0, Real::INFINITY] {
                let window =
                    if range.is_finite() { g.window_within(&p, range * 0.5).expect("window") } else { g.full_window() };
                let req = ViewshedRequest { origin, target_height: 0.0, max_distance_cells: range, window };
                let mut fresh = vec![9u8; window.len()];
                let mut h = ProductionViewshed::new();
                h.compute(&t, &req, &mut fresh).expect("valid");
                if h.stats().propagated == 0 {
                    // (a small box, answered by the ray sweep)
                    continue;
                }
                for (hp, tp) in [(1e6, 0.97), (Real::NAN, 0.03), (-1e6, 0.5)] {
                    poison(&mut h, hp, tp);
                    let mut out = vec![9u8; window.len()];
                    h.compute(&t, &req, &mut out).expect("valid");
                    assert!(out == fresh, "observer ({row}, {col}), range {range}, scratch {hp} / {tp}");
                    cases += 1;
                }
            }
        }
        assert_eq!(cases, 42, "cases propagated");
    }
}
