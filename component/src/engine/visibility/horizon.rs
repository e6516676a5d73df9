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
    /// cells answered by the exact R3 walk (near the eye or uncertain), window or not
    pub exact: usize,
}

/// The production viewshed (horizon propagation with R3 refinement); see the module docs.
#[derive(Debug, Clone)]
pub struct HorizonViewshed {
    kappa: Real,
    /// the viewshed for small boxes
    small: RayViewshed,
    /// per cell of the scratch box: the estimate of its horizon height `Y`
    y: Vec<Real>,
    /// per cell of the scratch box: the answer code
    ans: Vec<u8>,
    /// 1 / |col - observer col| for every grid column, 1 / |row - observer row| for every row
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
            y: Vec::new(),
            ans: Vec::new(),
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

/// One family of lines: the major axis is the one a line of cells is perpendicular to.
#[derive(Debug, Clone, Copy)]
struct Axes {
    /// eye's major and minor coordinates
    om: Real,
    on: Real,
    /// last post index along the minor and major axes
    n_last: Real,
    m_last: Real,
    /// terrain strides of one major / one minor step
    tm: usize,
    tn: usize,
    /// is the major axis the column axis?
    col_major: bool,
    /// scratch-box origin and strides along major / minor
    bm0: usize,
    bn0: usize,
    /// one past the box's last minor index
    bn_end: usize,
    bm: usize,
    bn: usize,
}

/// Everything a line of cells needs.
struct Ctx<'a> {
    terrain: &'a Grid<f32>,
    o: SightOrigin,
    target_height: Real,
    max_d2: Real,
    kappa: Real,
    y: &'a mut [Real],
    ans: &'a mut [u8],
    stats: &'a mut HorizonStats,
}

/// The horizon height `Y` of the target (row, col): the maximum over R3's crossings (the same
/// crossings and interpolation as R3) of `(h - z) / t`, `t` the sight-line parameter; the target
/// is visible iff its height over the eye is at least this. [`NONE`] if there is no crossing.
fn exact_horizon(terrain: &Grid<f32>, o: &SightOrigin, row: usize, col: usize) -> Real {
    let data = terrain.data();
    let cols = terrain.cols();
    let (tr, tc) = (row as Real, col as Real);
    let (dr, dc) = (tr - o.row, tc - o.col);
    let last_row = (terrain.rows() - 1) as Real;
    let last_col = (cols - 1) as Real;
    let mut best = NONE;
    let (lo, hi) = if o.col < tc { (o.col, tc) } else { (tc, o.col) };
    for k in (lo.floor() as i64 + 1)..=(hi.ceil() as i64 - 1) {
        let t = (k as Real - o.col) / dc;
        if t <= 0.0 || t >= 1.0 {
            continue;
        }
        let y = (o.row + t * dr).clamp(0.0, last_row);
        let r0 = y as usize;
        let f = y - r0 as Real;
        let a = data[r0 * cols + k as usize] as Real;
        let h = if f == 0.0 { a } else { a + f * (data[(r0 + 1) * cols + k as usize] as Real - a) };
        let s = (h - o.z) / t;
        best = if s > best { s } else { best };
    }
    let (lo, hi) = if o.row < tr { (o.row, tr) } else { (tr, o.row) };
    for j in (lo.floor() as i64 + 1)..=(hi.ceil() as i64 - 1) {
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
        let s = (h - o.z) / t;
        best = if s > best { s } else { best };
    }
    best
}

/// Maximum of two numbers where `b` is never NaN: a NaN `a` gives `b`.
#[inline(always)]
fn fmax(a: Real, b: Real) -> Real {
    if a > b { a } else { b }
}

/// The cells (major `k`, minor `j_lo..=j_hi`) of one new row or column: propagate and answer.
/// `inv_m` / `inv_n`: 1 / distance from the eye of every major / minor grid line.
fn line(ctx: &mut Ctx<'_>, ax: &Axes, inv_m: &[Real], inv_n: &[Real], k: usize, j_lo: usize, j_hi: usize) {
    let data = ctx.terrain.data();
    let z = ctx.o.z;
    let th = ctx.target_height;
    let dm = k as Real - ax.om;
    let u = dm.abs();
    let inv_u = inv_m[k];
    // the previous major line, towards the eye; the sight line to a cell of this line crosses it
    // at t = (u - 1) / u, so a horizon height Y there is Y * u / (u - 1) here
    let kp = if dm > 0.0 { k.wrapping_sub(1) } else { k + 1 };
    let near = u <= NEAR;
    let (p_scale, t_base, b_base) = if near { (0.0, 0, 0) } else { (u * inv_m[kp], kp * ax.tm, (kp - ax.bm0) * ax.bm) };
    let kappa = ctx.kappa;
    let eps = 1e-9 * (1.0 + z.abs());
    let (bn, tn) = (ax.bn, ax.tn);
    for j in j_lo..=j_hi {
        let dn = j as Real - ax.on;
        if dm * dm + dn * dn > ctx.max_d2 {
            continue;
        }
        let bi = (k - ax.bm0) * ax.bm + (j - ax.bn0) * bn;
        let ti = k * ax.tm + j * tn;
        let zt = data[ti] as Real + th - z;
        ctx.stats.propagated += 1;
        // the estimate of Y here and the bounds the answer must clear to stand
        let (y, lo, hi) = if near {
            (NONE, Real::NEG_INFINITY, Real::INFINITY)
        } else {
            // where the sight line crosses the previous major line: between posts a and a + 1
            let np = j as Real - dn * inv_u;
            let np = if np > 0.0 { np } else { 0.0 };
            let np = if np < ax.n_last { np } else { ax.n_last };
            let a = np as usize;
            let f = np - a as Real;
            let ta = t_base + a * tn;
            let ba = b_base + (a - ax.bn0) * bn;
            let ha = data[ta] as Real;
            let ya = ctx.y[ba];
            let (hp, mid, w) = if f == 0.0 {
                (ha, ya, 0.0)
            } else {
                let hb = data[ta + tn] as Real;
                let yb = ctx.y[ba + bn];
                // the interpolation's error: the bend of Y along the line, a second difference
                // with the post before a (or after b at the box's edge), nearer the eye than
                // this cell and so already computed
                let bend = if a > ax.bn0 {
                    ctx.y[ba - bn] - 2.0 * ya + yb
                } else if a + 2 < ax.bn_end {
                    ya - 2.0 * yb + ctx.y[ba + 2 * bn]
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
            let dmn = m as Real - ax.on;
            let ym = if f > 0.0 && dmn * dn > 0.0 {
                // t = |m - on| / |dn|; the crossing's major coordinate, between two posts
                let t = dmn.abs() * inv_n[j];
                let mm = ax.om + dm * t;
                let mm = if mm > 0.0 { mm } else { 0.0 };
                let mm = if mm < ax.m_last { mm } else { ax.m_last };
                let c0 = mm as usize;
                let g = mm - c0 as Real;
                let i0 = c0 * ax.tm + m * tn;
                let h0 = data[i0] as Real;
                let hm = if g == 0.0 { h0 } else { h0 + g * (data[i0 + ax.tm] as Real - h0) };
                (hm - z) * dn.abs() * inv_n[m]
            } else {
                NONE
            };
            let yp = fmax(ym, yp);
            (fmax(yp, p_scale * mid), fmax(yp, p_scale * (mid - w)), fmax(yp, p_scale * (mid + w)))
        };
        let (code, y) = if zt > hi + eps {
            (Visibility::Visible.code(), y)
        } else if zt < lo - eps {
            (Visibility::Hidden.code(), y)
        } else if zt.is_nan() && !near {
            // an unknown target is hidden; its horizon estimate still serves the cells behind it
            (Visibility::Hidden.code(), y)
        } else {
            // uncertain (or near the eye): R3's answer, which also corrects the estimate
            // (visible: Y is at most the target's height; hidden: above it)
            ctx.stats.exact += 1;
            let (row, col) = if ax.col_major { (j, k) } else { (k, j) };
            if near {
                // the exact horizon (a few crossings), then the answer from it
                let hx = exact_horizon(ctx.terrain, &ctx.o, row, col);
                let vis = if zt > hx + eps {
                    true
                } else if zt < hx - eps {
                    false
                } else {
                    exact_r3(ctx.terrain, &ctx.o, row, col, data[ti] as Real + th)
                };
                (code_of(vis), hx)
            } else {
                let vis = exact_r3(ctx.terrain, &ctx.o, row, col, data[ti] as Real + th);
                let y = if vis == (y <= zt) { y } else { zt };
                (code_of(vis), y)
            }
        };
        ctx.y[bi] = y;
        ctx.ans[bi] = code;
    }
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
            self.stats = HorizonStats { propagated: 0, cells: st.cells, exact: st.exact };
            return Ok(());
        }
        self.y.clear();
        self.y.resize(b.len(), NONE);
        self.ans.clear();
        self.ans.resize(b.len(), Visibility::Hidden.code());
        self.inv_col.clear();
        self.inv_col.extend((0..cols).map(|c| 1.0 / (c as Real - o.col).abs()));
        self.inv_row.clear();
        self.inv_row.extend((0..rows).map(|r| 1.0 / (r as Real - o.row).abs()));
        self.stats = HorizonStats::default();
        // a little beyond the range, for rounding
        let md = req.max_distance_cells;
        let max_d2 = if md.is_finite() { (md + 1e-6) * (md + 1e-6) } else { Real::INFINITY };

        let col_major = Axes {
            om: o.col,
            on: o.row,
            n_last: (rows - 1) as Real,
            m_last: (cols - 1) as Real,
            tm: 1,
            tn: cols,
            col_major: true,
            bm0: c0,
            bn0: r0,
            bn_end: r1 + 1,
            bm: 1,
            bn: b.cols,
        };
        let row_major = Axes {
            om: o.row,
            on: o.col,
            n_last: (cols - 1) as Real,
            m_last: (rows - 1) as Real,
            tm: cols,
            tn: 1,
            col_major: false,
            bm0: r0,
            bn0: c0,
            bn_end: c1 + 1,
            bm: b.cols,
            bn: 1,
        };
        {
            let mut ctx = Ctx {
                terrain,
                o,
                target_height: req.target_height,
                max_d2,
                kappa: self.kappa,
                y: &mut self.y,
                ans: &mut self.ans,
                stats: &mut self.stats,
            };
            let (inv_col, inv_row) = (&self.inv_col, &self.inv_row);
            // the eye's own cell, then grow the rectangle [rlo, rhi] x [clo, chi]
            line(&mut ctx, &col_major, inv_col, inv_row, occ, orc, orc);
            let (mut rlo, mut rhi, mut clo, mut chi) = (orc, orc, occ, occ);
            let max_d = if md.is_finite() { md + 1e-6 } else { Real::INFINITY };
            loop {
                let dist = |v: usize, ov: Real| (v as Real - ov).abs();
                let mut best = (Real::INFINITY, 4u8);
                if rlo > r0 {
                    best = (dist(rlo - 1, o.row), 0);
                }
                if rhi < r1 && dist(rhi + 1, o.row) < best.0 {
                    best = (dist(rhi + 1, o.row), 1);
                }
                if clo > c0 && dist(clo - 1, o.col) < best.0 {
                    best = (dist(clo - 1, o.col), 2);
                }
                if chi < c1 && dist(chi + 1, o.col) < best.0 {
                    best = (dist(chi + 1, o.col), 3);
                }
                if best.1 == 4 || best.0 > max_d {
                    break;
                }
                match best.1 {
                    0 => {
                        rlo -= 1;
                        line(&mut ctx, &row_major, inv_row, inv_col, rlo, clo, chi);
                    }
                    1 => {
                        rhi += 1;
                        line(&mut ctx, &row_major, inv_row, inv_col, rhi, clo, chi);
                    }
                    2 => {
                        clo -= 1;
                        line(&mut ctx, &col_major, inv_col, inv_row, clo, rlo, rhi);
                    }
                    _ => {
                        chi += 1;
                        line(&mut ctx, &col_major, inv_col, inv_row, chi, rlo, rhi);
                    }
                }
            }
        }
        for (wi, r) in (w.row0..w.row_end()).enumerate() {
            let row_out = &mut out[wi * w.cols..(wi + 1) * w.cols];
            for (wj, c) in (w.col0..w.col_end()).enumerate() {
                row_out[wj] = if req.is_beyond(r, c) {
                    Visibility::Beyond.code()
                } else {
                    self.stats.cells += 1;
                    if terrain.at(r, c).is_nan() {
                        Visibility::Hidden.code()
                    } else {
                        self.ans[(r - r0) * b.cols + (c - c0)]
                    }
                };
            }
        }
        Ok(())
    }
}
