//! The ray sweep (the production viewshed for small boxes, see [`super::horizon`]): Franklin & Ray's R2 ray walk with R3's terrain model, an error
//! bound per answer, and the exact R3 test wherever the bound leaves the answer open.
//!
//! # Algorithm
//!
//! 1. **Rays.** Let `B` be the bounding box of the requested cells that are within range, grown
//!    to contain the observer's cell. One ray is cast from the observer towards the centre of
//!    every perimeter cell of `B`, stopping at the range. A ray advances one *major* grid line at
//!    a time (columns when it runs more east-west than north-south, rows otherwise) and evaluates
//!    the terrain at **every** grid-line crossing, major and minor, exactly as R3 does (linear
//!    interpolation between the two posts of the grid line, unknown posts skipped, the outer half
//!    cell clamped to the nearest post). On each major line it tests the post nearest the ray
//!    against the steepest of the crossings R3 would consider for that post (the major lines
//!    strictly before it, the minor lines strictly between the observer and the post's own minor
//!    line). Slopes are per unit of major distance `u`: R3's sight line to a post at `u_T` passes
//!    a crossing at parameter `t = u / u_T`, so the post is visible iff `dz / u_T` is at least
//!    every crossing's slope. O(n) per ray, O(n^2) for an n-cell-wide window.
//! 2. **Error bound.** Only the rays nearest a post evaluate it: neighbouring rays are `u / |dm|`
//!    apart at major distance `u`, so the nearest is within `w* = 1 / (2 |dm|)` of the post's own
//!    sight line in `w = δ / u_T` (`δ` its sideways offset at the post). The sight line is shifted
//!    by `w u` at a crossing: on a major line the crossing slides `w u` along the line and its
//!    slope moves by at most `G w` (`G` the height step of the grid-line segment, or of its
//!    neighbours when it can slide off it); on a minor line it slides `u w / q_T` (`q_T` the sight
//!    line's minor/major ratio, at least `q - w*`) and its slope moves by at most
//!    `(G + |s|) w / q_T`. Each ray keeps, over its crossings, the steepest slope and the upper and
//!    lower envelopes `max (s_i ± e_i)` at `w = w*`; for a post with its own `λ = w / w*` the
//!    chord and tangent of those convex envelopes bound the steepest slope of R3's sight line.
//!    When the post's height margin over those bounds has one sign the ray's answer is *sure*
//!    (and stands); otherwise the post is *unsure*.
//! 3. **Exact where unsure.** Unsure posts and posts no ray met are answered by the exact R3 test
//!    ([`visible_r3`] itself, over the one grid-line walk).
//!
//! The bound is first order (a minor-line crossing of a shallow ray can slide by more than a
//! segment), so it is a tolerance rather than a proof on rugged terrain; on planes it is exact
//! and the answer equals R3, and on the real DEMs in `tests/data` it agreed with R3 on every
//! cell tested (see the tests and `BENCHMARKS.md`). All scratch lives in the struct and is
//! reused: after the first call for a given box size [`Viewshed::compute`] does not allocate.

use super::numeric::{clamp0, sight_line_margin};
use super::r3::visible_r3;
use super::{Viewshed, ViewshedRequest, Visibility, VisibilityError};
use crate::engine::grid::{CellWindow, Grid};
use crate::engine::math::Real;

/// Safety factor on the first-order error bound (see the module docs).
const UNCERTAINTY_FACTOR: Real = 1.0;

/// Counters of the last [`RayViewshed::compute`] call, for tests and benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RayStats {
    /// rays cast
    pub rays: usize,
    /// grid-line crossings evaluated by the rays
    pub crossings: usize,
    /// in-range cells answered
    pub cells: usize,
    /// cells answered by the exact R3 test (unsure or met by no ray)
    pub exact: usize,
}

/// Per-cell state in the scratch box.
const UNSEEN: u8 = 0;
const RAY_HIDDEN: u8 = 1;
const RAY_VISIBLE: u8 = 2;
const RAY_UNSURE: u8 = 3;

/// The ray sweep (R2 rays with R3 refinement); see the module docs.
#[derive(Debug, Clone)]
pub struct RayViewshed {
    /// safety factor on the error bound
    unc_factor: Real,
    /// per cell of the scratch box `B`: [`UNSEEN`], or the rays' answer (a sure answer stays)
    state: Vec<u8>,
    /// 1 / |col - observer col| for every grid column
    inv_col: Vec<Real>,
    /// 1 / |row - observer row| for every grid row
    inv_row: Vec<Real>,
    /// per-ray scratch: prefix envelopes of the minor crossings
    minor_pre: Vec<Envelope>,
    /// counters of the last call
    stats: RayStats,
}

impl Default for RayViewshed {
    fn default() -> Self {
        Self::new()
    }
}

impl RayViewshed {
    /// A viewshed with empty scratch.
    pub fn new() -> Self {
        Self {
            unc_factor: UNCERTAINTY_FACTOR,
            state: Vec::new(),
            inv_col: Vec::new(),
            inv_row: Vec::new(),
            minor_pre: Vec::new(),
            stats: RayStats::default(),
        }
    }

    /// A viewshed with another safety factor on the error bound: 0 trusts every ray (plain
    /// R2 with R3's crossings), larger values re-test more cells exactly. For experiments.
    pub fn with_uncertainty_factor(factor: Real) -> Self {
        Self { unc_factor: factor.max(0.0), ..Self::new() }
    }

    /// Counters of the last successful [`Viewshed::compute`] call.
    pub fn stats(&self) -> RayStats {
        self.stats
    }
}

/// Which way a family of rays runs: the major axis is the one the ray advances one line at a
/// time (its larger displacement).
#[derive(Debug, Clone, Copy)]
struct Axes {
    /// observer's major and minor coordinates
    om: Real,
    on: Real,
    /// grid size along the major and minor axes
    m_len: usize,
    n_len: usize,
    /// terrain strides of one major / one minor step
    tm: usize,
    tn: usize,
    /// scratch-box origin and strides along major / minor
    bm0: usize,
    bn0: usize,
    sm: usize,
    sn: usize,
}

/// Everything one ray needs, borrowed from the viewshed.
struct RayCtx<'a> {
    terrain: &'a [f32],
    z: Real,
    target_height: Real,
    /// stop beyond this horizontal distance (cells)
    max_d: Real,
    unc_factor: Real,
    eps: Real,
    inv_m: &'a [Real],
    inv_n: &'a [Real],
    state: &'a mut [u8],
    /// prefix envelopes of the current ray's minor crossings (index i: after the first i)
    minor_pre: &'a mut Vec<Envelope>,
}

/// Running maxima over a set of crossings of one ray, when each crossing's slope `s` (per unit
/// of major distance) may be off by up to `λ e` for its own bound `e` (computed for the largest
/// sideways offset, λ = 1): the steepest slope `s` with the `e` of its crossing, and the upper
/// and lower envelopes `max (s + e)` and `max (s - e)` at λ = 1.
#[derive(Debug, Clone, Copy)]
struct Envelope {
    s: Real,
    e: Real,
    hi: Real,
    lo: Real,
}

impl Envelope {
    const EMPTY: Self = Self { s: Real::NEG_INFINITY, e: 0.0, hi: Real::NEG_INFINITY, lo: Real::NEG_INFINITY };

    #[inline(always)]
    fn add(&mut self, s: Real, e: Real) {
        let steeper = s > self.s;
        self.e = if steeper { e } else { self.e };
        self.s = if steeper { s } else { self.s };
        self.hi = fmax(self.hi, s + e);
        self.lo = fmax(self.lo, s - e);
    }

    #[inline(always)]
    fn max(self, o: Self) -> Self {
        let steeper = o.s > self.s;
        Self {
            s: if steeper { o.s } else { self.s },
            e: if steeper { o.e } else { self.e },
            hi: fmax(self.hi, o.hi),
            lo: fmax(self.lo, o.lo),
        }
    }

    /// Bounds on the steepest slope when every crossing is off by at most `λ e` (0 <= λ <= 1):
    /// `max (s_i + λ e_i)` is convex in λ, so below its chord `s + λ (hi - s)`, and it is at
    /// least the steepest crossing's own `s - λ e` and `lo`. Unknown (NaN) parts widen the bounds.
    #[inline(always)]
    fn bounds(&self, lambda: Real) -> (Real, Real) {
        let hi = if self.hi == Real::INFINITY {
            Real::INFINITY
        } else if self.hi > self.s {
            self.s + lambda * (self.hi - self.s)
        } else {
            self.hi
        };
        let own = self.s - lambda * self.e;
        let lo = if own > self.lo { own } else { self.lo };
        (lo, hi)
    }
}

/// Maximum of two numbers that are never NaN (one `maxsd`, unlike `f64::max`).
#[inline(always)]
fn fmax(a: Real, b: Real) -> Real {
    if a > b { a } else { b }
}

/// Interpolates along a grid line from post `p` (index `i` in the terrain) towards post `p + 1`
/// (index `i + stride`) at fraction `f` in [0, 1), on a line of `len` posts; `None` if a post that
/// matters is unknown (as R3's interpolation). Also returns how fast the height can change when
/// the crossing slides by up to `slide` (<= 1) along the line: the step between the two posts if
/// it stays between them, else the steepest step of the segments before, at and after it
/// (unknown posts ignored).
#[inline(always)]
fn along(t: &[f32], i: usize, stride: usize, f: Real, p: usize, len: usize, slide: Real) -> Option<(Real, Real)> {
    let a = t[i] as Real;
    let prev = if p >= 1 { t[i - stride] as Real } else { a };
    let next_i = i + stride;
    let b = if p + 1 < len { t[next_i] as Real } else { a };
    let next = if p + 2 < len { t[next_i + stride] as Real } else { b };
    // steps; a NaN step compares false and is ignored
    let g_own = (b - a).abs();
    let g_prev = (a - prev).abs();
    let mut g = if g_prev > g_own { g_prev } else { g_own };
    let g_next = (next - b).abs();
    g = if g_next > g { g_next } else { g };
    let stays = f >= slide && f + slide <= 1.0;
    let g = if stays { g_own } else { g };
    if f == 0.0 {
        return (!a.is_nan()).then_some((a, g));
    }
    let d = b - a;
    (!d.is_nan()).then_some((a + f * d, g))
}

/// Casts one ray from the observer to the post at major `pm`, minor `pn`, recording for each post
/// nearest the ray (when this ray is the closest so far) the ray's answer or "unsure". Returns
/// the number of crossings evaluated. Branch-light: the minor crossings are walked first into
/// prefix envelopes, then the major loop looks them up.
fn cast_ray(ctx: &mut RayCtx<'_>, ax: &Axes, pm: usize, pn: usize) -> usize {
    let dm = pm as Real - ax.om;
    let dn = pn as Real - ax.on;
    let adm = dm.abs();
    if adm == 0.0 {
        return 0;
    }
    let len = (dm * dm + dn * dn).sqrt();
    let lfac = adm / len; // major distance per unit of horizontal distance
    let fwd = dm > 0.0;
    let sgn_m: Real = if fwd { 1.0 } else { -1.0 };
    let step_n: i64 = if dn > 0.0 { 1 } else { -1 };
    let rate = dn / adm; // signed minor change per unit of major distance
    let q = dn.abs() / adm; // |minor| per |major|, <= 1
    let z = ctx.z;
    // Only the rays closest to a post evaluate it: neighbouring rays of this family are `u / |dm|`
    // apart at major distance u, so the closest is within half of that, w = offset / u <= w_star
    // (a little slack for rounding; a post no ray evaluates is answered exactly).
    let w_star = 0.5 * (1.0 + 1e-9) / adm;
    let uf = ctx.unc_factor;
    let u_max = (ctx.max_d * lfac).min(adm);

    // major lines: the first strictly beyond the observer, at major distance u0
    let k0: i64 = if fwd { ax.om.floor() as i64 + 1 } else { ax.om.ceil() as i64 - 1 };
    let u0 = (k0 as Real - ax.om).abs();
    if u0 > u_max {
        return 0;
    }
    let n_steps = ((u_max - u0).floor() as usize) + 1;
    let u_last = u0 + (n_steps - 1) as Real;

    // minor lines: the first strictly beyond the observer, at major distance uj0; one every 1/q
    let j0: i64 = if step_n > 0 { ax.on.floor() as i64 + 1 } else { ax.on.ceil() as i64 - 1 };
    let vj0 = (j0 as Real - ax.on).abs(); // minor distance of the first minor line
    // number of minor lines crossed up to major distance u: #{i >= 0 : vj0 + i <= q u}
    let minor_count = |u: Real| -> usize {
        let v = q * u - vj0;
        if v >= 0.0 { v as usize + 1 } else { 0 }
    };
    let n_minor = minor_count(u_last).min(ax.n_len);
    let pre = &mut *ctx.minor_pre;
    pre.clear();
    pre.push(Envelope::EMPTY);
    let mut env = Envelope::EMPTY;
    let inv_q = 1.0 / q; // only used when n_minor > 0, so q > 0
    // A minor crossing of the post's sight line lies `u w / q_T` from the ray's (q_T = the sight
    // line's minor/major ratio, within w of q) and its slope moves by at most (G + |s|) w / q_T.
    let minor_w = if q > 2.0 * w_star { uf * w_star / (q - w_star) } else { Real::INFINITY };
    // how far (major units, per unit of major distance) that crossing can slide along its line
    let slide_minor = if q > 2.0 * w_star { w_star / (q - w_star) } else { 1.0 };
    let m_max = (ax.m_len - 1) as Real;
    for i in 0..n_minor {
        let j = (j0 + i as i64 * step_n) as usize;
        let uj = (vj0 + i as Real) * inv_q;
        let x = clamp0(ax.om + sgn_m * uj, m_max);
        let x0 = x as usize; // x >= 0: truncation is floor
        if let Some((h, g)) =
            along(ctx.terrain, x0 * ax.tm + j * ax.tn, ax.tm, x - x0 as Real, x0, ax.m_len, uj * slide_minor)
        {
            let s = (h - z) * ctx.inv_n[j] * q;
            env.add(s, (g + s.abs()) * minor_w);
        }
        pre.push(env);
    }
    let pre = &*pre;

    let mut major = Envelope::EMPTY;
    let n_max = (ax.n_len - 1) as Real;
    // minor lines crossed so far, the last one's index, and the major distance of the next one
    // (at most one per major step since |q| <= 1)
    let mut cnt = minor_count(u0).min(n_minor);
    let mut last_j = j0 + (cnt as i64 - 1) * step_n;
    let mut next_uj = (vj0 + cnt as Real) * inv_q;
    // the post nearest the ray, tracked incrementally (it moves by at most one per step):
    // r = floor(n + 0.5); its terrain and scratch indices
    let mut u = u0;
    let n_first = ax.on + rate * u0;
    let mut r = (n_first + 0.5).floor() as i64;
    let dk: i64 = if fwd { 1 } else { -1 };
    let mut ku = k0 as usize;
    let (tm, tn) = (ax.tm as isize, ax.tn as isize);
    let (sm, sn) = (ax.sm as isize, ax.sn as isize);
    let mut ti = ku as isize * tm + r as isize * tn;
    let mut bi = (ku as isize - ax.bm0 as isize) * sm + (r as isize - ax.bn0 as isize) * sn;
    let dti = dk as isize * tm;
    let dbi = dk as isize * sm;
    let (th, eps) = (ctx.target_height, ctx.eps);
    let terrain = ctx.terrain;
    // a major crossing of the post's sight line lies `u w` aside: its slope moves by at most G w
    let major_w = uf * w_star;
    for step in 0..n_steps {
        let n = ax.on + rate * u;
        let rf0 = r as Real;
        let dr = (n >= rf0 + 0.5) as i64 - (n < rf0 - 0.5) as i64;
        r += dr;
        ti += dr as isize * tn;
        bi += dr as isize * sn;
        let rr = r as Real;
        let inc = (next_uj <= u && cnt < n_minor) as usize;
        cnt += inc;
        last_j += inc as i64 * step_n;
        next_uj += inc as Real * inv_q;
        // minor lines crossed so far, without the post's own line (R3 stops strictly before it)
        let last_is_own = (cnt > 0) & (last_j == r);
        let off_n = (n - rr).abs();
        if off_n <= w_star * u {
            let env = major.max(pre[cnt - last_is_own as usize]);
            let dz = terrain[ti as usize] as Real + th - z;
            // R3's sight line to the post passes a crossing at parameter t = (its major distance) /
            // (the post's), so with slopes per unit of major distance the post is visible iff
            // dz / u >= every crossing's slope: height margins over the steepest, bounds
            let (s_lo, s_hi) = env.bounds(off_n / (w_star * u));
            let (m_lo, m_hi) = (dz - s_hi * u, dz - s_lo * u);
            let code = RAY_UNSURE - (m_lo > eps) as u8 - 2 * (m_hi < -eps) as u8;
            // a sure answer (hidden or visible) stays; unseen or unsure takes this ray's
            let b = bi as usize;
            let old = ctx.state[b];
            ctx.state[b] = if old.wrapping_sub(RAY_HIDDEN) < 2 { old } else { code };
        }
        if step + 1 == n_steps {
            break;
        }
        // this major line's crossing, for the posts beyond it: between posts n0 and n0 + 1
        let below = (n < rr) as i64;
        let (i0, f, p) = if n >= 0.0 && n <= n_max {
            (ti - below as isize * tn, n - (r - below) as Real, (r - below) as usize)
        } else {
            let nc = clamp0(n, n_max) as usize;
            (ku as isize * tm + nc as isize * tn, 0.0, nc)
        };
        if let Some((h, g)) = along(terrain, i0 as usize, ax.tn, f, p, ax.n_len, w_star * u) {
            let s = (h - z) * ctx.inv_m[ku];
            major.add(s, g * major_w);
        }
        ku = (ku as i64 + dk) as usize;
        ti += dti;
        bi += dbi;
        u += 1.0;
    }
    n_steps - 1 + n_minor
}

impl Viewshed for RayViewshed {
    fn name(&self) -> &'static str {
        "rays"
    }

    fn compute(&mut self, terrain: &Grid<f32>, req: &ViewshedRequest, out: &mut [u8]) -> Result<(), VisibilityError> {
        // The window's cells within range (their bounding box), then B = that plus the observer.
        let Some(iw) = req.checked_in_range(terrain, out)? else {
            self.stats = RayStats::default();
            return Ok(());
        };
        let (w, o) = (req.window, req.origin);
        // the observer's cell (the origin is inside the grid: checked)
        let (orc, occ) = req.eye_cell(terrain);
        let r0 = iw.row0.min(orc);
        let c0 = iw.col0.min(occ);
        let r1 = (iw.row_end() - 1).max(orc);
        let c1 = (iw.col_end() - 1).max(occ);
        let b = CellWindow { row0: r0, col0: c0, rows: r1 - r0 + 1, cols: c1 - c0 + 1 };

        // scratch (resized only when the box grows)
        self.state.clear();
        self.state.resize(b.len(), UNSEEN);
        self.inv_col.clear();
        self.inv_col.extend((0..terrain.cols()).map(|c| 1.0 / (c as Real - o.col).abs()));
        self.inv_row.clear();
        self.inv_row.extend((0..terrain.rows()).map(|r| 1.0 / (r as Real - o.row).abs()));
        self.stats = RayStats::default();

        let cols = terrain.cols();
        let col_major = Axes {
            om: o.col,
            on: o.row,
            m_len: cols,
            n_len: terrain.rows(),
            tm: 1,
            tn: cols,
            bm0: c0,
            bn0: r0,
            sm: 1,
            sn: b.cols,
        };
        let row_major = Axes {
            om: o.row,
            on: o.col,
            m_len: terrain.rows(),
            n_len: cols,
            tm: cols,
            tn: 1,
            bm0: r0,
            bn0: c0,
            sm: b.cols,
            sn: 1,
        };
        let mut rays = 0usize;
        let mut crossings = 0usize;
        {
            let (inv_col, inv_row) = (&self.inv_col, &self.inv_row);
            let mut ctx = RayCtx {
                terrain: terrain.data(),
                z: o.z,
                target_height: req.target_height,
                max_d: req.max_distance_cells + 1.0,
                unc_factor: self.unc_factor,
                eps: sight_line_margin(o.z),
                inv_m: inv_col,
                inv_n: inv_row,
                state: &mut self.state,
                minor_pre: &mut self.minor_pre,
            };
            let mut cast = |r: usize, c: usize| {
                let (dr, dc) = (r as Real - o.row, c as Real - o.col);
                if dc.abs() >= dr.abs() {
                    ctx.inv_m = inv_col;
                    ctx.inv_n = inv_row;
                    crossings += cast_ray(&mut ctx, &col_major, c, r);
                } else {
                    ctx.inv_m = inv_row;
                    ctx.inv_n = inv_col;
                    crossings += cast_ray(&mut ctx, &row_major, r, c);
                }
                rays += 1;
            };
            for c in c0..=c1 {
                cast(r0, c);
                if r1 != r0 {
                    cast(r1, c);
                }
            }
            for r in r0 + 1..r1 {
                cast(r, c0);
                if c1 != c0 {
                    cast(r, c1);
                }
            }
        }
        self.stats.rays = rays;
        self.stats.crossings = crossings;

        // Answers: the ray's where it is sure, R3 otherwise.
        for (wi, r) in (w.row0..w.row_end()).enumerate() {
            let row_out = &mut out[wi * w.cols..(wi + 1) * w.cols];
            for (wj, c) in (w.col0..w.col_end()).enumerate() {
                row_out[wj] = if req.is_beyond(r, c) {
                    Visibility::Beyond.code()
                } else {
                    self.stats.cells += 1;
                    let ground = terrain.at(r, c);
                    let v = if ground.is_nan() {
                        Visibility::Hidden
                    } else {
                        match self.state[(r - r0) * b.cols + (c - c0)] {
                            RAY_VISIBLE => Visibility::Visible,
                            RAY_HIDDEN => Visibility::Hidden,
                            _ => {
                                self.stats.exact += 1;
                                if visible_r3(terrain, &o, r, c, ground as Real + req.target_height) {
                                    Visibility::Visible
                                } else {
                                    Visibility::Hidden
                                }
                            }
                        }
                    };
                    v.code()
                };
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::grid::GridGeometry;
    use crate::engine::visibility::SightOrigin;

    fn hills(n: usize) -> Grid<f32> {
        let g = GridGeometry::new(n, n, 1.0, 0.0, n as f64).expect("geometry");
        let data = (0..n * n)
            .map(|i| {
                let (r, c) = ((i / n) as f32, (i % n) as f32);
                3.0 * (r * 0.31).sin() * (c * 0.23).cos() + 0.05 * r
            })
            .collect();
        Grid::from_vec(g, data).expect("grid")
    }

    fn request(t: &Grid<f32>, r: usize, c: usize, range: Real) -> ViewshedRequest {
        let p = t.geometry().cell_center(r, c);
        let origin = SightOrigin::standing_at(t, &p, 1.5).expect("observer");
        let window = t.geometry().window_within(&p, range).expect("window");
        ViewshedRequest { origin, target_height: 0.0, max_distance_cells: range, window }
    }

    fn scratch_ptrs(s: &RayViewshed) -> [(usize, usize); 4] {
        [
            (s.state.as_ptr() as usize, s.state.capacity()),
            (s.inv_col.as_ptr() as usize, s.inv_col.capacity()),
            (s.inv_row.as_ptr() as usize, s.inv_row.capacity()),
            (s.minor_pre.as_ptr() as usize, s.minor_pre.capacity()),
        ]
    }

    #[test]
    fn warmed_up_calls_reuse_the_scratch() {
        let t = hills(80);
        let mut s = RayViewshed::new();
        let big = request(&t, 40, 40, 30.0);
        let mut out = vec![0u8; big.window.len()];
        s.compute(&t, &big, &mut out).expect("valid");
        let before = scratch_ptrs(&s);
        // the same size again, and smaller windows elsewhere: no buffer moves or grows
        for (r, c, range) in [(40, 40, 30.0), (10, 70, 20.0), (75, 3, 12.5), (40, 41, 30.0)] {
            let req = request(&t, r, c, range);
            let mut out = vec![0u8; req.window.len()];
            s.compute(&t, &req, &mut out).expect("valid");
            assert_eq!(scratch_ptrs(&s), before, "scratch reallocated for ({r}, {c}) range {range}");
        }
    }

    #[test]
    fn one_ray_per_perimeter_cell_and_few_exact_re_tests() {
        let t = hills(80);
        let mut s = RayViewshed::new();
        let req = request(&t, 40, 40, 30.0);
        let mut out = vec![0u8; req.window.len()];
        s.compute(&t, &req, &mut out).expect("valid");
        let st = s.stats();
        let w = req.window;
        assert_eq!(st.rays, 2 * (w.rows + w.cols) - 4);
        let in_range = out.iter().filter(|&&v| v != Visibility::Beyond.code()).count();
        assert_eq!(st.cells, in_range);
        assert!(st.exact * 5 < st.cells, "{} of {} cells re-tested", st.exact, st.cells);
        assert!(st.crossings > 0);
        // trusting every ray re-tests only the cells no ray met (the observer's own cell here)
        let mut plain = RayViewshed::with_uncertainty_factor(0.0);
        plain.compute(&t, &req, &mut out).expect("valid");
        assert!(plain.stats().exact <= 1, "{:?}", plain.stats());
    }

    #[test]
    fn out_of_range_windows_are_all_beyond_without_work() {
        let t = hills(40);
        let mut s = RayViewshed::new();
        let mut req = request(&t, 5, 5, 3.0);
        req.window = CellWindow { row0: 30, col0: 30, rows: 10, cols: 10 };
        let mut out = vec![0u8; 100];
        s.compute(&t, &req, &mut out).expect("valid");
        assert!(out.iter().all(|&v| v == Visibility::Beyond.code()));
        assert_eq!(s.stats().rays, 0);
    }

    #[test]
    fn along_interpolates_like_r3_and_reports_nearby_steps() {
        let t = [0.0f32, 1.0, 4.0, 4.5, f32::NAN];
        // between posts 1 and 2 at 0.25: 1 + 0.25 * 3; sliding by up to 0.5 may leave the
        // segment, so the steps 1, 3, 0.5 around count -> 3; by up to 0.1 it stays -> 3
        assert_eq!(along(&t, 1, 1, 0.25, 1, 5, 0.5), Some((1.75, 3.0)));
        assert_eq!(along(&t, 1, 1, 0.25, 1, 5, 0.1), Some((1.75, 3.0)));
        // between posts 2 and 3: its own step 0.5 when it stays, else the step before (3)
        assert_eq!(along(&t, 2, 1, 0.5, 2, 5, 0.25), Some((4.25, 0.5)));
        assert_eq!(along(&t, 2, 1, 0.875, 2, 5, 0.25), Some((4.4375, 3.0)));
        // on a post: its height, the steps on either side
        assert_eq!(along(&t, 2, 1, 0.0, 2, 5, 0.1), Some((4.0, 3.0)));
        // an unknown post that is interpolated from: no crossing; one only nearby: ignored
        assert_eq!(along(&t, 3, 1, 0.5, 3, 5, 0.6), None);
        assert_eq!(along(&t, 2, 1, 0.5, 2, 5, 0.6), Some((4.25, 3.0)));
        // the last post of a line
        assert_eq!(along(&t[..4], 3, 1, 0.0, 3, 4, 0.1), Some((4.5, 0.5)));
    }
}
