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
//! At a shadow's edge far from the eye the ridge that hides a cell can cross its segment a line
//! or two off where it crosses a hidden neighbour's. From 127 lines out each stored ridge
//! parameter carries its cell's answer (the sign bit); a cell at least 128 lines out that would be answered visible
//! next to a hidden post also takes the crossings of its own segment with the 2 major lines
//! either side of its posts' ridge lines (about 3 % of the cells of a rover site seen to its
//! edges; still R3's crossings, so a hidden answer stays exact).
//!
//! Cells are visited by growing a rectangle around the observer's cell one row or column at a
//! time, always the one nearest the eye, so every cell's `a` and `b` (strictly nearer along the
//! major axis) come first; the box's heights and ridges are held in both layouts so a row line
//! and a column line each read contiguous memory, each line copying into its layout, when it is
//! reached, only the heights its crossings can read (the disc's cells about once in all; no
//! copy or transpose of the whole box; a column line is filled with the next 7 of its side, in
//! one pass over the terrain's rows, and the lines of heights lie a cache line more than their
//! length apart, so that a box of a power-of-two side does not map many lines' same post to one
//! cache set). The box holds heights over the eye as f64, so a
//! crossing neither converts nor subtracts. Lines that need no clamp at the box's edge (the
//! common case) carry `P` and the ridge crossings from cell to cell; one cell kernel serves them
//! and the lines at the box's edge (`kernel.rs`). Boxes under 48 x 48 cells go to the ray sweep
//! [`RayViewshed`]. All scratch lives in the struct: warmed up, [`Viewshed::compute`] does not
//! allocate.
//!
//! The parts: `growth.rs` (the visiting order), `fill.rs` (the scratch box's heights), `line.rs`
//! (one line: set-up, the exact cells near the eye, the answers into the window), `kernel.rs`
//! (the cell loop).

mod fill;
mod growth;
mod kernel;
mod line;
#[cfg(test)]
mod tests;

use self::fill::{Filled, Source, fill_row};
use self::growth::Growth;
use self::line::{Ctx, Family, beyond, line};
use super::numeric::{ceil_fast, coord, floor_fast};
use super::rays::RayViewshed;
use super::{Viewshed, ViewshedRequest, Visibility, VisibilityError};
use crate::engine::grid::{CellWindow, Grid};
use crate::engine::math::Real;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use crate::engine::parallel::Threads;

/// Cells this close to the eye along their major axis are answered exactly (few crossings).
pub(super) const NEAR: Real = 3.0;
/// Boxes of fewer cells than this (radius below about 24 cells, thin grids) go to the ray sweep
/// ([`RayViewshed`]), which agreed with R3 on every cell tested. The propagation would be faster
/// there but not exact (`BENCHMARKS.md` has both); small boxes (most overlays) keep the exact
/// answer.
const SMALL_BOX: usize = 48 * 48;
/// The posts of padding after each line of heights in the box's two layouts (one cache line): on
/// a box of a power-of-two side the lines would otherwise lie a multiple of 4 KiB apart, so the
/// same post of many lines (the column lines filled together, the ridge lines a line's cells
/// cross) would compete for one set of the caches.
pub(super) const H_PAD: usize = 8;
/// How far beyond the range (cells) the propagation reaches, for rounding: the in-range cells'
/// answers are settled exactly by [`ViewshedRequest::is_beyond`] afterwards.
const RANGE_SLACK: Real = 1e-6;
/// The flag of a hidden cell in its stored ridge parameter (the sign bit: the parameters are
/// positive), so the cells behind know their posts' answers.
pub(super) const HIDDEN: u32 = 1 << 31;
/// How many major lines either side of a post's ridge line a cell at a shadow's edge crosses.
pub(super) const SHADOW_LINES: usize = 2;
/// Cells at least this far from the eye along their major axis (cells) get those crossings:
/// nearer, the posts' ridges miss a cell's far more rarely (the agreement with R3 within 100
/// cells is above 99.95 % without them).
pub(super) const SHADOW_FROM: Real = 128.0;
// the lines answered exactly near the eye carry no hidden flags: no shadow line reads them
const _: () = assert!(SHADOW_FROM - 1.0 > NEAR + 1.0);
/// The least the calling thread spins for the helpers' sectors before it sleeps in the scope's
/// wait (beyond twice its own working time).
const SPIN_MIN: Duration = Duration::from_micros(20);
/// "No crossing" as a slope: below every real one, which is finite whatever the heights (a
/// finite value such as -1e30 would collide with the slopes of an eye that high).
pub(super) const NONE: Real = Real::NEG_INFINITY;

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
    /// cells answered visible next to a hidden post, whose segments were also crossed with the
    /// major lines around the posts' ridge lines
    pub retested: usize,
}

/// The production viewshed (propagation of horizon ridges); see the module docs.
///
/// On more than one thread ([`ProductionViewshed::with_threads`]) a large viewshed runs as up to
/// four sectors, the window's quadrants around the eye's cell, each on its own scratch box: a
/// cell's crossings, its posts `a` and `b` and their ridges all lie in the rectangle between the
/// eye and the cell (and the eye's row and column), so each quadrant needs only its own cells
/// and the eye's neighbours, and answers exactly as the whole box does (tested). A sector
/// propagates whatever its size (the whole box chose the propagation). On two threads two
/// quadrants that together form a half are joined when that balances about as well. The
/// sectors are taken largest first by whichever thread is free: the calling thread starts at
/// once with the largest while helper threads join as they wake, so a late helper costs no more
/// than the sector it took; out of sectors, the calling thread spins for those the helpers are
/// still on instead of sleeping until they end.
#[derive(Debug, Clone)]
pub struct ProductionViewshed {
    /// the threads that help the calling thread with the sectors of a large viewshed
    helpers: Helpers,
    /// each thread's scratch for the sectors of a large viewshed (the calling thread's first)
    scratch: Vec<Shared<ProductionViewshed>>,
    /// the sectors' requests and answers
    sectors: Vec<Shared<Sector>>,
    /// the viewshed for small boxes
    small: RayViewshed,
    /// the scratch box's heights over the eye (`h - z`, widened once: the loop neither converts
    /// nor subtracts), row-major (a row line is contiguous) and transposed (a column line is
    /// contiguous), so both families of lines read contiguous memory
    h_rows: Vec<Real>,
    h_cols: Vec<Real>,
    /// per cell of the scratch box: the parameter `t*` of its horizon's crossing, in both layouts
    /// (each line followed by one unused slot)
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

/// The threads that help the calling thread.
#[derive(Debug, Clone)]
enum Helpers {
    /// none: the calling thread alone
    None,
    /// the rayon pool the caller runs in (the global one unless installed otherwise)
    Ambient,
    /// a pool of its own, one thread fewer than the threads asked for (the caller is one)
    Pool(Arc<rayon::ThreadPool>),
}

impl Helpers {
    fn new(threads: Threads) -> Self {
        let n = match threads {
            Threads::All => return Helpers::Ambient,
            Threads::Count(n) => n.get(),
        };
        if n == 1 {
            return Helpers::None;
        }
        match rayon::ThreadPoolBuilder::new()
            .num_threads(n - 1)
            .thread_name(|i| format!("covrank-viewshed-{i}"))
            .build()
        {
            Ok(pool) => Helpers::Pool(Arc::new(pool)),
            Err(e) => {
                tracing::warn!(threads = n, error = %e, "no viewshed helper threads; sectors run serially");
                Helpers::None
            }
        }
    }

    /// The threads a viewshed runs on, the caller's included.
    fn threads(&self) -> usize {
        match self {
            Helpers::None => 1,
            Helpers::Ambient => rayon::current_num_threads().max(1),
            Helpers::Pool(p) => p.current_num_threads() + 1,
        }
    }
}

/// Scratch shared with the helper threads: one lock, held by one thread at a time (never
/// contended but at a sector's hand-over).
#[derive(Debug, Default)]
struct Shared<T>(Mutex<T>);

impl<T: Clone> Clone for Shared<T> {
    fn clone(&self) -> Self {
        Shared(Mutex::new(self.lock().clone()))
    }
}

impl<T> Shared<T> {
    /// (a panic elsewhere while holding it leaves scratch, which every call overwrites)
    fn lock(&self) -> MutexGuard<'_, T> {
        self.0.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn get_mut(&mut self) -> &mut T {
        self.0.get_mut().unwrap_or_else(PoisonError::into_inner)
    }
}

/// One sector of a viewshed split for threads: its request, its answers and their counters.
#[derive(Debug, Clone, Default)]
struct Sector {
    req: Option<ViewshedRequest>,
    out: Vec<u8>,
    stats: HorizonStats,
}

impl ProductionViewshed {
    /// A viewshed with empty scratch, on the calling thread.
    pub fn new() -> Self {
        Self::on(Helpers::None)
    }

    /// A viewshed whose large windows run as sectors on `threads` (the same answers as
    /// [`ProductionViewshed::new`]; one thread is that).
    pub fn with_threads(threads: Threads) -> Self {
        Self::on(Helpers::new(threads))
    }

    fn on(helpers: Helpers) -> Self {
        Self {
            helpers,
            scratch: Vec::new(),
            sectors: Vec::new(),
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

/// The columns of the window's row `r` within range, as an inclusive run (`None`: none): the
/// disc's chord, its ends moved to where [`ViewshedRequest::is_beyond`] changes.
fn in_range_run(req: &ViewshedRequest, r: usize) -> Option<(usize, usize)> {
    let w = req.window;
    let (first, last) = (w.col0, w.col_end() - 1);
    let (lo, hi) = if req.max_distance_cells.is_finite() {
        let dr = coord(r) - req.origin.row;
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
pub(super) fn code_of(visible: bool) -> u8 {
    if visible { Visibility::Visible.code() } else { Visibility::Hidden.code() }
}

/// The scratch box of a request whose in-range cells are `iw`: those cells, the eye's cell and
/// its neighbours (a crossing next to the eye can interpolate from them).
fn scratch_box(terrain: &Grid<f32>, req: &ViewshedRequest, iw: &CellWindow) -> CellWindow {
    let (rows, cols) = (terrain.rows(), terrain.cols());
    let (orc, occ) = req.eye_cell(terrain);
    let r0 = iw.row0.min(orc.saturating_sub(1));
    let c0 = iw.col0.min(occ.saturating_sub(1));
    let r1 = (iw.row_end() - 1).max((orc + 1).min(rows - 1));
    let c1 = (iw.col_end() - 1).max((occ + 1).min(cols - 1));
    CellWindow { row0: r0, col0: c0, rows: r1 - r0 + 1, cols: c1 - c0 + 1 }
}

/// The window cut at the eye's cell (its row and column going with the parts before them) into
/// its quadrants (or halves, where the eye's row or column is the window's last or outside it),
/// when the whole request propagates; `None` when its box goes to the ray sweep or no cut gives
/// two parts. Each part propagates whatever its size (its cells answer as in the whole box).
pub(super) fn sector_windows(terrain: &Grid<f32>, req: &ViewshedRequest) -> Option<Vec<CellWindow>> {
    let iw = req.in_range_window()?;
    if scratch_box(terrain, req, &iw).len() < SMALL_BOX {
        return None;
    }
    let w = req.window;
    let (orc, occ) = req.eye_cell(terrain);
    let row_cut = (orc >= w.row0 && orc + 1 < w.row_end()).then_some(orc + 1);
    let col_cut = (occ >= w.col0 && occ + 1 < w.col_end()).then_some(occ + 1);
    if row_cut.is_none() && col_cut.is_none() {
        return None;
    }
    let rows = match row_cut {
        Some(k) => vec![(w.row0, k - w.row0), (k, w.row_end() - k)],
        None => vec![(w.row0, w.rows)],
    };
    let cols = match col_cut {
        Some(k) => vec![(w.col0, k - w.col0), (k, w.col_end() - k)],
        None => vec![(w.col0, w.cols)],
    };
    Some(
        rows.into_iter()
            .flat_map(|(row0, nr)| cols.iter().map(move |&(col0, nc)| CellWindow { row0, col0, rows: nr, cols: nc }))
            .collect(),
    )
}

/// For two threads: the quadrants `(cells, window)` (in the order of [`sector_windows`]) joined
/// into two halves, when one of the two cuts leaves the larger half at most 6 % above the best
/// grouping of the quadrants (a half has half the lines of its two quadrants to set up, and
/// longer ones); `None` otherwise (or when the parts are not four quadrants).
fn balanced_halves(q: &[(usize, CellWindow)]) -> Option<[(usize, CellWindow); 2]> {
    let &[(w0, q0), (w1, q1), (w2, q2), (w3, q3)] = q else { return None };
    let total = w0 + w1 + w2 + w3;
    // the best grouping of the four into two: each subset with the first quadrant against the rest
    let best = [w0, w0 + w1, w0 + w2, w0 + w3, w0 + w1 + w2, w0 + w1 + w3, w0 + w2 + w3, total]
        .into_iter()
        .map(|a| a.max(total - a))
        .min()
        .unwrap_or(total);
    let join = |a: CellWindow, b: CellWindow, side_by_side: bool| {
        if side_by_side { CellWindow { cols: a.cols + b.cols, ..a } } else { CellWindow { rows: a.rows + b.rows, ..a } }
    };
    // the row cut (top: 0 and 1) and the column cut (left: 0 and 2)
    let rows = [(w0 + w1, join(q0, q1, true)), (w2 + w3, join(q2, q3, true))];
    let cols = [(w0 + w2, join(q0, q2, false)), (w1 + w3, join(q1, q3, false))];
    let larger = |h: &[(usize, CellWindow); 2]| h[0].0.max(h[1].0);
    let halves = if larger(&rows) <= larger(&cols) { rows } else { cols };
    (larger(&halves) * 100 <= best * 106).then_some(halves)
}

/// The sectors, largest first, each taken by the first thread free: helpers spawned with their
/// scratch (`scratch[1..]`), the calling thread at once with `scratch[0]`. Out of sectors, the
/// calling thread spins until the helpers have finished the ones they took (at most about as
/// long as it worked itself), so that the scope's wait finds them done instead of putting it to
/// sleep (a wake-up costs tens of microseconds on a virtual machine, a good part of a small
/// viewshed).
fn run_sectors<'a>(
    s: &rayon::Scope<'a>,
    terrain: &'a Grid<f32>,
    scratch: &'a [Shared<ProductionViewshed>],
    sectors: &'a [Shared<Sector>],
    next: &'a AtomicUsize,
    finished: &'a AtomicUsize,
) {
    let work = move |v: &Shared<ProductionViewshed>| {
        let mut v = v.lock();
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(sector) = sectors.get(i) else { break };
            {
                let mut sector = sector.lock();
                let Sector { req, out, stats } = &mut *sector;
                if let Some(req) = req {
                    v.compute_part(terrain, req, out);
                    *stats = v.stats;
                }
            }
            finished.fetch_add(1, Ordering::Release);
        }
    };
    for v in scratch.iter().skip(1) {
        s.spawn(move |_| work(v));
    }
    if let Some(v) = scratch.first() {
        let start = Instant::now();
        work(v);
        // every sector is taken; those still running are on helpers
        let worked = start.elapsed();
        let mut spins = 0u32;
        while finished.load(Ordering::Acquire) < sectors.len() {
            std::hint::spin_loop();
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(64) && start.elapsed() > worked * 2 + SPIN_MIN {
                // (a helper descheduled: the scope's wait sleeps instead)
                break;
            }
        }
    }
}

impl ProductionViewshed {
    /// The window as sectors (`parts`, at most four), largest first on the threads as they come
    /// free, each into its own buffer, then into `out`.
    fn compute_sectors(&mut self, terrain: &Grid<f32>, req: &ViewshedRequest, parts: &[CellWindow], out: &mut [u8]) {
        let n = self.helpers.threads().clamp(1, parts.len());
        // the parts by their cells that can be within range
        let weight = |p: &CellWindow| ViewshedRequest { window: *p, ..*req }.in_range_window().map_or(0, |w| w.len());
        let mut order = [(0, CellWindow { row0: 0, col0: 0, rows: 0, cols: 0 }); 4];
        let m = parts.len().min(4);
        for (o, p) in order.iter_mut().zip(parts) {
            *o = (weight(p), *p);
        }
        let m = match (n, balanced_halves(&order[..m])) {
            (2, Some(halves)) => {
                order[..2].copy_from_slice(&halves);
                2
            }
            _ => m,
        };
        let order = &mut order[..m];
        order.sort_by_key(|&(wt, _)| std::cmp::Reverse(wt));
        if self.scratch.len() < n {
            self.scratch.resize_with(n, Shared::default);
        }
        if self.sectors.len() < m {
            self.sectors.resize_with(m, Shared::default);
        }
        for (s, &(_, part)) in self.sectors.iter_mut().zip(order.iter()) {
            let s = s.get_mut();
            s.req = Some(ViewshedRequest { window: part, ..*req });
            s.out.resize(part.len(), 0);
        }
        let (scratch, sectors) = (&self.scratch[..n], &self.sectors[..m]);
        let (next, finished) = (AtomicUsize::new(0), AtomicUsize::new(0));
        let (next, finished) = (&next, &finished);
        match &self.helpers {
            Helpers::None => rayon::in_place_scope(|s| run_sectors(s, terrain, &scratch[..1], sectors, next, finished)),
            Helpers::Ambient => rayon::in_place_scope(|s| run_sectors(s, terrain, scratch, sectors, next, finished)),
            Helpers::Pool(pool) => pool.in_place_scope(|s| run_sectors(s, terrain, scratch, sectors, next, finished)),
        }
        let w = req.window;
        let mut stats = HorizonStats::default();
        for s in &mut self.sectors[..m] {
            let s = s.get_mut();
            let Some(r) = &s.req else { continue };
            let p = r.window;
            for (i, row) in s.out.chunks_exact(p.cols).enumerate() {
                let at = (p.row0 - w.row0 + i) * w.cols + p.col0 - w.col0;
                out[at..at + p.cols].copy_from_slice(row);
            }
            stats.propagated += s.stats.propagated;
            stats.cells += s.stats.cells;
            stats.exact += s.stats.exact;
            stats.retested += s.stats.retested;
        }
        self.stats = stats;
    }

    /// A sector of a request checked as a whole: its cells in range propagated whatever the size
    /// of its box.
    fn compute_part(&mut self, terrain: &Grid<f32>, req: &ViewshedRequest, out: &mut [u8]) {
        match req.in_range_window() {
            Some(iw) => self.propagate(terrain, req, &iw, out),
            None => {
                out.fill(Visibility::Beyond.code());
                self.stats = HorizonStats::default();
            }
        }
    }
}

impl Viewshed for ProductionViewshed {
    fn name(&self) -> &'static str {
        "horizon"
    }

    fn compute(&mut self, terrain: &Grid<f32>, req: &ViewshedRequest, out: &mut [u8]) -> Result<(), VisibilityError> {
        let Some(iw) = req.checked_in_range(terrain, out)? else {
            self.stats = HorizonStats::default();
            return Ok(());
        };
        if !matches!(self.helpers, Helpers::None)
            && let Some(parts) = sector_windows(terrain, req)
        {
            self.compute_sectors(terrain, req, &parts, out);
            return Ok(());
        }
        if scratch_box(terrain, req, &iw).len() < SMALL_BOX {
            self.small.compute(terrain, req, out)?;
            let st = self.small.stats();
            self.stats = HorizonStats { propagated: 0, cells: st.cells, exact: st.exact, retested: 0 };
            return Ok(());
        }
        self.propagate(terrain, req, &iw, out);
        Ok(())
    }
}

impl ProductionViewshed {
    /// The propagation over the box of a checked request whose cells in range are `iw`.
    fn propagate(&mut self, terrain: &Grid<f32>, req: &ViewshedRequest, iw: &CellWindow, out: &mut [u8]) {
        let (w, o) = (req.window, req.origin);
        // the observer's cell (inside: checked)
        let (orc, occ) = req.eye_cell(terrain);
        let b = scratch_box(terrain, req, iw);
        let (r0, c0) = (b.row0, b.col0);
        let (br, bc) = (b.rows, b.cols);
        // the box's heights (over the eye) and ridges in both layouts; each line fills what is
        // read of it when it is reached, so nothing here is initialised
        // (one post of padding: a crossing's post pair can start at the last post)
        let h_len = b.len() + H_PAD * br.max(bc) + 1;
        for v in [&mut self.h_rows, &mut self.h_cols] {
            if v.len() < h_len {
                v.resize(h_len, 0.0);
            }
        }
        // (one slot after each line: a line of ridges is `len + 1` apart in either layout)
        let t_len = (br + 1) * (bc + 1);
        for t in [&mut self.t_rows, &mut self.t_cols] {
            if t.len() < t_len {
                t.resize(t_len, 0.5);
            }
        }
        self.codes.resize(br.max(bc), 0);
        // the eye in box-local coordinates
        let (orow, ocol) = (o.row - r0 as Real, o.col - c0 as Real);
        self.inv_col.clear();
        self.inv_col.extend((0..bc).map(|c| 1.0 / (coord(c) - ocol).abs()));
        self.inv_row.clear();
        self.inv_row.extend((0..br).map(|r| 1.0 / (coord(r) - orow).abs()));
        self.stats = HorizonStats::default();
        // a little beyond the range, for rounding
        let md = req.max_distance_cells;
        let max_d = if md.is_finite() { md + RANGE_SLACK } else { Real::INFINITY };
        let max_d2 = max_d * max_d;

        let col_lines = Family { om: ocol, on: orow, mlen: bc, nlen: br, hs: br + H_PAD, rows: false };
        let row_lines = Family { om: orow, on: ocol, mlen: br, nlen: bc, hs: bc + H_PAD, rows: true };
        {
            let mut ctx = Ctx {
                terrain,
                o,
                r0,
                c0,
                target_height: req.target_height,
                max_d2,
                src: Source { terrain, r0, c0, z: o.z, max_d2 },
                filled: Filled::NONE,
                h_rows: &mut self.h_rows[..h_len],
                h_cols: &mut self.h_cols[..h_len],
                t_rows: &mut self.t_rows[..t_len],
                t_cols: &mut self.t_cols[..t_len],
                codes: &mut self.codes,
                window: w,
                out: &mut *out,
                stats: &mut self.stats,
            };
            let (inv_col, inv_row) = (&self.inv_col, &self.inv_row);
            // the eye's own cell, then the rectangle grown by the row or column nearest the eye
            let (orc, occ) = (orc - r0, occ - c0);
            // the eye's row is no row line (the rectangle starts with it), but row lines' ridges
            // can lie on it
            fill_row(&ctx.src, &row_lines, orc, &mut ctx.h_rows[orc * row_lines.hs..orc * row_lines.hs + bc]);
            line(&mut ctx, &col_lines, inv_col, occ, orc, orc);
            for g in Growth::new((orow, ocol), (orc, occ), (br, bc), max_d) {
                if g.rows {
                    line(&mut ctx, &row_lines, inv_row, g.k, g.lo, g.hi);
                } else {
                    line(&mut ctx, &col_lines, inv_col, g.k, g.lo, g.hi);
                }
            }
        }
        // the propagation wrote every in-range cell of the window; Beyond around each row's
        // in-range run (its ends settled by `is_beyond` itself, so they match every other
        // viewshed to the cell)
        let far = Visibility::Beyond.code();
        let (first, last) = (w.col0, w.col_end() - 1);
        for (wi, r) in (w.row0..w.row_end()).enumerate() {
            // (a row whose two ends are within range is within range throughout: `is_beyond`
            // grows with the distance from the eye's column)
            if !beyond(req, r, first) && !beyond(req, r, last) {
                self.stats.cells += w.cols;
                continue;
            }
            let row_out = &mut out[wi * w.cols..(wi + 1) * w.cols];
            let Some((c_lo, c_hi)) = in_range_run(req, r) else {
                row_out.fill(far);
                continue;
            };
            row_out[..c_lo - w.col0].fill(far);
            row_out[c_hi + 1 - w.col0..].fill(far);
            self.stats.cells += c_hi - c_lo + 1;
        }
    }
}
