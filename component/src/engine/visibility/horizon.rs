//! The production viewshed: a one-pass horizon propagation over the window in order of distance
//! from the observer (in the spirit of Wang et al. 2000 and Franklin's XDraw) with R3's terrain
//! model, and the exact R3 test wherever the propagated estimate leaves the answer open.
//!
//! # Algorithm
//!
//! For a cell `T` let `Y(T)` be the *horizon height* over the eye at `T`: the maximum over R3's
//! grid-line crossings of `(h - z) / t` (`t` the crossing's sight-line parameter). `T` is visible
//! iff its own height over the eye is at least `Y(T)`. Let the major axis of `T` be the one along
//! which it lies farther from the eye (distance `u`). The sight line crosses the previous major
//! line (at `u - 1`, `t = (u - 1) / u`) at a point `P` between two posts `a` and `b` of that line
//! (fraction `f`), and no minor line between `P` and `T`. So `Y(T) = u / (u - 1) · max(h(P) - z,
//! Y(P))`, where `h(P)` is R3's interpolation of the posts of `a` and `b` (exact), and `Y(P)`,
//! the crossings before `P`, is estimated by interpolating `Y(a)` and `Y(b)` at `f` (exact on a
//! plane, where `Y` is linear along the line). The crossing with the minor line just before `P`
//! is evaluated exactly too. O(1) per cell, no square roots or divisions.
//!
//! Cells are visited by growing a rectangle around the observer's cell one row or column at a
//! time, always the one nearest the eye, so every cell's `a` and `b` (strictly nearer along the
//! major axis) come first; the cells of a new column are column-major, those of a new row
//! row-major. The estimate's error is taken as `κ` times the bend of `Y` along the previous line
//! (a second difference through `a` and `b`); a cell whose height is within that (plus a rounding
//! margin) of its estimate, and every cell within 3 cells of the eye, gets R3's exact
//! answer, which also corrects its `Y` (visible: at most its height; hidden: above it).
//!
//! The error term is calibrated, not a bound: on planes and convex terrain the answer equals R3
//! (tests), on the real DEMs in `shared/data` it agrees with R3 on more than 99.7 % of the cells
//! (figures in the tests and `BENCHMARKS.md`). Boxes under 48 x 48 cells go to the ray
//! sweep [`RayViewshed`]. All scratch lives in the struct: warmed up, [`Viewshed::compute`] does
//! not allocate.

use super::sweep::{RayViewshed, exact_r3};
use super::walk::{BlockMax, Walk, clamp0, split};
use super::{SightOrigin, Viewshed, ViewshedRequest, Visibility, VisibilityError};
use crate::engine::grid::{CellWindow, Grid};
use crate::engine::math::Real;

/// Error of an interpolated horizon per unit of the horizon's bend (see the module docs).
const KAPPA: Real = 2.0;
/// Cells this close to the eye along their major axis are answered exactly (few crossings).
const NEAR: Real = 3.0;
/// Boxes of fewer cells than this (radius below about 24 cells, thin grids) go to the ray sweep
/// ([`RayViewshed`]), which is exact there and not slower at that size.
const SMALL_BOX: usize = 48 * 48;
/// "No crossing" as a slope: far below any real one, and finite so interpolation stays finite.
const NONE: Real = -1e30;

/// Counters of the last [`HorizonViewshed::compute`] call, for tests and benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HorizonStats {
    /// cells whose horizon was propagated (in range, in the scratch box; 0 when a small box went
    /// to the ray sweep)
    pub propagated: usize,
    /// in-range cells of the window answered
    pub cells: usize,
    /// cells answered by an exact R3 walk (near the eye or uncertain), window or not
    pub exact: usize,
    /// of those, the walks that met a crossing within rounding of the sight line and so were
    /// repeated with R3's own arithmetic
    pub ties: usize,
}

/// The production viewshed (horizon propagation with R3 refinement); see the module docs.
#[derive(Debug, Clone)]
pub struct HorizonViewshed {
    kappa: Real,
    /// the viewshed for small boxes
    small: RayViewshed,
    /// the scratch box's heights, row-major (a row line is contiguous) and transposed (a column
    /// line is contiguous), so both families of lines read contiguous memory
    h_rows: Vec<f32>,
    h_cols: Vec<f32>,
    /// the estimates of the horizon height `Y`, in both layouts
    y_rows: Vec<Real>,
    y_cols: Vec<Real>,
    /// per cell of the scratch box: the answer code, row-major for the cells of row lines and
    /// transposed for those of column lines (0, hidden, where the other family answers)
    ans_rows: Vec<u8>,
    ans_cols: Vec<u8>,
    /// block maxima of the box's heights, for the exact walks
    blocks: BlockMax,
    /// 1 / |col - eye col| for every box column, 1 / |row - eye row| for every box row
    inv_col: Vec<Real>,
    inv_row: Vec<Real>,
    stats: HorizonStats,
}

impl Default for HorizonViewshed {
    fn default() -> Self {
        Self::new()
    }
}

impl HorizonViewshed {
    /// A viewshed with empty scratch.
    pub fn new() -> Self {
        Self::with_kappa(KAPPA)
    }

    /// A viewshed with another widening factor `κ` (>= 0; 0 trusts the plain interpolation more,
    /// larger values re-test more cells exactly). For experiments.
    pub fn with_kappa(kappa: Real) -> Self {
        Self {
            kappa: kappa.max(0.0),
            small: RayViewshed::new(),
            h_rows: Vec::new(),
            h_cols: Vec::new(),
            y_rows: Vec::new(),
            y_cols: Vec::new(),
            ans_rows: Vec::new(),
            ans_cols: Vec::new(),
            blocks: BlockMax::default(),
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
    /// the eye in grid coordinates (for the exact walks on the terrain)
    o: SightOrigin,
    /// the box's origin in the grid
    r0: usize,
    c0: usize,
    target_height: Real,
    max_d2: Real,
    kappa: Real,
    walk: Walk<'a>,
    y_rows: &'a mut [Real],
    y_cols: &'a mut [Real],
    ans_rows: &'a mut [u8],
    ans_cols: &'a mut [u8],
    stats: &'a mut HorizonStats,
}

/// Integers strictly between `a` and `b`, as a half-open range.
#[inline(always)]
fn strictly_between(a: Real, b: Real) -> std::ops::Range<i64> {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    (lo.floor() as i64 + 1)..(hi.ceil() as i64)
}

/// The horizon height `Y` of the target (row, col): the maximum over R3's grid-line crossings
/// (the same crossings and interpolation as R3) of `(h - z) / t`, `t` the sight-line parameter;
/// the target is visible iff its height over the eye is at least this. [`NONE`] if there is no
/// crossing.
fn exact_horizon(terrain: &Grid<f32>, o: &SightOrigin, row: usize, col: usize) -> Real {
    let data = terrain.data();
    let cols = terrain.cols();
    let (tr, tc) = (row as Real, col as Real);
    let (dr, dc) = (tr - o.row, tc - o.col);
    let last_row = (terrain.rows() - 1) as Real;
    let last_col = (cols - 1) as Real;
    let mut best = NONE;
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
        best = fmax((h - o.z) / t, best);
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
        best = fmax((h - o.z) / t, best);
    }
    best
}

/// Maximum of two numbers where `b` is never NaN: a NaN `a` gives `b`.
#[inline(always)]
fn fmax(a: Real, b: Real) -> Real {
    if a > b { a } else { b }
}

/// The cells (box-local major `k`, minor `j_lo..=j_hi`, the growing rectangle's span) of one
/// new line: propagate and answer. `inv_m` / `inv_n`: 1 / distance from the eye of every major /
/// minor box line.
///
/// A line's estimates are read by later lines of its own family, and by the other family only at
/// the span's two ends (a row added later lies beyond the rows every earlier column spans), so
/// only those two are copied into the other layout.
fn line(ctx: &mut Ctx<'_>, fam: &Family, inv_m: &[Real], inv_n: &[Real], k: usize, j_lo: usize, j_hi: usize) {
    let (mlen, nlen) = (fam.mlen, fam.nlen);
    let walk = ctx.walk;
    let (h_maj, y_maj, y_oth, ans_maj) = if fam.rows {
        (walk.h_rows, &mut *ctx.y_rows, &mut *ctx.y_cols, &mut ctx.ans_rows[k * nlen..(k + 1) * nlen])
    } else {
        (walk.h_cols, &mut *ctx.y_cols, &mut *ctx.y_rows, &mut ctx.ans_cols[k * nlen..(k + 1) * nlen])
    };
    let (span_lo, span_hi) = (j_lo, j_hi);
    let z = ctx.o.z;
    let th_z = ctx.target_height - z;
    let dm = k as Real - fam.om;
    let u = dm.abs();
    // the cells of this line within range
    let half = (ctx.max_d2 - dm * dm).sqrt();
    let j_lo = j_lo.max((fam.on - half).ceil().max(0.0) as usize);
    let j_hi = j_hi.min((fam.on + half).floor() as usize);
    if half.is_nan() || j_lo > j_hi {
        return;
    }
    ctx.stats.propagated += j_hi - j_lo + 1;
    let cur_h = &h_maj[k * nlen..(k + 1) * nlen];
    let eps = 1e-9 * (1.0 + z.abs());
    if u <= NEAR {
        // near the eye: the exact horizon (a few crossings), then the answer from it
        for j in j_lo..=j_hi {
            let (row, col) = if fam.rows { (k, j) } else { (j, k) };
            let (row, col) = (row + ctx.r0, col + ctx.c0);
            let zt = cur_h[j] as Real + th_z;
            let hx = exact_horizon(ctx.terrain, &ctx.o, row, col);
            let vis = if zt > hx + eps {
                true
            } else if zt < hx - eps {
                false
            } else {
                exact_r3(ctx.terrain, &ctx.o, row, col, cur_h[j] as Real + ctx.target_height)
            };
            ctx.stats.exact += 1;
            y_maj[k * nlen + j] = hx;
            ans_maj[j] = code_of(vis && !zt.is_nan());
        }
    } else {
        // the previous major line, towards the eye; the sight line to a cell of this line
        // crosses it at t = (u - 1) / u, so a horizon height Y there is Y * u / (u - 1) here
        let kp = if dm > 0.0 { k - 1 } else { k + 1 };
        let p_scale = u * inv_m[kp];
        let inv_u = inv_m[k];
        let prev_h = &h_maj[kp * nlen..(kp + 1) * nlen];
        let (prev_y, cur_y) = if kp < k {
            let (lo, hi) = y_maj.split_at_mut(k * nlen);
            (&lo[kp * nlen..(kp + 1) * nlen], &mut hi[..nlen])
        } else {
            let (lo, hi) = y_maj.split_at_mut(kp * nlen);
            (&hi[..nlen], &mut lo[k * nlen..(k + 1) * nlen])
        };
        let kappa = ctx.kappa;
        let n_last = (nlen - 1) as Real;
        let m_last = (mlen - 1) as Real;
        // P's minor coordinate, affine in the cell's: np = j - (j - on) / u
        let (np_step, np0) = (1.0 - inv_u, fam.on * inv_u);
        let mut jf = j_lo as Real;
        let cells = cur_h[j_lo..=j_hi]
            .iter()
            .zip(cur_y[j_lo..=j_hi].iter_mut())
            .zip(ans_maj[j_lo..=j_hi].iter_mut())
            .zip(inv_n[j_lo..=j_hi].iter());
        for (j, (((&hq, yq_out), code_out), &inv_nj)) in (j_lo..).zip(cells) {
            let dn = jf - fam.on;
            let zt = hq as Real + th_z;
            // where the sight line crosses the previous major line: between posts a and a + 1
            let (a, f) = split(clamp0(jf * np_step + np0, n_last));
            jf += 1.0;
            let ha = prev_h[a] as Real;
            let ya = prev_y[a];
            let (hp, mid, w) = if f == 0.0 {
                (ha, ya, 0.0)
            } else {
                let hb = prev_h[a + 1] as Real;
                let yb = prev_y[a + 1];
                // the interpolation's error: the bend of Y along the line, a second difference
                // with the post before a (or after b at the box's edge), nearer the eye than this
                // cell and so already computed
                let bend = if a > 0 {
                    prev_y[a - 1] - 2.0 * ya + yb
                } else if a + 2 < nlen {
                    ya - 2.0 * yb + prev_y[a + 2]
                } else {
                    Real::INFINITY
                };
                (ha + f * (hb - ha), ya + f * (yb - ya), kappa * bend.abs())
            };
            // the crossing at P (NaN when a post it uses is unknown: skipped by fmax)
            let yp = p_scale * (hp - z);
            // and, exactly, the crossing with the minor line just before P (an R3 crossing of
            // this cell whenever that line lies strictly between the eye and P)
            let m = if dn > 0.0 { a } else { a + 1 };
            let dmn = m as u32 as Real - fam.on;
            let ym = if f > 0.0 && dmn * dn > 0.0 {
                // t = |m - on| / |dn|; the crossing's major coordinate, between two posts
                let t = dmn.abs() * inv_nj;
                let (c, g) = split(clamp0(fam.om + dm * t, m_last));
                let h0 = h_maj[c * nlen + m] as Real;
                let hm = if g == 0.0 { h0 } else { h0 + g * (h_maj[(c + 1) * nlen + m] as Real - h0) };
                (hm - z) * dn.abs() * inv_n[m]
            } else {
                NONE
            };
            let yq = fmax(ym, yp);
            let (y, lo, hi) = (fmax(yq, p_scale * mid), fmax(yq, p_scale * (mid - w)), fmax(yq, p_scale * (mid + w)));
            let (code, y) = if zt > hi + eps {
                (Visibility::Visible.code(), y)
            } else if zt < lo - eps || zt.is_nan() {
                // (an unknown target is hidden; its horizon estimate still serves the cells behind)
                (Visibility::Hidden.code(), y)
            } else {
                // uncertain: R3's answer, which also corrects the estimate (visible: Y is at
                // most the target's height; hidden: above it)
                ctx.stats.exact += 1;
                let (row, col) = if fam.rows { (k, j) } else { (j, k) };
                let tz = hq as Real + ctx.target_height;
                let vis = match walk.visible(row, col, tz) {
                    Some(v) => v,
                    None => {
                        ctx.stats.ties += 1;
                        exact_r3(ctx.terrain, &ctx.o, row + ctx.r0, col + ctx.c0, tz)
                    }
                };
                let y = if vis == (y <= zt) { y } else { zt };
                (code_of(vis), y)
            };
            *yq_out = y;
            *code_out = code;
        }
    }
    for j in [span_lo, span_hi] {
        y_oth[j * mlen + k] = y_maj[k * nlen + j];
    }
}

/// The columns of the window's row `r` within range, as an inclusive run (`None`: none): the
/// disc's chord, its ends moved to where [`ViewshedRequest::is_beyond`] changes.
fn in_range_run(req: &ViewshedRequest, r: usize) -> Option<(usize, usize)> {
    let w = req.window;
    let (first, last) = (w.col0, w.col_end() - 1);
    let (lo, hi) = if req.max_distance_cells.is_finite() {
        let dr = r as Real - req.origin.row;
        let half2 = req.max_distance_cells * req.max_distance_cells - dr * dr;
        if half2 < 0.0 {
            return None;
        }
        let half = half2.sqrt();
        let lo = (req.origin.col - half).ceil().max(first as Real);
        let hi = (req.origin.col + half).floor().min(last as Real);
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
    while lo > first && !req.is_beyond(r, lo - 1) {
        lo -= 1;
    }
    while hi < last && !req.is_beyond(r, hi + 1) {
        hi += 1;
    }
    while lo <= hi && req.is_beyond(r, lo) {
        lo += 1;
    }
    while hi >= lo && req.is_beyond(r, hi) {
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

impl Viewshed for HorizonViewshed {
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
        let orc = ((o.row + 0.5).floor() as usize).min(rows - 1);
        let occ = ((o.col + 0.5).floor() as usize).min(cols - 1);
        let r0 = iw.row0.min(orc.saturating_sub(1));
        let c0 = iw.col0.min(occ.saturating_sub(1));
        let r1 = (iw.row_end() - 1).max((orc + 1).min(rows - 1));
        let c1 = (iw.col_end() - 1).max((occ + 1).min(cols - 1));
        let b = CellWindow { row0: r0, col0: c0, rows: r1 - r0 + 1, cols: c1 - c0 + 1 };
        if b.len() < SMALL_BOX {
            self.small.compute(terrain, req, out)?;
            let st = self.small.stats();
            self.stats = HorizonStats { propagated: 0, cells: st.cells, exact: st.exact, ties: 0 };
            return Ok(());
        }
        let (br, bc) = (b.rows, b.cols);
        // the box's heights in both layouts
        self.h_rows.clear();
        for r in r0..=r1 {
            self.h_rows.extend_from_slice(&terrain.row(r)[c0..=c1]);
        }
        self.h_cols.clear();
        self.h_cols.resize(b.len(), 0.0);
        for (r, row) in self.h_rows.chunks_exact(bc).enumerate() {
            for (c, &v) in row.iter().enumerate() {
                self.h_cols[c * br + r] = v;
            }
        }
        self.blocks.build(&self.h_rows, br, bc);
        for y in [&mut self.y_rows, &mut self.y_cols] {
            y.clear();
            y.resize(b.len(), NONE);
        }
        for a in [&mut self.ans_rows, &mut self.ans_cols] {
            a.clear();
            a.resize(b.len(), Visibility::Hidden.code());
        }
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
                kappa: self.kappa,
                walk: Walk {
                    h_rows: &self.h_rows,
                    h_cols: &self.h_cols,
                    blocks: &self.blocks,
                    rows: br,
                    cols: bc,
                    orow,
                    ocol,
                    z: o.z,
                },
                y_rows: &mut self.y_rows,
                y_cols: &mut self.y_cols,
                ans_rows: &mut self.ans_rows,
                ans_cols: &mut self.ans_cols,
                stats: &mut self.stats,
            };
            let (inv_col, inv_row) = (&self.inv_col, &self.inv_row);
            // the eye's own cell, then grow the rectangle [rlo, rhi] x [clo, chi] (box-local) by
            // the row or column nearest the eye
            let (orc, occ) = (orc - r0, occ - c0);
            line(&mut ctx, &col_lines, inv_col, inv_row, occ, orc, orc);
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
                        line(&mut ctx, &row_lines, inv_row, inv_col, rlo, clo, chi);
                    }
                    1 => {
                        rhi += 1;
                        line(&mut ctx, &row_lines, inv_row, inv_col, rhi, clo, chi);
                    }
                    2 => {
                        clo -= 1;
                        line(&mut ctx, &col_lines, inv_col, inv_row, clo, rlo, rhi);
                    }
                    _ => {
                        chi += 1;
                        line(&mut ctx, &col_lines, inv_col, inv_row, chi, rlo, rhi);
                    }
                }
            }
        }
        // the answers, row by row: the in-range run of each row (from the circle, its ends
        // settled by `is_beyond` itself so they match every other viewshed to the cell), Beyond
        // around it; unknown targets were answered hidden by the propagation
        let beyond = Visibility::Beyond.code();
        for (wi, r) in (w.row0..w.row_end()).enumerate() {
            let row_out = &mut out[wi * w.cols..(wi + 1) * w.cols];
            let Some((c_lo, c_hi)) = in_range_run(req, r) else {
                row_out.fill(beyond);
                continue;
            };
            let (lr, j0) = (r - r0, c_lo - c0);
            row_out[..c_lo - w.col0].fill(beyond);
            row_out[c_hi + 1 - w.col0..].fill(beyond);
            let from_rows = &self.ans_rows[lr * bc + j0..=lr * bc + (c_hi - c0)];
            for ((o, &a), lc) in row_out[c_lo - w.col0..=c_hi - w.col0].iter_mut().zip(from_rows).zip(j0..) {
                *o = a | self.ans_cols[lc * br + lr];
            }
            self.stats.cells += c_hi - c_lo + 1;
        }
        Ok(())
    }
}
