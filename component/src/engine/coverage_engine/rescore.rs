//! Keeping contributions and the matrices right after a change: full re-scores, delta
//! re-scores by the exact per-cell change of E or P, and the rebuilds of E and P over a window.
//!
//! # Delta re-scoring
//!
//! When an event changes E or P only inside one block (schedule, unschedule, rescind, withdraw,
//! execute), each overlapping contribution moves by the exact per-cell change over its
//! intersection with that block (the old values saved before the change) instead of a full sum
//! over its own block. Only the cells that changed are read: each row of the block gets its span
//! of changed columns first, and a neighbour's values are read over those spans only, with
//! [`delta_run`](crate::engine::coverage::delta_run), whose sum has the bits of the sum over
//! the changed cells. Only the order of the f64 additions differs from a full sum; a
//! contribution is recomputed in full after `REFRESH_AFTER_DELTAS` deltas, which bounds the
//! rounding drift, and is clamped at 0. Terrain and priority patches, the removal-loss mode and
//! the event's own observation always use full sums. Neighbours whose ranges are apart from the
//! event's observation are skipped (their delta is zero); rebuilds visit every block neighbour.
//! The property tests compare the result with the oracle to 1e-4 relative.

use super::super::coverage::{contribution_of, delta_run, max_into_window_of, write_window_changed};
use super::super::grid::{CellWindow, Grid};
use super::super::lifecycle::ObsState;
use super::super::ranking::ShedMode;
use super::CoverageEngine;
use super::slots::{Hot, Kept};

/// A contribution is recomputed in full after this many delta updates, which bounds the
/// rounding drift of the running sums (each delta is exact per cell; only the order of f64
/// additions differs from a full sum).
pub(super) const REFRESH_AFTER_DELTAS: u8 = 32;

/// Which matrix changed (for delta re-scoring).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Matrix {
    /// P changed: requested contributions c(o, P) move
    Pending,
    /// E changed: pending contributions c(o, E) move
    Executed,
}

impl Matrix {
    /// The state whose contributions a change of this matrix moves.
    pub(super) fn moves_state(self) -> ObsState {
        match self {
            Matrix::Pending => ObsState::Requested,
            Matrix::Executed => ObsState::Pending,
        }
    }

    /// Its place in [`CoverageEngine::last_event_windows`] (E first).
    fn index(self) -> usize {
        match self {
            Matrix::Executed => 0,
            Matrix::Pending => 1,
        }
    }
}

/// The bounding box of the cells of window `w` where `marked` holds for the pair of values,
/// `rows` giving `w`'s rows of the two (row by row); `span` is told each row's marked columns
/// [lo, hi) (empty, at `w.col0`, in a row without any).
fn marked_box<'a>(
    w: &CellWindow,
    rows: impl Iterator<Item = (&'a [f32], &'a [f32])>,
    marked: impl Fn(&f32, &f32) -> bool,
    mut span: impl FnMut((usize, usize)),
) -> Option<CellWindow> {
    let (mut first, mut last) = (w.row_end(), w.row0);
    let (mut col_lo, mut col_hi) = (w.col_end(), w.col0);
    let at = |(a, b): (&f32, &f32)| marked(a, b);
    for (r, (a, b)) in (w.row0..).zip(rows) {
        let Some(lo) = a.iter().zip(b).position(at) else {
            span((w.col0, w.col0));
            continue;
        };
        let hi = a.iter().zip(b).rposition(at).map_or(lo, |h| h + 1);
        (first, last) = (first.min(r), r + 1);
        (col_lo, col_hi) = (col_lo.min(w.col0 + lo), col_hi.max(w.col0 + hi));
        span((w.col0 + lo, w.col0 + hi));
    }
    (first < last).then(|| CellWindow { row0: first, col0: col_lo, rows: last - first, cols: col_hi - col_lo })
}

/// Which observations an update visits.
#[derive(Debug, Clone, Copy)]
pub(super) enum Near {
    /// those whose blocks overlap this window (an index query)
    OverlappingWindow(CellWindow),
    /// those whose blocks overlap this slot's block, itself excluded (its neighbour list)
    BlockNeighbours(usize),
    /// those of [`Near::BlockNeighbours`] whose ranges are not apart from this slot's
    /// ([`super::slots::Neighbour::apart`]): the only ones with a value where this slot's
    /// overlay has one
    RangeNeighbours(usize),
}

/// Does a delta re-score for a change of E or P move anything of the observation of record
/// `h`: its contribution (state `want`: requested for P, pending for E) or, when
/// `keeps_executed` (E rose, contribution mode), its kept c(o, E) (`kept`, read only then)?
#[inline]
pub(super) fn delta_moves_any(h: &Hot, kept: &Kept, want: ObsState, keeps_executed: bool) -> bool {
    h.state == want || (keeps_executed && kept.knows_executed() && h.state != ObsState::Executed)
}

impl CoverageEngine {
    /// Appends the slots `near` names to `out`.
    #[inline]
    pub(super) fn near(&self, near: Near, out: &mut Vec<u32>) {
        match near {
            Near::OverlappingWindow(w) => self.index.query(&w, out),
            Near::BlockNeighbours(s) => out.extend(self.store.neighbours(s).iter().map(|n| n.slot())),
            Near::RangeNeighbours(s) => {
                out.extend(self.store.neighbours(s).iter().filter(|n| !n.apart()).map(|n| n.slot()))
            }
        }
    }

    /// E or P.
    #[inline]
    pub(super) fn matrix(&self, which: Matrix) -> &Grid<f32> {
        match which {
            Matrix::Pending => &self.pending,
            Matrix::Executed => &self.executed,
        }
    }

    /// Rebuilds E and P over window `w` from the overlays of the executed and planned
    /// observations among `near` (which holds every one of them that overlaps `w`).
    pub(super) fn rebuild(&mut self, w: &CellWindow, near: Near) {
        if w.is_empty() {
            return;
        }
        let mut slots = std::mem::take(&mut self.scratch.slots);
        let start = slots.len();
        self.near(near, &mut slots);
        let mut e = std::mem::take(&mut self.scratch.executed);
        let mut p = std::mem::take(&mut self.scratch.pending);
        e.clear();
        e.resize(w.len(), 0.0);
        p.clear();
        p.resize(w.len(), 0.0);
        for &s in &slots[start..] {
            let s = s as usize;
            let h = &self.store.hot[s];
            match h.state {
                ObsState::Executed => max_into_window_of(&mut e, w, &h.window(), self.store.values(s)),
                ObsState::Pending | ObsState::Committed => {
                    max_into_window_of(&mut p, w, &h.window(), self.store.values(s))
                }
                ObsState::Requested => {}
            }
        }
        for (pv, &ev) in p.iter_mut().zip(&e) {
            if ev > *pv {
                *pv = ev;
            }
        }
        let (de, changed) = write_window_changed(&mut self.executed, w, &e);
        self.executed_score += de;
        self.executed_version += u64::from(changed);
        let (dp, p_changed) = write_window_changed(&mut self.pending, w, &p);
        self.pending_score += dp;
        self.pending_version += u64::from(p_changed);
        if changed {
            for &s in &slots[start..] {
                self.store.kept[s as usize].forget_executed();
            }
        }
        slots.truncate(start);
        self.scratch.slots = slots;
        self.scratch.executed = e;
        self.scratch.pending = p;
    }

    /// The bounding box of the cells of `block` (slot `s`'s, which is planned) where P holds
    /// `s`'s value (a positive one, bit for bit); `None` when there is none. P is the maximum of
    /// E and the planned overlays, so elsewhere in the block P is above `s`'s value, held by
    /// another overlay or by E: `s` leaving the plan leaves P there as it is, bit for bit.
    pub(super) fn held_window(&self, s: usize, block: &CellWindow) -> Option<CellWindow> {
        let value = self.store.values(s);
        let rows =
            self.pending.window_rows(block).enumerate().map(|(i, p)| (&value[i * block.cols..][..block.cols], p));
        marked_box(block, rows, |v, p| *v > 0.0 && v.to_bits() == p.to_bits(), |_| ())
    }

    /// Copies E or P over `w` into the scratch's old values (before the matrix changes there).
    pub(super) fn save_old(&mut self, w: &CellWindow, which: Matrix) {
        let m = match which {
            Matrix::Pending => &self.pending,
            Matrix::Executed => &self.executed,
        };
        self.scratch.old.clear();
        for row in m.window_rows(w) {
            self.scratch.old.extend_from_slice(row);
        }
    }

    /// After E or P changed inside `w` only (its old values in the scratch), moves the
    /// contributions that depend on it by the exact per-cell change over each block's
    /// intersection with `w`: requested ones for P, pending ones for E (contribution mode).
    /// `skip` (the slot whose event this is) is re-scored in full by the caller.
    ///
    /// Only the cells that changed can move a contribution, so each row of `w` first gets its
    /// span of changed columns, and a block reads its values over the spans only. The sum
    /// visits the changed cells in the same order as a sweep over the whole intersection that
    /// skips unchanged cells, so the result is the same to the bit. A cell changes when its
    /// bits do: one that went from 0 to -0 (equal values) adds an exact +0 to a sum that starts
    /// at +0, which changes no sum's bits. The spans' bounding box is the matrix's changed
    /// window of the event ([`CoverageEngine::last_event_windows`]).
    pub(super) fn delta_rescore(&mut self, w: &CellWindow, skip: usize, which: Matrix, ahead: bool) {
        let mut slots = std::mem::take(&mut self.scratch.slots);
        let start = slots.len();
        // `w` is the block of `skip`, and E or P changed only where its overlay is non-zero:
        // the neighbours whose ranges reach its range are the ones that can move.
        self.near(Near::RangeNeighbours(skip), &mut slots);
        let old = std::mem::take(&mut self.scratch.old);
        let mut spans = std::mem::take(&mut self.scratch.spans);
        let want = which.moves_state();
        // E rising also moves the kept c(o, E) of the observations that keep one.
        let keeps_executed = which == Matrix::Executed && self.config.shed_mode == ShedMode::Contribution;
        // Changed columns per row of w, and their bounding box.
        spans.clear();
        let rows = self.matrix(which).window_rows(w).enumerate().map(|(i, news)| (news, &old[i * w.cols..][..w.cols]));
        let changed = marked_box(w, rows, |n, o| n.to_bits() != o.to_bits(), |span| spans.push(span));
        // the rows [first, last) holding a change
        let (first, last) = changed.map_or((0, 0), |c| (c.row0, c.row_end()));
        if let Some(changed) = changed {
            self.last_changed[which.index()] = Some(changed);
            if ahead {
                // What the loop below reads: each neighbour's values over the changed rows and
                // columns (prefetched here, once the changes are known, so no line outside
                // them).
                self.prefetch_delta(&slots[start..], skip, which, &changed, keeps_executed);
            }
        }
        for &s in &slots[start..] {
            let s = s as usize;
            let h = self.store.hot[s];
            if s == skip || !delta_moves_any(&h, &self.store.kept[s], want, keeps_executed) {
                continue;
            }
            let moves_executed = keeps_executed && self.store.kept[s].knows_executed();
            let moves_contribution = h.state == want;
            if moves_contribution && h.deltas >= REFRESH_AFTER_DELTAS {
                if keeps_executed {
                    // the kept c(o, E) has not moved yet: sum it over the new E
                    self.store.kept[s].forget_executed();
                }
                self.rescore(s);
                continue;
            }
            let ow = h.window();
            let Some(i) = ow.intersection(w) else { continue };
            self.work.delta_rescores += 1;
            let m = self.matrix(which);
            let value = self.store.values(s);
            let mut d = 0.0f64;
            let mut cells = 0usize;
            for r in i.row0.max(first)..i.row_end().min(last) {
                let (lo, hi) = spans[r - w.row0];
                let (c0, c1) = (lo.max(i.col0), hi.min(i.col_end()));
                if c0 >= c1 {
                    continue;
                }
                cells += c1 - c0;
                let ob = (r - ow.row0) * ow.cols + (c0 - ow.col0);
                let wb = (r - w.row0) * w.cols + (c0 - w.col0);
                let vals = &value[ob..ob + (c1 - c0)];
                let olds = &old[wb..wb + (c1 - c0)];
                let news = &m.row(r)[c0..c1];
                d = delta_run(d, vals, olds, news);
            }
            self.work.cells += cells as u64;
            if d == 0.0 {
                continue;
            }
            if moves_executed {
                let k = &mut self.store.kept[s];
                k.executed_moves += 1;
                // moved, or dropped once it took its last move: the next use sums it in full
                k.executed_contribution = if k.executed_moves < REFRESH_AFTER_DELTAS {
                    (k.executed_contribution + d).max(0.0)
                } else {
                    f64::NAN
                };
            }
            if moves_contribution {
                let c = (h.contribution + d).max(0.0);
                self.rankings.replace(&mut self.store.hot[s], &self.store.kept[s], c);
                self.store.hot[s].deltas += 1;
            }
        }
        slots.truncate(start);
        self.scratch.slots = slots;
        self.scratch.old = old;
        self.scratch.spans = spans;
    }

    /// Re-scores the pending observations whose blocks overlap `w`.
    pub(super) fn rescore_pending_over(&mut self, w: &CellWindow) {
        let mut slots = std::mem::take(&mut self.scratch.slots);
        let start = slots.len();
        self.index.query(w, &mut slots);
        for &s in &slots[start..] {
            if self.store.hot[s as usize].state == ObsState::Pending {
                self.rescore(s as usize);
            }
        }
        slots.truncate(start);
        self.scratch.slots = slots;
    }

    /// Removes slot `s` from the ranking of its state.
    pub(super) fn unrank(&mut self, s: usize) {
        self.rankings.remove(&self.store.hot[s], &self.store.kept[s]);
    }

    /// Computes the contribution of slot `s` in its current state and ranks it (it must not be
    /// ranked yet).
    pub(super) fn rank(&mut self, s: usize) {
        let mut slots = std::mem::take(&mut self.scratch.slots);
        let mut buf = std::mem::take(&mut self.scratch.executed);
        let full = self.full_contribution(s, &mut slots, &mut buf);
        self.scratch.slots = slots;
        self.scratch.executed = buf;
        self.place(s, full);
    }

    /// Keeps `full`, the contribution of slot `s` just computed, and ranks it (it must not be
    /// ranked yet).
    fn place(&mut self, s: usize, full: Full) {
        if let Some(c) = full.executed {
            self.store.kept[s].set_executed(c);
        }
        let h = &mut self.store.hot[s];
        h.contribution = full.contribution;
        h.deltas = full.deltas;
        self.work.full_rescores += 1;
        self.work.cells += full.cells as u64;
        self.rankings.insert(&mut self.store.hot[s], &self.store.kept[s]);
    }

    /// Re-scores a ranked observation.
    pub(super) fn rescore(&mut self, s: usize) {
        self.unrank(s);
        self.rank(s);
    }

    /// Re-scores the ranked observations of `slots`, in order, as [`Self::rescore`] on each
    /// would: their contributions are computed on the engine's workers when there is enough
    /// work (each a sum of its own, so the same bits on any thread), then ranked in order.
    pub(super) fn rescore_all(&mut self, slots: &[u32]) {
        let cells: usize = slots.iter().map(|&s| self.store.hot[s as usize].window().len()).sum();
        if self.workers.is_serial() || slots.len() < 2 || cells < self.parallel_from.1 {
            for &s in slots {
                self.rescore(s as usize);
            }
            return;
        }
        let this = &*self;
        let fulls = this.workers.map(
            slots,
            || (Vec::new(), Vec::new()),
            |(near, buf), &s| this.full_contribution(s as usize, near, buf),
        );
        for (&s, full) in slots.iter().zip(fulls) {
            self.unrank(s as usize);
            self.place(s as usize, full);
        }
    }

    /// The contribution of slot `s` in its state, computed in full or taken from its kept
    /// c(o, E), changing nothing (`near` and `buf` are scratch).
    fn full_contribution(&self, s: usize, near: &mut Vec<u32>, buf: &mut Vec<f32>) -> Full {
        let h = &self.store.hot[s];
        let (w, n) = (h.window(), h.window().len());
        let full = |contribution: f64, cells: usize| Full { contribution, cells, deltas: 0, executed: None };
        match h.state {
            ObsState::Requested => full(contribution_of(&w, self.store.values(s), &self.pending), n),
            ObsState::Pending => match self.config.shed_mode {
                // The kept c(o, E): the full sum, moved by the exact change of each execute
                // since (fewer than REFRESH_AFTER_DELTAS of them).
                ShedMode::Contribution if self.store.kept[s].knows_executed() => {
                    let k = &self.store.kept[s];
                    Full { contribution: k.executed_contribution, cells: 0, deltas: k.executed_moves, executed: None }
                }
                ShedMode::Contribution => {
                    let c = contribution_of(&w, self.store.values(s), &self.executed);
                    Full { executed: Some(c), ..full(c, n) }
                }
                ShedMode::RemovalLoss => full(self.removal_loss(s, near, buf), n),
            },
            ObsState::Committed | ObsState::Executed => full(0.0, n),
        }
    }

    /// score(P) - score(P without slot `s`), over its block (`slots` and `buf` are scratch).
    fn removal_loss(&self, s: usize, slots: &mut Vec<u32>, buf: &mut Vec<f32>) -> f64 {
        let w = self.store.hot[s].window();
        if w.is_empty() {
            return 0.0;
        }
        let start = slots.len();
        self.near(Near::BlockNeighbours(s), slots);
        buf.clear();
        for row in self.executed.window_rows(&w) {
            buf.extend_from_slice(row);
        }
        for &other in &slots[start..] {
            let other = other as usize;
            let x = &self.store.hot[other];
            if other != s && x.state.in_plan() {
                max_into_window_of(buf, &w, &x.window(), self.store.values(other));
            }
        }
        let mut loss = 0.0f64;
        for (prow, brow) in self.pending.window_rows(&w).zip(buf.chunks_exact(w.cols)) {
            for (&pv, &bv) in prow.iter().zip(brow) {
                if pv > bv {
                    loss += pv as f64 - bv as f64;
                }
            }
        }
        slots.truncate(start);
        loss
    }
}

/// A contribution computed in full (or taken from a kept c(o, E)), before it is kept.
#[derive(Debug, Clone, Copy)]
struct Full {
    contribution: f64,
    /// the cells read for it
    cells: usize,
    /// the delta moves it carries (those of a kept c(o, E); 0 for a full sum)
    deltas: u8,
    /// c(o, E) to keep, when just summed in full
    executed: Option<f64>,
}

/// Re-scores reading fewer cells than this in all run on the calling thread (waking the
/// workers costs tens of microseconds on a loaded machine).
pub(super) const PARALLEL_RESCORE_CELLS: usize = 1 << 20;
