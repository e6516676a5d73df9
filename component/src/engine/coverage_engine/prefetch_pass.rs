//! The passes that start fetching what an event will read, before it reads it.
//!
//! Without them each neighbour's work in a large state (a long run of instructions) starts
//! with two dependent misses (its record, then its values at the record's offset), and the
//! misses of one neighbour wait behind the work on the previous one. Prefetches retire without
//! waiting for their lines, so the lines arrive while the event works. They read and change
//! nothing, so results do not depend on them (a test compares the states an engine reaches
//! with and without them). The alternatives measured are in BENCHMARKS.md (engine section).
//!
//! A schedule runs its pass only when the value arena holds at least `PREFETCH_ABOVE_BYTES`
//! (below it the data come from L2 or L3 and the pass only costs its instructions). It
//! prefetches its own ranking entries (the requested one it leaves, the pending place it will
//! take), P over its block, its own values and the hot records of the neighbours whose ranges
//! reach it; then every delta re-score, once the changed rows and columns are known, prefetches
//! the moving neighbours' values over them and their ranking entries at their places. The hint
//! itself is
//! [`prefetch`](crate::engine::prefetch): it retires without waiting for its line, where a plain
//! load would hold up the work behind it.

use super::super::grid::{CellWindow, Grid};
use super::super::lifecycle::ObsState;
use super::super::prefetch::{prefetch, prefetch_run};
use super::super::ranking::ShedMode;
use super::CoverageEngine;
use super::rescore::{Matrix, REFRESH_AFTER_DELTAS, delta_moves_any};

/// Prefetches `m` over window `w`, row by row.
#[inline]
fn prefetch_window(m: &Grid<f32>, w: &CellWindow) {
    for row in m.window_rows(w) {
        prefetch_run(row, 0, row.len());
    }
}

impl CoverageEngine {
    /// Prefetches, ahead of the schedule of slot `s`, what the event reads first: its ranking
    /// entries, P over its block, its own values, and the hot records of its range neighbours.
    /// [`Self::delta_rescore`] prefetches the neighbours' values once it knows which rows and
    /// columns changed ([`Self::prefetch_delta`]).
    pub(super) fn prefetch_schedule(&mut self, s: usize) {
        let h = &self.store.hot[s];
        let w = h.window();
        if w.is_empty() {
            // No cell to read (and no neighbour: an empty block is not indexed).
            return;
        }
        self.prefetch_passes += 1;
        // its ranking entries: the requested one it leaves and the pending one it takes (when
        // its key, the kept c(o, E), is known)
        let kept = &self.store.kept[s];
        let contribution_mode = self.config.shed_mode == ShedMode::Contribution;
        let executed = (contribution_mode && kept.knows_executed()).then_some(kept.executed_contribution);
        self.rankings.prefetch_schedule(h, kept, executed);
        // in the order the event reads them: P over the block and its own values (saving P and
        // raising it), then the neighbours' records (the re-scores)
        prefetch_window(&self.pending, &w);
        let off = h.arena_offset();
        prefetch_run(self.store.arena(), off, off + w.len());
        if contribution_mode && !kept.knows_executed() {
            // no kept c(o, E): ranking it as pending sums its values over E
            prefetch_window(&self.executed, &w);
        }
        for x in self.store.neighbours(s).iter().filter(|x| !x.apart()) {
            prefetch(&self.store.hot[x.slot() as usize]);
        }
    }

    /// Prefetches, inside [`Self::delta_rescore`] of the event of slot `skip`, what its loop
    /// reads of the neighbours in `slots` that move: their values over `changed` (the rows and
    /// columns where the matrix changed), or for one due for a full re-score all its values
    /// and the matrix over its block; and the ranking entry a non-zero delta moves.
    #[inline]
    pub(super) fn prefetch_delta(
        &self,
        slots: &[u32],
        skip: usize,
        which: Matrix,
        changed: &CellWindow,
        keeps_executed: bool,
    ) {
        let want = which.moves_state();
        for &x in slots {
            let x = x as usize;
            let h = &self.store.hot[x];
            if x == skip || !delta_moves_any(h, &self.store.kept[x], want, keeps_executed) {
                continue;
            }
            if h.state == want && h.deltas >= REFRESH_AFTER_DELTAS {
                // due for a full re-score: all its values and the matrix over its block
                let (ow, off) = (h.window(), h.arena_offset());
                prefetch_run(self.store.arena(), off, off + ow.len());
                prefetch_window(self.matrix(which), &ow);
            } else {
                self.prefetch_values(x, changed);
                if h.state == want {
                    // its ranking entry, which a non-zero delta moves
                    self.rankings.prefetch(h);
                }
            }
        }
    }

    /// Prefetches what the rebuild of window `w` (inside slot `s`'s block) reads when `s`
    /// leaves the plan: the hot records of all its block neighbours, E and P over `w`, and the
    /// values of the planned and executed neighbours over it.
    pub(super) fn prefetch_rebuild(&self, s: usize, w: &CellWindow) {
        for x in self.store.neighbours(s) {
            prefetch(&self.store.hot[x.slot() as usize]);
        }
        for m in [&self.pending, &self.executed] {
            prefetch_window(m, w);
        }
        for x in self.store.neighbours(s) {
            let h = &self.store.hot[x.slot() as usize];
            if h.state != ObsState::Requested {
                self.prefetch_values(x.slot() as usize, w);
            }
        }
    }

    /// Prefetches the values of slot `x` over the rows its block shares with `w`.
    #[inline]
    fn prefetch_values(&self, x: usize, w: &CellWindow) {
        let h = &self.store.hot[x];
        let ow = h.window();
        let (r0, r1) = (ow.row0.max(w.row0), ow.row_end().min(w.row_end()));
        let (c0, c1) = (ow.col0.max(w.col0), ow.col_end().min(w.col_end()));
        if r0 < r1 && c0 < c1 {
            // Rows r0..r1 of the block are contiguous in the arena: one run from the first
            // shared cell to the last (a few lines more than the shared columns alone).
            let a = h.arena_offset() + (r0 - ow.row0) * ow.cols + (c0 - ow.col0);
            let b = h.arena_offset() + (r1 - 1 - ow.row0) * ow.cols + (c1 - ow.col0);
            prefetch_run(self.store.arena(), a, b);
        }
    }
}
